//! Display transforms: exposure, tone mapping, sRGB encoding and perceptual colour maps.
//!
//! Shared by PNG export and the viewer so that both show the same picture. Inputs are linear
//! scene-referred RGB; outputs are display-encoded (sRGB transfer) values in `[0, 1]`.

use crate::image::{luminance, Rgb};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// sRGB transfer function (linear to encoded), for one channel in `[0, 1]`.
/// Mirror: `fn srgb_encode` in shaders/tonemap.wgsl.
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse sRGB transfer (encoded to linear).
#[inline]
pub fn srgb_decode(x: f32) -> f32 {
    if x <= 0.040_45 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// How scene values become display values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ToneMap {
    /// Clamp to `[0, 1]`, then sRGB.
    #[default]
    Clamp,
    /// `x / (1 + x)` per channel, then sRGB.
    Reinhard,
    /// Stephen Hill's fit of the ACES RRT + ODT, then sRGB.
    AcesFitted,
    /// Luminance in stops (EV) mapped to the `viridis` map over `[-8, +8]` EV
    /// around the exposure.
    FalseColour,
    /// `log10` luminance as grey over `[-4, +4]` decades.
    LogLuminance,
}

impl ToneMap {
    pub const ALL: [ToneMap; 5] =
        [ToneMap::Clamp, ToneMap::Reinhard, ToneMap::AcesFitted, ToneMap::FalseColour, ToneMap::LogLuminance];

    pub fn name(self) -> &'static str {
        match self {
            ToneMap::Clamp => "clamp",
            ToneMap::Reinhard => "reinhard",
            ToneMap::AcesFitted => "aces",
            ToneMap::FalseColour => "false-colour",
            ToneMap::LogLuminance => "log-luminance",
        }
    }

    /// Map linear `rgb` with exposure `ev` (stops) and additive `offset` to display values.
    pub fn apply(self, rgb: Rgb, ev: f32, offset: f32) -> Rgb {
        let gain = ev.exp2();
        let c = rgb.map(|v| if v.is_finite() { v * gain + offset } else { 0.0 });
        match self {
            ToneMap::Clamp => c.map(srgb_encode),
            ToneMap::Reinhard => c.map(|v| srgb_encode(v.max(0.0) / (1.0 + v.max(0.0)))),
            ToneMap::AcesFitted => aces_fitted(c).map(srgb_encode),
            ToneMap::FalseColour => {
                let y = luminance(c).max(1e-30);
                viridis(((y.log2() + 8.0) / 16.0).clamp(0.0, 1.0))
            }
            ToneMap::LogLuminance => {
                let y = luminance(c).max(1e-30);
                let g = ((y.log10() + 4.0) / 8.0).clamp(0.0, 1.0);
                [g; 3]
            }
        }
    }
}

impl FromStr for ToneMap {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ToneMap::ALL.into_iter().find(|t| t.name() == s).ok_or_else(|| {
            let names: Vec<_> = ToneMap::ALL.iter().map(|t| t.name()).collect();
            crate::error::UnknownName {
                what: "tone map",
                given: s.into(),
                expected: format!("one of {}", names.join(", ")),
            }
        })
    }
}

/// Stephen Hill's ACES fit (sRGB primaries in, display-linear out).
/// Mirror: `fn aces` in shaders/tonemap.wgsl.
fn aces_fitted(c: Rgb) -> Rgb {
    const IN: [[f32; 3]; 3] = [[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]];
    const OUT: [[f32; 3]; 3] =
        [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]];
    let mul =
        |m: &[[f32; 3]; 3], v: Rgb| -> Rgb { [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2]) };
    let v = mul(&IN, c.map(|x| x.max(0.0)));
    let rrt_odt = v.map(|x| {
        let a = x * (x + 0.024_578_6) - 0.000_090_537;
        let b = x * (0.983_729 * x + 0.432_951) + 0.238_081;
        a / b
    });
    mul(&OUT, rrt_odt).map(|x| x.clamp(0.0, 1.0))
}

#[inline]
fn poly6(c: &[[f32; 3]; 7], t: f32) -> Rgb {
    let mut out = [0.0; 3];
    for ch in 0..3 {
        let mut acc = c[6][ch];
        for k in (0..6).rev() {
            acc = acc * t + c[k][ch];
        }
        out[ch] = acc.clamp(0.0, 1.0);
    }
    out
}

/// Viridis colour map (polynomial fit), `t in [0, 1]`, display-encoded output.
pub fn viridis(t: f32) -> Rgb {
    const C: [[f32; 3]; 7] = [
        [0.277_727_33, 0.005_407_344_5, 0.334_099_8],
        [0.105_093_04, 1.404_613_5, 1.384_590_2],
        [-0.330_861_83, 0.214_847_56, 0.095_095_16],
        [-4.634_230_5, -5.799_101, -19.332_441],
        [6.228_27, 14.179_933, 56.690_55],
        [4.776_385, -13.745_145, -65.353_03],
        [-5.435_456, 4.645_852_6, 26.312_435],
    ];
    poly6(&C, t.clamp(0.0, 1.0))
}

/// Inferno colour map (polynomial fit), `t in [0, 1]`, display-encoded output.
pub fn inferno(t: f32) -> Rgb {
    const C: [[f32; 3]; 7] = [
        [0.000_218_940_37, 0.001_651_004_6, -0.019_480_898],
        [0.106_513_42, 0.563_956_44, 3.932_712_4],
        [11.602_493, -3.972_854, -15.942_394],
        [-41.703_996, 17.436_4, 44.354_145],
        [77.162_94, -33.402_36, -81.807_31],
        [-71.319_43, 32.626_064, 73.209_52],
        [25.131_126, -12.242_669, -23.070_325],
    ];
    poly6(&C, t.clamp(0.0, 1.0))
}

/// A diverging colour map for signed values, `t in [-1, 1]`: blue (-1) through light grey (0)
/// to red (+1), after Moreland's cool-warm; display-encoded output.
pub fn diverging(t: f32) -> Rgb {
    const COOL: Rgb = [0.230, 0.299, 0.754];
    const MID: Rgb = [0.865, 0.865, 0.865];
    const WARM: Rgb = [0.706, 0.016, 0.150];
    let t = if t.is_nan() { 0.0 } else { t.clamp(-1.0, 1.0) };
    let (a, b, f) = if t < 0.0 { (MID, COOL, -t) } else { (MID, WARM, t) };
    [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f]
}

/// Display-encoded `[0,1]` RGB to 8-bit.
#[inline]
pub fn to_u8(c: Rgb) -> [u8; 3] {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}
