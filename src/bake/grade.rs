//! Grading a baked cube (envscope's or any other baker's) against the brute-force truth of its
//! source, the way an engine reads it: seamless bilinear lookups
//! ([`resample::sample_seamless_bilinear`]) at random directions, not texel centres.
//!
//! For level `m` with roughness `r` (GGX `alpha = r^2`) the truth at a direction `d` is the
//! prefiltered radiance `P(d)` of [`PrefilterSource::reference`] (a sum over every texel of the
//! sanitized source, or of a power-preserving reduction with texels at most 1/32 of the lobe,
//! split into sub-texels when the lobe is narrow); at roughness 0 (the mirror) it is the source
//! itself, read bilinearly. Errors are on luminance `Y`:
//! `rel_error = |Y_baked - Y_true| / Y_true`, `ratio = Y_baked / Y_true` (both with `Y` floored
//! at 1e-6 of the map's mean luminance so that black regions compare as equal), and a level's
//! `worst_ratio` is the ratio farthest from 1 in log terms (0.2 reads 5x too dark, 3.0 reads 3x
//! too bright). The same is reported at the source's brightest texel (the sun, where a bake
//! matters most). Directions are uniform on the sphere from a fixed seed, the same for every
//! level and every file, so two bakes of one map are graded at the same points.
//!
//! Irradiance is graded the same way against the exact convolution of
//! [`crate::bake::irradiance::ConvolutionSource`]; because bakers disagree on what they store
//! (irradiance `E` or `E / pi`; SH coefficients of radiance or of irradiance), the reading that
//! fits best is chosen and named in the grade.

use super::irradiance::ConvolutionSource;
use super::prefilter::PrefilterSource;
use super::sh::{basis, A_HAT, BAND};
use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Seed of the grading directions.
pub const GRADE_SEED: u64 = 0x0067_7261_6465;
/// Directions per level by default.
pub const DEFAULT_DIRECTIONS: usize = 256;

/// How each level's roughness is decided.
#[derive(Clone, Debug, PartialEq)]
pub enum RoughnessSource {
    /// Given per level.
    Given(Vec<f32>),
    /// From the file's `envscope:roughness-per-level` metadata.
    Metadata(Vec<f32>),
    /// `m / (levels - 1)`, the mapping most engines assume.
    Linear,
}

impl RoughnessSource {
    pub fn name(&self) -> &'static str {
        match self {
            RoughnessSource::Given(_) => "given",
            RoughnessSource::Metadata(_) => "file metadata",
            RoughnessSource::Linear => "linear m/(levels-1)",
        }
    }

    pub fn roughness(&self, m: usize, levels: usize) -> f32 {
        match self {
            RoughnessSource::Given(v) | RoughnessSource::Metadata(v) => v.get(m).copied().unwrap_or(1.0),
            RoughnessSource::Linear => super::prefilter::mip_roughness(m, levels),
        }
    }
}

/// The error at one direction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PointGrade {
    pub direction: [f32; 3],
    pub baked_luminance: f64,
    pub true_luminance: f64,
    pub rel_error: f64,
    pub ratio: f64,
}

/// One level's grade.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LevelGrade {
    pub level: usize,
    pub face_size: usize,
    pub roughness: f32,
    pub directions: usize,
    pub median_rel_error: f64,
    pub mean_rel_error: f64,
    /// Share of directions within 10% of the truth.
    pub within_10_percent: f64,
    pub worst_ratio: f64,
    pub worst_direction: [f32; 3],
    /// At the source's brightest texel.
    pub sun: Option<PointGrade>,
    /// Time of the truth and the lookups.
    pub seconds: f64,
}

/// Uniform directions on the sphere from [`GRADE_SEED`].
pub fn grade_directions(n: usize) -> Vec<Vec3> {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(GRADE_SEED);
    (0..n)
        .map(|_| {
            let u: f32 = rng.random();
            let v: f32 = rng.random();
            crate::sampling::warp::sample_uniform_sphere([u, v])
        })
        .collect()
}

/// What the grades compare: the source, its brightest direction and the luminance floor.
pub struct GradeSource {
    pub prefilter: PrefilterSource,
    pub brightest: Option<Vec3>,
    floor: f64,
    convolution: std::sync::OnceLock<ConvolutionSource>,
}

impl GradeSource {
    pub fn new(img: &HdrImage, layout: Layout) -> GradeSource {
        let stats = crate::stats::Statistics::of(img, layout);
        let floor = (stats.mean_luminance.max(0.0) as f64 * 1e-6).max(1e-30);
        GradeSource {
            prefilter: PrefilterSource::new(img, layout),
            brightest: stats.brightest.map(|b| Vec3::from(b.direction)),
            floor,
            convolution: std::sync::OnceLock::new(),
        }
    }

    fn point(&self, d: Vec3, baked: Rgb, truth: Rgb) -> PointGrade {
        let yb = (crate::luminance(baked) as f64).max(self.floor);
        let yt = (crate::luminance(truth) as f64).max(self.floor);
        let ratio = if yb.is_finite() { yb / yt } else { f64::INFINITY };
        PointGrade {
            direction: d.to_array(),
            baked_luminance: yb,
            true_luminance: yt,
            rel_error: (yb - yt).abs() / yt,
            ratio,
        }
    }

    fn convolution(&self) -> &ConvolutionSource {
        let (img, layout) = self.prefilter.source();
        self.convolution.get_or_init(|| ConvolutionSource::new(img, layout))
    }
}

fn summarize(
    level: usize,
    face_size: usize,
    roughness: f32,
    points: &[PointGrade],
    sun: Option<PointGrade>,
    t0: Instant,
) -> LevelGrade {
    let mut errs: Vec<f64> =
        points.iter().map(|p| if p.rel_error.is_nan() { f64::INFINITY } else { p.rel_error }).collect();
    errs.sort_by(f64::total_cmp);
    let median = if errs.is_empty() { 0.0 } else { errs[errs.len() / 2] };
    let worst = points.iter().max_by(|a, b| a.ratio.ln().abs().total_cmp(&b.ratio.ln().abs())).copied();
    LevelGrade {
        level,
        face_size,
        roughness,
        directions: points.len(),
        median_rel_error: median,
        mean_rel_error: errs.iter().sum::<f64>() / errs.len().max(1) as f64,
        within_10_percent: errs.iter().filter(|&&e| e <= 0.1).count() as f64 / errs.len().max(1) as f64,
        worst_ratio: worst.map_or(1.0, |p| p.ratio),
        worst_direction: worst.map_or([0.0, 1.0, 0.0], |p| p.direction),
        sun,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// Grade one specular level: `strip` is the level's six faces side by side (KTX2 order).
pub fn grade_level(src: &GradeSource, strip: &HdrImage, level: usize, roughness: f32, dirs: &[Vec3]) -> LevelGrade {
    let t0 = Instant::now();
    let alpha = roughness * roughness;
    let (img, layout) = src.prefilter.source();
    let set = (roughness > 0.0).then(|| src.prefilter.reference_texels(alpha));
    let truth = |d: Vec3| match &set {
        Some(s) => s.prefiltered(d, alpha),
        None => resample::sample_bilinear(img, layout, d),
    };
    let grade_at = |d: Vec3| src.point(d, resample::sample_seamless_bilinear(strip, Layout::CubeStrip, d), truth(d));
    let points: Vec<PointGrade> = dirs.par_iter().map(|&d| grade_at(d)).collect();
    let sun = src.brightest.map(grade_at);
    summarize(level, strip.height(), roughness, &points, sun, t0)
}

/// Grade every level of a baked specular chain (`levels[m]` a 6:1 strip).
pub fn grade_specular(
    src: &GradeSource,
    levels: &[HdrImage],
    roughness: &RoughnessSource,
    directions: usize,
) -> Vec<LevelGrade> {
    let dirs = grade_directions(directions);
    levels
        .iter()
        .enumerate()
        .map(|(m, strip)| grade_level(src, strip, m, roughness.roughness(m, levels.len()), &dirs))
        .collect()
}

/// A baked irradiance product to grade.
pub enum BakedIrradiance<'a> {
    /// A cube's level 0 as a 6:1 strip.
    Cube(&'a HdrImage),
    /// Nine RGB SH coefficients in envscope's basis order ([`crate::bake::sh`]).
    Sh(&'a [[f64; 3]; 9]),
}

/// An irradiance grade and the reading of the file it was made under.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IrradianceGrade {
    /// What the file was read as holding, e.g. `"irradiance E"`, `"E / pi"`,
    /// `"SH of radiance (times A_l)"`.
    pub reading: String,
    pub grade: LevelGrade,
}

/// Grade irradiance against the exact convolution, under the reading of the file (scale and,
/// for SH, radiance or irradiance coefficients and the Condon-Shortley sign) whose median
/// log-ratio to the truth is smallest.
pub fn grade_irradiance(src: &GradeSource, baked: &BakedIrradiance, directions: usize) -> IrradianceGrade {
    let t0 = Instant::now();
    let conv = src.convolution();
    let dirs = grade_directions(directions);
    let truth: Vec<Rgb> = dirs.par_iter().map(|&d| conv.irradiance(d)).collect();
    let sun_truth = src.brightest.map(|d| (d, conv.irradiance(d)));
    // (reading, evaluate at d)
    type Eval<'a> = Box<dyn Fn(Vec3) -> Rgb + Sync + 'a>;
    let mut readings: Vec<(String, Eval)> = Vec::new();
    let pi = std::f32::consts::PI;
    match baked {
        BakedIrradiance::Cube(strip) => {
            let strip = *strip;
            readings.push((
                "irradiance E".into(),
                Box::new(move |d| resample::sample_seamless_bilinear(strip, Layout::CubeStrip, d)),
            ));
            readings.push((
                "E / pi (radiance units)".into(),
                Box::new(move |d| resample::sample_seamless_bilinear(strip, Layout::CubeStrip, d).map(|v| v * pi)),
            ));
        }
        BakedIrradiance::Sh(c) => {
            for radiance in [false, true] {
                for scale_pi in [false, true] {
                    for condon_shortley in [false, true] {
                        let mut coef = **c;
                        for (i, ch) in coef.iter_mut().enumerate() {
                            let mut f = if radiance { A_HAT[BAND[i]] } else { 1.0 };
                            if scale_pi {
                                f *= std::f64::consts::PI;
                            }
                            // Odd m (indices 1, 3, 5, 7) negated under the Condon-Shortley phase.
                            if condon_shortley && matches!(i, 1 | 3 | 5 | 7) {
                                f = -f;
                            }
                            ch.iter_mut().for_each(|v| *v *= f);
                        }
                        let name = format!(
                            "SH of {}{}{}",
                            if radiance { "radiance (times A_l)" } else { "irradiance" },
                            if scale_pi { ", in E / pi" } else { "" },
                            if condon_shortley { ", Condon-Shortley sign" } else { "" }
                        );
                        readings.push((
                            name,
                            Box::new(move |d| {
                                let y = basis(d);
                                [0, 1, 2].map(|k| (0..9).map(|i| coef[i][k] * y[i]).sum::<f64>() as f32)
                            }),
                        ));
                    }
                }
            }
        }
    }
    let size = match baked {
        BakedIrradiance::Cube(s) => s.height(),
        BakedIrradiance::Sh(_) => 0,
    };
    let mut best: Option<(f64, IrradianceGrade)> = None;
    for (name, eval) in &readings {
        let points: Vec<PointGrade> = dirs.par_iter().zip(&truth).map(|(&d, t)| src.point(d, eval(d), *t)).collect();
        let mut logs: Vec<f64> = points.iter().map(|p| p.ratio.ln().abs()).collect();
        logs.sort_by(f64::total_cmp);
        let median_log = logs.get(logs.len() / 2).copied().unwrap_or(0.0);
        let sun = sun_truth.map(|(d, t)| src.point(d, eval(d), t));
        let grade = summarize(0, size, 1.0, &points, sun, t0);
        if best.as_ref().is_none_or(|(b, _)| median_log < *b) {
            best = Some((median_log, IrradianceGrade { reading: name.clone(), grade }));
        }
    }
    best.expect("at least one reading").1
}

/// Read SH coefficients from a JSON file's text: envscope's `sh9.json`
/// (`irradiance_coefficients`), a glTF `EXT_lights_image_based` light
/// (`irradianceCoefficients`), or forge-ibl-bake's `ibl_sh9.json` (`sh9_coefficients`).
pub fn parse_sh_json(text: &str) -> Result<[[f64; 3]; 9], String> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let find = |v: &serde_json::Value| -> Option<serde_json::Value> {
        for key in ["irradiance_coefficients", "irradianceCoefficients", "sh9_coefficients"] {
            if let Some(c) = v.get(key) {
                return Some(c.clone());
            }
        }
        None
    };
    let c = find(&v)
        .or_else(|| v.pointer("/extensions/EXT_lights_image_based/lights/0").and_then(find))
        .ok_or("no irradiance_coefficients, irradianceCoefficients or sh9_coefficients key")?;
    let rows = c.as_array().filter(|r| r.len() == 9).ok_or("the coefficients are not 9 rows")?;
    let mut out = [[0.0; 3]; 9];
    for (i, row) in rows.iter().enumerate() {
        let r = row.as_array().filter(|r| r.len() == 3).ok_or(format!("coefficient {i} is not 3 numbers"))?;
        for k in 0..3 {
            out[i][k] =
                r[k].as_f64().filter(|x| x.is_finite()).ok_or(format!("coefficient {i} is not 3 finite numbers"))?;
        }
    }
    Ok(out)
}

/// A whole baked chain's grade.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BakeGrade {
    /// The texture graded, in words (`"KTX2 cube, RGBA16F, 9 levels, 256 px faces"`).
    pub texture: String,
    /// Where the roughness of each level came from.
    pub roughness_from: &'static str,
    pub levels: Vec<LevelGrade>,
    pub seconds: f64,
}

/// The roughness source for a texture: `given` wins, then a forced linear mapping, then the
/// file's metadata, then the linear mapping.
pub fn roughness_for(
    tex: &crate::io::texture::Texture,
    given: Option<Vec<f32>>,
    force_linear: bool,
) -> Result<RoughnessSource, String> {
    if let Some(v) = given {
        if v.len() != tex.levels.len() {
            return Err(format!("{} roughness values given for {} levels", v.len(), tex.levels.len()));
        }
        if let Some(bad) = v.iter().find(|r| !(0.0..=1.0).contains(*r)) {
            return Err(format!("roughness {bad} is outside 0..1"));
        }
        return Ok(RoughnessSource::Given(v));
    }
    if force_linear {
        return Ok(RoughnessSource::Linear);
    }
    Ok(tex.roughness_per_level().map_or(RoughnessSource::Linear, RoughnessSource::Metadata))
}

/// Grade every level of a cube texture at `dirs`; `before_level(m)` runs before level `m` (to
/// report progress, or to stop with its error).
pub fn grade_texture(
    src: &GradeSource,
    tex: &crate::io::texture::Texture,
    roughness: &RoughnessSource,
    dirs: &[Vec3],
    before_level: &mut dyn FnMut(usize) -> Result<(), crate::ErrorKind>,
) -> Result<BakeGrade, crate::ErrorKind> {
    if !tex.is_cube() {
        return Err(crate::ErrorKind::Invalid(format!(
            "a baked specular chain is a cube; this is a {}",
            tex.describe()
        )));
    }
    let t0 = Instant::now();
    let mut levels = Vec::with_capacity(tex.levels.len());
    for m in 0..tex.levels.len() {
        before_level(m)?;
        levels.push(grade_level(src, &tex.level_image(m), m, roughness.roughness(m, tex.levels.len()), dirs));
    }
    Ok(BakeGrade {
        texture: tex.describe(),
        roughness_from: roughness.name(),
        levels,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
