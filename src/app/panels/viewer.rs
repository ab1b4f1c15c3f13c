//! The Viewer: the map under the look (exposure, tone map, channel, special-value overlay) in
//! a flat projection with pan and zoom or a perspective look-around, the pixel probe, the
//! log-luminance histogram and the statistics of `info`.

use crate::app::widgets::{self, fmt_value, FULL_UV};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::image::HdrImage;
use crate::model::display::{self, DisplayMap, Look, LookAround, Projection, Special};
use crate::model::jobs::{take_finished, Job};
use crate::model::map::MapData;
use eframe::egui::{self, Color32, Rect, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Log field-of-view change per scrolled point in the perspective view.
const FOV_PER_SCROLL_POINT: f32 = 0.0008;

/// What persists of the viewer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewerSettings {
    pub projection: Projection,
    pub look_around: LookAround,
}

impl Default for ViewerSettings {
    fn default() -> Self {
        ViewerSettings { projection: Projection::Equirect, look_around: LookAround::default() }
    }
}

/// Pan and zoom of flat projections (not persisted).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanZoom {
    pub zoom: f32,
    /// Offset of the image centre from the view centre, in points.
    pub pan: Vec2,
}

impl Default for PanZoom {
    fn default() -> Self {
        PanZoom { zoom: 1.0, pan: Vec2::ZERO }
    }
}

/// A flat projection of the display copy and its special-value overlay.
type Projected = Arc<(HdrImage, Vec<Special>)>;

/// A tone-mapped display image made by a job, with the flat projection it computed (kept for
/// the next look change).
struct DisplayImage {
    width: usize,
    height: usize,
    rgba: Vec<u8>,
    projected: Option<(u64, Projection, Projected)>,
}

pub struct ViewerPanel {
    pub settings: ViewerSettings,
    pub pan_zoom: PanZoom,
    /// The texture on screen and what it shows (its key).
    display: Option<(String, TextureHandle)>,
    /// The display image being prepared off the UI thread, and its key.
    display_job: Option<Job<DisplayImage>>,
    display_job_key: String,
    projected: Option<(u64, Projection, Projected)>,
}

impl ViewerPanel {
    pub fn new(settings: ViewerSettings) -> ViewerPanel {
        ViewerPanel {
            settings,
            pan_zoom: PanZoom::default(),
            display: None,
            display_job: None,
            display_job_key: String::new(),
            projected: None,
        }
    }

    pub fn set_projection(&mut self, p: Projection) {
        self.settings.projection = p;
        self.pan_zoom = PanZoom::default();
    }

    pub fn reset_view(&mut self) {
        self.pan_zoom = PanZoom::default();
        self.settings.look_around = LookAround::default();
    }

    /// The flat image (or perspective render) of the current projection, as a texture. Tone
    /// mapping and projecting run as a job so no frame waits for them: until the new image is
    /// ready the previous one stays on screen (`None` before the first).
    fn display_texture(
        &mut self,
        shared: &mut Shared,
        ctx: &egui::Context,
        map: &Arc<MapData>,
        persp_size: (usize, usize),
    ) -> Option<(TextureHandle, Vec2)> {
        let proj = self.settings.projection;
        let look = shared.look;
        let look_around = self.settings.look_around;
        let key = match proj {
            Projection::Perspective => format!("{}-{:?}-{:?}-{:?}-{:?}", map.id, look, proj, look_around, persp_size),
            _ => format!("{}-{:?}-{:?}", map.id, look, proj),
        };
        match take_finished(&mut self.display_job) {
            Some(Ok(img)) => {
                if let Some(p) = img.projected {
                    self.projected = Some(p);
                }
                self.display = Some((
                    std::mem::take(&mut self.display_job_key),
                    widgets::texture(ctx, "display", img.width, img.height, &img.rgba),
                ));
            }
            Some(Err(e)) => shared.job_ended("display image not made", e),
            None => {}
        }
        let current = self.display.clone();
        if current.as_ref().is_none_or(|(k, _)| *k != key) && self.display_job.is_none() {
            let map = map.clone();
            let cached = match &self.projected {
                Some((id, p, data)) if *id == map.id && *p == proj => Some(data.clone()),
                _ => None,
            };
            self.display_job = Some(shared.jobs.spawn_quiet("display", move |_| {
                Ok(make_display_image(&map, proj, look, look_around, persp_size, cached))
            }));
            self.display_job_key = key;
        }
        current.map(|(_, t)| {
            let size = t.size_vec2();
            (t, size)
        })
    }
}

/// Tone-map (and project) the display copy for the current projection.
fn make_display_image(
    map: &MapData,
    proj: Projection,
    look: Look,
    look_around: LookAround,
    persp_size: (usize, usize),
    cached: Option<Projected>,
) -> DisplayImage {
    let display: &DisplayMap = &map.display;
    match proj {
        // Equirect reads the display copy itself (no copy).
        Projection::Equirect => {
            let rgba = display::to_rgba8(&display.image, Some(&display.special), &look);
            DisplayImage { width: display.image.width(), height: display.image.height(), rgba, projected: None }
        }
        Projection::Perspective => {
            let img = display::perspective(&display.image, &look_around, persp_size.0, persp_size.1);
            DisplayImage {
                width: img.width(),
                height: img.height(),
                rgba: display::to_rgba8(&img, None, &look),
                projected: None,
            }
        }
        _ => {
            let (data, fresh) = match cached {
                Some(data) => (data, false),
                None => (Arc::new(display::project_flat(display, proj)), true),
            };
            let rgba = display::to_rgba8(&data.0, Some(&data.1), &look);
            DisplayImage {
                width: data.0.width(),
                height: data.0.height(),
                rgba,
                projected: fresh.then(|| (map.id, proj, data.clone())),
            }
        }
    }
}

fn histogram(ui: &mut egui::Ui, map: &MapData, ev: f32) {
    let negative = map.stats.negative_texels;
    let h = &map.histogram;
    let step = (h.hi - h.lo) as f64 / h.counts.len() as f64;
    let bars: Vec<egui_plot::Bar> = h
        .counts
        .iter()
        .enumerate()
        .map(|(i, &c)| egui_plot::Bar::new(h.lo as f64 + (i as f64 + 0.5) * step, (c as f64 + 1.0).log10()).width(step))
        .collect();
    egui_plot::Plot::new("histogram")
        .height(140.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .x_axis_label("log2 luminance (EV)")
        .y_axis_label("log10 (1 + texels)")
        .show(ui, |plot| {
            plot.bar_chart(egui_plot::BarChart::new("texels", bars).color(Color32::from_rgb(120, 160, 220)));
            // Where the exposure puts display white (luminance 1 after exposure).
            plot.vline(egui_plot::VLine::new("display white", -ev as f64).color(Color32::from_rgb(240, 200, 80)));
        });
    ui.label(format!(
        "not in the histogram: {} texels of luminance 0 or below, {} non-finite ({negative} texels have a negative \
         channel)",
        h.zero_or_negative, h.non_finite
    ));
}

/// From this many points per texel on, the flat view prints each texel's RGB on it.
pub const PIXEL_VALUES_MIN_POINTS: f32 = 56.0;

/// The texels of an image of `size` texels drawn in `img_rect` that show in `view`, with the
/// centre of each on screen.
pub fn visible_texels(view: Rect, img_rect: Rect, size: Vec2) -> Vec<(usize, usize, egui::Pos2)> {
    let (w, h) = (size.x.max(1.0), size.y.max(1.0));
    let (sx, sy) = (img_rect.width() / w, img_rect.height() / h);
    let range = |lo: f32, hi: f32, origin: f32, step: f32, n: f32| {
        let a = ((lo - origin) / step).floor().clamp(0.0, n) as usize;
        let b = ((hi - origin) / step).ceil().clamp(0.0, n) as usize;
        a..b
    };
    let xs = range(view.left(), view.right(), img_rect.left(), sx, w);
    let ys = range(view.top(), view.bottom(), img_rect.top(), sy, h);
    let mut out = Vec::with_capacity(xs.len() * ys.len());
    for ty in ys {
        for tx in xs.clone() {
            let c = egui::pos2(img_rect.left() + (tx as f32 + 0.5) * sx, img_rect.top() + (ty as f32 + 0.5) * sy);
            out.push((tx, ty, c));
        }
    }
    out
}

/// The tone map's colour scale at the view's bottom left, for the looks that are one.
fn legend(painter: &egui::Painter, view: Rect, look: &Look) {
    if let Some(l) = widgets::look_legend(look) {
        let width = (view.width() * 0.4).clamp(120.0, 320.0);
        let bar = Rect::from_min_size(view.left_bottom() + Vec2::new(14.0, -36.0), Vec2::new(width, 10.0));
        widgets::paint_ramp(painter, bar, &*l.colour_at, &l.ticks, &l.caption);
    }
}

/// Pan and zoom from the pointer: drag pans, scroll zooms about the cursor, double-click fits.
fn pan_zoom_input(pz: PanZoom, response: &egui::Response, rect: Rect) -> PanZoom {
    let mut pz = pz;
    if response.dragged() {
        pz.pan += response.drag_delta();
    }
    if response.double_clicked() {
        pz = PanZoom::default();
    }
    if response.hovered() {
        let scroll = response.ctx.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            let factor = (scroll * 0.002).exp();
            let new_zoom = (pz.zoom * factor).clamp(0.1, 256.0);
            if let Some(c) = response.hover_pos() {
                let from_centre = c - (rect.center() + pz.pan);
                pz.pan += from_centre * (1.0 - new_zoom / pz.zoom);
            }
            pz.zoom = new_zoom;
        }
    }
    pz
}

impl Panel for ViewerPanel {
    fn id(&self) -> PanelId {
        PanelId::Viewer
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("View");
        widgets::look_controls(ui, shared);
        ui.horizontal_wrapped(|ui| {
            for p in Projection::ALL {
                if ui.selectable_label(self.settings.projection == p, p.name()).clicked() {
                    shared.push(Command::SetProjection(p));
                }
            }
        });
        if self.settings.projection == Projection::Perspective {
            let mut la = self.settings.look_around;
            ui.add(
                egui::Slider::new(&mut la.fov_deg, 10.0..=150.0).fixed_decimals(0).suffix("°").text("field of view"),
            );
            if la != self.settings.look_around {
                shared.push(Command::SetLookAround(la));
            }
            ui.label("drag to turn, scroll to change the field of view, double-click to reset");
        } else {
            ui.label("scroll to zoom, drag to pan, double-click to reset");
        }
        let Some(map) = shared.map.clone() else { return };
        ui.separator();
        ui.heading("Log luminance");
        histogram(ui, &map, shared.look.ev);
        ui.separator();
        ui.heading("Statistics");
        let s = &map.stats;
        egui::Grid::new("stats").num_columns(2).striped(true).show(ui, |ui| {
            let mut row = |k: &str, v: String| {
                ui.label(k);
                ui.monospace(v);
                ui.end_row();
            };
            row("size", format!("{} x {}", s.width, s.height));
            match &map.texture {
                Some(t) if t.kind == "cube" => {
                    row("layout", format!("cube (level 0 as {})", s.layout.name()));
                    row("texture", format!("{} {}, {} levels, {} px faces", t.container, t.format, t.levels, t.width));
                }
                Some(t) => {
                    row("layout", s.layout.name().to_string());
                    row("texture", format!("{} {}, {} levels", t.container, t.format, t.levels));
                }
                None => row("layout", s.layout.name().to_string()),
            }
            row("min luminance", format!("{:.4e}", s.min));
            row("max luminance", format!("{:.4e}", s.max));
            row("mean luminance", format!("{:.4e}", s.mean_luminance));
            row("total power", format!("{:.5e}", s.total_power));
            if let Some(b) = &s.brightest {
                row("brightest", format!("({}, {}) Y {:.3e}", b.x, b.y, b.luminance));
            }
            row("NaN texels", s.nan_texels.to_string());
            row("Inf texels", s.inf_texels.to_string());
            row("negative texels", s.negative_texels.to_string());
        });
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(map) = shared.map.clone() else {
            ui.centered_and_justified(|ui| ui.label("loading…"));
            return;
        };
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let rect = response.rect;
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let proj = self.settings.projection;
        if proj == Projection::Perspective {
            let (w, h) =
                (((rect.width() / 2.0) as usize).clamp(16, 960), ((rect.height() / 2.0) as usize).clamp(16, 540));
            let mut la = self.settings.look_around;
            if response.dragged() {
                // The view follows the hand as the equirect pan does: the point under the
                // cursor moves with it (dragging right turns the view left).
                let d = response.drag_delta();
                let per_px = la.fov_deg / rect.height().max(1.0);
                la.yaw_deg = (la.yaw_deg - d.x * per_px).rem_euclid(360.0);
                la.pitch_deg = (la.pitch_deg + d.y * per_px).clamp(-89.0, 89.0);
            }
            if response.hovered() {
                let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                if scroll != 0.0 {
                    // About 6% per wheel notch: five notches take 75 degrees to about 100.
                    la.fov_deg = (la.fov_deg * (-scroll * FOV_PER_SCROLL_POINT).exp()).clamp(10.0, 150.0);
                }
            }
            if response.double_clicked() {
                la = LookAround::default();
            }
            if la != self.settings.look_around {
                shared.push(Command::SetLookAround(la));
            }
            if let Some((tex, _)) = self.display_texture(shared, ui.ctx(), &map, (w, h)) {
                painter.image(tex.id(), rect, FULL_UV, Color32::WHITE);
            }
            legend(&painter, rect, &shared.look);
            let probe = response.hover_pos().map(|p| {
                let sx = 2.0 * (p.x - rect.left()) / rect.width() - 1.0;
                let sy = 1.0 - 2.0 * (p.y - rect.top()) / rect.height();
                display::probe(
                    &map.image,
                    map.layout,
                    self.settings.look_around.dir(sx, sy, rect.width() / rect.height()),
                )
            });
            shared.set_probe(probe);
            return;
        }
        let pz = pan_zoom_input(self.pan_zoom, &response, rect);
        if pz != self.pan_zoom {
            shared.push(Command::SetPanZoom(pz));
        }
        let Some((tex, size)) = self.display_texture(shared, ui.ctx(), &map, (0, 0)) else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "preparing the display…",
                egui::FontId::proportional(16.0),
                Color32::LIGHT_GRAY,
            );
            return;
        };
        let img_rect = widgets::image_rect(rect, size, self.pan_zoom.zoom, self.pan_zoom.pan);
        painter.with_clip_rect(rect).image(tex.id(), img_rect, FULL_UV, Color32::WHITE);
        legend(&painter, rect, &shared.look);
        let points_per_texel = img_rect.width() / size.x.max(1.0);
        if let Some(layout) = proj.layout().filter(|_| points_per_texel >= PIXEL_VALUES_MIN_POINTS) {
            let painter = painter.with_clip_rect(rect);
            for (tx, ty, centre) in visible_texels(rect, img_rect, size) {
                let uv = glam::Vec2::new((tx as f32 + 0.5) / size.x, (ty as f32 + 0.5) / size.y);
                let Some(d) = layout.uv_to_dir(uv) else { continue };
                let p = display::probe(&map.image, map.layout, d);
                // Dark text on bright texels, light on dark, as the look draws them.
                let shown = shared.look.tonemap.apply(p.rgb, shared.look.ev, shared.look.offset);
                let ink = if crate::luminance(shown) > 0.45 { Color32::BLACK } else { Color32::WHITE };
                let text = format!("{}\n{}\n{}", fmt_value(p.rgb[0]), fmt_value(p.rgb[1]), fmt_value(p.rgb[2]));
                painter.text(centre, egui::Align2::CENTER_CENTER, text, egui::FontId::monospace(10.0), ink);
            }
        }
        // The zoom and how many screen pixels a texel of the image on screen takes (1:1 at 1).
        let ppp = ui.ctx().pixels_per_point();
        let pixels_per_texel = points_per_texel * ppp;
        let ratio = if (pixels_per_texel - 1.0).abs() < 0.02 {
            "1:1".to_string()
        } else if pixels_per_texel >= 1.0 {
            format!("1 texel = {pixels_per_texel:.1} px")
        } else {
            format!("1 px = {:.1} texels", 1.0 / pixels_per_texel)
        };
        let text = format!("zoom {:.2}x · {ratio}", self.pan_zoom.zoom);
        let font = egui::TextStyle::Monospace.resolve(ui.style());
        let width = ui.painter().layout_no_wrap(text.clone(), font.clone(), Color32::WHITE).size().x + 8.0;
        let at =
            Rect::from_min_size(rect.right_top() + Vec2::new(-width - 6.0, 6.0), Vec2::new(width, font.size + 6.0));
        ui.put(
            at,
            egui::Label::new(
                egui::RichText::new(text)
                    .monospace()
                    .color(Color32::from_gray(230))
                    .background_color(Color32::from_black_alpha(210)),
            )
            .wrap_mode(egui::TextWrapMode::Extend),
        )
        .on_hover_text(format!(
            "values are printed on the texels from {PIXEL_VALUES_MIN_POINTS} points per texel; + / - zoom, F fits"
        ));
        let probe = response.hover_pos().filter(|p| img_rect.contains(*p)).and_then(|p| {
            let uv =
                glam::Vec2::new((p.x - img_rect.left()) / img_rect.width(), (p.y - img_rect.top()) / img_rect.height());
            proj.layout().and_then(|l| l.uv_to_dir(uv)).map(|d| display::probe(&map.image, map.layout, d))
        });
        shared.set_probe(probe);
    }

    fn map_loaded(&mut self, _shared: &mut Shared) {
        self.pan_zoom = PanZoom::default();
        self.projected = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_texels_on_screen_are_labelled() {
        // A 64x32 image drawn 64 points a texel, its left edge 100 points left of the view.
        let view = Rect::from_min_size(egui::pos2(0.0, 0.0), Vec2::new(400.0, 300.0));
        let img = Rect::from_min_size(egui::pos2(-100.0, -20.0), Vec2::new(64.0 * 64.0, 32.0 * 64.0));
        let t = visible_texels(view, img, Vec2::new(64.0, 32.0));
        // x: -100..4000 over 0..400 -> texels 1..8 (1 starts at -36); y: -20.. over 0..300 -> 0..5.
        let xs: std::collections::BTreeSet<usize> = t.iter().map(|v| v.0).collect();
        let ys: std::collections::BTreeSet<usize> = t.iter().map(|v| v.1).collect();
        assert_eq!(xs.into_iter().collect::<Vec<_>>(), (1..8).collect::<Vec<_>>());
        assert_eq!(ys.into_iter().collect::<Vec<_>>(), (0..5).collect::<Vec<_>>());
        let (_, _, c) = t.iter().find(|v| v.0 == 1 && v.1 == 0).unwrap();
        assert_eq!((c.x, c.y), (-100.0 + 96.0, -20.0 + 32.0));
        // Off screen entirely: nothing.
        let away = Rect::from_min_size(egui::pos2(5000.0, 0.0), Vec2::new(64.0, 32.0));
        assert!(visible_texels(view, away, Vec2::new(64.0, 32.0)).is_empty());
    }
}
