//! The Mips panel: bake the split-sum products of the loaded map on a job (the bake options of
//! `envscope bake`), browse each specular mip with its roughness (and the irradiance cube) as a
//! cross, the six faces or equirect under the viewer's exposure and tone map, read each
//! product's time and error against its brute-force reference, see the bake plan for the
//! current scene (what was skipped and why) and export the files.

use crate::app::widgets::{self, FULL_UV};
use crate::app::{dialog, Command, Panel, PanelId, Shared};
use crate::bake::plan::{Product, SceneNeeds};
use crate::bake::prefilter::mip_roughness;
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::model::bake::{
    error_summary, first_product, product_image, run_bake, run_export, BakeResult, BakeSettings, MipLayout, MipProduct,
    PlanFor,
};
use crate::model::display;
use crate::model::jobs::{take_finished, Job};
use eframe::egui::{self, Color32, Pos2, Sense, TextureHandle, Vec2};
use std::path::PathBuf;
use std::sync::Arc;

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
    job: Option<Job<BakeResult>>,
    export_job: Option<Job<Option<Exported>>>,
    /// The texture on screen, its key and the HDR image it shows (for the readout).
    texture: Option<(String, TextureHandle, Arc<HdrImage>)>,
}

impl MipsPanel {
    pub fn new(settings: BakeSettings, layout: MipLayout) -> MipsPanel {
        MipsPanel {
            settings,
            layout,
            result: None,
            product: MipProduct::Specular(0),
            exported: None,
            job: None,
            export_job: None,
            texture: None,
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
        self.job = Some(shared.jobs.spawn("bake", move |pr| run_bake(&map, options, scene, pr)));
    }

    /// Export the bake into `dir` (None: ask for a folder in a dialog).
    pub fn export(&mut self, shared: &mut Shared, dir: Option<PathBuf>) {
        let (Some(b), None) = (self.result.clone(), &self.export_job) else { return };
        self.export_job = Some(shared.jobs.spawn("export", move |_| {
            let dir = match dir {
                Some(d) => d,
                None => match dialog::ask("export with `envscope bake MAP --out DIR` instead", || {
                    rfd::FileDialog::new().set_title("Export the bake into a folder").pick_folder()
                })? {
                    Some(d) => d,
                    None => return Ok(None),
                },
            };
            run_export(&b, &dir).map(|files| Some((dir, files)))
        }));
    }

    pub fn show(&mut self, product: MipProduct, layout: MipLayout) {
        self.product = product;
        self.layout = layout;
    }

    /// The shown product as a texture and the HDR image it shows.
    fn texture(&mut self, ctx: &egui::Context, look: &display::Look) -> Option<(TextureHandle, Arc<HdrImage>)> {
        let result = self.result.as_ref()?;
        let key = format!(
            "{}-{:p}-{:?}-{:?}-{:?}",
            result.map_id,
            Arc::as_ptr(&result.baked),
            self.product,
            self.layout,
            look
        );
        if let Some((k, t, img)) = &self.texture {
            if *k == key {
                return Some((t.clone(), img.clone()));
            }
        }
        let img = Arc::new(product_image(&result.baked, self.product, self.layout)?);
        let rgba = display::to_rgba8(&img, None, look);
        let t = widgets::texture(ctx, "mip", img.width(), img.height(), &rgba);
        self.texture = Some((key, t.clone(), img.clone()));
        Some((t, img))
    }
}

/// Each product's time and error, and the plan.
fn reports(ui: &mut egui::Ui, result: &BakeResult, stable: bool) {
    let baked = &result.baked;
    ui.columns(2, |cols| {
        let (left, right) = cols.split_at_mut(1);
        let ui = &mut left[0];
        ui.strong("Products: time and error vs brute force");
        if stable {
            ui.label(format!("planned for {}", result.planned_for));
        } else {
            ui.label(format!("bake total {:.2} s, planned for {}", baked.seconds, result.planned_for));
        }
        egui::Grid::new("products").num_columns(4).striped(true).show(ui, |ui| {
            ui.label("product");
            ui.label("seconds");
            ui.label("mean err");
            ui.label("max err");
            ui.end_row();
            for r in &baked.reports {
                let (mean, max) = error_summary(r);
                ui.label(r.product.to_string());
                ui.monospace(if stable { "-".to_string() } else { format!("{:.3}", r.seconds) });
                ui.monospace(mean);
                ui.monospace(max);
                ui.end_row();
            }
        });
        ui.label("specular and irradiance: relative luminance at fixed directions vs the integral over every texel");
        let ui = &mut right[0];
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
    });
}

impl Panel for MipsPanel {
    fn id(&self) -> PanelId {
        PanelId::Mips
    }

    fn needs(&mut self, shared: &mut Shared) {
        if shared.map.is_some() && self.result.is_none() && self.job.is_none() {
            shared.push(Command::Bake);
        }
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(b)) if b.map_id == shared.map_id() => {
                self.product = first_product(&b.baked);
                self.result = Some(Arc::new(b));
            }
            Some(Ok(_)) => {}
            Some(Err(e)) => shared.job_ended("bake failed", e),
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
    }

    fn screenshot_setup(&mut self, _shared: &mut Shared) {
        // A smaller bake than the default so the debug build's screenshot is quick, planned
        // for the balls scene so the shot shows levels left out and why (the bake starts when
        // the map is loaded: see `needs`).
        self.settings.size = 128;
        self.settings.samples = 32;
        self.settings.plan_for = PlanFor::CurrentScene;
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
                    ui.selectable_value(&mut s.plan_for, PlanFor::Everything, "everything");
                    ui.selectable_value(
                        &mut s.plan_for,
                        PlanFor::CurrentScene,
                        format!("scene {scene_name} (Preview panel)"),
                    );
                })
                .response
                .labelled_by(plan_label.id);
            ui.end_row();
            widgets::pow2_row(ui, "face size", &mut s.size, 2..=10);
            widgets::pow2_row(ui, "LUT size", &mut s.lut_size, 3..=9);
            widgets::pow2_row(ui, "irradiance face", &mut s.irradiance_size, 1..=7);
            let l = ui.label("mips (0: full chain)");
            ui.add(egui::Slider::new(&mut s.mips, 0..=12)).labelled_by(l.id);
            ui.end_row();
            let l = ui.label("samples per texel");
            ui.add(egui::Slider::new(&mut s.samples, 1..=1024).logarithmic(true)).labelled_by(l.id);
            ui.end_row();
            let l = ui.label("LUT samples");
            ui.add(egui::Slider::new(&mut s.lut_samples, 16..=8192).logarithmic(true)).labelled_by(l.id);
            ui.end_row();
            let masking_label = ui.label("masking");
            egui::ComboBox::from_id_salt("bake masking")
                .selected_text(format!("{:?}", s.masking))
                .show_ui(ui, |ui| {
                    for m in [Masking::Separable, Masking::HeightCorrelated, Masking::Karis] {
                        ui.selectable_value(&mut s.masking, m, format!("{m:?}"));
                    }
                })
                .response
                .labelled_by(masking_label.id);
            ui.end_row();
        });
        if ui.add_enabled(shared.map.is_some(), egui::Button::new("Bake")).clicked() {
            shared.push(Command::Bake);
        }
        ui.separator();
        ui.heading("Export");
        ui.horizontal(|ui| {
            ui.label("KTX2, SH9 json, glTF fragment, plus");
        });
        ui.horizontal(|ui| {
            ui.checkbox(&mut s.exr, "EXR");
            ui.checkbox(&mut s.dds, "DDS");
            ui.checkbox(&mut s.float32, "32-bit float");
        });
        if s != self.settings {
            shared.push(Command::SetBakeSettings(s));
        }
        if ui.add_enabled(self.result.is_some(), egui::Button::new("Export…")).clicked() {
            shared.push(Command::ExportBake(None));
        }
        if let Some((dir, out)) = &self.exported {
            ui.label(format!("{} files written to {}", out.files.len(), dir.display()));
            for (product, over) in &out.clamped {
                ui.colored_label(Color32::from_rgb(220, 170, 70), format!("{product}: {over}"));
            }
        }
        let Some(result) = self.result.clone() else { return };
        let baked = &result.baked;
        ui.separator();
        ui.heading("Show");
        let mut product = self.product;
        ui.horizontal_wrapped(|ui| {
            for (m, mip) in baked.mips.iter().enumerate() {
                let label = if mip.is_some() { format!("mip {m}") } else { format!("mip {m} (skipped)") };
                ui.selectable_value(&mut product, MipProduct::Specular(m), label);
            }
            if baked.irradiance.is_some() {
                ui.selectable_value(&mut product, MipProduct::Irradiance, "irradiance");
            }
        });
        let mut layout = self.layout;
        ui.horizontal(|ui| {
            for l in MipLayout::ALL {
                ui.selectable_value(&mut layout, l, l.name());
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
                ui.label(if self.job.is_some() { "baking…" } else { "press Bake to prefilter the map" })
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
        };
        ui.label(title);
        let report_h = 24.0 * (baked.reports.len().max(baked.plan.entries.len()) as f32) + 60.0;
        let stable = shared.stable_for_snapshots;
        egui::Panel::bottom("bake reports")
            .resizable(true)
            .default_size(report_h.min(ui.available_height() * 0.5))
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| reports(ui, &result, stable));
            });
        let Some((tex, img)) = self.texture(ui.ctx(), &shared.look) else {
            let why = match product {
                MipProduct::Specular(m) => {
                    baked.plan.entry(Product::SpecularMip(m)).map(|e| e.reason.clone()).unwrap_or_default()
                }
                MipProduct::Irradiance => "not baked".into(),
            };
            ui.centered_and_justified(|ui| ui.label(format!("this level was skipped by the plan: {why}")));
            return;
        };
        let (response, painter) = ui.allocate_painter(ui.available_size() - Vec2::new(0.0, 20.0), Sense::hover());
        let rect = response.rect;
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let img_rect = widgets::image_rect(rect, tex.size_vec2(), 1.0, Vec2::ZERO);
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
        let readout = response.hover_pos().filter(|p| img_rect.contains(*p)).map(|p| {
            let x = (((p.x - img_rect.left()) / img_rect.width() * img.width() as f32) as usize).min(img.width() - 1);
            let y = (((p.y - img_rect.top()) / img_rect.height() * img.height() as f32) as usize).min(img.height() - 1);
            let c = img.get(x, y);
            format!("texel ({x}, {y})  RGB {:.4e} {:.4e} {:.4e}  Y {:.4e}", c[0], c[1], c[2], crate::luminance(c))
        });
        ui.monospace(readout.unwrap_or_else(|| format!("{}x{} {}", img.width(), img.height(), layout.name())));
    }
}
