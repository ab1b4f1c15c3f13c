//! Reading and writing every supported format and variant, with files made in the tests.

mod support;

use envscope::io::{self, exr::ExrPrecision, FileFormat, Limits, SaveOptions};
use envscope::HdrImage;
use exr::prelude::*;

fn limits() -> Limits {
    Limits::default()
}

fn max_rel_diff(a: &HdrImage, b: &HdrImage) -> f32 {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    a.pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs() / p[k].abs().max(q[k].abs()).max(1e-6)))
        .fold(0.0, f32::max)
}

#[test]
fn embedded_default_is_real_dwab_exr() {
    let l = io::load_default();
    assert_eq!((l.image.width(), l.image.height()), (1024, 512));
    assert!(l.detail.contains("DWAB"), "{}", l.detail);
    assert_eq!(l.channels, "RGB float");
    let s = envscope::stats::Statistics::of(&l.image, envscope::mapping::Layout::Equirect);
    assert!(s.max > 1000.0, "the sun is there: max {}", s.max);
    assert!(s.negative_texels > 0, "lossy DWAB leaves small negatives, which must be kept raw");
}

#[test]
fn exr_float_round_trip_is_exact() {
    let img = support::noise(37, 19, 7, 1000.0);
    let bytes = io::save_bytes(
        &img,
        FileFormat::Exr,
        &SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() },
    )
    .unwrap();
    let back = io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap();
    assert_eq!(back.image, img);
    assert!(back.detail.contains("ZIP16"), "{}", back.detail);
}

#[test]
fn exr_half_round_trip_within_half_precision() {
    let img = support::noise(16, 8, 3, 100.0);
    let bytes = io::save_bytes(&img, FileFormat::Exr, &SaveOptions::default()).unwrap();
    let back = io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap();
    assert_eq!(back.channels, "RGB half");
    assert!(max_rel_diff(&img, &back.image) < 1.0 / 1024.0);
}

#[test]
fn exr_keeps_special_values_raw() {
    let mut img = support::constant(4, 2, 1.0);
    img.set(0, 0, [f32::NAN, 1.0, 1.0]);
    img.set(1, 0, [f32::INFINITY, 1.0, 1.0]);
    img.set(2, 0, [-0.5, 1.0, 1.0]);
    let bytes = io::save_bytes(
        &img,
        FileFormat::Exr,
        &SaveOptions { exr_precision: ExrPrecision::Float, ..Default::default() },
    )
    .unwrap();
    let back = io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap().image;
    assert!(back.get(0, 0)[0].is_nan());
    assert_eq!(back.get(1, 0)[0], f32::INFINITY);
    assert_eq!(back.get(2, 0)[0], -0.5);
}

#[test]
fn exr_text_attributes_are_written() {
    let img = support::constant(2, 1, 0.5);
    let opts = SaveOptions {
        exr_attributes: vec![("envscope:axes".into(), "row 0 = roughness 0".into())],
        ..Default::default()
    };
    let bytes = io::save_bytes(&img, FileFormat::Exr, &opts).unwrap();
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(&bytes), false).unwrap();
    let v = meta.headers[0].own_attributes.other.get(&Text::from("envscope:axes")).expect("attribute");
    assert!(matches!(v, exr::meta::attribute::AttributeValue::Text(t) if t.eq("row 0 = roughness 0")));
}

macro_rules! write_exr_bytes {
    ($image:expr) => {{
        let mut out = Vec::new();
        $image.write().to_buffered(std::io::Cursor::new(&mut out)).unwrap();
        out
    }};
}

#[test]
fn exr_every_writable_compression_reads_back() {
    let (w, h) = (40, 24);
    let value =
        |x: usize, y: usize| -> (f32, f32, f32) { (0.25 + x as f32 * 0.5, 1.0 + y as f32, 2.0 + (x + y) as f32 * 0.1) };
    let cases = [
        (Compression::Uncompressed, 0.0),
        (Compression::RLE, 0.0),
        (Compression::ZIP1, 0.0),
        (Compression::ZIP16, 0.0),
        (Compression::PIZ, 0.0),
        (Compression::PXR24, 1e-4),
        (Compression::B44, 2e-2),
        (Compression::B44A, 2e-2),
        (Compression::DWAA(None), 5e-2),
        (Compression::DWAB(None), 5e-2),
    ];
    for (compression, tol) in cases {
        let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
            let (r, g, b) = value(p.x(), p.y());
            (f16::from_f32(r), f16::from_f32(g), f16::from_f32(b))
        });
        let enc = Encoding { compression, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
        let bytes = write_exr_bytes!(Image::from_layer(Layer::new((w, h), LayerAttributes::default(), enc, channels)));
        let loaded =
            io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap_or_else(|e| panic!("{compression:?}: {e}"));
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let (r, g, b) = value(x, y);
                let p = loaded.image.get(x, y);
                for (a, e) in p.iter().zip([r, g, b]) {
                    worst = worst.max((a - e).abs() / e);
                }
            }
        }
        assert!(worst <= tol + 1e-3, "{compression:?}: max relative error {worst}");
    }
}

#[test]
fn exr_tiled_rgba_half_with_layer_name() {
    let channels = SpecificChannels::rgba(|p: Vec2<usize>| {
        (f16::from_f32(p.x() as f32), f16::from_f32(p.y() as f32), f16::ONE, f16::from_f32(0.5))
    });
    let enc = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::Tiles(Vec2(16, 16)),
        line_order: LineOrder::Increasing,
    };
    let bytes =
        write_exr_bytes!(Image::from_layer(Layer::new((50, 30), LayerAttributes::named("beauty"), enc, channels)));
    let l = io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap();
    assert_eq!(l.channels, "RGBA half");
    assert_eq!(l.layer.as_deref(), Some("beauty"));
    assert!(l.detail.contains("tiles"));
    assert_eq!(l.image.get(49, 29), [49.0, 29.0, 1.0]);
}

#[test]
fn exr_multipart_picks_first_rgb_part_and_names_it() {
    let size = Vec2(8, 4);
    let depth = Layer::new(
        size,
        LayerAttributes::named("depth"),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![AnyChannel::new("Z", FlatSamples::F32(vec![9.0; 32]))]),
    );
    let beauty = Layer::new(
        size,
        LayerAttributes::named("beauty"),
        Encoding::FAST_LOSSLESS,
        SpecificChannels::rgb(|_p: Vec2<usize>| (0.1f32, 0.2f32, 0.3f32)),
    );
    let second_rgb = Layer::new(
        size,
        LayerAttributes::named("other"),
        Encoding::FAST_LOSSLESS,
        SpecificChannels::rgb(|_p: Vec2<usize>| (5.0f32, 5.0f32, 5.0f32)),
    );
    let img = Image::empty(ImageAttributes::new(IntegerBounds::from_dimensions(size)))
        .with_layer(depth)
        .with_layer(beauty)
        .with_layer(second_rgb);
    let bytes = write_exr_bytes!(img);
    let l = io::load_bytes(&bytes, FileFormat::Exr, &limits()).unwrap();
    assert_eq!(l.layer.as_deref(), Some("beauty"));
    assert!(l.detail.contains("part 2 of 3"), "{}", l.detail);
    assert_eq!(l.image.get(3, 2), [0.1, 0.2, 0.3]);
}

#[test]
fn exr_luminance_only_and_uint_channels() {
    let y_only = Layer::new(
        Vec2(4, 2),
        LayerAttributes::default(),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![AnyChannel::new("Y", FlatSamples::F16(vec![f16::from_f32(2.0); 8]))]),
    );
    let l = io::load_bytes(&write_exr_bytes!(Image::from_layer(y_only)), FileFormat::Exr, &limits()).unwrap();
    assert_eq!(l.channels, "Y half");
    assert_eq!(l.image.get(3, 1), [2.0, 2.0, 2.0]);

    let uint = Layer::new(
        Vec2(3, 1),
        LayerAttributes::default(),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![
            AnyChannel::new("R", FlatSamples::U32(vec![1, 2, 3])),
            AnyChannel::new("G", FlatSamples::U32(vec![4, 5, 6])),
            AnyChannel::new("B", FlatSamples::U32(vec![7, 8, 9])),
        ]),
    );
    let l = io::load_bytes(&write_exr_bytes!(Image::from_layer(uint)), FileFormat::Exr, &limits()).unwrap();
    assert_eq!(l.channels, "RGB uint");
    assert_eq!(l.image.get(2, 0), [3.0, 6.0, 9.0]);
}

#[test]
fn hdr_rle_and_flat_round_trip() {
    for (w, h) in [(64, 32), (5, 3), (1, 1), (200, 7)] {
        let img = support::noise(w, h, 11, 50.0);
        let bytes = io::save_bytes(&img, FileFormat::Hdr, &SaveOptions::default()).unwrap();
        let back = io::load_bytes(&bytes, FileFormat::Hdr, &limits()).unwrap();
        // RGBE keeps 8 mantissa bits of the largest channel: channels within 1/128 of the max.
        for (p, q) in img.pixels().iter().zip(back.image.pixels()) {
            let m = p[0].max(p[1]).max(p[2]);
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() <= m / 128.0 + 1e-6, "{w}x{h}: {p:?} vs {q:?}");
            }
        }
    }
    // Constant rows compress: RLE output is much smaller than flat.
    let flat_size = 64 * 32 * 4;
    let rle = io::save_bytes(&support::constant(64, 32, 3.0), FileFormat::Hdr, &SaveOptions::default()).unwrap();
    assert!(rle.len() < flat_size / 4, "RLE gives {} bytes", rle.len());
}

/// Raw RGBE bytes of a 3x2 image in a given resolution string, laid out per Radiance's rules.
fn oriented_hdr(res: &str, pixel: impl Fn(usize, usize) -> [u8; 4]) -> Vec<u8> {
    let (w, h) = (3usize, 2usize);
    let parts: Vec<&str> = res.split_whitespace().collect();
    let (s0, a0, s1) = (parts[0].as_bytes()[0], parts[0].as_bytes()[1], parts[2].as_bytes()[0]);
    let mut out = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n{res}\n").into_bytes();
    let (n0, n1) = if a0 == b'Y' { (h, w) } else { (w, h) };
    for m in 0..n0 {
        for n in 0..n1 {
            let c0 = if s0 == b'+' { m } else { n0 - 1 - m };
            let c1 = if s1 == b'+' { n } else { n1 - 1 - n };
            // Radiance coordinates: X to the right, Y up (so image row = H-1-Y).
            let (x, ycoord) = if a0 == b'Y' { (c1, c0) } else { (c0, c1) };
            out.extend_from_slice(&pixel(x, h - 1 - ycoord));
        }
    }
    out
}

#[test]
fn hdr_all_eight_orientations() {
    let pixel = |x: usize, y: usize| [(10 * x + 1) as u8, (10 * y + 1) as u8, 7, 136];
    let standard = io::load_bytes(&oriented_hdr("-Y 2 +X 3", pixel), FileFormat::Hdr, &limits()).unwrap().image;
    assert_eq!(standard.get(2, 1), [21.5, 11.5, 7.5]);
    for res in ["+Y 2 +X 3", "-Y 2 -X 3", "+Y 2 -X 3", "+X 3 -Y 2", "+X 3 +Y 2", "-X 3 -Y 2", "-X 3 +Y 2"] {
        let l = io::load_bytes(&oriented_hdr(res, pixel), FileFormat::Hdr, &limits()).unwrap();
        assert_eq!(l.image, standard, "orientation {res}");
        assert_eq!(l.detail, res);
    }
}

#[test]
fn hdr_old_style_rle() {
    // 10 pixels: one literal, then a run marker repeating it 9 times.
    let mut bytes = b"#?RGBE\n\n-Y 1 +X 10\n".to_vec();
    bytes.extend_from_slice(&[100, 50, 25, 129]);
    bytes.extend_from_slice(&[1, 1, 1, 9]);
    let l = io::load_bytes(&bytes, FileFormat::Hdr, &limits()).unwrap();
    let expect = [100.5 / 128.0, 50.5 / 128.0, 25.5 / 128.0];
    assert!(l.image.pixels().iter().all(|p| *p == expect));
}

#[test]
fn png_is_decoded_from_srgb_and_flagged_ldr() {
    let img = HdrImage::from_fn(4, 1, |x, _| [x as f32 / 3.0; 3]);
    let dir = support::temp_dir();
    let path = dir.path().join("ramp.png");
    io::save(&path, &img, &SaveOptions::default()).unwrap();
    let l = io::load(&path, &limits()).unwrap();
    assert!(l.ldr);
    assert_eq!(l.format, FileFormat::Png);
    for x in 0..4 {
        assert!((l.image.get(x, 0)[0] - x as f32 / 3.0).abs() < 0.01, "linear after decode");
    }
    // Black stays exactly black through the sRGB round trip.
    assert!((l.image.get(0, 0)[0]).abs() < 1e-6);
}

#[test]
fn png_tone_maps_differ_and_exposure_applies() {
    let img = support::constant(2, 2, 4.0);
    let enc = |tm, ev| {
        let bytes =
            io::save_bytes(&img, FileFormat::Png, &SaveOptions { tonemap: tm, exposure_ev: ev, ..Default::default() })
                .unwrap();
        io::load_bytes(&bytes, FileFormat::Png, &limits()).unwrap().image.get(0, 0)[0]
    };
    use envscope::tonemap::ToneMap;
    assert!((enc(ToneMap::Clamp, 0.0) - 1.0).abs() < 1e-3, "4.0 clamps to white");
    assert!((enc(ToneMap::Clamp, -3.0) - 0.5).abs() < 0.01, "-3 EV gives 0.5");
    assert!((enc(ToneMap::Reinhard, 0.0) - 0.8).abs() < 0.01, "4 / (1 + 4)");
    assert!(enc(ToneMap::AcesFitted, 0.0) < 0.99);
}

#[test]
fn save_writes_atomically_named_file() {
    let dir = support::temp_dir();
    let path = dir.path().join("out.hdr");
    io::save(&path, &support::constant(8, 4, 1.0), &SaveOptions::default()).unwrap();
    assert!(path.exists());
    assert!(!dir.path().join("out.hdr.partial").exists());
}
