//! A map split into a few hot texels (a sun, a studio light) and the smooth rest, each kept as
//! a power-preserving pyramid: the specular chain filters mip 0 split this way, and its error
//! report's reference sums the source split this way.
//!
//! Why split: GGX's tail is long, so a sun 1e4 times brighter than the sky lights every glossy
//! texel through it. Sampling the lobe misses it (fireflies, or a missing sun) and sampling the
//! map in proportion to luminance spends every sample on it. Summing the hot texels exactly
//! (each with its solid angle) leaves a rest whose largest value is bounded by the threshold,
//! which filtered importance sampling or an exact sum over a reduced copy handle at a fraction
//! of the cost, without noise.
//!
//! The rule: a texel is hot when its luminance `Y` is above `T = max(`[`HOT_MEDIAN_FACTOR`]` x
//! median Y, Y of the `MAX_HOT_TEXELS`-th brightest texel)`; its excess over the threshold,
//! `L (1 - T / Y)`, goes to the hot part and `L T / Y` stays in the rest, so `hot + rest == mip
//! 0` texel by texel (same chromaticity in both) and nothing is counted twice. An overcast sky has
//! no texel 64x its median and so no hot part. The factor was chosen by measured lookup error
//! (see `envscope bench bake`): a smaller factor puts more of the sky into the exact sum
//! (slower, no more accurate), a larger one leaves ratios the filtered sampling blurs.
//!
//! Conventions: level `j` of a pyramid is level 0 halved `j` times (cube strips: six faces
//! side by side in KTX2 order, [`Layout::CubeStrip`]).

use super::texels::TexelSet;
use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use rayon::prelude::*;

/// A texel is hot above this many times the median luminance.
pub const HOT_MEDIAN_FACTOR: f32 = 64.0;
/// At most this share of mip 0's texels is hot (the rest of a large bright area stays smooth
/// enough for filtered sampling).
pub const MAX_HOT_SHARE: f64 = 1.0 / 96.0;

/// A map split into its hot excess and the smooth rest, each as a power-preserving pyramid.
pub struct Split {
    pub layout: Layout,
    /// Luminance threshold `T` of the split (infinite when nothing is hot).
    pub threshold: f32,
    /// Texels of level 0 above the threshold.
    pub hot_texels: usize,
    /// Share of the map's power (luminance x solid angle) in the hot part.
    pub hot_power_share: f64,
    /// Pyramids of the hot excess and of the rest, level 0 at the map's resolution.
    hot: Vec<HdrImage>,
    rest: Vec<HdrImage>,
}

impl Split {
    /// Split `img` (sanitized: finite, non-negative) read in `layout`.
    pub fn new(img: &HdrImage, layout: Layout) -> Split {
        let lum: Vec<f32> = img.pixels().par_iter().map(|p| crate::luminance(*p).max(0.0)).collect();
        let threshold = threshold_of(&lum);
        let mut hot = HdrImage::new(img.width(), img.height());
        let mut rest = img.clone();
        let mut hot_texels = 0;
        if threshold.is_finite() {
            for ((h, r), &y) in hot.pixels_mut().iter_mut().zip(rest.pixels_mut()).zip(&lum) {
                if y > threshold {
                    *h = hot_excess(*r, threshold);
                    *r = [0, 1, 2].map(|k| r[k] - h[k]);
                    hot_texels += 1;
                }
            }
        }
        let hot_power_share = if hot_texels == 0 {
            0.0
        } else {
            let total = power(img, layout);
            if total > 0.0 {
                power(&hot, layout) / total
            } else {
                0.0
            }
        };
        let hot = if hot_texels == 0 { vec![hot] } else { pyramid(hot, layout) };
        Split { layout, threshold, hot_texels, hot_power_share, hot, rest: pyramid(rest, layout) }
    }

    /// A map with nothing hot: `rest` is the whole of it.
    pub fn rest_only(rest: HdrImage, layout: Layout) -> Split {
        let hot = vec![HdrImage::new(rest.width(), rest.height())];
        Split {
            layout,
            threshold: f32::INFINITY,
            hot_texels: 0,
            hot_power_share: 0.0,
            hot,
            rest: pyramid(rest, layout),
        }
    }

    /// Levels of the hot part's pyramid.
    pub fn hot_levels(&self) -> usize {
        self.hot.len()
    }

    /// Levels of the rest's pyramid (down to 1 px faces, or an odd size).
    pub fn levels(&self) -> usize {
        self.rest.len()
    }

    /// Level `j` of the rest (the coarsest one past the end).
    pub fn rest(&self, j: usize) -> &HdrImage {
        &self.rest[j.min(self.rest.len() - 1)]
    }

    /// Mean angular width of a texel of level `j`.
    pub fn texel_angle(&self, j: usize) -> f64 {
        let img = self.rest(j);
        let texels = match self.layout.atlas() {
            Some(a) => 6 * (img.width() / a.cols).pow(2),
            None => img.width() * img.height(),
        };
        (4.0 * std::f64::consts::PI / texels.max(1) as f64).sqrt()
    }

    /// The coarsest pyramid level whose texels are at most `fraction` of the GGX lobe of width
    /// `alpha` across (0 if none is that fine).
    pub fn level_for(&self, alpha: f32, fraction: f64) -> usize {
        self.level_for_angle(lobe_angle(alpha) * fraction)
    }

    /// The coarsest pyramid level whose texels are at most `angle` across (0 if none is).
    pub fn level_for_angle(&self, angle: f64) -> usize {
        (0..self.levels()).rev().find(|&j| self.texel_angle(j) <= angle).unwrap_or(0)
    }

    /// Texels with power at level `j` of the hot part.
    pub fn hot_count(&self, j: usize) -> usize {
        if self.hot_texels == 0 {
            return 0;
        }
        self.hot(j).pixels().par_iter().filter(|c| c.iter().any(|v| *v > 0.0)).count()
    }

    /// The hot texels of level `j` (those with power; the coarsest level past the end).
    pub fn hot_set(&self, j: usize) -> TexelSet {
        if self.hot_texels == 0 {
            return TexelSet::default();
        }
        TexelSet::filtered(&self.hot[j.min(self.hot.len() - 1)], self.layout, |c| c.iter().any(|v| *v > 0.0))
    }

    /// Every texel of level `j` of the rest.
    pub fn rest_set(&self, j: usize) -> TexelSet {
        TexelSet::new(self.rest(j), self.layout)
    }

    /// Trilinear seamless read of a cube rest at level-of-detail `lod` (0 = level 0's texels).
    pub fn rest_trilinear(&self, d: glam::Vec3, lod: f32) -> [f32; 3] {
        let top = (self.levels() - 1) as f32;
        let lod = lod.clamp(0.0, top);
        let j = lod.floor() as usize;
        let t = lod - j as f32;
        let a = resample::sample_seamless_bilinear(&self.rest[j], self.layout, d);
        if t <= 0.0 || j + 1 >= self.levels() {
            return a;
        }
        let b = resample::sample_seamless_bilinear(&self.rest[j + 1], self.layout, d);
        [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
    }

    /// Level `j` of the hot part (the coarsest one past the end).
    pub fn hot(&self, j: usize) -> &HdrImage {
        &self.hot[j.min(self.hot.len() - 1)]
    }
}

/// The hot excess of texel `c`: `c (1 - T / Y)` where its luminance `Y` is above the
/// threshold `T`, else nothing.
/// Mirror: `fn hot_excess` in shaders/bake.wgsl.
pub fn hot_excess(c: Rgb, threshold: f32) -> Rgb {
    let y = crate::luminance(c);
    if y > threshold {
        let keep = threshold / y;
        c.map(|v| v * (1.0 - keep))
    } else {
        [0.0; 3]
    }
}

/// Luminance x solid angle summed over `img`.
fn power(img: &HdrImage, layout: Layout) -> f64 {
    let omegas = layout.texel_solid_angles(img.width(), img.height());
    img.pixels().par_iter().zip(&omegas).map(|(p, o)| crate::luminance(*p).max(0.0) as f64 * o).sum()
}

/// Angular width of a GGX lobe of width `alpha` (`2 atan(alpha)`: the reflected direction's
/// spread where `D` falls to a quarter of its peak).
pub fn lobe_angle(alpha: f32) -> f64 {
    2.0 * (alpha.max(crate::sampling::warp::MIN_ALPHA) as f64).atan()
}

/// The split threshold for luminances `lum` (see the module docs).
fn threshold_of(lum: &[f32]) -> f32 {
    if lum.is_empty() {
        return f32::INFINITY;
    }
    let mut sorted = lum.to_vec();
    let mid = sorted.len() / 2;
    let (_, median, _) = sorted.select_nth_unstable_by(mid, f32::total_cmp);
    let by_median = *median * HOT_MEDIAN_FACTOR;
    let cap = ((lum.len() as f64 * MAX_HOT_SHARE) as usize).min(lum.len() - 1);
    let rank = lum.len() - 1 - cap;
    let (_, capped, _) = sorted.select_nth_unstable_by(rank, f32::total_cmp);
    let t = by_median.max(*capped);
    // An all-black map (or one whose every texel is below the threshold) has nothing hot.
    if t > 0.0 {
        t
    } else {
        f32::INFINITY
    }
}

/// Power-preserving halvings of `level0` while its size halves into a valid map of `layout`.
fn pyramid(level0: HdrImage, layout: Layout) -> Vec<HdrImage> {
    let mut out = vec![level0];
    loop {
        let last = out.last().expect("level 0");
        let (w, h) = (last.width(), last.height());
        if h < 2 || w % 2 != 0 || h % 2 != 0 || layout.validate(w / 2, h / 2).is_err() {
            break;
        }
        let next = resample::halve(last, layout);
        out.push(next);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_conserves_every_texel_and_finds_a_sun() {
        let n = 16;
        let (w, h) = Layout::CubeStrip.dims_for_size(n);
        let mip0 = HdrImage::from_fn(w, h, |x, y| if (x, y) == (37, 5) { [3e4, 2e4, 1e4] } else { [0.5, 0.6, 0.7] });
        let src = Split::new(&mip0, Layout::CubeStrip);
        assert_eq!(src.hot_texels, 1);
        assert!(src.hot_power_share > 0.5, "{}", src.hot_power_share);
        for (i, p) in mip0.pixels().iter().enumerate() {
            let (hot, rest) = (src.hot(0).pixels()[i], src.rest(0).pixels()[i]);
            for k in 0..3 {
                assert!((hot[k] + rest[k] - p[k]).abs() <= 1e-3 * p[k].abs().max(1.0));
            }
        }
        // The rest's largest luminance is the threshold.
        let max_rest = src.rest(0).pixels().iter().map(|p| crate::luminance(*p)).fold(0.0, f32::max);
        assert!((max_rest - src.threshold).abs() < 1e-3 * src.threshold);
        assert_eq!(src.hot_set(0).len(), 1);
        assert_eq!(src.levels(), 5);
    }

    #[test]
    fn constant_black_and_overcast_maps_have_nothing_hot() {
        let (w, h) = Layout::CubeStrip.dims_for_size(8);
        for img in [
            HdrImage::filled(w, h, [1.0; 3]),
            HdrImage::new(w, h),
            HdrImage::from_fn(w, h, |x, y| [1.0 + (x + y) as f32 * 0.1; 3]),
        ] {
            let src = Split::new(&img, Layout::CubeStrip);
            assert_eq!(src.hot_texels, 0);
            assert_eq!(src.hot_power_share, 0.0);
            assert!(src.hot_set(0).is_empty());
        }
    }
}
