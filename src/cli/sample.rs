//! `envscope sample` and `envscope pdf`.

use super::{check_extension, check_outputs, load_input, CliError, CliResult, LayoutArg, LimitArgs};
use crate::error::WithPath;
use crate::io::{exr::ExrPrecision, SaveOptions};
use crate::mapping::{equirect, Layout};
use crate::progress::Progress;
use crate::sampling::{self, chi2, Backend, EnvSampler, LuminanceLookup, Strategy};
use serde_json::json;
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
    /// Number of samples, 1 to 2^31 (and what fits in memory)
    #[arg(long, default_value_t = 1 << 16, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_SAMPLES as u64))]
    pub n: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the samples as CSV (`x,y,z,pdf,u,v`: direction, pdf per steradian, equirect uv)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the chi-square goodness-of-fit test (51 x 101 cells in cos(theta) x phi)
    #[arg(long)]
    pub chi2: bool,
    /// Significance level of the chi-square test, in (0, 1)
    #[arg(long, default_value_t = 0.01, value_parser = significance, allow_hyphen_values = true)]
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

/// Most samples one `sample` run draws.
pub const MAX_SAMPLES: usize = 1 << 31;

/// A significance level: a finite number strictly between 0 and 1.
pub(crate) fn significance(s: &str) -> Result<f64, String> {
    let v = super::finite_f64(s)?;
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!("{s} is not in (0, 1)"))
    }
}

pub fn run_sample(a: &SampleArgs) -> CliResult {
    check_outputs(&[&a.file], &a.out.iter().map(|p| p.as_path()).collect::<Vec<_>>())?;
    if let Some(out) = &a.out {
        check_extension(out, &["csv"], "the sample list")?;
    }
    // 16 bytes a drawn sample, about 80 more a CSV line.
    let bytes = a.n as u64 * if a.out.is_some() { 96 } else { 16 };
    crate::alloc::check_budget(format!("--n {}", a.n), bytes).with_path(&a.file)?;
    let bar = super::Bar::new();
    if a.json {
        bar.0.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.update(0.0, "loading");
    let (loaded, layout) = load_input(&a.file, a.layout, &a.limits.limits())?;
    bar.update(0.1, "building the sampler");
    let sampler = EnvSampler::build(&loaded.image, layout, a.strategy.into(), a.backend.into());
    bar.update(0.3, &format!("drawing {} samples", a.n));
    let t = std::time::Instant::now();
    let samples = sampling::draw(&sampler, a.n, a.seed);
    let sample_seconds = t.elapsed().as_secs_f64();
    if let Some(out) = &a.out {
        bar.update(0.6, "writing the CSV");
        write_csv(out, &samples)?;
    }
    bar.update(0.8, if a.chi2 { "chi-square" } else { "estimating the power" });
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
        bar.0.finish_and_clear();
        let verdict = match (r.has_verdict, r.pass) {
            (false, _) => "NO VERDICT",
            (true, true) => "PASS",
            (true, false) => "FAIL",
        };
        if a.json {
            println!(
                "{}",
                json!({"strategy": report.requested, "used": report.used, "n": a.n, "chi2": r.statistic, "dof": r.dof,
                       "p_value": r.has_verdict.then_some(r.p_value), "pass": r.pass, "verdict": verdict,
                       "alpha": a.alpha, "pooled_cells": r.pooled_cells, "reason": r.reason,
                       "fallback": report.fallback})
            );
        } else {
            println!(
                "chi2 {}: statistic {:.2}, dof {}, p-value {} -> {verdict}{}",
                report.used,
                r.statistic,
                r.dof,
                if r.has_verdict { format!("{:.4}", r.p_value) } else { "-".into() },
                r.reason.as_deref().map(|s| format!(" ({s})")).unwrap_or_default()
            );
        }
        if !r.has_verdict {
            return Err(CliError::Usage(format!(
                "{}: the chi-square test has no verdict: {}",
                a.file.display(),
                r.reason.unwrap_or_default()
            )));
        }
        if !r.pass {
            return Err(CliError::Usage(format!("{}: chi-square test failed for {}", a.file.display(), report.used)));
        }
        return Ok(());
    }
    let reference = crate::stats::Statistics::of(&loaded.image, layout).total_power;
    let est =
        sampling::estimate_power(&sampler, &LuminanceLookup::new(&loaded.image, layout), a.n, a.seed, Some(reference));
    bar.0.finish_and_clear();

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
    use std::fmt::Write;
    let mut text = String::with_capacity(64 * samples.len() + 16);
    text.push_str("x,y,z,pdf,u,v\n");
    for s in samples {
        let d = s.direction;
        let uv = equirect::dir_to_uv(d);
        let _ = writeln!(text, "{},{},{},{},{},{}", d.x, d.y, d.z, s.pdf, uv.x, uv.y);
    }
    Ok(crate::io::write_atomic(path, text.as_bytes())?)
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
    /// Equirect width of the output grid, 1 to 32768 (default: the input's width for equirect
    /// input, else twice the input height)
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=super::MAX_OUTPUT_EDGE as u64))]
    pub width: Option<usize>,
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run_pdf(a: &PdfArgs) -> CliResult {
    check_outputs(&[&a.file], &[&a.out])?;
    check_extension(&a.out, &["exr", "hdr", "png"], "the pdf")?;
    let bar = super::Bar::new();
    bar.update(0.0, "loading");
    let (loaded, layout) = load_input(&a.file, a.layout, &a.limits.limits())?;
    bar.update(0.2, "building the sampler");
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
    crate::alloc::check_budget(format!("a {w}x{h} pdf"), (w as u64 * h as u64).saturating_mul(12 + 16))
        .with_path(&a.out)?;
    bar.update(0.5, &format!("evaluating the pdf on {w}x{h}"));
    let pdf = sampler.pdf_equirect_grid(w, h);
    let img = crate::HdrImage::from_fn(w, h, |x, y| [pdf[y * w + x]; 3]);
    let opts = SaveOptions {
        exr_precision: ExrPrecision::Float,
        exr_attributes: vec![
            ("envscope:quantity".into(), "pdf per steradian at equirect texel centres".into()),
            ("envscope:strategy".into(), sampler.report().used.name().into()),
        ],
        ..Default::default()
    };
    bar.update(0.9, "writing");
    crate::io::save(&a.out, &img, &opts)?;
    bar.0.finish_and_clear();
    println!("wrote {} ({}x{}, strategy {})", a.out.display(), w, h, sampler.report().used);
    Ok(())
}
