//! A drawn sample set of one strategy with its checks: the histogram on the chi-square grid
//! beside the integrated pdf, the test's verdict, and the map's total power estimated by every
//! strategy at the same count; and the images the Samples panel shows of it.

use super::display::{self, Look, Rgba8};
use super::jobs::{JobError, JobProgress};
use super::map::MapData;
use crate::mapping::equirect;
use crate::progress::Progress;
use crate::sampling::chi2::{self, Chi2Result};
use crate::sampling::{self, EnvSampler, Estimate, LuminanceLookup, Strategy};
use crate::tonemap;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What to draw (persisted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct SampleSettings {
    pub strategy: Strategy,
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
        SampleSettings { strategy: Strategy::Env, log2_n: 14, seed: 1 }
    }
}

/// One drawn sample set with its checks.
pub struct SampleResult {
    pub map_id: u64,
    pub strategy: Strategy,
    pub n: usize,
    pub seed: u64,
    pub dirs: Vec<glam::Vec3>,
    pub grid: chi2::Grid,
    pub observed: Vec<f64>,
    /// Expected counts (probability x n) per cell.
    pub expected: Vec<f64>,
    pub chi2: Chi2Result,
    pub estimates: Vec<Estimate>,
    pub seconds: f64,
    /// The panel's images for the look they were made with (see [`sample_images`]).
    pub images: Option<(Look, [Rgba8; 4])>,
}

/// Draw samples, histogram them against the strategy's expectation and estimate the map's
/// power with every strategy at the same count.
pub fn draw_samples(
    map: &MapData,
    settings: SampleSettings,
    look: Look,
    progress: &JobProgress,
) -> Result<SampleResult, JobError> {
    let t0 = Instant::now();
    let (strategy, n, seed) = (settings.strategy, settings.n(), settings.seed);
    progress.update(0.0, "building sampler");
    let sampler = EnvSampler::build(&map.image, map.layout, strategy, Default::default());
    progress.update(0.2, "drawing");
    let drawn = sampling::draw(&sampler, n, seed);
    let dirs: Vec<glam::Vec3> = drawn.iter().map(|s| s.direction).collect();
    progress.update(0.4, "chi-square");
    let grid = chi2::Grid::default();
    let observed = chi2::histogram(&grid, &dirs);
    let prob = sampler.expected_cells(&grid, 8);
    let result = chi2::test(&observed, &prob, 0.01, 1);
    let expected = prob.iter().map(|p| p * n as f64).collect();
    let lookup = LuminanceLookup::new(&map.image, map.layout);
    let mut estimates = Vec::new();
    for (i, s) in Strategy::ALL.iter().enumerate() {
        if progress.cancelled() {
            return Err(JobError::Cancelled);
        }
        progress.update(0.5 + 0.5 * i as f64 / Strategy::ALL.len() as f64, &format!("estimating power: {s}"));
        let other = (*s != strategy).then(|| EnvSampler::build(&map.image, map.layout, *s, Default::default()));
        estimates.push(sampling::estimate_power(
            other.as_ref().unwrap_or(&sampler),
            &lookup,
            n,
            seed ^ 0x5eed,
            Some(map.stats.total_power),
        ));
    }
    let mut samples = SampleResult {
        map_id: map.id,
        strategy,
        n,
        seed,
        dirs,
        grid,
        observed,
        expected,
        chi2: result,
        estimates,
        seconds: t0.elapsed().as_secs_f64(),
        images: None,
    };
    progress.update(0.95, "images");
    samples.images = Some((look, sample_images(map, &samples, &look)));
    progress.update(1.0, "done");
    Ok(samples)
}

/// Scatter over the map, both hemispheres, the histogram and the expected counts, as RGBA8
/// images (made on the samples job for the look of the time; again if the look changes).
pub fn sample_images(map: &MapData, s: &SampleResult, look: &Look) -> [Rgba8; 4] {
    let grid = &map.display.image;
    let (pw, ph) = (grid.width(), grid.height());
    let mut base = display::to_rgba8(grid, None, look);
    for px in base.chunks_exact_mut(4) {
        for c in &mut px[..3] {
            *c /= 3;
        }
    }
    let dot = [90u8, 255, 120, 255];
    for d in &s.dirs {
        let (x, y) = equirect::dir_to_texel(*d, pw, ph);
        base[(y * pw + x) * 4..(y * pw + x) * 4 + 4].copy_from_slice(&dot);
    }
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
    for d in &s.dirs {
        let side = if d.z >= 0.0 { 0 } else { 1 };
        let sx = if side == 0 { d.x } else { -d.x };
        let x = (((sx + 1.0) * 0.5 * n as f32) as usize).min(n - 1);
        let y = (((1.0 - d.y) * 0.5 * n as f32) as usize).min(n - 1);
        let i = (y * 2 * n + side * n + x) * 4;
        sphere[i..i + 4].copy_from_slice(&dot);
    }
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
    [
        (pw, ph, base),
        (2 * n, n, sphere),
        (g.phi_bins, g.cos_theta_bins, cells(&s.observed)),
        (g.phi_bins, g.cos_theta_bins, cells(&s.expected)),
    ]
}
