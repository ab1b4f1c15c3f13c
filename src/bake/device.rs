//! Where a bake's heavy passes run. The CPU ([`Cpu`]) is the reference implementation; the wgpu
//! compute bake (`gpu::bake::GpuBaker`, feature `gpu`) implements the same trait over the same
//! prepared inputs (the source's split, the chain's rest pyramid, each level's texel sets), so
//! the planning, the split, the error report and the export are shared and only the sums move.
//!
//! The passes: mip 0 (the source averaged over each cube texel, with the source's hot part on
//! the cube beside it), each glossy level through its [`LevelFilter`], the irradiance cube (a
//! cosine sum over a [`TexelSet`]) and a fresh BRDF LUT (only where no shipped or cached table
//! has the parameters: see [`super::brdf_lut::BrdfLut::stored_with`]).

use super::prefilter::{ChainSource, LevelFilter, PrefilterSource};
use super::texels::TexelSet;
use crate::brdf::ggx::Masking;
use crate::image::HdrImage;
use crate::mapping::{resample, Layout};

/// Why a device could not do a pass.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{device}: {message}")]
pub struct DeviceError {
    pub device: String,
    pub message: String,
}

/// Mip 0 and the source's hot part on the cube (None where nothing is hot), as `6 size x size`
/// strips.
pub type Mip0 = (HdrImage, Option<HdrImage>);

/// A device that runs a bake's passes.
pub trait BakeDevice: Send + Sync {
    /// What runs the passes, for reports: "cpu (2 threads)", "NVIDIA H100 (Vulkan, DiscreteGpu)".
    fn describe(&self) -> String;

    /// Mip 0 of a `size` cube from `src`, with `src`'s hot part on the same cube.
    fn mip0(&self, src: &PrefilterSource, size: usize) -> Result<Mip0, DeviceError>;

    /// The filter of a glossy level (by default the CPU's choice by cost).
    fn level_filter(&self, chain: &ChainSource, roughness: f32, face: usize, samples: u32) -> LevelFilter {
        LevelFilter::new(chain, roughness, face, samples)
    }

    /// A glossy level of `face`-texel faces through `filter`, as a strip.
    fn level(&self, chain: &ChainSource, filter: &LevelFilter, face: usize) -> Result<HdrImage, DeviceError>;

    /// The irradiance `sum L max(0, n.l) omega` of `texels` at every texel centre of a `size`
    /// cube strip.
    fn irradiance(&self, texels: &TexelSet, size: usize) -> Result<HdrImage, DeviceError>;

    /// A freshly integrated `size x size` BRDF LUT (scale, bias, albedo) with `samples` points.
    fn lut(&self, size: usize, masking: Masking, samples: u32) -> Result<HdrImage, DeviceError>;
}

/// The multithreaded CPU: the reference every other device is tested against.
#[derive(Clone, Copy, Debug, Default)]
pub struct Cpu;

impl BakeDevice for Cpu {
    fn describe(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn mip0(&self, src: &PrefilterSource, size: usize) -> Result<Mip0, DeviceError> {
        Ok(cpu_mip0(src, size))
    }

    fn level(&self, chain: &ChainSource, filter: &LevelFilter, face: usize) -> Result<HdrImage, DeviceError> {
        Ok(filter.bake_strip(chain, face))
    }

    fn irradiance(&self, texels: &TexelSet, size: usize) -> Result<HdrImage, DeviceError> {
        let (w, h) = Layout::CubeStrip.dims_for_size(size.max(1));
        Ok(HdrImage::from_fn(w, h, |x, y| {
            let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
            texels.irradiance(n)
        }))
    }

    fn lut(&self, size: usize, masking: Masking, samples: u32) -> Result<HdrImage, DeviceError> {
        Ok(super::brdf_lut::BrdfLut::bake(size, masking, samples).image)
    }
}

/// Mip 0 on the CPU: a source at least as fine as the cube is splatted (sub-texels of the
/// source into the cube texel holding them), a coarser one resampled.
pub fn cpu_mip0(src: &PrefilterSource, size: usize) -> Mip0 {
    let size = size.max(1);
    let (w, h) = Layout::CubeStrip.dims_for_size(size);
    let (image, layout) = src.source();
    if let Some(c) = src.constant() {
        return (HdrImage::filled(w, h, c), None);
    }
    let hot = src.split();
    let hot_part = (hot.hot_texels > 0).then(|| hot.hot(0));
    if image.width() * image.height() >= w * h {
        resample::splat_pair_to_cube_strip(image, hot_part, layout, size).expect("valid layouts")
    } else {
        let cube =
            |img: &HdrImage| resample::resample(img, layout, Layout::CubeStrip, w, h, None).expect("valid layouts");
        (cube(image), hot_part.map(cube))
    }
}
