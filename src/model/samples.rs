//! A sample set with its checks: drawn by one of envscope's strategies, or read from a CSV
//! another renderer wrote ([`crate::sampling::check`]); the histogram on the chi-square grid
//! beside the integrated pdf of the expected strategy, the test's verdict, the residual, for a
//! drawn set the map's total power estimated by every strategy at the same count, for a file the
//! diagnosis of its bugs; and the images the Samples panel shows of it.

use super::display::{self, Look, Rgba8};
use super::jobs::{JobError, JobProgress};
use super::map::MapData;
use crate::mapping::equirect;
use crate::progress::{Part, Progress};
use crate::sampling::check::{self, CheckOptions, CheckReport, Frame};
use crate::sampling::chi2::{self, Chi2Result};
use crate::sampling::{self, EnvSampler, Estimate, LuminanceLookup, Strategy};
use crate::tonemap;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to draw (persisted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct SampleSettings {
    /// The strategy drawn from, and the one a loaded file is checked against.
    pub strategy: Strategy,
    /// How the directions of a loaded file are oriented.
    pub frame: Frame,
    /// `N = 2^log2_n`, in [`SampleSettings::LOG2_RANGE`].
    pub log2_n: u32,
    pub seed: u64,
}

impl SampleSettings {
    pub const LOG2_RANGE: std::ops::RangeInclusive<u32> = 8..=20;

    pub fn n(&self) -> usize {
        1 << self.log2_n.clamp(*Self::LOG2_RANGE.start(), *Self::LOG2_RANGE.end())
    }
}

impl Default for SampleSettings {
    fn default() -> Self {
        SampleSettings { strategy: Strategy::Env, frame: Frame::YUp, log2_n: 14, seed: 1 }
    }
}

/// Whose samples a [`SampleResult`] holds.
#[derive(Clone, Debug, PartialEq)]
pub enum SampleSource {
    /// Drawn by envscope from the result's strategy.
    Drawn { seed: u64 },
    /// Read from a CSV and checked against the result's strategy.
    File {
        path: PathBuf,
        frame: Frame,
        /// Data rows in the file, and those without a usable direction.
        rows: u64,
        rejected_rows: u64,
        /// The header's columns, as written.
        columns: String,
    },
}

/// Named stages of a job and their seconds, in order.
pub type Stages = Vec<(String, f64)>;

/// One sample set with its checks.
pub struct SampleResult {
    pub map_id: u64,
    /// Drawn from, or expected of a file.
    pub strategy: Strategy,
    pub source: SampleSource,
    pub n: usize,
    pub dirs: Vec<glam::Vec3>,
    pub grid: chi2::Grid,
    pub observed: Vec<f64>,
    /// Expected counts (probability x n) per cell.
    pub expected: Vec<f64>,
    pub chi2: Chi2Result,
    /// `(observed - expected) / sqrt(max(expected, 0.5))` per grid cell.
    pub residual: Vec<f64>,
    /// Drawn sets: the map's power by every strategy at the same count (empty for a file).
    pub estimates: Vec<Estimate>,
    /// Files: the diagnosis and the pdf column's check.
    pub check: Option<CheckReport>,
    pub seconds: f64,
    /// Seconds of each stage of a drawn set, in order (empty for a file).
    pub stages: Stages,
    /// The panel's images for the look they were made with (see [`sample_images`]).
    pub images: Option<(Look, SampleImages)>,
}

/// What the Samples panel shows of a sample set, as RGBA8 images.
#[derive(Clone)]
pub struct SampleImages {
    /// The samples over the dimmed map (equirect).
    pub scatter: Rgba8,
    /// Both hemispheres, seen from +Z and -Z.
    pub sphere: Rgba8,
    /// Observed and expected counts on the grid, on one log scale.
    pub histogram: Rgba8,
    pub expected: Rgba8,
    /// The residual ([`check::displayed_residual`]) in a diverging colour map over the dimmed
    /// map (equirect), full colour at `residual_range` standard deviations.
    pub residual: Rgba8,
    pub residual_range: f64,
}

impl SampleResult {
    /// Whose samples these are, in a line.
    pub fn describe(&self) -> String {
        match &self.source {
            SampleSource::Drawn { seed } => format!("{} samples drawn from {}, seed {seed}", self.n, self.strategy),
            SampleSource::File { path, rejected_rows, frame, .. } => format!(
                "{}: {} samples{}{}, checked against {}",
                path.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| path.display().to_string()),
                self.n,
                if *rejected_rows > 0 { format!(" ({rejected_rows} rows rejected)") } else { String::new() },
                if *frame == Frame::ZUp { ", read z-up" } else { "" },
                self.strategy
            ),
        }
    }

    /// The file the samples came from.
    pub fn file(&self) -> Option<&Path> {
        match &self.source {
            SampleSource::File { path, .. } => Some(path),
            SampleSource::Drawn { .. } => None,
        }
    }
}

/// Draw samples, histogram them against the strategy's expectation and estimate the map's
/// power with every strategy at the same count: [`draw_samples_first`], then
/// [`estimate_powers`].
pub fn draw_samples(
    map: &MapData,
    settings: SampleSettings,
    look: Look,
    progress: &JobProgress,
) -> Result<SampleResult, JobError> {
    let t0 = Instant::now();
    let (mut samples, sampler) =
        draw_samples_first(map, settings, look, &Part { inner: progress, start: 0.0, span: 0.5 })?;
    let (estimates, stages) =
        estimate_powers(map, settings, sampler, &Part { inner: progress, start: 0.5, span: 0.5 })?;
    samples.estimates = estimates;
    samples.stages.extend(stages);
    samples.seconds = t0.elapsed().as_secs_f64();
    progress.update(1.0, "done");
    Ok(samples)
}

/// What the Samples panel shows first: the draws, the chi-square test against the strategy's
/// expected counts and the images, without the power estimates (the sampler comes back for
/// [`estimate_powers`], which then need not build it again).
pub fn draw_samples_first(
    map: &MapData,
    settings: SampleSettings,
    look: Look,
    progress: &dyn Progress,
) -> Result<(SampleResult, EnvSampler), JobError> {
    let t0 = Instant::now();
    let mut stages = Vec::new();
    let mut stage_start = Instant::now();
    let mut stage = |name: String| {
        stages.push((name, stage_start.elapsed().as_secs_f64()));
        stage_start = Instant::now();
    };
    let (strategy, n, seed) = (settings.strategy, settings.n(), settings.seed);
    progress.update(0.0, "building sampler");
    let sampler = EnvSampler::build(&map.image, map.layout, strategy, Default::default());
    stage(format!("{strategy} sampler"));
    progress.update(0.4, "drawing");
    let drawn = sampling::draw(&sampler, n, seed);
    let dirs: Vec<glam::Vec3> = drawn.iter().map(|s| s.direction).collect();
    stage("drawing".into());
    progress.update(0.5, "chi-square");
    let grid = check::grid_for(n);
    let observed = chi2::histogram(&grid, &dirs);
    let prob = sampler.expected_cells(&grid, 8);
    let result = chi2::test(&observed, &prob, 0.01, 1);
    let expected: Vec<f64> = prob.iter().map(|p| p * n as f64).collect();
    stage("chi-square (expected counts)".into());
    let mut samples = SampleResult {
        map_id: map.id,
        strategy,
        source: SampleSource::Drawn { seed },
        n,
        dirs,
        grid,
        residual: check::residual(&observed, &expected),
        observed,
        expected,
        chi2: result,
        estimates: Vec::new(),
        check: None,
        seconds: 0.0,
        stages,
        images: None,
    };
    progress.update(0.8, "images");
    let t_images = Instant::now();
    samples.images = Some((look, sample_images(map, &samples, &look)));
    samples.stages.push(("images".into(), t_images.elapsed().as_secs_f64()));
    samples.seconds = t0.elapsed().as_secs_f64();
    progress.update(1.0, "done");
    Ok((samples, sampler))
}

/// The map's total power estimated by every strategy from `settings.n()` draws (`sampler` is
/// the one of `settings.strategy`: its estimate comes first and it is dropped before the others
/// are built, one at a time, so that at most one sampler is held: 1.6 GB each at 16384 x 8192),
/// in [`Strategy::ALL`]'s order, with each strategy's seconds.
pub fn estimate_powers(
    map: &MapData,
    settings: SampleSettings,
    sampler: EnvSampler,
    progress: &dyn Progress,
) -> Result<(Vec<Estimate>, Stages), JobError> {
    let (strategy, n, seed) = (settings.strategy, settings.n(), settings.seed);
    let lookup = LuminanceLookup::new(&map.image, map.layout);
    let estimate = |s: &EnvSampler| sampling::estimate_power(s, &lookup, n, seed ^ 0x5eed, Some(map.stats.total_power));
    let t = Instant::now();
    let mut own = Some((estimate(&sampler), t.elapsed().as_secs_f64()));
    drop(sampler);
    let mut estimates = Vec::new();
    let mut stages = Vec::new();
    for (i, s) in Strategy::ALL.into_iter().enumerate() {
        if progress.cancelled() {
            return Err(JobError::Cancelled);
        }
        let t = Instant::now();
        progress.update(i as f64 / Strategy::ALL.len() as f64, &format!("estimating power: {s}"));
        let (e, seconds) = match own.take_if(|_| s == strategy) {
            Some(done) => done,
            None => {
                (estimate(&EnvSampler::build(&map.image, map.layout, s, Default::default())), t.elapsed().as_secs_f64())
            }
        };
        estimates.push(e);
        stages.push((format!("power by {s}"), seconds));
    }
    progress.update(1.0, "done");
    Ok((estimates, stages))
}

/// Read the sample CSV at `path` (directions as `settings.frame` says) and check it against
/// `settings.strategy` on the map, as `envscope check-samples` does.
pub fn check_file(
    map: &MapData,
    path: &Path,
    settings: SampleSettings,
    look: Look,
    progress: &JobProgress,
) -> Result<SampleResult, JobError> {
    let t0 = Instant::now();
    progress.update(0.0, "reading the samples");
    let user = check::read_csv(path, settings.frame)?;
    if user.dirs.is_empty() {
        return Err(crate::error::Error::new(
            path,
            crate::ErrorKind::Invalid(format!("none of its {} rows holds a usable direction", user.rows)),
        )
        .into());
    }
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    let opts = CheckOptions { expect: settings.strategy, ..Default::default() };
    let scaled = Part { inner: progress, start: 0.2, span: 0.75 };
    let report = check::check(&map.image, map.layout, &user, &opts, &scaled)?;
    let mut samples = SampleResult {
        map_id: map.id,
        strategy: settings.strategy,
        source: SampleSource::File {
            path: path.to_path_buf(),
            frame: settings.frame,
            rows: user.rows,
            rejected_rows: user.rejected_rows,
            columns: user.columns,
        },
        n: user.dirs.len(),
        dirs: user.dirs,
        grid: report.grid,
        observed: report.observed.clone(),
        expected: report.expected.clone(),
        chi2: report.chi2.clone(),
        residual: report.residual.clone(),
        estimates: Vec::new(),
        check: Some(report),
        seconds: 0.0,
        stages: Vec::new(),
        images: None,
    };
    progress.update(0.95, "images");
    samples.images = Some((look, sample_images(map, &samples, &look)));
    samples.seconds = t0.elapsed().as_secs_f64();
    progress.update(1.0, "done");
    Ok(samples)
}

/// The colour of a drawn sample.
pub const SAMPLE_DOT: [u8; 3] = [90, 255, 120];

/// Mean opacity of the scatter where samples fall at the average density (see [`splat`]).
const SCATTER_MEAN_ALPHA: f64 = 0.3;

/// Paint `n` samples binned into `counts` (one per pixel of `rgba`) over the image. Each sample
/// covers its pixel with opacity `a`, and `c` samples with `1 - (1 - a)^c`. With Poisson counts
/// of mean `m` per pixel the image's mean opacity is about `1 - exp(-a m)`: `a` is 1 (every
/// sample a solid dot) while that stays under [`SCATTER_MEAN_ALPHA`], and falls as `1/m` above,
/// so uniform samples never cover more than that and denser regions stand out as more opaque:
/// at 2^20 samples the scatter shows where samples concentrate instead of a solid blob.
pub fn splat(rgba: &mut [u8], counts: &[u32], n: usize) {
    let pixels = counts.len().max(1) as f64;
    let mean = n as f64 / pixels;
    let a = (-(1.0 - SCATTER_MEAN_ALPHA).ln() / mean.max(1e-12)).min(1.0);
    for (px, &c) in rgba.chunks_exact_mut(4).zip(counts) {
        if c == 0 {
            continue;
        }
        let alpha = 1.0 - (1.0 - a).powi(c.min(i32::MAX as u32) as i32);
        for k in 0..3 {
            px[k] = (px[k] as f64 * (1.0 - alpha) + SAMPLE_DOT[k] as f64 * alpha).round() as u8;
        }
    }
}

/// Scatter over the map, both hemispheres, the histogram, the expected counts and the residual
/// over the map (made on the samples job for the look of the time; again if the look changes).
pub fn sample_images(map: &MapData, s: &SampleResult, look: &Look) -> SampleImages {
    let grid = &map.display.image;
    let (pw, ph) = (grid.width(), grid.height());
    let mut base = display::to_rgba8(grid, None, look);
    for px in base.chunks_exact_mut(4) {
        for c in &mut px[..3] {
            *c /= 3;
        }
    }
    let mut counts = vec![0u32; pw * ph];
    for d in &s.dirs {
        let (x, y) = equirect::dir_to_texel(*d, pw, ph);
        counts[y * pw + x] += 1;
    }
    splat(&mut base, &counts, s.dirs.len());
    // Hemispheres seen from +Z (left) and -Z (right), orthographic.
    let n = 256usize;
    let mut sphere = vec![0u8; 2 * n * n * 4];
    for side in 0..2 {
        for y in 0..n {
            for x in 0..n {
                let sx = 2.0 * (x as f32 + 0.5) / n as f32 - 1.0;
                let sy = 1.0 - 2.0 * (y as f32 + 0.5) / n as f32;
                let r2 = sx * sx + sy * sy;
                let i = (y * 2 * n + side * n + x) * 4;
                if r2 > 1.0 {
                    sphere[i..i + 4].copy_from_slice(&[20, 20, 20, 255]);
                    continue;
                }
                let z = (1.0 - r2).sqrt();
                let d = if side == 0 { glam::Vec3::new(sx, sy, z) } else { glam::Vec3::new(-sx, sy, -z) };
                let c = crate::mapping::resample::sample_bilinear(grid, crate::mapping::Layout::Equirect, d);
                let c = tonemap::to_u8(look.tonemap.apply(c, look.ev, look.offset));
                sphere[i..i + 4].copy_from_slice(&[c[0] / 3, c[1] / 3, c[2] / 3, 255]);
            }
        }
    }
    let mut counts = vec![0u32; 2 * n * n];
    for d in &s.dirs {
        let side = if d.z >= 0.0 { 0 } else { 1 };
        let sx = if side == 0 { d.x } else { -d.x };
        let x = (((sx + 1.0) * 0.5 * n as f32) as usize).min(n - 1);
        let y = (((1.0 - d.y) * 0.5 * n as f32) as usize).min(n - 1);
        counts[y * 2 * n + side * n + x] += 1;
    }
    splat(&mut sphere, &counts, s.dirs.len());
    // Histogram and expectation on one scale: log(1 + count), so that a sun's cell does not
    // hide the sky's structure.
    let g = s.grid;
    let max = s.observed.iter().chain(&s.expected).copied().fold(0.0, f64::max).max(1e-9).ln_1p();
    let cells = |v: &[f64]| -> Vec<u8> {
        v.iter()
            .flat_map(|&c| {
                let t = tonemap::to_u8(tonemap::inferno((c.max(0.0).ln_1p() / max) as f32));
                [t[0], t[1], t[2], 255]
            })
            .collect()
    };
    // The residual over the map: each display pixel takes the colour of its grid cell.
    let shown = check::displayed_residual(&s.observed, &s.expected);
    let residual_range = check::residual_range(&shown);
    // Cells that fit show the map through; the further off, the more opaque the colour.
    let mut over = display::to_rgba8(grid, None, look);
    for y in 0..ph {
        for x in 0..pw {
            let d = equirect::uv_to_dir(glam::Vec2::new((x as f32 + 0.5) / pw as f32, (y as f32 + 0.5) / ph as f32));
            let t = (shown.get(g.cell(d)).copied().unwrap_or(0.0) / residual_range) as f32;
            let c = tonemap::diverging(t);
            let alpha = 0.15 + 0.85 * t.abs().min(1.0);
            let i = (y * pw + x) * 4;
            for k in 0..3 {
                let under = over[i + k] as f32 / 255.0 * 0.5;
                over[i + k] = tonemap::to_u8([under * (1.0 - alpha) + c[k] * alpha; 3])[0];
            }
        }
    }
    SampleImages {
        scatter: (pw, ph, base),
        sphere: (2 * n, n, sphere),
        histogram: (g.phi_bins, g.cos_theta_bins, cells(&s.observed)),
        expected: (g.phi_bins, g.cos_theta_bins, cells(&s.expected)),
        residual: (pw, ph, over),
        residual_range,
    }
}
