//! A whole bake: plan, products, their times and errors, and export.
//!
//! Output files (in the output folder): `specular.ktx2` (cube, full mip chain; levels the plan
//! skips are zero and listed in the `envscope:skipped-levels` key), `irradiance.ktx2`,
//! `brdf_lut.ktx2` (RG: scale, bias), `sh9.json`, `gltf_ibl.json` (an
//! `EXT_lights_image_based` fragment), `plan.json`; with `exr`: `specular_mip<m>.exr`
//! (horizontal crosses), `irradiance.exr`, `brdf_lut.exr` (RGB: scale, bias, albedo); with
//! `dds`: `specular.dds`, `irradiance.dds` (RGBA16F). Skipped products write no file.

use super::brdf_lut::BrdfLut;
use super::irradiance::IrradianceCube;
use super::plan::{plan, Plan, Product, SceneNeeds};
use super::prefilter::{bake_mip, mip_error, Mip, MipError, PrefilterSource};
use super::sh::{ShIrradiance, Windowing};
use crate::brdf::ggx::Masking;
use crate::error::{Error, ErrorKind, WithPath};
use crate::image::HdrImage;
use crate::io::exr::ExrPrecision;
use crate::io::ktx2::{KtxFormat, KtxLevel};
use crate::io::SaveOptions;
use crate::mapping::{resample, Layout};
use crate::progress::Progress;
use serde::Serialize;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Bake settings (the CLI's defaults).
#[derive(Clone, Debug)]
pub struct BakeOptions {
    /// Specular cube face edge.
    pub size: usize,
    /// Mip count (default: a full chain to 1x1).
    pub mips: Option<usize>,
    /// Samples per strategy per texel for the sampled specular mips.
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
    /// Measure each product against its brute-force reference (the reports' `error`). The live
    /// preview turns this off: it only needs the products, and the references cost more than
    /// the bake.
    pub measure_errors: bool,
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
            measure_errors: true,
        }
    }
}

impl BakeOptions {
    pub fn mip_count(&self) -> usize {
        self.mips.unwrap_or_else(|| (usize::BITS - self.size.max(1).leading_zeros()) as usize).max(1)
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
}

/// Bake `img` (read in `layout`) for `scene` (None: everything).
pub fn bake(
    img: &HdrImage,
    layout: Layout,
    scene: Option<&SceneNeeds>,
    opts: &BakeOptions,
    progress: &dyn Progress,
) -> Result<Baked, ErrorKind> {
    let t0 = Instant::now();
    let plan = plan(scene, opts.mip_count());
    let mut reports = Vec::new();
    // One step per specular mip, then the LUT, then SH9 and irradiance.
    let steps = (plan.mips_needed.len() + 3) as f64;
    progress.update(0.0, "preparing source");
    let (mips, mip_errors) = bake_specular(img, layout, &plan, opts, &mut reports, &|i, stage| {
        progress.update(i / steps, stage);
        !progress.cancelled()
    })?;
    let done = plan.mips_needed.len() as f64;
    let lut = plan.lut.then(|| {
        progress.update(done / steps, "BRDF LUT");
        bake_lut(opts, &mut reports)
    });
    let (sh, irradiance) = if plan.sh {
        progress.update((done + 1.0) / steps, "SH9 and irradiance");
        let (sh, cube) = bake_irradiance(img, layout, opts, &mut reports);
        (Some(sh), Some(cube))
    } else {
        (None, None)
    };
    progress.update(1.0, "done");
    Ok(Baked { plan, mips, mip_errors, lut, sh, irradiance, reports, seconds: t0.elapsed().as_secs_f64() })
}

/// The specular mips the plan asks for, each with its report (and error when measured).
/// `step(i, stage)` reports progress before mip `i` and answers whether to go on.
fn bake_specular(
    img: &HdrImage,
    layout: Layout,
    plan: &Plan,
    opts: &BakeOptions,
    reports: &mut Vec<ProductReport>,
    step: &dyn Fn(f64, &str) -> bool,
) -> Result<(Vec<Option<Mip>>, Vec<MipError>), ErrorKind> {
    let src = PrefilterSource::new(img, layout);
    let mut mips: Vec<Option<Mip>> = vec![None; plan.mip_count];
    let mut errors = Vec::new();
    for (i, &m) in plan.mips_needed.iter().enumerate() {
        if !step(i as f64, &format!("specular mip {m}")) {
            return Err(ErrorKind::Cancelled("bake"));
        }
        let mip = bake_mip(&src, opts.size, m, plan.mip_count, opts.samples);
        let err = opts.measure_errors.then(|| mip_error(&src, &mip, opts.samples));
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
/// the samples.
fn bake_lut(opts: &BakeOptions, reports: &mut Vec<ProductReport>) -> BrdfLut {
    let lut = BrdfLut::bake(opts.lut_size, opts.masking, opts.lut_samples);
    let error = opts.measure_errors.then(|| {
        let n = opts.lut_size;
        let step = (n / 8).max(1);
        let mut worst = 0.0f64;
        for j in (0..n).step_by(step) {
            for i in (0..n).step_by(step) {
                let at = |k: usize| (k as f32 + 0.5) / n as f32;
                let (s, b) = super::brdf_lut::integrate(at(i), at(j), opts.masking, opts.lut_samples * 16);
                let t = lut.texel(i, j);
                worst = worst.max(((t[0] - s).abs()).max((t[1] - b).abs()) as f64);
            }
        }
        ProductError::Lut { max_abs_error_vs_16x_samples: worst }
    });
    reports.push(ProductReport { product: Product::BrdfLut, seconds: lut.seconds, error });
    lut
}

/// SH9 and the irradiance cube with their reports; their errors are relative luminance at 64
/// fixed directions against exact convolution.
fn bake_irradiance(
    img: &HdrImage,
    layout: Layout,
    opts: &BakeOptions,
    reports: &mut Vec<ProductReport>,
) -> (ShIrradiance, IrradianceCube) {
    let sh = ShIrradiance::project(img, layout, opts.sh_window);
    let cube = IrradianceCube::bake(img, layout, opts.irradiance_size);
    let (sh_error, cube_error) = if opts.measure_errors {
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
    } else {
        (None, None)
    };
    reports.push(ProductReport { product: Product::Sh9, seconds: sh.seconds, error: sh_error });
    reports.push(ProductReport { product: Product::IrradianceCube, seconds: cube.seconds, error: cube_error });
    (sh, cube)
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    std::fs::write(&tmp, bytes).with_path(path)?;
    std::fs::rename(&tmp, path).with_path(path)
}

/// Write a bake's files into `dir` (created if needed). Returns the paths written.
pub fn export(baked: &Baked, dir: &Path, opts: &BakeOptions) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).with_path(dir)?;
    let mut written = Vec::new();
    let format = if opts.float32 { KtxFormat::Rgba32F } else { KtxFormat::Rgba16F };
    if baked.mips.iter().any(Option::is_some) {
        export_specular(baked, dir, opts, format, &mut written)?;
    }
    if let Some(cube) = &baked.irradiance {
        export_irradiance(cube, dir, opts, format, &mut written)?;
    }
    if let Some(lut) = &baked.lut {
        export_lut(lut, dir, opts, &mut written)?;
    }
    if let Some(sh) = &baked.sh {
        export_sh(sh, baked, dir, opts, &mut written)?;
    }
    let plan_path = dir.join("plan.json");
    let v = json!({"plan": baked.plan, "products": baked.reports, "total_seconds": baked.seconds, "options": {
        "size": opts.size, "mips": opts.mip_count(), "samples": opts.samples, "lut_size": opts.lut_size,
        "lut_samples": opts.lut_samples, "masking": opts.masking, "irradiance_size": opts.irradiance_size}});
    write(&plan_path, serde_json::to_string_pretty(&v).expect("json").as_bytes())?;
    written.push(plan_path);
    Ok(written)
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
fn export_specular(
    baked: &Baked,
    dir: &Path,
    opts: &BakeOptions,
    format: KtxFormat,
    written: &mut Vec<PathBuf>,
) -> Result<(), Error> {
    let faces = specular_faces(baked, opts.size);
    let skipped: Vec<String> =
        baked.mips.iter().enumerate().filter(|(_, m)| m.is_none()).map(|(i, _)| i.to_string()).collect();
    let roughness: Vec<String> =
        (0..baked.mips.len()).map(|m| format!("{:.4}", super::prefilter::mip_roughness(m, baked.mips.len()))).collect();
    let meta = vec![
        ("envscope:product".to_string(), "specular (GGX prefiltered radiance, n = v = r)".to_string()),
        ("envscope:roughness-per-level".to_string(), roughness.join(",")),
        ("envscope:skipped-levels".to_string(), skipped.join(",")),
    ];
    let levels: Vec<KtxLevel> = faces.iter().map(|f| KtxLevel { faces: f.iter().collect() }).collect();
    let path = dir.join("specular.ktx2");
    write(&path, &crate::io::ktx2::encode(&levels, format, &meta).with_path(&path)?)?;
    written.push(path);
    if opts.exr {
        for (m, f) in faces.iter().enumerate().filter(|(m, _)| baked.mips[*m].is_some()) {
            let cross = resample::join_faces(f, Layout::CubeCross).with_path(dir)?;
            let path = dir.join(format!("specular_mip{m}.exr"));
            crate::io::save(&path, &cross, &SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() })?;
            written.push(path);
        }
    }
    if opts.dds {
        let path = dir.join("specular.dds");
        let levels: Vec<Vec<&HdrImage>> = faces.iter().map(|f| f.iter().collect()).collect();
        write(&path, &crate::io::dds::encode_cube_rgba16f(&levels).with_path(&path)?)?;
        written.push(path);
    }
    Ok(())
}

/// `irradiance.ktx2`, and the EXR cross and DDS asked for.
fn export_irradiance(
    cube: &IrradianceCube,
    dir: &Path,
    opts: &BakeOptions,
    format: KtxFormat,
    written: &mut Vec<PathBuf>,
) -> Result<(), Error> {
    let faces = resample::split_faces(&cube.strip, Layout::CubeStrip).expect("strip");
    let path = dir.join("irradiance.ktx2");
    let meta = vec![("envscope:product".to_string(), "irradiance (exact cosine convolution)".to_string())];
    let level = KtxLevel { faces: faces.iter().collect() };
    write(&path, &crate::io::ktx2::encode(&[level], format, &meta).with_path(&path)?)?;
    written.push(path);
    if opts.exr {
        let path = dir.join("irradiance.exr");
        crate::io::save(&path, &resample::join_faces(&faces, Layout::CubeCross).with_path(dir)?, &Default::default())?;
        written.push(path);
    }
    if opts.dds {
        let path = dir.join("irradiance.dds");
        write(&path, &crate::io::dds::encode_cube_rgba16f(&[faces.iter().collect()]).with_path(&path)?)?;
        written.push(path);
    }
    Ok(())
}

/// `brdf_lut.ktx2` (RG), and the EXR (RGB: scale, bias, albedo) asked for.
fn export_lut(lut: &BrdfLut, dir: &Path, opts: &BakeOptions, written: &mut Vec<PathBuf>) -> Result<(), Error> {
    let path = dir.join("brdf_lut.ktx2");
    let lut_format = if opts.float32 { KtxFormat::Rg32F } else { KtxFormat::Rg16F };
    let level = KtxLevel { faces: vec![&lut.image] };
    write(&path, &crate::io::ktx2::encode(&[level], lut_format, &lut.metadata()).with_path(&path)?)?;
    written.push(path);
    if opts.exr {
        let path = dir.join("brdf_lut.exr");
        let save =
            SaveOptions { exr_precision: ExrPrecision::Float, exr_attributes: lut.metadata(), ..Default::default() };
        crate::io::save(&path, &lut.image, &save)?;
        written.push(path);
    }
    Ok(())
}

/// `sh9.json`, the glTF `EXT_lights_image_based` fragment `gltf_ibl.json` and the per-face
/// specular `.hdr` images it names.
fn export_sh(
    sh: &ShIrradiance,
    baked: &Baked,
    dir: &Path,
    opts: &BakeOptions,
    written: &mut Vec<PathBuf>,
) -> Result<(), Error> {
    let path = dir.join("sh9.json");
    let v = json!({
        "basis": "real SH, order [L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22], standard polynomials \
             in world (x, y, z), +Y up",
        "radiance_coefficients": sh.radiance,
        "irradiance_coefficients": sh.irradiance_coefficients(),
        "irradiance": "E(n) = sum irradiance_coefficients[i] * Y_i(n)",
        "window": "heat kernel exp(-t l (l + 1)) per band l",
        "window_t": sh.window_t,
    });
    write(&path, serde_json::to_string_pretty(&v).expect("json").as_bytes())?;
    written.push(path);
    let levels = baked.mips.len();
    let names = ["px", "nx", "py", "ny", "pz", "nz"];
    let images: Vec<serde_json::Value> = (0..levels)
        .flat_map(|m| {
            names
                .iter()
                .map(move |f| json!({"uri": format!("specular_m{m}_{f}.hdr"), "mimeType": "image/vnd.radiance"}))
        })
        .collect();
    let specular: Vec<Vec<usize>> = (0..levels).map(|m| (0..6).map(|f| m * 6 + f).collect()).collect();
    let frag = json!({
        "extensionsUsed": ["EXT_lights_image_based"],
        "extensions": {"EXT_lights_image_based": {"lights": [{
            "name": "envscope",
            "rotation": [0.0, 0.0, 0.0, 1.0],
            "intensity": 1.0,
            "irradianceCoefficients": sh.irradiance_coefficients(),
            "specularImageSize": opts.size,
            "specularImages": specular,
        }]}},
        "images": images,
    });
    let path = dir.join("gltf_ibl.json");
    write(&path, serde_json::to_string_pretty(&frag).expect("json").as_bytes())?;
    written.push(path);
    for (m, mip) in baked.mips.iter().enumerate() {
        let Some(mip) = mip else { continue };
        let faces = resample::split_faces(&mip.strip, Layout::CubeStrip).expect("strip");
        for (f, img) in faces.iter().enumerate() {
            let path = dir.join(format!("specular_m{m}_{}.hdr", names[f]));
            crate::io::save(&path, img, &Default::default())?;
            written.push(path);
        }
    }
    Ok(())
}
