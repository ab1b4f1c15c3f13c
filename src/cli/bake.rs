//! `envscope bake FILE... --out DIR`: split-sum products with a progress bar.

use super::{check_outputs, load_input, Bar, CliError, CliResult, LayoutArg, LimitArgs};
use crate::bake::device::{BakeDevice, Cpu};
use crate::bake::plan::SceneNeeds;
use crate::bake::prefilter::{bake_mip, mip_error, ChainSource, LevelFilter, PrefilterSource};
use crate::bake::run::{bake_on, export, BakeOptions, BakeSource, GltfOutcome, MAX_MIP_COUNT};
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

/// Where `envscope bake` runs its passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BakeDeviceArg {
    /// The multithreaded CPU (the reference)
    Cpu,
    /// wgpu compute on the best adapter found (fails with a message when there is none)
    Gpu,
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
    /// Specular cube face edge, 1 to 8192
    #[arg(long, default_value_t = 256, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=8192))]
    pub size: usize,
    /// Specular mip count, 1 to log2(size) + 1 (default: down to a 16 px face, at least 5
    /// levels; roughness of level m = m / (levels - 1))
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_MIP_COUNT as u64))]
    pub mips: Option<usize>,
    /// GGX samples per texel where a level's smooth rest is filtered by importance sampling
    /// (the sun and other hot texels are always summed exactly), 1 to 65536
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub samples: u32,
    /// BRDF LUT edge, 1 to 4096
    #[arg(long, default_value_t = 128, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=4096))]
    pub lut_size: usize,
    #[arg(long, value_enum, default_value = "separable")]
    pub masking: MaskingArg,
    /// Comma-separated extra formats beside KTX2: exr, dds (RGBA16F), ktx2-bc6h, dds-bc6h (BC6H
    /// unsigned float cubes); ktx2 is always written
    #[arg(long, default_value = "ktx2", value_delimiter = ',')]
    pub format: Vec<String>,
    /// Write every product (KTX2 and EXR) as 32-bit float instead of 16-bit half (half outputs
    /// clamp values above 65504 and report it)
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
    /// Where mip 0, the glossy levels, the irradiance cube and a LUT that must be integrated
    /// run: cpu, or gpu (wgpu compute; plan, split and error report stay on the CPU)
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: BakeDeviceArg,
    /// Take the map's lights (sun, softboxes: `envscope lights`) out, bake the residual, and
    /// add each light back as a uniform disk integrated exactly into every product
    #[arg(long)]
    pub split_lights: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// The device `--device` names.
fn open_device(arg: BakeDeviceArg) -> Result<Box<dyn BakeDevice>, CliError> {
    match arg {
        BakeDeviceArg::Cpu => Ok(Box::new(Cpu)),
        #[cfg(feature = "gpu")]
        BakeDeviceArg::Gpu => crate::gpu::bake::GpuBaker::open()
            .map(|b| Box::new(b) as Box<dyn BakeDevice>)
            .map_err(|e| CliError::Usage(format!("--device gpu: {e}; bake on the CPU with --device cpu"))),
        #[cfg(not(feature = "gpu"))]
        BakeDeviceArg::Gpu => Err(CliError::Usage(
            "--device gpu: this build has no GPU bake (built without the `gpu` feature); use --device cpu".into(),
        )),
    }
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

/// Where each input's products go: `OUT` for one input, else `OUT/<stem>`, and `OUT/<stem>_<ext>`
/// for inputs whose stems collide (`sky.exr` and `sky.hdr`), so no bake overwrites another.
fn output_dirs(files: &[PathBuf], out: &Path) -> Vec<PathBuf> {
    if files.len() == 1 {
        return vec![out.to_path_buf()];
    }
    let stem = |f: &PathBuf| f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    files
        .iter()
        .map(|f| {
            let s = stem(f);
            let collides = files.iter().filter(|g| stem(g) == s).count() > 1;
            if collides {
                let ext = f.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
                out.join(format!("{s}_{ext}"))
            } else {
                out.join(s)
            }
        })
        .collect()
}

pub fn run(a: &BakeArgs) -> CliResult {
    let most = crate::bake::prefilter::full_chain_length(a.size);
    if let Some(m) = a.mips.filter(|m| *m > most) {
        return Err(CliError::Usage(format!(
            "--mips {m}: a {0} px face has at most log2({0}) + 1 = {most} levels",
            a.size
        )));
    }
    // The specular chain (6 faces, 4/3 for the mips, f32 RGB, about three copies while baking)
    // and the LUT.
    let chain = 6 * (a.size as u64).pow(2) * 12 * 4 / 3 * 3;
    crate::alloc::check_budget(format!("--size {}", a.size), chain + (a.lut_size as u64).pow(2) * 12 * 2)
        .with_path(&a.out)?;
    let mut opts = BakeOptions {
        size: a.size,
        mips: a.mips,
        samples: a.samples,
        lut_size: a.lut_size,
        masking: a.masking.into(),
        float32: a.float32,
        split_lights: a.split_lights,
        ..Default::default()
    };
    for f in &a.format {
        match f.trim() {
            "ktx2" | "" => {}
            "exr" => opts.exr = true,
            "dds" => opts.dds = true,
            "ktx2-bc6h" => opts.bc6h_ktx2 = true,
            "dds-bc6h" => opts.bc6h_dds = true,
            other => {
                return Err(CliError::Usage(format!(
                    "unknown --format {other:?} (expected ktx2, exr, dds, ktx2-bc6h, dds-bc6h)"
                )))
            }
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
    let dirs = output_dirs(&files, &a.out);
    let device = open_device(a.device)?;
    // No product may land on an input (a map called irradiance.exr in the output folder).
    let names = crate::bake::run::product_names(opts.mip_count());
    let products: Vec<PathBuf> = dirs.iter().flat_map(|d| names.iter().map(move |n| d.join(n))).collect();
    let inputs: Vec<&Path> = files.iter().map(PathBuf::as_path).chain(a.scene.as_deref()).collect();
    check_outputs(&inputs, &super::paths(&products))?;
    for (file, dir) in files.iter().zip(&dirs) {
        if files.len() > 1 && dir.file_name() != file.file_stem() {
            eprintln!(
                "note: {} shares its name with another input: its products go to {}",
                file.display(),
                dir.display()
            );
        }
        let t_load = std::time::Instant::now();
        let (loaded, layout) = load_input(file, a.layout, &a.limits.limits())?;
        let load_seconds = t_load.elapsed().as_secs_f64();
        let dir = dir.clone();
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {percent:>3}% {msg}")
                .expect("template")
                .progress_chars("=> "),
        );
        bar.set_prefix(file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        let progress = Bar(bar);
        let baked =
            bake_on(&loaded.image, layout, scene.as_ref(), &opts, &progress, device.as_ref()).with_path(file)?;
        progress.0.finish_and_clear();
        let source = BakeSource::of(&loaded.image).with_file(file);
        let t_export = std::time::Instant::now();
        let written = export(&baked, &source, &dir, &opts)?;
        let export_seconds = t_export.elapsed().as_secs_f64();
        for (product, over) in &written.clamped {
            eprintln!("note: {}: {product}: {over}; bake with --float32 to keep them", file.display());
        }
        if !written.removed.is_empty() {
            eprintln!(
                "note: {}: removed {} files of an earlier bake that this one does not write",
                dir.display(),
                written.removed.len()
            );
        }
        let product_seconds: f64 = baked.reports.iter().map(|r| r.seconds).sum();
        println!(
            "{}: read {:.3} s, products {:.3} s, with error references {:.3} s on {}, written {:.3} s -> {} ({} files)",
            file.display(),
            load_seconds,
            product_seconds,
            baked.seconds,
            baked.device,
            export_seconds,
            dir.display(),
            written.files.len()
        );
        if let Some(split) = &baked.split_lights {
            println!(
                "  split lights: {} (finding {:.3} s, adding {:.3} s)",
                split.note, split.detect_seconds, split.add_seconds
            );
        }
        for r in &baked.reports {
            let err = r.error.as_ref().map(|e| serde_json::to_string(e).expect("json")).unwrap_or_default();
            println!("  {:<18} {:>8.4} s  {}", r.product.to_string(), r.seconds, err);
        }
        match &written.gltf {
            Some(GltfOutcome::Written(g)) => println!(
                "  glTF               {:>8.4} s  {} ({} RGBD PNGs, {} levels to {} px): mean error {:.2}%, {} texels above {} clamped ({:.2}% of the power)",
                g.encode_seconds,
                g.file,
                g.images.len(),
                g.levels,
                g.lowest_face,
                100.0 * g.mean_relative_error,
                g.clamped_texels,
                crate::bake::gltf::RGBD_MAX,
                100.0 * g.clamped_power_share
            ),
            Some(GltfOutcome::Skipped { skipped }) => println!("  skipped {:<12} {skipped}", "glTF"),
            None => {}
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
    let chain = ChainSource::new(&src, opts.size);
    let mut csv = String::from("mip,roughness,samples_per_texel,seconds,mean_relative_error,max_relative_error,lookup_median_relative_error,lookup_max_relative_error\n");
    let mip_count = opts.mip_count();
    for &m in mips.iter().filter(|&&m| m > 0) {
        for spp in [8u32, 16, 32, 64, 128, 256] {
            let mip = bake_mip(&chain, m, mip_count, spp);
            let e = mip_error(&src, &chain, &mip, spp, None);
            csv.push_str(&format!(
                "{m},{:.4},{},{:.6},{:.6},{:.6},{:.6},{:.6}\n",
                mip.roughness,
                spp,
                mip.seconds,
                e.mean_relative_luminance_error,
                e.max_relative_luminance_error,
                e.lookup_median_relative_error,
                e.lookup_max_relative_error
            ));
            if LevelFilter::new(&chain, mip.roughness, mip.size, spp).is_exact() {
                break; // summed exactly: samples do not apply
            }
        }
    }
    let path = dir.join("report.csv");
    crate::io::write_atomic(&path, csv.as_bytes())?;
    println!("{}", csv.trim_end());
    println!("wrote {}", path.display());
    Ok(())
}
