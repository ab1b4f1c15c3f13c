//! The desktop explorer (eframe + egui on wgpu): open a map, look at it (exposure, tone maps,
//! channels, projections, pixel probe, histogram, statistics, special-value overlay), see its
//! sampling pdf per strategy, draw samples with a chi-square check, bake and browse the
//! split-sum products ([`mips`], [`lut`]), watch the wgpu path tracer beside split-sum
//! ([`live`] over the [`preview`] worker) and measure error against time ([`convergence`]).
//!
//! Structure: [`EnvscopeApp`] holds plain data (settings, the loaded map, results, toasts);
//! every change goes through a [`Command`]; panels ([`panels`]) are functions that draw the
//! state and push commands; long work (loading, building samplers, drawing samples) runs as
//! [`jobs::Job`]s on background threads with progress and a cancel button, so the UI never
//! blocks. A file that fails to load becomes a toast and the current map stays.

pub mod convergence;
pub mod jobs;
pub mod live;
pub mod lut;
pub mod mips;
pub mod panels;
pub mod preview;
pub mod view;

use crate::image::HdrImage;
use crate::stats::Statistics;
use crate::mapping::Layout;
use crate::sampling::chi2::{self, Chi2Result};
use crate::sampling::{self, EnvSampler, Estimate, LuminanceLookup, Strategy};
use eframe::egui;
use jobs::{take_finished, Job};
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
    Mips,
    Lut,
    Preview,
    Convergence,
}

impl Panel {
    pub const ALL: [Panel; 7] = [Panel::Viewer, Panel::Pdf, Panel::Samples, Panel::Mips, Panel::Lut, Panel::Preview, Panel::Convergence];
    pub fn name(self) -> &'static str {
        match self {
            Panel::Viewer => "Viewer",
            Panel::Pdf => "PDF",
            Panel::Samples => "Samples",
            Panel::Mips => "Mips",
            Panel::Lut => "BRDF LUT",
            Panel::Preview => "Preview",
            Panel::Convergence => "Convergence",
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
    /// Keep the live preview off the GPU (it runs the CPU tracer and says so).
    pub no_gpu: bool,
}

impl Default for AppOptions {
    fn default() -> Self {
        AppOptions { file: None, screenshot: None, panel: None, size: (1280, 800), no_gpu: false }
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
    pub bake: mips::BakeSettings,
    pub mip_layout: mips::MipLayout,
    pub lut: lut::LutSettings,
    pub preview: live::PreviewSettings,
    pub converge: convergence::ConvergeSettings,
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
            bake: Default::default(),
            mip_layout: mips::MipLayout::Cross,
            lut: Default::default(),
            preview: Default::default(),
            converge: Default::default(),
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
    /// `log_pdf` through inferno over `log_range` as RGBA8 (black where the pdf is 0), made on
    /// the job so the panel's first frame only uploads it.
    pub heatmap: Vec<u8>,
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
    /// The panel's images for the look they were made with (see [`panels::sample_images`]).
    pub images: Option<(Look, [panels::Rgba8; 4])>,
}

/// An export: the folder and the files written into it.
pub type Exported = (PathBuf, Vec<PathBuf>);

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
    SetBakeSettings(mips::BakeSettings),
    Bake,
    /// Export the bake into a folder (None: ask with a dialog).
    ExportBake(Option<PathBuf>),
    ShowMip(mips::MipProduct, mips::MipLayout),
    /// New LUT options; the LUT is baked again when masking, size or samples changed.
    SetLutSettings(lut::LutSettings),
    SetPreviewSettings(live::PreviewSettings),
    /// Material edits of the preview scene.
    SetPreviewScene(Box<crate::scene::Scene>),
    SetOrbit(preview::Orbit),
    RenderReference,
    /// Load a reference image (None: ask with a dialog).
    LoadReference(Option<PathBuf>),
    ClearReference,
    RunAllStrategies,
    CancelPreviewWork,
    SetConvergeSettings(convergence::ConvergeSettings),
    RunConvergence,
    /// Write the convergence rows as CSV (None: ask with a dialog).
    ExportCsv(Option<PathBuf>),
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
    /// eframe's CPU time of those frames.
    frame_cpu_ms: Vec<f32>,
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
    /// eframe's CPU time of the previous whole frame (UI, tessellation, paint submission).
    pub last_frame_cpu_ms: Option<f32>,
    /// Hide run-to-run varying text (timings, load toasts) so snapshots are reproducible.
    pub stable_for_snapshots: bool,
    next_map_id: u64,
    load_job: Option<Job<MapData>>,
    dialog_job: Option<Job<Option<PathBuf>>>,
    pdf_job: Option<Job<PdfResult>>,
    sample_job: Option<Job<SampleResult>>,
    pending: Vec<Command>,
    pub bake: Option<Arc<mips::BakeResult>>,
    bake_job: Option<Job<mips::BakeResult>>,
    export_job: Option<Job<Option<Exported>>>,
    /// The last export.
    pub exported: Option<Exported>,
    pub mip_product: mips::MipProduct,
    pub lut: Option<lut::LutResult>,
    lut_job: Option<Job<lut::LutResult>>,
    /// `(NdotV, roughness)` under the cursor on the LUT image.
    pub lut_hover: Option<(f32, f32)>,
    pub preview: Option<preview::Preview>,
    /// The picked scene with the user's material edits (camera from `orbit`).
    pub edited_scene: crate::scene::Scene,
    pub orbit: preview::Orbit,
    reference_job: Option<Job<Option<(HdrImage, String)>>>,
    pub convergence: Option<Arc<convergence::ConvergeResult>>,
    converge_job: Option<Job<convergence::ConvergeResult>>,
    csv_job: Option<Job<Option<PathBuf>>>,
    pub csv_written: Option<PathBuf>,
    /// The loaded map as an equirect image for the tracers (the map itself when it is one).
    trace_env: Option<(u64, Arc<HdrImage>)>,
    no_gpu: bool,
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
    let stats = crate::stats::Statistics::of(&img, layout);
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
    let (lo, hi) = log_range;
    let mut heatmap = vec![0u8; log_pdf.pixels().len() * 4];
    heatmap.par_chunks_mut(4).zip(log_pdf.pixels().par_iter()).for_each(|(out, p)| {
        let c = if p[0].is_finite() { crate::tonemap::to_u8(crate::tonemap::inferno((p[0] - lo) / (hi - lo))) } else { [0, 0, 0] };
        out.copy_from_slice(&[c[0], c[1], c[2], 255]);
    });
    progress.update(1.0, "done");
    Ok(PdfResult { map_id: map.id, strategy, sampler, log_pdf, log_range, heatmap, top, seconds: t0.elapsed().as_secs_f64() })
}

/// Draw samples, histogram them against the strategy's expectation and estimate the map's
/// power with every strategy at the same count (job thread).
pub fn draw_samples(map: &MapData, strategy: Strategy, n: usize, seed: u64, look: Look, progress: &jobs::JobProgress) -> Result<SampleResult, String> {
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
    let mut samples = SampleResult { map_id: map.id, strategy, n, seed, dirs, grid, observed, expected, chi2: result, estimates, seconds: t0.elapsed().as_secs_f64(), images: None };
    progress.update(0.95, "images");
    samples.images = Some((look, panels::sample_images(map, &samples, &look)));
    progress.update(1.0, "done");
    Ok(samples)
}

impl EnvscopeApp {
    /// A new app; starts loading `opts.file` (or the embedded default map).
    pub fn new(settings: Settings, opts: &AppOptions, ctx: Option<egui::Context>) -> EnvscopeApp {
        let mut settings = settings;
        let scene = crate::scene::Scene::builtin(&settings.preview.scene).unwrap_or_else(|| {
            settings.preview.scene = "balls".into();
            crate::scene::Scene::builtin("balls").expect("balls")
        });
        let mut app = EnvscopeApp {
            settings,
            map: None,
            pdf: None,
            samples: None,
            toasts: Vec::new(),
            pan_zoom: PanZoom::default(),
            probe: None,
            last_frame_ms: 0.0,
            last_frame_cpu_ms: None,
            stable_for_snapshots: false,
            next_map_id: 1,
            load_job: None,
            dialog_job: None,
            pdf_job: None,
            sample_job: None,
            pending: Vec::new(),
            bake: None,
            bake_job: None,
            export_job: None,
            exported: None,
            mip_product: mips::MipProduct::Specular(0),
            lut: None,
            lut_job: None,
            lut_hover: None,
            preview: None,
            orbit: preview::Orbit::from_scene(&scene),
            edited_scene: scene,
            reference_job: None,
            convergence: None,
            converge_job: None,
            csv_job: None,
            csv_written: None,
            trace_env: None,
            no_gpu: opts.no_gpu,
            cache: Default::default(),
            screenshot: opts.screenshot.clone().map(|path| Screenshot { path, first_frame: None, frame_ms: Vec::new(), frame_cpu_ms: Vec::new(), settled_frames: 0, requested: false, image: Default::default(), started: Instant::now() }),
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
                Panel::Mips => {
                    // A smaller bake than the default so the debug build's screenshot is quick.
                    app.settings.bake.size = 128;
                    app.settings.bake.samples = 32;
                    // Planned for the balls scene, so the shot shows levels left out and why.
                    app.settings.bake.plan_for = mips::PlanFor::CurrentScene;
                    app.push(Command::Bake);
                }
                Panel::Lut => app.push(Command::SetLutSettings(app.settings.lut.clone())),
                Panel::Preview => {
                    // A short accumulation and a reference, so the error plot has points.
                    app.settings.preview.target_spp = 64;
                    app.settings.preview.reference_spp = 256;
                    app.push(Command::RenderReference);
                }
                Panel::Convergence => {
                    app.settings.converge.budget_seconds = 0.5;
                    app.settings.converge.reference_spp = 64;
                    app.push(Command::RunConvergence);
                }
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
        self.load_job.is_some()
            || self.pdf_job.is_some()
            || self.sample_job.is_some()
            || self.dialog_job.is_some()
            || self.cache.busy()
            || self.bake_job.is_some()
            || self.export_job.is_some()
            || self.lut_job.is_some()
            || self.reference_job.is_some()
            || self.converge_job.is_some()
            || self.csv_job.is_some()
            || (self.settings.panel == Panel::Preview && self.preview.as_ref().is_some_and(|p| p.busy()))
    }

    /// Whether commands are queued for the next frame.
    pub fn has_pending(&self) -> bool {
        !self.pending.is_empty()
    }

    /// Running jobs as (label, fraction, stage).
    pub fn job_status(&self) -> Vec<(String, f64, String)> {
        self.progress_jobs().into_iter().map(|(label, p)| (label.to_string(), p.fraction(), p.stage())).collect()
    }

    /// The running jobs that report progress and can be cancelled: label and progress.
    fn progress_jobs(&self) -> Vec<(&str, &jobs::JobProgress)> {
        fn entry<T>(j: &Option<Job<T>>) -> Option<(&str, &jobs::JobProgress)> {
            j.as_ref().map(|j| (j.label.as_str(), &*j.progress))
        }
        [entry(&self.load_job), entry(&self.pdf_job), entry(&self.sample_job), entry(&self.bake_job), entry(&self.lut_job), entry(&self.converge_job)].into_iter().flatten().collect()
    }

    /// The loaded map as an equirect image for the tracers.
    pub fn trace_env(&mut self) -> Option<Arc<HdrImage>> {
        let map = self.map.as_ref()?;
        if let Some((id, env)) = &self.trace_env {
            if *id == map.id {
                return Some(env.clone());
            }
        }
        // Other layouts trace through the viewer's equirect preview of the map.
        let env = if map.layout == Layout::Equirect { map.image.clone() } else { Arc::new(map.preview.image.clone()) };
        self.trace_env = Some((map.id, env.clone()));
        Some(env)
    }

    /// Apply queued commands and collect finished jobs.
    pub fn process(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        for c in pending {
            self.apply(c);
        }
        if let Some(r) = take_finished(&mut self.load_job) {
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
                    self.bake = None;
                    self.convergence = None;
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
        if let Some(r) = take_finished(&mut self.dialog_job) {
            match r {
                Ok(Some(p)) => self.push(Command::Open(p)),
                Ok(None) => {}
                Err(e) => self.toast("file dialog unavailable (drop a file on the window instead)", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.pdf_job) {
            match r {
                Ok(p) if self.map.as_ref().is_some_and(|m| m.id == p.map_id) => self.pdf = Some(p),
                Ok(_) => {}
                Err(e) => self.toast("pdf not built", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.sample_job) {
            match r {
                Ok(s) if self.map.as_ref().is_some_and(|m| m.id == s.map_id) => self.samples = Some(s),
                Ok(_) => {}
                Err(e) => self.toast("samples not drawn", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.bake_job) {
            match r {
                Ok(b) if self.map.as_ref().is_some_and(|m| m.id == b.map_id) => {
                    // Show the first level that was baked.
                    let first = b.baked.mips.iter().position(Option::is_some);
                    self.mip_product = match first {
                        Some(m) => mips::MipProduct::Specular(m),
                        None if b.baked.irradiance.is_some() => mips::MipProduct::Irradiance,
                        None => mips::MipProduct::Specular(0),
                    };
                    self.bake = Some(Arc::new(b));
                }
                Ok(_) => {}
                Err(e) => self.toast("bake failed", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.export_job) {
            match r {
                Ok(Some((dir, files))) => {
                    self.toast(format!("exported {} files to {}", files.len(), dir.display()), None, false);
                    self.exported = Some((dir, files));
                }
                Ok(None) => {}
                Err(e) => self.toast("export failed", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.lut_job) {
            match r {
                Ok(l) => self.lut = Some(l),
                Err(e) => self.toast("LUT not baked", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.reference_job) {
            match r {
                Ok(Some((img, source))) => {
                    if let Some(p) = &self.preview {
                        p.load_reference(img, source);
                    }
                }
                Ok(None) => {}
                Err(e) => self.toast("reference not loaded", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.converge_job) {
            match r {
                Ok(c) if self.map.as_ref().is_some_and(|m| m.id == c.map_id) => self.convergence = Some(Arc::new(c)),
                Ok(_) => {}
                Err(e) => self.toast("convergence study failed", Some(e), true),
            }
        }
        if let Some(r) = take_finished(&mut self.csv_job) {
            match r {
                Ok(Some(p)) => {
                    self.toast(format!("wrote {}", p.display()), None, false);
                    self.csv_written = Some(p);
                }
                Ok(None) => {}
                Err(e) => self.toast("CSV not written", Some(e), true),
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
                if p == Panel::Mips && self.bake.is_none() && self.bake_job.is_none() {
                    self.apply(Command::Bake);
                }
                if p == Panel::Lut && self.lut.is_none() && self.lut_job.is_none() {
                    self.apply(Command::SetLutSettings(self.settings.lut.clone()));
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
                    let look = self.settings.look;
                    self.sample_job = Some(Job::spawn(format!("samples: {strategy}"), self.repaint_fn(), move |pr| draw_samples(&map, strategy, n, seed, look, pr)));
                } else if self.load_job.is_some() {
                    self.pending.push(Command::DrawSamples { strategy, log2_n, seed });
                }
            }
            Command::CancelJobs => {
                for (_, p) in self.progress_jobs() {
                    p.cancel();
                }
                if let Some(p) = &self.preview {
                    p.cancel();
                }
            }
            Command::SetBakeSettings(b) => self.settings.bake = b,
            Command::Bake => {
                if let Some(map) = self.map.clone() {
                    let options = self.settings.bake.options();
                    let scene = match self.settings.bake.plan_for {
                        mips::PlanFor::Everything => None,
                        mips::PlanFor::CurrentScene => Some((self.settings.preview.scene.clone(), crate::bake::plan::SceneNeeds::from_scene(&live::current_scene(self)))),
                    };
                    self.bake_job = Some(Job::spawn("bake", self.repaint_fn(), move |pr| mips::run_bake(&map, options, scene, pr)));
                } else if self.load_job.is_some() {
                    self.pending.push(Command::Bake);
                }
            }
            Command::ExportBake(dir) => {
                if let (Some(b), None) = (self.bake.clone(), &self.export_job) {
                    self.export_job = Some(Job::spawn("export", self.repaint_fn(), move |_| {
                        let dir = match dir {
                            Some(d) => d,
                            None => match rfd::FileDialog::new().set_title("Export the bake into a folder").pick_folder() {
                                Some(d) => d,
                                None => return Ok(None),
                            },
                        };
                        mips::run_export(&b, &dir).map(|files| Some((dir, files)))
                    }));
                }
            }
            Command::ShowMip(p, l) => {
                self.mip_product = p;
                self.settings.mip_layout = l;
            }
            Command::SetLutSettings(l) => {
                let rebake = self.lut.as_ref().is_none_or(|r| (r.lut.masking, r.lut.size, r.lut.samples) != l.bake_params());
                self.settings.lut = l.clone();
                if rebake {
                    self.lut_job = Some(Job::spawn(format!("LUT: {:?}", l.masking), self.repaint_fn(), move |pr| lut::run_lut(&l, pr)));
                }
            }
            Command::SetPreviewSettings(p) => {
                if p.scene != self.settings.preview.scene {
                    if let Some(scene) = crate::scene::Scene::builtin(&p.scene) {
                        self.orbit = preview::Orbit::from_scene(&scene);
                        self.edited_scene = scene;
                    }
                }
                self.settings.preview = p;
            }
            Command::SetPreviewScene(s) => self.edited_scene = *s,
            Command::SetOrbit(o) => self.orbit = o,
            Command::RenderReference => {
                if self.map.is_none() {
                    self.pending.push(Command::RenderReference);
                    return;
                }
                self.sync_preview(true);
                if let Some(p) = &self.preview {
                    p.render_reference(self.settings.preview.reference_spp);
                }
            }
            Command::LoadReference(path) => {
                if self.reference_job.is_none() {
                    self.reference_job = Some(Job::spawn("reference", self.repaint_fn(), move |_| {
                        let path = match path {
                            Some(p) => p,
                            None => match rfd::FileDialog::new().add_filter("HDR images", &["exr", "hdr"]).pick_file() {
                                Some(p) => p,
                                None => return Ok(None),
                            },
                        };
                        let loaded = crate::io::load(&path, &limits()).map_err(|e| e.to_string())?;
                        Ok(Some((loaded.image, path.display().to_string())))
                    }));
                }
            }
            Command::ClearReference => {
                if let Some(p) = &self.preview {
                    p.clear_reference();
                }
            }
            Command::RunAllStrategies => {
                self.sync_preview(true);
                if let Some(p) = &self.preview {
                    p.run_all(self.settings.preview.sweep_seconds, self.settings.preview.reference_spp);
                }
            }
            Command::CancelPreviewWork => {
                if let Some(p) = &self.preview {
                    p.cancel();
                }
            }
            Command::SetConvergeSettings(c) => self.settings.converge = c,
            Command::RunConvergence => {
                if let (Some(env), Some(id)) = (self.trace_env(), self.map.as_ref().map(|m| m.id)) {
                    let scene = live::current_scene(self);
                    let name = self.settings.preview.scene.clone();
                    let settings = self.settings.converge.clone();
                    self.converge_job = Some(Job::spawn(format!("converge: {name}"), self.repaint_fn(), move |pr| convergence::run_converge(&scene, name, id, &env, &settings, pr)));
                } else if self.load_job.is_some() {
                    self.pending.push(Command::RunConvergence);
                }
            }
            Command::ExportCsv(path) => {
                if let (Some(c), None) = (self.convergence.clone(), &self.csv_job) {
                    self.csv_job = Some(Job::spawn("csv", self.repaint_fn(), move |_| {
                        let path = match path {
                            Some(p) => p,
                            None => match rfd::FileDialog::new().add_filter("CSV", &["csv"]).set_file_name("convergence.csv").save_file() {
                                Some(p) => p,
                                None => return Ok(None),
                            },
                        };
                        convergence::write_csv(&c.report, &path).map(Some)
                    }));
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
        self.sync_preview(self.settings.panel == Panel::Preview);
        panels::draw(self, ui);
        if self.busy() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        }
        self.screenshot_step(ui.ctx());
        self.last_frame_ms = t0.elapsed().as_secs_f32() * 1000.0;
    }

    /// Start the preview worker when first needed, hand it the current request while the
    /// Preview panel is shown, and hold it otherwise.
    fn sync_preview(&mut self, shown: bool) {
        if !shown {
            if let Some(p) = &self.preview {
                p.pause(true);
            }
            return;
        }
        let Some(env) = self.trace_env() else { return };
        let id = self.map.as_ref().map_or(0, |m| m.id);
        if self.preview.is_none() {
            let disabled = self.no_gpu.then(|| "the GPU is turned off (--no-gpu)".to_string());
            self.preview = Some(preview::Preview::start(self.repaint_fn(), disabled));
        }
        let request = live::request(self);
        if let Some(p) = &mut self.preview {
            p.pause(false);
            p.request(&request, id, &env);
        }
    }

    /// Screenshot mode: once nothing is running (and the panel's content exists), let a few
    /// frames settle, grab the window, write the PNG, close.
    fn screenshot_step(&mut self, ctx: &egui::Context) {
        if self.screenshot.is_none() {
            return;
        }
        let ready = self.map.is_some()
            && !self.busy()
            && self.pending.is_empty()
            && match self.settings.panel {
                Panel::Pdf => self.pdf.is_some(),
                Panel::Samples => self.samples.is_some(),
                Panel::Viewer => true,
                Panel::Mips => self.bake.is_some(),
                Panel::Lut => self.lut.is_some(),
                Panel::Preview => self.preview.as_ref().is_some_and(|p| p.status.lock().is_ok_and(|s| s.done && s.activity.is_none() && s.reference.is_some())),
                Panel::Convergence => self.convergence.is_some(),
            };
        let Some(shot) = &mut self.screenshot else { return };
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
            shot.frame_cpu_ms.extend(self.last_frame_cpu_ms);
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
            let mut cpu = shot.frame_cpu_ms.clone();
            cpu.sort_by(|a, b| a.total_cmp(b));
            if !cpu.is_empty() {
                eprintln!("envscope: whole-frame CPU time (eframe: UI, tessellation, paint submission): median {:.2} ms, max {:.2} ms", cpu[cpu.len() / 2], cpu[cpu.len() - 1]);
            }
            if let Some(p) = &self.preview {
                if let Ok(s) = p.status.lock() {
                    eprintln!("envscope: preview {} spp, {:.2} M samples/s over {:.2} s of compute on {}", s.spp, s.samples_per_second / 1e6, s.compute_seconds, s.device);
                }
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
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.last_frame_cpu_ms = frame.info().cpu_usage.map(|s| s * 1000.0);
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
