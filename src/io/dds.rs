//! DDS writing: RGBA16F cube maps with mips (DX10 header, `DXGI_FORMAT_R16G16B16A16_FLOAT`).
//!
//! BC6H is not written: the compressor crates that exist here need a C++ toolchain at link time
//! and their output has not been validated in this project yet, so the DDS twin stays lossless
//! half float. Faces follow D3D order (`+X, -X, +Y, -Y, +Z, -Z`, the same as KTX2), each face
//! followed by its whole mip chain.

use crate::error::ErrorKind;
use crate::image::HdrImage;

/// Encode a cube map: `levels[m][face]`, level 0 first, square faces halving per level.
pub fn encode_cube_rgba16f(levels: &[Vec<&HdrImage>]) -> Result<Vec<u8>, ErrorKind> {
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
    // CAPS | HEIGHT | WIDTH | PITCH | PIXELFORMAT | MIPMAPCOUNT
    u32le(&mut out, 0x1 | 0x2 | 0x4 | 0x8 | 0x1000 | 0x20000);
    u32le(&mut out, n as u32);
    u32le(&mut out, n as u32);
    u32le(&mut out, (n * 8) as u32);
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
    // DDS_HEADER_DXT10: R16G16B16A16_FLOAT, TEXTURE2D, TEXTURECUBE, one cube.
    u32le(&mut out, 10);
    u32le(&mut out, 3);
    u32le(&mut out, 0x4);
    u32le(&mut out, 1);
    u32le(&mut out, 0);
    for face in 0..6 {
        for level in levels {
            for p in level[face].pixels() {
                for v in [p[0], p[1], p[2], 1.0] {
                    out.extend_from_slice(&super::half_clamped(v).to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}
