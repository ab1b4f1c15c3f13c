//! The Samples panel: 2^8 .. 2^20 seeded samples of a strategy over the map and on the sphere,
//! their histogram beside the integrated pdf on the chi-square grid, the test's verdict, and
//! the total-power estimate of every strategy at the same count.

use crate::app::widgets;
use crate::app::{Command, Panel, PanelId, Shared};
use crate::model::display::Look;
use crate::model::jobs::{take_finished, Job};
use crate::model::samples::{draw_samples, sample_images, SampleResult, SampleSettings};
use crate::sampling::Strategy;
use eframe::egui::{self, Color32, TextureHandle, Vec2};

pub struct SamplesPanel {
    pub settings: SampleSettings,
    pub result: Option<SampleResult>,
    job: Option<Job<SampleResult>>,
    /// The four images and the look and sample set they show.
    textures: Option<(String, [TextureHandle; 4])>,
}

impl SamplesPanel {
    pub fn new(settings: SampleSettings) -> SamplesPanel {
        SamplesPanel { settings, result: None, job: None, textures: None }
    }

    /// Draw a sample set for the loaded map.
    pub fn draw(&mut self, shared: &mut Shared, settings: SampleSettings) {
        self.settings = SampleSettings {
            log2_n: settings.log2_n.clamp(*SampleSettings::LOG2_RANGE.start(), *SampleSettings::LOG2_RANGE.end()),
            ..settings
        };
        let Some(map) = shared.map.clone() else { return };
        let (settings, look) = (self.settings, shared.look);
        self.job = Some(
            shared
                .jobs
                .spawn(format!("samples: {}", settings.strategy), move |pr| draw_samples(&map, settings, look, pr)),
        );
    }

    fn textures(&mut self, ctx: &egui::Context, shared: &Shared) -> Option<[TextureHandle; 4]> {
        let s = self.result.as_ref()?;
        let map = shared.map.as_ref()?;
        let look: Look = shared.look;
        let key = format!("{}-{:?}-{}-{}-{:?}", s.map_id, s.strategy, s.n, s.seed, look);
        if let Some((k, t)) = &self.textures {
            if *k == key {
                return Some(t.clone());
            }
        }
        let fresh;
        let images = match &s.images {
            Some((made_for, images)) if *made_for == look => images,
            _ => {
                fresh = sample_images(map, s, &look);
                &fresh
            }
        };
        let names = ["scatter", "sphere", "histogram", "expected"];
        let out: [TextureHandle; 4] =
            std::array::from_fn(|i| widgets::texture(ctx, names[i], images[i].0, images[i].1, &images[i].2));
        self.textures = Some((key, out.clone()));
        Some(out)
    }
}

impl Panel for SamplesPanel {
    fn id(&self) -> PanelId {
        PanelId::Samples
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(s)) if s.map_id == shared.map_id() => self.result = Some(s),
            Some(Ok(_)) => {}
            Some(Err(e)) => shared.job_ended("samples not drawn", e),
            None => {}
        }
    }

    fn map_loaded(&mut self, _shared: &mut Shared) {
        self.result = None;
        self.job = None;
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        shared.push(Command::DrawSamples(self.settings));
    }

    fn has_content(&self) -> bool {
        self.result.is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("Draw samples");
        let mut s = self.settings;
        egui::ComboBox::from_label("strategy ").selected_text(s.strategy.name()).show_ui(ui, |ui| {
            for st in Strategy::ALL {
                ui.selectable_value(&mut s.strategy, st, st.name());
            }
        });
        ui.add(egui::Slider::new(&mut s.log2_n, SampleSettings::LOG2_RANGE).text("log2 N"));
        ui.horizontal(|ui| {
            let label = ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.seed)).labelled_by(label.id);
        });
        if s != self.settings {
            shared.push(Command::SetSampleSettings(s));
        }
        if ui.button(format!("Draw {} samples", s.n())).clicked() {
            shared.push(Command::DrawSamples(s));
        }
        let Some(s) = &self.result else { return };
        ui.separator();
        let r = &s.chi2;
        let (text, colour) = match (r.has_verdict, r.pass) {
            (false, _) => ("NO VERDICT", Color32::from_rgb(110, 110, 110)),
            (true, true) => ("PASS", Color32::from_rgb(60, 170, 80)),
            (true, false) => ("FAIL", Color32::from_rgb(200, 60, 60)),
        };
        egui::Frame::new().fill(colour).inner_margin(6.0).show(ui, |ui| {
            ui.colored_label(Color32::WHITE, format!("chi-square {text}: {} samples of {}", s.n, s.strategy));
        });
        egui::Grid::new("chi2").num_columns(2).show(ui, |ui| {
            let mut row = |k: &str, v: String| {
                ui.label(k);
                ui.monospace(v);
                ui.end_row();
            };
            row("statistic", format!("{:.2}", r.statistic));
            row("degrees of freedom", r.dof.to_string());
            row("p-value", if r.has_verdict { format!("{:.4}", r.p_value) } else { "-".into() });
            row("significance", format!("{:.4}", r.significance));
            row("pooled cells", r.pooled_cells.to_string());
        });
        if let Some(why) = &r.reason {
            ui.label(why);
        }
        ui.separator();
        ui.heading("Total power, every strategy at this N");
        egui::Grid::new("estimates").num_columns(4).striped(true).show(ui, |ui| {
            ui.label("strategy");
            ui.label("estimate");
            ui.label("std error");
            ui.label("rel. error");
            ui.end_row();
            for e in &s.estimates {
                ui.label(e.strategy.name());
                ui.monospace(format!("{:.5e}", e.mean));
                ui.monospace(format!("{:.2e}", e.std_error));
                ui.monospace(e.relative_error.map(|r| format!("{r:+.2e}")).unwrap_or_default());
                ui.end_row();
            }
        });
        if !shared.stable_for_snapshots {
            ui.label(format!("drawn and checked in {:.2} s", s.seconds));
        }
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some([scatter, sphere, hist, expd]) = self.textures(ui.ctx(), shared) else {
            ui.centered_and_justified(|ui| ui.label("press Draw to scatter samples"));
            return;
        };
        let avail = ui.available_size();
        let half_h = (avail.y - 40.0) / 2.0;
        ui.horizontal(|ui| {
            let w = (avail.x * 0.58).min(half_h * 2.0);
            ui.vertical(|ui| {
                ui.label("samples over the map (equirect)");
                ui.image((scatter.id(), Vec2::new(w, w / 2.0)));
            });
            ui.vertical(|ui| {
                ui.label("on the sphere: seen from +Z | from -Z");
                let sw = (avail.x - w - 30.0).max(100.0);
                ui.image((sphere.id(), Vec2::new(sw, sw / 2.0)));
            });
        });
        ui.separator();
        ui.horizontal(|ui| {
            let w = (avail.x / 2.0 - 20.0).max(100.0);
            let h = (w * 51.0 / 101.0).min(half_h - 30.0);
            ui.vertical(|ui| {
                ui.label("histogram of the samples (cos theta x phi, 51 x 101, log scale)");
                ui.image((hist.id(), Vec2::new(h * 101.0 / 51.0, h)));
            });
            ui.vertical(|ui| {
                ui.label("integrated pdf (expected counts), same log scale");
                ui.image((expd.id(), Vec2::new(h * 101.0 / 51.0, h)));
            });
        });
    }
}
