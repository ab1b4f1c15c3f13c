//! Equirectangular (latitude-longitude) layout.
//!
//! Conventions (shared by the whole crate): right-handed, +Y up.
//! `u = atan2(d.z, d.x) / (2 pi) + 0.5`, `v = acos(d.y) / pi`, so `v = 0` is the top row
//! (+Y, the zenith) and `v = 1` the bottom row (-Y). `u = 0.5` looks along +X, `u = 0.75`
//! along +Z and the seam `u = 0 / 1` along -X. Texel `(i, j)` of a `W x H` image covers
//! `u in [i/W, (i+1)/W]`, `v in [j/H, (j+1)/H]` and is centred at `((i+0.5)/W, (j+0.5)/H)`.
//! Any aspect ratio is accepted (the grid need not be 2:1).

use glam::{DVec3, Vec2, Vec3};
use std::f64::consts::PI;

/// Direction (need not be normalized, must be non-zero) to equirect uv in `[0,1]^2`.
/// Mirror: `fn dir_to_uv` in shaders/common.wgsl.
#[inline]
pub fn dir_to_uv(d: Vec3) -> Vec2 {
    // theta = atan2(|d.xz|, d.y) equals acos(d.y / |d|) but keeps full precision at the poles,
    // where acos of a value within an ulp of 1 loses about half the digits.
    let theta = (d.x * d.x + d.z * d.z).sqrt().atan2(d.y);
    let mut u = d.z.atan2(d.x) * (0.5 * std::f32::consts::FRAC_1_PI) + 0.5;
    // atan2 returns exactly +pi on the seam; fold it to u = 0 so that u stays in [0, 1).
    if u >= 1.0 {
        u -= 1.0;
    }
    Vec2::new(u, theta * std::f32::consts::FRAC_1_PI)
}

/// `atan(x)` for `x in [-1, 1]`: odd minimax polynomial of degree 11, max error 2e-7 rad
/// (about 3e-8 in u; a 16K map's texel is 6e-5).
/// Mirror: `fn atan_unit` in shaders/common.wgsl.
#[inline]
pub fn atan_unit(x: f32) -> f32 {
    let x2 = x * x;
    x * (0.999_999_3
        + x2 * (-0.333_298_6
            + x2 * (0.199_465_36
                + x2 * (-0.139_085_34
                    + x2 * (0.096_420_03 + x2 * (-0.055_909_887 + x2 * (0.021_861_23 + x2 * -0.004_054_058)))))))
}

/// Mirror: `fn fast_atan2` in shaders/common.wgsl.
/// `atan2(y, x)` from [`atan_unit`]: the same branch cuts as `f32::atan2` (result in
/// `(-pi, pi]`), max error about 2e-7 rad, several times faster than libm.
#[inline]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    // Written with selects, not branches, so that loops over many directions vectorise; the
    // batch kernels in `sampling::batch` rely on it giving the same bits as a scalar call.
    let (ax, ay) = (x.abs(), y.abs());
    // Negated so that a NaN takes the swapped branch (and stays NaN), as before.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    let swap = !(ay <= ax);
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let p = atan_unit(num / den);
    let a = if swap { FRAC_PI_2 - p } else { p };
    let a = if x < 0.0 { PI - a } else { a };
    // Both zero (0 / 0 above): the branch cuts of f32::atan2.
    let zero = if x.is_sign_negative() { PI } else { 0.0 };
    let a = if ax == 0.0 && ay == 0.0 { zero } else { a };
    a.copysign(y)
}

/// Mirror: `fn dir_to_uv` in shaders/common.wgsl.
/// [`dir_to_uv`] with [`fast_atan2`]: for filtered lookups (bilinear reads), where an error of
/// 1e-7 in uv is far below a texel; texel classification uses [`dir_to_texel`].
#[inline]
pub fn dir_to_uv_fast(d: Vec3) -> Vec2 {
    let theta = fast_atan2((d.x * d.x + d.z * d.z).sqrt(), d.y);
    let mut u = fast_atan2(d.z, d.x) * (0.5 * std::f32::consts::FRAC_1_PI) + 0.5;
    if u >= 1.0 {
        u -= 1.0;
    }
    Vec2::new(u.max(0.0), theta * std::f32::consts::FRAC_1_PI)
}

/// f64 twin of [`dir_to_uv`]. Texel lookups of f32 directions go through it: f32 `atan2`
/// rounds u by up to ~6e-8, a sizeable fraction of an 8K texel, while the f32 direction itself
/// carries ~10x less error.
#[inline]
pub fn dir_to_uv_f64(d: DVec3) -> glam::DVec2 {
    let theta = (d.x * d.x + d.z * d.z).sqrt().atan2(d.y);
    let mut u = d.z.atan2(d.x) * (0.5 / PI) + 0.5;
    if u >= 1.0 {
        u -= 1.0;
    }
    glam::DVec2::new(u, theta / PI)
}

/// Equirect texel `(x, y)` of a `width x height` grid containing direction `d`.
///
/// The f32 uv is used when it lies clearly inside a texel (farther from each edge than a
/// generous bound on the f32 error, 4e-7 in uv); only directions near an edge are
/// classified again in f64, so the result is the f64 answer at close to f32 cost.
#[inline]
pub fn dir_to_texel(d: Vec3, width: usize, height: usize) -> (usize, usize) {
    let (x, y, clear) = texel_f32(d, width as u32, height as u32);
    if clear {
        return (x as usize, y as usize);
    }
    dir_to_texel_f64(d, width, height)
}

/// The f32 half of [`dir_to_texel`]: the texel of `d` and whether `d` lies clearly inside it
/// (when not, the texel must come from [`dir_to_texel_f64`]). Branch-free, so that loops over
/// many directions vectorise.
#[inline(always)]
pub fn texel_f32(d: Vec3, width: u32, height: u32) -> (u32, u32, bool) {
    // fast_atan2's error (< 4e-7 rad, so < 1.3e-7 in uv) is inside the 4e-7 band below.
    let uv = dir_to_uv_fast(d);
    let fx = uv.x * width as f32;
    let fy = uv.y * height as f32;
    let (ex, ey) = ((4e-7 * width as f32).min(0.5), (4e-7 * height as f32).min(0.5));
    let (rx, ry) = (fx - fx.floor(), fy - fy.floor());
    let clear = rx > ex && rx < 1.0 - ex && ry > ey && ry < 1.0 - ey;
    (texel_index(fx, width), texel_index(fy, height), clear)
}

/// `(f as u32).min(n - 1)` for `f >= 0` or NaN (NaN and negatives give 0), in a form that
/// vectorises (Rust's saturating `as` does not).
#[inline(always)]
fn texel_index(f: f32, n: u32) -> u32 {
    let f = if f >= 0.0 { f } else { 0.0 };
    let f = f.min((n - 1) as f32);
    // SAFETY: `f` is in [0, n - 1] (n <= 2^24, so exactly representable), which i32 holds.
    unsafe { f.to_int_unchecked::<i32>() as u32 }
}

/// The texel of `d` classified in f64 (the answer [`dir_to_texel`] gives near edges).
#[inline]
pub fn dir_to_texel_f64(d: Vec3, width: usize, height: usize) -> (usize, usize) {
    let uv = dir_to_uv_f64(d.as_dvec3());
    let x = ((uv.x * width as f64) as usize).min(width - 1);
    let y = ((uv.y * height as f64) as usize).min(height - 1);
    (x, y)
}

/// Equirect uv to a unit direction. `u` is periodic; `v` is clamped to `[0, 1]`.
/// Mirror: `fn uv_to_dir` in shaders/common.wgsl.
#[inline]
pub fn uv_to_dir(uv: Vec2) -> Vec3 {
    let phi = (uv.x - 0.5) * std::f32::consts::TAU;
    let theta = uv.y.clamp(0.0, 1.0) * std::f32::consts::PI;
    let (sin_t, cos_t) = theta.sin_cos();
    let (sin_p, cos_p) = phi.sin_cos();
    Vec3::new(sin_t * cos_p, cos_t, sin_t * sin_p)
}

/// f64 twin of [`uv_to_dir`], for quadrature.
#[inline]
pub fn uv_to_dir_f64(u: f64, v: f64) -> DVec3 {
    let phi = (u - 0.5) * 2.0 * PI;
    let theta = v.clamp(0.0, 1.0) * PI;
    DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
}

/// Exact solid angle of any texel of row `row` in a `width x height` grid:
/// `(2 pi / W) (cos theta_top - cos theta_bottom)`.
#[inline]
pub fn texel_solid_angle(width: usize, height: usize, row: usize) -> f64 {
    let (c0, c1) = row_cos_bounds(height, row);
    2.0 * PI / width as f64 * (c0 - c1)
}

/// `cos(theta)` at the top and bottom edge of row `row` (top > bottom).
#[inline]
pub fn row_cos_bounds(height: usize, row: usize) -> (f64, f64) {
    let t0 = PI * row as f64 / height as f64;
    let t1 = PI * (row + 1) as f64 / height as f64;
    (t0.cos(), t1.cos())
}

/// Solid angle per unit uv area at `uv`: `dOmega / (du dv) = 2 pi^2 sin(theta)`.
#[inline]
pub fn jacobian(uv: Vec2) -> f32 {
    2.0 * std::f32::consts::PI * std::f32::consts::PI * (uv.y.clamp(0.0, 1.0) * std::f32::consts::PI).sin()
}
