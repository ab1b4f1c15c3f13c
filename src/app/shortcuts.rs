//! Keyboard shortcuts: one table ([`SHORTCUTS`]) that the key handler, the help overlay, the
//! menus and the tooltips all read, so what is listed is what works. Meanings follow tev where
//! tev has the key (E / Shift+E exposure, F fit, 1-7 the tabs, arrows pan, +/- zoom).
//!
//! Keys reach the app only when no widget holds the keyboard (a text field, a focused slider
//! or drag value): there the keys edit the widget, as a user expects.

use super::{Command, EnvscopeApp, PanelId};
use crate::model::display::Projection;
use eframe::egui::{self, Key, Modifiers};

/// Exposure change of one E / Shift+E press, in EV (tev's step).
pub const EXPOSURE_STEP_EV: f32 = 0.5;
/// Zoom factor of one + / - press.
pub const ZOOM_STEP: f32 = 1.25;
/// Pan of one arrow press, in points (a tenth of a small window).
pub const PAN_STEP_POINTS: f32 = 40.0;
/// Turn of one arrow press in the perspective view, in degrees.
pub const TURN_STEP_DEG: f32 = 5.0;

/// What a shortcut does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    ExposureUp,
    ExposureDown,
    Fit,
    ZoomIn,
    ZoomOut,
    PanLeft,
    PanRight,
    PanUp,
    PanDown,
    Tab(usize),
    Open,
    OpenCompare,
    NextCompareView,
    Export,
    Presentation,
    NextStrategy,
    Help,
    Close,
}

/// One shortcut: the keys as the help overlay and the menus print them, and what it does.
#[derive(Clone, Copy, Debug)]
pub struct Shortcut {
    pub keys: &'static str,
    pub action: Action,
    pub what: &'static str,
}

/// Every shortcut, in the order the help overlay lists them.
pub const SHORTCUTS: &[Shortcut] = &[
    Shortcut { keys: "E", action: Action::ExposureUp, what: "exposure +0.5 EV" },
    Shortcut { keys: "Shift+E", action: Action::ExposureDown, what: "exposure -0.5 EV" },
    Shortcut { keys: "F", action: Action::Fit, what: "fit the image (reset pan, zoom and look-around)" },
    Shortcut { keys: "+", action: Action::ZoomIn, what: "zoom in (perspective: narrower field of view)" },
    Shortcut { keys: "-", action: Action::ZoomOut, what: "zoom out (perspective: wider field of view)" },
    Shortcut { keys: "Arrows", action: Action::PanLeft, what: "pan the image (perspective: turn the view)" },
    Shortcut {
        keys: "1-7",
        action: Action::Tab(0),
        what: "show a tab: Viewer, PDF, Samples, Mips, BRDF LUT, Preview, Convergence",
    },
    Shortcut { keys: "Ctrl+O", action: Action::Open, what: "open a map" },
    Shortcut { keys: "Ctrl+Shift+O", action: Action::OpenCompare, what: "open an image to compare with the map (B)" },
    Shortcut {
        keys: "C",
        action: Action::NextCompareView,
        what: "next compare view (Viewer, with a B): A, B, A | B, |B − A|, relative, FLIP",
    },
    Shortcut { keys: "Ctrl+E", action: Action::Export, what: "export the bake (Mips)" },
    Shortcut { keys: "S", action: Action::NextStrategy, what: "next light-sampling strategy (Preview)" },
    Shortcut {
        keys: "F11",
        action: Action::Presentation,
        what: "presentation mode: full screen, no side panel, large labels",
    },
    Shortcut { keys: "H or ?", action: Action::Help, what: "this list of shortcuts" },
    Shortcut { keys: "Esc", action: Action::Close, what: "close this list, leave presentation mode" },
];

/// The keys of `action` as printed in menus and tooltips.
pub fn keys_of(action: Action) -> &'static str {
    SHORTCUTS.iter().find(|s| s.action == action).map_or("", |s| s.keys)
}

/// The actions pressed this frame (consumed from the input so no widget sees them), unless a
/// widget holds the keyboard.
pub fn pressed(ctx: &egui::Context) -> Vec<Action> {
    if ctx.egui_wants_keyboard_input() || ctx.memory(|m| m.focused().is_some()) {
        return Vec::new();
    }
    ctx.input_mut(|i| {
        let mut out = Vec::new();
        let mut take = |mods: Modifiers, key: Key, a: Action| {
            for _ in 0..i.count_and_consume_key(mods, key) {
                out.push(a);
            }
        };
        // Most specific first: egui ignores an extra Shift when matching.
        take(Modifiers::COMMAND | Modifiers::SHIFT, Key::O, Action::OpenCompare);
        take(Modifiers::COMMAND, Key::O, Action::Open);
        take(Modifiers::COMMAND, Key::E, Action::Export);
        take(Modifiers::SHIFT, Key::E, Action::ExposureDown);
        take(Modifiers::NONE, Key::E, Action::ExposureUp);
        take(Modifiers::NONE, Key::F, Action::Fit);
        take(Modifiers::NONE, Key::Plus, Action::ZoomIn);
        take(Modifiers::NONE, Key::Equals, Action::ZoomIn);
        take(Modifiers::NONE, Key::Minus, Action::ZoomOut);
        take(Modifiers::NONE, Key::ArrowLeft, Action::PanLeft);
        take(Modifiers::NONE, Key::ArrowRight, Action::PanRight);
        take(Modifiers::NONE, Key::ArrowUp, Action::PanUp);
        take(Modifiers::NONE, Key::ArrowDown, Action::PanDown);
        let digits = [Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6, Key::Num7];
        for (n, k) in digits.into_iter().enumerate() {
            take(Modifiers::NONE, k, Action::Tab(n));
        }
        take(Modifiers::NONE, Key::S, Action::NextStrategy);
        take(Modifiers::NONE, Key::C, Action::NextCompareView);
        take(Modifiers::NONE, Key::F11, Action::Presentation);
        take(Modifiers::NONE, Key::H, Action::Help);
        take(Modifiers::NONE, Key::Questionmark, Action::Help);
        take(Modifiers::NONE, Key::Escape, Action::Close);
        out
    })
}

/// The commands of `action` in the app's current state.
pub fn commands(app: &EnvscopeApp, action: Action) -> Vec<Command> {
    let viewer = &app.panels.viewer;
    let perspective = viewer.settings.projection == Projection::Perspective;
    let on_viewer = app.shown == PanelId::Viewer;
    let mut look = app.shared.look;
    let mut pz = viewer.pan_zoom;
    let mut la = viewer.settings.look_around;
    let pan = |pz: &mut super::panels::PanZoom, dx: f32, dy: f32| pz.pan += egui::vec2(dx, dy) * PAN_STEP_POINTS;
    let turn = |la: &mut crate::model::display::LookAround, dyaw: f32, dpitch: f32| {
        la.yaw_deg = (la.yaw_deg + dyaw * TURN_STEP_DEG).rem_euclid(360.0);
        la.pitch_deg = (la.pitch_deg + dpitch * TURN_STEP_DEG).clamp(-89.0, 89.0);
    };
    match action {
        Action::ExposureUp | Action::ExposureDown => {
            let step = if action == Action::ExposureUp { EXPOSURE_STEP_EV } else { -EXPOSURE_STEP_EV };
            look.ev = (look.ev + step).clamp(-16.0, 16.0);
            vec![Command::SetLook(look)]
        }
        Action::Fit if on_viewer => vec![Command::ResetView],
        Action::ZoomIn | Action::ZoomOut if on_viewer => {
            let f = if action == Action::ZoomIn { ZOOM_STEP } else { 1.0 / ZOOM_STEP };
            if perspective {
                la.fov_deg = (la.fov_deg / f).clamp(10.0, 150.0);
                vec![Command::SetLookAround(la)]
            } else {
                // About the view's centre, as the wheel zooms about the cursor.
                let zoom = (pz.zoom * f).clamp(0.1, 256.0);
                pz.pan *= zoom / pz.zoom;
                pz.zoom = zoom;
                vec![Command::SetPanZoom(pz)]
            }
        }
        Action::PanLeft | Action::PanRight | Action::PanUp | Action::PanDown if on_viewer => {
            // Arrows move the view over the image: Left shows what is left of it.
            let (dx, dy) = match action {
                Action::PanLeft => (1.0, 0.0),
                Action::PanRight => (-1.0, 0.0),
                Action::PanUp => (0.0, 1.0),
                _ => (0.0, -1.0),
            };
            if perspective {
                turn(&mut la, -dx, dy);
                vec![Command::SetLookAround(la)]
            } else {
                pan(&mut pz, dx, dy);
                vec![Command::SetPanZoom(pz)]
            }
        }
        Action::Tab(n) => PanelId::ALL.get(n).map(|p| vec![Command::ShowPanel(*p)]).unwrap_or_default(),
        Action::Open => vec![Command::OpenDialog],
        Action::OpenCompare => vec![Command::OpenCompare(None)],
        Action::NextCompareView if on_viewer && viewer.compared.is_some() => {
            vec![Command::SetCompareView(viewer.settings.compare_view.next())]
        }
        Action::Export => vec![Command::ExportBake(None)],
        Action::NextStrategy if app.shown == PanelId::Preview => vec![Command::NextStrategy],
        Action::Presentation => vec![Command::SetPresentation(!app.presentation)],
        Action::Help => vec![Command::SetHelp(!app.help)],
        Action::Close if app.help => vec![Command::SetHelp(false)],
        Action::Close if app.presentation => vec![Command::SetPresentation(false)],
        _ => Vec::new(),
    }
}

/// Read this frame's shortcuts and queue their commands.
pub fn handle(app: &mut EnvscopeApp, ctx: &egui::Context) {
    if app.shared.dialogs.in_app_purpose().is_some() {
        // The file dialog has the keyboard (typing a name, Enter, Esc).
        return;
    }
    for a in pressed(ctx) {
        for c in commands(app, a) {
            app.push(c);
        }
    }
}

/// The help overlay: every shortcut in a window over the app (H, ? or Esc closes it).
pub fn help_overlay(ctx: &egui::Context, open: &mut bool) {
    let mut still_open = *open;
    egui::Window::new("Keyboard shortcuts")
        .open(&mut still_open)
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
        .show(ctx, |ui| {
            egui::Grid::new("shortcuts").num_columns(2).striped(true).spacing([16.0, 6.0]).show(ui, |ui| {
                for s in SHORTCUTS {
                    ui.strong(s.keys);
                    ui.label(s.what);
                    ui.end_row();
                }
            });
            ui.add_space(6.0);
            ui.weak("Drag and scroll work on every image; double-click resets a view.");
        });
    *open = still_open;
}
