//! Widgets more than one panel uses: textures from RGBA8, the look controls, power-of-two
//! sliders, a colour bar, fitting an image into a rect under pan and zoom, and the strategies'
//! curve colours.

use super::{Command, Shared};
use crate::model::display::{Channel, Look};
use crate::tonemap::{self, ToneMap};
use crate::trace::render::LightStrategy;
use eframe::egui::{self, Color32, Pos2, Rect, TextureHandle, TextureOptions, Vec2};

/// Upload RGBA8 rows as a texture (nearest filtering: texels stay visible when zoomed). An image
/// over the adapter's largest texture side is reduced (nearest) to fit: the GPU refuses larger
/// textures, and a refusal is a panic inside the renderer.
pub fn texture(ctx: &egui::Context, name: &str, w: usize, h: usize, rgba: &[u8]) -> TextureHandle {
    ctx.load_texture(name, fitted_image(w, h, rgba, ctx.input(|i| i.max_texture_side)), TextureOptions::NEAREST)
}

/// `rgba` as an egui image whose sides are at most `max_side` (nearest reduction).
pub fn fitted_image(w: usize, h: usize, rgba: &[u8], max_side: usize) -> egui::ColorImage {
    let max_side = max_side.max(1);
    if w <= max_side && h <= max_side {
        return egui::ColorImage::from_rgba_unmultiplied([w, h], rgba);
    }
    let scale = max_side as f64 / w.max(h) as f64;
    let (fw, fh) = (((w as f64 * scale) as usize).clamp(1, max_side), ((h as f64 * scale) as usize).clamp(1, max_side));
    let mut out = Vec::with_capacity(fw * fh * 4);
    for y in 0..fh {
        let sy = (y * h / fh).min(h - 1);
        for x in 0..fw {
            let sx = (x * w / fw).min(w - 1);
            out.extend_from_slice(&rgba[(sy * w + sx) * 4..(sy * w + sx) * 4 + 4]);
        }
    }
    egui::ColorImage::from_rgba_unmultiplied([fw, fh], &out)
}

/// A grid row: `label` and a slider over the powers of two `2^exponents` for `value`.
pub fn pow2_row(ui: &mut egui::Ui, label: &str, value: &mut usize, exponents: std::ops::RangeInclusive<u32>) {
    let l = ui.label(label);
    let mut e = (*value).max(1).ilog2();
    ui.add(egui::Slider::new(&mut e, exponents).custom_formatter(|x, _| format!("{}", 1u64 << x as u32)))
        .labelled_by(l.id);
    *value = 1 << e;
    ui.end_row();
}

/// Exposure, offset, tone map, channel and the special-value overlay (shared by every panel
/// that shows the map or a product of it).
pub fn look_controls(ui: &mut egui::Ui, shared: &mut Shared) {
    let mut look: Look = shared.look;
    ui.add(egui::Slider::new(&mut look.ev, -16.0..=16.0).text("exposure (EV)").step_by(0.1));
    ui.add(egui::Slider::new(&mut look.offset, -1.0..=1.0).text("offset"));
    egui::ComboBox::from_label("tone map").selected_text(look.tonemap.name()).show_ui(ui, |ui| {
        for t in ToneMap::ALL {
            ui.selectable_value(&mut look.tonemap, t, t.name());
        }
    });
    ui.horizontal(|ui| {
        for c in Channel::ALL {
            ui.selectable_value(&mut look.channel, c, c.name());
        }
    });
    ui.checkbox(&mut look.overlay_special, "mark NaN (magenta) / Inf (cyan) / negative (yellow)");
    if look != shared.look {
        shared.push(Command::SetLook(look));
    }
}

/// A vertical inferno colour bar over `range` (log10 values) with its label on top.
pub fn colour_bar(painter: &egui::Painter, rect: Rect, range: (f32, f32), label: &str) {
    let steps = 64;
    for i in 0..steps {
        let t = i as f32 / (steps - 1) as f32;
        let c = tonemap::to_u8(tonemap::inferno(t));
        let y0 = rect.bottom() - rect.height() * (i as f32 + 1.0) / steps as f32;
        painter.rect_filled(
            Rect::from_min_max(
                Pos2::new(rect.left(), y0),
                Pos2::new(rect.left() + 14.0, y0 + rect.height() / steps as f32 + 1.0),
            ),
            0.0,
            Color32::from_rgb(c[0], c[1], c[2]),
        );
    }
    let font = egui::FontId::monospace(11.0);
    for (t, v) in [(0.0, range.0), (0.5, 0.5 * (range.0 + range.1)), (1.0, range.1)] {
        painter.text(
            Pos2::new(rect.left() + 18.0, rect.bottom() - t * rect.height()),
            egui::Align2::LEFT_CENTER,
            format!("1e{v:.1}"),
            font.clone(),
            Color32::LIGHT_GRAY,
        );
    }
    painter.text(Pos2::new(rect.left(), rect.top() - 4.0), egui::Align2::LEFT_BOTTOM, label, font, Color32::LIGHT_GRAY);
}

/// Where an image of `size` sits in `rect`: fitted and centred, then zoomed by `zoom` and
/// moved by `pan` (points).
pub fn image_rect(rect: Rect, size: Vec2, zoom: f32, pan: Vec2) -> Rect {
    let fit = (rect.width() / size.x).min(rect.height() / size.y);
    Rect::from_center_size(rect.center() + pan, size * fit * zoom)
}

/// The unit uv rect (a whole texture).
pub const FULL_UV: Rect = Rect { min: Pos2::ZERO, max: Pos2 { x: 1.0, y: 1.0 } };

/// The colour of a strategy's curve (the Preview's and the Convergence plots).
pub fn strategy_colour(s: LightStrategy) -> Color32 {
    match s {
        LightStrategy::Bsdf => Color32::from_rgb(230, 120, 70),
        LightStrategy::Env => Color32::from_rgb(90, 170, 240),
        LightStrategy::Uniform => Color32::from_rgb(170, 170, 170),
        LightStrategy::Mis => Color32::from_rgb(100, 210, 110),
        LightStrategy::MisCompensated => Color32::from_rgb(220, 200, 80),
    }
}
