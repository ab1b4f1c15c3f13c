//! FLIP, NVIDIA's perceptual image difference (Andersson et al., HPG 2020; HDR-FLIP, EGSR
//! 2021), for rendered HDR images against a reference.
//!
//! LDR-FLIP is NVIDIA's reference C++ code through the `nv-flip` crate. HDR-FLIP is layered on
//! it here exactly as the reference tool does it (`FLIP::evaluate` with `useHDR`): exposures
//! from `c_start = log2(x_max / Y_max)` to `c_stop = log2(x_max / Y_median)` of the reference's
//! luminance (`x_max`: where the ACES fit reaches 0.85), `max(2, ceil(c_stop - c_start))` evenly
//! spaced exposures, each image scaled by `2^c`, ACES-tone-mapped, clamped to `[0, 1]` and
//! compared by LDR-FLIP; the error map is the largest error over the exposures.
//!
//! Where this differs from the reference, and why:
//! - `nv-flip` takes 8-bit sRGB images, so each tone-mapped exposure is quantised to 8 bits
//!   before LDR-FLIP (the reference keeps floats). Checked against the reference
//!   (`flip_evaluator` 1.7, NVIDIA's Python package) in `tests/flip.rs`: the means agree within
//!   the tolerance stated there.
//! - Negative, NaN and infinite texels are read as 0 (and counted): FLIP's filters would spread
//!   a NaN over the whole map.
//! - A reference with a median luminance of 0 takes its smallest non-zero luminance for
//!   `c_stop` (the reference would divide by zero); an all-black reference uses exposure 0
//!   only. At most [`MAX_EXPOSURES`] exposures are evaluated.
//!
//! Pixels per degree default to the reference's 67.02 (a 0.7 m wide 3840-pixel display seen
//! from 0.7 m). Error values lie in `[0, 1]`.

use crate::error::SizeMismatch;
use crate::image::{luminance, HdrImage};
use rayon::prelude::*;
use serde::Serialize;

/// The reference tool's default pixels per degree.
pub fn default_pixels_per_degree() -> f32 {
    nv_flip::pixels_per_degree(0.7, 3840.0, 0.7)
}

/// The most exposures HDR-FLIP evaluates (a reference spanning more stops is sampled coarser).
pub const MAX_EXPOSURES: usize = 32;

/// The ACES fit the reference tool tone-maps with (its `ToneMappingCoefficients[1]`; the 0.6
/// cancels ACES's pre-exposure).
const ACES: [f32; 6] = [0.6 * 0.6 * 2.51, 0.6 * 0.03, 0.0, 0.6 * 0.6 * 2.43, 0.6 * 0.59, 0.14];

#[inline]
fn aces(x: f32) -> f32 {
    let t = &ACES;
    ((x * x) * t[0] + x * t[1] + t[2]) / (x * x * t[3] + x * t[4] + t[5])
}

#[inline]
fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// An HDR-FLIP comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlipResult {
    /// Mean of the error map (the figure FLIP's papers and tool report).
    pub mean: f64,
    pub max: f32,
    /// The error at the 50th and 99th percentile pixel.
    pub median: f32,
    pub p99: f32,
    pub start_exposure: f32,
    pub stop_exposure: f32,
    pub exposures: usize,
    pub pixels_per_degree: f32,
    /// Texels of either image read as 0 (negative, NaN or infinite).
    pub replaced_texels: u64,
    pub width: usize,
    pub height: usize,
    /// Per-pixel error in `[0, 1]`, rows from the top.
    #[serde(skip)]
    pub error_map: Vec<f32>,
}

/// FLIP's magma colour map sampled at `n` evenly spaced values of 0..1 (for legends).
pub fn magma_ramp(n: usize) -> Vec<[u8; 3]> {
    let n = n.max(2);
    let values: Vec<f32> = (0..n).map(|i| i as f32 / (n - 1) as f32).collect();
    let rgb = nv_flip::FlipImageFloat::with_data(n as u32, 1, &values).apply_color_lut(&nv_flip::magma_lut()).to_vec();
    rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

impl FlipResult {
    /// The error map through FLIP's magma colour map, as 8-bit RGB rows.
    pub fn magma_rgb(&self) -> Vec<u8> {
        let lut = nv_flip::FlipImageFloat::with_data(self.width as u32, self.height as u32, &self.error_map)
            .apply_color_lut(&nv_flip::magma_lut());
        lut.to_vec()
    }
}

/// The reference tool's exposure range for `reference` (linear RGB).
pub fn exposure_range(reference: &HdrImage) -> (f32, f32) {
    // x_max: the positive root of aces(x) = 0.85.
    let t = 0.85f32;
    let (a, b, c) = (ACES[0] - t * ACES[3], ACES[1] - t * ACES[4], ACES[2] - t * ACES[5]);
    let x_max = if a == 0.0 {
        -c / b
    } else {
        let d1 = -0.5 * (b / a);
        d1 + (d1 * d1 - c / a).sqrt()
    };
    let mut lum: Vec<f32> = reference.pixels().iter().map(|p| luminance(clean(*p))).collect();
    let y_max = lum.iter().copied().fold(0.0f32, f32::max);
    if y_max <= 0.0 {
        return (0.0, 0.0);
    }
    let y_min = lum.iter().copied().filter(|&y| y > 0.0).fold(f32::INFINITY, f32::min);
    let mid = lum.len() / 2;
    let y_median = *lum.select_nth_unstable_by(mid, f32::total_cmp).1;
    let y_stop = if y_median > 0.0 { y_median } else { y_min };
    ((x_max / y_max).log2(), (x_max / y_stop).log2())
}

#[inline]
fn clean(p: [f32; 3]) -> [f32; 3] {
    p.map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 })
}

/// `img` at exposure `c`, tone-mapped and in 8-bit sRGB (what LDR-FLIP reads).
fn exposed_srgb8(img: &[[f32; 3]], c: f32) -> Vec<u8> {
    let scale = c.exp2();
    let mut out = Vec::with_capacity(img.len() * 3);
    for p in img {
        for v in p {
            let ldr = aces(v * scale).clamp(0.0, 1.0);
            out.push((linear_to_srgb(ldr) * 255.0 + 0.5) as u8);
        }
    }
    out
}

/// HDR-FLIP of `test` against `reference` (linear RGB, same size) at `pixels_per_degree`.
pub fn hdr_flip(test: &HdrImage, reference: &HdrImage, pixels_per_degree: f32) -> Result<FlipResult, SizeMismatch> {
    super::compare::same_size(test, reference)?;
    let (w, h) = (test.width(), test.height());
    let dirty =
        |img: &HdrImage| img.pixels().iter().map(|p| p.iter().any(|v| !v.is_finite() || *v < 0.0) as u64).sum::<u64>();
    let replaced_texels = dirty(test) + dirty(reference);
    let test_px: Vec<[f32; 3]> = test.pixels().iter().map(|p| clean(*p)).collect();
    let ref_px: Vec<[f32; 3]> = reference.pixels().iter().map(|p| clean(*p)).collect();
    let (start, stop) = exposure_range(reference);
    let exposures = if stop > start { ((stop - start).ceil() as usize).clamp(2, MAX_EXPOSURES) } else { 1 };
    let step = if exposures > 1 { (stop - start) / (exposures - 1) as f32 } else { 0.0 };
    let maps: Vec<Vec<f32>> = (0..exposures)
        .into_par_iter()
        .map(|i| {
            let c = start + i as f32 * step;
            let r = nv_flip::FlipImageRgb8::with_data(w as u32, h as u32, &exposed_srgb8(&ref_px, c));
            let t = nv_flip::FlipImageRgb8::with_data(w as u32, h as u32, &exposed_srgb8(&test_px, c));
            nv_flip::flip(r, t, pixels_per_degree).to_vec()
        })
        .collect();
    let mut error_map = vec![0.0f32; w * h];
    for m in &maps {
        for (e, v) in error_map.iter_mut().zip(m) {
            *e = e.max(if v.is_finite() { *v } else { 0.0 });
        }
    }
    let mean = error_map.iter().map(|&v| v as f64).sum::<f64>() / error_map.len().max(1) as f64;
    let mut sorted = error_map.clone();
    sorted.sort_unstable_by(f32::total_cmp);
    let at = |q: f64| sorted.get(((sorted.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    Ok(FlipResult {
        mean,
        max: sorted.last().copied().unwrap_or(0.0),
        median: at(0.5),
        p99: at(0.99),
        start_exposure: start,
        stop_exposure: stop,
        exposures,
        pixels_per_degree,
        replaced_texels,
        width: w,
        height: h,
        error_map,
    })
}

/// LDR-FLIP of two 8-bit sRGB images (RGB rows, same size): the reference C++ code unchanged.
pub fn ldr_flip(
    test_srgb8: &[u8],
    reference_srgb8: &[u8],
    width: usize,
    height: usize,
    pixels_per_degree: f32,
) -> Vec<f32> {
    let r = nv_flip::FlipImageRgb8::with_data(width as u32, height as u32, reference_srgb8);
    let t = nv_flip::FlipImageRgb8::with_data(width as u32, height as u32, test_srgb8);
    nv_flip::flip(r, t, pixels_per_degree).to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_no_error_and_a_difference_has_some() {
        let a = HdrImage::from_fn(32, 24, |x, y| [x as f32 * 0.1, y as f32 * 0.05, 1.0]);
        let same = hdr_flip(&a, &a, default_pixels_per_degree()).unwrap();
        assert_eq!(same.mean, 0.0);
        assert!(same.exposures >= 2);
        let mut b = a.clone();
        for p in b.pixels_mut().iter_mut().step_by(3) {
            p[1] *= 3.0;
        }
        let diff = hdr_flip(&b, &a, default_pixels_per_degree()).unwrap();
        assert!(diff.mean > 0.05 && diff.max <= 1.0, "{diff:?}");
    }

    #[test]
    fn black_nan_and_mismatched_inputs_are_handled() {
        let black = HdrImage::new(8, 8);
        let r = hdr_flip(&black, &black, 67.0).unwrap();
        assert_eq!((r.mean, r.exposures), (0.0, 1));
        let mut nan = HdrImage::from_fn(8, 8, |_, _| [0.5; 3]);
        nan.pixels_mut()[3] = [f32::NAN, -1.0, f32::INFINITY];
        let r = hdr_flip(&nan, &black, 67.0).unwrap();
        assert!(r.mean.is_finite() && r.replaced_texels == 1);
        assert!(hdr_flip(&HdrImage::new(4, 4), &black, 67.0).is_err());
        // More than half of the reference black: the stop exposure comes from its dimmest
        // lit pixel, not a division by zero.
        let mut sparse = HdrImage::new(8, 8);
        sparse.pixels_mut()[0] = [100.0; 3];
        sparse.pixels_mut()[1] = [0.01; 3];
        let (start, stop) = exposure_range(&sparse);
        assert!(start.is_finite() && stop.is_finite() && stop > start);
    }
}
