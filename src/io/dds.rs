//! DDS writing: RGBA16F cube maps with mips (DX10 header, `DXGI_FORMAT_R16G16B16A16_FLOAT`),
//! and reading ([`decode`]): DX10 and legacy headers, 2D and cube, with mips, in the formats of
//! [`TexelFormat`].
//!
//! BC6H (`DXGI_FORMAT_BC6H_UF16`) is written by [`encode_cube_bc6h`]. Faces follow D3D order
//! (`+X, -X, +Y, -Y, +Z, -Z`, the same as KTX2), each face followed by its whole mip chain.

use super::texture::{Shape, TexelFormat, Texture};
use crate::error::ErrorKind;
use crate::image::HdrImage;

/// Encode a cube map: `levels[m][face]`, level 0 first, square faces halving per level.
pub fn encode_cube_rgba16f(levels: &[Vec<&HdrImage>]) -> Result<Vec<u8>, ErrorKind> {
    encode_cube(levels, false, |_, _, _, _| {})
}

/// [`encode_cube_rgba16f`] in BC6H unsigned float (`DXGI_FORMAT_BC6H_UF16`), each face of each
/// level encoded by [`super::texture::encode_bc6h`] (faces under 4x4 padded to a block).
pub fn encode_cube_bc6h(levels: &[Vec<&HdrImage>]) -> Result<Vec<u8>, ErrorKind> {
    encode_cube_bc6h_with(levels, |_, _, img, out| out.extend_from_slice(&super::texture::encode_bc6h(img)))
}

/// [`encode_cube_bc6h`] with each face's blocks supplied by `face_blocks(level, face, image,
/// out)`, for callers that already hold them.
pub fn encode_cube_bc6h_with(
    levels: &[Vec<&HdrImage>],
    face_blocks: impl Fn(usize, usize, &HdrImage, &mut Vec<u8>),
) -> Result<Vec<u8>, ErrorKind> {
    encode_cube(levels, true, face_blocks)
}

fn encode_cube(
    levels: &[Vec<&HdrImage>],
    bc6h: bool,
    bc6h_blocks: impl Fn(usize, usize, &HdrImage, &mut Vec<u8>),
) -> Result<Vec<u8>, ErrorKind> {
    let first = levels
        .first()
        .and_then(|l| l.first())
        .ok_or_else(|| ErrorKind::Invalid("DDS needs at least one level".into()))?;
    let n = first.width();
    for (m, l) in levels.iter().enumerate() {
        let s = (n >> m).max(1);
        if l.len() != 6 || l.iter().any(|f| f.width() != s || f.height() != s) {
            return Err(ErrorKind::Invalid(format!("DDS level {m} must hold 6 faces of {s}x{s}")));
        }
    }
    let mut out = Vec::new();
    let u32le = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
    out.extend_from_slice(b"DDS ");
    u32le(&mut out, 124);
    // CAPS | HEIGHT | WIDTH | PIXELFORMAT | MIPMAPCOUNT, and PITCH (uncompressed) or
    // LINEARSIZE (block-compressed: the bytes of level 0).
    let (size_flag, pitch) =
        if bc6h { (0x80000, TexelFormat::Bc6hUfloat.image_bytes(n, n) as u32) } else { (0x8, (n * 8) as u32) };
    u32le(&mut out, 0x1 | 0x2 | 0x4 | 0x1000 | 0x20000 | size_flag);
    u32le(&mut out, n as u32);
    u32le(&mut out, n as u32);
    u32le(&mut out, pitch);
    u32le(&mut out, 0);
    u32le(&mut out, levels.len() as u32);
    for _ in 0..11 {
        u32le(&mut out, 0);
    }
    // DDS_PIXELFORMAT with FOURCC "DX10".
    u32le(&mut out, 32);
    u32le(&mut out, 0x4);
    out.extend_from_slice(b"DX10");
    for _ in 0..5 {
        u32le(&mut out, 0);
    }
    // caps: COMPLEX | TEXTURE | MIPMAP; caps2: CUBEMAP and all six faces.
    u32le(&mut out, 0x8 | 0x1000 | 0x40_0000);
    u32le(&mut out, 0x200 | 0xFC00);
    u32le(&mut out, 0);
    u32le(&mut out, 0);
    u32le(&mut out, 0);
    // DDS_HEADER_DXT10: the format, TEXTURE2D, TEXTURECUBE, one cube.
    u32le(&mut out, if bc6h { 95 } else { 10 });
    u32le(&mut out, 3);
    u32le(&mut out, 0x4);
    u32le(&mut out, 1);
    u32le(&mut out, 0);
    for face in 0..6 {
        for (m, level) in levels.iter().enumerate() {
            if bc6h {
                bc6h_blocks(m, face, level[face], &mut out);
                continue;
            }
            for p in level[face].pixels() {
                for v in [p[0], p[1], p[2], 1.0] {
                    out.extend_from_slice(&super::half_clamped(v).to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}

/// The texel format of a `DXGI_FORMAT`, for the formats the reader decodes.
fn dxgi_format(code: u32) -> Option<TexelFormat> {
    Some(match code {
        95 => TexelFormat::Bc6hUfloat,
        96 => TexelFormat::Bc6hSfloat,
        10 => TexelFormat::Rgba16F,
        2 => TexelFormat::Rgba32F,
        6 => TexelFormat::Rgb32F,
        34 => TexelFormat::Rg16F,
        16 => TexelFormat::Rg32F,
        54 => TexelFormat::R16F,
        41 => TexelFormat::R32F,
        26 => TexelFormat::R11G11B10F,
        67 => TexelFormat::Rgb9E5,
        _ => return None,
    })
}

/// The texel format of a legacy header's FourCC (a `D3DFORMAT` number or four characters).
fn legacy_format(fourcc: u32) -> Result<TexelFormat, ErrorKind> {
    Ok(match fourcc {
        113 => TexelFormat::Rgba16F,
        116 => TexelFormat::Rgba32F,
        112 => TexelFormat::Rg16F,
        115 => TexelFormat::Rg32F,
        111 => TexelFormat::R16F,
        114 => TexelFormat::R32F,
        _ => {
            let text: String =
                fourcc.to_le_bytes().iter().map(|&b| if b.is_ascii_graphic() { b as char } else { '?' }).collect();
            return Err(ErrorKind::Unsupported(format!(
                "DDS FourCC {fourcc} ({text:?}): not an HDR format envscope reads (legacy headers: \
                 D3DFMT_A16B16G16R16F, A32B32G32R32F, G16R16F, G32R32F, R16F, R32F; or a DX10 header)"
            )));
        }
    })
}

/// Decode a DDS file: the DX10 header (`DXGI_FORMAT` BC6H unsigned/signed, RGBA16F, RGBA32F,
/// RGB32F, RG/R 16F/32F, R11G11B10F, RGB9E5) or a legacy header with a floating-point
/// `D3DFORMAT`; a 2D texture or one complete cube, with its mips. D3D stores each face with its
/// whole chain before the next face. Sizes are checked against `limits` before any level is
/// allocated.
pub fn decode(bytes: &[u8], limits: &super::Limits) -> Result<Texture, ErrorKind> {
    let bad = |why: String| ErrorKind::Malformed(format!("DDS: {why}"));
    if !bytes.starts_with(b"DDS ") {
        return Err(ErrorKind::BadMagic { format: "DDS", detail: "the file does not start with \"DDS \"".into() });
    }
    let u32_at = |k: usize| -> Result<u32, ErrorKind> {
        bytes
            .get(k..k + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| ErrorKind::Truncated(format!("the DDS file ends ({} bytes) inside its header", bytes.len())))
    };
    if u32_at(4)? != 124 {
        return Err(bad(format!("dwSize is {}, the DDS_HEADER is 124 bytes", u32_at(4)?)));
    }
    let flags = u32_at(8)?;
    let height = u32_at(12)? as usize;
    let width = u32_at(16)? as usize;
    let depth = u32_at(24)?;
    let mip_count = if flags & 0x20000 != 0 { u32_at(28)?.max(1) } else { 1 } as usize;
    // DDS_PIXELFORMAT at 76: size, flags, fourCC.
    let pf_flags = u32_at(80)?;
    let fourcc = u32_at(84)?;
    let caps2 = u32_at(112)?;
    if pf_flags & 0x4 == 0 {
        return Err(ErrorKind::Unsupported(
            "DDS without a FourCC (an 8-bit RGB or luminance layout): not an HDR format".into(),
        ));
    }
    let mut data_start = 128;
    let (format, faces) = if &fourcc.to_le_bytes() == b"DX10" {
        data_start += 20;
        let dxgi = u32_at(128)?;
        let dimension = u32_at(132)?;
        let misc = u32_at(136)?;
        let array_size = u32_at(140)?;
        let format = dxgi_format(dxgi).ok_or_else(|| {
            ErrorKind::Unsupported(format!(
                "DDS DXGI_FORMAT {dxgi}: envscope reads BC6H_UF16/SF16, R16G16B16A16_FLOAT, R32G32B32A32_FLOAT, \
                 R32G32B32_FLOAT, R16G16/R32G32/R16/R32_FLOAT, R11G11B10_FLOAT and R9G9B9E5_SHAREDEXP"
            ))
        })?;
        if dimension != 3 {
            return Err(ErrorKind::Unsupported(format!(
                "DDS resource dimension {dimension}: envscope reads 2D textures and cubes (dimension 3)"
            )));
        }
        if array_size > 1 {
            return Err(ErrorKind::Unsupported(format!(
                "DDS arraySize {array_size}: texture arrays are not environment maps"
            )));
        }
        let cube = misc & 0x4 != 0;
        (format, if cube { 6 } else { 1 })
    } else {
        let format = legacy_format(fourcc)?;
        let faces = if caps2 & 0x200 != 0 { (caps2 & 0xFC00).count_ones() as usize } else { 1 };
        (format, faces)
    };
    if depth > 1 && caps2 & 0x20_0000 != 0 {
        return Err(ErrorKind::Unsupported(format!("DDS volume texture (depth {depth}): not an environment map")));
    }
    let shape = Shape { width, height, faces, levels: mip_count };
    shape.check("DDS", limits)?;
    let chain: u64 = (0..shape.levels).map(|m| format.image_bytes(shape.level_size(m).0, shape.level_size(m).1)).sum();
    let need = chain * faces as u64;
    let have = bytes.len().saturating_sub(data_start) as u64;
    if have < need {
        // Name the first level that does not fit.
        let mut offset = 0u64;
        for f in 0..faces {
            for m in 0..shape.levels {
                let (lw, lh) = shape.level_size(m);
                offset += format.image_bytes(lw, lh);
                if offset > have {
                    return Err(ErrorKind::Truncated(format!(
                        "the DDS file ends ({} bytes) inside face {f}'s level {m} ({lw}x{lh} {}): {} faces of {} levels need {} bytes of data",
                        bytes.len(),
                        format.name(),
                        faces,
                        shape.levels,
                        need
                    )));
                }
            }
        }
    }
    let mut levels: Vec<Vec<HdrImage>> = (0..shape.levels).map(|_| Vec::with_capacity(faces)).collect();
    let mut offset = data_start;
    for _ in 0..faces {
        for (m, level) in levels.iter_mut().enumerate() {
            let (lw, lh) = shape.level_size(m);
            let n = format.image_bytes(lw, lh) as usize;
            level.push(format.decode_image(&bytes[offset..offset + n], lw, lh));
            offset += n;
        }
    }
    Ok(Texture { container: "DDS", format, levels, metadata: Vec::new(), supercompression: None, warnings: Vec::new() })
}
