//! The BRDF LUT panel: the split-sum integration table as an image over (NdotV, roughness),
//! a readout under the cursor (scale, bias, directional albedo and the multiple-scattering
//! term), the masking variant, and 1D slices at a chosen roughness and NdotV. Conventions in
//! [`crate::model::lut`].

use crate::app::widgets;
use crate::app::{Command, Panel, PanelId, Shared};
use crate::bake::brdf_lut::BrdfLut;
use crate::brdf::ggx::Masking;
use crate::model::jobs::{take_finished, Job};
use crate::model::lut::{lut_rgba8, readout, run_lut, LutChannel, LutResult, LutSettings};
use eframe::egui::{self, Color32};
use std::sync::Arc;

pub struct LutPanel {
    pub settings: LutSettings,
    pub result: Option<LutResult>,
    /// `(NdotV, roughness)` under the cursor on the table.
    pub hover: Option<(f32, f32)>,
    job: Option<Job<LutResult>>,
    texture: Option<((usize, LutChannel), egui::TextureHandle)>,
    /// Who made the LUT shown: this panel, or another (a bake with the same LUT parameters).
    made_by: &'static str,
}

/// Who made a LUT this panel baked.
const PANEL_LUT: &str = "this panel";

impl LutPanel {
    pub fn new(settings: LutSettings) -> LutPanel {
        LutPanel { settings, result: None, hover: None, job: None, texture: None, made_by: PANEL_LUT }
    }

    /// New options; the table is baked again only when masking, size or samples change.
    pub fn set(&mut self, shared: &mut Shared, settings: LutSettings) {
        let rebake =
            self.result.as_ref().is_none_or(|r| (r.lut.masking, r.lut.size, r.lut.samples) != settings.bake_params());
        self.settings = settings.clone();
        if rebake {
            if let Some((lut, who)) = shared.bakes.lut(settings.bake_params()) {
                // Made already (by a bake with these LUT parameters): shown, not baked again.
                self.result = Some(LutResult { lut });
                self.made_by = who;
                self.job = None;
                return;
            }
            self.job =
                Some(shared.jobs.spawn(format!("LUT: {:?}", settings.masking), move |pr| run_lut(&settings, pr)));
        }
    }

    fn texture(&mut self, ctx: &egui::Context, lut: &Arc<BrdfLut>) -> egui::TextureHandle {
        let key = (Arc::as_ptr(lut) as usize, self.settings.channel);
        match &self.texture {
            Some((k, t)) if *k == key => t.clone(),
            _ => {
                let t = widgets::texture(ctx, "lut", lut.size, lut.size, &lut_rgba8(lut, self.settings.channel));
                self.texture = Some((key, t.clone()));
                t
            }
        }
    }
}

impl Panel for LutPanel {
    fn id(&self) -> PanelId {
        PanelId::Lut
    }

    fn needs(&mut self, shared: &mut Shared) {
        if self.result.is_none() && self.job.is_none() {
            shared.push(Command::SetLutSettings(self.settings.clone()));
        }
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(l)) => {
                shared.bakes.add_lut((l.lut.masking, l.lut.size, l.lut.samples), l.lut.clone(), PANEL_LUT);
                self.made_by = PANEL_LUT;
                self.result = Some(l);
            }
            Some(Err(e)) => shared.job_ended("LUT not baked", e),
            None => {}
        }
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        shared.push(Command::SetLutSettings(self.settings.clone()));
    }

    fn has_content(&self) -> bool {
        self.result.is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("BRDF LUT");
        let mut s = self.settings.clone();
        ui.horizontal(|ui| {
            ui.label("masking");
            for m in Masking::ALL {
                ui.selectable_value(&mut s.masking, m, m.name()).on_hover_text(widgets::masking_tip(m));
            }
        });
        egui::Grid::new("lut options").num_columns(2).show(ui, |ui| {
            widgets::pow2_row(ui, "size", &mut s.size, 3..=9, "texels per side (NdotV across, roughness down)");
            let l = ui.label("samples per texel");
            ui.add(egui::Slider::new(&mut s.samples, 16..=8192).logarithmic(true))
                .labelled_by(l.id)
                .on_hover_text("GGX importance samples (Hammersley) per texel");
            ui.end_row();
            let channel_label = ui.label("show");
            egui::ComboBox::from_id_salt("lut channel")
                .selected_text(s.channel.name())
                .show_ui(ui, |ui| {
                    for c in LutChannel::ALL {
                        ui.selectable_value(&mut s.channel, c, c.name());
                    }
                })
                .response
                .labelled_by(channel_label.id)
                .on_hover_text("scale and bias of F0 in the split sum, or the directional albedo E = scale + bias");
            ui.end_row();
            let l = ui.label("slice roughness");
            ui.add(egui::Slider::new(&mut s.slice_roughness, 0.0..=1.0))
                .labelled_by(l.id)
                .on_hover_text("the roughness of the plot along NdotV");
            ui.end_row();
            let l = ui.label("slice NdotV");
            ui.add(egui::Slider::new(&mut s.slice_n_dot_v, 0.0..=1.0))
                .labelled_by(l.id)
                .on_hover_text("the NdotV of the plot along roughness");
            ui.end_row();
        });
        ui.label("click the table to move both slices there");
        if s != self.settings {
            shared.push(Command::SetLutSettings(s));
        }
        let Some(result) = &self.result else { return };
        let lut = result.lut.clone();
        ui.separator();
        let (nv, r, title) = match self.hover {
            Some((nv, r)) => (nv, r, "under the cursor"),
            None => (self.settings.slice_n_dot_v, self.settings.slice_roughness, "at the slices"),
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
        let what = format!("{0}x{0}, {1} samples per texel, {2}", lut.size, lut.samples, lut.masking.name());
        if shared.stable_for_snapshots {
            ui.label(format!("{what}, made by {}", self.made_by));
        } else {
            ui.label(format!("{what}, made by {} in {:.3} s", self.made_by, lut.seconds));
        }
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(lut) = self.result.as_ref().map(|r| r.lut.clone()) else {
            ui.centered_and_justified(|ui| ui.label("baking the LUT…"));
            return;
        };
        let tex = self.texture(ui.ctx(), &lut);
        let avail = ui.available_size();
        let side = (avail.y - 20.0).min(avail.x * 0.5).max(120.0);
        let (sr, snv) = (self.settings.slice_roughness as f64, self.settings.slice_n_dot_v as f64);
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
                    plot.image(egui_plot::PlotImage::new(
                        "lut",
                        tex.id(),
                        egui_plot::PlotPoint::new(0.5, 0.5),
                        [1.0, 1.0],
                    ));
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
                let colours = [
                    Color32::from_rgb(230, 90, 80),
                    Color32::from_rgb(90, 200, 100),
                    Color32::from_rgb(220, 220, 220),
                    Color32::from_rgb(120, 160, 240),
                ];
                let slice_plot = |ui: &mut egui::Ui, id: &str, x_label: &str, pts: [Vec<[f64; 2]>; 4]| {
                    egui_plot::Plot::new(id)
                        .height(h)
                        .include_y(0.0)
                        .include_y(1.45)
                        .x_axis_label(x_label)
                        .legend(egui_plot::Legend::default().position(egui_plot::Corner::RightTop))
                        .show(ui, |plot| {
                            for (k, pts) in pts.into_iter().enumerate() {
                                plot.line(egui_plot::Line::new(names[k], pts).color(colours[k]));
                            }
                        });
                };
                ui.label(format!("along NdotV at roughness {sr:.3}"));
                slice_plot(ui, "slice nv", "NdotV", series(&|t| lut.lookup(t, sr as f32)));
                ui.label(format!("along roughness at NdotV {snv:.3}"));
                slice_plot(ui, "slice r", "roughness", series(&|t| lut.lookup(snv as f32, t)));
            });
        });
        self.hover = hover;
        if let Some((nv, r)) = clicked {
            let mut s = self.settings.clone();
            s.slice_n_dot_v = nv;
            s.slice_roughness = r;
            shared.push(Command::SetLutSettings(s));
        }
    }
}
