//! The Samples panel: a sample set over the map and on the sphere, its histogram beside the
//! integrated pdf of a strategy on the chi-square grid, the test's verdict and the residual.
//! The set is drawn here (2^8 .. 2^20 seeded samples of a strategy, with the total-power
//! estimate of every strategy at the same count) or loaded from another renderer's CSV ("Load
//! samples..." or a CSV dropped on the window), then checked with a diagnosis of the classic
//! bugs and, for a pdf column, the ratio of its pdf to the expected one.

use crate::app::widgets;
use crate::app::{Command, Panel, PanelId, Shared};
use crate::model::display::Look;
use crate::model::jobs::{take_finished, Job};
use crate::model::samples::{
    check_file, draw_samples_first, estimate_powers, sample_images, SampleImages, SampleResult, SampleSettings,
};
use crate::sampling::check::{CheckReport, Frame};
use crate::sampling::{EnvSampler, Estimate, Strategy};
use eframe::egui::{self, Color32, RichText, TextureHandle, Vec2};
use std::path::PathBuf;

/// The panel's images on the GPU.
#[derive(Clone)]
struct Textures {
    scatter: TextureHandle,
    sphere: TextureHandle,
    histogram: TextureHandle,
    expected: TextureHandle,
    residual: TextureHandle,
    residual_range: f64,
}

/// A finished draw or check (`None` from a dialog closed without a file); a drawn set comes
/// with its settings and sampler, from which its power estimates are made next.
type Finished = Option<(SampleResult, Option<(SampleSettings, EnvSampler)>)>;

pub struct SamplesPanel {
    pub settings: SampleSettings,
    pub result: Option<SampleResult>,
    /// Counts the results shown, so that estimates made for an earlier one are told apart.
    result_serial: u64,
    /// Drawing or checking.
    job: Option<Job<Finished>>,
    /// The power estimates of the shown drawn set (by the serial of the result they are for):
    /// the set, its test and its images are shown first, the estimates (a sampler per
    /// strategy, most of the time on a big map) follow.
    estimates_job: Option<(u64, Job<Vec<Estimate>>)>,
    /// What the job's failure is called.
    job_failure: &'static str,
    /// The images and the look and sample set they show.
    textures: Option<(String, Textures)>,
}

const PASS: Color32 = Color32::from_rgb(60, 170, 80);
const FAIL: Color32 = Color32::from_rgb(200, 60, 60);
const NO_VERDICT: Color32 = Color32::from_rgb(110, 110, 110);

impl SamplesPanel {
    pub fn new(settings: SampleSettings) -> SamplesPanel {
        SamplesPanel {
            settings,
            result: None,
            result_serial: 0,
            job: None,
            estimates_job: None,
            job_failure: "samples not drawn",
            textures: None,
        }
    }

    /// Draw a sample set for the loaded map.
    pub fn draw(&mut self, shared: &mut Shared, settings: SampleSettings) {
        self.settings = SampleSettings {
            log2_n: settings.log2_n.clamp(*SampleSettings::LOG2_RANGE.start(), *SampleSettings::LOG2_RANGE.end()),
            ..settings
        };
        let Some(map) = shared.map.clone() else { return };
        let (settings, look) = (self.settings, shared.look);
        // The estimates of the set shown are not wanted once another is on its way.
        self.stop_estimates(shared);
        self.job_failure = "samples not drawn";
        self.job = Some(shared.jobs.spawn(format!("samples: {}", settings.strategy), move |pr| {
            draw_samples_first(&map, settings, look, pr).map(|(s, sampler)| Some((s, Some((settings, sampler)))))
        }));
    }

    /// Check the samples of a CSV against the chosen strategy (None: ask with a dialog).
    pub fn load(&mut self, shared: &mut Shared, path: PathBuf) {
        let Some(map) = shared.map.clone() else { return };
        let (settings, look) = (self.settings, shared.look);
        let label = format!("check-samples: {}", path.file_name().unwrap_or_default().to_string_lossy());
        self.stop_estimates(shared);
        self.job_failure = "samples not checked";
        self.job = Some(
            shared.jobs.spawn(label, move |pr| check_file(&map, &path, settings, look, pr).map(|s| Some((s, None)))),
        );
    }

    /// Stop making the estimates of an earlier result.
    fn stop_estimates(&mut self, shared: &mut Shared) {
        if let Some((_, job)) = self.estimates_job.take() {
            shared.jobs.cancel(job.id());
        }
    }

    fn textures(&mut self, ctx: &egui::Context, shared: &Shared) -> Option<Textures> {
        let s = self.result.as_ref()?;
        let map = shared.map.as_ref()?;
        let look: Look = shared.look;
        let key = format!("{}-{:?}-{:?}-{}-{:?}", s.map_id, s.strategy, s.source, s.n, look);
        if let Some((k, t)) = &self.textures {
            if *k == key {
                return Some(t.clone());
            }
        }
        let fresh;
        let images: &SampleImages = match &s.images {
            Some((made_for, images)) if *made_for == look => images,
            _ => {
                fresh = sample_images(map, s, &look);
                &fresh
            }
        };
        let tex = |name: &str, (w, h, rgba): &(usize, usize, Vec<u8>)| widgets::texture(ctx, name, *w, *h, rgba);
        let out = Textures {
            scatter: tex("scatter", &images.scatter),
            sphere: tex("sphere", &images.sphere),
            histogram: tex("histogram", &images.histogram),
            expected: tex("expected", &images.expected),
            residual: tex("residual", &images.residual),
            residual_range: images.residual_range,
        };
        self.textures = Some((key, out.clone()));
        Some(out)
    }

    fn draw_controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let mut s = self.settings;
        egui::ComboBox::from_label("strategy ")
            .selected_text(s.strategy.name())
            .show_ui(ui, |ui| {
                for st in Strategy::ALL {
                    ui.selectable_value(&mut s.strategy, st, st.name()).on_hover_text(widgets::strategy_tip(st));
                }
            })
            .response
            .on_hover_text(widgets::strategy_tip(s.strategy));
        ui.heading("Draw samples");
        ui.add(egui::Slider::new(&mut s.log2_n, SampleSettings::LOG2_RANGE).text("log2 N"))
            .on_hover_text("how many samples to draw, as a power of two");
        ui.horizontal(|ui| {
            let label = ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.seed))
                .labelled_by(label.id)
                .on_hover_text("the same seed draws the same samples");
        });
        if ui
            .button(format!("Draw {} samples", s.n()))
            .on_hover_text("draw them, bin them against the integrated pdf and run the chi-square test")
            .clicked()
        {
            shared.push(Command::DrawSamples(s));
        }
        ui.separator();
        ui.heading("Check your renderer's samples");
        ui.label("a CSV with a header: x,y,z or u,v, optionally pdf (per steradian); or drop one on the window")
            .on_hover_text(
                "Checked against the strategy above on this map: chi-square, the pdf column against the \
                 expected pdf, and the classic bugs (flip-v, mirror-u, shift-u-half, half-texel-shift, \
                 swap-y-z, missing-sin-theta, another strategy, pdf per uv area or off by a constant).",
            );
        egui::ComboBox::from_label("directions ").selected_text(s.frame.name()).show_ui(ui, |ui| {
            for f in Frame::ALL {
                let tip = match f {
                    Frame::YUp => "the map's convention: right-handed, +Y up",
                    Frame::ZUp => "right-handed, +Z up (x right, y forward), read as (x, z, -y)",
                };
                ui.selectable_value(&mut s.frame, f, f.name()).on_hover_text(tip);
            }
        });
        ui.horizontal(|ui| {
            if ui
                .button("Load samples...")
                .on_hover_text("a CSV of your renderer's samples (or drop one on the window)")
                .clicked()
            {
                shared.push(Command::LoadSamples(None));
            }
            let loaded = self.result.as_ref().and_then(|r| r.file().map(|p| (p.to_path_buf(), r)));
            if let Some((path, r)) = loaded {
                let frame = match r.source {
                    crate::model::samples::SampleSource::File { frame, .. } => frame,
                    _ => s.frame,
                };
                if (r.strategy, frame) != (s.strategy, s.frame)
                    && ui
                        .button("Check again")
                        .on_hover_text("check the file against the strategy and frame above")
                        .clicked()
                {
                    shared.push(Command::SetSampleSettings(s));
                    shared.push(Command::LoadSamples(Some(path)));
                }
            }
        });
        if s != self.settings {
            shared.push(Command::SetSampleSettings(s));
        }
    }
}

/// An image of `size` under its caption (cut to the image's width), answering for both.
fn captioned(ui: &mut egui::Ui, caption: &str, texture: &TextureHandle, size: Vec2) -> egui::Response {
    ui.vertical(|ui| {
        ui.set_max_width(size.x);
        ui.add(egui::Label::new(caption).truncate());
        ui.image((texture.id(), size));
    })
    .response
}

/// The chi-square verdict as a coloured banner with its numbers.
fn chi2_banner(ui: &mut egui::Ui, s: &SampleResult) {
    let r = &s.chi2;
    let (text, colour) = match (r.has_verdict, r.pass) {
        (false, _) => ("NO VERDICT", NO_VERDICT),
        (true, true) => ("PASS", PASS),
        (true, false) => ("FAIL", FAIL),
    };
    egui::Frame::new().fill(colour).inner_margin(6.0).show(ui, |ui| {
        ui.colored_label(Color32::WHITE, format!("chi-square {text} against {}", s.strategy));
    });
    egui::Grid::new("chi2").num_columns(2).show(ui, |ui| {
        let mut row = |k: &str, v: String| {
            ui.label(k);
            ui.monospace(v);
            ui.end_row();
        };
        row("grid", format!("{} x {}", s.grid.cos_theta_bins, s.grid.phi_bins));
        row("statistic", format!("{:.2}", r.statistic));
        row("degrees of freedom", r.dof.to_string());
        row("p-value", if r.has_verdict { format!("{:.4}", r.p_value) } else { "-".into() });
        row("significance", format!("{:.4}", r.significance));
        row("pooled cells", r.pooled_cells.to_string());
    });
    if let Some(why) = &r.reason {
        ui.label(why);
    }
}

/// The best match as a banner with what it means.
fn best_match(ui: &mut egui::Ui, c: &CheckReport) {
    let colour = if c.best_match == "as-expected" { PASS } else { FAIL };
    egui::Frame::new().fill(colour).inner_margin(6.0).show(ui, |ui| {
        ui.colored_label(Color32::WHITE, RichText::new(format!("best match: {}", c.best_match)).strong());
    });
    if let Some(h) = c.diagnosis.iter().find(|h| h.hypothesis == c.best_match) {
        ui.label(&h.detail);
    } else if c.best_match == "unknown" {
        ui.label("no hypothesis fits: the residual shows where the samples go wrong");
    } else if c.best_match == "pdf-unknown" {
        ui.label("the directions fit; the pdf column does not, and neither a uv measure nor a constant explains it");
    }
}

/// The diagnosis: each hypothesis with its p-value and what was undone, the best match
/// highlighted.
fn diagnosis(ui: &mut egui::Ui, c: &CheckReport) {
    ui.label(RichText::new("Diagnosis: the samples tested again with each bug undone").strong());
    egui::Grid::new("diagnosis").num_columns(4).striped(true).show(ui, |ui| {
        ui.label("hypothesis");
        ui.label("p-value");
        ui.label("fits");
        ui.label("detail");
        ui.end_row();
        for h in &c.diagnosis {
            let best = h.hypothesis == c.best_match;
            let strong = |t: RichText| if best { t.strong().color(Color32::YELLOW) } else { t };
            ui.label(strong(RichText::new(h.hypothesis).monospace()));
            ui.label(strong(RichText::new(h.p_value.map_or("-".to_string(), |p| format!("{p:.4}"))).monospace()));
            ui.label(strong(RichText::new(if h.pass { "yes" } else { "" })));
            ui.label(strong(RichText::new(&h.detail).small()));
            ui.end_row();
        }
    });
}

/// The pdf column against the expected pdf: numbers and the histogram of log10 ratios.
fn pdf_column(ui: &mut egui::Ui, c: &CheckReport) {
    let Some(p) = &c.pdf else {
        ui.label("no pdf column: only the directions are checked");
        return;
    };
    ui.label(RichText::new("pdf column / expected pdf").strong());
    egui::Grid::new("pdf check").num_columns(2).show(ui, |ui| {
        let mut row = |k: &str, v: String| {
            ui.label(k);
            ui.monospace(v);
            ui.end_row();
        };
        row("median relative error", format!("{:.2e}", p.median_rel_error));
        row("worst relative error", format!("{:.2e}", p.max_rel_error));
        row("off by more than 1e-3", format!("{:.2}%", 100.0 * p.off_fraction));
        if p.where_none_expected > 0 {
            row("where none are expected", p.where_none_expected.to_string());
        }
        if let Some(u) = &c.pdf_after_undo {
            row(&format!("with {} undone", u.hypothesis), format!("{:.2e} median", u.median_rel_error));
        }
    });
    let bars: Vec<egui_plot::Bar> = p
        .log_ratio_histogram
        .iter()
        .map(|&(lo, count)| egui_plot::Bar::new(lo + 0.05, count as f64).width(0.1))
        .collect();
    egui_plot::Plot::new("pdf ratio")
        .height(130.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .x_axis_label("log10(pdf / expected)")
        .y_axis_label("samples")
        .include_x(-3.0)
        .include_x(3.0)
        .include_y(0.0)
        .show(ui, |plot| {
            plot.bar_chart(egui_plot::BarChart::new("log10 ratio", bars).color(Color32::from_rgb(90, 170, 255)));
        });
}

impl Panel for SamplesPanel {
    fn id(&self) -> PanelId {
        PanelId::Samples
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(Some((s, drawn)))) if s.map_id == shared.map_id() => {
                self.result = Some(s);
                self.result_serial += 1;
                if let (Some((settings, sampler)), Some(map)) = (drawn, shared.map.clone()) {
                    let job = shared.jobs.spawn("samples: power by every strategy", move |pr| {
                        estimate_powers(&map, settings, sampler, pr).map(|(estimates, _)| estimates)
                    });
                    self.estimates_job = Some((self.result_serial, job));
                }
            }
            Some(Ok(_)) => {}
            // The samples shown stay as they were.
            Some(Err(e)) => shared.job_ended(self.job_failure, e),
            None => {}
        }
        let estimated = self.estimates_job.as_ref().and_then(|(serial, job)| Some((*serial, job.poll()?)));
        if let Some((serial, done)) = estimated {
            self.estimates_job = None;
            match done {
                Ok(estimates) if serial == self.result_serial => {
                    if let Some(r) = &mut self.result {
                        r.estimates = estimates;
                    }
                }
                Ok(_) => {}
                Err(e) => shared.job_ended("power estimates not made", e),
            }
        }
    }

    fn map_loaded(&mut self, shared: &mut Shared) {
        // Samples from a file are checked again against the new map; drawn ones are gone.
        let file = self.result.as_ref().and_then(|r| r.file().map(|p| p.to_path_buf()));
        self.result = None;
        self.job = None;
        self.stop_estimates(shared);
        if let Some(p) = file {
            shared.push(Command::LoadSamples(Some(p)));
        }
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        shared.push(Command::DrawSamples(self.settings));
    }

    fn has_content(&self) -> bool {
        self.result.is_some() && self.estimates_job.is_none()
    }

    fn has_first_result(&self) -> bool {
        self.result.is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        self.draw_controls(ui, shared);
        let Some(s) = &self.result else { return };
        ui.separator();
        ui.label(RichText::new(s.describe()).strong());
        chi2_banner(ui, s);
        if let Some(c) = &s.check {
            ui.separator();
            best_match(ui, c);
        }
        if self.estimates_job.is_some() {
            ui.separator();
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("estimating the total power by every strategy…");
            });
        }
        if !s.estimates.is_empty() {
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
        }
        if !shared.stable_for_snapshots {
            let what = if s.check.is_some() { "read and checked" } else { "drawn and checked" };
            ui.label(format!("{what} in {:.2} s", s.seconds));
        }
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(t) = self.textures(ui.ctx(), shared) else {
            ui.centered_and_justified(|ui| ui.label("press Draw to scatter samples, or load your renderer's samples"));
            return;
        };
        let Some(s) = &self.result else { return };
        let g = s.grid;
        let whose = s.describe();
        let check = s.check.as_ref();
        egui::ScrollArea::vertical().show(ui, |ui| {
            let avail = ui.available_size();
            // With a diagnosis below, the images take 60% of the height.
            let share = if check.is_some() { 0.3 } else { 0.5 };
            let row_h = ((avail.y - 60.0) * share).max(120.0);
            ui.label(RichText::new(&whose).strong());
            ui.horizontal(|ui| {
                let w = (avail.x * 0.58).min(row_h * 2.0);
                captioned(ui, "samples over the map (equirect)", &t.scatter, Vec2::new(w, w / 2.0));
                let sw = (avail.x - w - 30.0).max(100.0).min(row_h * 2.0);
                captioned(ui, "on the sphere: seen from +Z | from -Z", &t.sphere, Vec2::new(sw, sw / 2.0));
            });
            ui.separator();
            ui.horizontal(|ui| {
                let aspect = g.phi_bins as f32 / g.cos_theta_bins as f32;
                let w = ((avail.x - 40.0) / 3.0).max(100.0);
                let h = (w / aspect).min(row_h - 30.0);
                let grid = format!("{} x {}", g.cos_theta_bins, g.phi_bins);
                let size = Vec2::new(h * aspect, h);
                captioned(ui, &format!("histogram (cos theta x phi, {grid}, log)"), &t.histogram, size);
                captioned(ui, &format!("expected of {}, same scale", s.strategy), &t.expected, size);
                let caption = format!("residual: red over-, blue under-sampled (+-{:.0} sigma)", t.residual_range);
                captioned(ui, &caption, &t.residual, Vec2::new(2.0 * h, h)).on_hover_text(
                    "(observed - expected) / sqrt(expected) per grid cell: red over-sampled, blue under-sampled; \
                     cells expecting fewer than 5 samples and off by fewer than 5 are left neutral (the \
                     chi-square test pools them)",
                );
            });
            if let Some(c) = check {
                ui.separator();
                ui.horizontal_top(|ui| {
                    ui.vertical(|ui| {
                        ui.set_max_width((avail.x * 0.62).max(300.0));
                        diagnosis(ui, c);
                    });
                    ui.vertical(|ui| pdf_column(ui, c));
                });
            }
        });
    }
}
