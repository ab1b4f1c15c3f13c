//! The HDR image type and the sanitized view used by sampling and baking (statistics, which
//! need a layout, are in [`crate::stats`]).
//!
//! Pixels are linear RGB `f32`, row-major, row 0 at the top. The raw image keeps whatever the
//! file held (NaN, infinities, negatives) so the viewer can show them; numerical work goes
//! through [`HdrImage::sanitized`], which replaces them and counts what it changed.

use rayon::prelude::*;
use serde::Serialize;

/// Linear RGB.
pub type Rgb = [f32; 3];

/// Rec. 709 / sRGB-primaries luminance `Y = 0.2126 R + 0.7152 G + 0.0722 B`.
#[inline]
pub fn luminance(c: Rgb) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// A linear RGB float image.
#[derive(Clone, Debug, PartialEq)]
pub struct HdrImage {
    width: usize,
    height: usize,
    pixels: Vec<Rgb>,
}

impl HdrImage {
    /// A black image. Panics if `width * height` overflows; callers that take sizes from files
    /// check them against the I/O size limits first.
    pub fn new(width: usize, height: usize) -> Self {
        Self::filled(width, height, [0.0; 3])
    }

    pub fn filled(width: usize, height: usize, value: Rgb) -> Self {
        let n = width.checked_mul(height).expect("image size overflows usize");
        Self { width, height, pixels: vec![value; n] }
    }

    /// Wrap a pixel buffer; `None` if its length is not `width * height`.
    pub fn from_pixels(width: usize, height: usize, pixels: Vec<Rgb>) -> Option<Self> {
        (width.checked_mul(height) == Some(pixels.len())).then_some(Self { width, height, pixels })
    }

    /// Build an image from a function of the texel, in parallel over rows.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(usize, usize) -> Rgb + Sync) -> Self {
        let mut img = Self::new(width, height);
        if width > 0 {
            img.pixels.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
                for (x, p) in row.iter_mut().enumerate() {
                    *p = f(x, y);
                }
            });
        }
        img
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn pixels(&self) -> &[Rgb] {
        &self.pixels
    }
    pub fn pixels_mut(&mut self) -> &mut [Rgb] {
        &mut self.pixels
    }
    pub fn into_pixels(self) -> Vec<Rgb> {
        self.pixels
    }
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> Rgb {
        self.pixels[y * self.width + x]
    }
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, value: Rgb) {
        self.pixels[y * self.width + x] = value;
    }
    pub fn row(&self, y: usize) -> &[Rgb] {
        &self.pixels[y * self.width..(y + 1) * self.width]
    }

    /// Copy of the rectangle at `(x0, y0)` of size `w x h` (must lie inside the image).
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> HdrImage {
        HdrImage::from_fn(w, h, |x, y| self.get(x0 + x, y0 + y))
    }

    /// Copy `src` into this image with its top-left corner at `(x0, y0)`.
    pub fn blit(&mut self, src: &HdrImage, x0: usize, y0: usize) {
        for y in 0..src.height {
            let dst = (y0 + y) * self.width + x0;
            self.pixels[dst..dst + src.width].copy_from_slice(src.row(y));
        }
    }

    /// Counts of the texel classes that need care. A texel is counted once per class if any
    /// channel is in it.
    pub fn count_special(&self) -> SpecialCounts {
        self.pixels
            .par_iter()
            .fold(SpecialCounts::default, |mut acc, p| {
                acc.add(p);
                acc
            })
            .reduce(SpecialCounts::default, SpecialCounts::merge)
    }

    /// The largest finite channel value (0 if there is none).
    pub fn max_finite_channel(&self) -> f32 {
        self.pixels
            .par_iter()
            .map(|p| p.iter().copied().filter(|c| c.is_finite()).fold(0.0f32, f32::max))
            .reduce(|| 0.0, f32::max)
    }

    /// What +Inf channels become in the sanitized view: the largest finite channel value, or 0
    /// when the image has no +Inf (then nothing needs replacing) or no finite value.
    pub fn inf_replacement(&self) -> f32 {
        if self.pixels.par_iter().any(|p| p.contains(&f32::INFINITY)) {
            self.max_finite_channel()
        } else {
            0.0
        }
    }

    /// Texels that [`HdrImage::sanitized`] would change.
    pub fn count_changed_by_sanitizing(&self) -> u64 {
        self.pixels.par_iter().filter(|p| p.iter().any(|&c| needs_sanitizing(c))).count() as u64
    }

    /// Sanitized luminance of every texel, row-major (see [`HdrImage::sanitized`]).
    pub fn sanitized_luminance(&self) -> Vec<f32> {
        let r = self.inf_replacement();
        self.pixels.par_iter().map(|p| luminance(p.map(|c| sanitize_channel(c, r)))).collect()
    }

    /// The view that sampling and baking use: per channel, NaN and -Inf become 0, negatives
    /// become 0, and +Inf becomes the largest finite channel value in the image (0 if the image
    /// has no finite value). Returns the new image and what was changed.
    pub fn sanitized(&self) -> (HdrImage, SanitizeReport) {
        let counts = self.count_special();
        if counts.nan_texels == 0 && counts.inf_texels == 0 && counts.negative_texels == 0 {
            return (self.clone(), SanitizeReport { counts, changed_texels: 0, inf_replacement: 0.0 });
        }
        let inf_replacement = if counts.pos_inf_texels > 0 { self.max_finite_channel() } else { 0.0 };
        let pixels: Vec<Rgb> =
            self.pixels.par_iter().map(|p| p.map(|c| sanitize_channel(c, inf_replacement))).collect();
        let changed_texels = self.count_changed_by_sanitizing();
        (
            HdrImage { width: self.width, height: self.height, pixels },
            SanitizeReport { counts, changed_texels, inf_replacement },
        )
    }
}

#[inline]
fn needs_sanitizing(c: f32) -> bool {
    c.is_nan() || c < 0.0 || c == f32::INFINITY
}

/// One channel of the sanitized view: NaN and negatives (incl. -Inf) to 0, +Inf to
/// `inf_replacement` (see [`HdrImage::inf_replacement`]).
#[inline]
pub fn sanitize_channel(c: f32, inf_replacement: f32) -> f32 {
    if c.is_nan() || c < 0.0 {
        0.0 // also catches -Inf
    } else if c == f32::INFINITY {
        inf_replacement
    } else {
        c
    }
}

/// Texels per class; a texel with several bad channels counts once in each class it touches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SpecialCounts {
    pub nan_texels: u64,
    /// +Inf or -Inf in some channel.
    pub inf_texels: u64,
    pub pos_inf_texels: u64,
    /// A finite negative value in some channel.
    pub negative_texels: u64,
}

impl SpecialCounts {
    pub(crate) fn add(&mut self, p: &Rgb) {
        self.nan_texels += p.iter().any(|c| c.is_nan()) as u64;
        self.inf_texels += p.iter().any(|c| c.is_infinite()) as u64;
        self.pos_inf_texels += p.contains(&f32::INFINITY) as u64;
        self.negative_texels += p.iter().any(|&c| c.is_finite() && c < 0.0) as u64;
    }
    pub(crate) fn merge(a: Self, b: Self) -> Self {
        Self {
            nan_texels: a.nan_texels + b.nan_texels,
            inf_texels: a.inf_texels + b.inf_texels,
            pos_inf_texels: a.pos_inf_texels + b.pos_inf_texels,
            negative_texels: a.negative_texels + b.negative_texels,
        }
    }
}

/// What [`HdrImage::sanitized`] changed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SanitizeReport {
    pub counts: SpecialCounts,
    /// Texels with at least one channel replaced.
    pub changed_texels: u64,
    /// The value +Inf channels became.
    pub inf_replacement: f32,
}
