//! Lights in an HDRI: finding the sun and studio lights of a map, measuring them (direction,
//! size, strength, colour, clipping) and extracting them as analytic sun lights plus a
//! residual map.
//!
//! ## The rule (documented in the README's "Lights" section)
//! With `Y` the sanitized luminance and `m` the solid-angle-weighted median of `Y` over the
//! sphere:
//! 1. **Candidates**: texels with `Y > threshold_ratio * m` (64, i.e. 6 EV over the median).
//! 2. **Regions**: connected components of candidates on the sphere (8-connected; an equirect
//!    region that wraps the `u = 0/1` seam or covers a pole is one region: rows wrap, and the
//!    top and bottom rows connect across the pole).
//! 3. **Local background** `b`: the median `Y` of a ring of texels around the region (from 2
//!    texel pitches outside its angular radius out to twice that, at least 4 pitches wide),
//!    leaving out every candidate texel.
//! 4. A region is a **light** when its peak is at least `min_contrast` (16) times `b`, its
//!    power above the background `sum (Y - b) * Omega` is at least `min_power_share` (1%) of the
//!    map's total power, and it is compact: at most `max_solid_angle_sr` (0.6 sr, a cone of
//!    about 25 degrees half-angle). An overcast sky has no region that passes (no texel is 64x
//!    its median, or the bright part is broad); a clear sky has its sun; a studio one region
//!    per softbox.
//!
//! ## What each light reports
//! `direction` is the power-weighted centroid (weights `(Y - b) Omega`, so a seam-crossing
//! region averages correctly); `elevation_deg = asin(d.y)`, `azimuth_deg = atan2(d.z, d.x)`
//! (0 along +X, 90 along +Z, so equirect `u = azimuth / 360 + 0.5`). `solid_angle_sr` is that of
//! a uniform disk with the light's peak radiance above the background and the same power
//! (`power / (peak - b)`): exact for a disk covering whole texels, and never smaller than the
//! texels' own area would allow for a disk below a texel. `power` is luminance x steradian
//! above the background (the unit of `info`'s `total_power`); `irradiance_share` is its share
//! of the irradiance on a surface facing it. `color` is the rgb power above the background
//! normalised to luminance 1, with a correlated colour temperature when it lies within
//! [`DUV_LIMIT`] of the Planckian locus (CIE 1960 uv; Krystek's approximation, 1000-15000 K).
//!
//! ## Clipping
//! A camera that saturates records the light's core as one plateau value instead of a peaked
//! profile. A light is `clipped` when at least 3 texels and at least half of its core (texels
//! at half its peak above the background or more) have a largest channel within
//! [`LightRule::clip_tolerance`] (0.5%) of the region's largest channel. (A perfectly flat
//! synthetic disk therefore reads as clipped; no camera records one.)
//!
//! ## Extraction
//! [`Detection::residual`] replaces each light's texels by its background (the ring's mean
//! colour at luminance `b`), so that the residual's power plus the lights' power is the map's
//! total power exactly (up to rounding).
//!
//! Conventions are the crate's: right-handed, +Y up, radiance in linear Rec. 709.

use crate::image::{luminance, sanitize_channel, HdrImage, Rgb};
use crate::mapping::{equirect, Layout};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Largest distance from the Planckian locus (CIE 1960 uv) at which a colour temperature is
/// reported.
pub const DUV_LIMIT: f64 = 0.02;

/// The detection rule's constants (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightRule {
    pub threshold_ratio: f64,
    pub min_contrast: f64,
    pub min_power_share: f64,
    pub max_solid_angle_sr: f64,
    pub clip_tolerance: f32,
}

impl Default for LightRule {
    fn default() -> Self {
        LightRule {
            threshold_ratio: 64.0,
            min_contrast: 16.0,
            min_power_share: 0.01,
            max_solid_angle_sr: 0.6,
            clip_tolerance: 0.005,
        }
    }
}

/// One light found in a map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Unit vector toward the light (power-weighted centroid).
    pub direction: [f64; 3],
    pub elevation_deg: f64,
    pub azimuth_deg: f64,
    /// Solid angle of the equivalent uniform disk (see the module docs).
    pub solid_angle_sr: f64,
    /// Angular diameter of a disk with that solid angle.
    pub angular_diameter_deg: f64,
    /// Texels of the region.
    pub texels: usize,
    pub peak_luminance: f64,
    /// Solid-angle-weighted mean radiance of the region's texels.
    pub mean_radiance: [f64; 3],
    /// Local background luminance `b`.
    pub background_luminance: f64,
    /// Radiance the residual puts in the region (the ring's mean colour at luminance `b`).
    pub background_radiance: [f64; 3],
    /// Luminance x steradian above the background.
    pub power: f64,
    /// `power` / the map's total power.
    pub power_share: f64,
    /// Share of the irradiance on a surface facing the light that comes from it.
    pub irradiance_share: f64,
    /// RGB power above the background, normalised to luminance 1.
    pub color: [f64; 3],
    /// Correlated colour temperature when the colour is near the Planckian locus.
    pub cct_kelvin: Option<f64>,
    /// Distance from the Planckian locus in CIE 1960 uv (signed: positive above the locus).
    pub duv: Option<f64>,
    pub clipped: bool,
    /// The plateau value (largest channel) when clipped.
    pub clip_value: Option<f64>,
    /// Share of the region's texels on the plateau.
    pub clipped_fraction: f64,
}

impl Light {
    /// RGB radiance of a uniform disk with this light's solid angle and rgb power above the
    /// background: what a sun light of `angular_diameter_deg` needs to carry the same power.
    pub fn disk_radiance(&self) -> [f64; 3] {
        let scale = if self.solid_angle_sr > 0.0 { self.power / self.solid_angle_sr } else { 0.0 };
        self.color.map(|c| c * scale)
    }

    /// The light as a scene sun light: a uniform disk of its angular diameter and
    /// [`Light::disk_radiance`] toward its direction.
    pub fn sun_desc(&self) -> crate::scene::SunDesc {
        crate::scene::SunDesc {
            direction: self.direction.map(|c| c as f32),
            angular_diameter_deg: self.angular_diameter_deg as f32,
            radiance: self.disk_radiance().map(|c| c as f32),
        }
    }
}

/// A region above the threshold that is not a light, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    pub texels: usize,
    pub direction: [f64; 3],
    pub reason: String,
}

/// What `envscope lights` reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightReport {
    pub width: usize,
    pub height: usize,
    pub layout: Layout,
    pub rule: LightRule,
    /// Integral of sanitized luminance over the sphere (as `info`).
    pub total_power: f64,
    /// log2 of robust max / robust min luminance (see [`dynamic_range_ev`]).
    pub dynamic_range_ev: f64,
    /// Solid-angle-weighted median luminance.
    pub median_luminance: f64,
    /// Candidate threshold `threshold_ratio * median`.
    pub threshold: f64,
    /// Sorted by power, largest first.
    pub lights: Vec<Light>,
    /// The largest regions above the threshold that were not lights (at most 8).
    pub rejected: Vec<Rejected>,
    /// Power of the residual: `total_power - sum of the lights' power`.
    pub residual_power: f64,
    pub seconds: f64,
}

impl LightReport {
    /// The lights as scene sun lights.
    pub fn suns(&self) -> Vec<crate::scene::SunDesc> {
        self.lights.iter().map(Light::sun_desc).collect()
    }

    /// One sentence per clipped light, as the CLI and the app say it.
    pub fn clipping_warnings(&self) -> Vec<String> {
        self.lights
            .iter()
            .enumerate()
            .filter(|(_, l)| l.clipped)
            .map(|(i, l)| {
                format!(
                    "{} is clipped at {}: {:.0}% of its texels sit on that plateau, so its true strength is unknown",
                    light_name(i, l),
                    (l.clip_value.unwrap_or(0.0) * 1e3).round() / 1e3,
                    100.0 * l.clipped_fraction
                )
            })
            .collect()
    }
}

/// "the sun" for the most powerful light when it is under 3 degrees across, else "light N".
pub fn light_name(index: usize, light: &Light) -> String {
    if index == 0 && light.angular_diameter_deg < 3.0 {
        "the sun".into()
    } else {
        format!("light {}", index + 1)
    }
}

/// A detection: the report and each light's texels, for extraction and drawing.
#[derive(Clone, Debug)]
pub struct Detection {
    pub report: LightReport,
    /// Texel indices (row-major) of each light, in the report's order.
    pub members: Vec<Vec<u32>>,
}

/// The texel grid of a map: solid angles, directions and neighbours in any layout.
struct Grid {
    width: usize,
    height: usize,
    layout: Layout,
    /// Per texel for non-equirect layouts, per row for equirect.
    omega: Vec<f64>,
    /// Equirect only: `(cos phi, sin phi)` per column and `(sin theta, cos theta)` per row, so
    /// that a texel's direction costs no trigonometry (a 16K map's scans visit 134 M texels).
    columns: Vec<(f64, f64)>,
    rows: Vec<(f64, f64)>,
}

/// One row of a [`Grid`] (see [`Grid::row`]).
struct GridRow<'a> {
    grid: &'a Grid,
    y: usize,
    start: usize,
}

impl GridRow<'_> {
    #[inline]
    fn omega(&self, x: usize) -> f64 {
        if self.grid.layout == Layout::Equirect {
            self.grid.omega[self.y]
        } else {
            self.grid.omega[self.start + x]
        }
    }

    #[inline]
    fn dir(&self, x: usize) -> Option<DVec3> {
        if self.grid.layout == Layout::Equirect {
            let ((c, s), (st, ct)) = (self.grid.columns[x], self.grid.rows[self.y]);
            return Some(DVec3::new(st * c, ct, st * s));
        }
        self.grid.dir(self.start + x)
    }
}

impl Grid {
    fn new(width: usize, height: usize, layout: Layout) -> Grid {
        let (omega, columns, rows) = if layout == Layout::Equirect {
            let columns = (0..width)
                .map(|x| {
                    let d = equirect::uv_to_dir_f64((x as f64 + 0.5) / width as f64, 0.5);
                    (d.x, d.z)
                })
                .collect();
            let rows = (0..height)
                .map(|y| {
                    let theta = std::f64::consts::PI * (y as f64 + 0.5) / height as f64;
                    theta.sin_cos()
                })
                .collect();
            ((0..height).map(|y| equirect::texel_solid_angle(width, height, y)).collect(), columns, rows)
        } else {
            (layout.texel_solid_angles(width, height), Vec::new(), Vec::new())
        };
        Grid { width, height, layout, omega, columns, rows }
    }

    #[inline]
    fn omega(&self, i: usize) -> f64 {
        if self.layout == Layout::Equirect {
            self.omega[i / self.width]
        } else {
            self.omega[i]
        }
    }

    #[inline]
    fn dir(&self, i: usize) -> Option<DVec3> {
        let (x, y) = (i % self.width, i / self.width);
        if self.layout == Layout::Equirect {
            let ((c, s), (st, ct)) = (self.columns[x], self.rows[y]);
            return Some(DVec3::new(st * c, ct, st * s));
        }
        if self.omega[i] <= 0.0 {
            return None;
        }
        self.layout.texel_dir(self.width, self.height, x, y).map(|d| d.as_dvec3().normalize())
    }

    /// Row `y`: its texels' solid angles and directions without a division per texel.
    #[inline]
    fn row(&self, y: usize) -> GridRow<'_> {
        GridRow { grid: self, y, start: y * self.width }
    }

    /// The texel indices that can lie within `angle` (radians) of the unit direction `centre`:
    /// on equirect maps the rows whose polar angle is within `angle` of the centre's (a texel's
    /// angular distance from it is at least their difference), one row of margin either side;
    /// every texel otherwise.
    fn within(&self, centre: DVec3, angle: f64) -> std::ops::Range<usize> {
        let all = 0..self.width * self.height;
        if self.layout != Layout::Equirect || angle >= std::f64::consts::PI || self.height == 0 {
            return all;
        }
        let theta = centre.y.clamp(-1.0, 1.0).acos();
        let rows_per_radian = self.height as f64 / std::f64::consts::PI;
        let first = ((theta - angle) * rows_per_radian).floor() - 1.0;
        let last = ((theta + angle) * rows_per_radian).ceil() + 1.0;
        let (y0, y1) = (first.max(0.0) as usize, (last.max(0.0) as usize).min(self.height));
        y0.min(y1) * self.width..y1 * self.width
    }

    /// Angular pitch of a texel (radians), for ring sizes.
    fn pitch(&self) -> f64 {
        (4.0 * std::f64::consts::PI / (self.width * self.height).max(1) as f64).sqrt()
    }

    /// The 8 neighbours of texel `i` on the sphere (may repeat).
    fn neighbours(&self, i: usize, out: &mut Vec<usize>) {
        out.clear();
        let (w, h) = (self.width, self.height);
        let (x, y) = (i % w, i / w);
        if self.layout == Layout::Equirect {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let ny = y as i64 + dy;
                    let mut nx = (x as i64 + dx).rem_euclid(w as i64);
                    let ny = if ny < 0 || ny >= h as i64 {
                        // Across the pole: the same row, half a turn round.
                        nx = (nx + w as i64 / 2).rem_euclid(w as i64);
                        y as i64
                    } else {
                        ny
                    };
                    out.push(ny as usize * w + nx as usize);
                }
            }
            return;
        }
        let Some(d) = self.dir(i) else { return };
        let d = d.as_vec3();
        let (t, b) = crate::sampling::warp::frame(d);
        let step = (self.omega[i].sqrt() as f32).max(1e-6);
        for (a, c) in
            [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
        {
            let nd = (d + step * (a * t + c * b)).normalize();
            let (nx, ny) = self.layout.texel_of_dir(w, h, nd);
            let j = ny * w + nx;
            if j != i {
                out.push(j);
            }
        }
    }
}

/// The solid-angle-weighted quantile `q` of positive luminances, from a log2 histogram of
/// 1/32-EV bins (within 2.2% of the exact quantile); `zero_weight` is the solid angle of texels
/// at 0, which count below every positive value.
fn weighted_quantile(hist: &[f64], zero_weight: f64, q: f64) -> f64 {
    let total: f64 = zero_weight + hist.iter().sum::<f64>();
    if total <= 0.0 {
        return 0.0;
    }
    let target = q * total;
    if target <= zero_weight {
        return 0.0;
    }
    let mut acc = zero_weight;
    for (k, &h) in hist.iter().enumerate() {
        acc += h;
        if acc >= target {
            return hist_value(k);
        }
    }
    hist_value(hist.len() - 1)
}

const HIST_MIN_EV: f64 = -100.0;
const HIST_BINS_PER_EV: f64 = 32.0;
const HIST_BINS: usize = (260.0 * HIST_BINS_PER_EV) as usize;

fn hist_bin(y: f64) -> usize {
    (((y.log2() - HIST_MIN_EV) * HIST_BINS_PER_EV).max(0.0) as usize).min(HIST_BINS - 1)
}

fn hist_value(bin: usize) -> f64 {
    ((bin as f64 + 0.5) / HIST_BINS_PER_EV + HIST_MIN_EV).exp2()
}

/// Rank of the texel that sets the robust maximum: the 4th brightest, so that up to three
/// hot pixels do not set the dynamic range.
pub const ROBUST_MAX_RANK: usize = 4;
/// Share of the sphere (by solid angle) below the robust minimum.
pub const ROBUST_MIN_QUANTILE: f64 = 0.001;

/// log2 of the robust max (the [`ROBUST_MAX_RANK`]th brightest texel) over the robust min (the
/// [`ROBUST_MIN_QUANTILE`] solid-angle quantile of positive luminance); 0 for a black map.
fn dynamic_range_ev(lum: &[f32], hist: &[f64]) -> f64 {
    let mut top = [0.0f32; ROBUST_MAX_RANK];
    for &y in lum {
        if y > top[ROBUST_MAX_RANK - 1] {
            top[ROBUST_MAX_RANK - 1] = y;
            top.sort_by(|a, b| b.total_cmp(a));
        }
    }
    let robust_max = top[ROBUST_MAX_RANK - 1] as f64;
    let robust_min = weighted_quantile(hist, 0.0, ROBUST_MIN_QUANTILE);
    if robust_max > 0.0 && robust_min > 0.0 {
        (robust_max / robust_min).log2().max(0.0)
    } else {
        0.0
    }
}

fn median_of(values: &mut [f32]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *m as f64
}

/// Find the lights of `img` read in `layout` with the default rule.
pub fn detect(img: &HdrImage, layout: Layout) -> Detection {
    detect_with(img, layout, &LightRule::default())
}

/// Find the lights of `img` read in `layout` (see the module docs for the rule).
pub fn detect_with(img: &HdrImage, layout: Layout, rule: &LightRule) -> Detection {
    let t0 = std::time::Instant::now();
    let (w, h) = (img.width(), img.height());
    let grid = Grid::new(w, h, layout);
    let inf = img.inf_replacement();
    let sanitized = |p: &Rgb| p.map(|c| sanitize_channel(c, inf));
    let lum: Vec<f32> = img.pixels().par_iter().map(|p| luminance(sanitized(p))).collect();

    // Total power and the luminance histogram in one parallel pass.
    let (total_power, zero_weight, hist) = lum
        .par_chunks(w.max(1))
        .enumerate()
        .fold(
            || (0.0f64, 0.0f64, vec![0.0f64; HIST_BINS]),
            |(mut power, mut zero, mut hist), (y, row)| {
                let texels = grid.row(y);
                for (x, &l) in row.iter().enumerate() {
                    let om = texels.omega(x);
                    if om <= 0.0 {
                        continue;
                    }
                    power += l as f64 * om;
                    if l > 0.0 {
                        hist[hist_bin(l as f64)] += om;
                    } else {
                        zero += om;
                    }
                }
                (power, zero, hist)
            },
        )
        .reduce(
            || (0.0, 0.0, vec![0.0; HIST_BINS]),
            |a, b| (a.0 + b.0, a.1 + b.1, a.2.iter().zip(&b.2).map(|(x, y)| x + y).collect()),
        );
    let median = weighted_quantile(&hist, zero_weight, 0.5);
    let dynamic_range = dynamic_range_ev(&lum, &hist);
    // A median of 0 (a map mostly black) would make every lit texel a candidate: the smallest
    // positive value stands in, so a lit half of the sphere is one broad region, not a light.
    let base = if median > 0.0 { median } else { weighted_quantile(&hist, 0.0, 0.0).max(f64::MIN_POSITIVE) };
    let threshold = rule.threshold_ratio * base;
    let mut candidate = vec![false; w * h];
    candidate.par_chunks_mut(w.max(1)).zip(lum.par_chunks(w.max(1))).enumerate().for_each(|(y, (out, row))| {
        let texels = grid.row(y);
        for (x, (c, &l)) in out.iter_mut().zip(row).enumerate() {
            *c = l as f64 > threshold && texels.omega(x) > 0.0;
        }
    });

    // Connected components of the candidates (breadth first).
    let mut label = vec![u32::MAX; w * h];
    let mut regions: Vec<Vec<u32>> = Vec::new();
    let mut queue = VecDeque::new();
    let mut nb = Vec::with_capacity(8);
    for start in 0..w * h {
        if !candidate[start] || label[start] != u32::MAX {
            continue;
        }
        let id = regions.len() as u32;
        let mut members = vec![start as u32];
        label[start] = id;
        queue.push_back(start);
        while let Some(i) = queue.pop_front() {
            grid.neighbours(i, &mut nb);
            for &j in &nb {
                if candidate[j] && label[j] == u32::MAX {
                    label[j] = id;
                    members.push(j as u32);
                    queue.push_back(j);
                }
            }
        }
        regions.push(members);
    }

    let mut lights: Vec<(Light, Vec<u32>)> = Vec::new();
    let mut rejected = Vec::new();
    let pitch = grid.pitch();
    for (id, members) in regions.into_iter().enumerate() {
        let raw_power: f64 = members.iter().map(|&i| lum[i as usize] as f64 * grid.omega(i as usize)).sum();
        let area: f64 = members.iter().map(|&i| grid.omega(i as usize)).sum();
        let centroid_of = |bg: f64| {
            let mut c = DVec3::ZERO;
            for &i in &members {
                let i = i as usize;
                if let Some(d) = grid.dir(i) {
                    c += d * ((lum[i] as f64 - bg).max(0.0) * grid.omega(i));
                }
            }
            c.try_normalize().unwrap_or(DVec3::Y)
        };
        let first = centroid_of(0.0);
        let reject = |why: String, rejected: &mut Vec<Rejected>| {
            rejected.push(Rejected { texels: members.len(), direction: first.to_array(), reason: why })
        };
        if total_power <= 0.0 || raw_power < rule.min_power_share * total_power {
            reject(
                format!(
                    "{:.2}% of the power, under the {:.0}% minimum",
                    100.0 * raw_power / total_power.max(f64::MIN_POSITIVE),
                    100.0 * rule.min_power_share
                ),
                &mut rejected,
            );
            continue;
        }
        if area > rule.max_solid_angle_sr {
            reject(
                format!("{area:.3} sr: broader than {} sr, not a compact light", rule.max_solid_angle_sr),
                &mut rejected,
            );
            continue;
        }
        let radius = members
            .iter()
            .filter_map(|&i| grid.dir(i as usize))
            .map(|d| d.dot(first).clamp(-1.0, 1.0).acos())
            .fold(0.0f64, f64::max);
        let ring_inner = radius + 2.0 * pitch;
        let ring_outer = (2.0 * ring_inner).max(ring_inner + 4.0 * pitch).min(std::f64::consts::PI);
        let (cos_in, cos_out) = (ring_inner.cos(), ring_outer.cos());
        let ring: Vec<(f32, Rgb)> = grid
            .within(first, ring_outer)
            .into_par_iter()
            .filter_map(|i| {
                if candidate[i] {
                    return None;
                }
                let c = grid.dir(i)?.dot(first);
                (c <= cos_in && c >= cos_out).then(|| (lum[i], sanitized(&img.pixels()[i])))
            })
            .collect();
        let mut ring_lum: Vec<f32> = ring.iter().map(|r| r.0).collect();
        let bg = median_of(&mut ring_lum);
        let ring_mean = ring.iter().fold(DVec3::ZERO, |a, r| a + Vec3::from(r.1).as_dvec3()) / ring.len().max(1) as f64;
        let ring_mean_lum = luminance(ring_mean.as_vec3().to_array()) as f64;
        let bg_rgb = if ring_mean_lum > 0.0 { ring_mean * (bg / ring_mean_lum) } else { DVec3::splat(bg) };
        let peak = members.iter().map(|&i| lum[i as usize] as f64).fold(0.0, f64::max);
        if bg > 0.0 && peak < rule.min_contrast * bg {
            reject(format!("peak {peak:.4e} is only {:.1}x its background {bg:.4e}", peak / bg), &mut rejected);
            continue;
        }
        let power: f64 = members.iter().map(|&i| (lum[i as usize] as f64 - bg).max(0.0) * grid.omega(i as usize)).sum();
        if power < rule.min_power_share * total_power {
            reject(
                format!("{:.2}% of the power above its background, under the minimum", 100.0 * power / total_power),
                &mut rejected,
            );
            continue;
        }
        let direction = centroid_of(bg);
        let mut rgb_above = DVec3::ZERO;
        let mut rgb_sum = DVec3::ZERO;
        let mut vmax = 0.0f32;
        for &i in &members {
            let i = i as usize;
            let p = Vec3::from(sanitized(&img.pixels()[i])).as_dvec3();
            rgb_above += (p - bg_rgb).max(DVec3::ZERO) * grid.omega(i);
            rgb_sum += p * grid.omega(i);
            vmax = vmax.max(p.max_element() as f32);
        }
        let above_lum = luminance(rgb_above.as_vec3().to_array()) as f64;
        let color = if above_lum > 0.0 { rgb_above / above_lum } else { DVec3::ONE };
        // Clipping: how much of the core sits on the largest channel's plateau.
        let core_level = bg + 0.5 * (peak - bg);
        let plateau_level = vmax * (1.0 - rule.clip_tolerance);
        let (mut core, mut plateau_in_core, mut plateau) = (0usize, 0usize, 0usize);
        for &i in &members {
            let i = i as usize;
            let on_plateau = sanitized(&img.pixels()[i]).iter().fold(0.0f32, |a, &c| a.max(c)) >= plateau_level;
            plateau += on_plateau as usize;
            if lum[i] as f64 >= core_level {
                core += 1;
                plateau_in_core += on_plateau as usize;
            }
        }
        let clipped = plateau_in_core >= 3 && 2 * plateau_in_core >= core;
        // Irradiance on a surface facing the light: the light's share.
        let (e_light, e_total) = (0..h)
            .into_par_iter()
            .map(|y| {
                let texels = grid.row(y);
                let (mut own, mut all) = (0.0, 0.0);
                for x in 0..w {
                    let Some(d) = texels.dir(x) else { continue };
                    let c = d.dot(direction);
                    if c <= 0.0 {
                        continue;
                    }
                    let i = y * w + x;
                    let om = texels.omega(x) * c;
                    if label[i] == id as u32 {
                        own += (lum[i] as f64 - bg).max(0.0) * om;
                    }
                    all += lum[i] as f64 * om;
                }
                (own, all)
            })
            .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        let solid_angle = if peak > bg { (power / (peak - bg)).max(0.0) } else { area };
        let (cct, duv) = match correlated_colour_temperature(color.to_array()) {
            Some((t, d)) if d.abs() <= DUV_LIMIT => (Some(t), Some(d)),
            _ => (None, None),
        };
        let light = Light {
            direction: direction.to_array(),
            elevation_deg: direction.y.clamp(-1.0, 1.0).asin().to_degrees(),
            azimuth_deg: direction.z.atan2(direction.x).to_degrees(),
            solid_angle_sr: solid_angle,
            angular_diameter_deg: disk_diameter_deg(solid_angle),
            texels: members.len(),
            peak_luminance: peak,
            mean_radiance: (rgb_sum / area.max(f64::MIN_POSITIVE)).to_array(),
            background_luminance: bg,
            background_radiance: bg_rgb.to_array(),
            power,
            power_share: power / total_power,
            irradiance_share: if e_total > 0.0 { e_light / e_total } else { 0.0 },
            color: color.to_array(),
            cct_kelvin: cct,
            duv,
            clipped,
            clip_value: clipped.then_some(vmax as f64),
            clipped_fraction: plateau as f64 / members.len() as f64,
        };
        lights.push((light, members));
    }
    lights.sort_by(|a, b| b.0.power.total_cmp(&a.0.power));
    rejected.sort_by_key(|r| std::cmp::Reverse(r.texels));
    rejected.truncate(8);
    let residual_power = total_power - lights.iter().map(|l| l.0.power).sum::<f64>();
    let (lights, members): (Vec<Light>, Vec<Vec<u32>>) = lights.into_iter().unzip();
    Detection {
        report: LightReport {
            width: w,
            height: h,
            layout,
            rule: *rule,
            total_power,
            dynamic_range_ev: dynamic_range,
            median_luminance: median,
            threshold,
            lights,
            rejected,
            residual_power,
            seconds: t0.elapsed().as_secs_f64(),
        },
        members,
    }
}

impl Detection {
    /// The map with every light's texels replaced by its background radiance (same size and
    /// layout; texels outside the lights are kept as they are, special values included).
    pub fn residual(&self, img: &HdrImage) -> HdrImage {
        let mut out = img.clone();
        let w = img.width();
        for (light, members) in self.report.lights.iter().zip(&self.members) {
            let fill = light.background_radiance.map(|c| c as f32);
            for &i in members {
                out.set(i as usize % w, i as usize / w, fill);
            }
        }
        out
    }
}

/// The files [`write_extraction`] writes, in its folder.
pub const EXTRACT_FILES: [&str; 3] = ["residual.exr", "lights.json", "khr_lights_punctual.json"];

/// The report as JSON (`envscope lights --json`): `total_power`, `dynamic_range_ev` and
/// `lights` (sorted by power, each with the keys of [`Light`]) are the contract; the rest are
/// extras.
pub fn report_json(r: &LightReport) -> serde_json::Value {
    serde_json::json!({
        "width": r.width,
        "height": r.height,
        "layout": r.layout,
        "total_power": r.total_power,
        "dynamic_range_ev": r.dynamic_range_ev,
        "median_luminance": r.median_luminance,
        "threshold": r.threshold,
        "rule": r.rule,
        "lights": r.lights,
        "residual_power": r.residual_power,
        "rejected": r.rejected,
        "warnings": r.clipping_warnings(),
        "seconds": r.seconds,
    })
}

/// Write `residual.exr` (32-bit float, the map's size and layout), `lights.json` (the report,
/// each light with the power removed, plus `scene_lights` ready for a scene's `lights` or
/// `render --lights`) and `khr_lights_punctual.json` into `dir` (made if missing). `source`
/// names the map in `lights.json`. Returns the paths written.
pub fn write_extraction(
    dir: &std::path::Path,
    img: &HdrImage,
    det: &Detection,
    source: &str,
) -> Result<Vec<std::path::PathBuf>, crate::Error> {
    use serde_json::json;
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::new(dir, crate::ErrorKind::Io(e)))?;
    let paths: Vec<std::path::PathBuf> = EXTRACT_FILES.iter().map(|f| dir.join(f)).collect();
    let residual = det.residual(img);
    crate::io::save(
        &paths[0],
        &residual,
        &crate::io::SaveOptions { exr_precision: crate::io::exr::ExrPrecision::Float, ..Default::default() },
    )?;
    let mut lights = report_json(&det.report);
    lights["source"] = json!(source);
    lights["residual"] = json!(EXTRACT_FILES[0]);
    lights["scene_lights"] = json!(det.report.suns().into_iter().map(crate::scene::LightDesc::Sun).collect::<Vec<_>>());
    let write = |path: &std::path::Path, v: &serde_json::Value| {
        let mut text = serde_json::to_string_pretty(v).expect("json");
        text.push('\n');
        crate::io::write_atomic(path, text.as_bytes())
    };
    write(&paths[1], &lights)?;
    write(&paths[2], &khr_lights_punctual(&det.report))?;
    Ok(paths)
}

/// Angular diameter (degrees) of a disk of solid angle `omega` (steradians).
pub fn disk_diameter_deg(omega: f64) -> f64 {
    let cos_half = (1.0 - omega / (2.0 * std::f64::consts::PI)).clamp(-1.0, 1.0);
    2.0 * cos_half.acos().to_degrees()
}

/// Cosine of the half-angle of a disk of angular diameter `diameter_deg`.
pub fn cos_half_angle(diameter_deg: f64) -> f64 {
    (0.5 * diameter_deg).to_radians().cos()
}

/// CIE 1960 uv of linear Rec. 709 rgb (D65 white), `None` for black.
fn rgb_to_uv(rgb: [f64; 3]) -> Option<(f64, f64)> {
    let [r, g, b] = rgb;
    let x = 0.4124 * r + 0.3576 * g + 0.1805 * b;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = 0.0193 * r + 0.1192 * g + 0.9505 * b;
    let den = x + 15.0 * y + 3.0 * z;
    (den > 0.0).then(|| (4.0 * x / den, 6.0 * y / den))
}

/// The Planckian locus in CIE 1960 uv at `t` kelvin (Krystek 1985, 1000-15000 K, within
/// 1e-4 of the integral over the CIE observer).
fn planck_uv(t: f64) -> (f64, f64) {
    let u =
        (0.860117757 + 1.54118254e-4 * t + 1.28641212e-7 * t * t) / (1.0 + 8.42420235e-4 * t + 7.08145163e-7 * t * t);
    let v =
        (0.317398726 + 4.22806245e-5 * t + 4.20481691e-8 * t * t) / (1.0 - 2.89741816e-5 * t + 1.61456053e-7 * t * t);
    (u, v)
}

/// Correlated colour temperature (kelvin) of linear Rec. 709 `rgb` and its signed distance
/// from the Planckian locus in CIE 1960 uv (positive above it, toward green), by a search over
/// 1000-15000 K in mireds; `None` for black.
pub fn correlated_colour_temperature(rgb: [f64; 3]) -> Option<(f64, f64)> {
    let (u, v) = rgb_to_uv(rgb)?;
    let dist = |mired: f64| {
        let (pu, pv) = planck_uv(1e6 / mired);
        (u - pu).powi(2) + (v - pv).powi(2)
    };
    // Coarse scan then golden-section refinement in mireds (66.7 to 1000).
    let (lo, hi) = (1e6 / 15000.0, 1e6 / 1000.0);
    let steps = 400;
    let mut best = lo;
    for k in 0..=steps {
        let m = lo + (hi - lo) * k as f64 / steps as f64;
        if dist(m) < dist(best) {
            best = m;
        }
    }
    let step = (hi - lo) / steps as f64;
    let (mut a, mut b) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if dist(c) < dist(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let mired = 0.5 * (a + b);
    let t = 1e6 / mired;
    let (pu, pv) = planck_uv(t);
    // Above the locus (greener, larger v than the locus normal points) is positive.
    let (du, dv) = planck_uv(t * 1.001);
    let (tu, tv) = (du - pu, dv - pv);
    let side = (tu * (v - pv) - tv * (u - pu)).signum();
    Some((t, side * dist(mired).sqrt()))
}

/// A glTF `KHR_lights_punctual` fragment with a directional light per light, each on a node
/// whose rotation points the light's -Z along the direction the light travels.
pub fn khr_lights_punctual(report: &LightReport) -> serde_json::Value {
    use serde_json::json;
    let mut lights = Vec::new();
    let mut nodes = Vec::new();
    for (i, l) in report.lights.iter().enumerate() {
        let d = DVec3::from(l.direction);
        let cos_half = cos_half_angle(l.angular_diameter_deg);
        // Illuminance at normal incidence of a uniform disk of radiance L: L * pi * sin^2.
        let rgb = DVec3::from(l.disk_radiance());
        let illuminance =
            luminance(rgb.as_vec3().to_array()) as f64 * std::f64::consts::PI * (1.0 - cos_half * cos_half);
        let peak = rgb.max_element();
        let color = if peak > 0.0 { rgb / peak } else { DVec3::ONE };
        let color_lum = luminance(color.as_vec3().to_array()) as f64;
        let intensity = if color_lum > 0.0 { illuminance / color_lum } else { 0.0 };
        lights.push(json!({
            "name": light_name(i, l),
            "type": "directional",
            "color": color.to_array(),
            "intensity": intensity,
        }));
        // The node's +Z goes to the direction toward the light, so its -Z (the light's
        // travel) points away from it.
        let q = glam::DQuat::from_rotation_arc(DVec3::Z, d);
        nodes.push(json!({
            "name": light_name(i, l),
            "rotation": [q.x, q.y, q.z, q.w],
            "extensions": {"KHR_lights_punctual": {"light": i}},
        }));
    }
    json!({
        "asset": {"version": "2.0", "generator": concat!("envscope ", env!("CARGO_PKG_VERSION"))},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "nodes": nodes,
        "extras": {
            "unit_scale": "one unit of map radiance is taken as 1 cd/m^2 (nit), so intensity is illuminance in lux at normal incidence; scale both by the map's calibration if it has one",
            "color": "linear Rec. 709, largest channel 1; color x intensity has the light's luminance illuminance",
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rows_within_an_angle_hold_every_texel_that_close() {
        // Centres at the poles, near them, on the equator and at the seam; angles from under a
        // texel to past a hemisphere. Every texel within the angle (by the grid's own
        // directions) must be in the range, and the range must be rows, clipped to the map.
        let (w, h) = (64, 32);
        let grid = Grid::new(w, h, Layout::Equirect);
        let centres = [
            DVec3::Y,
            -DVec3::Y,
            DVec3::new(0.05, 0.998, 0.0).normalize(),
            DVec3::X,
            DVec3::new(-1.0, 0.3, -1e-9).normalize(),
        ];
        for centre in centres {
            for angle in [0.01, 0.05, 0.3, 1.0, 2.0, 3.2] {
                let range = grid.within(centre, angle);
                assert_eq!(range.start % w, 0);
                assert_eq!(range.end % w, 0);
                assert!(range.end <= w * h);
                for i in 0..w * h {
                    let d = grid.dir(i).unwrap();
                    if d.dot(centre).clamp(-1.0, 1.0).acos() <= angle {
                        assert!(range.contains(&i), "texel {i} at {angle} rad of {centre} left out of {range:?}");
                    }
                }
            }
        }
        // Other layouts are scanned whole.
        assert_eq!(Grid::new(24, 16, Layout::CubeCross).within(DVec3::X, 0.1), 0..24 * 16);
    }
}
