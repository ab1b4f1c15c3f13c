//! The environment as a light: lookup (bilinear or nearest), rotation about +Y, scale, and the
//! direction sampler the light-sampling strategies draw from.
//!
//! Conventions: the map is equirect (see [`crate::mapping::equirect`]); `rotation_y_deg`
//! turns the map about +Y by the right-hand rule, so a feature at +X moves toward -Z for a
//! positive angle. World direction `d` reads the map at `R^-1 d`. Bilinear lookup is periodic
//! in u and clamped at the poles (texel centres of the first and last rows).
//!
//! The map is sanitized (NaN, negative and -Inf texels become 0, +Inf the largest finite value),
//! scaled, and clamped to [`MAX_RADIANCE`] per channel, the same on the CPU and the GPU: a
//! path sample then stays far enough below `f32::MAX` that the GPU's f32 accumulation of 2^20
//! samples cannot overflow (a map of 3e38 texels, or a scale of 3e38, would).
//!
//! Unbiasedness of light sampling needs a density that is positive wherever the lookup is.
//! The bilinear lookup spreads each texel half a texel into its neighbours, so with it the
//! sampler's weights are the texel averages of the bilinear reconstruction (a separable
//! `[1/8, 3/4, 1/8]` filter, periodic in u, edge-replicated in v): never zero next to a
//! bright texel, and otherwise the shape of the map.

use crate::image::HdrImage;
use crate::mapping::{equirect, Layout};
use crate::sampling::bilinear::{BilinearEnv, PreparedLookup};
use crate::sampling::env::{weight_rule, BuildReport, MapWeights, Weighting};
use crate::sampling::{Backend, EnvSampler, Strategy};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How the map is read between texel centres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvFilter {
    #[default]
    Bilinear,
    Nearest,
}

impl EnvFilter {
    pub fn name(self) -> &'static str {
        match self {
            EnvFilter::Bilinear => "bilinear",
            EnvFilter::Nearest => "nearest",
        }
    }
}

impl fmt::Display for EnvFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EnvFilter {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "bilinear" => Ok(EnvFilter::Bilinear),
            "nearest" => Ok(EnvFilter::Nearest),
            _ => Err(crate::error::UnknownName {
                what: "env filter",
                given: s.into(),
                expected: "bilinear or nearest".into(),
            }),
        }
    }
}

/// Largest radiance per channel a render uses (after the scene's `env.scale`).
pub const MAX_RADIANCE: f32 = 1e30;

/// `d` in the map's frame turned to world space by a rotation about +Y of cosine `cos_rot`
/// and sine `sin_rot` (the map and the scene's suns turn alike).
#[inline]
pub fn rotate_to_world(cos_rot: f32, sin_rot: f32, d: Vec3) -> Vec3 {
    Vec3::new(cos_rot * d.x + sin_rot * d.z, d.y, -sin_rot * d.x + cos_rot * d.z)
}

/// A sampled light direction.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    pub dir: Vec3,
    pub pdf: f32,
    pub radiance: Vec3,
}

/// The light sampler of an [`EnvLight`]: the density follows the lookup.
enum LightSampler {
    /// Piecewise constant per texel (nearest lookup, and `uniform` under either filter).
    Texels(EnvSampler),
    /// The piecewise-bilinear density of the bilinear lookup, sampled exactly.
    Bilinear(BilinearEnv),
}

/// The sampler for a bilinearly looked-up map: the strategy's weight rule (black, constant,
/// compensation) on the texels' luminance, then the exact bilinear sampler of those weights.
fn bilinear_sampler(image: &HdrImage, strategy: Strategy) -> LightSampler {
    use rayon::prelude::*;
    let (w, h) = (image.width(), image.height());
    let texels = || LightSampler::Texels(EnvSampler::build(image, Layout::Equirect, strategy, Backend::Alias));
    if strategy == Strategy::Uniform {
        return texels();
    }
    let mut lum: Vec<f32> = image.pixels().par_iter().map(|&p| crate::luminance(p).max(0.0)).collect();
    let power: f64 = lum
        .par_chunks(w)
        .enumerate()
        .map(|(y, row)| row.iter().map(|&l| l as f64).sum::<f64>() * equirect::texel_solid_angle(w, h, y))
        .sum();
    let (min, max) = lum
        .par_iter()
        .fold(|| (f32::INFINITY, 0.0f32), |(a, b), &l| (a.min(l), b.max(l)))
        .reduce(|| (f32::INFINITY, 0.0f32), |(a, b), (c, d)| (a.min(c), b.max(d)));
    let rule = weight_rule(strategy, MapWeights { power, min_luminance: min as f64, constant: min == max });
    match rule.weighting {
        // Black, overflowing or constant: the texel sampler already says so and draws
        // uniformly (or not at all).
        Weighting::Nothing | Weighting::Uniform => return texels(),
        Weighting::Luminance | Weighting::Compensated { .. } => {}
    }
    rule.weighting.apply(&mut lum);
    match BilinearEnv::build(&lum, Some(image.pixels()), w, h, (strategy, rule.used), rule.fallback, 0) {
        Some(b) => LightSampler::Bilinear(b),
        None => texels(),
    }
}

/// The environment light of a render.
pub struct EnvLight {
    /// Sanitized, scaled radiance (equirect); `None` with the bilinear sampler, whose texels
    /// hold the same radiance beside the weights (one fetch serves the lookup and the density).
    image: Option<HdrImage>,
    filter: EnvFilter,
    cos_rot: f32,
    sin_rot: f32,
    sampler: Option<LightSampler>,
    /// Every texel is zero: nothing to look up or sample.
    pub black: bool,
    /// Texels that were NaN, Inf or negative and were replaced.
    pub sanitized_texels: u64,
    /// Texels with a channel above [`MAX_RADIANCE`] after scaling, clamped to it.
    pub clamped_texels: u64,
}

impl EnvLight {
    /// `img` must be equirect. `sample_with`: the strategy of the light sampler to build, or
    /// `None` when the integrator does not sample the light.
    pub fn new(
        img: &HdrImage,
        scale: f32,
        rotation_y_deg: f32,
        filter: EnvFilter,
        sample_with: Option<Strategy>,
    ) -> EnvLight {
        let (mut image, report) = img.sanitized();
        let scale = if scale.is_finite() { scale.max(0.0) } else { 0.0 };
        let clamped_texels = {
            use rayon::prelude::*;
            image
                .pixels_mut()
                .par_iter_mut()
                .map(|p| {
                    let scaled = p.map(|c| c * scale);
                    *p = scaled.map(|c| c.min(MAX_RADIANCE));
                    scaled.iter().any(|&c| c > MAX_RADIANCE) as u64
                })
                .sum()
        };
        let black = image.pixels().iter().all(|p| p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0);
        let (sin_rot, cos_rot) = rotation_y_deg.to_radians().sin_cos();
        let sampler = match sample_with {
            Some(strategy) if !black => Some(match filter {
                EnvFilter::Nearest => {
                    LightSampler::Texels(EnvSampler::build(&image, Layout::Equirect, strategy, Backend::Alias))
                }
                EnvFilter::Bilinear => bilinear_sampler(&image, strategy),
            }),
            _ => None,
        };
        let image = match sampler {
            Some(LightSampler::Bilinear(_)) => None,
            _ => Some(image),
        };
        EnvLight {
            image,
            filter,
            cos_rot,
            sin_rot,
            sampler,
            black,
            sanitized_texels: report.changed_texels,
            clamped_texels,
        }
    }

    /// What was done to the map before use, as a line of a render's plan (CPU and GPU alike).
    pub fn sanitize_note(&self) -> Option<super::render::PlanNote> {
        let mut said = Vec::new();
        if self.sanitized_texels > 0 {
            said.push(format!("{} NaN/Inf/negative texels replaced before lookup and sampling", self.sanitized_texels));
        }
        if self.clamped_texels > 0 {
            said.push(format!("{} texels above {MAX_RADIANCE:e} after scaling clamped to it", self.clamped_texels));
        }
        (!said.is_empty()).then(|| super::render::PlanNote {
            component: "map sanitizing".into(),
            used: true,
            reason: said.join("; "),
        })
    }

    /// The sanitized, scaled map (borrowed, or rebuilt from the bilinear sampler's texels).
    pub fn image(&self) -> std::borrow::Cow<'_, HdrImage> {
        match (&self.image, &self.sampler) {
            (Some(img), _) => std::borrow::Cow::Borrowed(img),
            (None, Some(LightSampler::Bilinear(b))) => {
                let (w, h) = b.size();
                let t = b.texels();
                std::borrow::Cow::Owned(HdrImage::from_fn(w, h, |x, y| {
                    let p = t[y * w + x];
                    [p[0], p[1], p[2]]
                }))
            }
            (None, _) => unreachable!("an EnvLight without its image has the bilinear sampler"),
        }
    }

    pub fn filter(&self) -> EnvFilter {
        self.filter
    }

    /// What building the sampler did (None: no sampler was built).
    pub fn sampler_report(&self) -> Option<&BuildReport> {
        self.sampler.as_ref().map(|s| match s {
            LightSampler::Texels(s) => s.report(),
            LightSampler::Bilinear(s) => s.report(),
        })
    }

    /// What the light sampler's density is, for a render's plan.
    pub fn sampler_density(&self) -> &'static str {
        match &self.sampler {
            Some(LightSampler::Bilinear(_)) => "the bilinear lookup's own density, sampled exactly",
            Some(LightSampler::Texels(_)) => "piecewise constant per texel",
            None => "none",
        }
    }

    pub fn can_sample(&self) -> bool {
        self.sampler.is_some()
    }

    /// Mirror: `fn env_to_local` in shaders/common.wgsl.
    #[inline]
    pub fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(self.cos_rot * d.x - self.sin_rot * d.z, d.y, self.sin_rot * d.x + self.cos_rot * d.z)
    }

    /// Mirror: `fn env_to_world` in shaders/common.wgsl.
    #[inline]
    pub fn to_world(&self, d: Vec3) -> Vec3 {
        rotate_to_world(self.cos_rot, self.sin_rot, d)
    }

    /// Radiance arriving from world direction `d` (unit).
    /// Mirror: `fn env_eval` in shaders/common.wgsl.
    #[inline]
    pub fn eval(&self, d: Vec3) -> Vec3 {
        if self.black {
            return Vec3::ZERO;
        }
        let local = self.to_local(d);
        let image = match (&self.image, &self.sampler) {
            (Some(image), _) => image,
            (None, Some(LightSampler::Bilinear(b))) => return Vec3::from(b.radiance(local)),
            (None, _) => unreachable!("an EnvLight without its image has the bilinear sampler"),
        };
        let (w, h) = (image.width(), image.height());
        match self.filter {
            EnvFilter::Nearest => {
                let (x, y) = equirect::dir_to_texel(local, w, h);
                Vec3::from(image.get(x, y))
            }
            EnvFilter::Bilinear => {
                let uv = equirect::dir_to_uv_fast(local);
                let (x0, x1, y0, y1, fx, fy) = bilinear_taps(uv.x, uv.y, w, h);
                let px = |x: usize, y: usize| Vec3::from(image.get(x, y));
                let top = px(x0, y0).lerp(px(x1, y0), fx);
                let bottom = px(x0, y1).lerp(px(x1, y1), fx);
                top.lerp(bottom, fy)
            }
        }
    }

    /// The first half of looking up world direction `d` where one lookup gives both
    /// [`Self::eval`] and [`Self::pdf`] (the bilinear sampler), its texels asked for ahead;
    /// `None` for the other lights. See [`BilinearEnv::prefetch_lookup`].
    #[inline]
    pub fn prepare_lookup(&self, d: Vec3) -> Option<PreparedLookup> {
        match &self.sampler {
            Some(LightSampler::Bilinear(b)) if !self.black && self.image.is_none() => {
                let p = b.prepare_lookup(self.to_local(d));
                b.prefetch_lookup(&p);
                Some(p)
            }
            _ => None,
        }
    }

    /// `(eval(d), pdf(d))` of the direction `p` was prepared from ([`Self::prepare_lookup`]).
    #[inline]
    pub fn lookup_prepared(&self, p: &PreparedLookup) -> (Vec3, f32) {
        match &self.sampler {
            Some(LightSampler::Bilinear(b)) => {
                let (radiance, pdf) = b.lookup_prepared(p);
                (Vec3::from(radiance), pdf)
            }
            _ => unreachable!("only the bilinear sampler prepares lookups"),
        }
    }

    /// Draw a direction from the light sampler (None without one, or on a zero-density draw).
    #[inline]
    pub fn sample(&self, u: [f64; 2]) -> Option<LightSample> {
        match self.sampler.as_ref()? {
            LightSampler::Texels(sampler) => {
                let s = sampler.sample(u);
                if !(s.pdf > 0.0 && s.pdf.is_finite()) {
                    return None;
                }
                let dir = self.to_world(s.direction);
                Some(LightSample { dir, pdf: s.pdf, radiance: self.eval(dir) })
            }
            LightSampler::Bilinear(sampler) => {
                let (local, radiance, pdf) = sampler.sample_with_radiance(u);
                self.bilinear_light_sample(local, radiance, pdf)
            }
        }
    }

    /// [`Self::sample`] of each of `us`, in order (the same samples); with the bilinear sampler
    /// the draws' table and texel reads overlap ([`BilinearEnv::sample_many_with_radiance`]).
    pub fn sample_many(&self, us: &[[f64; 2]]) -> Vec<Option<LightSample>> {
        let Some(LightSampler::Bilinear(sampler)) = &self.sampler else {
            return us.iter().map(|&u| self.sample(u)).collect();
        };
        sampler
            .sample_many_with_radiance(us)
            .into_iter()
            .map(|(local, radiance, pdf)| self.bilinear_light_sample(local, radiance, pdf))
            .collect()
    }

    /// The light sample of a bilinear draw at `local` (map frame); `None` on a zero or
    /// non-finite density.
    #[inline]
    fn bilinear_light_sample(&self, local: Vec3, radiance: [f32; 3], pdf: f32) -> Option<LightSample> {
        (pdf > 0.0 && pdf.is_finite()).then(|| LightSample {
            dir: self.to_world(local),
            pdf,
            radiance: Vec3::from(radiance),
        })
    }

    /// [`Self::eval`] and [`Self::pdf`] at once (one lookup with the bilinear sampler).
    #[inline]
    pub fn eval_with_pdf(&self, d: Vec3) -> (Vec3, f32) {
        match &self.sampler {
            Some(LightSampler::Bilinear(b)) if !self.black => {
                let (radiance, pdf) = b.lookup(self.to_local(d));
                (Vec3::from(radiance), pdf)
            }
            _ => (self.eval(d), self.pdf(d)),
        }
    }

    /// Density of [`Self::sample`] at world direction `d` (0 without a sampler).
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        match &self.sampler {
            None => 0.0,
            Some(LightSampler::Texels(s)) => s.pdf(self.to_local(d)),
            Some(LightSampler::Bilinear(s)) => s.pdf(self.to_local(d)),
        }
    }
}

/// Lanes of an [`EnvLight::eval_batch`] block.
const EVAL_BLOCK: usize = 256;

/// Maps larger than this (beyond a core's L2 cache) get a block's texel rows prefetched one
/// block ahead.
const EVAL_PREFETCH_BYTES: usize = 256 << 10;

/// uv (f32, as [`equirect::dir_to_uv_fast`]) of a block of local directions, vectorised.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn uv_block(x: &[f32], y: &[f32], z: &[f32], u: &mut [f32], v: &mut [f32]) {
    let n = x.len();
    let (y, z, u, v) = (&y[..n], &z[..n], &mut u[..n], &mut v[..n]);
    for i in 0..n {
        let uv = equirect::dir_to_uv_fast(Vec3::new(x[i], y[i], z[i]));
        u[i] = uv.x;
        v[i] = uv.y;
    }
}

/// A block's bilinear taps as flat float offsets into the map (`3 * texel`): the four corners
/// (top-left, top-right, bottom-left, bottom-right) and the weights, by [`bilinear_taps_u32`]
/// (32-bit lanes, so the loop vectorises).
struct Taps {
    corner: [[u32; EVAL_BLOCK]; 4],
    fx: [f32; EVAL_BLOCK],
    fy: [f32; EVAL_BLOCK],
}

#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn taps_block(u: &[f32], v: &[f32], w: u32, h: u32, t: &mut Taps) {
    let n = u.len();
    let v = &v[..n];
    let [c00, c01, c10, c11] = &mut t.corner;
    let (c00, c01, c10, c11) = (&mut c00[..n], &mut c01[..n], &mut c10[..n], &mut c11[..n]);
    let (fxs, fys) = (&mut t.fx[..n], &mut t.fy[..n]);
    for i in 0..n {
        let (x0, x1, y0, y1, fx, fy) = bilinear_taps_u32(u[i], v[i], w, h);
        fxs[i] = fx;
        fys[i] = fy;
        c00[i] = 3 * (y0 * w + x0);
        c01[i] = 3 * (y0 * w + x1);
        c10[i] = 3 * (y1 * w + x0);
        c11[i] = 3 * (y1 * w + x1);
    }
}

/// `floor(x)` for `x` in `[-1, 2^24]`, NaN to 0 (as Rust's `as` sends it), in a form that
/// vectorises (libm's `floorf` is a call on baseline x86-64).
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    // NaN and anything below -1 (never met: uv >= 0) go to 0, where `as` sends NaN.
    let x = if x >= -1.0 { x.min(16_777_216.0) } else { 0.0 };
    // SAFETY: x is in [-1, 2^24], which i32 holds.
    let t = unsafe { x.to_int_unchecked::<i32>() };
    t - ((x < t as f32) as i32)
}

/// The bilinear blend of every lane's four taps into `out`: `Vec3::lerp`'s arithmetic
/// (`a (1 - s) + b s`, per channel), so the same bits as [`EnvLight::eval`]. On x86-64 a tap's
/// RGB is one 4-wide load (the fourth float, the next texel's red, is read and ignored) and a
/// lane's three channels are blended at once: 4 loads a lane instead of 12. A block with a tap
/// on the map's last texel (where the fourth float would lie past the end) is blended channel
/// by channel.
fn blend_block(pixels: &[f32], t: &Taps, out: &mut [[f32; 3]]) {
    let n = out.len();
    let [c00, c01, c10, c11] = &t.corner;
    let (c00, c01, c10, c11) = (&c00[..n], &c01[..n], &c10[..n], &c11[..n]);
    let (fxs, fys) = (&t.fx[..n], &t.fy[..n]);
    let last = c00.iter().chain(c01).chain(c10).chain(c11).fold(0u32, |m, &c| m.max(c)) as usize;
    assert!(n == 0 || last + 2 < pixels.len(), "blend_block: tap out of range");
    #[cfg(target_arch = "x86_64")]
    if last + 4 <= pixels.len() {
        use std::arch::x86_64::{_mm_add_ps, _mm_loadu_ps, _mm_mul_ps, _mm_set1_ps, _mm_storeu_ps};
        let p = pixels.as_ptr();
        for i in 0..n {
            let (fx, fy) = (fxs[i], fys[i]);
            let mut rgbx = [0.0f32; 4];
            // SAFETY: SSE is part of x86-64; every tap offset + 4 is within the map (checked
            // above), so each 4-float load reads inside `pixels`.
            unsafe {
                let lerp =
                    |a, b, s: f32| _mm_add_ps(_mm_mul_ps(a, _mm_set1_ps(1.0 - s)), _mm_mul_ps(b, _mm_set1_ps(s)));
                let top = lerp(_mm_loadu_ps(p.add(c00[i] as usize)), _mm_loadu_ps(p.add(c01[i] as usize)), fx);
                let bottom = lerp(_mm_loadu_ps(p.add(c10[i] as usize)), _mm_loadu_ps(p.add(c11[i] as usize)), fx);
                _mm_storeu_ps(rgbx.as_mut_ptr(), lerp(top, bottom, fy));
            }
            out[i] = [rgbx[0], rgbx[1], rgbx[2]];
        }
        return;
    }
    for i in 0..n {
        let px = |c: u32, k: usize| pixels[c as usize + k];
        let (fx, fy) = (fxs[i], fys[i]);
        let lerp = |a: f32, b: f32, s: f32| a * (1.0 - s) + b * s;
        let channel = |k: usize| {
            let top = lerp(px(c00[i], k), px(c01[i], k), fx);
            let bottom = lerp(px(c10[i], k), px(c11[i], k), fx);
            lerp(top, bottom, fy)
        };
        out[i] = [channel(0), channel(1), channel(2)];
    }
}

impl EnvLight {
    /// [`Self::eval`] of every lane (`out[i]` for world direction `(x[i], y[i], z[i])`), the
    /// same values, in parallel. A block goes through vectorised stages (rotation, uv, taps,
    /// then gathers and blends), software-pipelined: block b + 1's taps are computed and, for
    /// maps beyond the core's cache, their rows prefetched before block b's texels are read.
    pub fn eval_batch(&self, x: &[f32], y: &[f32], z: &[f32], out: &mut [[f32; 3]]) {
        use rayon::prelude::*;
        let n = out.len();
        assert!(x.len() == n && y.len() == n && z.len() == n, "eval_batch: slices of different lengths");
        if self.black {
            out.fill([0.0; 3]);
            return;
        }
        // The taps are 32-bit float offsets: maps of more than 2^32 / 3 texels (beyond the default
        // size limits) take the scalar path.
        let taps_fit = |img: &&HdrImage| img.pixels().len() <= u32::MAX as usize / 3;
        let Some(image) = self.image.as_ref().filter(|img| self.filter == EnvFilter::Bilinear && taps_fit(img)) else {
            out.par_iter_mut().enumerate().for_each(|(i, o)| *o = self.eval(Vec3::new(x[i], y[i], z[i])).to_array());
            return;
        };
        out.par_chunks_mut(crate::sampling::batch::PARALLEL_CHUNK).enumerate().for_each(|(c, chunk)| {
            let o = c * crate::sampling::batch::PARALLEL_CHUNK;
            let len = chunk.len();
            let range = |b: usize| o + b * EVAL_BLOCK..o + ((b + 1) * EVAL_BLOCK).min(len);
            let blank =
                || Box::new(Taps { corner: [[0; EVAL_BLOCK]; 4], fx: [0.0; EVAL_BLOCK], fy: [0.0; EVAL_BLOCK] });
            let (mut cur, mut next) = (blank(), blank());
            let blocks = len.div_ceil(EVAL_BLOCK);
            self.eval_taps(image, x, y, z, range(0), &mut cur);
            for (b, block) in chunk.chunks_mut(EVAL_BLOCK).enumerate() {
                if b + 1 < blocks {
                    self.eval_taps(image, x, y, z, range(b + 1), &mut next);
                }
                blend_block(image.pixels().as_flattened(), &cur, block);
                std::mem::swap(&mut cur, &mut next);
            }
        });
    }

    /// The taps of lanes `r` (at most [`EVAL_BLOCK`]), their rows prefetched when the map is
    /// beyond the core's cache.
    fn eval_taps(&self, image: &HdrImage, x: &[f32], y: &[f32], z: &[f32], r: std::ops::Range<usize>, taps: &mut Taps) {
        let (x, y, z) = (&x[r.clone()], &y[r.clone()], &z[r]);
        let n = x.len();
        let mut local = [[0.0f32; EVAL_BLOCK]; 3];
        let [lx, ly, lz] = &mut local;
        for i in 0..n {
            let l = self.to_local(Vec3::new(x[i], y[i], z[i]));
            (lx[i], ly[i], lz[i]) = (l.x, l.y, l.z);
        }
        let (mut u, mut v) = ([0.0f32; EVAL_BLOCK], [0.0f32; EVAL_BLOCK]);
        uv_block(&lx[..n], &ly[..n], &lz[..n], &mut u[..n], &mut v[..n]);
        taps_block(&u[..n], &v[..n], image.width() as u32, image.height() as u32, taps);
        let pixels = image.pixels().as_flattened();
        if std::mem::size_of_val(pixels) > EVAL_PREFETCH_BYTES {
            for i in 0..n {
                crate::sampling::batch::prefetch_line(&pixels[taps.corner[0][i] as usize]);
                crate::sampling::batch::prefetch_line(&pixels[taps.corner[2][i] as usize]);
            }
        }
    }
}

/// The four texels (`x0, x1, y0, y1`) and weights (`fx, fy`) of a bilinear lookup at `uv`:
/// u wraps, v clamps at the poles.
#[inline]
fn bilinear_taps(u: f32, v: f32, w: usize, h: usize) -> (usize, usize, usize, usize, f32, f32) {
    let (x0, x1, y0, y1, fx, fy) = bilinear_taps_u32(u, v, w as u32, h as u32);
    (x0 as usize, x1 as usize, y0 as usize, y1 as usize, fx, fy)
}

/// [`bilinear_taps`] in 32-bit integers, the form the batch kernel vectorises.
#[inline(always)]
pub(crate) fn bilinear_taps_u32(u: f32, v: f32, w: u32, h: u32) -> (u32, u32, u32, u32, f32, f32) {
    let px = u * w as f32 - 0.5;
    let py = v * h as f32 - 0.5;
    // px, py >= -0.5, so floor is truncation shifted by one below zero.
    let (xi, yi) = (floor_i32(px), floor_i32(py));
    let (fx, fy) = (px - xi as f32, py - yi as f32);
    // px is in [-0.5, w - 0.5): one wrap at most, without an integer division.
    let x0 = if xi < 0 { w as i32 - 1 } else { xi.min(w as i32 - 1) } as u32;
    let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
    let y0 = yi.clamp(0, h as i32 - 1) as u32;
    let y1 = (yi + 1).clamp(0, h as i32 - 1) as u32;
    (x0, x1, y0, y1, fx, fy)
}

/// Texel averages of the bilinear reconstruction of `img`'s luminance, as a grey image: the
/// weights whose piecewise-constant density covers the bilinear lookup's support.
pub fn bilinear_support_weights(img: &HdrImage) -> HdrImage {
    let (w, h) = (img.width(), img.height());
    let lum: Vec<f32> = img.pixels().iter().map(|&p| crate::luminance(p)).collect();
    const SIDE: f32 = 0.125;
    const MID: f32 = 0.75;
    // Along u (periodic).
    let mut horiz = vec![0.0f32; w * h];
    for y in 0..h {
        let row = &lum[y * w..(y + 1) * w];
        for x in 0..w {
            let l = row[if x == 0 { w - 1 } else { x - 1 }];
            let r = row[if x + 1 == w { 0 } else { x + 1 }];
            horiz[y * w + x] = MID * row[x] + SIDE * (l + r);
        }
    }
    // Along v (edge-replicated: the lookup clamps at the poles).
    HdrImage::from_fn(w, h, |x, y| {
        let up = horiz[y.saturating_sub(1) * w + x];
        let down = horiz[(y + 1).min(h - 1) * w + x];
        let v = MID * horiz[y * w + x] + SIDE * (up + down);
        [v, v, v]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_without_libm_matches_floor() {
        for x in [-0.5f32, -0.25, -0.0, 0.0, 0.3, 1.0, 1.999, 2.0, 1023.5, -1e-7, 4095.999] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn bilinear_weights_cover_the_lookups_support_and_keep_the_power_of_a_row() {
        // One hot texel: its weight spreads to the 8 neighbours the bilinear lookup reaches
        // (wrapping in u), and each row's weight sum is the luminance filtered in v only.
        let mut img = HdrImage::new(8, 4);
        img.set(0, 1, [1.0, 1.0, 1.0]);
        let w = bilinear_support_weights(&img);
        for (x, y) in [(7, 0), (0, 0), (1, 0), (7, 1), (1, 1), (7, 2), (0, 2), (1, 2)] {
            assert!(w.get(x, y)[0] > 0.0, "({x}, {y}) is reached by the lookup");
        }
        assert_eq!(w.get(4, 1)[0], 0.0);
        let row = |y: usize| (0..8).map(|x| w.get(x, y)[0]).sum::<f32>();
        assert!((row(1) - 0.75).abs() < 1e-6 && (row(0) - 0.125).abs() < 1e-6 && (row(2) - 0.125).abs() < 1e-6);
    }
}
