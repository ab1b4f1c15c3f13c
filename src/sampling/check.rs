//! Checking someone else's sampler: directions (and pdfs) that another renderer drew from a
//! map, against the distribution that map and a strategy imply, and the classic bugs that
//! explain a mismatch.
//!
//! The expected distribution always comes from the map ([`EnvSampler`]'s exact texel
//! probabilities), never from the samples. Every hypothesis is one chi-square test run twice:
//! on the harness grid of [`chi2`] (`cos(theta)` x `phi`, sized to the sample count) and on the
//! map's own texels (cells expecting fewer than 5 samples pooled, as in [`chi2::test`]); its
//! p-value is the smaller of the two, Sidak-corrected for the pair. A hypothesis is tested by
//! undoing the bug on the samples (or, for `missing-sin-theta` and `other-strategy`, by
//! changing the expected distribution) and testing again.
//!
//! Hypotheses (the names are the contract of `check-samples --json`): `as-expected`,
//! `flip-v` (v -> 1 - v: y negated), `mirror-u` (u -> 1 - u: z negated), `shift-u-half`
//! (u -> u + 0.5: phi off by pi), `half-texel-shift` (u and v off by half a texel, either
//! way), `swap-y-z` (z-up directions read as y-up: `(x, y, z) -> (x, z, -y)` or the mirrored
//! `(x, z, y)`), `missing-sin-theta` (texels weighted by luminance alone and drawn uniformly in
//! uv), `other-strategy` (another of envscope's strategies). For a pdf column, at each sample
//! the ratio to the expected pdf (per steradian): `as-expected`, `pdf-uv-measure` (per unit uv
//! area: `2 pi^2 sin(theta)` too large), `pdf-scale` (off by a constant, which is given), or
//! `pdf-unknown`.
//!
//! `best_match` is `as-expected` when that passes (a bug that fits no worse than the truth is no
//! evidence of a bug), else the passing hypothesis with the largest p-value, else `unknown`;
//! when the directions pass as expected but the pdf column disagrees it is the pdf hypothesis
//! that explains the column.

use super::chi2::{self, Chi2Result, Grid};
use super::{EnvSampler, Strategy};
use crate::error::{Error, ErrorKind};
use crate::image::HdrImage;
use crate::mapping::{equirect, Layout};
use crate::progress::Progress;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::io::BufRead;
use std::path::Path;

/// How the directions of a sample file are oriented.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Frame {
    /// The map's convention: right-handed, +Y up.
    #[default]
    YUp,
    /// Right-handed, +Z up (x right, y forward): read as `(x, z, -y)`.
    ZUp,
}

impl Frame {
    pub const ALL: [Frame; 2] = [Frame::YUp, Frame::ZUp];

    pub fn name(self) -> &'static str {
        match self {
            Frame::YUp => "y-up",
            Frame::ZUp => "z-up",
        }
    }

    #[inline]
    pub fn to_y_up(self, d: Vec3) -> Vec3 {
        match self {
            Frame::YUp => d,
            Frame::ZUp => Vec3::new(d.x, d.z, -d.y),
        }
    }
}

/// Samples read from a file: unit directions in the map's frame and, if given, their pdfs.
#[derive(Clone, Debug, Default)]
pub struct UserSamples {
    pub dirs: Vec<Vec3>,
    /// Per steradian, one per direction.
    pub pdf: Option<Vec<f32>>,
    /// Data rows read.
    pub rows: u64,
    /// Rows left out: a non-finite value, a zero-length direction or uv outside `[0, 1]`.
    pub rejected_rows: u64,
    /// The columns the directions came from: `"x,y,z"` or `"u,v"`.
    pub columns: String,
}

/// Most rows a sample file may hold (16 bytes each in memory).
pub const MAX_ROWS: u64 = 1 << 28;

/// Read a sample CSV: a header naming its columns (`x,y,z` directions, or `u,v` equirect uv;
/// optional `pdf` per steradian; other columns are ignored), then one row per sample. The
/// CSV that `envscope sample --out` writes is one such file.
pub fn read_csv(path: &Path, frame: Frame) -> Result<UserSamples, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::new(path, e))?;
    let meta = file.metadata().map_err(|e| Error::new(path, e))?;
    if !meta.is_file() {
        return Err(Error::new(path, ErrorKind::NotRegularFile("not a file")));
    }
    parse_csv(std::io::BufReader::new(file), frame).map_err(|e| Error::new(path, e))
}

/// [`read_csv`] on any reader; errors name the line.
pub fn parse_csv(reader: impl BufRead, frame: Frame) -> Result<UserSamples, ErrorKind> {
    let bad = |line: usize, why: String| ErrorKind::Malformed(format!("line {line}: {why}"));
    let mut lines = reader.lines().enumerate();
    let (header_line, header) = loop {
        match lines.next() {
            None => return Err(ErrorKind::Malformed("empty: no header line naming the columns (x,y,z or u,v)".into())),
            Some((i, line)) => {
                let line = line.map_err(|e| bad(i + 1, e.to_string()))?;
                let t = line.trim();
                if !t.is_empty() && !t.starts_with('#') {
                    break (i + 1, t.to_string());
                }
            }
        }
    };
    let names: Vec<String> = header.split(',').map(|c| c.trim().trim_matches('"').to_ascii_lowercase()).collect();
    if names.iter().all(|n| n.parse::<f64>().is_ok()) {
        return Err(bad(
            header_line,
            format!("{header:?} is data, not a header: the first line must name the columns (x,y,z or u,v, and pdf)"),
        ));
    }
    let col = |n: &str| names.iter().position(|c| c == n);
    let (dir_cols, columns): (Vec<usize>, &str) = match (col("x"), col("y"), col("z"), col("u"), col("v")) {
        (Some(x), Some(y), Some(z), _, _) => (vec![x, y, z], "x,y,z"),
        (_, _, _, Some(u), Some(v)) => (vec![u, v], "u,v"),
        _ => {
            return Err(bad(
                header_line,
                format!("the header {header:?} names no directions (expected columns x,y,z or u,v)"),
            ))
        }
    };
    let pdf_col = col("pdf");
    let mut out = UserSamples { columns: columns.to_string(), pdf: pdf_col.map(|_| Vec::new()), ..Default::default() };
    for (i, line) in lines {
        let n = i + 1;
        let line = line.map_err(|e| bad(n, e.to_string()))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        out.rows += 1;
        if out.rows > MAX_ROWS {
            return Err(bad(n, format!("more than {MAX_ROWS} rows")));
        }
        let fields: Vec<&str> = t.split(',').collect();
        if fields.len() != names.len() {
            return Err(bad(
                n,
                format!("{} columns, the header names {} ({})", fields.len(), names.len(), names.join(",")),
            ));
        }
        let num = |c: usize| -> Result<f64, ErrorKind> {
            let f = fields[c].trim();
            f.parse::<f64>().map_err(|_| bad(n, format!("column {}: {f:?} is not a number", names[c])))
        };
        let vals: Vec<f64> = dir_cols.iter().map(|&c| num(c)).collect::<Result<_, _>>()?;
        let pdf = pdf_col.map(num).transpose()?;
        let dir = if vals.len() == 3 {
            let d = Vec3::new(vals[0] as f32, vals[1] as f32, vals[2] as f32);
            let len = d.length();
            (len.is_finite() && len > 0.0).then(|| frame.to_y_up(d / len))
        } else {
            let (u, v) = (vals[0], vals[1]);
            (u.is_finite() && v.is_finite() && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v))
                .then(|| equirect::uv_to_dir(Vec2::new(u as f32, v as f32)))
        };
        match (dir, pdf) {
            (Some(d), Some(p)) if p.is_finite() => {
                out.dirs.push(d);
                out.pdf.as_mut().expect("pdf column").push(p as f32);
            }
            (Some(d), None) => out.dirs.push(d),
            _ => out.rejected_rows += 1,
        }
    }
    if out.rows == 0 {
        return Err(ErrorKind::Malformed(format!("line {header_line}: a header and no data rows")));
    }
    Ok(out)
}

/// What to check against.
#[derive(Clone, Copy, Debug)]
pub struct CheckOptions {
    pub expect: Strategy,
    /// The harness grid (None: 51 x 101, fewer cells when there are few samples).
    pub grid: Option<Grid>,
    /// Significance of each test.
    pub alpha: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions { expect: Strategy::Env, grid: None, alpha: 0.01 }
    }
}

/// One hypothesis tested.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Hypothesis {
    pub hypothesis: &'static str,
    /// Of the directions under it (None for the pdf hypotheses).
    pub p_value: Option<f64>,
    pub pass: bool,
    pub detail: String,
}

/// The pdf column against the expected pdf at each sample.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PdfCheck {
    /// Median of `|user / expected - 1|`.
    pub median_rel_error: f64,
    pub max_rel_error: f64,
    /// Share of samples off by more than 1e-3.
    pub off_fraction: f64,
    /// Samples whose expected pdf is 0 (the user's sampler drew where the map has no weight).
    pub where_none_expected: u64,
    /// Histogram of `log10(user / expected)`: `(lower edge, count)` per bin of 0.1 from -3 to
    /// 3, the first and last bins also holding everything beyond.
    pub log_ratio_histogram: Vec<(f64, u64)>,
}

/// The pdf column against the expected pdf at the directions with a bug undone.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PdfAfterUndo {
    pub hypothesis: String,
    pub median_rel_error: f64,
    /// Share of samples off by more than 1e-3.
    pub off_fraction: f64,
}

/// Everything `check-samples` reports.
#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    pub n: usize,
    pub rejected_rows: u64,
    pub expect: Strategy,
    pub grid: Grid,
    /// The samples as they are against the expected distribution, on the harness grid.
    pub chi2: Chi2Result,
    /// Counts per harness-grid cell (row-major, `cos_theta_bins x phi_bins`).
    pub observed: Vec<f64>,
    pub expected: Vec<f64>,
    /// `(observed - expected) / sqrt(max(expected, 0.5))` per cell.
    pub residual: Vec<f64>,
    pub pdf: Option<PdfCheck>,
    /// The pdf column where the best match's direction bug is undone (a direction bug named
    /// and a pdf column given).
    pub pdf_after_undo: Option<PdfAfterUndo>,
    pub diagnosis: Vec<Hypothesis>,
    pub best_match: String,
    pub seconds: f64,
}

impl CheckReport {
    pub fn pdf_median_rel_error(&self) -> Option<f64> {
        self.pdf.as_ref().map(|p| p.median_rel_error)
    }
    pub fn pdf_max_rel_error(&self) -> Option<f64> {
        self.pdf.as_ref().map(|p| p.max_rel_error)
    }
}

/// The harness grid for `n` samples: 51 x 101, or fewer cells (about 10 samples each) when
/// there are fewer than ~50 000 samples.
pub fn grid_for(n: usize) -> Grid {
    let target = (n / 10).max(18) as f64;
    let mut t = ((target / 2.0).sqrt() as usize).clamp(3, 51);
    if t % 2 == 0 {
        t -= 1;
    }
    Grid { cos_theta_bins: t, phi_bins: 2 * t - 1 }
}

/// Expected probabilities on both grids.
struct Expected {
    grid: Vec<f64>,
    /// Per map texel (row-major `w x h`).
    texels: Vec<f64>,
}

/// The distribution of `strategy` on both grids.
fn expected_of(sampler: &EnvSampler, grid: &Grid) -> Expected {
    let (w, h) = sampler.size();
    let texels = (0..w * h).into_par_iter().map(|i| sampler.texel_probability(i % w, i / w)).collect();
    Expected { grid: sampler.expected_cells(grid, 8), texels }
}

/// Luminance alone per texel, uniform in uv inside it (`missing-sin-theta`).
fn expected_without_sin_theta(img: &HdrImage, layout: Layout, grid: &Grid) -> Expected {
    let (w, h) = (img.width(), img.height());
    let lum: Vec<f64> = img
        .sanitized_luminance()
        .into_iter()
        .enumerate()
        .map(|(i, l)| if layout.texel_solid_angle(w, h, i % w, i / w) > 0.0 { l as f64 } else { 0.0 })
        .collect();
    let total: f64 = lum.iter().sum();
    let texels: Vec<f64> =
        if total > 0.0 { lum.iter().map(|l| l / total).collect() } else { vec![1.0 / (w * h) as f64; w * h] };
    let grid_probs = if layout == Layout::Equirect {
        chi2::expected_equirect_texels(grid, w, h, chi2::WithinTexel::Uv, |x, y| texels[y * w + x])
    } else {
        // Uniform in uv inside a texel: pdf per steradian = P(texel) W H / J(uv).
        chi2::expected_numeric(grid, (8, 8), |d| {
            let uv = layout.dir_to_uv(d);
            let (x, y) = layout.texel_of_dir(w, h, d);
            let j = layout.jacobian(uv) as f64;
            if j > 0.0 {
                texels[y * w + x] * (w * h) as f64 / j
            } else {
                0.0
            }
        })
    };
    Expected { grid: grid_probs, texels }
}

/// Chi-square on the map's texels, computed sparsely (only texels expecting 5 or more samples
/// are bins of their own; the rest are pooled).
fn texel_test(dirs: &[Vec3], layout: Layout, w: usize, h: usize, probs: &[f64], alpha: f64) -> Chi2Result {
    let n = dirs.len() as f64;
    let counts: HashMap<usize, f64> = dirs
        .par_chunks(1 << 15)
        .map(|chunk| {
            let mut m: HashMap<usize, f64> = HashMap::new();
            for &d in chunk {
                let (x, y) = layout.texel_of_dir(w, h, d);
                *m.entry(y * w + x).or_default() += 1.0;
            }
            m
        })
        .reduce(HashMap::new, |mut a, b| {
            for (k, v) in b {
                *a.entry(k).or_default() += v;
            }
            a
        });
    let total: f64 = probs.iter().sum();
    // Observed texels and the texels expecting a bin of their own, as (observed, expected).
    let mut cells: Vec<(f64, f64)> = Vec::new();
    let mut seen_big: Vec<usize> = Vec::new();
    for (i, &p) in probs.iter().enumerate() {
        let e = p / total * n;
        if e >= 5.0 {
            cells.push((counts.get(&i).copied().unwrap_or(0.0), p / total));
            seen_big.push(i);
        }
    }
    let big_obs: f64 = cells.iter().map(|c| c.0).sum();
    let big_prob: f64 = cells.iter().map(|c| c.1).sum();
    for (&i, &o) in &counts {
        if probs[i] <= 0.0 {
            cells.push((o, 0.0));
        }
    }
    let zero_obs: f64 = cells.iter().filter(|c| c.1 == 0.0).map(|c| c.0).sum();
    cells.push((n - big_obs - zero_obs, (1.0 - big_prob).max(0.0)));
    let (observed, expected): (Vec<f64>, Vec<f64>) = cells.into_iter().unzip();
    chi2::test(&observed, &expected, alpha, 1)
}

/// p-value of `dirs` against `exp` on both grids (Sidak over the two).
fn both_grids(
    dirs: &[Vec3],
    exp: &Expected,
    grid: &Grid,
    layout: Layout,
    size: (usize, usize),
    alpha: f64,
) -> (f64, Chi2Result, Chi2Result) {
    let observed = chi2::histogram(grid, dirs);
    let on_grid = chi2::test(&observed, &exp.grid, alpha, 1);
    let on_texels = texel_test(dirs, layout, size.0, size.1, &exp.texels, alpha);
    // A test without a verdict holds no evidence against the hypothesis.
    let p = |r: &Chi2Result| if r.has_verdict { r.p_value } else { 1.0 };
    let min = p(&on_grid).min(p(&on_texels));
    (1.0 - (1.0 - min).powi(2), on_grid, on_texels)
}

/// Shift directions by `(du, dv)` in the layout's uv.
fn shift_uv(dirs: &[Vec3], layout: Layout, du: f32, dv: f32) -> Vec<Vec3> {
    dirs.par_iter()
        .map(|&d| {
            let uv = layout.dir_to_uv(d);
            let shifted = Vec2::new((uv.x + du).rem_euclid(1.0), (uv.y + dv).clamp(0.0, 1.0));
            layout.uv_to_dir(shifted).unwrap_or(d)
        })
        .collect()
}

/// `(observed - expected) / sqrt(max(expected, 0.5))` per cell: about N(0, 1) where the
/// samples follow the expectation.
pub fn residual(observed: &[f64], expected: &[f64]) -> Vec<f64> {
    observed.iter().zip(expected).map(|(o, e)| (o - e) / e.max(0.5).sqrt()).collect()
}

/// The residual as an image shows it: cells expecting fewer than 5 samples that are off by fewer
/// than 5 are 0 (the chi-square test pools them; a few samples more or less there is Poisson
/// noise, not evidence), everything else as [`residual`] gives it.
pub fn displayed_residual(observed: &[f64], expected: &[f64]) -> Vec<f64> {
    observed
        .iter()
        .zip(expected)
        .map(|(o, e)| if *e < 5.0 && (o - e).abs() < 5.0 { 0.0 } else { (o - e) / e.max(0.5).sqrt() })
        .collect()
}

/// The colour range of a residual image: the 99th percentile of its magnitudes (so that a sun's
/// few cells do not wash out the rest; they saturate), at least 3 (so that noise stays pale) and
/// at most 50.
pub fn residual_range(residual: &[f64]) -> f64 {
    let mut mags: Vec<f64> = residual.iter().map(|v| v.abs()).filter(|v| v.is_finite()).collect();
    if mags.is_empty() {
        return 3.0;
    }
    let k = ((mags.len() as f64 * 0.99) as usize).min(mags.len() - 1);
    let (_, p99, _) = mags.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    p99.clamp(3.0, 50.0)
}

/// The pdf column against the expected pdf at each direction, with the ratios and the
/// directions' sin(theta) for the pdf hypotheses.
fn pdf_column(sampler: &EnvSampler, dirs: &[Vec3], user: &[f32]) -> (PdfCheck, Vec<f64>, Vec<f64>) {
    let mut expected_f32 = vec![0.0f32; dirs.len()];
    sampler.pdf_directions(dirs, &mut expected_f32);
    let expected_pdf: Vec<f64> = expected_f32.into_iter().map(f64::from).collect();
    let mut ratios = Vec::with_capacity(dirs.len());
    let mut none = 0u64;
    let mut sin_theta = Vec::with_capacity(dirs.len());
    for ((&u, &e), d) in user.iter().zip(&expected_pdf).zip(dirs) {
        if e > 0.0 {
            ratios.push(u as f64 / e);
            sin_theta.push((1.0 - (d.y as f64).powi(2)).max(0.0).sqrt());
        } else {
            none += 1;
        }
    }
    let errs: Vec<f64> = ratios.iter().map(|r| (r - 1.0).abs()).collect();
    let max = errs.iter().copied().fold(0.0, f64::max);
    let off = if errs.is_empty() {
        1.0
    } else {
        errs.iter().filter(|e| e.is_nan() || **e > 1e-3).count() as f64 / errs.len() as f64
    };
    let mut hist = vec![0u64; 60];
    for r in &ratios {
        let b = ((r.max(1e-300).log10() + 3.0) * 10.0).floor();
        hist[(b.max(0.0) as usize).min(59)] += 1;
    }
    let check = PdfCheck {
        median_rel_error: median(errs),
        max_rel_error: max,
        off_fraction: off,
        where_none_expected: none,
        log_ratio_histogram: hist.into_iter().enumerate().map(|(i, c)| (-3.0 + 0.1 * i as f64, c)).collect(),
    };
    (check, ratios, sin_theta)
}

/// How a direction hypothesis undoes its bug (to read the pdf column where it is undone).
#[derive(Clone, Copy)]
enum Undo {
    Map(fn(Vec3) -> Vec3),
    ShiftUv(f32, f32),
}

impl Undo {
    fn apply(self, dirs: &[Vec3], layout: Layout) -> Vec<Vec3> {
        match self {
            Undo::Map(f) => dirs.par_iter().map(|&d| f(d)).collect(),
            Undo::ShiftUv(du, dv) => shift_uv(dirs, layout, du, dv),
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *m
}

/// Whether ratios `r` are `target` (per sample) within 1e-3 for 99% of the samples.
fn ratios_fit(ratios: &[f64], target: impl Fn(usize) -> f64) -> (bool, f64) {
    if ratios.is_empty() {
        return (false, f64::NAN);
    }
    let errs: Vec<f64> = ratios.iter().enumerate().map(|(i, r)| (r / target(i) - 1.0).abs()).collect();
    let off = errs.iter().filter(|e| e.is_nan() || **e > 1e-3).count() as f64 / errs.len() as f64;
    (off <= 0.01, median(errs))
}

/// The work of one check: the samples, the expectation and the hypotheses tested so far.
struct Diagnosis<'a> {
    img: &'a HdrImage,
    layout: Layout,
    dirs: &'a [Vec3],
    grid: Grid,
    alpha: f64,
    sampler: EnvSampler,
    expected: Expected,
    hypotheses: Vec<Hypothesis>,
    /// How each direction hypothesis undid its bug.
    undos: Vec<(&'static str, Undo)>,
    progress: &'a dyn Progress,
    step: f64,
}

impl Diagnosis<'_> {
    /// Steps, for progress: the expectation, as-expected, 6 direction and distribution tests, the
    /// other strategies, the pdf column.
    const STEPS: f64 = 9.0 + Strategy::ALL.len() as f64;

    fn next(&mut self, stage: &str) -> Result<(), ErrorKind> {
        if self.progress.cancelled() {
            return Err(ErrorKind::Cancelled("check-samples"));
        }
        self.progress.update(self.step / Self::STEPS, stage);
        self.step += 1.0;
        Ok(())
    }

    fn size(&self) -> (usize, usize) {
        (self.img.width(), self.img.height())
    }

    /// p-value (and the two tests) of `dirs` against `expected` (None: the expected strategy).
    fn test(&self, dirs: &[Vec3], expected: Option<&Expected>) -> (f64, Chi2Result, Chi2Result) {
        both_grids(dirs, expected.unwrap_or(&self.expected), &self.grid, self.layout, self.size(), self.alpha)
    }

    fn push(&mut self, name: &'static str, p: f64, detail: String) {
        self.hypotheses.push(Hypothesis { hypothesis: name, p_value: Some(p), pass: p > self.alpha, detail });
    }

    fn undone(&self, undo: Undo) -> f64 {
        self.test(&undo.apply(self.dirs, self.layout), None).0
    }

    /// `as-expected`, then each direction bug undone on the samples and tested again.
    fn direction_bugs(&mut self) -> Result<(), ErrorKind> {
        self.next("as-expected")?;
        let (p, on_grid, on_texels) = self.test(self.dirs, None);
        let detail = format!(
            "grid chi2 {:.1} ({} dof), texel chi2 {:.1} ({} dof)",
            on_grid.statistic, on_grid.dof, on_texels.statistic, on_texels.dof
        );
        self.push("as-expected", p, detail);
        let flip: fn(Vec3) -> Vec3 = |d| Vec3::new(d.x, -d.y, d.z);
        let mirror: fn(Vec3) -> Vec3 = |d| Vec3::new(d.x, d.y, -d.z);
        let half_turn: fn(Vec3) -> Vec3 = |d| Vec3::new(-d.x, d.y, -d.z);
        let rotate_z_up: fn(Vec3) -> Vec3 = |d| Vec3::new(d.x, d.z, -d.y);
        let swap_z_up: fn(Vec3) -> Vec3 = |d| Vec3::new(d.x, d.z, d.y);
        for (name, f, detail) in [
            ("flip-v", flip, "v -> 1 - v (y negated) undone"),
            ("mirror-u", mirror, "u -> 1 - u (z negated: the other handedness) undone"),
            ("shift-u-half", half_turn, "u -> u + 0.5 (phi off by pi) undone"),
        ] {
            self.next(name)?;
            let p = self.undone(Undo::Map(f));
            self.push(name, p, detail.into());
            self.undos.push((name, Undo::Map(f)));
        }
        let (du, dv) = (0.5 / self.size().0 as f32, 0.5 / self.size().1 as f32);
        self.next("half-texel-shift")?;
        let (plus, minus) = (Undo::ShiftUv(-du, -dv), Undo::ShiftUv(du, dv));
        let (p_plus, p_minus) = (self.undone(plus), self.undone(minus));
        let (p, sign, undo) = if p_plus >= p_minus { (p_plus, "+", plus) } else { (p_minus, "-", minus) };
        let detail = format!("u and v off by {sign}half a texel ({sign}{du:.2e}, {sign}{dv:.2e}) undone");
        self.push("half-texel-shift", p, detail);
        self.undos.push(("half-texel-shift", undo));
        self.next("swap-y-z")?;
        let (p_rot, p_swap) = (self.undone(Undo::Map(rotate_z_up)), self.undone(Undo::Map(swap_z_up)));
        let (p, how, undo) = if p_rot >= p_swap {
            (p_rot, "(x, y, z) -> (x, z, -y)", rotate_z_up)
        } else {
            (p_swap, "(x, y, z) -> (x, z, y)", swap_z_up)
        };
        self.push("swap-y-z", p, format!("z-up directions converted to y-up: {how}"));
        self.undos.push(("swap-y-z", Undo::Map(undo)));
        Ok(())
    }

    /// The samples as they are against other distributions: luminance without sin(theta), and
    /// each other strategy (the best one kept).
    fn distribution_bugs(&mut self, expect: Strategy) -> Result<(), ErrorKind> {
        self.next("missing-sin-theta")?;
        let without_sin = expected_without_sin_theta(self.img, self.layout, &self.grid);
        let (p, _, _) = self.test(self.dirs, Some(&without_sin));
        self.push("missing-sin-theta", p, "texels weighted by luminance alone, uniform in uv".into());
        let mut best_other: Option<(f64, Strategy)> = None;
        for s in Strategy::ALL.into_iter().filter(|s| *s != expect) {
            self.next(&format!("other-strategy: {s}"))?;
            let other = EnvSampler::build(self.img, self.layout, s, Default::default());
            // A strategy that falls back to the expected one is no other strategy.
            if other.report().used == self.sampler.report().used {
                continue;
            }
            let (p, _, _) = self.test(self.dirs, Some(&expected_of(&other, &self.grid)));
            if best_other.is_none_or(|(bp, _)| p > bp) {
                best_other = Some((p, s));
            }
        }
        if let Some((p, s)) = best_other {
            self.push("other-strategy", p, format!("the samples follow {s}"));
        }
        Ok(())
    }

    /// The best match among the direction hypotheses.
    fn best_direction_match(&self) -> String {
        if self.hypotheses[0].pass {
            return "as-expected".into();
        }
        self.hypotheses
            .iter()
            .filter(|h| h.pass)
            .max_by(|a, b| a.p_value.partial_cmp(&b.p_value).unwrap_or(std::cmp::Ordering::Equal))
            .map_or("unknown".to_string(), |h| h.hypothesis.to_string())
    }

    /// The pdf hypotheses for a column read against the expected pdf; returns the pdf
    /// hypothesis that explains a column that disagrees (None: it agrees).
    fn pdf_bugs(&mut self, check: &PdfCheck, ratios: &[f64], sin_theta: &[f64]) -> Option<&'static str> {
        let pdf_fits = check.off_fraction <= 0.01 && check.where_none_expected == 0;
        let (uv_fits, uv_err) = ratios_fit(ratios, |i| 2.0 * std::f64::consts::PI.powi(2) * sin_theta[i]);
        let c = median(ratios.to_vec());
        let (scale_fits, scale_err) = ratios_fit(ratios, |_| c);
        let scale_fits = scale_fits && (c - 1.0).abs() > 1e-3;
        let pdf_h = |name: &'static str, pass: bool, detail: String| Hypothesis {
            hypothesis: name,
            p_value: None,
            pass,
            detail,
        };
        self.hypotheses.push(pdf_h(
            "pdf-uv-measure",
            uv_fits,
            format!("after dividing by 2 pi^2 sin(theta): median relative error {uv_err:.2e}"),
        ));
        self.hypotheses.push(pdf_h(
            "pdf-scale",
            scale_fits,
            format!("ratio {c:.6e} (median): median relative error about it {scale_err:.2e}"),
        ));
        match (pdf_fits, uv_fits, scale_fits) {
            (true, _, _) => None,
            (false, true, _) => Some("pdf-uv-measure"),
            (false, false, true) => Some("pdf-scale"),
            (false, false, false) => Some("pdf-unknown"),
        }
    }

    /// With a direction bug named, the pdf column read where the bug is undone: whether fixing
    /// that bug alone fixes the pdfs too.
    fn pdf_after_undo(&self, best: &str, user: &[f32]) -> Option<PdfAfterUndo> {
        let (name, undo) = self.undos.iter().find(|(name, _)| *name == best)?;
        let (check, _, _) = pdf_column(&self.sampler, &undo.apply(self.dirs, self.layout), user);
        Some(PdfAfterUndo {
            hypothesis: name.to_string(),
            median_rel_error: check.median_rel_error,
            off_fraction: check.off_fraction,
        })
    }
}

/// Check `samples` against what `img` (read in `layout`) and `opts.expect` imply, reporting
/// each hypothesis to `progress` and stopping between them when it is cancelled.
pub fn check(
    img: &HdrImage,
    layout: Layout,
    samples: &UserSamples,
    opts: &CheckOptions,
    progress: &dyn Progress,
) -> Result<CheckReport, ErrorKind> {
    let t0 = std::time::Instant::now();
    if progress.cancelled() {
        return Err(ErrorKind::Cancelled("check-samples"));
    }
    progress.update(0.0, "expected distribution");
    let dirs = &samples.dirs;
    let n = dirs.len();
    let grid = opts.grid.unwrap_or_else(|| grid_for(n));
    let sampler = EnvSampler::build(img, layout, opts.expect, Default::default());
    let expected = expected_of(&sampler, &grid);
    let mut d = Diagnosis {
        img,
        layout,
        dirs,
        grid,
        alpha: opts.alpha,
        sampler,
        expected,
        hypotheses: Vec::new(),
        undos: Vec::new(),
        progress,
        step: 1.0,
    };
    d.direction_bugs()?;
    d.distribution_bugs(opts.expect)?;
    d.next("pdf column")?;
    let mut best = d.best_direction_match();
    let pdf = samples.pdf.as_ref().map(|user| pdf_column(&d.sampler, dirs, user));
    if let Some((check, ratios, sin_theta)) = &pdf {
        let pdf_bug = d.pdf_bugs(check, ratios, sin_theta);
        if let (Some(bug), "as-expected") = (pdf_bug, best.as_str()) {
            best = bug.to_string();
        }
    }
    let pdf_after_undo = samples.pdf.as_ref().and_then(|user| d.pdf_after_undo(&best, user));
    let observed = chi2::histogram(&grid, dirs);
    let expected_counts: Vec<f64> = d.expected.grid.iter().map(|p| p * n as f64).collect();
    let residual = residual(&observed, &expected_counts);
    let chi2_result = chi2::test(&observed, &d.expected.grid, opts.alpha, 1);
    progress.update(1.0, "done");
    Ok(CheckReport {
        n,
        rejected_rows: samples.rejected_rows,
        expect: opts.expect,
        grid,
        chi2: chi2_result,
        observed,
        expected: expected_counts,
        residual,
        pdf: pdf.map(|p| p.0),
        pdf_after_undo,
        diagnosis: d.hypotheses,
        best_match: best,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
