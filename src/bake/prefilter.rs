//! GGX-prefiltered radiance (the split sum's first factor, Karis 2013 with `n = v = r`) and its
//! brute-force reference.
//!
//! For a normal `n` and width `alpha` the prefiltered value is
//! `P(n) = integral L(l) (n.l)+ D(h) dl / integral (n.l)+ D(h) dl` with `h = normalize(n + l)`:
//! Karis's estimator `sum L(l_k) (n.l_k) / sum (n.l_k)` over GGX NDF samples converges to it.
//!
//! The estimator here combines two strategies with the balance heuristic (multiple importance
//! sampling): GGX lobe samples (`pdf = D(h) / 4` for `v = n`) and environment samples drawn in
//! proportion to the map's luminance ([`crate::sampling::EnvSampler`]). The lobe strategy covers
//! smooth skies, the environment strategy finds a sun anywhere in GGX's long tail, so a sun of
//! 30000 gives no fireflies at 64 samples a strategy. Points are a Hammersley set with a
//! per-texel Cranley-Patterson rotation (deterministic, decorrelated between texels). The
//! denominator is the lobe's own normalisation `W(alpha) = E[(n.l)+]`, computed once per
//! roughness. Radiance is read from the sanitized source as the piecewise-constant function the
//! environment pdf describes, so the estimator is unbiased with respect to
//! [`reference()`], which sums over every source texel with its exact solid angle.
//!
//! Mip `m` of `M` has roughness `m / (M - 1)` and `alpha = roughness^2`; mip 0 is the mirror,
//! the source resampled to the cube ([`crate::mapping::resample`]). Cube mips are stored as
//! 6:1 strips in KTX2 face order.

use super::texels::{d_of_cos, TexelSet};
use crate::brdf::ggx;
use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use crate::sampling::qmc::hammersley;
use crate::sampling::{warp, Backend, EnvSampler, Strategy};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

/// Roughness of mip `m` in a chain of `mips` levels.
pub fn mip_roughness(m: usize, mips: usize) -> f32 {
    if mips <= 1 {
        0.0
    } else {
        m as f32 / (mips - 1) as f32
    }
}

/// Levels of a full chain from a `size` face down to 1x1: `floor(log2(size)) + 1`.
pub fn full_chain_length(size: usize) -> usize {
    (usize::BITS - size.max(1).leading_zeros()) as usize
}

/// `W(alpha) = integral (n.l)+ D(h) / 4 dl`, the expected `(n.l)+` of a lobe sample.
pub fn lobe_normalization(alpha: f32) -> f64 {
    let n = 4096u32;
    let mut sum = 0.0f64;
    for k in 0..n {
        let h = warp::sample_ggx_ndf(alpha, hammersley(k, n));
        sum += (2.0 * h.z * h.z - 1.0).max(0.0) as f64;
    }
    sum / n as f64
}

/// The sanitized source and its environment sampler, shared by all mips.
pub struct PrefilterSource {
    image: HdrImage,
    layout: Layout,
    env: EnvSampler,
    /// The colour of a constant map, whose every mip is that colour (no filtering needed).
    constant: Option<Rgb>,
    /// Power-preserving halvings of `image` (level 0 is `image` itself) down to
    /// [`REDUCED_SOURCE_MIN_TEXELS`].
    pyramid: Vec<HdrImage>,
}

impl PrefilterSource {
    pub fn new(img: &HdrImage, layout: Layout) -> PrefilterSource {
        let image = img.sanitized().0;
        let env = EnvSampler::build(&image, layout, Strategy::Env, Backend::Cdf);
        let first = image.pixels()[0];
        let constant = image.pixels().iter().all(|p| *p == first).then_some(first);
        let mut pyramid = vec![image.clone()];
        loop {
            let last = pyramid.last().expect("level 0");
            let (w, h) = (last.width(), last.height());
            if w * h / 4 < REDUCED_SOURCE_MIN_TEXELS
                || w % 2 != 0
                || h % 2 != 0
                || layout.validate(w / 2, h / 2).is_err()
            {
                break;
            }
            let next = resample::halve(last, layout);
            pyramid.push(next);
        }
        PrefilterSource { image, layout, env, constant, pyramid }
    }

    /// Index of the coarsest pyramid level whose texels are at most `fraction` of the lobe's
    /// angular width (0, the source, if none is fine enough).
    fn level_index(&self, alpha: f32, fraction: f64) -> usize {
        let lobe_angle = 2.0 * (alpha.max(warp::MIN_ALPHA) as f64).atan();
        (0..self.pyramid.len())
            .rev()
            .find(|&i| {
                let img = &self.pyramid[i];
                (4.0 * std::f64::consts::PI / (img.width() * img.height()) as f64).sqrt() <= lobe_angle * fraction
            })
            .unwrap_or(0)
    }

    /// The source the exact convolution of rough mips uses: texels at most 1/8 of the lobe.
    pub fn reduced_for(&self, alpha: f32) -> &HdrImage {
        &self.pyramid[self.level_index(alpha, 1.0 / 8.0)]
    }

    #[inline]
    fn radiance(&self, d: Vec3) -> Rgb {
        resample::sample_nearest(&self.image, self.layout, d)
    }

    /// The MIS estimate of `P(n)` with `samples` points per strategy, `rotation` the
    /// Cranley-Patterson offset and `norm = lobe_normalization(alpha)`.
    pub fn estimate(&self, n: Vec3, alpha: f32, samples: u32, rotation: [f32; 2], norm: f64) -> Rgb {
        let (t, b) = warp::frame(n);
        let mut acc = [0.0f64; 3];
        let alpha = alpha.max(warp::MIN_ALPHA);
        for k in 0..samples {
            let p = hammersley(k, samples);
            let u = [(p[0] + rotation[0]).fract(), (p[1] + rotation[1]).fract()];
            // Lobe strategy.
            let h = warp::sample_ggx_ndf(alpha, u);
            let l_local = Vec3::new(2.0 * h.z * h.x, 2.0 * h.z * h.y, 2.0 * h.z * h.z - 1.0);
            if l_local.z > 0.0 {
                let l = (t * l_local.x + b * l_local.y + n * l_local.z).normalize();
                let p_lobe = ggx::d(h, alpha) as f64 / 4.0;
                let p_env = self.env.pdf(l) as f64;
                let w = l_local.z as f64 * p_lobe / (p_lobe + p_env);
                let c = self.radiance(l);
                for ch in 0..3 {
                    acc[ch] += c[ch] as f64 * w;
                }
            }
            // Environment strategy, with a second rotation so the two sets differ.
            let s = self.env.sample([((u[0] + 0.5).fract()) as f64, ((u[1] + 0.25).fract()) as f64]);
            let cos = n.dot(s.direction);
            if cos > 0.0 && s.pdf > 0.0 {
                let h = (n + s.direction).normalize();
                let h_local = Vec3::new(h.dot(t), h.dot(b), h.dot(n));
                let p_lobe = ggx::d(h_local, alpha) as f64 / 4.0;
                let w = cos as f64 * p_lobe / (p_lobe + s.pdf as f64);
                let c = self.radiance(s.direction);
                for ch in 0..3 {
                    acc[ch] += c[ch] as f64 * w;
                }
            }
        }
        let scale = 1.0 / (samples as f64 * norm.max(1e-30));
        acc.map(|v| (v * scale) as f32)
    }

    /// Brute-force `P(n)` (see [`reference()`]) over the source, or over a power-preserving
    /// halving of it whose texels are at most 1/32 of the lobe's width and at least one level
    /// finer than what the exact mips use, so that the report checks the reduction too while
    /// staying affordable on 4K maps.
    pub fn reference(&self, n: Vec3, alpha: f32) -> Rgb {
        reference(self.reference_image(alpha), self.layout, n, alpha)
    }

    fn reference_image(&self, alpha: f32) -> &HdrImage {
        let bake_level = self.level_index(alpha, 1.0 / 8.0);
        let level = self.level_index(alpha, 1.0 / 32.0).min(bake_level.saturating_sub(1));
        &self.pyramid[level]
    }

    /// The texels [`Self::reference`] sums over for `alpha` (the chosen pyramid level split
    /// into its `k x k` sub-texels), gathered once so that many directions can be evaluated
    /// with [`TexelSet::prefiltered`] without recomputing each texel's direction and solid
    /// angle: `set.prefiltered(n, alpha)` equals `self.reference(n, alpha)` up to rounding.
    pub fn reference_texels(&self, alpha: f32) -> TexelSet {
        let img = self.reference_image(alpha);
        let k = subtexels(img, alpha);
        if k == 1 {
            return TexelSet::new(img, self.layout);
        }
        let fine = HdrImage::from_fn(img.width() * k, img.height() * k, |x, y| img.get(x / k, y / k));
        TexelSet::new(&fine, self.layout)
    }

    /// The sanitized source and its layout.
    pub fn source(&self) -> (&HdrImage, Layout) {
        (&self.image, self.layout)
    }
}

/// Brute-force prefiltered radiance over every texel of `img` (already sanitized), each texel
/// split into `k x k` sub-texels with exact solid angles when the lobe is narrow compared with
/// a texel (`k ~ 8 x texel angle / lobe angle`, at most 16), so `D` is integrated across the
/// texel instead of read at its centre.
pub fn reference(img: &HdrImage, layout: Layout, n: Vec3, alpha: f32) -> Rgb {
    let (w, h) = (img.width(), img.height());
    let alpha = alpha.max(warp::MIN_ALPHA);
    let k = subtexels(img, alpha);
    let (fw, fh) = (w * k, h * k);
    let (num, den) = (0..fh)
        .into_par_iter()
        .map(|fy| {
            let mut num = [0.0f64; 3];
            let mut den = 0.0f64;
            for fx in 0..fw {
                let omega = layout.texel_solid_angle(fw, fh, fx, fy);
                let Some(l) = layout.texel_dir(fw, fh, fx, fy) else { continue };
                let cos = n.dot(l);
                if cos <= 0.0 || omega <= 0.0 {
                    continue;
                }
                let wgt = cos as f64 * d_of_cos(cos, alpha) * omega;
                let c = img.get(fx / k, fy / k);
                for ch in 0..3 {
                    num[ch] += c[ch] as f64 * wgt;
                }
                den += wgt;
            }
            (num, den)
        })
        .reduce(|| ([0.0; 3], 0.0), |a, b| ([a.0[0] + b.0[0], a.0[1] + b.0[1], a.0[2] + b.0[2]], a.1 + b.1));
    if den > 0.0 {
        num.map(|v| (v / den) as f32)
    } else {
        [0.0; 3]
    }
}

/// Sub-texels per axis [`reference()`] splits each texel of `img` into for `alpha`.
fn subtexels(img: &HdrImage, alpha: f32) -> usize {
    let alpha = alpha.max(warp::MIN_ALPHA);
    let texel_angle = (4.0 * std::f64::consts::PI / (img.width() * img.height()) as f64).sqrt();
    let lobe_angle = 2.0 * (alpha as f64).atan();
    ((8.0 * texel_angle / lobe_angle).ceil() as usize).clamp(1, 16)
}

/// Mips with faces at most this big and roughness at least [`EXACT_MIN_ROUGHNESS`] are baked
/// by exact convolution over a reduced source instead of sampling.
pub const EXACT_MAX_FACE: usize = 32;
pub const EXACT_MIN_ROUGHNESS: f32 = 0.3;
/// The reduced source for exact convolution keeps at least this many texels (128 x 64).
pub const REDUCED_SOURCE_MIN_TEXELS: usize = 128 * 64;

/// Whether mip `level` with faces of `size` and `roughness` is baked by exact convolution
/// rather than sampled (mip 0 is the resampled source either way).
pub fn baked_exactly(level: usize, size: usize, roughness: f32) -> bool {
    level > 0 && size <= EXACT_MAX_FACE && roughness >= EXACT_MIN_ROUGHNESS
}

/// One baked mip.
#[derive(Clone, Debug)]
pub struct Mip {
    pub level: usize,
    pub roughness: f32,
    pub size: usize,
    /// Six faces side by side (KTX2 order), `6 size x size`.
    pub strip: HdrImage,
    pub seconds: f64,
}

/// Cranley-Patterson rotation for texel `i` (a hash, so neighbouring texels decorrelate).
#[inline]
fn rotation(i: usize) -> [f32; 2] {
    let mut x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    [((x >> 40) as f32) / (1u64 << 24) as f32, (((x >> 16) & 0xFF_FFFF) as f32) / (1u64 << 24) as f32]
}

/// Bake mip `level` of a `mips`-level chain with face edge `size >> level`.
pub fn bake_mip(src: &PrefilterSource, size: usize, level: usize, mips: usize, samples: u32) -> Mip {
    let t0 = Instant::now();
    let face = (size >> level).max(1);
    let roughness = mip_roughness(level, mips);
    let (w, h) = Layout::CubeStrip.dims_for_size(face);
    let strip = if let Some(c) = src.constant {
        // Every filter of a constant map is that constant: nothing to compute.
        HdrImage::filled(w, h, c)
    } else if level == 0 {
        resample::resample(&src.image, src.layout, Layout::CubeStrip, w, h, None).expect("valid layouts")
    } else if baked_exactly(level, face, roughness) {
        // Small, rough mips: the exact sum over a source reduced to suit the lobe is cheaper
        // than sampling and has no noise.
        let alpha = roughness * roughness;
        let set = TexelSet::new(src.reduced_for(alpha), src.layout);
        HdrImage::from_fn(w, h, |x, y| {
            let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
            set.prefiltered(n, alpha)
        })
    } else {
        let alpha = roughness * roughness;
        let norm = lobe_normalization(alpha);
        HdrImage::from_fn(w, h, |x, y| {
            let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
            src.estimate(n, alpha, samples, rotation(y * w + x), norm)
        })
    };
    Mip { level, roughness, size: face, strip, seconds: t0.elapsed().as_secs_f64() }
}

/// Error of one mip against the brute-force reference at fixed directions.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MipError {
    pub level: usize,
    pub roughness: f32,
    pub samples: u32,
    pub mean_relative_luminance_error: f64,
    pub max_relative_luminance_error: f64,
    pub directions: usize,
    /// Time of the reference evaluation (not part of the bake).
    pub reference_seconds: f64,
}

/// The fixed directions the error reports use: a 64-point Fibonacci sphere plus the brightest
/// source texel's direction (where a sun makes or breaks a bake).
pub fn error_directions(src: &PrefilterSource) -> Vec<Vec3> {
    let mut dirs = super::sh::fibonacci_sphere(64);
    if let Some(b) = crate::stats::Statistics::of(&src.image, src.layout).brightest {
        dirs.push(Vec3::from(b.direction));
    }
    dirs
}

/// Compare the estimator with the reference at [`error_directions`]. Mip 0 is compared as
/// the resampled source against the source itself at those directions.
/// The error is that of the method the mip was baked with (sampling, or exact convolution over
/// the reduced source), evaluated at the directions themselves rather than read back from
/// texels, so it measures filtering, not the mip's resolution.
pub fn mip_error(src: &PrefilterSource, mip: &Mip, samples: u32) -> MipError {
    let t0 = Instant::now();
    let dirs = error_directions(src);
    let alpha = mip.roughness * mip.roughness;
    let norm = lobe_normalization(alpha);
    let exact = baked_exactly(mip.level, mip.size, mip.roughness);
    let reduced = exact.then(|| TexelSet::new(src.reduced_for(alpha), src.layout));
    let errs: Vec<f64> = dirs
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let (got, want) = if mip.level == 0 {
                // The mirror: the cube texel holding d against the source averaged over that
                // texel's solid angle with 32 x 32 sub-samples.
                let (w, h) = (mip.strip.width(), mip.strip.height());
                let (x, y) = Layout::CubeStrip.texel_of_dir(w, h, d);
                (
                    mip.strip.get(x, y),
                    resample::average_over_texel(&src.image, src.layout, Layout::CubeStrip, w, h, x, y, Some(32)),
                )
            } else if let Some(set) = &reduced {
                (set.prefiltered(d, alpha), src.reference(d, alpha))
            } else {
                (src.estimate(d, alpha, samples, rotation(i), norm), src.reference(d, alpha))
            };
            let (yg, yw) = (crate::luminance(got) as f64, crate::luminance(want) as f64);
            (yg - yw).abs() / yw.max(1e-12)
        })
        .collect();
    MipError {
        level: mip.level,
        roughness: mip.roughness,
        samples,
        mean_relative_luminance_error: errs.iter().sum::<f64>() / errs.len() as f64,
        max_relative_luminance_error: errs.iter().cloned().fold(0.0, f64::max),
        directions: dirs.len(),
        reference_seconds: t0.elapsed().as_secs_f64(),
    }
}
