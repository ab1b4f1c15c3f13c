//! GPU texture files read back as images: the texel formats the KTX2 and DDS readers share
//! (BC6H, half and float RGBA/RGB/RG/R, R11G11B10F, RGB9E5), and the decoded [`Texture`]
//! (2D or cube, with its mip chain).
//!
//! Conventions: faces in KTX2 / D3D order `+X, -X, +Y, -Y, +Z, -Z` (see
//! [`crate::mapping::cube`]), rows top to bottom, level 0 the largest. Missing channels decode
//! as 0 (R, RG formats). BC6H blocks are decoded with `bcdec_rs` (a port of bcdec), 4x4 blocks
//! covering `ceil(w/4) x ceil(h/4)` of a level, the padding of faces smaller than a block
//! dropped. Decoded values are passed on as they are (a half-float file may hold Inf or NaN:
//! the map's statistics count them and every consumer sanitizes them, as for EXR).

use crate::error::ErrorKind;
use crate::image::{HdrImage, Rgb};
use serde::Serialize;

/// A texel format a texture file can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum TexelFormat {
    Bc6hUfloat,
    Bc6hSfloat,
    Rgba16F,
    Rgba32F,
    Rgb32F,
    Rg16F,
    Rg32F,
    R16F,
    R32F,
    /// `B10G11R11_UFLOAT_PACK32` / `DXGI_FORMAT_R11G11B10_FLOAT`: red in the low 11 bits.
    R11G11B10F,
    /// `E5B9G9R9_UFLOAT_PACK32` / `DXGI_FORMAT_R9G9B9E5_SHAREDEXP`: red in the low 9 bits.
    Rgb9E5,
}

impl TexelFormat {
    pub fn name(self) -> &'static str {
        match self {
            TexelFormat::Bc6hUfloat => "BC6H unsigned float",
            TexelFormat::Bc6hSfloat => "BC6H signed float",
            TexelFormat::Rgba16F => "RGBA16F",
            TexelFormat::Rgba32F => "RGBA32F",
            TexelFormat::Rgb32F => "RGB32F",
            TexelFormat::Rg16F => "RG16F",
            TexelFormat::Rg32F => "RG32F",
            TexelFormat::R16F => "R16F",
            TexelFormat::R32F => "R32F",
            TexelFormat::R11G11B10F => "R11G11B10F",
            TexelFormat::Rgb9E5 => "RGB9E5",
        }
    }

    pub fn is_block_compressed(self) -> bool {
        matches!(self, TexelFormat::Bc6hUfloat | TexelFormat::Bc6hSfloat)
    }

    /// Bytes of one block (a texel for uncompressed formats, 4x4 texels for BC6H).
    pub fn block_bytes(self) -> usize {
        match self {
            TexelFormat::Bc6hUfloat | TexelFormat::Bc6hSfloat => 16,
            TexelFormat::Rgba16F => 8,
            TexelFormat::Rgba32F => 16,
            TexelFormat::Rgb32F => 12,
            TexelFormat::Rg16F => 4,
            TexelFormat::Rg32F => 8,
            TexelFormat::R16F => 2,
            TexelFormat::R32F => 4,
            TexelFormat::R11G11B10F | TexelFormat::Rgb9E5 => 4,
        }
    }

    /// Bytes of one `w x h` image (one face of one level).
    pub fn image_bytes(self, w: usize, h: usize) -> u64 {
        if self.is_block_compressed() {
            w.div_ceil(4) as u64 * h.div_ceil(4) as u64 * 16
        } else {
            w as u64 * h as u64 * self.block_bytes() as u64
        }
    }

    /// Decode one `w x h` image from exactly [`Self::image_bytes`] bytes.
    pub fn decode_image(self, bytes: &[u8], w: usize, h: usize) -> HdrImage {
        debug_assert_eq!(bytes.len() as u64, self.image_bytes(w, h));
        let pixels: Vec<Rgb> = match self {
            TexelFormat::Bc6hUfloat | TexelFormat::Bc6hSfloat => {
                return decode_bc6h(bytes, w, h, self == TexelFormat::Bc6hSfloat);
            }
            _ => bytes.chunks_exact(self.block_bytes()).map(|t| self.decode_texel(t)).collect(),
        };
        HdrImage::from_pixels(w, h, pixels).expect("sized")
    }

    fn decode_texel(self, t: &[u8]) -> Rgb {
        let f16 = |k: usize| half::f16::from_le_bytes([t[2 * k], t[2 * k + 1]]).to_f32();
        let f32 = |k: usize| f32::from_le_bytes([t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]]);
        let packed = || u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
        match self {
            TexelFormat::Rgba16F => [f16(0), f16(1), f16(2)],
            TexelFormat::Rgba32F | TexelFormat::Rgb32F => [f32(0), f32(1), f32(2)],
            TexelFormat::Rg16F => [f16(0), f16(1), 0.0],
            TexelFormat::Rg32F => [f32(0), f32(1), 0.0],
            TexelFormat::R16F => [f16(0), 0.0, 0.0],
            TexelFormat::R32F => [f32(0), 0.0, 0.0],
            TexelFormat::R11G11B10F => {
                let p = packed();
                [small_float(p & 0x7FF, 6), small_float((p >> 11) & 0x7FF, 6), small_float(p >> 22, 5)]
            }
            TexelFormat::Rgb9E5 => {
                let p = packed();
                let scale = (2.0f64).powi((p >> 27) as i32 - 15 - 9) as f32;
                [(p & 0x1FF) as f32 * scale, ((p >> 9) & 0x1FF) as f32 * scale, ((p >> 18) & 0x1FF) as f32 * scale]
            }
            TexelFormat::Bc6hUfloat | TexelFormat::Bc6hSfloat => unreachable!("block formats decode by block"),
        }
    }
}

/// An unsigned 11- or 10-bit float (5-bit exponent, bias 15, `mantissa_bits` of mantissa, no
/// sign), as in R11G11B10F.
fn small_float(bits: u32, mantissa_bits: u32) -> f32 {
    let exponent = (bits >> mantissa_bits) & 0x1F;
    let mantissa = (bits & ((1 << mantissa_bits) - 1)) as f32 / (1u32 << mantissa_bits) as f32;
    match exponent {
        0 => mantissa * (2.0f32).powi(-14),
        31 if mantissa == 0.0 => f32::INFINITY,
        31 => f32::NAN,
        e => (2.0f32).powi(e as i32 - 15) * (1.0 + mantissa),
    }
}

/// Decode BC6H blocks (row-major, `ceil(w/4) x ceil(h/4)`) into a `w x h` image.
fn decode_bc6h(bytes: &[u8], w: usize, h: usize, signed: bool) -> HdrImage {
    let (bw, bh) = (w.div_ceil(4), h.div_ceil(4));
    let mut img = HdrImage::new(w, h);
    let mut block = [0u16; 48];
    for by in 0..bh {
        for bx in 0..bw {
            let k = (by * bw + bx) * 16;
            bcdec_rs::bc6h_half(&bytes[k..k + 16], &mut block, 12, signed);
            for j in 0..4 {
                let y = by * 4 + j;
                if y >= h {
                    break;
                }
                for i in 0..4 {
                    let x = bx * 4 + i;
                    if x >= w {
                        break;
                    }
                    let t = &block[j * 12 + i * 3..j * 12 + i * 3 + 3];
                    img.set(x, y, [0, 1, 2].map(|c| half::f16::from_bits(t[c]).to_f32()));
                }
            }
        }
    }
    img
}

/// `v` as BC6H unsigned float can hold it: NaN and negatives 0, at most 65504.
pub fn bc6h_representable(v: f32) -> f32 {
    if v.is_nan() || v <= 0.0 {
        0.0
    } else {
        v.min(65504.0)
    }
}

/// Encode a `w x h` image as BC6H unsigned-float blocks (`ceil(w/4) x ceil(h/4)`, row-major)
/// with `block_compression`'s CPU encoder (its `basic` quality). The image is first made what
/// the format can hold: NaN and negatives become 0 and values above 65504 (the largest half)
/// become 65504, never Inf; faces smaller than a block, and edges of sizes that are not a
/// multiple of 4, are padded by repeating the last row and column, as the format requires
/// whole blocks.
pub fn encode_bc6h(img: &HdrImage) -> Vec<u8> {
    let (w, h) = (img.width(), img.height());
    let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
    let mut rgba = vec![half::f16::ZERO; pw * ph * 4];
    for y in 0..ph {
        for x in 0..pw {
            let p = img.get(x.min(w - 1), y.min(h - 1));
            let k = (y * pw + x) * 4;
            for c in 0..3 {
                rgba[k + c] = half::f16::from_f32(bc6h_representable(p[c]));
            }
            rgba[k + 3] = half::f16::ONE;
        }
    }
    let variant = block_compression::CompressionVariant::BC6H(block_compression::BC6HSettings::basic());
    let mut blocks = vec![0u8; TexelFormat::Bc6hUfloat.image_bytes(w, h) as usize];
    // One row of blocks at a time, rows in parallel (the encoder itself is serial).
    let row_bytes = pw / 4 * 16;
    use rayon::prelude::*;
    blocks.par_chunks_mut(row_bytes).zip(rgba.par_chunks(pw * 4 * 4)).for_each(|(out, texels)| {
        block_compression::encode::compress_rgba16(variant, texels, out, pw as u32, 4, (pw * 4) as u32);
    });
    blocks
}

/// A decoded texture file: `levels[m][face]`, level 0 first, 1 face (2D) or 6 (a cube).
#[derive(Clone, Debug)]
pub struct Texture {
    /// `"KTX2"` or `"DDS"`.
    pub container: &'static str,
    pub format: TexelFormat,
    pub levels: Vec<Vec<HdrImage>>,
    /// KTX2 key/value pairs (DDS has none).
    pub metadata: Vec<(String, String)>,
    /// The supercompression the levels were stored with (`"zstd"`), if any.
    pub supercompression: Option<&'static str>,
    /// What was wrong with the file but could still be read (a lenient reading), in words.
    pub warnings: Vec<String>,
}

impl Texture {
    /// The value of metadata `key`, if present.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    pub fn is_cube(&self) -> bool {
        self.levels[0].len() == 6
    }

    /// Width and height of level 0.
    pub fn size(&self) -> (usize, usize) {
        (self.levels[0][0].width(), self.levels[0][0].height())
    }

    /// Level `m` as one image: a cube's faces side by side in face order (the crate's
    /// `cube-strip` layout), a 2D texture's image itself.
    pub fn level_image(&self, m: usize) -> HdrImage {
        let faces = &self.levels[m];
        if faces.len() == 1 {
            return faces[0].clone();
        }
        let n = faces[0].width();
        HdrImage::from_fn(6 * n, n, |x, y| faces[x / n].get(x % n, y))
    }

    /// The roughness of each level written by envscope (`envscope:roughness-per-level`), if
    /// present and one number per level.
    pub fn roughness_per_level(&self) -> Option<Vec<f32>> {
        let v: Vec<f32> = self
            .value("envscope:roughness-per-level")?
            .split(',')
            .map(|s| s.trim().parse().ok())
            .collect::<Option<_>>()?;
        (v.len() == self.levels.len()).then_some(v)
    }

    /// One line: `"cube, RGBA16F, 9 levels, 256 px faces"`.
    pub fn describe(&self) -> String {
        let (w, h) = self.size();
        let shape = if self.is_cube() { format!("{w} px faces") } else { format!("{w}x{h}") };
        format!(
            "{} {}, {}, {} level{}, {shape}{}",
            self.container,
            if self.is_cube() { "cube" } else { "2D" },
            self.format.name(),
            self.levels.len(),
            if self.levels.len() == 1 { "" } else { "s" },
            self.supercompression.map(|s| format!(", {s} supercompressed")).unwrap_or_default()
        )
    }

    pub fn summary(&self) -> TextureSummary {
        let (w, h) = self.size();
        TextureSummary {
            container: self.container,
            kind: if self.is_cube() { "cube" } else { "2d" },
            format: self.format.name(),
            levels: self.levels.len(),
            width: w,
            height: h,
            supercompression: self.supercompression,
            warnings: self.warnings.clone(),
        }
    }
}

/// What `info` reports of a texture file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TextureSummary {
    pub container: &'static str,
    /// `"cube"` or `"2d"`.
    pub kind: &'static str,
    pub format: &'static str,
    pub levels: usize,
    /// Level 0's width and height (a cube's face size).
    pub width: usize,
    pub height: usize,
    pub supercompression: Option<&'static str>,
    pub warnings: Vec<String>,
}

/// The shape a texture header declares, checked before any level is allocated.
pub(crate) struct Shape {
    pub width: usize,
    pub height: usize,
    pub faces: usize,
    pub levels: usize,
}

impl Shape {
    /// Validate the declared shape against `limits` and the format's rules; `what` names the
    /// container in errors.
    pub fn check(&self, what: &str, limits: &super::Limits) -> Result<(), ErrorKind> {
        if self.faces != 1 && self.faces != 6 {
            return Err(ErrorKind::Malformed(format!("{what}: {} faces; a texture has 1 or 6 (a cube)", self.faces)));
        }
        if self.faces == 6 && self.width != self.height {
            return Err(ErrorKind::Malformed(format!(
                "{what}: cube faces must be square, the header says {}x{}",
                self.width, self.height
            )));
        }
        limits.check(self.width as u64, (self.height as u64).saturating_mul(self.faces as u64))?;
        let most = crate::bake::prefilter::full_chain_length(self.width.max(self.height));
        if self.levels == 0 || self.levels > most {
            return Err(ErrorKind::Malformed(format!(
                "{what}: {} mip levels; a {}x{} texture has 1 to {most}",
                self.levels, self.width, self.height
            )));
        }
        Ok(())
    }

    /// Width and height of level `m`.
    pub fn level_size(&self, m: usize) -> (usize, usize) {
        ((self.width >> m).max(1), (self.height >> m).max(1))
    }
}
