//! Image statistics and the sanitized view, on maps made in code.

mod support;

use envscope::mapping::Layout;
use envscope::HdrImage;
use std::f64::consts::PI;

#[test]
fn constant_map_power_is_4pi_l_in_every_layout() {
    let l = 2.5f32;
    for layout in Layout::ALL {
        let (w, h) = match layout {
            Layout::Equirect => (64, 32),
            Layout::Octahedral | Layout::EqualArea => (33, 33),
            _ => layout.dims_for_size(9),
        };
        let s = envscope::stats::Statistics::of(&support::constant(w, h, l), layout);
        assert!(support::rel_err(s.total_power, 4.0 * PI * l as f64) < 1e-9, "{layout}: {}", s.total_power);
        assert_eq!(s.min, l);
        assert_eq!(s.max, l);
        assert!((s.mean_luminance - l).abs() < 1e-5);
    }
}

#[test]
fn odd_sizes_and_one_texel() {
    for (w, h) in [(1, 1), (2, 1), (3, 2), (1, 17), (17, 1), (1000, 300)] {
        let s = envscope::stats::Statistics::of(&support::constant(w, h, 1.0), Layout::Equirect);
        assert!(support::rel_err(s.total_power, 4.0 * PI) < 1e-9, "{w}x{h}");
        let b = s.brightest.unwrap();
        assert!(b.direction.iter().all(|c| c.is_finite()));
    }
}

#[test]
fn brightest_texel_and_direction() {
    let (w, h) = (64, 32);
    let img = support::hot_texel(w, h, 48, 16, 0.1, 1e6);
    let s = envscope::stats::Statistics::of(&img, Layout::Equirect);
    let b = s.brightest.unwrap();
    assert_eq!((b.x, b.y), (48, 16));
    assert_eq!(b.value, [1e6; 3]);
    // u = 48.5/64 = 0.758 -> phi just past +Z; v = 16.5/32 just below the horizon.
    let d = glam::Vec3::from(b.direction);
    let expect = envscope::mapping::equirect::uv_to_dir(glam::Vec2::new(48.5 / 64.0, 16.5 / 32.0));
    assert!((d - expect).length() < 1e-6);
    let omega = envscope::mapping::equirect::texel_solid_angle(w, h, 16);
    let expect_power = 0.1 * (4.0 * PI - omega) + 1e6 * omega;
    assert!(support::rel_err(s.total_power, expect_power) < 1e-6);
}

#[test]
fn all_black_map() {
    let s = envscope::stats::Statistics::of(&support::constant(16, 8, 0.0), Layout::Equirect);
    assert_eq!(s.total_power, 0.0);
    assert_eq!(s.max, 0.0);
    assert_eq!(s.nan_texels + s.inf_texels + s.negative_texels, 0);
}

fn special_map() -> HdrImage {
    let mut img = support::constant(8, 4, 1.0);
    img.set(0, 0, [f32::NAN, 1.0, 1.0]);
    img.set(1, 0, [f32::NAN, f32::NAN, f32::NAN]);
    img.set(2, 0, [f32::INFINITY, 1.0, 1.0]);
    img.set(3, 0, [1.0, f32::NEG_INFINITY, 1.0]);
    img.set(4, 0, [-0.004, 1.0, 1.0]);
    img.set(5, 0, [7.0, 1.0, 1.0]);
    img
}

#[test]
fn special_texels_are_counted_and_kept_raw() {
    let img = special_map();
    let s = envscope::stats::Statistics::of(&img, Layout::Equirect);
    assert_eq!(s.nan_texels, 2);
    assert_eq!(s.inf_texels, 2);
    assert_eq!(s.negative_texels, 1);
    assert!(s.total_power.is_finite());
    assert!(s.min < 1.0, "the negative texel shows in min: {}", s.min);
    assert!(img.get(0, 0)[0].is_nan(), "raw image untouched");
}

#[test]
fn sanitized_view_rules() {
    let (clean, report) = special_map().sanitized();
    assert_eq!(clean.get(0, 0), [0.0, 1.0, 1.0], "NaN -> 0");
    assert_eq!(clean.get(1, 0), [0.0, 0.0, 0.0]);
    assert_eq!(clean.get(2, 0), [7.0, 1.0, 1.0], "+Inf -> largest finite value");
    assert_eq!(clean.get(3, 0), [1.0, 0.0, 1.0], "-Inf -> 0");
    assert_eq!(clean.get(4, 0), [0.0, 1.0, 1.0], "negative -> 0");
    assert_eq!(report.changed_texels, 5);
    assert_eq!(report.inf_replacement, 7.0);
    assert!(clean.pixels().iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
    // A clean image comes back unchanged with nothing reported.
    let (same, r) = support::gradient(8, 4).sanitized();
    assert_eq!(same, support::gradient(8, 4));
    assert_eq!(r.changed_texels, 0);
}

#[test]
fn power_uses_sanitized_values() {
    let img = special_map();
    let (clean, _) = img.sanitized();
    let a = envscope::stats::Statistics::of(&img, Layout::Equirect).total_power;
    let b = envscope::stats::Statistics::of(&clean, Layout::Equirect).total_power;
    assert!(support::rel_err(a, b) < 1e-12);
}

#[test]
fn only_non_finite_map() {
    let img = support::constant(4, 2, f32::INFINITY);
    let (clean, r) = img.sanitized();
    assert_eq!(r.inf_replacement, 0.0, "no finite value to clamp to");
    assert!(clean.pixels().iter().flatten().all(|c| *c == 0.0));
    let s = envscope::stats::Statistics::of(&img, Layout::Equirect);
    assert_eq!(s.total_power, 0.0);
    assert_eq!(s.inf_texels, 8);
}
