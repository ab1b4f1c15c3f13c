//! KTX2 writing (uncompressed float formats), built on the `ktx2` crate's header, level-index
//! and data-format-descriptor types (the crate itself only reads), and reading ([`decode`]:
//! the formats of [`TexelFormat`], Zstandard supercompression) into a [`Texture`].
//!
//! Formats: RGBA16F / RGBA32F / BC6H unsigned float (cube maps with mips, 2D images) and
//! RG16F / RG32F (the BRDF LUT). Level data is stored smallest level first, as the spec
//! recommends, each level aligned to the texel block size; cube faces are in KTX2 order `+X, -X, +Y, -Y, +Z, -Z` with
//! `KTXorientation = rd` (rows top to bottom).

use super::texture::{Shape, TexelFormat, Texture};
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
    /// `VK_FORMAT_BC6H_UFLOAT_BLOCK`: 4x4 blocks of 16 bytes ([`super::texture::encode_bc6h`]).
    Bc6hUfloat,
}

impl KtxFormat {
    fn vk_format(self) -> u32 {
        match self {
            KtxFormat::Rgba16F => 97,
            KtxFormat::Rgba32F => 109,
            KtxFormat::Rg16F => 83,
            KtxFormat::Rg32F => 103,
            KtxFormat::Bc6hUfloat => 143,
        }
    }
    fn channels(self) -> usize {
        match self {
            KtxFormat::Rgba16F | KtxFormat::Rgba32F => 4,
            KtxFormat::Rg16F | KtxFormat::Rg32F => 2,
            KtxFormat::Bc6hUfloat => 3,
        }
    }
    /// The header's `typeSize`: bytes of a channel, 1 for block-compressed formats.
    fn channel_bytes(self) -> usize {
        match self {
            KtxFormat::Rgba16F | KtxFormat::Rg16F => 2,
            KtxFormat::Rgba32F | KtxFormat::Rg32F => 4,
            KtxFormat::Bc6hUfloat => 1,
        }
    }
    /// Bytes of a texel block (a texel, or a 4x4 BC6H block).
    fn texel_bytes(self) -> usize {
        match self {
            KtxFormat::Bc6hUfloat => 16,
            _ => self.channels() * self.channel_bytes(),
        }
    }
}

/// One mip level: one image per face (1 or 6), all the same size.
pub struct KtxLevel<'a> {
    pub faces: Vec<&'a HdrImage>,
}

fn encode_texels(img: &HdrImage, format: KtxFormat, out: &mut Vec<u8>) {
    if format == KtxFormat::Bc6hUfloat {
        out.extend_from_slice(&super::texture::encode_bc6h(img));
        return;
    }
    // Rows in parallel into the output's own memory (a 256 px chain is 2M values).
    use rayon::prelude::*;
    let (channels, bytes) = (format.channels(), format.channel_bytes());
    let row_bytes = img.width() * channels * bytes;
    let start = out.len();
    out.resize(start + row_bytes * img.height(), 0);
    if row_bytes == 0 {
        return;
    }
    out[start..].par_chunks_mut(row_bytes).enumerate().for_each(|(y, row)| {
        for (p, texel) in img.row(y).iter().zip(row.chunks_exact_mut(channels * bytes)) {
            let vals = [p[0], p[1], p[2], 1.0];
            for (v, slot) in vals[..channels].iter().zip(texel.chunks_exact_mut(bytes)) {
                match bytes {
                    2 => slot.copy_from_slice(&super::half_clamped(*v).to_le_bytes()),
                    _ => slot.copy_from_slice(&v.to_le_bytes()),
                }
            }
        }
    });
}

/// The data format descriptor: one basic block, from the KTX2 / Khronos Data Format specs
/// (RGBSDA float samples; BC6H: colour model 131, 4x4x1x1 blocks of 16 bytes, one 128-bit
/// sample, unsigned float from 0.0 to 1.0 as the spec's template for `UFLOAT` writes).
fn dfd(format: KtxFormat) -> Vec<u8> {
    let mut block = Vec::new();
    let bc6h = format == KtxFormat::Bc6hUfloat;
    let dim = |d: u8| NonZeroU8::new(d).expect("non-zero");
    let header = DfdBlockHeaderBasic {
        color_model: ktx2::ColorModel::new(if bc6h { 131 } else { 1 }), // BC6H or RGBSDA
        color_primaries: ktx2::ColorPrimaries::new(1),                  // BT.709
        transfer_function: ktx2::TransferFunction::new(1),              // linear
        flags: DataFormatFlags::STRAIGHT_ALPHA,
        texel_block_dimensions: if bc6h { [dim(4), dim(4), dim(1), dim(1)] } else { [dim(1); 4] },
        bytes_planes: [format.texel_bytes() as u8, 0, 0, 0, 0, 0, 0, 0],
    };
    block.extend_from_slice(&header.as_bytes());
    if bc6h {
        let s = SampleInformation {
            bit_offset: 0,
            bit_length: dim(128),
            channel_type: 0, // KHR_DF_CHANNEL_BC6H_COLOR
            channel_type_qualifiers: ChannelTypeQualifiers::FLOAT,
            sample_positions: [0; 4],
            lower: 0.0f32.to_bits(),
            upper: 1.0f32.to_bits(),
        };
        block.extend_from_slice(&s.as_bytes());
    } else {
        let bits = (format.channel_bytes() * 8) as u16;
        let channel_ids = [0u8, 1, 2, 15];
        for (k, &id) in channel_ids[..format.channels()].iter().enumerate() {
            let s = SampleInformation {
                bit_offset: k as u16 * bits,
                bit_length: dim(bits as u8),
                channel_type: id,
                channel_type_qualifiers: ChannelTypeQualifiers::FLOAT | ChannelTypeQualifiers::SIGNED,
                sample_positions: [0; 4],
                lower: (-1.0f32).to_bits(),
                upper: 1.0f32.to_bits(),
            };
            block.extend_from_slice(&s.as_bytes());
        }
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
    encode_with(levels, format, metadata, |_, _, img, out| encode_texels(img, format, out))
}

/// [`encode`] with each face's bytes supplied by `face_bytes(level, face, image, out)`, for
/// callers that already hold them (a bake that encoded its BC6H blocks once to measure them).
pub fn encode_with(
    levels: &[KtxLevel],
    format: KtxFormat,
    metadata: &[(String, String)],
    face_bytes: impl Fn(usize, usize, &HdrImage, &mut Vec<u8>),
) -> Result<Vec<u8>, ErrorKind> {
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
        .enumerate()
        .map(|(m, l)| {
            let mut bytes = Vec::new();
            for (f, img) in l.faces.iter().enumerate() {
                face_bytes(m, f, img, &mut bytes);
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

/// The texel format of a KTX2 `vkFormat`, for the formats the reader decodes.
fn texel_format(vk: u32) -> Option<TexelFormat> {
    Some(match vk {
        143 => TexelFormat::Bc6hUfloat,
        144 => TexelFormat::Bc6hSfloat,
        97 => TexelFormat::Rgba16F,
        109 => TexelFormat::Rgba32F,
        106 => TexelFormat::Rgb32F,
        83 => TexelFormat::Rg16F,
        103 => TexelFormat::Rg32F,
        76 => TexelFormat::R16F,
        100 => TexelFormat::R32F,
        122 => TexelFormat::R11G11B10F,
        123 => TexelFormat::Rgb9E5,
        _ => return None,
    })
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

/// Name the level whose index entry, or whose data, lies past the end of the file (the `ktx2`
/// crate only says that the file ended).
fn check_level_index(bytes: &[u8]) -> Result<(), ErrorKind> {
    if bytes.len() < Header::LENGTH || !bytes.starts_with(&[0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB]) {
        return Ok(());
    }
    let u32_at = |k: usize| u32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
    let u64_at = |k: usize| u64::from_le_bytes(bytes[k..k + 8].try_into().expect("8 bytes"));
    // A level count beyond 32 cannot be a real chain (2^32 texels a side); Shape::check says so.
    let levels = (u32_at(40).max(1) as usize).min(32);
    for m in 0..levels {
        let entry = Header::LENGTH + m * LevelIndex::LENGTH;
        if entry + LevelIndex::LENGTH > bytes.len() {
            return Err(ErrorKind::Truncated(format!(
                "the KTX2 file ends ({} bytes) inside the level index, at level {m}'s entry",
                bytes.len()
            )));
        }
        let (offset, length) = (u64_at(entry), u64_at(entry + 8));
        if offset.checked_add(length).is_none_or(|end| end > bytes.len() as u64) {
            return Err(ErrorKind::Truncated(format!(
                "KTX2 level {m}'s data (bytes {offset}..{}) lies past the end of the file ({} bytes)",
                offset.saturating_add(length),
                bytes.len()
            )));
        }
    }
    Ok(())
}

/// Check the data format descriptor against the spec's framing (the pixels are read by
/// `vkFormat`, which the DFD only restates): what is wrong, in words, or None.
fn dfd_problem(bytes: &[u8], offset: usize, length: usize) -> Option<String> {
    let dfd = bytes.get(offset..offset.checked_add(length)?)?;
    let u32_at = |k: usize| dfd.get(k..k + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let total = u32_at(0)? as usize;
    if total != length {
        let block_size = u32_at(8).map(|v| (v >> 16) as usize);
        let detail = match block_size {
            Some(b) if b >= 24 && length >= 28 && (length - 28) % 12 == 0 && (b - 24) % 16 == 0 => format!(
                "; its {} samples are 12 bytes each instead of 16 (the 4-byte samplePosition word is missing), \
                 while descriptorBlockSize says {b}",
                (length - 28) / 12
            ),
            Some(b) => format!("; descriptorBlockSize says {b}"),
            None => String::new(),
        };
        return Some(format!(
            "the data format descriptor's dfdTotalSize is {total} bytes but the index's dfdByteLength is {length}{detail}"
        ));
    }
    None
}

/// Decode a KTX2 file: 2D or cube, any level count, the formats of [`TexelFormat`], no
/// supercompression or Zstandard. A data format descriptor that contradicts its own framing
/// (forge-ibl-bake 0.1.0 writes 12-byte samples) is read leniently by `vkFormat` and said in
/// [`Texture::warnings`]; everything the pixels depend on is checked, and sizes are checked
/// against `limits` before any level is allocated or decompressed.
pub fn decode(bytes: &[u8], limits: &super::Limits) -> Result<Texture, ErrorKind> {
    let bad = |why: String| ErrorKind::Malformed(format!("KTX2: {why}"));
    check_level_index(bytes)?;
    let reader = ktx2::Reader::new(bytes).map_err(|e| parse_error(e, bytes.len()))?;
    let header = reader.header();
    let supercompression = match header.supercompression_scheme {
        None => None,
        Some(s) if s == ktx2::SupercompressionScheme::Zstandard => Some("zstd"),
        Some(s) => {
            return Err(ErrorKind::Unsupported(format!(
                "KTX2 supercompression {s:?}: envscope reads uncompressed and Zstandard levels"
            )))
        }
    };
    let vk = header.format.map(|f| f.value()).unwrap_or(0);
    let format = texel_format(vk).ok_or_else(|| {
        ErrorKind::Unsupported(format!(
            "KTX2 vkFormat {vk}{}: envscope reads BC6H, RGBA/RGB/RG/R 16F and 32F, B10G11R11 and E5B9G9R9",
            if vk == 0 { " (undefined, a Basis Universal file)" } else { "" }
        ))
    })?;
    if header.pixel_depth > 1 || header.layer_count > 1 {
        return Err(ErrorKind::Unsupported(format!(
            "KTX2 with pixelDepth {} and layerCount {}: 3D textures and arrays are not environment maps",
            header.pixel_depth, header.layer_count
        )));
    }
    let shape = Shape {
        width: header.pixel_width as usize,
        height: header.pixel_height.max(1) as usize,
        faces: header.face_count as usize,
        levels: (header.level_count.max(1)) as usize,
    };
    shape.check("KTX2", limits)?;
    let mut warnings = Vec::new();
    if let Some(p) = dfd_problem(bytes, header.index.dfd_byte_offset as usize, header.index.dfd_byte_length as usize) {
        warnings.push(format!("{p} (read by vkFormat {vk}, {})", format.name()));
    }
    let orientation = reader
        .key_value_data()
        .find(|(k, _)| *k == "KTXorientation")
        .map(|(_, v)| String::from_utf8_lossy(v).trim_end_matches('\0').to_string());
    let flip_rows = shape.faces == 1 && orientation.as_deref().is_some_and(|o| o.starts_with("ru"));
    let mut levels = Vec::with_capacity(shape.levels);
    for (m, level) in reader.levels().enumerate() {
        let (lw, lh) = shape.level_size(m);
        let face_bytes = format.image_bytes(lw, lh);
        let need = face_bytes * shape.faces as u64;
        let decompressed;
        let data = match supercompression {
            None => {
                if (level.data.len() as u64) < need {
                    return Err(ErrorKind::Truncated(format!(
                        "KTX2 level {m} holds {} bytes; {} face(s) of {lw}x{lh} {} need {need}",
                        level.data.len(),
                        shape.faces,
                        format.name()
                    )));
                }
                level.data
            }
            Some(_) => {
                if level.uncompressed_byte_length != need {
                    return Err(bad(format!(
                        "level {m}'s uncompressedByteLength is {}; {} face(s) of {lw}x{lh} {} are {need} bytes",
                        level.uncompressed_byte_length,
                        shape.faces,
                        format.name()
                    )));
                }
                let mut out = vec![0u8; need as usize];
                let n = ruzstd::decoding::FrameDecoder::new()
                    .decode_all(level.data, &mut out)
                    .map_err(|e| bad(format!("level {m}'s Zstandard data does not decode: {e}")))?;
                if n as u64 != need {
                    return Err(ErrorKind::Truncated(format!(
                        "KTX2 level {m} decompresses to {n} bytes of the {need} its size needs"
                    )));
                }
                decompressed = out;
                &decompressed[..]
            }
        };
        let faces = (0..shape.faces)
            .map(|f| {
                let start = f * face_bytes as usize;
                let img = format.decode_image(&data[start..start + face_bytes as usize], lw, lh);
                if flip_rows {
                    HdrImage::from_fn(lw, lh, |x, y| img.get(x, lh - 1 - y))
                } else {
                    img
                }
            })
            .collect();
        levels.push(faces);
    }
    let metadata = reader
        .key_value_data()
        .map(|(k, v)| (k.to_string(), String::from_utf8_lossy(v).trim_end_matches('\0').to_string()))
        .collect();
    Ok(Texture { container: "KTX2", format, levels, metadata, supercompression, warnings })
}
