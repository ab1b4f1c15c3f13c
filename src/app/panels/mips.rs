//! The Mips panel: bake the split-sum products of the loaded map on a job (the bake options of
//! `envscope bake`), browse each specular mip with its roughness (and the irradiance cube) as a
//! cross, the six faces or equirect under the viewer's exposure and tone map, read each
//! product's time and error against its brute-force reference, see the bake plan for the
//! current scene (what was skipped and why) and export the files. "Open bake…" loads another
//! baker's cube (KTX2 or DDS) beside it: its levels can be shown like envscope's own, and both
//! are graded as an engine reads them (`bake::grade`), level by level, in one table.

use crate::app::shortcuts::{keys_of, Action};
use crate::app::widgets::{self, FULL_UV};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::bake::plan::{Product, SceneNeeds};
use crate::bake::prefilter::mip_roughness;
use crate::bake::run::{GltfOutcome, ProductError};
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::model::bake::{
    error_summary, first_product, product_image, run_bake, run_export, run_open_bake, strip_image, BakeDeviceChoice,
    BakeResult, BakeSettings, MipLayout, MipProduct, OpenedBake, PlanFor,
};
use crate::model::display;
use crate::model::jobs::{take_finished, Job};
use eframe::egui::{self, Color32, Pos2, Sense, TextureHandle, Vec2};
use std::path::PathBuf;
use std::sync::Arc;

/// The app's GPU baker, opened on first use and kept (or why none could be opened).
fn gpu_baker() -> Result<Arc<dyn crate::bake::device::BakeDevice>, String> {
    static BAKER: std::sync::OnceLock<Result<Arc<crate::gpu::bake::GpuBaker>, String>> = std::sync::OnceLock::new();
    BAKER
        .get_or_init(|| crate::gpu::bake::GpuBaker::open().map(Arc::new))
        .clone()
        .map(|b| b as Arc<dyn crate::bake::device::BakeDevice>)
}

/// A texture on screen and the HDR image it shows.
type ShownTexture = (TextureHandle, Arc<HdrImage>);

/// An export: the folder and what was written into it.
pub type Exported = (PathBuf, crate::bake::run::Exported);

pub struct MipsPanel {
    pub settings: BakeSettings,
    pub layout: MipLayout,
    pub result: Option<Arc<BakeResult>>,
    /// Which product is shown.
    pub product: MipProduct,
    /// The last export.
    pub exported: Option<Exported>,
    /// Another baker's cube and the grades of both bakes.
    pub opened: Option<Arc<OpenedBake>>,
    job: Option<Job<BakeResult>>,
    export_job: Option<Job<Option<Exported>>>,
    open_job: Option<Job<Option<OpenedBake>>>,
    /// Show envscope's level and the opened cube's level of the same index side by side.
    pub side_by_side: bool,
    /// The textures on screen (at most two: side by side), their keys and the HDR images they
    /// show (for the readout).
    textures: Vec<(String, TextureHandle, Arc<HdrImage>)>,
}

impl MipsPanel {
    pub fn new(settings: BakeSettings, layout: MipLayout) -> MipsPanel {
        MipsPanel {
            settings,
            layout,
            result: None,
            product: MipProduct::Specular(0),
            exported: None,
            opened: None,
            job: None,
            export_job: None,
            open_job: None,
            side_by_side: true,
            textures: Vec::new(),
        }
    }

    /// Bake the loaded map with the panel's options, planned as the settings say.
    pub fn bake(&mut self, shared: &mut Shared) {
        let Some(map) = shared.map.clone() else { return };
        let options = self.settings.options();
        let scene = match self.settings.plan_for {
            PlanFor::Everything => None,
            PlanFor::CurrentScene => Some((shared.scene.name.clone(), SceneNeeds::from_scene(&shared.scene.current()))),
        };
        let device = match self.settings.device {
            BakeDeviceChoice::Cpu => None,
            BakeDeviceChoice::Gpu if shared.no_gpu => Some(Err("the GPU is turned off (--no-gpu)".to_string())),
            BakeDeviceChoice::Gpu => Some(Ok(())),
        };
        self.job = Some(shared.jobs.spawn("bake", move |pr| {
            // The GPU baker opens on the job's thread (an adapter and three pipelines), once.
            let device = device.map(|d| d.and_then(|()| gpu_baker()));
            run_bake(&map, options, scene, pr, device)
        }));
    }

    /// Export the bake into `dir`.
    pub fn export(&mut self, shared: &mut Shared, dir: PathBuf) {
        let (Some(b), None) = (self.result.clone(), &self.export_job) else { return };
        self.export_job =
            Some(shared.jobs.spawn("export", move |_| run_export(&b, &dir).map(|files| Some((dir, files)))));
    }

    /// Open another baker's cube at `path` and grade it with the bake.
    pub fn open_bake(&mut self, shared: &mut Shared, path: PathBuf) {
        let Some(map) = shared.map.clone() else { return };
        let own = self.result.as_ref().map(|r| r.baked.clone());
        self.open_job = Some(shared.jobs.spawn("grade bake", move |pr| run_open_bake(&map, path, own, pr).map(Some)));
    }

    pub fn show(&mut self, product: MipProduct, layout: MipLayout) {
        self.product = product;
        self.layout = layout;
    }

    /// `product` as a texture and the HDR image it shows.
    fn texture(
        &mut self,
        ctx: &egui::Context,
        look: &display::Look,
        product: MipProduct,
    ) -> Option<(TextureHandle, Arc<HdrImage>)> {
        let result = self.result.as_ref()?;
        let key = format!(
            "{}-{:p}-{:?}-{:?}-{:?}-{:?}",
            result.map_id,
            Arc::as_ptr(&result.baked),
            self.opened.as_ref().map(Arc::as_ptr),
            product,
            self.layout,
            look
        );
        if let Some((_, t, img)) = self.textures.iter().find(|(k, _, _)| *k == key) {
            return Some((t.clone(), img.clone()));
        }
        let img = match (product, &self.opened) {
            (MipProduct::Opened(m), Some(o)) => strip_image(&o.level(m)?, self.layout)?,
            _ => product_image(&result.baked, product, self.layout)?,
        };
        let img = Arc::new(img);
        let rgba = display::to_rgba8(&img, None, look);
        let t = widgets::texture(ctx, &format!("mip {}", self.textures.len()), img.width(), img.height(), &rgba);
        if self.textures.len() >= 2 {
            drop(self.textures.remove(0));
        }
        self.textures.push((key, t.clone(), img.clone()));
        Some((t, img))
    }

    /// What is drawn: the shown product, and beside it the other bake's level of the same
    /// index when a cube is opened and side by side is on.
    pub fn shown_products(&self) -> Vec<MipProduct> {
        let pair = match (self.product, &self.opened) {
            (MipProduct::Specular(m) | MipProduct::Opened(m), Some(_)) if self.side_by_side => {
                Some([MipProduct::Specular(m), MipProduct::Opened(m)])
            }
            _ => None,
        };
        pair.map_or_else(|| vec![self.product], |p| p.to_vec())
    }
}

/// The grade of envscope's bake and the opened one, level by level: median error and worst
/// ratio as an engine reads them.
fn grade_table(ui: &mut egui::Ui, o: &OpenedBake, stable: bool) {
    let name = o.path.file_name().unwrap_or_default().to_string_lossy().to_string();
    ui.strong(format!("Grade: seamless bilinear reads at {} random directions vs brute force", o.directions));
    ui.label(format!("other: {name}, {}; roughness from {}", o.grade.texture, o.grade.roughness_from));
    for w in &o.texture.warnings {
        ui.colored_label(Color32::from_rgb(220, 170, 70), format!("read leniently: {w}"));
    }
    egui::Grid::new("grade").num_columns(8).striped(true).show(ui, |ui| {
        for h in ["level", "envscope r", "median", "worst", "other r", "median", "worst", "at sun (envscope / other)"] {
            ui.label(h);
        }
        ui.end_row();
        let levels = o.grade.levels.len().max(o.own.iter().map(|g| g.level + 1).max().unwrap_or(0));
        let pct = |v: f64| format!("{:.2}%", 100.0 * v);
        let sun = |g: Option<&crate::bake::grade::LevelGrade>| {
            g.and_then(|g| g.sun).map_or("-".to_string(), |s| format!("{:.3}", s.ratio))
        };
        for m in 0..levels {
            let own = o.own.iter().find(|g| g.level == m);
            let other = o.grade.levels.get(m);
            let r =
                |g: Option<&crate::bake::grade::LevelGrade>| g.map_or("-".into(), |g| format!("{:.3}", g.roughness));
            ui.monospace(m.to_string());
            ui.monospace(r(own));
            ui.monospace(own.map_or("-".into(), |g| pct(g.median_rel_error)));
            ui.monospace(own.map_or("-".into(), |g| format!("{:.3}", g.worst_ratio)));
            ui.monospace(r(other));
            ui.monospace(other.map_or("-".into(), |g| pct(g.median_rel_error)));
            ui.monospace(other.map_or("-".into(), |g| format!("{:.3}", g.worst_ratio)));
            ui.monospace(format!("{} / {}", sun(own), sun(other)));
            ui.end_row();
        }
    });
    if !stable {
        ui.label(format!("graded in {:.2} s", o.grade.seconds));
    }
    ui.label("worst ratio: baked / true luminance at the direction farthest from 1 (0.5 reads 2x too dark)");
}

/// Each product's time and error, and the plan.
fn reports(ui: &mut egui::Ui, result: &BakeResult, stable: bool) {
    // Side by side where both tables fit, one above the other in a narrow window.
    if ui.available_width() >= REPORTS_SIDE_BY_SIDE_WIDTH {
        // The products table at its own width (six columns), the plan wrapping in the rest.
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                // The note under the table wraps at the table's width, leaving the rest to the plan.
                ui.set_max_width(PRODUCTS_TABLE_WIDTH);
                products_table(ui, result, stable)
            });
            ui.separator();
            ui.vertical(|ui| plan_table(ui, result));
        });
    } else {
        products_table(ui, result, stable);
        ui.separator();
        plan_table(ui, result);
    }
}

/// Width of the products table beside the plan.
const PRODUCTS_TABLE_WIDTH: f32 = 440.0;

/// Below this width the products and plan tables are stacked.
const REPORTS_SIDE_BY_SIDE_WIDTH: f32 = 760.0;

fn products_table(ui: &mut egui::Ui, result: &BakeResult, stable: bool) {
    let baked = &result.baked;
    {
        ui.strong("Products: time and error vs brute force");
        if stable {
            // The adapter's name differs between machines: its kind only.
            let kind = baked.device.split([':', ' ']).next().unwrap_or_default();
            ui.label(format!("baked on {kind}, planned for {}", result.planned_for));
        } else {
            ui.label(format!(
                "bake total {:.2} s on {}, planned for {}",
                baked.seconds, baked.device, result.planned_for
            ));
        }
        if let Some(why) = &result.fallback {
            ui.colored_label(Color32::from_rgb(220, 170, 70), why);
        }
        if let Some(split) = &baked.split_lights {
            ui.label(format!("split lights: {}", split.note));
        }
        egui::Grid::new("products").num_columns(6).striped(true).show(ui, |ui| {
            ui.label("product");
            ui.label("seconds");
            ui.label("mean err");
            ui.label("max err");
            ui.label("lookup med").on_hover_text(
                "the mip read as an engine reads it: median relative error of seamless bilinear lookups at 256 \
                 random directions",
            );
            ui.label("worst").on_hover_text(
                "the lookup farthest from the truth, as baked / true luminance (0.5: reads 2x too dark)",
            );
            ui.end_row();
            for r in &baked.reports {
                let (mean, max) = error_summary(r);
                ui.label(r.product.to_string());
                ui.monospace(if stable { "-".to_string() } else { format!("{:.3}", r.seconds) });
                ui.monospace(mean);
                ui.monospace(max);
                match &r.error {
                    Some(ProductError::Specular(e)) => {
                        ui.monospace(format!("{:.2}%", 100.0 * e.lookup_median_relative_error));
                        ui.monospace(format!("{:.3}x", e.lookup_worst_ratio))
                            .on_hover_text(format!("at direction {:?}", e.lookup_worst_direction));
                    }
                    _ => {
                        ui.monospace("-");
                        ui.monospace("-");
                    }
                }
                ui.end_row();
            }
        });
        ui.label(
            "mean/max: relative luminance at 65 fixed directions vs the integral over every texel; lookups: \
             seamless bilinear reads at random directions",
        );
    }
}

fn plan_table(ui: &mut egui::Ui, result: &BakeResult) {
    let baked = &result.baked;
    {
        ui.strong("Plan");
        egui::Grid::new("plan").num_columns(2).striped(true).show(ui, |ui| {
            for e in &baked.plan.entries {
                let (mark, colour) = if e.needed {
                    ("baked", Color32::from_rgb(90, 190, 110))
                } else {
                    ("skipped", Color32::from_rgb(220, 170, 70))
                };
                ui.colored_label(colour, format!("{mark}: {}", e.product));
                ui.add(egui::Label::new(&e.reason).wrap());
                ui.end_row();
            }
        });
    }
}

impl Panel for MipsPanel {
    fn id(&self) -> PanelId {
        PanelId::Mips
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(b)) if b.map_id == shared.map_id() => {
                if let Some(why) = &b.fallback {
                    shared.toast("baked on the CPU".to_string(), Some(why.clone()), true);
                }
                shared.bakes.add_bake(&b);
                self.product = first_product(&b.baked);
                self.result = Some(Arc::new(b));
                // A cube opened before this bake was graded against the previous one (or none):
                // grade it again beside the new bake.
                if let Some(o) = &self.opened {
                    shared.push(Command::OpenBake(Some(o.path.clone())));
                }
            }
            Some(Ok(_)) => {}
            Some(Err(e)) => shared.job_ended("bake failed", e),
            None => {}
        }
        match take_finished(&mut self.open_job) {
            Some(Ok(Some(o))) if o.map_id == shared.map_id() => {
                let worst = o.grade.levels.iter().map(|g| g.median_rel_error).fold(0.0, f64::max);
                // A regrade of the same file (after a new bake) updates the table quietly.
                let again = self.opened.as_ref().is_some_and(|p| p.path == o.path);
                if !again {
                    shared.toast(
                        format!("graded {}: {}", o.path.display(), o.grade.texture),
                        Some(format!("worst level median error {:.1}%; its levels are under Show", 100.0 * worst)),
                        false,
                    );
                }
                self.opened = Some(Arc::new(o));
            }
            Some(Ok(_)) => {}
            Some(Err(e)) => shared.job_ended("opening the bake failed", e),
            None => {}
        }
        match take_finished(&mut self.export_job) {
            Some(Ok(Some((dir, out)))) => {
                let clamped: Vec<String> = out.clamped.iter().map(|(p, o)| format!("{p}: {o}")).collect();
                let detail = (!clamped.is_empty())
                    .then(|| format!("{}; export as 32-bit float to keep them", clamped.join("; ")));
                shared.toast(format!("exported {} files to {}", out.files.len(), dir.display()), detail, false);
                self.exported = Some((dir, out));
            }
            Some(Ok(None)) => {}
            Some(Err(e)) => shared.job_ended("export failed", e),
            None => {}
        }
    }

    fn map_loaded(&mut self, _shared: &mut Shared) {
        self.result = None;
        self.job = None;
        self.opened = None;
        self.open_job = None;
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        // A smaller bake than the default so the debug build's screenshot is quick, planned
        // for the balls scene so the shot shows levels left out and why (the Bake command
        // waits for the map to load).
        self.settings.size = 128;
        self.settings.samples = 32;
        self.settings.plan_for = PlanFor::CurrentScene;
        shared.push(Command::Bake);
    }

    fn has_content(&self) -> bool {
        self.result.is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("Bake");
        let mut s = self.settings.clone();
        let scene_name = shared.scene.name.clone();
        egui::Grid::new("bake options").num_columns(2).show(ui, |ui| {
            let plan_label = ui.label("plan for");
            egui::ComboBox::from_id_salt("plan for")
                .selected_text(match s.plan_for {
                    PlanFor::Everything => "everything".to_string(),
                    PlanFor::CurrentScene => format!("scene {scene_name}"),
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut s.plan_for, PlanFor::Everything, "everything")
                        .on_hover_text("every product at every level, for any material");
                    ui.selectable_value(
                        &mut s.plan_for,
                        PlanFor::CurrentScene,
                        format!("scene {scene_name} (Preview panel)"),
                    )
                    .on_hover_text("only what the scene's materials read; the plan says what it skipped and why");
                })
                .response
                .labelled_by(plan_label.id)
                .on_hover_text("what the bake is planned for");
            ui.end_row();
            widgets::pow2_row(ui, "face size", &mut s.size, 2..=10, "texels per cube face edge at mip 0");
            widgets::pow2_row(ui, "LUT size", &mut s.lut_size, 3..=9, "texels per side of the BRDF LUT");
            widgets::pow2_row(ui, "irradiance face", &mut s.irradiance_size, 1..=7, "face edge of the irradiance cube");
            let l = ui.label("mips (0: default)");
            ui.add(egui::Slider::new(&mut s.mips, 0..=12)).labelled_by(l.id).on_hover_text(
                "specular levels, roughness spread evenly from 0 to 1 (0: down to 16 px faces, at least 5 levels)",
            );
            ui.end_row();
            let l = ui.label("samples per texel");
            ui.add(egui::Slider::new(&mut s.samples, 1..=1024).logarithmic(true)).labelled_by(l.id).on_hover_text(
                "GGX samples per texel where a level's smooth rest is importance-sampled (levels past 2e9 \
                     texel pairs, faces of 512 px and up); the other levels are exact sums",
            );
            ui.end_row();
            let l = ui.label("LUT samples");
            ui.add(egui::Slider::new(&mut s.lut_samples, 16..=8192).logarithmic(true))
                .labelled_by(l.id)
                .on_hover_text("samples per texel of the BRDF LUT");
            ui.end_row();
            let device_label = ui.label("device");
            egui::ComboBox::from_id_salt("bake device")
                .selected_text(s.device.name())
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut s.device, BakeDeviceChoice::Cpu, "cpu")
                        .on_hover_text("the multithreaded CPU (the reference)");
                    ui.selectable_value(&mut s.device, BakeDeviceChoice::Gpu, "gpu").on_hover_text(
                        "wgpu compute on the best adapter; the CPU bakes instead, saying why, where none works",
                    );
                })
                .response
                .labelled_by(device_label.id)
                .on_hover_text("where mip 0, the glossy levels and the irradiance cube are computed");
            ui.end_row();
            ui.label("lights");
            ui.checkbox(&mut s.split_lights, "split off as disks").on_hover_text(
                "bake --split-lights: the map's lights (Viewer › Lights) taken out, the residual baked, each light \
                 added back as a uniform disk integrated exactly; errors still against the map as it is",
            );
            ui.end_row();
            let masking_label = ui.label("masking");
            egui::ComboBox::from_id_salt("bake masking")
                .selected_text(s.masking.name())
                .show_ui(ui, |ui| {
                    for m in Masking::ALL {
                        ui.selectable_value(&mut s.masking, m, m.name()).on_hover_text(widgets::masking_tip(m));
                    }
                })
                .response
                .labelled_by(masking_label.id)
                .on_hover_text(widgets::masking_tip(s.masking));
            ui.end_row();
        });
        if ui
            .add_enabled(shared.map.is_some(), egui::Button::new("Bake"))
            .on_hover_text(
                "bake in the background; the LUT and split-sum products then serve the LUT tab and the Preview",
            )
            .clicked()
        {
            shared.push(Command::Bake);
        }
        ui.separator();
        ui.heading("Export");
        ui.horizontal(|ui| {
            ui.label("KTX2, SH9 json, glTF (RGBD PNG faces), plus");
        });
        ui.horizontal(|ui| {
            ui.checkbox(&mut s.exr, "EXR").on_hover_text("each product as an EXR cross");
            ui.checkbox(&mut s.dds, "DDS").on_hover_text("RGBA16F DDS cubes with their mips");
            ui.checkbox(&mut s.bc6h, "BC6H")
                .on_hover_text("BC6H-compressed cubes too (1 byte a texel), with their error");
            ui.checkbox(&mut s.float32, "32-bit float").on_hover_text("32-bit float instead of 16-bit half");
        });
        if s != self.settings {
            shared.push(Command::SetBakeSettings(s));
        }
        if ui
            .add_enabled(self.result.is_some(), egui::Button::new("Export…"))
            .on_hover_text(format!("write the bake into a folder ({})", keys_of(Action::Export)))
            .on_disabled_hover_text("bake first")
            .clicked()
        {
            shared.push(Command::ExportBake(None));
        }
        if let Some((dir, out)) = &self.exported {
            ui.label(format!("{} files written to {}", out.files.len(), dir.display()));
            for (product, over) in &out.clamped {
                ui.colored_label(Color32::from_rgb(220, 170, 70), format!("{product}: {over}"));
            }
            match &out.gltf {
                Some(GltfOutcome::Written(g)) => {
                    ui.label(format!(
                        "glTF: {} RGBD PNGs, {} levels to {} px, {:.2} s, mean error {:.2}%",
                        g.images.len(),
                        g.levels,
                        g.lowest_face,
                        g.encode_seconds,
                        100.0 * g.mean_relative_error
                    ));
                    if g.clamped_texels > 0 {
                        ui.colored_label(
                            Color32::from_rgb(220, 170, 70),
                            format!(
                                "glTF: {} texels above RGBD's {} clamped ({:.2}% of the power; brightest {:.0})",
                                g.clamped_texels,
                                crate::bake::gltf::RGBD_MAX,
                                100.0 * g.clamped_power_share,
                                g.brightest
                            ),
                        );
                    }
                }
                Some(GltfOutcome::Skipped { skipped }) => {
                    ui.label(format!("no glTF: {skipped}"));
                }
                None => {}
            }
            for r in &out.bc6h {
                ui.label(format!(
                    "{} BC6H: encode {:.2} s, PSNR (log2 Y) {}, mean error {:.2}%, at the brightest texel {:.2}%",
                    r.product,
                    r.encode_seconds,
                    r.psnr_log_luminance_db.map_or("exact".to_string(), |p| format!("{p:.1} dB")),
                    100.0 * r.mean_relative_error,
                    100.0 * r.max_relative_error_at_brightest
                ));
            }
        }
        ui.separator();
        ui.heading("Another baker");
        ui.label("a prefiltered cube from any baker (KTX2, DDS; or drop one here), graded beside this bake");
        if ui
            .add_enabled(shared.map.is_some() && self.open_job.is_none(), egui::Button::new("Open bake…"))
            .on_hover_text("grade another baker's cube against the brute-force truth, level by level")
            .clicked()
        {
            shared.push(Command::OpenBake(None));
        }
        if let Some(o) = &self.opened {
            ui.label(format!("{}: {}", o.path.file_name().unwrap_or_default().to_string_lossy(), o.grade.texture));
        }
        let Some(result) = self.result.clone() else { return };
        let baked = &result.baked;
        ui.separator();
        ui.heading("Show");
        let mut product = self.product;
        ui.horizontal_wrapped(|ui| {
            for (m, mip) in baked.mips.iter().enumerate() {
                let label = if mip.is_some() { format!("mip {m}") } else { format!("mip {m} (skipped)") };
                let tip = match mip {
                    Some(mip) => format!("specular level {m}: roughness {:.3}, {} px faces", mip.roughness, mip.size),
                    None => "not baked: the plan left it out (see the plan below)".to_string(),
                };
                ui.selectable_value(&mut product, MipProduct::Specular(m), label).on_hover_text(tip);
            }
            if baked.irradiance.is_some() {
                ui.selectable_value(&mut product, MipProduct::Irradiance, "irradiance")
                    .on_hover_text("the cosine-convolved irradiance cube");
            }
        });
        if let Some(o) = &self.opened {
            ui.horizontal_wrapped(|ui| {
                ui.label("opened:");
                for m in 0..o.texture.levels.len() {
                    ui.selectable_value(&mut product, MipProduct::Opened(m), format!("level {m}"));
                }
            });
            ui.checkbox(&mut self.side_by_side, "side by side with envscope's mip")
                .on_hover_text("the opened level beside envscope's level of the same roughness");
        }
        let mut layout = self.layout;
        ui.horizontal(|ui| {
            for l in MipLayout::ALL {
                ui.selectable_value(&mut layout, l, l.name()).on_hover_text(match l {
                    MipLayout::Cross => "the six faces as a horizontal cross",
                    MipLayout::Faces => "the six faces in a row (+X -X +Y -Y +Z -Z)",
                    MipLayout::Equirect => "resampled to a longitude-latitude map",
                });
            }
        });
        if product != self.product || layout != self.layout {
            shared.push(Command::ShowMip(product, layout));
        }
        widgets::look_controls(ui, shared);
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(result) = self.result.clone() else {
            ui.centered_and_justified(|ui| {
                ui.label(if self.job.is_some() {
                    "baking…"
                } else {
                    "no bake yet: Bake prefilters the map (specular mips, irradiance, SH9, BRDF LUT) and measures \
                     each product's error against brute force; the Preview and the BRDF LUT tab then use its products"
                })
            });
            return;
        };
        let (product, layout) = (self.product, self.layout);
        let baked = &result.baked;
        let title = match product {
            MipProduct::Specular(m) => {
                let r = mip_roughness(m, baked.mips.len());
                format!(
                    "specular mip {m} of {}: roughness {r:.3} (alpha {:.4}), {} px faces",
                    baked.mips.len(),
                    r * r,
                    (result.options.size >> m).max(1)
                )
            }
            MipProduct::Irradiance => "irradiance (cosine convolution)".to_string(),
            MipProduct::Opened(m) => match &self.opened {
                Some(o) => {
                    let g = o.grade.levels.get(m);
                    format!(
                        "{} level {m} of {}: roughness {:.3} ({}), {} px faces, median error {:.2}%",
                        o.path.file_name().unwrap_or_default().to_string_lossy(),
                        o.texture.levels.len(),
                        g.map_or(0.0, |g| g.roughness),
                        o.grade.roughness_from,
                        g.map_or(0, |g| g.face_size),
                        g.map_or(0.0, |g| 100.0 * g.median_rel_error)
                    )
                }
                None => "no bake opened".to_string(),
            },
        };
        ui.label(title);
        let report_h = 24.0 * (baked.reports.len().max(baked.plan.entries.len()) as f32) + 60.0;
        let stable = shared.stable_for_snapshots;
        egui::Panel::bottom("bake reports")
            .resizable(true)
            .default_size(report_h.min(ui.available_height() * 0.5))
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    if let Some(o) = &self.opened {
                        grade_table(ui, o, stable);
                        ui.separator();
                    }
                    reports(ui, &result, stable)
                });
            });
        let products = self.shown_products();
        let shown: Vec<(MipProduct, Option<ShownTexture>)> =
            products.iter().map(|&p| (p, self.texture(ui.ctx(), &shared.look, p))).collect();
        if shown.iter().all(|(_, t)| t.is_none()) {
            let why = match product {
                MipProduct::Specular(m) => {
                    baked.plan.entry(Product::SpecularMip(m)).map(|e| e.reason.clone()).unwrap_or_default()
                }
                MipProduct::Irradiance => "not baked".into(),
                MipProduct::Opened(_) => "the opened cube has no such level".into(),
            };
            ui.centered_and_justified(|ui| ui.label(format!("this level was skipped by the plan: {why}")));
            return;
        }
        let (response, painter) = ui.allocate_painter(ui.available_size() - Vec2::new(0.0, 20.0), Sense::hover());
        let rect = response.rect;
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let n = shown.len() as f32;
        let mut readout = None;
        let mut size_line = String::new();
        for (k, (p, tex)) in shown.iter().enumerate() {
            let cell = egui::Rect::from_min_size(
                Pos2::new(rect.left() + rect.width() * k as f32 / n, rect.top() + if n > 1.0 { 18.0 } else { 0.0 }),
                Vec2::new(rect.width() / n, rect.height() - if n > 1.0 { 18.0 } else { 0.0 }),
            );
            if n > 1.0 {
                let name = match (p, &self.opened) {
                    (MipProduct::Opened(m), Some(o)) => {
                        format!("{} level {m}", o.path.file_name().unwrap_or_default().to_string_lossy())
                    }
                    (MipProduct::Specular(m), _) => format!("envscope mip {m}"),
                    _ => String::new(),
                };
                painter.text(
                    Pos2::new(cell.center().x, rect.top() + 2.0),
                    egui::Align2::CENTER_TOP,
                    name,
                    egui::FontId::proportional(13.0),
                    Color32::LIGHT_GRAY,
                );
            }
            let Some((tex, img)) = tex else {
                painter.text(
                    cell.center(),
                    egui::Align2::CENTER_CENTER,
                    "no such level (skipped or absent)",
                    egui::FontId::proportional(13.0),
                    Color32::GRAY,
                );
                continue;
            };
            let img_rect = widgets::image_rect(cell.shrink(4.0), tex.size_vec2(), 1.0, Vec2::ZERO);
            painter.image(tex.id(), img_rect, FULL_UV, Color32::WHITE);
            if layout == MipLayout::Faces {
                for (i, name) in ["+X", "-X", "+Y", "-Y", "+Z", "-Z"].iter().enumerate() {
                    let x = img_rect.left() + img_rect.width() * (i as f32 + 0.5) / 6.0;
                    painter.text(
                        Pos2::new(x, img_rect.top() - 2.0),
                        egui::Align2::CENTER_BOTTOM,
                        *name,
                        egui::FontId::monospace(12.0),
                        Color32::LIGHT_GRAY,
                    );
                }
            }
            if let Some(pos) = response.hover_pos().filter(|p| img_rect.contains(*p)) {
                let x =
                    (((pos.x - img_rect.left()) / img_rect.width() * img.width() as f32) as usize).min(img.width() - 1);
                let y = (((pos.y - img_rect.top()) / img_rect.height() * img.height() as f32) as usize)
                    .min(img.height() - 1);
                let c = img.get(x, y);
                use crate::app::widgets::fmt_value;
                readout = Some(format!(
                    "texel ({x}, {y})  RGB {} {} {}  Y {}",
                    fmt_value(c[0]),
                    fmt_value(c[1]),
                    fmt_value(c[2]),
                    fmt_value(crate::luminance(c))
                ));
            }
            if size_line.is_empty() {
                size_line = format!("{}x{} {}", img.width(), img.height(), layout.name());
            }
        }
        ui.monospace(readout.unwrap_or(size_line));
    }
}
