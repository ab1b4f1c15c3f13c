//! `envscope lights MAP [--json] [--extract DIR] [--layout ...]`: the lights of a map (sun,
//! softboxes), their strength, colour and clipping, and their extraction as sun lights plus
//! a residual map.

use super::{check_outputs, load_input, CliResult, LayoutArg, LimitArgs};
use crate::lights::{self, light_name, LightReport, EXTRACT_FILES};
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct LightsArgs {
    /// Map (.exr, .hdr, ...)
    pub file: PathBuf,
    /// Print one JSON object instead of text
    #[arg(long)]
    pub json: bool,
    /// Write residual.exr (the map without its lights), lights.json and
    /// khr_lights_punctual.json (a glTF fragment) into this folder
    #[arg(long, value_name = "DIR")]
    pub extract: Option<PathBuf>,
    /// Input layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run(a: &LightsArgs) -> CliResult {
    let outputs: Vec<PathBuf> =
        a.extract.iter().flat_map(|dir| EXTRACT_FILES.iter().map(move |f| dir.join(f))).collect();
    if !outputs.is_empty() {
        check_outputs(&[&a.file], &super::paths(&outputs))?;
    }
    let t0 = std::time::Instant::now();
    let (loaded, layout) = load_input(&a.file, a.layout, &a.limits.limits())?;
    let load_seconds = t0.elapsed().as_secs_f64();
    let detection = lights::detect(&loaded.image, layout);
    let report = &detection.report;
    let mut value = lights::report_json(report);
    value["file"] = json!(a.file.display().to_string());
    value["load_seconds"] = json!(load_seconds);
    if let Some(dir) = &a.extract {
        let t1 = std::time::Instant::now();
        lights::write_extraction(dir, &loaded.image, &detection, &a.file.display().to_string())?;
        value["extracted"] = json!({
            "dir": dir.display().to_string(),
            "files": EXTRACT_FILES,
            "seconds": t1.elapsed().as_secs_f64(),
        });
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&value).expect("json"));
    } else {
        print_text(a, report, load_seconds);
    }
    Ok(())
}

fn print_text(a: &LightsArgs, r: &LightReport, load_seconds: f64) {
    println!("file            {}", a.file.display());
    println!("size            {} x {} ({})", r.width, r.height, r.layout);
    println!("total power     {:.6e} (luminance x sr)", r.total_power);
    println!("dynamic range   {:.1} EV", r.dynamic_range_ev);
    println!(
        "rule            texels over {:.4e} ({}x the median {:.4e}), compact (<= {} sr), >= {}x their ring, >= {}% of the power",
        r.threshold,
        r.rule.threshold_ratio,
        r.median_luminance,
        r.rule.max_solid_angle_sr,
        r.rule.min_contrast,
        100.0 * r.rule.min_power_share
    );
    if r.lights.is_empty() {
        println!("lights          none: no compact region stands out (an overcast or evenly lit map)");
    }
    for (i, l) in r.lights.iter().enumerate() {
        println!(
            "{:<15} elevation {:.2} deg, azimuth {:.2} deg, {:.3} deg across ({:.3e} sr, {} texels)",
            light_name(i, l),
            l.elevation_deg,
            l.azimuth_deg,
            l.angular_diameter_deg,
            l.solid_angle_sr,
            l.texels
        );
        println!(
            "                power {:.4e} ({:.1}% of the map, {:.1}% of the irradiance facing it), peak {:.4e}, background {:.4e}",
            l.power,
            100.0 * l.power_share,
            100.0 * l.irradiance_share,
            l.peak_luminance,
            l.background_luminance
        );
        println!(
            "                colour ({:.3}, {:.3}, {:.3}){}{}",
            l.color[0],
            l.color[1],
            l.color[2],
            l.cct_kelvin.map(|t| format!(", {t:.0} K")).unwrap_or_else(|| ", off the Planckian locus".into()),
            if l.clipped { ", CLIPPED" } else { "" }
        );
    }
    for w in r.clipping_warnings() {
        println!("warning         {w}");
    }
    for j in r.rejected.iter().take(3) {
        println!("not a light     {} texels: {}", j.texels, j.reason);
    }
    if let Some(dir) = &a.extract {
        println!(
            "extracted       {} (residual power {:.6e} + lights {:.6e} = {:.6e})",
            EXTRACT_FILES.iter().map(|f| dir.join(f).display().to_string()).collect::<Vec<_>>().join(", "),
            r.residual_power,
            r.total_power - r.residual_power,
            r.total_power
        );
    }
    println!("time            read {load_seconds:.3} s, lights {:.3} s", r.seconds);
}
