//! The Preview panel: the progressive path tracer ([`crate::model::preview`]) of a built-in scene
//! under the loaded map, beside the split-sum render of the same view and their false-colour
//! difference; orbit camera (drag, scroll), scene picker, material edits, strategy and device
//! pickers, spp and samples/s, and relMSE against compute time once a reference exists
//! (rendered here or loaded from an EXR of the same size), for the running accumulation and
//! for every strategy in turn.

use crate::app::widgets::{self, strategy_colour};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::image::HdrImage;
use crate::model::jobs::{take_finished, Job, JobError};
use crate::model::preview::{Device, Orbit, Preview, PreviewRequest, PreviewStatus, SplitErrorMetric};
use crate::scene::{MaterialDesc, BUILTIN};
use crate::trace::render::LightStrategy;
use eframe::egui::{self, Color32, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Preview options (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PreviewSettings {
    pub strategy: LightStrategy,
    pub device: Device,
    pub target_spp: u32,
    pub reference_spp: u32,
    /// Compute seconds per strategy for "Run every strategy".
    pub sweep_seconds: f64,
    /// What the split-sum error image shows.
    pub error_metric: SplitErrorMetric,
    /// Light the scene by the map's extracted lights (sun lights) over its residual instead
    /// of the map as it is ([`crate::lights`]).
    pub extracted_lights: bool,
}

impl Default for PreviewSettings {
    fn default() -> Self {
        PreviewSettings {
            strategy: LightStrategy::Mis,
            device: Device::Gpu,
            target_spp: 4096,
            reference_spp: 1024,
            sweep_seconds: 3.0,
            error_metric: SplitErrorMetric::RelMse,
            extracted_lights: false,
        }
    }
}

/// The preview's worker keys its caches (products, reference) by map id: a residual with its
/// suns is another environment, so it gets the map's id with this bit set.
const EXTRACTED_ID_BIT: u64 = 1 << 62;

/// A map's lights, extracted for the preview: the map id, the residual, the suns, a note.
type Extraction = (u64, Arc<HdrImage>, Vec<crate::scene::LightDesc>, String);

pub struct PreviewPanel {
    pub settings: PreviewSettings,
    /// The worker, started the first time the panel is shown.
    pub worker: Option<Preview>,
    reference_job: Option<Job<Option<(HdrImage, String)>>>,
    /// The worker's images as textures and the status version they show.
    textures: Option<(u64, [TextureHandle; 3])>,
    /// The shared split-sum products last handed to the worker.
    products_given: Option<std::sync::Arc<crate::trace::split_sum::SplitSum>>,
    /// The map's lights extracted (with `extracted_lights`), and the job extracting them.
    pub extraction: Option<Extraction>,
    extraction_job: Option<Job<Extraction>>,
}

impl PreviewPanel {
    pub fn new(settings: PreviewSettings) -> PreviewPanel {
        PreviewPanel {
            settings,
            worker: None,
            reference_job: None,
            textures: None,
            products_given: None,
            extraction: None,
            extraction_job: None,
        }
    }

    /// The extraction of map `id` when it is ready.
    fn extraction_of(&self, id: u64) -> Option<&Extraction> {
        self.extraction.as_ref().filter(|e| e.0 == id)
    }

    /// What the worker should show, from the state.
    pub fn request(&self, shared: &Shared) -> PreviewRequest {
        let p = &self.settings;
        let mut scene = shared.scene.current();
        if p.extracted_lights {
            if let Some(e) = self.extraction_of(shared.map_id()) {
                scene.lights = e.2.clone();
            }
        }
        PreviewRequest {
            scene,
            strategy: p.strategy,
            device: p.device,
            target_spp: p.target_spp.max(1),
            seed: 1,
            look: shared.look,
            error_metric: p.error_metric,
        }
    }

    /// Start the worker when first needed and hand it the current request while shown; hold
    /// it otherwise.
    fn sync(&mut self, shown: bool, shared: &mut Shared) {
        if !shown {
            if let Some(w) = &self.worker {
                w.pause(true);
            }
            return;
        }
        let Some(mut env) = shared.trace_env() else { return };
        let mut id = shared.map_id();
        if self.settings.extracted_lights {
            match self.extraction_of(id) {
                Some(e) => {
                    env = e.1.clone();
                    id |= EXTRACTED_ID_BIT;
                }
                None => {
                    if self.extraction_job.is_none() {
                        let map_env = env.clone();
                        self.extraction_job = Some(shared.jobs.spawn("extracting the lights", move |_| {
                            let det = crate::lights::detect(&map_env, crate::mapping::Layout::Equirect);
                            let suns: Vec<_> =
                                det.report.suns().into_iter().map(crate::scene::LightDesc::Sun).collect();
                            let note = if suns.is_empty() {
                                "no light found: the map is its own residual".to_string()
                            } else {
                                format!(
                                    "{} sun light(s) ({:.1}% of the power) over the residual",
                                    suns.len(),
                                    100.0 * det.report.lights.iter().map(|l| l.power_share).sum::<f64>()
                                )
                            };
                            Ok((id, Arc::new(det.residual(&map_env)), suns, note))
                        }));
                    }
                    return;
                }
            }
        }
        if self.worker.is_none() {
            let disabled = shared.no_gpu.then(|| "the GPU is turned off (--no-gpu)".to_string());
            self.worker = Some(Preview::start(shared.repaint_fn(), disabled));
        }
        let request = self.request(shared);
        if let Some(w) = &mut self.worker {
            w.pause(false);
            w.request(&request, id, &env);
            // A full bake of this map made in the Mips tab: its products replace the preview's own
            // (not for the extracted lights: the bake is of the map as it is).
            if let Some((products, note)) = shared.bakes.split_sum(id).filter(|_| id & EXTRACTED_ID_BIT == 0) {
                if !self.products_given.as_ref().is_some_and(|g| std::sync::Arc::ptr_eq(g, &products)) {
                    self.products_given = Some(products.clone());
                    w.use_products(id, products, note);
                }
            }
        }
    }

    pub fn render_reference(&mut self, shared: &mut Shared) {
        self.sync(true, shared);
        if let Some(w) = &self.worker {
            w.render_reference(self.settings.reference_spp);
        }
    }

    /// Load a reference EXR (None: ask with a dialog).
    pub fn load_reference(&mut self, shared: &mut Shared, path: std::path::PathBuf) {
        if self.reference_job.is_some() {
            return;
        }
        self.reference_job = Some(shared.jobs.spawn("reference", move |_| {
            let loaded = crate::io::load(&path, &crate::io::Limits::default()).map_err(JobError::from)?;
            Ok(Some((loaded.image, path.display().to_string())))
        }));
    }

    pub fn clear_reference(&self) {
        if let Some(w) = &self.worker {
            w.clear_reference();
        }
    }

    pub fn run_all(&mut self, shared: &mut Shared) {
        self.sync(true, shared);
        if let Some(w) = &self.worker {
            w.run_all(self.settings.sweep_seconds, self.settings.reference_spp);
        }
    }

    /// Stop a reference render or a strategy sweep.
    pub fn cancel(&self) {
        if let Some(w) = &self.worker {
            w.cancel();
        }
    }

    /// Screenshot mode's report of the preview's throughput.
    pub fn report_for_screenshot(&self) {
        if let Some(s) = self.worker.as_ref().and_then(|w| w.status.lock().ok()) {
            eprintln!(
                "envscope: preview {} spp, {:.2} M samples/s over {:.2} s of compute on {}",
                s.spp,
                s.samples_per_second / 1e6,
                s.compute_seconds,
                s.device
            );
        }
    }

    /// Upload the worker's latest images when they changed.
    fn textures(&mut self, ctx: &egui::Context) -> Option<[TextureHandle; 3]> {
        let status = self.worker.as_ref()?.status.clone();
        let (version, images) = {
            let s = status.lock().ok()?;
            (s.version, s.images.clone())
        };
        if let Some((v, t)) = &self.textures {
            if *v == version {
                return Some(t.clone());
            }
        }
        let img = images?;
        let load = |name: &str, rgba: &[u8]| {
            let max_side = ctx.input(|i| i.max_texture_side);
            ctx.load_texture(
                name,
                crate::app::widgets::fitted_image(img.width, img.height, rgba, max_side),
                egui::TextureOptions::LINEAR,
            )
        };
        let t = [load("preview trace", &img.trace), load("preview split", &img.split), load("preview diff", &img.diff)];
        self.textures = Some((version, t.clone()));
        Some(t)
    }
}

fn material_editor(ui: &mut egui::Ui, label: &str, m: &mut MaterialDesc) {
    ui.horizontal(|ui| {
        ui.label(label);
        match m {
            MaterialDesc::Diffuse { albedo } => {
                ui.label("diffuse albedo");
                ui.color_edit_button_rgb(albedo).on_hover_text("the Lambertian albedo (linear RGB)");
            }
            MaterialDesc::Conductor { alpha, roughness, f0 } => {
                let mut a = alpha.or(roughness.map(|r| r * r)).unwrap_or(0.0);
                let l = ui.label("conductor alpha");
                if ui
                    .add(egui::Slider::new(&mut a, 0.0..=1.0).logarithmic(true).smallest_positive(1e-4))
                    .labelled_by(l.id)
                    .on_hover_text("GGX alpha (roughness squared): 0 a mirror, 1 the roughest")
                    .changed()
                {
                    *alpha = Some(a);
                    *roughness = None;
                }
                ui.label("f0");
                ui.color_edit_button_rgb(f0).on_hover_text("reflectance at normal incidence (Schlick Fresnel)");
            }
        }
    });
}

/// A copy of what the panel reads from the worker's status.
#[derive(Default)]
struct StatusView {
    spp: u32,
    draft: bool,
    samples_per_second: f64,
    compute_seconds: f64,
    device: String,
    notice: Option<String>,
    notes: Vec<(bool, String, String)>,
    split_relmse: Option<f64>,
    split_flip: Option<f64>,
    split_against: &'static str,
    split_note: String,
    split_seconds: f64,
    reference: Option<String>,
    reference_relmse: Option<f64>,
    activity: Option<(String, f64)>,
    error: Option<String>,
}

impl StatusView {
    fn of(s: &PreviewStatus) -> StatusView {
        StatusView {
            spp: s.spp,
            draft: s.draft,
            samples_per_second: s.samples_per_second,
            compute_seconds: s.compute_seconds,
            device: s.device.clone(),
            notice: s.notice.clone(),
            notes: s.notes.iter().map(|n| (n.used, n.component.clone(), n.reason.clone())).collect(),
            split_relmse: s.split_relmse,
            split_flip: s.split_flip,
            split_against: s.split_against,
            split_note: s.split_note.clone(),
            split_seconds: s.split_seconds,
            reference: s.reference.as_ref().map(|r| {
                let spp = r.spp.map_or(String::new(), |n| format!(", {n} spp"));
                let secs = r.seconds.map_or(String::new(), |t| format!(", {t:.1} s"));
                format!("{}{spp}{secs}", r.source)
            }),
            reference_relmse: s.reference_relmse,
            activity: s.activity.clone(),
            error: s.error.clone(),
        }
    }
}

/// The scene's materials and environment scale, edited in place.
fn material_controls(ui: &mut egui::Ui, shared: &mut Shared) {
    ui.separator();
    ui.heading("Materials");
    let mut scene = shared.scene.edited.clone();
    for (i, s) in scene.spheres.iter_mut().enumerate() {
        material_editor(ui, &format!("sphere {}", i + 1), &mut s.material);
    }
    if let Some(g) = &mut scene.ground {
        material_editor(ui, "ground", &mut g.material);
    }
    let l = ui.label("environment scale");
    ui.add(egui::Slider::new(&mut scene.env.scale, 0.0..=8.0))
        .labelled_by(l.id)
        .on_hover_text("the map's radiance is multiplied by this in both renders");
    if scene != shared.scene.edited && scene.materials().len() == shared.scene.edited.materials().len() {
        shared.push(Command::SetPreviewScene(Box::new(scene)));
    }
}

/// The reference and the strategy sweep: settings into `p`, actions as commands.
fn error_controls(ui: &mut egui::Ui, shared: &mut Shared, st: &StatusView, p: &mut PreviewSettings) {
    ui.separator();
    ui.heading("Error against time");
    ui.horizontal(|ui| {
        let l = ui.label("reference spp");
        ui.add(egui::DragValue::new(&mut p.reference_spp).range(16..=1 << 20))
            .labelled_by(l.id)
            .on_hover_text("samples per pixel of the MIS reference render");
    });
    ui.horizontal(|ui| {
        let l = ui.label("seconds per strategy");
        ui.add(egui::DragValue::new(&mut p.sweep_seconds).range(0.1..=120.0).speed(0.1))
            .labelled_by(l.id)
            .on_hover_text("compute seconds each strategy renders for in the sweep");
    });
    ui.horizontal_wrapped(|ui| {
        if ui.button("Render reference").on_hover_text("a MIS reference of this view, in the background").clicked() {
            shared.push(Command::RenderReference);
        }
        if ui.button("Load reference…").on_hover_text("an EXR or HDR render of this view at the same size").clicked()
        {
            shared.push(Command::LoadReference(None));
        }
        if ui
            .add_enabled(st.reference.is_some(), egui::Button::new("Clear"))
            .on_hover_text("drop the reference (errors then compare split-sum with the running image)")
            .clicked()
        {
            shared.push(Command::ClearReference);
        }
    });
    if ui
        .button(format!("Run every strategy ({} s each)", p.sweep_seconds))
        .on_hover_text("relMSE against compute seconds for each strategy on this view, plotted together")
        .clicked()
    {
        shared.push(Command::RunAllStrategies);
    }
    if let Some((label, f)) = &st.activity {
        ui.horizontal(|ui| {
            ui.add(egui::ProgressBar::new(*f as f32).desired_width(160.0).text(label.as_str()));
            if ui.button("Cancel").on_hover_text("stop the reference or the sweep").clicked() {
                shared.push(Command::CancelPreviewWork);
            }
        });
    }
    match &st.reference {
        Some(r) => ui.label(format!("reference: {r}")),
        None => ui.label("no reference yet: render one (MIS) or load an EXR of the same size"),
    };
}

/// What traces and how fast, and the errors so far.
fn status_line(ui: &mut egui::Ui, st: &StatusView, strategy: LightStrategy, stable: bool) {
    // Two rows that never wrap (items past the edge are clipped, the device is on hover), so
    // the images below stay put while the numbers change.
    let item = |ui: &mut egui::Ui, text: String| ui.add(egui::Label::new(text).wrap_mode(egui::TextWrapMode::Extend));
    ui.horizontal(|ui| {
        ui.add(egui::Label::new(egui::RichText::new(strategy.name()).strong()).wrap_mode(egui::TextWrapMode::Extend))
            .on_hover_text("light-sampling strategy (S: the next one)");
        ui.separator();
        if st.draft {
            item(ui, "draft".to_string())
                .on_hover_text("the camera is moving: one path per 2x2 pixels until it stops for 40 ms");
        } else {
            item(ui, format!("{} spp", st.spp));
        }
        if !stable {
            ui.separator();
            item(ui, format!("{:.2} M samples/s", st.samples_per_second / 1e6)).on_hover_text(&st.device);
            ui.separator();
            item(ui, format!("{:.2} s of compute", st.compute_seconds));
            ui.separator();
            let device = if st.device.starts_with("wgpu") { "GPU" } else { "CPU" };
            item(ui, device.to_string()).on_hover_text(&st.device);
        }
    });
    ui.horizontal(|ui| {
        let mut any = false;
        if let Some(e) = st.split_relmse {
            item(ui, format!("split-sum vs {}: relMSE {e:.3e}", st.split_against));
            any = true;
        }
        if let Some(f) = st.split_flip {
            ui.separator();
            item(ui, format!("FLIP {f:.4}"));
            any = true;
        }
        if let Some(e) = st.reference_relmse {
            ui.separator();
            item(ui, format!("path traced vs reference: relMSE {e:.3e}"));
            any = true;
        }
        if !any {
            ui.weak("no error figures yet");
        }
    });
}

/// The error image's colour scale under it.
fn error_legend(ui: &mut egui::Ui, width: f32, metric: SplitErrorMetric) {
    let (rect, _) = ui.allocate_exact_size(Vec2::new(width, 50.0), Sense::hover());
    let bar = egui::Rect::from_min_size(rect.left_top() + Vec2::new(8.0, 20.0), Vec2::new(width - 16.0, 8.0));
    let painter = ui.painter_at(rect);
    match metric {
        SplitErrorMetric::RelMse => {
            let (lo, hi) = crate::trace::compare::HEATMAP_LOG10_RANGE;
            let ticks = [0.0f32, 0.5, 1.0]
                .map(|t| (t, crate::app::widgets::fmt_log10_tick((lo + t * (hi - lo)) as f64)))
                .to_vec();
            let colour = |t: f32| crate::tonemap::to_u8(crate::tonemap::inferno(t));
            crate::app::widgets::paint_ramp(&painter, bar, &colour, &ticks, "per-pixel relMSE");
        }
        SplitErrorMetric::Flip => {
            let ramp = crate::trace::flip::magma_ramp(64);
            let colour = move |t: f32| ramp[((t * 63.0).round() as usize).min(63)];
            let ticks = vec![(0.0, "0".to_string()), (0.5, "0.5".to_string()), (1.0, "1".to_string())];
            crate::app::widgets::paint_ramp(&painter, bar, &colour, &ticks, "FLIP");
        }
    }
}

/// relMSE against compute seconds: the running accumulation and every finished sweep curve.
fn error_plot(
    ui: &mut egui::Ui,
    live: &[(f64, f64)],
    curves: &[crate::model::preview::Curve],
    strategy: LightStrategy,
) {
    egui_plot::Plot::new("live error")
        .height(ui.available_height().max(120.0))
        .legend(egui_plot::Legend::default())
        .x_axis_label("compute seconds (log scale)")
        .y_axis_label("relMSE vs reference (log scale)")
        .x_axis_formatter(|m, _| crate::app::widgets::fmt_log10_tick(m.value))
        .y_axis_formatter(|m, _| crate::app::widgets::fmt_log10_tick(m.value))
        .show(ui, |plot| {
            let log = |pts: &[(f64, f64)]| -> Vec<[f64; 2]> {
                pts.iter().filter(|p| p.0 > 0.0 && p.1 > 0.0).map(|p| [p.0.log10(), p.1.log10()]).collect()
            };
            for c in curves {
                plot.line(egui_plot::Line::new(c.label.clone(), log(&c.points)).color(strategy_colour(c.strategy)));
            }
            if !live.is_empty() {
                plot.line(
                    egui_plot::Line::new(format!("running: {strategy}"), log(live)).color(Color32::WHITE).width(2.0),
                );
            }
        });
}

impl Panel for PreviewPanel {
    fn id(&self) -> PanelId {
        PanelId::Preview
    }

    fn poll(&mut self, shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.reference_job) {
            Some(Ok(Some((img, source)))) => {
                if let Some(w) = &self.worker {
                    w.load_reference(img, source);
                }
            }
            Some(Ok(None)) => {}
            Some(Err(e)) => shared.job_ended("reference not loaded", e),
            None => {}
        }
        match take_finished(&mut self.extraction_job) {
            Some(Ok(e)) => self.extraction = Some(e),
            Some(Err(e)) => {
                shared.job_ended("lights not extracted; the preview shows the map as it is", e);
                self.settings.extracted_lights = false;
            }
            None => {}
        }
        self.sync(shown, shared);
    }

    fn busy(&self, shown: bool) -> bool {
        self.extraction_job.is_some() || (shown && self.worker.as_ref().is_some_and(|w| w.busy()))
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        // A short accumulation and a reference, so the error plot has points.
        self.settings.target_spp = 64;
        self.settings.reference_spp = 256;
        shared.push(Command::RenderReference);
    }

    fn has_first_result(&self) -> bool {
        self.worker.as_ref().is_some_and(|w| w.status.lock().is_ok_and(|s| s.images.is_some() && s.spp > 0))
    }

    fn has_content(&self) -> bool {
        self.worker
            .as_ref()
            .is_some_and(|w| w.status.lock().is_ok_and(|s| s.done && s.activity.is_none() && s.reference.is_some()))
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("Live preview");
        let mut p = self.settings.clone();
        let mut scene_name = shared.scene.name.clone();
        egui::Grid::new("preview options").num_columns(2).show(ui, |ui| {
            let scene_label = ui.label("scene");
            egui::ComboBox::from_id_salt("preview scene")
                .selected_text(&scene_name)
                .show_ui(ui, |ui| {
                    for (name, _) in BUILTIN {
                        ui.selectable_value(&mut scene_name, name.to_string(), name);
                    }
                })
                .response
                .labelled_by(scene_label.id)
                .on_hover_text("a built-in scene: its materials and camera as shipped");
            ui.end_row();
            ui.label("device");
            ui.horizontal(|ui| {
                ui.selectable_value(&mut p.device, Device::Gpu, Device::Gpu.name())
                    .on_hover_text("the wgpu path tracer (the CPU tracer runs where no adapter works, and says so)");
                ui.selectable_value(&mut p.device, Device::Cpu, Device::Cpu.name())
                    .on_hover_text("the CPU reference tracer, on every core");
            });
            ui.end_row();
            let strategy_label = ui.label("strategy");
            egui::ComboBox::from_id_salt("preview strategy")
                .selected_text(p.strategy.name())
                .show_ui(ui, |ui| {
                    for s in LightStrategy::ALL {
                        ui.selectable_value(&mut p.strategy, s, s.name()).on_hover_text(widgets::light_strategy_tip(s));
                    }
                })
                .response
                .labelled_by(strategy_label.id)
                .on_hover_text(format!("{} (S: the next one)", widgets::light_strategy_tip(p.strategy)));
            ui.end_row();
            let l = ui.label("stop at spp");
            ui.add(egui::Slider::new(&mut p.target_spp, 1..=65536).logarithmic(true))
                .labelled_by(l.id)
                .on_hover_text("the accumulation stops at this many samples per pixel");
            ui.end_row();
            ui.label("split-sum error");
            ui.horizontal(|ui| {
                for m in [SplitErrorMetric::RelMse, SplitErrorMetric::Flip] {
                    ui.selectable_value(&mut p.error_metric, m, m.name()).on_hover_text(match m {
                        SplitErrorMetric::RelMse => "per-pixel relMSE, log scale (inferno)",
                        SplitErrorMetric::Flip => "NVIDIA's HDR-FLIP error map, 0..1 (magma)",
                    });
                }
            });
            ui.end_row();
        });
        if scene_name != shared.scene.name {
            shared.push(Command::PickScene(scene_name));
        }
        ui.checkbox(&mut p.extracted_lights, "light by the extracted lights").on_hover_text(
            "the map's lights (envscope lights) as sun lights, sampled exactly, over the map without them; \
             the split-sum products carry the same suns",
        );
        if p.extracted_lights {
            match self.extraction_of(shared.map_id()) {
                Some(e) => ui.label(&e.3),
                None => ui.label("extracting the lights…"),
            };
        }
        ui.label("drag the left image to orbit, scroll to dolly");
        if ui.button("Reset camera").on_hover_text("the scene's own camera").clicked() {
            shared.push(Command::SetOrbit(Orbit::from_scene(&shared.scene.edited)));
        }
        material_controls(ui, shared);
        let st = match self.worker.as_ref().map(|w| w.status.clone()) {
            Some(status) => status.lock().map(|s| StatusView::of(&s)).unwrap_or_default(),
            None => {
                if p != self.settings {
                    shared.push(Command::SetPreviewSettings(p));
                }
                return;
            }
        };
        error_controls(ui, shared, &st, &mut p);
        if p != self.settings {
            shared.push(Command::SetPreviewSettings(p));
        }
        ui.separator();
        ui.heading("Plan");
        for n in &st.notes {
            ui.label(format!("{} {}: {}", if n.0 { "used" } else { "skipped" }, n.1, n.2));
        }
        if !st.split_note.is_empty() {
            if shared.stable_for_snapshots {
                ui.label(&st.split_note);
            } else {
                ui.label(format!("{} in {:.2} s", st.split_note, st.split_seconds));
            }
        }
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(status) = self.worker.as_ref().map(|w| w.status.clone()) else {
            ui.centered_and_justified(|ui| ui.label("starting the preview…"));
            return;
        };
        let st = status.lock().map(|s| StatusView::of(&s)).unwrap_or_default();
        let stable = shared.stable_for_snapshots;
        status_line(ui, &st, self.settings.strategy, stable);
        if let Some(n) = &st.notice {
            egui::Frame::new().fill(Color32::from_rgb(110, 80, 20)).inner_margin(6.0).show(ui, |ui| {
                ui.colored_label(Color32::WHITE, n);
            });
        }
        if let Some(e) = &st.error {
            egui::Frame::new().fill(Color32::from_rgb(110, 30, 30)).inner_margin(6.0).show(ui, |ui| {
                ui.colored_label(Color32::WHITE, e);
            });
        }
        let Some([trace, split, diff]) = self.textures(ui.ctx()) else {
            ui.centered_and_justified(|ui| {
                ui.label("preparing the scene (baking split-sum products, uploading the map)…")
            });
            return;
        };
        let aspect = trace.size_vec2().y / trace.size_vec2().x.max(1.0);
        let avail = ui.available_size();
        let w = ((avail.x - 24.0) / 3.0).max(64.0);
        let h = w * aspect;
        let mut orbit = shared.scene.orbit;
        ui.horizontal(|ui| {
            ui.vertical(|ui| {
                ui.label("path traced");
                let r = ui.add(
                    egui::Image::new((trace.id(), Vec2::new(w, h)))
                        .alt_text("path-traced preview")
                        .sense(Sense::click_and_drag()),
                );
                if r.dragged() {
                    let d = r.drag_delta();
                    orbit.yaw_deg += d.x * 0.4;
                    orbit.pitch_deg = (orbit.pitch_deg + d.y * 0.4).clamp(-89.0, 89.0);
                }
                if r.hovered() {
                    let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                    if scroll != 0.0 {
                        orbit.distance = (orbit.distance * (-scroll * 0.002).exp()).clamp(0.05, 1e4);
                    }
                }
            });
            ui.vertical(|ui| {
                ui.label("split-sum (same view)");
                ui.add(egui::Image::new((split.id(), Vec2::new(w, h))).alt_text("split-sum preview"));
            });
            ui.vertical(|ui| {
                let against = if st.split_against.is_empty() { "path traced" } else { st.split_against };
                let hover = match self.settings.error_metric {
                    SplitErrorMetric::RelMse => format!(
                        "per-pixel relMSE of split-sum against the {against} image, inferno on log10 from 1e-6 to 1"
                    ),
                    SplitErrorMetric::Flip => format!(
                        "HDR-FLIP of split-sum against the {against} image (NVIDIA's FLIP, 67 pixels per degree), \
                         magma from 0 to 1"
                    ),
                };
                ui.label(format!("split-sum error ({})", self.settings.error_metric.name())).on_hover_text(hover);
                ui.add(egui::Image::new((diff.id(), Vec2::new(w, h))).alt_text("split-sum error image"));
                error_legend(ui, w, self.settings.error_metric);
            });
        });
        if orbit != shared.scene.orbit {
            shared.push(Command::SetOrbit(orbit));
        }
        let (live, curves) = status.lock().map(|s| (s.live.clone(), s.curves.clone())).unwrap_or_default();
        if live.is_empty() && curves.is_empty() {
            ui.label("relMSE against time appears here once a reference exists");
            return;
        }
        if !stable {
            error_plot(ui, &live, &curves, self.settings.strategy);
        }
    }
}
