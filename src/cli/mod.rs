//! The `envscope` command line: clap definitions and dispatch. Each subcommand lives in its
//! own file and is a thin layer over the library. Failures print `error: <file>: <reason>` on
//! stderr and exit with status 1.

mod bake;
mod bench;
mod check;
mod convert;
mod grade;
mod info;
mod lights;
mod sample;
mod trace;

use crate::error::Error;
use crate::io::Limits;
use crate::mapping::Layout;
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "envscope", version, about = "Explorer and debugger for HDR environment maps", long_about = None)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// Map to open in the app (default: the embedded sunset HDRI)
    pub file: Option<PathBuf>,
    #[command(flatten)]
    pub app: AppArgs,
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Options of the desktop app.
#[derive(Debug, Clone, Args)]
pub struct AppArgs {
    /// Save a PNG of the window once background work is done, then exit
    #[arg(long, value_name = "PNG")]
    pub screenshot: Option<PathBuf>,
    /// Panel to show: viewer, pdf, samples, mips, lut, preview or convergence
    #[arg(long)]
    pub panel: Option<String>,
    /// Window size WxH
    #[arg(long, default_value = "1280x800")]
    pub size: String,
    /// Run the live preview on the CPU tracer instead of the GPU
    #[arg(long)]
    pub no_gpu: bool,
    /// Check another renderer's samples (CSV, as for check-samples) in the Samples panel
    #[arg(long, value_name = "CSV")]
    pub samples: Option<PathBuf>,
    /// Grade another baker's prefiltered cube (.ktx2, .dds) beside the bake in the Mips panel
    #[arg(long, value_name = "CUBE")]
    pub bake: Option<PathBuf>,
    /// Compare the map with this image (B) in the Viewer: A | B split, difference, relative
    /// error and FLIP, both probed
    #[arg(long, value_name = "IMAGE")]
    pub compare: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// Map to open
    pub file: PathBuf,
    #[command(flatten)]
    pub app: AppArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open a map in the desktop app
    View(ViewArgs),
    /// Print size, layout, channels and statistics of an image
    Info(info::InfoArgs),
    /// Find the lights of a map (sun, softboxes): direction, size, power, colour, clipping;
    /// extract them as sun lights plus a residual map
    Lights(lights::LightsArgs),
    /// Convert between layouts (equirect, cube faces/crosses, octahedral, equal-area) and formats
    Convert(convert::ConvertArgs),
    /// Draw directions from an importance-sampling strategy (CSV, chi-square test, power estimate)
    Sample(sample::SampleArgs),
    /// Write the pdf (per steradian) of a strategy on an equirect grid as EXR
    Pdf(sample::PdfArgs),
    /// Check another renderer's samples (CSV of directions and pdfs) against a map: chi-square,
    /// pdf ratios, residuals, and which classic bug explains a mismatch
    CheckSamples(check::CheckArgs),
    /// Bake split-sum IBL products (prefiltered specular cube, BRDF LUT, SH9, irradiance)
    Bake(bake::BakeArgs),
    /// Grade a baked prefiltered cube (.ktx2/.dds, any baker) against the brute-force truth of
    /// its source, read with seamless bilinear lookups at random directions
    GradeBake(grade::GradeArgs),
    /// Path-trace a scene under an environment (or shade it with split-sum products)
    Render(trace::RenderArgs),
    /// Error against run time of tracer strategies against a reference
    Converge(trace::ConvergeArgs),
    /// Compare two images: RMSE, relMSE, mean/max error, false-colour difference
    Compare(trace::CompareArgs),
    /// Benchmarks that report figures against a baseline measured in the same run
    Bench(bench::BenchArgs),
}

/// Size limits, shared by every subcommand that reads images.
#[derive(Debug, Clone, Args)]
pub struct LimitArgs {
    /// Largest accepted width and height
    #[arg(long, default_value_t = 32768, value_name = "N")]
    pub max_dim: u64,
    /// Largest accepted texel count
    #[arg(long, default_value_t = 1 << 30, value_name = "N")]
    pub max_texels: u64,
}

impl LimitArgs {
    pub fn limits(&self) -> Limits {
        Limits { max_width: self.max_dim, max_height: self.max_dim, max_texels: self.max_texels }
    }
}

/// A layout on the command line: `--layout` (input; detected from the aspect ratio unless
/// given) and `convert --to` (output). `cube-faces` means six separate files, handled as a
/// strip in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LayoutArg {
    Equirect,
    CubeFaces,
    CubeCross,
    CubeVcross,
    CubeStrip,
    CubeVstrip,
    Octahedral,
    EqualArea,
}

impl LayoutArg {
    /// The single-image layout (six separate faces are assembled into a strip).
    pub fn image_layout(self) -> Layout {
        match self {
            LayoutArg::Equirect => Layout::Equirect,
            LayoutArg::CubeFaces | LayoutArg::CubeStrip => Layout::CubeStrip,
            LayoutArg::CubeCross => Layout::CubeCross,
            LayoutArg::CubeVcross => Layout::CubeVcross,
            LayoutArg::CubeVstrip => Layout::CubeVstrip,
            LayoutArg::Octahedral => Layout::Octahedral,
            LayoutArg::EqualArea => Layout::EqualArea,
        }
    }
}

/// A CLI failure: about a file, about the invocation, or the GPU.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}{hint}", hint = size_hint(.0))]
    File(#[from] Error),
    #[error("{0}")]
    Usage(String),
    #[cfg(feature = "gpu")]
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
}

/// What a user of the command line can do about a map over the size limits.
fn size_hint(e: &Error) -> &'static str {
    if matches!(e.kind, crate::ErrorKind::TooLarge { .. }) {
        " (raise it with --max-texels / --max-dim)"
    } else {
        ""
    }
}

pub type CliResult = Result<(), CliError>;

/// A progress bar on stderr (0..1000), the CLI's [`crate::progress::Progress`].
pub(crate) struct Bar(pub indicatif::ProgressBar);

impl crate::progress::Progress for Bar {
    fn update(&self, fraction: f64, stage: &str) {
        self.0.set_position((fraction * 1000.0) as u64);
        self.0.set_message(stage.to_string());
    }
    fn cancelled(&self) -> bool {
        crate::progress::interrupted()
    }
}

impl Bar {
    /// A bar with the house style: elapsed time, bar, stage.
    pub(crate) fn new() -> Bar {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg}")
                .expect("template")
                .progress_chars("=> "),
        );
        Bar(bar)
    }
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> ExitCode {
    if cli.command.is_some() {
        install_interrupt_handler();
    }
    let result = match cli.command {
        None => run_app(cli.file, &cli.app),
        Some(Command::View(v)) => run_app(Some(v.file), &v.app),
        Some(Command::Info(a)) => info::run(&a),
        Some(Command::Lights(a)) => lights::run(&a),
        Some(Command::Convert(a)) => convert::run(&a),
        Some(Command::Sample(a)) => sample::run_sample(&a),
        Some(Command::Pdf(a)) => sample::run_pdf(&a),
        Some(Command::CheckSamples(a)) => check::run(&a),
        Some(Command::Bake(a)) => bake::run(&a),
        Some(Command::GradeBake(a)) => grade::run(&a),
        Some(Command::Render(a)) => trace::run_render(&a),
        Some(Command::Converge(a)) => trace::run_converge(&a),
        Some(Command::Compare(a)) => trace::run_compare(&a),
        Some(Command::Bench(a)) => bench::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(_) if crate::progress::interrupted() => {
            eprintln!("interrupted: nothing more was written");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Ctrl-C stops long work at its next check and drops writes under way (exit status 130, no
/// partial output); a second Ctrl-C removes the temporary files of writes under way and quits.
fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        if crate::progress::interrupted() {
            crate::io::remove_partial_files();
            std::process::exit(130);
        }
        crate::progress::interrupt();
        eprintln!("\ninterrupted: stopping (Ctrl-C again quits at once)");
    });
}

/// Largest samples per pixel of one render (`render --spp`, `converge --max-spp`).
pub const MAX_SPP: u32 = 1 << 20;
/// Most worker threads (`--threads`).
pub const MAX_THREADS: usize = 1024;
/// Largest image edge the commands write (`convert --size`, `pdf --width`).
pub const MAX_OUTPUT_EDGE: usize = 32768;

/// A finite number (`NaN` and `inf` are refused: they would silently turn into black images or
/// empty tests).
pub(crate) fn finite_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{s} is not a finite number"))
    }
}

pub(crate) fn finite_f32(s: &str) -> Result<f32, String> {
    let v = finite_f64(s)?;
    if v.abs() > f32::MAX as f64 {
        return Err(format!("{s} is out of range"));
    }
    Ok(v as f32)
}

/// Refuse outputs that would overwrite an input (the same file under any name: a symlink or a
/// hard link too) or another output, before any work starts.
pub(crate) fn check_outputs(inputs: &[&Path], outputs: &[&Path]) -> CliResult {
    use crate::io::file_identity;
    use std::collections::HashMap;
    // One stat per path (a bake checks some two hundred product names).
    let inputs: Vec<(&Path, crate::io::FileIdentity)> =
        inputs.iter().filter_map(|p| file_identity(p).map(|id| (*p, id))).collect();
    let mut by_path: HashMap<&Path, &Path> = HashMap::new();
    let mut by_identity: HashMap<crate::io::FileIdentity, &Path> = HashMap::new();
    for out in outputs {
        let id = file_identity(out);
        if let Some((input, _)) = id.as_ref().and_then(|id| inputs.iter().find(|(_, i)| i == id)) {
            return Err(Error::new(out, crate::ErrorKind::OverwritesInput { input: input.to_path_buf() }).into());
        }
        let other = by_path.get(out).copied().or_else(|| id.as_ref().and_then(|id| by_identity.get(id).copied()));
        if let Some(other) = other {
            return Err(CliError::Usage(format!(
                "{} is given as two outputs ({} and {})",
                out.display(),
                other.display(),
                out.display()
            )));
        }
        by_path.insert(out, out);
        if let Some(id) = id {
            by_identity.insert(id, out);
        }
    }
    Ok(())
}

/// The paths as references (for [`check_outputs`]).
pub(crate) fn paths(v: &[PathBuf]) -> Vec<&Path> {
    v.iter().map(PathBuf::as_path).collect()
}

/// Refuse an output whose extension is not one the command writes.
pub(crate) fn check_extension(path: &Path, allowed: &[&str], what: &str) -> CliResult {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    if allowed.contains(&ext.as_str()) {
        return Ok(());
    }
    let list: Vec<String> = allowed.iter().map(|e| format!(".{e}")).collect();
    Err(Error::new(
        path,
        crate::ErrorKind::Invalid(format!("{what} is written as {}; give the file that extension", list.join(" or "))),
    )
    .into())
}

#[cfg(feature = "gui")]
fn run_app(file: Option<PathBuf>, a: &AppArgs) -> CliResult {
    use crate::app::{run, AppOptions, PanelId};
    let panel = match a.panel.as_deref() {
        None => None,
        Some(name) => Some(PanelId::from_cli_name(name).ok_or_else(|| {
            let names: Vec<&str> = PanelId::ALL.iter().map(|p| p.cli_name()).collect();
            CliError::Usage(format!("--panel {name:?}: expected one of {}", names.join(", ")))
        })?),
    };
    let (w, h) = bench::parse_size(&a.size)?;
    if !(64..=16384).contains(&w) || !(64..=16384).contains(&h) {
        return Err(CliError::Usage(format!("--size {w}x{h}: each side must be 64 to 16384")));
    }
    if let Some(f) = &file {
        if !f.exists() {
            return Err(CliError::File(Error::new(f, crate::ErrorKind::Invalid("no such file".into()))));
        }
    }
    if let Some(shot) = &a.screenshot {
        check_outputs(&file.iter().map(|f| f.as_path()).collect::<Vec<_>>(), &[shot])?;
        check_extension(shot, &["png"], "the screenshot")?;
    }
    run(AppOptions {
        file,
        screenshot: a.screenshot.clone(),
        panel,
        size: (w as u32, h as u32),
        no_gpu: a.no_gpu,
        samples: a.samples.clone(),
        bake: a.bake.clone(),
        compare: a.compare.clone(),
    })
    .map_err(|e| CliError::Usage(e.to_string()))
}

#[cfg(not(feature = "gui"))]
fn run_app(file: Option<PathBuf>, _a: &AppArgs) -> CliResult {
    use clap::CommandFactory;
    if file.is_some() {
        return Err(CliError::Usage(
            "this build has no desktop app (built without the `gui` feature); use the subcommands".into(),
        ));
    }
    let _ = Cli::command().print_help();
    println!();
    Ok(())
}

/// Load an input image in the given or detected layout; six-face cube input is assembled into
/// a strip. Returns the image, its layout and the load record of the (first) file.
pub(crate) fn load_input(
    path: &std::path::Path,
    layout: Option<LayoutArg>,
    limits: &Limits,
) -> Result<(crate::io::Loaded, Layout), CliError> {
    if layout == Some(LayoutArg::CubeFaces) {
        return load_faces(path, limits);
    }
    let loaded = crate::io::load(path, limits)?;
    let layout = match layout {
        Some(l) => l.image_layout(),
        None => Layout::detect(loaded.image.width(), loaded.image.height()),
    };
    layout.validate(loaded.image.width(), loaded.image.height()).map_err(|k| Error::new(path, k))?;
    Ok((loaded, layout))
}

/// Face files are `STEM_{px,nx,py,ny,pz,nz}.EXT`; `path` may name any of them.
pub(crate) fn face_paths(path: &std::path::Path) -> Result<[PathBuf; 6], CliError> {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let ext = path.extension().and_then(|s| s.to_str()).unwrap_or("");
    let base = crate::mapping::cube::Face::ALL
        .iter()
        .find_map(|f| stem.strip_suffix(&format!("_{}", f.suffix())))
        .ok_or_else(|| {
            CliError::Usage(format!(
                "{}: with --layout cube-faces, name one of the six face files (STEM_px.{ext} ... STEM_nz.{ext})",
                path.display()
            ))
        })?;
    let dir = path.parent().unwrap_or(std::path::Path::new(""));
    Ok(crate::mapping::cube::Face::ALL.map(|f| dir.join(format!("{base}_{}.{ext}", f.suffix()))))
}

fn load_faces(path: &std::path::Path, limits: &Limits) -> Result<(crate::io::Loaded, Layout), CliError> {
    let paths = face_paths(path)?;
    let mut faces = Vec::with_capacity(6);
    let mut first = None;
    for p in &paths {
        let loaded = crate::io::load(p, limits)?;
        if loaded.image.width() != loaded.image.height() {
            return Err(Error::new(
                p,
                crate::ErrorKind::Layout(format!(
                    "a cube face must be square, got {}x{}",
                    loaded.image.width(),
                    loaded.image.height()
                )),
            )
            .into());
        }
        if let Some(f) = faces.first() {
            let f: &crate::HdrImage = f;
            if f.width() != loaded.image.width() {
                return Err(Error::new(
                    p,
                    crate::ErrorKind::Layout(format!(
                        "face is {}x{}, the first face is {}x{}",
                        loaded.image.width(),
                        loaded.image.height(),
                        f.width(),
                        f.height()
                    )),
                )
                .into());
            }
        }
        faces.push(loaded.image.clone());
        first.get_or_insert(loaded);
    }
    let faces: [crate::HdrImage; 6] = faces.try_into().expect("six faces");
    let strip = crate::mapping::resample::join_faces(&faces, Layout::CubeStrip).map_err(|k| Error::new(path, k))?;
    let mut loaded = first.expect("six faces");
    loaded.image = strip;
    Ok((loaded, Layout::CubeStrip))
}
