//! The Mips panel: bake the split-sum products of the loaded map on a job (the bake options of
//! `envscope bake`), browse each specular mip with its roughness (and the irradiance cube) as a
//! cross, the six faces or equirect under the viewer's exposure and tone map, read each
//! product's time and error against its brute-force reference, see the bake plan for the
//! current scene (what was skipped and why) and export the files.
//!
//! Faces are in the crate's cube order (+X, -X, +Y, -Y, +Z, -Z; see `mapping::cube`).

use super::jobs::JobProgress;
use super::{Command, EnvscopeApp, MapData};
use crate::bake::plan::SceneNeeds;
use crate::bake::prefilter::mip_roughness;
use crate::bake::run::{bake, export, BakeOptions, Baked};
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::mapping::{resample, Layout};
use eframe::egui::{self, Color32, Pos2, Rect, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// What the bake is planned for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanFor {
    /// Every product at every level.
    Everything,
    /// The preview's scene with its material edits.
    CurrentScene,
}

/// Bake options as the panel edits them (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BakeSettings {
    pub size: usize,
    /// 0: a full chain to 1x1.
    pub mips: usize,
    pub samples: u32,
    pub lut_size: usize,
    pub lut_samples: u32,
    pub masking: Masking,
    pub irradiance_size: usize,
    pub plan_for: PlanFor,
    pub exr: bool,
    pub dds: bool,
    pub float32: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        let d = BakeOptions::default();
        BakeSettings { size: d.size, mips: 0, samples: d.samples, lut_size: d.lut_size, lut_samples: d.lut_samples, masking: d.masking, irradiance_size: d.irradiance_size, plan_for: PlanFor::Everything, exr: true, dds: true, float32: false }
    }
}

impl BakeSettings {
    pub fn options(&self) -> BakeOptions {
        BakeOptions {
            size: self.size.clamp(1, 4096),
            mips: (self.mips > 0).then_some(self.mips),
            samples: self.samples.max(1),
            lut_size: self.lut_size.clamp(1, 1024),
            lut_samples: self.lut_samples.max(1),
            masking: self.masking,
            irradiance_size: self.irradiance_size.clamp(1, 512),
            float32: self.float32,
            exr: self.exr,
            dds: self.dds,
            ..Default::default()
        }
    }
}

/// A finished bake.
pub struct BakeResult {
    pub map_id: u64,
    pub baked: Arc<Baked>,
    pub options: BakeOptions,
    /// What the plan was made for ("everything" or the scene's name).
    pub planned_for: String,
}

/// Which product the panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MipProduct {
    Specular(usize),
    Irradiance,
}

/// How a cube is laid out on screen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MipLayout {
    Cross,
    Faces,
    Equirect,
}

impl MipLayout {
    pub const ALL: [MipLayout; 3] = [MipLayout::Cross, MipLayout::Faces, MipLayout::Equirect];
    pub fn name(self) -> &'static str {
        match self {
            MipLayout::Cross => "cross",
            MipLayout::Faces => "faces",
            MipLayout::Equirect => "equirect",
        }
    }
}

/// Run a bake (job thread).
pub fn run_bake(map: &MapData, options: BakeOptions, scene: Option<(String, SceneNeeds)>, progress: &JobProgress) -> Result<BakeResult, String> {
    let planned_for = scene.as_ref().map_or_else(|| "everything (no scene)".to_string(), |(n, _)| format!("scene {n}"));
    let baked = bake(&map.image, map.layout, scene.as_ref().map(|(_, s)| s), &options, progress).map_err(|e| format!("{}: {e}", map.name))?;
    Ok(BakeResult { map_id: map.id, baked: Arc::new(baked), options, planned_for })
}

/// Write the bake's files into `dir` (job thread).
pub fn run_export(result: &BakeResult, dir: &std::path::Path) -> Result<Vec<PathBuf>, String> {
    export(&result.baked, dir, &result.options).map_err(|e| e.to_string())
}

/// The image of `product` laid out as `layout` (None: that level was skipped).
pub fn product_image(baked: &Baked, product: MipProduct, layout: MipLayout) -> Option<HdrImage> {
    let strip = match product {
        MipProduct::Specular(m) => &baked.mips.get(m)?.as_ref()?.strip,
        MipProduct::Irradiance => &baked.irradiance.as_ref()?.strip,
    };
    match layout {
        MipLayout::Faces => Some(strip.clone()),
        MipLayout::Cross => resample::split_faces(strip, Layout::CubeStrip).ok().and_then(|f| resample::join_faces(&f, Layout::CubeCross).ok()),
        MipLayout::Equirect => {
            let n = strip.height().max(1);
            let w = (4 * n).clamp(8, 1024);
            resample::resample(strip, Layout::CubeStrip, Layout::Equirect, w, w / 2, Some(1)).ok()
        }
    }
}

fn error_summary(r: &crate::bake::run::ProductReport) -> (String, String) {
    let Some(e) = &r.error else { return ("-".into(), "-".into()) };
    match (e.mean_relative(), e.max_relative(), e.max_abs()) {
        (Some(mean), Some(max), _) => (format!("{:.2}%", 100.0 * mean), format!("{:.2}%", 100.0 * max)),
        (_, _, Some(abs)) => ("-".into(), format!("{abs:.1e} abs")),
        _ => ("-".into(), "-".into()),
    }
}

pub fn controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("Bake");
    let mut s = app.settings.bake.clone();
    egui::Grid::new("bake options").num_columns(2).show(ui, |ui| {
        let plan_label = ui.label("plan for");
        egui::ComboBox::from_id_salt("plan for")
            .selected_text(match s.plan_for {
                PlanFor::Everything => "everything".to_string(),
                PlanFor::CurrentScene => format!("scene {}", app.settings.preview.scene),
            })
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut s.plan_for, PlanFor::Everything, "everything");
                ui.selectable_value(&mut s.plan_for, PlanFor::CurrentScene, format!("scene {} (Preview panel)", app.settings.preview.scene));
            }).response.labelled_by(plan_label.id);
        ui.end_row();
        super::panels::pow2_row(ui, "face size", &mut s.size, 2..=10);
        super::panels::pow2_row(ui, "LUT size", &mut s.lut_size, 3..=9);
        super::panels::pow2_row(ui, "irradiance face", &mut s.irradiance_size, 1..=7);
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
        egui::ComboBox::from_id_salt("bake masking").selected_text(format!("{:?}", s.masking)).show_ui(ui, |ui| {
            for m in [Masking::Separable, Masking::HeightCorrelated, Masking::Karis] {
                ui.selectable_value(&mut s.masking, m, format!("{m:?}"));
            }
        }).response.labelled_by(masking_label.id);
        ui.end_row();
    });
    if s != app.settings.bake {
        app.push(Command::SetBakeSettings(s.clone()));
    }
    if ui.add_enabled(app.map.is_some(), egui::Button::new("Bake")).clicked() {
        app.push(Command::Bake);
    }
    ui.separator();
    ui.heading("Export");
    ui.horizontal(|ui| {
        ui.label("KTX2, SH9 json, glTF fragment, plus");
    });
    ui.horizontal(|ui| {
        let mut s = app.settings.bake.clone();
        ui.checkbox(&mut s.exr, "EXR");
        ui.checkbox(&mut s.dds, "DDS");
        ui.checkbox(&mut s.float32, "32-bit float");
        if s != app.settings.bake {
            app.push(Command::SetBakeSettings(s));
        }
    });
    if ui.add_enabled(app.bake.is_some(), egui::Button::new("Export…")).clicked() {
        app.push(Command::ExportBake(None));
    }
    if let Some(files) = &app.exported {
        ui.label(format!("{} files written to {}", files.1.len(), files.0.display()));
    }
    let Some(result) = app.bake.clone() else { return };
    let baked = result.baked.clone();
    ui.separator();
    ui.heading("Show");
    let levels = baked.mips.len();
    let mut product = app.mip_product;
    ui.horizontal_wrapped(|ui| {
        for m in 0..levels {
            let label = if baked.mips[m].is_some() { format!("mip {m}") } else { format!("mip {m} (skipped)") };
            ui.selectable_value(&mut product, MipProduct::Specular(m), label);
        }
        if baked.irradiance.is_some() {
            ui.selectable_value(&mut product, MipProduct::Irradiance, "irradiance");
        }
    });
    let mut layout = app.settings.mip_layout;
    ui.horizontal(|ui| {
        for l in MipLayout::ALL {
            ui.selectable_value(&mut layout, l, l.name());
        }
    });
    if product != app.mip_product || layout != app.settings.mip_layout {
        app.push(Command::ShowMip(product, layout));
    }
    super::panels::look_controls(app, ui);
}

/// Each product's time and error, and the plan.
fn reports(app: &EnvscopeApp, ui: &mut egui::Ui, result: &BakeResult) {
    let baked = &result.baked;
    ui.columns(2, |cols| {
        let (left, right) = cols.split_at_mut(1);
        let ui = &mut left[0];
        {
            ui.strong("Products: time and error vs brute force");
            if !app.stable_for_snapshots {
                ui.label(format!("bake total {:.2} s, planned for {}", baked.seconds, result.planned_for));
            } else {
                ui.label(format!("planned for {}", result.planned_for));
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
                    ui.monospace(if app.stable_for_snapshots { "-".to_string() } else { format!("{:.3}", r.seconds) });
                    ui.monospace(mean);
                    ui.monospace(max);
                    ui.end_row();
                }
            });
            ui.label("specular and irradiance: relative luminance at fixed directions vs the integral over every texel");
        }
        let ui = &mut right[0];
        {
            ui.strong("Plan");
            egui::Grid::new("plan").num_columns(2).striped(true).show(ui, |ui| {
                for e in &baked.plan.entries {
                    let (mark, colour) = if e.needed { ("baked", Color32::from_rgb(90, 190, 110)) } else { ("skipped", Color32::from_rgb(220, 170, 70)) };
                    ui.colored_label(colour, format!("{mark}: {}", e.product));
                    ui.add(egui::Label::new(&e.reason).wrap());
                    ui.end_row();
                }
            });
        }
    });
}

/// The displayed product as a texture and the HDR image it shows (for the readout).
fn mip_texture(app: &mut EnvscopeApp, ctx: &egui::Context) -> Option<(TextureHandle, Arc<HdrImage>)> {
    let result = app.bake.as_ref()?;
    let key = format!("{}-{:p}-{:?}-{:?}-{:?}", result.map_id, Arc::as_ptr(&result.baked), app.mip_product, app.settings.mip_layout, app.settings.look);
    if let Some((k, t, img)) = &app.cache.mip {
        if *k == key {
            return Some((t.clone(), img.clone()));
        }
    }
    let img = Arc::new(product_image(&result.baked, app.mip_product, app.settings.mip_layout)?);
    let rgba = super::view::to_rgba8(&img, None, &app.settings.look);
    let t = ctx.load_texture("mip", egui::ColorImage::from_rgba_unmultiplied([img.width(), img.height()], &rgba), egui::TextureOptions::NEAREST);
    app.cache.mip = Some((key, t.clone(), img.clone()));
    Some((t, img))
}

pub fn view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    if app.bake.is_none() {
        ui.centered_and_justified(|ui| ui.label(if app.busy() { "baking…" } else { "press Bake to prefilter the map" }));
        return;
    }
    let (product, layout) = (app.mip_product, app.settings.mip_layout);
    let baked = app.bake.as_ref().map(|b| b.baked.clone()).expect("bake");
    let title = match product {
        MipProduct::Specular(m) => {
            let r = mip_roughness(m, baked.mips.len());
            format!("specular mip {m} of {}: roughness {r:.3} (alpha {:.4}), {} px faces", baked.mips.len(), r * r, (app.bake.as_ref().map_or(1, |b| b.options.size) >> m).max(1))
        }
        MipProduct::Irradiance => "irradiance (cosine convolution)".to_string(),
    };
    ui.label(title);
    let result = app.bake.clone().expect("bake");
    let report_h = 24.0 * (result.baked.reports.len().max(result.baked.plan.entries.len()) as f32) + 60.0;
    egui::Panel::bottom("bake reports").resizable(true).default_size(report_h.min(ui.available_height() * 0.5)).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| reports(app, ui, &result));
    });
    let Some((tex, img)) = mip_texture(app, ui.ctx()) else {
        let why = match product {
            MipProduct::Specular(m) => baked.plan.entry(crate::bake::plan::Product::SpecularMip(m)).map(|e| e.reason.clone()).unwrap_or_default(),
            MipProduct::Irradiance => "not baked".into(),
        };
        ui.centered_and_justified(|ui| ui.label(format!("this level was skipped by the plan: {why}")));
        return;
    };
    let (response, painter) = ui.allocate_painter(ui.available_size() - Vec2::new(0.0, 20.0), Sense::hover());
    let rect = response.rect;
    painter.rect_filled(rect, 0.0, Color32::from_gray(24));
    let size = tex.size_vec2();
    let fit = (rect.width() / size.x).min(rect.height() / size.y);
    let img_rect = Rect::from_center_size(rect.center(), size * fit);
    painter.image(tex.id(), img_rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
    if layout == MipLayout::Faces {
        for (i, name) in ["+X", "-X", "+Y", "-Y", "+Z", "-Z"].iter().enumerate() {
            let x = img_rect.left() + img_rect.width() * (i as f32 + 0.5) / 6.0;
            painter.text(Pos2::new(x, img_rect.top() - 2.0), egui::Align2::CENTER_BOTTOM, *name, egui::FontId::monospace(12.0), Color32::LIGHT_GRAY);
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
