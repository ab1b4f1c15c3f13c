//! Reading KTX2 and DDS textures (every format, 2D and cube, mips, Zstandard, legacy DDS
//! headers, malformed files) and grading baked cubes against their source
//! (`envscope grade-bake`, `bake::grade`).

use envscope::bake::grade::{self, BakedIrradiance, GradeSource, RoughnessSource};
use envscope::image::HdrImage;
use envscope::io::texture::TexelFormat;
use envscope::io::{self, dds, ktx2, Limits};
use envscope::mapping::{cube, resample, Layout};
use envscope::ErrorKind;
use glam::Vec3;
use std::process::Command;

fn limits() -> Limits {
    Limits::default()
}

/// A cube chain whose every texel differs: level m, face f, texel (i, j).
fn cube_chain(n: usize, levels: usize) -> Vec<Vec<HdrImage>> {
    (0..levels)
        .map(|m| {
            let s = (n >> m).max(1);
            (0..6)
                .map(|f| {
                    HdrImage::from_fn(s, s, |i, j| {
                        [1.0 + m as f32 * 0.25, f as f32 * 0.5 + 0.125, (j * s + i) as f32 * 0.0625 + 0.5]
                    })
                })
                .collect()
        })
        .collect()
}

#[test]
fn ktx2_cube_round_trips_and_opens_as_a_cube_strip_map() {
    let chain = cube_chain(8, 4);
    for format in [ktx2::KtxFormat::Rgba16F, ktx2::KtxFormat::Rgba32F] {
        let levels: Vec<ktx2::KtxLevel> = chain.iter().map(|l| ktx2::KtxLevel { faces: l.iter().collect() }).collect();
        let meta = vec![("envscope:roughness-per-level".to_string(), "0,0.333,0.667,1".to_string())];
        let bytes = ktx2::encode(&levels, format, &meta).unwrap();
        let t = ktx2::decode(&bytes, &limits()).unwrap();
        assert!(t.is_cube() && t.levels.len() == 4 && t.warnings.is_empty());
        assert_eq!(t.roughness_per_level(), Some(vec![0.0, 0.333, 0.667, 1.0]));
        for (m, level) in chain.iter().enumerate() {
            for (f, face) in level.iter().enumerate() {
                // The values are exact in half float.
                assert_eq!(t.levels[m][f].pixels(), face.pixels(), "{format:?} level {m} face {f}");
            }
        }
        let loaded = io::load_bytes(&bytes, io::FileFormat::Ktx2, &limits()).unwrap();
        assert_eq!((loaded.image.width(), loaded.image.height()), (48, 8));
        assert_eq!(Layout::detect(48, 8), Layout::CubeStrip);
        let summary = loaded.texture.unwrap();
        assert_eq!((summary.kind, summary.levels, summary.width), ("cube", 4, 8));
        // Level 0's face f sits at x in [8f, 8f + 8) of the strip.
        assert_eq!(loaded.image.get(8 * 3 + 2, 5), chain[0][3].get(2, 5));
    }
}

#[test]
fn dds_cube_round_trips_through_the_writer() {
    let chain = cube_chain(4, 3);
    let levels: Vec<Vec<&HdrImage>> = chain.iter().map(|l| l.iter().collect()).collect();
    let bytes = dds::encode_cube_rgba16f(&levels).unwrap();
    let t = dds::decode(&bytes, &limits()).unwrap();
    assert_eq!((t.container, t.format, t.levels.len()), ("DDS", TexelFormat::Rgba16F, 3));
    for (m, level) in chain.iter().enumerate() {
        for (f, face) in level.iter().enumerate() {
            assert_eq!(t.levels[m][f].pixels(), face.pixels(), "level {m} face {f}");
        }
    }
}

/// A DDS header: legacy (FourCC `fourcc`) or DX10 (`dxgi`), `faces` 1 or 6.
fn dds_header(w: u32, h: u32, mips: u32, fourcc: u32, dxgi: Option<(u32, bool)>, faces: usize) -> Vec<u8> {
    let mut out = b"DDS ".to_vec();
    let mut put = |v: u32| out.extend_from_slice(&v.to_le_bytes());
    put(124);
    put(0x1 | 0x2 | 0x4 | 0x1000 | 0x20000);
    put(h);
    put(w);
    put(0);
    put(0);
    put(mips);
    for _ in 0..11 {
        put(0);
    }
    put(32);
    put(0x4);
    put(if dxgi.is_some() { u32::from_le_bytes(*b"DX10") } else { fourcc });
    for _ in 0..5 {
        put(0);
    }
    put(0x1000);
    put(if faces == 6 { 0x200 | 0xFC00 } else { 0 });
    put(0);
    put(0);
    put(0);
    if let Some((format, cube)) = dxgi {
        put(format);
        put(3);
        put(if cube { 0x4 } else { 0 });
        put(1);
        put(0);
    }
    out
}

#[test]
fn legacy_dds_headers_read_half_and_float_with_mips() {
    // D3DFMT_A16B16G16R16F (113): a 4x2 image with 3 levels.
    let mut bytes = dds_header(4, 2, 3, 113, None, 1);
    let mut expect = Vec::new();
    for (w, h) in [(4usize, 2usize), (2, 1), (1, 1)] {
        let img = HdrImage::from_fn(w, h, |x, y| [x as f32 + 0.5, y as f32 * 2.0, w as f32]);
        for p in img.pixels() {
            for v in [p[0], p[1], p[2], 1.0] {
                bytes.extend_from_slice(&half::f16::from_f32(v).to_le_bytes());
            }
        }
        expect.push(img);
    }
    let t = dds::decode(&bytes, &limits()).unwrap();
    assert!(!t.is_cube());
    assert_eq!(t.levels.len(), 3);
    for (m, img) in expect.iter().enumerate() {
        assert_eq!(t.levels[m][0].pixels(), img.pixels(), "level {m}");
    }
    // D3DFMT_A32B32G32R32F (116), one level: values beyond the half range survive.
    let mut bytes = dds_header(1, 1, 1, 116, None, 1);
    for v in [1.0e6f32, 3.0, -0.25, 1.0] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    assert_eq!(dds::decode(&bytes, &limits()).unwrap().levels[0][0].get(0, 0), [1.0e6, 3.0, -0.25]);
    // An LDR FourCC is refused by name.
    let mut bytes = dds_header(4, 4, 1, u32::from_le_bytes(*b"DXT1"), None, 1);
    bytes.extend_from_slice(&[0; 8]);
    let e = dds::decode(&bytes, &limits()).unwrap_err().to_string();
    assert!(e.contains("DXT1") && e.contains("not an HDR format"), "{e}");
}

/// Pack an unsigned small float (5-bit exponent, `m` mantissa bits) for R11G11B10F.
fn small_float(exponent: u32, mantissa: u32, m: u32) -> u32 {
    (exponent << m) | mantissa
}

#[test]
fn packed_float_formats_decode_by_their_bit_layouts() {
    // R11G11B10F: R = 1.0 (exp 15, mantissa 0), G = 0.75 (exp 14, mantissa 32/64),
    // B = 2^-14 * 16/32 (a denormal), written in the low, middle and high bits.
    let packed = small_float(15, 0, 6) | (small_float(14, 32, 6) << 11) | (small_float(0, 16, 5) << 22);
    let mut bytes = dds_header(1, 1, 1, 0, Some((26, false)), 1);
    bytes.extend_from_slice(&packed.to_le_bytes());
    let t = dds::decode(&bytes, &limits()).unwrap();
    assert_eq!(t.format, TexelFormat::R11G11B10F);
    assert_eq!(t.levels[0][0].get(0, 0), [1.0, 0.75, 0.5 * 2f32.powi(-14)]);
    // RGB9E5: shared exponent 17 -> scale 2^(17 - 24); mantissas 128, 256, 3.
    let packed: u32 = 128 | (256 << 9) | (3 << 18) | (17 << 27);
    let mut bytes = dds_header(1, 1, 1, 0, Some((67, false)), 1);
    bytes.extend_from_slice(&packed.to_le_bytes());
    let t = dds::decode(&bytes, &limits()).unwrap();
    let s = 2f32.powi(17 - 24);
    assert_eq!(t.levels[0][0].get(0, 0), [128.0 * s, 256.0 * s, 3.0 * s]);
}

/// Bits written least significant first, as BC6H blocks are laid out.
struct Bits {
    bytes: [u8; 16],
    at: usize,
}

impl Bits {
    fn put(&mut self, value: u32, count: usize) {
        for k in 0..count {
            if value >> k & 1 == 1 {
                self.bytes[self.at / 8] |= 1 << (self.at % 8);
            }
            self.at += 1;
        }
    }
}

/// A BC6H mode-11 block (mode bits 00011, two raw 10-bit endpoints per channel, one region)
/// with both endpoints `rgb`: every texel decodes to the same colour whatever the indices.
fn bc6h_constant_block(rgb: [u32; 3]) -> [u8; 16] {
    let mut b = Bits { bytes: [0; 16], at: 0 };
    b.put(0b00011, 5);
    for _ in 0..2 {
        for c in rgb {
            b.put(c, 10);
        }
    }
    b.bytes
}

/// The spec's unsigned 10-bit endpoint unquantization and final scaling, to half bits.
fn bc6h_unsigned_value(x: u32) -> f32 {
    let unq = match x {
        0 => 0,
        1023 => 0xFFFF,
        x => ((x << 16) + 0x8000) >> 10,
    };
    half::f16::from_bits(((unq * 31) >> 6) as u16).to_f32()
}

#[test]
fn bc6h_blocks_decode_in_place_and_faces_smaller_than_a_block_are_cropped() {
    // An 8x4 2D level (2 x 1 blocks) and a 2x2 one (one padded block), each block its own colour.
    let colours = [[512u32, 100, 900], [7, 1000, 300], [600, 600, 1]];
    let mut level0 = Vec::new();
    level0.extend_from_slice(&bc6h_constant_block(colours[0]));
    level0.extend_from_slice(&bc6h_constant_block(colours[1]));
    let level1 = bc6h_constant_block(colours[2]);
    let mut bytes = dds_header(8, 4, 2, 0, Some((95, false)), 1);
    bytes.extend_from_slice(&level0);
    // Level 1 of an 8x4 texture is 4x2: one block.
    bytes.extend_from_slice(&level1);
    let t = dds::decode(&bytes, &limits()).unwrap();
    assert_eq!(t.format, TexelFormat::Bc6hUfloat);
    let want = |c: [u32; 3]| c.map(bc6h_unsigned_value);
    for y in 0..4 {
        for x in 0..8 {
            assert_eq!(t.levels[0][0].get(x, y), want(colours[x / 4]), "texel ({x}, {y})");
        }
    }
    assert_eq!((t.levels[1][0].width(), t.levels[1][0].height()), (4, 2));
    assert_eq!(t.levels[1][0].get(3, 1), want(colours[2]));
    // A 2x2 cube in KTX2 (vkFormat 143 written by hand through the header): each face one
    // padded block, cropped to 2x2.
    let faces: Vec<[u8; 16]> = (0..6).map(|f| bc6h_constant_block([100 * f as u32 + 10, 20, 30])).collect();
    let bytes = hand_ktx2(143, 2, 6, &[faces.concat()], None);
    let t = ktx2::decode(&bytes, &limits()).unwrap();
    assert!(t.is_cube());
    for (f, face) in t.levels[0].iter().enumerate() {
        assert_eq!((face.width(), face.height()), (2, 2));
        assert_eq!(face.get(1, 1), want([100 * f as u32 + 10, 20, 30]), "face {f}");
    }
    assert!(bc6h_unsigned_value(512) > 1.0 && bc6h_unsigned_value(512) < 2.0);
}

/// A minimal KTX2 file by hand: `levels[m]` holds the level's bytes (all faces), level 0 the
/// largest, square `size` faces; `zstd` compresses each level.
fn hand_ktx2(vk_format: u32, size: u32, faces: u32, levels: &[Vec<u8>], zstd: Option<()>) -> Vec<u8> {
    let stored: Vec<Vec<u8>> = levels
        .iter()
        .map(|l| match zstd {
            Some(()) => ruzstd::encoding::compress_to_vec(&l[..], ruzstd::encoding::CompressionLevel::Fastest),
            None => l.clone(),
        })
        .collect();
    let mut out = vec![0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB, b'\r', b'\n', 0x1A, b'\n'];
    let put = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
    put(&mut out, vk_format);
    put(&mut out, 1);
    put(&mut out, size);
    put(&mut out, size);
    put(&mut out, 0);
    put(&mut out, 0);
    put(&mut out, faces);
    put(&mut out, levels.len() as u32);
    put(&mut out, if zstd.is_some() { 2 } else { 0 });
    let index_end = 80 + 24 * levels.len();
    // A DFD of the right framing: total size 28 + one basic block header, no samples (the
    // reader reads by vkFormat).
    let dfd_len = 28u32;
    put(&mut out, index_end as u32);
    put(&mut out, dfd_len);
    put(&mut out, 0);
    put(&mut out, 0);
    out.extend_from_slice(&[0; 16]);
    let mut offset = index_end as u64 + dfd_len as u64;
    let mut index = Vec::new();
    for (l, s) in levels.iter().zip(&stored) {
        index.extend_from_slice(&offset.to_le_bytes());
        index.extend_from_slice(&(s.len() as u64).to_le_bytes());
        index.extend_from_slice(&(l.len() as u64).to_le_bytes());
        offset += s.len() as u64;
    }
    out.extend_from_slice(&index);
    put(&mut out, dfd_len);
    put(&mut out, 0);
    put(&mut out, 2 | (24 << 16));
    out.extend_from_slice(&[1, 1, 1, 0, 0, 0, 0, 0, 8, 0, 0, 0, 0, 0, 0, 0]);
    for s in &stored {
        out.extend_from_slice(s);
    }
    out
}

fn rgba32f_bytes(img: &HdrImage) -> Vec<u8> {
    img.pixels().iter().flat_map(|p| [p[0], p[1], p[2], 1.0]).flat_map(f32::to_le_bytes).collect()
}

#[test]
fn zstd_supercompressed_ktx2_levels_decode() {
    let chain = cube_chain(4, 3);
    let levels: Vec<Vec<u8>> = chain.iter().map(|l| l.iter().flat_map(rgba32f_bytes).collect()).collect();
    let bytes = hand_ktx2(109, 4, 6, &levels, Some(()));
    let t = ktx2::decode(&bytes, &limits()).unwrap();
    assert_eq!(t.supercompression, Some("zstd"));
    for (m, level) in chain.iter().enumerate() {
        for (f, face) in level.iter().enumerate() {
            assert_eq!(t.levels[m][f].pixels(), face.pixels(), "level {m} face {f}");
        }
    }
    // An uncompressed length that disagrees with the level's size is refused before
    // decompressing (no allocation from a forged length).
    let mut forged = bytes.clone();
    let entry = 80;
    forged[entry + 16..entry + 24].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let e = ktx2::decode(&forged, &limits()).unwrap_err().to_string();
    assert!(e.contains("uncompressedByteLength"), "{e}");
    // Corrupt compressed data is an error, not a panic.
    let mut corrupt = bytes.clone();
    let n = corrupt.len();
    for b in &mut corrupt[n - 40..] {
        *b ^= 0x5A;
    }
    assert!(ktx2::decode(&corrupt, &limits()).is_err());
}

#[test]
fn malformed_textures_get_errors_that_name_the_problem() {
    let chain = cube_chain(8, 4);
    let levels: Vec<ktx2::KtxLevel> = chain.iter().map(|l| ktx2::KtxLevel { faces: l.iter().collect() }).collect();
    let good = ktx2::encode(&levels, ktx2::KtxFormat::Rgba16F, &[]).unwrap();
    // Bad magic.
    let mut bad = good.clone();
    bad[1] = b'X';
    assert!(matches!(ktx2::decode(&bad, &limits()), Err(ErrorKind::BadMagic { .. })));
    assert!(matches!(dds::decode(b"DDX \x7c\0\0\0", &limits()), Err(ErrorKind::BadMagic { .. })));
    // A level index that points past the end names the level.
    let mut past = good.clone();
    let entry = 80 + 24 * 2;
    past[entry..entry + 8].copy_from_slice(&(good.len() as u64 + 100).to_le_bytes());
    let e = ktx2::decode(&past, &limits()).unwrap_err().to_string();
    assert!(e.contains("level 2") && e.contains("past the end"), "{e}");
    // Truncated: level 0 is stored last, so cutting the file cuts it.
    let e = ktx2::decode(&good[..good.len() - 10], &limits()).unwrap_err().to_string();
    assert!(e.contains("level 0"), "{e}");
    // A face count that is not 1 or 6.
    let mut three = good.clone();
    three[36..40].copy_from_slice(&3u32.to_le_bytes());
    let e = ktx2::decode(&three, &limits()).unwrap_err().to_string();
    assert!(e.contains("3 faces"), "{e}");
    // Sizes beyond the limits are refused before allocating.
    let mut huge = good.clone();
    huge[20..24].copy_from_slice(&(1u32 << 20).to_le_bytes());
    huge[24..28].copy_from_slice(&(1u32 << 20).to_le_bytes());
    assert!(matches!(ktx2::decode(&huge, &limits()), Err(ErrorKind::TooLarge { .. })));
    // DDS: truncated inside a level names the face and level.
    let dds_levels: Vec<Vec<&HdrImage>> = chain.iter().map(|l| l.iter().collect()).collect();
    let dds_good = dds::encode_cube_rgba16f(&dds_levels).unwrap();
    let e = dds::decode(&dds_good[..dds_good.len() - 5], &limits()).unwrap_err().to_string();
    assert!(e.contains("face 5's level 3"), "{e}");
    let e = dds::decode(&dds_good[..100], &limits()).unwrap_err().to_string();
    assert!(e.contains("inside its header"), "{e}");
    // A legacy cube with three faces.
    let mut bytes = dds_header(2, 2, 1, 113, None, 6);
    bytes[112..116].copy_from_slice(&(0x200u32 | 0x400 | 0x800 | 0x1000).to_le_bytes());
    bytes.extend_from_slice(&[0; 3 * 32]);
    let e = dds::decode(&bytes, &limits()).unwrap_err().to_string();
    assert!(e.contains("3 faces"), "{e}");
    // Huge DDS dimensions.
    let mut bytes = dds_header(1 << 20, 1 << 20, 1, 113, None, 1);
    bytes.extend_from_slice(&[0; 64]);
    assert!(matches!(dds::decode(&bytes, &limits()), Err(ErrorKind::TooLarge { .. })));
    // More levels than the size has.
    let mut bytes = dds_header(4, 4, 9, 113, None, 1);
    bytes.extend_from_slice(&[0; 4096]);
    let e = dds::decode(&bytes, &limits()).unwrap_err().to_string();
    assert!(e.contains("9 mip levels"), "{e}");
}

#[test]
fn forge_style_dfd_with_short_samples_is_read_and_named() {
    // forge-ibl-bake 0.1.0 writes 12-byte DFD samples (no samplePosition word): dfdTotalSize
    // 92 and descriptorBlockSize 88 over 76 bytes. Rebuild that framing on a valid file.
    let chain = cube_chain(4, 1);
    let levels: Vec<Vec<u8>> = chain.iter().map(|l| l.iter().flat_map(rgba32f_bytes).collect()).collect();
    let mut bytes = hand_ktx2(109, 4, 6, &levels, None);
    // The hand-made DFD is 28 bytes at the index end; claim 4 samples of 16 bytes over it.
    let dfd = 80 + 24;
    bytes[dfd..dfd + 4].copy_from_slice(&92u32.to_le_bytes());
    bytes[dfd + 8..dfd + 12].copy_from_slice(&(2u32 | (88 << 16)).to_le_bytes());
    // Make the index's dfdByteLength 76 = 28 + 4 x 12 by inserting 48 bytes of samples.
    let mut fixed = bytes[..dfd + 28].to_vec();
    fixed.extend_from_slice(&[0; 48]);
    fixed.extend_from_slice(&bytes[dfd + 28..]);
    fixed[52..56].copy_from_slice(&76u32.to_le_bytes());
    let offset = u64::from_le_bytes(fixed[80..88].try_into().unwrap()) + 48;
    fixed[80..88].copy_from_slice(&offset.to_le_bytes());
    let t = ktx2::decode(&fixed, &limits()).unwrap();
    assert_eq!(t.levels[0][2].pixels(), chain[0][2].pixels());
    assert_eq!(t.warnings.len(), 1);
    let w = &t.warnings[0];
    assert!(w.contains("dfdTotalSize is 92") && w.contains("dfdByteLength is 76") && w.contains("12 bytes"), "{w}");
}

#[test]
fn seamless_bilinear_is_exact_at_texel_centres_and_continuous_across_edges() {
    let n = 8;
    let f = |d: Vec3| [d.x + 2.0, d.y * 3.0 + 4.0, d.z + 1.5];
    let (w, h) = Layout::CubeStrip.dims_for_size(n);
    let strip = HdrImage::from_fn(w, h, |x, y| f(Layout::CubeStrip.texel_dir(w, h, x, y).unwrap()));
    for y in 0..h {
        for x in 0..w {
            let d = Layout::CubeStrip.texel_dir(w, h, x, y).unwrap();
            let got = resample::sample_seamless_bilinear(&strip, Layout::CubeStrip, d);
            let want = strip.get(x, y);
            assert!(got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-4), "texel ({x}, {y})");
        }
    }
    // Either side of every face edge (and at corners) the seamless read moves by about the
    // function's own change; the per-face clamped read jumps by up to a texel's worth.
    let dirs = grade::grade_directions(4000);
    let mut worst_seamless = 0.0f32;
    let mut worst_clamped = 0.0f32;
    for d in dirs {
        let (face, uv) = cube::dir_to_face_uv(d);
        // Push the point onto the nearest edge of its face, then step across it.
        let (s, t) = (2.0 * uv.x - 1.0, 2.0 * uv.y - 1.0);
        let (s, t) = if s.abs() > t.abs() { (s.signum(), t) } else { (s, t.signum()) };
        let edge = cube::face_uv_to_dir(face, glam::Vec2::new((s + 1.0) / 2.0, (t + 1.0) / 2.0));
        let step = (d - d.dot(edge) * edge).normalize_or_zero() * 1e-4;
        let (a, b) = ((edge + step).normalize(), (edge - step).normalize());
        let jump = |g: &dyn Fn(Vec3) -> [f32; 3]| {
            let (ga, gb) = (g(a), g(b));
            (0..3).map(|k| (ga[k] - gb[k]).abs()).fold(0.0f32, f32::max)
        };
        worst_seamless =
            worst_seamless.max(jump(&|v| resample::sample_seamless_bilinear(&strip, Layout::CubeStrip, v)));
        worst_clamped = worst_clamped.max(jump(&|v| resample::sample_bilinear(&strip, Layout::CubeStrip, v)));
    }
    assert!(worst_seamless < 0.02, "seamless jump {worst_seamless}");
    assert!(worst_clamped > 5.0 * worst_seamless, "clamped {worst_clamped} vs seamless {worst_seamless}");
}

/// A small equirect map: sky gradient plus one bright texel.
fn sun_map(sun: f32) -> HdrImage {
    let mut img = HdrImage::from_fn(32, 16, |_, y| [0.2 + 0.02 * y as f32, 0.3, 0.4 - 0.01 * y as f32]);
    img.set(9, 5, [sun, sun * 0.9, sun * 0.8]);
    img
}

/// The brute-force prefiltered radiance of `img` at `n`, written out here from the definition
/// (sum over texels with exact equirect solid angles), independent of the crate's bake code.
fn truth(img: &HdrImage, n: Vec3, alpha: f32) -> [f32; 3] {
    let (w, h) = (img.width(), img.height());
    let a2 = (alpha.max(1e-4) as f64).powi(2);
    let (mut num, mut den) = ([0.0f64; 3], 0.0f64);
    // 4x4 sub-texels so that narrow lobes are integrated across a texel.
    let k = 4;
    for fy in 0..h * k {
        let th0 = std::f64::consts::PI * fy as f64 / (h * k) as f64;
        let th1 = std::f64::consts::PI * (fy + 1) as f64 / (h * k) as f64;
        let omega = (th0.cos() - th1.cos()) * 2.0 * std::f64::consts::PI / (w * k) as f64;
        let th = 0.5 * (th0 + th1);
        for fx in 0..w * k {
            let u = (fx as f64 + 0.5) / (w * k) as f64;
            let phi = (u - 0.5) * 2.0 * std::f64::consts::PI;
            let l = Vec3::new((th.sin() * phi.cos()) as f32, th.cos() as f32, (th.sin() * phi.sin()) as f32);
            let c = n.dot(l) as f64;
            if c <= 0.0 {
                continue;
            }
            let ch2 = (1.0 + c) / 2.0;
            let t = ch2 * (a2 - 1.0) + 1.0;
            let wgt = c * a2 / (std::f64::consts::PI * t * t) * omega;
            let p = img.get(fx / k, fy / k);
            for ch in 0..3 {
                num[ch] += p[ch] as f64 * wgt;
            }
            den += wgt;
        }
    }
    num.map(|v| (v / den) as f32)
}

#[test]
fn a_cube_of_the_true_values_grades_near_exact_and_a_scaled_one_grades_its_scale() {
    let img = sun_map(2000.0);
    let src = GradeSource::new(&img, Layout::Equirect);
    let dirs = grade::grade_directions(48);
    for (roughness, n) in [(0.5f32, 32usize), (1.0, 16)] {
        let alpha = roughness * roughness;
        let (w, h) = Layout::CubeStrip.dims_for_size(n);
        let strip =
            HdrImage::from_fn(w, h, |x, y| truth(&img, Layout::CubeStrip.texel_dir(w, h, x, y).unwrap(), alpha));
        let g = grade::grade_level(&src, &strip, 1, roughness, &dirs);
        // Bilinear reads of texel-centre truths are within 2% of the truth at random directions.
        assert!(g.median_rel_error < 0.02, "roughness {roughness}: median {}", g.median_rel_error);
        // The worst direction is near the sun's terminator (n.l = 0 for the sun), where the
        // truth has a kink that bilinear reads of texel centres round off: 16% at 16 px faces.
        assert!(
            (g.worst_ratio - 1.0).abs() < 0.2,
            "roughness {roughness}: worst {} at {:?}",
            g.worst_ratio,
            g.worst_direction
        );
        let sun = g.sun.unwrap();
        assert!((sun.ratio - 1.0).abs() < 0.05, "at the sun {}", sun.ratio);
        let scaled = HdrImage::from_fn(w, h, |x, y| strip.get(x, y).map(|v| v * 1.5));
        let g = grade::grade_level(&src, &scaled, 1, roughness, &dirs);
        assert!((g.median_rel_error - 0.5).abs() < 0.03, "scaled: median {}", g.median_rel_error);
        assert!((g.worst_ratio / 1.5 - 1.0).abs() < 0.2, "scaled: worst {}", g.worst_ratio);
    }
}

#[test]
fn a_single_bright_texel_on_black_grades_against_the_truth_computed_here() {
    let mut img = HdrImage::filled(32, 16, [0.0; 3]);
    img.set(20, 6, [5000.0, 4000.0, 3000.0]);
    let src = GradeSource::new(&img, Layout::Equirect);
    let dirs = grade::grade_directions(64);
    let (roughness, n) = (0.75f32, 16usize);
    let alpha = roughness * roughness;
    let (w, h) = Layout::CubeStrip.dims_for_size(n);
    let strip = HdrImage::from_fn(w, h, |x, y| truth(&img, Layout::CubeStrip.texel_dir(w, h, x, y).unwrap(), alpha));
    let g = grade::grade_level(&src, &strip, 1, roughness, &dirs);
    // Past the texel's terminator the truth is exactly 0 and bilinear reads of the texel
    // centres leak a little across it, so only the median is tight; at the texel itself the
    // read is the truth within 3%.
    assert!(g.median_rel_error < 0.02, "median {}", g.median_rel_error);
    assert!((g.sun.unwrap().ratio - 1.0).abs() < 0.03, "at the texel {:?}", g.sun);
    assert!(g.worst_ratio.is_finite() && g.mean_rel_error.is_finite());
}

#[test]
fn every_level_of_a_constant_maps_bake_grades_exact() {
    let img = HdrImage::filled(32, 16, [0.5, 0.25, 1.0]);
    let src = GradeSource::new(&img, Layout::Equirect);
    let levels: Vec<HdrImage> = (0..5).map(|m| HdrImage::filled(6 * (16 >> m), 16 >> m, [0.5, 0.25, 1.0])).collect();
    let grades = grade::grade_specular(&src, &levels, &RoughnessSource::Linear, 64);
    assert_eq!(grades.len(), 5);
    for g in &grades {
        assert!(g.median_rel_error < 1e-5 && (g.worst_ratio - 1.0).abs() < 1e-5, "{g:?}");
        assert_eq!(g.within_10_percent, 1.0);
        assert!((g.roughness - g.level as f32 / 4.0).abs() < 1e-6);
    }
    // An all-black map and a black bake compare as equal, never NaN.
    let black = HdrImage::filled(8, 4, [0.0; 3]);
    let src = GradeSource::new(&black, Layout::Equirect);
    let g = grade::grade_level(&src, &HdrImage::filled(24, 4, [0.0; 3]), 1, 0.5, &grade::grade_directions(16));
    assert_eq!((g.median_rel_error, g.worst_ratio), (0.0, 1.0));
}

#[test]
fn sh_irradiance_is_graded_under_the_reading_it_was_written_in() {
    let img = sun_map(300.0);
    let src = GradeSource::new(&img, Layout::Equirect);
    let sh = envscope::bake::sh::ShIrradiance::project(&img, Layout::Equirect, envscope::bake::sh::Windowing::None);
    // forge-ibl-bake's `ibl_sh9.json` holds radiance coefficients.
    let text = serde_json::json!({ "sh9_coefficients": sh.radiance }).to_string();
    let c = grade::parse_sh_json(&text).unwrap();
    let g = grade::grade_irradiance(&src, &BakedIrradiance::Sh(&c), 128);
    assert!(g.reading.starts_with("SH of radiance") && !g.reading.contains("pi"), "{}", g.reading);
    // Order-2 SH of a map with a sun: within 25% at most directions.
    assert!(g.grade.median_rel_error < 0.25, "{:?}", g.grade);
    let text = serde_json::json!({ "irradiance_coefficients": sh.irradiance_coefficients() }).to_string();
    let g2 = grade::grade_irradiance(&src, &BakedIrradiance::Sh(&grade::parse_sh_json(&text).unwrap()), 128);
    assert_eq!(g2.reading, "SH of irradiance");
    assert!((g2.grade.median_rel_error - g.grade.median_rel_error).abs() < 1e-6);
    assert!(grade::parse_sh_json("{\"sh9_coefficients\": [[1, 2]]}").is_err());
    // An irradiance cube stored as E / pi is read as such.
    let cube = envscope::bake::irradiance::IrradianceCube::bake(&img, Layout::Equirect, 8);
    let over_pi = HdrImage::from_fn(cube.strip.width(), cube.strip.height(), |x, y| {
        cube.strip.get(x, y).map(|v| v / std::f32::consts::PI)
    });
    let g = grade::grade_irradiance(&src, &BakedIrradiance::Cube(&over_pi), 128);
    assert!(g.reading.starts_with("E / pi"), "{}", g.reading);
    assert!(g.grade.median_rel_error < 0.05, "{:?}", g.grade);
}

#[test]
fn grade_bake_cli_grades_envscopes_own_bake_and_info_reports_the_cube() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("sun.exr");
    io::save(&map, &sun_map(500.0), &Default::default()).unwrap();
    let out = dir.path().join("baked");
    let bin = env!("CARGO_BIN_EXE_envscope");
    let status = Command::new(bin)
        .args(["bake", map.to_str().unwrap(), "--out", out.to_str().unwrap(), "--size", "16", "--samples", "16"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let cube = out.join("specular.ktx2");
    let info = Command::new(bin).args(["info", "--json", cube.to_str().unwrap()]).output().unwrap();
    assert!(info.status.success(), "{}", String::from_utf8_lossy(&info.stderr));
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["layout"], "cube");
    assert_eq!(v["texture"]["kind"], "cube");
    assert_eq!(v["texture"]["width"], 16);
    assert_eq!(v["texture"]["levels"], 5);
    assert_eq!(v["texture"]["format"], "RGBA16F");
    let graded = Command::new(bin)
        .args(["grade-bake", map.to_str().unwrap(), cube.to_str().unwrap(), "--json", "--directions", "64"])
        .output()
        .unwrap();
    assert!(graded.status.success(), "{}", String::from_utf8_lossy(&graded.stderr));
    let v: serde_json::Value = serde_json::from_slice(&graded.stdout).unwrap();
    assert_eq!(v["roughness_from"], "file metadata");
    let levels = v["levels"].as_array().unwrap();
    assert_eq!(levels.len(), 5);
    for l in levels {
        for key in ["level", "face_size", "roughness", "median_rel_error", "worst_ratio", "worst_direction"] {
            assert!(!l[key].is_null(), "{key} in {l}");
        }
    }
    // The roughest levels of envscope's bake are exact convolutions: within 10% at the median.
    assert!(levels[3]["median_rel_error"].as_f64().unwrap() < 0.1, "{}", levels[3]);
    // --roughness with the wrong count is a usage error naming the counts.
    let bad = Command::new(bin)
        .args(["grade-bake", map.to_str().unwrap(), cube.to_str().unwrap(), "--roughness", "0,1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("2 roughness values given for 5 levels"));
    // An image is not a baked cube.
    let bad = Command::new(bin).args(["grade-bake", map.to_str().unwrap(), map.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&bad.stderr).contains(".ktx2 or .dds"), "{}", String::from_utf8_lossy(&bad.stderr));
}

#[test]
fn mutated_textures_never_panic() {
    use rand::{Rng, SeedableRng};
    let chain = cube_chain(8, 4);
    let levels: Vec<ktx2::KtxLevel> = chain.iter().map(|l| ktx2::KtxLevel { faces: l.iter().collect() }).collect();
    let plain = ktx2::encode(&levels, ktx2::KtxFormat::Rgba16F, &[]).unwrap();
    let raw: Vec<Vec<u8>> = chain.iter().map(|l| l.iter().flat_map(rgba32f_bytes).collect()).collect();
    let zstd = hand_ktx2(109, 8, 6, &raw, Some(()));
    let bc6h: Vec<[u8; 16]> = (0..24).map(|k| bc6h_constant_block([k * 40, 500, 900])).collect();
    let bc = hand_ktx2(143, 8, 6, &[bc6h.concat()], None);
    let dds_levels: Vec<Vec<&HdrImage>> = chain.iter().map(|l| l.iter().collect()).collect();
    let dds_file = dds::encode_cube_rgba16f(&dds_levels).unwrap();
    let mut bc_dds = dds_header(8, 8, 1, 0, Some((96, false)), 1);
    bc_dds.extend_from_slice(&bc6h[..4].concat());
    let small = Limits { max_width: 4096, max_height: 4096, max_texels: 1 << 20 };
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(22);
    for (name, file, format) in [
        ("ktx2", &plain, io::FileFormat::Ktx2),
        ("ktx2 zstd", &zstd, io::FileFormat::Ktx2),
        ("ktx2 bc6h", &bc, io::FileFormat::Ktx2),
        ("dds", &dds_file, io::FileFormat::Dds),
        ("dds bc6h signed", &bc_dds, io::FileFormat::Dds),
    ] {
        assert!(io::load_bytes(file, format, &small).is_ok(), "{name} itself");
        for _ in 0..400 {
            let mut m = file.clone();
            match rng.random_range(0..3) {
                0 => {
                    // Flip bytes, mostly in the headers.
                    for _ in 0..rng.random_range(1..6) {
                        let at = if rng.random_bool(0.7) {
                            rng.random_range(0..200.min(m.len()))
                        } else {
                            rng.random_range(0..m.len())
                        };
                        m[at] = rng.random();
                    }
                }
                1 => m.truncate(rng.random_range(0..m.len())),
                _ => {
                    // A header word set to an extreme.
                    let at = 4 * rng.random_range(0..(200.min(m.len()) / 4));
                    let v: u32 = [0, 1, 3, 7, u32::MAX, 1 << 31, 65536][rng.random_range(0..7)];
                    m[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            if let Ok(loaded) = io::load_bytes(&m, format, &small) {
                assert!(loaded.image.width() > 0 && (loaded.image.width() * loaded.image.height()) as u64 <= 6 << 20);
            }
        }
    }
}

/// Bake `img` small with both BC6H outputs into a temporary folder.
fn bake_bc6h(img: &HdrImage) -> (tempfile::TempDir, envscope::bake::run::Exported) {
    use envscope::bake::run::{bake, export, BakeOptions, BakeSource};
    let opts = BakeOptions {
        size: 16,
        samples: 16,
        lut_size: 8,
        lut_samples: 32,
        irradiance_size: 4,
        float32: true,
        bc6h_ktx2: true,
        bc6h_dds: true,
        ..Default::default()
    };
    let baked = bake(img, Layout::Equirect, None, &opts, &envscope::progress::Silent::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = export(&baked, &BakeSource::of(img), dir.path(), &opts).unwrap();
    (dir, out)
}

#[test]
fn bc6h_exports_decode_with_an_independent_decoder_within_bounds() {
    let (dir, out) = bake_bc6h(&sun_map(300.0));
    let exact = ktx2::decode(&std::fs::read(dir.path().join("specular.ktx2")).unwrap(), &limits()).unwrap();
    assert_eq!(out.bc6h.len(), 2);
    for name in ["specular_bc6h.ktx2", "specular_bc6h.dds", "irradiance_bc6h.ktx2", "irradiance_bc6h.dds"] {
        let bytes = std::fs::read(dir.path().join(name)).unwrap();
        let t = if name.ends_with("ktx2") { ktx2::decode(&bytes, &limits()) } else { dds::decode(&bytes, &limits()) }
            .unwrap();
        assert_eq!(t.format, TexelFormat::Bc6hUfloat, "{name}");
        assert!(t.is_cube());
        if name.starts_with("specular") {
            // Every level, down to the 1x1 faces padded to a block.
            assert_eq!(t.levels.len(), exact.levels.len(), "{name}");
            for (m, (got, want)) in t.levels.iter().zip(&exact.levels).enumerate() {
                let (mut rel, mut n) = (0.0f64, 0usize);
                for (g, w) in got.iter().zip(want) {
                    assert_eq!((g.width(), g.height()), (w.width(), w.height()));
                    for (a, b) in g.pixels().iter().zip(w.pixels()) {
                        assert!(a.iter().all(|v| v.is_finite() && *v >= 0.0), "{name} level {m}: {a:?}");
                        let (ya, yb) = (envscope::luminance(*a) as f64, envscope::luminance(*b) as f64);
                        rel += (ya - yb).abs() / yb.max(1e-6);
                        n += 1;
                    }
                }
                // BC6H keeps about 1% of luminance on a smooth sky with a sun.
                assert!(rel / (n as f64) < 0.03, "{name} level {m}: mean relative error {}", rel / n as f64);
            }
        }
    }
    let r = &out.bc6h[0];
    assert_eq!(r.files, vec!["specular_bc6h.ktx2", "specular_bc6h.dds"]);
    assert!(r.psnr_log_luminance_db.unwrap() > 30.0 && r.mean_relative_error < 0.03, "{r:?}");
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("plan.json")).unwrap()).unwrap();
    assert_eq!(plan["bc6h"].as_array().unwrap().len(), 2);
    assert!(plan["bc6h"][0]["psnr_log_luminance_db"].is_number());
}

#[test]
fn bc6h_ktx2_carries_the_spec_data_format_descriptor_and_clamps_above_half() {
    let (dir, out) = bake_bc6h(&sun_map(1.0e6));
    let bytes = std::fs::read(dir.path().join("specular_bc6h.ktx2")).unwrap();
    // Header: vkFormat 143, typeSize 1; level data aligned to 16 (the block size).
    let u32_at = |k: usize| u32::from_le_bytes(bytes[k..k + 4].try_into().unwrap());
    assert_eq!((u32_at(12), u32_at(16)), (143, 1));
    let levels = u32_at(40) as usize;
    for m in 0..levels {
        let offset = u64::from_le_bytes(bytes[80 + 24 * m..88 + 24 * m].try_into().unwrap());
        assert_eq!(offset % 16, 0, "level {m} offset {offset}");
    }
    // DFD (KDFS 1.3, basic block): total 44 = 4 + 24 + one 16-byte sample; colour model 131
    // (BC6H), texel block 4x4x1x1 stored as 3,3,0,0, bytesPlane0 16, the sample 128 bits
    // (stored 127) of channel 0 (BC6H colour) with the float qualifier and no signed one.
    let dfd = u32_at(48) as usize;
    assert_eq!(u32_at(52), 44);
    let d = &bytes[dfd..dfd + 44];
    assert_eq!(u32::from_le_bytes(d[0..4].try_into().unwrap()), 44);
    assert_eq!(u32::from_le_bytes(d[8..12].try_into().unwrap()) >> 16, 40, "descriptorBlockSize");
    assert_eq!((d[12], d[16], d[17], d[18], d[19], d[20]), (131, 3, 3, 0, 0, 16));
    assert_eq!((d[28], d[29], d[30], d[31] & 0x0F, d[31] & 0xF0), (0, 0, 127, 0, 0x80));
    // The 1e6 sun is clamped to the largest half, never Inf, and said so.
    let t = ktx2::decode(&bytes, &limits()).unwrap();
    let max = t.levels[0].iter().flat_map(|f| f.pixels().iter().flatten().copied()).fold(0.0f32, f32::max);
    assert!(max.is_finite() && max <= 65504.0 && max > 30000.0, "max {max}");
    assert!(out.clamped.iter().any(|(p, o)| p == "specular BC6H" && o.texels > 0), "{:?}", out.clamped);
}
