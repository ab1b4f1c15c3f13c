//! Log-log line plots and a signed heatmap with its legend, as PNG (plotters on an in-memory bitmap, text from egui's bundled
//! Ubuntu Light font through ab_glyph, so no system font or font library is needed).

use plotters::prelude::*;
use std::sync::Once;

/// Why a plot was not drawn.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("plot: {0}")]
pub struct PlotError(pub String);

fn err(e: impl std::fmt::Display) -> PlotError {
    PlotError(e.to_string())
}

/// One line of a plot.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The bytes are a valid TrueType font shipped with egui; failure would be a build defect.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// Colours for successive series (Tableau 10).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Draw `series` on log-log axes into a `width x height` PNG. Points with non-positive or
/// non-finite coordinates are left out (they have no place on a log axis).
pub fn loglog_png(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    width: u32,
    height: u32,
) -> Result<Vec<u8>, PlotError> {
    register_font();
    let clean: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points.iter().copied().filter(|&(x, y)| x > 0.0 && y > 0.0 && x.is_finite() && y.is_finite()).collect()
        })
        .collect();
    let all: Vec<(f64, f64)> = clean.iter().flatten().copied().collect();
    if all.is_empty() {
        return Err(err("nothing to plot: no point has positive, finite coordinates"));
    }
    let range = |f: fn(&(f64, f64)) -> f64| {
        let lo = all.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = all.iter().map(f).fold(0.0, f64::max);
        let (lo, hi) = if hi > lo * 1.0001 { (lo, hi) } else { (lo / 2.0, hi * 2.0) };
        (lo / 1.25)..(hi * 1.25)
    };
    let (xr, yr) = (range(|p| p.0), range(|p| p.1));
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.log_scale(), yr.log_scale())
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&|v| format!("{v:.3}"))
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        for (i, (s, pts)) in series.iter().zip(&clean).enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
                .map_err(err)?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled()))).map_err(err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    let img = image::RgbImage::from_raw(width, height, buf).ok_or_else(|| err("plot buffer size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).map_err(err)?;
    Ok(png)
}

/// A `cols x rows` grid of signed values (row-major, row 0 at the top) to plot as a heatmap in
/// the diverging colour map over `[-range, range]`.
pub struct SignedHeatmap<'a> {
    pub title: &'a str,
    pub values: &'a [f64],
    pub cols: usize,
    pub rows: usize,
    pub range: f64,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// What the first and last column (row) edges stand for.
    pub x_span: (f64, f64),
    pub y_span: (f64, f64),
    /// A line under the plot saying what the colours mean.
    pub legend: &'a str,
}

/// The heatmap as a PNG, with axis labels, a colour bar and a caption.
pub fn signed_heatmap_png(h: &SignedHeatmap) -> Result<Vec<u8>, PlotError> {
    let SignedHeatmap { title, values, cols, rows, range, x_label, y_label, x_span, y_span, legend } = *h;
    register_font();
    if values.len() != cols * rows || cols == 0 || rows == 0 {
        return Err(err(format!("{} values for a {cols} x {rows} grid", values.len())));
    }
    let range = if range > 0.0 && range.is_finite() { range } else { 1.0 };
    let (width, height) = (1000u32, 620u32);
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (main, bar) = root.split_horizontally(width - 130);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .margin_bottom(34)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(x_span.0..x_span.1, y_span.0..y_span.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        let (dx, dy) = ((x_span.1 - x_span.0) / cols as f64, (y_span.1 - y_span.0) / rows as f64);
        chart
            .draw_series((0..rows * cols).map(|i| {
                let (r, c) = (i / cols, i % cols);
                let colour = crate::tonemap::to_u8(crate::tonemap::diverging((values[i] / range) as f32));
                let (x0, y1) = (x_span.0 + c as f64 * dx, y_span.1 - r as f64 * dy);
                Rectangle::new([(x0, y1 - dy), (x0 + dx, y1)], RGBColor(colour[0], colour[1], colour[2]).filled())
            }))
            .map_err(err)?;
        let mut key = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(90)
            .margin_right(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, -range..range)
            .map_err(err)?;
        key.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&|v| format!("{v:+.1}"))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        let steps = 100;
        key.draw_series((0..steps).map(|i| {
            let lo = -range + 2.0 * range * i as f64 / steps as f64;
            let hi = lo + 2.0 * range / steps as f64;
            let colour = crate::tonemap::to_u8(crate::tonemap::diverging(((lo + hi) / 2.0 / range) as f32));
            Rectangle::new([(0.0, lo), (1.0, hi)], RGBColor(colour[0], colour[1], colour[2]).filled())
        }))
        .map_err(err)?;
        root.draw_text(legend, &("sans-serif", 15).into_font().color(&BLACK), (70, height as i32 - 24)).map_err(err)?;
        root.present().map_err(err)?;
    }
    let img = image::RgbImage::from_raw(width, height, buf).ok_or_else(|| err("plot buffer size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).map_err(err)?;
    Ok(png)
}
