//! The light-sampling table the GPU tracer draws from, and its f32 Rust twins.
//!
//! The GPU works in f32 with independent uniforms (no recycled bits), on a distribution that
//! may be coarser than the map: a 16K map's full-resolution table would not fit a 128 MiB
//! storage binding (lavapipe's limit). The weight image (luminance, or the bilinear support
//! weights of [`crate::trace::env::bilinear_support_weights`]) is reduced by exact power-preserving
//! 2x2 halvings to at most [`GPU_LIGHT_MAX_TEXELS`]; the GPU then samples a coarse texel by
//! its power and a direction uniformly in its solid angle, and its pdf is the pdf of exactly
//! that (`P(row) P(column | row) / Omega(texel)`), so estimators stay unbiased. Lookup of the
//! radiance itself stays at full resolution.
//!
//! Layout: two-level alias tables (rows, then one per row), each bin
//! `{keep, alias, pmf, alias_pmf}` (16 bytes). Every function here has a WGSL twin of the
//! same name in `shaders/common.wgsl`; the parity tests compare them on fixed inputs.

use crate::image::HdrImage;
use crate::mapping::{equirect, resample, Layout};
use crate::sampling::alias::AliasTable;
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
        let mut img = weights.clone();
        let (w0, h0) = (img.width(), img.height());
        while img.width() * img.height() > GPU_LIGHT_MAX_TEXELS && img.width() % 2 == 0 && img.height() % 2 == 0 {
            img = resample::halve(&img, Layout::Equirect);
        }
        let (w, h) = (img.width(), img.height());
        let mut note = if (w, h) == (w0, h0) {
            format!("{w}x{h}, the map's resolution")
        } else {
            format!("{w}x{h}, reduced from {w0}x{h0} by power-preserving halving")
        };
        let omega: Vec<f64> = (0..h).map(|y| equirect::texel_solid_angle(w, h, y)).collect();
        let mut lum: Vec<f32> = img.pixels().iter().map(|p| crate::luminance(*p).max(0.0)).collect();
        let power: f64 =
            (0..h).map(|y| lum[y * w..(y + 1) * w].iter().map(|&l| l as f64).sum::<f64>() * omega[y]).sum();
        let min_luminance = lum.iter().copied().fold(f32::INFINITY, f32::min) as f64;
        let max_luminance = lum.iter().copied().fold(0.0f32, f32::max) as f64;
        let constant = max_luminance - min_luminance <= 1e-6 * max_luminance;
        // The same rule as the CPU sampler (`EnvSampler::build`), on the table's own grid.
        let rule = weight_rule(strategy, MapWeights { power, min_luminance, constant });
        match rule.weighting {
            Weighting::Nothing => return Self::trivial(LightKind::None, rule.fallback.unwrap_or_default()),
            Weighting::Uniform => {
                return Self::trivial(
                    LightKind::Uniform,
                    rule.fallback.unwrap_or_else(|| "uniform sphere sampling".into()),
                )
            }
            Weighting::Compensated { .. } => note.push_str(", compensated (mean subtracted)"),
            Weighting::Luminance => {}
        }
        if let Some(why) = &rule.fallback {
            note.push_str(&format!("; {why}"));
        }
        rule.weighting.apply(&mut lum);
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

    /// Bytes the table uploads.
    pub fn bytes(&self) -> usize {
        (self.rows_alias.len() + self.bins.len() + self.rows.len()) * 16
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

/// Draw a light direction (in the map's frame) from six uniforms: `(direction, pdf)`.
/// Mirror: `fn light_sample` in shaders/common.wgsl.
#[inline]
pub fn light_sample(t: &GpuLightTable, u: [f32; 6]) -> (Vec3, f32) {
    match t.kind {
        LightKind::None => (Vec3::Y, 0.0),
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
        LightKind::Table => {
            let uv = equirect::dir_to_uv_fast(d);
            let x = ((uv.x * t.width as f32) as u32).min(t.width - 1);
            let y = ((uv.y * t.height as f32) as u32).min(t.height - 1);
            t.rows_alias[y as usize].pmf * t.bins[(y * t.width + x) as usize].pmf * t.rows[y as usize].inv_omega
        }
    }
}
