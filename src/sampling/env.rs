//! Environment-map importance sampling: the `env`, `env-classic`, `env-compensated` and
//! `uniform` strategies over a map in any [`Layout`], with CDF or alias-table backends.
//!
//! Conventions: directions are world space (+Y up), pdfs are per steradian, the map's
//! sanitized luminance (Rec. 709) is the target. Strategies:
//!
//! - `env`: texel weight = luminance x exact texel solid angle. On equirect maps a texel is
//!   then sampled uniformly in solid angle (phi uniform, cos(theta) uniform between the row's
//!   bounds), so `pdf = P(texel) / Omega(texel)` with no 1/sin(theta) at the poles. On other
//!   layouts the point is uniform in the texel's uv and `pdf = P W H / J(uv)` with `J` the
//!   layout's solid-angle Jacobian (constant on the equal-area map, so exact there too).
//! - `env-classic`: the textbook equirect variant: weight = luminance x sin(theta at the row
//!   centre), uniform in uv inside the texel, `pdf = p(u,v) / (2 pi^2 sin(theta))` with theta
//!   at the sample; on other layouts it is the same as `env`.
//! - `env-compensated`: MIS compensation (Karlik et al. 2019): weight =
//!   max(luminance - mean, 0) x solid angle, `mean` the solid-angle average. It is meant to be
//!   combined with another strategy by MIS; it falls back to `env` when that removes
//!   everything or the map is nearly constant ((mean - min) <= 1% of mean).
//! - `uniform`: uniform sphere, pdf 1/(4 pi).
//!
//! What a map does not need is left out and reported: an all-black map (zero total weight)
//! and a constant map (where `env` is exactly uniform) build no tables.

use super::alias::AliasTable2D;
use super::distribution::Distribution2D;
use super::warp;
use crate::image::HdrImage;
use crate::mapping::{equirect, Layout};
use glam::{Vec2, Vec3};
use serde::Serialize;
use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

/// A way of choosing directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    Env,
    EnvClassic,
    EnvCompensated,
    Uniform,
}

impl Strategy {
    pub const ALL: [Strategy; 4] = [Strategy::Uniform, Strategy::EnvClassic, Strategy::Env, Strategy::EnvCompensated];

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Env => "env",
            Strategy::EnvClassic => "env-classic",
            Strategy::EnvCompensated => "env-compensated",
            Strategy::Uniform => "uniform",
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL.into_iter().find(|x| x.name() == s).ok_or_else(|| crate::error::UnknownName {
            what: "strategy",
            given: s.into(),
            expected: "env, env-classic, env-compensated or uniform".into(),
        })
    }
}

/// How texels are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// Marginal + conditional CDFs (f64 at block starts, the f32 weights within) with guided
    /// search; supports `invert`.
    #[default]
    Cdf,
    /// One Vose alias table over all texels: O(1) draws, no `invert`.
    Alias,
}

/// One drawn direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvSample {
    pub direction: Vec3,
    /// Solid-angle density of `direction`; 0 only on a set of measure zero (the poles for
    /// `env-classic`), where callers must skip the sample rather than divide.
    pub pdf: f32,
}

/// What building a sampler did.
#[derive(Clone, Debug, Serialize)]
pub struct BuildReport {
    pub requested: Strategy,
    /// The strategy actually in use after fallbacks.
    pub used: Strategy,
    /// Why the requested strategy was replaced or its tables skipped.
    pub fallback: Option<String>,
    pub backend: Backend,
    pub layout: Layout,
    pub width: usize,
    pub height: usize,
    /// Texels whose values were sanitized (NaN, Inf, negative) before weighting.
    pub sanitized_texels: u64,
    /// Sum of the texel weights (for `env`: the map's total power).
    pub total_weight: f64,
    pub seconds: f64,
    /// Bytes held by the sampling tables.
    pub table_bytes: usize,
}

pub(crate) enum Table {
    None,
    Cdf(Distribution2D),
    Alias(AliasTable2D),
}

#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Uniform,
    /// Equirect, uniform in solid angle inside the texel.
    EquirectSolidAngle,
    /// Equirect, uniform in uv inside the texel (textbook).
    EquirectClassic,
    /// Any layout, uniform in uv inside the texel with the Jacobian in the pdf.
    TexelUv,
}

/// An importance sampler for one map and strategy.
pub struct EnvSampler {
    layout: Layout,
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) kind: Kind,
    pub(crate) table: Table,
    /// `cos(theta)` at each equirect row boundary (`height + 1` entries).
    row_cos: Vec<f64>,
    /// `(cos, sin)` of phi at each equirect column's left edge.
    col_cos_sin: Vec<(f64, f64)>,
    /// Per row, what turns a texel's table value (its weight in the CDF's table, or its alias
    /// weight) into its density: solid-angle pdf for the equirect solid-angle kind; times
    /// `1 / sin(theta)` (classic) or `1 / jacobian` (texel-uv) of the direction for the others.
    pub(crate) row_factor: Vec<f64>,
    /// The solid-angle density of every texel as f32 (the value [`Self::pdf`] returns there),
    /// built for the first large [`Self::pdf_batch`] over a small map (see
    /// `batch::MAX_DENSITY_TEXELS`): one read per lane instead of a weight and a row factor.
    pub(crate) density_texels: std::sync::OnceLock<Vec<f32>>,
    report: BuildReport,
}

impl EnvSampler {
    /// Build a sampler for `img` read in `layout` (which must fit the image). Non-finite and
    /// negative texels are sanitized first (and counted in the report).
    ///
    /// One parallel pass turns the image into sanitized luminance, which then becomes the
    /// tables' weight buffer in place; constant and black maps are recognised before any table
    /// is allocated (an early-exit scan that stops at the first texel that differs).
    pub fn build(img: &HdrImage, layout: Layout, strategy: Strategy, backend: Backend) -> EnvSampler {
        let t0 = Instant::now();
        let (w, h) = (img.width(), img.height());
        let equirect = layout == Layout::Equirect;
        let row_omega: Vec<f64> =
            if equirect { (0..h).map(|y| equirect::texel_solid_angle(w, h, y)).collect() } else { Vec::new() };
        let row_cos: Vec<f64> =
            if equirect { (0..=h).map(|y| (PI * y as f64 / h as f64).cos()).collect() } else { Vec::new() };
        let col_cos_sin: Vec<(f64, f64)> = if equirect {
            (0..w).map(|x| (2.0 * PI * (x as f64 / w as f64 - 0.5)).sin_cos()).map(|(s, c)| (c, s)).collect()
        } else {
            Vec::new()
        };

        let constant = if strategy == Strategy::Uniform { None } else { constant_luminance(img, layout) };
        let kind_of = |used: Strategy| match used {
            Strategy::Uniform => Kind::Uniform,
            Strategy::EnvClassic if equirect => Kind::EquirectClassic,
            _ if equirect => Kind::EquirectSolidAngle,
            _ => Kind::TexelUv,
        };
        let classic_row = |y: usize| (PI * (y as f64 + 0.5) / h as f64).sin();
        let row_scale_of = |kind: Kind| {
            let row_omega = &row_omega;
            move |y: usize| match kind {
                Kind::EquirectSolidAngle => row_omega[y],
                Kind::EquirectClassic => classic_row(y),
                _ => 1.0,
            }
        };
        // env and env-classic weight texels by their luminance as it is: the CDF is filled
        // straight from the image in one pass, before the rule is known (it can only refuse a
        // black or overflowing map, which then drops the tables).
        let one_pass =
            constant.is_none() && backend == Backend::Cdf && matches!(strategy, Strategy::Env | Strategy::EnvClassic);
        let one_pass = if one_pass {
            let kind = kind_of(strategy);
            luminance_cdf(img, layout, kind, &row_omega, row_scale_of(kind)).map(|built| (kind, built))
        } else {
            None
        };
        let mut lum = Vec::new();
        let mut sanitized_texels = 0;
        let mut prebuilt = None;
        let rule = match (constant, one_pass) {
            (Some(l), _) => {
                sanitized_texels = img.count_changed_by_sanitizing();
                weight_rule(
                    strategy,
                    MapWeights { power: 4.0 * PI * l as f64, min_luminance: l as f64, constant: true },
                )
            }
            (None, _) if strategy == Strategy::Uniform => {
                weight_rule(strategy, MapWeights { power: 0.0, min_luminance: 0.0, constant: false })
            }
            (None, Some((kind, built))) => {
                sanitized_texels = built.changed;
                let rule = weight_rule(
                    strategy,
                    MapWeights { power: built.power, min_luminance: built.min as f64, constant: false },
                );
                if rule.weighting == Weighting::Luminance && kind_of(rule.used) == kind {
                    prebuilt = Some(built.distribution);
                }
                rule
            }
            (None, None) => {
                let rows = luminance_rows(img);
                sanitized_texels = rows.changed;
                lum = rows.lum;
                let (power, min_luminance) = if equirect {
                    (rows.row_sums.iter().zip(&row_omega).map(|(s, o)| s * o).sum(), rows.min as f64)
                } else {
                    power_and_min(&lum, w, h, layout)
                };
                weight_rule(strategy, MapWeights { power, min_luminance, constant: false })
            }
        };
        rule.weighting.apply(&mut lum);
        let total_power = rule.power;
        let fallback = rule.fallback;
        // A sampler must draw something: a map with nothing to sample draws uniformly.
        let used = if rule.weighting == Weighting::Nothing { Strategy::Uniform } else { rule.used };
        let kind = kind_of(used);
        if kind == Kind::TexelUv && prebuilt.is_none() {
            use rayon::prelude::*;
            lum.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
                for (x, v) in row.iter_mut().enumerate() {
                    *v = (*v as f64 * layout.texel_solid_angle(w, h, x, y)) as f32;
                }
            });
        }
        let row_scale = row_scale_of(kind);
        let table = match (kind, backend, prebuilt) {
            (Kind::Uniform, _, _) => Table::None,
            (_, _, Some(d)) => Table::Cdf(d),
            (_, Backend::Cdf, None) => Table::Cdf(Distribution2D::from_func(lum, w, h, row_scale)),
            (_, Backend::Alias, None) => Table::Alias(AliasTable2D::new(&lum, w, h, row_scale)),
        };
        let row_probability = |y: usize| match &table {
            Table::Cdf(d) => d.row_pmf(y) * d.inv_row_sum(y),
            Table::Alias(a) => a.row_probability_per_weight(y),
            Table::None => 0.0,
        };
        let texels = (w * h) as f64;
        let row_factor: Vec<f64> = match kind {
            Kind::Uniform => Vec::new(),
            Kind::EquirectSolidAngle => (0..h).map(|y| row_probability(y) / row_omega[y]).collect(),
            Kind::EquirectClassic => (0..h).map(|y| row_probability(y) * texels / (2.0 * PI * PI)).collect(),
            Kind::TexelUv => (0..h).map(|y| row_probability(y) * texels).collect(),
        };
        let (total_weight, table_bytes) = match &table {
            Table::None => (total_power, 0),
            Table::Cdf(d) => (d.sum(), d.bytes()),
            Table::Alias(a) => (a.sum(), w * h * std::mem::size_of::<super::alias::PackedBin>() + h * 16),
        };
        let report = BuildReport {
            requested: strategy,
            used,
            fallback,
            backend,
            layout,
            width: w,
            height: h,
            sanitized_texels,
            total_weight,
            seconds: t0.elapsed().as_secs_f64(),
            table_bytes,
        };
        EnvSampler {
            layout,
            width: w,
            height: h,
            kind,
            table,
            row_cos,
            col_cos_sin,
            row_factor,
            density_texels: std::sync::OnceLock::new(),
            report,
        }
    }

    pub fn report(&self) -> &BuildReport {
        &self.report
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Texel probability from the tables.
    #[inline]
    fn pmf(&self, x: usize, y: usize) -> f32 {
        match &self.table {
            Table::None => 1.0 / (self.width * self.height) as f32,
            Table::Cdf(d) => d.pmf(x, y),
            Table::Alias(a) => a.pmf(x, y),
        }
    }

    /// Draw a texel: `(x, y, its table value, two fresh uniform numbers inside it)`; the value
    /// times the row's factor is the texel's density (see [`Self::texel_value`]).
    #[inline]
    fn draw_texel(&self, u: [f64; 2]) -> (usize, usize, f64, [f64; 2]) {
        match &self.table {
            Table::Cdf(d) => {
                let t = d.sample_texel(u);
                (t.x, t.y, t.weight as f64, t.frac)
            }
            Table::Alias(a) => {
                let (y, rem_y) = a.sample_row(u[1]);
                let (x, weight, fx) = a.sample_in_row(y, u[0]);
                (x, y, weight as f64, [fx, rem_y])
            }
            Table::None => unreachable!("uniform samplers draw no texels"),
        }
    }

    /// The table value of texel `(x, y)`: its weight in the CDF's table or its alias weight.
    #[inline]
    pub(crate) fn texel_value(&self, x: usize, y: usize) -> f64 {
        match &self.table {
            Table::Cdf(d) => d.weight(x, y) as f64,
            Table::Alias(a) => a.weight(x, y) as f64,
            Table::None => 0.0,
        }
    }

    /// Draw a direction from `u in [0,1)^2`.
    #[inline]
    pub fn sample(&self, u: [f64; 2]) -> EnvSample {
        if self.kind == Kind::Uniform {
            let d = warp::sample_uniform_sphere([u[0] as f32, u[1] as f32]);
            return EnvSample { direction: d, pdf: warp::UNIFORM_SPHERE_PDF };
        }
        let (x, y, value, frac) = self.draw_texel(u);
        self.sample_from_texel(x, y, value, frac)
    }

    /// The direction (and density) at `frac` inside drawn texel `(x, y)` of table value
    /// `value`; the second half of [`Self::sample`] (not for uniform samplers).
    #[inline]
    pub(crate) fn sample_from_texel(&self, x: usize, y: usize, value: f64, frac: [f64; 2]) -> EnvSample {
        match self.kind {
            Kind::Uniform => unreachable!("uniform samplers draw no texels"),
            Kind::EquirectSolidAngle => EnvSample {
                direction: self.solid_angle_direction(x, y, frac),
                pdf: (value * self.row_factor[y]) as f32,
            },
            Kind::EquirectClassic => {
                let d = equirect::uv_to_dir_f64(
                    (x as f64 + frac[0]) / self.width as f64,
                    (y as f64 + frac[1]) / self.height as f64,
                )
                .as_vec3();
                EnvSample { direction: d, pdf: self.classic_pdf(value * self.row_factor[y], d) }
            }
            Kind::TexelUv => {
                let uv = glam::DVec2::new(
                    (x as f64 + frac[0]) / self.width as f64,
                    (y as f64 + frac[1]) / self.height as f64,
                );
                let d = self.layout.uv_to_dir_f64(uv).map(|d| d.as_vec3()).unwrap_or(Vec3::Y);
                EnvSample { direction: d, pdf: self.texel_uv_pdf(value * self.row_factor[y], uv.as_vec2()) }
            }
        }
    }

    /// `cos` and `sin` of `phi` at fraction `frac` across equirect column `x`: the column's
    /// left edge from a table plus a short Taylor series of the offset (|delta| <= 2 pi / W),
    /// full f64 accuracy without a libm call (which costs about as much as the whole rest of a
    /// draw) for maps at least 256 texels wide.
    #[inline]
    fn column_cos_sin(&self, x: usize, frac: f64) -> (f64, f64) {
        let step = 2.0 * PI / self.width as f64;
        if self.width < 256 {
            let phi = (x as f64 + frac) * step - PI;
            return (phi.cos(), phi.sin());
        }
        let (c0, s0) = self.col_cos_sin[x];
        rotate_by_offset(c0, s0, frac * step)
    }

    /// `(cos, sin)` of each equirect column's left edge (empty for other layouts).
    #[inline]
    pub(crate) fn column_table(&self) -> &[(f64, f64)] {
        &self.col_cos_sin
    }

    /// `cos(theta)` at each equirect row boundary.
    #[inline]
    pub(crate) fn row_cos(&self) -> &[f64] {
        &self.row_cos
    }

    /// The direction at `frac` inside equirect texel `(x, y)`, uniform in solid angle.
    #[inline]
    pub(crate) fn solid_angle_direction(&self, x: usize, y: usize, frac: [f64; 2]) -> Vec3 {
        let (cos_p, sin_p) = self.column_cos_sin(x, frac[0]);
        solid_angle_direction_from(cos_p, sin_p, self.row_cos[y], self.row_cos[y + 1], frac[1])
    }

    /// Classic density: `scaled` (the texel value times its row factor) over `sin(theta)`.
    #[inline]
    pub(crate) fn classic_pdf(&self, scaled: f64, d: Vec3) -> f32 {
        let sin_t = (d.x * d.x + d.z * d.z).sqrt() as f64;
        if sin_t <= 0.0 {
            return 0.0;
        }
        (scaled / sin_t) as f32
    }

    #[inline]
    fn texel_uv_pdf(&self, scaled: f64, uv: Vec2) -> f32 {
        let j = self.layout.jacobian(uv) as f64;
        if j <= 0.0 {
            return 0.0;
        }
        (scaled / j) as f32
    }

    #[inline]
    fn texel_of_uv(&self, uv: glam::DVec2) -> (usize, usize) {
        let x = ((uv.x * self.width as f64).max(0.0) as usize).min(self.width - 1);
        let y = ((uv.y * self.height as f64).max(0.0) as usize).min(self.height - 1);
        (x, y)
    }

    /// Solid-angle density of drawing `d` (unit).
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        match self.kind {
            Kind::Uniform => warp::UNIFORM_SPHERE_PDF,
            Kind::EquirectSolidAngle => {
                let (x, y) = self.equirect_texel(d);
                (self.texel_value(x, y) * self.row_factor[y]) as f32
            }
            Kind::EquirectClassic => {
                let (x, y) = self.equirect_texel(d);
                self.classic_pdf(self.texel_value(x, y) * self.row_factor[y], d)
            }
            Kind::TexelUv => {
                let uv = self.layout.dir_to_uv_f64(d.as_dvec3());
                let (x, y) = self.texel_of_uv(uv);
                self.texel_uv_pdf(self.texel_value(x, y) * self.row_factor[y], uv.as_vec2())
            }
        }
    }

    /// Equirect texel of a direction (f64 classification, see [`equirect::dir_to_uv_f64`]).
    #[inline]
    fn equirect_texel(&self, d: Vec3) -> (usize, usize) {
        equirect::dir_to_texel(d, self.width, self.height)
    }

    /// The `u` that [`Self::sample`] maps to `d`; `None` for the alias backend (its mapping
    /// is not monotonic) or when `d` has zero density.
    pub fn invert(&self, d: Vec3) -> Option<[f64; 2]> {
        let dist = match (&self.table, self.kind) {
            (_, Kind::Uniform) => {
                let u = warp::invert_uniform_sphere(d);
                return Some([u[0] as f64, u[1] as f64]);
            }
            (Table::Cdf(dist), _) => dist,
            _ => return None,
        };
        match self.kind {
            Kind::EquirectSolidAngle => {
                let (x, y) = self.equirect_texel(d);
                if dist.pmf(x, y) <= 0.0 {
                    return None;
                }
                let uv = equirect::dir_to_uv_f64(d.as_dvec3());
                let fx = (uv.x * self.width as f64 - x as f64).clamp(0.0, 1.0);
                let (c0, c1) = (self.row_cos[y], self.row_cos[y + 1]);
                let fy = ((c0 - d.y as f64) / (c0 - c1)).clamp(0.0, 1.0);
                Some(dist.invert_texel(x, y, [fx, fy]))
            }
            Kind::EquirectClassic | Kind::TexelUv => {
                let uv = self.layout.dir_to_uv_f64(d.as_dvec3());
                let (x, y) = self.texel_of_uv(uv);
                if dist.pmf(x, y) <= 0.0 {
                    return None;
                }
                Some(dist.invert([uv.x, uv.y]))
            }
            Kind::Uniform => unreachable!(),
        }
    }
}

impl EnvSampler {
    /// The map's size in texels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Probability that a draw lands in texel `(x, y)` of the map (exact: the texel's table
    /// probability, or its share of the sphere when sampling is uniform).
    pub fn texel_probability(&self, x: usize, y: usize) -> f64 {
        match self.kind {
            Kind::Uniform => self.layout.texel_solid_angle(self.width, self.height, x, y) / (4.0 * PI),
            _ => self.pmf(x, y) as f64,
        }
    }

    /// Probability of each cell of a chi-square grid under this sampler's tables: exact for
    /// the equirect kinds and uniform sampling, quadrature (`sub x sub` points a cell) of the
    /// pdf for other layouts.
    pub fn expected_cells(&self, grid: &super::chi2::Grid, sub: usize) -> Vec<f64> {
        use super::chi2::{expected_equirect_texels, expected_numeric, WithinTexel};
        match self.kind {
            Kind::Uniform => vec![1.0 / grid.cells() as f64; grid.cells()],
            Kind::EquirectSolidAngle => {
                expected_equirect_texels(grid, self.width, self.height, WithinTexel::SolidAngle, |x, y| {
                    self.pmf(x, y) as f64
                })
            }
            Kind::EquirectClassic => {
                expected_equirect_texels(grid, self.width, self.height, WithinTexel::Uv, |x, y| self.pmf(x, y) as f64)
            }
            Kind::TexelUv => expected_numeric(grid, (sub, sub), |d| self.pdf(d) as f64),
        }
    }
}

/// What is known of a map's weights before tables are built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapWeights {
    /// Integral of the sanitized luminance over the sphere (`sum L Omega`).
    pub power: f64,
    /// Smallest luminance over the texels that cover the sphere.
    pub min_luminance: f64,
    /// Every covering texel has the same luminance.
    pub constant: bool,
}

/// How a strategy weights the texels of a map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Weighting {
    /// Nothing to sample: the map is black (total weight 0).
    Nothing,
    /// Uniform over the sphere, no tables (the `uniform` strategy, or `env` on a constant map,
    /// where it is exactly uniform).
    Uniform,
    /// Luminance as it is.
    Luminance,
    /// `max(luminance - mean, 0)` (MIS compensation; `mean` is the solid-angle average).
    Compensated { mean: f64 },
}

impl Weighting {
    /// Turn per-texel luminance into the table weights in place.
    pub fn apply(&self, luminance: &mut [f32]) {
        use rayon::prelude::*;
        if let Weighting::Compensated { mean } = *self {
            luminance.par_iter_mut().for_each(|l| *l = (*l as f64 - mean).max(0.0) as f32);
        }
    }
}

/// The decision of [`weight_rule`].
#[derive(Clone, Debug, PartialEq)]
pub struct WeightRule {
    /// The strategy whose density the tables will have.
    pub used: Strategy,
    pub weighting: Weighting,
    /// Why the requested strategy was replaced or its tables skipped.
    pub fallback: Option<String>,
    /// The map's total power (`MapWeights::power`).
    pub power: f64,
}

/// The one rule for what a strategy does with a map, followed by [`EnvSampler::build`] on the
/// CPU and by the GPU tracer's light table, so that the two backends fall back alike: a black
/// map has nothing to sample; `env` (and the classic variant) on a constant map is exactly
/// uniform and builds no table; compensation that would remove nothing ((mean - min) <= 1% of
/// mean) is plain `env`.
pub fn weight_rule(strategy: Strategy, map: MapWeights) -> WeightRule {
    let rule = |used, weighting, fallback: Option<String>| WeightRule { used, weighting, fallback, power: map.power };
    if strategy == Strategy::Uniform {
        return rule(Strategy::Uniform, Weighting::Uniform, None);
    }
    if !map.power.is_finite() {
        let why = "the map's total power overflows (texels near the largest float): nothing to importance-sample, no tables built";
        return rule(Strategy::Uniform, Weighting::Nothing, Some(why.into()));
    }
    if map.power <= 0.0 {
        let why = "all-black map (total weight 0): nothing to importance-sample, no tables built";
        return rule(Strategy::Uniform, Weighting::Nothing, Some(why.into()));
    }
    if map.constant {
        let l = map.power / (4.0 * PI);
        return rule(
            Strategy::Uniform,
            Weighting::Uniform,
            Some(format!("constant map (luminance {l:.6e}): env sampling is exactly uniform, no tables built")),
        );
    }
    if strategy == Strategy::EnvCompensated {
        let mean = map.power / (4.0 * PI);
        if mean - map.min_luminance <= 0.01 * mean {
            let why = format!(
                "nearly constant map ((mean - min) = {:.3e} <= 1% of mean {mean:.3e}): compensation removes \
                 nothing, using env",
                mean - map.min_luminance
            );
            return rule(Strategy::Env, Weighting::Luminance, Some(why));
        }
        return rule(Strategy::EnvCompensated, Weighting::Compensated { mean }, None);
    }
    rule(strategy, Weighting::Luminance, None)
}

/// `(cos, sin)` of `phi0 + delta` from `(cos, sin)` of `phi0` and a short Taylor series of
/// `delta` (|delta| <= 2 pi / W, W >= 256: full f64 accuracy).
#[inline(always)]
pub(crate) fn rotate_by_offset(c0: f64, s0: f64, delta: f64) -> (f64, f64) {
    let d2 = delta * delta;
    let sin_d = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0));
    let cos_d = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0));
    (c0 * cos_d - s0 * sin_d, s0 * cos_d + c0 * sin_d)
}

/// The unit direction of `(cos, sin)` of phi, at fraction `frac_v` between the row's
/// boundary cosines `c0` (top) and `c1`, linear in `cos(theta)` (uniform in solid angle).
#[inline(always)]
pub(crate) fn solid_angle_direction_from(cos_p: f64, sin_p: f64, c0: f64, c1: f64, frac_v: f64) -> Vec3 {
    let cos_t = (c0 - frac_v * (c0 - c1)).clamp(-1.0, 1.0);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    Vec3::new((sin_t * cos_p) as f32, cos_t as f32, (sin_t * sin_p) as f32)
}

/// A CDF filled straight from the image, with what the pass learned of the map.
struct LuminanceCdf {
    distribution: Distribution2D,
    /// `sum L Omega` over the texels that cover the sphere.
    power: f64,
    /// Smallest luminance over the covering texels.
    min: f32,
    changed: u64,
}

/// What filling one row learned.
struct RowLearned {
    lum_sum: f64,
    power: f64,
    min: f32,
    changed: u64,
    pos_inf: bool,
}

/// The CDF of luminance weights (times the texel solid angle for the texel-uv kind) in one
/// pass over the image, sanitized as [`luminance_rows`] does; None when a texel is +Inf (its
/// value is the image's largest finite channel, known only after a pass: the two-pass build
/// handles it).
fn luminance_cdf(
    img: &HdrImage,
    layout: Layout,
    kind: Kind,
    row_omega: &[f64],
    row_scale: impl Fn(usize) -> f64,
) -> Option<LuminanceCdf> {
    use super::distribution::clean;
    use crate::image::{luminance, sanitize_channel};
    let (w, h) = (img.width(), img.height());
    let (distribution, rows) = Distribution2D::from_rows(
        w,
        h,
        |y, weights| {
            let mut r = RowLearned { lum_sum: 0.0, power: 0.0, min: f32::INFINITY, changed: 0, pos_inf: false };
            let row = img.row(y);
            if kind != Kind::TexelUv {
                let (sum, min, changed, pos_inf) = equirect_row_weights(row, weights);
                (r.lum_sum, r.min) = (sum, min as f32);
                (r.changed, r.pos_inf) = (changed, pos_inf);
                return r;
            }
            for (x, (slot, p)) in weights.iter_mut().zip(row).enumerate() {
                let bad = p.iter().any(|c| !c.is_finite() || *c < 0.0);
                let l = if bad {
                    r.changed += 1;
                    r.pos_inf |= p.contains(&f32::INFINITY);
                    luminance(p.map(|c| sanitize_channel(c, 0.0)))
                } else {
                    luminance(*p)
                };
                let o = layout.texel_solid_angle(w, h, x, y);
                if o > 0.0 {
                    r.power += l as f64 * o;
                    r.min = r.min.min(l);
                }
                *slot = clean((l as f64 * o) as f32);
            }
            r
        },
        row_scale,
    );
    if rows.iter().any(|r| r.pos_inf) {
        return None;
    }
    let power = if kind == Kind::TexelUv {
        rows.iter().map(|r| r.power).sum()
    } else {
        rows.iter().zip(row_omega).map(|(r, o)| r.lum_sum * o).sum()
    };
    Some(LuminanceCdf {
        distribution,
        power,
        min: rows.iter().map(|r| r.min).fold(f32::INFINITY, f32::min),
        changed: rows.iter().map(|r| r.changed).sum(),
    })
}

/// One row's sampling weights (sanitized luminance; +Inf reads as 0 here, see
/// [`luminance_cdf`]) into `weights`, with their sum and minimum and the number of texels
/// sanitizing changed and whether any holds +Inf. Three branch-free passes that vectorise
/// (compiled for AVX-512 and AVX2 and picked at run time); the row stays in cache between them.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+avx512bw", "x86_64+avx2+fma"))]
fn equirect_row_weights(row: &[crate::image::Rgb], weights: &mut [f32]) -> (f64, f64, u64, bool) {
    use super::distribution::clean;
    use crate::image::luminance;
    for (slot, p) in weights.iter_mut().zip(row) {
        let s = p.map(|c| if (0.0..f32::INFINITY).contains(&c) { c } else { 0.0 });
        *slot = clean(luminance(s));
    }
    let (mut sum, mut min) = ([0.0f64; 4], [f64::INFINITY; 4]);
    let lanes = weights.chunks_exact(4);
    let tail = lanes.remainder();
    // The weights are finite (`clean`), so a plain comparison is `f64::min` here, and unlike
    // it (NaN rules) compiles to one vector minimum: the four lanes are one AVX register.
    let less = |a: f64, b: f64| if a < b { a } else { b };
    for c in lanes {
        for i in 0..4 {
            sum[i] += c[i] as f64;
            min[i] = less(c[i] as f64, min[i]);
        }
    }
    for (i, &v) in tail.iter().enumerate() {
        sum[i] += v as f64;
        min[i] = less(v as f64, min[i]);
    }
    let (changed, pos_inf) = row.iter().fold((0u64, false), |(n, inf), p| {
        let bad = !p.iter().fold(true, |ok, &c| ok & (0.0..f32::INFINITY).contains(&c));
        (n + bad as u64, inf | p.contains(&f32::INFINITY))
    });
    ((sum[0] + sum[1]) + (sum[2] + sum[3]), min.iter().copied().fold(f64::INFINITY, f64::min), changed, pos_inf)
}

/// Sanitized luminance of every texel with per-row sums, in one parallel pass.
struct LuminanceRows {
    lum: Vec<f32>,
    row_sums: Vec<f64>,
    min: f32,
    changed: u64,
}

fn luminance_rows(img: &HdrImage) -> LuminanceRows {
    use crate::image::{luminance, sanitize_channel};
    use rayon::prelude::*;
    let (w, h) = (img.width(), img.height());
    let fill = |inf_replacement: f32, lum: &mut Vec<f32>, row_sums: &mut Vec<f64>| -> (f32, u64, bool) {
        lum.par_chunks_mut(w)
            .zip(row_sums.par_iter_mut())
            .enumerate()
            .map(|(y, (row, sum))| {
                let (mut s, mut min, mut changed, mut pos_inf) = (0.0f64, f32::INFINITY, 0u64, false);
                for (l, p) in row.iter_mut().zip(img.row(y)) {
                    let bad = p.iter().any(|c| !c.is_finite() || *c < 0.0);
                    let v = if bad {
                        changed += 1;
                        pos_inf |= p.contains(&f32::INFINITY);
                        luminance(p.map(|c| sanitize_channel(c, inf_replacement)))
                    } else {
                        luminance(*p)
                    };
                    *l = v;
                    s += v as f64;
                    min = min.min(v);
                }
                *sum = s;
                (min, changed, pos_inf)
            })
            .reduce(|| (f32::INFINITY, 0, false), |a, b| (a.0.min(b.0), a.1 + b.1, a.2 | b.2))
    };
    let mut lum: Vec<f32> = crate::alloc::filled_vec(w * h, 0.0);
    let mut row_sums = vec![0.0f64; h];
    let (mut min, changed, pos_inf) = fill(0.0, &mut lum, &mut row_sums);
    if pos_inf {
        // +Inf becomes the largest finite value, known only now: a second pass (rare).
        min = fill(img.max_finite_channel(), &mut lum, &mut row_sums).0;
    }
    LuminanceRows { lum, row_sums, min, changed }
}

/// The sanitized luminance if every texel that covers the sphere has the same one. Stops at
/// the first texel that differs, so a real map costs next to nothing.
fn constant_luminance(img: &HdrImage, layout: Layout) -> Option<f32> {
    use crate::image::{luminance, sanitize_channel};
    use rayon::prelude::*;
    let (w, h) = (img.width(), img.height());
    let covers = |x: usize, y: usize| layout.atlas().is_none() || layout.texel_solid_angle(w, h, x, y) > 0.0;
    // A +Inf texel's sanitized value depends on the whole image: such maps are not treated as
    // constant here (the full build then handles them, black ones included).
    let first = (0..w * h).find(|&i| covers(i % w, i / w))?;
    let p0 = img.pixels()[first];
    if p0.contains(&f32::INFINITY) {
        return None;
    }
    let value = luminance(p0.map(|c| sanitize_channel(c, 0.0)));
    let differs = img.pixels().par_iter().enumerate().any(|(i, p)| {
        covers(i % w, i / w)
            && (p.contains(&f32::INFINITY)
                || (luminance(p.map(|c| sanitize_channel(c, 0.0))) - value).abs()
                    > 1e-6 * value.abs().max(f32::MIN_POSITIVE))
    });
    (!differs).then_some(value)
}

/// Total power and minimum luminance over texels that cover the sphere, for any layout.
fn power_and_min(lum: &[f32], w: usize, h: usize, layout: Layout) -> (f64, f64) {
    use rayon::prelude::*;
    (0..h)
        .into_par_iter()
        .map(|y| {
            let mut acc = (0.0f64, f64::INFINITY);
            for x in 0..w {
                let o = layout.texel_solid_angle(w, h, x, y);
                if o <= 0.0 {
                    continue;
                }
                let l = lum[y * w + x] as f64;
                acc.0 += l * o;
                acc.1 = acc.1.min(l);
            }
            acc
        })
        .reduce(|| (0.0, f64::INFINITY), |a, b| (a.0 + b.0, a.1.min(b.1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(w: usize, h: usize, f: impl Fn(usize, usize) -> [f32; 3] + Sync) -> HdrImage {
        HdrImage::from_fn(w, h, f)
    }

    #[test]
    fn the_column_table_gives_phi_to_f64_accuracy() {
        // Maps at least 256 wide take cos/sin of phi from the column table plus a Taylor series
        // of the offset; narrower ones call libm.
        for w in [256usize, 1000, 4096] {
            let s = EnvSampler::build(
                &map(w, w / 2, |x, _| [1.0 + x as f32, 1.0, 1.0]),
                Layout::Equirect,
                Strategy::Env,
                Backend::Cdf,
            );
            for x in [0, 1, w / 3, w - 1] {
                for frac in [0.0, 0.25, 0.5, 0.999_999] {
                    let phi = (x as f64 + frac) * 2.0 * PI / w as f64 - PI;
                    let (c, sn) = s.column_cos_sin(x, frac);
                    assert!((c - phi.cos()).abs() < 1e-13 && (sn - phi.sin()).abs() < 1e-13, "w {w} x {x} frac {frac}");
                }
            }
        }
    }

    #[test]
    fn constant_maps_are_recognised_and_nothing_else_is() {
        assert_eq!(constant_luminance(&map(8, 4, |_, _| [0.5, 0.5, 0.5]), Layout::Equirect), Some(0.5));
        assert_eq!(constant_luminance(&map(8, 4, |_, _| [0.0; 3]), Layout::Equirect), Some(0.0));
        // Negative and NaN texels sanitize to 0: an otherwise black map stays constant.
        assert_eq!(
            constant_luminance(
                &map(8, 4, |x, _| if x == 3 { [f32::NAN, -1.0, 0.0] } else { [0.0; 3] }),
                Layout::Equirect
            ),
            Some(0.0)
        );
        assert_eq!(
            constant_luminance(
                &map(8, 4, |x, y| if (x, y) == (7, 3) { [0.6, 0.5, 0.5] } else { [0.5; 3] }),
                Layout::Equirect
            ),
            None
        );
        // +Inf depends on the whole map once sanitized: never treated as constant.
        assert_eq!(
            constant_luminance(&map(8, 4, |x, _| if x == 0 { [f32::INFINITY; 3] } else { [1.0; 3] }), Layout::Equirect),
            None
        );
        // The unused cells of a cross do not count.
        let cross =
            map(8, 6, |x, y| if Layout::CubeCross.texel_solid_angle(8, 6, x, y) > 0.0 { [2.0; 3] } else { [9.0; 3] });
        assert_eq!(constant_luminance(&cross, Layout::CubeCross), Some(2.0));
    }

    #[test]
    fn the_weight_rule_falls_back_alike_for_every_backend() {
        let w = |power, min, constant| MapWeights { power, min_luminance: min, constant };
        let black = weight_rule(Strategy::Env, w(0.0, 0.0, true));
        assert_eq!((black.used, black.weighting), (Strategy::Uniform, Weighting::Nothing));
        assert!(black.fallback.unwrap().contains("all-black"));
        let nan = weight_rule(Strategy::EnvCompensated, w(f64::NAN, 0.0, false));
        assert_eq!(nan.weighting, Weighting::Nothing);
        let constant = weight_rule(Strategy::EnvClassic, w(4.0 * PI * 0.5, 0.5, true));
        assert_eq!((constant.used, constant.weighting), (Strategy::Uniform, Weighting::Uniform));
        assert!(constant.fallback.unwrap().contains("constant map"));
        // Compensation that would remove under 1% of the mean is plain env.
        let flat = weight_rule(Strategy::EnvCompensated, w(4.0 * PI, 0.995, false));
        assert_eq!((flat.used, flat.weighting), (Strategy::Env, Weighting::Luminance));
        let skewed = weight_rule(Strategy::EnvCompensated, w(4.0 * PI, 0.1, false));
        assert_eq!(skewed.used, Strategy::EnvCompensated);
        assert!(matches!(skewed.weighting, Weighting::Compensated { mean } if (mean - 1.0).abs() < 1e-12));
        assert_eq!(weight_rule(Strategy::Uniform, w(0.0, 0.0, false)).weighting, Weighting::Uniform);
        assert_eq!(weight_rule(Strategy::Env, w(1.0, 0.0, false)).weighting, Weighting::Luminance);
        let mut lum = vec![0.5f32, 1.0, 3.0];
        Weighting::Compensated { mean: 1.0 }.apply(&mut lum);
        assert_eq!(lum, [0.0, 0.0, 2.0]);
    }
}
