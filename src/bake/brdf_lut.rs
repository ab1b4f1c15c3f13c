//! The split-sum BRDF integration LUT (Karis 2013): for GGX with Schlick Fresnel,
//! `integral f(l, v) cos(theta_l) dl = F0 * scale + bias`.
//!
//! Layout: `N x N` texels; texel `(i, j)` is centred at `NdotV = (i + 0.5) / N` and
//! `roughness = (j + 0.5) / N`, row `j = 0` at roughness near 0 (top of the image). Channels:
//! `scale`, `bias`, and the directional albedo for `F0 = 1` (`scale + bias`, the energy the
//! single-scattering lobe keeps, from which multiple-scattering compensation is derived).
//! Integration is quasi-Monte Carlo (Hammersley) over GGX visible-normal samples (Heitz 2018):
//! the estimator's weight is then `G2(l, v) / G1(v)`, bounded by 1, so grazing angles need no
//! more samples than head-on ones. The masking-shadowing variant is chosen by [`Masking`];
//! `alpha` below [`warp::MIN_ALPHA`] is the mirror, integrated analytically.
//!
//! The table depends only on its size, sample count and masking, never on the map, so a bake
//! takes it from [`BrdfLut::stored`]: the default table ships in `assets/` (a test checks it
//! against a fresh bake, bit for bit), other parameter sets are baked once and kept in the
//! user's cache folder ([`cache_dir`]), each with the error measured when it was made.

use crate::brdf::ggx::{self, schlick_weight, Masking};
use crate::image::HdrImage;
use crate::sampling::warp;
use glam::Vec3;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// The default table (128 x 128, 1024 samples, separable masking) in [`BrdfLut::to_bytes`]'s
/// format, with its error against 16x the samples.
const SHIPPED: &[u8] = include_bytes!("../../assets/brdf_lut_128_1024_separable.bin");
/// The shipped table's parameters.
pub const SHIPPED_PARAMS: (usize, u32, Masking) = (128, 1024, Masking::Separable);
/// First bytes of a stored table (the format's version is the last digit).
const MAGIC: &[u8; 8] = b"ESLUTv1\0";

/// Where a table came from.
#[derive(Clone, Debug, PartialEq)]
pub enum LutOrigin {
    /// The table shipped with envscope.
    Shipped,
    /// The user's cache folder.
    Cached(PathBuf),
    /// Baked now (and stored in the cache where it could be written).
    Baked,
}

/// The user's cache folder for envscope: `ENVSCOPE_CACHE_DIR` if set, else
/// `$XDG_CACHE_HOME/envscope`, `~/.cache/envscope` (Linux), `~/Library/Caches/envscope`
/// (macOS), `%LOCALAPPDATA%\envscope` (Windows).
pub fn cache_dir() -> Option<PathBuf> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(d) = var("ENVSCOPE_CACHE_DIR") {
        return Some(d);
    }
    if cfg!(windows) {
        return var("LOCALAPPDATA").map(|d| d.join("envscope"));
    }
    if cfg!(target_os = "macos") {
        return var("HOME").map(|h| h.join("Library/Caches/envscope"));
    }
    var("XDG_CACHE_HOME").or_else(|| var("HOME").map(|h| h.join(".cache"))).map(|d| d.join("envscope"))
}

/// `(scale, bias)` at one `NdotV` and roughness with `samples` Hammersley points.
/// Mirror: `fn lut_integrate` in shaders/bake.wgsl.
pub fn integrate(n_dot_v: f32, roughness: f32, masking: Masking, samples: u32) -> (f32, f32) {
    let nov = n_dot_v.clamp(1e-4, 1.0);
    let alpha = roughness.clamp(0.0, 1.0).powi(2);
    if alpha < warp::MIN_ALPHA {
        // A mirror: h = n, l = reflect(v), G = 1, so G_vis = 1.
        let fc = schlick_weight(nov);
        return (1.0 - fc, fc);
    }
    let v = Vec3::new((1.0 - nov * nov).max(0.0).sqrt(), 0.0, nov);
    let g1_v = ggx::g1(v, alpha);
    if g1_v <= 0.0 {
        return (0.0, 0.0);
    }
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for i in 0..samples {
        let h = warp::sample_ggx_vndf(v, alpha, crate::sampling::qmc::hammersley(i, samples));
        let l = warp::reflect(v, h);
        if l.z <= 0.0 {
            continue;
        }
        // f cos / pdf with pdf = G1(v) D (v.h) / (v.z 4 (v.h)): D and the Jacobian cancel.
        let weight = (masking.g2(l, v, alpha) / g1_v) as f64;
        let fc = schlick_weight(v.dot(h).max(0.0)) as f64;
        a += (1.0 - fc) * weight;
        b += fc * weight;
    }
    ((a / samples as f64) as f32, (b / samples as f64) as f32)
}

/// A baked LUT.
#[derive(Clone, Debug)]
pub struct BrdfLut {
    pub size: usize,
    pub masking: Masking,
    pub samples: u32,
    /// `(scale, bias, albedo)` per texel as an image (R, G, B), row 0 at roughness near 0.
    pub image: HdrImage,
    pub seconds: f64,
}

impl BrdfLut {
    pub fn bake(size: usize, masking: Masking, samples: u32) -> BrdfLut {
        let t0 = Instant::now();
        let size = size.max(1);
        let mut image = HdrImage::new(size, size);
        image.pixels_mut().par_chunks_mut(size).enumerate().for_each(|(j, row)| {
            let roughness = (j as f32 + 0.5) / size as f32;
            for (i, p) in row.iter_mut().enumerate() {
                let nov = (i as f32 + 0.5) / size as f32;
                let (s, b) = integrate(nov, roughness, masking, samples);
                *p = [s, b, s + b];
            }
        });
        BrdfLut { size, masking, samples, image, seconds: t0.elapsed().as_secs_f64() }
    }

    /// The table for these parameters with its error against 16x the samples
    /// ([`Self::error_vs_16x_samples`]): the shipped one, else the cached one, else baked now
    /// and cached. `seconds` is the time it took to get it.
    pub fn stored(size: usize, masking: Masking, samples: u32) -> (BrdfLut, f64, LutOrigin) {
        Self::stored_in(cache_dir().as_deref(), size, masking, samples)
    }

    /// [`Self::stored`] with the cache in `cache` (None: no cache).
    pub fn stored_in(
        cache: Option<&std::path::Path>,
        size: usize,
        masking: Masking,
        samples: u32,
    ) -> (BrdfLut, f64, LutOrigin) {
        Self::stored_with(cache, size, masking, samples, &super::device::Cpu).expect("the CPU does every pass")
    }

    /// [`Self::stored_in`], a table that must be baked integrated on `device`.
    pub fn stored_with(
        cache: Option<&std::path::Path>,
        size: usize,
        masking: Masking,
        samples: u32,
        device: &dyn super::device::BakeDevice,
    ) -> Result<(BrdfLut, f64, LutOrigin), super::device::DeviceError> {
        let t0 = Instant::now();
        let size = size.max(1);
        let done = |mut lut: BrdfLut, error: f64, origin: LutOrigin| {
            lut.seconds = t0.elapsed().as_secs_f64();
            Ok((lut, error, origin))
        };
        if (size, samples, masking) == SHIPPED_PARAMS {
            if let Some((lut, error)) = BrdfLut::from_bytes(SHIPPED) {
                return done(lut, error, LutOrigin::Shipped);
            }
        }
        let path = cache.map(|d| d.join(format!("brdf_lut_{size}_{samples}_{masking:?}.bin")));
        if let Some(p) = &path {
            let cached = std::fs::read(p).ok().and_then(|b| BrdfLut::from_bytes(&b));
            if let Some((lut, error)) =
                cached.filter(|(l, _)| (l.size, l.samples, l.masking) == (size, samples, masking))
            {
                return done(lut, error, LutOrigin::Cached(p.clone()));
            }
        }
        let image = device.lut(size, masking, samples)?;
        let lut = BrdfLut { size, masking, samples, image, seconds: 0.0 };
        let error = lut.error_vs_16x_samples();
        if let Some(p) = &path {
            // A cache that cannot be written only costs the next bake the time of this one.
            let _ = p.parent().map(std::fs::create_dir_all);
            let _ = crate::io::write_atomic(p, &lut.to_bytes(error));
        }
        done(lut, error, LutOrigin::Baked)
    }

    /// The largest absolute error of `scale` or `bias` over an 8 x 8 grid of texels against
    /// 16x the samples.
    pub fn error_vs_16x_samples(&self) -> f64 {
        let n = self.size;
        let step = (n / 8).max(1);
        let cells: Vec<(usize, usize)> =
            (0..n).step_by(step).flat_map(|j| (0..n).step_by(step).map(move |i| (i, j))).collect();
        cells
            .par_iter()
            .map(|&(i, j)| {
                let at = |k: usize| (k as f32 + 0.5) / n as f32;
                let (s, b) = integrate(at(i), at(j), self.masking, self.samples.saturating_mul(16));
                let t = self.texel(i, j);
                ((t[0] - s).abs()).max((t[1] - b).abs()) as f64
            })
            .reduce(|| 0.0, f64::max)
    }

    /// The table and its error as bytes: [`MAGIC`], size, samples, masking (u32 each), the
    /// error (f64), then `size^2` texels of three f32, all little-endian.
    pub fn to_bytes(&self, error: f64) -> Vec<u8> {
        let masking = Masking::ALL.iter().position(|m| *m == self.masking).expect("listed") as u32;
        let mut out = MAGIC.to_vec();
        for v in [self.size as u32, self.samples, masking] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&error.to_le_bytes());
        for p in self.image.pixels() {
            for c in p {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out
    }

    /// The inverse of [`Self::to_bytes`]; None for anything else (another version, a truncated
    /// or oversized file, non-finite texels).
    pub fn from_bytes(bytes: &[u8]) -> Option<(BrdfLut, f64)> {
        let rest = bytes.strip_prefix(MAGIC)?;
        let u32_at = |i: usize| rest.get(i * 4..i * 4 + 4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")));
        let (size, samples, masking) = (u32_at(0)? as usize, u32_at(1)?, *Masking::ALL.get(u32_at(2)? as usize)?);
        let error = f64::from_le_bytes(rest.get(12..20)?.try_into().ok()?);
        let texels = rest.get(20..)?;
        if size == 0 || size > 4096 || texels.len() != size * size * 12 || !error.is_finite() {
            return None;
        }
        let mut image = HdrImage::new(size, size);
        for (p, b) in image.pixels_mut().iter_mut().zip(texels.chunks_exact(12)) {
            *p = [0, 1, 2].map(|k| f32::from_le_bytes(b[k * 4..k * 4 + 4].try_into().expect("4 bytes")));
            if p.iter().any(|v| !v.is_finite()) {
                return None;
            }
        }
        Some((BrdfLut { size, masking, samples, image, seconds: 0.0 }, error))
    }

    /// `(scale, bias, albedo)` at texel `(i, j)`.
    pub fn texel(&self, i: usize, j: usize) -> [f32; 3] {
        self.image.get(i, j)
    }

    /// Bilinear lookup at `(NdotV, roughness)`, clamped to the texel centres at the borders.
    /// Mirror: `fn lut_lookup` in shaders/split_sum.wgsl.
    pub fn lookup(&self, n_dot_v: f32, roughness: f32) -> [f32; 3] {
        let n = self.size as f32;
        let x = (n_dot_v.clamp(0.0, 1.0) * n - 0.5).clamp(0.0, n - 1.0);
        let y = (roughness.clamp(0.0, 1.0) * n - 0.5).clamp(0.0, n - 1.0);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.size - 1), (y0 + 1).min(self.size - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let lerp = |a: [f32; 3], b: [f32; 3], t: f32| [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t);
        lerp(lerp(self.texel(x0, y0), self.texel(x1, y0), fx), lerp(self.texel(x0, y1), self.texel(x1, y1), fx), fy)
    }

    /// File metadata describing the axes, for EXR/KTX2 key-value attributes.
    pub fn metadata(&self) -> Vec<(String, String)> {
        vec![
            ("envscope:product".into(), "brdf-lut".into()),
            (
                "envscope:axes".into(),
                format!(
                    "texel (i, j) centre: NdotV = (i + 0.5) / {n}, roughness = (j + 0.5) / {n}; \
                     row j = 0 at roughness near 0",
                    n = self.size
                ),
            ),
            (
                "envscope:channels".into(),
                "R = scale, G = bias (F = F0 * scale + bias, Schlick), B = directional albedo for F0 = 1".into(),
            ),
            ("envscope:masking".into(), format!("{:?}", self.masking)),
            ("envscope:samples".into(), self.samples.to_string()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped table is what a fresh bake gives, bit for bit. After a change to the
    /// integrator, `UPDATE_ASSETS=1 cargo test --lib shipped_table` writes the new table.
    #[test]
    fn shipped_table_is_a_fresh_bake() {
        let (size, samples, masking) = SHIPPED_PARAMS;
        let fresh = BrdfLut::bake(size, masking, samples);
        if std::env::var_os("UPDATE_ASSETS").is_some() {
            let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/brdf_lut_128_1024_separable.bin");
            std::fs::write(path, fresh.to_bytes(fresh.error_vs_16x_samples())).unwrap();
            return;
        }
        let (shipped, error) = BrdfLut::from_bytes(SHIPPED).expect("the shipped table parses");
        assert_eq!((shipped.size, shipped.samples, shipped.masking), SHIPPED_PARAMS);
        assert!(
            shipped.image == fresh.image,
            "assets/brdf_lut_128_1024_separable.bin is stale: rerun with UPDATE_ASSETS=1"
        );
        assert!(error > 0.0 && error < 2e-3, "stored error {error}");
        let (stored, stored_error, origin) = BrdfLut::stored_in(None, size, masking, samples);
        assert_eq!((origin, stored_error), (LutOrigin::Shipped, error));
        assert!(stored.image == fresh.image);
    }

    #[test]
    fn other_tables_are_baked_once_then_read_from_the_cache() {
        let dir = tempfile::tempdir().unwrap();
        let (baked, error, origin) = BrdfLut::stored_in(Some(dir.path()), 8, Masking::Karis, 64);
        assert_eq!(origin, LutOrigin::Baked);
        assert_eq!(error, baked.error_vs_16x_samples());
        let (cached, cached_error, origin) = BrdfLut::stored_in(Some(dir.path()), 8, Masking::Karis, 64);
        assert!(matches!(origin, LutOrigin::Cached(_)), "{origin:?}");
        assert!(cached.image == baked.image && cached_error == error);
        // A damaged cache file is baked again, not trusted.
        let file = dir.path().join("brdf_lut_8_64_Karis.bin");
        let bytes = std::fs::read(&file).unwrap();
        std::fs::write(&file, &bytes[..bytes.len() - 5]).unwrap();
        assert_eq!(BrdfLut::stored_in(Some(dir.path()), 8, Masking::Karis, 64).2, LutOrigin::Baked);
        // Another parameter set gets its own file.
        assert_eq!(BrdfLut::stored_in(Some(dir.path()), 8, Masking::Karis, 32).2, LutOrigin::Baked);
    }

    #[test]
    fn stored_bytes_round_trip_and_reject_damage() {
        let lut = BrdfLut::bake(4, Masking::HeightCorrelated, 16);
        let bytes = lut.to_bytes(1e-3);
        let (back, error) = BrdfLut::from_bytes(&bytes).unwrap();
        assert!(back.image == lut.image && error == 1e-3 && back.masking == lut.masking && back.samples == 16);
        assert!(BrdfLut::from_bytes(&bytes[..bytes.len() - 1]).is_none());
        assert!(BrdfLut::from_bytes(b"ESLUTv2\0").is_none());
        let mut nan = bytes.clone();
        let at = nan.len() - 4;
        nan[at..].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(BrdfLut::from_bytes(&nan).is_none());
    }
}
