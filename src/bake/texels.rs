//! Exact convolutions over every texel of a (sanitized) map: the cosine lobe for irradiance
//! and the GGX lobe for prefiltered radiance. A texel is its centre direction, exact solid
//! angle and radiance.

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

/// Directions, solid angles and radiance of every texel of a (sanitized) image, for exact
/// convolution.
pub struct TexelSet {
    dirs: Vec<Vec3>,
    omega: Vec<f64>,
    radiance: Vec<Rgb>,
}

impl TexelSet {
    /// Every texel of `img` that covers the sphere.
    pub fn new(img: &HdrImage, layout: Layout) -> TexelSet {
        let (w, h) = (img.width(), img.height());
        let mut set = TexelSet { dirs: Vec::new(), omega: Vec::new(), radiance: Vec::new() };
        for y in 0..h {
            for x in 0..w {
                let omega = layout.texel_solid_angle(w, h, x, y);
                if let (Some(d), true) = (layout.texel_dir(w, h, x, y), omega > 0.0) {
                    set.dirs.push(d);
                    set.omega.push(omega);
                    set.radiance.push(img.get(x, y));
                }
            }
        }
        set
    }

    /// Irradiance `sum L max(0, n.w) omega` at unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Rgb {
        let mut acc = [0.0f64; 3];
        for ((d, o), c) in self.dirs.iter().zip(&self.omega).zip(&self.radiance) {
            let cos = n.dot(*d);
            if cos > 0.0 {
                let wgt = cos as f64 * o;
                for k in 0..3 {
                    acc[k] += c[k] as f64 * wgt;
                }
            }
        }
        acc.map(|v| v as f32)
    }

    /// `sum L cos D omega / sum cos D omega` at normal `n`.
    pub fn prefiltered(&self, n: Vec3, alpha: f32) -> Rgb {
        let alpha = alpha.max(warp::MIN_ALPHA);
        let mut num = [0.0f64; 3];
        let mut den = 0.0f64;
        for ((d, o), c) in self.dirs.iter().zip(&self.omega).zip(&self.radiance) {
            let cos = n.dot(*d);
            if cos <= 0.0 {
                continue;
            }
            let wgt = cos as f64 * d_of_cos(cos, alpha) * o;
            for ch in 0..3 {
                num[ch] += c[ch] as f64 * wgt;
            }
            den += wgt;
        }
        if den > 0.0 {
            num.map(|v| (v / den) as f32)
        } else {
            [0.0; 3]
        }
    }
}
