//! Order-2 (9-coefficient) spherical harmonic irradiance (Ramamoorthi and Hanrahan 2001).
//!
//! Basis: the real SH in the usual order `[Y00, Y1-1, Y10, Y11, Y2-2, Y2-1, Y20, Y21, Y22]`
//! with the standard polynomials applied to world `(x, y, z)` (+Y up; the same convention as
//! glTF's `EXT_lights_image_based`): `Y1-1 = c1 y`, `Y10 = c1 z`, `Y11 = c1 x`,
//! `Y2-2 = c2 x y`, `Y2-1 = c2 y z`, `Y20 = c3 (3 z^2 - 1)`, `Y21 = c2 x z`,
//! `Y22 = c4 (x^2 - y^2)`. The map is taken as piecewise constant over its texels and projected
//! exactly: on equirect maps each basis function is integrated analytically over each texel
//! (the integrals separate into a cos(theta) part per row and a phi part per column), so a
//! constant map gives exactly `L00 = L sqrt(4 pi)` and zero elsewhere. Other layouts use 4 x 4
//! sub-texels with exact sub-texel solid angles. Irradiance is `E(n) = sum A_l L_lm Y_lm(n)`
//! with `A = (pi, 2 pi / 3, pi / 4)`.
//!
//! Ringing: a bright sun makes the truncated series negative on the far side. Windowing
//! multiplies band `l` by `exp(-t l (l + 1))` (heat-kernel smoothing); [`Windowing::Auto`]
//! picks the smallest `t` that makes irradiance non-negative on 16384 directions, plus a 5%
//! margin for the directions in between, so a map that does not ring is left untouched.

use crate::image::{sanitize_channel, HdrImage, Rgb};
use crate::mapping::Layout;
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

const C0: f64 = 0.282_094_791_773_878_14;
const C1: f64 = 0.488_602_511_902_919_9;
const C2: f64 = 1.092_548_430_592_079_2;
const C3: f64 = 0.315_391_565_252_520_05;
const C4: f64 = 0.546_274_215_296_039_6;

/// The 9 basis functions at a unit direction.
#[inline]
pub fn basis(d: Vec3) -> [f64; 9] {
    let (x, y, z) = (d.x as f64, d.y as f64, d.z as f64);
    [C0, C1 * y, C1 * z, C1 * x, C2 * x * y, C2 * y * z, C3 * (3.0 * z * z - 1.0), C2 * x * z, C4 * (x * x - y * y)]
}

/// Band of each coefficient.
pub const BAND: [usize; 9] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

/// Cosine-lobe convolution factors per band.
pub const A_HAT: [f64; 3] = [PI, 2.0 * PI / 3.0, PI / 4.0];

/// How ringing is treated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Windowing {
    /// The plain projection.
    None,
    /// The smallest heat-kernel window that keeps irradiance non-negative (default).
    #[default]
    Auto,
    /// A fixed heat-kernel strength `t`.
    Fixed(f64),
}

/// Radiance SH coefficients (RGB) and the window applied for irradiance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ShIrradiance {
    /// Radiance projection coefficients `L_lm`, RGB.
    pub radiance: [[f64; 3]; 9],
    /// Heat-kernel strength used when evaluating irradiance (0: none).
    pub window_t: f64,
    pub seconds: f64,
}

impl ShIrradiance {
    /// Project `img` (read in `layout`, sanitized) onto the basis.
    pub fn project(img: &HdrImage, layout: Layout, windowing: Windowing) -> ShIrradiance {
        let t0 = std::time::Instant::now();
        let (w, h) = (img.width(), img.height());
        let r = img.inf_replacement();
        let equirect = (layout == Layout::Equirect).then(|| EquirectBasisIntegrals::new(w, h));
        let radiance = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut acc = [[0.0f64; 3]; 9];
                for x in 0..w {
                    let b = match &equirect {
                        Some(e) => e.texel(x, y),
                        None => subtexel_basis_integral(layout, w, h, x, y),
                    };
                    let c = img.get(x, y).map(|v| sanitize_channel(v, r) as f64);
                    for (a, bk) in acc.iter_mut().zip(b) {
                        for k in 0..3 {
                            a[k] += bk * c[k];
                        }
                    }
                }
                acc
            })
            .collect::<Vec<_>>()
            // Rows summed in order, not by rayon's reduce (whose tree follows work stealing):
            // the same map projects to the same bits on every run.
            .into_iter()
            .fold([[0.0; 3]; 9], |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    for k in 0..3 {
                        x[k] += y[k];
                    }
                }
                a
            });
        let mut sh = ShIrradiance { radiance, window_t: 0.0, seconds: 0.0 };
        sh.rewindow(windowing);
        sh.seconds = t0.elapsed().as_secs_f64();
        sh
    }

    /// Choose the window again for the current radiance coefficients (after light was added).
    pub fn rewindow(&mut self, windowing: Windowing) {
        self.window_t = match windowing {
            Windowing::None => 0.0,
            Windowing::Fixed(t) => t.max(0.0),
            Windowing::Auto => self.smallest_non_negative_window(),
        };
    }

    /// Irradiance coefficients `A_l w_l L_lm` (what an engine evaluates with the basis).
    pub fn irradiance_coefficients(&self) -> [[f64; 3]; 9] {
        self.coefficients_with_window(self.window_t)
    }

    fn coefficients_with_window(&self, t: f64) -> [[f64; 3]; 9] {
        let mut out = self.radiance;
        for (i, c) in out.iter_mut().enumerate() {
            let l = BAND[i] as f64;
            let f = A_HAT[BAND[i]] * (-t * l * (l + 1.0)).exp();
            for v in c.iter_mut() {
                *v *= f;
            }
        }
        out
    }

    /// Irradiance at unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Rgb {
        eval(&self.irradiance_coefficients(), n).map(|v| v as f32)
    }

    fn smallest_non_negative_window(&self) -> f64 {
        let dirs = fibonacci_sphere(16384);
        let min_at = |t: f64| {
            let c = self.coefficients_with_window(t);
            dirs.iter().map(|&d| eval(&c, d).into_iter().fold(f64::INFINITY, f64::min)).fold(f64::INFINITY, f64::min)
        };
        if min_at(0.0) >= 0.0 {
            return 0.0;
        }
        // Band 0 alone is non-negative for non-negative radiance, so a large t always works.
        let (mut lo, mut hi) = (0.0f64, 0.05f64);
        while min_at(hi) < 0.0 && hi < 100.0 {
            hi *= 2.0;
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if min_at(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi * 1.05
    }
}

/// Exact integrals of the basis over equirect texels. With `c = cos(theta)`, `s = sin(theta)`,
/// `x = s cos(phi)`, `y = c`, `z = s sin(phi)` and `dOmega = dc dphi`, every monomial of degree
/// <= 2 is a product of a `c`-integral (per row) and a `phi`-integral (per column).
struct EquirectBasisIntegrals {
    /// Per row: integrals over c of 1, c, sqrt(1-c^2), c sqrt(1-c^2), 1-c^2, c^2.
    rows: Vec<[f64; 6]>,
    /// Per column: integrals over phi of 1, cos, sin, sin cos, cos^2, sin^2.
    cols: Vec<[f64; 6]>,
}

impl EquirectBasisIntegrals {
    fn new(w: usize, h: usize) -> Self {
        // Antiderivatives in c.
        let fc = |c: f64| -> [f64; 6] {
            let s = (1.0 - c * c).max(0.0).sqrt();
            [
                c,
                c * c / 2.0,
                (c * s + c.clamp(-1.0, 1.0).asin()) / 2.0,
                -(s * s * s) / 3.0,
                c - c * c * c / 3.0,
                c * c * c / 3.0,
            ]
        };
        // Antiderivatives in phi.
        let fp = |p: f64| -> [f64; 6] {
            [
                p,
                p.sin(),
                -p.cos(),
                p.sin().powi(2) / 2.0,
                p / 2.0 + (2.0 * p).sin() / 4.0,
                p / 2.0 - (2.0 * p).sin() / 4.0,
            ]
        };
        let rows = (0..h)
            .map(|y| {
                // c runs from cos(theta_top) down to cos(theta_bottom); integrate upward.
                let c_hi = (PI * y as f64 / h as f64).cos();
                let c_lo = (PI * (y + 1) as f64 / h as f64).cos();
                let (a, b) = (fc(c_hi), fc(c_lo));
                [0, 1, 2, 3, 4, 5].map(|k| a[k] - b[k])
            })
            .collect();
        let cols = (0..w)
            .map(|x| {
                let p0 = 2.0 * PI * (x as f64 / w as f64 - 0.5);
                let p1 = 2.0 * PI * ((x + 1) as f64 / w as f64 - 0.5);
                let (a, b) = (fp(p1), fp(p0));
                [0, 1, 2, 3, 4, 5].map(|k| a[k] - b[k])
            })
            .collect();
        Self { rows, cols }
    }

    #[inline]
    fn texel(&self, x: usize, y: usize) -> [f64; 9] {
        let [one_c, c, s, cs, ss, cc] = self.rows[y];
        let [one_p, cos, sin, sincos, cos2, sin2] = self.cols[x];
        // x = s cos, y = c, z = s sin.
        let i_1 = one_c * one_p;
        let i_x = s * cos;
        let i_y = c * one_p;
        let i_z = s * sin;
        let i_xy = cs * cos;
        let i_yz = cs * sin;
        let i_xz = ss * sincos;
        let i_xx = ss * cos2;
        let i_yy = cc * one_p;
        let i_zz = ss * sin2;
        [
            C0 * i_1,
            C1 * i_y,
            C1 * i_z,
            C1 * i_x,
            C2 * i_xy,
            C2 * i_yz,
            C3 * (3.0 * i_zz - i_1),
            C2 * i_xz,
            C4 * (i_xx - i_yy),
        ]
    }
}

/// Basis integrals over a texel of any layout by 4 x 4 sub-texels with exact solid angles.
fn subtexel_basis_integral(layout: Layout, w: usize, h: usize, x: usize, y: usize) -> [f64; 9] {
    const K: usize = 4;
    let (fw, fh) = (w * K, h * K);
    let mut out = [0.0f64; 9];
    for sy in 0..K {
        for sx in 0..K {
            let (fx, fy) = (x * K + sx, y * K + sy);
            let omega = layout.texel_solid_angle(fw, fh, fx, fy);
            if omega <= 0.0 {
                continue;
            }
            let Some(d) = layout.texel_dir(fw, fh, fx, fy) else { continue };
            for (o, b) in out.iter_mut().zip(basis(d)) {
                *o += b * omega;
            }
        }
    }
    out
}

fn eval(coeffs: &[[f64; 3]; 9], n: Vec3) -> [f64; 3] {
    let b = basis(n);
    let mut out = [0.0; 3];
    for (c, y) in coeffs.iter().zip(b) {
        for k in 0..3 {
            out[k] += c[k] * y;
        }
    }
    out
}

/// `n` well-spread unit directions (Fibonacci lattice).
pub fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vec3::new((r * phi.cos()) as f32, y as f32, (r * phi.sin()) as f32)
        })
        .collect()
}
