//! The frame around the panels: the menu and tab bar with the running jobs, the status bar
//! with the probe, the side panel and centre of the shown panel, and the notifications.

use super::shortcuts::{self, keys_of, Action};
use super::widgets::fmt_value;
use super::{Command, EnvscopeApp, Panel, Shared};
use eframe::egui::{self, Color32};

/// Draw the whole app.
pub fn draw(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let fill = |f: egui::Frame| if app.panels_over_clear { f.fill(Color32::TRANSPARENT) } else { f };
    let (side, centre) = (fill(egui::Frame::side_top_panel(ui.style())), fill(egui::Frame::central_panel(ui.style())));
    egui::Panel::top("menu").frame(side).show(ui, |ui| top_bar(app, ui));
    if !app.presentation {
        egui::Panel::bottom("status").frame(side).show(ui, |ui| status_bar(app, ui));
    }
    let shown = app.shown;
    let controls = app.controls_shown && !app.presentation;
    let EnvscopeApp { shared, panels, help, .. } = app;
    let panel: &mut dyn Panel = panels.get_mut(shown);
    if controls {
        egui::Panel::left("controls").default_size(290.0).size_range(220.0..=480.0).resizable(true).frame(side).show(
            ui,
            |ui| {
                // Each tab keeps its own scroll position. Content wider than the panel scrolls
                // sideways instead of widening it, so the panel keeps the width the user gave it
                // on every tab.
                egui::ScrollArea::both()
                    .id_salt(("controls", shown))
                    .auto_shrink([false, false])
                    .show(ui, |ui| panel.controls(ui, shared));
            },
        );
    }
    shared.probe_seen = false;
    egui::CentralPanel::default().frame(centre).show(ui, |ui| panel.view(ui, shared));
    if !shared.probe_seen && shared.probe.is_some() {
        // Nothing under the cursor reads the map this frame (it left the image, or the tab
        // changed). The status bar was drawn before the centre, so draw once more without it.
        shared.probe = None;
        ui.ctx().request_repaint();
    }
    toasts(shared, ui.ctx());
    if let Some(c) = shared.dialogs.show(ui.ctx()) {
        shared.push(c);
    }
    let was_open = *help;
    shortcuts::help_overlay(ui.ctx(), help);
    if was_open && !*help {
        // Closed with its own button: keep the state in step through the command queue too.
        shared.push(Command::SetHelp(false));
    }
}

fn top_bar(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.add(egui::Button::new("Open…").shortcut_text(keys_of(Action::Open))).clicked() {
                app.push(Command::OpenDialog);
                ui.close();
            }
            if ui.add(egui::Button::new("Open B to compare…").shortcut_text(keys_of(Action::OpenCompare))).clicked() {
                app.push(Command::OpenCompare(None));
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
            if ui.add(egui::Button::new("Export the bake…").shortcut_text(keys_of(Action::Export))).clicked() {
                app.push(Command::ExportBake(None));
                ui.close();
            }
            if ui.button("Quit").clicked() {
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
        });
        ui.menu_button("View", |ui| view_menu(app, ui));
        ui.separator();
        let tabs: Vec<_> = app.panels.all().iter().map(|p| (p.id(), p.title())).collect();
        for (n, (id, title)) in tabs.into_iter().enumerate() {
            if ui.selectable_label(app.shown == id, title).on_hover_text(format!("key {}", n + 1)).clicked() {
                app.push(Command::ShowPanel(id));
            }
        }

        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            // One pill per job, right to left, each with its own stop button: the pill says
            // what runs, how far it is and how long it has left; the stage is on hover.
            let jobs = app.shared.jobs.running();
            if jobs.len() > 1 && ui.small_button("Stop all").on_hover_text("stop every running job").clicked() {
                app.push(Command::CancelJobs);
            }
            for j in jobs {
                let eta = j.eta_seconds.map(|s| format!(" · {}", fmt_seconds(s))).unwrap_or_default();
                if ui.small_button("x").on_hover_text(format!("stop {}", j.label)).clicked() {
                    app.push(Command::CancelJob(j.id));
                }
                let text = format!("{} {:.0}%{eta}", j.label, 100.0 * j.fraction);
                let width = (text.chars().count() as f32 * 7.0 + 16.0).clamp(60.0, 240.0);
                ui.add(egui::ProgressBar::new(j.fraction as f32).desired_width(width).text(text)).on_hover_text(
                    format!("{}: {} ({:.0}%{}; running {:.1} s)", j.label, j.stage, 100.0 * j.fraction, eta, j.seconds),
                );
            }
        });
    });
}

/// A duration left, as a job pill shows it: "12 s left", "3 min left".
fn fmt_seconds(s: f64) -> String {
    if s < 90.0 {
        format!("{:.0} s left", s.max(0.0))
    } else {
        format!("{:.0} min left", s / 60.0)
    }
}

fn view_menu(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let mut item = |ui: &mut egui::Ui, label: &str, action: Action| {
        if ui.add(egui::Button::new(label).shortcut_text(keys_of(action))).clicked() {
            for c in shortcuts::commands(app, action) {
                app.push(c);
            }
            ui.close();
        }
    };
    item(ui, "Exposure +0.5 EV", Action::ExposureUp);
    item(ui, "Exposure -0.5 EV", Action::ExposureDown);
    ui.separator();
    item(ui, "Fit (Viewer)", Action::Fit);
    item(ui, "Zoom in (Viewer)", Action::ZoomIn);
    item(ui, "Zoom out (Viewer)", Action::ZoomOut);
    ui.separator();
    item(ui, "Next strategy (Preview)", Action::NextStrategy);
    item(ui, "Presentation mode", Action::Presentation);
    item(ui, "Keyboard shortcuts", Action::Help);
    ui.separator();
    let mut shown = app.controls_shown;
    if ui.checkbox(&mut shown, "Side panel").on_hover_text("hide it to give the view the whole window").changed() {
        app.push(Command::SetControlsShown(shown));
        ui.close();
    }
}

fn status_bar(app: &EnvscopeApp, ui: &mut egui::Ui) {
    // Narrow windows give the probe a row of its own, kept (empty) while nothing is probed,
    // so that the view above never moves as the cursor enters or leaves an image.
    if ui.available_width() < STATUS_ONE_ROW_WIDTH {
        ui.horizontal(|ui| map_line(app, ui));
        ui.horizontal(|ui| match &app.shared.probe {
            Some(p) => probe_line(p, ui),
            None => {
                ui.weak("point at an image to read its texels");
            }
        });
    } else {
        ui.horizontal(|ui| {
            map_line(app, ui);
            if let Some(p) = &app.shared.probe {
                ui.separator();
                probe_line(p, ui);
            }
        });
    }
}

/// Below this width the status bar takes two rows (the map, then the probe).
const STATUS_ONE_ROW_WIDTH: f32 = 1000.0;

/// Text that is never wrapped inside itself (a row cuts whole items).
fn item(ui: &mut egui::Ui, text: String, mono: bool) -> egui::Response {
    let t = if mono { egui::RichText::new(text).monospace() } else { egui::RichText::new(text) };
    ui.add(egui::Label::new(t).wrap_mode(egui::TextWrapMode::Extend))
}

fn map_line(app: &EnvscopeApp, ui: &mut egui::Ui) {
    let s = &app.shared;
    match &s.map {
        Some(m) if s.stable_for_snapshots => {
            item(ui, format!("{}  {}x{} {}", m.name, m.image.width(), m.image.height(), m.layout.name()), false)
        }
        Some(m) => item(
            ui,
            format!(
                "{}  {}x{} {}  loaded in {:.2} s",
                m.name,
                m.image.width(),
                m.image.height(),
                m.layout.name(),
                m.load_seconds
            ),
            false,
        ),
        None => item(ui, "no map".into(), false),
    };
    if let Some(m) = s
        .map
        .as_ref()
        .filter(|m| m.display.image.width() < m.image.width() || m.display.image.height() < m.image.height())
    {
        ui.separator();
        item(ui, format!("shown at {}x{}", m.display.image.width(), m.display.image.height()), false).on_hover_text(
            "the display is a solid-angle-weighted reduction of the map; every number comes from the full map",
        );
    }
    if !s.stable_for_snapshots {
        ui.separator();
        item(ui, format!("frame {:.1} ms", app.last_frame_ms), false);
    }
}

/// The probe, most used first (texel, colour, luminance), so a narrow window cuts the least
/// used.
fn probe_line(p: &crate::model::display::Probe, ui: &mut egui::Ui) {
    item(ui, format!("({}, {})", p.texel.0, p.texel.1), true).on_hover_text("texel column and row");
    let a_name = if p.b_rgb.is_some() { "A" } else { "RGB" };
    item(ui, format!("{a_name} {} {} {}", fmt_value(p.rgb[0]), fmt_value(p.rgb[1]), fmt_value(p.rgb[2])), true);
    if let Some(b) = p.b_rgb {
        item(ui, format!("B {} {} {}", fmt_value(b[0]), fmt_value(b[1]), fmt_value(b[2])), true)
            .on_hover_text("the compared image (B) in the same direction");
        let (ya, yb) = (p.luminance, crate::luminance(b));
        let rel = if ya.abs() > 0.0 { format!(" ({:+.1}%)", 100.0 * (yb - ya) / ya) } else { String::new() };
        item(ui, format!("ΔY {}{rel}", fmt_value(yb - ya)), true).on_hover_text("B's luminance minus A's");
    }
    item(ui, format!("Y {}", fmt_value(p.luminance)), true).on_hover_text("luminance (Rec. 709)");
    item(ui, format!("θ {:.1}° φ {:.1}°", p.theta_deg, p.phi_deg), true)
        .on_hover_text("polar angle from +Y and azimuth of the direction");
    item(ui, format!("dir {:+.3} {:+.3} {:+.3}", p.dir.x, p.dir.y, p.dir.z), true)
        .on_hover_text("unit direction (right-handed, +Y up)");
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::{AppOptions, Settings};

    /// Rectangles filled with the panel colour that cover at least 5% of a 1000x700 window,
    /// in the second frame the app draws.
    fn large_panel_fills(panels_over_clear: bool) -> usize {
        let ctx = egui::Context::default();
        let mut app = EnvscopeApp::new(Settings::default(), &AppOptions::default(), None);
        app.panels_over_clear = panels_over_clear;
        let window = egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1000.0, 700.0));
        let input = egui::RawInput { screen_rect: Some(window), ..Default::default() };
        let mut fills = 0;
        for _ in 0..2 {
            let mut out = ctx.run_ui(input.clone(), |ui| app.ui(ui));
            // No renderer takes the font atlas here; epaint's debug builds insist it is said.
            out.textures_delta.clear();
            let panel_fill = ctx.global_style().visuals.panel_fill;
            fills = out
                .shapes
                .iter()
                .filter(|c| match &c.shape {
                    egui::Shape::Rect(r) => r.fill == panel_fill && r.rect.area() >= 0.05 * window.area(),
                    _ => false,
                })
                .count();
        }
        fills
    }

    /// In the real window the panels leave their background to the clear colour (one layer less
    /// for a software rasterizer to fill); elsewhere (egui_kittest) they paint it.
    #[test]
    fn panels_paint_no_background_over_the_clear_colour() {
        assert!(large_panel_fills(false) >= 2, "the side and central panels fill themselves");
        assert_eq!(large_panel_fills(true), 0);
    }
}
