//! `envscope check-samples MAP SAMPLES`: another renderer's samples against the map, with the
//! diagnosis of [`crate::sampling::check`].

use super::sample::StrategyArg;
use super::{check_extension, check_outputs, load_input, CliResult, LayoutArg, LimitArgs};
use crate::error::WithPath;
use crate::sampling::check::{check, displayed_residual, read_csv, residual_range, CheckOptions, CheckReport, Frame};
use crate::sampling::chi2::Grid;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FrameArg {
    /// The map's convention: right-handed, +Y up
    YUp,
    /// Right-handed, +Z up (x right, y forward), read as (x, z, -y)
    ZUp,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Environment map the samples were drawn from
    pub map: PathBuf,
    /// Sample CSV with a header: x,y,z (or u,v equirect uv), optional pdf per steradian
    pub samples: PathBuf,
    /// The strategy the samples should follow
    #[arg(long, value_enum, default_value = "env")]
    pub expect: StrategyArg,
    /// How the sample directions are oriented
    #[arg(long, value_enum, default_value = "y-up")]
    pub frame: FrameArg,
    /// Chi-square grid THETAxPHI (cos(theta) bins x phi bins, 3 to 512 each; default 51x101, fewer
    /// with few samples)
    #[arg(long, value_parser = parse_grid)]
    pub grid: Option<Grid>,
    /// Significance of each test, in (0, 1)
    #[arg(long, default_value_t = 0.01, value_parser = super::sample::significance)]
    pub alpha: f64,
    /// Write the residual (observed - expected) / sqrt(expected) per grid cell: .exr (R
    /// residual, G observed, B expected) or .png (diverging colours with a legend)
    #[arg(long)]
    pub residual: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Map layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

fn parse_grid(s: &str) -> Result<Grid, String> {
    let (t, p) = s.split_once('x').ok_or_else(|| format!("{s:?}: expected THETAxPHI like 51x101"))?;
    let n = |v: &str| -> Result<usize, String> {
        let n: usize = v.trim().parse().map_err(|_| format!("{v:?} is not a count"))?;
        if (3..=512).contains(&n) {
            Ok(n)
        } else {
            Err(format!("{n} is not in 3..=512"))
        }
    };
    Ok(Grid { cos_theta_bins: n(t)?, phi_bins: n(p)? })
}

/// The residual image: `phi_bins x cos_theta_bins`, row 0 at cos(theta) = +1 (up).
fn write_residual(path: &Path, r: &CheckReport) -> CliResult {
    let g = r.grid;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    if ext == "exr" {
        let img = crate::HdrImage::from_fn(g.phi_bins, g.cos_theta_bins, |x, y| {
            let i = y * g.phi_bins + x;
            [r.residual[i] as f32, r.observed[i] as f32, r.expected[i] as f32]
        });
        let attributes = vec![
            (
                "envscope:quantity".into(),
                "R: (observed - expected) / sqrt(max(expected, 0.5)); G: observed; B: expected".into(),
            ),
            ("envscope:grid".into(), "columns: phi from -pi to pi; rows: cos(theta) from +1 (top) to -1".into()),
        ];
        let opts = crate::io::SaveOptions {
            exr_precision: crate::io::exr::ExrPrecision::Float,
            exr_attributes: attributes,
            ..Default::default()
        };
        crate::io::save(path, &img, &opts)?;
        return Ok(());
    }
    let shown = displayed_residual(&r.observed, &r.expected);
    let png = crate::plot::signed_heatmap_png(&crate::plot::SignedHeatmap {
        title: &format!("residual of {} samples against {}", r.n, r.expect),
        values: &shown,
        cols: g.phi_bins,
        rows: g.cos_theta_bins,
        range: residual_range(&shown),
        x_label: "phi (rad)",
        y_label: "cos(theta)",
        x_span: (-std::f64::consts::PI, std::f64::consts::PI),
        y_span: (-1.0, 1.0),
        legend: "(observed - expected) / sqrt(expected): red over-, blue under-sampled; cells expecting < 5 within 5 samples: 0",
    })
    .map_err(|e| crate::error::Error::new(path, crate::ErrorKind::Invalid(e.to_string())))?;
    crate::io::write_atomic(path, &png)?;
    Ok(())
}

pub fn run(a: &CheckArgs) -> CliResult {
    if let Some(out) = &a.residual {
        check_outputs(&[&a.map, &a.samples], &[out])?;
        check_extension(out, &["exr", "png"], "the residual image")?;
    }
    let frame = match a.frame {
        FrameArg::YUp => Frame::YUp,
        FrameArg::ZUp => Frame::ZUp,
    };
    let (loaded, layout) = load_input(&a.map, a.layout, &a.limits.limits())?;
    let samples = read_csv(&a.samples, frame)?;
    if samples.dirs.is_empty() {
        return Err(crate::error::Error::new(
            &a.samples,
            crate::ErrorKind::Invalid(format!("none of its {} rows holds a usable direction", samples.rows)),
        )
        .into());
    }
    let opts = CheckOptions { expect: a.expect.into(), grid: a.grid, alpha: a.alpha };
    let bar = super::Bar::new();
    if a.json {
        bar.0.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let r = check(&loaded.image, layout, &samples, &opts, &bar).with_path(&a.samples)?;
    bar.0.finish_and_clear();
    if let Some(out) = &a.residual {
        write_residual(out, &r)?;
    }
    if a.json {
        let v = json!({
            "n": r.n,
            "rejected_rows": r.rejected_rows,
            "expect": r.expect,
            "grid": r.grid,
            "chi2": r.chi2.statistic,
            "dof": r.chi2.dof,
            "p_value": r.chi2.has_verdict.then_some(r.chi2.p_value),
            "pass": r.chi2.pass,
            "pdf_median_rel_error": r.pdf_median_rel_error(),
            "pdf_max_rel_error": r.pdf_max_rel_error(),
            "pdf_off_fraction": r.pdf.as_ref().map(|p| p.off_fraction),
            "pdf_log_ratio_histogram": r.pdf.as_ref().map(|p| &p.log_ratio_histogram),
            "pdf_after_undo": r.pdf_after_undo,
            "diagnosis": r.diagnosis,
            "best_match": r.best_match,
            "residual": a.residual.as_ref().map(|p| p.display().to_string()),
            "seconds": r.seconds,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!(
        "{}: {} samples ({} rows rejected) against {} on {}",
        a.samples.display(),
        r.n,
        r.rejected_rows,
        r.expect,
        a.map.display()
    );
    let verdict = match (r.chi2.has_verdict, r.chi2.pass) {
        (false, _) => "NO VERDICT",
        (true, true) => "PASS",
        (true, false) => "FAIL",
    };
    println!(
        "chi-square on {} x {}: statistic {:.1}, dof {}, p {} -> {verdict}",
        r.grid.cos_theta_bins,
        r.grid.phi_bins,
        r.chi2.statistic,
        r.chi2.dof,
        if r.chi2.has_verdict { format!("{:.4}", r.chi2.p_value) } else { "-".into() }
    );
    if let Some(p) = &r.pdf {
        println!(
            "pdf column: median relative error {:.2e}, worst {:.2e}, {:.2}% off by more than 1e-3",
            p.median_rel_error,
            p.max_rel_error,
            100.0 * p.off_fraction
        );
    }
    println!("diagnosis (p-value of the samples under each hypothesis):");
    for h in &r.diagnosis {
        let p = h.p_value.map_or("   -  ".to_string(), |p| format!("{p:.4}"));
        println!("  {:<18} {p}  {:<4}  {}", h.hypothesis, if h.pass { "fits" } else { "" }, h.detail);
    }
    println!("best match: {}", r.best_match);
    if let Some(u) = &r.pdf_after_undo {
        println!(
            "pdf column with {} undone: median relative error {:.2e}, {:.2}% off by more than 1e-3",
            u.hypothesis,
            u.median_rel_error,
            100.0 * u.off_fraction
        );
    }
    Ok(())
}
