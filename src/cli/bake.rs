//! `envscope bake FILE... --out DIR`: split-sum products with a progress bar.

use super::{load_input, Bar, CliError, CliResult, LayoutArg, LimitArgs};
use crate::bake::plan::SceneNeeds;
use crate::bake::prefilter::{bake_mip, mip_error, PrefilterSource};
use crate::bake::run::{bake, export, BakeOptions};
use crate::bake::sh::Windowing;
use crate::brdf::ggx::Masking;
use crate::error::{Error, WithPath};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MaskingArg {
    Separable,
    HeightCorrelated,
    Karis,
}

impl From<MaskingArg> for Masking {
    fn from(m: MaskingArg) -> Masking {
        match m {
            MaskingArg::Separable => Masking::Separable,
            MaskingArg::HeightCorrelated => Masking::HeightCorrelated,
            MaskingArg::Karis => Masking::Karis,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct BakeArgs {
    /// Environment maps, or folders of them (.exr, .hdr); several bake into OUT/<stem>/
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output folder
    #[arg(long)]
    pub out: PathBuf,
    /// Scene JSON (or a JSON list of materials): bake only what it needs
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Specular cube face edge
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Specular mip count (default: full chain)
    #[arg(long)]
    pub mips: Option<usize>,
    /// Samples per strategy per texel for the sampled (glossy) mips
    #[arg(long, default_value_t = 64)]
    pub samples: u32,
    #[arg(long, default_value_t = 128)]
    pub lut_size: usize,
    #[arg(long, value_enum, default_value = "separable")]
    pub masking: MaskingArg,
    /// Comma-separated extra formats beside KTX2: exr, dds (ktx2 is always written)
    #[arg(long, default_value = "ktx2", value_delimiter = ',')]
    pub format: Vec<String>,
    /// Write 32-bit float KTX2 instead of 16-bit
    #[arg(long)]
    pub float32: bool,
    /// SH deringing: auto (smallest window that keeps irradiance >= 0) or none
    #[arg(long, default_value = "auto")]
    pub sh_window: String,
    /// Also write report.csv: error vs samples per texel vs seconds for the sampled mips
    #[arg(long)]
    pub report: bool,
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

fn collect_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let mut files = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_path(p)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    matches!(
                        f.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref(),
                        Some("exr" | "hdr")
                    )
                })
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(CliError::Usage(format!("{}: no .exr or .hdr files in this folder", p.display())));
            }
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

pub fn run(a: &BakeArgs) -> CliResult {
    let mut opts = BakeOptions {
        size: a.size.max(1),
        mips: a.mips,
        samples: a.samples.max(1),
        lut_size: a.lut_size.max(1),
        masking: a.masking.into(),
        float32: a.float32,
        ..Default::default()
    };
    for f in &a.format {
        match f.trim() {
            "ktx2" | "" => {}
            "exr" => opts.exr = true,
            "dds" => opts.dds = true,
            other => return Err(CliError::Usage(format!("unknown --format {other:?} (expected ktx2, exr, dds)"))),
        }
    }
    opts.sh_window = match a.sh_window.as_str() {
        "auto" => Windowing::Auto,
        "none" => Windowing::None,
        other => return Err(CliError::Usage(format!("unknown --sh-window {other:?} (expected auto or none)"))),
    };
    let scene = match &a.scene {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_path(p)?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| Error::new(p, crate::ErrorKind::Invalid(format!("not JSON: {e}"))))?;
            Some(SceneNeeds::from_json(&v).map_err(|e| Error::new(p, e))?)
        }
        None => None,
    };
    let files = collect_inputs(&a.inputs)?;
    let several = files.len() > 1;
    for file in &files {
        let (loaded, layout) = load_input(file, a.layout, &a.limits.limits())?;
        let dir = if several { a.out.join(file.file_stem().unwrap_or_default()) } else { a.out.clone() };
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {msg}")
                .expect("template")
                .progress_chars("=> "),
        );
        bar.set_prefix(file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        let progress = Bar(bar);
        let baked = bake(&loaded.image, layout, scene.as_ref(), &opts, &progress).with_path(file)?;
        progress.0.finish_and_clear();
        let written = export(&baked, &dir, &opts)?;
        let product_seconds: f64 = baked.reports.iter().map(|r| r.seconds).sum();
        println!(
            "{}: products {:.3} s, with error references {:.3} s -> {} ({} files)",
            file.display(),
            product_seconds,
            baked.seconds,
            dir.display(),
            written.len()
        );
        for r in &baked.reports {
            let err = r.error.as_ref().map(|e| serde_json::to_string(e).expect("json")).unwrap_or_default();
            println!("  {:<18} {:>8.4} s  {}", r.product.to_string(), r.seconds, err);
        }
        for e in &baked.plan.entries {
            if !e.needed {
                println!("  skipped {:<12} {}", e.product.to_string(), e.reason);
            }
        }
        if a.report {
            write_report(&loaded.image, layout, &opts, &dir, &baked.plan.mips_needed)?;
        }
    }
    Ok(())
}

/// report.csv: for each sampled mip and samples per texel, time and error.
fn write_report(
    img: &crate::HdrImage,
    layout: crate::mapping::Layout,
    opts: &BakeOptions,
    dir: &Path,
    mips: &[usize],
) -> CliResult {
    let src = PrefilterSource::new(img, layout);
    let mut csv = String::from("mip,roughness,samples_per_texel,seconds,mean_relative_error,max_relative_error\n");
    let mip_count = opts.mip_count();
    for &m in mips.iter().filter(|&&m| m > 0) {
        for spp in [8u32, 16, 32, 64, 128, 256] {
            let mip = bake_mip(&src, opts.size, m, mip_count, spp);
            let e = mip_error(&src, &mip, spp);
            // Both strategies draw `spp` points, so a texel costs 2 spp samples.
            csv.push_str(&format!(
                "{m},{:.4},{},{:.6},{:.6},{:.6}\n",
                mip.roughness,
                2 * spp,
                mip.seconds,
                e.mean_relative_luminance_error,
                e.max_relative_luminance_error
            ));
            if crate::bake::prefilter::baked_exactly(m, mip.size, mip.roughness) {
                break; // baked exactly: samples do not apply
            }
        }
    }
    let path = dir.join("report.csv");
    std::fs::write(&path, csv.as_bytes()).with_path(&path)?;
    println!("{}", csv.trim_end());
    println!("wrote {}", path.display());
    Ok(())
}
