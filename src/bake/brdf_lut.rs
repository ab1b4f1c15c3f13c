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

use crate::brdf::ggx::{self, schlick_weight, Masking};
use crate::image::HdrImage;
use crate::sampling::warp;
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

/// `(scale, bias)` at one `NdotV` and roughness with `samples` Hammersley points.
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
