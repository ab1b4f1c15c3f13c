//! `envscope convert IN OUT --to LAYOUT [--size N]`.

use super::{check_extension, check_outputs, face_paths, load_input, Bar, CliError, CliResult, LayoutArg, LimitArgs};
use crate::error::{Error, WithPath};
use crate::io::{exr::ExrPrecision, SaveOptions};
use crate::mapping::{resample, Layout};
use crate::progress::Progress;
use crate::stats::HalfOverflow;
use crate::tonemap::ToneMap;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// Input image (with --layout cube-faces: any one of STEM_{px,nx,py,ny,pz,nz}.EXT)
    pub input: PathBuf,
    /// Output image; the extension picks the format (.exr, .hdr, .png). For cube-faces, six
    /// files OUT_STEM_{px,nx,py,ny,pz,nz}.EXT are written
    pub output: PathBuf,
    /// Output layout
    #[arg(long, value_enum)]
    pub to: LayoutArg,
    /// Output size: equirect width (height = width/2), cube face edge, or octahedral edge,
    /// 1 to 32768. Default: about the input's texel count
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=super::MAX_OUTPUT_EDGE as u64))]
    pub size: Option<usize>,
    /// Input layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    /// Sub-samples per axis per output texel, 1 to 64 (default: chosen from the resolution
    /// ratio)
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub supersample: Option<u32>,
    /// Write EXR as 16-bit half instead of 32-bit float (values above 65504 are clamped to it
    /// and reported)
    #[arg(long)]
    pub half: bool,
    /// PNG output: exposure in stops (finite)
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = super::finite_f32)]
    pub exposure: f32,
    /// PNG output: tone map (clamp, reinhard, aces, false-colour, log-luminance)
    #[arg(long, default_value = "clamp")]
    pub tonemap: ToneMap,
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// Size that keeps about the same number of texels on the sphere.
fn default_size(texels: f64, to: Layout) -> usize {
    let s = match to {
        Layout::Equirect => (2.0 * texels).sqrt(),
        Layout::Octahedral | Layout::EqualArea => texels.sqrt(),
        _ => (texels / 6.0).sqrt(),
    };
    (s.round() as usize).max(1)
}

pub fn run(a: &ConvertArgs) -> CliResult {
    let inputs: Vec<PathBuf> =
        if a.layout == Some(LayoutArg::CubeFaces) { face_paths(&a.input)?.to_vec() } else { vec![a.input.clone()] };
    let outputs: Vec<PathBuf> =
        if a.to == LayoutArg::CubeFaces { output_face_paths(&a.output)?.to_vec() } else { vec![a.output.clone()] };
    check_outputs(&super::paths(&inputs), &super::paths(&outputs))?;
    for out in &outputs {
        check_extension(out, &["exr", "hdr", "png"], "a converted map")?;
    }
    let bar = Bar::new();
    bar.update(0.0, "loading");
    let (loaded, src_layout) = load_input(&a.input, a.layout, &a.limits.limits())?;
    let (src, report) = loaded.image.sanitized();
    if report.changed_texels > 0 {
        eprintln!(
            "note: {}: {} texels sanitized before resampling ({} NaN, {} Inf, {} negative)",
            a.input.display(),
            report.changed_texels,
            report.counts.nan_texels,
            report.counts.inf_texels,
            report.counts.negative_texels
        );
    }
    let dst_layout = a.to.image_layout();
    let used = match src_layout.atlas() {
        Some(at) => {
            let n = src.width() / at.cols;
            6.0 * (n * n) as f64
        }
        None => (src.width() * src.height()) as f64,
    };
    let size = a.size.unwrap_or_else(|| default_size(used, dst_layout));
    if size == 0 {
        return Err(CliError::Usage("--size must be at least 1".into()));
    }
    let (w, h) = dst_layout.dims_for_size(size);
    crate::io::Limits::default().check(w as u64, h as u64).with_path(&a.output)?;
    // The output image and its encoded file at most.
    crate::alloc::check_budget(format!("a {w}x{h} output"), (w as u64 * h as u64).saturating_mul(12 + 16))
        .with_path(&a.output)?;
    bar.update(0.2, &format!("resampling to {w}x{h} {dst_layout}"));
    let out = resample::resample(&src, src_layout, dst_layout, w, h, a.supersample).with_path(&a.input)?;
    bar.update(0.9, "writing");
    if a.half && outputs.iter().any(|o| o.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"))) {
        let over = HalfOverflow::of(&out, dst_layout);
        if over.texels > 0 {
            eprintln!("note: {}: {over}; write without --half to keep them", a.output.display());
        }
    }
    let opts = SaveOptions {
        exr_precision: if a.half { ExrPrecision::Half } else { ExrPrecision::Float },
        exr_attributes: vec![
            ("envscope:layout".into(), dst_layout.name().into()),
            ("envscope:source".into(), a.input.display().to_string().chars().filter(|c| (*c as u32) < 256).collect()),
        ],
        tonemap: a.tonemap,
        exposure_ev: a.exposure,
    };
    if a.to == LayoutArg::CubeFaces {
        let faces = resample::split_faces(&out, Layout::CubeStrip).with_path(&a.output)?;
        for (face, path) in faces.iter().zip(output_face_paths(&a.output)?) {
            crate::io::save(&path, face, &opts)?;
            println!("wrote {}", path.display());
        }
    } else {
        crate::io::save(&a.output, &out, &opts)?;
        bar.0.finish_and_clear();
        println!("wrote {} ({}x{} {})", a.output.display(), w, h, dst_layout);
    }
    Ok(())
}

fn output_face_paths(out: &Path) -> Result<[PathBuf; 6], CliError> {
    let stem = out
        .file_stem()
        .and_then(|s| s.to_str())
        .ok_or_else(|| CliError::File(Error::new(out, crate::ErrorKind::Invalid("output name has no stem".into()))))?;
    let ext = out.extension().and_then(|s| s.to_str()).unwrap_or("exr");
    let dir = out.parent().unwrap_or(Path::new(""));
    // face_paths strips the suffix again, which keeps the naming rule in one place.
    face_paths(&dir.join(format!("{stem}_px.{ext}")))
}
