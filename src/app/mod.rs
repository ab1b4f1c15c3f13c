//! The desktop explorer (eframe + egui on wgpu) over [`crate::model`]: open a map, look at it,
//! see its sampling pdf, draw samples with a chi-square check, bake and browse the split-sum
//! products, watch the wgpu path tracer beside split-sum and measure error against time.
//!
//! Layout (as rerun's viewer and egui's demo app):
//! - [`EnvscopeApp`] is the shell: the state every panel shares ([`Shared`]: the loaded map,
//!   the look, the preview scene, notifications, the job registry), the seven panels
//!   ([`panels::Panels`]: one struct per tab implementing [`Panel`], walked from one list by
//!   the tab bar, the screenshot mode and the tests) and the map-loading jobs.
//! - Settings and results change only through a [`Command`], applied in [`command`] at the
//!   start of the next frame; what a frame derives from the pointer (the probe, hover
//!   readouts) and texture caches are written by the panel that draws them.
//! - Long work runs as named background jobs ([`crate::model::jobs`]) with progress and
//!   Cancel; the UI thread never waits. A file that fails to load becomes a notification and
//!   the current map stays.
//! - `shell` draws the menu, tab bar, job bars, status bar and notifications; [`widgets`]
//!   holds the widgets several panels use.

pub mod command;
pub mod dialog;
pub mod panel;
pub mod panels;
mod screenshot;
mod shell;
pub mod shortcuts;
pub mod widgets;

pub use command::Command;
pub use panel::{Panel, PanelId};

use crate::image::HdrImage;
use crate::model::bake::{BakeSettings, MipLayout};
use crate::model::converge::ConvergeSettings;
use crate::model::display::{Look, Probe};
use crate::model::jobs::{take_finished, Job, JobError, Jobs};
use crate::model::lut::LutSettings;
use crate::model::map::{load_map, MapData};
use crate::model::preview::ScenePick;
use crate::model::samples::SampleSettings;
use eframe::egui;
use panels::{Panels, PdfSettings, PreviewSettings, ViewerSettings};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// How the app was started.
#[derive(Clone, Debug)]
pub struct AppOptions {
    pub file: Option<PathBuf>,
    /// Save a PNG of the window once background work is done, then exit.
    pub screenshot: Option<PathBuf>,
    pub panel: Option<PanelId>,
    pub size: (u32, u32),
    /// Keep the live preview off the GPU (it runs the CPU tracer and says so).
    pub no_gpu: bool,
    /// A CSV of another renderer's samples to check in the Samples panel.
    pub samples: Option<PathBuf>,
    /// Another baker's cube to grade beside the bake in the Mips panel.
    pub bake: Option<PathBuf>,
    /// An image to compare the map with (B) in the Viewer.
    pub compare: Option<PathBuf>,
}

impl Default for AppOptions {
    fn default() -> Self {
        AppOptions {
            file: None,
            screenshot: None,
            panel: None,
            size: (1280, 800),
            no_gpu: false,
            samples: None,
            bake: None,
            compare: None,
        }
    }
}

/// What persists between runs (eframe storage): the shell's and every panel's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub recent: Vec<PathBuf>,
    pub look: Look,
    pub panel: PanelId,
    /// The built-in scene of the Preview (and of Mips' scene plan and Convergence).
    pub scene: String,
    /// The side panel is shown (it can be hidden to give the view the whole window).
    pub controls_shown: bool,
    /// The zoom factor to return to: the app was closed in presentation mode, whose larger zoom
    /// egui keeps with the window's state.
    pub zoom_before_presentation: Option<f32>,
    pub viewer: ViewerSettings,
    pub pdf: PdfSettings,
    pub samples: SampleSettings,
    pub bake: BakeSettings,
    pub mip_layout: MipLayout,
    pub lut: LutSettings,
    pub preview: PreviewSettings,
    pub converge: ConvergeSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            recent: Vec::new(),
            look: Look::default(),
            panel: PanelId::Viewer,
            scene: "balls".into(),
            controls_shown: true,
            zoom_before_presentation: None,
            viewer: Default::default(),
            pdf: Default::default(),
            samples: Default::default(),
            bake: Default::default(),
            mip_layout: MipLayout::Cross,
            lut: Default::default(),
            preview: Default::default(),
            converge: Default::default(),
        }
    }
}

/// A notification.
#[derive(Clone, Debug)]
pub struct Toast {
    pub text: String,
    pub detail: Option<String>,
    pub error: bool,
    pub created: Instant,
}

/// Seconds a notification that is not an error stays.
const TOAST_SECONDS: f32 = 6.0;

/// What every panel reads: the loaded map, the look, the preview scene, notifications, the
/// job registry, and the queue of commands for the next frame.
pub struct Shared {
    pub map: Option<Arc<MapData>>,
    pub look: Look,
    pub scene: ScenePick,
    pub recent: Vec<PathBuf>,
    pub toasts: Vec<Toast>,
    /// What the pixel probe reads under the cursor (the status bar shows it); set through
    /// [`Shared::set_probe`] by the panel under the cursor, cleared when none reads the map.
    pub probe: Option<Probe>,
    probe_seen: bool,
    pub jobs: Jobs,
    /// The file dialogs (the desktop's, or envscope's own where it has none).
    pub dialogs: dialog::Dialogs,
    /// Bake products one panel made that another uses instead of baking them again.
    pub bakes: crate::model::bake::BakeCache,
    /// Hide run-to-run varying text (timings, load toasts) so snapshots are reproducible.
    pub stable_for_snapshots: bool,
    /// The preview stays on the CPU tracer.
    pub no_gpu: bool,
    pending: Vec<Command>,
    repaint: Option<egui::Context>,
    /// The loaded map as an equirect image for the tracers, for the map it was made of.
    trace_env: Option<(u64, Arc<HdrImage>)>,
}

impl Shared {
    /// Queue a command (applied at the start of the next frame, in order).
    pub fn push(&mut self, c: Command) {
        self.pending.push(c);
    }

    pub fn toast(&mut self, text: impl Into<String>, detail: Option<String>, error: bool) {
        self.toasts.push(Toast { text: text.into(), detail, error, created: Instant::now() });
    }

    /// A job ended without a result: cancelled (said quietly) or failed (an error that stays).
    pub fn job_ended(&mut self, what: &str, e: JobError) {
        match e {
            JobError::Cancelled => self.toast(format!("{what}: cancelled"), None, false),
            JobError::Failed(why) => self.toast(what.to_string(), Some(why), true),
        }
    }

    /// A function that wakes the UI (for workers outside the registry).
    pub fn repaint_fn(&self) -> impl Fn() + Send + Sync + 'static {
        let ctx = self.repaint.clone();
        move || {
            if let Some(c) = &ctx {
                c.request_repaint();
            }
        }
    }

    /// What the cursor is over this frame (None: nothing that reads the map).
    pub fn set_probe(&mut self, probe: Option<Probe>) {
        self.probe_seen |= probe.is_some();
        if probe.is_some() {
            self.probe = probe;
        }
    }

    /// The id of the loaded map (0: none).
    pub fn map_id(&self) -> u64 {
        self.map.as_ref().map_or(0, |m| m.id)
    }

    /// The loaded map as an equirect image for the tracers (made once per map).
    pub fn trace_env(&mut self) -> Option<Arc<HdrImage>> {
        let map = self.map.as_ref()?;
        if let Some((id, env)) = &self.trace_env {
            if *id == map.id {
                return Some(env.clone());
            }
        }
        let env = map.equirect();
        self.trace_env = Some((map.id, env.clone()));
        Some(env)
    }
}

/// The app.
pub struct EnvscopeApp {
    pub shared: Shared,
    pub panels: Panels,
    /// The panel on screen.
    pub shown: PanelId,
    /// Presentation mode (F11): full screen, no side panel, larger labels.
    pub presentation: bool,
    /// The keyboard-shortcut overlay (H, ?).
    pub help: bool,
    /// The side panel is shown.
    pub controls_shown: bool,
    /// The zoom factor before presentation mode enlarged everything.
    zoom_before_presentation: Option<f32>,
    /// A zoom factor to set on the first frame (the last run ended in presentation mode).
    zoom_to_restore: Option<f32>,
    pub last_frame_ms: f32,
    /// eframe's CPU time of the previous whole frame (UI, tessellation, paint submission).
    pub last_frame_cpu_ms: Option<f32>,
    /// Exit status for screenshot mode: set when the PNG is written or writing failed.
    pub screenshot_result: Arc<Mutex<Option<Result<PathBuf, AppError>>>>,
    next_map_id: u64,
    load_job: Option<Job<MapData>>,
    screenshot: Option<screenshot::Screenshot>,
    /// How often frames are drawn while work runs in the background (progress bars move).
    busy_repaint: std::time::Duration,
    /// The window is cleared to the panel fill (eframe: [`eframe::App::clear_color`]), so the
    /// side, top, bottom and central panels draw no background of their own: on a software
    /// renderer (lavapipe) each full-window layer costs tens of milliseconds of CPU a frame
    /// (measured at 1100x700: 0.9 -> 0.5 s of rasterizer time over a screenshot run). Off where
    /// something else renders the UI (egui_kittest), which clears to its own colour.
    pub(crate) panels_over_clear: bool,
}

/// Frame interval while background work runs: 20 frames a second on a GPU. A software
/// renderer (lavapipe) spends tens of milliseconds of CPU on each frame of a big window, on the
/// cores the work runs on, so there progress is drawn 4 times a second.
const BUSY_REPAINT_GPU: std::time::Duration = std::time::Duration::from_millis(50);
const BUSY_REPAINT_SOFTWARE: std::time::Duration = std::time::Duration::from_millis(250);

/// How much larger presentation mode draws labels and controls (readable from the back of a
/// room on a 1080p projector).
pub const PRESENTATION_ZOOM: f32 = 1.5;

impl EnvscopeApp {
    /// A new app; starts loading `opts.file` (or the embedded default map).
    pub fn new(settings: Settings, opts: &AppOptions, ctx: Option<egui::Context>) -> EnvscopeApp {
        let context: Arc<std::sync::OnceLock<egui::Context>> = Default::default();
        if let Some(c) = &ctx {
            let _ = context.set(c.clone());
        }
        EnvscopeApp::with_jobs(settings, opts, ctx, jobs_waking(context), None)
    }

    /// Start loading `path` (None: the embedded default map) as map `id`.
    fn spawn_load(jobs: &mut Jobs, path: Option<PathBuf>, id: u64) -> Job<MapData> {
        let label = match &path {
            Some(p) => {
                format!("loading {}", p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default())
            }
            None => "loading the default map".to_string(),
        };
        let limits = crate::io::Limits::default();
        jobs.spawn(label, move |pr| load_map(path.as_deref(), id, &limits, pr))
    }

    /// A new app over a job registry that may already be loading the first map (`first_load`,
    /// map id 1, started before the window opened); without it, starts loading `opts.file`.
    fn with_jobs(
        settings: Settings,
        opts: &AppOptions,
        ctx: Option<egui::Context>,
        jobs: Jobs,
        first_load: Option<Job<MapData>>,
    ) -> EnvscopeApp {
        let shared = Shared {
            map: None,
            look: settings.look,
            scene: ScenePick::builtin(&settings.scene),
            recent: settings.recent.clone(),
            toasts: Vec::new(),
            probe: None,
            probe_seen: false,
            jobs,
            dialogs: Default::default(),
            bakes: Default::default(),
            stable_for_snapshots: false,
            no_gpu: opts.no_gpu,
            pending: Vec::new(),
            repaint: ctx,
            trace_env: None,
        };
        let mut app = EnvscopeApp {
            shared,
            panels: Panels::new(&settings),
            shown: opts.panel.unwrap_or(if opts.samples.is_some() {
                PanelId::Samples
            } else if opts.bake.is_some() {
                PanelId::Mips
            } else if opts.compare.is_some() {
                PanelId::Viewer
            } else {
                settings.panel
            }),
            presentation: false,
            help: false,
            controls_shown: settings.controls_shown,
            zoom_before_presentation: None,
            zoom_to_restore: settings.zoom_before_presentation,
            last_frame_ms: 0.0,
            last_frame_cpu_ms: None,
            screenshot_result: Default::default(),
            next_map_id: 1,
            load_job: None,
            screenshot: opts.screenshot.clone().map(screenshot::Screenshot::new),
            busy_repaint: BUSY_REPAINT_GPU,
            panels_over_clear: false,
        };
        match first_load {
            Some(job) => {
                app.load_job = Some(job);
                app.next_map_id = 2;
            }
            None => app.shared.push(match &opts.file {
                Some(f) => Command::Open(f.clone()),
                None => Command::OpenDefault,
            }),
        }
        if let Some(csv) = &opts.samples {
            app.shared.push(Command::LoadSamples(Some(csv.clone())));
        }
        if let Some(cube) = &opts.bake {
            app.shared.push(Command::OpenBake(Some(cube.clone())));
        }
        if let Some(b) = &opts.compare {
            app.shared.push(Command::OpenCompare(Some(b.clone())));
        }
        if app.screenshot.is_some() && !(opts.samples.is_some() && app.shown == PanelId::Samples) {
            // The screenshot shows the panel's content, not an empty panel.
            let shown = app.shown;
            app.panels.get_mut(shown).screenshot_setup(&mut app.shared);
        }
        app
    }

    /// Everything that persists, gathered from the shell and the panels.
    pub fn settings(&self) -> Settings {
        let mut s = Settings {
            recent: self.shared.recent.clone(),
            look: self.shared.look,
            panel: self.shown,
            scene: self.shared.scene.name.clone(),
            controls_shown: self.controls_shown,
            zoom_before_presentation: self.zoom_before_presentation,
            ..Default::default()
        };
        self.panels.save(&mut s);
        s
    }

    /// Queue a command (applied at the start of the next frame, in order).
    pub fn push(&mut self, c: Command) {
        self.shared.push(c);
    }

    /// Whether any background work is running: a job, or the shown panel's own worker.
    pub fn busy(&self) -> bool {
        self.shared.jobs.busy() || self.panels.all().iter().any(|p| p.busy(p.id() == self.shown))
    }

    /// Whether commands are queued for the next frame.
    pub fn has_pending(&self) -> bool {
        !self.shared.pending.is_empty()
    }

    /// Whether a map is being loaded.
    pub fn loading(&self) -> bool {
        self.load_job.is_some()
    }

    /// Start loading `path` (None: the embedded default map).
    fn open(&mut self, path: Option<PathBuf>) {
        let id = self.next_map_id;
        self.next_map_id += 1;
        self.load_job = Some(EnvscopeApp::spawn_load(&mut self.shared.jobs, path, id));
    }

    /// Presentation mode on or off: the window goes full screen and everything is drawn
    /// [`PRESENTATION_ZOOM`] times larger (the zoom before it comes back after).
    fn set_presentation(&mut self, on: bool) {
        if on == self.presentation {
            return;
        }
        self.presentation = on;
        if on {
            self.shared.toast("presentation mode: F11 or Esc leaves it", None, false);
        }
        if let Some(ctx) = &self.shared.repaint {
            ctx.send_viewport_cmd(egui::ViewportCommand::Fullscreen(on));
            if on {
                let before = ctx.zoom_factor();
                self.zoom_before_presentation = Some(before);
                ctx.set_zoom_factor(before * PRESENTATION_ZOOM);
            } else {
                ctx.set_zoom_factor(self.zoom_before_presentation.take().unwrap_or(1.0));
            }
        }
    }

    /// Apply queued commands and collect finished work.
    pub fn process(&mut self) {
        for c in std::mem::take(&mut self.shared.pending) {
            command::apply(self, c);
        }
        if let Some(r) = take_finished(&mut self.load_job) {
            self.map_loaded(r);
        }
        let (answer, missing) = self.shared.dialogs.poll();
        if let Some(c) = answer {
            self.shared.push(c);
        }
        if let Some(why) = missing {
            self.shared.toast("no desktop file dialog: envscope's own opens instead", Some(why), false);
        }
        let shown = self.shown;
        for p in self.panels.all_mut() {
            let is_shown = p.id() == shown;
            p.poll(is_shown, &mut self.shared);
        }
        self.shared.toasts.retain(|t| t.error || t.created.elapsed().as_secs_f32() < TOAST_SECONDS);
    }

    fn map_loaded(&mut self, r: Result<MapData, JobError>) {
        match r {
            Ok(map) => {
                if let Some(p) = &map.path {
                    self.shared.recent.retain(|r| r != p);
                    self.shared.recent.insert(0, p.clone());
                    self.shared.recent.truncate(10);
                }
                if !self.shared.stable_for_snapshots {
                    // A texture read leniently says what was wrong with it.
                    let warnings = map.texture.as_ref().map(|t| t.warnings.join("; ")).filter(|w| !w.is_empty());
                    let detail = warnings.map(|w| format!("read leniently: {w}"));
                    self.shared.toast(format!("loaded {} in {:.2} s", map.name, map.load_seconds), detail, false);
                }
                self.shared.map = Some(Arc::new(map));
                self.shared.bakes.map_changed();
                for p in self.panels.all_mut() {
                    p.map_loaded(&mut self.shared);
                }
                let shown = self.shown;
                self.panels.get_mut(shown).needs(&mut self.shared);
            }
            Err(JobError::Cancelled) => {
                self.shared.toast("loading cancelled; the current map stays loaded", None, false)
            }
            Err(e) if self.screenshot.is_some() => {
                // A screenshot of the file asked for: without it there is nothing to show.
                if let Some(shot) = &mut self.screenshot {
                    shot.failed = Some(format!("could not open the file: {e}"));
                }
            }
            Err(e) if self.shared.map.is_none() => {
                // Nothing loaded yet (a bad file on the command line): show the default map.
                self.shared.toast("could not open the file; showing the default map", Some(e.to_string()), true);
                self.shared.push(Command::OpenDefault);
            }
            Err(e) => {
                self.shared.toast("could not open the file; the current map stays loaded", Some(e.to_string()), true)
            }
        }
    }

    /// One frame: apply commands, collect jobs, draw the shell and the shown panel.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let t0 = Instant::now();
        if self.shared.repaint.is_none() {
            self.shared.repaint = Some(ui.ctx().clone());
        }
        if let Some(z) = self.zoom_to_restore.take() {
            ui.ctx().set_zoom_factor(z);
        }
        // Files dropped on the window: a CSV is samples to check, a cube texture dropped on the
        // Mips panel another baker's bake to grade, anything else a map (with Shift held: B,
        // the image to compare the map with).
        let dropped: Vec<PathBuf> = ui.ctx().input(|i| {
            i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
            if ext == "csv" {
                self.shared.push(Command::ShowPanel(PanelId::Samples));
                self.shared.push(Command::LoadSamples(Some(p)));
            } else if (ext == "ktx2" || ext == "dds") && self.shown == PanelId::Mips {
                self.shared.push(Command::OpenBake(Some(p)));
            } else if ui.ctx().input(|i| i.modifiers.shift) {
                self.shared.push(Command::ShowPanel(PanelId::Viewer));
                self.shared.push(Command::OpenCompare(Some(p)));
            } else {
                self.shared.push(Command::Open(p));
            }
        }
        shortcuts::handle(self, ui.ctx());
        self.process();
        shell::draw(self, ui);
        if self.busy() {
            ui.ctx().request_repaint_after(self.busy_repaint);
        }
        screenshot::step(self, ui.ctx());
        self.last_frame_ms = t0.elapsed().as_secs_f32() * 1000.0;
    }
}

const SETTINGS_KEY: &str = "envscope-settings";

impl eframe::App for EnvscopeApp {
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        // What the panels would have painted (see `panels_over_clear`).
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.last_frame_cpu_ms = frame.info().cpu_usage.map(|s| s * 1000.0);
        EnvscopeApp::ui(self, ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_none() {
            eframe::set_value(storage, SETTINGS_KEY, &self.settings());
        }
    }
}

/// A job registry whose finished jobs wake the UI through `context` once it holds one.
fn jobs_waking(context: Arc<std::sync::OnceLock<egui::Context>>) -> Jobs {
    Jobs::new(move || {
        if let Some(c) = context.get() {
            c.request_repaint();
        }
    })
}

/// Open the app window and run until it closes.
pub fn run(opts: AppOptions) -> Result<(), AppError> {
    // eframe restores the last window size from its storage even without `persist_window`; a
    // screenshot reads no storage, so that it has the size asked for.
    let screenshot_storage = match &opts.screenshot {
        Some(_) => Some(tempfile::tempdir().map_err(|e| AppError::Window(format!("a temporary folder: {e}")))?),
        None => None,
    };
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([opts.size.0 as f32, opts.size.1 as f32])
            .with_title("envscope")
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        persist_window: opts.screenshot.is_none(),
        persistence_path: screenshot_storage.as_ref().map(|d| d.path().join("app.ron")),
        ..Default::default()
    };
    let result: Arc<Mutex<Option<Result<PathBuf, AppError>>>> = Default::default();
    let result_for_app = result.clone();
    let screenshot = opts.screenshot.is_some();
    // The first map decodes while the window and the GPU device are created (each takes a
    // good part of a second on a big map); its job wakes the UI through the context once
    // there is one.
    let context: Arc<std::sync::OnceLock<egui::Context>> = Default::default();
    let mut jobs = jobs_waking(context.clone());
    let first_load = EnvscopeApp::spawn_load(&mut jobs, opts.file.clone(), 1);
    eframe::run_native(
        "envscope",
        native,
        Box::new(move |cc| {
            let settings = if screenshot {
                Settings::default()
            } else {
                cc.storage.and_then(|s| eframe::get_value(s, SETTINGS_KEY)).unwrap_or_default()
            };
            let _ = context.set(cc.egui_ctx.clone());
            let mut app = EnvscopeApp::with_jobs(settings, &opts, Some(cc.egui_ctx.clone()), jobs, Some(first_load));
            app.screenshot_result = result_for_app;
            app.panels_over_clear = true;
            let software = cc
                .wgpu_render_state
                .as_ref()
                .is_some_and(|r| r.adapter.get_info().device_type == eframe::wgpu::DeviceType::Cpu);
            if software {
                app.busy_repaint = BUSY_REPAINT_SOFTWARE;
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| AppError::Window(e.to_string()))?;
    if screenshot {
        match result.lock().ok().and_then(|mut r| r.take()) {
            Some(Ok(_)) => Ok(()),
            Some(Err(e)) => Err(e),
            None => Err(AppError::Screenshot("the window closed before the screenshot was taken".into())),
        }
    } else {
        Ok(())
    }
}

/// Why the app could not run (or its screenshot could not be taken).
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error("could not open the window: {0}")]
    Window(String),
    #[error("screenshot: {0}")]
    Screenshot(String),
}
