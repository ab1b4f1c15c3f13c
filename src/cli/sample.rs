//! `envscope sample` and `envscope pdf`.

use super::{load_input, CliError, CliResult, LayoutArg, LimitArgs};
use crate::error::{Error, WithPath};
use crate::io::{exr::ExrPrecision, SaveOptions};
use crate::mapping::{equirect, Layout};
use crate::sampling::{self, chi2, Backend, EnvSampler, LuminanceLookup, Strategy};
use glam::Vec2;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;

/// Strategy names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyArg {
    Env,
    EnvClassic,
    EnvCompensated,
    Uniform,
}

impl From<StrategyArg> for Strategy {
    fn from(s: StrategyArg) -> Strategy {
        match s {
            StrategyArg::Env => Strategy::Env,
            StrategyArg::EnvClassic => Strategy::EnvClassic,
            StrategyArg::EnvCompensated => Strategy::EnvCompensated,
            StrategyArg::Uniform => Strategy::Uniform,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    Cdf,
    Alias,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Backend {
        match b {
            BackendArg::Cdf => Backend::Cdf,
            BackendArg::Alias => Backend::Alias,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct SampleArgs {
    /// Environment map
    pub file: PathBuf,
    #[arg(long, value_enum, default_value = "env")]
    pub strategy: StrategyArg,
    /// Number of samples
    #[arg(long, default_value_t = 1 << 16)]
    pub n: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the samples as CSV (`x,y,z,pdf,u,v`: direction, pdf per steradian, equirect uv)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the chi-square goodness-of-fit test (51 x 101 cells in cos(theta) x phi)
    #[arg(long)]
    pub chi2: bool,
    /// Significance level of the chi-square test
    #[arg(long, default_value_t = 0.01)]
    pub alpha: f64,
    #[arg(long)]
    pub json: bool,
    #[arg(long, value_enum, default_value = "cdf")]
    pub backend: BackendArg,
    /// Input layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run_sample(a: &SampleArgs) -> CliResult {
    if a.n == 0 {
        return Err(CliError::Usage("--n must be at least 1".into()));
    }
    let (loaded, layout) = load_input(&a.file, a.layout, &a.limits.limits())?;
    let sampler = EnvSampler::build(&loaded.image, layout, a.strategy.into(), a.backend.into());
    let t = std::time::Instant::now();
    let samples = sampling::draw(&sampler, a.n, a.seed);
    let sample_seconds = t.elapsed().as_secs_f64();
    if let Some(out) = &a.out {
        write_csv(out, &samples)?;
    }
    let report = sampler.report();
    if let Some(why) = &report.fallback {
        eprintln!("note: {}: {why}", a.file.display());
    }
    if a.chi2 {
        let grid = chi2::Grid::default();
        let dirs: Vec<_> = samples.iter().map(|s| s.direction).collect();
        let observed = chi2::histogram(&grid, &dirs);
        let expected = sampler.expected_cells(&grid, 8);
        let r = chi2::test(&observed, &expected, a.alpha, 1);
        if a.json {
            println!(
                "{}",
                json!({"strategy": report.requested, "used": report.used, "n": a.n, "chi2": r.statistic, "dof": r.dof,
                       "p_value": r.p_value, "pass": r.pass, "alpha": a.alpha, "pooled_cells": r.pooled_cells,
                       "reason": r.reason, "fallback": report.fallback})
            );
        } else {
            println!(
                "chi2 {}: statistic {:.2}, dof {}, p-value {:.4} -> {}{}",
                report.used,
                r.statistic,
                r.dof,
                r.p_value,
                if r.pass { "PASS" } else { "FAIL" },
                r.reason.as_deref().map(|s| format!(" ({s})")).unwrap_or_default()
            );
        }
        if !r.pass {
            return Err(CliError::Usage(format!("{}: chi-square test failed for {}", a.file.display(), report.used)));
        }
        return Ok(());
    }
    let reference = crate::stats::Statistics::of(&loaded.image, layout).total_power;
    let est =
        sampling::estimate_power(&sampler, &LuminanceLookup::new(&loaded.image, layout), a.n, a.seed, Some(reference));
    if a.json {
        println!(
            "{}",
            json!({
                "build": report,
                "sample_seconds": sample_seconds,
                "samples_per_second": a.n as f64 / sample_seconds,
                "power": est,
            })
        );
    } else {
        println!("strategy        {} (requested {}), backend {:?}", report.used, report.requested, report.backend);
        println!("build           {:.4} s, {} MB of tables", report.seconds, report.table_bytes / 1_000_000);
        println!("samples         {} in {:.4} s ({:.2} M/s)", a.n, sample_seconds, a.n as f64 / sample_seconds / 1e6);
        println!(
            "power estimate  {:.6e} +- {:.2e} (exact {:.6e}, error {:+.3e}, {:.4} s)",
            est.mean,
            est.std_error,
            reference,
            est.relative_error.unwrap_or(0.0),
            est.seconds
        );
    }
    Ok(())
}

fn write_csv(path: &std::path::Path, samples: &[sampling::EnvSample]) -> CliResult {
    let file = std::fs::File::create(path).with_path(path)?;
    let mut w = std::io::BufWriter::new(file);
    let io = |e: std::io::Error| CliError::File(Error::new(path, e));
    writeln!(w, "x,y,z,pdf,u,v").map_err(io)?;
    for s in samples {
        let d = s.direction;
        let uv = equirect::dir_to_uv(d);
        writeln!(w, "{},{},{},{},{},{}", d.x, d.y, d.z, s.pdf, uv.x, uv.y).map_err(io)?;
    }
    w.flush().map_err(io)
}

#[derive(Debug, clap::Args)]
pub struct PdfArgs {
    /// Environment map
    pub file: PathBuf,
    #[arg(long, value_enum, default_value = "env")]
    pub strategy: StrategyArg,
    /// Output EXR: pdf per steradian at each texel centre of an equirect grid (grey RGB)
    #[arg(long)]
    pub out: PathBuf,
    /// Equirect width of the output grid (default: the input's width for equirect input,
    /// else twice the input height)
    #[arg(long)]
    pub width: Option<usize>,
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run_pdf(a: &PdfArgs) -> CliResult {
    let (loaded, layout) = load_input(&a.file, a.layout, &a.limits.limits())?;
    let sampler = EnvSampler::build(&loaded.image, layout, a.strategy.into(), Backend::Cdf);
    if let Some(why) = &sampler.report().fallback {
        eprintln!("note: {}: {why}", a.file.display());
    }
    let w = a
        .width
        .unwrap_or(if layout == Layout::Equirect { loaded.image.width() } else { 2 * loaded.image.height() })
        .max(1);
    let (w, h) =
        if layout == Layout::Equirect && a.width.is_none() { (w, loaded.image.height()) } else { (w, (w / 2).max(1)) };
    let img = crate::HdrImage::from_fn(w, h, |x, y| {
        let d = equirect::uv_to_dir(Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32));
        [sampler.pdf(d); 3]
    });
    let opts = SaveOptions {
        exr_precision: ExrPrecision::Float,
        exr_attributes: vec![
            ("envscope:quantity".into(), "pdf per steradian at equirect texel centres".into()),
            ("envscope:strategy".into(), sampler.report().used.name().into()),
        ],
        ..Default::default()
    };
    crate::io::save(&a.out, &img, &opts)?;
    println!("wrote {} ({}x{}, strategy {})", a.out.display(), w, h, sampler.report().used);
    Ok(())
}
