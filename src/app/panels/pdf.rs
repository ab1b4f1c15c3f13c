//! The PDF panel: a strategy's pdf in solid angle on a log scale (inferno) with a colour bar,
//! the cursor's pdf and texel probability, and the texels that hold the most probability.

use crate::app::widgets::{self, FULL_UV};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::mapping::equirect;
use crate::model::display;
use crate::model::jobs::{take_finished, Job};
use crate::model::pdf::{build_pdf, PdfResult};
use crate::sampling::Strategy;
use eframe::egui::{self, Color32, Pos2, Rect, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};

/// What persists of the PDF panel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PdfSettings {
    pub strategy: Strategy,
}

impl Default for PdfSettings {
    fn default() -> Self {
        PdfSettings { strategy: Strategy::Env }
    }
}

pub struct PdfPanel {
    pub settings: PdfSettings,
    pub result: Option<PdfResult>,
    job: Option<Job<PdfResult>>,
    /// The (map, strategy) whose build was cancelled or failed: showing the panel does not
    /// start it again by itself (the Build button does).
    declined: Option<(u64, Strategy)>,
    texture: Option<((u64, Strategy), TextureHandle)>,
}

impl PdfPanel {
    pub fn new(settings: PdfSettings) -> PdfPanel {
        PdfPanel { settings, result: None, job: None, declined: None, texture: None }
    }

    /// Build `strategy`'s pdf for the loaded map (replacing a build under way).
    pub fn build(&mut self, shared: &mut Shared, strategy: Strategy) {
        self.settings.strategy = strategy;
        self.declined = None;
        let Some(map) = shared.map.clone() else { return };
        self.job = Some(shared.jobs.spawn(format!("pdf: {strategy}"), move |pr| build_pdf(&map, strategy, pr)));
    }

    /// Whether a build is under way.
    pub fn building(&self) -> bool {
        self.job.is_some()
    }

    fn current(&self, shared: &Shared) -> bool {
        self.result.as_ref().is_some_and(|r| r.map_id == shared.map_id() && r.strategy == self.settings.strategy)
    }

    fn texture(&mut self, ctx: &egui::Context, pdf: &PdfResult) -> TextureHandle {
        let key = (pdf.map_id, pdf.strategy);
        match &self.texture {
            Some((k, t)) if *k == key => t.clone(),
            _ => {
                let t = widgets::texture(ctx, "pdf", pdf.log_pdf.width(), pdf.log_pdf.height(), &pdf.heatmap);
                self.texture = Some((key, t.clone()));
                t
            }
        }
    }
}

impl Panel for PdfPanel {
    fn id(&self) -> PanelId {
        PanelId::Pdf
    }

    fn needs(&mut self, shared: &mut Shared) {
        let key = (shared.map_id(), self.settings.strategy);
        if shared.map.is_some() && !self.current(shared) && self.job.is_none() && self.declined != Some(key) {
            shared.push(Command::BuildPdf(self.settings.strategy));
        }
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(p)) if p.map_id == shared.map_id() => self.result = Some(p),
            Some(Ok(_)) => {}
            Some(Err(e)) => {
                self.declined = Some((shared.map_id(), self.settings.strategy));
                shared.job_ended("pdf not built", e);
            }
            None => {}
        }
    }

    fn map_loaded(&mut self, _shared: &mut Shared) {
        self.result = None;
        self.job = None;
        self.declined = None;
    }

    fn has_content(&self) -> bool {
        self.result.is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("Sampling pdf");
        let mut s = self.settings.strategy;
        egui::ComboBox::from_label("strategy")
            .selected_text(s.name())
            .show_ui(ui, |ui| {
                for st in Strategy::ALL {
                    ui.selectable_value(&mut s, st, st.name()).on_hover_text(widgets::strategy_tip(st));
                }
            })
            .response
            .on_hover_text(widgets::strategy_tip(s));
        if s != self.settings.strategy {
            shared.push(Command::BuildPdf(s));
        }
        if self.job.is_none()
            && !self.current(shared)
            && ui
                .add_enabled(shared.map.is_some(), egui::Button::new("Build"))
                .on_hover_text("build the strategy's sampling tables for the map")
                .clicked()
        {
            shared.push(Command::BuildPdf(s));
        }
        let Some(pdf) = &self.result else { return };
        let r = pdf.sampler.report();
        if shared.stable_for_snapshots {
            ui.label(format!(
                "{} over {}x{} ({:.1} MB of tables)",
                r.used,
                r.width,
                r.height,
                r.table_bytes as f64 / 1e6
            ));
        } else {
            ui.label(format!(
                "{} over {}x{} ({:.3} s to build, {:.1} MB of tables)",
                r.used,
                r.width,
                r.height,
                r.seconds,
                r.table_bytes as f64 / 1e6
            ));
        }
        if let Some(f) = &r.fallback {
            ui.label(format!("note: {f}"));
        }
        if r.sanitized_texels > 0 {
            ui.label(format!("{} NaN/Inf/negative texels sanitized", r.sanitized_texels));
        }
        ui.separator();
        ui.heading("Top texels");
        egui::Grid::new("top").num_columns(3).striped(true).show(ui, |ui| {
            ui.label("texel");
            ui.label("probability");
            ui.label("cumulative");
            ui.end_row();
            let mut cum = 0.0;
            for (x, y, p) in &pdf.top {
                cum += p;
                ui.monospace(format!("({x}, {y})"));
                ui.monospace(widgets::fmt_percent(*p));
                ui.monospace(widgets::fmt_percent(cum));
                ui.end_row();
            }
        });
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let (Some(map), Some(pdf)) = (shared.map.clone(), self.result.take()) else {
            let text = if self.job.is_some() { "building the pdf…" } else { "press Build to compute the pdf" };
            ui.centered_and_justified(|ui| ui.label(text));
            return;
        };
        let tex = self.texture(ui.ctx(), &pdf);
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let full = response.rect;
        let rect = Rect::from_min_max(full.min, Pos2::new(full.right() - 70.0, full.bottom()));
        painter.rect_filled(full, 0.0, Color32::from_gray(24));
        let img_rect = widgets::image_rect(rect, tex.size_vec2(), 1.0, Vec2::ZERO);
        painter.image(tex.id(), img_rect, FULL_UV, Color32::WHITE);
        widgets::colour_bar(
            &painter,
            Rect::from_min_max(
                Pos2::new(rect.right() + 8.0, img_rect.top() + 16.0),
                Pos2::new(full.right(), img_rect.bottom()),
            ),
            pdf.log_range,
            "pdf / sr",
        );
        if let Some(p) = response.hover_pos().filter(|p| img_rect.contains(*p)) {
            let uv =
                glam::Vec2::new((p.x - img_rect.left()) / img_rect.width(), (p.y - img_rect.top()) / img_rect.height());
            let d = equirect::uv_to_dir(uv);
            let pd = pdf.sampler.pdf(d);
            let (w, h) = (map.image.width(), map.image.height());
            let (x, y) = map.layout.texel_of_dir(w, h, d);
            let share = pd as f64 * map.layout.texel_solid_angle(w, h, x, y);
            let text = format!("pdf {pd:.4e} / sr\ntexel ({x}, {y}): {share:.4e} of all samples");
            // Left of the cursor near the right edge, so it never runs over the colour bar.
            let (at, align) = if p.x > rect.right() - 280.0 {
                (p + Vec2::new(-14.0, 14.0), egui::Align2::RIGHT_TOP)
            } else {
                (p + Vec2::new(14.0, 14.0), egui::Align2::LEFT_TOP)
            };
            painter.text(at, align, text, egui::FontId::monospace(12.0), Color32::WHITE);
            shared.set_probe(Some(display::probe(&map.image, map.layout, d)));
        }
        self.result = Some(pdf);
    }
}
