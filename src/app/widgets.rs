//! Widgets more than one panel uses: textures from RGBA8, the look controls, power-of-two
//! sliders, a colour bar, fitting an image into a rect under pan and zoom, and the strategies'
//! curve colours.

use super::{Command, Shared};
use crate::model::display::{Channel, Look};
use crate::tonemap::{self, ToneMap};
use crate::trace::render::LightStrategy;
use crate::trace::sampler::SamplerKind;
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

/// A texel value as people read one: four significant digits in plain notation between 1e-3
/// and 1e5 (`0.2075`, `3.142`, `12840`), scientific outside it (`2.075e-7`, `1.000e9`), and the
/// special values by name.
pub fn fmt_value(v: f32) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "+Inf".into() } else { "-Inf".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.3e}")
    }
}

/// A probability as a percentage that never reads 0.000% for a texel that has one: three
/// decimals down to 0.001%, scientific below (`2.38e-4%` for a uniform pdf over 1024x512).
pub fn fmt_percent(p: f64) -> String {
    let pc = 100.0 * p;
    if pc == 0.0 || pc.abs() >= 1e-3 {
        format!("{pc:.3}%")
    } else {
        format!("{pc:.2e}%")
    }
}

/// The value a log10 axis position stands for, as a tick label: `10^v` to two significant
/// digits (`0.13` at -0.9, `1.6` at 0.2, `3.2e-19` at -18.5; whole decades as `1e-3`, `100`).
pub fn fmt_log10_tick(v: f64) -> String {
    if !v.is_finite() {
        return String::new();
    }
    let x = 10f64.powf(v);
    if (v - v.round()).abs() < 1e-9 && !(-2.0..=3.0).contains(&v.round()) {
        return format!("1e{}", v.round() as i64);
    }
    if (1e-2..1e4).contains(&x) {
        let decimals = (1 - x.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.1e}")
    }
}

/// A grid row: `label` and a slider over the powers of two `2^exponents` for `value`.
pub fn pow2_row(
    ui: &mut egui::Ui,
    label: &str,
    value: &mut usize,
    exponents: std::ops::RangeInclusive<u32>,
    tip: &str,
) {
    let l = ui.label(label).on_hover_text(tip);
    let mut e = (*value).max(1).ilog2();
    ui.add(egui::Slider::new(&mut e, exponents).custom_formatter(|x, _| format!("{}", 1u64 << x as u32)))
        .labelled_by(l.id)
        .on_hover_text(tip);
    *value = 1 << e;
    ui.end_row();
}

/// A wrapped row of checkboxes choosing a subset of `all` into `chosen`, kept in the order
/// of `all`, each named by `name` and explained by `tip`.
pub fn subset_checkboxes<T: Copy + PartialEq>(
    ui: &mut egui::Ui,
    all: &[T],
    chosen: &mut Vec<T>,
    name: impl Fn(T) -> &'static str,
    tip: impl Fn(T) -> &'static str,
) {
    ui.horizontal_wrapped(|ui| {
        for &item in all {
            let mut on = chosen.contains(&item);
            if ui.checkbox(&mut on, name(item)).on_hover_text(tip(item)).changed() {
                if on {
                    chosen.push(item);
                    chosen.sort_by_key(|x| all.iter().position(|y| y == x));
                } else {
                    chosen.retain(|x| *x != item);
                }
            }
        }
    });
}

/// Exposure, offset, tone map, channel and the special-value overlay (shared by every panel
/// that shows the map or a product of it).
pub fn look_controls(ui: &mut egui::Ui, shared: &mut Shared) {
    let mut look: Look = shared.look;
    ui.add(egui::Slider::new(&mut look.ev, -16.0..=16.0).text("exposure (EV)").step_by(0.1))
        .on_hover_text("E / Shift+E: +/- 0.5 EV");
    ui.add(egui::Slider::new(&mut look.offset, -1.0..=1.0).text("offset"))
        .on_hover_text("added after the exposure, before the tone map (lifts or sinks the blacks)");
    egui::ComboBox::from_label("tone map")
        .selected_text(look.tonemap.name())
        .show_ui(ui, |ui| {
            for t in ToneMap::ALL {
                ui.selectable_value(&mut look.tonemap, t, t.name()).on_hover_text(tonemap_tip(t));
            }
        })
        .response
        .on_hover_text(tonemap_tip(look.tonemap));
    ui.horizontal(|ui| {
        for c in Channel::ALL {
            let tip = match c {
                Channel::Rgb => "the three channels",
                Channel::Luminance => "Rec. 709 luminance as grey",
                _ => "this channel alone, as grey",
            };
            ui.selectable_value(&mut look.channel, c, c.name()).on_hover_text(tip);
        }
    });
    ui.checkbox(&mut look.overlay_special, "mark NaN (magenta) / Inf (cyan) / negative (red)")
        .on_hover_text("texels that are NaN, infinite or have a negative channel, in colours no tone map uses");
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
            fmt_log10_tick(v as f64),
            font.clone(),
            Color32::LIGHT_GRAY,
        );
    }
    painter.text(Pos2::new(rect.left(), rect.top() - 4.0), egui::Align2::LEFT_BOTTOM, label, font, Color32::LIGHT_GRAY);
}

/// A horizontal colour bar in `rect`: `colour_at(t)` for t in 0..1 left to right, tick labels
/// `(t, text)` under it and a caption above it, on a dark backing so it reads over any image.
pub fn paint_ramp(
    painter: &egui::Painter,
    rect: Rect,
    colour_at: &dyn Fn(f32) -> [u8; 3],
    ticks: &[(f32, String)],
    caption: &str,
) {
    let font = egui::FontId::proportional(11.0);
    let backing = rect.expand2(Vec2::new(8.0, 4.0)).with_min_y(rect.top() - 18.0).with_max_y(rect.bottom() + 18.0);
    painter.rect_filled(backing, 3.0, Color32::from_black_alpha(170));
    let steps = 64;
    for i in 0..steps {
        let t = (i as f32 + 0.5) / steps as f32;
        let c = colour_at(t);
        let x0 = rect.left() + rect.width() * i as f32 / steps as f32;
        painter.rect_filled(
            Rect::from_min_max(
                Pos2::new(x0, rect.top()),
                Pos2::new(x0 + rect.width() / steps as f32 + 0.5, rect.bottom()),
            ),
            0.0,
            Color32::from_rgb(c[0], c[1], c[2]),
        );
    }
    for (t, text) in ticks {
        let x = rect.left() + rect.width() * t;
        painter
            .line_segment([Pos2::new(x, rect.bottom()), Pos2::new(x, rect.bottom() + 3.0)], (1.0, Color32::LIGHT_GRAY));
        let align = if *t <= 0.0 {
            egui::Align2::LEFT_TOP
        } else if *t >= 1.0 {
            egui::Align2::RIGHT_TOP
        } else {
            egui::Align2::CENTER_TOP
        };
        painter.text(Pos2::new(x, rect.bottom() + 3.0), align, text, font.clone(), Color32::LIGHT_GRAY);
    }
    painter.text(rect.left_top() - Vec2::new(0.0, 2.0), egui::Align2::LEFT_BOTTOM, caption, font, Color32::LIGHT_GRAY);
}

/// A colour scale as [`paint_ramp`] draws it.
pub struct Legend {
    pub colour_at: Box<dyn Fn(f32) -> [u8; 3]>,
    pub ticks: Vec<(f32, String)>,
    pub caption: String,
}

/// The scale of the look's tone map where it is a colour scale (false colour, log luminance):
/// the colour at t and tick labels in scene luminance (the exposure taken out), with a caption.
pub fn look_legend(look: &Look) -> Option<Legend> {
    let gain_log10 = look.ev as f64 * std::f64::consts::LOG10_2;
    match look.tonemap {
        ToneMap::FalseColour => {
            // viridis over log2 luminance -8..8 EV after exposure.
            let ticks = [0.0f32, 0.25, 0.5, 0.75, 1.0]
                .map(|t| (t, fmt_log10_tick((t as f64 * 16.0 - 8.0) * std::f64::consts::LOG10_2 - gain_log10)));
            Some(Legend {
                colour_at: Box::new(|t| tonemap::to_u8(tonemap::viridis(t))),
                ticks: ticks.to_vec(),
                caption: "luminance (false colour)".into(),
            })
        }
        ToneMap::LogLuminance => {
            let ticks = [0.0f32, 0.25, 0.5, 0.75, 1.0].map(|t| (t, fmt_log10_tick(t as f64 * 8.0 - 4.0 - gain_log10)));
            Some(Legend {
                colour_at: Box::new(|t| [(t * 255.0).round() as u8; 3]),
                ticks: ticks.to_vec(),
                caption: "luminance (log scale)".into(),
            })
        }
        _ => None,
    }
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
        LightStrategy::Ris => Color32::from_rgb(210, 110, 220),
    }
}

/// What a sampling strategy draws (tooltips of the strategy pickers).
pub fn strategy_tip(s: crate::sampling::Strategy) -> &'static str {
    use crate::sampling::Strategy;
    match s {
        Strategy::Env => "luminance x exact texel solid angle, uniform in solid angle inside a texel (the default)",
        Strategy::EnvClassic => "the textbook luminance x sin(theta) weights, uniform in uv inside a texel",
        Strategy::EnvCompensated => {
            "max(luminance - mean, 0) (Karlik et al. 2019): meant to be combined with BSDF sampling by MIS"
        }
        Strategy::Uniform => "uniform over the sphere, pdf 1 / 4π",
    }
}

/// What a light-sampling strategy of the tracers does.
pub fn light_strategy_tip(s: LightStrategy) -> &'static str {
    match s {
        LightStrategy::Bsdf => "BSDF sampling only: the map is found when a path escapes",
        LightStrategy::Env => "light sampling only, from the map's luminance (env)",
        LightStrategy::Uniform => "light sampling only, uniform over the sphere",
        LightStrategy::Mis => "BSDF and env light sampling combined by the power heuristic (the default)",
        LightStrategy::MisCompensated => "BSDF and env-compensated light sampling combined by the power heuristic",
        LightStrategy::Ris => {
            "BSDF sampling and resampled env light sampling: 4 env candidates, one kept by its unshadowed BSDF x cos x radiance, one shadow ray; power heuristic on the env density"
        }
    }
}

/// What a path sampler does.
pub fn sampler_tip(s: SamplerKind) -> &'static str {
    match s {
        SamplerKind::Independent => "one independent random stream per pixel (the default)",
        SamplerKind::Sobol => {
            "Owen-scrambled Sobol' per pixel and decision: each pixel's camera jitter, BSDF, light and sun samples stratified over its samples"
        }
    }
}

/// What a tone map does.
pub fn tonemap_tip(t: ToneMap) -> &'static str {
    match t {
        ToneMap::Clamp => "clamp to [0, 1], then sRGB",
        ToneMap::Reinhard => "x / (1 + x) per channel, then sRGB",
        ToneMap::AcesFitted => "Stephen Hill's fit of the ACES RRT + ODT, then sRGB",
        ToneMap::FalseColour => "luminance in stops through viridis over -8..+8 EV around the exposure",
        ToneMap::LogLuminance => "log10 luminance as grey over -4..+4 decades",
    }
}

/// What a GGX masking-shadowing term is.
pub fn masking_tip(m: crate::brdf::ggx::Masking) -> &'static str {
    use crate::brdf::ggx::Masking;
    match m {
        Masking::Separable => "G1(l) G1(v) (Walter et al. 2007)",
        Masking::HeightCorrelated => "1 / (1 + Λ(l) + Λ(v)) (Heitz 2014; Filament's choice)",
        Masking::Karis => "Schlick-GGX with k = α / 2 per direction (Karis 2013, UE4)",
    }
}

#[cfg(test)]
mod tests {
    use super::fmt_value;

    #[test]
    fn texel_values_read_in_plain_notation_where_they_can() {
        assert_eq!(fmt_value(0.20752), "0.2075");
        assert_eq!(fmt_value(4.56789), "4.568");
        assert_eq!(fmt_value(12840.4), "12840");
        assert_eq!(fmt_value(-0.0012346), "-0.001235");
        assert_eq!(fmt_value(2.0752e-7), "2.075e-7");
        assert_eq!(fmt_value(1e9), "1.000e9");
        assert_eq!(fmt_value(0.0), "0");
        assert_eq!(super::fmt_percent(0.012571), "1.257%");
        assert_eq!(super::fmt_percent(1.0 / (1024.0 * 512.0)), "1.91e-4%");
        assert_eq!(super::fmt_percent(0.0), "0.000%");
        assert_eq!(super::fmt_log10_tick(-0.9), "0.13");
        assert_eq!(super::fmt_log10_tick(0.2), "1.6");
        assert_eq!(super::fmt_log10_tick(-18.5), "3.2e-19");
        assert_eq!(super::fmt_log10_tick(-3.0), "1e-3");
        assert_eq!(super::fmt_log10_tick(2.0), "100");
        assert_eq!(super::fmt_log10_tick(0.0), "1.0");
        assert_eq!(fmt_value(f32::NAN), "NaN");
        assert_eq!(fmt_value(f32::NEG_INFINITY), "-Inf");
        // Never longer than a scientific value, so the probe's width does not jump.
        for v in [1e-3f32, 9.9999e4, 0.5, 123.456, -7.0e-4, 4.2e12] {
            assert!(fmt_value(v).len() <= 9, "{v}: {}", fmt_value(v));
        }
    }
}
