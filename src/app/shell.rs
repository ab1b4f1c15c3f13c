//! The frame around the panels: the menu and tab bar with the running jobs, the status bar
//! with the probe, the side panel and centre of the shown panel, and the notifications.

use super::{Command, EnvscopeApp, Panel, Shared};
use eframe::egui::{self, Color32};

/// Draw the whole app.
pub fn draw(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| top_bar(app, ui));
    egui::Panel::bottom("status").show(ui, |ui| status_bar(app, ui));
    let shown = app.shown;
    let EnvscopeApp { shared, panels, .. } = app;
    let panel: &mut dyn Panel = panels.get_mut(shown);
    egui::Panel::left("controls").default_size(290.0).resizable(true).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| panel.controls(ui, shared));
    });
    shared.probe_seen = false;
    egui::CentralPanel::default().show(ui, |ui| panel.view(ui, shared));
    if !shared.probe_seen {
        // Nothing under the cursor reads the map this frame.
        shared.probe = None;
    }
    toasts(shared, ui.ctx());
}

fn top_bar(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open…").clicked() {
                app.push(Command::OpenDialog);
                ui.close();
            }
            if ui.button("Open the default map").clicked() {
                app.push(Command::OpenDefault);
                ui.close();
            }
            ui.menu_button("Recent", |ui| {
                if app.shared.recent.is_empty() {
                    ui.label("(none yet)");
                }
                for p in app.shared.recent.clone() {
                    if ui.button(p.display().to_string()).clicked() {
                        app.push(Command::Open(p));
                        ui.close();
                    }
                }
            });
            if ui.button("Quit").clicked() {
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        });
        ui.separator();
        let tabs: Vec<_> = app.panels.all().iter().map(|p| (p.id(), p.title())).collect();
        for (id, title) in tabs {
            if ui.selectable_label(app.shown == id, title).clicked() {
                app.push(Command::ShowPanel(id));
            }
        }
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let jobs = app.shared.jobs.running();
            if !jobs.is_empty() {
                if ui.button("Cancel").on_hover_text("stop every running job").clicked() {
                    app.push(Command::CancelJobs);
                }
                for j in jobs {
                    let eta = j.eta_seconds.map(|s| format!(", {s:.0} s left")).unwrap_or_default();
                    ui.add(
                        egui::ProgressBar::new(j.fraction as f32)
                            .desired_width(140.0)
                            .text(format!("{}: {}", j.label, j.stage)),
                    )
                    .on_hover_text(format!(
                        "{}: {} ({:.0}%{eta})",
                        j.label,
                        j.stage,
                        100.0 * j.fraction
                    ));
                }
            }
        });
    });
}

fn status_bar(app: &EnvscopeApp, ui: &mut egui::Ui) {
    let s = &app.shared;
    ui.horizontal(|ui| {
        match &s.map {
            Some(m) if s.stable_for_snapshots => {
                ui.label(format!("{}  {}x{} {}", m.name, m.image.width(), m.image.height(), m.layout.name()))
            }
            Some(m) => ui.label(format!(
                "{}  {}x{} {}  loaded in {:.2} s",
                m.name,
                m.image.width(),
                m.image.height(),
                m.layout.name(),
                m.load_seconds
            )),
            None => ui.label("no map"),
        };
        if let Some(m) = s
            .map
            .as_ref()
            .filter(|m| m.display.image.width() < m.image.width() || m.display.image.height() < m.image.height())
        {
            ui.separator();
            ui.label(format!("shown at {}x{}", m.display.image.width(), m.display.image.height())).on_hover_text(
                "the display is a solid-angle-weighted reduction of the map; every number comes from the full map",
            );
        }
        if !s.stable_for_snapshots {
            ui.separator();
            ui.label(format!("frame {:.1} ms", app.last_frame_ms));
        }
        if let Some(p) = &s.probe {
            ui.separator();
            ui.monospace(format!(
                "texel ({}, {})  RGB {:.4e} {:.4e} {:.4e}  Y {:.4e}  dir ({:+.3}, {:+.3}, {:+.3})  theta \
                     {:.2}°  phi {:.2}°",
                p.texel.0,
                p.texel.1,
                p.rgb[0],
                p.rgb[1],
                p.rgb[2],
                p.luminance,
                p.dir.x,
                p.dir.y,
                p.dir.z,
                p.theta_deg,
                p.phi_deg
            ));
        }
    });
}

fn toasts(shared: &mut Shared, ctx: &egui::Context) {
    if shared.toasts.is_empty() {
        return;
    }
    let mut dismiss = None;
    egui::Area::new(egui::Id::unique("toasts")).anchor(egui::Align2::RIGHT_BOTTOM, [-12.0, -36.0]).show(ctx, |ui| {
        for (i, t) in shared.toasts.iter().enumerate() {
            let fill = if t.error { Color32::from_rgb(110, 30, 30) } else { Color32::from_rgb(30, 60, 40) };
            egui::Frame::popup(ui.style()).fill(fill).show(ui, |ui| {
                ui.set_max_width(420.0);
                ui.horizontal(|ui| {
                    ui.colored_label(Color32::WHITE, &t.text);
                    if ui.small_button("x").clicked() {
                        dismiss = Some(i);
                    }
                });
                if let Some(d) = &t.detail {
                    ui.colored_label(Color32::from_gray(220), d);
                }
            });
        }
    });
    if let Some(i) = dismiss {
        shared.push(Command::DismissToast(i));
    }
}
