//! Summary numbers of a map read in a layout, as `envscope info` prints them and the app's
//! Viewer lists them: luminance range and mean, total power (the integral of luminance over
//! the sphere, with exact texel solid angles), the brightest texel and the special-value
//! counts.
//!
//! Above [`crate::mapping`] (solid angles depend on the layout) and [`crate::image`].

use crate::image::{luminance, sanitize_channel, HdrImage, Rgb};
use crate::mapping::{equirect, Layout};
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

/// The brightest texel (by sanitized luminance).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Brightest {
    pub x: usize,
    pub y: usize,
    /// Unit direction through the texel centre.
    pub direction: [f32; 3],
    /// Sanitized RGB.
    pub value: Rgb,
    pub luminance: f32,
}

/// Summary numbers of an image, as `envscope info` prints them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Statistics {
    pub width: usize,
    pub height: usize,
    pub layout: Layout,
    /// Smallest luminance over finite texels (can be negative).
    pub min: f32,
    /// Largest luminance over finite texels.
    pub max: f32,
    /// Mean luminance over finite texels (a plain texel average, not solid-angle weighted).
    pub mean_luminance: f32,
    /// Integral of sanitized luminance over the sphere, `sum Y * Omega(texel)` (W / sr * sr).
    pub total_power: f64,
    pub brightest: Option<Brightest>,
    pub nan_texels: u64,
    pub inf_texels: u64,
    pub negative_texels: u64,
}

impl Statistics {
    /// Statistics of `img` read in `layout`. Luminance extremes and the mean are over raw
    /// finite texels; total power and the brightest texel use the sanitized values, since they
    /// are what sampling and baking integrate.
    pub fn of(img: &HdrImage, layout: Layout) -> Statistics {
        let (w, h) = (img.width(), img.height());
        let counts = img.count_special();
        let inf_replacement = if counts.pos_inf_texels > 0 { img.max_finite_channel() } else { 0.0 };
        let per_row: Vec<RowStats> =
            (0..h).into_par_iter().map(|y| RowStats::of(img.row(y), y, w, h, layout, inf_replacement)).collect();
        Statistics::from_rows(w, h, layout, &per_row, counts)
    }

    /// The statistics from every row's [`RowStats`] (in row order) and the special counts.
    pub(crate) fn from_rows(
        w: usize,
        h: usize,
        layout: Layout,
        per_row: &[RowStats],
        counts: crate::image::SpecialCounts,
    ) -> Statistics {
        let mut total = RowStats::default();
        for r in per_row {
            total.min = total.min.min(r.min);
            total.max = total.max.max(r.max);
            total.sum += r.sum;
            total.finite += r.finite;
            total.power += r.power;
            if let Some(b) = r.brightest {
                if total.brightest.is_none() || r.brightest_lum > total.brightest_lum {
                    total.brightest_lum = r.brightest_lum;
                    total.brightest = Some(b);
                }
            }
        }
        let brightest = total.brightest.map(|(x, y, value)| Brightest {
            x,
            y,
            direction: layout.texel_dir(w, h, x, y).unwrap_or(Vec3::Y).to_array(),
            value,
            luminance: total.brightest_lum as f32,
        });
        let finite = total.finite.max(1) as f64;
        Statistics {
            width: w,
            height: h,
            layout,
            min: if total.finite > 0 { total.min as f32 } else { 0.0 },
            max: if total.finite > 0 { total.max as f32 } else { 0.0 },
            mean_luminance: (total.sum / finite) as f32,
            total_power: total.power,
            brightest,
            nan_texels: counts.nan_texels,
            inf_texels: counts.inf_texels,
            negative_texels: counts.negative_texels,
        }
    }
}

/// Whether every channel of `row` is finite and non-negative (nearly every row of a real map):
/// one branch-free pass the compiler vectorises.
pub(crate) fn row_is_plain(row: &[Rgb]) -> bool {
    row.iter().fold(true, |all, c| all & c.iter().fold(true, |a, &v| a & (0.0..f32::INFINITY).contains(&v)))
}

impl RowStats {
    /// Row `y` of a `w x h` map in `layout`, +Inf channels read as `inf_replacement`.
    pub(crate) fn of(row: &[Rgb], y: usize, w: usize, h: usize, layout: Layout, inf_replacement: f32) -> RowStats {
        if layout == Layout::Equirect && row_is_plain(row) {
            return RowStats::of_plain_equirect_row(row, y, equirect::texel_solid_angle(w, h, y));
        }
        let mut acc = RowStats::default();
        let equirect_omega = (layout == Layout::Equirect).then(|| equirect::texel_solid_angle(w, h, y));
        let mut lum_sum = 0.0f64;
        for (x, &p) in row.iter().enumerate() {
            let omega = match equirect_omega {
                Some(o) => o,
                None => layout.texel_solid_angle(w, h, x, y),
            };
            if omega == 0.0 {
                continue; // unused cell of a cube cross
            }
            if p.iter().all(|c| c.is_finite()) {
                let y_raw = luminance(p) as f64;
                acc.min = acc.min.min(y_raw);
                acc.max = acc.max.max(y_raw);
                acc.sum += y_raw;
                acc.finite += 1;
            }
            let s = p.map(|c| sanitize_channel(c, inf_replacement));
            let y_s = luminance(s) as f64;
            match equirect_omega {
                Some(_) => lum_sum += y_s,
                None => acc.power += y_s * omega,
            }
            if y_s > acc.brightest_lum || acc.brightest.is_none() {
                acc.brightest_lum = y_s;
                acc.brightest = Some((x, y, s));
            }
        }
        if let Some(omega) = equirect_omega {
            acc.power = lum_sum * omega;
        }
        acc
    }

    /// An equirect row whose texels are all finite and non-negative (nearly every row of a
    /// real map): sanitizing changes nothing, every texel has the row's solid angle, and the
    /// sums run in four lanes.
    pub(crate) fn of_plain_equirect_row(row: &[Rgb], y: usize, omega: f64) -> RowStats {
        const LANES: usize = 4;
        let mut sum = [0.0f64; LANES];
        let mut min = [f64::INFINITY; LANES];
        let mut max = [f64::NEG_INFINITY; LANES];
        let chunks = row.chunks_exact(LANES);
        let tail = chunks.remainder();
        // Finite non-negative channels give no NaN luminance, so plain comparisons are
        // `f64::min` / `max` here and compile to vector minima and maxima (`f64::min`'s NaN
        // rule keeps the lanes scalar).
        for c in chunks {
            for i in 0..LANES {
                let l = luminance(c[i]) as f64;
                sum[i] += l;
                min[i] = if l < min[i] { l } else { min[i] };
                max[i] = if l > max[i] { l } else { max[i] };
            }
        }
        let mut total: f64 = sum.iter().sum();
        let (mut lo, mut hi) =
            (min.iter().copied().fold(f64::INFINITY, f64::min), max.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        for &p in tail {
            let l = luminance(p) as f64;
            total += l;
            lo = lo.min(l);
            hi = hi.max(l);
        }
        let mut acc = RowStats {
            min: lo,
            max: hi,
            sum: total,
            finite: row.len() as u64,
            power: total * omega,
            ..Default::default()
        };
        // The first texel holding the maximum (what the general loop keeps).
        if let Some(x) = row.iter().position(|&p| luminance(p) as f64 == hi) {
            acc.brightest_lum = hi;
            acc.brightest = Some((x, y, row[x]));
        }
        acc
    }
}

/// One row's share of the [`Statistics`].
#[derive(Clone, Copy)]
pub(crate) struct RowStats {
    min: f64,
    max: f64,
    sum: f64,
    finite: u64,
    power: f64,
    brightest_lum: f64,
    brightest: Option<(usize, usize, Rgb)>,
}

impl Default for RowStats {
    fn default() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            sum: 0.0,
            finite: 0,
            power: 0.0,
            brightest_lum: f64::NEG_INFINITY,
            brightest: None,
        }
    }
}

/// The largest finite half float; half outputs clamp to it ([`crate::io::half_clamped`]).
pub const HALF_MAX: f32 = 65504.0;

/// What writing a map as half floats clamps: the texels with a channel above [`HALF_MAX`] and
/// the share of the map's power (luminance x solid angle) they lose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct HalfOverflow {
    pub texels: u64,
    pub power_share: f64,
}

impl HalfOverflow {
    /// Of `img` read in `layout`.
    pub fn of(img: &HdrImage, layout: Layout) -> HalfOverflow {
        let (w, h) = (img.width(), img.height());
        // Most products clamp nothing: a plain scan says so without the solid angles.
        let over = |p: &crate::Rgb| p.iter().any(|&c| sanitize_channel(c, 0.0) > HALF_MAX);
        if !img.pixels().par_iter().any(over) {
            return HalfOverflow::default();
        }
        let omegas = layout.texel_solid_angles(w, h);
        let (texels, lost, total) = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut acc = (0u64, 0.0f64, 0.0f64);
                for (x, &p) in img.row(y).iter().enumerate() {
                    let s = p.map(|c| sanitize_channel(c, 0.0));
                    let omega = omegas[y * w + x];
                    let l = luminance(s) as f64 * omega;
                    acc.2 += l;
                    if s.iter().any(|&c| c > HALF_MAX) {
                        acc.0 += 1;
                        acc.1 += l - luminance(s.map(|c| c.min(HALF_MAX))) as f64 * omega;
                    }
                }
                acc
            })
            .reduce(|| (0, 0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
        HalfOverflow { texels, power_share: if total > 0.0 { lost / total } else { 0.0 } }
    }
}

impl std::fmt::Display for HalfOverflow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} texels above the half-float maximum {HALF_MAX} were clamped to it ({:.4}% of the power)",
            self.texels,
            100.0 * self.power_share
        )
    }
}
