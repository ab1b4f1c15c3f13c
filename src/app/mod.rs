//! The desktop explorer (eframe + egui on wgpu): open a map, look at it (exposure, tone maps,
//! channels, projections, pixel probe, histogram, statistics, special-value overlay), see its
//! sampling pdf per strategy, and draw samples with a chi-square check.
//!
//! Structure: [`EnvscopeApp`] holds plain data (settings, the loaded map, results, toasts);
//! every change goes through a [`Command`]; panels ([`panels`]) are functions that draw the
//! state and push commands; long work (loading, building samplers, drawing samples) runs as
//! [`jobs::Job`]s on background threads with progress and a cancel button, so the UI never
//! blocks. A file that fails to load becomes a toast and the current map stays.

pub mod jobs;
pub mod panels;
pub mod view;

use crate::image::{HdrImage, Statistics};
use crate::mapping::Layout;
use crate::sampling::chi2::{self, Chi2Result};
use crate::sampling::{self, EnvSampler, Estimate, LuminanceLookup, Strategy};
use eframe::egui;
use jobs::{Job, Poll};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use view::{Look, LookAround, LogHistogram, Preview, Projection};

/// The app's tabs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Panel {
    Viewer,
    Pdf,
    Samples,
}

impl Panel {
    pub const ALL: [Panel; 3] = [Panel::Viewer, Panel::Pdf, Panel::Samples];
    pub fn name(self) -> &'static str {
        match self {
            Panel::Viewer => "Viewer",
            Panel::Pdf => "PDF",
            Panel::Samples => "Samples",
        }
    }
}

/// How the app was started.
#[derive(Clone, Debug)]
pub struct AppOptions {
    pub file: Option<PathBuf>,
    /// Save a PNG of the window once background work is done, then exit.
    pub screenshot: Option<PathBuf>,
    pub panel: Option<Panel>,
    pub size: (u32, u32),
}

impl Default for AppOptions {
    fn default() -> Self {
        AppOptions { file: None, screenshot: None, panel: None, size: (1280, 800) }
    }
}

/// What persists between runs (eframe storage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub recent: Vec<PathBuf>,
    pub look: Look,
    pub projection: Projection,
    pub look_around: LookAround,
    pub panel: Panel,
    pub pdf_strategy: Strategy,
    pub sample_log2: u32,
    pub sample_seed: u64,
    pub sample_strategy: Strategy,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            recent: Vec::new(),
            look: Look::default(),
            projection: Projection::Equirect,
            look_around: LookAround::default(),
            panel: Panel::Viewer,
            pdf_strategy: Strategy::Env,
            sample_log2: 14,
            sample_seed: 1,
            sample_strategy: Strategy::Env,
        }
    }
}

/// A loaded map and everything derived from it at load time.
pub struct MapData {
    pub id: u64,
    pub name: String,
    pub path: Option<PathBuf>,
    pub image: Arc<HdrImage>,
    pub layout: Layout,
    pub stats: Statistics,
    pub preview: Arc<Preview>,
    pub histogram: LogHistogram,
    pub load_seconds: f64,
}

/// The pdf of one strategy over the preview grid, and the texels holding the most probability.
pub struct PdfResult {
    pub map_id: u64,
    pub strategy: Strategy,
    pub sampler: Arc<EnvSampler>,
    /// `log10 pdf` per preview texel (NaN where the pdf is 0).
    pub log_pdf: HdrImage,
    pub log_range: (f32, f32),
    /// `(x, y, probability)` of the full-resolution texels with the most probability.
    pub top: Vec<(usize, usize, f64)>,
    pub seconds: f64,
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
}

/// A notification.
#[derive(Clone, Debug)]
pub struct Toast {
    pub text: String,
    pub detail: Option<String>,
    pub error: bool,
    pub created: Instant,
}

/// Every change to the app state.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Open(PathBuf),
    OpenDefault,
    OpenDialog,
    ShowPanel(Panel),
    SetLook(Look),
    SetProjection(Projection),
    SetLookAround(LookAround),
    BuildPdf(Strategy),
    DrawSamples { strategy: Strategy, log2_n: u32, seed: u64 },
    CancelJobs,
    DismissToast(usize),
    ResetView,
}

/// Pan and zoom of flat projections (not persisted).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanZoom {
    pub zoom: f32,
    /// Offset of the image centre from the view centre, in points.
    pub pan: egui::Vec2,
}

impl Default for PanZoom {
    fn default() -> Self {
        PanZoom { zoom: 1.0, pan: egui::Vec2::ZERO }
    }
}

struct Screenshot {
    path: PathBuf,
    /// When the map was first drawn, from the app's start.
    first_frame: Option<f64>,
    /// UI time of the frames drawn with the map loaded.
    frame_ms: Vec<f32>,
    settled_frames: u32,
    requested: bool,
    image: Arc<std::sync::Mutex<Option<Arc<egui::ColorImage>>>>,
    started: Instant,
}

/// The app.
pub struct EnvscopeApp {
    pub settings: Settings,
    pub map: Option<Arc<MapData>>,
    pub pdf: Option<PdfResult>,
    pub samples: Option<SampleResult>,
    pub toasts: Vec<Toast>,
    pub pan_zoom: PanZoom,
    pub probe: Option<view::Probe>,
    pub last_frame_ms: f32,
    /// Hide run-to-run varying text (timings, load toasts) so snapshots are reproducible.
    pub stable_for_snapshots: bool,
    next_map_id: u64,
    load_job: Option<Job<MapData>>,
    dialog_job: Option<Job<Option<PathBuf>>>,
    pdf_job: Option<Job<PdfResult>>,
    sample_job: Option<Job<SampleResult>>,
    pending: Vec<Command>,
    pub(crate) cache: panels::TextureCache,
    screenshot: Option<Screenshot>,
    /// Exit status for screenshot mode: set when the PNG is written or writing failed.
    pub screenshot_result: Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>>,
    repaint: Option<egui::Context>,
}

/// Limits for maps opened in the app (the CLI's defaults).
fn limits() -> crate::io::Limits {
    crate::io::Limits::default()
}

/// Load a map and derive what the UI needs (runs on a job thread).
pub fn load_map(path: Option<&Path>, id: u64, progress: &jobs::JobProgress) -> Result<MapData, String> {
    use crate::progress::Progress;
    let t0 = Instant::now();
    progress.update(0.05, "decoding");
    let (loaded, name) = match path {
        Some(p) => (crate::io::load(p, &limits()).map_err(|e| e.to_string())?, p.display().to_string()),
        None => (crate::io::load_default(), crate::io::DEFAULT_HDRI_NAME.to_string()),
    };
    if progress.cancelled() {
        return Err("loading cancelled".into());
    }
    let img = loaded.image;
    let layout = Layout::detect(img.width(), img.height());
    layout.validate(img.width(), img.height()).map_err(|e| format!("{name}: {e}"))?;
    progress.update(0.5, "statistics");
    let stats = img.statistics(layout);
    progress.update(0.7, "preview");
    let preview = view::preview(&img, layout);
    let histogram = view::log_histogram(&img, 96, -16.0, 16.0);
    progress.update(1.0, "done");
    Ok(MapData { id, name, path: path.map(Path::to_path_buf), image: Arc::new(img), layout, stats, preview: Arc::new(preview), histogram, load_seconds: t0.elapsed().as_secs_f64() })
}

/// Build a strategy's pdf over the preview grid and its top texels (job thread).
pub fn build_pdf(map: &MapData, strategy: Strategy, progress: &jobs::JobProgress) -> Result<PdfResult, String> {
    use crate::progress::Progress;
    use rayon::prelude::*;
    let t0 = Instant::now();
    progress.update(0.0, "building sampler");
    let sampler = Arc::new(EnvSampler::build(&map.image, map.layout, strategy, Default::default()));
    progress.update(0.4, "pdf over the preview");
    let pv = &map.preview.image;
    let (pw, ph) = (pv.width(), pv.height());
    let mut log_pdf = HdrImage::new(pw, ph);
    log_pdf.pixels_mut().par_chunks_mut(pw).enumerate().for_each(|(y, row)| {
        for (x, p) in row.iter_mut().enumerate() {
            let d = crate::mapping::equirect::uv_to_dir(glam::Vec2::new((x as f32 + 0.5) / pw as f32, (y as f32 + 0.5) / ph as f32));
            let pdf = sampler.pdf(d);
            let l = if pdf > 0.0 { pdf.log10() } else { f32::NAN };
            *p = [l, l, l];
        }
    });
    let finite: Vec<f32> = log_pdf.pixels().iter().map(|p| p[0]).filter(|v| v.is_finite()).collect();
    let lo = finite.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = finite.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let log_range = if lo.is_finite() && hi > lo { (lo, hi) } else if lo.is_finite() { (lo - 1.0, lo + 1.0) } else { (-1.0, 1.0) };
    if progress.cancelled() {
        return Err("cancelled".into());
    }
    progress.update(0.6, "top texels");
    // Probability of each full-resolution texel: pdf at its centre x its solid angle (exact
    // for env, whose pdf is constant inside a texel).
    let (w, h) = (map.image.width(), map.image.height());
    let layout = map.layout;
    const K: usize = 16;
    let mut top: Vec<(usize, usize, f64)> = (0..h)
        .into_par_iter()
        .fold(Vec::new, |mut best: Vec<(usize, usize, f64)>, y| {
            for x in 0..w {
                let Some(d) = layout.texel_dir(w, h, x, y) else { continue };
                let p = sampler.pdf(d) as f64 * layout.texel_solid_angle(w, h, x, y);
                if best.len() < K || p > best[K - 1].2 {
                    best.push((x, y, p));
                    best.sort_by(|a, b| b.2.total_cmp(&a.2));
                    best.truncate(K);
                }
            }
            best
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a.sort_by(|x, y| y.2.total_cmp(&x.2));
            a.truncate(K);
            a
        });
    top.retain(|t| t.2 > 0.0);
    progress.update(1.0, "done");
    Ok(PdfResult { map_id: map.id, strategy, sampler, log_pdf, log_range, top, seconds: t0.elapsed().as_secs_f64() })
}

/// Draw samples, histogram them against the strategy's expectation and estimate the map's
/// power with every strategy at the same count (job thread).
pub fn draw_samples(map: &MapData, strategy: Strategy, n: usize, seed: u64, progress: &jobs::JobProgress) -> Result<SampleResult, String> {
    use crate::progress::Progress;
    let t0 = Instant::now();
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
            return Err("cancelled".into());
        }
        progress.update(0.5 + 0.5 * i as f64 / 4.0, &format!("estimating power: {s}"));
        let est_sampler = if *s == strategy { None } else { Some(EnvSampler::build(&map.image, map.layout, *s, Default::default())) };
        let sm = est_sampler.as_ref().unwrap_or(&sampler);
        estimates.push(sampling::estimate_power(sm, &lookup, n, seed ^ 0x5eed, Some(map.stats.total_power)));
    }
    progress.update(1.0, "done");
    Ok(SampleResult { map_id: map.id, strategy, n, seed, dirs, grid, observed, expected, chi2: result, estimates, seconds: t0.elapsed().as_secs_f64() })
}

impl EnvscopeApp {
    /// A new app; starts loading `opts.file` (or the embedded default map).
    pub fn new(settings: Settings, opts: &AppOptions, ctx: Option<egui::Context>) -> EnvscopeApp {
        let mut app = EnvscopeApp {
            settings,
            map: None,
            pdf: None,
            samples: None,
            toasts: Vec::new(),
            pan_zoom: PanZoom::default(),
            probe: None,
            last_frame_ms: 0.0,
            stable_for_snapshots: false,
            next_map_id: 1,
            load_job: None,
            dialog_job: None,
            pdf_job: None,
            sample_job: None,
            pending: Vec::new(),
            cache: Default::default(),
            screenshot: opts.screenshot.clone().map(|path| Screenshot { path, first_frame: None, frame_ms: Vec::new(), settled_frames: 0, requested: false, image: Default::default(), started: Instant::now() }),
            screenshot_result: Default::default(),
            repaint: ctx,
        };
        if let Some(p) = opts.panel {
            app.settings.panel = p;
        }
        app.push(match &opts.file {
            Some(f) => Command::Open(f.clone()),
            None => Command::OpenDefault,
        });
        if app.screenshot.is_some() {
            // The screenshot shows each panel's content, not an empty panel.
            match app.settings.panel {
                Panel::Pdf => app.push(Command::BuildPdf(app.settings.pdf_strategy)),
                Panel::Samples => app.push(Command::DrawSamples { strategy: app.settings.sample_strategy, log2_n: app.settings.sample_log2, seed: app.settings.sample_seed }),
                Panel::Viewer => {}
            }
        }
        app
    }

    /// Queue a command (applied at the start of the next frame, in order).
    pub fn push(&mut self, c: Command) {
        self.pending.push(c);
    }

    fn repaint_fn(&self) -> impl Fn() + Send + 'static {
        let ctx = self.repaint.clone();
        move || {
            if let Some(c) = &ctx {
                c.request_repaint();
            }
        }
    }

    pub fn toast(&mut self, text: impl Into<String>, detail: Option<String>, error: bool) {
        self.toasts.push(Toast { text: text.into(), detail, error, created: Instant::now() });
    }

    /// Whether any background job is running.
    pub fn busy(&self) -> bool {
        self.load_job.is_some() || self.pdf_job.is_some() || self.sample_job.is_some() || self.dialog_job.is_some() || self.cache.busy()
    }

    /// Whether commands are queued for the next frame.
    pub fn has_pending(&self) -> bool {
        !self.pending.is_empty()
    }

    /// Running jobs as (label, fraction, stage).
    pub fn job_status(&self) -> Vec<(String, f64, String)> {
        let mut v = Vec::new();
        if let Some(j) = &self.load_job {
            v.push((j.label.clone(), j.progress.fraction(), j.progress.stage()));
        }
        if let Some(j) = &self.pdf_job {
            v.push((j.label.clone(), j.progress.fraction(), j.progress.stage()));
        }
        if let Some(j) = &self.sample_job {
            v.push((j.label.clone(), j.progress.fraction(), j.progress.stage()));
        }
        v
    }

    /// Apply queued commands and collect finished jobs.
    pub fn process(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        for c in pending {
            self.apply(c);
        }
        if let Some(job) = &self.load_job {
            if let Poll::Done(r) = job.poll() {
                self.load_job = None;
                match r {
                    Ok(map) => {
                        if let Some(p) = &map.path {
                            self.settings.recent.retain(|r| r != p);
                            self.settings.recent.insert(0, p.clone());
                            self.settings.recent.truncate(10);
                        }
                        let name = map.name.clone();
                        let secs = map.load_seconds;
                        self.map = Some(Arc::new(map));
                        self.pdf = None;
                        self.samples = None;
                        self.pan_zoom = PanZoom::default();
                        if !self.stable_for_snapshots {
                            self.toast(format!("loaded {name} in {secs:.2} s"), None, false);
                        }
                        if self.settings.panel == Panel::Pdf {
                            self.push(Command::BuildPdf(self.settings.pdf_strategy));
                        }
                    }
                    Err(e) if self.map.is_none() => {
                        // Nothing loaded yet (a bad file on the command line): show the default map.
                        self.toast("could not open the file; showing the default map", Some(e), true);
                        self.push(Command::OpenDefault);
                    }
                    Err(e) => self.toast("could not open the file; the current map stays loaded", Some(e), true),
                }
            }
        }
        if let Some(job) = &self.dialog_job {
            if let Poll::Done(r) = job.poll() {
                self.dialog_job = None;
                match r {
                    Ok(Some(p)) => self.push(Command::Open(p)),
                    Ok(None) => {}
                    Err(e) => self.toast("file dialog unavailable (drop a file on the window instead)", Some(e), true),
                }
            }
        }
        if let Some(job) = &self.pdf_job {
            if let Poll::Done(r) = job.poll() {
                self.pdf_job = None;
                match r {
                    Ok(p) if self.map.as_ref().is_some_and(|m| m.id == p.map_id) => self.pdf = Some(p),
                    Ok(_) => {}
                    Err(e) => self.toast("pdf not built", Some(e), true),
                }
            }
        }
        if let Some(job) = &self.sample_job {
            if let Poll::Done(r) = job.poll() {
                self.sample_job = None;
                match r {
                    Ok(s) if self.map.as_ref().is_some_and(|m| m.id == s.map_id) => self.samples = Some(s),
                    Ok(_) => {}
                    Err(e) => self.toast("samples not drawn", Some(e), true),
                }
            }
        }
        self.toasts.retain(|t| t.error || t.created.elapsed().as_secs_f32() < 6.0);
    }

    fn apply(&mut self, c: Command) {
        match c {
            Command::Open(p) => {
                let id = self.next_map_id;
                self.next_map_id += 1;
                let label = format!("loading {}", p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
                self.load_job = Some(Job::spawn(label, self.repaint_fn(), move |pr| load_map(Some(&p), id, pr)));
            }
            Command::OpenDefault => {
                let id = self.next_map_id;
                self.next_map_id += 1;
                self.load_job = Some(Job::spawn("loading the default map", self.repaint_fn(), move |pr| load_map(None, id, pr)));
            }
            Command::OpenDialog => {
                if self.dialog_job.is_none() {
                    self.dialog_job = Some(Job::spawn("file dialog", self.repaint_fn(), |_| {
                        Ok(rfd::FileDialog::new().add_filter("HDR images", &["exr", "hdr", "png", "jpg", "jpeg"]).pick_file())
                    }));
                }
            }
            Command::ShowPanel(p) => {
                self.settings.panel = p;
                if p == Panel::Pdf && self.pdf.as_ref().is_none_or(|r| r.strategy != self.settings.pdf_strategy) && self.pdf_job.is_none() {
                    self.apply(Command::BuildPdf(self.settings.pdf_strategy));
                }
            }
            Command::SetLook(l) => self.settings.look = l,
            Command::SetProjection(p) => {
                self.settings.projection = p;
                self.pan_zoom = PanZoom::default();
            }
            Command::SetLookAround(l) => self.settings.look_around = l,
            Command::BuildPdf(s) => {
                self.settings.pdf_strategy = s;
                if let Some(map) = self.map.clone() {
                    self.pdf_job = Some(Job::spawn(format!("pdf: {s}"), self.repaint_fn(), move |pr| build_pdf(&map, s, pr)));
                } else if self.load_job.is_some() {
                    // Wait for the map: re-queue.
                    self.pending.push(Command::BuildPdf(s));
                }
            }
            Command::DrawSamples { strategy, log2_n, seed } => {
                self.settings.sample_strategy = strategy;
                self.settings.sample_log2 = log2_n.clamp(8, 20);
                self.settings.sample_seed = seed;
                if let Some(map) = self.map.clone() {
                    let n = 1usize << self.settings.sample_log2;
                    self.sample_job = Some(Job::spawn(format!("samples: {strategy}"), self.repaint_fn(), move |pr| draw_samples(&map, strategy, n, seed, pr)));
                } else if self.load_job.is_some() {
                    self.pending.push(Command::DrawSamples { strategy, log2_n, seed });
                }
            }
            Command::CancelJobs => {
                for p in [self.load_job.as_ref().map(|j| j.progress.clone()), self.pdf_job.as_ref().map(|j| j.progress.clone()), self.sample_job.as_ref().map(|j| j.progress.clone())].into_iter().flatten() {
                    p.cancel();
                }
            }
            Command::DismissToast(i) => {
                if i < self.toasts.len() {
                    self.toasts.remove(i);
                }
            }
            Command::ResetView => {
                self.pan_zoom = PanZoom::default();
                self.settings.look_around = LookAround::default();
            }
        }
    }

    /// One frame: apply commands, collect jobs, draw the panels.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let t0 = Instant::now();
        if self.repaint.is_none() {
            self.repaint = Some(ui.ctx().clone());
        }
        // Files dropped on the window.
        let dropped: Vec<PathBuf> = ui.ctx().input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect());
        if let Some(p) = dropped.into_iter().next() {
            self.push(Command::Open(p));
        }
        self.process();
        panels::draw(self, ui);
        if self.busy() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        }
        self.screenshot_step(ui.ctx());
        self.last_frame_ms = t0.elapsed().as_secs_f32() * 1000.0;
    }

    /// Screenshot mode: once nothing is running (and the panel's content exists), let a few
    /// frames settle, grab the window, write the PNG, close.
    fn screenshot_step(&mut self, ctx: &egui::Context) {
        let Some(shot) = &mut self.screenshot else { return };
        let ready = self.map.is_some()
            && self.load_job.is_none()
            && self.pdf_job.is_none()
            && self.sample_job.is_none()
            && !self.cache.busy()
            && self.pending.is_empty()
            && match self.settings.panel {
                Panel::Pdf => self.pdf.is_some(),
                Panel::Samples => self.samples.is_some(),
                Panel::Viewer => true,
            };
        let timed_out = shot.started.elapsed().as_secs() > 300;
        if (ready || timed_out) && !shot.requested {
            shot.settled_frames += 1;
            if shot.settled_frames >= 3 {
                shot.requested = true;
                let slot = shot.image.clone();
                let c = ctx.clone();
                ctx.request_screenshot(move |img| {
                    if let Ok(mut s) = slot.lock() {
                        *s = Some(img);
                    }
                    c.request_repaint();
                });
            }
            ctx.request_repaint();
        }
        if self.map.is_some() {
            if shot.first_frame.is_none() {
                shot.first_frame = Some(shot.started.elapsed().as_secs_f64());
            }
            shot.frame_ms.push(self.last_frame_ms);
        }
        let taken = shot.image.lock().ok().and_then(|mut s| s.take());
        if let Some(img) = taken {
            let mut ms = shot.frame_ms.clone();
            ms.sort_by(|a, b| a.total_cmp(b));
            if !ms.is_empty() {
                eprintln!(
                    "envscope: map on screen {:.3} s after start; UI time per frame with it: median {:.2} ms, max {:.2} ms over {} frames",
                    shot.first_frame.unwrap_or(0.0),
                    ms[ms.len() / 2],
                    ms[ms.len() - 1],
                    ms.len()
                );
            }
            let result = save_color_image(&shot.path, &img);
            if let Ok(mut r) = self.screenshot_result.lock() {
                *r = Some(if timed_out && !ready { Err("timed out waiting for background work".into()) } else { result });
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }
}

fn save_color_image(path: &Path, img: &egui::ColorImage) -> Result<PathBuf, String> {
    let [w, h] = img.size;
    let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
    let out = image::RgbaImage::from_raw(w as u32, h as u32, bytes).ok_or("screenshot size")?;
    out.save_with_format(path, image::ImageFormat::Png).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path.to_path_buf())
}

const SETTINGS_KEY: &str = "envscope-settings";

impl eframe::App for EnvscopeApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        EnvscopeApp::ui(self, ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_none() {
            eframe::set_value(storage, SETTINGS_KEY, &self.settings);
        }
    }
}

/// Open the app window and run until it closes.
pub fn run(opts: AppOptions) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([opts.size.0 as f32, opts.size.1 as f32]).with_title("envscope").with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        persist_window: opts.screenshot.is_none(),
        ..Default::default()
    };
    let result: Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>> = Default::default();
    let result_for_app = result.clone();
    let screenshot = opts.screenshot.is_some();
    eframe::run_native(
        "envscope",
        native,
        Box::new(move |cc| {
            let settings = if screenshot { Settings::default() } else { cc.storage.and_then(|s| eframe::get_value(s, SETTINGS_KEY)).unwrap_or_default() };
            let mut app = EnvscopeApp::new(settings, &opts, Some(cc.egui_ctx.clone()));
            app.screenshot_result = result_for_app;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| format!("could not open the window: {e}"))?;
    if screenshot {
        match result.lock().ok().and_then(|mut r| r.take()) {
            Some(Ok(_)) => Ok(()),
            Some(Err(e)) => Err(e),
            None => Err("the window closed before the screenshot was taken".into()),
        }
    } else {
        Ok(())
    }
}
