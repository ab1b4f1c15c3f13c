//! Sun lights in the bake (`bake --split-lights`): the map's lights ([`crate::lights`]) come
//! out as uniform disks and the smooth residual is baked as usual; each disk is then added to
//! every product by an exact quadrature over the disk, with the same kernels the texel sums
//! use:
//! - glossy levels: `sum L (n.l)+ D(h) w / (4 W(alpha))` ([`super::prefilter`]'s hot-part
//!   normalisation), `h = normalize(n + l)`;
//! - mip 0: each cube texel gets the disk's radiance times the share of its solid angle the
//!   disk covers (quadrature points splatted into the texels they fall in, at least
//!   [`MIN_POINTS_PER_TEXEL`] per covered texel);
//! - irradiance cube and SH9: `sum L (n.l)+ w` and `sum L Y_lm(l) w`.
//!
//! The quadrature: points on a Fibonacci spiral over the cap, equal area each (weight
//! `Omega / N`), so a disk far smaller than a lobe is summed to the f32 rounding of its
//! radiance and a disk wider than a lobe to its spiral's resolution.

use crate::image::{HdrImage, Rgb};
use crate::mapping::Layout;
use crate::scene::SunDesc;
use glam::Vec3;
use rayon::prelude::*;

/// Quadrature points of a disk for the glossy levels and the irradiance.
pub const DISK_POINTS: usize = 256;
/// Mip 0's coverage splat puts at least this many points into each covered texel.
pub const MIN_POINTS_PER_TEXEL: usize = 64;
/// Most points of mip 0's splat (a sun covering much of a small face).
const MAX_SPLAT_POINTS: usize = 1 << 22;

/// A uniform disk at infinity, ready to integrate.
#[derive(Clone, Debug)]
pub struct SunDisk {
    pub dir: Vec3,
    pub radiance: Vec3,
    /// `1 - cos` of the half-angle.
    pub one_minus_cos: f64,
    points: Vec<Vec3>,
}

impl SunDisk {
    pub fn new(sun: &SunDesc) -> SunDisk {
        let dir = Vec3::from(sun.direction).normalize_or(Vec3::Y);
        let one_minus_cos = sun.one_minus_cos();
        let mut disk =
            SunDisk { dir, radiance: Vec3::from(sun.radiance).max(Vec3::ZERO), one_minus_cos, points: vec![] };
        disk.points = disk.spiral(DISK_POINTS);
        disk
    }

    pub fn solid_angle(&self) -> f64 {
        std::f64::consts::TAU * self.one_minus_cos
    }

    /// `n` equal-area points over the cap (a Fibonacci spiral).
    fn spiral(&self, n: usize) -> Vec<Vec3> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|k| {
                let one_minus = (k as f64 + 0.5) / n as f64 * self.one_minus_cos;
                let phi = (golden * k as f64).rem_euclid(std::f64::consts::TAU);
                crate::sampling::warp::cone_direction(self.dir, one_minus as f32, phi as f32)
            })
            .collect()
    }

    fn weight(&self) -> f32 {
        (self.solid_angle() / self.points.len() as f64) as f32
    }

    /// The disk's part of the prefiltered radiance at `n` for width `alpha` (> 0), normalised
    /// by the lobe integral `lobe_integral = 4 W(alpha)`.
    pub fn prefiltered(&self, n: Vec3, alpha: f32, lobe_integral: f64) -> Vec3 {
        let w = self.weight() as f64;
        let mut sum = 0.0f64;
        for &l in &self.points {
            let cos = n.dot(l);
            if cos <= 0.0 {
                continue;
            }
            let n_dot_h = ((1.0 + cos) * 0.5).sqrt();
            sum += cos as f64 * ggx_d(n_dot_h, alpha) * w;
        }
        self.radiance * (sum / lobe_integral) as f32
    }

    /// Irradiance the disk gives a surface of normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        let w = self.weight();
        self.radiance * self.points.iter().map(|&l| n.dot(l).max(0.0) * w).sum::<f32>()
    }

    /// The disk's radiance SH9 coefficients.
    pub fn sh_radiance(&self) -> [[f64; 3]; 9] {
        let w = self.weight() as f64;
        let mut out = [[0.0f64; 3]; 9];
        for &l in &self.points {
            let b = super::sh::basis(l);
            for (o, bk) in out.iter_mut().zip(b) {
                for (oc, rc) in o.iter_mut().zip(self.radiance.to_array()) {
                    *oc += bk * rc as f64 * w;
                }
            }
        }
        out
    }

    /// Add the disk to mip 0 (a cube strip): each texel gets the radiance times its covered
    /// share of solid angle.
    pub fn add_to_mip0(&self, strip: &mut HdrImage) {
        let (w, h) = (strip.width(), strip.height());
        let face = h.max(1);
        let texel_omega = 4.0 * std::f64::consts::PI / (6 * face * face) as f64;
        let n = ((MIN_POINTS_PER_TEXEL as f64 * (self.solid_angle() / texel_omega).max(1.0)) as usize)
            .clamp(DISK_POINTS, MAX_SPLAT_POINTS);
        let weight = self.solid_angle() / n as f64;
        let mut acc = vec![0.0f64; w * h];
        for l in self.spiral(n) {
            let (x, y) = Layout::CubeStrip.texel_of_dir(w, h, l);
            acc[y * w + x] += weight;
        }
        let omegas = Layout::CubeStrip.texel_solid_angles(w, h);
        strip.pixels_mut().par_iter_mut().zip(acc.par_iter().zip(omegas.par_iter())).for_each(|(p, (&a, &om))| {
            if a > 0.0 && om > 0.0 {
                add_rgb(p, self.radiance * (a / om) as f32);
            }
        });
    }

    /// Add the disk to a glossy level (a cube strip of width `alpha`).
    pub fn add_to_level(&self, strip: &mut HdrImage, alpha: f32, lobe_integral: f64) {
        let (w, h) = (strip.width(), strip.height());
        strip.pixels_mut().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, p) in row.iter_mut().enumerate() {
                if let Some(n) = Layout::CubeStrip.texel_dir(w, h, x, y) {
                    let add = self.prefiltered(n.normalize(), alpha, lobe_integral);
                    add_rgb(p, add);
                }
            }
        });
    }

    /// Add the disk to an irradiance cube strip.
    pub fn add_to_irradiance(&self, strip: &mut HdrImage) {
        let (w, h) = (strip.width(), strip.height());
        strip.pixels_mut().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, p) in row.iter_mut().enumerate() {
                if let Some(n) = Layout::CubeStrip.texel_dir(w, h, x, y) {
                    add_rgb(p, self.irradiance(n.normalize()));
                }
            }
        });
    }
}

fn add_rgb(p: &mut Rgb, v: Vec3) {
    p[0] += v.x;
    p[1] += v.y;
    p[2] += v.z;
}

/// GGX `D` at `n.h` (f64: the narrowest lobes peak at 1 / (pi alpha^2) ~ 1e7).
fn ggx_d(n_dot_h: f32, alpha: f32) -> f64 {
    let a2 = (alpha as f64).powi(2);
    let c2 = (n_dot_h as f64).powi(2);
    let d = c2 * (a2 - 1.0) + 1.0;
    a2 / (std::f64::consts::PI * d * d)
}

/// The disks of a list of suns.
pub fn disks(suns: &[SunDesc]) -> Vec<SunDisk> {
    suns.iter().map(SunDisk::new).collect()
}

/// The suns' part of the prefiltered radiance at `n` (all disks).
pub fn prefiltered(disks: &[SunDisk], n: Vec3, alpha: f32, lobe_integral: f64) -> Vec3 {
    disks.iter().map(|d| d.prefiltered(n, alpha, lobe_integral)).sum()
}
