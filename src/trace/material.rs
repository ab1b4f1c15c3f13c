//! The tracer's BSDFs in a local shading frame (normal along +Z): Lambert and GGX
//! conductors (Smith masking per [`Masking`], Schlick Fresnel), and the perfect mirror.
//!
//! Conventions: `wo` points away from the surface toward the viewer, `wi` toward the light;
//! [`Bsdf::eval`] returns `f(wo, wi) cos(theta_i)` (the integrand's BSDF part) and
//! [`Bsdf::pdf`] the solid-angle density of [`Bsdf::sample`]. A conductor with `alpha` below
//! [`warp::MIN_ALPHA`] is a delta lobe (its pdf is not a density; light sampling skips it).

use crate::brdf::ggx::{self, Masking};
use crate::sampling::warp;
use crate::scene::Material;
use glam::Vec3;
use std::f32::consts::FRAC_1_PI;

/// A material ready for shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    Diffuse { albedo: Vec3 },
    Glossy { alpha: f32, f0: Vec3, masking: Masking },
    Mirror { f0: Vec3 },
}

/// One BSDF sample.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3,
    /// `f cos / pdf` (for a delta lobe: the reflectance).
    pub weight: Vec3,
    /// Solid-angle density (unused for delta lobes).
    pub pdf: f32,
    pub delta: bool,
}

/// Schlick Fresnel per channel.
/// Mirror: `fn fresnel_schlick_rgb` in shaders/common.wgsl.
#[inline]
pub fn fresnel_schlick_rgb(f0: Vec3, cos_theta: f32) -> Vec3 {
    f0 + (Vec3::ONE - f0) * ggx::schlick_weight(cos_theta)
}

impl Bsdf {
    pub fn new(m: &Material, masking: Masking) -> Bsdf {
        match *m {
            Material::Diffuse { albedo } => Bsdf::Diffuse { albedo: Vec3::from(albedo) },
            Material::Conductor { alpha, f0 } if alpha < warp::MIN_ALPHA => Bsdf::Mirror { f0: Vec3::from(f0) },
            Material::Conductor { alpha, f0 } => Bsdf::Glossy { alpha, f0: Vec3::from(f0), masking },
        }
    }

    pub fn is_delta(&self) -> bool {
        matches!(self, Bsdf::Mirror { .. })
    }

    /// `f(wo, wi) cos(theta_i)`; zero for delta lobes and directions below the surface.
    /// Mirror: `fn bsdf_eval` in shaders/common.wgsl.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        match *self {
            Bsdf::Diffuse { albedo } => albedo * (FRAC_1_PI * wi.z),
            Bsdf::Glossy { alpha, f0, masking } => {
                let Some(h) = (wo + wi).try_normalize() else { return Vec3::ZERO };
                let d = ggx::d(h, alpha);
                let g2 = masking.g2(wi, wo, alpha);
                let value = fresnel_schlick_rgb(f0, wo.dot(h)) * (d * g2 / (4.0 * wo.z));
                if value.is_finite() {
                    value
                } else {
                    Vec3::ZERO
                }
            }
            Bsdf::Mirror { .. } => Vec3::ZERO,
        }
    }

    /// Density of [`Self::sample`] drawing `wi`.
    /// Mirror: `fn bsdf_pdf` in shaders/common.wgsl.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        match *self {
            Bsdf::Diffuse { .. } => warp::cosine_hemisphere_pdf(wi),
            Bsdf::Glossy { alpha, .. } => {
                let Some(h) = (wo + wi).try_normalize() else { return 0.0 };
                let p = warp::half_to_reflected_pdf(warp::ggx_vndf_pdf(wo, h, alpha), wo, h);
                if p.is_finite() {
                    p
                } else {
                    0.0
                }
            }
            Bsdf::Mirror { .. } => 0.0,
        }
    }

    /// Draw `wi` for `wo` from `u in [0,1)^2`: cosine-weighted for Lambert, GGX visible
    /// normals for conductors. `None` when the draw leaves the upper hemisphere (the path ends:
    /// the BSDF is zero there).
    /// Mirror: `fn bsdf_sample` in shaders/common.wgsl.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: [f32; 2]) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        match *self {
            Bsdf::Diffuse { albedo } => {
                let wi = warp::sample_cosine_hemisphere(u);
                let pdf = warp::cosine_hemisphere_pdf(wi);
                (wi.z > 0.0 && pdf > 0.0).then_some(BsdfSample { wi, weight: albedo, pdf, delta: false })
            }
            Bsdf::Glossy { alpha, f0, masking } => {
                let h = warp::sample_ggx_vndf(wo, alpha, u);
                let wi = warp::reflect(wo, h);
                if wi.z <= 0.0 {
                    return None;
                }
                let pdf = warp::half_to_reflected_pdf(warp::ggx_vndf_pdf(wo, h, alpha), wo, h);
                let g1 = ggx::g1(wo, alpha);
                if !(pdf > 0.0 && pdf.is_finite() && g1 > 0.0) {
                    return None;
                }
                // f cos / pdf = F G2 / G1(wo) for visible-normal sampling.
                let weight = fresnel_schlick_rgb(f0, wo.dot(h)) * (masking.g2(wi, wo, alpha) / g1);
                Some(BsdfSample { wi, weight, pdf, delta: false })
            }
            Bsdf::Mirror { f0 } => {
                let wi = Vec3::new(-wo.x, -wo.y, wo.z);
                Some(BsdfSample { wi, weight: fresnel_schlick_rgb(f0, wo.z), pdf: 0.0, delta: true })
            }
        }
    }
}

/// Power-heuristic weight (exponent 2) of a strategy with density `p_this` against one with
/// `p_other`: `p_this^2 / (p_this^2 + p_other^2)`, in f64 so a sun's density (1e8 and more)
/// cannot overflow, and 0 when both are zero.
/// Mirror: `fn power_heuristic` in shaders/common.wgsl.
#[inline]
pub fn power_heuristic(p_this: f32, p_other: f32) -> f32 {
    let (a, b) = (p_this as f64 * p_this as f64, p_other as f64 * p_other as f64);
    if a + b > 0.0 && (a + b).is_finite() {
        (a / (a + b)) as f32
    } else if a.is_infinite() && !b.is_infinite() {
        1.0
    } else {
        0.0
    }
}
