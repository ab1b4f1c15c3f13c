//! The BRDF LUT panel: the split-sum integration table as an image over (NdotV, roughness),
//! a readout under the cursor (scale, bias, directional albedo and the multiple-scattering
//! term), the masking variant, and 1D slices at a chosen roughness and NdotV.
//!
//! Axes: x = NdotV in [0, 1], y = perceptual roughness in [0, 1] (up), the table's texel
//! centres at `(i + 0.5) / size`. `F = F0 * scale + bias`; `E = scale + bias` is the
//! single-scattering directional albedo at F0 = 1, and `1 - E` the energy multiple scattering
//! would return (the compensation factor `1 + F0 (1 - E) / E` of Fdez-Agüera 2019).

use super::jobs::JobProgress;
use super::{Command, EnvscopeApp};
use crate::bake::brdf_lut::BrdfLut;
use crate::brdf::ggx::Masking;
use crate::progress::Progress;
use eframe::egui::{self, Color32};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What the image shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LutChannel {
    /// R = scale, G = bias (the usual picture).
    ScaleBias,
    Scale,
    Bias,
    Albedo,
}

impl LutChannel {
    pub const ALL: [LutChannel; 4] = [LutChannel::ScaleBias, LutChannel::Scale, LutChannel::Bias, LutChannel::Albedo];
    pub fn name(self) -> &'static str {
        match self {
            LutChannel::ScaleBias => "scale (R), bias (G)",
            LutChannel::Scale => "scale",
            LutChannel::Bias => "bias",
            LutChannel::Albedo => "albedo E = scale + bias",
        }
    }
}

/// LUT options and the slice positions (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LutSettings {
    pub masking: Masking,
    pub size: usize,
    pub samples: u32,
    pub channel: LutChannel,
    /// The slice along NdotV is at this roughness; the slice along roughness at `slice_n_dot_v`.
    pub slice_roughness: f32,
    pub slice_n_dot_v: f32,
}

impl Default for LutSettings {
    fn default() -> Self {
        LutSettings { masking: Masking::Separable, size: 128, samples: 1024, channel: LutChannel::ScaleBias, slice_roughness: 0.5, slice_n_dot_v: 0.5 }
    }
}

impl LutSettings {
    /// What the bake uses: masking, size and samples as clamped for [`BrdfLut::bake`].
    pub fn bake_params(&self) -> (Masking, usize, u32) {
        (self.masking, self.size.clamp(4, 1024), self.samples.max(1))
    }
}

/// A baked LUT.
pub struct LutResult {
    pub lut: Arc<BrdfLut>,
}

/// Bake the LUT (job thread).
pub fn run_lut(settings: &LutSettings, progress: &JobProgress) -> Result<LutResult, String> {
    progress.update(0.1, &format!("{:?} masking, {} samples per texel", settings.masking, settings.samples));
    let (masking, size, samples) = settings.bake_params();
    let lut = BrdfLut::bake(size, masking, samples);
    progress.update(1.0, "done");
    Ok(LutResult { lut: Arc::new(lut) })
}

/// What the readout shows at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LutReadout {
    pub n_dot_v: f32,
    pub roughness: f32,
    pub scale: f32,
    pub bias: f32,
    /// `scale + bias`.
    pub albedo: f32,
    /// `1 - albedo`: the energy lost by single scattering at F0 = 1.
    pub multiple_scattering: f32,
    /// `1 / albedo`: the energy compensation factor at F0 = 1.
    pub compensation: f32,
}

pub fn readout(lut: &BrdfLut, n_dot_v: f32, roughness: f32) -> LutReadout {
    let [scale, bias, _] = lut.lookup(n_dot_v, roughness);
    let albedo = scale + bias;
    LutReadout { n_dot_v, roughness, scale, bias, albedo, multiple_scattering: 1.0 - albedo, compensation: if albedo > 0.0 { 1.0 / albedo } else { 1.0 } }
}

pub fn controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("BRDF LUT");
    let mut s = app.settings.lut.clone();
    ui.horizontal(|ui| {
        ui.label("masking");
        for m in [Masking::Separable, Masking::HeightCorrelated, Masking::Karis] {
            ui.selectable_value(&mut s.masking, m, format!("{m:?}"));
        }
    });
    egui::Grid::new("lut options").num_columns(2).show(ui, |ui| {
        super::panels::pow2_row(ui, "size", &mut s.size, 3..=9);
        let l = ui.label("samples per texel");
        ui.add(egui::Slider::new(&mut s.samples, 16..=8192).logarithmic(true)).labelled_by(l.id);
        ui.end_row();
        let channel_label = ui.label("show");
        egui::ComboBox::from_id_salt("lut channel").selected_text(s.channel.name()).show_ui(ui, |ui| {
            for c in LutChannel::ALL {
                ui.selectable_value(&mut s.channel, c, c.name());
            }
        }).response.labelled_by(channel_label.id);
        ui.end_row();
        let l = ui.label("slice roughness");
        ui.add(egui::Slider::new(&mut s.slice_roughness, 0.0..=1.0)).labelled_by(l.id);
        ui.end_row();
        let l = ui.label("slice NdotV");
        ui.add(egui::Slider::new(&mut s.slice_n_dot_v, 0.0..=1.0)).labelled_by(l.id);
        ui.end_row();
    });
    ui.label("click the table to move both slices there");
    if s != app.settings.lut {
        app.push(Command::SetLutSettings(s));
    }
    let Some(result) = &app.lut else { return };
    let lut = result.lut.clone();
    ui.separator();
    let (nv, r, title) = match app.lut_hover {
        Some((nv, r)) => (nv, r, "under the cursor"),
        None => (app.settings.lut.slice_n_dot_v, app.settings.lut.slice_roughness, "at the slices"),
    };
    let o = readout(&lut, nv, r);
    ui.heading(format!("Readout {title}"));
    egui::Grid::new("lut readout").num_columns(2).striped(true).show(ui, |ui| {
        let mut row = |k: &str, v: String| {
            ui.label(k);
            ui.monospace(v);
            ui.end_row();
        };
        row("NdotV", format!("{:.4}", o.n_dot_v));
        row("roughness", format!("{:.4} (alpha {:.4})", o.roughness, o.roughness * o.roughness));
        row("scale", format!("{:.5}", o.scale));
        row("bias", format!("{:.5}", o.bias));
        row("albedo E (F0 = 1)", format!("{:.5}", o.albedo));
        row("multiple scattering 1 - E", format!("{:.5}", o.multiple_scattering));
        row("compensation 1 / E", format!("{:.5}", o.compensation));
    });
    if app.stable_for_snapshots {
        ui.label(format!("{0}x{0}, {1} samples per texel, {2:?}", lut.size, lut.samples, lut.masking));
    } else {
        ui.label(format!("{0}x{0}, {1} samples per texel, {2:?}, baked in {3:.3} s", lut.size, lut.samples, lut.masking, lut.seconds));
    }
}

fn lut_texture(app: &mut EnvscopeApp, ctx: &egui::Context, lut: &BrdfLut) -> egui::TextureHandle {
    let key = format!("{:p}-{:?}", lut as *const BrdfLut, app.settings.lut.channel);
    if let Some((k, t)) = &app.cache.lut {
        if *k == key {
            return t.clone();
        }
    }
    let n = lut.size;
    let channel = app.settings.lut.channel;
    let mut rgba = Vec::with_capacity(n * n * 4);
    // Row 0 of the table is roughness near 0: drawn at the bottom, so the plot's y axis goes up.
    for y in (0..n).rev() {
        for x in 0..n {
            let [s, b, e] = lut.texel(x, y);
            let c = match channel {
                LutChannel::ScaleBias => [(s.clamp(0.0, 1.0) * 255.0).round() as u8, (b.clamp(0.0, 1.0) * 255.0).round() as u8, 0],
                LutChannel::Scale => crate::tonemap::to_u8(crate::tonemap::inferno(s)),
                LutChannel::Bias => crate::tonemap::to_u8(crate::tonemap::inferno(b)),
                LutChannel::Albedo => crate::tonemap::to_u8(crate::tonemap::inferno(e)),
            };
            rgba.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
    }
    let t = ctx.load_texture("lut", egui::ColorImage::from_rgba_unmultiplied([n, n], &rgba), egui::TextureOptions::NEAREST);
    app.cache.lut = Some((key, t.clone()));
    t
}

pub fn view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let Some(lut) = app.lut.as_ref().map(|r| r.lut.clone()) else {
        ui.centered_and_justified(|ui| ui.label("baking the LUT…"));
        return;
    };
    let tex = lut_texture(app, ui.ctx(), &lut);
    let avail = ui.available_size();
    let side = (avail.y - 20.0).min(avail.x * 0.5).max(120.0);
    let (sr, snv) = (app.settings.lut.slice_roughness as f64, app.settings.lut.slice_n_dot_v as f64);
    let mut hover = None;
    let mut clicked = None;
    ui.horizontal(|ui| {
        let r = egui_plot::Plot::new("lut image")
            .width(side)
            .height(side)
            .data_aspect(1.0)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .show_grid(false)
            .include_x(0.0)
            .include_x(1.0)
            .include_y(0.0)
            .include_y(1.0)
            .x_axis_label("NdotV")
            .y_axis_label("roughness")
            .show(ui, |plot| {
                plot.image(egui_plot::PlotImage::new("lut", tex.id(), egui_plot::PlotPoint::new(0.5, 0.5), [1.0, 1.0]));
                plot.vline(egui_plot::VLine::new("slice NdotV", snv).color(Color32::WHITE));
                plot.hline(egui_plot::HLine::new("slice roughness", sr).color(Color32::WHITE));
                plot.pointer_coordinate()
            });
        r.response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, "BRDF LUT table"));
        if let Some(p) = r.inner.filter(|p| (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y)) {
            if r.response.hovered() {
                hover = Some((p.x as f32, p.y as f32));
            }
            if r.response.clicked() {
                clicked = Some((p.x as f32, p.y as f32));
            }
        }
        ui.vertical(|ui| {
            let h = (side - 40.0) / 2.0;
            let series = |f: &dyn Fn(f32) -> [f32; 3]| -> [Vec<[f64; 2]>; 4] {
                let mut out: [Vec<[f64; 2]>; 4] = Default::default();
                for i in 0..=128 {
                    let t = i as f32 / 128.0;
                    let [s, b, _] = f(t);
                    out[0].push([t as f64, s as f64]);
                    out[1].push([t as f64, b as f64]);
                    out[2].push([t as f64, (s + b) as f64]);
                    out[3].push([t as f64, (1.0 - s - b) as f64]);
                }
                out
            };
            let names = ["scale", "bias", "albedo E", "1 - E"];
            let colours = [Color32::from_rgb(230, 90, 80), Color32::from_rgb(90, 200, 100), Color32::from_rgb(220, 220, 220), Color32::from_rgb(120, 160, 240)];
            ui.label(format!("along NdotV at roughness {sr:.3}"));
            let a = series(&|t| lut.lookup(t, sr as f32));
            egui_plot::Plot::new("slice nv").height(h).include_y(0.0).include_y(1.45).x_axis_label("NdotV").legend(egui_plot::Legend::default().position(egui_plot::Corner::RightTop)).show(ui, |plot| {
                for (k, pts) in a.into_iter().enumerate() {
                    plot.line(egui_plot::Line::new(names[k], pts).color(colours[k]));
                }
            });
            ui.label(format!("along roughness at NdotV {snv:.3}"));
            let b = series(&|t| lut.lookup(snv as f32, t));
            egui_plot::Plot::new("slice r").height(h).include_y(0.0).include_y(1.45).x_axis_label("roughness").legend(egui_plot::Legend::default().position(egui_plot::Corner::RightTop)).show(ui, |plot| {
                for (k, pts) in b.into_iter().enumerate() {
                    plot.line(egui_plot::Line::new(names[k], pts).color(colours[k]));
                }
            });
        });
    });
    app.lut_hover = hover;
    if let Some((nv, r)) = clicked {
        let mut s = app.settings.lut.clone();
        s.slice_n_dot_v = nv;
        s.slice_roughness = r;
        app.push(Command::SetLutSettings(s));
    }
}
