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

    /// Irradiance at `n` (nearest texel).
    pub fn lookup(&self, n: Vec3) -> Rgb {
        resample::sample_nearest(&self.strip, Layout::CubeStrip, n)
    }
}
