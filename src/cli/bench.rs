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
    /// Distribution build time, samples/s (CDF and alias) and pdf evaluations/s, with the
    /// machine's memory copy bandwidth measured in the same run
    Sampling(SamplingBenchArgs),
    /// Path-tracing throughput (camera paths/s) per strategy for a scene, with camera-ray-only
    /// tracing of the same scene as the baseline
    Trace(TraceBenchArgs),
    /// The app's per-map work with a large map: load (decode, statistics, display copy), the
    /// tone-map pass a look change costs, each projection, against a bare decode
    App(AppBenchArgs),
    /// The app's live preview worker (progressive accumulation with read-back, tone mapping and
    /// split-sum difference for display) on the GPU and the CPU, against one-shot renders of
    /// the same scene on the same device
    Preview(PreviewBenchArgs),
}

#[derive(Debug, clap::Args)]
pub struct PreviewBenchArgs {
    /// Built-in scene (balls, grid, furnace)
    #[arg(long, default_value = "balls")]
    pub scene: String,
    /// Compute seconds of accumulation per device
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Events of the simulated orbit drag after the accumulation (60 a second, 0.8 degrees
    /// each, as a 2 px mouse move turns the Preview's orbit): the latency is from the last
    /// event to the worker publishing that view
    #[arg(long, default_value_t = 50)]
    pub drag_events: u32,
    #[arg(long)]
    pub json: bool,
}

/// What a simulated orbit drag measured.
struct OrbitLatency {
    /// From the last drag event to the worker publishing its view (the UI uploads it on its
    /// next frame).
    release_to_final_seconds: f64,
    /// Views the worker started an accumulation for during the drag and after it.
    views_rendered: u64,
    /// Images published from the first drag event to the final view.
    images_published: u64,
}

/// Drag the orbit of `request`'s scene with `events` events at 60 Hz, then wait for the view
/// of the last one.
fn orbit_drag(
    preview: &mut crate::model::preview::Preview,
    request: &crate::model::preview::PreviewRequest,
    env: &std::sync::Arc<crate::image::HdrImage>,
    events: u32,
) -> Result<OrbitLatency, CliError> {
    use crate::model::preview::Orbit;
    let status = |p: &crate::model::preview::Preview| {
        p.status.lock().map(|s| (s.views, s.version, s.shown_serial)).map_err(|_| CliError::Usage("poisoned".into()))
    };
    let (views0, version0, _) = status(preview)?;
    let mut orbit = Orbit::from_scene(&request.scene);
    let base = request.scene.clone();
    let mut last_sent = Instant::now();
    for _ in 0..events.max(1) {
        orbit.yaw_deg += 0.8;
        let r = crate::model::preview::PreviewRequest { scene: orbit.apply(&base), ..request.clone() };
        preview.request(&r, 1, env);
        last_sent = Instant::now();
        std::thread::sleep(std::time::Duration::from_micros(16_667));
    }
    let target = preview.serial();
    loop {
        let (views, version, shown) = status(preview)?;
        if shown == target && version > version0 {
            return Ok(OrbitLatency {
                release_to_final_seconds: last_sent.elapsed().as_secs_f64(),
                views_rendered: views - views0,
                images_published: version - version0,
            });
        }
        if last_sent.elapsed().as_secs_f64() > 60.0 {
            return Err(CliError::Usage("the preview never showed the drag's last view".into()));
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

#[derive(Debug, clap::Args)]
pub struct AppBenchArgs {
    /// EXR to open (default: the embedded HDRI upsampled to --size, written to a temporary file)
    #[arg(long)]
    pub file: Option<PathBuf>,
    #[arg(long, default_value = "8192x4096")]
    pub size: String,
    #[command(flatten)]
    pub limits: LimitArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchDevice {
    Cpu,
    #[cfg(feature = "gpu")]
    Gpu,
    #[cfg(feature = "gpu")]
    Both,
}

#[derive(Debug, clap::Args)]
pub struct TraceBenchArgs {
    /// Scene JSON (default: assets/scenes/balls.json, embedded)
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Environment map (default: the embedded HDRI)
    #[arg(long)]
    pub hdri: Option<PathBuf>,
    /// Samples per pixel of each timed render
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    /// Timed repetitions (the median is reported)
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: BenchDevice,
    /// Comma-separated samplers the CPU rows run with (the GPU tracer runs independent)
    #[arg(long, value_delimiter = ',', default_value = "independent,sobol", value_parser = super::trace::parse_sampler)]
    pub samplers: Vec<crate::trace::SamplerKind>,
    /// Comma-separated adaptive-sampling settings the CPU rows run with (on, off): each row
    /// per setting; the first is the baseline of the ratios
    #[arg(long, value_delimiter = ',', default_value = "on,off", value_parser = clap::builder::BoolishValueParser::new())]
    pub adaptive: Vec<bool>,
    /// Comma-separated caustic light-tracing settings the CPU mis rows run with (on, off): a
    /// mis row per setting (the other strategies never light-trace)
    #[arg(long, value_delimiter = ',', default_value = "on,off", value_parser = clap::builder::BoolishValueParser::new())]
    pub caustics: Vec<bool>,
    /// Also score each CPU row against an MIS reference of this many spp rendered in the same
    /// run: relMSE, relMSE x seconds and its ratio to the first row (mis, independent)
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=super::MAX_SPP as i64))]
    pub reference_spp: Option<u32>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
}

#[derive(Debug, clap::Args)]
pub struct SamplingBenchArgs {
    /// Map size WxH (the embedded HDRI resampled to it); ignored with --file
    #[arg(long, default_value = "8192x4096")]
    pub size: String,
    /// Equirect map to use instead of the resampled default
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Samples and pdf evaluations per measurement
    #[arg(long, default_value_t = 20_000_000)]
    pub n: usize,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: LimitArgs,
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
        BenchTarget::Sampling(sa) => run_sampling(sa),
        BenchTarget::Trace(t) => run_trace(t),
        BenchTarget::App(a) => run_app_bench(a),
        BenchTarget::Preview(p) => run_preview_bench(p),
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
            let dir = tempfile::Builder::new()
                .prefix("envscope-bench")
                .tempdir()
                .map_err(|e| CliError::Usage(format!("cannot make a temporary folder: {e}")))?;
            let path = dir.path().join(format!("bench_{w}x{h}.exr"));
            let src = crate::io::load_default().image.sanitized().0;
            let t = Instant::now();
            let big = resample::resample(&src, Layout::Equirect, Layout::Equirect, w, h, Some(1)).with_path(&path)?;
            let opts = SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() };
            crate::io::save(&path, &big, &opts)?;
            eprintln!(
                "made {} ({:.1} MB) in {:.2} s",
                path.display(),
                std::fs::metadata(&path).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0),
                t.elapsed().as_secs_f64()
            );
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

/// Copy bandwidth in bytes/s (read + write counted), best of a few copies of `bytes`.
fn copy_bandwidth(bytes: usize) -> f64 {
    use rayon::prelude::*;
    let src = vec![1u8; bytes];
    let mut dst = vec![0u8; bytes];
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        dst.par_chunks_mut(1 << 22).zip(src.par_chunks(1 << 22)).for_each(|(d, s)| d.copy_from_slice(s));
        best = best.min(t.elapsed().as_secs_f64());
    }
    std::hint::black_box(&dst);
    2.0 * bytes as f64 / best
}

fn run_sampling(a: &SamplingBenchArgs) -> CliResult {
    use crate::sampling::{self, Backend, EnvSampler, Strategy};
    use rayon::prelude::*;
    let img = match &a.file {
        Some(p) => crate::io::load(p, &a.limits.limits())?.image,
        None => {
            let (w, h) = parse_size(&a.size)?;
            let src = crate::io::load_default().image.sanitized().0;
            resample::resample(&src, Layout::Equirect, Layout::Equirect, w, h, Some(1))
                .map_err(|k| CliError::Usage(k.to_string()))?
        }
    };
    let (w, h) = (img.width(), img.height());
    let image_bytes = w * h * 12;
    let bandwidth = copy_bandwidth(image_bytes);
    // The build must at least read the image once.
    let bound = image_bytes as f64 / (bandwidth / 2.0);
    let build = |backend| {
        let mut best = f64::INFINITY;
        let mut s = None;
        for _ in 0..3 {
            let t = Instant::now();
            let smp = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, backend);
            best = best.min(t.elapsed().as_secs_f64());
            s = Some(smp);
        }
        (s.expect("built"), best)
    };
    let (cdf, cdf_build) = build(Backend::Cdf);
    let (alias, alias_build) = build(Backend::Alias);
    let n = a.n.max(1);
    let rate = |f: &(dyn Fn(usize) -> f64 + Sync)| {
        let t = Instant::now();
        let chunks = n.div_ceil(sampling::CHUNK);
        let acc: f64 = (0..chunks).into_par_iter().map(f).sum();
        std::hint::black_box(acc);
        n as f64 / t.elapsed().as_secs_f64()
    };
    let sample_rate = |s: &EnvSampler| {
        rate(&|c| {
            let mut rng = sampling::rng_for(7, c as u64);
            let count = sampling::CHUNK.min(n - c * sampling::CHUNK);
            (0..count).map(|_| s.sample(sampling::next_2d(&mut rng)).pdf as f64).sum()
        })
    };
    let cdf_rate = sample_rate(&cdf);
    let alias_rate = sample_rate(&alias);
    // Same-run baseline: uniform sphere sampling does the same RNG and trigonometry work with
    // no table access, so the ratio shows what the tables cost.
    let uniform = EnvSampler::build(&img, Layout::Equirect, Strategy::Uniform, Backend::Cdf);
    let uniform_rate = sample_rate(&uniform);
    let pdf_rate = rate(&|c| {
        let mut rng = sampling::rng_for(9, c as u64);
        let count = sampling::CHUNK.min(n - c * sampling::CHUNK);
        (0..count)
            .map(|_| {
                let u = sampling::next_2d(&mut rng);
                let d = sampling::warp::sample_uniform_sphere([u[0] as f32, u[1] as f32]);
                cdf.pdf(d) as f64
            })
            .sum()
    });
    let threads = rayon::current_num_threads();
    let b = batch_rates(&img, &cdf, &alias, &uniform, n);
    if a.json {
        println!(
            "{}",
            json!({"width": w, "height": h, "threads": threads,
                   "batch_samples_per_second": b.samples, "batch_alias_samples_per_second": b.alias_samples,
                   "batch_uniform_samples_per_second": b.uniform_samples,
                   "batch_pdf_per_second": b.pdf_at_samples, "batch_pdf_uniform_directions_per_second": b.pdf_uniform,
                   "batch_eval_per_second": b.eval, "batch_copy_per_second": b.copy,
                   "batch_pdf_gather_floor_per_second": b.pdf_gather_floor,
                   "batch_eval_gather_floor_per_second": b.eval_gather_floor,
                   "copy_bandwidth_gb_s": bandwidth / 1e9, "bandwidth_bound_seconds": bound,
                   "cdf_build_seconds": cdf_build, "alias_build_seconds": alias_build,
                   "cdf_build_over_bound": cdf_build / bound, "alias_build_over_bound": alias_build / bound,
                   "cdf_samples_per_second": cdf_rate, "alias_samples_per_second": alias_rate,
                   "uniform_samples_per_second": uniform_rate,
                   "pdf_per_second": pdf_rate, "n": n})
        );
    } else {
        println!("map             {w}x{h} ({:.0} MB linear RGB), {threads} threads", image_bytes as f64 / 1e6);
        println!(
            "copy bandwidth  {:.2} GB/s -> reading the map once takes {:.4} s (the bound)",
            bandwidth / 1e9,
            bound
        );
        println!(
            "build (env)     CDF {:.4} s ({:.1}x the bound), alias {:.4} s ({:.1}x)",
            cdf_build,
            cdf_build / bound,
            alias_build,
            alias_build / bound
        );
        println!(
            "sampling        CDF {:.2} M/s, alias {:.2} M/s (baseline uniform sphere {:.2} M/s: CDF {:.2}x, \
                 alias {:.2}x of it)",
            cdf_rate / 1e6,
            alias_rate / 1e6,
            uniform_rate / 1e6,
            cdf_rate / uniform_rate,
            alias_rate / uniform_rate
        );
        println!("pdf             {:.2} M/s", pdf_rate / 1e6);
        println!(
            "batch sampling  CDF {:.2} M/s, alias {:.2} M/s (baseline uniform sphere {:.2} M/s: CDF {:.2}x of it; \
             {:.2}x the scalar CDF rate above)",
            b.samples / 1e6,
            b.alias_samples / 1e6,
            b.uniform_samples / 1e6,
            b.samples / b.uniform_samples,
            b.samples / cdf_rate
        );
        println!(
            "batch pdf       {:.2} M/s at drawn samples, {:.2} M/s at uniform directions ({:.2}x the scalar pdf \
             rate above); eval (bilinear) {:.2} M/s; baseline reading x,y,z and writing one float {:.2} M/s",
            b.pdf_at_samples / 1e6,
            b.pdf_uniform / 1e6,
            b.pdf_uniform / pdf_rate,
            b.eval / 1e6,
            b.copy / 1e6
        );
        println!(
            "memory floors   a table read per drawn direction {:.2} M/s (batch pdf {:.2}x of it); the four \
             footprint texels of each {:.2} M/s (batch eval {:.2}x of it)",
            b.pdf_gather_floor / 1e6,
            b.pdf_at_samples / b.pdf_gather_floor,
            b.eval_gather_floor / 1e6,
            b.eval / b.eval_gather_floor
        );
    }
    Ok(())
}

/// Throughput of the batch calls (lanes per second), with uniform numbers made beforehand (as
/// Mitsuba's harness does): median of three runs after a warm-up.
struct BatchRates {
    samples: f64,
    alias_samples: f64,
    uniform_samples: f64,
    /// pdf at the directions the CDF sampler drew.
    pdf_at_samples: f64,
    pdf_uniform: f64,
    eval: f64,
    /// Reading three floats and writing one per lane: the memory floor under pdf and eval.
    copy: f64,
    /// One f32 per lane read from a table of one per texel at the drawn direction's texel
    /// (indices made beforehand, reads prefetched ahead): the table traffic of a batch pdf
    /// without its classification.
    pdf_gather_floor: f64,
    /// The four RGB texels of each lane's bilinear footprint read from the map (offsets made
    /// beforehand, rows prefetched ahead) and summed: the map traffic of a batch eval without
    /// its arithmetic.
    eval_gather_floor: f64,
}

/// Lanes between a gather floor's prefetch and its read.
const FLOOR_PREFETCH_DISTANCE: usize = 512;

/// Flat texel index (`y * w + x`) and bilinear footprint (`[x0, x1, y0, y1]`) of every lane's
/// direction: the texel by [`crate::mapping::equirect::texel_f32`] (its f32 answer; a floor need
/// not settle the lanes on an edge), the footprint by the taps `EnvLight::eval` reads.
fn floor_indices(x: &[f32], y: &[f32], z: &[f32], w: usize, h: usize) -> (Vec<u32>, Vec<[u32; 4]>) {
    use rayon::prelude::*;
    (0..x.len())
        .into_par_iter()
        .map(|i| {
            let d = glam::Vec3::new(x[i], y[i], z[i]);
            let (tx, ty, _) = crate::mapping::equirect::texel_f32(d, w as u32, h as u32);
            let uv = crate::mapping::equirect::dir_to_uv_fast(d);
            let (x0, x1, y0, y1, _, _) = crate::trace::env::bilinear_taps_u32(uv.x, uv.y, w as u32, h as u32);
            (ty * w as u32 + tx, [x0, x1, y0, y1])
        })
        .unzip()
}

/// `out[i] = table[idx[i]]` with the read prefetched [`FLOOR_PREFETCH_DISTANCE`] lanes ahead.
fn gather_floor(table: &[f32], idx: &[u32], out: &mut [f32]) {
    use crate::sampling::batch::prefetch_line;
    for i in 0..out.len() {
        if let Some(&ahead) = idx.get(i + FLOOR_PREFETCH_DISTANCE) {
            prefetch_line(&table[ahead as usize]);
        }
        out[i] = table[idx[i] as usize];
    }
}

/// The sum of each lane's four footprint texels, rows prefetched [`FLOOR_PREFETCH_DISTANCE`]
/// lanes ahead.
fn footprint_floor(pixels: &[[f32; 3]], w: usize, taps: &[[u32; 4]], out: &mut [[f32; 3]]) {
    use crate::sampling::batch::prefetch_line;
    let at = |x: u32, y: u32| y as usize * w + x as usize;
    for i in 0..out.len() {
        if let Some(&[x0, _, y0, y1]) = taps.get(i + FLOOR_PREFETCH_DISTANCE) {
            prefetch_line(&pixels[at(x0, y0)]);
            prefetch_line(&pixels[at(x0, y1)]);
        }
        let [x0, x1, y0, y1] = taps[i];
        let (a, b, c, d) = (pixels[at(x0, y0)], pixels[at(x1, y0)], pixels[at(x0, y1)], pixels[at(x1, y1)]);
        out[i] = [0, 1, 2].map(|k| (a[k] + b[k]) + (c[k] + d[k]));
    }
}

fn batch_rates(
    img: &crate::HdrImage,
    cdf: &crate::sampling::EnvSampler,
    alias: &crate::sampling::EnvSampler,
    uniform: &crate::sampling::EnvSampler,
    n: usize,
) -> BatchRates {
    use crate::sampling::{self, batch::DirectionBatch};
    use rayon::prelude::*;
    let mut u0 = vec![0.0f64; n];
    let mut u1 = vec![0.0f64; n];
    u0.par_chunks_mut(sampling::CHUNK).zip(u1.par_chunks_mut(sampling::CHUNK)).enumerate().for_each(|(c, (a, b))| {
        let mut rng = sampling::rng_for(7, c as u64);
        for (x, y) in a.iter_mut().zip(b.iter_mut()) {
            [*x, *y] = sampling::next_2d(&mut rng);
        }
    });
    let rate = |f: &mut dyn FnMut()| {
        f();
        let mut times: Vec<f64> = (0..3)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        n as f64 / times[1]
    };
    let mut drawn = DirectionBatch::zeroed(n);
    let mut scratch = DirectionBatch::zeroed(n);
    let alias_samples = rate(&mut || alias.sample_batch(&u0, &u1, &mut scratch));
    let uniform_samples = rate(&mut || uniform.sample_batch(&u0, &u1, &mut scratch));
    let samples = rate(&mut || cdf.sample_batch(&u0, &u1, &mut drawn));
    let mut pdf = vec![0.0f32; n];
    let pdf_at_samples = rate(&mut || cdf.pdf_batch(&drawn.x, &drawn.y, &drawn.z, &mut pdf));
    let pdf_uniform = rate(&mut || cdf.pdf_batch(&scratch.x, &scratch.y, &scratch.z, &mut pdf));
    let light = crate::trace::env::EnvLight::new(img, 1.0, 0.0, crate::trace::env::EnvFilter::Bilinear, None);
    let mut rgb = vec![[0.0f32; 3]; n];
    let eval = rate(&mut || light.eval_batch(&drawn.x, &drawn.y, &drawn.z, &mut rgb));
    let copy = rate(&mut || {
        pdf.par_iter_mut()
            .zip(drawn.x.par_iter().zip(drawn.y.par_iter().zip(drawn.z.par_iter())))
            .for_each(|(p, (x, (y, z)))| *p = x + y + z)
    });
    let (w, h) = (img.width(), img.height());
    let (texel_index, footprints) = floor_indices(&drawn.x, &drawn.y, &drawn.z, w, h);
    let table: Vec<f32> = img.pixels().par_iter().map(|p| p[1]).collect();
    let chunk = sampling::batch::PARALLEL_CHUNK;
    let pdf_gather_floor = rate(&mut || {
        pdf.par_chunks_mut(chunk).zip(texel_index.par_chunks(chunk)).for_each(|(o, i)| gather_floor(&table, i, o))
    });
    drop(table);
    let eval_gather_floor = rate(&mut || {
        rgb.par_chunks_mut(chunk)
            .zip(footprints.par_chunks(chunk))
            .for_each(|(o, t)| footprint_floor(img.pixels(), w, t, o))
    });
    std::hint::black_box((&pdf, &rgb, &scratch));
    BatchRates {
        samples,
        alias_samples,
        uniform_samples,
        pdf_at_samples,
        pdf_uniform,
        eval,
        copy,
        pdf_gather_floor,
        eval_gather_floor,
    }
}

/// The balls scene, embedded so `bench trace` runs from any folder.
pub(crate) const BALLS_SCENE: &str = include_str!("../../assets/scenes/balls.json");

fn run_trace(a: &TraceBenchArgs) -> CliResult {
    use crate::progress::Silent;
    use crate::scene::Scene;
    use crate::trace::{LightStrategy, TraceOptions, Tracer};
    let scene = match &a.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::from_json_str(BALLS_SCENE).expect("the embedded balls scene is valid"),
    };
    let (env, env_name, _) = super::trace::load_env_equirect(a.hdri.as_deref(), None, &a.limits.limits())?;
    let mut camera_only = scene.clone();
    camera_only.max_depth = 1;
    let repeat = a.repeat.max(1);
    let mut devices: Vec<serde_json::Value> = Vec::new();
    let mut text = Vec::new();
    #[cfg(feature = "gpu")]
    let run_cpu = matches!(a.device, BenchDevice::Cpu | BenchDevice::Both);
    #[cfg(not(feature = "gpu"))]
    let run_cpu = a.device == BenchDevice::Cpu;
    // Read by the GPU rows (ratio to the CPU) when the gpu feature is on.
    #[cfg_attr(not(feature = "gpu"), allow(unused_variables))]
    let cpu_rates: Vec<f64> = if run_cpu {
        use crate::trace::converge::run_label;
        use crate::trace::SamplerKind;
        let row_label = |strategy, sampler, adaptive: bool, caustics: bool| {
            format!(
                "{}{}{}",
                run_label(strategy, sampler),
                if adaptive { "" } else { ", adaptive off" },
                if caustics || strategy != LightStrategy::Mis { "" } else { ", caustics off" }
            )
        };
        // Median rate and seconds over the repeats, and the first render's image.
        let time = |tracer: &Tracer| -> Result<(f64, f64, crate::image::HdrImage), CliError> {
            let (mut rates, mut seconds, mut first) = (Vec::new(), Vec::new(), None);
            for k in 0..repeat {
                let r = tracer
                    .render(a.spp, 1 + k as u64, &Silent::default())
                    .map_err(|e| CliError::Usage(e.to_string()))?;
                rates.push(r.samples_per_second);
                seconds.push(r.seconds);
                first.get_or_insert(r.image);
            }
            Ok((median(rates), median(seconds), first.expect("one render")))
        };
        let baseline = time(&Tracer::new(&camera_only, &env, TraceOptions::default()))?.0;
        let reference = match a.reference_spp {
            Some(spp) => Some(
                Tracer::new(&scene, &env, TraceOptions::default())
                    .render(spp, 0x5EF, &Silent::default())
                    .map_err(|e| CliError::Usage(e.to_string()))?
                    .image,
            ),
            None => None,
        };
        let samplers = if a.samplers.is_empty() { vec![SamplerKind::Independent] } else { a.samplers.clone() };
        // mis first: the baseline of the relMSE x seconds ratios.
        let strategies = std::iter::once(LightStrategy::Mis)
            .chain(LightStrategy::ALL.into_iter().filter(|s| *s != LightStrategy::Mis));
        let adaptive = if a.adaptive.is_empty() { vec![true] } else { a.adaptive.clone() };
        let caustics = if a.caustics.is_empty() { vec![true] } else { a.caustics.clone() };
        let mut rows = Vec::new();
        for strategy in strategies {
            for &sampler in &samplers {
                for (&adaptive, &caustics) in adaptive.iter().flat_map(|a| {
                    // Only mis light-traces: the other strategies take one row per setting.
                    let n = if strategy == LightStrategy::Mis { caustics.len() } else { 1 };
                    caustics[..n].iter().map(move |c| (a, c))
                }) {
                    let options = TraceOptions { strategy, sampler, adaptive, caustics, ..Default::default() };
                    let (rate, seconds, image) = time(&Tracer::new(&scene, &env, options))?;
                    let relmse = match &reference {
                        Some(r) => Some(
                            crate::trace::compare::compare(&image, r)
                                .map_err(|e| CliError::Usage(e.to_string()))?
                                .relmse,
                        ),
                        None => None,
                    };
                    rows.push((strategy, sampler, adaptive, caustics, rate, seconds, relmse));
                }
            }
        }
        let threads = rayon::current_num_threads();
        text.push(format!(
            "cpu ({threads} threads): baseline (camera rays only, max_depth 1) {:.3} M/s",
            baseline / 1e6
        ));
        if let Some(spp) = a.reference_spp {
            text.push(format!(
                "  relMSE against a {spp}-spp mis render of this run; 'Nx': relMSE x seconds over the first row's (lower is better)"
            ));
        }
        let first_product = rows.first().and_then(|r| r.6.map(|e| e * r.5));
        let first_label = rows.first().map(|r| row_label(r.0, r.1, r.2, r.3)).unwrap_or_default();
        for (strategy, sampler, adaptive, caustics, rate, seconds, relmse) in &rows {
            let error = match relmse {
                Some(e) => format!(
                    "  relMSE {e:.3e}  relMSE x s {:.3e}  ({:.2}x {first_label})",
                    e * seconds,
                    e * seconds / first_product.unwrap_or(1.0).max(1e-300)
                ),
                None => String::new(),
            };
            text.push(format!(
                "  {:<48} {:>9.3} M paths/s  ({:.3}x baseline){error}",
                row_label(*strategy, *sampler, *adaptive, *caustics),
                rate / 1e6,
                rate / baseline
            ));
        }
        devices.push(json!({
            "device": "cpu", "threads": threads, "baseline_camera_rays_per_second": baseline,
            "reference_spp": a.reference_spp,
            "strategies": rows
                .iter()
                .map(|(strategy, sampler, adaptive, caustics, rate, seconds, relmse)| json!({
                    "strategy": strategy,
                    "sampler": sampler,
                    "adaptive": adaptive,
                    "caustics": *caustics && *strategy == LightStrategy::Mis,
                    "paths_per_second": rate,
                    "ratio_to_baseline": rate / baseline,
                    "seconds": seconds,
                    "relmse": relmse,
                    "relmse_seconds": relmse.map(|e| e * seconds),
                    "relmse_seconds_ratio_to_mis": relmse.zip(first_product).map(|(e, f)| e * seconds / f.max(1e-300)),
                }))
                .collect::<Vec<_>>(),
        }));
        // The GPU rows compare against the independent sampler's, in LightStrategy::ALL order.
        LightStrategy::ALL
            .iter()
            .map(|st| {
                rows.iter()
                    .find(|r| r.0 == *st && r.1 == SamplerKind::Independent && r.2 == adaptive[0])
                    .map_or(f64::NAN, |r| r.4)
            })
            .collect()
    } else {
        Vec::new()
    };
    #[cfg(feature = "gpu")]
    if a.device != BenchDevice::Cpu {
        use crate::gpu::{tracer::GpuTracer, Context};
        let ctx = std::sync::Arc::new(Context::new().map_err(|e| CliError::Usage(e.to_string()))?);
        let name = ctx.describe();
        let time = |mut tracer: GpuTracer| -> f64 {
            tracer.render(1, 0); // warm-up: pipeline creation and first submission
            median((0..repeat).map(|k| tracer.render(a.spp, 1 + k as u64).samples_per_second).collect())
        };
        let gpu_err = CliError::Gpu;
        let baseline = time(GpuTracer::new(ctx.clone(), &camera_only, &env, TraceOptions::default()).map_err(gpu_err)?);
        let mut rows = Vec::new();
        for strategy in LightStrategy::ALL {
            rows.push((
                strategy,
                time(
                    GpuTracer::new(ctx.clone(), &scene, &env, TraceOptions { strategy, ..Default::default() })
                        .map_err(gpu_err)?,
                ),
            ));
        }
        text.push(format!("gpu {name}: baseline (camera rays only) {:.3} M/s", baseline / 1e6));
        for (i, (s, r)) in rows.iter().enumerate() {
            let vs_cpu = cpu_rates
                .get(i)
                .filter(|c| c.is_finite())
                .map(|c| format!(", {:.2}x the CPU", r / c))
                .unwrap_or_default();
            text.push(format!(
                "  {:<16} {:>9.3} M paths/s  ({:.3}x baseline{vs_cpu})",
                s.name(),
                r / 1e6,
                r / baseline
            ));
        }
        devices.push(json!({
            "device": "gpu", "adapter": name, "baseline_camera_rays_per_second": baseline,
            "strategies": rows
                .iter()
                .enumerate()
                .map(|(i, (s, r))| json!({
                    "strategy": s,
                    "paths_per_second": r,
                    "ratio_to_baseline": r / baseline,
                    "ratio_to_cpu": cpu_rates.get(i).filter(|c| c.is_finite()).map(|c| r / c),
                }))
                .collect::<Vec<_>>(),
        }));
    }
    if a.json {
        let v = json!({
            "env": env_name, "width": scene.image.width, "height": scene.image.height,
            "max_depth": scene.max_depth, "spp": a.spp,
            "devices": devices,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "{}x{} max_depth {} at {} spp, env {env_name}",
            scene.image.width, scene.image.height, scene.max_depth, a.spp
        );
        for line in text {
            println!("{line}");
        }
    }
    Ok(())
}

fn run_app_bench(a: &AppBenchArgs) -> CliResult {
    use crate::model::display as view;
    use crate::model::jobs::JobProgress;
    use crate::model::map::load_map;
    let dir = tempfile::tempdir().map_err(|e| CliError::Usage(e.to_string()))?;
    let path = match &a.file {
        Some(p) => p.clone(),
        None => {
            let (w, h) = parse_size(&a.size)?;
            let src = crate::io::load_default().image;
            let big = resample::resample(&src, Layout::Equirect, Layout::Equirect, w, h, Some(1))
                .map_err(|e| CliError::Usage(e.to_string()))?;
            let p = dir.path().join("big.exr");
            crate::io::save(&p, &big, &SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() })?;
            p
        }
    };
    let t0 = Instant::now();
    let bare = exr::prelude::read_first_rgba_layer_from_file(
        &path,
        |res, _| (res.width(), vec![[0f32; 4]; res.width() * res.height()]),
        |(w, px), pos, (r, g, b, a): (f32, f32, f32, f32)| px[pos.y() * *w + pos.x()] = [r, g, b, a],
    )
    .map_err(|e| CliError::Usage(format!("{}: bare exr read failed: {e}", path.display())))?;
    let bare_s = t0.elapsed().as_secs_f64();
    drop(bare);
    let t0 = Instant::now();
    let map = load_map(Some(&path), 1, &a.limits.limits(), &JobProgress::default())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let load_s = t0.elapsed().as_secs_f64();
    for (name, s) in &map.stages {
        println!("  load stage {name:<14} {s:.3} s");
    }
    // The statistics, display copy and histogram alone, from the decoded map in memory (the
    // load gathers them from the rows as they are decoded): median of three.
    let mut derive_runs: Vec<f64> = (0..3)
        .map(|_| {
            let t0 = Instant::now();
            std::hint::black_box(crate::model::display::derive(&map.image, map.layout));
            t0.elapsed().as_secs_f64()
        })
        .collect();
    derive_runs.sort_by(f64::total_cmp);
    let look = view::Look::default();
    let t0 = Instant::now();
    let rgba = view::to_rgba8(&map.display.image, Some(&map.display.special), &look);
    let tonemap_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut rows = Vec::new();
    for p in view::Projection::ALL {
        let t0 = Instant::now();
        let (w, h) = if p == view::Projection::Perspective {
            let img = view::perspective(&map.display.image, &view::LookAround::default(), 640, 400);
            let _ = view::to_rgba8(&img, None, &look);
            (640, 400)
        } else {
            let (img, special) = view::project_flat(&map.display, p);
            let _ = view::to_rgba8(&img, Some(&special), &look);
            (img.width(), img.height())
        };
        rows.push((p.name(), w, h, t0.elapsed().as_secs_f64() * 1e3));
    }
    println!("{}: {}x{}", path.display(), map.image.width(), map.image.height());
    println!("  bare exr decode        {bare_s:.3} s (baseline)");
    println!(
        "  app load (decode, statistics, display copy, histogram) {load_s:.3} s ({:.2}x the bare decode)",
        load_s / bare_s
    );
    println!(
        "  statistics, display copy and histogram from the map in memory {:.3} s ({:.2}x the app load)",
        derive_runs[1],
        derive_runs[1] / load_s
    );
    println!(
        "  display copy {}x{}; its tone map (a look change) {tonemap_ms:.1} ms; {} bytes",
        map.display.image.width(),
        map.display.image.height(),
        rgba.len()
    );
    for (name, w, h, ms) in rows {
        println!("  projection {name:<12} {w}x{h} built in {ms:.1} ms (once per map; perspective on every turn)");
    }
    let t0 = Instant::now();
    let pdf = crate::model::pdf::build_pdf(&map, crate::sampling::Strategy::Env, &JobProgress::default())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    println!(
        "  PDF panel's result (sampler, pdf over the {}x{} display grid, top texels) {:.3} s",
        pdf.log_pdf.width(),
        pdf.log_pdf.height(),
        t0.elapsed().as_secs_f64()
    );
    drop(pdf);
    // As the panel does it: the set first, the estimates after.
    let t0 = Instant::now();
    let (mut samples, sampler) =
        crate::model::samples::draw_samples_first(&map, Default::default(), look, &JobProgress::default())
            .map_err(|e| CliError::Usage(e.to_string()))?;
    let first = t0.elapsed().as_secs_f64();
    let (_, stages) =
        crate::model::samples::estimate_powers(&map, Default::default(), sampler, &JobProgress::default())
            .map_err(|e| CliError::Usage(e.to_string()))?;
    samples.stages.extend(stages);
    println!(
        "  Samples panel's result ({} draws, chi-square, power by every strategy, images) {:.3} s",
        samples.n,
        t0.elapsed().as_secs_f64()
    );
    println!("    first result (draws, chi-square, images; the estimates follow) {first:.3} s");
    for (name, seconds) in &samples.stages {
        println!("    {name:<28} {seconds:.3} s");
    }
    drop(samples);
    if let Some(peak) = crate::alloc::peak_resident_bytes() {
        println!("  peak resident memory {:.0} MB", peak as f64 / 1e6);
    }
    Ok(())
}

fn run_preview_bench(a: &PreviewBenchArgs) -> CliResult {
    use crate::model::preview::{Device, Preview, PreviewRequest};
    use crate::trace::render::{LightStrategy, TraceOptions, Tracer};
    let scene = crate::scene::Scene::builtin(&a.scene)
        .ok_or_else(|| CliError::Usage(format!("--scene {:?}: expected one of balls, grid, furnace", a.scene)))?;
    let env = std::sync::Arc::new(crate::io::load_default().image);
    let pixels = (scene.image.width * scene.image.height) as f64;
    let mut rows = Vec::new();
    for device in [Device::Gpu, Device::Cpu] {
        // Baseline: one-shot renders of the same scene and strategy on the same device.
        let baseline = match device {
            #[cfg(not(feature = "gpu"))]
            Device::Gpu => {
                eprintln!(
                    "bench preview: this build has no GPU tracer (built without the `gpu` feature); GPU row skipped"
                );
                continue;
            }
            #[cfg(feature = "gpu")]
            Device::Gpu => match crate::gpu::Context::new() {
                Ok(ctx) => {
                    let mut t = crate::gpu::tracer::GpuTracer::new(
                        std::sync::Arc::new(ctx),
                        &scene,
                        &env,
                        TraceOptions::default(),
                    )?;
                    let _ = t.render(8, 1);
                    t.render(64, 2).samples_per_second
                }
                Err(e) => {
                    eprintln!("bench preview: no GPU adapter ({}); GPU row skipped", e.0);
                    continue;
                }
            },
            Device::Cpu => {
                Tracer::new(&scene, &env, TraceOptions::default())
                    .render(16, 2, &crate::progress::Silent::default())
                    .map_err(|k| CliError::Usage(k.to_string()))?
                    .samples_per_second
            }
        };
        let mut preview = Preview::start(|| {}, None);
        let request = PreviewRequest {
            scene: scene.clone(),
            strategy: LightStrategy::Mis,
            device,
            target_spp: u32::MAX,
            seed: 1,
            look: Default::default(),
            error_metric: Default::default(),
        };
        // The split-sum products are baked once per map, after the first image and beside the
        // accumulation: a first request waits for them, so the measured one runs alone.
        preview.request(&PreviewRequest { seed: 0, target_spp: 1, ..request.clone() }, 1, &env);
        let t_bake = Instant::now();
        loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let s = preview.status.lock().map_err(|_| CliError::Usage("preview status poisoned".into()))?;
            if let Some(e) = &s.error {
                return Err(CliError::Usage(e.clone()));
            }
            if s.spp > 0 && !s.baking_products {
                break;
            }
            if t_bake.elapsed().as_secs_f64() > 300.0 {
                return Err(CliError::Usage("the preview's split-sum products were not baked".into()));
            }
        }
        let t0 = Instant::now();
        preview.request(&request, 1, &env);
        let mut started = None;
        let (spp, compute, label, publishes) = loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let s = preview.status.lock().map_err(|_| CliError::Usage("preview status poisoned".into()))?;
            if let Some(e) = &s.error {
                return Err(CliError::Usage(e.clone()));
            }
            // Wall time counts from the first published image.
            if started.is_none() && s.spp > 0 {
                started = Some((Instant::now(), s.spp, s.version));
            }
            if s.compute_seconds >= a.seconds {
                break (s.spp, s.compute_seconds, s.device.clone(), s.version);
            }
            if t0.elapsed().as_secs_f64() > 20.0 * a.seconds + 120.0 {
                return Err(CliError::Usage("the preview did not accumulate".into()));
            }
        };
        let (t_first, spp_first, version_first) = started.unwrap_or((t0, 0, 0));
        let wall = t_first.elapsed().as_secs_f64();
        let compute_rate = pixels * spp as f64 / compute.max(1e-9);
        let wall_rate = pixels * (spp - spp_first) as f64 / wall.max(1e-9);
        let publish_hz = (publishes - version_first) as f64 / wall.max(1e-9);
        let orbit = orbit_drag(&mut preview, &request, &env, a.drag_events)?;
        drop(preview);
        rows.push((device, label, baseline, compute_rate, wall_rate, publish_hz, spp, orbit));
    }
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(d, label, base, c, w, hz, spp, orbit)| {
                json!({
                    "orbit_drag_events": a.drag_events,
                    "orbit_release_to_final_seconds": orbit.release_to_final_seconds,
                    "orbit_views_rendered": orbit.views_rendered,
                    "orbit_images_published": orbit.images_published,
                    "device": d.name(),
                    "adapter": label,
                    "one_shot_paths_per_second": base,
                    "preview_compute_paths_per_second": c,
                    "preview_wall_paths_per_second": w,
                    "ratio_wall_to_one_shot": w / base,
                    "images_per_second": hz,
                    "spp": spp,
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"scene": a.scene, "seconds": a.seconds, "rows": v})).expect("json")
        );
        return Ok(());
    }
    println!(
        "live preview, scene {} ({}x{}), mis, {} s of compute per device",
        a.scene, scene.image.width, scene.image.height, a.seconds
    );
    for (_, label, base, c, w, hz, spp, orbit) in &rows {
        println!("  {label}");
        println!("    one-shot render        {:.2} M paths/s (baseline)", base / 1e6);
        println!("    preview, compute time  {:.2} M paths/s ({:.2}x)", c / 1e6, c / base);
        println!(
            "    preview, wall time     {:.2} M paths/s ({:.2}x; read-back, tone map and difference {hz:.1} \
             times/s), {spp} spp",
            w / 1e6,
            w / base
        );
        println!(
            "    orbit drag of {} events at 60 Hz: final view {:.0} ms after the last event, {} views rendered, {} \
             images published",
            a.drag_events,
            orbit.release_to_final_seconds * 1e3,
            orbit.views_rendered,
            orbit.images_published
        );
    }
    Ok(())
}
