//! The Viewer: the map under the look (exposure, tone map, channel, special-value overlay) in
//! a flat projection with pan and zoom or a perspective look-around, the pixel probe, the
//! log-luminance histogram and the statistics of `info`; and A/B compare: a second image (B)
//! beside the map (A) with a split line, their difference, relative error and FLIP, both
//! probed (see [`crate::model::compare`]).

use crate::app::shortcuts::{keys_of, Action};
use crate::app::widgets::{self, fmt_value, FULL_UV};
use crate::app::{Command, Panel, PanelId, Shared};
use crate::image::HdrImage;
use crate::lights::Detection;
use crate::mapping::Layout;
use crate::model::compare::{self, CompareSource, CompareView, Compared, FlipMap};
use crate::model::display::{self, DisplayMap, ErrorRamp, Look, LookAround, Projection, Special};
use crate::model::jobs::{take_finished, Job};
use crate::model::lights as lights_model;
use crate::model::map::MapData;
use eframe::egui::{self, Color32, Rect, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// Log field-of-view change per scrolled point in the perspective view.
const FOV_PER_SCROLL_POINT: f32 = 0.0008;

/// What persists of the viewer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewerSettings {
    pub projection: Projection,
    pub look_around: LookAround,
    /// What is shown while a B is loaded.
    pub compare_view: CompareView,
    /// Where the A | B split line is, as a fraction of the view's width from its left.
    pub split: f32,
    /// Mark the lights found in the map (circle of their size and a label).
    pub mark_lights: bool,
}

impl Default for ViewerSettings {
    fn default() -> Self {
        ViewerSettings {
            projection: Projection::Equirect,
            look_around: LookAround::default(),
            compare_view: CompareView::Split,
            split: 0.5,
            mark_lights: true,
        }
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// Colour of the light marks.
const LIGHT_INK: Color32 = Color32::from_rgb(255, 210, 60);
/// Smallest radius (points) a light's mark is drawn with: a 0.5-degree sun is under a point on
/// a fitted equirect view, so a ring of this size goes round it too.
const LIGHT_MARK_MIN_POINTS: f32 = 7.0;

/// Draw each light's outline (`lines` in screen points per light), a ring where it is too
/// small to see, and its label.
/// A light's mark on screen: its outline's pieces, its centre when on screen, its label.
type LightMark = (Vec<Vec<egui::Pos2>>, Option<egui::Pos2>, String);

fn draw_light_marks(painter: &egui::Painter, marks: &[LightMark]) {
    let stroke = egui::Stroke::new(1.5, LIGHT_INK);
    for (lines, centre, text) in marks {
        for line in lines {
            painter.add(egui::Shape::line(line.clone(), stroke));
        }
        let Some(c) = *centre else { continue };
        let extent = lines.iter().flatten().map(|p| (*p - c).length()).fold(0.0f32, f32::max);
        if extent < LIGHT_MARK_MIN_POINTS {
            painter.circle_stroke(c, LIGHT_MARK_MIN_POINTS, stroke);
        }
        let at = c + Vec2::new(extent.max(LIGHT_MARK_MIN_POINTS) + 4.0, -extent.max(LIGHT_MARK_MIN_POINTS) - 4.0);
        let font = egui::FontId::proportional(12.0);
        let galley = painter.layout_no_wrap(text.clone(), font, LIGHT_INK);
        let bg = Rect::from_min_size(at - Vec2::new(3.0, 2.0), galley.size() + Vec2::new(6.0, 4.0));
        painter.rect_filled(bg, 3.0, Color32::from_black_alpha(190));
        painter.galley(at, galley, LIGHT_INK);
    }
}

/// A duration as the compare figures print it.
fn took(s: f64) -> String {
    if s < 1.0 {
        format!("{:.0} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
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

/// A flat projection of a display-grid image and its special-value overlay.
type Projected = Arc<(HdrImage, Vec<Special>)>;

/// A tone-mapped display image made by a job, with the flat projection it computed (kept for
/// the next look change).
struct DisplayImage {
    width: usize,
    height: usize,
    rgba: Vec<u8>,
    projected: Option<(String, Projection, Projected)>,
}

/// What a layer shows: an image on a map's display grid and how it is coloured.
#[derive(Clone)]
struct Source {
    /// Names the image's content (a new content gets a new key).
    key: String,
    map: Arc<DisplayMap>,
    /// An error image's colour scale (None: the look's tone map).
    ramp: Option<ErrorRamp>,
}

/// How the view frames an image: the projection, the look-around camera and the perspective
/// render's size.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Framing {
    proj: Projection,
    look_around: LookAround,
    persp_size: (usize, usize),
}

/// One image on screen: its texture and the job preparing the next one. The Viewer has two
/// (the second shows B right of the split line).
#[derive(Default)]
struct Layer {
    /// The texture on screen and what it shows (its key).
    display: Option<(String, TextureHandle)>,
    /// The display image being prepared off the UI thread, and its key.
    job: Option<Job<DisplayImage>>,
    job_key: String,
    projected: Option<(String, Projection, Projected)>,
}

impl Layer {
    /// `src` in the current projection, as a texture. Tone mapping and projecting run as a
    /// job so no frame waits for them: until the new image is ready the previous one stays on
    /// screen (`None` before the first).
    fn texture(
        &mut self,
        shared: &mut Shared,
        ctx: &egui::Context,
        name: &str,
        src: &Source,
        framing: Framing,
    ) -> Option<(TextureHandle, Vec2)> {
        let Framing { proj, look_around, persp_size } = framing;
        let look = shared.look;
        let key = match proj {
            Projection::Perspective => format!("{}-{:?}-{:?}-{:?}-{:?}", src.key, look, proj, look_around, persp_size),
            _ => format!("{}-{:?}-{:?}", src.key, look, proj),
        };
        match take_finished(&mut self.job) {
            Some(Ok(img)) => {
                if let Some(p) = img.projected {
                    self.projected = Some(p);
                }
                self.display = Some((
                    std::mem::take(&mut self.job_key),
                    widgets::texture(ctx, name, img.width, img.height, &img.rgba),
                ));
            }
            Some(Err(e)) => shared.job_ended("display image not made", e),
            None => {}
        }
        let current = self.display.clone();
        if current.as_ref().is_none_or(|(k, _)| *k != key) && self.job.is_none() {
            let src = src.clone();
            let cached = match &self.projected {
                Some((k, p, data)) if *k == src.key && *p == proj => Some(data.clone()),
                _ => None,
            };
            self.job = Some(shared.jobs.spawn_quiet("display", move |_| {
                Ok(make_display_image(&src, proj, look, look_around, persp_size, cached))
            }));
            self.job_key = key;
        }
        current.map(|(_, t)| {
            let size = t.size_vec2();
            (t, size)
        })
    }

    fn clear(&mut self) {
        *self = Layer::default();
    }
}

pub struct ViewerPanel {
    pub settings: ViewerSettings,
    pub pan_zoom: PanZoom,
    /// The shown image, and B right of the split line.
    layers: [Layer; 2],
    /// The image compared with the map (B), and the job comparing one.
    pub compared: Option<Arc<Compared>>,
    compare_job: Option<Job<Compared>>,
    next_compare_id: u64,
    /// FLIP of the comparison, made when the FLIP view is first shown.
    pub flip: Option<Arc<FlipMap>>,
    flip_job: Option<Job<FlipMap>>,
    /// The lights of the map (with the id of the map they were found in), and the job
    /// finding them (with the id of its map). They are found when something reads them (the
    /// Viewer shown, an extraction or export asked for), not on every load: on an 8K map the
    /// search is over a second of both cores and 300 MB, which a map opened on another panel
    /// would pay beside that panel's own work.
    pub lights: Option<(u64, Arc<Detection>)>,
    lights_job: Option<(u64, Job<Detection>)>,
    /// The last export of the extracted lights, and the job writing one.
    pub lights_exported: Option<(PathBuf, Vec<PathBuf>)>,
    export_lights_job: Option<Job<(PathBuf, Vec<PathBuf>)>>,
}

impl ViewerPanel {
    pub fn new(settings: ViewerSettings) -> ViewerPanel {
        ViewerPanel {
            settings,
            pan_zoom: PanZoom::default(),
            layers: Default::default(),
            compared: None,
            compare_job: None,
            next_compare_id: 1,
            flip: None,
            flip_job: None,
            lights: None,
            lights_job: None,
            lights_exported: None,
            export_lights_job: None,
        }
    }

    /// The lights of `map` when they have been found.
    pub fn lights_of(&self, map: &MapData) -> Option<Arc<Detection>> {
        self.lights.as_ref().filter(|(id, _)| *id == map.id).map(|(_, d)| d.clone())
    }

    /// Start finding the lights of the loaded map unless they are found or being found; a
    /// search still running for an earlier map is stopped.
    fn want_lights(&mut self, shared: &mut Shared) {
        let Some(a) = shared.map.clone() else { return };
        if self.lights_of(&a).is_some() || self.lights_job.as_ref().is_some_and(|(id, _)| *id == a.id) {
            return;
        }
        if let Some((_, old)) = self.lights_job.take() {
            shared.jobs.cancel(old.id());
        }
        let id = a.id;
        self.lights_job = Some((id, shared.jobs.spawn("finding the lights", move |pr| lights_model::detect(&a, pr))));
    }

    /// Show the map with its lights removed as B (beside A with the split line).
    pub fn extract_lights(&mut self, shared: &mut Shared) {
        let Some(a) = shared.map.clone() else { return };
        let Some(det) = self.lights_of(&a) else {
            self.want_lights(shared);
            shared.toast("the lights are still being found; try again in a moment", None, false);
            return;
        };
        if det.report.lights.is_empty() {
            shared.toast("no light to extract: no compact region of the map stands out", None, false);
            return;
        }
        let id = self.compare_id();
        let name = format!("residual ({} light{} extracted)", det.report.lights.len(), plural(det.report.lights.len()));
        self.compare_job = Some(shared.jobs.spawn("extracting the lights", move |pr| {
            let residual = lights_model::residual(&a, &det);
            compare::compare_with(&a, residual, a.layout, name, CompareSource::Residual, id, pr)
        }));
    }

    /// Write the extraction into `dir`.
    pub fn export_lights(&mut self, shared: &mut Shared, dir: PathBuf) {
        let Some(a) = shared.map.clone() else { return };
        let Some(det) = self.lights_of(&a) else {
            self.want_lights(shared);
            shared.toast("the lights are still being found; try again in a moment", None, false);
            return;
        };
        if self.export_lights_job.is_some() {
            return;
        }
        self.export_lights_job =
            Some(shared.jobs.spawn("exporting the lights", move |_| {
                lights_model::export(&a, &det, &dir).map(|files| (dir, files))
            }));
    }

    pub fn set_projection(&mut self, p: Projection) {
        self.settings.projection = p;
        self.pan_zoom = PanZoom::default();
    }

    pub fn reset_view(&mut self) {
        self.pan_zoom = PanZoom::default();
        self.settings.look_around = LookAround::default();
    }

    /// Whether a comparison is being made.
    pub fn comparing(&self) -> bool {
        self.compare_job.is_some()
    }

    fn compare_id(&mut self) -> u64 {
        self.next_compare_id += 1;
        self.next_compare_id
    }

    /// Load `path` as B and compare the map with it (the current B stays until it is done).
    pub fn open_compare(&mut self, shared: &mut Shared, path: PathBuf) {
        let Some(a) = shared.map.clone() else { return };
        let id = self.compare_id();
        let label = format!("comparing with {}", path.display());
        let limits = crate::io::Limits::default();
        self.compare_job =
            Some(shared.jobs.spawn(label, move |pr| compare::load_and_compare(&path, &a, id, &limits, pr)));
    }

    /// Compare the map with mip 0 of its Mips bake.
    pub fn compare_with_bake(&mut self, shared: &mut Shared) {
        let Some(a) = shared.map.clone() else { return };
        let Some((strip, size)) = shared.bakes.mip0(a.id) else {
            shared.toast("no bake of this map yet: bake in the Mips tab first", None, false);
            return;
        };
        let id = self.compare_id();
        let name = format!("Mips bake, mip 0 ({size} px faces)");
        self.compare_job = Some(shared.jobs.spawn("comparing with the bake's mip 0", move |pr| {
            compare::compare_with(&a, strip, Layout::CubeStrip, name, CompareSource::BakeMip0 { size }, id, pr)
        }));
    }

    pub fn clear_compare(&mut self) {
        self.compared = None;
        self.compare_job = None;
        self.flip = None;
        self.flip_job = None;
        self.layers[1].clear();
    }

    /// What the view shows of the comparison (A alone when there is none for this map).
    fn compare_view(&self, map: &MapData) -> (CompareView, Option<Arc<Compared>>) {
        match self.compared.clone().filter(|c| c.a_id == map.id) {
            Some(c) => (self.settings.compare_view, Some(c)),
            None => (CompareView::A, None),
        }
    }

    /// The source of the shown image and, in the split view, of B; starts FLIP when its view
    /// is shown without it. Also says what is still being made.
    fn sources(&mut self, shared: &mut Shared, map: &Arc<MapData>) -> (Source, Option<Source>, Option<&'static str>) {
        let a = Source { key: format!("a{}", map.id), map: map.display.clone(), ramp: None };
        let (view, compared) = self.compare_view(map);
        let Some(c) = compared else { return (a, None, None) };
        let of =
            |kind: &str, m: &Arc<DisplayMap>, ramp| Source { key: format!("{kind}{}", c.id), map: m.clone(), ramp };
        match view {
            CompareView::A => (a, None, None),
            CompareView::B => (of("b", &c.display, None), None, None),
            CompareView::Split => (a, Some(of("b", &c.display, None)), None),
            CompareView::Difference => (of("d", &c.difference, None), None, None),
            CompareView::Relative => (of("r", &c.relative, Some(ErrorRamp::RelativeLog)), None, None),
            CompareView::Flip => match self.flip.clone().filter(|f| f.compared_id == c.id) {
                Some(f) => (of("f", &f.map, Some(ErrorRamp::Flip)), None, None),
                None => {
                    if self.flip_job.is_none() {
                        let (a_map, c) = (map.clone(), c.clone());
                        self.flip_job =
                            Some(shared.jobs.spawn("FLIP of B against A", move |pr| compare::flip(&a_map, &c, pr)));
                    }
                    (a, None, Some("computing FLIP…"))
                }
            },
        }
    }

    /// The side panel's A/B section.
    fn compare_controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared, map: &MapData) {
        ui.heading("Compare (A/B)");
        let open_keys = keys_of(Action::OpenCompare);
        let bake = shared.bakes.mip0(map.id);
        ui.horizontal_wrapped(|ui| {
            if ui
                .button("Open B…")
                .on_hover_text(format!("an .exr/.hdr map or render to hold against this one (A); {open_keys}"))
                .clicked()
            {
                shared.push(Command::OpenCompare(None));
            }
            let bake_button = ui.add_enabled(bake.is_some(), egui::Button::new("B = the bake's mip 0"));
            let bake_button = match &bake {
                Some((_, n)) => bake_button.on_hover_text(format!("level 0 of the Mips bake ({n} px faces)")),
                None => bake_button.on_disabled_hover_text("bake in the Mips tab first"),
            };
            if bake_button.clicked() {
                shared.push(Command::CompareBakeMip0);
            }
            if self.compared.is_some() && ui.button("Close B").clicked() {
                shared.push(Command::ClearCompare);
            }
        });
        if self.comparing() {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("comparing…");
            });
        }
        let Some(c) = self.compared.clone().filter(|c| c.a_id == map.id) else {
            if self.compared.is_none() {
                ui.weak("A is the loaded map. Load a second map, a render or the bake's mip 0 as B to see both, their difference and its error.");
            }
            return;
        };
        ui.label(format!("A: {}", map.name));
        ui.label(format!("B: {}", c.name));
        ui.weak(&c.grid_note);
        ui.horizontal_wrapped(|ui| {
            for v in CompareView::ALL {
                let r = ui.selectable_label(self.settings.compare_view == v, v.name()).on_hover_text(format!(
                    "{}; {} cycles the views",
                    v.describe(),
                    keys_of(Action::NextCompareView)
                ));
                if r.clicked() {
                    shared.push(Command::SetCompareView(v));
                }
            }
        });
        if self.settings.compare_view == CompareView::Split {
            let mut split = self.settings.split;
            if ui.add(egui::Slider::new(&mut split, 0.0..=1.0).fixed_decimals(2).text("split")).changed() {
                shared.push(Command::SetCompareSplit(split));
            }
        }
        let e = &c.error;
        egui::Grid::new("compare metrics").num_columns(2).striped(true).show(ui, |ui| {
            let mut row = |k: &str, v: String, tip: &str| {
                ui.label(k).on_hover_text(tip);
                ui.monospace(v);
                ui.end_row();
            };
            row("relMSE", fmt_value(e.relmse as f32), "mean of (B − A)² / (A² + 0.01) over texels and channels");
            row("RMSE", fmt_value(e.rmse as f32), "root mean squared difference");
            row("mean |B − A|", fmt_value(e.mean_abs_error as f32), "mean absolute difference per channel");
            row("max |B − A|", fmt_value(e.max_abs_error as f32), "largest absolute difference of a channel");
            let over = if c.full_resolution { "every texel" } else { "display grid" };
            row("compared", format!("{} ({over})", e.compared_pixels), "texels finite in both images");
            if e.non_finite_pixels + e.non_finite_reference_pixels > 0 {
                row(
                    "left out",
                    format!("{} B, {} A", e.non_finite_pixels, e.non_finite_reference_pixels),
                    "NaN or infinite texels, not in the sums",
                );
            }
            match self.flip.as_ref().filter(|f| f.compared_id == c.id) {
                Some(f) => {
                    let r = &f.result;
                    let on = format!("HDR-FLIP at {}x{}", r.width, r.height);
                    row("FLIP mean", format!("{:.4}", r.mean), &on);
                    row("FLIP median", format!("{:.4}", r.median), &on);
                    row("FLIP 99%", format!("{:.4}", r.p99), &on);
                    if !shared.stable_for_snapshots {
                        row("FLIP took", took(f.seconds), &on);
                    }
                }
                None => row(
                    "FLIP",
                    "not yet (FLIP view)".into(),
                    "computed when the FLIP view is first shown (a few seconds)",
                ),
            }
            if !shared.stable_for_snapshots {
                if let Some(s) = c.load_seconds {
                    row("B loaded in", took(s), "decoding B");
                }
                row("compared in", took(c.compare_seconds), "B onto A's grid, metrics, difference images");
            }
        });
    }
}

/// Tone-map (or colour an error image) and project a display-grid image for the current
/// projection.
fn make_display_image(
    src: &Source,
    proj: Projection,
    look: Look,
    look_around: LookAround,
    persp_size: (usize, usize),
    cached: Option<Projected>,
) -> DisplayImage {
    let colour = |img: &HdrImage, special: Option<&[Special]>| match src.ramp {
        None => display::to_rgba8(img, special, &look),
        Some(r) => display::ramp_rgba8(img, special, r, look.overlay_special),
    };
    let display: &DisplayMap = &src.map;
    match proj {
        // Equirect reads the display copy itself (no copy).
        Projection::Equirect => {
            let rgba = colour(&display.image, Some(&display.special));
            DisplayImage { width: display.image.width(), height: display.image.height(), rgba, projected: None }
        }
        Projection::Perspective => {
            let img = display::perspective(&display.image, &look_around, persp_size.0, persp_size.1);
            DisplayImage { width: img.width(), height: img.height(), rgba: colour(&img, None), projected: None }
        }
        _ => {
            let (data, fresh) = match cached {
                Some(data) => (data, false),
                None => (Arc::new(display::project_flat(display, proj)), true),
            };
            let rgba = colour(&data.0, Some(&data.1));
            DisplayImage {
                width: data.0.width(),
                height: data.0.height(),
                rgba,
                projected: fresh.then(|| (src.key.clone(), proj, data.clone())),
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

/// The colour scale at the view's bottom left: the error image's, else the look's where it
/// is one.
fn legend(painter: &egui::Painter, view: Rect, look: &Look, ramp: Option<ErrorRamp>) {
    let width = (view.width() * 0.4).clamp(120.0, 320.0);
    let bar = Rect::from_min_size(view.left_bottom() + Vec2::new(14.0, -36.0), Vec2::new(width, 10.0));
    match ramp {
        Some(r) => {
            let table = r.table();
            let colour = move |t: f32| table[((t * 255.0).round() as usize).min(255)];
            let (ticks, caption) = match r {
                ErrorRamp::RelativeLog => {
                    let (lo, hi) = crate::trace::compare::HEATMAP_LOG10_RANGE;
                    let ticks = [0.0f32, 0.5, 1.0].map(|t| (t, widgets::fmt_log10_tick((lo + t * (hi - lo)) as f64)));
                    (ticks.to_vec(), "(B − A)² / (A² + 0.01)")
                }
                ErrorRamp::Flip => {
                    (vec![(0.0, "0".to_string()), (0.5, "0.5".to_string()), (1.0, "1".to_string())], "FLIP error")
                }
            };
            widgets::paint_ramp(painter, bar, &colour, &ticks, caption);
        }
        None => {
            if let Some(l) = widgets::look_legend(look) {
                widgets::paint_ramp(painter, bar, &*l.colour_at, &l.ticks, &l.caption);
            }
        }
    }
}

/// The split line between A (left) and B (right), with their names.
fn split_line(painter: &egui::Painter, view: Rect, x: f32) {
    let painter = painter.with_clip_rect(view);
    painter.line_segment([egui::pos2(x, view.top()), egui::pos2(x, view.bottom())], (2.0, Color32::WHITE));
    let knob = Rect::from_center_size(egui::pos2(x, view.center().y), Vec2::new(10.0, 36.0));
    painter.rect_filled(knob, 3.0, Color32::from_gray(230));
    let font = egui::FontId::proportional(14.0);
    for (text, at, align) in [("A", x - 8.0, egui::Align2::RIGHT_TOP), ("B", x + 8.0, egui::Align2::LEFT_TOP)] {
        // Below the row of the badge and the zoom label.
        let pos = egui::pos2(at, view.top() + 40.0);
        let galley = painter.layout_no_wrap(text.to_string(), font.clone(), Color32::WHITE);
        let r = align.anchor_size(pos, galley.size()).expand(3.0);
        painter.rect_filled(r, 3.0, Color32::from_black_alpha(190));
        painter.galley(r.min + Vec2::splat(3.0), galley, Color32::WHITE);
    }
}

/// Width the zoom label at the view's top right keeps free of the badge.
const ZOOM_LABEL_ROOM: f32 = 240.0;

/// What the comparison view shows, at the view's top left (only while a B is loaded): its
/// name and what it is, or the name alone where the two do not fit beside the zoom label.
fn compare_badge(ui: &egui::Ui, view: Rect, shown: CompareView, comparing: bool, making: Option<&str>) {
    if !comparing {
        return;
    }
    let painter = ui.painter().with_clip_rect(view);
    let font = egui::FontId::proportional(13.0);
    let ink = Color32::from_gray(235);
    let room = view.width() - ZOOM_LABEL_ROOM;
    let long = match making {
        Some(m) => format!("{}: {m}", shown.name()),
        None => format!("{}: {}", shown.name(), shown.describe()),
    };
    let mut galley = painter.layout_no_wrap(long, font.clone(), ink);
    if galley.size().x + 8.0 > room {
        galley = painter.layout_no_wrap(making.unwrap_or(shown.name()).to_string(), font, ink);
    }
    let at = view.left_top() + Vec2::new(8.0, 8.0);
    painter.rect_filled(Rect::from_min_size(at, galley.size() + Vec2::splat(8.0)), 3.0, Color32::from_black_alpha(200));
    painter.galley(at + Vec2::splat(4.0), galley, ink);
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

impl ViewerPanel {
    /// The Lights section: what was found, clipping warnings, marks, extraction and export.
    fn lights_controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared, map: &MapData) {
        ui.heading("Lights");
        let Some(det) = self.lights_of(map) else {
            self.want_lights(shared);
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("finding the lights…");
            });
            return;
        };
        let r = &det.report;
        let mut mark = self.settings.mark_lights;
        if ui.checkbox(&mut mark, "mark them on the map").changed() {
            shared.push(Command::SetMarkLights(mark));
        }
        egui::Grid::new("lights stats").num_columns(2).striped(true).show(ui, |ui| {
            ui.label("dynamic range");
            ui.monospace(format!("{:.1} EV", r.dynamic_range_ev));
            ui.end_row();
            ui.label("lights");
            ui.monospace(if r.lights.is_empty() { "none".to_string() } else { r.lights.len().to_string() });
            ui.end_row();
        });
        if r.lights.is_empty() {
            ui.label("no compact region stands out: an overcast or evenly lit map")
                .on_hover_text(format!("texels over {:.3e} ({}x the median)", r.threshold, r.rule.threshold_ratio));
        }
        for (i, l) in r.lights.iter().enumerate() {
            let name = crate::lights::light_name(i, l);
            ui.label(egui::RichText::new(lights_model::label(i, l)).strong());
            ui.label(format!(
                "{:.2}° across, peak {}, {}; {:.0}% of the irradiance on a surface facing it",
                l.angular_diameter_deg,
                fmt_value(l.peak_luminance as f32),
                l.cct_kelvin.map(|t| format!("{t:.0} K")).unwrap_or_else(|| "off the Planckian locus".into()),
                100.0 * l.irradiance_share
            ))
            .on_hover_text(format!(
                "{name}: power {:.4e} (luminance x sr above its background {:.3e}), {} texels, {:.3e} sr",
                l.power, l.background_luminance, l.texels, l.solid_angle_sr
            ));
        }
        for w in r.clipping_warnings() {
            ui.colored_label(Color32::from_rgb(255, 140, 90), w);
        }
        ui.horizontal(|ui| {
            let any = !r.lights.is_empty();
            if ui
                .add_enabled(any, egui::Button::new("Extract lights"))
                .on_hover_text("show the map with its lights removed (the residual) as B beside it")
                .clicked()
            {
                shared.push(Command::ExtractLights);
            }
            if ui
                .add_enabled(any && self.export_lights_job.is_none(), egui::Button::new("Export…"))
                .on_hover_text("write residual.exr, lights.json and khr_lights_punctual.json into a folder")
                .clicked()
            {
                shared.push(Command::ExportLights(None));
            }
        });
        if let Some((dir, files)) = &self.lights_exported {
            ui.label(format!("exported {} files to {}", files.len(), dir.display()));
        }
    }

    /// The marks of the lights on the view: outlines in screen points, the centre, the label.
    fn light_marks(
        &self,
        map: &MapData,
        to_screen: impl Fn(glam::Vec2) -> egui::Pos2,
        proj: Projection,
        aspect: f32,
    ) -> Vec<LightMark> {
        let Some(det) = self.lights_of(map).filter(|_| self.settings.mark_lights) else { return Vec::new() };
        let la = self.settings.look_around;
        det.report
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let d = glam::Vec3::from(l.direction.map(|c| c as f32));
                let (lines, centre) = match proj.layout() {
                    Some(layout) => (lights_model::outline_flat(l, layout), Some(layout.dir_to_uv(d))),
                    None => (lights_model::outline_perspective(l, &la, aspect), la.project(d, aspect)),
                };
                let lines = lines.into_iter().map(|line| line.into_iter().map(&to_screen).collect()).collect();
                (lines, centre.map(&to_screen), lights_model::label(i, l))
            })
            .collect()
    }
}

impl Panel for ViewerPanel {
    fn id(&self) -> PanelId {
        PanelId::Viewer
    }

    fn needs(&mut self, shared: &mut Shared) {
        self.want_lights(shared);
    }

    fn controls(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        ui.heading("View");
        widgets::look_controls(ui, shared);
        ui.horizontal_wrapped(|ui| {
            for p in Projection::ALL {
                let tip = match p {
                    Projection::Equirect => {
                        "longitude-latitude: u = atan2(z, x) / 2π + 0.5, v = acos(y) / π from the top"
                    }
                    Projection::CubeCross => "the six cube faces as a horizontal cross",
                    Projection::Octahedral => "the sphere folded onto an octahedron, then a square",
                    Projection::Perspective => "a pinhole camera inside the sphere: drag to look around",
                };
                if ui.selectable_label(self.settings.projection == p, p.name()).on_hover_text(tip).clicked() {
                    shared.push(Command::SetProjection(p));
                }
            }
        });
        if self.settings.projection == Projection::Perspective {
            let mut la = self.settings.look_around;
            ui.add(
                egui::Slider::new(&mut la.fov_deg, 10.0..=150.0).fixed_decimals(0).suffix("°").text("field of view"),
            )
            .on_hover_text("vertical field of view; scroll over the view, or + / -");
            if la != self.settings.look_around {
                shared.push(Command::SetLookAround(la));
            }
            ui.label("drag to turn, scroll to change the field of view, double-click to reset");
        } else {
            ui.label("scroll to zoom, drag to pan, double-click to reset");
        }
        let Some(map) = shared.map.clone() else { return };
        ui.separator();
        self.compare_controls(ui, shared, &map);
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
        ui.separator();
        self.lights_controls(ui, shared, &map);
    }

    fn view(&mut self, ui: &mut egui::Ui, shared: &mut Shared) {
        let Some(map) = shared.map.clone() else {
            ui.centered_and_justified(|ui| ui.label("loading…"));
            return;
        };
        let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        let rect = response.rect;
        painter.rect_filled(rect, 0.0, Color32::from_gray(24));
        let (shown, b_split, making) = self.sources(shared, &map);
        let (view, compared) = self.compare_view(&map);
        // The split line takes drags near it before the image does (it is on top).
        let split_x = rect.left() + self.settings.split.clamp(0.0, 1.0) * rect.width();
        if b_split.is_some() {
            let handle = Rect::from_x_y_ranges(split_x - 6.0..=split_x + 6.0, rect.y_range());
            let r = ui.interact(handle, egui::Id::unique("viewer split line"), Sense::drag());
            if r.hovered() || r.dragged() {
                ui.ctx().set_cursor_icon(egui::CursorIcon::ResizeHorizontal);
            }
            if r.dragged() {
                if let Some(p) = r.interact_pointer_pos() {
                    let split = ((p.x - rect.left()) / rect.width().max(1.0)).clamp(0.0, 1.0);
                    shared.push(Command::SetCompareSplit(split));
                }
            }
        }
        let right_of_split = Rect::from_min_max(egui::pos2(split_x, rect.top()), rect.max);
        // The pointer over the view, the split line's handle included (it is a widget of its own).
        let pointer =
            ui.input(|i| i.pointer.hover_pos()).filter(|p| rect.contains(*p) && ui.rect_contains_pointer(rect));
        let proj = self.settings.projection;
        // What the probe and the texel labels read in direction d: A, B, or their difference.
        let b_at = |d: glam::Vec3| compared.as_ref().map(|c| display::probe(&c.image, c.layout, d).rgb);
        let probe_at = |d: glam::Vec3| {
            let mut p = display::probe(&map.image, map.layout, d);
            p.b_rgb = b_at(d);
            p
        };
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
            let look_around = self.settings.look_around;
            if let Some((tex, _)) = self.layers[0].texture(
                shared,
                ui.ctx(),
                "display",
                &shown,
                Framing { proj, look_around, persp_size: (w, h) },
            ) {
                painter.image(tex.id(), rect, FULL_UV, Color32::WHITE);
            }
            if let Some(b) = &b_split {
                if let Some((tex, _)) = self.layers[1].texture(
                    shared,
                    ui.ctx(),
                    "display B",
                    b,
                    Framing { proj, look_around, persp_size: (w, h) },
                ) {
                    painter.with_clip_rect(right_of_split).image(tex.id(), rect, FULL_UV, Color32::WHITE);
                }
                split_line(&painter, rect, split_x);
            }
            let to_screen = |p: glam::Vec2| {
                egui::pos2(
                    rect.left() + (p.x + 1.0) * 0.5 * rect.width(),
                    rect.top() + (1.0 - p.y) * 0.5 * rect.height(),
                )
            };
            let marks = self.light_marks(&map, to_screen, proj, rect.width() / rect.height().max(1.0));
            draw_light_marks(&painter.with_clip_rect(rect), &marks);
            legend(&painter, rect, &shared.look, shown.ramp);
            compare_badge(ui, rect, view, compared.is_some(), making);
            let probe = pointer.map(|p| {
                let sx = 2.0 * (p.x - rect.left()) / rect.width() - 1.0;
                let sy = 1.0 - 2.0 * (p.y - rect.top()) / rect.height();
                probe_at(look_around.dir(sx, sy, rect.width() / rect.height()))
            });
            shared.set_probe(probe);
            return;
        }
        let pz = pan_zoom_input(self.pan_zoom, &response, rect);
        if pz != self.pan_zoom {
            shared.push(Command::SetPanZoom(pz));
        }
        let look_around = self.settings.look_around;
        let Some((tex, _)) = self.layers[0].texture(
            shared,
            ui.ctx(),
            "display",
            &shown,
            Framing { proj, look_around, persp_size: (0, 0) },
        ) else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "preparing the display…",
                egui::FontId::proportional(16.0),
                Color32::LIGHT_GRAY,
            );
            return;
        };
        // Every image is laid over A's grid in this projection (FLIP's smaller grid stretched).
        let (w, h) = display::flat_size(map.display.image.width(), map.display.image.height(), proj);
        let size = Vec2::new(w as f32, h as f32);
        let img_rect = widgets::image_rect(rect, size, self.pan_zoom.zoom, self.pan_zoom.pan);
        painter.with_clip_rect(rect).image(tex.id(), img_rect, FULL_UV, Color32::WHITE);
        if let Some(b) = &b_split {
            if let Some((tex, _)) = self.layers[1].texture(
                shared,
                ui.ctx(),
                "display B",
                b,
                Framing { proj, look_around, persp_size: (0, 0) },
            ) {
                painter.with_clip_rect(right_of_split.intersect(rect)).image(
                    tex.id(),
                    img_rect,
                    FULL_UV,
                    Color32::WHITE,
                );
            }
            split_line(&painter, rect, split_x);
        }
        let to_screen = |uv: glam::Vec2| img_rect.min + Vec2::new(uv.x * img_rect.width(), uv.y * img_rect.height());
        let marks = self.light_marks(&map, to_screen, proj, 1.0);
        draw_light_marks(&painter.with_clip_rect(rect), &marks);
        legend(&painter, rect, &shared.look, shown.ramp);
        compare_badge(ui, rect, view, compared.is_some(), making);
        let points_per_texel = img_rect.width() / size.x.max(1.0);
        if let Some(layout) = proj.layout().filter(|_| points_per_texel >= PIXEL_VALUES_MIN_POINTS && making.is_none())
        {
            let painter = painter.with_clip_rect(rect);
            for (tx, ty, centre) in visible_texels(rect, img_rect, size) {
                let uv = glam::Vec2::new((tx as f32 + 0.5) / size.x, (ty as f32 + 0.5) / size.y);
                let Some(d) = layout.uv_to_dir(uv) else { continue };
                let p = probe_at(d);
                let b_side = view == CompareView::B || (view == CompareView::Split && centre.x >= split_x);
                let (values, ink) = match (view, p.b_rgb) {
                    (CompareView::Difference, Some(b)) => {
                        let diff = [(b[0] - p.rgb[0]).abs(), (b[1] - p.rgb[1]).abs(), (b[2] - p.rgb[2]).abs()];
                        (diff, shared.look.tonemap.apply(diff, shared.look.ev, shared.look.offset))
                    }
                    (CompareView::Relative | CompareView::Flip, Some(_)) => (p.rgb, [0.0; 3]),
                    (_, Some(b)) if b_side => (b, shared.look.tonemap.apply(b, shared.look.ev, shared.look.offset)),
                    _ => (p.rgb, shared.look.tonemap.apply(p.rgb, shared.look.ev, shared.look.offset)),
                };
                if matches!(view, CompareView::Relative | CompareView::Flip) && compared.is_some() {
                    // The error views print A and B side by side: the scale gives the error.
                    let b = p.b_rgb.unwrap_or([0.0; 3]);
                    let text =
                        format!("A {}\nB {}", fmt_value(crate::luminance(p.rgb)), fmt_value(crate::luminance(b)));
                    painter.text(
                        centre,
                        egui::Align2::CENTER_CENTER,
                        text,
                        egui::FontId::monospace(10.0),
                        Color32::WHITE,
                    );
                    continue;
                }
                // Dark text on bright texels, light on dark, as the look draws them.
                let ink = if crate::luminance(ink) > 0.45 { Color32::BLACK } else { Color32::WHITE };
                let text = format!("{}\n{}\n{}", fmt_value(values[0]), fmt_value(values[1]), fmt_value(values[2]));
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
        let probe = pointer.filter(|p| img_rect.contains(*p)).and_then(|p| {
            let uv =
                glam::Vec2::new((p.x - img_rect.left()) / img_rect.width(), (p.y - img_rect.top()) / img_rect.height());
            proj.layout().and_then(|l| l.uv_to_dir(uv)).map(probe_at)
        });
        shared.set_probe(probe);
    }

    fn poll(&mut self, _shown: bool, shared: &mut Shared) {
        match take_finished(&mut self.compare_job) {
            Some(Ok(c)) => {
                if !shared.stable_for_snapshots {
                    shared.toast(
                        format!("B: {} (relMSE {})", c.name, fmt_value(c.error.relmse as f32)),
                        Some(c.grid_note.clone()),
                        false,
                    );
                }
                self.compared = Some(Arc::new(c));
                self.flip = None;
                self.flip_job = None;
                self.layers[1].clear();
                if self.settings.compare_view == CompareView::A {
                    self.settings.compare_view = CompareView::Split;
                }
            }
            Some(Err(e)) => shared.job_ended("could not compare; the map and any B stay as they were", e),
            None => {}
        }
        match take_finished(&mut self.flip_job) {
            Some(Ok(f)) => self.flip = Some(Arc::new(f)),
            Some(Err(e)) => shared.job_ended("FLIP not computed", e),
            None => {}
        }
        let lights_done = self.lights_job.as_ref().and_then(|(id, job)| Some((*id, job.poll()?)));
        if lights_done.is_some() {
            self.lights_job = None;
        }
        match lights_done {
            Some((id, Ok(det))) => {
                let warnings = det.report.clipping_warnings();
                if !warnings.is_empty() && shared.map.as_ref().is_some_and(|m| m.id == id) {
                    shared.toast(warnings[0].clone(), (warnings.len() > 1).then(|| warnings[1..].join("; ")), false);
                }
                self.lights = Some((id, Arc::new(det)));
            }
            Some((_, Err(e))) => shared.job_ended("lights not found", e),
            None => {}
        }
        match take_finished(&mut self.export_lights_job) {
            Some(Ok((dir, files))) => {
                shared.toast(format!("exported the lights ({} files) to {}", files.len(), dir.display()), None, false);
                self.lights_exported = Some((dir, files));
            }
            Some(Err(e)) => shared.job_ended("exporting the lights failed; nothing else changed", e),
            None => {}
        }
    }

    fn busy(&self, _shown: bool) -> bool {
        self.compare_job.is_some()
            || self.flip_job.is_some()
            || self.lights_job.is_some()
            || self.export_lights_job.is_some()
    }

    fn map_loaded(&mut self, shared: &mut Shared) {
        self.pan_zoom = PanZoom::default();
        for l in &mut self.layers {
            l.projected = None;
        }
        if shared.map.is_some() {
            self.lights_exported = None;
            // The lights of the new map are found once the Viewer is shown (see `lights`).
            if let Some((_, old)) = self.lights_job.take() {
                shared.jobs.cancel(old.id());
            }
        }
        // A residual belongs to the map it was extracted from.
        if self.compared.as_ref().is_some_and(|c| c.source == CompareSource::Residual) {
            self.clear_compare();
        }
        // B stays: compared again with the new A.
        self.flip = None;
        self.flip_job = None;
        if let (Some(c), Some(a)) = (self.compared.clone(), shared.map.clone()) {
            let id = self.compare_id();
            self.compare_job = Some(shared.jobs.spawn(format!("comparing with {}", c.name), move |pr| {
                let mut out =
                    compare::compare_with(&a, c.image.clone(), c.layout, c.name.clone(), c.source.clone(), id, pr)?;
                out.load_seconds = c.load_seconds;
                Ok(out)
            }));
        }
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
