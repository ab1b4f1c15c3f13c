//! Image error metrics against a reference, and the false-colour difference image.
//!
//! `relMSE = mean over pixels and channels of (x - ref)^2 / (ref^2 + 1e-2)`: the squared error
//! relative to the reference, with `1e-2` keeping black reference pixels from dominating.
//! A pixel that is NaN or infinite in either image is left out of the sums and counted: the
//! metrics are over the pixels both images hold finite values for (NaN when there are none),
//! and callers decide whether non-finite pixels make the comparison fail (the CLI's `compare`
//! and `converge` do unless told to skip them).

use crate::error::SizeMismatch;
use crate::image::HdrImage;
use serde::Serialize;

/// The `1e-2` of relMSE's denominator.
pub const RELMSE_EPSILON: f64 = 1e-2;

/// Errors of an image against a reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageError {
    pub rmse: f64,
    pub relmse: f64,
    pub mean_abs_error: f64,
    pub max_abs_error: f64,
    /// Pixels of the test image that were NaN or infinite (skipped in the sums).
    pub non_finite_pixels: u64,
    /// Pixels of the reference that were NaN or infinite (skipped in the sums).
    pub non_finite_reference_pixels: u64,
    /// Pixels the metrics are over (finite in both images).
    pub compared_pixels: u64,
    pub pixels: u64,
}

/// Both images the same size, or the mismatch.
pub(crate) fn same_size(test: &HdrImage, reference: &HdrImage) -> Result<(), SizeMismatch> {
    if (test.width(), test.height()) == (reference.width(), reference.height()) {
        return Ok(());
    }
    Err(SizeMismatch {
        test_width: test.width(),
        test_height: test.height(),
        reference_width: reference.width(),
        reference_height: reference.height(),
    })
}

/// Compare `test` against `reference` (same size).
pub fn compare(test: &HdrImage, reference: &HdrImage) -> Result<ImageError, SizeMismatch> {
    same_size(test, reference)?;
    let (mut se, mut rel, mut abs, mut max) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut bad, mut bad_reference) = (0u64, 0u64);
    let mut n = 0u64;
    for (a, r) in test.pixels().iter().zip(reference.pixels()) {
        let (a_ok, r_ok) = (a.iter().all(|c| c.is_finite()), r.iter().all(|c| c.is_finite()));
        bad += !a_ok as u64;
        bad_reference += !r_ok as u64;
        if !(a_ok && r_ok) {
            continue;
        }
        for k in 0..3 {
            let (x, y) = (a[k] as f64, r[k] as f64);
            let d = x - y;
            se += d * d;
            rel += d * d / (y * y + RELMSE_EPSILON);
            abs += d.abs();
            max = max.max(d.abs());
        }
        n += 3;
    }
    // Nothing finite to compare: no figure, not a perfect score.
    let n_f = if n > 0 { n as f64 } else { f64::NAN };
    Ok(ImageError {
        rmse: (se / n_f).sqrt(),
        relmse: rel / n_f,
        mean_abs_error: abs / n_f,
        max_abs_error: if n > 0 { max } else { f64::NAN },
        non_finite_pixels: bad,
        non_finite_reference_pixels: bad_reference,
        compared_pixels: n / 3,
        pixels: test.pixels().len() as u64,
    })
}

/// Range of the heatmap's colour scale in log10 of the per-pixel relative squared error.
pub const HEATMAP_LOG10_RANGE: (f32, f32) = (-6.0, 0.0);

/// Per-pixel relMSE (mean over channels) mapped log-scale through inferno, as 8-bit RGB rows;
/// non-finite pixels are magenta. Returns `(width, height, rgb bytes)`.
pub fn heatmap(test: &HdrImage, reference: &HdrImage) -> Result<(usize, usize, Vec<u8>), SizeMismatch> {
    same_size(test, reference)?;
    let (lo, hi) = HEATMAP_LOG10_RANGE;
    let mut out = Vec::with_capacity(test.pixels().len() * 3);
    for (a, r) in test.pixels().iter().zip(reference.pixels()) {
        if !(a.iter().all(|c| c.is_finite()) && r.iter().all(|c| c.is_finite())) {
            out.extend_from_slice(&[255, 0, 255]);
            continue;
        }
        let e: f64 = (0..3)
            .map(|k| {
                let y = r[k] as f64;
                let d = a[k] as f64 - y;
                d * d / (y * y + RELMSE_EPSILON)
            })
            .sum::<f64>()
            / 3.0;
        let t = (((e.max(1e-30).log10() as f32) - lo) / (hi - lo)).clamp(0.0, 1.0);
        out.extend_from_slice(&crate::tonemap::to_u8(crate::tonemap::inferno(t)));
    }
    Ok((test.width(), test.height(), out))
}
