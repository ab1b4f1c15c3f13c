//! What the panels draw, as plain functions of the map and the view settings (no egui): the
//! display copy of a map, tone mapping into RGBA8, the projections, the pixel probe and the
//! luminance histogram.
//!
//! The display copy ([`DisplayMap`]) is an equirect copy of the map at most
//! [`DISPLAY_MAX_WIDTH`] wide (a solid-angle-weighted average of the full map): textures stay
//! small and every frame cheap with an 8K map loaded, while numbers (probe, statistics, pdf,
//! samples) come from the full-resolution map.

use crate::image::{HdrImage, Rgb};
use crate::mapping::{equirect, resample, Layout};
use crate::tonemap::ToneMap;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Longest edge of the display copy (and so of every texture the panels make of it).
pub const DISPLAY_MAX_WIDTH: usize = 2048;

/// How the map is projected in the viewer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Projection {
    Equirect,
    CubeCross,
    Octahedral,
    Perspective,
}

impl Projection {
    pub const ALL: [Projection; 4] =
        [Projection::Equirect, Projection::CubeCross, Projection::Octahedral, Projection::Perspective];
    pub fn name(self) -> &'static str {
        match self {
            Projection::Equirect => "equirect",
            Projection::CubeCross => "cube cross",
            Projection::Octahedral => "octahedral",
            Projection::Perspective => "perspective",
        }
    }
    /// The 2D layout for flat projections.
    pub fn layout(self) -> Option<Layout> {
        match self {
            Projection::Equirect => Some(Layout::Equirect),
            Projection::CubeCross => Some(Layout::CubeCross),
            Projection::Octahedral => Some(Layout::Octahedral),
            Projection::Perspective => None,
        }
    }
}

/// Which channels the viewer shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Channel {
    Rgb,
    R,
    G,
    B,
    Luminance,
}

impl Channel {
    pub const ALL: [Channel; 5] = [Channel::Rgb, Channel::R, Channel::G, Channel::B, Channel::Luminance];
    pub fn name(self) -> &'static str {
        match self {
            Channel::Rgb => "RGB",
            Channel::R => "R",
            Channel::G => "G",
            Channel::B => "B",
            Channel::Luminance => "luminance",
        }
    }
    #[inline]
    pub fn apply(self, c: Rgb) -> Rgb {
        match self {
            Channel::Rgb => c,
            Channel::R => [c[0]; 3],
            Channel::G => [c[1]; 3],
            Channel::B => [c[2]; 3],
            Channel::Luminance => [crate::luminance(c); 3],
        }
    }
}

/// Exposure, tone map and channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Look {
    pub ev: f32,
    pub offset: f32,
    pub tonemap: ToneMap,
    pub channel: Channel,
    /// Paint NaN (magenta), infinite (cyan) and negative (red) texels.
    pub overlay_special: bool,
}

impl Default for Look {
    fn default() -> Self {
        Look { ev: 0.0, offset: 0.0, tonemap: ToneMap::Clamp, channel: Channel::Rgb, overlay_special: true }
    }
}

/// Special-value class of a texel, for the overlay.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Special {
    None,
    Nan,
    Inf,
    Negative,
}

pub fn classify(c: Rgb) -> Special {
    if c.iter().any(|v| v.is_nan()) {
        Special::Nan
    } else if c.iter().any(|v| v.is_infinite()) {
        Special::Inf
    } else if c.iter().any(|v| *v < 0.0) {
        Special::Negative
    } else {
        Special::None
    }
}

/// The equirect display copy of a map and, per texel of it, the worst special value of the
/// full-resolution texels it covers.
pub struct DisplayMap {
    pub image: HdrImage,
    pub special: Vec<Special>,
}

/// Build the display copy of `img` (read in `layout`).
/// The display copy's size for a `w x h` map in `layout`.
fn display_size(w: usize, h: usize, layout: Layout) -> (usize, usize) {
    match layout {
        Layout::Equirect => {
            // Both edges at most DISPLAY_MAX_WIDTH (a 1x16384 map is not a 1x16384 texture).
            let scale = (DISPLAY_MAX_WIDTH as f64 / w.max(h) as f64).min(1.0);
            let fit = |n: usize| ((n as f64 * scale).round() as usize).clamp(1, DISPLAY_MAX_WIDTH);
            (fit(w), fit(h))
        }
        _ => {
            let texels = (w * h).min(DISPLAY_MAX_WIDTH * DISPLAY_MAX_WIDTH / 2);
            let ph = ((texels as f64 / 2.0).sqrt() as usize).max(1);
            (2 * ph, ph)
        }
    }
}

pub fn display_map(img: &HdrImage, layout: Layout) -> DisplayMap {
    let (pw, ph) = display_size(img.width(), img.height(), layout);
    display_map_at(img, layout, pw, ph)
}

/// The display copy of `img` (read in `layout`) on a `pw x ph` equirect grid: another map's
/// grid when two maps are compared texel for texel on screen.
pub fn display_map_at(img: &HdrImage, layout: Layout, pw: usize, ph: usize) -> DisplayMap {
    // An equirect map whose display copy is an integer reduction: k x k block averages, made
    // by the same code as the load's (see [`DeriveSink`]).
    if display_size(img.width(), img.height(), layout) == (pw, ph) {
        if let Some(sink) = DeriveSink::new(img.width(), img.height(), layout) {
            crate::io::feed_bands(img, &sink);
            return sink.finish(img).1;
        }
    }
    let (w, h) = (img.width(), img.height());
    let (sanitized, _) = img.sanitized();
    let image = resample::resample(&sanitized, layout, Layout::Equirect, pw, ph, None)
        .unwrap_or_else(|_| HdrImage::new(pw, ph));
    // Special values: which display texel each full texel falls in (rows scanned in
    // parallel; only the rare special texels are located).
    let found: Vec<(usize, Special)> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            img.row(y).iter().enumerate().filter_map(move |(x, &c)| {
                let s = classify(c);
                if s == Special::None {
                    return None;
                }
                let d = layout.texel_dir(w, h, x, y)?;
                let (px, py) = equirect::dir_to_texel(d, pw, ph);
                Some((py * pw + px, s))
            })
        })
        .collect();
    let mut special = vec![Special::None; pw * ph];
    for (i, s) in found {
        if special_rank(s) > special_rank(special[i]) {
            special[i] = s;
        }
    }
    DisplayMap { image, special }
}

/// Luminance histogram range and bins of the Viewer's histogram (log2 luminance).
pub const HISTOGRAM_BINS: usize = 96;
pub const HISTOGRAM_LOG2_RANGE: (f32, f32) = (-16.0, 16.0);

/// The statistics, display copy and histogram of a map: for an equirect map whose display copy
/// is an integer reduction (every map up to 2048 wide, and 4K/8K/16K 2:1 maps), in one
/// parallel pass over the map (each band of rows is read from memory once and then from cache
/// by each consumer); otherwise by [`Statistics::of`], [`display_map`] and [`log_histogram`].
/// The results are the same either way, bit for bit.
pub fn derive(img: &HdrImage, layout: Layout) -> Derived {
    match DeriveSink::new(img.width(), img.height(), layout) {
        Some(sink) => {
            crate::io::feed_bands(img, &sink);
            sink.finish(img)
        }
        None => derive_in_passes(img, layout),
    }
}

fn derive_in_passes(img: &HdrImage, layout: Layout) -> Derived {
    let (lo, hi) = HISTOGRAM_LOG2_RANGE;
    (crate::stats::Statistics::of(img, layout), display_map(img, layout), log_histogram(img, HISTOGRAM_BINS, lo, hi))
}

/// What a map's load derives from it: statistics, display copy, histogram.
pub type Derived = (crate::stats::Statistics, DisplayMap, LogHistogram);

/// [`derive`] as a [`crate::io::RowSink`]: fed each band of `k` rows (one display row) as
/// the decoder produces it, so the map is read once, from cache. Only for equirect maps whose
/// display copy is an integer reduction ([`DeriveSink::new`] says `None` otherwise).
pub struct DeriveSink {
    w: usize,
    h: usize,
    k: usize,
    /// What +Inf channels read as (0 on the first pass; see [`DeriveSink::finish`]).
    inf: f32,
    row_weight: Vec<f64>,
    log_bins: LogBins,
    bands: Vec<std::sync::Mutex<Option<Band>>>,
}

/// One display row's share of everything [`DeriveSink`] gathers.
struct Band {
    rows: Vec<crate::stats::RowStats>,
    counts: crate::image::SpecialCounts,
    histogram: Vec<u64>,
    zero: u64,
    bad: u64,
    found: Vec<(usize, Special)>,
    display_row: Vec<Rgb>,
}

impl DeriveSink {
    pub fn new(w: usize, h: usize, layout: Layout) -> Option<DeriveSink> {
        DeriveSink::with_inf(w, h, layout, 0.0)
    }

    fn with_inf(w: usize, h: usize, layout: Layout, inf: f32) -> Option<DeriveSink> {
        if layout != Layout::Equirect || w == 0 || h == 0 {
            return None;
        }
        let (pw, ph) = display_size(w, h, layout);
        if w % pw != 0 || h % ph != 0 || w / pw != h / ph {
            return None;
        }
        Some(DeriveSink::reducing(w, h, w / pw, inf))
    }

    /// A sink for a `w x h` equirect map whose display copy is its `k x k` block averages
    /// (`k` divides both sides).
    fn reducing(w: usize, h: usize, k: usize, inf: f32) -> DeriveSink {
        let (lo, hi) = HISTOGRAM_LOG2_RANGE;
        DeriveSink {
            w,
            h,
            k,
            inf,
            row_weight: (0..h).map(|y| equirect::texel_solid_angle(w, h, y)).collect(),
            log_bins: LogBins::new(HISTOGRAM_BINS, lo, hi),
            bands: (0..h / k).map(|_| std::sync::Mutex::new(None)).collect(),
        }
    }

    fn band_of(&self, py: usize, rows: &[Rgb]) -> Band {
        let (w, h, k) = (self.w, self.h, self.k);
        let (pw, ph) = (w / k, h / k);
        let mut band = Band {
            rows: Vec::with_capacity(k),
            counts: crate::image::SpecialCounts::default(),
            histogram: vec![0; HISTOGRAM_BINS],
            zero: 0,
            bad: 0,
            found: Vec::new(),
            display_row: vec![[0.0; 3]; pw],
        };
        let mut acc = vec![[0.0f64; 3]; pw];
        let mut wsum = 0.0;
        for (i, row) in rows.chunks_exact(w).enumerate() {
            let y = py * k + i;
            let wy = self.row_weight[y];
            wsum += wy * k as f64;
            // Nearly every row of a real map is plain (every channel finite and non-negative):
            // nothing to sanitize, classify or count as special, so its sums skip those tests.
            let plain = crate::stats::row_is_plain(row);
            band.rows.push(if plain {
                crate::stats::RowStats::of_plain_equirect_row(row, y, wy)
            } else {
                crate::stats::RowStats::of(row, y, w, h, Layout::Equirect, self.inf)
            });
            let (z, b) = self.log_bins.add(row, &mut band.histogram);
            (band.zero, band.bad) = (band.zero + z, band.bad + b);
            let inf = self.inf;
            let texel = |c: f32| if plain { c } else { crate::image::sanitize_channel(c, inf) };
            for (a, texels) in acc.iter_mut().zip(row.chunks_exact(k)) {
                for c in texels {
                    for ch in 0..3 {
                        a[ch] += texel(c[ch]) as f64 * wy;
                    }
                }
            }
            if plain {
                continue;
            }
            for (x, &c) in row.iter().enumerate() {
                // Most texels are finite and non-negative: one test, then on.
                if c.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    continue;
                }
                band.counts.add(&c);
                let s = classify(c);
                if s != Special::None {
                    if let Some(d) = Layout::Equirect.texel_dir(w, h, x, y) {
                        let (px, qy) = equirect::dir_to_texel(d, pw, ph);
                        band.found.push((qy * pw + px, s));
                    }
                }
            }
        }
        for (p, a) in band.display_row.iter_mut().zip(&acc) {
            *p = if wsum > 0.0 { a.map(|v| (v / wsum) as f32) } else { [0.0; 3] };
        }
        band
    }

    /// The statistics, display copy and histogram, once every band has been given. `img` is
    /// the decoded map: read again only when it has +Inf channels (they read as its largest
    /// finite channel, known only at the end) or when a band is missing.
    pub fn finish(self, img: &HdrImage) -> Derived {
        let (w, h, k) = (self.w, self.h, self.k);
        let (pw, ph) = (w / k, h / k);
        let bands: Option<Vec<Band>> = self.bands.into_iter().map(|b| b.into_inner().ok().flatten()).collect();
        let Some(bands) = bands else {
            let again = DeriveSink::reducing(w, h, k, self.inf);
            crate::io::feed_bands(img, &again);
            return again.finish(img);
        };
        let mut counts = crate::image::SpecialCounts::default();
        for b in &bands {
            counts = crate::image::SpecialCounts::merge(counts, b.counts);
        }
        if counts.pos_inf_texels > 0 && self.inf == 0.0 {
            let inf = img.max_finite_channel();
            if inf > 0.0 {
                let again = DeriveSink::reducing(w, h, k, inf);
                crate::io::feed_bands(img, &again);
                return again.finish(img);
            }
        }
        let (lo, hi) = HISTOGRAM_LOG2_RANGE;
        let mut histogram = vec![0u64; HISTOGRAM_BINS];
        let (mut zero, mut bad) = (0u64, 0u64);
        let mut rows = Vec::with_capacity(h);
        let mut special = vec![Special::None; pw * ph];
        let mut image = HdrImage::new(pw, ph);
        for (band, out) in bands.into_iter().zip(image.pixels_mut().chunks_mut(pw)) {
            for (a, b) in histogram.iter_mut().zip(&band.histogram) {
                *a += b;
            }
            (zero, bad) = (zero + band.zero, bad + band.bad);
            rows.extend(band.rows);
            for (i, s) in band.found {
                if special_rank(s) > special_rank(special[i]) {
                    special[i] = s;
                }
            }
            out.copy_from_slice(&band.display_row);
        }
        let stats = crate::stats::Statistics::from_rows(w, h, Layout::Equirect, &rows, counts);
        let histogram = LogHistogram { lo, hi, counts: histogram, zero_or_negative: zero, non_finite: bad };
        (stats, DisplayMap { image, special }, histogram)
    }
}

impl crate::io::RowSink for DeriveSink {
    fn band_rows(&self) -> usize {
        self.k
    }

    fn band(&self, y0: usize, width: usize, rows: &[Rgb]) {
        if width != self.w || y0 % self.k != 0 || rows.len() != self.k * self.w {
            return; // not a band of this map: finish() sees it missing and derives in passes
        }
        let py = y0 / self.k;
        let band = self.band_of(py, rows);
        if let Some(slot) = self.bands.get(py) {
            if let Ok(mut slot) = slot.lock() {
                *slot = Some(band);
            }
        }
    }
}

pub(crate) fn special_rank(s: Special) -> u8 {
    match s {
        Special::None => 0,
        Special::Negative => 1,
        Special::Inf => 2,
        Special::Nan => 3,
    }
}

/// Tone-map `img` into RGBA8 rows with `look`; `special` (same size, optional) paints the
/// overlay.
/// The colour negative texels are marked with.
pub const NEGATIVE_MARK: [u8; 3] = [255, 32, 32];

pub fn to_rgba8(img: &HdrImage, special: Option<&[Special]>, look: &Look) -> Vec<u8> {
    let fast = FastToneMap::new(look);
    let mut out = vec![0u8; img.pixels().len() * 4];
    out.par_chunks_mut(4 * img.width().max(1)).enumerate().for_each(|(y, row)| {
        for (x, px) in row.chunks_exact_mut(4).enumerate() {
            let i = y * img.width() + x;
            let overlay = if look.overlay_special { special.map_or(Special::None, |s| s[i]) } else { Special::None };
            let rgb = match overlay {
                Special::Nan => [255, 0, 255],
                Special::Inf => [0, 255, 255],
                // Red: in none of the colour maps (false colour's viridis tops out in yellow).
                Special::Negative => NEGATIVE_MARK,
                Special::None => fast.apply(look.channel.apply(img.pixels()[i])),
            };
            px.copy_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
        }
    });
    out
}

/// The colour scales of error images (they replace the look's tone map).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorRamp {
    /// log10 of the value over [`crate::trace::compare::HEATMAP_LOG10_RANGE`], inferno (as
    /// `envscope compare --heatmap`).
    RelativeLog,
    /// The value over 0..1, FLIP's magma.
    Flip,
}

impl ErrorRamp {
    /// Where `v` falls on the scale, 0..1.
    pub fn position(self, v: f32) -> f32 {
        let v = if v.is_finite() { v } else { 0.0 };
        match self {
            ErrorRamp::RelativeLog => {
                let (lo, hi) = crate::trace::compare::HEATMAP_LOG10_RANGE;
                ((v.max(1e-30).log10() - lo) / (hi - lo)).clamp(0.0, 1.0)
            }
            ErrorRamp::Flip => v.clamp(0.0, 1.0),
        }
    }

    /// The scale as 256 colours.
    pub fn table(self) -> Vec<[u8; 3]> {
        match self {
            ErrorRamp::RelativeLog => {
                (0..256).map(|i| crate::tonemap::to_u8(crate::tonemap::inferno(i as f32 / 255.0))).collect()
            }
            ErrorRamp::Flip => crate::trace::flip::magma_ramp(256),
        }
    }
}

/// An error image (channel 0 holds the value) through `ramp`, special texels marked as
/// [`to_rgba8`] marks them when `overlay` is on.
pub fn ramp_rgba8(img: &HdrImage, special: Option<&[Special]>, ramp: ErrorRamp, overlay: bool) -> Vec<u8> {
    let table = ramp.table();
    let mut out = vec![0u8; img.pixels().len() * 4];
    out.par_chunks_mut(4 * img.width().max(1)).enumerate().for_each(|(y, row)| {
        for (x, px) in row.chunks_exact_mut(4).enumerate() {
            let i = y * img.width() + x;
            let mark = if overlay { special.map_or(Special::None, |s| s[i]) } else { Special::None };
            let rgb = match mark {
                Special::Nan => [255, 0, 255],
                Special::Inf => [0, 255, 255],
                Special::Negative => NEGATIVE_MARK,
                Special::None => table[(ramp.position(img.pixels()[i][0]) * 255.0).round() as usize],
            };
            px.copy_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
        }
    });
    out
}

/// [`ToneMap::apply`] then 8-bit quantization, with the sRGB curve from a table: clamp,
/// Reinhard and ACES end in `srgb_encode` of a value in `[0, 1]`, which a 4096-entry table
/// gives to within one 8-bit step (the `powf` it saves is most of the cost).
struct FastToneMap {
    look: Look,
    gain: f32,
    srgb: Vec<u8>,
}

impl FastToneMap {
    const N: usize = 4096;
    fn new(look: &Look) -> Self {
        let srgb = (0..Self::N)
            .map(|i| (crate::tonemap::srgb_encode(i as f32 / (Self::N - 1) as f32) * 255.0 + 0.5) as u8)
            .collect();
        FastToneMap { look: *look, gain: look.ev.exp2(), srgb }
    }

    #[inline]
    fn encode(&self, v: f32) -> u8 {
        let t = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
        self.srgb[(t * (Self::N - 1) as f32 + 0.5) as usize]
    }

    #[inline]
    fn apply(&self, c: Rgb) -> [u8; 3] {
        let lin = c.map(|v| if v.is_finite() { v * self.gain + self.look.offset } else { 0.0 });
        match self.look.tonemap {
            ToneMap::Clamp => lin.map(|v| self.encode(v)),
            ToneMap::Reinhard => lin.map(|v| self.encode(v.max(0.0) / (1.0 + v.max(0.0)))),
            _ => crate::tonemap::to_u8(self.look.tonemap.apply(c, self.look.ev, self.look.offset)),
        }
    }
}

/// The size of a `pw x ph` display copy re-projected by [`project_flat`].
pub fn flat_size(pw: usize, ph: usize, projection: Projection) -> (usize, usize) {
    match projection {
        Projection::Equirect | Projection::Perspective => (pw, ph),
        Projection::CubeCross => {
            let n = (pw / 5).clamp(8, 384);
            (4 * n, 3 * n)
        }
        Projection::Octahedral => {
            let n = ph.clamp(16, 1024);
            (n, n)
        }
    }
}

/// The display copy re-projected into a flat layout (equirect is the copy itself).
pub fn project_flat(display: &DisplayMap, projection: Projection) -> (HdrImage, Vec<Special>) {
    let (pw, ph) = (display.image.width(), display.image.height());
    let Some(layout) = projection.layout().filter(|l| *l != Layout::Equirect) else {
        return (display.image.clone(), display.special.clone());
    };
    let (w, h) = flat_size(pw, ph, projection);
    let img = HdrImage::from_fn(w, h, |x, y| {
        let uv = glam::Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
        match layout.uv_to_dir(uv) {
            Some(d) => resample::sample_bilinear(&display.image, Layout::Equirect, d),
            None => [0.0; 3],
        }
    });
    if display.special.iter().all(|s| *s == Special::None) {
        return (img, vec![Special::None; w * h]);
    }
    let special = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let uv = glam::Vec2::new(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            layout.uv_to_dir(uv).map_or(Special::None, |d| {
                let (x, y) = equirect::dir_to_texel(d, pw, ph);
                display.special[y * pw + x]
            })
        })
        .collect();
    (img, special)
}

/// A look-around camera: yaw about +Y (0 looks along -Z), pitch, vertical field of view.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LookAround {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub fov_deg: f32,
}

impl Default for LookAround {
    fn default() -> Self {
        LookAround { yaw_deg: 0.0, pitch_deg: 0.0, fov_deg: 75.0 }
    }
}

impl LookAround {
    /// Direction through `(sx, sy)` in `[-1, 1]^2` (y up) of an image of aspect `aspect`.
    pub fn dir(&self, sx: f32, sy: f32, aspect: f32) -> Vec3 {
        let (forward, right, up, t) = self.basis();
        (forward + right * (sx * t * aspect) + up * (sy * t)).normalize()
    }

    /// Where `d` falls in the view (the inverse of [`Self::dir`]): `(sx, sy)` in `[-1, 1]^2`
    /// (y up) when in front of the camera.
    pub fn project(&self, d: Vec3, aspect: f32) -> Option<glam::Vec2> {
        let (forward, right, up, t) = self.basis();
        let z = d.dot(forward);
        (z > 1e-4).then(|| glam::Vec2::new(d.dot(right) / (z * t * aspect), d.dot(up) / (z * t)))
    }

    /// The view's forward, right and up axes and `tan(fov / 2)`.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3, f32) {
        let (yaw, pitch) = (self.yaw_deg.to_radians(), self.pitch_deg.to_radians());
        let forward = Vec3::new(yaw.sin() * pitch.cos(), pitch.sin(), -yaw.cos() * pitch.cos());
        let right = forward.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X);
        (forward, right, right.cross(forward), (self.fov_deg.to_radians() * 0.5).tan())
    }
}

/// Render the perspective view of the display copy at `w x h`.
pub fn perspective(display: &HdrImage, cam: &LookAround, w: usize, h: usize) -> HdrImage {
    let aspect = w as f32 / h.max(1) as f32;
    HdrImage::from_fn(w, h, |x, y| {
        let sx = 2.0 * (x as f32 + 0.5) / w as f32 - 1.0;
        let sy = 1.0 - 2.0 * (y as f32 + 0.5) / h as f32;
        resample::sample_bilinear(display, Layout::Equirect, cam.dir(sx, sy, aspect))
    })
}

/// What the probe reads at a direction, from the full-resolution map.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    pub texel: (usize, usize),
    pub rgb: Rgb,
    pub luminance: f32,
    pub dir: Vec3,
    pub theta_deg: f32,
    pub phi_deg: f32,
    /// The compared image's (B's) value in the same direction, from its full resolution,
    /// when one is loaded.
    pub b_rgb: Option<Rgb>,
}

pub fn probe(img: &HdrImage, layout: Layout, d: Vec3) -> Probe {
    let d = d.normalize_or(Vec3::Y);
    let (x, y) = layout.texel_of_dir(img.width(), img.height(), d);
    let rgb = img.get(x, y);
    Probe {
        texel: (x, y),
        rgb,
        luminance: crate::luminance(rgb),
        dir: d,
        theta_deg: d.y.clamp(-1.0, 1.0).acos().to_degrees(),
        phi_deg: d.z.atan2(d.x).to_degrees(),
        b_rgb: None,
    }
}

/// Histogram of log2 luminance: `bins` bins over `[lo, hi]` EV (texels at or below zero
/// luminance and non-finite ones are counted separately).
#[derive(Clone, Debug, PartialEq)]
pub struct LogHistogram {
    pub lo: f32,
    pub hi: f32,
    pub counts: Vec<u64>,
    pub zero_or_negative: u64,
    pub non_finite: u64,
}

/// The bins of a [`LogHistogram`] found without a logarithm: the smallest f32 at which each
/// bin starts (found by bisection on the bit patterns through the formula itself, so the bins
/// are the formula's, bit for bit), indexed by the f32 exponent.
pub(crate) struct LogBins {
    bins: usize,
    /// Per exponent: the bin of the exponent's smallest value and the starts of the next bins
    /// among the exponent's values (padded with +Inf, which no finite value reaches).
    by_exponent: Vec<(u32, [f32; LogBins::STARTS_PER_EXPONENT])>,
    lo: f32,
    hi: f32,
}

impl LogBins {
    /// Bin starts one exponent (octave) can hold: enough for 3 bins an octave (the Viewer's
    /// 96 over 32 octaves has 3 an octave); finer histograms get a table for each 3.
    const STARTS_PER_EXPONENT: usize = 4;

    pub(crate) fn new(bins: usize, lo: f32, hi: f32) -> LogBins {
        let bins = bins.max(1);
        let formula = |l: f32| -> usize {
            let t = ((l.log2() - lo) / (hi - lo) * bins as f32).floor();
            (t.max(0.0) as usize).min(bins - 1)
        };
        // The smallest positive finite bit pattern with formula >= b, for b in 1..bins.
        let first_with = |b: usize| -> u32 {
            let (mut lo_bits, mut hi_bits) = (1u32, 0x7f7f_ffffu32);
            if formula(f32::from_bits(hi_bits)) < b {
                return u32::MAX;
            }
            while lo_bits < hi_bits {
                let mid = lo_bits + (hi_bits - lo_bits) / 2;
                if formula(f32::from_bits(mid)) >= b {
                    hi_bits = mid;
                } else {
                    lo_bits = mid + 1;
                }
            }
            lo_bits
        };
        let start_bits: Vec<u32> = (1..bins).map(first_with).filter(|&b| b != u32::MAX).collect();
        let by_exponent = (0u32..256)
            .map(|e| {
                let first = (e << 23).max(1);
                if e == 255 {
                    return (bins as u32 - 1, [f32::INFINITY; Self::STARTS_PER_EXPONENT]);
                }
                let last = ((e + 1) << 23) - 1;
                let base = formula(f32::from_bits(first)) as u32;
                let from = start_bits.partition_point(|&b| b <= first);
                let to = start_bits.partition_point(|&b| b <= last);
                let mut starts = [f32::INFINITY; Self::STARTS_PER_EXPONENT];
                for (slot, &b) in starts.iter_mut().zip(&start_bits[from..to]) {
                    *slot = f32::from_bits(b);
                }
                // More starts in one octave than the table holds: [`Self::bin`] would miss
                // bins, so such histograms count through the formula instead.
                if to - from > Self::STARTS_PER_EXPONENT {
                    return (u32::MAX, starts);
                }
                (base, starts)
            })
            .collect();
        LogBins { bins, by_exponent, lo, hi }
    }

    /// Count `texels` into `counts`; returns (zero or negative, non-finite) texels.
    pub(crate) fn add(&self, texels: &[Rgb], counts: &mut [u64]) -> (u64, u64) {
        if self.bins <= Self::SUB_BINS && texels.len() <= u32::MAX as usize {
            return self.add_interleaved(texels, counts);
        }
        let (mut zero, mut bad) = (0u64, 0u64);
        for p in texels {
            let l = crate::luminance(*p);
            if !l.is_finite() {
                bad += 1;
            } else if l <= 0.0 {
                zero += 1;
            } else {
                counts[self.bin(l)] += 1;
            }
        }
        (zero, bad)
    }

    /// Bins the interleaved counter takes (on the stack, [`Self::WAYS`] copies).
    const SUB_BINS: usize = 128;
    const WAYS: usize = 4;

    /// [`Self::add`] into [`Self::WAYS`] sub-histograms, texel `i` into copy `i % WAYS`: in a
    /// sky most neighbours fall in one bin, and one counter would make every increment wait for
    /// the previous one's store.
    fn add_interleaved(&self, texels: &[Rgb], counts: &mut [u64]) -> (u64, u64) {
        let mut sub = [[0u32; Self::SUB_BINS]; Self::WAYS];
        let (mut zero, mut bad) = (0u64, 0u64);
        let mut count = |way: usize, p: &Rgb| {
            let l = crate::luminance(*p);
            if l > 0.0 && l.is_finite() {
                sub[way][self.bin(l)] += 1;
            } else if !l.is_finite() {
                bad += 1;
            } else {
                zero += 1;
            }
        };
        let chunks = texels.chunks_exact(Self::WAYS);
        let tail = chunks.remainder();
        for c in chunks {
            for (way, p) in c.iter().enumerate() {
                count(way, p);
            }
        }
        for p in tail {
            count(0, p);
        }
        for (b, total) in counts.iter_mut().enumerate().take(self.bins) {
            *total += sub.iter().map(|s| s[b] as u64).sum::<u64>();
        }
        (zero, bad)
    }

    /// The bin of a positive finite luminance.
    #[inline]
    pub(crate) fn bin(&self, l: f32) -> usize {
        let (base, starts) = &self.by_exponent[(l.to_bits() >> 23) as usize & 0xff];
        if *base == u32::MAX {
            let t = ((l.log2() - self.lo) / (self.hi - self.lo) * self.bins as f32).floor();
            return (t.max(0.0) as usize).min(self.bins - 1);
        }
        let above = starts.iter().map(|&s| (l >= s) as usize).sum::<usize>();
        (*base as usize + above).min(self.bins - 1)
    }
}

pub fn log_histogram(img: &HdrImage, bins: usize, lo: f32, hi: f32) -> LogHistogram {
    let log_bins = LogBins::new(bins, lo, hi);
    let (counts, zero, bad) = img
        .pixels()
        .par_chunks(1 << 16)
        .map(|chunk| {
            let mut c = vec![0u64; bins];
            let (z, b) = log_bins.add(chunk, &mut c);
            (c, z, b)
        })
        .reduce(
            || (vec![0; bins], 0, 0),
            |(mut a, za, ba), (b, zb, bb)| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                (a, za + zb, ba + bb)
            },
        );
    LogHistogram { lo, hi, counts, zero_or_negative: zero, non_finite: bad }
}

/// An RGBA8 image: width, height, row-major bytes.
pub type Rgba8 = (usize, usize, Vec<u8>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_averages_keep_the_power_and_sanitize() {
        let mut img = HdrImage::from_fn(64, 32, |x, y| [(x + 1) as f32, (y + 1) as f32, 0.5]);
        img.set(3, 2, [f32::NAN, -4.0, f32::INFINITY]);
        let (clean, _) = img.sanitized();
        let power = |i: &HdrImage| crate::stats::Statistics::of(i, Layout::Equirect).total_power;
        for k in [2, 4, 8] {
            let sink = DeriveSink::reducing(64, 32, k, 0.0);
            crate::io::feed_bands(&img, &sink);
            let avg = sink.finish(&img).1.image;
            assert_eq!((avg.width(), avg.height()), (64 / k, 32 / k));
            assert!(avg.pixels().iter().all(|p| p.iter().all(|c| c.is_finite() && *c >= 0.0)));
            let (a, b) = (power(&clean), power(&avg));
            assert!((a - b).abs() < 1e-5 * a, "k {k}: power {a} -> {b}");
        }
    }
}
