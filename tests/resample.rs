//! Layout conversion: power preservation on a real HDRI, constants stay constant, round trips.

mod support;

use envscope::io;
use envscope::mapping::{resample, Layout};
use envscope::HdrImage;

fn real_hdri() -> HdrImage {
    io::load_default().image.sanitized().0
}

fn power(img: &HdrImage, layout: Layout) -> f64 {
    envscope::stats::Statistics::of(img, layout).total_power
}

#[test]
fn total_power_preserved_within_half_percent_on_real_hdri() {
    let src = real_hdri();
    let p0 = power(&src, Layout::Equirect);
    let targets = [
        (Layout::CubeCross, 256),
        (Layout::CubeVcross, 128),
        (Layout::CubeStrip, 64),
        (Layout::Octahedral, 512),
        (Layout::EqualArea, 512),
        (Layout::Equirect, 512),
        (Layout::Equirect, 2048),
    ];
    for (layout, size) in targets {
        let (w, h) = layout.dims_for_size(size);
        let out = resample::resample(&src, Layout::Equirect, layout, w, h, None).unwrap();
        let p = power(&out, layout);
        let err = support::rel_err(p, p0);
        eprintln!("equirect -> {layout} {w}x{h}: power {p:.5} vs {p0:.5} ({:.3}%)", err * 100.0);
        assert!(err < 5e-3, "{layout} {size}: power off by {:.3}%", err * 100.0);
        // and back to equirect
        let back = resample::resample(&out, layout, Layout::Equirect, 1024, 512, None).unwrap();
        let err_back = support::rel_err(power(&back, Layout::Equirect), p0);
        assert!(err_back < 5e-3, "{layout} {size} -> equirect: power off by {:.3}%", err_back * 100.0);
    }
}

#[test]
fn constant_map_stays_constant_everywhere() {
    let src = support::constant(64, 32, 3.0);
    for layout in Layout::ALL {
        let (w, h) = layout.dims_for_size(16);
        let out = resample::resample(&src, Layout::Equirect, layout, w, h, Some(3)).unwrap();
        for y in 0..h {
            for x in 0..w {
                let has_texel = layout.texel_solid_angle(w, h, x, y) > 0.0;
                let expect = if has_texel { 3.0 } else { 0.0 };
                for c in out.get(x, y) {
                    assert!((c - expect).abs() < 1e-5, "{layout} ({x},{y}): {c}");
                }
            }
        }
    }
}

#[test]
fn equirect_cube_equirect_round_trip_psnr() {
    let src = real_hdri();
    for face in [256usize, 512] {
        let (w, h) = Layout::CubeCross.dims_for_size(face);
        let cube = resample::resample(&src, Layout::Equirect, Layout::CubeCross, w, h, None).unwrap();
        let back = resample::resample(&cube, Layout::CubeCross, Layout::Equirect, 1024, 512, None).unwrap();
        let psnr = support::psnr_display(&src, &back, 0.0);
        eprintln!("equirect 1024x512 -> cube {face} -> equirect: PSNR {psnr:.2} dB (clamp + sRGB at 0 EV)");
        assert!(psnr > if face == 256 { 33.0 } else { 36.0 }, "face {face}: PSNR {psnr:.2} dB");
    }
}

#[test]
fn faces_split_and_join_round_trip() {
    let (w, h) = Layout::CubeVcross.dims_for_size(8);
    let atlas =
        resample::resample(&support::gradient(64, 32), Layout::Equirect, Layout::CubeVcross, w, h, None).unwrap();
    let faces = resample::split_faces(&atlas, Layout::CubeVcross).unwrap();
    let joined = resample::join_faces(&faces, Layout::CubeVcross).unwrap();
    assert_eq!(joined, atlas);
    // A strip and a cross hold the same faces.
    let strip = resample::join_faces(&faces, Layout::CubeStrip).unwrap();
    assert_eq!(resample::split_faces(&strip, Layout::CubeStrip).unwrap(), faces);
}

#[test]
fn sun_on_seam_and_pole_keeps_its_power() {
    for (x, y) in [(0usize, 16usize), (127, 16), (40, 0), (40, 63)] {
        let src = support::hot_texel(128, 64, x, y, 1.0, 1e4);
        let p0 = power(&src, Layout::Equirect);
        let (w, h) = Layout::CubeCross.dims_for_size(32);
        let out = resample::resample(&src, Layout::Equirect, Layout::CubeCross, w, h, None).unwrap();
        let err = support::rel_err(power(&out, Layout::CubeCross), p0);
        assert!(err < 0.02, "sun at ({x},{y}): power off by {:.3}%", err * 100.0);
        assert!(out.pixels().iter().flatten().all(|c| c.is_finite()));
    }
}

#[test]
fn layout_size_mismatch_is_an_error_not_a_panic() {
    let src = support::constant(10, 7, 1.0);
    assert!(resample::resample(&src, Layout::CubeCross, Layout::Equirect, 8, 4, None).is_err());
    assert!(resample::resample(&src, Layout::Equirect, Layout::Octahedral, 8, 4, None).is_err());
}
