//! Warps from the unit square to directions, each with `sample` and `pdf` (solid angle).
//!
//! The sphere warp uses world axes (+Y up, like the environment). Hemisphere and microfacet
//! warps work in a local shading frame with the normal along +Z. GGX widths below
//! [`MIN_ALPHA`] are clamped there: alpha = 0 is a delta lobe, which the tracer handles
//! separately, and the clamp keeps these functions finite.

use crate::brdf::ggx;
use glam::Vec3;
use std::f32::consts::{FRAC_1_PI, PI, TAU};

/// Smallest GGX alpha the warps accept.
pub const MIN_ALPHA: f32 = 1e-4;

/// Uniform direction on the sphere, `y = 1 - 2 u0`, `phi = 2 pi u1` measured from +X
/// toward +Z.
/// Mirror: `fn sample_uniform_sphere` in shaders/common.wgsl.
#[inline]
pub fn sample_uniform_sphere(u: [f32; 2]) -> Vec3 {
    let y = 1.0 - 2.0 * u[0];
    let r = (1.0 - y * y).max(0.0).sqrt();
    let (s, c) = (TAU * u[1]).sin_cos();
    Vec3::new(r * c, y, r * s)
}

pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// The `u` that [`sample_uniform_sphere`] maps to `d` (unit).
#[inline]
pub fn invert_uniform_sphere(d: Vec3) -> [f32; 2] {
    let mut phi = d.z.atan2(d.x);
    if phi < 0.0 {
        phi += TAU;
    }
    [((1.0 - d.y) * 0.5).clamp(0.0, 1.0), (phi / TAU).min(1.0)]
}

/// Shirley-Chiu concentric map from the square to the unit disk.
/// Mirror: `fn sample_concentric_disk` in shaders/common.wgsl.
#[inline]
pub fn sample_concentric_disk(u: [f32; 2]) -> (f32, f32) {
    let a = 2.0 * u[0] - 1.0;
    let b = 2.0 * u[1] - 1.0;
    if a == 0.0 && b == 0.0 {
        return (0.0, 0.0);
    }
    let (r, theta) = if a.abs() > b.abs() { (a, (PI / 4.0) * (b / a)) } else { (b, PI / 2.0 - (PI / 4.0) * (a / b)) };
    (r * theta.cos(), r * theta.sin())
}

/// Cosine-weighted hemisphere around +Z (Malley's method on the concentric disk).
/// Mirror: `fn sample_cosine_hemisphere` in shaders/common.wgsl.
#[inline]
pub fn sample_cosine_hemisphere(u: [f32; 2]) -> Vec3 {
    let (x, y) = sample_concentric_disk(u);
    // z from the disk radius itself (|2u - 1| along the dominant axis), not 1 - x^2 - y^2,
    // which cancels near the rim and inherits the error of sin/cos.
    let r = (2.0 * u[0] - 1.0).abs().max((2.0 * u[1] - 1.0).abs());
    let z = (1.0 - r * r).max(0.0).sqrt();
    Vec3::new(x, y, z)
}

/// Mirror: `fn cosine_hemisphere_pdf` in shaders/common.wgsl.
#[inline]
pub fn cosine_hemisphere_pdf(w: Vec3) -> f32 {
    w.z.max(0.0) * FRAC_1_PI
}

/// GGX normal-distribution sampling of a half vector around +Z: density `D(h) cos(theta_h)`.
#[inline]
pub fn sample_ggx_ndf(alpha: f32, u: [f32; 2]) -> Vec3 {
    let alpha = alpha.max(MIN_ALPHA);
    let u0 = u[0].min(1.0 - f32::EPSILON);
    let tan2 = alpha * alpha * u0 / (1.0 - u0);
    let cos_theta = 1.0 / (1.0 + tan2).sqrt();
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let (s, c) = (TAU * u[1]).sin_cos();
    Vec3::new(sin_theta * c, sin_theta * s, cos_theta)
}

/// Density of [`sample_ggx_ndf`] over half vectors.
#[inline]
pub fn ggx_ndf_pdf(h: Vec3, alpha: f32) -> f32 {
    ggx::d(h, alpha.max(MIN_ALPHA)) * h.z.max(0.0)
}

/// Visible-normal sampling of GGX (Heitz 2018) for a view direction `v` above the surface.
/// Mirror: `fn sample_ggx_vndf` in shaders/common.wgsl.
#[inline]
pub fn sample_ggx_vndf(v: Vec3, alpha: f32, u: [f32; 2]) -> Vec3 {
    let alpha = alpha.max(MIN_ALPHA);
    let vh = Vec3::new(alpha * v.x, alpha * v.y, v.z.max(0.0)).normalize_or(Vec3::Z);
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 { Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt() } else { Vec3::X };
    let t2 = vh.cross(t1);
    let r = u[0].sqrt();
    let (s_phi, c_phi) = (TAU * u[1]).sin_cos();
    let p1 = r * c_phi;
    let mut p2 = r * s_phi;
    let s = 0.5 * (1.0 + vh.z);
    p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * p2;
    let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(1e-7)).normalize()
}

/// Density of [`sample_ggx_vndf`] over half vectors: `G1(v) max(0, v.h) D(h) / v.z`.
/// Mirror: `fn ggx_vndf_pdf` in shaders/common.wgsl.
#[inline]
pub fn ggx_vndf_pdf(v: Vec3, h: Vec3, alpha: f32) -> f32 {
    if v.z <= 0.0 {
        return 0.0;
    }
    let alpha = alpha.max(MIN_ALPHA);
    ggx::g1(v, alpha) * v.dot(h).max(0.0) * ggx::d(h, alpha) / v.z
}

/// Mirror `v` about `h`.
/// Mirror: `fn reflect_about` in shaders/common.wgsl.
#[inline]
pub fn reflect(v: Vec3, h: Vec3) -> Vec3 {
    2.0 * v.dot(h) * h - v
}

/// Density of the reflected direction given the half-vector density: `pdf_h / (4 |v.h|)`.
/// Mirror: `fn half_to_reflected_pdf` in shaders/common.wgsl.
#[inline]
pub fn half_to_reflected_pdf(pdf_h: f32, v: Vec3, h: Vec3) -> f32 {
    let vh = v.dot(h).abs();
    if vh > 0.0 {
        pdf_h / (4.0 * vh)
    } else {
        0.0
    }
}

/// A right-handed orthonormal frame with `n` as its third axis (Duff et al. 2017).
/// The direction at `1 - cos theta = one_minus_cos` from `axis` (unit) and azimuth `phi` in
/// [`frame`]'s tangent plane. Taking `1 - cos` keeps a small cone's angle exact where `cos`
/// would round to 1. Sun sampling, the bake's sun quadrature and the Viewer's light outlines
/// use it; `fn sun_sample` in shaders/common.wgsl computes the same.
#[inline]
pub fn cone_direction(axis: Vec3, one_minus_cos: f32, phi: f32) -> Vec3 {
    let cos_t = 1.0 - one_minus_cos;
    let sin_t = (one_minus_cos * (2.0 - one_minus_cos)).max(0.0).sqrt();
    let (t, b) = frame(axis);
    (t * (sin_t * phi.cos()) + b * (sin_t * phi.sin()) + axis * cos_t).normalize()
}

/// Mirror: `fn frame_t and fn frame_b` in shaders/common.wgsl.
#[inline]
pub fn frame(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3::new(b, sign + n.y * n.y * a, -n.y))
}
