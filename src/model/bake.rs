//! The Mips panel's model: bake options as the panel edits them, a finished bake, and each
//! product laid out for display (cross, the six faces, or equirect).
//!
//! Faces are in the crate's cube order (+X, -X, +Y, -Y, +Z, -Z; see `mapping::cube`).

use super::jobs::{JobError, JobProgress};
use super::map::MapData;
use crate::bake::device::{BakeDevice, Cpu};
use crate::bake::plan::SceneNeeds;
use crate::bake::run::{bake_on, export, BakeOptions, BakeSource, Baked, Exported};
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::mapping::{resample, Layout};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// What the bake is planned for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanFor {
    /// Every product at every level.
    Everything,
    /// The preview's scene with its material edits.
    CurrentScene,
}

/// Where the panel bakes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BakeDeviceChoice {
    Cpu,
    /// wgpu compute (the app falls back to the CPU, saying so, where no adapter works).
    Gpu,
}

impl BakeDeviceChoice {
    pub fn name(self) -> &'static str {
        match self {
            BakeDeviceChoice::Cpu => "cpu",
            BakeDeviceChoice::Gpu => "gpu",
        }
    }
}

/// Bake options as the panel edits them (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BakeSettings {
    pub size: usize,
    /// 0: the default chain (down to 16 px faces, at least 5 levels).
    pub mips: usize,
    pub samples: u32,
    pub lut_size: usize,
    pub lut_samples: u32,
    pub masking: Masking,
    pub irradiance_size: usize,
    pub plan_for: PlanFor,
    pub exr: bool,
    pub dds: bool,
    /// Also BC6H cubes: KTX2, and DDS when `dds` is on.
    pub bc6h: bool,
    pub float32: bool,
    pub device: BakeDeviceChoice,
    /// `bake --split-lights`: the map's lights added back as exact disks.
    pub split_lights: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        let d = BakeOptions::default();
        BakeSettings {
            size: d.size,
            mips: 0,
            samples: d.samples,
            lut_size: d.lut_size,
            lut_samples: d.lut_samples,
            masking: d.masking,
            irradiance_size: d.irradiance_size,
            plan_for: PlanFor::Everything,
            exr: true,
            dds: true,
            bc6h: false,
            float32: false,
            device: BakeDeviceChoice::Cpu,
            split_lights: false,
        }
    }
}

impl BakeSettings {
    pub fn options(&self) -> BakeOptions {
        BakeOptions {
            size: self.size.clamp(1, 4096),
            mips: (self.mips > 0).then_some(self.mips),
            samples: self.samples.max(1),
            lut_size: self.lut_size.clamp(1, 1024),
            lut_samples: self.lut_samples.max(1),
            masking: self.masking,
            irradiance_size: self.irradiance_size.clamp(1, 512),
            float32: self.float32,
            exr: self.exr,
            dds: self.dds,
            bc6h_ktx2: self.bc6h,
            bc6h_dds: self.bc6h && self.dds,
            split_lights: self.split_lights,
            ..Default::default()
        }
    }
}

/// A finished bake.
pub struct BakeResult {
    pub map_id: u64,
    pub baked: Arc<Baked>,
    pub options: BakeOptions,
    /// What the plan was made for ("everything" or the scene's name).
    pub planned_for: String,
    /// Planned for no scene: every product at every level (so any material can use it).
    pub every_product: bool,
    /// The map it was baked from (written into the exported files).
    pub source: BakeSource,
    /// Why the bake ran on another device than the one asked for (a GPU bake that fell back to
    /// the CPU).
    pub fallback: Option<String>,
}

/// Which product the panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MipProduct {
    Specular(usize),
    Irradiance,
    /// Level `m` of another baker's cube opened beside the bake ([`OpenedBake`]).
    Opened(usize),
}

/// How a cube is laid out on screen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MipLayout {
    Cross,
    Faces,
    Equirect,
}

impl MipLayout {
    pub const ALL: [MipLayout; 3] = [MipLayout::Cross, MipLayout::Faces, MipLayout::Equirect];
    pub fn name(self) -> &'static str {
        match self {
            MipLayout::Cross => "cross",
            MipLayout::Faces => "faces",
            MipLayout::Equirect => "equirect",
        }
    }
}

/// Bake the map for `scene` (`(name, needs)`; None: everything) on `device` (None: the CPU;
/// `Err(why)`: the device asked for could not be opened, so the CPU bakes and the result says
/// why). A bake the device fails part-way is baked again on the CPU, saying so.
pub fn run_bake(
    map: &MapData,
    options: BakeOptions,
    scene: Option<(String, SceneNeeds)>,
    progress: &JobProgress,
    device: Option<Result<Arc<dyn BakeDevice>, String>>,
) -> Result<BakeResult, JobError> {
    let every_product = scene.is_none();
    let mut planned_for =
        scene.as_ref().map_or_else(|| "everything (no scene)".to_string(), |(n, _)| format!("scene {n}"));
    if map.layout == crate::mapping::Layout::Equirect {
        crate::progress::Progress::update(progress, 0.0, "reducing the map");
    }
    let (image, note) = map.work_image(options.size);
    if let Some(note) = note {
        planned_for = format!("{planned_for}; the map {note} (envscope bake reads it whole)");
    }
    let needs = scene.as_ref().map(|(_, s)| s);
    let mut fallback = None;
    let on = |device: &dyn BakeDevice| bake_on(&image, map.layout, needs, &options, progress, device);
    let baked = match device {
        None => on(&Cpu),
        Some(Err(why)) => {
            fallback = Some(format!("no GPU for the bake ({why}): baked on the CPU"));
            on(&Cpu)
        }
        Some(Ok(device)) => match on(device.as_ref()) {
            Err(crate::error::ErrorKind::Device(e)) => {
                fallback = Some(format!("the GPU bake failed ({e}): baked on the CPU"));
                on(&Cpu)
            }
            other => other,
        },
    };
    let baked = baked.map_err(|e| match e {
        crate::error::ErrorKind::Cancelled(_) => JobError::Cancelled,
        other => JobError::failed(format!("{}: {other}", map.name)),
    })?;
    let source = BakeSource::of(&map.image);
    let source = match &map.path {
        Some(p) => source.with_file(p),
        None => BakeSource { path: map.name.clone(), ..source },
    };
    Ok(BakeResult { map_id: map.id, baked: Arc::new(baked), options, planned_for, every_product, source, fallback })
}

/// Write the bake's files into `dir`.
pub fn run_export(result: &BakeResult, dir: &Path) -> Result<Exported, JobError> {
    Ok(export(&result.baked, &result.source, dir, &result.options)?)
}

/// The first product a bake made (what the panel shows first).
pub fn first_product(baked: &Baked) -> MipProduct {
    match baked.mips.iter().position(Option::is_some) {
        Some(m) => MipProduct::Specular(m),
        None if baked.irradiance.is_some() => MipProduct::Irradiance,
        None => MipProduct::Specular(0),
    }
}

/// The image of `product` laid out as `layout` (None: that level was skipped).
pub fn product_image(baked: &Baked, product: MipProduct, layout: MipLayout) -> Option<HdrImage> {
    let strip = match product {
        MipProduct::Specular(m) => &baked.mips.get(m)?.as_ref()?.strip,
        MipProduct::Irradiance => &baked.irradiance.as_ref()?.strip,
        MipProduct::Opened(_) => return None,
    };
    strip_image(strip, layout)
}

/// A cube held as a 6:1 strip laid out as `layout`.
pub fn strip_image(strip: &HdrImage, layout: MipLayout) -> Option<HdrImage> {
    match layout {
        MipLayout::Faces => Some(strip.clone()),
        MipLayout::Cross => resample::split_faces(strip, Layout::CubeStrip)
            .ok()
            .and_then(|f| resample::join_faces(&f, Layout::CubeCross).ok()),
        MipLayout::Equirect => {
            let n = strip.height().max(1);
            let w = (4 * n).clamp(8, 1024);
            resample::resample(strip, Layout::CubeStrip, Layout::Equirect, w, w / 2, Some(1)).ok()
        }
    }
}

/// A product's mean and max error as the table prints them ("-" where it has none).
pub fn error_summary(r: &crate::bake::run::ProductReport) -> (String, String) {
    let Some(e) = &r.error else { return ("-".into(), "-".into()) };
    match (e.mean_relative(), e.max_relative(), e.max_abs()) {
        (Some(mean), Some(max), _) => (format!("{:.2}%", 100.0 * mean), format!("{:.2}%", 100.0 * max)),
        (_, _, Some(abs)) => ("-".into(), format!("{abs:.1e} abs")),
        _ => ("-".into(), "-".into()),
    }
}

/// Another baker's cube opened beside envscope's bake, graded with it (see `bake::grade`).
pub struct OpenedBake {
    pub map_id: u64,
    pub path: std::path::PathBuf,
    pub texture: crate::io::texture::Texture,
    pub grade: crate::bake::grade::BakeGrade,
    /// envscope's own bake of the same map graded at the same directions (its baked levels).
    pub own: Vec<crate::bake::grade::LevelGrade>,
    pub directions: usize,
}

impl OpenedBake {
    /// Level `m` of the opened cube as a 6:1 strip.
    pub fn level(&self, m: usize) -> Option<HdrImage> {
        (m < self.texture.levels.len()).then(|| self.texture.level_image(m))
    }
}

/// Directions the app grades at (fewer than the CLI's default, so that grading stays a few
/// seconds on big maps).
pub const APP_GRADE_DIRECTIONS: usize = 128;

/// Load the cube at `path`, grade it against the map, and grade `own` (envscope's bake of the
/// same map, if there is one) at the same directions.
pub fn run_open_bake(
    map: &MapData,
    path: std::path::PathBuf,
    own: Option<Arc<Baked>>,
    progress: &JobProgress,
) -> Result<OpenedBake, JobError> {
    use crate::bake::grade;
    use crate::progress::Progress;
    progress.update(0.0, "reading the cube");
    let texture = crate::io::load_texture(&path, &crate::io::Limits::default())?;
    let roughness = grade::roughness_for(&texture, None, false)
        .map_err(|e| JobError::failed(format!("{}: {e}", path.display())))?;
    let face_size = texture.levels.first().and_then(|faces| faces.first()).map_or(1, |f| f.width());
    let image = map.work_image(face_size).0;
    progress.update(0.05, "preparing the truth");
    let src = grade::GradeSource::new(&image, map.layout);
    let dirs = grade::grade_directions(APP_GRADE_DIRECTIONS);
    let total = texture.levels.len() + own.as_ref().map_or(0, |b| b.mips.iter().flatten().count());
    let name = path.file_name().unwrap_or_default().to_string_lossy().to_string();
    let mut done = 0;
    let mut step = |what: String| -> Result<(), crate::ErrorKind> {
        if progress.cancelled() {
            return Err(crate::ErrorKind::Cancelled("grading"));
        }
        progress.update(0.05 + 0.95 * done as f64 / total.max(1) as f64, &what);
        done += 1;
        Ok(())
    };
    let grade =
        grade::grade_texture(&src, &texture, &roughness, &dirs, &mut |m| step(format!("grading level {m} of {name}")))
            .map_err(|e| match e {
                crate::ErrorKind::Cancelled(_) => JobError::Cancelled,
                other => JobError::failed(format!("{}: {other}", path.display())),
            })?;
    let mut own_grades = Vec::new();
    if let Some(b) = &own {
        for mip in b.mips.iter().flatten() {
            step(format!("grading envscope's mip {}", mip.level))?;
            own_grades.push(grade::grade_level(&src, &mip.strip, mip.level, mip.roughness, &dirs));
        }
    }
    Ok(OpenedBake { map_id: map.id, path, texture, grade, own: own_grades, directions: APP_GRADE_DIRECTIONS })
}

/// A BRDF LUT's parameters: masking, size, samples per texel.
pub type LutKey = (crate::brdf::ggx::Masking, usize, u32);

/// Bake products one panel made that another can use instead of baking them again: BRDF LUTs
/// by their parameters (the LUT panel's and every bake's) and the split-sum products of the
/// latest bake of every product (the Preview's), for the map they were made of.
#[derive(Default)]
pub struct BakeCache {
    luts: Vec<(LutKey, Arc<crate::bake::brdf_lut::BrdfLut>, &'static str)>,
    split_sum: Option<(u64, Arc<crate::trace::split_sum::SplitSum>, String)>,
    /// Mip 0 of the latest bake that made it: the map it was baked from, the six-face strip
    /// and the face size (the Viewer compares the map with it).
    mip0: Option<(u64, Arc<HdrImage>, usize)>,
}

impl BakeCache {
    /// The LUT of `(masking, size, samples)` and who made it, if one was made.
    pub fn lut(&self, key: LutKey) -> Option<(Arc<crate::bake::brdf_lut::BrdfLut>, &'static str)> {
        self.luts.iter().find(|(k, _, _)| *k == key).map(|(_, l, who)| (l.clone(), *who))
    }

    pub fn add_lut(&mut self, key: LutKey, lut: Arc<crate::bake::brdf_lut::BrdfLut>, who: &'static str) {
        if self.lut(key).is_none() {
            // A LUT is at most a few MB; a handful of parameter sets stay.
            if self.luts.len() >= 8 {
                self.luts.remove(0);
            }
            self.luts.push((key, lut, who));
        }
    }

    /// A finished bake: its LUT, and its split-sum products when it made every product.
    pub fn add_bake(&mut self, b: &BakeResult) {
        let o = &b.options;
        if let Some(Some(m)) = b.baked.mips.first() {
            self.mip0 = Some((b.map_id, Arc::new(m.strip.clone()), m.size));
        }
        if let Some(l) = &b.baked.lut {
            self.add_lut((o.masking, o.lut_size, o.lut_samples), Arc::new(l.clone()), "the Mips bake");
        }
        if b.every_product && !b.baked.mips.is_empty() {
            let note = format!(
                "split-sum products: the Mips bake's ({}-texel faces, {} mips, {} samples per texel)",
                o.size,
                b.baked.mips.len(),
                o.samples
            );
            self.split_sum = Some((b.map_id, Arc::new(crate::trace::split_sum::SplitSum::from_baked(&b.baked)), note));
        }
    }

    /// Mip 0 of the latest bake of map `map_id` (six faces side by side) and its face size.
    pub fn mip0(&self, map_id: u64) -> Option<(Arc<HdrImage>, usize)> {
        self.mip0.as_ref().filter(|(id, _, _)| *id == map_id).map(|(_, s, n)| (s.clone(), *n))
    }

    /// The split-sum products of a full bake of map `map_id`, with the note that says whose.
    pub fn split_sum(&self, map_id: u64) -> Option<(Arc<crate::trace::split_sum::SplitSum>, String)> {
        self.split_sum.as_ref().filter(|(id, _, _)| *id == map_id).map(|(_, s, n)| (s.clone(), n.clone()))
    }

    /// A new map: the split-sum products of the old one go (LUTs do not depend on the map).
    pub fn map_changed(&mut self) {
        self.split_sum = None;
        self.mip0 = None;
    }
}
