//! Exact convolutions over every texel of a (sanitized) map: the cosine lobe for irradiance
//! and the GGX lobe for prefiltered radiance. A texel is its centre direction, exact solid
//! angle and radiance.
//!
//! The sums are the bake's inner loop (outputs x texels), so the set is stored as structure of
//! arrays in f32 and summed in blocks of [`BLOCK`] texels with eight f32 partial sums per
//! quantity, the form the compiler vectorises; each block's partial sums are added into f64, so
//! no sum runs over more than `BLOCK / 8` terms in single precision (relative rounding below
//! 1e-5, against the 1e-3 the bake's tests allow).

// The kernels index several equal-length arrays with one counter (the vectorised form).
#![allow(clippy::needless_range_loop)]

use crate::image::{HdrImage, Rgb};
use crate::mapping::Layout;
use crate::sampling::warp;
use glam::Vec3;

/// GGX `D` for `v = n` as a function of `c = n.l`: `cos^2(theta_h) = (1 + c) / 2`, so no half
/// vector is needed.
#[inline]
pub(crate) fn d_of_cos(c: f32, alpha: f32) -> f64 {
    let a2 = (alpha * alpha) as f64;
    let ch2 = (1.0 + c as f64) * 0.5;
    let t = ch2 * (a2 - 1.0) + 1.0;
    a2 / (std::f64::consts::PI * t * t)
}

/// Texels a kernel block sums in f32 before adding into f64.
const BLOCK: usize = 512;

/// Directions, solid angles and radiance of a set of texels, for exact convolution.
#[derive(Clone, Debug, Default)]
pub struct TexelSet {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// Solid angle.
    omega: Vec<f32>,
    /// Radiance times solid angle, per channel.
    r: Vec<f32>,
    g: Vec<f32>,
    b: Vec<f32>,
}

impl TexelSet {
    /// Every texel of `img` that covers the sphere.
    pub fn new(img: &HdrImage, layout: Layout) -> TexelSet {
        Self::filtered(img, layout, |_| true)
    }

    /// The texels of `img` for which `keep(radiance)` holds (e.g. the non-zero ones of a sparse
    /// image).
    pub fn filtered(img: &HdrImage, layout: Layout, keep: impl Fn(Rgb) -> bool) -> TexelSet {
        let (w, h) = (img.width(), img.height());
        let omegas = layout.texel_solid_angles(w, h);
        let mut set = TexelSet::default();
        for y in 0..h {
            for x in 0..w {
                let c = img.get(x, y);
                if !keep(c) {
                    continue;
                }
                let omega = omegas[y * w + x];
                if let (Some(d), true) = (layout.texel_dir(w, h, x, y), omega > 0.0) {
                    set.push(d, omega, c);
                }
            }
        }
        set
    }

    /// Add one texel.
    pub fn push(&mut self, d: Vec3, omega: f64, c: Rgb) {
        let o = omega as f32;
        self.x.push(d.x);
        self.y.push(d.y);
        self.z.push(d.z);
        self.omega.push(o);
        self.r.push(c[0] * o);
        self.g.push(c[1] * o);
        self.b.push(c[2] * o);
    }

    /// Add texel `i` of `other`.
    pub fn push_from(&mut self, other: &TexelSet, i: usize) {
        self.x.push(other.x[i]);
        self.y.push(other.y[i]);
        self.z.push(other.z[i]);
        self.omega.push(other.omega[i]);
        self.r.push(other.r[i]);
        self.g.push(other.g[i]);
        self.b.push(other.b[i]);
    }

    /// Add texels `range` of `other`.
    pub fn extend_from(&mut self, other: &TexelSet, range: std::ops::Range<usize>) {
        self.x.extend_from_slice(&other.x[range.clone()]);
        self.y.extend_from_slice(&other.y[range.clone()]);
        self.z.extend_from_slice(&other.z[range.clone()]);
        self.omega.extend_from_slice(&other.omega[range.clone()]);
        self.r.extend_from_slice(&other.r[range.clone()]);
        self.g.extend_from_slice(&other.g[range.clone()]);
        self.b.extend_from_slice(&other.b[range]);
    }

    /// An empty set with room for `n` texels.
    pub fn with_capacity(n: usize) -> TexelSet {
        let v = || Vec::with_capacity(n);
        TexelSet { x: v(), y: v(), z: v(), omega: v(), r: v(), g: v(), b: v() }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Append the texels to `out` as two vec4 each: `(direction, solid angle)` and
    /// `(radiance x solid angle, 0)` (the GPU bake's layout).
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn append_packed(&self, out: &mut Vec<[f32; 4]>) {
        out.reserve(2 * self.len());
        for i in 0..self.len() {
            out.push([self.x[i], self.y[i], self.z[i], self.omega[i]]);
            out.push([self.r[i], self.g[i], self.b[i], 0.0]);
        }
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Irradiance `sum L max(0, n.w) omega` at unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Rgb {
        let s = self.sums(n, Lobe::Cosine);
        [s[0], s[1], s[2]].map(|v| v as f32)
    }

    /// `sum L cos D omega / sum cos D omega` at normal `n`.
    pub fn prefiltered(&self, n: Vec3, alpha: f32) -> Rgb {
        let s = self.ggx_sums(n, alpha);
        if s[3] > 0.0 {
            [s[0], s[1], s[2]].map(|v| (v / s[3]) as f32)
        } else {
            [0.0; 3]
        }
    }

    /// `[sum L_r w, sum L_g w, sum L_b w, sum w]` with `w = (n.l)+ D(h) omega`, `D` the GGX NDF
    /// of width `alpha` for `v = n`: the numerator and denominator of [`Self::prefiltered`],
    /// for callers that add several sets over one normalisation.
    pub fn ggx_sums(&self, n: Vec3, alpha: f32) -> [f64; 4] {
        let alpha = alpha.max(warp::MIN_ALPHA);
        let a2 = alpha * alpha;
        let s = self.sums(n, Lobe::Ggx { half_a2_minus_1: 0.5 * (a2 - 1.0) });
        // D = a2 / (pi t^2); the kernel leaves the constant out.
        let k = a2 as f64 / std::f64::consts::PI;
        s.map(|v| v * k)
    }

    /// Mirror: `fn sum_range` in shaders/bake.wgsl.
    fn sums(&self, n: Vec3, lobe: Lobe) -> [f64; 4] {
        let mut total = [0.0f64; 4];
        let len = self.len();
        let mut start = 0;
        while start < len {
            let end = (start + BLOCK).min(len);
            let block = [&self.x, &self.y, &self.z, &self.omega, &self.r, &self.g, &self.b].map(|v| &v[start..end]);
            let part = block_sums([n.x, n.y, n.z], lobe, block);
            for k in 0..4 {
                total[k] += part[k] as f64;
            }
            start = end;
        }
        total
    }
}

/// The lobe a kernel weights texels with.
#[derive(Clone, Copy)]
enum Lobe {
    /// `max(0, c)`.
    Cosine,
    /// `max(0, c) / t^2`, `t = (1 + c) (a2 - 1) / 2 + 1` (GGX `D` without `a2 / pi`).
    Ggx { half_a2_minus_1: f32 },
}

/// A block of texels: `x, y, z, omega, r, g, b`, all the same length.
type Block<'a> = [&'a [f32]; 7];

/// One block's `[sum r w, sum g w, sum b w, sum omega w]` with `w` the lobe at `c = n.l`
/// (`r`, `g`, `b` already carry the solid angle): AVX2 where the CPU has it, else the scalar
/// loop (the same sums, in another order).
fn block_sums(n: [f32; 3], lobe: Lobe, block: Block) -> [f32; 4] {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA (checked above).
            return unsafe { avx2::block_sums(n, lobe, block) };
        }
    }
    scalar_block_sums(n, lobe, block)
}

/// Mirror: `fn lobe_weights` in shaders/bake.wgsl (four at a time).
#[inline]
fn weight(lobe: Lobe, c: f32) -> f32 {
    match lobe {
        Lobe::Cosine => c.max(0.0),
        Lobe::Ggx { half_a2_minus_1 } => {
            let t = (1.0 + c) * half_a2_minus_1 + 1.0;
            c.max(0.0) / (t * t)
        }
    }
}

fn scalar_block_sums(n: [f32; 3], lobe: Lobe, block: Block) -> [f32; 4] {
    let [x, y, z, omega, r, g, b] = block;
    let mut out = [0.0f32; 4];
    for i in 0..x.len() {
        let w = weight(lobe, n[0] * x[i] + n[1] * y[i] + n[2] * z[i]);
        out[0] += r[i] * w;
        out[1] += g[i] * w;
        out[2] += b[i] * w;
        out[3] += omega[i] * w;
    }
    out
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{scalar_block_sums, Block, Lobe};
    use std::arch::x86_64::*;

    /// [`super::block_sums`] eight texels at a time.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn block_sums(n: [f32; 3], lobe: Lobe, block: Block) -> [f32; 4] {
        let [x, y, z, omega, r, g, b] = block;
        let len = x.len();
        let whole = len / 8 * 8;
        let (nx, ny, nz) = (_mm256_set1_ps(n[0]), _mm256_set1_ps(n[1]), _mm256_set1_ps(n[2]));
        let (one, zero) = (_mm256_set1_ps(1.0), _mm256_setzero_ps());
        let (ggx, h) = match lobe {
            Lobe::Cosine => (false, zero),
            Lobe::Ggx { half_a2_minus_1 } => (true, _mm256_set1_ps(half_a2_minus_1)),
        };
        let (mut ar, mut ag, mut ab, mut ao) = (zero, zero, zero, zero);
        let mut i = 0;
        while i < whole {
            // SAFETY: i + 8 <= len for every slice of the block (all `len` long).
            let ld = |s: &[f32]| _mm256_loadu_ps(s.as_ptr().add(i));
            let c = _mm256_fmadd_ps(nz, ld(z), _mm256_fmadd_ps(ny, ld(y), _mm256_mul_ps(nx, ld(x))));
            let cp = _mm256_max_ps(c, zero);
            let w = if ggx {
                let t = _mm256_fmadd_ps(_mm256_add_ps(one, c), h, one);
                _mm256_div_ps(cp, _mm256_mul_ps(t, t))
            } else {
                cp
            };
            ar = _mm256_fmadd_ps(ld(r), w, ar);
            ag = _mm256_fmadd_ps(ld(g), w, ag);
            ab = _mm256_fmadd_ps(ld(b), w, ab);
            ao = _mm256_fmadd_ps(ld(omega), w, ao);
            i += 8;
        }
        let sum = |v: __m256| -> f32 {
            let mut lanes = [0.0f32; 8];
            _mm256_storeu_ps(lanes.as_mut_ptr(), v);
            lanes.iter().sum()
        };
        let tail = scalar_block_sums(n, lobe, [x, y, z, omega, r, g, b].map(|s| &s[whole..]));
        [sum(ar) + tail[0], sum(ag) + tail[1], sum(ab) + tail[2], sum(ao) + tail[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked f32 kernel against a plain f64 sum over the same texels.
    #[test]
    fn kernel_sums_match_f64() {
        let img = HdrImage::from_fn(64, 32, |x, y| {
            let v = 0.1 + ((x * 7 + y * 13) % 17) as f32;
            [v, v * 0.5, if x == 5 && y == 9 { 3e4 } else { 0.2 }]
        });
        let set = TexelSet::new(&img, Layout::Equirect);
        for (n, alpha) in [(Vec3::Y, 0.1), (Vec3::new(0.3, -0.5, 0.8).normalize(), 0.6), (Vec3::X, 1.0)] {
            let mut num = [0.0f64; 3];
            let mut den = 0.0f64;
            let mut irr = [0.0f64; 3];
            for y in 0..32 {
                for x in 0..64 {
                    let d = Layout::Equirect.texel_dir(64, 32, x, y).unwrap();
                    let o = Layout::Equirect.texel_solid_angle(64, 32, x, y);
                    let c = n.dot(d);
                    if c <= 0.0 {
                        continue;
                    }
                    let w = c as f64 * d_of_cos(c, alpha) * o;
                    let p = img.get(x, y);
                    for k in 0..3 {
                        num[k] += p[k] as f64 * w;
                        irr[k] += p[k] as f64 * c as f64 * o;
                    }
                    den += w;
                }
            }
            let got = set.prefiltered(n, alpha);
            let got_irr = set.irradiance(n);
            for k in 0..3 {
                let want = num[k] / den;
                assert!(((got[k] as f64 - want) / want).abs() < 1e-5, "{n} {alpha} ch {k}: {} vs {want}", got[k]);
                assert!(((got_irr[k] as f64 - irr[k]) / irr[k]).abs() < 1e-5, "irradiance ch {k}");
            }
        }
    }
}
