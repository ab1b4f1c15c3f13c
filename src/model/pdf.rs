//! A strategy's sampling pdf over the display grid (log scale, as a heatmap) and the texels that
//! hold the most probability.

use super::jobs::{JobError, JobProgress};
use super::map::MapData;
use crate::image::HdrImage;
use crate::progress::Progress;
use crate::sampling::{EnvSampler, Strategy};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// How many of the most probable texels are listed.
pub const TOP_TEXELS: usize = 16;

/// The pdf of one strategy over the display grid, and the texels holding the most probability.
pub struct PdfResult {
    pub map_id: u64,
    pub strategy: Strategy,
    pub sampler: Arc<EnvSampler>,
    /// `log10 pdf` per display texel (NaN where the pdf is 0).
    pub log_pdf: HdrImage,
    pub log_range: (f32, f32),
    /// `log_pdf` through inferno over `log_range` as RGBA8 (black where the pdf is 0), made on
    /// the job so the panel's first frame only uploads it.
    pub heatmap: Vec<u8>,
    /// `(x, y, probability)` of the full-resolution texels with the most probability.
    pub top: Vec<(usize, usize, f64)>,
    pub seconds: f64,
}

/// Build `strategy`'s sampler for the map, its pdf over the display grid and its top texels.
pub fn build_pdf(map: &MapData, strategy: Strategy, progress: &JobProgress) -> Result<PdfResult, JobError> {
    let t0 = Instant::now();
    progress.update(0.0, "building sampler");
    let sampler = Arc::new(EnvSampler::build(&map.image, map.layout, strategy, Default::default()));
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    progress.update(0.4, "pdf over the display grid");
    let grid = &map.display.image;
    let (pw, ph) = (grid.width(), grid.height());
    let pdf = sampler.pdf_equirect_grid(pw, ph);
    let mut log_pdf = HdrImage::new(pw, ph);
    log_pdf.pixels_mut().par_iter_mut().zip(pdf.par_iter()).for_each(|(p, &pdf)| {
        let l = if pdf > 0.0 { pdf.log10() } else { f32::NAN };
        *p = [l, l, l];
    });
    let (lo, hi) = log_pdf
        .pixels()
        .par_iter()
        .map(|p| p[0])
        .filter(|v| v.is_finite())
        .fold(|| (f32::INFINITY, f32::NEG_INFINITY), |a, v| (a.0.min(v), a.1.max(v)))
        .reduce(|| (f32::INFINITY, f32::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)));
    let log_range = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 1.0, lo + 1.0)
    } else {
        (-1.0, 1.0)
    };
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    progress.update(0.6, "top texels");
    let top = top_texels(&sampler);
    let (lo, hi) = log_range;
    let mut heatmap = vec![0u8; log_pdf.pixels().len() * 4];
    heatmap.par_chunks_mut(4).zip(log_pdf.pixels().par_iter()).for_each(|(out, p)| {
        let c = if p[0].is_finite() {
            crate::tonemap::to_u8(crate::tonemap::inferno((p[0] - lo) / (hi - lo)))
        } else {
            [0, 0, 0]
        };
        out.copy_from_slice(&[c[0], c[1], c[2], 255]);
    });
    progress.update(1.0, "done");
    Ok(PdfResult {
        map_id: map.id,
        strategy,
        sampler,
        log_pdf,
        log_range,
        heatmap,
        top,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The full-resolution texels with the most probability, read from the sampler's tables (one
/// subtraction a texel: no directions, no trigonometry).
fn top_texels(sampler: &EnvSampler) -> Vec<(usize, usize, f64)> {
    let (w, h) = sampler.size();
    let mut top: Vec<(usize, usize, f64)> = (0..h)
        .into_par_iter()
        .fold(Vec::new, |mut best: Vec<(usize, usize, f64)>, y| {
            for x in 0..w {
                let p = sampler.texel_probability(x, y);
                if best.len() < TOP_TEXELS || p > best[TOP_TEXELS - 1].2 {
                    best.push((x, y, p));
                    best.sort_by(|a, b| b.2.total_cmp(&a.2));
                    best.truncate(TOP_TEXELS);
                }
            }
            best
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a.sort_by(|x, y| y.2.total_cmp(&x.2));
            a.truncate(TOP_TEXELS);
            a
        });
    top.retain(|t| t.2 > 0.0);
    top
}
