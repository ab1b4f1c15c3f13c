//! Diffuse irradiance `E(n) = integral L(w) max(0, n . w) dw` by exact convolution: a sum over
//! every texel of the source with its exact solid angle, no sampling noise.
//!
//! The source is first reduced by power-preserving 2x2 halvings
//! ([`crate::mapping::resample::halve`]) to at most [`MAX_SOURCE_TEXELS`] texels: the cosine
//! lobe is so smooth that the reduction changes irradiance by far less than the 1e-3 the tests
//! allow, while the convolution costs outputs x source texels.

use crate::image::{HdrImage, Rgb};
use crate::mapping::{resample, Layout};
use glam::Vec3;
use rayon::prelude::*;

/// Largest source used for the convolution (256 x 128 equirect).
pub const MAX_SOURCE_TEXELS: usize = 256 * 128;

/// A reduced, sanitized source ready for convolution: texel directions, solid angles and
/// radiance.
pub struct ConvolutionSource {
    dirs: Vec<Vec3>,
    weighted: Vec<[f64; 3]>,
    pub width: usize,
    pub height: usize,
}

impl ConvolutionSource {
    pub fn new(img: &HdrImage, layout: Layout) -> ConvolutionSource {
        let mut src = img.sanitized().0;
        while src.width() * src.height() > MAX_SOURCE_TEXELS && src.width() % 2 == 0 && src.height() % 2 == 0 {
            src = resample::halve(&src, layout);
        }
        let (w, h) = (src.width(), src.height());
        let mut dirs = Vec::with_capacity(w * h);
        let mut weighted = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let omega = layout.texel_solid_angle(w, h, x, y);
                if let (Some(d), true) = (layout.texel_dir(w, h, x, y), omega > 0.0) {
                    dirs.push(d);
                    weighted.push(src.get(x, y).map(|c| c as f64 * omega));
                }
            }
        }
        ConvolutionSource { dirs, weighted, width: w, height: h }
    }

    /// Irradiance at unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Rgb {
        let mut acc = [0.0f64; 3];
        for (d, c) in self.dirs.iter().zip(&self.weighted) {
            let cos = n.dot(*d);
            if cos > 0.0 {
                for k in 0..3 {
                    acc[k] += c[k] * cos as f64;
                }
            }
        }
        acc.map(|v| v as f32)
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
        let t0 = std::time::Instant::now();
        let size = size.max(1);
        let src = ConvolutionSource::new(img, layout);
        let (w, h) = Layout::CubeStrip.dims_for_size(size);
        let mut strip = HdrImage::new(w, h);
        strip.pixels_mut().par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, p) in row.iter_mut().enumerate() {
                let n = Layout::CubeStrip.texel_dir(w, h, x, y).expect("strips have no empty cells");
                *p = src.irradiance(n);
            }
        });
        IrradianceCube { size, strip, seconds: t0.elapsed().as_secs_f64() }
    }

    /// Irradiance at `n` (nearest texel).
    pub fn lookup(&self, n: Vec3) -> Rgb {
        resample::sample_nearest(&self.strip, Layout::CubeStrip, n)
    }
}
