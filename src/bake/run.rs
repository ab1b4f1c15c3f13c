//! A whole bake: plan, products, their times and errors, and export.
//!
//! Output files (in the output folder): `specular.ktx2` (cube, full mip chain; levels the plan
//! skips are zero and listed in the `envscope:skipped-levels` key), `irradiance.ktx2`,
//! `brdf_lut.ktx2` (RG: scale, bias), `sh9.json`, `ibl.gltf` (a glTF image-based light with
//! one RGBD PNG per face per mip, see [`super::gltf`]; not written where the plan leaves out what
//! the extension requires, and plan.json says why), `plan.json`; with `exr`: `specular_mip<m>.exr`
//! (horizontal crosses), `irradiance.exr`, `brdf_lut.exr` (RGB: scale, bias, albedo); with
//! `dds`: `specular.dds`, `irradiance.dds` (RGBA16F); with `bc6h_ktx2` / `bc6h_dds`:
//! `specular_bc6h.ktx2`, `irradiance_bc6h.ktx2` / `specular_bc6h.dds`, `irradiance_bc6h.dds`
//! (BC6H unsigned float, 1 byte a texel), each with the error the compression adds
//! ([`Bc6hReport`], in plan.json). Skipped products write no file.

use super::brdf_lut::BrdfLut;
use super::device::{BakeDevice, Cpu};
use super::gltf::GltfReport;
use super::irradiance::IrradianceCube;
use super::plan::{plan, Plan, Product, SceneNeeds};
use super::prefilter::{bake_level, mip_error, ChainSource, Mip, MipError, PrefilterSource};
use super::sh::{ShIrradiance, Windowing};
use crate::brdf::ggx::Masking;
use crate::error::{Error, ErrorKind, WithPath};
use crate::image::HdrImage;
use crate::io::exr::ExrPrecision;
use crate::io::ktx2::{KtxFormat, KtxLevel};
use crate::io::SaveOptions;
use crate::mapping::{resample, Layout};
use crate::progress::Progress;
use crate::stats::HalfOverflow;
use serde::Serialize;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bake settings (the CLI's defaults).
#[derive(Clone, Debug)]
pub struct BakeOptions {
    /// Specular cube face edge.
    pub size: usize,
    /// Mip count (default: [`super::prefilter::default_chain_length`]).
    pub mips: Option<usize>,
    /// GGX samples per texel for the levels whose smooth rest is filtered by importance
    /// sampling (the others are exact sums).
    pub samples: u32,
    pub lut_size: usize,
    pub lut_samples: u32,
    pub masking: Masking,
    pub irradiance_size: usize,
    pub sh_window: Windowing,
    /// Write 32-bit float KTX2 instead of 16-bit.
    pub float32: bool,
    pub exr: bool,
    pub dds: bool,
    /// Also write the cubes as BC6H KTX2 / DDS.
    pub bc6h_ktx2: bool,
    pub bc6h_dds: bool,
    /// Measure each product against its brute-force reference (the reports' `error`). The live
    /// preview turns this off: it only needs the products, and the references cost more than
    /// the bake.
    pub measure_errors: bool,
    /// Take the map's lights out ([`crate::lights`]), bake the residual, and add each light
    /// back as a uniform disk integrated exactly ([`super::suns`]).
    pub split_lights: bool,
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            size: 256,
            mips: None,
            samples: 64,
            lut_size: 128,
            lut_samples: 1024,
            masking: Masking::Separable,
            irradiance_size: 32,
            sh_window: Windowing::Auto,
            float32: false,
            exr: false,
            dds: false,
            bc6h_ktx2: false,
            bc6h_dds: false,
            measure_errors: true,
            split_lights: false,
        }
    }
}

impl BakeOptions {
    pub fn mip_count(&self) -> usize {
        self.mips.unwrap_or_else(|| super::prefilter::default_chain_length(self.size)).max(1)
    }
}

/// Time and error of one product.
#[derive(Clone, Debug, Serialize)]
pub struct ProductReport {
    pub product: Product,
    pub seconds: f64,
    pub error: Option<ProductError>,
}

/// A product's error against its reference, as plan.json writes it.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ProductError {
    /// Prefiltered radiance at fixed directions against the integral over every source texel.
    Specular(MipError),
    /// The LUT at a sparse grid of texels against 16x the samples.
    Lut { max_abs_error_vs_16x_samples: f64 },
    /// SH9 or the irradiance cube at fixed directions against exact convolution.
    Irradiance {
        mean_relative_luminance_error: f64,
        max_relative_luminance_error: f64,
        /// The SH deringing window (SH9 only).
        #[serde(skip_serializing_if = "Option::is_none")]
        window_t: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        note: Option<&'static str>,
    },
}

impl ProductError {
    /// Mean relative luminance error, where the product reports one.
    pub fn mean_relative(&self) -> Option<f64> {
        match self {
            ProductError::Specular(e) => Some(e.mean_relative_luminance_error),
            ProductError::Irradiance { mean_relative_luminance_error, .. } => Some(*mean_relative_luminance_error),
            ProductError::Lut { .. } => None,
        }
    }

    /// Largest relative luminance error, where the product reports one.
    pub fn max_relative(&self) -> Option<f64> {
        match self {
            ProductError::Specular(e) => Some(e.max_relative_luminance_error),
            ProductError::Irradiance { max_relative_luminance_error, .. } => Some(*max_relative_luminance_error),
            ProductError::Lut { .. } => None,
        }
    }

    /// Largest absolute error (the LUT's).
    pub fn max_abs(&self) -> Option<f64> {
        match self {
            ProductError::Lut { max_abs_error_vs_16x_samples } => Some(*max_abs_error_vs_16x_samples),
            _ => None,
        }
    }

    /// Every figure is a finite number.
    pub fn is_finite(&self) -> bool {
        [self.mean_relative(), self.max_relative(), self.max_abs()].into_iter().flatten().all(f64::is_finite)
    }
}

/// Everything a bake made.
pub struct Baked {
    pub plan: Plan,
    pub mips: Vec<Option<Mip>>,
    pub mip_errors: Vec<MipError>,
    pub lut: Option<BrdfLut>,
    pub sh: Option<ShIrradiance>,
    pub irradiance: Option<IrradianceCube>,
    pub reports: Vec<ProductReport>,
    pub seconds: f64,
    /// What ran the passes ([`BakeDevice::describe`]).
    pub device: String,
    /// What `split_lights` did (None: not asked for).
    pub split_lights: Option<SplitLights>,
}

/// What a bake with `split_lights` took out of the map and added back.
#[derive(Clone, Debug, Serialize)]
pub struct SplitLights {
    /// The lights as disks, in the map's frame.
    pub suns: Vec<crate::scene::SunDesc>,
    /// Their share of the map's power.
    pub power_share: f64,
    /// Finding the lights and making the residual.
    pub detect_seconds: f64,
    /// Adding the disks to every product.
    pub add_seconds: f64,
    /// What was done, in words (also when nothing was found).
    pub note: String,
}

/// Bake `img` (read in `layout`) for `scene` (None: everything) on the CPU.
pub fn bake(
    img: &HdrImage,
    layout: Layout,
    scene: Option<&SceneNeeds>,
    opts: &BakeOptions,
    progress: &dyn Progress,
) -> Result<Baked, ErrorKind> {
    bake_on(img, layout, scene, opts, progress, &Cpu)
}

/// [`bake`] with the passes on `device` (the plan, the split and the error report stay on the
/// CPU).
pub fn bake_on(
    img: &HdrImage,
    layout: Layout,
    scene: Option<&SceneNeeds>,
    opts: &BakeOptions,
    progress: &dyn Progress,
    device: &dyn BakeDevice,
) -> Result<Baked, ErrorKind> {
    if opts.split_lights {
        return bake_split_lights(img, layout, scene, opts, progress, device);
    }
    let t0 = Instant::now();
    let plan = plan(scene, opts.mip_count());
    let mut reports = Vec::new();
    // One step per specular mip, then the LUT, then SH9 and irradiance.
    let steps = (plan.mips_needed.len() + 3) as f64;
    progress.update(0.0, "preparing source");
    // One sanitized source (with its split, made on first use) for the specular chain and the
    // irradiance cube.
    let src = PrefilterSource::new(img, layout);
    let (mips, mip_errors) = bake_specular(&src, &plan, opts, device, &mut reports, &|i, stage| {
        progress.update(i / steps, stage);
        !progress.cancelled()
    })?;
    let done = plan.mips_needed.len() as f64;
    let lut = plan.lut.then(|| {
        progress.update(done / steps, "BRDF LUT");
        bake_lut(opts, device, &mut reports)
    });
    let lut = lut.transpose()?;
    let (sh, irradiance) = if plan.sh {
        progress.update((done + 1.0) / steps, "SH9 and irradiance");
        let (sh, cube) = bake_irradiance(&src, opts, device, &mut reports)?;
        (Some(sh), Some(cube))
    } else {
        (None, None)
    };
    progress.update(1.0, "done");
    Ok(Baked {
        plan,
        mips,
        mip_errors,
        lut,
        sh,
        irradiance,
        reports,
        seconds: t0.elapsed().as_secs_f64(),
        device: device.describe(),
        split_lights: None,
    })
}

/// Add sun disks (in the map's frame) to every product of `baked`: the glossy levels, mip 0,
/// the irradiance cube and SH9 (whose window is chosen again). Returns the seconds taken; each
/// product's time grows by its share.
pub fn add_suns(baked: &mut Baked, disks: &[super::suns::SunDisk], sh_window: Windowing) -> f64 {
    let t_add = Instant::now();
    for mip in baked.mips.iter_mut().flatten() {
        let t = Instant::now();
        let alpha = mip.roughness * mip.roughness;
        // A 4096-sample integral: once per level, not per disk.
        let lobe = (mip.level > 0).then(|| 4.0 * super::prefilter::lobe_normalization(alpha));
        for d in disks {
            match lobe {
                None => d.add_to_mip0(&mut mip.strip),
                Some(lobe) => d.add_to_level(&mut mip.strip, alpha, lobe),
            }
        }
        mip.seconds += t.elapsed().as_secs_f64();
    }
    if let Some(cube) = &mut baked.irradiance {
        let t = Instant::now();
        for d in disks {
            d.add_to_irradiance(&mut cube.strip);
        }
        cube.seconds += t.elapsed().as_secs_f64();
    }
    if let Some(sh) = &mut baked.sh {
        let t = Instant::now();
        for d in disks {
            for (o, a) in sh.radiance.iter_mut().zip(d.sh_radiance()) {
                for (oc, ac) in o.iter_mut().zip(a) {
                    *oc += ac;
                }
            }
        }
        sh.rewindow(sh_window);
        sh.seconds += t.elapsed().as_secs_f64();
    }
    t_add.elapsed().as_secs_f64()
}

/// [`bake_on`] with the lights split off: the residual baked as usual, each light's disk added
/// to every product exactly, and every error measured against the brute force of the original
/// map (not the residual), so the report compares with a plain bake's.
fn bake_split_lights(
    img: &HdrImage,
    layout: Layout,
    scene: Option<&SceneNeeds>,
    opts: &BakeOptions,
    progress: &dyn Progress,
    device: &dyn BakeDevice,
) -> Result<Baked, ErrorKind> {
    let t0 = Instant::now();
    progress.update(0.0, "finding lights");
    let det = crate::lights::detect(img, layout);
    let plain = BakeOptions { split_lights: false, ..opts.clone() };
    if det.report.lights.is_empty() {
        let mut baked = bake_on(img, layout, scene, &plain, progress, device)?;
        baked.split_lights = Some(SplitLights {
            suns: Vec::new(),
            power_share: 0.0,
            detect_seconds: det.report.seconds,
            add_seconds: 0.0,
            note: "no light found in the map: baked as it is".into(),
        });
        return Ok(baked);
    }
    let residual = det.residual(img);
    let suns = det.report.suns();
    let disks = super::suns::disks(&suns);
    let detect_seconds = t0.elapsed().as_secs_f64();
    let inner = BakeOptions { measure_errors: false, ..plain };
    let mut baked = bake_on(&residual, layout, scene, &inner, progress, device)?;
    progress.update(0.95, "adding the lights");
    let add_seconds = add_suns(&mut baked, &disks, opts.sh_window);
    // Reports: each product's time, its error against the original map.
    let mut reports = Vec::new();
    baked.mip_errors.clear();
    let original = opts.measure_errors.then(|| PrefilterSource::new(img, layout));
    let residual_src = opts.measure_errors.then(|| PrefilterSource::new(&residual, layout));
    let chain = match &residual_src {
        Some(r) if !baked.plan.mips_needed.is_empty() => Some(ChainSource::on(r, opts.size, device)?),
        _ => None,
    };
    for mip in baked.mips.iter().flatten() {
        let err = match (&original, &chain) {
            (Some(src), Some(chain)) => {
                let alpha = mip.roughness * mip.roughness;
                let lobe = 4.0 * super::prefilter::lobe_normalization(alpha);
                let extra = |n: glam::Vec3| super::suns::prefiltered(&disks, n, alpha, lobe).to_array();
                Some(super::prefilter::mip_error_with(src, chain, mip, opts.samples, None, &extra))
            }
            _ => None,
        };
        reports.push(ProductReport {
            product: Product::SpecularMip(mip.level),
            seconds: mip.seconds,
            error: err.clone().map(ProductError::Specular),
        });
        baked.mip_errors.extend(err);
    }
    if let Some(lut) = &baked.lut {
        let error = if opts.measure_errors {
            let cache = super::brdf_lut::cache_dir();
            let (_, e, _) =
                BrdfLut::stored_with(cache.as_deref(), opts.lut_size, opts.masking, opts.lut_samples, device)?;
            Some(ProductError::Lut { max_abs_error_vs_16x_samples: e })
        } else {
            None
        };
        reports.push(ProductReport { product: Product::BrdfLut, seconds: lut.seconds, error });
    }
    if let (Some(sh), Some(cube)) = (&baked.sh, &baked.irradiance) {
        let (sh_error, cube_error) =
            if opts.measure_errors { irradiance_errors(img, layout, sh, cube) } else { (None, None) };
        reports.push(ProductReport { product: Product::Sh9, seconds: sh.seconds, error: sh_error });
        reports.push(ProductReport { product: Product::IrradianceCube, seconds: cube.seconds, error: cube_error });
    }
    baked.reports = reports;
    let power_share = det.report.lights.iter().map(|l| l.power_share).sum::<f64>();
    baked.split_lights = Some(SplitLights {
        note: format!(
            "{} light{} ({:.1}% of the power) taken out as disks of {} degrees, added back exactly to every product; the residual baked as usual",
            suns.len(),
            if suns.len() == 1 { "" } else { "s" },
            100.0 * power_share,
            suns.iter().map(|s| format!("{:.2}", s.angular_diameter_deg)).collect::<Vec<_>>().join(", ")
        ),
        suns,
        power_share,
        detect_seconds,
        add_seconds,
    });
    baked.seconds = t0.elapsed().as_secs_f64();
    progress.update(1.0, "done");
    Ok(baked)
}

/// The specular mips the plan asks for, each with its report (and error when measured).
/// `step(i, stage)` reports progress before mip `i` and answers whether to go on.
fn bake_specular(
    src: &PrefilterSource,
    plan: &Plan,
    opts: &BakeOptions,
    device: &dyn BakeDevice,
    reports: &mut Vec<ProductReport>,
    step: &dyn Fn(f64, &str) -> bool,
) -> Result<(Vec<Option<Mip>>, Vec<MipError>), ErrorKind> {
    let mut mips: Vec<Option<Mip>> = vec![None; plan.mip_count];
    let mut errors = Vec::new();
    if plan.mips_needed.is_empty() {
        return Ok((mips, errors));
    }
    let chain = ChainSource::on(src, opts.size, device)?;
    for (i, &m) in plan.mips_needed.iter().enumerate() {
        if !step(i as f64, &format!("specular mip {m}")) {
            return Err(ErrorKind::Cancelled("bake"));
        }
        let (mut mip, filter) = bake_level(&chain, m, plan.mip_count, opts.samples, device)?;
        if i == 0 && m != 0 {
            // Every level filters mip 0 and its split: the first level baked carries their time.
            mip.seconds += chain.mip0_seconds + chain.split_seconds;
        } else if m == 0 {
            mip.seconds += chain.split_seconds;
        }
        let err = opts.measure_errors.then(|| mip_error(src, &chain, &mip, opts.samples, filter.as_ref()));
        reports.push(ProductReport {
            product: Product::SpecularMip(m),
            seconds: mip.seconds,
            error: err.clone().map(ProductError::Specular),
        });
        errors.extend(err);
        mips[m] = Some(mip);
    }
    Ok((mips, errors))
}

/// The BRDF LUT with its report; its error is the worst of a sparse grid of texels against 16x
/// the samples, measured when the table was made (it does not depend on the map: see
/// [`BrdfLut::stored`]).
fn bake_lut(
    opts: &BakeOptions,
    device: &dyn BakeDevice,
    reports: &mut Vec<ProductReport>,
) -> Result<BrdfLut, ErrorKind> {
    let cache = super::brdf_lut::cache_dir();
    let (lut, error, _) =
        BrdfLut::stored_with(cache.as_deref(), opts.lut_size, opts.masking, opts.lut_samples, device)?;
    let error = opts.measure_errors.then_some(ProductError::Lut { max_abs_error_vs_16x_samples: error });
    reports.push(ProductReport { product: Product::BrdfLut, seconds: lut.seconds, error });
    Ok(lut)
}

/// SH9 and the irradiance cube with their reports; their errors are relative luminance at 64
/// fixed directions against exact convolution.
fn bake_irradiance(
    src: &PrefilterSource,
    opts: &BakeOptions,
    device: &dyn BakeDevice,
    reports: &mut Vec<ProductReport>,
) -> Result<(ShIrradiance, IrradianceCube), ErrorKind> {
    let (img, layout) = src.source();
    let sh = ShIrradiance::project(img, layout, opts.sh_window);
    let cube = IrradianceCube::from_split(src, opts.irradiance_size, device)?;
    let (sh_error, cube_error) =
        if opts.measure_errors { irradiance_errors(img, layout, &sh, &cube) } else { (None, None) };
    reports.push(ProductReport { product: Product::Sh9, seconds: sh.seconds, error: sh_error });
    reports.push(ProductReport { product: Product::IrradianceCube, seconds: cube.seconds, error: cube_error });
    Ok((sh, cube))
}

/// SH9's and the irradiance cube's errors at 64 fixed directions against the exact
/// convolution of `img`.
fn irradiance_errors(
    img: &HdrImage,
    layout: Layout,
    sh: &ShIrradiance,
    cube: &IrradianceCube,
) -> (Option<ProductError>, Option<ProductError>) {
    let exact = super::irradiance::ConvolutionSource::new(img, layout);
    let dirs = super::sh::fibonacci_sphere(64);
    let rel = |a: f32, b: f32| ((a - b) as f64).abs() / (b as f64).abs().max(1e-12);
    let (mut sh_mean, mut sh_max, mut cube_mean, mut cube_max) = (0.0, 0.0f64, 0.0, 0.0f64);
    for &d in &dirs {
        let want = crate::luminance(exact.irradiance(d));
        let e1 = rel(crate::luminance(sh.irradiance(d)), want);
        let e2 = rel(crate::luminance(cube.lookup(d)), want);
        sh_mean += e1 / dirs.len() as f64;
        cube_mean += e2 / dirs.len() as f64;
        sh_max = sh_max.max(e1);
        cube_max = cube_max.max(e2);
    }
    (
        Some(ProductError::Irradiance {
            mean_relative_luminance_error: sh_mean,
            max_relative_luminance_error: sh_max,
            window_t: Some(sh.window_t),
            note: None,
        }),
        Some(ProductError::Irradiance {
            mean_relative_luminance_error: cube_mean,
            max_relative_luminance_error: cube_max,
            window_t: None,
            note: Some("nearest texel of the cube vs exact convolution at the direction"),
        }),
    )
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    crate::io::write_atomic(path, bytes)
}

/// Where a bake came from. Written into plan.json and into every product's metadata, so that a
/// folder of products can be checked against the map it is read for and against each other.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct BakeSource {
    /// The file as given (empty for a map that was never a file).
    pub path: String,
    /// The file's size in bytes (0 without a file).
    pub bytes: u64,
    pub width: usize,
    pub height: usize,
    /// BLAKE3 of the decoded linear RGB f32 texels (hex): the same map matches whatever file
    /// format or name it comes in.
    pub content_hash: String,
}

impl BakeSource {
    /// The source record of `img` (without a file; see [`BakeSource::with_file`]).
    pub fn of(img: &HdrImage) -> BakeSource {
        BakeSource {
            path: String::new(),
            bytes: 0,
            width: img.width(),
            height: img.height(),
            content_hash: content_hash(img),
        }
    }

    /// The same record naming the file it was read from.
    pub fn with_file(mut self, path: &Path) -> BakeSource {
        self.path = path.display().to_string();
        self.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        self
    }
}

/// BLAKE3 of an image's texels as little-endian f32 (hex).
pub fn content_hash(img: &HdrImage) -> String {
    let mut h = blake3::Hasher::new();
    h.update(&(img.width() as u64).to_le_bytes());
    h.update(&(img.height() as u64).to_le_bytes());
    h.update_rayon(bytemuck::cast_slice(img.pixels()));
    h.finalize().to_hex().to_string()
}

/// The id that ties the products of one bake together: the source's content and the options.
pub fn bake_id(source: &BakeSource, opts: &BakeOptions) -> String {
    let mut h = blake3::Hasher::new();
    h.update(source.content_hash.as_bytes());
    h.update(format!("{opts:?}").as_bytes());
    h.finalize().to_hex()[..16].to_string()
}

/// What an export wrote, removed and clamped.
#[derive(Clone, Debug, Default)]
pub struct Exported {
    pub files: Vec<PathBuf>,
    /// Files of an earlier bake into the same folder that this one does not write again.
    pub removed: Vec<PathBuf>,
    /// Half-float products that clamped texels above 65504 (none with `float32`).
    pub clamped: Vec<(String, HalfOverflow)>,
    /// The BC6H encodings written and the error each adds.
    pub bc6h: Vec<Bc6hReport>,
    /// The glTF image-based light, or why this bake has none.
    pub gltf: Option<GltfOutcome>,
}

/// The glTF export's outcome, as plan.json writes it.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum GltfOutcome {
    Written(GltfReport),
    Skipped { skipped: String },
}

/// What BC6H compression of one cube chain cost and the error it adds, measured by decoding
/// the blocks back (with `bcdec_rs`, an independent decoder) against the chain as half float
/// holds it (values above 65504 are clamped first and reported as half-float clamping).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bc6hReport {
    pub product: String,
    pub files: Vec<String>,
    /// One encode of the whole chain (every level and face).
    pub encode_seconds: f64,
    /// `10 log10(R^2 / MSE)` over every texel of the baked levels, with the error
    /// `log2(Y_bc6h + e) - log2(Y + e)` and `R` the chain's log2 luminance range
    /// (`e` = 1e-6 of the mean luminance). None: no error at all.
    pub psnr_log_luminance_db: Option<f64>,
    /// Mean over texels of `|Y_bc6h - Y| / Y` (texels with `Y > e`).
    pub mean_relative_error: f64,
    /// `|Y_bc6h - Y| / Y` at each level's brightest texel, the largest over the levels (the sun).
    pub max_relative_error_at_brightest: f64,
}

/// A cube chain's BC6H blocks, `blocks[level][face]`, encoded once for every file and the
/// report, and the time that took.
struct Bc6hChain {
    blocks: Vec<Vec<Vec<u8>>>,
    seconds: f64,
}

impl Bc6hChain {
    fn encode(faces: &[[HdrImage; 6]]) -> Bc6hChain {
        let t0 = Instant::now();
        let blocks = faces.iter().map(|l| l.iter().map(crate::io::texture::encode_bc6h).collect()).collect();
        Bc6hChain { blocks, seconds: t0.elapsed().as_secs_f64() }
    }

    /// The bytes of face `f` of level `m`, for the writers' `*_with` functions.
    fn face(&self, m: usize, f: usize, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.blocks[m][f]);
    }

    /// Decode the blocks of `measured` levels back and measure them against `faces`.
    fn report(&self, product: &str, faces: &[[HdrImage; 6]], measured: &[usize]) -> Bc6hReport {
        use crate::io::texture::TexelFormat;
        let lum = |p: [f32; 3]| crate::luminance(p.map(crate::io::texture::bc6h_representable)) as f64;
        let (mut sum, mut count, mut max_y, mut min_y) = (0.0f64, 0u64, 0.0f64, f64::INFINITY);
        for &m in measured {
            for p in faces[m].iter().flat_map(|f| f.pixels()) {
                let y = lum(*p);
                sum += y;
                count += 1;
                max_y = max_y.max(y);
                if y > 0.0 {
                    min_y = min_y.min(y);
                }
            }
        }
        let e = (sum / count.max(1) as f64 * 1e-6).max(1e-30);
        let range = ((max_y + e).log2() - (min_y.min(max_y) + e).log2()).max(1.0);
        let (mut sq, mut rel, mut rel_n, mut at_brightest) = (0.0f64, 0.0f64, 0u64, 0.0f64);
        for &m in measured {
            let mut brightest = (0.0f64, 0.0f64);
            for (f, b) in faces[m].iter().zip(&self.blocks[m]) {
                let dec = TexelFormat::Bc6hUfloat.decode_image(b, f.width(), f.height());
                for (p, q) in f.pixels().iter().zip(dec.pixels()) {
                    let (y, yd) = (lum(*p), lum(*q));
                    sq += ((yd + e).log2() - (y + e).log2()).powi(2);
                    if y > e {
                        rel += (yd - y).abs() / y;
                        rel_n += 1;
                    }
                    if y > brightest.0 {
                        brightest = (y, (yd - y).abs() / y);
                    }
                }
            }
            at_brightest = at_brightest.max(brightest.1);
        }
        let mse = sq / count.max(1) as f64;
        Bc6hReport {
            product: product.to_string(),
            files: Vec::new(),
            encode_seconds: self.seconds,
            psnr_log_luminance_db: (mse > 0.0).then(|| 10.0 * (range * range / mse).log10()),
            mean_relative_error: rel / rel_n.max(1) as f64,
            max_relative_error_at_brightest: at_brightest,
        }
    }
}

/// The names a bake can write (with `mip_count` specular levels and every format), to tell its
/// products from other files in the folder.
pub fn product_names(mip_count: usize) -> Vec<String> {
    let mut names: Vec<String> = [
        "specular.ktx2",
        "irradiance.ktx2",
        "brdf_lut.ktx2",
        "sh9.json",
        "gltf_ibl.json",
        super::gltf::GLTF_NAME,
        "plan.json",
        "irradiance.exr",
        "brdf_lut.exr",
        "specular.dds",
        "irradiance.dds",
        "specular_bc6h.ktx2",
        "irradiance_bc6h.ktx2",
        "specular_bc6h.dds",
        "irradiance_bc6h.dds",
        "report.csv",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for m in 0..mip_count.max(MAX_MIP_COUNT) {
        names.push(format!("specular_mip{m}.exr"));
        for (i, f) in FACE_NAMES.iter().enumerate() {
            // Earlier bakes wrote `gltf_ibl.json` with Radiance faces; they are removed as stale.
            names.push(format!("specular_m{m}_{f}.hdr"));
            names.push(super::gltf::image_name(m, i));
        }
    }
    names
}

/// The most levels a chain can have (a 8192 face to 1x1).
pub const MAX_MIP_COUNT: usize = 14;

const FACE_NAMES: [&str; 6] = ["px", "nx", "py", "ny", "pz", "nz"];

/// Files listed in the plan.json of an earlier bake in `dir`, or failing that the files there
/// whose names a bake writes.
fn earlier_products(dir: &Path) -> Vec<String> {
    let listed = std::fs::read_to_string(dir.join("plan.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            v.get("files")
                .and_then(|f| f.as_array())
                .map(|a| a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect::<Vec<_>>())
        });
    let known = product_names(MAX_MIP_COUNT);
    match listed {
        Some(files) => files.into_iter().filter(|f| known.contains(f)).collect(),
        None => known.into_iter().filter(|n| dir.join(n).is_file()).collect(),
    }
}

/// Write a bake's files into `dir` (created if needed), recording `source` in plan.json and in
/// every product's metadata, and remove the products of an earlier bake into the same folder
/// that this one does not write again.
pub fn export(baked: &Baked, source: &BakeSource, dir: &Path, opts: &BakeOptions) -> Result<Exported, Error> {
    std::fs::create_dir_all(dir).with_path(dir)?;
    let earlier = earlier_products(dir);
    let id = bake_id(source, opts);
    let stamp = vec![
        ("envscope:bake-id".to_string(), id.clone()),
        ("envscope:source".to_string(), source.path.chars().filter(|c| (*c as u32) < 256).collect()),
        ("envscope:source-hash".to_string(), source.content_hash.clone()),
    ];
    let mut out = Exported::default();
    let format = if opts.float32 { KtxFormat::Rgba32F } else { KtxFormat::Rgba16F };
    let cx = ExportCx { dir, opts, format, stamp: &stamp };
    // The chain's faces, split once for every writer that takes them.
    let faces = baked.mips.iter().any(Option::is_some).then(|| specular_faces(baked, opts.size));
    if let Some(faces) = &faces {
        export_specular(baked, faces, &cx, &mut out)?;
    }
    if let Some(cube) = &baked.irradiance {
        export_irradiance(cube, &cx, &mut out)?;
    }
    if let Some(lut) = &baked.lut {
        export_lut(lut, &cx, &mut out)?;
    }
    if let Some(sh) = &baked.sh {
        export_sh(sh, &cx, &mut out)?;
    }
    out.gltf = Some(match super::gltf::unwritable(&baked.mips, opts.size, baked.sh.as_ref()) {
        Some(why) => GltfOutcome::Skipped { skipped: why },
        None => {
            let (sh, faces) = (baked.sh.as_ref().expect("checked"), faces.as_ref().expect("checked"));
            let extras = json!({"bake_id": id, "source_hash": source.content_hash});
            GltfOutcome::Written(super::gltf::export(faces, opts.size, sh, dir, extras, &mut out.files)?)
        }
    });
    let plan_path = dir.join("plan.json");
    let mut files: Vec<String> =
        out.files.iter().filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect();
    files.push("plan.json".into());
    let clamped: Vec<serde_json::Value> = out
        .clamped
        .iter()
        .map(|(p, o)| json!({"product": p, "texels": o.texels, "power_share": o.power_share}))
        .collect();
    let v = json!({
        "bake_id": id,
        "source": source,
        "plan": baked.plan,
        "products": baked.reports,
        "total_seconds": baked.seconds,
        "device": baked.device,
        "split_lights": baked.split_lights,
        "options": {
            "size": opts.size, "mips": opts.mip_count(), "samples": opts.samples, "lut_size": opts.lut_size,
            "lut_samples": opts.lut_samples, "masking": opts.masking, "irradiance_size": opts.irradiance_size,
            "float32": opts.float32, "exr": opts.exr, "dds": opts.dds,
            "bc6h_ktx2": opts.bc6h_ktx2, "bc6h_dds": opts.bc6h_dds, "split_lights": opts.split_lights,
        },
        "bc6h": out.bc6h,
        "gltf": out.gltf,
        "half_float": {
            "rule": "values above 65504 (the largest half) are written as 65504; --float32 keeps them",
            "clamped": clamped,
        },
        "files": files,
    });
    write(&plan_path, serde_json::to_string_pretty(&v).expect("json").as_bytes())?;
    out.files.push(plan_path);
    for name in earlier.iter().filter(|n| !files.contains(n)) {
        let path = dir.join(name);
        if std::fs::remove_file(&path).is_ok() {
            out.removed.push(path);
        }
    }
    Ok(out)
}

/// What every product's writer needs.
struct ExportCx<'a> {
    dir: &'a Path,
    opts: &'a BakeOptions,
    format: KtxFormat,
    /// Key-value metadata every product carries (bake id, source).
    stamp: &'a [(String, String)],
}

impl ExportCx<'_> {
    fn meta(&self, product: &str) -> Vec<(String, String)> {
        let mut m = vec![("envscope:product".to_string(), product.to_string())];
        m.extend(self.stamp.iter().cloned());
        m
    }

    fn exr_options(&self, attributes: Vec<(String, String)>) -> SaveOptions {
        let precision = if self.opts.float32 { ExrPrecision::Float } else { ExrPrecision::Half };
        SaveOptions { exr_precision: precision, exr_attributes: attributes, ..Default::default() }
    }
}

/// Count what a half-float write of `img` (a cube strip or cross) clamps, under `name`.
fn note_half(out: &mut Exported, cx: &ExportCx, name: &str, img: &HdrImage, layout: Layout) {
    if cx.opts.float32 {
        return;
    }
    let over = HalfOverflow::of(img, layout);
    if over.texels > 0 {
        out.clamped.push((name.to_string(), over));
    }
}

/// The six faces of every level of the chain (levels the plan skipped are zero).
fn specular_faces(baked: &Baked, size: usize) -> Vec<[HdrImage; 6]> {
    baked
        .mips
        .iter()
        .enumerate()
        .map(|(m, mip)| match mip {
            Some(mip) => resample::split_faces(&mip.strip, Layout::CubeStrip).expect("strip"),
            None => std::array::from_fn(|_| HdrImage::new((size >> m).max(1), (size >> m).max(1))),
        })
        .collect()
}

/// `specular.ktx2` (skipped levels are zero and listed), and the EXR crosses and DDS asked for.
fn export_specular(baked: &Baked, faces: &[[HdrImage; 6]], cx: &ExportCx, out: &mut Exported) -> Result<(), Error> {
    let skipped: Vec<String> =
        baked.mips.iter().enumerate().filter(|(_, m)| m.is_none()).map(|(i, _)| i.to_string()).collect();
    let roughness: Vec<String> =
        (0..baked.mips.len()).map(|m| format!("{:.4}", super::prefilter::mip_roughness(m, baked.mips.len()))).collect();
    let mut meta = cx.meta("specular (GGX prefiltered radiance, n = v = r)");
    meta.push(("envscope:roughness-per-level".to_string(), roughness.join(",")));
    meta.push(("envscope:skipped-levels".to_string(), skipped.join(",")));
    for (m, mip) in baked.mips.iter().enumerate() {
        if let Some(mip) = mip {
            note_half(out, cx, &format!("specular mip {m}"), &mip.strip, Layout::CubeStrip);
        }
    }
    let levels: Vec<KtxLevel> = faces.iter().map(|f| KtxLevel { faces: f.iter().collect() }).collect();
    let path = cx.dir.join("specular.ktx2");
    write(&path, &crate::io::ktx2::encode(&levels, cx.format, &meta).with_path(&path)?)?;
    out.files.push(path);
    if cx.opts.exr {
        for (m, f) in faces.iter().enumerate().filter(|(m, _)| baked.mips[*m].is_some()) {
            let cross = resample::join_faces(f, Layout::CubeCross).with_path(cx.dir)?;
            let path = cx.dir.join(format!("specular_mip{m}.exr"));
            crate::io::save(&path, &cross, &cx.exr_options(cx.meta(&format!("specular mip {m} (horizontal cross)"))))?;
            out.files.push(path);
        }
    }
    if cx.opts.dds {
        let path = cx.dir.join("specular.dds");
        if cx.opts.float32 {
            // DDS is written as RGBA16F whatever the KTX2 precision: its clamping is its own.
            let strips: Vec<&HdrImage> = baked.mips.iter().flatten().map(|m| &m.strip).collect();
            let over = chain_half_overflow(&strips);
            if over.texels > 0 {
                out.clamped.push(("specular.dds (RGBA16F)".to_string(), over));
            }
        }
        let levels: Vec<Vec<&HdrImage>> = faces.iter().map(|f| f.iter().collect()).collect();
        write(&path, &crate::io::dds::encode_cube_rgba16f(&levels).with_path(&path)?)?;
        out.files.push(path);
    }
    if cx.opts.bc6h_ktx2 || cx.opts.bc6h_dds {
        let chain = Bc6hChain::encode(faces);
        let baked_levels: Vec<usize> = (0..faces.len()).filter(|&m| baked.mips[m].is_some()).collect();
        let mut report = chain.report("specular", faces, &baked_levels);
        let mut meta = meta.clone();
        meta.push(("envscope:compression".to_string(), "BC6H unsigned float (block_compression, basic)".to_string()));
        if cx.opts.bc6h_ktx2 {
            let path = cx.dir.join("specular_bc6h.ktx2");
            let bytes = crate::io::ktx2::encode_with(&levels, KtxFormat::Bc6hUfloat, &meta, |m, f, _, out| {
                chain.face(m, f, out)
            });
            write(&path, &bytes.with_path(&path)?)?;
            report.files.push("specular_bc6h.ktx2".into());
            out.files.push(path);
        }
        if cx.opts.bc6h_dds {
            let path = cx.dir.join("specular_bc6h.dds");
            let levels: Vec<Vec<&HdrImage>> = faces.iter().map(|f| f.iter().collect()).collect();
            let bytes = crate::io::dds::encode_cube_bc6h_with(&levels, |m, f, _, out| chain.face(m, f, out));
            write(&path, &bytes.with_path(&path)?)?;
            report.files.push("specular_bc6h.dds".into());
            out.files.push(path);
        }
        let strips: Vec<&HdrImage> = baked.mips.iter().flatten().map(|m| &m.strip).collect();
        note_bc6h_clamping(out, "specular BC6H", &strips);
        out.bc6h.push(report);
    }
    Ok(())
}

/// The half-float clamping of a cube chain (6:1 strips): texels summed, the largest share of
/// power lost by one level.
fn chain_half_overflow(strips: &[&HdrImage]) -> HalfOverflow {
    strips.iter().map(|s| HalfOverflow::of(s, Layout::CubeStrip)).fold(HalfOverflow::default(), |a, b| HalfOverflow {
        texels: a.texels + b.texels,
        power_share: a.power_share.max(b.power_share),
    })
}

/// BC6H holds half floats: texels above 65504 are clamped like every half-float output.
fn note_bc6h_clamping(out: &mut Exported, product: &str, levels: &[&HdrImage]) {
    let over = chain_half_overflow(levels);
    if over.texels > 0 && !out.clamped.iter().any(|(p, _)| p == product) {
        out.clamped.push((product.to_string(), over));
    }
}

/// `irradiance.ktx2`, and the EXR cross and DDS asked for.
fn export_irradiance(cube: &IrradianceCube, cx: &ExportCx, out: &mut Exported) -> Result<(), Error> {
    note_half(out, cx, "irradiance cube", &cube.strip, Layout::CubeStrip);
    let faces = resample::split_faces(&cube.strip, Layout::CubeStrip).expect("strip");
    let path = cx.dir.join("irradiance.ktx2");
    let meta = cx.meta("irradiance (exact cosine convolution)");
    let level = KtxLevel { faces: faces.iter().collect() };
    write(&path, &crate::io::ktx2::encode(&[level], cx.format, &meta).with_path(&path)?)?;
    out.files.push(path);
    if cx.opts.exr {
        let path = cx.dir.join("irradiance.exr");
        let cross = resample::join_faces(&faces, Layout::CubeCross).with_path(cx.dir)?;
        crate::io::save(&path, &cross, &cx.exr_options(meta.clone()))?;
        out.files.push(path);
    }
    if cx.opts.dds {
        let path = cx.dir.join("irradiance.dds");
        if cx.opts.float32 {
            let over = HalfOverflow::of(&cube.strip, Layout::CubeStrip);
            if over.texels > 0 {
                out.clamped.push(("irradiance.dds (RGBA16F)".to_string(), over));
            }
        }
        write(&path, &crate::io::dds::encode_cube_rgba16f(&[faces.iter().collect()]).with_path(&path)?)?;
        out.files.push(path);
    }
    if cx.opts.bc6h_ktx2 || cx.opts.bc6h_dds {
        let chain_faces = std::slice::from_ref(&faces);
        let chain = Bc6hChain::encode(chain_faces);
        let mut report = chain.report("irradiance", chain_faces, &[0]);
        let mut meta = meta.clone();
        meta.push(("envscope:compression".to_string(), "BC6H unsigned float (block_compression, basic)".to_string()));
        if cx.opts.bc6h_ktx2 {
            let path = cx.dir.join("irradiance_bc6h.ktx2");
            let level = KtxLevel { faces: faces.iter().collect() };
            let bytes = crate::io::ktx2::encode_with(&[level], KtxFormat::Bc6hUfloat, &meta, |m, f, _, out| {
                chain.face(m, f, out)
            });
            write(&path, &bytes.with_path(&path)?)?;
            report.files.push("irradiance_bc6h.ktx2".into());
            out.files.push(path);
        }
        if cx.opts.bc6h_dds {
            let path = cx.dir.join("irradiance_bc6h.dds");
            let bytes =
                crate::io::dds::encode_cube_bc6h_with(&[faces.iter().collect()], |m, f, _, out| chain.face(m, f, out));
            write(&path, &bytes.with_path(&path)?)?;
            report.files.push("irradiance_bc6h.dds".into());
            out.files.push(path);
        }
        note_bc6h_clamping(out, "irradiance BC6H", &[&cube.strip]);
        out.bc6h.push(report);
    }
    Ok(())
}

/// `brdf_lut.ktx2` (RG), and the EXR (RGB: scale, bias, albedo) asked for.
fn export_lut(lut: &BrdfLut, cx: &ExportCx, out: &mut Exported) -> Result<(), Error> {
    let path = cx.dir.join("brdf_lut.ktx2");
    let lut_format = if cx.opts.float32 { KtxFormat::Rg32F } else { KtxFormat::Rg16F };
    let mut meta = lut.metadata();
    meta.extend(cx.stamp.iter().cloned());
    let level = KtxLevel { faces: vec![&lut.image] };
    write(&path, &crate::io::ktx2::encode(&[level], lut_format, &meta).with_path(&path)?)?;
    out.files.push(path);
    if cx.opts.exr {
        let path = cx.dir.join("brdf_lut.exr");
        crate::io::save(&path, &lut.image, &cx.exr_options(meta))?;
        out.files.push(path);
    }
    Ok(())
}

/// `sh9.json`.
fn export_sh(sh: &ShIrradiance, cx: &ExportCx, out: &mut Exported) -> Result<(), Error> {
    let path = cx.dir.join("sh9.json");
    let v = json!({
        "basis": "real SH, order [L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22], standard polynomials \
             in world (x, y, z), +Y up",
        "radiance_coefficients": sh.radiance,
        "irradiance_coefficients": sh.irradiance_coefficients(),
        "irradiance": "E(n) = sum irradiance_coefficients[i] * Y_i(n)",
        "window": "heat kernel exp(-t l (l + 1)) per band l",
        "window_t": sh.window_t,
        "bake_id": cx.stamp[0].1,
        "source_hash": cx.stamp[2].1,
    });
    write(&path, serde_json::to_string_pretty(&v).expect("json").as_bytes())?;
    out.files.push(path);
    Ok(())
}
