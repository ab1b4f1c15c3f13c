//! KTX2 writing (uncompressed float formats), built on the `ktx2` crate's header, level-index
//! and data-format-descriptor types (the crate itself only reads).
//!
//! Formats: RGBA16F / RGBA32F (cube maps with mips, 2D images) and RG16F / RG32F (the BRDF
//! LUT). Level data is stored smallest level first, as the spec recommends, each level aligned
//! to the texel size; cube faces are in KTX2 order `+X, -X, +Y, -Y, +Z, -Z` with
//! `KTXorientation = rd` (rows top to bottom).

use crate::error::ErrorKind;
use crate::image::HdrImage;
use ktx2::{
    ChannelTypeQualifiers, DataFormatFlags, DfdBlockHeaderBasic, DfdHeader, Format, Header, Index, LevelIndex,
    SampleInformation,
};
use std::num::NonZeroU8;

/// Texel format of a written KTX2 file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KtxFormat {
    Rgba16F,
    Rgba32F,
    Rg16F,
    Rg32F,
}

impl KtxFormat {
    fn vk_format(self) -> u32 {
        match self {
            KtxFormat::Rgba16F => 97,
            KtxFormat::Rgba32F => 109,
            KtxFormat::Rg16F => 83,
            KtxFormat::Rg32F => 103,
        }
    }
    fn channels(self) -> usize {
        match self {
            KtxFormat::Rgba16F | KtxFormat::Rgba32F => 4,
            KtxFormat::Rg16F | KtxFormat::Rg32F => 2,
        }
    }
    fn channel_bytes(self) -> usize {
        match self {
            KtxFormat::Rgba16F | KtxFormat::Rg16F => 2,
            KtxFormat::Rgba32F | KtxFormat::Rg32F => 4,
        }
    }
    fn texel_bytes(self) -> usize {
        self.channels() * self.channel_bytes()
    }
}

/// One mip level: one image per face (1 or 6), all the same size.
pub struct KtxLevel<'a> {
    pub faces: Vec<&'a HdrImage>,
}

fn encode_texels(img: &HdrImage, format: KtxFormat, out: &mut Vec<u8>) {
    for p in img.pixels() {
        let vals = [p[0], p[1], p[2], 1.0];
        for &v in &vals[..format.channels()] {
            match format.channel_bytes() {
                2 => out.extend_from_slice(&super::half_clamped(v).to_le_bytes()),
                _ => out.extend_from_slice(&v.to_le_bytes()),
            }
        }
    }
}

fn dfd(format: KtxFormat) -> Vec<u8> {
    let bits = (format.channel_bytes() * 8) as u16;
    let mut block = Vec::new();
    let header = DfdBlockHeaderBasic {
        color_model: ktx2::ColorModel::new(1),             // RGBSDA
        color_primaries: ktx2::ColorPrimaries::new(1),     // BT.709
        transfer_function: ktx2::TransferFunction::new(1), // linear
        flags: DataFormatFlags::STRAIGHT_ALPHA,
        texel_block_dimensions: [NonZeroU8::new(1).unwrap(); 4],
        bytes_planes: [format.texel_bytes() as u8, 0, 0, 0, 0, 0, 0, 0],
    };
    block.extend_from_slice(&header.as_bytes());
    let channel_ids = [0u8, 1, 2, 15];
    for (k, &id) in channel_ids[..format.channels()].iter().enumerate() {
        let s = SampleInformation {
            bit_offset: k as u16 * bits,
            bit_length: NonZeroU8::new(bits as u8).unwrap(),
            channel_type: id,
            channel_type_qualifiers: ChannelTypeQualifiers::FLOAT | ChannelTypeQualifiers::SIGNED,
            sample_positions: [0; 4],
            lower: (-1.0f32).to_bits(),
            upper: 1.0f32.to_bits(),
        };
        block.extend_from_slice(&s.as_bytes());
    }
    let block_size = (DfdHeader::LENGTH + block.len()) as u16;
    let mut out = Vec::new();
    out.extend_from_slice(&((4 + block_size as u32).to_le_bytes()));
    out.extend_from_slice(&DfdHeader::BASIC.as_bytes(block_size));
    out.extend_from_slice(&block);
    out
}

fn kvd(pairs: &[(String, String)]) -> Vec<u8> {
    let mut all: Vec<(String, String)> = vec![("KTXorientation".into(), "rd".into())];
    all.extend(pairs.iter().cloned());
    all.sort_by(|a, b| a.0.cmp(&b.0));
    let mut out = Vec::new();
    for (k, v) in all {
        let len = k.len() + 1 + v.len() + 1;
        out.extend_from_slice(&(len as u32).to_le_bytes());
        out.extend_from_slice(k.as_bytes());
        out.push(0);
        out.extend_from_slice(v.as_bytes());
        out.push(0);
        while out.len() % 4 != 0 {
            out.push(0);
        }
    }
    out
}

/// Encode levels (level 0 first) as a KTX2 file.
pub fn encode(levels: &[KtxLevel], format: KtxFormat, metadata: &[(String, String)]) -> Result<Vec<u8>, ErrorKind> {
    let first = levels
        .first()
        .and_then(|l| l.faces.first())
        .ok_or_else(|| ErrorKind::Invalid("KTX2 needs at least one level".into()))?;
    let faces = levels[0].faces.len();
    if faces != 1 && faces != 6 {
        return Err(ErrorKind::Invalid(format!("KTX2 needs 1 or 6 faces, got {faces}")));
    }
    let (w, h) = (first.width(), first.height());
    if faces == 6 && w != h {
        return Err(ErrorKind::Invalid("cube faces must be square".into()));
    }
    for (m, l) in levels.iter().enumerate() {
        let (lw, lh) = ((w >> m).max(1), (h >> m).max(1));
        if l.faces.len() != faces || l.faces.iter().any(|f| f.width() != lw || f.height() != lh) {
            return Err(ErrorKind::Invalid(format!("KTX2 level {m} must hold {faces} images of {lw}x{lh}")));
        }
    }
    let dfd = dfd(format);
    let kvd = kvd(metadata);
    let index_end = Header::LENGTH + levels.len() * LevelIndex::LENGTH;
    let dfd_offset = index_end;
    let kvd_offset = dfd_offset + dfd.len();
    let data_start = kvd_offset + kvd.len();
    let align = format.texel_bytes().max(4);
    // Encode each level's texels.
    let encoded: Vec<Vec<u8>> = levels
        .iter()
        .map(|l| {
            let mut bytes = Vec::new();
            for f in &l.faces {
                encode_texels(f, format, &mut bytes);
            }
            bytes
        })
        .collect();
    // Smallest level first in the file.
    let mut offsets = vec![0u64; levels.len()];
    let mut body = Vec::new();
    for m in (0..levels.len()).rev() {
        while (data_start + body.len()) % align != 0 {
            body.push(0);
        }
        offsets[m] = (data_start + body.len()) as u64;
        body.extend_from_slice(&encoded[m]);
    }
    let header = Header {
        format: Format::new(format.vk_format()),
        type_size: format.channel_bytes() as u32,
        pixel_width: w as u32,
        pixel_height: h as u32,
        pixel_depth: 0,
        layer_count: 0,
        face_count: faces as u32,
        level_count: levels.len() as u32,
        supercompression_scheme: None,
        index: Index {
            dfd_byte_offset: dfd_offset as u32,
            dfd_byte_length: dfd.len() as u32,
            kvd_byte_offset: if kvd.is_empty() { 0 } else { kvd_offset as u32 },
            kvd_byte_length: kvd.len() as u32,
            sgd_byte_offset: 0,
            sgd_byte_length: 0,
        },
    };
    let mut out = Vec::with_capacity(kvd_offset + kvd.len() + body.len());
    out.extend_from_slice(&header.as_bytes());
    for (m, bytes) in encoded.iter().enumerate() {
        let li = LevelIndex {
            byte_offset: offsets[m],
            byte_length: bytes.len() as u64,
            uncompressed_byte_length: bytes.len() as u64,
        };
        out.extend_from_slice(&li.as_bytes());
    }
    out.extend_from_slice(&dfd);
    out.extend_from_slice(&kvd);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A decoded KTX2 file: `levels[m][face]` (level 0 first) plus its key-value pairs.
pub struct KtxImage {
    pub format: KtxFormat,
    pub levels: Vec<Vec<HdrImage>>,
    pub metadata: Vec<(String, String)>,
}

impl KtxImage {
    /// The value of metadata `key`, if present.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

/// What the `ktx2` crate's parse errors mean for a user.
fn parse_error(e: ktx2::ParseError, len: usize) -> ErrorKind {
    match e {
        ktx2::ParseError::BadMagic => ErrorKind::BadMagic {
            format: "KTX2",
            detail: "the file does not start with the KTX 2.0 identifier («KTX 20»)".into(),
        },
        ktx2::ParseError::UnexpectedEnd => ErrorKind::Truncated(format!(
            "the KTX2 file ends ({len} bytes) before the data its header and level index describe"
        )),
        ktx2::ParseError::ZeroWidth => ErrorKind::Malformed("KTX2: pixelWidth is 0".into()),
        ktx2::ParseError::ZeroFaceCount => ErrorKind::Malformed("KTX2: faceCount is 0".into()),
        other => ErrorKind::Malformed(format!("KTX2: {other}")),
    }
}

/// Decode a KTX2 file in one of the formats [`encode`] writes (uncompressed RGBA/RG 16F/32F,
/// 2D or cube, any level count). RG formats decode with the third channel 0.
pub fn decode(bytes: &[u8], limits: &super::Limits) -> Result<KtxImage, ErrorKind> {
    let bad = |why: String| ErrorKind::Invalid(format!("KTX2: {why}"));
    let reader = ktx2::Reader::new(bytes).map_err(|e| parse_error(e, bytes.len()))?;
    let header = reader.header();
    if header.supercompression_scheme.is_some() {
        return Err(bad("supercompressed files are not supported".into()));
    }
    let vk = header.format.map(|f| f.value()).unwrap_or(0);
    let format = [KtxFormat::Rgba16F, KtxFormat::Rgba32F, KtxFormat::Rg16F, KtxFormat::Rg32F]
        .into_iter()
        .find(|f| f.vk_format() == vk)
        .ok_or_else(|| bad(format!("VkFormat {vk} is not one of RGBA16F/RGBA32F/RG16F/RG32F")))?;
    let faces = header.face_count.max(1) as usize;
    if header.pixel_depth > 1 || header.layer_count > 1 {
        return Err(bad("3D textures and arrays are not supported".into()));
    }
    let (w, h) = (header.pixel_width as usize, (header.pixel_height.max(1)) as usize);
    limits.check(w as u64, (h * faces) as u64)?;
    let texel = format.texel_bytes();
    let mut levels = Vec::new();
    for (m, level) in reader.levels().enumerate() {
        let (lw, lh) = ((w >> m).max(1), (h >> m).max(1));
        let need = faces * lw * lh * texel;
        if level.data.len() < need {
            return Err(bad(format!(
                "level {m} holds {} bytes, {faces} faces of {lw}x{lh} need {need}",
                level.data.len()
            )));
        }
        let mut images = Vec::with_capacity(faces);
        for f in 0..faces {
            let face_bytes = &level.data[f * lw * lh * texel..(f + 1) * lw * lh * texel];
            let pixels = face_bytes
                .chunks_exact(texel)
                .map(|t| {
                    let ch = |k: usize| -> f32 {
                        match format.channel_bytes() {
                            2 => half::f16::from_le_bytes([t[2 * k], t[2 * k + 1]]).to_f32(),
                            _ => f32::from_le_bytes([t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]]),
                        }
                    };
                    if format.channels() == 4 {
                        [ch(0), ch(1), ch(2)]
                    } else {
                        [ch(0), ch(1), 0.0]
                    }
                })
                .collect();
            images.push(HdrImage::from_pixels(lw, lh, pixels).expect("sized"));
        }
        levels.push(images);
    }
    if levels.is_empty() {
        return Err(bad("no levels".into()));
    }
    let metadata = reader
        .key_value_data()
        .map(|(k, v)| (k.to_string(), String::from_utf8_lossy(v).trim_end_matches('\0').to_string()))
        .collect();
    Ok(KtxImage { format, levels, metadata })
}
