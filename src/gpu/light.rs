//! The light-sampling table the GPU tracer draws from, and its f32 Rust twins.
//!
//! The GPU works in f32 with independent uniforms (the bilinear kind's one exception: u in a
//! cell reuses what the cell index leaves of its uniform, 13 bits or more at 2048 cells), on
//! a distribution that may be coarser than the map: a 16K map's full-resolution table would
//! not fit a 128 MiB storage binding (lavapipe's limit). The weight image (luminance) is
//! reduced by exact power-preserving 2x2 halvings to at most [`GPU_LIGHT_MAX_TEXELS`]. Under
//! the nearest lookup the GPU then samples a coarse texel by its power and a direction
//! uniformly in its solid angle, and its pdf is the pdf of exactly that
//! (`P(row) P(column | row) / Omega(texel)`), so estimators stay unbiased. Lookup of the
//! radiance itself stays at full resolution.
//!
//! Layout: two-level alias tables (rows, then one per row), each bin
//! `{keep, alias, pmf, alias_pmf}` (16 bytes). Every function here has a WGSL twin of the
//! same name in `shaders/common.wgsl`; the parity tests compare them on fixed inputs.
//!
//! Under the bilinear lookup the table is [`LightKind::Bilinear`]: the piecewise-bilinear
//! density of [`crate::sampling::bilinear`] on the table's grid (vertex rows at the poles and
//! the texel centres, vertex value = weight x sin(theta)), sampled exactly in f32: a band by
//! its alias table, v in it by the band's linear profile, one of the two bounding rows by its
//! weight at v, a cell by that row's alias table, u in the cell by the row's linear profile.
//! The same three buffers then hold: `rows_alias` the `H + 1` band bins (`pmf` = the band's
//! probability); `bins` one row of `W` cell bins per vertex row (`H + 2` rows; `pmf` = the
//! vertex value `f[r][i]`, `alias_pmf` unused); `rows` one entry per vertex row with
//! `cos_top` = v of the row, `cos_bottom` = sin(theta) of the row, `inv_omega` = the row's
//! total `sum_i f[r][i]`, `_pad` = `1 / (Z 2 pi^2)` (the density's normalisation).

use crate::image::HdrImage;
use crate::mapping::{equirect, resample, Layout};
use crate::sampling::alias::AliasTable;
use crate::sampling::bilinear::BilinearEnv;
use crate::sampling::env::{weight_rule, MapWeights, Weighting};
use crate::sampling::warp;
use crate::sampling::Strategy;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use std::f32::consts::PI;

/// Largest light table the GPU gets (texels): 2048 x 1024, 32 MiB of bins.
pub const GPU_LIGHT_MAX_TEXELS: usize = 2048 * 1024;

/// An alias bin with the probabilities of both outcomes. Mirror: `struct AliasBin` in
/// shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuAliasBin {
    pub keep: f32,
    pub alias: u32,
    pub pmf: f32,
    pub alias_pmf: f32,
}

/// Per-row geometry of the equirect light grid. Mirror: `struct LightRow` in
/// shaders/common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLightRow {
    pub cos_top: f32,
    pub cos_bottom: f32,
    /// `1 / Omega` of one texel of the row (0 where the solid angle is 0).
    pub inv_omega: f32,
    pub _pad: f32,
}

pub use super::codes::LightKind;

/// The table (possibly coarser than the map) and what was done to build it.
#[derive(Clone, Debug)]
pub struct GpuLightTable {
    pub kind: LightKind,
    pub width: u32,
    pub height: u32,
    pub rows_alias: Vec<GpuAliasBin>,
    pub bins: Vec<GpuAliasBin>,
    pub rows: Vec<GpuLightRow>,
    /// Why the table is coarser than the map, or why there is none.
    pub note: String,
}

impl GpuLightTable {
    /// A table that samples nothing (or uniformly), 1x1 so every binding has data.
    pub fn trivial(kind: LightKind, note: String) -> GpuLightTable {
        GpuLightTable {
            kind,
            width: 1,
            height: 1,
            rows_alias: vec![GpuAliasBin { keep: 1.0, alias: 0, pmf: 1.0, alias_pmf: 1.0 }],
            bins: vec![GpuAliasBin { keep: 1.0, alias: 0, pmf: 1.0, alias_pmf: 1.0 }],
            rows: vec![GpuLightRow { cos_top: 1.0, cos_bottom: -1.0, inv_omega: 1.0 / (4.0 * PI), _pad: 0.0 }],
            note,
        }
    }

    /// Build from the grey weight image (equirect; luminance per texel, sanitized) for a
    /// strategy (`env` or `env-compensated`; others make no table).
    pub fn build(weights: &HdrImage, strategy: Strategy) -> GpuLightTable {
        let weighed = match Weighed::new(weights, strategy, "") {
            Ok(weighed) => weighed,
            Err(trivial) => return trivial,
        };
        let Weighed { width: w, height: h, luminance: lum, note } = weighed;
        let omega: Vec<f64> = (0..h).map(|y| equirect::texel_solid_angle(w, h, y)).collect();
        let lum: Vec<f64> = lum.into_iter().map(f64::from).collect();
        let row_power: Vec<f64> = (0..h).map(|y| lum[y * w..(y + 1) * w].iter().sum::<f64>() * omega[y]).collect();
        let marginal = AliasTable::from_f64(&row_power);
        let rows_alias = pack(&marginal);
        let mut bins = Vec::with_capacity(w * h);
        for y in 0..h {
            let row = AliasTable::from_f64(&lum[y * w..(y + 1) * w]);
            bins.extend(pack(&row));
        }
        let rows = (0..h)
            .map(|y| {
                let (c0, c1) = equirect::row_cos_bounds(h, y);
                GpuLightRow {
                    cos_top: c0 as f32,
                    cos_bottom: c1 as f32,
                    inv_omega: if omega[y] > 0.0 { (1.0 / omega[y]) as f32 } else { 0.0 },
                    _pad: 0.0,
                }
            })
            .collect();
        GpuLightTable { kind: LightKind::Table, width: w as u32, height: h as u32, rows_alias, bins, rows, note }
    }

    /// The bilinear table ([`LightKind::Bilinear`], see the module docs) of the grey weight
    /// image (equirect, luminance per texel) for a strategy (`env` or `env-compensated`), reduced
    /// like [`Self::build`]: the grid of [`BilinearEnv`] on the table's texels, packed. On a
    /// reduced grid the density is still positive wherever the full map's lookup is: a lit
    /// fine texel makes its coarse vertex positive, and the interpolant is positive over the
    /// four cells around a positive vertex, which cover the fine lookup's reach.
    pub fn build_bilinear(weights: &HdrImage, strategy: Strategy) -> GpuLightTable {
        let weighed = match Weighed::new(weights, strategy, ", bilinear density sampled exactly") {
            Ok(weighed) => weighed,
            Err(trivial) => return trivial,
        };
        let Weighed { width: w, height: h, luminance, note } = weighed;
        let Some(grid) = BilinearEnv::build(&luminance, None, w, h, (strategy, strategy), None, 0) else {
            return Self::trivial(LightKind::None, "the weights integrate to zero".into());
        };
        let inv_norm = grid.inv_norm() as f32;
        let (mut bins, mut rows) = (Vec::with_capacity((h + 2) * w), Vec::with_capacity(h + 2));
        for r in 0..h + 2 {
            let (v, sin_t, total, cells) = grid.vertex_row(r);
            bins.extend(cells.iter().enumerate().map(|(i, bin)| GpuAliasBin {
                keep: bin.keep,
                alias: bin.alias,
                pmf: grid.vertex_value(r, i) as f32,
                alias_pmf: 0.0,
            }));
            rows.push(GpuLightRow {
                cos_top: v as f32,
                cos_bottom: sin_t as f32,
                inv_omega: total as f32,
                _pad: inv_norm,
            });
        }
        let bands: Vec<f64> = (0..=h).map(|b| grid.band_probability(b)).collect();
        let rows_alias = pack(&AliasTable::from_f64(&bands));
        GpuLightTable { kind: LightKind::Bilinear, width: w as u32, height: h as u32, rows_alias, bins, rows, note }
    }

    /// Bytes the table uploads.
    pub fn bytes(&self) -> usize {
        (self.rows_alias.len() + self.bins.len() + self.rows.len()) * 16
    }
}

/// The weight image as both table kinds start from it: reduced by power-preserving halving to
/// at most [`GPU_LIGHT_MAX_TEXELS`], its luminance weighted by the strategy's rule (the same
/// rule as the CPU sampler's, `EnvSampler::build`, on the table's own grid), and the plan's
/// note; or, where the rule samples nothing or uniformly, the trivial table.
struct Weighed {
    width: usize,
    height: usize,
    luminance: Vec<f32>,
    note: String,
}

impl Weighed {
    fn new(weights: &HdrImage, strategy: Strategy, how: &str) -> Result<Weighed, GpuLightTable> {
        let mut img = weights.clone();
        let (w0, h0) = (img.width(), img.height());
        while img.width() * img.height() > GPU_LIGHT_MAX_TEXELS && img.width() % 2 == 0 && img.height() % 2 == 0 {
            img = resample::halve(&img, Layout::Equirect);
        }
        let (w, h) = (img.width(), img.height());
        let mut note = if (w, h) == (w0, h0) {
            format!("{w}x{h}, the map's resolution{how}")
        } else {
            format!("{w}x{h}, reduced from {w0}x{h0} by power-preserving halving{how}")
        };
        let mut lum: Vec<f32> = img.pixels().iter().map(|p| crate::luminance(*p).max(0.0)).collect();
        let power: f64 = (0..h)
            .map(|y| {
                lum[y * w..(y + 1) * w].iter().map(|&l| l as f64).sum::<f64>() * equirect::texel_solid_angle(w, h, y)
            })
            .sum();
        let min_luminance = lum.iter().copied().fold(f32::INFINITY, f32::min) as f64;
        let max_luminance = lum.iter().copied().fold(0.0f32, f32::max) as f64;
        let constant = max_luminance - min_luminance <= 1e-6 * max_luminance;
        let rule = weight_rule(strategy, MapWeights { power, min_luminance, constant });
        match rule.weighting {
            Weighting::Nothing => {
                return Err(GpuLightTable::trivial(LightKind::None, rule.fallback.unwrap_or_default()))
            }
            Weighting::Uniform => {
                return Err(GpuLightTable::trivial(
                    LightKind::Uniform,
                    rule.fallback.unwrap_or_else(|| "uniform sphere sampling".into()),
                ))
            }
            Weighting::Compensated { .. } => note.push_str(", compensated (mean subtracted)"),
            Weighting::Luminance => {}
        }
        if let Some(why) = &rule.fallback {
            note.push_str(&format!("; {why}"));
        }
        rule.weighting.apply(&mut lum);
        Ok(Weighed { width: w, height: h, luminance: lum, note })
    }
}

fn pack(t: &AliasTable) -> Vec<GpuAliasBin> {
    (0..t.len())
        .map(|i| {
            let (keep, alias) = t.bin(i);
            GpuAliasBin { keep, alias, pmf: t.pmf(i), alias_pmf: t.pmf(alias as usize) }
        })
        .collect()
}

/// One alias draw from two uniforms: `(index, pmf)`. Mirror: `fn alias_draw_rows` and
/// `fn alias_draw_bins` in shaders/common.wgsl.
#[inline]
pub fn alias_draw(bins: &[GpuAliasBin], offset: usize, n: u32, u_index: f32, u_coin: f32) -> (u32, f32) {
    let i = ((u_index * n as f32) as u32).min(n - 1);
    let b = bins[offset + i as usize];
    if u_coin < b.keep {
        (i, b.pmf)
    } else {
        (b.alias, b.alias_pmf)
    }
}

/// Fraction in `[0, 1)` where the CDF of the linear density from `a` to `c` reaches `t`
/// (f32 twin of [`crate::sampling::bilinear::linear_inverse`]).
/// Mirror: `fn linear_inverse` in shaders/common.wgsl.
#[inline]
pub fn linear_inverse(a: f32, c: f32, t: f32) -> f32 {
    let denom = a + (a * a + t * (c * c - a * a)).max(0.0).sqrt();
    let y = if denom > 0.0 { t * (a + c) / denom } else { t };
    y.clamp(0.0, 0.999_999_94)
}

/// [`LightKind::Bilinear`] draw from six uniforms (see the module docs): `u[0..2]` the band,
/// `u[2]` v in it, `u[3]` the row, `u[4..6]` the cell (and u in it, from what `u[4]` leaves).
/// Mirror: `fn bilinear_light_sample` in shaders/common.wgsl.
#[inline]
pub fn bilinear_light_sample(t: &GpuLightTable, u: [f32; 6]) -> (Vec3, f32) {
    let (w, h) = (t.width, t.height);
    let (b, _) = alias_draw(&t.rows_alias, 0, h + 1, u[0], u[1]);
    let (ra, rc) = (t.rows[b as usize].inv_omega, t.rows[b as usize + 1].inv_omega);
    let y = linear_inverse(ra, rc, u[2]);
    let (wa, wc) = ((1.0 - y) * ra, y * rc);
    if (wa + wc).is_nan() || wa + wc <= 0.0 {
        return (Vec3::Y, 0.0);
    }
    let row = if u[3] * (wa + wc) < wa { b } else { b + 1 };
    let (cell, _) = alias_draw(&t.bins, (row * w) as usize, w, u[4], u[5]);
    let scaled = u[4] * w as f32;
    let frac = scaled - scaled.floor();
    let f0 = t.bins[(row * w + cell) as usize].pmf;
    let f1 = t.bins[(row * w + if cell + 1 == w { 0 } else { cell + 1 }) as usize].pmf;
    let fx = linear_inverse(f0, f1, frac);
    let (v0, v1) = (t.rows[b as usize].cos_top, t.rows[b as usize + 1].cos_top);
    let theta = (v0 + y * (v1 - v0)) * PI;
    let phi = ((cell as f32 + 0.5 + fx) / w as f32 - 0.5) * (2.0 * PI);
    let d = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
    (d, bilinear_light_pdf(t, d))
}

/// Density of [`bilinear_light_sample`] at `d` (map frame).
/// Mirror: `fn bilinear_light_pdf` in shaders/common.wgsl.
#[inline]
pub fn bilinear_light_pdf(t: &GpuLightTable, d: Vec3) -> f32 {
    let (w, h) = (t.width, t.height);
    let sin_t = (d.x * d.x + d.z * d.z).sqrt();
    if sin_t.is_nan() || sin_t <= 0.0 {
        return 0.0;
    }
    let uv = equirect::dir_to_uv_fast(d);
    let px = uv.x * w as f32 - 0.5;
    let xf = px.floor();
    let fx = px - xf;
    let x0 = if xf < 0.0 { w - 1 } else { (xf as u32).min(w - 1) };
    let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
    let vh = uv.y.clamp(0.0, 1.0) * h as f32;
    let (band, y) = if vh < 0.5 {
        (0, 2.0 * vh)
    } else if vh >= h as f32 - 0.5 {
        (h, (2.0 * (vh - (h as f32 - 0.5))).min(1.0))
    } else {
        let s = vh - 0.5;
        let r = (s as u32).min(h - 2);
        (r + 1, (s - r as f32).clamp(0.0, 1.0))
    };
    let f = |r: u32, x: u32| t.bins[(r * w + x) as usize].pmf;
    let top = f(band, x0) + fx * (f(band, x1) - f(band, x0));
    let bottom = f(band + 1, x0) + fx * (f(band + 1, x1) - f(band + 1, x0));
    let value = top + y * (bottom - top);
    if value > 0.0 {
        value * t.rows[0]._pad / sin_t
    } else {
        0.0
    }
}

/// Draw a light direction (in the map's frame) from six uniforms: `(direction, pdf)`.
/// Mirror: `fn light_sample` in shaders/common.wgsl.
#[inline]
pub fn light_sample(t: &GpuLightTable, u: [f32; 6]) -> (Vec3, f32) {
    match t.kind {
        LightKind::None => (Vec3::Y, 0.0),
        LightKind::Bilinear => bilinear_light_sample(t, u),
        LightKind::Uniform => (warp::sample_uniform_sphere([u[4], u[5]]), warp::UNIFORM_SPHERE_PDF),
        LightKind::Table => {
            let (y, p_row) = alias_draw(&t.rows_alias, 0, t.height, u[0], u[1]);
            let (x, p_col) = alias_draw(&t.bins, (y * t.width) as usize, t.width, u[2], u[3]);
            let row = t.rows[y as usize];
            let phi = (x as f32 + u[4]) * (2.0 * PI / t.width as f32) - PI;
            let cos_t = (row.cos_top - u[5] * (row.cos_top - row.cos_bottom)).clamp(-1.0, 1.0);
            let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
            let d = Vec3::new(sin_t * phi.cos(), cos_t, sin_t * phi.sin());
            (d, p_row * p_col * row.inv_omega)
        }
    }
}

/// Density of [`light_sample`] at direction `d` (map frame). Mirror: `fn light_pdf` in
/// shaders/common.wgsl.
#[inline]
pub fn light_pdf(t: &GpuLightTable, d: Vec3) -> f32 {
    match t.kind {
        LightKind::None => 0.0,
        LightKind::Uniform => warp::UNIFORM_SPHERE_PDF,
        LightKind::Bilinear => bilinear_light_pdf(t, d),
        LightKind::Table => {
            let uv = equirect::dir_to_uv_fast(d);
            let x = ((uv.x * t.width as f32) as u32).min(t.width - 1);
            let y = ((uv.y * t.height as f32) as u32).min(t.height - 1);
            t.rows_alias[y as usize].pmf * t.bins[(y * t.width + x) as usize].pmf * t.rows[y as usize].inv_omega
        }
    }
}
