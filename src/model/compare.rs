//! A/B compare: a second image (B: another map, the bake's mip 0, a render of the map) held
//! against the loaded map (A), as tev and HDRView compare images.
//!
//! B is put on A's display grid (the equirect display copy, see [`super::display`]) by
//! direction, so two maps of different sizes or layouts line up texel for texel on screen:
//! an equirect B of A's size reduces exactly as A did; any other B is resampled (averaged over
//! each display texel's solid angle, as the display copy itself is made). The metrics are B
//! against A as reference (`trace::compare`'s conventions: relMSE with 1e-2 in the
//! denominator, non-finite texels left out and counted), at full resolution when both maps
//! are equirect of one size, else on the display grid (the figures say which). FLIP is
//! computed on request ([`flip`]): it is the slowest of them.

use super::display::{self, DisplayMap, Special};
use super::jobs::{JobError, JobProgress};
use super::map::MapData;
use crate::image::HdrImage;
use crate::io::Limits;
use crate::mapping::Layout;
use crate::progress::Progress;
use crate::trace::compare::{compare, ImageError, RELMSE_EPSILON};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// What the Viewer shows when a B is loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CompareView {
    /// The loaded map alone.
    A,
    /// The compared image alone.
    B,
    /// A left of the split line, B right of it.
    Split,
    /// `|B - A|` per channel, under the look (exposure and tone map apply).
    Difference,
    /// Per-texel relMSE `(B - A)^2 / (A^2 + 1e-2)`, log scale.
    Relative,
    /// HDR-FLIP's error map of B against A (0..1).
    Flip,
}

impl CompareView {
    pub const ALL: [CompareView; 6] = [
        CompareView::A,
        CompareView::B,
        CompareView::Split,
        CompareView::Difference,
        CompareView::Relative,
        CompareView::Flip,
    ];

    pub fn name(self) -> &'static str {
        match self {
            CompareView::A => "A",
            CompareView::B => "B",
            CompareView::Split => "A | B",
            CompareView::Difference => "|B − A|",
            CompareView::Relative => "relative",
            CompareView::Flip => "FLIP",
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            CompareView::A => "the loaded map",
            CompareView::B => "the compared image",
            CompareView::Split => "A left of the line, B right of it; drag the line",
            CompareView::Difference => "absolute difference per channel, under the exposure and tone map",
            CompareView::Relative => "per-texel relative squared error (B − A)² / (A² + 0.01), log scale",
            CompareView::Flip => "HDR-FLIP error of B against A (0 none, 1 most visible)",
        }
    }

    /// The next view (wrapping), for the keyboard.
    pub fn next(self) -> CompareView {
        let i = CompareView::ALL.iter().position(|v| *v == self).unwrap_or(0);
        CompareView::ALL[(i + 1) % CompareView::ALL.len()]
    }
}

/// Where B came from.
#[derive(Clone, Debug, PartialEq)]
pub enum CompareSource {
    File(PathBuf),
    /// Level 0 of the Mips bake of A (its `size`-texel faces).
    BakeMip0 {
        size: usize,
    },
    /// A with its lights extracted ([`crate::lights::Detection::residual`]).
    Residual,
}

/// B against A, ready to show.
pub struct Compared {
    /// Unique per comparison (texture caches are keyed by it).
    pub id: u64,
    /// The A it was made against (a new A makes it again).
    pub a_id: u64,
    pub name: String,
    pub source: CompareSource,
    /// B at full resolution (the probe reads it).
    pub image: Arc<HdrImage>,
    pub layout: Layout,
    /// B on A's display grid.
    pub display: Arc<DisplayMap>,
    /// `|B - A|` per channel on A's display grid.
    pub difference: Arc<DisplayMap>,
    /// Per-texel relMSE on A's display grid (the same value in all three channels).
    pub relative: Arc<DisplayMap>,
    pub error: ImageError,
    /// The metrics are over every texel of both maps (same size, equirect), not the display grid.
    pub full_resolution: bool,
    /// How B was put on A's grid, in words.
    pub grid_note: String,
    /// Seconds of loading B (None: B was in memory) and of the comparison.
    pub load_seconds: Option<f64>,
    pub compare_seconds: f64,
}

/// The FLIP error map of a comparison, made on request.
pub struct FlipMap {
    pub compared_id: u64,
    /// The error in all three channels, on a grid at most [`FLIP_MAX_WIDTH`] wide.
    pub map: Arc<DisplayMap>,
    pub result: crate::trace::flip::FlipResult,
    pub seconds: f64,
}

/// FLIP runs on A's display grid halved to at most this width: HDR-FLIP runs the reference
/// LDR-FLIP once per exposure (up to a dozen); at 1024 x 512 that took 3.4 s on two cores for
/// a sunset map, at 2048 x 1024 it would take four times as long.
pub const FLIP_MAX_WIDTH: usize = 1024;

/// Load `path` as B and compare it with `a`.
pub fn load_and_compare(
    path: &Path,
    a: &MapData,
    id: u64,
    limits: &Limits,
    progress: &JobProgress,
) -> Result<Compared, JobError> {
    let t0 = Instant::now();
    progress.update(0.05, "decoding B");
    let loaded = crate::io::load(path, limits)?;
    let img = loaded.image;
    let layout = Layout::detect(img.width(), img.height());
    layout.validate(img.width(), img.height()).map_err(|e| JobError::failed(format!("{}: {e}", path.display())))?;
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    let load_seconds = t0.elapsed().as_secs_f64();
    let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let mut c = compare_with(a, Arc::new(img), layout, name, CompareSource::File(path.to_path_buf()), id, progress)?;
    c.load_seconds = Some(load_seconds);
    Ok(c)
}

/// Compare B (`image`, read in `layout`) with `a`.
pub fn compare_with(
    a: &MapData,
    image: Arc<HdrImage>,
    layout: Layout,
    name: String,
    source: CompareSource,
    id: u64,
    progress: &JobProgress,
) -> Result<Compared, JobError> {
    let t0 = Instant::now();
    let (pw, ph) = (a.display.image.width(), a.display.image.height());
    progress.update(0.3, "putting B on A's grid");
    let b_display = display::display_map_at(&image, layout, pw, ph);
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    // Same layout and size: the texels are the same directions, compared one for one at full
    // resolution. Otherwise on the display grid, where both were reduced the same way.
    let full_resolution = layout == a.layout && (image.width(), image.height()) == (a.image.width(), a.image.height());
    let grid_note = if full_resolution && (pw, ph) == (image.width(), image.height()) {
        "same size and layout: texel for texel".to_string()
    } else if full_resolution {
        format!("same size and layout: metrics over every texel, shown reduced to {pw}x{ph}")
    } else {
        format!(
            "B ({}x{} {}) resampled by direction onto A's {pw}x{ph} display grid; metrics on that grid",
            image.width(),
            image.height(),
            layout.name()
        )
    };
    progress.update(0.6, "metrics");
    let error = if full_resolution { compare(&image, &a.image) } else { compare(&b_display.image, &a.display.image) }
        .map_err(|m| JobError::failed(format!("{name}: {m}")))?;
    progress.update(0.8, "difference images");
    let (difference, relative) = differences(&a.display, &b_display);
    progress.update(1.0, "done");
    Ok(Compared {
        id,
        a_id: a.id,
        name,
        source,
        image,
        layout,
        display: Arc::new(b_display),
        difference: Arc::new(difference),
        relative: Arc::new(relative),
        error,
        full_resolution,
        grid_note,
        load_seconds: None,
        compare_seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The worse of two texels' special classes (the overlay marks what either image holds).
fn worse(a: Special, b: Special) -> Special {
    if display::special_rank(b) > display::special_rank(a) {
        b
    } else {
        a
    }
}

/// `|B - A|` per channel and the per-texel relMSE, on one grid. A texel that is not finite
/// in either image reads 0 and keeps the overlay's mark.
pub fn differences(a: &DisplayMap, b: &DisplayMap) -> (DisplayMap, DisplayMap) {
    let (w, h) = (a.image.width(), a.image.height());
    let pa = a.image.pixels();
    let pb = b.image.pixels();
    let finite = |c: &[f32; 3]| c.iter().all(|v| v.is_finite());
    let abs = HdrImage::from_fn(w, h, |x, y| {
        let (ca, cb) = (&pa[y * w + x], &pb[y * w + x]);
        if !(finite(ca) && finite(cb)) {
            return [0.0; 3];
        }
        [(cb[0] - ca[0]).abs(), (cb[1] - ca[1]).abs(), (cb[2] - ca[2]).abs()]
    });
    let rel = HdrImage::from_fn(w, h, |x, y| {
        let (ca, cb) = (&pa[y * w + x], &pb[y * w + x]);
        if !(finite(ca) && finite(cb)) {
            return [0.0; 3];
        }
        let e = (0..3)
            .map(|k| {
                let (r, d) = (ca[k] as f64, cb[k] as f64 - ca[k] as f64);
                d * d / (r * r + RELMSE_EPSILON)
            })
            .sum::<f64>()
            / 3.0;
        [e as f32; 3]
    });
    let special: Vec<Special> = a.special.iter().zip(&b.special).map(|(x, y)| worse(*x, *y)).collect();
    (DisplayMap { image: abs, special: special.clone() }, DisplayMap { image: rel, special })
}

/// HDR-FLIP of B against A on A's display grid (halved to at most [`FLIP_MAX_WIDTH`]).
pub fn flip(a: &MapData, c: &Compared, progress: &JobProgress) -> Result<FlipMap, JobError> {
    let t0 = Instant::now();
    progress.update(0.1, "FLIP");
    let mut ra = a.display.image.clone();
    let mut rb = c.display.image.clone();
    while ra.width() > FLIP_MAX_WIDTH && ra.width() % 2 == 0 && ra.height() % 2 == 0 {
        ra = crate::mapping::resample::halve(&ra, Layout::Equirect);
        rb = crate::mapping::resample::halve(&rb, Layout::Equirect);
    }
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    // FLIP's viewing condition: the map as a window 0.7 m wide seen from 0.7 m, whatever its
    // pixel count (the reference tool's default is for a 3840-pixel-wide display).
    let ppd = crate::trace::flip::default_pixels_per_degree() * ra.width() as f32 / 3840.0;
    let result = crate::trace::flip::hdr_flip(&rb, &ra, ppd.max(1.0))
        .map_err(|m| JobError::failed(format!("{}: {m}", c.name)))?;
    let (w, h) = (result.width, result.height);
    let image = HdrImage::from_fn(w, h, |x, y| [result.error_map[y * w + x]; 3]);
    let map = DisplayMap { image, special: vec![Special::None; w * h] };
    progress.update(1.0, "done");
    Ok(FlipMap { compared_id: c.id, map: Arc::new(map), result, seconds: t0.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::display::DISPLAY_MAX_WIDTH;

    fn map_of(img: HdrImage, id: u64) -> MapData {
        let layout = Layout::detect(img.width(), img.height());
        let (stats, display, histogram) = display::derive(&img, layout);
        MapData {
            id,
            name: format!("map {id}"),
            path: None,
            image: Arc::new(img),
            layout,
            stats,
            display: Arc::new(display),
            histogram,
            load_seconds: 0.0,
            stages: Vec::new(),
            texture: None,
        }
    }

    fn gradient(w: usize, h: usize, scale: f32) -> HdrImage {
        HdrImage::from_fn(w, h, |x, y| [scale * (1.0 + x as f32 / w as f32), scale * (1.0 + y as f32), 0.5 * scale])
    }

    #[test]
    fn a_map_against_itself_has_no_error_and_a_scaled_copy_the_error_of_its_scale() {
        let a = map_of(gradient(64, 32, 1.0), 1);
        let p = JobProgress::default();
        let same =
            compare_with(&a, a.image.clone(), Layout::Equirect, "A".into(), CompareSource::BakeMip0 { size: 0 }, 1, &p)
                .unwrap();
        assert!(same.full_resolution);
        assert_eq!(same.error.max_abs_error, 0.0);
        assert!(same.difference.image.pixels().iter().all(|c| *c == [0.0; 3]));
        // B = 1.1 A: |B - A| = 0.1 A texel for texel, relMSE = 0.01 A^2 / (A^2 + 0.01).
        let b = HdrImage::from_fn(64, 32, |x, y| a.image.get(x, y).map(|v| v * 1.1));
        let c = compare_with(&a, Arc::new(b), Layout::Equirect, "B".into(), CompareSource::BakeMip0 { size: 0 }, 2, &p)
            .unwrap();
        let (x, y) = (10, 20);
        let ca = a.display.image.get(x, y);
        let d = c.difference.image.get(x, y);
        for k in 0..3 {
            assert!((d[k] - 0.1 * ca[k]).abs() < 1e-5, "channel {k}: {} vs {}", d[k], 0.1 * ca[k]);
        }
        let want: f64 = (0..3)
            .map(|k| {
                let r = ca[k] as f64;
                0.01 * r * r / (r * r + RELMSE_EPSILON)
            })
            .sum::<f64>()
            / 3.0;
        assert!((c.relative.image.get(x, y)[0] as f64 - want).abs() < 1e-6 * want.max(1e-3));
        assert!(c.error.relmse > 0.0 && c.error.relmse < 0.01);
    }

    #[test]
    fn a_b_of_another_size_and_layout_lines_up_by_direction() {
        // A constant map against a constant cube strip of the same radiance: no error at all,
        // on A's grid, whatever B's size.
        let a = map_of(HdrImage::from_fn(128, 64, |_, _| [2.0, 1.0, 0.5]), 1);
        let strip = HdrImage::from_fn(6 * 16, 16, |_, _| [2.0, 1.0, 0.5]);
        let p = JobProgress::default();
        let c = compare_with(
            &a,
            Arc::new(strip),
            Layout::CubeStrip,
            "strip".into(),
            CompareSource::BakeMip0 { size: 16 },
            3,
            &p,
        )
        .unwrap();
        assert!(!c.full_resolution);
        assert!(c.grid_note.contains("resampled"), "{}", c.grid_note);
        assert_eq!((c.display.image.width(), c.display.image.height()), (128, 64));
        assert!(c.error.max_abs_error < 1e-5, "{:?}", c.error);
        // A brighter band in B's +Y face shows at the top of A's grid, not elsewhere.
        let bright =
            HdrImage::from_fn(6 * 16, 16, |x, _| if x / 16 == 2 { [20.0, 10.0, 5.0] } else { [2.0, 1.0, 0.5] });
        let c = compare_with(
            &a,
            Arc::new(bright),
            Layout::CubeStrip,
            "up".into(),
            CompareSource::BakeMip0 { size: 16 },
            4,
            &p,
        )
        .unwrap();
        assert!(c.difference.image.get(64, 0)[0] > 10.0);
        assert!(c.difference.image.get(64, 63)[0] < 1e-4);
    }

    #[test]
    fn non_finite_texels_are_marked_and_left_out_not_nan() {
        let mut img = gradient(32, 16, 1.0);
        img.pixels_mut()[5] = [f32::NAN, 0.0, 0.0];
        img.pixels_mut()[40] = [-0.01, 0.2, 0.2];
        let a = map_of(gradient(32, 16, 1.0), 1);
        let p = JobProgress::default();
        let c =
            compare_with(&a, Arc::new(img), Layout::Equirect, "bad".into(), CompareSource::BakeMip0 { size: 0 }, 5, &p)
                .unwrap();
        assert_eq!(c.error.non_finite_pixels, 1);
        assert!(c.error.relmse.is_finite());
        assert!(c.difference.image.pixels().iter().flatten().all(|v| v.is_finite()));
        assert!(c.relative.image.pixels().iter().flatten().all(|v| v.is_finite()));
        assert_eq!(c.difference.special[5], Special::Nan);
        assert_eq!(c.difference.special[40], Special::Negative);
    }

    #[test]
    fn flip_is_zero_for_identical_maps_and_positive_for_a_difference() {
        let a = map_of(gradient(2 * DISPLAY_MAX_WIDTH.min(256), DISPLAY_MAX_WIDTH.min(256), 1.0), 1);
        let p = JobProgress::default();
        let same =
            compare_with(&a, a.image.clone(), Layout::Equirect, "A".into(), CompareSource::BakeMip0 { size: 0 }, 6, &p)
                .unwrap();
        let f = flip(&a, &same, &p).unwrap();
        assert_eq!(f.result.max, 0.0);
        let b = HdrImage::from_fn(a.image.width(), a.image.height(), |x, y| {
            if x < 40 {
                a.image.get(x, y)
            } else {
                a.image.get(x, y).map(|v| v * 3.0)
            }
        });
        let c = compare_with(&a, Arc::new(b), Layout::Equirect, "B".into(), CompareSource::BakeMip0 { size: 0 }, 7, &p)
            .unwrap();
        let f = flip(&a, &c, &p).unwrap();
        assert!(f.result.mean > 0.01, "{}", f.result.mean);
        assert!(f.map.image.width() <= FLIP_MAX_WIDTH);
        assert!(f.map.image.pixels().iter().all(|c| (0.0..=1.0).contains(&c[0])));
    }
}
