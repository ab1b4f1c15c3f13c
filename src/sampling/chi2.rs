//! Pearson chi-square goodness-of-fit test for direction samplers, after Mitsuba 3's
//! `chi2.py`.
//!
//! The sphere is cut into a grid of `cos(theta)` x `phi` cells (theta from +Y, phi =
//! atan2(z, x) in `[-pi, pi)`, i.e. the equirect convention), so every cell has the same
//! solid angle. Samples are histogrammed; expected cell probabilities come either from
//! integrating the pdf numerically over each cell ([`expected_numeric`], for smooth pdfs) or,
//! for piecewise-constant equirect samplers, exactly from each texel's probability and extent
//! ([`expected_equirect_texels`]). Cells expecting fewer than 5 samples are pooled into one;
//! a sample in a cell with zero expectation fails the test outright. Everything is f64; the
//! p-value is the regularized upper incomplete gamma function. With several tests, each is run
//! at the Sidak-corrected level `1 - (1 - alpha)^(1/m)`.

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

/// The cell grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Grid {
    pub cos_theta_bins: usize,
    pub phi_bins: usize,
}

impl Default for Grid {
    /// 51 x 101, odd so no cell boundary sits on the equator or the seam's opposite.
    fn default() -> Self {
        Grid { cos_theta_bins: 51, phi_bins: 101 }
    }
}

impl Grid {
    pub fn cells(&self) -> usize {
        self.cos_theta_bins * self.phi_bins
    }

    /// Cell index of a direction (need not be normalized).
    #[inline]
    pub fn cell(&self, d: Vec3) -> usize {
        let d = d.as_dvec3().normalize_or(glam::DVec3::Y);
        let ct = ((1.0 - d.y) * 0.5 * self.cos_theta_bins as f64) as usize;
        let phi = d.z.atan2(d.x);
        let p = ((phi + PI) / (2.0 * PI) * self.phi_bins as f64) as usize;
        ct.min(self.cos_theta_bins - 1) * self.phi_bins + p.min(self.phi_bins - 1)
    }

    /// Bounds of cell `(row, col)`: `cos(theta)` from `c_hi` down to `c_lo`, `phi` from
    /// `p0` to `p1`.
    pub fn bounds(&self, row: usize, col: usize) -> (f64, f64, f64, f64) {
        let c_hi = 1.0 - 2.0 * row as f64 / self.cos_theta_bins as f64;
        let c_lo = 1.0 - 2.0 * (row + 1) as f64 / self.cos_theta_bins as f64;
        let p0 = -PI + 2.0 * PI * col as f64 / self.phi_bins as f64;
        let p1 = -PI + 2.0 * PI * (col + 1) as f64 / self.phi_bins as f64;
        (c_hi, c_lo, p0, p1)
    }
}

/// Histogram of directions over the grid.
pub fn histogram(grid: &Grid, dirs: &[Vec3]) -> Vec<f64> {
    dirs.par_chunks(1 << 16)
        .map(|chunk| {
            let mut h = vec![0.0f64; grid.cells()];
            for &d in chunk {
                h[grid.cell(d)] += 1.0;
            }
            h
        })
        .reduce(
            || vec![0.0; grid.cells()],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        )
}

/// Expected cell probabilities by midpoint quadrature of `pdf` (per steradian) on
/// `sub_cos x sub_phi` points per cell, uniform in `(cos theta, phi)` and so in solid angle.
/// Peaked pdfs (narrow GGX lobes around the pole) want many points in `cos theta`.
pub fn expected_numeric(grid: &Grid, (sub_cos, sub_phi): (usize, usize), pdf: impl Fn(Vec3) -> f64 + Sync) -> Vec<f64> {
    let cell_omega = 4.0 * PI / grid.cells() as f64;
    (0..grid.cells())
        .into_par_iter()
        .map(|i| {
            let (c_hi, c_lo, p0, p1) = grid.bounds(i / grid.phi_bins, i % grid.phi_bins);
            let mut sum = 0.0;
            for a in 0..sub_cos {
                let c = c_hi + (c_lo - c_hi) * (a as f64 + 0.5) / sub_cos as f64;
                let s = (1.0 - c * c).max(0.0).sqrt();
                for b in 0..sub_phi {
                    let phi = p0 + (p1 - p0) * (b as f64 + 0.5) / sub_phi as f64;
                    sum += pdf(Vec3::new((s * phi.cos()) as f32, c as f32, (s * phi.sin()) as f32));
                }
            }
            sum / (sub_cos * sub_phi) as f64 * cell_omega
        })
        .collect()
}

/// How a piecewise-constant equirect sampler spreads a texel's probability inside it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WithinTexel {
    /// Uniform in solid angle (`cos(theta)` and `phi` uniform): the `env` sampler.
    SolidAngle,
    /// Uniform in `(theta, phi)`, i.e. in equirect uv: the `env-classic` sampler.
    Uv,
}

/// Exact expected cell probabilities for a sampler that picks equirect texel `(x, y)` of a
/// `w x h` grid with probability `prob(x, y)` and spreads it inside the texel as `within`
/// says: each texel's probability is split over the cells it overlaps in proportion to the
/// overlap's measure.
pub fn expected_equirect_texels(
    grid: &Grid,
    w: usize,
    h: usize,
    within: WithinTexel,
    prob: impl Fn(usize, usize) -> f64 + Sync,
) -> Vec<f64> {
    let theta_bins = grid.cos_theta_bins;
    let phi_bins = grid.phi_bins;
    // Row overlaps are the same for every column: fractions of each texel row per cell row.
    let row_parts: Vec<Vec<(usize, f64)>> = (0..h)
        .map(|y| {
            let t0 = PI * y as f64 / h as f64;
            let t1 = PI * (y + 1) as f64 / h as f64;
            let (c_top, c_bot) = (t0.cos(), t1.cos());
            let mut parts = Vec::new();
            let r0 = (((1.0 - c_top) * 0.5 * theta_bins as f64).floor() as usize).min(theta_bins - 1);
            let r1 = (((1.0 - c_bot) * 0.5 * theta_bins as f64).ceil() as usize).clamp(r0 + 1, theta_bins);
            for r in r0..r1 {
                let (g_hi, g_lo, _, _) = grid.bounds(r, 0);
                let frac = match within {
                    WithinTexel::SolidAngle => {
                        let hi = c_top.min(g_hi);
                        let lo = c_bot.max(g_lo);
                        ((hi - lo) / (c_top - c_bot)).max(0.0)
                    }
                    WithinTexel::Uv => {
                        let (a0, a1) = (g_hi.clamp(-1.0, 1.0).acos(), g_lo.clamp(-1.0, 1.0).acos());
                        let lo = t0.max(a0);
                        let hi = t1.min(a1);
                        ((hi - lo) / (t1 - t0)).max(0.0)
                    }
                };
                if frac > 0.0 {
                    parts.push((r, frac));
                }
            }
            parts
        })
        .collect();
    // Column overlaps: texel x covers phi in [2 pi x / w - pi, ...], the grid's phi starts at -pi.
    let col_parts: Vec<Vec<(usize, f64)>> = (0..w)
        .map(|x| {
            let a0 = x as f64 / w as f64;
            let a1 = (x + 1) as f64 / w as f64;
            let c0 = ((a0 * phi_bins as f64).floor() as usize).min(phi_bins - 1);
            let c1 = ((a1 * phi_bins as f64).ceil() as usize).clamp(c0 + 1, phi_bins);
            (c0..c1)
                .filter_map(|c| {
                    let g0 = c as f64 / phi_bins as f64;
                    let g1 = (c + 1) as f64 / phi_bins as f64;
                    let f = (a1.min(g1) - a0.max(g0)) / (a1 - a0);
                    (f > 0.0).then_some((c, f))
                })
                .collect()
        })
        .collect();
    (0..h)
        .into_par_iter()
        .map(|y| {
            let mut e = vec![0.0f64; grid.cells()];
            for (x, cols) in col_parts.iter().enumerate() {
                let p = prob(x, y);
                if p == 0.0 {
                    continue;
                }
                for &(r, fr) in &row_parts[y] {
                    for &(c, fc) in cols {
                        e[r * phi_bins + c] += p * fr * fc;
                    }
                }
            }
            e
        })
        .reduce(
            || vec![0.0; grid.cells()],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        )
}

/// Result of one test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Chi2Result {
    pub statistic: f64,
    pub dof: usize,
    pub p_value: f64,
    /// Significance level the p-value was compared with (after the Sidak correction).
    pub significance: f64,
    /// The test ran (at least one degree of freedom) and its p-value clears the significance.
    pub pass: bool,
    /// Whether the test could decide at all: without a degree of freedom (too few samples, or
    /// every cell pooled) there is no verdict, and `pass` is false.
    pub has_verdict: bool,
    /// Cells that expected fewer than 5 samples and were pooled.
    pub pooled_cells: usize,
    /// Why the test failed without a p-value (samples where none were expected), or why it has
    /// no verdict.
    pub reason: Option<String>,
}

/// Sidak-corrected per-test level for `tests` tests at family-wise level `alpha`.
pub fn sidak(alpha: f64, tests: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / tests.max(1) as f64)
}

/// Pearson test of `observed` counts (total `n`) against cell probabilities `expected_prob`.
pub fn test(observed: &[f64], expected_prob: &[f64], alpha: f64, tests: usize) -> Chi2Result {
    assert_eq!(observed.len(), expected_prob.len());
    let n: f64 = observed.iter().sum();
    let significance = sidak(alpha, tests);
    let total_prob: f64 = expected_prob.iter().sum();
    let mut stat = 0.0;
    let mut bins = 0usize;
    let mut pooled_obs = 0.0;
    let mut pooled_exp = 0.0;
    let mut pooled_cells = 0;
    for (&o, &p) in observed.iter().zip(expected_prob) {
        let e = p / total_prob * n;
        if e <= 0.0 {
            if o > 0.0 {
                return Chi2Result {
                    statistic: f64::INFINITY,
                    dof: 0,
                    p_value: 0.0,
                    significance,
                    pass: false,
                    has_verdict: true,
                    pooled_cells: 0,
                    reason: Some(format!("{o} samples in a cell with zero expected probability")),
                };
            }
            continue;
        }
        if e < 5.0 {
            pooled_obs += o;
            pooled_exp += e;
            pooled_cells += 1;
        } else {
            stat += (o - e) * (o - e) / e;
            bins += 1;
        }
    }
    // The pooled cells form one bin even if it still expects fewer than 5: dropping it would
    // hide a sampler that piles samples where almost none are expected.
    if pooled_exp > 0.0 {
        stat += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
        bins += 1;
    }
    let dof = bins.saturating_sub(1);
    if dof == 0 {
        // One bin: nothing to compare. Once the likeliest cell expects 5 samples it is a bin of
        // its own beside the pooled rest.
        let p_max = expected_prob.iter().copied().fold(0.0, f64::max) / total_prob;
        let reason = if p_max >= 1.0 || p_max.is_nan() || p_max <= 0.0 {
            "no verdict: the expected distribution puts everything in one cell".to_string()
        } else {
            format!("too few samples for a verdict ({n} given): need about {}", (5.0 / p_max).ceil())
        };
        return Chi2Result {
            statistic: stat,
            dof,
            p_value: f64::NAN,
            significance,
            pass: false,
            has_verdict: false,
            pooled_cells,
            reason: Some(reason),
        };
    }
    let p_value = gamma_q(dof as f64 / 2.0, stat / 2.0);
    Chi2Result {
        statistic: stat,
        dof,
        p_value,
        significance,
        pass: p_value > significance,
        has_verdict: true,
        pooled_cells,
        reason: None,
    }
}

/// `ln Gamma(x)` (Lanczos, g = 7, n = 9), accurate to ~1e-15 for x > 0.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, &c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized upper incomplete gamma `Q(a, x) = 1 - P(a, x)` (series for x < a + 1,
/// Lentz continued fraction otherwise).
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if !x.is_finite() {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..100_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        let p = sum * (-x + a * x.ln() - gln).exp();
        (1.0 - p).clamp(0.0, 1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..100_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        ((-x + a * x.ln() - gln).exp() * h).clamp(0.0, 1.0)
    }
}
