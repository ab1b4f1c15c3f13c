//! `envscope grade-bake SOURCE BAKED [--roughness r0,r1,...|--lod-mapping linear]
//! [--irradiance FILE] [--json]`: grade any baker's prefiltered cube (KTX2 or DDS) against the
//! brute-force truth of its source, read as an engine reads it (see `bake::grade`).

use super::{load_input, CliError, CliResult, LayoutArg, LimitArgs};
use crate::bake::grade::{self, BakedIrradiance, GradeSource};
use crate::error::{Error, ErrorKind, WithPath};
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LodMapping {
    /// Level m of M has roughness m / (M - 1)
    Linear,
}

#[derive(Debug, clap::Args)]
pub struct GradeArgs {
    /// The map the cube was baked from (.exr, .hdr, ...)
    pub source: PathBuf,
    /// The baked specular cube (.ktx2 or .dds), from envscope or any other baker
    pub baked: PathBuf,
    /// Roughness of each level, comma-separated (default: the file's
    /// envscope:roughness-per-level metadata, else --lod-mapping linear)
    #[arg(long, value_delimiter = ',', conflicts_with = "lod_mapping")]
    pub roughness: Option<Vec<f32>>,
    /// Ignore the file's metadata and use this level-to-roughness mapping
    #[arg(long, value_enum)]
    pub lod_mapping: Option<LodMapping>,
    /// Also grade an irradiance product: a cube (.ktx2, .dds) or SH9 coefficients (.json:
    /// envscope's sh9.json, a glTF EXT_lights_image_based light, forge-ibl-bake's ibl_sh9.json)
    #[arg(long, value_name = "FILE")]
    pub irradiance: Option<PathBuf>,
    /// Random directions per level
    #[arg(long, default_value_t = grade::DEFAULT_DIRECTIONS)]
    pub directions: usize,
    /// Print one JSON object instead of a table
    #[arg(long)]
    pub json: bool,
    /// Source layout (default: detected from the aspect ratio)
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run(args: &GradeArgs) -> CliResult {
    if !(1..=1 << 20).contains(&args.directions) {
        return Err(CliError::Usage(format!("--directions {}: expected 1 to 1048576", args.directions)));
    }
    let limits = args.limits.limits();
    let (loaded, layout) = load_input(&args.source, args.layout, &limits)?;
    let tex = crate::io::load_texture(&args.baked, &limits)?;
    let roughness = grade::roughness_for(&tex, args.roughness.clone(), args.lod_mapping.is_some())
        .map_err(|e| CliError::Usage(format!("--roughness: {e}")))?;
    let src = GradeSource::new(&loaded.image, layout);
    let dirs = grade::grade_directions(args.directions);
    let graded =
        grade::grade_texture(&src, &tex, &roughness, &dirs, &mut |_| Ok(())).map_err(|e| Error::new(&args.baked, e))?;
    let irradiance = match &args.irradiance {
        None => None,
        Some(path) => Some(grade_irradiance_file(&src, path, &limits, args.directions)?),
    };
    if args.json {
        let v = json!({
            "source": args.source.display().to_string(),
            "baked": args.baked.display().to_string(),
            "texture": graded.texture,
            "warnings": tex.warnings,
            "roughness_from": graded.roughness_from,
            "directions": args.directions,
            "lookup": "seamless bilinear",
            "levels": graded.levels,
            "irradiance": irradiance,
            "seconds": graded.seconds,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(());
    }
    println!("{}: {}", args.baked.display(), graded.texture);
    for w in &tex.warnings {
        println!("read leniently: {w}");
    }
    println!(
        "graded against {} at {} random directions per level, seamless bilinear lookups; roughness from {}",
        args.source.display(),
        args.directions,
        graded.roughness_from
    );
    println!("level  face  roughness  median err  within 10%  worst ratio  worst direction           at sun (ratio)");
    for l in &graded.levels {
        let d = l.worst_direction;
        println!(
            "{:>5}  {:>4}  {:>9.3}  {:>9.2}%  {:>9.0}%  {:>11.3}  ({:>6.3}, {:>6.3}, {:>6.3})  {}",
            l.level,
            l.face_size,
            l.roughness,
            100.0 * l.median_rel_error,
            100.0 * l.within_10_percent,
            l.worst_ratio,
            d[0],
            d[1],
            d[2],
            l.sun.map(|s| format!("{:.3}", s.ratio)).unwrap_or_else(|| "-".into())
        );
    }
    if let Some(g) = &irradiance {
        let l = &g.grade;
        println!(
            "irradiance ({}): median err {:.2}%, within 10% {:.0}%, worst ratio {:.3}, at sun {}",
            g.reading,
            100.0 * l.median_rel_error,
            100.0 * l.within_10_percent,
            l.worst_ratio,
            l.sun.map(|s| format!("{:.3}", s.ratio)).unwrap_or_else(|| "-".into())
        );
    }
    println!("graded in {:.2} s", graded.seconds);
    Ok(())
}

fn grade_irradiance_file(
    src: &GradeSource,
    path: &std::path::Path,
    limits: &crate::io::Limits,
    directions: usize,
) -> Result<grade::IrradianceGrade, CliError> {
    let is_json = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if is_json {
        let text = std::fs::read_to_string(path).with_path(path)?;
        let c = grade::parse_sh_json(&text).map_err(|e| Error::new(path, ErrorKind::Invalid(e)))?;
        return Ok(grade::grade_irradiance(src, &BakedIrradiance::Sh(&c), directions));
    }
    let tex = crate::io::load_texture(path, limits)?;
    if !tex.is_cube() {
        return Err(Error::new(
            path,
            ErrorKind::Invalid(format!("an irradiance cube is a cube; this is a {}", tex.describe())),
        )
        .into());
    }
    let strip = tex.level_image(0);
    Ok(grade::grade_irradiance(src, &BakedIrradiance::Cube(&strip), directions))
}
