//! Diffuse irradiance `E(n) = integral L(w) max(0, n . w) dw` by exact convolution: a sum over
//! every texel of the source with its exact solid angle, no sampling noise.
//!
//! The source is first reduced by power-preserving 2x2 halvings
//! ([`crate::mapping::resample::halve`]) to at most [`MAX_SOURCE_TEXELS`] texels: the cosine
//! lobe is so smooth that the reduction changes irradiance by far less than the 1e-3 the tests
//! allow, while the convolution costs outputs x source texels.

use super::texels::TexelSet;
use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use glam::Vec3;

/// Largest source used for the convolution (256 x 128 equirect).
pub const MAX_SOURCE_TEXELS: usize = 256 * 128;
/// Largest rest used beside the hot texels ([`IrradianceCube::from_split`]).
pub const SPLIT_REST_TEXELS: usize = 128 * 64;

/// A reduced, sanitized source ready for convolution.
pub struct ConvolutionSource {
    texels: TexelSet,
    pub width: usize,
    pub height: usize,
}

impl ConvolutionSource {
    pub fn new(img: &HdrImage, layout: Layout) -> ConvolutionSource {
        let mut src = img.sanitized().0;
        while src.width() * src.height() > MAX_SOURCE_TEXELS && src.width() % 2 == 0 && src.height() % 2 == 0 {
            src = resample::halve(&src, layout);
        }
        ConvolutionSource { texels: TexelSet::new(&src, layout), width: src.width(), height: src.height() }
    }

    /// Irradiance at unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Rgb {
        self.texels.irradiance(n)
    }
}

/// An irradiance cube map (KTX2 face order, `size x size` faces, stored as a 6:1 strip).
pub struct IrradianceCube {
    pub size: usize,
    pub strip: HdrImage,
    pub seconds: f64,
}

impl IrradianceCube {
    pub fn bake(img: &HdrImage, layout: Layout, size: usize) -> IrradianceCube {
        Self::bake_on(img, layout, size, &super::device::Cpu).expect("the CPU does every pass")
    }

    /// [`Self::bake`], the convolution on `device`.
    pub fn bake_on(
        img: &HdrImage,
        layout: Layout,
        size: usize,
        device: &dyn super::device::BakeDevice,
    ) -> Result<IrradianceCube, super::device::DeviceError> {
        let t0 = std::time::Instant::now();
        let size = size.max(1);
        let src = ConvolutionSource::new(img, layout);
        let strip = device.irradiance(&src.texels, size)?;
        Ok(IrradianceCube { size, strip, seconds: t0.elapsed().as_secs_f64() })
    }

    /// [`Self::bake_on`] from the source's split: its hot texels at their own directions and
    /// solid angles plus its rest reduced to at most [`SPLIT_REST_TEXELS`] (the rest holds no
    /// value above the split's threshold, so the cosine lobe averages it as well at 128 x 64
    /// as at 256 x 128; the hot texels keep their exact place). A quarter of the texel pairs of
    /// the plain reduction, or less.
    pub fn from_split(
        src: &super::prefilter::PrefilterSource,
        size: usize,
        device: &dyn super::device::BakeDevice,
    ) -> Result<IrradianceCube, super::device::DeviceError> {
        let t0 = std::time::Instant::now();
        let size = size.max(1);
        let split = src.split();
        let level = (0..split.levels())
            .find(|&j| {
                let r = split.rest(j);
                r.width() * r.height() <= SPLIT_REST_TEXELS
            })
            .unwrap_or(split.levels() - 1);
        let mut texels = split.rest_set(level);
        let hot = split.hot_set(0);
        texels.extend_from(&hot, 0..hot.len());
        let strip = device.irradiance(&texels, size)?;
        Ok(IrradianceCube { size, strip, seconds: t0.elapsed().as_secs_f64() })
    }

    /// Irradiance at `n` (nearest texel).
    pub fn lookup(&self, n: Vec3) -> Rgb {
        resample::sample_nearest(&self.strip, Layout::CubeStrip, n)
    }
}
