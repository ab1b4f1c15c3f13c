//! Chi-square goodness of fit for every sampler, against expectations computed independently
//! of the samplers' tables, and proof that the test rejects wrong samplers.

mod support;

use envscope::mapping::Layout;
use envscope::sampling::chi2::{self, Grid};
use envscope::sampling::{self, warp, Backend, EnvSampler, Strategy};
use envscope::HdrImage;
use glam::Vec3;

/// Chi-square tests in this file that must pass (Sidak correction over all of them).
const TESTS: usize = 40;
const N: usize = 1_000_000;

fn maps() -> Vec<(&'static str, HdrImage)> {
    vec![
        ("sunset", envscope::io::load_default().image),
        ("gradient", support::gradient(96, 48)),
        ("noise", support::noise(40, 30, 5, 10.0)),
    ]
}

#[test]
fn equirect_samplers_pass_against_independent_expectation() {
    for (name, img) in maps() {
        for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
            for backend in [Backend::Cdf, Backend::Alias] {
                let s = EnvSampler::build(&img, Layout::Equirect, strategy, backend);
                assert_eq!(s.report().used, strategy, "{name}: {:?}", s.report().fallback);
                let dirs: Vec<Vec3> = sampling::draw(&s, N, 11).iter().map(|x| x.direction).collect();
                let r = support::chi2_equirect(&img, strategy, &dirs, TESTS);
                assert!(r.pass, "{name} {strategy} {backend:?}: {r:?}");
            }
        }
    }
}

#[test]
fn uniform_strategy_passes() {
    let s = EnvSampler::build(&support::gradient(8, 4), Layout::Equirect, Strategy::Uniform, Backend::Cdf);
    let grid = Grid::default();
    let dirs: Vec<Vec3> = sampling::draw(&s, N, 3).iter().map(|x| x.direction).collect();
    let expected = vec![1.0 / grid.cells() as f64; grid.cells()];
    let r = chi2::test(&chi2::histogram(&grid, &dirs), &expected, 0.01, TESTS);
    assert!(r.pass, "{r:?}");
}

#[test]
fn other_layouts_pass() {
    let src = support::gradient(128, 64);
    for layout in [Layout::EqualArea, Layout::Octahedral, Layout::CubeCross, Layout::CubeVstrip] {
        let (w, h) = layout.dims_for_size(if layout.is_cube() { 12 } else { 24 });
        let img = envscope::mapping::resample::resample(&src, Layout::Equirect, layout, w, h, None).unwrap();
        let s = EnvSampler::build(&img, layout, Strategy::Env, Backend::Cdf);
        let grid = Grid::default();
        let dirs: Vec<Vec3> = sampling::draw(&s, N, 5).iter().map(|x| x.direction).collect();
        let expected = chi2::expected_numeric(&grid, (12, 12), |d| s.pdf(d) as f64);
        let r = chi2::test(&chi2::histogram(&grid, &dirs), &expected, 0.01, TESTS);
        assert!(r.pass, "{layout}: {r:?}");
    }
}

/// Local shading frame (+Z normal) to the chi-square grid's frame (+Y pole).
fn to_world(l: Vec3) -> Vec3 {
    Vec3::new(l.x, l.z, l.y)
}

fn warp_test(name: &str, sample: impl Fn([f32; 2]) -> Vec3 + Sync, pdf: impl Fn(Vec3) -> f64 + Sync) {
    let grid = Grid::default();
    let mut dirs = Vec::with_capacity(N);
    let mut rng = sampling::rng_for(77, 0);
    for _ in 0..N {
        let u = sampling::next_2d(&mut rng);
        dirs.push(to_world(sample([u[0] as f32, u[1] as f32])));
    }
    let expected = chi2::expected_numeric(&grid, (96, 6), |d| pdf(Vec3::new(d.x, d.z, d.y)));
    let total: f64 = expected.iter().sum();
    assert!((total - 1.0).abs() < 2e-3, "{name}: pdf integrates to {total}");
    let r = chi2::test(&chi2::histogram(&grid, &dirs), &expected, 0.01, TESTS);
    assert!(r.pass, "{name}: {r:?}");
}

#[test]
fn warps_pass() {
    warp_test("cosine hemisphere", warp::sample_cosine_hemisphere, |l| warp::cosine_hemisphere_pdf(l) as f64);
    warp_test("uniform sphere", warp::sample_uniform_sphere, |_| warp::UNIFORM_SPHERE_PDF as f64);
    for alpha in [0.1f32, 0.5, 1.0] {
        warp_test(
            &format!("GGX NDF alpha {alpha}"),
            |u| warp::sample_ggx_ndf(alpha, u),
            |h| warp::ggx_ndf_pdf(h, alpha) as f64,
        );
    }
    for (alpha, theta_deg) in [(0.3f32, 30.0f32), (0.6, 85.0), (1.0, 60.0)] {
        let t = theta_deg.to_radians();
        let v = Vec3::new(t.sin(), 0.0, t.cos());
        warp_test(
            &format!("GGX VNDF alpha {alpha} view {theta_deg} deg"),
            |u| warp::sample_ggx_vndf(v, alpha, u),
            |h| warp::ggx_vndf_pdf(v, h, alpha) as f64,
        );
    }
    // The reflected direction from VNDF sampling, with the 1 / (4 v.h) Jacobian.
    let alpha = 0.5f32;
    let v = Vec3::new(0.6f32.sin(), 0.0, 0.6f32.cos());
    warp_test(
        "GGX VNDF reflected",
        |u| warp::reflect(v, warp::sample_ggx_vndf(v, alpha, u)),
        |l| {
            let h = (v + l).normalize_or_zero();
            if h == Vec3::ZERO || h.z <= 0.0 {
                return 0.0;
            }
            warp::half_to_reflected_pdf(warp::ggx_vndf_pdf(v, h, alpha), v, h) as f64
        },
    );
}

fn small_structured_map() -> HdrImage {
    let mut img = support::noise(32, 16, 9, 1.0);
    img.set(5, 3, [50.0; 3]);
    img.set(20, 12, [80.0; 3]);
    img
}

#[test]
fn half_texel_shift_is_rejected() {
    let img = small_structured_map();
    let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
    let w = img.width() as f32;
    let dirs: Vec<Vec3> = sampling::draw(&s, N, 21)
        .iter()
        .map(|x| {
            let mut uv = envscope::mapping::equirect::dir_to_uv(x.direction);
            uv.x = (uv.x + 0.5 / w).fract();
            envscope::mapping::equirect::uv_to_dir(uv)
        })
        .collect();
    let r = support::chi2_equirect(&img, Strategy::Env, &dirs, TESTS);
    assert!(!r.pass, "a half-texel shift must fail: {r:?}");
    assert!(r.p_value < 1e-6, "{r:?}");
    // The unshifted sampler on the same map passes.
    let dirs: Vec<Vec3> = sampling::draw(&s, N, 21).iter().map(|x| x.direction).collect();
    assert!(support::chi2_equirect(&img, Strategy::Env, &dirs, TESTS).pass);
}

#[test]
fn classic_without_sin_weight_is_rejected() {
    // The textbook sampler built on luminance alone (the sin(theta) factor forgotten).
    let img = support::gradient(64, 32);
    let lum: Vec<f32> = img.pixels().iter().map(|p| envscope::luminance(*p)).collect();
    let wrong = sampling::distribution::Distribution2D::new(&lum, 64, 32);
    let mut rng = sampling::rng_for(5, 0);
    let dirs: Vec<Vec3> = (0..N)
        .map(|_| {
            let (uv, _) = wrong.sample_continuous(sampling::next_2d(&mut rng));
            envscope::mapping::equirect::uv_to_dir(glam::Vec2::new(uv[0] as f32, uv[1] as f32))
        })
        .collect();
    let r = support::chi2_equirect(&img, Strategy::EnvClassic, &dirs, TESTS);
    assert!(!r.pass && r.p_value < 1e-6, "missing sin(theta) must fail: {r:?}");
}

#[test]
fn gamma_q_matches_known_values() {
    // Q(a, x) for chi-square: P(chi2_k > x) = Q(k/2, x/2).
    // chi2 with 1 dof: P(X > 3.841) = 0.05; 10 dof: P(X > 18.307) = 0.05; 100 dof: P(X > 124.342) = 0.05.
    for (k, x) in [(1.0, 3.841_458_820_694_124), (10.0, 18.307_038_053_275_146), (100.0, 124.342_113_404_660_4)] {
        let q = chi2::gamma_q(k / 2.0, x / 2.0);
        assert!((q - 0.05).abs() < 1e-6, "k {k}: {q}");
    }
    assert!((chi2::ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
    assert!((chi2::sidak(0.01, 1) - 0.01).abs() < 1e-15);
}
