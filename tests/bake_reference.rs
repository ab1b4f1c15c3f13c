//! Bake products against references: the BRDF LUT against high-sample integration and an
//! independent hemisphere quadrature, SH irradiance and the irradiance cube against exact
//! convolution, white furnace tests, and ringing control under a sun.

mod support;

use envscope::bake::brdf_lut::{integrate, BrdfLut};
use envscope::bake::irradiance::{ConvolutionSource, IrradianceCube};
use envscope::bake::sh::{fibonacci_sphere, ShIrradiance, Windowing};
use envscope::brdf::ggx::{self, Masking};
use envscope::mapping::Layout;
use glam::Vec3;
use std::f64::consts::PI;

const MASKINGS: [Masking; 3] = [Masking::Separable, Masking::HeightCorrelated, Masking::Karis];

#[test]
fn lut_matches_high_sample_reference() {
    let lut = BrdfLut::bake(16, Masking::Separable, 1024);
    for masking in MASKINGS {
        let lut = if masking == Masking::Separable { lut.clone() } else { BrdfLut::bake(16, masking, 1024) };
        for j in 0..16 {
            for i in 0..16 {
                let nov = (i as f32 + 0.5) / 16.0;
                let rough = (j as f32 + 0.5) / 16.0;
                let (s, b) = integrate(nov, rough, masking, 1 << 16);
                let t = lut.texel(i, j);
                assert!(
                    (t[0] - s).abs() < 2e-3 && (t[1] - b).abs() < 2e-3,
                    "{masking:?} ({nov}, {rough}): {t:?} vs ({s}, {b})"
                );
                assert!((t[2] - (t[0] + t[1])).abs() < 1e-6);
            }
        }
    }
}

/// Independent reference: midpoint quadrature of `f cos` over the hemisphere of `l` in
/// `(cos theta, phi)`, with `f = D G F / (4 NoL NoV)`, for F0 = 0 (-> bias) and F0 = 1
/// (-> scale + bias).
fn hemisphere_quadrature(nov: f32, roughness: f32, masking: Masking) -> (f64, f64) {
    let alpha = roughness * roughness;
    let v = Vec3::new((1.0 - nov * nov).sqrt(), 0.0, nov);
    let (nc, np) = (2000, 800);
    let (mut albedo, mut bias) = (0.0f64, 0.0f64);
    for a in 0..nc {
        let c = (a as f64 + 0.5) / nc as f64;
        let s = (1.0 - c * c).sqrt();
        for b in 0..np {
            let phi = 2.0 * PI * (b as f64 + 0.5) / np as f64;
            let l = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, c as f32);
            let h = (v + l).normalize();
            let d = ggx::d(h, alpha) as f64;
            let g = masking.g2(l, v, alpha) as f64;
            let f_cos = d * g / (4.0 * nov as f64);
            let fc = ggx::schlick_weight(v.dot(h)) as f64;
            albedo += f_cos;
            bias += f_cos * fc;
        }
    }
    let dw = 2.0 * PI / (nc * np) as f64;
    (albedo * dw, bias * dw)
}

#[test]
fn lut_matches_independent_quadrature() {
    for masking in MASKINGS {
        for (nov, rough) in [(0.5f32, 0.5f32), (0.9, 0.7), (0.2, 0.9), (0.7, 0.35)] {
            let (s, b) = integrate(nov, rough, masking, 1 << 14);
            let (albedo, bias) = hemisphere_quadrature(nov, rough, masking);
            assert!(
                ((s + b) as f64 - albedo).abs() < 2e-3,
                "{masking:?} ({nov},{rough}): albedo {} vs {albedo}",
                s + b
            );
            assert!((b as f64 - bias).abs() < 2e-3, "{masking:?} ({nov},{rough}): bias {b} vs {bias}");
        }
    }
}

#[test]
fn lut_extremes_are_finite_and_physical() {
    for masking in MASKINGS {
        for nov in [0.0f32, 1e-6, 1e-3, 0.5, 1.0] {
            for rough in [0.0f32, 1e-4, 0.02, 0.5, 1.0] {
                let (s, b) = integrate(nov, rough, masking, 1024);
                assert!(s.is_finite() && b.is_finite(), "{masking:?} ({nov}, {rough})");
                assert!(s >= 0.0 && b >= 0.0, "{masking:?} ({nov}, {rough}): {s} {b}");
                // Smith single scattering never gains energy; Karis's approximation may by a little.
                let bound = if masking == Masking::Karis { 1.05 } else { 1.0 + 2e-3 };
                assert!(s + b <= bound, "{masking:?} ({nov}, {rough}): albedo {}", s + b);
            }
        }
        // A mirror seen head-on keeps all energy.
        let (s, b) = integrate(1.0, 0.0, masking, 64);
        assert!((s + b - 1.0).abs() < 1e-6 && b.abs() < 1e-6);
    }
    // Height-correlated masking shadows less than separable, so keeps at least as much energy.
    for (nov, rough) in [(0.3f32, 0.8f32), (0.6, 0.5)] {
        let (s1, b1) = integrate(nov, rough, Masking::Separable, 4096);
        let (s2, b2) = integrate(nov, rough, Masking::HeightCorrelated, 4096);
        assert!(s2 + b2 >= s1 + b1 - 1e-6);
    }
}

#[test]
fn lut_lookup_and_metadata() {
    let lut = BrdfLut::bake(32, Masking::Karis, 256);
    let t = lut.texel(5, 7);
    let l = lut.lookup((5.0 + 0.5) / 32.0, (7.0 + 0.5) / 32.0);
    assert!((0..3).all(|k| (t[k] - l[k]).abs() < 1e-6), "lookup at a texel centre returns the texel");
    let meta = lut.metadata();
    assert!(meta.iter().any(|(k, v)| k == "envscope:axes" && v.contains("row j = 0 at roughness near 0")));
}

#[test]
fn white_furnace_sh_and_irradiance_cube() {
    let l = 1.7f32;
    let img = support::constant(256, 128, l);
    let sh = ShIrradiance::project(&img, Layout::Equirect, Windowing::Auto);
    assert_eq!(sh.window_t, 0.0, "a constant map does not ring");
    for d in fibonacci_sphere(200) {
        for c in sh.irradiance(d) {
            assert!((c as f64 - PI * l as f64).abs() < 1e-5, "SH: {c}");
        }
    }
    let cube = IrradianceCube::bake(&img, Layout::Equirect, 8);
    for p in cube.strip.pixels() {
        for &c in p {
            assert!((c as f64 - PI * l as f64).abs() < 1e-4 * PI * l as f64, "cube: {c}");
        }
    }
}

#[test]
fn the_bakes_irradiance_cube_is_the_exact_sum_under_a_sun() {
    // The bake's cube sums the source's hot texels exactly and its rest reduced to 128 x 64:
    // against the sum over every texel of the full 512 x 256 map (a one-texel sun of 3e4 over
    // a gradient sky), every texel within 0.1% (measured 0.012%).
    let mut img = support::gradient(512, 256);
    img.set(300, 70, [3e4, 2.8e4, 2.5e4]);
    let src = envscope::bake::prefilter::PrefilterSource::new(&img, Layout::Equirect);
    let cube = IrradianceCube::from_split(&src, 8, &envscope::bake::device::Cpu).unwrap();
    let exact = envscope::bake::texels::TexelSet::new(&img, Layout::Equirect);
    let (w, h) = (cube.strip.width(), cube.strip.height());
    let mut worst = 0.0f64;
    for y in 0..h {
        for x in 0..w {
            let n = Layout::CubeStrip.texel_dir(w, h, x, y).unwrap();
            let (got, want) = (envscope::luminance(cube.strip.get(x, y)), envscope::luminance(exact.irradiance(n)));
            worst = worst.max(((got - want) / want).abs() as f64);
        }
    }
    assert!(worst < 1e-3, "irradiance cube off by {worst} relative");
}

#[test]
fn sh_irradiance_close_to_exact_on_smooth_map() {
    let img = support::gradient(128, 64);
    let sh = ShIrradiance::project(&img, Layout::Equirect, Windowing::None);
    let exact = ConvolutionSource::new(&img, Layout::Equirect);
    let mut worst = 0.0f64;
    for d in fibonacci_sphere(500) {
        let a = sh.irradiance(d);
        let b = exact.irradiance(d);
        for k in 0..3 {
            worst = worst.max(((a[k] - b[k]) / b[k]).abs() as f64);
        }
    }
    assert!(worst < 0.03, "SH9 vs exact irradiance: worst relative error {worst}");
}

#[test]
fn sun_rings_without_window_and_auto_window_removes_it() {
    let img = support::hot_texel(128, 64, 40, 20, 0.01, 3e4);
    let plain = ShIrradiance::project(&img, Layout::Equirect, Windowing::None);
    let dirs = fibonacci_sphere(20_000);
    let min_of = |sh: &ShIrradiance| dirs.iter().flat_map(|&d| sh.irradiance(d)).fold(f32::INFINITY, f32::min);
    assert!(min_of(&plain) < 0.0, "the plain projection rings negative under a sun");
    let auto = ShIrradiance::project(&img, Layout::Equirect, Windowing::Auto);
    assert!(auto.window_t > 0.0);
    assert!(min_of(&auto) >= -1e-4 * PI as f32 * 0.01, "windowed irradiance is non-negative: {}", min_of(&auto));
    // The window keeps the mean (band 0) exactly.
    assert_eq!(auto.irradiance_coefficients()[0], plain.irradiance_coefficients()[0]);
}

#[test]
fn irradiance_source_reduction_is_accurate_on_real_hdri() {
    let img = envscope::io::load_default().image;
    let reduced = ConvolutionSource::new(&img, Layout::Equirect);
    assert!(reduced.width * reduced.height <= envscope::bake::irradiance::MAX_SOURCE_TEXELS);
    // Full-resolution exact convolution at a few normals.
    let clean = img.sanitized().0;
    let (w, h) = (clean.width(), clean.height());
    for n in [Vec3::Y, -Vec3::Y, Vec3::X, Vec3::new(0.8, 0.1, 0.6).normalize(), -Vec3::Z] {
        let mut full = [0.0f64; 3];
        for y in 0..h {
            let omega = envscope::mapping::equirect::texel_solid_angle(w, h, y);
            for x in 0..w {
                let d = Layout::Equirect.texel_dir(w, h, x, y).unwrap();
                let cos = n.dot(d).max(0.0) as f64;
                let c = clean.get(x, y);
                for k in 0..3 {
                    full[k] += c[k] as f64 * omega * cos;
                }
            }
        }
        let r = reduced.irradiance(n);
        for k in 0..3 {
            assert!(((r[k] as f64 - full[k]) / full[k]).abs() < 1e-3, "normal {n}: {} vs {}", r[k], full[k]);
        }
    }
}

mod prefilter {
    use super::support;
    use envscope::bake::prefilter::{bake_mip, reference, ChainSource, LevelFilter, PrefilterSource, RestMethod};
    use envscope::mapping::Layout;
    use envscope::sampling::warp::frame;
    use glam::Vec3;

    #[test]
    fn frame_is_orthonormal() {
        for n in envscope::bake::sh::fibonacci_sphere(500).into_iter().chain([Vec3::Z, -Vec3::Z, Vec3::Y]) {
            let (t, b) = frame(n);
            assert!(t.dot(b).abs() < 1e-5 && t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5);
            assert!((t.cross(b) - n).length() < 1e-4, "right-handed around {n}");
        }
    }

    #[test]
    fn white_furnace_mips_stay_constant() {
        let img = support::constant(64, 32, 2.0);
        let src = PrefilterSource::new(&img, Layout::Equirect);
        let chain = ChainSource::new(&src, 16);
        for level in [1, 3, 4] {
            let mip = bake_mip(&chain, level, 5, 256);
            for p in mip.strip.pixels() {
                for &c in p {
                    assert!((c - 2.0).abs() < 0.02, "level {level}: {c}");
                }
            }
        }
    }

    #[test]
    fn the_reports_split_reference_is_the_brute_force_sum() {
        // The report's reference (hot texels exact, the rest over a reduced copy) against the
        // sum over every texel, within 0.5%, at roughness 0.25 to 1 under a 3e4 sun.
        let mut img = support::gradient(256, 128);
        img.set(70, 40, [3e4, 2.5e4, 2e4]);
        img.set(71, 40, [3e4, 2.5e4, 2e4]);
        let src = PrefilterSource::new(&img, Layout::Equirect);
        let sun = Layout::Equirect.texel_dir(256, 128, 70, 40).unwrap();
        for roughness in [0.25f32, 0.5, 0.75, 1.0] {
            let alpha = roughness * roughness;
            let split = src.split_reference(alpha);
            for n in
                envscope::bake::sh::fibonacci_sphere(24).into_iter().chain([sun, (sun + 0.3 * Vec3::Y).normalize()])
            {
                let want = envscope::luminance(reference(&img.sanitized().0, Layout::Equirect, n, alpha));
                let got = envscope::luminance(split.at(n));
                assert!((got - want).abs() <= 0.005 * want, "roughness {roughness} n {n}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn every_filter_matches_brute_force_with_a_hot_texel() {
        // Sky 1 with a 1e4 texel: each level's filter (hot texels exact, the rest exact, near-far
        // or importance-sampled) within 0.5% of the exact sum over all texels of the source, at
        // the sun, beside it, opposite it and straight up.
        // The source is finer than mip 0 (as bakes are), so mip 0 holds the sun's power exactly.
        let img = support::hot_texel(512, 256, 160, 96, 1.0, 1e4);
        let src = PrefilterSource::new(&img, Layout::Equirect);
        let chain = ChainSource::new(&src, 128);
        let sun = Layout::Equirect.texel_dir(512, 256, 160, 96).unwrap();
        let cases = [
            (0.25f32, 64, RestMethod::Exact),
            (0.25f32, 64, RestMethod::Auto),
            (0.25, 64, RestMethod::NearFar),
            (0.25, 64, RestMethod::Sampled),
            (0.3, 32, RestMethod::Exact),
            (0.6, 16, RestMethod::Auto),
            (0.6, 16, RestMethod::Sampled),
            (1.0, 8, RestMethod::Auto),
        ];
        for (roughness, face, method) in cases {
            let filter = LevelFilter::with_method(&chain, roughness, face, 256, method);
            assert!(method == RestMethod::Auto || filter.method() == method, "{method:?} gave {:?}", filter.method());
            let alpha = roughness * roughness;
            for n in [sun, (sun + Vec3::Y * 0.5).normalize(), -sun, Vec3::Y] {
                let got = filter.at(&chain, n);
                let want = reference(&img, Layout::Equirect, n, alpha);
                let (g, w) = (envscope::luminance(got), envscope::luminance(want));
                assert!(g.is_finite());
                assert!((g - w).abs() <= 0.005 * w, "roughness {roughness} {method:?} n {n}: {g} vs {w}");
            }
        }
    }
}
