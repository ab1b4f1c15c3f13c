//! The GGX (Trowbridge-Reitz) microfacet distribution with Smith masking-shadowing.
//!
//! `alpha` is the GGX width (`alpha = roughness^2` in the roughness parametrisation). Local
//! frame with the normal along +Z. Three masking-shadowing variants are offered, selected with
//! [`Masking`] and shared by the bakes and the tracers: separable Smith `G1(l) G1(v)`,
//! height-correlated Smith (Heitz 2014), and Karis's Schlick-GGX with `k = alpha / 2`.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// GGX normal distribution `D(h)` for a unit half vector in the local frame.
/// Mirror: `fn ggx_d` in shaders/common.wgsl.
#[inline]
pub fn d(h: Vec3, alpha: f32) -> f32 {
    if h.z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    // 1 + cos^2 (a^2 - 1) written as sin^2 + cos^2 a^2 (h is unit): no cancellation near the
    // peak of a narrow lobe, where the textbook form loses all digits.
    let t = (h.x * h.x + h.y * h.y) + h.z * h.z * a2;
    a2 / (PI * t * t)
}

/// Smith `Lambda(w)` for GGX.
/// Mirror: `fn ggx_lambda` in shaders/common.wgsl.
#[inline]
pub fn lambda(w: Vec3, alpha: f32) -> f32 {
    let cos2 = w.z * w.z;
    if cos2 <= 0.0 {
        return f32::INFINITY;
    }
    // sin^2 from the tangent components (w is unit), not 1 - cos^2.
    let tan2 = (w.x * w.x + w.y * w.y) / cos2;
    0.5 * ((1.0 + alpha * alpha * tan2).sqrt() - 1.0)
}

/// Smith masking `G1(w) = 1 / (1 + Lambda(w))` (0 below the horizon).
/// Mirror: `fn ggx_g1` in shaders/common.wgsl.
#[inline]
pub fn g1(w: Vec3, alpha: f32) -> f32 {
    if w.z <= 0.0 {
        return 0.0;
    }
    1.0 / (1.0 + lambda(w, alpha))
}

/// Masking-shadowing variant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Masking {
    /// `G1(l) G1(v)` (Walter et al. 2007).
    #[default]
    Separable,
    /// `1 / (1 + Lambda(l) + Lambda(v))` (Heitz 2014).
    HeightCorrelated,
    /// Schlick-GGX with `k = alpha / 2` per direction (Karis 2013, UE4).
    Karis,
}

impl Masking {
    pub const ALL: [Masking; 3] = [Masking::Separable, Masking::HeightCorrelated, Masking::Karis];

    /// The name on the command line and in plan.json (kebab-case, as serde writes it).
    pub fn name(self) -> &'static str {
        match self {
            Masking::Separable => "separable",
            Masking::HeightCorrelated => "height-correlated",
            Masking::Karis => "karis",
        }
    }

    /// `G2(l, v)` for unit directions in the local frame.
    /// Mirror: `fn ggx_g2` in shaders/common.wgsl.
    pub fn g2(self, l: Vec3, v: Vec3, alpha: f32) -> f32 {
        if l.z <= 0.0 || v.z <= 0.0 {
            return 0.0;
        }
        match self {
            Masking::Separable => g1(l, alpha) * g1(v, alpha),
            Masking::HeightCorrelated => 1.0 / (1.0 + lambda(l, alpha) + lambda(v, alpha)),
            Masking::Karis => {
                let k = alpha * 0.5;
                let g = |c: f32| c / (c * (1.0 - k) + k);
                g(l.z) * g(v.z)
            }
        }
    }
}

/// Schlick's Fresnel weight `(1 - cos)^5` (the part multiplied by `1 - F0`).
/// Mirror: `fn schlick_weight` in shaders/bake.wgsl.
#[inline]
pub fn schlick_weight(cos_theta: f32) -> f32 {
    let m = (1.0 - cos_theta).clamp(0.0, 1.0);
    let m2 = m * m;
    m2 * m2 * m
}

/// Schlick's Fresnel `F0 + (1 - F0) (1 - cos)^5` for one channel.
#[inline]
pub fn fresnel_schlick(f0: f32, cos_theta: f32) -> f32 {
    f0 + (1.0 - f0) * schlick_weight(cos_theta)
}
