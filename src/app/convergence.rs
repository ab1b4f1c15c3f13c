//! The Convergence panel: `envscope converge` on a job for the current scene and map (CPU
//! tracer): a MIS reference rendered in two halves (its own noise reported), then 1, 2, 4, ...
//! spp per strategy while the next doubling fits the budget and one render sized to the
//! budget. relMSE against seconds on log-log axes, a table of efficiency
//! `1 / (relMSE x seconds)` at the budget, and the rows as CSV.

use super::jobs::JobProgress;
use super::{Command, EnvscopeApp};
use crate::image::HdrImage;
use crate::trace::converge::{converge, render_reference, ConvergeOptions, ConvergeReport};
use crate::trace::render::{LightStrategy, TraceOptions};
use crate::scene::Scene;
use eframe::egui::{self, Color32};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Study options (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ConvergeSettings {
    pub strategies: Vec<LightStrategy>,
    /// Budget per strategy, seconds.
    pub budget_seconds: f64,
    pub reference_spp: u32,
    pub seed: u64,
}

impl Default for ConvergeSettings {
    fn default() -> Self {
        ConvergeSettings { strategies: LightStrategy::ALL.to_vec(), budget_seconds: 2.0, reference_spp: 512, seed: 1 }
    }
}

/// A finished study.
pub struct ConvergeResult {
    pub map_id: u64,
    pub scene_name: String,
    pub report: ConvergeReport,
}

/// Render the reference and run the study (job thread).
pub fn run_converge(scene: &Scene, scene_name: String, map_id: u64, env: &Arc<HdrImage>, settings: &ConvergeSettings, progress: &JobProgress) -> Result<ConvergeResult, String> {
    use crate::progress::Progress;
    if settings.strategies.is_empty() {
        return Err("pick at least one strategy".into());
    }
    progress.update(0.0, "reference");
    // The reference takes the first fifth of the bar.
    struct Scaled<'a>(&'a JobProgress, f64, f64);
    impl Progress for Scaled<'_> {
        fn update(&self, f: f64, stage: &str) {
            self.0.update(self.1 + self.2 * f, stage);
        }
        fn cancelled(&self) -> bool {
            self.0.cancelled()
        }
    }
    let trace = TraceOptions::default();
    let (reference, info) = render_reference(scene, env, TraceOptions { strategy: LightStrategy::Mis, ..trace }, settings.reference_spp.max(2), settings.seed ^ 0x2EF, &Scaled(progress, 0.0, 0.2)).map_err(|e| e.to_string())?;
    let opts = ConvergeOptions { strategies: settings.strategies.clone(), max_seconds: settings.budget_seconds.max(0.01), seed: settings.seed, trace, max_spp: 1 << 16 };
    let report = converge(scene, env, &reference, info, &opts, &Scaled(progress, 0.2, 0.8)).map_err(|e| e.to_string())?;
    progress.update(1.0, "done");
    Ok(ConvergeResult { map_id, scene_name, report })
}

/// Write the rows as CSV.
pub fn write_csv(report: &ConvergeReport, path: &Path) -> Result<PathBuf, String> {
    std::fs::write(path, report.csv()).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path.to_path_buf())
}

pub fn strategy_colour(s: LightStrategy) -> Color32 {
    match s {
        LightStrategy::Bsdf => Color32::from_rgb(230, 120, 70),
        LightStrategy::Env => Color32::from_rgb(90, 170, 240),
        LightStrategy::Uniform => Color32::from_rgb(170, 170, 170),
        LightStrategy::Mis => Color32::from_rgb(100, 210, 110),
        LightStrategy::MisCompensated => Color32::from_rgb(220, 200, 80),
    }
}

pub fn controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("Convergence");
    ui.label(format!("scene {} (pick it and edit materials in Preview), CPU tracer", app.settings.preview.scene));
    let mut s = app.settings.converge.clone();
    ui.label("strategies");
    ui.horizontal_wrapped(|ui| {
        for st in LightStrategy::ALL {
            let mut on = s.strategies.contains(&st);
            if ui.checkbox(&mut on, st.name()).changed() {
                if on {
                    s.strategies.push(st);
                    s.strategies.sort_by_key(|x| LightStrategy::ALL.iter().position(|y| y == x));
                } else {
                    s.strategies.retain(|x| *x != st);
                }
            }
        }
    });
    egui::Grid::new("converge options").num_columns(2).show(ui, |ui| {
        let l = ui.label("budget per strategy (s)");
        ui.add(egui::Slider::new(&mut s.budget_seconds, 0.1..=60.0).logarithmic(true)).labelled_by(l.id);
        ui.end_row();
        let l = ui.label("reference spp");
        ui.add(egui::Slider::new(&mut s.reference_spp, 16..=16384).logarithmic(true)).labelled_by(l.id);
        ui.end_row();
        let l = ui.label("seed");
        ui.add(egui::DragValue::new(&mut s.seed)).labelled_by(l.id);
        ui.end_row();
    });
    if s != app.settings.converge {
        app.push(Command::SetConvergeSettings(s));
    }
    if ui.add_enabled(app.map.is_some(), egui::Button::new("Run")).clicked() {
        app.push(Command::RunConvergence);
    }
    if ui.add_enabled(app.convergence.is_some(), egui::Button::new("Export CSV…")).clicked() {
        app.push(Command::ExportCsv(None));
    }
    if let Some(p) = &app.csv_written {
        ui.label(format!("written {}", p.display()));
    }
    let Some(c) = &app.convergence else { return };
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

pub fn view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let Some(c) = &app.convergence else {
        ui.centered_and_justified(|ui| ui.label(if app.busy() { "running…" } else { "press Run to measure relMSE against time for each strategy" }));
        return;
    };
    let r = &c.report;
    let stable = app.stable_for_snapshots;
    let table_h = 40.0 + 22.0 * r.strategies.len() as f32;
    let plot_h = (ui.available_height() - table_h - 30.0).max(150.0);
    egui_plot::Plot::new("convergence")
        .height(plot_h)
        .legend(egui_plot::Legend::default())
        .x_axis_label("seconds (log10)")
        .y_axis_label("relMSE (log10)")
        .x_axis_formatter(|m, _| format!("1e{:.1}", m.value))
        .y_axis_formatter(|m, _| format!("1e{:.1}", m.value))
        .show(ui, |plot| {
            for s in &r.strategies {
                let pts: Vec<[f64; 2]> = r.rows.iter().filter(|row| row.strategy == s.strategy && row.relmse > 0.0 && row.seconds > 0.0).map(|row| [row.seconds.log10(), row.relmse.log10()]).collect();
                let colour = strategy_colour(s.strategy);
                plot.line(egui_plot::Line::new(s.strategy.name(), pts.clone()).color(colour));
                plot.points(egui_plot::Points::new(s.strategy.name(), pts).radius(3.0).color(colour));
            }
        });
    ui.heading("Efficiency at the budget: 1 / (relMSE x seconds)");
    let best = r.strategies.iter().map(|s| 1.0 / (s.relmse_at_budget * s.seconds_at_budget).max(1e-300)).fold(0.0, f64::max);
    egui::Grid::new("efficiency").num_columns(6).striped(true).show(ui, |ui| {
        for h in ["strategy", "M samples/s", "seconds", "relMSE", "efficiency", "vs best"] {
            ui.label(h);
        }
        ui.end_row();
        for s in &r.strategies {
            let eff = 1.0 / (s.relmse_at_budget * s.seconds_at_budget).max(1e-300);
            ui.colored_label(strategy_colour(s.strategy), s.strategy.name());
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
