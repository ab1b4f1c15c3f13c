//! The baked products the split-sum shading reads: prefiltered specular mips, the BRDF LUT
//! and the irradiance cube, from an in-memory bake or a bake folder (`envscope bake`'s
//! `specular.ktx2`, `brdf_lut.ktx2`, `irradiance.ktx2`).
//!
//! Lookups take directions in the map's own frame (the tracer undoes `rotation_y_deg` first).
//! Roughness `r` sits at mip position `r (M - 1)` (see [`crate::bake::prefilter::mip_roughness`])
//! and is interpolated linearly between its two neighbouring mips, each read with seamless
//! bilinear cube filtering ([`resample::sample_seamless_bilinear`], as an engine reads the bake:
//! per-face clamping turns rough mips of 1-4 px faces into visible facets).

use super::material::Bsdf;
use crate::bake::brdf_lut::BrdfLut;
use crate::bake::run::Baked;
use crate::brdf::ggx::Masking;
use crate::error::{Error, ErrorKind, MissingProduct, WithPath};
use crate::image::HdrImage;
use crate::io::{ktx2, Limits};
use crate::mapping::{resample, Layout};
use glam::Vec3;
use std::path::Path;

/// Baked split-sum products.
#[derive(Clone)]
pub struct SplitSum {
    /// Specular mips as cube strips (`Layout::CubeStrip`), `None` where the bake skipped one.
    pub specular: Vec<Option<HdrImage>>,
    /// Irradiance `E(n)` as a cube strip.
    pub irradiance: Option<HdrImage>,
    pub lut: Option<BrdfLut>,
    /// Where the products came from.
    pub source: String,
}

impl SplitSum {
    pub fn from_baked(baked: &Baked) -> SplitSum {
        SplitSum {
            specular: baked.mips.iter().map(|m| m.as_ref().map(|m| m.strip.clone())).collect(),
            irradiance: baked.irradiance.as_ref().map(|c| c.strip.clone()),
            lut: baked.lut.clone(),
            source: "in-memory bake".into(),
        }
    }

    /// Read a bake folder. Missing files are missing products ([`Self::covers`] says whether the
    /// scene needs them); a file that exists but does not decode is an error naming it. Every
    /// product must belong to the bake its `plan.json` records, and with `source_hash` (the
    /// [`crate::bake::run::content_hash`] of the map being rendered) the bake must be of that
    /// map: products of another bake or another map are refused, naming both.
    pub fn load_dir(dir: &Path, source_hash: Option<&str>) -> Result<SplitSum, Error> {
        if !dir.is_dir() {
            return Err(ErrorKind::Invalid(
                "not a bake folder (expected specular.ktx2, brdf_lut.ktx2, irradiance.ktx2)".into(),
            ))
            .with_path(dir);
        }
        let plan_path = dir.join("plan.json");
        let plan: serde_json::Value = std::fs::read_to_string(&plan_path)
            .map_err(|_| ErrorKind::Invalid("no plan.json: not a folder envscope baked (bake it again)".into()))
            .and_then(|t| serde_json::from_str(&t).map_err(|e| ErrorKind::Malformed(format!("plan.json: {e}"))))
            .with_path(dir)?;
        let bake_id = plan.get("bake_id").and_then(|v| v.as_str()).unwrap_or("").to_string();
        let baked_from = plan.get("source").and_then(|s| s.get("content_hash")).and_then(|v| v.as_str()).unwrap_or("");
        if let Some(want) = source_hash {
            if baked_from != want {
                let path = plan.get("source").and_then(|s| s.get("path")).and_then(|v| v.as_str()).unwrap_or("?");
                return Err(ErrorKind::Invalid(format!(
                    "baked from another map ({path}, content {}), not the one being rendered (content {}): bake this map into the folder first",
                    &baked_from[..baked_from.len().min(12)],
                    &want[..want.len().min(12)]
                )))
                .with_path(dir);
            }
        }
        let limits = Limits::default();
        let read = |name: &str| -> Result<Option<crate::io::texture::Texture>, Error> {
            let path = dir.join(name);
            if !path.exists() {
                return Ok(None);
            }
            let bytes = std::fs::read(&path).with_path(&path)?;
            let k = ktx2::decode(&bytes, &limits).with_path(&path)?;
            let id = k.value("envscope:bake-id").unwrap_or("");
            if id != bake_id {
                return Err(ErrorKind::Invalid(format!(
                    "belongs to another bake (bake id {:?}; plan.json's is {bake_id:?}): bake the folder again",
                    id
                )))
                .with_path(&path);
            }
            Ok(Some(k))
        };
        let mut specular = Vec::new();
        if let Some(k) = read("specular.ktx2")? {
            let path = dir.join("specular.ktx2");
            let skipped: Vec<usize> = k
                .value("envscope:skipped-levels")
                .unwrap_or("")
                .split(',')
                .filter_map(|s| s.trim().parse().ok())
                .collect();
            for (m, faces) in k.levels.into_iter().enumerate() {
                let faces: [HdrImage; 6] = faces
                    .try_into()
                    .map_err(|_| ErrorKind::Invalid("specular.ktx2 is not a cube map".into()))
                    .with_path(&path)?;
                specular.push(
                    (!skipped.contains(&m))
                        .then(|| resample::join_faces(&faces, Layout::CubeStrip))
                        .transpose()
                        .with_path(&path)?,
                );
            }
        }
        let irradiance = match read("irradiance.ktx2")? {
            Some(k) => {
                let path = dir.join("irradiance.ktx2");
                let faces: [HdrImage; 6] = k
                    .levels
                    .into_iter()
                    .next()
                    .unwrap_or_default()
                    .try_into()
                    .map_err(|_| ErrorKind::Invalid("irradiance.ktx2 is not a cube map".into()))
                    .with_path(&path)?;
                Some(resample::join_faces(&faces, Layout::CubeStrip).with_path(&path)?)
            }
            None => None,
        };
        let lut = match read("brdf_lut.ktx2")? {
            Some(k) => {
                let path = dir.join("brdf_lut.ktx2");
                let masking = match k.value("envscope:masking") {
                    Some("HeightCorrelated") => Masking::HeightCorrelated,
                    Some("Karis") => Masking::Karis,
                    _ => Masking::Separable,
                };
                let samples = k.value("envscope:samples").and_then(|s| s.parse().ok()).unwrap_or(0);
                let mut image = k
                    .levels
                    .into_iter()
                    .next()
                    .and_then(|l| l.into_iter().next())
                    .ok_or_else(|| ErrorKind::Invalid("empty LUT".into()))
                    .with_path(&path)?;
                if image.width() != image.height() {
                    return Err(ErrorKind::Invalid(format!(
                        "LUT is {}x{}, expected square",
                        image.width(),
                        image.height()
                    )))
                    .with_path(&path);
                }
                for p in image.pixels_mut() {
                    p[2] = p[0] + p[1];
                }
                Some(BrdfLut { size: image.width(), masking, samples, image, seconds: 0.0 })
            }
            None => None,
        };
        Ok(SplitSum { specular, irradiance, lut, source: dir.display().to_string() })
    }

    /// Mips a roughness reads: its two neighbours in the chain.
    fn levels_for(&self, roughness: f32) -> (usize, usize, f32) {
        let m = self.specular.len();
        if m <= 1 {
            return (0, 0, 0.0);
        }
        let pos = roughness.clamp(0.0, 1.0) * (m - 1) as f32;
        let lo = (pos.floor() as usize).min(m - 1);
        let hi = (lo + 1).min(m - 1);
        (lo, hi, pos - lo as f32)
    }

    /// Whether these products hold everything `bsdfs` need; the error names what is missing.
    pub fn covers(&self, bsdfs: &[Bsdf], owners: &[String]) -> Result<(), MissingProduct> {
        for (b, owner) in bsdfs.iter().zip(owners) {
            let owner = owner.clone();
            match *b {
                Bsdf::Diffuse { .. } if self.irradiance.is_none() => {
                    return Err(MissingProduct::Irradiance { owner });
                }
                Bsdf::Glossy { .. } | Bsdf::Mirror { .. } if self.lut.is_none() => {
                    return Err(MissingProduct::BrdfLut { owner });
                }
                Bsdf::Glossy { .. } | Bsdf::Mirror { .. } => {
                    let roughness = alpha_or_zero(b).sqrt();
                    let (lo, hi, t) = self.levels_for(roughness);
                    for m in [lo, hi] {
                        let needed = m == lo || t > 0.0;
                        if needed && self.specular.get(m).is_none_or(Option::is_none) {
                            return Err(MissingProduct::SpecularMip { owner, mip: m, roughness });
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Prefiltered radiance toward `r` at `roughness`.
    /// Mirror: `fn prefiltered` in shaders/split_sum.wgsl.
    pub fn specular(&self, r: Vec3, roughness: f32) -> Vec3 {
        let (lo, hi, t) = self.levels_for(roughness);
        let read = |m: usize| {
            self.specular
                .get(m)
                .and_then(Option::as_ref)
                .map_or(Vec3::ZERO, |s| Vec3::from(resample::sample_seamless_bilinear(s, Layout::CubeStrip, r)))
        };
        if t == 0.0 || lo == hi {
            read(lo)
        } else {
            read(lo).lerp(read(hi), t)
        }
    }

    /// Irradiance `E(n)`.
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        self.irradiance
            .as_ref()
            .map_or(Vec3::ZERO, |s| Vec3::from(resample::sample_seamless_bilinear(s, Layout::CubeStrip, n)))
    }

    /// LUT `(scale, bias)` at `(n.v, roughness)`.
    pub fn lut(&self, n_dot_v: f32, roughness: f32) -> (f32, f32) {
        self.lut.as_ref().map_or((1.0, 0.0), |l| {
            let t = l.lookup(n_dot_v, roughness);
            (t[0], t[1])
        })
    }
}

fn alpha_or_zero(b: &Bsdf) -> f32 {
    match *b {
        Bsdf::Glossy { alpha, .. } => alpha,
        _ => 0.0,
    }
}
