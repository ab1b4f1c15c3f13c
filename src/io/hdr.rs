//! Radiance RGBE (`.hdr`, `.pic`) reading and writing.
//!
//! Reads new-style RLE scanlines, old-style RLE and flat scanlines, and all eight resolution
//! strings (`-Y H +X W` is the standard top-to-bottom, left-to-right order; a leading `X` axis
//! means the file stores columns). Pixels decode as Radiance does, `(m + 0.5) 2^(e - 136)`,
//! with `e = 0` meaning black. `FORMAT=32-bit_rle_xyze` is refused (CIE XYZ, not RGB);
//! `EXPOSURE` lines are ignored, as most tools do. Writing uses new-style RLE where the width
//! allows it (8..32767) and flat scanlines otherwise; RGBE cannot hold negatives or non-finite
//! values, so those are written as 0 (or the largest RGBE value for +Inf).

use super::Limits;
use crate::error::ErrorKind;
use crate::image::{HdrImage, Rgb};
use std::io::Write;

pub const MAGIC_PREFIX: &[u8] = b"#?";

/// Longest header accepted: guards against unterminated garbage.
const MAX_HEADER_BYTES: usize = 64 * 1024;

/// Header facts about a Radiance file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HdrHeader {
    pub width: usize,
    pub height: usize,
    /// The resolution string as written, e.g. `-Y 512 +X 1024`.
    pub orientation: String,
}

struct Orientation {
    /// Scanlines run along X (rows) rather than along Y (columns).
    rows_major: bool,
    /// First scanline is the top row (or the leftmost column).
    major_forward: bool,
    /// Pixels within a scanline run left-to-right (or top-to-bottom).
    minor_forward: bool,
    major_len: usize,
    minor_len: usize,
}

fn parse_resolution(line: &str) -> Result<(HdrHeader, Orientation), ErrorKind> {
    let parts: Vec<&str> = line.split_whitespace().collect();
    let bad = || ErrorKind::Malformed(format!("bad resolution line {line:?} (expected e.g. \"-Y 512 +X 1024\")"));
    if parts.len() != 4 {
        return Err(bad());
    }
    let axis = |s: &str| -> Result<(bool, char), ErrorKind> {
        let mut ch = s.chars();
        let sign = ch.next().ok_or_else(bad)?;
        let ax = ch.next().ok_or_else(bad)?;
        if ch.next().is_some() || !matches!(sign, '+' | '-') || !matches!(ax, 'X' | 'Y') {
            return Err(bad());
        }
        Ok((sign == '+', ax))
    };
    let num = |s: &str| -> Result<usize, ErrorKind> { s.parse::<usize>().map_err(|_| bad()) };
    let (s0, a0) = axis(parts[0])?;
    let n0 = num(parts[1])?;
    let (s1, a1) = axis(parts[2])?;
    let n1 = num(parts[3])?;
    if a0 == a1 {
        return Err(bad());
    }
    let rows_major = a0 == 'Y';
    // Radiance's +Y is up: a "-Y" major axis starts at the top row; "+X" runs left to right.
    let (width, height, major_forward, minor_forward) = if rows_major { (n1, n0, !s0, s1) } else { (n0, n1, s0, !s1) };
    Ok((
        HdrHeader { width, height, orientation: line.trim().to_string() },
        Orientation { rows_major, major_forward, minor_forward, major_len: n0, minor_len: n1 },
    ))
}

/// Parse the header; returns it, the orientation and the offset of the pixel data.
fn parse_header(bytes: &[u8]) -> Result<(HdrHeader, Orientation, usize), ErrorKind> {
    if !bytes.starts_with(MAGIC_PREFIX) {
        return Err(ErrorKind::BadMagic {
            format: "Radiance HDR",
            detail: "does not start with \"#?\" (e.g. \"#?RADIANCE\")".into(),
        });
    }
    let mut pos = 0;
    let mut saw_blank = false;
    let mut format_ok = true;
    loop {
        if pos >= bytes.len() || pos > MAX_HEADER_BYTES {
            return Err(if pos > MAX_HEADER_BYTES {
                ErrorKind::Malformed("header longer than 64 KiB".into())
            } else {
                ErrorKind::Truncated("header ends before the resolution line".into())
            });
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map(|i| pos + i);
        let Some(end) = end else {
            return Err(ErrorKind::Truncated("header ends before the resolution line".into()));
        };
        let line = String::from_utf8_lossy(&bytes[pos..end]).trim_end_matches('\r').to_string();
        pos = end + 1;
        if saw_blank {
            if !format_ok {
                return Err(ErrorKind::Unsupported("FORMAT=32-bit_rle_xyze (CIE XYZ) is not RGB".into()));
            }
            let (header, orient) = parse_resolution(&line)?;
            return Ok((header, orient, pos));
        }
        if line.is_empty() {
            saw_blank = true;
        } else if let Some(f) = line.strip_prefix("FORMAT=") {
            match f.trim() {
                "32-bit_rle_rgbe" => {}
                "32-bit_rle_xyze" => format_ok = false,
                other => return Err(ErrorKind::Unsupported(format!("FORMAT={other}"))),
            }
        }
    }
}

/// Read only the header (dimensions, orientation).
pub fn read_header(bytes: &[u8]) -> Result<HdrHeader, ErrorKind> {
    parse_header(bytes).map(|(h, _, _)| h)
}

#[inline]
fn rgbe_to_rgb(p: [u8; 4]) -> Rgb {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let f = ((p[3] as i32) - 136) as f32;
    let scale = f.exp2();
    [(p[0] as f32 + 0.5) * scale, (p[1] as f32 + 0.5) * scale, (p[2] as f32 + 0.5) * scale]
}

/// Decode one scanline of `len` pixels starting at `data[*pos]` into `out`.
fn decode_scanline(
    data: &[u8],
    pos: &mut usize,
    len: usize,
    out: &mut [[u8; 4]],
    prev_last: [u8; 4],
) -> Result<(), ErrorKind> {
    let truncated = || ErrorKind::Truncated("pixel data ends early".into());
    let rest = &data[*pos..];
    let new_rle = (8..=0x7fff).contains(&len) && rest.len() >= 4 && rest[0] == 2 && rest[1] == 2 && rest[2] & 0x80 == 0;
    if new_rle {
        let encoded_len = ((rest[2] as usize) << 8) | rest[3] as usize;
        if encoded_len != len {
            return Err(ErrorKind::Malformed(format!("RLE scanline length {encoded_len}, expected {len}")));
        }
        *pos += 4;
        for ch in 0..4 {
            let mut x = 0;
            while x < len {
                let count = *data.get(*pos).ok_or_else(truncated)? as usize;
                *pos += 1;
                if count > 128 {
                    let run = count - 128;
                    let value = *data.get(*pos).ok_or_else(truncated)?;
                    *pos += 1;
                    if x + run > len {
                        return Err(ErrorKind::Malformed("RLE run overflows the scanline".into()));
                    }
                    for p in &mut out[x..x + run] {
                        p[ch] = value;
                    }
                    x += run;
                } else {
                    if count == 0 {
                        return Err(ErrorKind::Malformed("zero-length RLE literal".into()));
                    }
                    if x + count > len {
                        return Err(ErrorKind::Malformed("RLE literal overflows the scanline".into()));
                    }
                    let src = data.get(*pos..*pos + count).ok_or_else(truncated)?;
                    for (p, &v) in out[x..x + count].iter_mut().zip(src) {
                        p[ch] = v;
                    }
                    *pos += count;
                    x += count;
                }
            }
        }
        return Ok(());
    }
    // Flat pixels, with old-style runs: (1, 1, 1, n) repeats the previous pixel, and
    // consecutive run markers shift the count by 8 bits each.
    let mut x = 0;
    let mut shift = 0u32;
    let mut last = prev_last;
    while x < len {
        let p: [u8; 4] = data.get(*pos..*pos + 4).ok_or_else(truncated)?.try_into().expect("4 bytes");
        *pos += 4;
        if p[0] == 1 && p[1] == 1 && p[2] == 1 {
            if shift > 24 {
                return Err(ErrorKind::Malformed("old-style RLE run too long".into()));
            }
            let run = (p[3] as usize) << shift;
            if x + run > len {
                return Err(ErrorKind::Malformed("old-style RLE run overflows the scanline".into()));
            }
            for q in &mut out[x..x + run] {
                *q = last;
            }
            x += run;
            shift += 8;
        } else {
            out[x] = p;
            last = p;
            x += 1;
            shift = 0;
        }
    }
    Ok(())
}

/// Decode a whole `.hdr` file held in memory.
pub fn decode(bytes: &[u8], limits: &Limits) -> Result<(HdrImage, HdrHeader), ErrorKind> {
    let (header, o, mut pos) = parse_header(bytes)?;
    limits.check(header.width as u64, header.height as u64)?;
    // A scanline takes at least 4 bytes per 128 pixels per channel even with perfect RLE;
    // refuse files that cannot possibly hold the pixels before allocating for them.
    let min_bytes = (o.major_len as u64) * 4;
    if ((bytes.len() - pos) as u64) < min_bytes {
        return Err(ErrorKind::Truncated(format!(
            "{} scanlines declared but only {} bytes of pixel data",
            o.major_len,
            bytes.len() - pos
        )));
    }
    // Grow the buffer as scanlines actually decode, so that a garbage file declaring a huge
    // image fails on its first bad scanline instead of after a huge allocation.
    let mut decoded: Vec<Rgb> = Vec::new();
    let mut line = vec![[0u8; 4]; o.minor_len];
    let mut last = [0u8; 4];
    for _ in 0..o.major_len {
        decode_scanline(bytes, &mut pos, o.minor_len, &mut line, last)?;
        last = line[o.minor_len - 1];
        decoded.extend(line.iter().map(|&p| rgbe_to_rgb(p)));
    }
    if o.rows_major && o.major_forward && o.minor_forward {
        let img = HdrImage::from_pixels(header.width, header.height, decoded).expect("scanlines fill the image");
        return Ok((img, header));
    }
    let img = HdrImage::from_fn(header.width, header.height, |x, y| {
        let (m, n) = if o.rows_major { (y, x) } else { (x, y) };
        let m = if o.major_forward { m } else { o.major_len - 1 - m };
        let n = if o.minor_forward { n } else { o.minor_len - 1 - n };
        decoded[m * o.minor_len + n]
    });
    Ok((img, header))
}

#[inline]
fn rgb_to_rgbe(c: Rgb) -> [u8; 4] {
    let c = c.map(|v| if v.is_nan() || v <= 0.0 { 0.0 } else { v.min(f32::MAX) });
    let m = c[0].max(c[1]).max(c[2]);
    if m < 1e-32 {
        return [0, 0, 0, 0];
    }
    // frexp: m = f 2^e with f in [0.5, 1).
    let e = m.log2().floor() as i32 + 1;
    let e = e.clamp(-128, 127);
    let scale = 256.0 / (e as f32).exp2();
    let q = |v: f32| (v * scale).clamp(0.0, 255.0) as u8;
    [q(c[0]), q(c[1]), q(c[2]), (e + 128) as u8]
}

/// Encode an image as a Radiance file (new-style RLE where the width allows it).
pub fn encode(img: &HdrImage, out: &mut impl Write) -> std::io::Result<()> {
    let (w, h) = (img.width(), img.height());
    write!(out, "#?RADIANCE\n# written by envscope\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n")?;
    let mut buf = Vec::with_capacity(w * 4 + 64);
    let mut scan = vec![[0u8; 4]; w];
    for y in 0..h {
        for (s, &p) in scan.iter_mut().zip(img.row(y)) {
            *s = rgb_to_rgbe(p);
        }
        buf.clear();
        if (8..=0x7fff).contains(&w) {
            buf.extend_from_slice(&[2, 2, (w >> 8) as u8, (w & 0xff) as u8]);
            for ch in 0..4 {
                encode_channel_rle(&scan, ch, &mut buf);
            }
        } else {
            for s in &scan {
                buf.extend_from_slice(s);
            }
        }
        out.write_all(&buf)?;
    }
    Ok(())
}

fn encode_channel_rle(scan: &[[u8; 4]], ch: usize, buf: &mut Vec<u8>) {
    let vals: Vec<u8> = scan.iter().map(|p| p[ch]).collect();
    let n = vals.len();
    let mut i = 0;
    while i < n {
        // Find the next run of at least 4 equal bytes.
        let mut run_start = i;
        let mut run_len = 0;
        while run_start < n {
            run_len = 1;
            while run_start + run_len < n && run_len < 127 && vals[run_start + run_len] == vals[run_start] {
                run_len += 1;
            }
            if run_len >= 4 {
                break;
            }
            run_start += run_len;
        }
        if run_start >= n {
            run_len = 0;
        }
        // Literals before the run, at most 128 at a time.
        while i < run_start {
            let count = (run_start - i).min(128);
            buf.push(count as u8);
            buf.extend_from_slice(&vals[i..i + count]);
            i += count;
        }
        if run_len >= 4 {
            buf.push(128 + run_len as u8);
            buf.push(vals[run_start]);
            i = run_start + run_len;
        }
    }
}
