//! The parallel scanline EXR reader and the row sinks: the image it decodes equals the `exr`
//! crate's own reader bit for bit (every compression, float and half, RGBA, heights that do not
//! fill the last block, a data window away from the origin); a sink sees every row once, after
//! it is final; the load-time statistics, display copy and histogram gathered from the rows as
//! they are decoded equal the ones computed over the finished image (statistics and histogram
//! in their own passes), special values included.

mod support;

use envscope::io::{self, FileFormat, Limits, RowSink};
use envscope::mapping::Layout;
use envscope::HdrImage;
use exr::prelude::*;
use std::sync::Mutex;

fn exr_bytes(w: usize, h: usize, compression: Compression, half: bool, alpha: bool, origin: (i32, i32)) -> Vec<u8> {
    let value = |x: usize, y: usize, c: usize| -> f32 {
        let v = ((x * 7 + y * 13 + c * 5) % 23) as f32 * 0.37 - 0.5; // some negatives
        if (x + y) % 17 == 0 {
            v * 1e4
        } else {
            v
        }
    };
    let enc = Encoding { compression, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let attrs = LayerAttributes { layer_position: Vec2(origin.0, origin.1), ..LayerAttributes::default() };
    let mut out = Vec::new();
    let cursor = std::io::Cursor::new(&mut out);
    match (half, alpha) {
        (false, false) => {
            let ch = SpecificChannels::rgb(|p: Vec2<usize>| {
                (value(p.x(), p.y(), 0), value(p.x(), p.y(), 1), value(p.x(), p.y(), 2))
            });
            Image::from_layer(Layer::new((w, h), attrs, enc, ch)).write().to_buffered(cursor).unwrap();
        }
        (true, false) => {
            let ch = SpecificChannels::rgb(|p: Vec2<usize>| {
                (
                    f16::from_f32(value(p.x(), p.y(), 0)),
                    f16::from_f32(value(p.x(), p.y(), 1)),
                    f16::from_f32(value(p.x(), p.y(), 2)),
                )
            });
            Image::from_layer(Layer::new((w, h), attrs, enc, ch)).write().to_buffered(cursor).unwrap();
        }
        (_, true) => {
            let ch = SpecificChannels::rgba(|p: Vec2<usize>| {
                (
                    f16::from_f32(value(p.x(), p.y(), 0)),
                    f16::from_f32(value(p.x(), p.y(), 1)),
                    f16::from_f32(value(p.x(), p.y(), 2)),
                    f16::from_f32(0.5),
                )
            });
            Image::from_layer(Layer::new((w, h), attrs, enc, ch)).write().to_buffered(cursor).unwrap();
        }
    }
    out
}

/// The `exr` crate's generic reader (what envscope used for every file before).
fn generic(bytes: &[u8]) -> HdrImage {
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required("R")
        .required("G")
        .required("B")
        .collect_pixels(
            |size: Vec2<usize>, _| HdrImage::new(size.width(), size.height()),
            |img: &mut HdrImage, pos, (r, g, b): (f32, f32, f32)| img.set(pos.x(), pos.y(), [r, g, b]),
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .unwrap();
    img.layer_data.channel_data.pixels
}

#[test]
fn the_parallel_reader_equals_the_generic_reader_bit_for_bit() {
    let compressions = [
        Compression::Uncompressed,
        Compression::RLE,
        Compression::ZIP1,
        Compression::ZIP16,
        Compression::PIZ,
        Compression::PXR24,
        Compression::B44,
        Compression::DWAA(None),
        Compression::DWAB(None),
    ];
    for compression in compressions {
        for (half, alpha) in [(false, false), (true, false), (true, true)] {
            // 37 rows: no compression's block size divides it.
            for (w, h, origin) in [(64, 37, (0, 0)), (33, 300, (-5, 12))] {
                let bytes = exr_bytes(w, h, compression, half, alpha, origin);
                let ours = io::load_bytes(&bytes, FileFormat::Exr, &Limits::default())
                    .unwrap_or_else(|e| panic!("{compression:?} half {half} alpha {alpha}: {e}"))
                    .image;
                let theirs = generic(&bytes);
                assert_eq!((ours.width(), ours.height()), (w, h));
                let same =
                    ours.pixels().iter().zip(theirs.pixels()).all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
                assert!(same, "{compression:?} half {half} alpha {alpha} {w}x{h} at {origin:?}: pixels differ");
            }
        }
    }
}

/// An RGB float EXR of random bit patterns (finite, some negative), which zlib cannot shrink.
fn noise_exr(w: usize, h: usize, compression: Compression) -> Vec<u8> {
    let value = |x: usize, y: usize, c: usize| -> f32 {
        let mut s = (x as u64 * 0x9e37_79b9 + y as u64 * 0x85eb_ca6b + c as u64 * 0xc2b2_ae35) | 1;
        for _ in 0..3 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
        }
        // Random sign, mantissa and a moderate exponent: finite, incompressible.
        f32::from_bits(((s as u32) & 0x807f_ffff) | (((s >> 40) as u32 % 64 + 100) << 23))
    };
    let enc = Encoding { compression, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let ch = SpecificChannels::rgb(|p: Vec2<usize>| {
        (value(p.x(), p.y(), 0), value(p.x(), p.y(), 1), value(p.x(), p.y(), 2))
    });
    let mut out = Vec::new();
    Image::from_layer(Layer::new((w, h), LayerAttributes::default(), enc, ch))
        .write()
        .to_buffered(std::io::Cursor::new(&mut out))
        .unwrap();
    out
}

#[test]
fn zip_blocks_stored_raw_decode_like_the_generic_reader() {
    // Random bits do not deflate: the writer stores such blocks raw (a block's length then
    // equals its pixels'), which the ZIP reader must recognise instead of inflating.
    for compression in [Compression::ZIP1, Compression::ZIP16] {
        for (w, h) in [(1, 1), (5, 37), (3, 16)] {
            let bytes = noise_exr(w, h, compression);
            let ours = io::load_bytes(&bytes, FileFormat::Exr, &Limits::default())
                .unwrap_or_else(|e| panic!("{compression:?} {w}x{h}: {e}"))
                .image;
            let theirs = generic(&bytes);
            let same =
                ours.pixels().iter().zip(theirs.pixels()).all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(same, "{compression:?} {w}x{h}: pixels differ");
        }
    }
}

#[test]
fn a_corrupt_zip_block_is_an_error_naming_its_row() {
    let bytes = exr_bytes(64, 37, Compression::ZIP16, false, false, (0, 0));
    // Flip bytes inside the pixel data (past the header and offset table, before the end):
    // zlib's checksum or its stream structure fails.
    let mut bad = bytes.clone();
    let at = bytes.len() * 3 / 4;
    for b in &mut bad[at..at + 16] {
        *b ^= 0x5a;
    }
    let Err(err) = io::load_bytes(&bad, FileFormat::Exr, &Limits::default()) else {
        panic!("a corrupt block must not load");
    };
    let text = err.to_string();
    assert!(text.contains("row"), "the error names the block's row: {text}");
}

/// A sink that records which rows it saw and their values.
struct Recorder {
    band: usize,
    seen: Mutex<Vec<(usize, Vec<[f32; 3]>)>>,
}

impl RowSink for Recorder {
    fn band_rows(&self) -> usize {
        self.band
    }
    fn band(&self, y0: usize, _width: usize, rows: &[[f32; 3]]) {
        self.seen.lock().unwrap().push((y0, rows.to_vec()));
    }
}

#[test]
fn a_sink_sees_every_row_once_with_its_final_values() {
    let dir = tempfile::tempdir().unwrap();
    for (compression, band) in
        [(Compression::ZIP16, 4), (Compression::ZIP1, 3), (Compression::PIZ, 5), (Compression::RLE, 1)]
    {
        let (w, h) = (40, 83);
        let path = dir.path().join("m.exr");
        std::fs::write(&path, exr_bytes(w, h, compression, false, false, (0, 0))).unwrap();
        let (loaded, sink) =
            io::load_with(&path, &Limits::default(), |_, _| Some(Recorder { band, seen: Mutex::new(Vec::new()) }))
                .unwrap();
        let mut seen = sink.unwrap().seen.into_inner().unwrap();
        seen.sort_by_key(|s| s.0);
        let mut next = 0;
        for (y0, rows) in &seen {
            assert_eq!(*y0, next, "{compression:?}: bands must tile the rows, each once");
            assert_eq!(rows.len() % w, 0);
            assert!(
                rows.len() / w == band || *y0 + rows.len() / w == h,
                "{compression:?}: only the last band is short"
            );
            assert_eq!(&rows[..], &loaded.image.pixels()[y0 * w..y0 * w + rows.len()], "{compression:?}: rows at {y0}");
            next += rows.len() / w;
        }
        assert_eq!(next, h, "{compression:?}: every row");
    }
}

#[test]
fn load_time_products_from_the_rows_equal_the_ones_from_passes() {
    use envscope::model::display::{display_map, log_histogram, DeriveSink, HISTOGRAM_BINS, HISTOGRAM_LOG2_RANGE};
    let dir = tempfile::tempdir().unwrap();
    let mut maps = vec![
        ("sun 1e6 256x128".to_string(), support::hot_texel(256, 128, 200, 30, 0.5, 1e6)),
        ("noise 4096x2048 (display 2x reduction)".into(), support::noise(4096, 2048, 4, 2.0)),
        ("black 64x32".into(), support::constant(64, 32, 0.0)),
    ];
    let mut bad = support::noise(512, 256, 9, 1.0);
    bad.set(3, 3, [f32::NAN, 1.0, 1.0]);
    bad.set(9, 100, [f32::INFINITY, 1.0, 1.0]);
    bad.set(10, 100, [f32::NEG_INFINITY, 1.0, 1.0]);
    bad.set(200, 7, [-2.0, -1e-4, 1.0]);
    maps.push(("NaN/+Inf/-Inf/negative 512x256".into(), bad));
    for (name, img) in maps {
        let path = dir.path().join("m.exr");
        io::save(&path, &img, &io::SaveOptions { exr_precision: io::exr::ExrPrecision::Float, ..Default::default() })
            .unwrap();
        let (loaded, sink) =
            io::load_with(&path, &Limits::default(), |w, h| DeriveSink::new(w, h, Layout::Equirect)).unwrap();
        let (stats, display, histogram) =
            sink.expect("an equirect map with an integer reduction").finish(&loaded.image);
        let (lo, hi) = HISTOGRAM_LOG2_RANGE;
        assert_eq!(stats, envscope::stats::Statistics::of(&loaded.image, Layout::Equirect), "{name}: statistics");
        let passes = display_map(&loaded.image, Layout::Equirect);
        assert!(
            display
                .image
                .pixels()
                .iter()
                .zip(passes.image.pixels())
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits)),
            "{name}: display copy"
        );
        assert_eq!(display.special, passes.special, "{name}: special-value overlay");
        let h2 = log_histogram(&loaded.image, HISTOGRAM_BINS, lo, hi);
        assert_eq!(
            (histogram.counts, histogram.zero_or_negative, histogram.non_finite),
            (h2.counts, h2.zero_or_negative, h2.non_finite),
            "{name}: histogram"
        );
    }
}

#[test]
fn histogram_bins_equal_the_log2_formula() {
    // The table-driven bins against floor((log2 l - lo) / (hi - lo) * bins), at every bin
    // edge and its neighbours and at random values over the whole positive f32 range.
    for (bins, lo, hi) in [(96usize, -16.0f32, 16.0f32), (10, -3.0, 7.0), (200, -20.0, 20.0), (7, 0.5, 3.1)] {
        let img = {
            let mut values: Vec<f32> = Vec::new();
            let mut state = 0x9e37_79b9u32;
            for _ in 0..20000 {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                values.push(f32::from_bits(state % 0x7f80_0000).max(f32::from_bits(1)));
            }
            for b in 0..=bins {
                let edge = (lo + (hi - lo) * b as f32 / bins as f32).exp2();
                for d in -3i32..=3 {
                    values.push(f32::from_bits((edge.to_bits() as i32 + d).max(1) as u32));
                }
            }
            let mut img = HdrImage::new(values.len(), 1);
            for (x, v) in values.iter().enumerate() {
                // Grey texels: luminance is the value itself.
                img.set(x, 0, [*v, *v, *v]);
            }
            img
        };
        let h = envscope::model::display::log_histogram(&img, bins, lo, hi);
        let mut expected = vec![0u64; bins];
        for p in img.pixels() {
            let l = envscope::luminance(*p);
            if l.is_finite() && l > 0.0 {
                let t = ((l.log2() - lo) / (hi - lo) * bins as f32).floor();
                expected[(t.max(0.0) as usize).min(bins - 1)] += 1;
            }
        }
        assert_eq!(h.counts, expected, "{bins} bins over [{lo}, {hi}]");
    }
}
