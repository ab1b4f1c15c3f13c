//! Stiff and extreme maps: a one-texel sun 1e6 and 1e9 times the sky, all black, one lit texel
//! at the top row, bottom row and the seam, NaN/Inf/negative texels, tiny and odd sizes.
//! Nothing returns NaN or panics, every sampler passes chi-square, estimators stay unbiased.

mod support;

use envscope::mapping::Layout;
use envscope::sampling::{self, Backend, EnvSampler, Strategy};
use envscope::HdrImage;

const TESTS: usize = 60;

fn check_sampler(name: &str, img: &HdrImage, strategy: Strategy, backend: Backend, n: usize) -> EnvSampler {
    let s = EnvSampler::build(img, Layout::Equirect, strategy, backend);
    let samples = sampling::draw(&s, n, 123);
    for smp in &samples {
        assert!(smp.direction.is_finite(), "{name}: NaN direction");
        assert!(smp.pdf.is_finite() && smp.pdf >= 0.0, "{name}: pdf {}", smp.pdf);
    }
    let used = s.report().used;
    if used != Strategy::Uniform {
        let dirs: Vec<_> = samples.iter().map(|x| x.direction).collect();
        let r = support::chi2_equirect(img, used, &dirs, TESTS);
        // A distribution inside one grid cell leaves the test nothing to compare; a sample
        // outside that cell would still fail it (it lands where nothing is expected).
        let one_cell = !r.has_verdict && r.reason.as_deref().is_some_and(|w| w.contains("one cell"));
        assert!(r.pass || one_cell, "{name} {strategy} {backend:?}: {r:?}");
    }
    s
}

fn check_unbiased(name: &str, img: &HdrImage, s: &EnvSampler, n: usize) {
    let exact = envscope::stats::Statistics::of(img, Layout::Equirect).total_power;
    let e = sampling::estimate_power(s, &sampling::LuminanceLookup::new(img, Layout::Equirect), n, 99, Some(exact));
    assert!(e.mean.is_finite() && e.std_error.is_finite(), "{name}");
    assert!(
        (e.mean - exact).abs() <= 5.0 * e.std_error + 1e-5 * exact,
        "{name} {}: {} +- {} vs {exact}",
        s.report().used,
        e.mean,
        e.std_error
    );
}

#[test]
fn one_texel_sun_1e6_and_1e9_on_4096x2048() {
    for ratio in [1e6f32, 1e9] {
        let img = support::hot_texel(4096, 2048, 3000, 600, 1.0, ratio);
        for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
            for backend in [Backend::Cdf, Backend::Alias] {
                let name = format!("sun {ratio:e}");
                let s = check_sampler(&name, &img, strategy, backend, 400_000);
                check_unbiased(&name, &img, &s, 400_000);
            }
        }
        // The sky stays reachable: pdf > 0 away from the sun.
        let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
        assert!(s.pdf(glam::Vec3::new(0.0, -1.0, 0.0)) > 0.0);
    }
}

#[test]
fn all_black_map_falls_back_to_uniform() {
    let img = support::constant(64, 32, 0.0);
    for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
        for backend in [Backend::Cdf, Backend::Alias] {
            let s = check_sampler("black", &img, strategy, backend, 10_000);
            assert_eq!(s.report().used, Strategy::Uniform);
            assert!(s.report().fallback.as_deref().unwrap().contains("all-black"));
            assert_eq!(s.report().table_bytes, 0, "no tables for a black map");
            assert!((s.pdf(glam::Vec3::X) - 1.0 / (4.0 * std::f32::consts::PI)).abs() < 1e-7);
            let e =
                sampling::estimate_power(&s, &sampling::LuminanceLookup::new(&img, Layout::Equirect), 1000, 1, None);
            assert_eq!(e.mean, 0.0);
        }
    }
}

#[test]
fn constant_map_builds_no_tables() {
    let img = support::constant(64, 32, 2.0);
    for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
        let s = EnvSampler::build(&img, Layout::Equirect, strategy, Backend::Cdf);
        assert_eq!(s.report().used, Strategy::Uniform);
        assert!(s.report().fallback.as_deref().unwrap().contains("constant"));
        assert_eq!(s.report().table_bytes, 0);
    }
}

#[test]
fn nearly_constant_map_compensation_falls_back_to_env() {
    let mut img = support::constant(64, 32, 2.0);
    img.set(3, 3, [2.001; 3]);
    let s = EnvSampler::build(&img, Layout::Equirect, Strategy::EnvCompensated, Backend::Cdf);
    assert_eq!(s.report().used, Strategy::Env, "{:?}", s.report().fallback);
}

#[test]
fn single_lit_texel_at_top_bottom_and_seam() {
    let (w, h) = (128, 64);
    for (x, y) in [(40, 0), (40, h - 1), (0, 20), (w - 1, 20), (0, 0), (w - 1, h - 1)] {
        let mut img = support::constant(w, h, 0.0);
        img.set(x, y, [5.0, 4.0, 3.0]);
        for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
            for backend in [Backend::Cdf, Backend::Alias] {
                let name = format!("texel ({x},{y})");
                let s = check_sampler(&name, &img, strategy, backend, 50_000);
                // Every sample lands in that texel.
                for smp in sampling::draw(&s, 2000, 5) {
                    let uv = envscope::mapping::equirect::dir_to_uv(smp.direction);
                    let tx = ((uv.x * w as f32) as usize).min(w - 1);
                    let ty = ((uv.y * h as f32) as usize).min(h - 1);
                    assert_eq!((tx, ty), (x, y), "{name} {strategy}");
                }
                check_unbiased(&name, &img, &s, 50_000);
            }
        }
    }
}

#[test]
fn nan_inf_negative_texels_are_sanitized_and_counted() {
    let mut img = support::gradient(64, 32);
    img.set(1, 1, [f32::NAN; 3]);
    img.set(2, 1, [f32::INFINITY, 1.0, 1.0]);
    img.set(3, 1, [f32::NEG_INFINITY, 1.0, 1.0]);
    img.set(4, 1, [-0.004, 0.5, 0.5]);
    for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
        for backend in [Backend::Cdf, Backend::Alias] {
            let s = check_sampler("special", &img, strategy, backend, 200_000);
            assert_eq!(s.report().sanitized_texels, 4);
            check_unbiased("special", &img, &s, 200_000);
        }
    }
}

#[test]
fn tiny_and_odd_sizes() {
    for (w, h) in [(1, 1), (2, 1), (3, 2), (1, 16), (16, 1), (1000, 300), (7, 13)] {
        let img =
            if w * h == 1 { support::constant(1, 1, 3.0) } else { support::noise(w, h, (w * 31 + h) as u64, 4.0) };
        for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated, Strategy::Uniform] {
            for backend in [Backend::Cdf, Backend::Alias] {
                let name = format!("{w}x{h}");
                let s = check_sampler(&name, &img, strategy, backend, 100_000);
                check_unbiased(&name, &img, &s, 100_000);
            }
        }
    }
}

#[test]
fn poles_and_seam_directions_have_finite_pdf() {
    let img = support::gradient(64, 32);
    for strategy in Strategy::ALL {
        let s = EnvSampler::build(&img, Layout::Equirect, strategy, Backend::Cdf);
        for d in [
            glam::Vec3::Y,
            -glam::Vec3::Y,
            -glam::Vec3::X,
            glam::Vec3::new(-1.0, 0.0, -1e-7).normalize(),
            glam::Vec3::new(1e-7, 1.0, 0.0).normalize(),
        ] {
            let p = s.pdf(d);
            assert!(p.is_finite() && p >= 0.0, "{strategy} at {d}: {p}");
        }
    }
}
