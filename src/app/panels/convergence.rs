//! The Convergence panel: `envscope converge` on a job for the Preview's scene and the loaded
//! map ([`crate::model::converge`]): relMSE against seconds on log-log axes, a table of
//! efficiency `1 / (relMSE x seconds)` at the budget, and the rows as CSV.

use crate::app::widgets::{self, strategy_colour};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::model::converge::{run_converge, write_csv, ConvergeResult, ConvergeSettings, LiveStudy, ReferenceSlot};
use crate::model::jobs::{take_finished, Job};
use crate::trace::converge::run_label;
use crate::trace::render::LightStrategy;
use crate::trace::sampler::SamplerKind;
use eframe::egui;
use std::path::PathBuf;
use std::sync::Arc;

pub struct ConvergencePanel {
    pub settings: ConvergeSettings,
    pub result: Option<Arc<ConvergeResult>>,
    /// The last CSV written.
    pub csv_written: Option<PathBuf>,
    job: Option<Job<ConvergeResult>>,
    /// The running study's rows so far: its curves grow while it runs.
    live: LiveStudy,
    /// The last study's reference: a rerun with other strategies, samplers or budget starts
    /// from it.
    kept_reference: ReferenceSlot,
    csv_job: Option<Job<Option<PathBuf>>>,
}

impl ConvergencePanel {
    pub fn new(settings: ConvergeSettings) -> ConvergencePanel {
        ConvergencePanel {
            settings,
            result: None,
            csv_written: None,
            job: None,
            live: LiveStudy::default(),
            kept_reference: ReferenceSlot::default(),
            csv_job: None,
        }
    }

    /// Run the study for the current scene and map.
    pub fn run(&mut self, shared: &mut Shared) {
        let Some(env) = shared.trace_env() else { return };
        let (id, scene, name) = (shared.map_id(), shared.scene.current(), shared.scene.name.clone());
        let settings = self.settings.clone();
        // A fresh slot: rows of a study still stopping cannot land in this one's.
        self.live = LiveStudy::default();
        let (live, kept) = (self.live.clone(), self.kept_reference.clone());
        self.job = Some(shared.jobs.spawn(format!("converge: {name}"), move |pr| {
            run_converge(&scene, name, id, &env, &settings, pr, &live, &kept)
        }));
    }

    /// What the plot and tables show: the running study's rows so far, else the last finished
    /// study.
    fn shown(&self) -> Option<Arc<ConvergeResult>> {
        let live = self.job.as_ref().and_then(|_| self.live.lock().ok().and_then(|l| l.clone()));
        live.or_else(|| self.result.clone())
    }

    /// Write the rows as CSV to `path`.
    pub fn export_csv(&mut self, shared: &mut Shared, path: PathBuf) {
        let (Some(c), None) = (self.result.clone(), &self.csv_job) else { return };
        self.csv_job = Some(shared.jobs.spawn("csv", move |_| write_csv(&c.report, &path).map(Some)));
    }
}

impl Panel for ConvergencePanel {
    fn id(&self) -> PanelId {
        PanelId::Convergence
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.job) {
            Some(Ok(c)) if c.map_id == shared.map_id() => self.result = Some(Arc::new(c)),
            Some(Ok(_)) => {}
            Some(Err(e)) => shared.job_ended("convergence study failed", e),
            None => {}
        }
        match take_finished(&mut self.csv_job) {
            Some(Ok(Some(p))) => {
                shared.toast(format!("wrote {}", p.display()), None, false);
                self.csv_written = Some(p);
            }
            Some(Ok(None)) => {}
            Some(Err(e)) => shared.job_ended("CSV not written", e),
            None => {}
        }
    }

    fn map_loaded(&mut self, _shared: &mut Shared) {
        self.result = None;
        self.job = None;
        self.live = LiveStudy::default();
    }

    fn screenshot_setup(&mut self, shared: &mut Shared) {
        self.settings.budget_seconds = 0.5;
        self.settings.reference_spp = 64;
        shared.push(Command::RunConvergence);
    }

    fn has_content(&self) -> bool {
        self.result.is_some()
    }

    fn has_first_result(&self) -> bool {
        self.shown().is_some()
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("Convergence");
        ui.label(format!("scene {} (pick it and edit materials in Preview), CPU tracer", shared.scene.name));
        let mut s = self.settings.clone();
        ui.label("strategies");
        widgets::subset_checkboxes(
            ui,
            &LightStrategy::ALL,
            &mut s.strategies,
            LightStrategy::name,
            widgets::light_strategy_tip,
        );
        ui.label("samplers");
        widgets::subset_checkboxes(ui, &SamplerKind::ALL, &mut s.samplers, SamplerKind::name, widgets::sampler_tip);
        egui::Grid::new("converge options").num_columns(2).show(ui, |ui| {
            let l = ui.label("budget per strategy (s)");
            ui.add(egui::Slider::new(&mut s.budget_seconds, 0.1..=60.0).logarithmic(true))
                .labelled_by(l.id)
                .on_hover_text("compute seconds each strategy renders for (1, 2, 4, ... spp until it is spent)");
            ui.end_row();
            let l = ui.label("reference spp");
            ui.add(egui::Slider::new(&mut s.reference_spp, 16..=16384).logarithmic(true))
                .labelled_by(l.id)
                .on_hover_text("samples per pixel of the MIS reference (two halves: its own noise is reported)");
            ui.end_row();
            let l = ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.seed))
                .labelled_by(l.id)
                .on_hover_text("the same seed gives the same curves");
            ui.end_row();
        });
        if s != self.settings {
            shared.push(Command::SetConvergeSettings(s));
        }
        if ui
            .add_enabled(shared.map.is_some(), egui::Button::new("Run"))
            .on_hover_text("the study in the background: relMSE against compute seconds per strategy")
            .clicked()
        {
            shared.push(Command::RunConvergence);
        }
        if ui
            .add_enabled(self.result.is_some(), egui::Button::new("Export CSV…"))
            .on_hover_text("one row per strategy, sampler and spp: seconds, relMSE, efficiency")
            .on_disabled_hover_text("run the study first")
            .clicked()
        {
            shared.push(Command::ExportCsv(None));
        }
        if let Some(p) = &self.csv_written {
            ui.label(format!("written {}", p.display()));
        }
        let Some(c) = self.shown() else { return };
        let r = &c.report;
        ui.separator();
        ui.heading("Reference");
        ui.label(format!(
            "{}: {} spp, {}, its own noise relMSE {}",
            r.reference.source,
            r.reference.spp.map_or("-".into(), |s| s.to_string()),
            r.reference.strategy.map_or("-".into(), |s| s.to_string()),
            r.reference.noise_relmse.map_or("-".into(), |n| format!("{n:.2e}"))
        ));
        ui.label(format!("scene {}; relMSE epsilon {:.0e}", c.scene_name, r.relmse_epsilon));
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(c) = self.shown() else {
            ui.centered_and_justified(|ui| {
                ui.label(if self.job.is_some() {
                    "rendering the reference…"
                } else {
                    "press Run to measure relMSE against time for each strategy"
                })
            });
            return;
        };
        let r = &c.report;
        let stable = shared.stable_for_snapshots;
        let table_h = 40.0 + 22.0 * r.strategies.len() as f32;
        let plot_h = (ui.available_height() - table_h - 30.0).max(150.0);
        egui_plot::Plot::new("convergence")
            .height(plot_h)
            .legend(egui_plot::Legend::default())
            .x_axis_label("seconds (log scale)")
            .y_axis_label("relMSE (log scale)")
            .x_axis_formatter(|m, _| crate::app::widgets::fmt_log10_tick(m.value))
            .y_axis_formatter(|m, _| crate::app::widgets::fmt_log10_tick(m.value))
            .show(ui, |plot| {
                // Every run with rows, finished or (while the study runs) still measuring.
                let mut runs: Vec<(LightStrategy, SamplerKind)> = Vec::new();
                for row in &r.rows {
                    if !runs.contains(&(row.strategy, row.sampler)) {
                        runs.push((row.strategy, row.sampler));
                    }
                }
                for (strategy, sampler) in runs {
                    let pts: Vec<[f64; 2]> = r
                        .rows
                        .iter()
                        .filter(|row| {
                            row.strategy == strategy && row.sampler == sampler && row.relmse > 0.0 && row.seconds > 0.0
                        })
                        .map(|row| [row.seconds.log10(), row.relmse.log10()])
                        .collect();
                    let colour = strategy_colour(strategy);
                    let label = run_label(strategy, sampler);
                    // The strategy's colour; the Sobol' sampler's curve dashed.
                    let style = match sampler {
                        SamplerKind::Independent => egui_plot::LineStyle::Solid,
                        SamplerKind::Sobol => egui_plot::LineStyle::dashed_dense(),
                    };
                    plot.line(egui_plot::Line::new(label.clone(), pts.clone()).color(colour).style(style));
                    plot.points(egui_plot::Points::new(label, pts).radius(3.0).color(colour));
                }
            });
        ui.heading("Efficiency at the budget: 1 / (relMSE x seconds)");
        let best = r.strategies.iter().map(|s| s.efficiency()).fold(0.0, f64::max);
        egui::Grid::new("efficiency").num_columns(6).striped(true).show(ui, |ui| {
            for h in ["strategy", "M samples/s", "seconds", "relMSE", "efficiency", "vs best"] {
                ui.label(h);
            }
            ui.end_row();
            for s in &r.strategies {
                let eff = s.efficiency();
                ui.colored_label(strategy_colour(s.strategy), run_label(s.strategy, s.sampler));
                if stable {
                    ui.monospace("-");
                    ui.monospace("-");
                } else {
                    ui.monospace(format!("{:.2}", s.samples_per_second / 1e6));
                    ui.monospace(format!("{:.2}", s.seconds_at_budget));
                }
                ui.monospace(format!("{:.3e}", s.relmse_at_budget));
                ui.monospace(format!("{eff:.3e}"));
                ui.monospace(format!("{:.2}x", eff / best.max(1e-300)));
                ui.end_row();
            }
        });
    }
}
