//! The panels: functions that draw [`EnvscopeApp`]'s state and push [`Command`]s.

use super::view::{self, Channel, Projection, Special};
use super::{Command, EnvscopeApp, MapData, Panel, PdfResult, SampleResult};
use crate::image::HdrImage;
use crate::mapping::equirect;
use crate::sampling::Strategy;
use crate::tonemap::{self, ToneMap};
use eframe::egui::{self, Color32, Pos2, Rect, Sense, TextureHandle, TextureOptions, Vec2};
use std::sync::Arc;

/// A flat projection of the preview and its special-value overlay.
type Projected = Arc<(HdrImage, Vec<Special>)>;

/// Textures derived from the state, rebuilt only when what they show changes.
#[derive(Default)]
pub struct TextureCache {
    display: Option<(String, TextureHandle)>,
    /// The display image being prepared off the UI thread: its key and the job.
    display_job: Option<(String, super::jobs::Job<DisplayImage>)>,
    projected: Option<(u64, Projection, Projected)>,
    pdf: Option<(String, TextureHandle)>,
    samples: Option<(String, [TextureHandle; 4])>,
    pub(crate) mip: Option<(String, TextureHandle, Arc<HdrImage>)>,
    pub(crate) lut: Option<(String, TextureHandle)>,
    /// The preview's textures and the status version they show.
    pub(crate) preview: Option<(u64, [TextureHandle; 3])>,
}

/// A tone-mapped display image made by a job, with the flat projection it computed (cached
/// for the next look change).
pub struct DisplayImage {
    width: usize,
    height: usize,
    rgba: Vec<u8>,
    projected: Option<(u64, Projection, Projected)>,
}

impl TextureCache {
    /// Whether a display image is being prepared.
    pub fn busy(&self) -> bool {
        self.display_job.is_some()
    }
}

fn texture(ctx: &egui::Context, name: &str, w: usize, h: usize, rgba: &[u8]) -> TextureHandle {
    ctx.load_texture(name, egui::ColorImage::from_rgba_unmultiplied([w, h], rgba), TextureOptions::NEAREST)
}

/// Draw the whole app.
pub fn draw(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| top_bar(app, ui));
    egui::Panel::bottom("status").show(ui, |ui| status_bar(app, ui));
    egui::Panel::left("controls").default_size(290.0).resizable(true).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| match app.settings.panel {
            Panel::Viewer => viewer_controls(app, ui),
            Panel::Pdf => pdf_controls(app, ui),
            Panel::Samples => sample_controls(app, ui),
            Panel::Mips => super::mips::controls(app, ui),
            Panel::Lut => super::lut::controls(app, ui),
            Panel::Preview => super::live::controls(app, ui),
            Panel::Convergence => super::convergence::controls(app, ui),
        });
    });
    egui::CentralPanel::default().show(ui, |ui| match app.settings.panel {
        Panel::Viewer => viewer_view(app, ui),
        Panel::Pdf => pdf_view(app, ui),
        Panel::Samples => samples_view(app, ui),
        Panel::Mips => super::mips::view(app, ui),
        Panel::Lut => super::lut::view(app, ui),
        Panel::Preview => super::live::view(app, ui),
        Panel::Convergence => super::convergence::view(app, ui),
    });
    toasts(app, ui.ctx());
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
                if app.settings.recent.is_empty() {
                    ui.label("(none yet)");
                }
                for p in app.settings.recent.clone() {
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
        for p in Panel::ALL {
            if ui.selectable_label(app.settings.panel == p, p.name()).clicked() {
                app.push(Command::ShowPanel(p));
            }
        }
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let jobs = app.job_status();
            if !jobs.is_empty() {
                if ui.button("Cancel").clicked() {
                    app.push(Command::CancelJobs);
                }
                for (label, f, stage) in jobs {
                    ui.add(egui::ProgressBar::new(f as f32).desired_width(140.0).text(format!("{label}: {stage}")));
                }
            }
        });
    });
}

fn status_bar(app: &EnvscopeApp, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        match &app.map {
            Some(m) if app.stable_for_snapshots => ui.label(format!("{}  {}x{} {}", m.name, m.image.width(), m.image.height(), m.layout.name())),
            Some(m) => ui.label(format!("{}  {}x{} {}  loaded in {:.2} s", m.name, m.image.width(), m.image.height(), m.layout.name(), m.load_seconds)),
            None => ui.label("no map"),
        };
        if !app.stable_for_snapshots {
            ui.separator();
            ui.label(format!("frame {:.1} ms", app.last_frame_ms));
        }
        if let Some(p) = &app.probe {
            ui.separator();
            ui.monospace(format!(
                "texel ({}, {})  RGB {:.4e} {:.4e} {:.4e}  Y {:.4e}  dir ({:+.3}, {:+.3}, {:+.3})  theta {:.2}°  phi {:.2}°",
                p.texel.0, p.texel.1, p.rgb[0], p.rgb[1], p.rgb[2], p.luminance, p.dir.x, p.dir.y, p.dir.z, p.theta_deg, p.phi_deg
            ));
        }
    });
}

fn toasts(app: &mut EnvscopeApp, ctx: &egui::Context) {
    if app.toasts.is_empty() {
        return;
    }
    let mut dismiss = None;
    egui::Area::new(egui::Id::unique("toasts")).anchor(egui::Align2::RIGHT_BOTTOM, [-12.0, -36.0]).show(ctx, |ui| {
        for (i, t) in app.toasts.iter().enumerate() {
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
        app.push(Command::DismissToast(i));
    }
}

/// A grid row: `label` and a slider over the powers of two `2^exponents` for `value`.
pub(crate) fn pow2_row(ui: &mut egui::Ui, label: &str, value: &mut usize, exponents: std::ops::RangeInclusive<u32>) {
    let l = ui.label(label);
    let mut e = (*value).max(1).ilog2();
    ui.add(egui::Slider::new(&mut e, exponents).custom_formatter(|x, _| format!("{}", 1u64 << x as u32))).labelled_by(l.id);
    *value = 1 << e;
    ui.end_row();
}

pub(crate) fn look_controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let mut look = app.settings.look;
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
    if look != app.settings.look {
        app.push(Command::SetLook(look));
    }
}

fn viewer_controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("View");
    look_controls(app, ui);
    ui.horizontal_wrapped(|ui| {
        for p in Projection::ALL {
            if ui.selectable_label(app.settings.projection == p, p.name()).clicked() {
                app.push(Command::SetProjection(p));
            }
        }
    });
    if app.settings.projection == Projection::Perspective {
        let mut la = app.settings.look_around;
        ui.add(egui::Slider::new(&mut la.fov_deg, 10.0..=150.0).text("field of view"));
        if la != app.settings.look_around {
            app.push(Command::SetLookAround(la));
        }
        ui.label("drag to turn, scroll to change the field of view");
    } else {
        ui.label("scroll to zoom, drag to pan, double-click to reset");
    }
    let Some(map) = app.map.clone() else { return };
    ui.separator();
    ui.heading("Log luminance");
    histogram(ui, &map, app.settings.look.ev);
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
        row("layout", s.layout.name().to_string());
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

fn histogram(ui: &mut egui::Ui, map: &MapData, ev: f32) {
    let h = &map.histogram;
    let step = (h.hi - h.lo) as f64 / h.counts.len() as f64;
    let bars: Vec<egui_plot::Bar> = h.counts.iter().enumerate().map(|(i, &c)| egui_plot::Bar::new(h.lo as f64 + (i as f64 + 0.5) * step, (c as f64 + 1.0).log10()).width(step)).collect();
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
    ui.label(format!("{} texels at or below 0, {} non-finite", h.zero_or_negative, h.non_finite));
}

/// Where an image of `size` sits in `rect` under pan/zoom (fit, centred).
fn image_rect(rect: Rect, size: Vec2, pz: &super::PanZoom) -> Rect {
    let fit = (rect.width() / size.x).min(rect.height() / size.y);
    let s = size * fit * pz.zoom;
    Rect::from_center_size(rect.center() + pz.pan, s)
}

fn handle_pan_zoom(app: &mut EnvscopeApp, response: &egui::Response, rect: Rect) {
    let pz = &mut app.pan_zoom;
    if response.dragged() {
        pz.pan += response.drag_delta();
    }
    if response.double_clicked() {
        *pz = super::PanZoom::default();
    }
    if response.hovered() {
        let scroll = response.ctx.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            let factor = (scroll * 0.002).exp();
            let new_zoom = (pz.zoom * factor).clamp(0.1, 256.0);
            // Zoom about the cursor.
            if let Some(c) = response.hover_pos() {
                let from_centre = c - (rect.center() + pz.pan);
                pz.pan += from_centre * (1.0 - new_zoom / pz.zoom);
            }
            pz.zoom = new_zoom;
        }
    }
}

/// The flat image (or perspective render) of the current projection, as a texture. Tone
/// mapping and projecting run as a job so no frame waits for them: until the new image is
/// ready the previous one stays on screen (`None` before the first).
fn display_texture(app: &mut EnvscopeApp, ctx: &egui::Context, map: &Arc<MapData>, persp_size: (usize, usize)) -> Option<(TextureHandle, Vec2)> {
    let proj = app.settings.projection;
    let look = app.settings.look;
    let look_around = app.settings.look_around;
    let key = match proj {
        Projection::Perspective => format!("{}-{:?}-{:?}-{:?}-{:?}", map.id, look, proj, look_around, persp_size),
        _ => format!("{}-{:?}-{:?}", map.id, look, proj),
    };
    // Collect a finished job.
    if let Some((k, job)) = &app.cache.display_job {
        if let super::jobs::Poll::Done(r) = job.poll() {
            let k = k.clone();
            app.cache.display_job = None;
            match r {
                Ok(img) => {
                    if let Some(p) = img.projected {
                        app.cache.projected = Some(p);
                    }
                    let t = texture(ctx, "display", img.width, img.height, &img.rgba);
                    app.cache.display = Some((k, t));
                }
                Err(e) => app.toast("display image not made", Some(e), true),
            }
        }
    }
    let current = app.cache.display.as_ref().map(|(k, t)| (k.clone(), t.clone()));
    if current.as_ref().is_none_or(|(k, _)| *k != key) && app.cache.display_job.is_none() {
        let map = map.clone();
        let cached = match &app.cache.projected {
            Some((id, p, data)) if *id == map.id && *p == proj => Some(data.clone()),
            _ => None,
        };
        let c = ctx.clone();
        let job = super::jobs::Job::spawn("display", move || c.request_repaint(), move |_| {
            let (img, special, projected) = match proj {
                Projection::Perspective => (Arc::new((view::perspective(&map.preview.image, &look_around, persp_size.0, persp_size.1), Vec::new())), false, None),
                Projection::Equirect => (Arc::new((HdrImage::new(0, 0), Vec::new())), true, None),
                _ => match cached {
                    Some(data) => (data, true, None),
                    None => {
                        let data: Projected = Arc::new(view::project_flat(&map.preview, proj));
                        (data.clone(), true, Some((map.id, proj, data)))
                    }
                },
            };
            // Equirect reads the preview itself (no copy).
            let (src, sp): (&HdrImage, Option<&[Special]>) = match proj {
                Projection::Equirect => (&map.preview.image, Some(&map.preview.special)),
                _ => (&img.0, special.then_some(img.1.as_slice())),
            };
            Ok(DisplayImage { width: src.width(), height: src.height(), rgba: view::to_rgba8(src, sp, &look), projected })
        });
        app.cache.display_job = Some((key, job));
    }
    current.map(|(_, t)| {
        let size = t.size_vec2();
        (t, size)
    })
}

fn viewer_view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let Some(map) = app.map.clone() else {
        ui.centered_and_justified(|ui| ui.label("loading…"));
        return;
    };
    let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
    let rect = response.rect;
    painter.rect_filled(rect, 0.0, Color32::from_gray(24));
    let proj = app.settings.projection;
    if proj == Projection::Perspective {
        let (w, h) = (((rect.width() / 2.0) as usize).clamp(16, 960), ((rect.height() / 2.0) as usize).clamp(16, 540));
        if response.dragged() {
            let d = response.drag_delta();
            let mut la = app.settings.look_around;
            let per_px = la.fov_deg / rect.height().max(1.0);
            la.yaw_deg = (la.yaw_deg + d.x * per_px).rem_euclid(360.0);
            la.pitch_deg = (la.pitch_deg + d.y * per_px).clamp(-89.0, 89.0);
            app.settings.look_around = la;
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                app.settings.look_around.fov_deg = (app.settings.look_around.fov_deg * (-scroll * 0.002).exp()).clamp(10.0, 150.0);
            }
        }
        if let Some((tex, _)) = display_texture(app, ui.ctx(), &map, (w, h)) {
            painter.image(tex.id(), rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
        }
        app.probe = response.hover_pos().map(|p| {
            let sx = 2.0 * (p.x - rect.left()) / rect.width() - 1.0;
            let sy = 1.0 - 2.0 * (p.y - rect.top()) / rect.height();
            view::probe(&map.image, map.layout, app.settings.look_around.dir(sx, sy, rect.width() / rect.height()))
        });
        return;
    }
    handle_pan_zoom(app, &response, rect);
    let Some((tex, size)) = display_texture(app, ui.ctx(), &map, (0, 0)) else {
        painter.text(rect.center(), egui::Align2::CENTER_CENTER, "preparing the display…", egui::FontId::proportional(16.0), Color32::LIGHT_GRAY);
        return;
    };
    let img_rect = image_rect(rect, size, &app.pan_zoom);
    painter.with_clip_rect(rect).image(tex.id(), img_rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
    app.probe = response.hover_pos().filter(|p| img_rect.contains(*p)).and_then(|p| {
        let uv = glam::Vec2::new((p.x - img_rect.left()) / img_rect.width(), (p.y - img_rect.top()) / img_rect.height());
        proj.layout().and_then(|l| l.uv_to_dir(uv)).map(|d| view::probe(&map.image, map.layout, d))
    });
}

fn pdf_controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("Sampling pdf");
    let mut s = app.settings.pdf_strategy;
    egui::ComboBox::from_label("strategy").selected_text(s.name()).show_ui(ui, |ui| {
        for st in Strategy::ALL {
            ui.selectable_value(&mut s, st, st.name());
        }
    });
    if s != app.settings.pdf_strategy || (app.pdf.is_none() && app.map.is_some() && app.job_status().is_empty()) {
        app.push(Command::BuildPdf(s));
    }
    let Some(pdf) = &app.pdf else { return };
    let r = pdf.sampler.report();
    if app.stable_for_snapshots {
        ui.label(format!("{} over {}x{} ({:.1} MB of tables)", r.used, r.width, r.height, r.table_bytes as f64 / 1e6));
    } else {
        ui.label(format!("{} over {}x{} ({:.3} s to build, {:.1} MB of tables)", r.used, r.width, r.height, r.seconds, r.table_bytes as f64 / 1e6));
    }
    if let Some(f) = &r.fallback {
        ui.label(format!("note: {f}"));
    }
    if r.sanitized_texels > 0 {
        ui.label(format!("{} NaN/Inf/negative texels sanitized", r.sanitized_texels));
    }
    ui.separator();
    ui.heading("Top texels");
    egui::Grid::new("top").num_columns(3).striped(true).show(ui, |ui| {
        ui.label("texel");
        ui.label("probability");
        ui.label("cumulative");
        ui.end_row();
        let mut cum = 0.0;
        for (x, y, p) in &pdf.top {
            cum += p;
            ui.monospace(format!("({x}, {y})"));
            ui.monospace(format!("{:.3}%", 100.0 * p));
            ui.monospace(format!("{:.3}%", 100.0 * cum));
            ui.end_row();
        }
    });
}

fn colour_bar(painter: &egui::Painter, rect: Rect, range: (f32, f32), label: &str) {
    let steps = 64;
    for i in 0..steps {
        let t = i as f32 / (steps - 1) as f32;
        let c = tonemap::to_u8(tonemap::inferno(t));
        let y0 = rect.bottom() - rect.height() * (i as f32 + 1.0) / steps as f32;
        painter.rect_filled(Rect::from_min_max(Pos2::new(rect.left(), y0), Pos2::new(rect.left() + 14.0, y0 + rect.height() / steps as f32 + 1.0)), 0.0, Color32::from_rgb(c[0], c[1], c[2]));
    }
    let font = egui::FontId::monospace(11.0);
    for (t, v) in [(0.0, range.0), (0.5, 0.5 * (range.0 + range.1)), (1.0, range.1)] {
        painter.text(Pos2::new(rect.left() + 18.0, rect.bottom() - t * rect.height()), egui::Align2::LEFT_CENTER, format!("1e{v:.1}"), font.clone(), Color32::LIGHT_GRAY);
    }
    painter.text(Pos2::new(rect.left(), rect.top() - 4.0), egui::Align2::LEFT_BOTTOM, label, font, Color32::LIGHT_GRAY);
}

fn pdf_texture(app: &mut EnvscopeApp, ctx: &egui::Context, pdf: &PdfResult) -> TextureHandle {
    let key = format!("{}-{:?}", pdf.map_id, pdf.strategy);
    if let Some((k, t)) = &app.cache.pdf {
        if *k == key {
            return t.clone();
        }
    }
    let t = texture(ctx, "pdf", pdf.log_pdf.width(), pdf.log_pdf.height(), &pdf.heatmap);
    app.cache.pdf = Some((key, t.clone()));
    t
}

fn pdf_view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let (Some(map), Some(pdf)) = (app.map.clone(), app.pdf.take()) else {
        ui.centered_and_justified(|ui| ui.label("building the pdf…"));
        return;
    };
    let tex = pdf_texture(app, ui.ctx(), &pdf);
    let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
    let full = response.rect;
    let rect = Rect::from_min_max(full.min, Pos2::new(full.right() - 70.0, full.bottom()));
    painter.rect_filled(full, 0.0, Color32::from_gray(24));
    let img_rect = image_rect(rect, tex.size_vec2(), &super::PanZoom::default());
    painter.image(tex.id(), img_rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
    colour_bar(&painter, Rect::from_min_max(Pos2::new(rect.right() + 8.0, img_rect.top() + 16.0), Pos2::new(full.right(), img_rect.bottom())), pdf.log_range, "pdf / sr");
    if let Some(p) = response.hover_pos().filter(|p| img_rect.contains(*p)) {
        let uv = glam::Vec2::new((p.x - img_rect.left()) / img_rect.width(), (p.y - img_rect.top()) / img_rect.height());
        let d = equirect::uv_to_dir(uv);
        let pd = pdf.sampler.pdf(d);
        let (w, h) = (map.image.width(), map.image.height());
        let (x, y) = map.layout.texel_of_dir(w, h, d);
        let share = pd as f64 * map.layout.texel_solid_angle(w, h, x, y);
        let text = format!("pdf {pd:.4e} / sr\ntexel ({x}, {y}): {share:.4e} of all samples");
        painter.text(p + Vec2::new(14.0, 14.0), egui::Align2::LEFT_TOP, text, egui::FontId::monospace(12.0), Color32::WHITE);
        app.probe = Some(view::probe(&map.image, map.layout, d));
    }
    app.pdf = Some(pdf);
}

fn sample_controls(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    ui.heading("Draw samples");
    let mut strategy = app.settings.sample_strategy;
    let mut log2 = app.settings.sample_log2;
    let mut seed = app.settings.sample_seed;
    egui::ComboBox::from_label("strategy ").selected_text(strategy.name()).show_ui(ui, |ui| {
        for st in Strategy::ALL {
            ui.selectable_value(&mut strategy, st, st.name());
        }
    });
    ui.add(egui::Slider::new(&mut log2, 8..=20).text("log2 N"));
    ui.horizontal(|ui| {
        let label = ui.label("seed");
        ui.add(egui::DragValue::new(&mut seed)).labelled_by(label.id);
    });
    app.settings.sample_strategy = strategy;
    app.settings.sample_log2 = log2;
    app.settings.sample_seed = seed;
    if ui.button(format!("Draw {} samples", 1usize << log2)).clicked() {
        app.push(Command::DrawSamples { strategy, log2_n: log2, seed });
    }
    let Some(s) = &app.samples else { return };
    ui.separator();
    let r = &s.chi2;
    let (text, colour) = if r.pass { ("PASS", Color32::from_rgb(60, 170, 80)) } else { ("FAIL", Color32::from_rgb(200, 60, 60)) };
    egui::Frame::new().fill(colour).inner_margin(6.0).show(ui, |ui| {
        ui.colored_label(Color32::WHITE, format!("chi-square {text}: {} samples of {}", s.n, s.strategy));
    });
    egui::Grid::new("chi2").num_columns(2).show(ui, |ui| {
        ui.label("statistic");
        ui.monospace(format!("{:.2}", r.statistic));
        ui.end_row();
        ui.label("degrees of freedom");
        ui.monospace(r.dof.to_string());
        ui.end_row();
        ui.label("p-value");
        ui.monospace(format!("{:.4}", r.p_value));
        ui.end_row();
        ui.label("significance");
        ui.monospace(format!("{:.4}", r.significance));
        ui.end_row();
        ui.label("pooled cells");
        ui.monospace(r.pooled_cells.to_string());
        ui.end_row();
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
    if !app.stable_for_snapshots {
        ui.label(format!("drawn and checked in {:.2} s", s.seconds));
    }
}

/// An RGBA8 image: width, height, bytes.
pub type Rgba8 = (usize, usize, Vec<u8>);

/// Scatter over the map, both hemispheres, the histogram and the expected counts, as RGBA8
/// images (made on the samples job for the look of the time; again here if the look changed).
pub fn sample_images(map: &MapData, s: &SampleResult, look: &view::Look) -> [Rgba8; 4] {
    let pv = &map.preview.image;
    let (pw, ph) = (pv.width(), pv.height());
    let mut base = view::to_rgba8(pv, None, look);
    for px in base.chunks_exact_mut(4) {
        for c in &mut px[..3] {
            *c /= 3;
        }
    }
    let dot = [90u8, 255, 120, 255];
    for d in &s.dirs {
        let (x, y) = equirect::dir_to_texel(*d, pw, ph);
        base[(y * pw + x) * 4..(y * pw + x) * 4 + 4].copy_from_slice(&dot);
    }
    // Hemispheres seen from +Z (left) and -Z (right), orthographic.
    let n = 256usize;
    let mut sphere = vec![0u8; 2 * n * n * 4];
    for side in 0..2 {
        for y in 0..n {
            for x in 0..n {
                let sx = 2.0 * (x as f32 + 0.5) / n as f32 - 1.0;
                let sy = 1.0 - 2.0 * (y as f32 + 0.5) / n as f32;
                let r2 = sx * sx + sy * sy;
                let i = (y * 2 * n + side * n + x) * 4;
                if r2 > 1.0 {
                    sphere[i..i + 4].copy_from_slice(&[20, 20, 20, 255]);
                    continue;
                }
                let z = (1.0 - r2).sqrt();
                let d = if side == 0 { glam::Vec3::new(sx, sy, z) } else { glam::Vec3::new(-sx, sy, -z) };
                let c = crate::mapping::resample::sample_bilinear(pv, crate::mapping::Layout::Equirect, d);
                let c = tonemap::to_u8(look.tonemap.apply(c, look.ev, look.offset));
                sphere[i..i + 4].copy_from_slice(&[c[0] / 3, c[1] / 3, c[2] / 3, 255]);
            }
        }
    }
    for d in &s.dirs {
        let side = if d.z >= 0.0 { 0 } else { 1 };
        let sx = if side == 0 { d.x } else { -d.x };
        let x = (((sx + 1.0) * 0.5 * n as f32) as usize).min(n - 1);
        let y = (((1.0 - d.y) * 0.5 * n as f32) as usize).min(n - 1);
        let i = (y * 2 * n + side * n + x) * 4;
        sphere[i..i + 4].copy_from_slice(&dot);
    }
    // Histogram and expectation on one scale: log(1 + count), so that a sun's cell does not
    // hide the sky's structure.
    let g = s.grid;
    let max = s.observed.iter().chain(&s.expected).copied().fold(0.0, f64::max).max(1e-9).ln_1p();
    let cells = |v: &[f64]| -> Vec<u8> {
        v.iter()
            .flat_map(|&c| {
                let t = tonemap::to_u8(tonemap::inferno((c.max(0.0).ln_1p() / max) as f32));
                [t[0], t[1], t[2], 255]
            })
            .collect()
    };
    [(pw, ph, base), (2 * n, n, sphere), (g.phi_bins, g.cos_theta_bins, cells(&s.observed)), (g.phi_bins, g.cos_theta_bins, cells(&s.expected))]
}

fn sample_textures(app: &mut EnvscopeApp, ctx: &egui::Context, map: &MapData, s: &SampleResult) -> [TextureHandle; 4] {
    let key = format!("{}-{:?}-{}-{}-{:?}", s.map_id, s.strategy, s.n, s.seed, app.settings.look);
    if let Some((k, t)) = &app.cache.samples {
        if *k == key {
            return t.clone();
        }
    }
    let fresh;
    let images = match &s.images {
        Some((look, images)) if *look == app.settings.look => images,
        _ => {
            fresh = sample_images(map, s, &app.settings.look);
            &fresh
        }
    };
    let names = ["scatter", "sphere", "histogram", "expected"];
    let out: [TextureHandle; 4] = std::array::from_fn(|i| texture(ctx, names[i], images[i].0, images[i].1, &images[i].2));
    app.cache.samples = Some((key, out.clone()));
    out
}

fn samples_view(app: &mut EnvscopeApp, ui: &mut egui::Ui) {
    let (Some(map), true) = (app.map.clone(), app.samples.is_some()) else {
        ui.centered_and_justified(|ui| ui.label("press Draw to scatter samples"));
        return;
    };
    let s = app.samples.take().expect("samples");
    let [scatter, sphere, hist, expd] = sample_textures(app, ui.ctx(), &map, &s);
    app.samples = Some(s);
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
