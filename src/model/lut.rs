//! The BRDF LUT panel's model: the options, a baked table, the readout at a point and the
//! table as an image.
//!
//! Axes: x = NdotV in [0, 1], y = perceptual roughness in [0, 1] (up), the table's texel
//! centres at `(i + 0.5) / size`. `F = F0 * scale + bias`; `E = scale + bias` is the
//! single-scattering directional albedo at F0 = 1, and `1 - E` the energy multiple scattering
//! would return (the compensation factor `1 + F0 (1 - E) / E` of Fdez-Agüera 2019).

use super::jobs::{JobError, JobProgress};
use crate::bake::brdf_lut::BrdfLut;
use crate::brdf::ggx::Masking;
use crate::progress::Progress;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What the image shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LutChannel {
    /// R = scale, G = bias (the usual picture).
    ScaleBias,
    Scale,
    Bias,
    Albedo,
}

impl LutChannel {
    pub const ALL: [LutChannel; 4] = [LutChannel::ScaleBias, LutChannel::Scale, LutChannel::Bias, LutChannel::Albedo];
    pub fn name(self) -> &'static str {
        match self {
            LutChannel::ScaleBias => "scale (R), bias (G)",
            LutChannel::Scale => "scale",
            LutChannel::Bias => "bias",
            LutChannel::Albedo => "albedo E = scale + bias",
        }
    }
}

/// LUT options and the slice positions (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LutSettings {
    pub masking: Masking,
    pub size: usize,
    pub samples: u32,
    pub channel: LutChannel,
    /// The slice along NdotV is at this roughness; the slice along roughness at `slice_n_dot_v`.
    pub slice_roughness: f32,
    pub slice_n_dot_v: f32,
}

impl Default for LutSettings {
    fn default() -> Self {
        LutSettings {
            masking: Masking::Separable,
            size: 128,
            samples: 1024,
            channel: LutChannel::ScaleBias,
            slice_roughness: 0.5,
            slice_n_dot_v: 0.5,
        }
    }
}

impl LutSettings {
    /// What the bake uses: masking, size and samples as clamped for [`BrdfLut::bake`].
    pub fn bake_params(&self) -> (Masking, usize, u32) {
        (self.masking, self.size.clamp(4, 1024), self.samples.max(1))
    }
}

/// A baked LUT.
pub struct LutResult {
    pub lut: Arc<BrdfLut>,
}

/// Bake the LUT.
pub fn run_lut(settings: &LutSettings, progress: &JobProgress) -> Result<LutResult, JobError> {
    progress.update(0.1, &format!("{:?} masking, {} samples per texel", settings.masking, settings.samples));
    let (masking, size, samples) = settings.bake_params();
    let lut = BrdfLut::bake(size, masking, samples);
    progress.update(1.0, "done");
    Ok(LutResult { lut: Arc::new(lut) })
}

/// What the readout shows at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LutReadout {
    pub n_dot_v: f32,
    pub roughness: f32,
    pub scale: f32,
    pub bias: f32,
    /// `scale + bias`.
    pub albedo: f32,
    /// `1 - albedo`: the energy lost by single scattering at F0 = 1.
    pub multiple_scattering: f32,
    /// `1 / albedo`: the energy compensation factor at F0 = 1.
    pub compensation: f32,
}

pub fn readout(lut: &BrdfLut, n_dot_v: f32, roughness: f32) -> LutReadout {
    let [scale, bias, _] = lut.lookup(n_dot_v, roughness);
    let albedo = scale + bias;
    LutReadout {
        n_dot_v,
        roughness,
        scale,
        bias,
        albedo,
        multiple_scattering: 1.0 - albedo,
        compensation: if albedo > 0.0 { 1.0 / albedo } else { 1.0 },
    }
}

/// The table as RGBA8 rows in `channel`, roughness 0 at the bottom (so the plot's y axis goes
/// up).
pub fn lut_rgba8(lut: &BrdfLut, channel: LutChannel) -> Vec<u8> {
    let n = lut.size;
    let mut rgba = Vec::with_capacity(n * n * 4);
    for y in (0..n).rev() {
        for x in 0..n {
            let [s, b, e] = lut.texel(x, y);
            let c = match channel {
                LutChannel::ScaleBias => {
                    [(s.clamp(0.0, 1.0) * 255.0).round() as u8, (b.clamp(0.0, 1.0) * 255.0).round() as u8, 0]
                }
                LutChannel::Scale => crate::tonemap::to_u8(crate::tonemap::inferno(s)),
                LutChannel::Bias => crate::tonemap::to_u8(crate::tonemap::inferno(b)),
                LutChannel::Albedo => crate::tonemap::to_u8(crate::tonemap::inferno(e)),
            };
            rgba.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
    }
    rgba
}
