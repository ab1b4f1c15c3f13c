//! Every KTX2 file envscope writes (each bake product in 16-bit, 32-bit and BC6H, and
//! `convert`'s 2D output) checked against the KTX 2.0 specification's rules by a parser written
//! here from the spec, independent of the writer, plus the `ktx2` crate's validating reader.
//! (three.js's `ktx-parse` accepts the same files; it needs node, so it is not part of the
//! suite.)

use envscope::bake::run::{bake, export, BakeOptions, BakeSource};
use envscope::image::HdrImage;
use envscope::mapping::Layout;
use std::collections::HashMap;

fn u32_at(b: &[u8], k: usize) -> u32 {
    u32::from_le_bytes(b[k..k + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], k: usize) -> u64 {
    u64::from_le_bytes(b[k..k + 8].try_into().unwrap())
}

/// (typeSize, bytes of a texel block, block width/height, channel bits, channels, colour model)
/// of the vkFormats envscope writes, from the Vulkan format table.
fn format_facts(vk: u32) -> (u32, usize, usize, u32, usize, u8) {
    match vk {
        97 => (2, 8, 1, 16, 4, 1),      // R16G16B16A16_SFLOAT
        109 => (4, 16, 1, 32, 4, 1),    // R32G32B32A32_SFLOAT
        83 => (2, 4, 1, 16, 2, 1),      // R16G16_SFLOAT
        103 => (4, 8, 1, 32, 2, 1),     // R32G32_SFLOAT
        143 => (1, 16, 4, 128, 1, 131), // BC6H_UFLOAT_BLOCK
        other => panic!("vkFormat {other} is not one envscope writes"),
    }
}

/// Check one file; returns its key/value pairs.
fn check(name: &str, b: &[u8]) -> HashMap<String, String> {
    // The crate's reader validates the header and the level index framing.
    ktx2::Reader::new(b).unwrap_or_else(|e| panic!("{name}: ktx2 crate: {e:?}"));
    assert_eq!(&b[..12], &[0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB, b'\r', b'\n', 0x1A, b'\n'], "{name}");
    let (vk, type_size, w, h) = (u32_at(b, 12), u32_at(b, 16), u32_at(b, 20) as usize, u32_at(b, 24) as usize);
    let (depth, layers, faces, levels, scheme) =
        (u32_at(b, 28), u32_at(b, 32), u32_at(b, 36) as usize, u32_at(b, 40) as usize, u32_at(b, 44));
    let (ts, block_bytes, block, bits, channels, model) = format_facts(vk);
    assert_eq!(type_size, ts, "{name}: typeSize");
    assert!(w > 0 && h > 0 && depth == 0 && layers == 0, "{name}: {w}x{h} depth {depth} layers {layers}");
    assert!(faces == 1 || (faces == 6 && w == h), "{name}: faceCount {faces}");
    let most = usize::BITS as usize - w.max(h).leading_zeros() as usize;
    assert!((1..=most).contains(&levels), "{name}: levelCount {levels}");
    assert_eq!(scheme, 0, "{name}: no supercompression");
    // Index: the DFD right after the level index, the KVD right after the DFD, no SGD.
    let (dfd_off, dfd_len, kvd_off, kvd_len) =
        (u32_at(b, 48) as usize, u32_at(b, 52) as usize, u32_at(b, 56) as usize, u32_at(b, 60) as usize);
    assert_eq!(dfd_off, 80 + 24 * levels, "{name}: dfdByteOffset");
    assert_eq!((u64_at(b, 64), u64_at(b, 72)), (0, 0), "{name}: SGD");
    // DFD: total size, one basic block (vendor 0, type 0, version 2) of 24 + 16 n bytes.
    let d = &b[dfd_off..dfd_off + dfd_len];
    assert_eq!(u32_at(d, 0) as usize, dfd_len, "{name}: dfdTotalSize");
    assert_eq!(u32_at(d, 4), 0, "{name}: vendorId / descriptorType");
    let (version, block_size) = (u32_at(d, 8) & 0xFFFF, (u32_at(d, 8) >> 16) as usize);
    assert_eq!(version, 2, "{name}: versionNumber");
    assert_eq!(block_size, dfd_len - 4, "{name}: descriptorBlockSize");
    assert_eq!((block_size - 24) % 16, 0, "{name}: samples are 16 bytes");
    let samples = (block_size - 24) / 16;
    assert_eq!(d[12], model, "{name}: colorModel");
    assert_eq!(d[14], 1, "{name}: linear transfer");
    let dims = [d[16], d[17], d[18], d[19]];
    assert_eq!(dims, [block as u8 - 1, block as u8 - 1, 0, 0], "{name}: texelBlockDimension");
    assert_eq!(d[20] as usize, block_bytes, "{name}: bytesPlane0");
    assert!(d[21..28].iter().all(|&x| x == 0), "{name}: other planes");
    assert_eq!(samples, channels, "{name}: one sample per channel");
    let mut covered = 0u32;
    for s in 0..samples {
        let at = 28 + 16 * s;
        let (offset, length, kind) = (u16::from_le_bytes([d[at], d[at + 1]]) as u32, d[at + 2] as u32 + 1, d[at + 3]);
        assert_eq!((offset, length), (covered, bits), "{name}: sample {s} bit range");
        assert_ne!(kind & 0x80, 0, "{name}: sample {s} is float");
        if model == 1 {
            let want = [0u8, 1, 2, 15][s.min(3)];
            assert_eq!(kind & 0x0F, if channels == 2 { [0, 1][s] } else { want }, "{name}: sample {s} channel");
        }
        covered += length;
    }
    assert_eq!(covered as usize, block_bytes * 8, "{name}: samples cover the block");
    // KVD: length-prefixed, NUL-terminated keys, each entry padded to 4, sorted by key.
    assert_eq!(kvd_off, dfd_off + dfd_len, "{name}: kvdByteOffset");
    let mut kv = HashMap::new();
    let mut keys = Vec::new();
    let mut at = kvd_off;
    while at < kvd_off + kvd_len {
        let len = u32_at(b, at) as usize;
        let entry = &b[at + 4..at + 4 + len];
        let nul = entry.iter().position(|&c| c == 0).unwrap_or_else(|| panic!("{name}: key without NUL"));
        let key = String::from_utf8(entry[..nul].to_vec()).unwrap();
        let value = String::from_utf8_lossy(&entry[nul + 1..]).trim_end_matches('\0').to_string();
        keys.push(key.clone());
        kv.insert(key, value);
        at += 4 + len;
        at = at.div_ceil(4) * 4;
    }
    assert_eq!(at, kvd_off + kvd_len, "{name}: KVD ends on its last padded entry");
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted, "{name}: keys sorted");
    assert_eq!(kv.get("KTXorientation").map(String::as_str), Some("rd"), "{name}");
    // Levels: the expected sizes, aligned to lcm(block bytes, 4), smallest level first, inside
    // the file and after the KVD.
    let align = if block_bytes % 4 == 0 { block_bytes } else { block_bytes * 4 };
    let mut previous: Option<u64> = None;
    for m in 0..levels {
        let (offset, length, raw) = (u64_at(b, 80 + 24 * m), u64_at(b, 88 + 24 * m), u64_at(b, 96 + 24 * m));
        let (lw, lh) = ((w >> m).max(1), (h >> m).max(1));
        let image = lw.div_ceil(block) * lh.div_ceil(block) * block_bytes;
        assert_eq!(length as usize, image * faces, "{name}: level {m} byteLength");
        assert_eq!(raw, length, "{name}: level {m} uncompressedByteLength");
        assert_eq!(offset % align as u64, 0, "{name}: level {m} alignment");
        assert!(
            offset as usize >= kvd_off + kvd_len && (offset + length) as usize <= b.len(),
            "{name}: level {m} range"
        );
        if let Some(p) = previous {
            assert!(offset + length <= p, "{name}: level {m} is stored before level {}", m - 1);
        }
        previous = Some(offset);
    }
    kv
}

fn sky() -> HdrImage {
    let mut img = HdrImage::from_fn(64, 32, |x, y| [0.2 + 0.01 * x as f32, 0.3 + 0.02 * y as f32, 0.5]);
    img.set(40, 9, [8.0e4, 7.0e4, 6.0e4]);
    img
}

#[test]
fn every_ktx2_envscope_writes_follows_the_spec() {
    let img = sky();
    let mut checked = 0;
    for float32 in [false, true] {
        let opts = BakeOptions {
            size: 16,
            samples: 8,
            lut_size: 8,
            lut_samples: 16,
            irradiance_size: 4,
            float32,
            bc6h_ktx2: true,
            ..Default::default()
        };
        let baked = bake(&img, Layout::Equirect, None, &opts, &envscope::progress::Silent::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        export(&baked, &BakeSource::of(&img), dir.path(), &opts).unwrap();
        for name in ["specular.ktx2", "irradiance.ktx2", "brdf_lut.ktx2", "specular_bc6h.ktx2", "irradiance_bc6h.ktx2"]
        {
            let bytes = std::fs::read(dir.path().join(name)).unwrap();
            let kv = check(name, &bytes);
            assert!(kv.contains_key("envscope:bake-id"), "{name}: stamped");
            let vk = u32_at(&bytes, 12);
            let want = match (name, float32) {
                (n, _) if n.contains("bc6h") => 143,
                ("brdf_lut.ktx2", false) => 83,
                ("brdf_lut.ktx2", true) => 103,
                (_, false) => 97,
                (_, true) => 109,
            };
            assert_eq!(vk, want, "{name} float32 {float32}");
            checked += 1;
        }
    }
    // `convert` writes a 2D image as RGBA32F KTX2.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flat.ktx2");
    envscope::io::save(&path, &img, &Default::default()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    check("flat.ktx2", &bytes);
    assert_eq!((u32_at(&bytes, 12), u32_at(&bytes, 36)), (109, 1));
    assert_eq!(checked, 10);
}
