//! `envscope info FILE [--json]`.

use super::{load_input, CliResult, LayoutArg, LimitArgs};
use crate::io::Loaded;
use crate::stats::Statistics;
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// Image file (.exr, .hdr, .png, .jpg) or texture (.ktx2, .dds)
    pub file: PathBuf,
    /// Print one JSON object instead of text
    #[arg(long)]
    pub json: bool,
    /// Input layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run(args: &InfoArgs) -> CliResult {
    let t0 = std::time::Instant::now();
    let (loaded, layout) = load_input(&args.file, args.layout, &args.limits.limits())?;
    let load_seconds = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let stats = crate::stats::Statistics::of(&loaded.image, layout);
    let stats_seconds = t1.elapsed().as_secs_f64();
    let value = info_json(&args.file, &loaded, &stats, load_seconds, stats_seconds);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value).expect("json"));
    } else {
        print_text(&args.file, &loaded, &stats, load_seconds);
    }
    Ok(())
}

/// The `info --json` object. Keys `width, height, layout, channels, min, max, mean_luminance,
/// total_power, brightest {x, y, direction, value}, nan_texels, inf_texels, negative_texels, ldr`
/// are a contract; the rest are extras.
pub fn info_json(
    file: &std::path::Path,
    loaded: &Loaded,
    s: &Statistics,
    load_seconds: f64,
    stats_seconds: f64,
) -> serde_json::Value {
    let brightest = s
        .brightest
        .map(|b| json!({"x": b.x, "y": b.y, "direction": b.direction, "value": b.value, "luminance": b.luminance}));
    json!({
        "file": file.display().to_string(),
        "format": loaded.format,
        "width": s.width,
        "height": s.height,
        "layout": layout_name(loaded, s),
        "map_layout": s.layout,
        "texture": loaded.texture,
        "channels": loaded.channels,
        "layer": loaded.layer,
        "detail": loaded.detail,
        "min": s.min,
        "max": s.max,
        "mean_luminance": s.mean_luminance,
        "total_power": s.total_power,
        "brightest": brightest,
        "nan_texels": s.nan_texels,
        "inf_texels": s.inf_texels,
        "negative_texels": s.negative_texels,
        "ldr": loaded.ldr,
        "load_seconds": load_seconds,
        "stats_seconds": stats_seconds,
    })
}

/// `cube` for a cube texture (opened as its level 0's `cube-strip`), else the map's layout.
fn layout_name(l: &Loaded, s: &Statistics) -> String {
    match &l.texture {
        Some(t) if t.kind == "cube" => "cube".into(),
        _ => s.layout.to_string(),
    }
}

fn print_text(file: &std::path::Path, l: &Loaded, s: &Statistics, load_seconds: f64) {
    println!("file            {}", file.display());
    let detail = if l.texture.is_some() { "" } else { &l.detail };
    println!("format          {}{}{}", l.format.name(), if detail.is_empty() { "" } else { ", " }, detail);
    println!("size            {} x {} ({} texels)", s.width, s.height, s.width * s.height);
    println!("layout          {}", layout_name(l, s));
    if let Some(t) = &l.texture {
        println!(
            "texture         {} {}, {}, {} level{}, {}",
            t.container,
            t.kind,
            t.format,
            t.levels,
            if t.levels == 1 { "" } else { "s" },
            if t.kind == "cube" {
                format!("{} px faces (opened as a cube-strip of level 0)", t.width)
            } else {
                format!("{}x{}", t.width, t.height)
            }
        );
        for w in &t.warnings {
            println!("warning         read leniently: {w}");
        }
    }
    println!(
        "channels        {}{}",
        l.channels,
        l.layer.as_deref().map(|n| format!(" (layer \"{n}\")")).unwrap_or_default()
    );
    println!("ldr             {}", l.ldr);
    println!("luminance       min {:.6e}  max {:.6e}  mean {:.6e}", s.min, s.max, s.mean_luminance);
    println!("total power     {:.6e} (luminance x sr)", s.total_power);
    if let Some(b) = s.brightest {
        println!(
            "brightest       texel ({}, {}) dir ({:.4}, {:.4}, {:.4}) rgb ({:.4e}, {:.4e}, {:.4e})",
            b.x, b.y, b.direction[0], b.direction[1], b.direction[2], b.value[0], b.value[1], b.value[2]
        );
    }
    println!("nan texels      {}", s.nan_texels);
    println!("inf texels      {}", s.inf_texels);
    println!("negative texels {}", s.negative_texels);
    println!("load time       {:.3} s", load_seconds);
}
