//! `envscope render`, `converge` and `compare`: the CPU path tracer, error against run time,
//! and image comparison.

use super::bake::MaskingArg;
use super::{check_extension, check_outputs, load_input, Bar, CliError, CliResult, LayoutArg, LimitArgs};
use crate::bake::plan::SceneNeeds;
use crate::bake::run::{bake, BakeOptions};
use crate::error::{Error, WithPath};
use crate::image::HdrImage;
use crate::io::{exr::ExrPrecision, SaveOptions};
use crate::mapping::{resample, Layout};
use crate::progress::Silent;
use crate::scene::Scene;
use crate::trace::compare::{compare, heatmap, HEATMAP_LOG10_RANGE};
use crate::trace::converge::{converge, render_reference_with, run_label, ConvergeOptions, ReferenceInfo};
use crate::trace::split_sum::SplitSum;
use crate::trace::SamplerKind;
use crate::trace::{EnvFilter, LightStrategy, TraceOptions, Tracer};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Where the environment comes from and how it is read, shared by `render` and `converge`.
#[derive(Debug, Clone, clap::Args)]
pub struct EnvArgs {
    /// Scene JSON (assets/scenes/*.json)
    #[arg(long)]
    pub scene: PathBuf,
    /// Environment map (.exr, .hdr, any layout); default: the embedded sunset HDRI
    #[arg(long)]
    pub hdri: Option<PathBuf>,
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    /// Sun lights to add to the scene: the lights.json of `envscope lights --extract` (its
    /// "scene_lights"), or a JSON array of scene lights
    #[arg(long, value_name = "JSON")]
    pub lights: Option<PathBuf>,
    /// Environment lookup between texel centres
    #[arg(long, default_value = "bilinear", value_parser = parse_filter)]
    pub env_filter: EnvFilter,
    /// Smith masking-shadowing of the conductors
    #[arg(long, value_enum, default_value = "separable")]
    pub masking: MaskingArg,
    /// Where the paths' random numbers come from: independent (one PCG stream per pixel) or
    /// sobol (Owen-scrambled Sobol' per pixel and decision; CPU tracer)
    #[arg(long, default_value = "independent", value_parser = parse_sampler)]
    pub sampler: SamplerKind,
    /// Adaptive sampling (on or off): at 64 spp and more, a pilot of an eighth of the samples
    /// says where the relative error is, and the rest go there (CPU tracer; the spp is the mean)
    #[arg(long, default_value = "on", value_parser = clap::builder::BoolishValueParser::new(), action = clap::ArgAction::Set)]
    pub adaptive: bool,
    /// Light-traced caustics (on or off): under mis, light paths from the environment off the
    /// glossy and mirror spheres onto diffuse surfaces, connected to the camera and weighed
    /// against the path tracer's own samples of those paths (CPU tracer)
    #[arg(long, default_value = "on", value_parser = clap::builder::BoolishValueParser::new(), action = clap::ArgAction::Set)]
    pub caustics: bool,
    /// Worker threads, 1 to 1024 (default: all cores)
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=super::MAX_THREADS as u64))]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

fn parse_filter(s: &str) -> Result<EnvFilter, crate::error::UnknownName> {
    s.parse()
}

pub(super) fn parse_sampler(s: &str) -> Result<SamplerKind, crate::error::UnknownName> {
    s.parse()
}

fn parse_strategy(s: &str) -> Result<LightStrategy, crate::error::UnknownName> {
    s.parse()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ShadingArg {
    /// Unidirectional path tracing (the reference)
    Path,
    /// Split-sum approximation from baked products (no visibility, no interreflection)
    SplitSum,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// The multithreaded CPU tracer
    Cpu,
    /// The wgpu tracer on the best adapter found (fails when there is none)
    #[cfg(feature = "gpu")]
    Gpu,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Samples per pixel, 1 to 1048576
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=super::MAX_SPP as i64))]
    pub spp: u32,
    /// bsdf, env, uniform, mis, mis-compensated or ris
    #[arg(long, default_value = "mis", value_parser = parse_strategy)]
    pub strategy: LightStrategy,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output image: .exr (float32 linear), .hdr, or .png (tone-mapped preview)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print {"spp","seconds","samples_per_second","mean",...} as JSON
    #[arg(long)]
    pub json: bool,
    #[arg(long, value_enum, default_value = "path")]
    pub shading: ShadingArg,
    /// Bake folder for --shading split-sum (default: bake what the scene needs in memory)
    #[arg(long)]
    pub bake: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
}

#[derive(Debug, clap::Args)]
pub struct ConvergeArgs {
    #[command(flatten)]
    pub env: EnvArgs,
    /// Comma-separated strategies
    #[arg(long, default_value = "bsdf,env,mis,mis-compensated,ris", value_delimiter = ',', value_parser = parse_strategy)]
    pub strategies: Vec<LightStrategy>,
    /// Comma-separated samplers each strategy runs with (default: --sampler's), e.g.
    /// independent,sobol; the first run listed is the baseline of the "vs first" column
    #[arg(long, value_delimiter = ',', value_parser = parse_sampler)]
    pub samplers: Vec<SamplerKind>,
    /// Reference image (EXR/HDR of the same scene and size)
    #[arg(long, conflicts_with = "reference_spp")]
    pub reference: Option<PathBuf>,
    /// Render the reference at this many spp (MIS, two independent halves), 2 to 1048576
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=super::MAX_SPP as i64))]
    pub reference_spp: Option<u32>,
    /// Time budget per strategy, seconds (above 0, at most 86400)
    #[arg(long, default_value_t = 10.0, value_parser = budget_seconds)]
    pub max_seconds: f64,
    /// Largest spp of one render, 1 to 1048576
    #[arg(long, default_value_t = 1 << 16, value_parser = clap::value_parser!(u32).range(1..=super::MAX_SPP as i64))]
    pub max_spp: u32,
    /// Score against a reference that has NaN or Inf pixels by leaving those pixels out
    /// (without it such a reference is refused)
    #[arg(long)]
    pub skip_non_finite: bool,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// JSON report
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Log-log plot of relMSE against seconds (PNG)
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Also save the rendered reference here (EXR)
    #[arg(long)]
    pub save_reference: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CompareMetric {
    Relmse,
    Flip,
}

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Test image
    pub a: PathBuf,
    /// Reference image
    pub b: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// False-colour error image as PNG: per-pixel relMSE (log scale, inferno) or, with
    /// `--metric flip`, the HDR-FLIP error map (magma, 0..1)
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// The metric the heatmap shows and the summary leads with (the JSON always has both)
    #[arg(long, value_enum, default_value = "relmse")]
    pub metric: CompareMetric,
    /// FLIP's pixels per degree of visual angle (default: the reference tool's 67.02, a 0.7 m
    /// wide 3840-pixel display seen from 0.7 m)
    #[arg(long, value_parser = super::finite_f64)]
    pub ppd: Option<f64>,
    /// Leave NaN and Inf pixels (of either image) out of the metrics and report them (without
    /// it they make the comparison fail)
    #[arg(long)]
    pub skip_non_finite: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
}

/// A time budget: finite, above 0, at most a day.
fn budget_seconds(s: &str) -> Result<f64, String> {
    let v = super::finite_f64(s)?;
    if v > 0.0 && v <= 86400.0 {
        Ok(v)
    } else {
        Err(format!("{s} is not in (0, 86400] seconds"))
    }
}

/// Refuse an image with NaN or Inf pixels unless they are to be skipped.
fn check_finite(path: &Path, count: u64, pixels: u64, skip: bool, what: &'static str) -> CliResult {
    if count == 0 || skip {
        return Ok(());
    }
    Err(Error::new(path, crate::ErrorKind::NonFinite { count, pixels, why: what }).into())
}

/// The scene of `--scene` with the sun lights of `--lights` added.
pub fn load_scene(e: &EnvArgs) -> Result<Scene, CliError> {
    let mut scene = Scene::load(&e.scene)?;
    if let Some(path) = &e.lights {
        let added = crate::scene::load_lights(path)?;
        scene.add_lights(added).with_path(path)?;
    }
    Ok(scene)
}

/// The environment as an equirect map (other layouts are resampled to about the same
/// number of texels), its display name, and the content hash of the map as loaded (what a bake
/// of it records).
pub fn load_env_equirect(
    hdri: Option<&Path>,
    layout: Option<LayoutArg>,
    limits: &crate::io::Limits,
) -> Result<(HdrImage, String, String), CliError> {
    let Some(path) = hdri else {
        let img = crate::io::load_default().image;
        let hash = crate::bake::run::content_hash(&img);
        return Ok((img, crate::io::DEFAULT_HDRI_NAME.to_string(), hash));
    };
    let (loaded, layout) = load_input(path, layout, limits)?;
    let img = loaded.image;
    let hash = crate::bake::run::content_hash(&img);
    if layout == Layout::Equirect {
        return Ok((img, path.display().to_string(), hash));
    }
    let texels = (img.width() * img.height()) as f64;
    let h = (((texels / 2.0).sqrt() as usize).max(1) + 1) & !1;
    let eq = resample::resample(&img, layout, Layout::Equirect, 2 * h.max(2), h.max(2), None).with_path(path)?;
    Ok((
        eq,
        format!("{} (resampled from {:?} to {}x{} equirect)", path.display(), layout, 2 * h.max(2), h.max(2)),
        hash,
    ))
}

fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, CliError> {
    match threads {
        None => Ok(f()),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| CliError::Usage(format!("--threads {n}: {e}")))?;
            Ok(pool.install(f))
        }
    }
}

fn save_image(path: &Path, img: &HdrImage) -> Result<(), Error> {
    crate::io::save(path, img, &SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() })
}

fn trace_options(e: &EnvArgs, strategy: LightStrategy) -> TraceOptions {
    TraceOptions {
        strategy,
        env_filter: e.env_filter,
        masking: e.masking.into(),
        sampler: e.sampler,
        adaptive: e.adaptive,
        caustics: e.caustics,
    }
}

pub fn run_render(a: &RenderArgs) -> CliResult {
    let mut inputs: Vec<PathBuf> = vec![a.env.scene.clone()];
    inputs.extend(a.env.hdri.clone());
    if let Some(dir) = &a.bake {
        inputs
            .extend(crate::bake::run::product_names(crate::bake::run::MAX_MIP_COUNT).into_iter().map(|n| dir.join(n)));
    }
    if let Some(out) = &a.out {
        check_outputs(&super::paths(&inputs), &[out])?;
        check_extension(out, &["exr", "hdr", "png"], "a render")?;
    }
    let scene = load_scene(&a.env)?;
    let (env, env_name, env_hash) = load_env_equirect(a.env.hdri.as_deref(), a.env.layout, &a.env.limits.limits())?;
    let options = trace_options(&a.env, a.strategy);
    let bar = Bar::new();
    if a.json {
        bar.0.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let scene_path = a.env.scene.clone();
    #[cfg(feature = "gpu")]
    if a.device == DeviceArg::Gpu {
        return run_render_gpu(a, &scene, &env, &env_name, &env_hash, options);
    }
    let outcome = with_threads(a.env.threads, || -> Result<_, CliError> {
        let tracer = Tracer::new(&scene, &env, options);
        let (render, products_source) = match a.shading {
            ShadingArg::Path => (tracer.render(a.spp, a.seed, &bar).with_path(&scene_path)?, None),
            ShadingArg::SplitSum => {
                let products = split_sum_products(a, &scene, &env, &env_hash)?;
                let r = tracer
                    .render_split_sum(&products, a.spp, a.seed, &bar)
                    .map_err(|k| Error::new(a.bake.as_deref().unwrap_or(&scene_path), k))?;
                (r, Some(products.source.clone()))
            }
        };
        Ok((tracer.notes().to_vec(), tracer.setup_seconds(), render, products_source))
    })??;
    bar.0.finish_and_clear();
    let (notes, setup_seconds, render, products_source) = outcome;
    let extra = json!({
        "split_sum_products": products_source,
        "threads": a.env.threads.unwrap_or_else(rayon::current_num_threads),
        "non_finite_samples": render.non_finite_samples,
        "adaptive": a.env.adaptive,
        "caustics": a.env.caustics,
        "light_paths": render.light_paths,
        "samples_per_pixel": render.samples_per_pixel,
    });
    report_render(a, &render, &notes, setup_seconds, &env_name, None, extra)
}

/// Save and print a finished render (both devices): `--json` or a summary with the plan.
/// `device` is `None` for the CPU tracer; `extra` holds device-specific JSON keys.
fn report_render(
    a: &RenderArgs,
    render: &crate::trace::Render,
    notes: &[crate::trace::render::PlanNote],
    setup_seconds: f64,
    env_name: &str,
    device: Option<&str>,
    extra: serde_json::Value,
) -> CliResult {
    if let Some(out) = &a.out {
        save_image(out, &render.image)?;
    }
    let mode = match a.shading {
        ShadingArg::Path => a.strategy.name(),
        ShadingArg::SplitSum => "split-sum",
    };
    if a.json {
        let mut v = json!({
            "spp": render.spp,
            "seconds": render.seconds,
            "samples_per_second": render.samples_per_second,
            "mean": render.mean(),
            "mean_rgb": render.mean_rgb(),
            "strategy": a.strategy,
            "sampler": a.env.sampler,
            "shading": match a.shading { ShadingArg::Path => "path", ShadingArg::SplitSum => "split-sum" },
            "setup_seconds": setup_seconds,
            "width": render.image.width(),
            "height": render.image.height(),
            "env": env_name,
            "plan": notes,
        });
        if let (Some(map), serde_json::Value::Object(more)) = (v.as_object_mut(), extra) {
            map.extend(more);
        }
        if let (Some(map), Some(d)) = (v.as_object_mut(), device) {
            map.insert("device".into(), json!(d));
        }
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        let how = match device {
            None => format!(", {mode} in"),
            Some(d) => format!(" on {d},"),
        };
        println!(
            "{}: {}x{} at {} spp{how} {:.3} s ({:.3} M samples/s), mean {:.5}{}",
            a.env.scene.display(),
            render.image.width(),
            render.image.height(),
            render.spp,
            render.seconds,
            render.samples_per_second / 1e6,
            render.mean(),
            a.out.as_ref().map(|o| format!(" -> {}", o.display())).unwrap_or_default()
        );
        for n in notes {
            println!("  {:<32} {:<8} {}", n.component, if n.used { "used" } else { "skipped" }, n.reason);
        }
        if let Some(spread) = render.samples_per_pixel {
            println!(
                "  samples per pixel: a pilot of {} each, then {} to {} by the pilot's relative error (at the cost of {} each)",
                spread.pilot, spread.min, spread.max, render.spp
            );
        }
        if render.light_paths > 0 {
            println!(
                "  caustics: {} light paths, connected to the camera and weighed against the camera paths",
                render.light_paths
            );
        }
        if render.non_finite_samples > 0 {
            println!("  warning: {} non-finite path samples were dropped", render.non_finite_samples);
        }
    }
    Ok(())
}

fn split_sum_products(a: &RenderArgs, scene: &Scene, env: &HdrImage, env_hash: &str) -> Result<SplitSum, CliError> {
    Ok(match &a.bake {
        Some(dir) => SplitSum::load_dir(dir, Some(env_hash))?,
        None => {
            let needs = SceneNeeds::from_scene(scene);
            SplitSum::from_baked(
                &bake(env, Layout::Equirect, Some(&needs), &BakeOptions::default(), &Silent::default())
                    .with_path(&a.env.scene)?,
            )
        }
    })
}

#[cfg(feature = "gpu")]
fn run_render_gpu(
    a: &RenderArgs,
    scene: &Scene,
    env: &HdrImage,
    env_name: &str,
    env_hash: &str,
    options: TraceOptions,
) -> CliResult {
    use crate::gpu::{tracer::GpuTracer, Context};
    let ctx = std::sync::Arc::new(Context::new().map_err(|e| CliError::Usage(e.to_string()))?);
    let device = ctx.describe();
    let t0 = std::time::Instant::now();
    let mut tracer = GpuTracer::new(ctx, scene, env, options)
        .map_err(|e| Error::new(&a.env.scene, crate::ErrorKind::Invalid(e.to_string())))?;
    let setup_seconds = t0.elapsed().as_secs_f64();
    let render = match a.shading {
        ShadingArg::Path => tracer.render(a.spp, a.seed),
        ShadingArg::SplitSum => {
            let products = split_sum_products(a, scene, env, env_hash)?;
            tracer.set_split_sum(&products).map_err(|e| {
                Error::new(a.bake.as_deref().unwrap_or(&a.env.scene), crate::ErrorKind::Invalid(e.to_string()))
            })?;
            tracer.render_split_sum(a.spp, a.seed)?
        }
    };
    report_render(a, &render, tracer.notes(), setup_seconds, env_name, Some(&device), json!({}))
}

pub fn run_converge(a: &ConvergeArgs) -> CliResult {
    if a.strategies.is_empty() {
        return Err(CliError::Usage("--strategies: give at least one".into()));
    }
    let inputs: Vec<&Path> =
        [Some(a.env.scene.as_path()), a.env.hdri.as_deref(), a.reference.as_deref()].into_iter().flatten().collect();
    let outputs: Vec<&Path> = [Some(a.out.as_path()), a.csv.as_deref(), a.plot.as_deref(), a.save_reference.as_deref()]
        .into_iter()
        .flatten()
        .collect();
    check_outputs(&inputs, &outputs)?;
    check_extension(&a.out, &["json"], "the report")?;
    if let Some(p) = &a.csv {
        check_extension(p, &["csv"], "the rows")?;
    }
    if let Some(p) = &a.plot {
        check_extension(p, &["png"], "the plot")?;
    }
    if let Some(p) = &a.save_reference {
        check_extension(p, &["exr", "hdr"], "the reference")?;
    }
    let scene = load_scene(&a.env)?;
    let (env, _, _) = load_env_equirect(a.env.hdri.as_deref(), a.env.layout, &a.env.limits.limits())?;
    let bar = Bar::new();
    let scene_path = a.env.scene.clone();
    let report = with_threads(a.env.threads, || -> Result<_, CliError> {
        // One light per light sampler for the map, shared by the reference and every run.
        let mut lights = crate::trace::render::LightCache::default();
        let (reference, info) = match (&a.reference, a.reference_spp) {
            (Some(path), _) => {
                let loaded = crate::io::load(path, &a.env.limits.limits())?;
                let bad = loaded.image.pixels().iter().filter(|p| !p.iter().all(|c| c.is_finite())).count() as u64;
                check_finite(
                    path,
                    bad,
                    loaded.image.pixels().len() as u64,
                    a.skip_non_finite,
                    " in the reference: no relMSE can be scored against them (--skip-non-finite leaves them out)",
                )?;
                (
                    loaded.image,
                    ReferenceInfo {
                        source: path.display().to_string(),
                        spp: None,
                        seconds: None,
                        strategy: None,
                        noise_relmse: None,
                    },
                )
            }
            (None, Some(spp)) => {
                bar.0.set_message("reference");
                render_reference_with(
                    &scene,
                    &env,
                    trace_options(&a.env, LightStrategy::Mis),
                    spp,
                    a.seed,
                    &Silent::default(),
                    &mut lights,
                )
                .with_path(&scene_path)?
            }
            (None, None) => return Err(CliError::Usage("give --reference FILE or --reference-spp N".into())),
        };
        if let Some(p) = &a.save_reference {
            save_image(p, &reference)?;
        }
        let opts = ConvergeOptions {
            strategies: a.strategies.clone(),
            samplers: a.samplers.clone(),
            max_seconds: a.max_seconds,
            seed: a.seed,
            trace: trace_options(&a.env, LightStrategy::Mis),
            max_spp: a.max_spp.max(1),
        };
        let path_for_errors = a.reference.clone().unwrap_or_else(|| scene_path.clone());
        converge(&scene, &env, &reference, info, &opts, &bar, &mut lights, &|_| {})
            .with_path(&path_for_errors)
            .map_err(CliError::from)
    })??;
    bar.0.finish_and_clear();
    let text = serde_json::to_string_pretty(&report).expect("json");
    crate::io::write_atomic(&a.out, text.as_bytes())?;
    if let Some(csv) = &a.csv {
        crate::io::write_atomic(csv, report.csv().as_bytes())?;
    }
    if let Some(plot) = &a.plot {
        let png = crate::plot::loglog_png(
            &format!(
                "relMSE vs time: {}",
                a.env.scene.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default()
            ),
            "seconds",
            "relMSE",
            &report.series(),
            900,
            600,
        )
        .map_err(|e| Error::new(plot, crate::ErrorKind::Invalid(e.to_string())))?;
        crate::io::write_atomic(plot, &png)?;
    }
    if let Some(n) = report.reference.noise_relmse {
        println!("reference: {} spp, own noise relMSE {:.3e}", report.reference.spp.unwrap_or(0), n);
    }
    println!(
        "{:<22} {:>10} {:>10} {:>12} {:>14} {:>12} {:>9}",
        "strategy", "M paths/s", "seconds", "relMSE", "relMSE x s", "efficiency", "vs first"
    );
    let baseline = report.strategies.first().map_or(1.0, |s| s.efficiency());
    for s in &report.strategies {
        println!(
            "{:<22} {:>10.3} {:>10.3} {:>12.4e} {:>14.4e} {:>12.4e} {:>8.2}x",
            run_label(s.strategy, s.sampler),
            s.samples_per_second / 1e6,
            s.seconds_at_budget,
            s.relmse_at_budget,
            s.relmse_at_budget * s.seconds_at_budget,
            s.efficiency(),
            s.efficiency() / baseline.max(1e-300)
        );
    }
    Ok(())
}

pub fn run_compare(a: &CompareArgs) -> CliResult {
    if let Some(h) = &a.heatmap {
        check_outputs(&[&a.a, &a.b], &[h])?;
        check_extension(h, &["png"], "the heatmap")?;
    }
    let limits = a.limits.limits();
    let test = crate::io::load(&a.a, &limits)?.image;
    let reference = crate::io::load(&a.b, &limits)?.image;
    let e = compare(&test, &reference)
        .map_err(|m| Error::new(&a.a, crate::ErrorKind::Invalid(format!("against {}: {m}", a.b.display()))))?;
    let skip_hint = " (--skip-non-finite leaves them out of the metrics)";
    check_finite(&a.a, e.non_finite_pixels, e.pixels, a.skip_non_finite, skip_hint)?;
    check_finite(&a.b, e.non_finite_reference_pixels, e.pixels, a.skip_non_finite, skip_hint)?;
    if e.compared_pixels == 0 {
        return Err(Error::new(
            &a.a,
            crate::ErrorKind::Invalid(format!(
                "no pixel is finite in both this and {}: nothing to compare",
                a.b.display()
            )),
        )
        .into());
    }
    let ppd = a.ppd.map_or_else(crate::trace::flip::default_pixels_per_degree, |p| p as f32);
    if !(ppd > 0.0 && ppd <= 1000.0) {
        return Err(CliError::Usage(format!("--ppd {ppd} is not in (0, 1000]")));
    }
    let flip = crate::trace::flip::hdr_flip(&test, &reference, ppd)
        .map_err(|m| Error::new(&a.a, crate::ErrorKind::Invalid(format!("against {}: {m}", a.b.display()))))?;
    if let Some(path) = &a.heatmap {
        let (w, h, rgb) = match a.metric {
            CompareMetric::Relmse => heatmap(&test, &reference).map_err(|m| Error::new(&a.a, m))?,
            CompareMetric::Flip => (flip.width, flip.height, flip.magma_rgb()),
        };
        let img = image::RgbImage::from_raw(w as u32, h as u32, rgb).expect("sized");
        img.save_with_format(path, image::ImageFormat::Png)
            .map_err(|err| Error::new(path, crate::ErrorKind::Invalid(err.to_string())))?;
    }
    if a.json {
        let heatmap_scale = match a.metric {
            CompareMetric::Relmse => format!(
                "log10 per-pixel relMSE from {} to {}, inferno; magenta = non-finite",
                HEATMAP_LOG10_RANGE.0, HEATMAP_LOG10_RANGE.1
            ),
            CompareMetric::Flip => "HDR-FLIP error from 0 to 1, magma".to_string(),
        };
        let v = json!({
            "rmse": e.rmse, "relmse": e.relmse, "mean_abs_error": e.mean_abs_error, "max_abs_error": e.max_abs_error,
            "non_finite_pixels": e.non_finite_pixels, "non_finite_reference_pixels": e.non_finite_reference_pixels,
            "compared_pixels": e.compared_pixels, "pixels": e.pixels,
            "flip": flip,
            "metric": format!("{:?}", a.metric).to_lowercase(),
            "heatmap": a.heatmap.as_ref().map(|p| p.display().to_string()),
            "heatmap_scale": heatmap_scale,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        let flip_text = format!(
            "HDR-FLIP mean {:.4} (median {:.4}, max {:.4}; {} exposures {:.2} to {:.2}, {:.1} ppd)",
            flip.mean, flip.median, flip.max, flip.exposures, flip.start_exposure, flip.stop_exposure, ppd
        );
        let rel_text = format!(
            "RMSE {:.6e}, relMSE {:.6e}, mean abs {:.6e}, max abs {:.6e}, non-finite pixels {}",
            e.rmse, e.relmse, e.mean_abs_error, e.max_abs_error, e.non_finite_pixels
        );
        let (first, second) = match a.metric {
            CompareMetric::Relmse => (rel_text, flip_text),
            CompareMetric::Flip => (flip_text, rel_text),
        };
        println!("{} vs {}: {first}; {second}", a.a.display(), a.b.display());
    }
    Ok(())
}
