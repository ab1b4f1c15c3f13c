//! `envscope bench ...`: figures measured against a baseline in the same process.

use super::{CliError, CliResult, LimitArgs};
use crate::error::WithPath;
use crate::io::{exr::ExrPrecision, SaveOptions};
use crate::mapping::{resample, Layout};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub target: BenchTarget,
}

#[derive(Debug, clap::Subcommand)]
pub enum BenchTarget {
    /// EXR load time through envscope against a bare `exr` crate read of the same file
    Io(IoBenchArgs),
}

#[derive(Debug, clap::Args)]
pub struct IoBenchArgs {
    /// EXR file to read (default: the embedded HDRI upsampled to --size, written as ZIP float
    /// EXR into a temporary folder)
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Size of the generated file, WxH
    #[arg(long, default_value = "8192x4096")]
    pub size: String,
    /// Timed repetitions of each reader (the median is reported)
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run(a: &BenchArgs) -> CliResult {
    match &a.target {
        BenchTarget::Io(io) => run_io(io),
    }
}

pub(crate) fn parse_size(s: &str) -> Result<(usize, usize), CliError> {
    let bad = || CliError::Usage(format!("bad size {s:?}, expected WxH like 8192x4096"));
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let w: usize = w.trim().parse().map_err(|_| bad())?;
    let h: usize = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn run_io(a: &IoBenchArgs) -> CliResult {
    let _tmp;
    let path = match &a.file {
        Some(p) => p.clone(),
        None => {
            let (w, h) = parse_size(&a.size)?;
            let dir = tempfile::Builder::new().prefix("envscope-bench").tempdir().map_err(|e| CliError::Usage(format!("cannot make a temporary folder: {e}")))?;
            let path = dir.path().join(format!("bench_{w}x{h}.exr"));
            let src = crate::io::load_default().image.sanitized().0;
            let t = Instant::now();
            let big = resample::resample(&src, Layout::Equirect, Layout::Equirect, w, h, Some(1)).with_path(&path)?;
            let opts = SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() };
            crate::io::save(&path, &big, &opts)?;
            eprintln!("made {} ({:.1} MB) in {:.2} s", path.display(), std::fs::metadata(&path).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0), t.elapsed().as_secs_f64());
            _tmp = dir;
            path
        }
    };
    let limits = a.limits.limits();
    let repeat = a.repeat.max(1);
    let mut bare = Vec::new();
    let mut ours = Vec::new();
    let mut dims = (0, 0);
    for _ in 0..repeat {
        let t = Instant::now();
        let img = exr::prelude::read_first_rgba_layer_from_file(
            &path,
            |res, _| (res.width(), vec![[0f32; 4]; res.width() * res.height()]),
            |(w, px), pos, (r, g, b, a): (f32, f32, f32, f32)| px[pos.y() * *w + pos.x()] = [r, g, b, a],
        )
        .map_err(|e| CliError::Usage(format!("{}: bare exr read failed: {e}", path.display())))?;
        bare.push(t.elapsed().as_secs_f64());
        drop(img);
        let t = Instant::now();
        let loaded = crate::io::load(&path, &limits)?;
        ours.push(t.elapsed().as_secs_f64());
        dims = (loaded.image.width(), loaded.image.height());
    }
    let (b, o) = (median(bare), median(ours));
    if a.json {
        println!(
            "{}",
            json!({"file": path.display().to_string(), "width": dims.0, "height": dims.1, "repeat": repeat,
                   "bare_exr_seconds": b, "envscope_seconds": o, "ratio": o / b})
        );
    } else {
        println!("file            {} ({}x{})", path.display(), dims.0, dims.1);
        println!("bare exr read   {:.3} s (median of {repeat})", b);
        println!("envscope load   {:.3} s (median of {repeat})", o);
        println!("ratio           {:.2}x the bare read", o / b);
    }
    Ok(())
}
