//! Exact sampling of the bilinear reconstruction of an equirect map: the light sampler the
//! tracer uses when the map is looked up bilinearly (`--env-filter bilinear`, the default).
//!
//! The lookup ([`crate::trace::env::EnvLight::eval`]) interpolates between texel centres,
//! periodic in u and constant from the first (last) row's centre to the pole. A sampler whose
//! density is piecewise constant per texel turns the tent that a bright texel becomes into
//! variance; this one has a density that is itself piecewise bilinear on the same grid, so a
//! one-texel sun's tent is drawn with its own shape (Mitsuba 3's `Hierarchical2D` and pbrt-v4's
//! `PiecewiseLinear2D` sample the same kind of density).
//!
//! Grid and conventions (equirect, u = atan2(z, x) / 2 pi + 0.5, v = theta / pi, v = 0 at +Y):
//! - Vertex columns sit at the texel centres `u_i = (i + 0.5) / W`; the coordinate
//!   `s = u - 0.5 / W` (mod 1) puts column `i` at `s = i / W`, so cell `i` spans
//!   `[i / W, (i + 1) / W)` in `s` between columns `i` and `(i + 1) % W`.
//! - Vertex rows: `r = 0` at the pole `v = 0`, `r = 1..=H` at the texel centres
//!   `v = (r - 0.5) / H`, `r = H + 1` at `v = 1`; band `b` (of `H + 1`) lies between rows `b`
//!   and `b + 1` (half a texel high at the poles, one texel elsewhere).
//! - Vertex value `f[r][i] = weight(texel i, row clamp(r - 1)) x sin(theta_r)`: the weight
//!   interpolated as the lookup interpolates radiance, times the solid-angle Jacobian at the
//!   vertices (zero at the poles), as Mitsuba's envmap does. The uv density is
//!   `p(s, v) = f_bilinear(s, v) / Z` and the solid-angle density `p / (2 pi^2 sin(theta))`,
//!   which stays finite at the poles (both vanish linearly there). Wherever the bilinear lookup
//!   of the weights is positive, so is the density: light sampling stays unbiased.
//!
//! Sampling inverts the marginal in v (a CDF over the bands, then the band's linear profile
//! exactly) and the conditional in s at that v (the two bounding rows' cell CDFs mixed by
//! their weight at v, then the cell's linear profile exactly); both steps are monotone, so
//! [`BilinearEnv::invert`] exists. Prefix sums are f64: a one-texel sun 10^9 times brighter
//! than its row would leave the sky's cells zero-width in f32.

// `!(x > 0.0)` is the test here that also refuses NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::alias::{self, AliasBin, AliasTable};
use super::distribution::{fill_guide, guide_len, guided_search, Distribution1D, ONE_MINUS_EPSILON};
use super::env::{rotate_by_offset, Backend, BuildReport, EnvSample, Strategy};
use crate::mapping::{equirect, Layout};
use glam::Vec3;
use std::f64::consts::PI;
use std::time::Instant;

/// An exact sampler of the piecewise-bilinear density over an equirect grid of weights.
pub struct BilinearEnv {
    width: usize,
    height: usize,
    /// Per texel (row-major, `W x H`): the radiance the caller looks up with the same taps
    /// (`[0..3]`, zero when built from weights alone) and the sampling weight (`[3]`), so that
    /// one fetch serves both the lookup and the density. Vertex value
    /// `f[r][i] = texels[r - 1][i][3] x sin(theta_r)` for `r = 1..=H`, zero at the poles.
    texels: Vec<[f32; 4]>,
    /// Per vertex row, an alias table over its `W` cells weighted by the cell integrals
    /// `(f[r][i] + f[r][i + 1]) / 2` (a row without weight, at the poles, is uniform and never
    /// chosen): what [`Self::sample`] draws from.
    alias: Vec<AliasBin>,
    /// Per-row CDFs for the invertible [`Self::sample_invertible`] / [`Self::invert`], built
    /// on first use (the tracer never needs them).
    cdfs: std::sync::OnceLock<RowCdfs>,
    /// Per vertex row, `R_r = sum_i f[r][i]` (its integral in units of `1 / W`).
    row_total: Vec<f64>,
    /// Over the `H + 1` bands: `height_b (R_b + R_{b+1}) / 2`.
    marginal: Distribution1D,
    /// `v` of each vertex row.
    row_v: Vec<f64>,
    /// `(cos, sin)` of theta at each vertex row.
    row_trig: Vec<(f64, f64)>,
    /// `(cos, sin)` of phi at each vertex column.
    col_trig: Vec<(f64, f64)>,
    /// `1 / (Z 2 pi^2)` with `Z` the integral of `f` over the uv square.
    inv_norm: f64,
    inv_norm32: f32,
    /// `sin(theta)` of each vertex row (f32, for the lookup).
    row_sin: Vec<f32>,
    report: BuildReport,
}

/// Fraction `y in [0, 1)` where the CDF of the linear density from `a` (at 0) to `c` (at 1)
/// reaches `t`: the root of `a y + (c - a) y^2 / 2 = t (a + c) / 2`, in the form without
/// cancellation.
#[inline]
pub fn linear_inverse(a: f64, c: f64, t: f64) -> f64 {
    let denom = a + (a * a + t * (c * c - a * a)).max(0.0).sqrt();
    let y = if denom > 0.0 { t * (a + c) / denom } else { t };
    y.clamp(0.0, ONE_MINUS_EPSILON)
}

/// CDF at `y` of the linear density from `a` to `c` (the inverse of [`linear_inverse`]).
#[inline]
pub fn linear_cdf(a: f64, c: f64, y: f64) -> f64 {
    let total = 0.5 * (a + c);
    if total <= 0.0 {
        return y;
    }
    ((a * y + 0.5 * (c - a) * y * y) / total).clamp(0.0, 1.0)
}

/// Per vertex row, the CDF over its `W` cells (`W + 1` entries from 0 to 1; the uniform ramp
/// for a row without weight) and a guide table into it ([`guide_len`] entries).
struct RowCdfs {
    cdf: Vec<f64>,
    guide: Vec<u32>,
}

/// A draw of [`BilinearEnv::draw`] up to its row: the band and v in it, the row, the alias
/// bin to read and the uniform number left over.
#[derive(Clone, Copy, Debug)]
struct RowDraw {
    band: usize,
    y: f64,
    row: usize,
    bin: usize,
    rest: f64,
}

/// A direction's lookup half done: see [`BilinearEnv::prepare_lookup`].
#[derive(Clone, Copy, Debug)]
pub struct PreparedLookup {
    taps: Taps,
    /// `sin(theta)` of the direction, the density's Jacobian.
    sin_theta: f32,
}

/// A lookup's taps, see [`BilinearEnv::taps`].
#[derive(Clone, Copy, Debug)]
struct Taps {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
    fx: f32,
    fy: f32,
    band: usize,
    y_grid: f32,
}

#[inline]
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    t - ((x < t as f32) as i64)
}

/// The `W` cell integrals `(f[r][i] + f[r][i + 1]) / 2` of vertex row `r` (`sin_t`: its
/// sin(theta); zero at the poles).
fn cell_masses(texels: &[[f32; 4]], w: usize, h: usize, r: usize, sin_t: f64) -> Vec<f64> {
    if !(sin_t > 0.0) {
        return vec![0.0; w];
    }
    let row = &texels[(r - 1).min(h - 1) * w..][..w];
    (0..w).map(|i| 0.5 * sin_t * (row[i][3] as f64 + row[if i + 1 == w { 0 } else { i + 1 }][3] as f64)).collect()
}

/// Where `(s, v)` falls on the grid: band `b`, fraction `y` in it, cell `i`, fraction `fx`.
#[derive(Clone, Copy, Debug)]
struct GridPoint {
    band: usize,
    y: f64,
    cell: usize,
    fx: f64,
}

impl BilinearEnv {
    /// Build from per-texel weights (`width x height`, row-major, equirect; non-finite and
    /// negative weights count as 0) and, optionally, the radiance to keep beside them (the
    /// texels [`Self::lookup`] interpolates). `requested`, `used` and `fallback` are the strategy and
    /// the weight rule's decision, recorded in the report. Returns `None` when the weights
    /// integrate to zero.
    pub fn build(
        weights: &[f32],
        radiance: Option<&[[f32; 3]]>,
        width: usize,
        height: usize,
        (requested, used): (Strategy, Strategy),
        fallback: Option<String>,
        sanitized_texels: u64,
    ) -> Option<BilinearEnv> {
        use rayon::prelude::*;
        let t0 = Instant::now();
        let (w, h) = (width, height);
        assert!(w > 0 && h > 0 && weights.len() == w * h, "bilinear sampler: {w}x{h} weights expected");
        let rows = h + 2;
        let row_v: Vec<f64> = (0..rows)
            .map(|r| match r {
                0 => 0.0,
                r if r == h + 1 => 1.0,
                r => (r as f64 - 0.5) / h as f64,
            })
            .collect();
        let row_trig: Vec<(f64, f64)> = row_v
            .iter()
            .map(|&v| match v {
                // Exactly zero at the poles, not sin(pi) = 1.2e-16.
                0.0 => (1.0, 0.0),
                1.0 => (-1.0, 0.0),
                v => ((PI * v).cos(), (PI * v).sin()),
            })
            .collect();
        let col_trig: Vec<(f64, f64)> = (0..w)
            .map(|i| {
                let phi = 2.0 * PI * ((i as f64 + 0.5) / w as f64 - 0.5);
                (phi.cos(), phi.sin())
            })
            .collect();
        let mut texels = crate::alloc::zeroed_vec::<[f32; 4]>(w * h);
        texels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, t) in row.iter_mut().enumerate() {
                let wt = weights[y * w + x];
                let rgb = radiance.map_or([0.0; 3], |r| r[y * w + x]);
                *t = [rgb[0], rgb[1], rgb[2], if wt.is_finite() && wt > 0.0 { wt } else { 0.0 }];
            }
        });
        let mut alias = vec![AliasBin::default(); rows * w];
        let mut row_total = vec![0.0f64; rows];
        alias.par_chunks_mut(w).zip(row_total.par_iter_mut()).enumerate().for_each(|(r, (arow, total))| {
            let masses = cell_masses(&texels, w, h, r, row_trig[r].1);
            let sum: f64 = masses.iter().sum();
            *total = if sum.is_finite() { sum } else { 0.0 };
            let table = AliasTable::from_f64(&masses);
            for (i, bin) in arow.iter_mut().enumerate() {
                let (keep, alias) = table.bin(i);
                *bin = AliasBin { keep, alias };
            }
        });
        let band_mass: Vec<f64> =
            (0..=h).map(|b| (row_v[b + 1] - row_v[b]) * 0.5 * (row_total[b] + row_total[b + 1])).collect();
        let z = band_mass.iter().sum::<f64>() / w as f64;
        if !(z > 0.0 && z.is_finite()) {
            return None;
        }
        let marginal = Distribution1D::from_f64(&band_mass);
        let table_bytes = texels.len() * 16 + alias.len() * 8 + (h + 2) * 8 * 5 + w * 16;
        let report = BuildReport {
            requested,
            used,
            fallback,
            backend: Backend::Cdf,
            layout: Layout::Equirect,
            width: w,
            height: h,
            sanitized_texels,
            total_weight: z * 2.0 * PI * PI,
            seconds: t0.elapsed().as_secs_f64(),
            table_bytes,
        };
        let row_sin = row_trig.iter().map(|&(_, s)| s as f32).collect();
        Some(BilinearEnv {
            width: w,
            height: h,
            texels,
            alias,
            cdfs: std::sync::OnceLock::new(),
            row_total,
            marginal,
            row_v,
            row_trig,
            col_trig,
            inv_norm: 1.0 / (z * 2.0 * PI * PI),
            inv_norm32: (1.0 / (z * 2.0 * PI * PI)) as f32,
            row_sin,
            report,
        })
    }

    pub fn report(&self) -> &BuildReport {
        &self.report
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The grid as a table: `(v, sin(theta))` of vertex row `r`, its total `R_r`, its cells'
    /// alias bins, and the density's normalisation `1 / (Z 2 pi^2)` (the GPU's light table
    /// packs these; see `gpu::light::GpuLightTable::build_bilinear`).
    pub fn vertex_row(&self, r: usize) -> (f64, f64, f64, &[AliasBin]) {
        let w = self.width;
        (self.row_v[r], self.row_trig[r].1, self.row_total[r], &self.alias[r * w..(r + 1) * w])
    }

    /// Probability of band `b` (between vertex rows `b` and `b + 1`).
    pub fn band_probability(&self, b: usize) -> f64 {
        self.marginal.pmf_f64(b)
    }

    pub fn inv_norm(&self) -> f64 {
        self.inv_norm
    }

    /// Vertex value `f[r][i]`.
    pub fn vertex_value(&self, r: usize, i: usize) -> f64 {
        self.f(r, i)
    }

    /// Vertex value `f[r][i]`.
    #[inline]
    fn f(&self, r: usize, i: usize) -> f64 {
        if r == 0 || r > self.height {
            return 0.0;
        }
        self.texels[(r - 1) * self.width + i][3] as f64 * self.row_trig[r].1
    }

    fn cdfs(&self) -> &RowCdfs {
        self.cdfs.get_or_init(|| {
            use rayon::prelude::*;
            let (w, h) = (self.width, self.height);
            let rows = h + 2;
            let gl = guide_len(w);
            let mut cdf = vec![0.0f64; rows * (w + 1)];
            let mut guide = vec![0u32; rows * gl];
            cdf.par_chunks_mut(w + 1).zip(guide.par_chunks_mut(gl)).enumerate().for_each(|(r, (crow, grow))| {
                let masses = cell_masses(&self.texels, w, h, r, self.row_trig[r].1);
                let mut acc = 0.0f64;
                for (i, m) in masses.iter().enumerate() {
                    acc += m;
                    crow[i + 1] = acc;
                }
                let total = if acc.is_finite() { acc } else { 0.0 };
                for (i, c) in crow.iter_mut().enumerate() {
                    *c = if total > 0.0 { *c / total } else { i as f64 / w as f64 };
                }
                crow[w] = 1.0;
                fill_guide(crow, grow);
            });
            RowCdfs { cdf, guide }
        })
    }

    #[inline]
    fn cdf_row(cdfs: &RowCdfs, w: usize, r: usize) -> &[f64] {
        &cdfs.cdf[r * (w + 1)..(r + 1) * (w + 1)]
    }

    #[inline]
    fn guide_row(cdfs: &RowCdfs, w: usize, r: usize) -> &[u32] {
        let gl = guide_len(w);
        &cdfs.guide[r * gl..(r + 1) * gl]
    }

    #[inline]
    fn next_col(&self, i: usize) -> usize {
        if i + 1 == self.width {
            0
        } else {
            i + 1
        }
    }

    /// The bilinear vertex function at a grid point.
    #[inline]
    fn value_at(&self, p: GridPoint) -> f64 {
        let i1 = self.next_col(p.cell);
        let top = self.f(p.band, p.cell) + p.fx * (self.f(p.band, i1) - self.f(p.band, p.cell));
        let bottom = self.f(p.band + 1, p.cell) + p.fx * (self.f(p.band + 1, i1) - self.f(p.band + 1, p.cell));
        top + p.y * (bottom - top)
    }

    /// The band `b` and the fraction `y` across it that `u1` picks (the band's CDF, then its
    /// linear profile exactly), with [`Self::upper_row_weight`] there; `None` where neither
    /// bounding row has weight (a zero-probability draw).
    #[inline]
    fn draw_band(&self, u1: f64) -> Option<(usize, f64, f64)> {
        let band = self.marginal.sample_discrete(u1);
        let b = band.index;
        let y = linear_inverse(self.row_total[b], self.row_total[b + 1], band.remapped);
        Some((b, y, self.upper_row_weight(b, y)?))
    }

    /// The share of vertex row `b` (against row `b + 1`) in the conditional density at
    /// fraction `y` across band `b`: the two rows' profiles mix by their weights there.
    #[inline]
    fn upper_row_weight(&self, b: usize, y: f64) -> Option<f64> {
        let (wa, wc) = ((1.0 - y) * self.row_total[b], y * self.row_total[b + 1]);
        (wa + wc > 0.0).then(|| wa / (wa + wc))
    }

    /// Draw a direction (map frame) from `u in [0,1)^2`, O(1): `u[1]` picks the band (its CDF)
    /// and v in it (the band's linear profile, exactly); `u[0]` picks one of the two bounding
    /// rows by its weight at v (the conditional density at v is the two rows' piecewise-linear
    /// profiles mixed by those weights), a cell of that row (its alias table) and u in the
    /// cell (the row's linear profile there). The same density as
    /// [`Self::sample_invertible`], with one table read instead of two searches.
    #[inline]
    pub fn sample(&self, u: [f64; 2]) -> EnvSample {
        match self.draw(u) {
            Some(direction) => EnvSample { direction, pdf: self.pdf(direction) },
            None => EnvSample { direction: Vec3::Y, pdf: 0.0 },
        }
    }

    /// [`Self::sample`] with the radiance at the drawn direction: `(direction, rgb, pdf)` from
    /// one [`Self::lookup`] (the light sampler's draw, which needs both).
    #[inline]
    pub fn sample_with_radiance(&self, u: [f64; 2]) -> (Vec3, [f32; 3], f32) {
        match self.draw(u) {
            Some(direction) => {
                let (rgb, pdf) = self.lookup(direction);
                (direction, rgb, pdf)
            }
            None => (Vec3::Y, [0.0; 3], 0.0),
        }
    }

    /// [`Self::sample_with_radiance`] of each of `us`, in order (the same bits): the draws in
    /// stages over all of them (band and row, then the cell from the row's alias bin and the
    /// direction, then the texels there), each stage asking for the cache lines the next one
    /// reads, so that the table and texel reads of many draws are in flight at once.
    pub fn sample_many_with_radiance(&self, us: &[[f64; 2]]) -> Vec<(Vec3, [f32; 3], f32)> {
        let started: Vec<Option<RowDraw>> = us
            .iter()
            .map(|&u| {
                let d = self.draw_row(u)?;
                crate::sampling::batch::prefetch_line(self.alias.as_ptr().wrapping_add(d.row * self.width + d.bin));
                Some(d)
            })
            .collect();
        let drawn: Vec<Option<(Vec3, PreparedLookup)>> = started
            .iter()
            .map(|d| {
                let direction = self.draw_cell(d.as_ref()?);
                let prepared = self.prepare_lookup(direction);
                self.prefetch_lookup(&prepared);
                Some((direction, prepared))
            })
            .collect();
        drawn
            .iter()
            .map(|d| match d {
                Some((direction, prepared)) => {
                    let (rgb, pdf) = self.lookup_prepared(prepared);
                    (*direction, rgb, pdf)
                }
                None => (Vec3::Y, [0.0; 3], 0.0),
            })
            .collect()
    }

    /// The direction [`Self::sample`] draws from `u`; `None` for a map of zero density.
    #[inline]
    fn draw(&self, u: [f64; 2]) -> Option<Vec3> {
        Some(self.draw_cell(&self.draw_row(u)?))
    }

    /// [`Self::draw`]'s first half: the band, v in it, the row and its alias bin.
    #[inline]
    fn draw_row(&self, u: [f64; 2]) -> Option<RowDraw> {
        let (band, y, alpha) = self.draw_band(u[1])?;
        let u0 = u[0].clamp(0.0, ONE_MINUS_EPSILON);
        let (row, rest) = if u0 < alpha {
            (band, u0 / alpha)
        } else {
            (band + 1, ((u0 - alpha) / (1.0 - alpha)).min(ONE_MINUS_EPSILON))
        };
        let (bin, rest) = alias::bin_of(self.width, rest);
        Some(RowDraw { band, y, row, bin, rest })
    }

    /// [`Self::draw`]'s second half: the cell from the row's alias bin, u in the cell, the
    /// direction.
    #[inline]
    fn draw_cell(&self, d: &RowDraw) -> Vec3 {
        let w = self.width;
        let (cell, t) = alias::draw_bin(&self.alias[d.row * w..(d.row + 1) * w], d.bin, d.rest);
        let fx = linear_inverse(self.f(d.row, cell), self.f(d.row, self.next_col(cell)), t);
        self.direction_at(GridPoint { band: d.band, y: d.y, cell, fx })
    }

    /// Draw a direction (map frame) from `u in [0,1)^2` by inverting the marginal and the
    /// conditional CDFs: `u[1]` picks v, `u[0]` picks u, monotone in each, so
    /// [`Self::invert`] undoes it (warps and stratified points keep their structure).
    #[inline]
    pub fn sample_invertible(&self, u: [f64; 2]) -> EnvSample {
        // The conditional CDF at y is the two rows' CDFs mixed by their weight at y.
        let Some((b, y, alpha)) = self.draw_band(u[1]) else {
            return EnvSample { direction: Vec3::Y, pdf: 0.0 };
        };
        let (cdfs, w) = (self.cdfs(), self.width);
        let (ca, cc) = (Self::cdf_row(cdfs, w, b), Self::cdf_row(cdfs, w, b + 1));
        let mix = |i: usize| cc[i] + alpha * (ca[i] - cc[i]);
        let t = u[0].clamp(0.0, ONE_MINUS_EPSILON);
        // The mixed CDF crosses t between the two rows' own crossings (at the lower one both
        // are <= t, past the higher one both are > t), which their guides find at once.
        let ia = guided_search(ca, Self::guide_row(cdfs, w, b), t);
        let ic = guided_search(cc, Self::guide_row(cdfs, w, b + 1), t);
        let (mut lo, mut hi) = (ia.min(ic), ia.max(ic) + 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if mix(mid) <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let mut mass = mix(lo + 1) - mix(lo);
        // Only rounding can land on a zero-width cell: take the last cell with mass below it.
        while !(mass > 0.0) && lo > 0 {
            lo -= 1;
            mass = mix(lo + 1) - mix(lo);
        }
        let i1 = self.next_col(lo);
        let g0 = self.f(b, lo) + y * (self.f(b + 1, lo) - self.f(b, lo));
        let g1 = self.f(b, i1) + y * (self.f(b + 1, i1) - self.f(b, i1));
        let in_cell = if mass > 0.0 { ((t - mix(lo)) / mass).clamp(0.0, 1.0) } else { 0.5 };
        let fx = linear_inverse(g0, g1, in_cell);
        let direction = self.direction_at(GridPoint { band: b, y, cell: lo, fx });
        // The density of the f32 direction as `pdf` evaluates it, not of the f64 point it was
        // rounded from: inside a 10^9 sun's tent the two differ by up to 1e-3 (the rounding
        // moves the point by ~1e-7 rad), and MIS needs the light-sampled and the BSDF-sampled
        // evaluation of one direction to agree.
        EnvSample { direction, pdf: self.pdf(direction) }
    }

    /// Unit direction of a grid point.
    #[inline]
    fn direction_at(&self, p: GridPoint) -> Vec3 {
        let dphi = p.fx * (2.0 * PI / self.width as f64);
        let (cos_p, sin_p) = if self.width >= 256 {
            let (c0, s0) = self.col_trig[p.cell];
            rotate_by_offset(c0, s0, dphi)
        } else {
            let phi = 2.0 * PI * ((p.cell as f64 + 0.5) / self.width as f64 - 0.5) + dphi;
            (phi.cos(), phi.sin())
        };
        let dv = self.row_v[p.band + 1] - self.row_v[p.band];
        let dtheta = p.y * dv * PI;
        let (cos_t, sin_t) = if self.height >= 128 {
            let (c0, s0) = self.row_trig[p.band];
            rotate_by_offset(c0, s0, dtheta)
        } else {
            let theta = PI * self.row_v[p.band] + dtheta;
            (theta.cos(), theta.sin())
        };
        let sin_t = sin_t.max(0.0);
        Vec3::new((sin_t * cos_p) as f32, cos_t.clamp(-1.0, 1.0) as f32, (sin_t * sin_p) as f32)
    }

    /// Grid point of uv (`u` as the equirect convention, not shifted).
    #[inline]
    fn grid_point(&self, u: f64, v: f64) -> GridPoint {
        let (w, h) = (self.width as f64, self.height as f64);
        let vh = v.clamp(0.0, 1.0) * h;
        let (band, y) = if vh < 0.5 {
            (0, vh * 2.0)
        } else if vh >= h - 0.5 {
            (self.height, (vh - (h - 0.5)) * 2.0)
        } else {
            let t = vh - 0.5;
            let b = (t as usize).min(self.height - 1);
            (b + 1, t - b as f64)
        };
        let px = u * w - 0.5;
        let (cell, fx) = if px < 0.0 {
            (self.width - 1, px + 1.0)
        } else {
            let i = (px as usize).min(self.width - 1);
            (i, px - i as f64)
        };
        GridPoint { band, y: y.clamp(0.0, 1.0), cell, fx: fx.clamp(0.0, 1.0) }
    }

    /// The lookup's taps at `uv` (f32, as [`crate::trace::env::EnvLight::eval`] takes them):
    /// texel columns `x0, x1` and rows `y0, y1` (clamped at the poles) with the lookup's
    /// weights, and the grid's band with the fraction across it.
    #[inline]
    fn taps(&self, u: f32, v: f32) -> Taps {
        let (w, h) = (self.width, self.height);
        let px = u * w as f32 - 0.5;
        let xi = floor_i64(px);
        let fx = px - xi as f32;
        let x0 = if xi < 0 { w - 1 } else { (xi as usize).min(w - 1) };
        let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
        let vh = v.clamp(0.0, 1.0) * h as f32;
        if vh < 0.5 {
            return Taps { x0, x1, y0: 0, y1: 0, fx, fy: 0.0, band: 0, y_grid: 2.0 * vh };
        }
        if vh >= h as f32 - 0.5 {
            let y_grid = (2.0 * (vh - (h as f32 - 0.5))).min(1.0);
            return Taps { x0, x1, y0: h - 1, y1: h - 1, fx, fy: 0.0, band: h, y_grid };
        }
        let t = vh - 0.5;
        let y0 = (t as usize).min(h - 2);
        let fy = (t - y0 as f32).clamp(0.0, 1.0);
        Taps { x0, x1, y0, y1: y0 + 1, fx, fy, band: y0 + 1, y_grid: fy }
    }

    /// Bilinear radiance (the texels' rgb) and solid-angle density at `d` (unit, map frame)
    /// from one set of taps.
    #[inline]
    pub fn lookup(&self, d: Vec3) -> ([f32; 3], f32) {
        self.lookup_prepared(&self.prepare_lookup(d))
    }

    /// The first half of [`Self::lookup`]: where `d`'s texels are.
    #[inline]
    pub fn prepare_lookup(&self, d: Vec3) -> PreparedLookup {
        let uv = equirect::dir_to_uv_fast(d);
        PreparedLookup { taps: self.taps(uv.x, uv.y), sin_theta: (d.x * d.x + d.z * d.z).sqrt() }
    }

    /// Ask for the cache lines of `p`'s texels ahead of [`Self::lookup_prepared`]: a loop that
    /// prepares and prefetches many directions before it finishes them has their texel reads
    /// in flight at once instead of one after another.
    #[inline]
    pub fn prefetch_lookup(&self, p: &PreparedLookup) {
        let (t, w) = (&p.taps, self.width);
        for i in [t.y0 * w + t.x0, t.y0 * w + t.x1, t.y1 * w + t.x0, t.y1 * w + t.x1] {
            crate::sampling::batch::prefetch_line(self.texels.as_ptr().wrapping_add(i));
        }
    }

    /// [`Self::lookup`] of the direction `p` was prepared from.
    #[inline]
    pub fn lookup_prepared(&self, p: &PreparedLookup) -> ([f32; 3], f32) {
        let t = &p.taps;
        let w = self.width;
        let (a0, a1) = (self.texels[t.y0 * w + t.x0], self.texels[t.y0 * w + t.x1]);
        let (b0, b1) = (self.texels[t.y1 * w + t.x0], self.texels[t.y1 * w + t.x1]);
        let lerp = |a: f32, b: f32, f: f32| a + f * (b - a);
        let top =
            [lerp(a0[0], a1[0], t.fx), lerp(a0[1], a1[1], t.fx), lerp(a0[2], a1[2], t.fx), lerp(a0[3], a1[3], t.fx)];
        let bot =
            [lerp(b0[0], b1[0], t.fx), lerp(b0[1], b1[1], t.fx), lerp(b0[2], b1[2], t.fx), lerp(b0[3], b1[3], t.fx)];
        let rgb = [lerp(top[0], bot[0], t.fy), lerp(top[1], bot[1], t.fy), lerp(top[2], bot[2], t.fy)];
        // Vertex rows `band` and `band + 1` hold texel rows y0 and y1 times their sines (zero
        // at the poles).
        let (s_top, s_bot) = (self.row_sin[t.band], self.row_sin[t.band + 1]);
        let value = lerp(top[3] * s_top, bot[3] * s_bot, t.y_grid);
        let sin_t = p.sin_theta;
        let pdf = if value > 0.0 && sin_t > 0.0 { value * self.inv_norm32 / sin_t } else { 0.0 };
        (rgb, pdf)
    }

    /// Solid-angle density of drawing `d` (unit, map frame).
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        self.lookup(d).1
    }

    /// Bilinear radiance at `d` (unit, map frame): the texels' rgb, periodic in u, clamped at
    /// the poles.
    #[inline]
    pub fn radiance(&self, d: Vec3) -> [f32; 3] {
        self.lookup(d).0
    }

    /// The texels (rgb radiance, sampling weight), row-major.
    pub fn texels(&self) -> &[[f32; 4]] {
        &self.texels
    }

    /// The `u` that [`Self::sample_invertible`] maps to `d`; `None` where the density is zero.
    pub fn invert(&self, d: Vec3) -> Option<[f64; 2]> {
        let uv = equirect::dir_to_uv_f64(d.as_dvec3());
        let p = self.grid_point(uv.x, uv.y);
        if !(self.value_at(p) > 0.0) {
            return None;
        }
        let b = p.band;
        let cdf = self.marginal.cdf();
        let u1 = cdf[b] + (cdf[b + 1] - cdf[b]) * linear_cdf(self.row_total[b], self.row_total[b + 1], p.y);
        // Positive: the density at p is.
        let alpha = self.upper_row_weight(b, p.y).unwrap_or(1.0);
        let (cdfs, w) = (self.cdfs(), self.width);
        let (ca, cc) = (Self::cdf_row(cdfs, w, b), Self::cdf_row(cdfs, w, b + 1));
        let mix = |i: usize| cc[i] + alpha * (ca[i] - cc[i]);
        let i1 = self.next_col(p.cell);
        let g0 = self.f(b, p.cell) + p.y * (self.f(b + 1, p.cell) - self.f(b, p.cell));
        let g1 = self.f(b, i1) + p.y * (self.f(b + 1, i1) - self.f(b, i1));
        let mass = mix(p.cell + 1) - mix(p.cell);
        let u0 = mix(p.cell) + mass * linear_cdf(g0, g1, p.fx);
        Some([u0.clamp(0.0, 1.0), u1.clamp(0.0, 1.0)])
    }

    /// Probability that a draw lands in the uv rectangle `[u0, u1) x [v0, v1)` (not wrapping),
    /// integrated exactly from the bilinear density: the expected counts of a chi-square test
    /// over a uv grid.
    pub fn probability_uv_rect(&self, u0: f64, u1: f64, v0: f64, v1: f64) -> f64 {
        // The density is bilinear inside each (cell, band) patch, so Gauss-Legendre with two
        // points per axis on each overlapped patch is exact.
        // Cut at the column centres (cell boundaries in u) and the vertex rows (band
        // boundaries in v).
        let w = self.width;
        let mut us = vec![u0];
        us.extend((0..=w).map(|i| (i as f64 + 0.5) / w as f64).filter(|&x| x > u0 && x < u1));
        us.push(u1);
        let mut vs = vec![v0];
        vs.extend(self.row_v.iter().copied().filter(|&x| x > v0 && x < v1));
        vs.push(v1);
        const NODE: f64 = 0.288_675_134_594_812_9; // 1 / (2 sqrt 3)
        let mut total = 0.0;
        for vw in vs.windows(2) {
            let (va, vb) = (vw[0], vw[1]);
            for uw in us.windows(2) {
                let (ua, ub) = (uw[0], uw[1]);
                let mut acc = 0.0;
                for sv in [-NODE, NODE] {
                    for su in [-NODE, NODE] {
                        let u = 0.5 * (ua + ub) + su * (ub - ua);
                        let v = 0.5 * (va + vb) + sv * (vb - va);
                        acc += self.value_at(self.grid_point(u.rem_euclid(1.0), v));
                    }
                }
                total += 0.25 * acc * (ub - ua) * (vb - va);
            }
        }
        total * self.inv_norm * 2.0 * PI * PI
    }
}
