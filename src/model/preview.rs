//! The live preview: a worker thread that owns a path tracer (the wgpu tracer, or the CPU
//! tracer when no adapter works), accumulates samples of the current view and publishes
//! tone-mapped images of the path-traced render, the split-sum render of the same view and
//! their false-colour difference, with spp, samples/s and the error against a reference.
//! The UI only sends [`PreviewRequest`]s and uploads what is published, so a slow device never
//! stalls a frame.
//!
//! Time on the error curves is the worker's compute time since the accumulation started
//! (dispatch to device completion); the read-back and tone mapping for display are left out so
//! that curves of different strategies compare at equal work. The split-sum products are baked
//! once per map with every product (materials can be edited live, so no level can be left
//! out), without the brute-force error pass (the Mips panel measures that).

use super::display::{to_rgba8, Look};
use crate::bake::run::{bake, BakeOptions};
#[cfg(feature = "gpu")]
use crate::gpu::tracer::GpuTracer;
#[cfg(feature = "gpu")]
use crate::gpu::Context;
use crate::image::HdrImage;
use crate::mapping::Layout;
use crate::progress::{Progress, Silent};
use crate::scene::Scene;
use crate::trace::compare;
use crate::trace::converge::{mix_seed, ReferenceInfo};
use crate::trace::render::{LightStrategy, PlanNote, TraceOptions, Tracer};
use crate::trace::split_sum::SplitSum;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where the preview traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Device {
    Gpu,
    Cpu,
}

impl Device {
    pub fn name(self) -> &'static str {
        match self {
            Device::Gpu => "GPU (wgpu)",
            Device::Cpu => "CPU tracer",
        }
    }
}

/// What the split-sum error image shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitErrorMetric {
    /// Per-pixel relMSE, inferno on log10 ([`compare::HEATMAP_LOG10_RANGE`]).
    #[default]
    RelMse,
    /// The HDR-FLIP error map (magma, 0..1; [`crate::trace::flip`]).
    Flip,
}

impl SplitErrorMetric {
    pub fn name(self) -> &'static str {
        match self {
            SplitErrorMetric::RelMse => "relMSE",
            SplitErrorMetric::Flip => "FLIP",
        }
    }
}

/// What the preview should show.
#[derive(Clone, Debug, PartialEq)]
pub struct PreviewRequest {
    pub scene: Scene,
    pub strategy: LightStrategy,
    pub device: Device,
    /// Accumulation stops here (the worker then idles).
    pub target_spp: u32,
    pub seed: u64,
    pub look: Look,
    pub error_metric: SplitErrorMetric,
}

/// Tone-mapped RGBA8 images of one published state.
pub struct PreviewImages {
    pub width: usize,
    pub height: usize,
    pub trace: Vec<u8>,
    pub split: Vec<u8>,
    /// Split-sum's error against the path-traced image or the reference, as the request's
    /// [`SplitErrorMetric`] draws it.
    pub diff: Vec<u8>,
}

/// One relMSE-against-time curve.
#[derive(Clone, Debug)]
pub struct Curve {
    pub label: String,
    pub strategy: LightStrategy,
    /// `(compute seconds, relMSE)`.
    pub points: Vec<(f64, f64)>,
}

/// The worker's latest state, read by the UI.
#[derive(Default)]
pub struct PreviewStatus {
    /// Bumped whenever `images` changes.
    pub version: u64,
    /// The split-sum products of the map are asked for or baking (the split-sum and difference
    /// images follow the path-traced one).
    pub baking_products: bool,
    pub images: Option<Arc<PreviewImages>>,
    pub spp: u32,
    pub compute_seconds: f64,
    pub samples_per_second: f64,
    /// What traces: the adapter, or the CPU tracer.
    pub device: String,
    /// Why the requested device is not the one in use.
    pub notice: Option<String>,
    pub notes: Vec<PlanNote>,
    /// relMSE of the split-sum image against the reference when one exists, else against the
    /// current path-traced image (`split_against` says which).
    pub split_relmse: Option<f64>,
    /// HDR-FLIP mean of the same comparison (computed only while the error image shows FLIP).
    pub split_flip: Option<f64>,
    pub split_against: &'static str,
    pub split_note: String,
    /// Seconds the split-sum bake took.
    pub split_seconds: f64,
    pub reference: Option<ReferenceInfo>,
    /// relMSE of the current accumulation against the reference.
    pub reference_relmse: Option<f64>,
    /// The running accumulation's curve (empty without a reference).
    pub live: Vec<(f64, f64)>,
    /// Finished curves, one per strategy run ("Run every strategy").
    pub curves: Vec<Curve>,
    /// Long work in progress (a reference render, a strategy sweep): label and fraction.
    pub activity: Option<(String, f64)>,
    pub error: Option<String>,
    /// The accumulation reached the target spp.
    pub done: bool,
    /// The serial ([`Preview::serial`]) of the request the published images show.
    pub shown_serial: u64,
    /// Views (cameras, scenes) the worker has started an accumulation for: during a drag only
    /// the latest camera is rendered, so this grows by a few per drag, not one per event.
    pub views: u64,
    /// Samples per pixel of the split-sum image shown: 1 for the draft of a view that has not
    /// rested yet (see `Worker::render_split`).
    pub split_spp: u32,
    /// The images shown are a moving camera's draft (one path per 2x2 pixels), not yet an
    /// accumulation.
    pub draft: bool,
}

enum Msg {
    /// A request, its map id and map, and its serial.
    Request(Box<PreviewRequest>, u64, Arc<HdrImage>, u64),
    RenderReference(u32),
    LoadReference(HdrImage, String),
    ClearReference,
    /// Split-sum products of map `id` made elsewhere (a full bake), with the note saying whose.
    Products(u64, Arc<SplitSum>, String),
    RunAll(f64, u32),
    Shutdown,
}

/// The UI's handle on the worker.
pub struct Preview {
    tx: Sender<Msg>,
    pub status: Arc<Mutex<PreviewStatus>>,
    cancel: Arc<AtomicBool>,
    paused: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    last: Option<(PreviewRequest, u64)>,
    serial: u64,
}

impl Preview {
    /// Start the worker; `repaint` wakes the UI when something is published. With
    /// `gpu_disabled` (why), the GPU device choice falls back to the CPU tracer.
    pub fn start(repaint: impl Fn() + Send + 'static, gpu_disabled: Option<String>) -> Preview {
        let (tx, rx) = channel();
        let status: Arc<Mutex<PreviewStatus>> = Default::default();
        let cancel = Arc::new(AtomicBool::new(false));
        let paused = Arc::new(AtomicBool::new(false));
        let (s, c, p) = (status.clone(), cancel.clone(), paused.clone());
        let thread = std::thread::Builder::new()
            .name("envscope preview".into())
            .spawn(move || {
                let mut w = Worker::new(s.clone(), c, p, Box::new(repaint));
                w.gpu = gpu_disabled.map(Err);
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| w.run(rx)));
                if let Err(e) = r {
                    let why = e
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    if let Ok(mut st) = s.lock() {
                        st.error = Some(format!("the preview worker stopped: {why}"));
                    }
                }
            })
            .expect("spawn preview thread");
        Preview { tx, status, cancel, paused, thread: Some(thread), last: None, serial: 0 }
    }

    /// Show `request` for map `map_id` (nothing happens if it is what is shown already).
    pub fn request(&mut self, request: &PreviewRequest, map_id: u64, env: &Arc<HdrImage>) {
        if self.last.as_ref().is_some_and(|(r, id)| r == request && *id == map_id) {
            return;
        }
        self.last = Some((request.clone(), map_id));
        self.serial += 1;
        // Busy until the worker publishes for this request.
        if let Ok(mut s) = self.status.lock() {
            s.done = false;
        }
        let _ = self.tx.send(Msg::Request(Box::new(request.clone()), map_id, env.clone(), self.serial));
    }

    /// The serial of the latest request sent (the status's `shown_serial` reaches it once the
    /// images show that request).
    pub fn serial(&self) -> u64 {
        self.serial
    }

    pub fn render_reference(&self, spp: u32) {
        self.cancel.store(false, Ordering::Relaxed);
        self.mark_activity("reference: starting");
        let _ = self.tx.send(Msg::RenderReference(spp));
    }

    pub fn load_reference(&self, image: HdrImage, source: String) {
        self.mark_activity("reference: checking");
        let _ = self.tx.send(Msg::LoadReference(image, source));
    }

    pub fn clear_reference(&self) {
        let _ = self.tx.send(Msg::ClearReference);
    }

    /// Use split-sum products of map `map_id` baked elsewhere (instead of baking its own).
    pub fn use_products(&self, map_id: u64, products: Arc<SplitSum>, note: String) {
        let _ = self.tx.send(Msg::Products(map_id, products, note));
    }

    /// Run each strategy for `seconds` of compute against the reference (rendered first at
    /// `reference_spp` if there is none) and keep its curve.
    pub fn run_all(&self, seconds: f64, reference_spp: u32) {
        self.cancel.store(false, Ordering::Relaxed);
        self.mark_activity("every strategy: starting");
        let _ = self.tx.send(Msg::RunAll(seconds, reference_spp));
    }

    fn mark_activity(&self, label: &str) {
        if let Ok(mut s) = self.status.lock() {
            s.activity = Some((label.to_string(), 0.0));
        }
    }

    /// Hold the accumulation (the panel is hidden) or let it go on.
    pub fn pause(&self, paused: bool) {
        self.paused.store(paused, Ordering::Relaxed);
    }

    /// Stop a reference render or a strategy sweep.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether the worker is accumulating or doing long work.
    pub fn busy(&self) -> bool {
        !self.paused.load(Ordering::Relaxed)
            && self.status.lock().map(|s| !s.done || s.activity.is_some() || s.baking_products).unwrap_or(false)
    }
}

impl Drop for Preview {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
        let _ = self.tx.send(Msg::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Backend {
    #[cfg(feature = "gpu")]
    Gpu(Box<GpuTracer>),
    Cpu {
        tracer: Box<Tracer>,
        sum: Vec<[f64; 3]>,
        spp: u32,
    },
}

/// Why a reference was not rendered.
#[derive(Debug, thiserror::Error)]
enum ReferenceError {
    #[error("the scene, the map or the tracer is not ready yet")]
    NotReady,
    #[error(transparent)]
    Trace(#[from] crate::error::ErrorKind),
    #[cfg(feature = "gpu")]
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// The reference and what it belongs to.
struct Reference {
    scene_key: String,
    map_id: u64,
    image: HdrImage,
}

struct Worker {
    status: Arc<Mutex<PreviewStatus>>,
    cancel: Arc<AtomicBool>,
    paused: Arc<AtomicBool>,
    repaint: Box<dyn Fn() + Send>,
    /// The GPU device once asked for, or why there is none.
    gpu: Option<Result<GpuDevice, String>>,
    request: Option<PreviewRequest>,
    /// The serial of `request`, and of the request the backend was last synced to.
    request_serial: u64,
    built_serial: u64,
    map: Option<(u64, Arc<HdrImage>)>,
    backend: Option<Backend>,
    /// The request and map the backend was built for.
    built: Option<PreviewRequest>,
    built_map: Option<u64>,
    products: Option<(u64, Arc<SplitSum>)>,
    /// The map (id, image, the scene's suns) whose products are to be baked once the first
    /// image is out.
    products_wanted: Option<(u64, Arc<HdrImage>, Vec<crate::scene::SunDesc>)>,
    /// The products' bake while it runs, for the map it bakes.
    products_job: Option<(u64, std::thread::JoinHandle<BakedProducts>)>,
    split: Option<(HdrImage, Vec<u8>)>,
    reference: Option<Reference>,
    compute_seconds: f64,
    /// Samples per pixel per step (see [`Worker::step`]).
    step_spp: u32,
    /// The split-sum image is the one-sample draft of a new view (see [`Worker::render_split`]).
    split_draft: bool,
    split_spp: u32,
    /// No image of the current view has been published yet.
    view_unpublished: bool,
    /// When the current view's accumulation started.
    view_started: Instant,
    /// The split-sum products the GPU tracer holds (uploaded once, not per view).
    split_uploaded: Option<Arc<SplitSum>>,
    batch: u64,
    live: Vec<(f64, f64)>,
    last_publish: Option<Instant>,
    /// Why the traced map is smaller than the loaded one, if it is.
    map_note: Option<PlanNote>,
    /// The draft picture of a view whose camera moves ([`DRAFT_STRIDE`]), shown until its
    /// first accumulation step; never accumulated.
    draft: Option<HdrImage>,
    /// A CPU tracer for the drafts when the GPU tracer runs on a software adapter (lavapipe):
    /// there a one-sample step of the whole view takes tens of milliseconds, a draft on the
    /// CPU a few. `None` on hardware adapters (a full step is faster than a draft there) and
    /// with the CPU backend (its own tracer draws the drafts).
    draft_tracer: Option<Box<Tracer>>,
    /// A draft tracer is to be built (for the view built and the map) once the first image and
    /// the split-sum products are out, or at the first camera move if that comes sooner: on a
    /// 4096-wide map it holds a few hundred MB of tables and takes both cores for a moment,
    /// which the first image and the bake need.
    draft_wanted: bool,
    /// While the camera moves: no accumulation step starts before this (the next drag event
    /// is due sooner than a step would end).
    moving_until: Option<Instant>,
}

#[cfg(feature = "gpu")]
type GpuDevice = Arc<Context>;
#[cfg(not(feature = "gpu"))]
type GpuDevice = ();

/// Samples per pixel in one accumulation step at most (see [`Worker::step`]): one GPU pass.
const MAX_STEP_SPP: u32 = 8;

#[cfg(feature = "gpu")]
const _: () = assert!(MAX_STEP_SPP == crate::gpu::tracer::SAMPLES_PER_PASS);

/// How long a view goes without a newer camera before its draft split-sum image is replaced by
/// the full one: longer than the gap between a drag's events (16 ms at 60 Hz), so a drag only
/// ever pays for drafts.
const VIEW_REST: Duration = Duration::from_millis(100);

/// A moving camera's draft traces one path per `DRAFT_STRIDE x DRAFT_STRIDE` pixels.
const DRAFT_STRIDE: usize = 2;

/// After a camera move with a draft shown, how long the worker waits for the next move before
/// it starts accumulating: longer than a drag's event gap (16 ms at 60 Hz), so a drag renders
/// only drafts and each move is answered within one draft, not behind a step.
const MOVE_SETTLE: Duration = Duration::from_millis(40);

/// The status's activity while the worker's own split-sum bake is wanted or running.
const BAKING_PRODUCTS: &str = "baking split-sum products";

/// The widest map the preview traces (larger maps are halved; see `Worker::reduce`).
pub const PREVIEW_MAX_WIDTH: usize = 4096;

fn scene_key(scene: &Scene) -> String {
    serde_json::to_string(scene).unwrap_or_default()
}

fn rgba_from_rgb(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3).flat_map(|c| [c[0], c[1], c[2], 255]).collect()
}

impl Worker {
    fn new(
        status: Arc<Mutex<PreviewStatus>>,
        cancel: Arc<AtomicBool>,
        paused: Arc<AtomicBool>,
        repaint: Box<dyn Fn() + Send>,
    ) -> Worker {
        Worker {
            status,
            cancel,
            paused,
            repaint,
            gpu: None,
            request: None,
            request_serial: 0,
            built_serial: 0,
            map: None,
            backend: None,
            built: None,
            built_map: None,
            products: None,
            products_job: None,
            products_wanted: None,
            split: None,
            reference: None,
            compute_seconds: 0.0,
            step_spp: 1,
            split_draft: false,
            split_spp: 0,
            view_unpublished: false,
            view_started: Instant::now(),
            split_uploaded: None,
            batch: 0,
            live: Vec::new(),
            last_publish: None,
            map_note: None,
            draft: None,
            draft_tracer: None,
            draft_wanted: false,
            moving_until: None,
        }
    }

    fn set_status(&self, f: impl FnOnce(&mut PreviewStatus)) {
        if let Ok(mut s) = self.status.lock() {
            f(&mut s);
        }
        (self.repaint)();
    }

    fn spp(&self) -> u32 {
        match &self.backend {
            #[cfg(feature = "gpu")]
            Some(Backend::Gpu(t)) => t.samples(),
            Some(Backend::Cpu { spp, .. }) => *spp,
            None => 0,
        }
    }

    /// Take one message from the UI; false on `Shutdown`.
    fn handle(&mut self, m: Msg) -> bool {
        match m {
            Msg::Shutdown => return false,
            Msg::Request(r, id, env, serial) => {
                if self.map.as_ref().is_none_or(|(m, _)| *m != id) {
                    self.map = Some((id, self.reduce(env)));
                }
                self.request = Some(*r);
                self.request_serial = serial;
            }
            Msg::RenderReference(spp) => {
                self.sync();
                self.render_reference(spp);
            }
            Msg::LoadReference(img, source) => {
                self.load_reference(img, source);
                self.set_status(|s| s.activity = None);
            }
            Msg::ClearReference => {
                self.reference = None;
                self.live.clear();
                self.set_status(|s| {
                    s.reference = None;
                    s.reference_relmse = None;
                    s.live.clear();
                });
            }
            Msg::RunAll(seconds, reference_spp) => {
                self.sync();
                self.run_all(seconds, reference_spp);
            }
            Msg::Products(id, products, note) => {
                if self.products_job.as_ref().is_some_and(|(m, _)| *m == id) {
                    // Baked elsewhere (the Mips panel): this bake's result is not needed.
                    self.products_job = None;
                }
                if self.products_wanted.as_ref().is_some_and(|(m, _, _)| *m == id) {
                    self.products_wanted = None;
                }
                self.take_products(id, products, note, 0.0);
            }
        }
        true
    }

    fn run(&mut self, rx: Receiver<Msg>) {
        loop {
            let settle = self.moving_until.and_then(|t| t.checked_duration_since(Instant::now()));
            let idle = self.paused.load(Ordering::Relaxed)
                || self.backend.is_none()
                || self.request.as_ref().is_none_or(|r| self.spp() >= r.target_spp);
            let msg = if idle || settle.is_some() {
                match rx.recv_timeout(settle.unwrap_or(Duration::from_millis(200))) {
                    Ok(m) => Some(m),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => return,
                }
            } else {
                rx.try_recv().ok()
            };
            if let Some(m) = msg {
                // Take every queued request and keep the newest (a camera drag sends many).
                let mut msgs = vec![m];
                msgs.extend(rx.try_iter());
                for m in msgs {
                    if !self.handle(m) {
                        return;
                    }
                }
            }
            self.poll_products();
            if self.draft_wanted && self.spp() > 0 && self.products_wanted.is_none() && self.products_job.is_none() {
                self.build_draft_tracer();
            }
            if self.paused.load(Ordering::Relaxed) {
                continue;
            }
            self.sync();
            if self.draft.is_some() && self.view_unpublished {
                // A moved camera's draft goes on screen at once.
                self.publish(None);
                self.view_unpublished = false;
            }
            if self.moving_until.is_some_and(|t| Instant::now() < t) {
                continue;
            }
            self.moving_until = None;
            if self.backend.is_some() && self.request.as_ref().is_some_and(|r| self.spp() < r.target_spp) {
                // A view that has rested (no newer camera came) gets its full split-sum image.
                let refine = self.split_draft && !self.view_unpublished && self.view_started.elapsed() > VIEW_REST;
                if refine {
                    self.refine_split();
                }
                self.step();
                self.draft = None;
                let done = self.request.as_ref().is_some_and(|r| self.spp() >= r.target_spp);
                if self.split_draft && done {
                    self.refine_split();
                    if self.spp() == 0 {
                        // The GPU's split pass took the accumulation: trace the view again.
                        self.step();
                    }
                }
                let due = self.last_publish.is_none_or(|t| t.elapsed() > Duration::from_millis(120));
                if due || done || refine || self.view_unpublished {
                    self.publish(None);
                    self.view_unpublished = false;
                }
            }
        }
    }

    /// Make the backend match the request: rebuild on a new scene, strategy, device or map,
    /// move the camera when only the camera changed, redisplay on a look change.
    fn sync(&mut self) {
        let (Some(req), Some((map_id, env))) = (self.request.clone(), self.map.clone()) else { return };
        // Whatever is published from here on shows this request.
        self.built_serial = self.request_serial;
        let same_map = self.built_map == Some(map_id);
        if same_map && self.built.as_ref() == Some(&req) {
            return;
        }
        let built = self.built.clone();
        let mut camera_moved = false;
        match &built {
            Some(b)
                if same_map
                    && b.strategy == req.strategy
                    && b.device == req.device
                    && scene_without_camera(&b.scene) == scene_without_camera(&req.scene)
                    && b.seed == req.seed =>
            {
                if b.scene.camera != req.scene.camera {
                    // The first image of a moved camera comes from one short step, not from a
                    // step sized for the view that was resting.
                    self.step_spp = 1;
                    camera_moved = true;
                    if let Some(t) = &mut self.draft_tracer {
                        t.set_camera(&req.scene);
                    }
                    let ok = match &mut self.backend {
                        #[cfg(feature = "gpu")]
                        Some(Backend::Gpu(t)) => t.set_camera(&req.scene).is_ok(),
                        Some(Backend::Cpu { tracer, sum, spp }) => {
                            tracer.set_camera(&req.scene);
                            sum.iter_mut().for_each(|p| *p = [0.0; 3]);
                            *spp = 0;
                            true
                        }
                        None => false,
                    };
                    if !ok {
                        self.build(&req, map_id, &env);
                    }
                } else if b.target_spp != req.target_spp || b.look != req.look || b.error_metric != req.error_metric {
                    self.built = Some(req.clone());
                    if let Some((img, _)) = &self.split {
                        let rgba = to_rgba8(img, None, &req.look);
                        self.split = Some((img.clone(), rgba));
                    }
                    self.publish(Some(&req));
                    return;
                } else {
                    return;
                }
            }
            _ => self.build(&req, map_id, &env),
        }
        // A new accumulation: new split-sum view, empty curve.
        self.built = Some(req.clone());
        self.built_map = Some(map_id);
        self.compute_seconds = 0.0;
        self.batch = 0;
        self.live.clear();
        self.draft = None;
        if !(camera_moved && self.make_drafts(&req)) {
            self.render_split(&req, true);
        }
        self.view_unpublished = true;
        self.view_started = Instant::now();
        #[cfg(feature = "gpu")]
        if let Some(Backend::Gpu(t)) = &mut self.backend {
            t.reset(req.seed);
        }
        self.set_status(|s| {
            s.live.clear();
            s.done = false;
            s.views += 1;
        });
    }

    /// The map the preview traces: halved (power-preserving) while wider than
    /// [`PREVIEW_MAX_WIDTH`]. The preview renders a few hundred pixels, and each tracer (the
    /// running one, a reference one) holds the map, its light tables and, on a software
    /// adapter, its texture in host memory: at 8192x4096 that was 3.1 GB resident.
    fn reduce(&mut self, env: Arc<HdrImage>) -> Arc<HdrImage> {
        let (img, note) = super::map::equirect_at_most(&env, PREVIEW_MAX_WIDTH);
        self.map_note = note.map(|_| PlanNote {
            component: "preview map".into(),
            used: true,
            reason: format!(
                "{}x{}, halved from {}x{} (power-preserving) to bound the preview's memory; Convergence does the \
                 same; envscope converge traces the full map",
                img.width(),
                img.height(),
                env.width(),
                env.height()
            ),
        });
        img
    }

    #[cfg(feature = "gpu")]
    fn gpu_context(&mut self) -> Result<Arc<Context>, String> {
        self.gpu.get_or_insert_with(|| Context::new().map(Arc::new).map_err(|e| e.0)).clone()
    }

    /// Build the backend for `req` on `env`, and when the map is new ask for its split-sum
    /// products, which [`Self::poll_products`] bakes on their own thread once the first
    /// path-traced image is out: that image waits for neither the bake nor a share of the
    /// cores with it (the tracer's tables are built on the same thread pool the bake fills),
    /// and the split-sum and difference images follow.
    fn build(&mut self, req: &PreviewRequest, map_id: u64, env: &Arc<HdrImage>) {
        self.backend = None;
        self.draft_tracer = None;
        self.draft_wanted = false;
        self.draft = None;
        self.moving_until = None;
        self.split_uploaded = None;
        let have = self.products.as_ref().is_some_and(|(id, _)| *id == map_id);
        let baking = self.products_job.as_ref().is_some_and(|(id, _)| *id == map_id);
        if !have && !baking {
            self.set_status(|s| {
                s.activity = Some((BAKING_PRODUCTS.into(), 0.0));
                s.baking_products = true;
            });
            self.products_wanted = Some((map_id, env.clone(), req.scene.suns()));
        }
        self.build_tracer(req, env);
        self.step_spp = 1;
    }

    /// Take the split-sum products once their bake is done: the view's split-sum image is
    /// made from them and published (on the GPU the accumulation starts again).
    fn poll_products(&mut self) {
        let first_image_out = self.spp() > 0 || self.backend.is_none();
        if first_image_out && self.products_job.is_none() {
            if let Some((map_id, env, suns)) = self.products_wanted.take() {
                let job = std::thread::Builder::new()
                    .name("split-sum bake".into())
                    .spawn(move || bake_products(&env, &suns))
                    .expect("a thread for the split-sum bake");
                self.products_job = Some((map_id, job));
            }
        }
        if !self.products_job.as_ref().is_some_and(|(_, job)| job.is_finished()) {
            return;
        }
        let Some((map_id, job)) = self.products_job.take() else { return };
        match job.join() {
            Ok(Ok((products, note, seconds))) => {
                self.set_status(|s| s.activity = None);
                self.take_products(map_id, Arc::new(products), note, seconds);
            }
            failed => {
                let why = match failed {
                    Ok(Err(why)) => why,
                    _ => "the bake's thread panicked".to_string(),
                };
                let waiting = self.products_wanted.is_some();
                self.set_status(|s| {
                    s.error = Some(format!("split-sum bake failed: {why}"));
                    s.activity = None;
                    s.baking_products = waiting;
                });
            }
        }
    }

    /// Shade with `products` for map `map_id` (baked here, or in the Mips panel): the view's
    /// split-sum image is made from them and published (on the GPU the accumulation starts
    /// again, and the next step publishes).
    fn take_products(&mut self, map_id: u64, products: Arc<SplitSum>, note: String, seconds: f64) {
        self.products = Some((map_id, products));
        self.set_status(|s| {
            s.split_note = note;
            s.split_seconds = seconds;
        });
        self.split_uploaded = None;
        if self.built_map == Some(map_id) && self.backend.is_some() {
            self.refine_split();
            self.view_unpublished = true;
            if self.spp() > 0 {
                self.publish(None);
            } else {
                // The GPU's accumulation started again: not done until it is back.
                self.set_status(|s| s.done = false);
            }
        }
        // Only now: a reader that sees the bake over sees its images (or the accumulation that
        // brings them) too. Another map's bake may be waiting.
        let waiting = self.products_wanted.is_some() || self.products_job.is_some();
        self.set_status(|s| {
            s.baking_products = waiting;
            // Products that came from elsewhere end the wait the build announced, whether the
            // bake here had started or not (its result is dropped).
            if !waiting && s.activity.as_ref().is_some_and(|(label, _)| label == BAKING_PRODUCTS) {
                s.activity = None;
            }
        });
    }

    /// The GPU tracer for `req` (or the CPU tracer when the device is the CPU or the GPU
    /// cannot take it), with the status saying which runs.
    fn build_tracer(&mut self, req: &PreviewRequest, env: &Arc<HdrImage>) {
        let options = trace_options(req);
        let mut notice = None;
        #[cfg(not(feature = "gpu"))]
        if req.device == Device::Gpu {
            notice = Some(match &self.gpu {
                Some(Err(why)) => format!("{why}; the CPU tracer runs instead"),
                _ => "this build has no GPU tracer (built without the `gpu` feature); the CPU tracer runs instead"
                    .to_string(),
            });
        }
        #[cfg(feature = "gpu")]
        if req.device == Device::Gpu {
            match self.gpu_context() {
                Ok(ctx) => match GpuTracer::new(ctx.clone(), &req.scene, env, options) {
                    Ok(t) => {
                        if ctx.adapter_info.device_type == wgpu::DeviceType::Cpu {
                            self.draft_wanted = true;
                        }
                        let device = format!("wgpu: {}", ctx.describe());
                        let notes: Vec<PlanNote> =
                            self.map_note.iter().cloned().chain(t.notes().iter().cloned()).collect();
                        self.backend = Some(Backend::Gpu(Box::new(t)));
                        self.set_status(|s| {
                            s.device = device;
                            s.notice = None;
                            s.notes = notes;
                            s.error = None;
                        });
                    }
                    Err(e) => {
                        notice =
                            Some(format!("the GPU tracer could not take this scene ({e}); the CPU tracer runs instead"))
                    }
                },
                Err(e) => notice = Some(format!("no GPU adapter works ({e}); the CPU tracer runs instead")),
            }
        }
        if self.backend.is_none() {
            let tracer = Tracer::new(&req.scene, env, options);
            let (w, h) = tracer.size();
            let notes: Vec<PlanNote> = self.map_note.iter().cloned().chain(tracer.notes().iter().cloned()).collect();
            self.backend = Some(Backend::Cpu { tracer: Box::new(tracer), sum: vec![[0.0; 3]; w * h], spp: 0 });
            let device = format!("CPU tracer ({} threads)", rayon::current_num_threads());
            self.set_status(|s| {
                s.device = device;
                s.notice = notice;
                s.notes = notes;
                s.error = None;
            });
        }
    }

    /// Shade the view with the split-sum products (16 jittered spp on the GPU, 4 on the CPU:
    /// only pixel coverage is random). A `draft` takes one sample per pixel: a new view (a
    /// camera drag sends tens a second) is shown at once with it, and the full image follows
    /// once the view rests (`Worker::run`).
    fn render_split(&mut self, req: &PreviewRequest, draft: bool) {
        let Some((_, products)) = self.products.clone() else { return };
        self.split_draft = draft;
        let (gpu_spp, cpu_spp) = if draft { (1, 1) } else { (16, 4) };
        let img = match &mut self.backend {
            #[cfg(feature = "gpu")]
            Some(Backend::Gpu(t)) => {
                if !self.split_uploaded.as_ref().is_some_and(|u| Arc::ptr_eq(u, &products)) {
                    if t.set_split_sum(&products).is_err() {
                        return;
                    }
                    self.split_uploaded = Some(products.clone());
                }
                match t.render_split_sum(gpu_spp, req.seed ^ 0x5_0117) {
                    Ok(r) => r.image,
                    Err(_) => return,
                }
            }
            Some(Backend::Cpu { tracer, .. }) => {
                match tracer.render_split_sum(&products, cpu_spp, req.seed ^ 0x5_0117, &Silent::default()) {
                    Ok(r) => r.image,
                    Err(_) => return,
                }
            }
            None => return,
        };
        let rgba = to_rgba8(&img, None, &req.look);
        self.split = Some((img, rgba));
        self.split_spp = if matches!(self.backend, Some(Backend::Cpu { .. })) { cpu_spp } else { gpu_spp };
    }

    /// Build the draft tracer asked for (see `draft_wanted`), if one is, for the view built.
    fn build_draft_tracer(&mut self) {
        if !std::mem::take(&mut self.draft_wanted) {
            return;
        }
        if let (Some(req), Some((_, env))) = (&self.built, &self.map) {
            self.draft_tracer = Some(Box::new(Tracer::new(&req.scene, env, trace_options(req))));
        }
    }

    /// The drafts of a moved camera ([`Tracer::render_draft`]): the traced view and its
    /// split-sum image, on the CPU tracer (the backend's, or the draft tracer beside a GPU
    /// tracer on a software adapter). False where there is no CPU tracer (hardware adapters).
    fn make_drafts(&mut self, req: &PreviewRequest) -> bool {
        self.build_draft_tracer();
        let tracer: &Tracer = match (&self.backend, &self.draft_tracer) {
            (Some(Backend::Cpu { tracer, .. }), _) => tracer,
            (_, Some(t)) => t,
            _ => return false,
        };
        let seed = crate::trace::converge::mix_seed(req.seed, 0xD2AF7, self.batch);
        let trace = tracer.render_draft(DRAFT_STRIDE, seed);
        let split = self
            .products
            .as_ref()
            .and_then(|(_, p)| tracer.render_split_sum_draft(p, DRAFT_STRIDE, seed ^ 0x5_0117).ok());
        self.draft = Some(trace);
        match split {
            Some(img) => {
                let rgba = to_rgba8(&img, None, &req.look);
                self.split = Some((img, rgba));
                self.split_draft = true;
                self.split_spp = 1;
            }
            None => self.render_split(req, true),
        }
        self.moving_until = Some(Instant::now() + MOVE_SETTLE);
        true
    }

    /// Replace the draft split-sum image with the full one. On the GPU the split pass runs in
    /// the accumulation textures, so the trace of the view starts again (it is a fraction of a
    /// second old: [`VIEW_REST`]).
    fn refine_split(&mut self) {
        let Some(req) = self.request.clone() else { return };
        self.render_split(&req, false);
        #[cfg(feature = "gpu")]
        if let Some(Backend::Gpu(t)) = &mut self.backend {
            t.reset(req.seed);
            self.compute_seconds = 0.0;
            self.batch = 0;
            self.step_spp = 1;
            self.live.clear();
            self.set_status(|s| s.live.clear());
        }
    }

    /// One accumulation step. Its samples per pixel double while a step takes under 60 ms and
    /// halve above 250 ms (at most [`MAX_STEP_SPP`]): long enough that per-dispatch overhead
    /// stays small (at 1-2 spp per step lavapipe ran at 0.56x its one-shot rate, at this size
    /// 0.91x), short enough that a camera drag is answered within a step.
    fn step(&mut self) {
        let Some(req) = self.request.clone() else { return };
        let left = req.target_spp.saturating_sub(self.spp());
        let k = self.step_spp.min(left).max(1);
        let t0 = Instant::now();
        match &mut self.backend {
            #[cfg(feature = "gpu")]
            Some(Backend::Gpu(t)) => {
                t.add_samples(k);
                t.context().wait();
            }
            Some(Backend::Cpu { tracer, sum, spp }) => {
                let seed = mix_seed(req.seed, 0xC0FFEE, self.batch);
                if let Ok(r) = tracer.render(k, seed, &Silent::default()) {
                    for (s, p) in sum.iter_mut().zip(r.image.pixels()) {
                        for c in 0..3 {
                            s[c] += p[c] as f64 * k as f64;
                        }
                    }
                    *spp += k;
                }
            }
            None => return,
        }
        self.batch += 1;
        let dt = t0.elapsed().as_secs_f64();
        self.compute_seconds += dt;
        let cap = MAX_STEP_SPP;
        self.step_spp = if dt < 0.06 {
            (k * 2).min(cap)
        } else if dt > 0.25 {
            (k / 2).max(1)
        } else {
            k
        };
    }

    fn image(&self) -> Option<HdrImage> {
        match &self.backend {
            #[cfg(feature = "gpu")]
            Some(Backend::Gpu(t)) => Some(t.read_image()),
            Some(Backend::Cpu { tracer, sum, spp }) => {
                let (w, h) = tracer.size();
                let n = (*spp).max(1) as f64;
                HdrImage::from_pixels(
                    w,
                    h,
                    sum.iter().map(|s| [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]).collect(),
                )
            }
            None => None,
        }
    }

    fn reference_for(&self, req: &PreviewRequest) -> Option<&Reference> {
        let id = self.map.as_ref()?.0;
        self.reference.as_ref().filter(|r| r.map_id == id && r.scene_key == scene_key(&req.scene))
    }

    /// Read the accumulation back, score it and hand the images to the UI.
    fn publish(&mut self, look_change: Option<&PreviewRequest>) {
        let Some(req) = look_change.cloned().or_else(|| self.request.clone()) else { return };
        let img = match &self.draft {
            Some(d) if self.spp() == 0 => Some(d.clone()),
            _ => self.image(),
        };
        let Some(img) = img else { return };
        let spp = self.spp();
        let (w, h) = (img.width(), img.height());
        let trace = to_rgba8(&img, None, &req.look);
        // Split-sum is judged against the converged reference when there is one, so the
        // difference shows the approximation's error rather than the preview's noise.
        let (truth, split_against) = match self.reference_for(&req) {
            Some(r) => (&r.image, "reference"),
            None => (&img, "path traced"),
        };
        let (split, diff, split_relmse, split_flip) = match &self.split {
            Some((simg, rgba)) => {
                let (diff, flip) = match req.error_metric {
                    SplitErrorMetric::RelMse => (compare::heatmap(simg, truth).map(|(_, _, rgb)| rgb).ok(), None),
                    SplitErrorMetric::Flip => {
                        crate::trace::flip::hdr_flip(simg, truth, crate::trace::flip::default_pixels_per_degree())
                            .ok()
                            .map(|f| (f.magma_rgb(), f.mean))
                            .unzip()
                    }
                };
                let diff = diff.map(|rgb| rgba_from_rgb(&rgb)).unwrap_or_else(|| vec![0; w * h * 4]);
                (rgba.clone(), diff, compare::compare(simg, truth).ok().map(|e| e.relmse), flip)
            }
            None => (vec![0; w * h * 4], vec![0; w * h * 4], None, None),
        };
        let reference_relmse =
            self.reference_for(&req).and_then(|r| compare::compare(&img, &r.image).ok()).map(|e| e.relmse);
        if let (Some(e), None) = (reference_relmse, look_change) {
            if spp > 0 && self.live.last().is_none_or(|p| p.0 < self.compute_seconds) {
                self.live.push((self.compute_seconds, e));
            }
        }
        let sps = (w * h) as f64 * spp as f64 / self.compute_seconds.max(1e-9);
        let live = self.live.clone();
        let compute_seconds = self.compute_seconds;
        let images = Arc::new(PreviewImages { width: w, height: h, trace, split, diff });
        self.last_publish = Some(Instant::now());
        let (shown_serial, split_spp) = (self.built_serial, self.split_spp);
        let draft = self.draft.is_some() && spp == 0;
        self.set_status(|s| {
            s.draft = draft;
            s.shown_serial = shown_serial;
            s.split_spp = split_spp;
            s.version += 1;
            s.images = Some(images);
            s.spp = spp;
            s.compute_seconds = compute_seconds;
            s.samples_per_second = sps;
            s.split_relmse = split_relmse;
            s.split_flip = split_flip;
            s.split_against = split_against;
            s.reference_relmse = reference_relmse;
            s.live = live;
            s.done = spp >= req.target_spp;
        });
    }

    /// Render a reference of the current view with MIS on the current device, in chunks so it
    /// can be cancelled.
    fn render_reference(&mut self, spp: u32) {
        if let Err(e) = self.render_reference_inner(spp) {
            self.set_status(|s| s.error = Some(format!("reference not rendered: {e}")));
        }
        self.set_status(|s| s.activity = None);
    }

    fn render_reference_inner(&mut self, spp: u32) -> Result<(), ReferenceError> {
        let (Some(req), Some((map_id, env))) = (self.request.clone(), self.map.clone()) else {
            return Err(ReferenceError::NotReady);
        };
        let spp = spp.max(2);
        let options = TraceOptions { strategy: LightStrategy::Mis, ..Default::default() };
        let t0 = Instant::now();
        let label = format!("reference: {spp} spp (mis)");
        let seed = mix_seed(req.seed, 0x2EF, 7);
        let image = match &self.backend {
            #[cfg(feature = "gpu")]
            Some(Backend::Gpu(t)) => {
                let ctx = t.context().clone();
                let mut rt = GpuTracer::new(ctx.clone(), &req.scene, &env, options)?;
                rt.reset(seed);
                while rt.samples() < spp {
                    if self.cancel.load(Ordering::Relaxed) {
                        return Ok(());
                    }
                    rt.add_samples((spp - rt.samples()).min(crate::gpu::tracer::SAMPLES_PER_PASS));
                    ctx.wait();
                    let f = rt.samples() as f64 / spp as f64;
                    let l = label.clone();
                    self.set_status(|s| s.activity = Some((l, f)));
                }
                rt.read_image()
            }
            Some(Backend::Cpu { .. }) => {
                struct P<'a>(&'a Mutex<PreviewStatus>, &'a AtomicBool, String);
                impl Progress for P<'_> {
                    fn update(&self, f: f64, _stage: &str) {
                        if let Ok(mut s) = self.0.lock() {
                            s.activity = Some((self.2.clone(), f));
                        }
                    }
                    fn cancelled(&self) -> bool {
                        self.1.load(Ordering::Relaxed)
                    }
                }
                match crate::trace::converge::render_reference(
                    &req.scene,
                    &env,
                    options,
                    spp,
                    seed,
                    &P(&self.status, &self.cancel, label.clone()),
                ) {
                    Ok((img, _)) => img,
                    Err(_) if self.cancel.load(Ordering::Relaxed) => return Ok(()),
                    Err(e) => return Err(e.into()),
                }
            }
            None => return Err(ReferenceError::NotReady),
        };
        let info = ReferenceInfo {
            source: format!("rendered here ({})", self.status.lock().map(|s| s.device.clone()).unwrap_or_default()),
            spp: Some(spp),
            seconds: Some(t0.elapsed().as_secs_f64()),
            strategy: Some(LightStrategy::Mis),
            noise_relmse: None,
        };
        self.reference = Some(Reference { scene_key: scene_key(&req.scene), map_id, image });
        self.restart();
        self.set_status(|s| s.reference = Some(info));
        Ok(())
    }

    fn load_reference(&mut self, image: HdrImage, source: String) {
        let (Some(req), Some((map_id, _))) = (self.request.clone(), self.map.clone()) else { return };
        let (w, h) = (req.scene.image.width as usize, req.scene.image.height as usize);
        if (image.width(), image.height()) != (w, h) {
            let msg = format!(
                "{source}: the reference is {}x{} but the preview renders {w}x{h}",
                image.width(),
                image.height()
            );
            self.set_status(|s| s.error = Some(msg));
            return;
        }
        let info = ReferenceInfo { source, spp: None, seconds: None, strategy: None, noise_relmse: None };
        self.reference = Some(Reference { scene_key: scene_key(&req.scene), map_id, image });
        self.restart();
        self.set_status(|s| {
            s.reference = Some(info);
            s.error = None;
        });
    }

    /// Start the accumulation again (so its curve starts at zero seconds).
    fn restart(&mut self) {
        self.built = None;
        self.sync();
    }

    /// Each strategy in turn for `seconds` of compute, keeping its curve (a reference of
    /// `reference_spp` is rendered first if there is none).
    fn run_all(&mut self, seconds: f64, reference_spp: u32) {
        self.run_all_inner(seconds, reference_spp);
        self.set_status(|s| s.activity = None);
    }

    fn run_all_inner(&mut self, seconds: f64, reference_spp: u32) {
        let Some(user) = self.request.clone() else { return };
        if self.reference_for(&user).is_none() {
            self.render_reference(reference_spp);
            if self.reference_for(&user).is_none() {
                return;
            }
        }
        let device = self.status.lock().map(|s| s.device.clone()).unwrap_or_default();
        let n = LightStrategy::ALL.len();
        for (i, strategy) in LightStrategy::ALL.into_iter().enumerate() {
            self.request = Some(PreviewRequest { strategy, target_spp: u32::MAX, ..user.clone() });
            self.built = None;
            self.sync();
            while self.compute_seconds < seconds {
                if self.cancel.load(Ordering::Relaxed) {
                    self.request = Some(user);
                    self.built = None;
                    return;
                }
                self.step();
                if self.last_publish.is_none_or(|t| t.elapsed() > Duration::from_millis(120)) {
                    self.publish(None);
                }
                let f = (i as f64 + self.compute_seconds / seconds) / n as f64;
                self.set_status(|s| s.activity = Some((format!("every strategy: {strategy}"), f)));
            }
            self.publish(None);
            let curve = Curve { label: format!("{strategy} ({device})"), strategy, points: self.live.clone() };
            self.set_status(|s| {
                s.curves.retain(|c| c.label != curve.label);
                s.curves.push(curve);
            });
        }
        self.request = Some(user);
        self.built = None;
    }
}

/// The tracer options of the preview's `req` (the backend's and the draft tracer's).
fn trace_options(req: &PreviewRequest) -> TraceOptions {
    TraceOptions { strategy: req.strategy, ..Default::default() }
}

/// What [`bake_products`] gives: the products, the panel's note on them and the bake's seconds.
type BakedProducts = Result<(SplitSum, String, f64), String>;

/// The split-sum products the preview shades with: every product of the map baked in memory
/// (materials are edited live, so no level is left out), without the brute-force error pass
/// (the Mips panel measures that), the scene's suns added as exact disks. With the note the
/// panel shows and the bake's seconds. The bake reads the map halved (power-preserving) to
/// [`super::map::WORK_TEXELS_PER_FACE_TEXEL`] texels along the equator per face texel: with no
/// error references to measure, finer texels only average away in mip 0 (a 4096-wide map
/// needed 0.4 GB more at the Preview's peak).
fn bake_products(env: &Arc<HdrImage>, suns: &[crate::scene::SunDesc]) -> BakedProducts {
    let opts = BakeOptions {
        size: 128,
        samples: 64,
        lut_size: 64,
        lut_samples: 512,
        measure_errors: false,
        ..Default::default()
    };
    let t0 = Instant::now();
    let (env, halved) = super::map::equirect_at_most(env, super::map::WORK_TEXELS_PER_FACE_TEXEL * opts.size);
    let mut b = bake(&env, Layout::Equirect, None, &opts, &Silent::default()).map_err(|e| e.to_string())?;
    if !suns.is_empty() {
        // The scene's sun lights are part of its environment: the products carry them as the
        // bake --split-lights does.
        crate::bake::run::add_suns(&mut b, &crate::bake::suns::disks(suns), opts.sh_window);
    }
    let note = format!(
        "split-sum products: every product baked in memory ({}-texel faces, {} mips{}{}); materials are edited \
         live, so nothing is left out",
        opts.size,
        opts.mip_count(),
        if halved.is_some() {
            format!(", from the map halved to {}x{}", env.width(), env.height())
        } else {
            String::new()
        },
        if suns.is_empty() { String::new() } else { format!(", the {} sun light(s) added as exact disks", suns.len()) }
    );
    Ok((SplitSum::from_baked(&b), note, t0.elapsed().as_secs_f64()))
}

/// The scene with its camera blanked, to tell camera moves from other edits.
fn scene_without_camera(scene: &Scene) -> String {
    let mut s = scene.clone();
    s.camera.position = [0.0; 3];
    s.camera.target = [0.0, 0.0, -1.0];
    scene_key(&s)
}

/// An orbit around the scene camera's target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Orbit {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub distance: f32,
}

impl Orbit {
    /// The orbit that reproduces `scene`'s camera.
    pub fn from_scene(scene: &Scene) -> Orbit {
        let c = &scene.camera;
        let d = glam::Vec3::from(c.position) - glam::Vec3::from(c.target);
        let distance = d.length().max(1e-3);
        Orbit {
            yaw_deg: d.z.atan2(d.x).to_degrees(),
            pitch_deg: (d.y / distance).clamp(-1.0, 1.0).asin().to_degrees(),
            distance,
        }
    }

    /// `scene` with its camera placed on this orbit: the target is kept and up is +Y (the
    /// orbit's yaw turns about +Y and its pitch is clamped short of the poles).
    pub fn apply(&self, scene: &Scene) -> Scene {
        let mut s = scene.clone();
        let (yaw, pitch) = (self.yaw_deg.to_radians(), self.pitch_deg.clamp(-89.0, 89.0).to_radians());
        let offset = glam::Vec3::new(pitch.cos() * yaw.cos(), pitch.sin(), pitch.cos() * yaw.sin()) * self.distance;
        let p = glam::Vec3::from(s.camera.target) + offset;
        s.camera.position = p.to_array();
        s.camera.up = [0.0, 1.0, 0.0];
        s
    }
}

/// The scene the Preview, the bake plan and the convergence study use: a built-in scene
/// (`crate::scene::BUILTIN`) with the user's material edits, its camera on an orbit.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenePick {
    pub name: String,
    /// The built-in with the user's material edits (its own camera).
    pub edited: Scene,
    pub orbit: Orbit,
}

impl ScenePick {
    /// The built-in scene `name` as shipped (`balls` if there is no such scene).
    pub fn builtin(name: &str) -> ScenePick {
        let (name, scene) = match Scene::builtin(name) {
            Some(s) => (name.to_string(), s),
            None => ("balls".to_string(), Scene::builtin("balls").expect("balls is built in")),
        };
        ScenePick { name, orbit: Orbit::from_scene(&scene), edited: scene }
    }

    /// The scene with the camera on the orbit.
    pub fn current(&self) -> Scene {
        self.orbit.apply(&self.edited)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn worker_with_view(env: &Arc<HdrImage>) -> Worker {
        let status: Arc<Mutex<PreviewStatus>> = Default::default();
        let mut w = Worker::new(status, Default::default(), Default::default(), Box::new(|| {}));
        let mut scene = ScenePick::builtin("balls").current();
        scene.image.width = 16;
        scene.image.height = 12;
        let request = PreviewRequest {
            scene,
            strategy: Default::default(),
            device: Device::Cpu,
            target_spp: 2,
            seed: 1,
            look: Default::default(),
            error_metric: Default::default(),
        };
        assert!(w.handle(Msg::Request(Box::new(request), 7, env.clone(), 1)));
        w.sync();
        let s = w.status.lock().unwrap();
        assert!(s.baking_products && s.activity.as_ref().is_some_and(|(l, _)| l == BAKING_PRODUCTS));
        drop(s);
        w
    }

    /// Products from the Mips bake end the wait for the worker's own bake, whether they come
    /// before that bake started (it waits for the first image) or while it runs: the status
    /// names no bake and the worker is not busy for it. (A CI run once waited forever here.)
    #[test]
    fn products_from_elsewhere_end_the_wait_for_the_own_bake_before_or_during_it() {
        let env = Arc::new(HdrImage::filled(32, 16, [0.5, 0.6, 0.7]));
        let (products, _, _) = bake_products(&env, &[]).unwrap();
        let products = Arc::new(products);
        for bake_started in [false, true] {
            let mut w = worker_with_view(&env);
            if bake_started {
                w.step();
                w.poll_products();
                assert!(w.products_job.is_some(), "the first image is out: the bake runs");
            }
            assert!(w.handle(Msg::Products(7, products.clone(), "the Mips bake's".into())));
            let s = w.status.lock().unwrap();
            assert!(!s.baking_products, "started: {bake_started}");
            assert_eq!(s.activity, None, "started: {bake_started}");
            assert_eq!(s.split_note, "the Mips bake's");
        }
    }
}
