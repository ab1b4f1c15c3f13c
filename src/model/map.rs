//! A loaded map and what the panels derive from it once, at load time: statistics, the display
//! copy and the luminance histogram.

use super::display::{self, DisplayMap, LogHistogram};
use super::jobs::{JobError, JobProgress};
use crate::image::HdrImage;
use crate::io::Limits;
use crate::mapping::Layout;
use crate::progress::Progress;
use crate::stats::Statistics;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// A loaded map and everything derived from it at load time.
pub struct MapData {
    /// Unique per load (results made for another map are recognised by it).
    pub id: u64,
    pub name: String,
    pub path: Option<PathBuf>,
    pub image: Arc<HdrImage>,
    pub layout: Layout,
    pub stats: Statistics,
    pub display: Arc<DisplayMap>,
    pub histogram: LogHistogram,
    pub load_seconds: f64,
    /// Seconds of each load stage, in order (decode, statistics, display copy, histogram).
    pub stages: Vec<(&'static str, f64)>,
    /// A KTX2 / DDS texture's container, format and levels (the map is its level 0).
    pub texture: Option<crate::io::texture::TextureSummary>,
}

/// The widest equirect map the app's bakes (Mips) read whatever their face size (see
/// [`work_width_for`]): wider maps are halved (power-preserving). At 16384 x 8192 a bake needed over 7 GB at full resolution (the map, its sanitized copy, a
/// pyramid, sampling tables) and 2.4 GB at 8192 x 4096. The CLI's `bake` always reads the full
/// map.
pub const WORK_MAX_WIDTH: usize = 8192;

/// Equirect texels along the equator per texel of a bake's mip-0 face (four faces go round
/// it): four source texels across each mip-0 texel. Below that the app's bakes read the map
/// as it is.
pub const WORK_TEXELS_PER_FACE_TEXEL: usize = 16;

/// The narrowest map the app's bakes halve to, whatever the face size: the error references
/// and the hot texels (suns, summed at their own directions) keep at least this resolution.
pub const WORK_MIN_WIDTH: usize = 4096;

/// The widest equirect map the app's bakes of `face_size` faces read: 16 texels along the
/// equator per mip-0 texel, within [`WORK_MIN_WIDTH`]..=[`WORK_MAX_WIDTH`]. Measured on an
/// 8192 x 4096 map with 256 faces (the default): halved to 4096 x 2048, the bake took 1.1 s and
/// 0.70 GB instead of 5.1 s and 2.43 GB; mips 1-4 and the irradiance cube agreed with the
/// full-resolution bake to relMSE 7e-8 or less (half-float steps), mip 0 to relMSE 2.7e-5 (the
/// sun's texels moved by under a quarter of a mip-0 texel).
pub fn work_width_for(face_size: usize) -> usize {
    WORK_TEXELS_PER_FACE_TEXEL.saturating_mul(face_size).clamp(WORK_MIN_WIDTH, WORK_MAX_WIDTH)
}

/// The widest equirect map the Convergence panel traces (as the Preview): each tracer holds the
/// map's sanitized copy and light tables, 2 GB at 8192 x 4096 and 7.7 GB at 16384 x 8192.
/// `envscope converge` always traces the full map.
pub const CONVERGE_MAX_WIDTH: usize = 4096;

/// `img` (equirect) halved until at most `max_width` wide, and a note saying so when it was.
pub fn equirect_at_most(img: &Arc<HdrImage>, max_width: usize) -> (Arc<HdrImage>, Option<String>) {
    if img.width() <= max_width {
        return (img.clone(), None);
    }
    let mut out = crate::mapping::resample::halve(img, Layout::Equirect);
    while out.width() > max_width && out.width() % 2 == 0 && out.height() % 2 == 0 {
        out = crate::mapping::resample::halve(&out, Layout::Equirect);
    }
    let note = format!(
        "read at {}x{}, halved from {}x{} (power-preserving) to bound memory",
        out.width(),
        out.height(),
        img.width(),
        img.height()
    );
    (Arc::new(out), Some(note))
}

impl MapData {
    /// The map as the app's bakes and grades of `face_size` faces read it: an equirect map
    /// wider than [`work_width_for`] halved to it (with a note saying so), any other map as it
    /// is.
    pub fn work_image(&self, face_size: usize) -> (Arc<HdrImage>, Option<String>) {
        if self.layout == Layout::Equirect {
            equirect_at_most(&self.image, work_width_for(face_size))
        } else {
            (self.image.clone(), None)
        }
    }

    /// The map as an equirect image for the tracers: the map itself when it is one, else its
    /// equirect display copy.
    pub fn equirect(&self) -> Arc<HdrImage> {
        if self.layout == Layout::Equirect {
            self.image.clone()
        } else {
            Arc::new(self.display.image.clone())
        }
    }
}

/// Load `path` (None: the embedded default map) and derive what the panels need.
pub fn load_map(path: Option<&Path>, id: u64, limits: &Limits, progress: &JobProgress) -> Result<MapData, JobError> {
    let t0 = Instant::now();
    let mut stages = Vec::new();
    let mut stage_start = Instant::now();
    let mut stage = |name: &'static str| {
        stages.push((name, stage_start.elapsed().as_secs_f64()));
        stage_start = Instant::now();
    };
    progress.update(0.05, "decoding");
    // The statistics, display copy and histogram are gathered from the rows as they are
    // decoded (equirect maps with an integer display reduction), else in passes afterwards.
    let (loaded, name, sink) = match path {
        Some(p) => {
            let (loaded, sink) =
                crate::io::load_with(p, limits, |w, h| display::DeriveSink::new(w, h, Layout::detect(w, h)))?;
            (loaded, p.display().to_string(), sink)
        }
        None => (crate::io::load_default(), crate::io::DEFAULT_HDRI_NAME.to_string(), None),
    };
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    let img = loaded.image;
    let texture = loaded.texture;
    let layout = Layout::detect(img.width(), img.height());
    layout.validate(img.width(), img.height()).map_err(|e| JobError::failed(format!("{name}: {e}")))?;
    let streamed = sink.is_some();
    stage(if streamed { "decode, gathering statistics, display copy and histogram" } else { "decode" });
    progress.update(0.8, "statistics, display copy and histogram");
    let (stats, display, histogram) = match sink {
        Some(sink) => sink.finish(&img),
        None => display::derive(&img, layout),
    };
    stage(if streamed { "assembling them" } else { "statistics, display copy, histogram" });
    progress.update(1.0, "done");
    Ok(MapData {
        id,
        name,
        path: path.map(Path::to_path_buf),
        image: Arc::new(img),
        layout,
        stats,
        display: Arc::new(display),
        histogram,
        load_seconds: t0.elapsed().as_secs_f64(),
        stages,
        texture,
    })
}
