//! Bad input: truncated files, wrong magic, zero sizes, garbage and allocation bombs all give
//! a clear error naming the file, never a panic, and never allocate for a size they refuse.

mod support;

use envscope::error::ErrorKind;
use envscope::io::{self, FileFormat, Limits, SaveOptions};
use std::path::Path;
use std::process::Command;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn load_err(path: &Path) -> envscope::Error {
    match io::load(path, &Limits::default()) {
        Ok(l) => panic!("{} loaded as {}x{}", path.display(), l.image.width(), l.image.height()),
        Err(e) => {
            assert_eq!(e.path, path);
            assert!(e.to_string().starts_with(&format!("{}: ", path.display())), "{e}");
            e
        }
    }
}

fn good_exr() -> Vec<u8> {
    io::save_bytes(&support::gradient(64, 32), FileFormat::Exr, &SaveOptions::default()).unwrap()
}

fn good_hdr() -> Vec<u8> {
    io::save_bytes(&support::gradient(64, 32), FileFormat::Hdr, &SaveOptions::default()).unwrap()
}

#[test]
fn wrong_magic() {
    let dir = support::temp_dir();
    // Content of another known format: the error says which, and the name to give the file.
    let e = load_err(&write(dir.path(), "x.exr", b"#?RADIANCE\n\n-Y 1 +X 1\n\0\0\0\0"));
    assert!(matches!(e.kind, ErrorKind::ExtensionMismatch { suggested: "hdr", .. }), "{e}");
    let e = load_err(&write(dir.path(), "x.hdr", &good_exr()));
    assert!(matches!(e.kind, ErrorKind::ExtensionMismatch { suggested: "exr", .. }), "{e}");
    // Content of no known format: bad magic.
    let e = load_err(&write(dir.path(), "y.exr", b"\x01\x02\x03\x04 not an image at all"));
    assert!(matches!(e.kind, ErrorKind::BadMagic { .. }), "{e}");
    let e = load_err(&write(dir.path(), "x.png", b"definitely not a png"));
    assert!(matches!(e.kind, ErrorKind::BadMagic { .. } | ErrorKind::Image(_)), "{e}");
}

#[test]
fn unknown_extension_and_missing_file() {
    let dir = support::temp_dir();
    let e = load_err(&write(dir.path(), "x.tiff", b"II*\0"));
    assert!(matches!(e.kind, ErrorKind::UnknownFormat(_)));
    let e = load_err(&dir.path().join("missing.exr"));
    assert!(matches!(e.kind, ErrorKind::Io(_)));
}

#[test]
fn empty_files() {
    let dir = support::temp_dir();
    for name in ["e.exr", "e.hdr", "e.png"] {
        load_err(&write(dir.path(), name, b""));
    }
}

#[test]
fn truncated_files_at_many_lengths() {
    let dir = support::temp_dir();
    for (name, bytes) in [("t.exr", good_exr()), ("t.hdr", good_hdr())] {
        let n = bytes.len();
        for cut in [1, 3, 4, 5, 10, 20, 40, 100, n / 3, n / 2, n - 10, n - 1] {
            let e = load_err(&write(dir.path(), name, &bytes[..cut]));
            let msg = e.to_string();
            assert!(!msg.is_empty());
        }
    }
    // Truncated pixel data in a .hdr says so.
    let hdr = good_hdr();
    let e = load_err(&write(dir.path(), "short.hdr", &hdr[..hdr.len() / 2]));
    assert!(matches!(e.kind, ErrorKind::Truncated(_)), "{e}");
    let png = io::save_bytes(&support::gradient(32, 16), FileFormat::Png, &SaveOptions::default()).unwrap();
    load_err(&write(dir.path(), "short.png", &png[..png.len() / 2]));
}

#[test]
fn zero_sizes() {
    let dir = support::temp_dir();
    for res in ["-Y 0 +X 16", "-Y 16 +X 0", "-Y 0 +X 0"] {
        let e = load_err(&write(dir.path(), "z.hdr", format!("#?RADIANCE\n\n{res}\n").as_bytes()));
        assert!(matches!(e.kind, ErrorKind::ZeroSize { .. }), "{res}: {e}");
    }
    // EXR with an empty data window (max < min) is refused too.
    let mut exr = good_exr();
    patch_data_window(&mut exr, |b| b[2] = b[0] - 1);
    load_err(&write(dir.path(), "z.exr", &exr));
}

#[test]
fn garbage_resolution_and_header() {
    let dir = support::temp_dir();
    for body in [
        "#?RADIANCE\n\n-Y abc +X 4\n",
        "#?RADIANCE\n\n-Y 4 -Y 4\n",
        "#?RADIANCE\n\n-Z 4 +X 4\n",
        "#?RADIANCE\n\n-Y 4\n",
        "#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\0\0\0\0",
        "#?RADIANCE\nFORMAT=weird\n\n-Y 1 +X 1\n\0\0\0\0",
        "#?RADIANCE\nno blank line and no end",
    ] {
        load_err(&write(dir.path(), "g.hdr", body.as_bytes()));
    }
    // Random bytes after a valid EXR magic number.
    let mut bytes = vec![0x76, 0x2f, 0x31, 0x01];
    let mut s = 12345u32;
    for _ in 0..4000 {
        s = s.wrapping_mul(1664525).wrapping_add(1013904223);
        bytes.push((s >> 24) as u8);
    }
    load_err(&write(dir.path(), "g.exr", &bytes));
}

#[test]
fn corrupt_rle_runs() {
    let dir = support::temp_dir();
    // New-style RLE header for width 16, then a run that overflows the scanline.
    let mut b = b"#?RADIANCE\n\n-Y 1 +X 16\n".to_vec();
    b.extend_from_slice(&[2, 2, 0, 16, 128 + 100, 5]);
    let e = load_err(&write(dir.path(), "r.hdr", &b));
    assert!(matches!(e.kind, ErrorKind::Malformed(_)), "{e}");
    // Scanline length field disagrees with the header.
    let mut b = b"#?RADIANCE\n\n-Y 1 +X 16\n".to_vec();
    b.extend_from_slice(&[2, 2, 0, 17, 128 + 16, 5, 128 + 16, 5, 128 + 16, 5, 128 + 16, 5]);
    load_err(&write(dir.path(), "r2.hdr", &b));
    // Zero-length literal.
    let mut b = b"#?RADIANCE\n\n-Y 1 +X 16\n".to_vec();
    b.extend_from_slice(&[2, 2, 0, 16, 0, 0, 0, 0]);
    load_err(&write(dir.path(), "r3.hdr", &b));
}

#[test]
fn dimension_limits_are_checked_before_allocating() {
    let dir = support::temp_dir();
    // Over the per-axis limit.
    let e = load_err(&write(dir.path(), "big.hdr", b"#?RADIANCE\n\n-Y 10 +X 40000\n"));
    assert!(matches!(e.kind, ErrorKind::TooLarge { .. }), "{e}");
    // Allowed dimensions (30000^2 < 2^30) but no data: refused as truncated without
    // allocating 10 GiB (the test would abort on allocation failure or take minutes).
    let e = load_err(&write(dir.path(), "bomb.hdr", b"#?RADIANCE\n\n-Y 30000 +X 30000\n\x02\x02\x75\x30"));
    assert!(matches!(e.kind, ErrorKind::Truncated(_)), "{e}");
    // A custom texel limit applies.
    let small = Limits { max_width: 100, max_height: 100, max_texels: 1000 };
    let err = io::load_bytes(&good_hdr(), FileFormat::Hdr, &small).unwrap_err();
    assert!(matches!(err, ErrorKind::TooLarge { .. }));
    assert!(err.to_string().contains("64x32"), "{err}");
    // EXR data window claiming 2^20 x 2^20.
    let mut exr = good_exr();
    patch_data_window(&mut exr, |b| {
        b[2] = (1 << 20) - 1;
        b[3] = (1 << 20) - 1;
    });
    let e = load_err(&write(dir.path(), "bomb.exr", &exr));
    assert!(matches!(e.kind, ErrorKind::TooLarge { .. }), "{e}");
    let err = io::load_bytes(&good_exr(), FileFormat::Exr, &small).unwrap_err();
    assert!(matches!(err, ErrorKind::TooLarge { .. }));
}

/// Rewrite the `dataWindow` box2i (xMin, yMin, xMax, yMax) of a single-part EXR.
fn patch_data_window(bytes: &mut [u8], f: impl Fn(&mut [i32; 4])) {
    let key = b"dataWindow\0box2i\0";
    let at = bytes.windows(key.len()).position(|w| w == key).expect("dataWindow attribute") + key.len() + 4;
    let mut b = [0i32; 4];
    for (k, v) in b.iter_mut().enumerate() {
        *v = i32::from_le_bytes(bytes[at + 4 * k..at + 4 * k + 4].try_into().unwrap());
    }
    f(&mut b);
    for (k, v) in b.iter().enumerate() {
        bytes[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
}

#[test]
fn flipped_bytes_never_panic() {
    // Deterministic single-byte corruptions across the whole file of both formats.
    for (format, bytes) in [(FileFormat::Exr, good_exr()), (FileFormat::Hdr, good_hdr())] {
        let step = (bytes.len() / 300).max(1);
        for i in (0..bytes.len()).step_by(step) {
            for v in [0x00u8, 0xff, 0x80] {
                let mut b = bytes.clone();
                b[i] = v;
                let _ = io::load_bytes(&b, format, &Limits { max_width: 4096, max_height: 4096, max_texels: 1 << 22 });
            }
        }
    }
}

#[test]
fn cli_reports_error_with_file_and_exit_code_1() {
    let dir = support::temp_dir();
    let bad = write(dir.path(), "broken.exr", &good_exr()[..200]);
    let out = Command::new(env!("CARGO_BIN_EXE_envscope")).arg("info").arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.starts_with(&format!("error: {}: ", bad.display())), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let out = Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args(["convert"])
        .arg(&bad)
        .arg(dir.path().join("o.exr"))
        .args(["--to", "cube-cross"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(!dir.path().join("o.exr").exists(), "no output from a failed conversion");
}
