//! The exact sampler of the bilinear reconstruction (`sampling::bilinear`): chi-square with
//! expected counts integrated exactly from the bilinear density, pdf(sample) == sample.pdf,
//! the pdf integrating to 1, invert, and the stiff-map suite.

mod support;

use envscope::image::HdrImage;
use envscope::mapping::equirect;
use envscope::sampling::bilinear::{linear_cdf, linear_inverse, BilinearEnv};
use envscope::sampling::{chi2, next_2d, rng_for, Strategy};
use glam::Vec3;

fn luminance(img: &HdrImage) -> Vec<f32> {
    img.pixels().iter().map(|&p| envscope::luminance(p)).collect()
}

fn build(img: &HdrImage) -> BilinearEnv {
    BilinearEnv::build(&luminance(img), None, img.width(), img.height(), (Strategy::Env, Strategy::Env), None, 0)
        .expect("a map with power builds")
}

/// Chi-square over a uv grid of `nu x nv` cells, expected counts integrated exactly.
fn chi2_uv(
    s: &BilinearEnv,
    draw: fn(&BilinearEnv, [f64; 2]) -> envscope::sampling::EnvSample,
    n: usize,
    (nu, nv): (usize, usize),
    seed: u64,
) -> chi2::Chi2Result {
    let mut observed = vec![0.0f64; nu * nv];
    let mut rng = rng_for(seed, 0);
    for _ in 0..n {
        let d = draw(s, next_2d(&mut rng)).direction;
        let uv = equirect::dir_to_uv_f64(d.as_dvec3());
        let (i, j) = (((uv.x * nu as f64) as usize).min(nu - 1), ((uv.y * nv as f64) as usize).min(nv - 1));
        observed[j * nu + i] += 1.0;
    }
    let expected: Vec<f64> = (0..nu * nv)
        .map(|k| {
            let (i, j) = (k % nu, k / nu);
            s.probability_uv_rect(
                i as f64 / nu as f64,
                (i + 1) as f64 / nu as f64,
                j as f64 / nv as f64,
                (j + 1) as f64 / nv as f64,
            )
        })
        .collect();
    let sum: f64 = expected.iter().sum();
    assert!((sum - 1.0).abs() < 1e-9, "cell probabilities sum to {sum}");
    chi2::test(&observed, &expected, 0.01, 1)
}

#[test]
fn linear_profile_inverse_round_trips() {
    for (a, c) in [(1.0, 1.0), (0.0, 1.0), (1.0, 0.0), (1e-9, 1e9), (1e9, 1e-9), (2.0, 3.0)] {
        for t in [0.0, 1e-12, 0.1, 0.5, 0.9, 0.999_999] {
            let y = linear_inverse(a, c, t);
            assert!((0.0..1.0).contains(&y));
            assert!((linear_cdf(a, c, y) - t).abs() < 1e-9, "a {a} c {c} t {t}: y {y}");
        }
    }
}

#[test]
fn chi_square_accepts_the_sampler_on_smooth_stiff_and_odd_maps() {
    // Cells finer than the texels so the tent shape inside a texel is tested, not just the
    // texel's mass. Fixed seeds; alpha 0.01 per map (Sidak over the suite).
    let maps: Vec<(&str, HdrImage, (usize, usize))> = vec![
        ("gradient 16x8", support::gradient(16, 8), (48, 24)),
        ("noise 32x16", support::noise(32, 16, 7, 4.0), (64, 32)),
        ("sun 1e3 in 16x8", support::hot_texel(16, 8, 5, 3, 1.0, 1e3), (64, 32)),
        ("sun at the seam", support::hot_texel(16, 8, 0, 4, 1.0, 50.0), (64, 32)),
        ("sun at the pole row", support::hot_texel(16, 8, 9, 0, 1.0, 50.0), (64, 32)),
        ("3x2", support::noise(3, 2, 3, 2.0), (18, 12)),
        ("1x1", support::constant(1, 1, 2.0), (8, 8)),
        ("7x13 non-2:1", support::noise(7, 13, 5, 3.0), (28, 26)),
    ];
    let alpha_each = chi2::sidak(0.01, 2 * maps.len());
    for (k, (name, img, grid)) in maps.iter().enumerate() {
        let s = build(img);
        for (how, draw) in [
            ("alias", BilinearEnv::sample as fn(&BilinearEnv, [f64; 2]) -> _),
            ("invertible", BilinearEnv::sample_invertible),
        ] {
            let r = chi2_uv(&s, draw, 400_000, *grid, 11 + k as u64);
            assert!(r.p_value > alpha_each, "{name} ({how}): chi-square p {:.3e} ({r:?})", r.p_value);
        }
    }
}

#[test]
fn pdf_of_a_sample_is_the_samples_pdf_and_the_pdf_integrates_to_one() {
    for (name, img) in [
        ("noise 64x32", support::noise(64, 32, 9, 5.0)),
        ("sun 1e9 in 512x256", support::hot_texel(512, 256, 300, 77, 1.0, 1e9)),
        ("noise 300x150", support::noise(300, 150, 2, 2.0)),
    ] {
        let s = build(&img);
        let mut rng = rng_for(3, 0);
        for k in 0..20_000 {
            let u = next_2d(&mut rng);
            let smp = if k % 2 == 0 { s.sample(u) } else { s.sample_invertible(u) };
            assert!(smp.pdf > 0.0 && smp.pdf.is_finite(), "{name}: pdf {}", smp.pdf);
            assert!((smp.direction.length() - 1.0).abs() < 1e-5);
            assert_eq!(s.pdf(smp.direction), smp.pdf, "{name}: pdf(sample) == sample.pdf");
        }
        // Integral over the sphere by a fine midpoint rule in (phi, cos theta).
        let (nphi, ncos) = (1024, 1024);
        let mut integral = 0.0f64;
        for j in 0..ncos {
            let c = 1.0 - 2.0 * (j as f64 + 0.5) / ncos as f64;
            let st = (1.0 - c * c).sqrt();
            for i in 0..nphi {
                let phi = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * (i as f64 + 0.5) / nphi as f64;
                let d = Vec3::new((st * phi.cos()) as f32, c as f32, (st * phi.sin()) as f32);
                integral += s.pdf(d) as f64;
            }
        }
        integral *= 4.0 * std::f64::consts::PI / (nphi * ncos) as f64;
        // The sun case: a 1e9 tent 0.7 degrees wide against the quadrature's 0.35-degree
        // cells; its exact integral comes from the rectangle probabilities instead.
        let exact = s.probability_uv_rect(0.0, 1.0, 0.0, 1.0);
        assert!((exact - 1.0).abs() < 1e-9, "{name}: exact total {exact}");
        if !name.starts_with("sun") {
            assert!((integral - 1.0).abs() < 2e-3, "{name}: pdf integrates to {integral}");
        }
    }
}

#[test]
fn invert_undoes_sample() {
    let s = build(&support::noise(300, 150, 4, 3.0));
    let mut rng = rng_for(5, 0);
    for _ in 0..5_000 {
        let u = next_2d(&mut rng);
        let d = s.sample_invertible(u).direction;
        let back = s.invert(d).expect("a drawn direction has density");
        assert!((back[0] - u[0]).abs() < 2e-4 && (back[1] - u[1]).abs() < 2e-4, "u {u:?} -> {back:?}");
    }
}

#[test]
fn density_is_positive_wherever_the_bilinear_lookup_is() {
    // One hot texel on black: the lookup reaches half a texel around its centre on every side
    // (and wraps at the seam); the density must cover exactly that.
    let img = support::hot_texel(16, 8, 0, 3, 0.0, 10.0);
    let s = build(&img);
    let texel = |u: f64, v: f64| equirect::uv_to_dir_f64(u, v).as_vec3();
    // Inside the texel, toward each neighbour, and across the seam at u = 1 - epsilon.
    for (u, v) in [(0.5 / 16.0, 3.5 / 8.0), (0.9 / 16.0, 3.9 / 8.0), (0.1 / 16.0, 3.1 / 8.0), (15.9 / 16.0, 3.5 / 8.0)]
    {
        assert!(s.pdf(texel(u, v)) > 0.0, "({u}, {v}) is lit by the lookup");
    }
    // Beyond one texel centre away: nothing.
    for (u, v) in [(2.0 / 16.0, 3.5 / 8.0), (0.5 / 16.0, 5.0 / 8.0), (14.0 / 16.0, 3.5 / 8.0)] {
        assert_eq!(s.pdf(texel(u, v)), 0.0, "({u}, {v}) is dark in the lookup");
    }
}

/// 8x4 noise with a NaN, an Inf and a negative texel.
fn nan_inf_negative_map() -> HdrImage {
    let mut nan = support::noise(8, 4, 1, 1.0);
    nan.set(1, 1, [f32::NAN, 1.0, 1.0]);
    nan.set(2, 2, [f32::INFINITY, 0.0, 0.0]);
    nan.set(3, 3, [-5.0, -1.0, -0.01]);
    nan
}

#[test]
fn stiff_maps_give_finite_samples_and_densities() {
    let nan = nan_inf_negative_map();
    let black = support::constant(8, 4, 0.0);
    assert!(
        BilinearEnv::build(&luminance(&black), None, 8, 4, (Strategy::Env, Strategy::Env), None, 0).is_none(),
        "a black map has nothing to sample"
    );
    // Luminance of a NaN/Inf texel is non-finite: the builder counts it as 0.
    for (name, img) in [
        ("nan/inf/negative", nan),
        ("sun 1e9 in 1x1", support::constant(1, 1, 1e9)),
        ("3x2", support::noise(3, 2, 8, 1.0)),
        ("pole sun", support::hot_texel(64, 32, 10, 0, 1e-3, 1e9)),
        ("seam sun", support::hot_texel(64, 32, 63, 16, 1e-3, 1e9)),
    ] {
        let s = build(&img);
        let mut rng = rng_for(8, 1);
        for k in 0..20_000 {
            let u = next_2d(&mut rng);
            let smp = if k % 2 == 0 { s.sample(u) } else { s.sample_invertible(u) };
            assert!(smp.direction.is_finite() && smp.pdf.is_finite() && smp.pdf > 0.0, "{name}: {smp:?}");
        }
        for d in [Vec3::Y, -Vec3::Y, Vec3::X, -Vec3::X, Vec3::new(-1.0, 1e-7, -1e-7).normalize()] {
            assert!(s.pdf(d).is_finite() && s.pdf(d) >= 0.0, "{name}: pdf at {d}");
        }
    }
}

/// Direct lighting of a diffuse plane (normal +Y) by the env alone, estimated with the
/// tracer's light sampler: the exact bilinear sampler against the piecewise-constant sampler of
/// the bilinear reconstruction's texel averages (the light sampler before it). Both unbiased;
/// the bilinear one draws a small sun's tent with its own shape.
#[test]
fn bilinear_sampling_lowers_the_variance_of_direct_lighting() {
    use envscope::sampling::{Backend, EnvSampler};
    use envscope::trace::env::{bilinear_support_weights, EnvLight};
    use envscope::trace::EnvFilter;
    // A 3-texel-wide sun 1e4 brighter than the sky, 40 degrees up, on a 256 x 128 map.
    let mut img = support::gradient(256, 128);
    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2)] {
        img.set(90 + dx, 27 + dy, [1e4, 9e3, 7e3]);
    }
    let light = EnvLight::new(&img, 1.0, 0.0, EnvFilter::Bilinear, Some(Strategy::Env));
    let lookup = EnvLight::new(&img, 1.0, 0.0, EnvFilter::Bilinear, None);
    let texels = EnvSampler::build(
        &bilinear_support_weights(&img),
        envscope::mapping::Layout::Equirect,
        Strategy::Env,
        Backend::Cdf,
    );
    let n = 400_000;
    let stats = |xs: &[f64]| {
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (xs.len() - 1) as f64;
        (mean, var)
    };
    let mut rng = rng_for(21, 0);
    let bilinear: Vec<f64> = (0..n)
        .map(|_| match light.sample(next_2d(&mut rng)) {
            Some(s) => (envscope::luminance(s.radiance.to_array()) * s.dir.y.max(0.0) / s.pdf) as f64,
            None => 0.0,
        })
        .collect();
    let mut rng = rng_for(22, 0);
    let piecewise: Vec<f64> = (0..n)
        .map(|_| {
            let s = texels.sample(next_2d(&mut rng));
            if s.pdf.is_nan() || s.pdf <= 0.0 {
                return 0.0;
            }
            let l = lookup.eval(s.direction);
            (envscope::luminance(l.to_array()) * s.direction.y.max(0.0) / s.pdf) as f64
        })
        .collect();
    let ((m_b, v_b), (m_p, v_p)) = (stats(&bilinear), stats(&piecewise));
    let z = (m_b - m_p) / ((v_b + v_p) / n as f64).sqrt();
    eprintln!("irradiance {m_b:.4} vs {m_p:.4} (z {z:.2}); variance ratio piecewise / bilinear {:.2}", v_p / v_b);
    assert!(z.abs() < 4.0, "both unbiased: means {m_b} vs {m_p}, z {z:.2}");
    assert!(v_p > 1.5 * v_b, "bilinear sampling variance {v_b:.4e} vs piecewise {v_p:.4e}");
}

/// The GPU's f32 bilinear table (and its Rust twin of the WGSL sampler): chi-square against its
/// own pdf, and the pdf equal to the CPU sampler's density of the same weights.
#[cfg(feature = "gpu")]
#[test]
fn gpu_bilinear_table_samples_its_pdf_and_matches_the_cpu_density() {
    use envscope::gpu::light::{bilinear_light_pdf, bilinear_light_sample, GpuLightTable};
    for (name, img) in [
        ("noise 48x24", support::noise(48, 24, 13, 3.0)),
        ("sun 1e4 in 64x32", support::hot_texel(64, 32, 40, 9, 1.0, 1e4)),
        ("3x2", support::noise(3, 2, 6, 2.0)),
    ] {
        let lum = HdrImage::from_fn(img.width(), img.height(), |x, y| {
            let l = envscope::luminance(img.get(x, y));
            [l, l, l]
        });
        let table = GpuLightTable::build_bilinear(&lum, Strategy::Env);
        let cpu = build(&img);
        let mut rng = rng_for(31, 0);
        let mut dirs = Vec::new();
        for _ in 0..300_000 {
            let u: [f32; 6] = std::array::from_fn(|_| rand::Rng::random::<f32>(&mut rng));
            let (d, pdf) = bilinear_light_sample(&table, u);
            assert!(pdf > 0.0 && pdf.is_finite() && d.is_finite(), "{name}: {d} {pdf}");
            let p_cpu = cpu.pdf(d);
            assert!(support::rel_err(pdf as f64, p_cpu as f64) < 2e-3, "{name}: GPU pdf {pdf} vs CPU {p_cpu} at {d}");
            dirs.push(d);
        }
        let grid = chi2::Grid { cos_theta_bins: 24, phi_bins: 48 };
        let observed = chi2::histogram(&grid, &dirs);
        let expected = chi2::expected_numeric(&grid, (12, 12), |d| bilinear_light_pdf(&table, d) as f64);
        let r = chi2::test(&observed, &expected, 0.01, 3);
        assert!(r.pass, "{name}: chi-square p {:.3e} ({r:?})", r.p_value);
    }
}

/// The light's staged draws (`sample_many`: every draw's row, then its cell and direction, then
/// its texels, each stage prefetching the next one's reads) equal one `sample` at a time bit
/// for bit, on the stiff suite, rotated, under both light samplers; and the split lookup
/// (`prepare_lookup` then `lookup_prepared`) equals `eval_with_pdf`.
#[test]
fn staged_light_draws_and_split_lookups_equal_the_one_at_a_time_ones() {
    use envscope::trace::env::{EnvLight, LightSample};
    use envscope::trace::EnvFilter;
    let nan = nan_inf_negative_map();
    let maps = [
        ("noise 512x256", support::noise(512, 256, 3, 4.0)),
        ("nan/inf/negative", nan),
        ("sun 1e9 in 1x1", support::constant(1, 1, 1e9)),
        ("3x2", support::noise(3, 2, 8, 1.0)),
        ("pole sun", support::hot_texel(64, 32, 10, 0, 1e-3, 1e9)),
        ("seam sun", support::hot_texel(64, 32, 63, 16, 1e-3, 1e9)),
        ("black", support::constant(8, 4, 0.0)),
    ];
    let bits = |s: &Option<LightSample>| {
        s.map(|s| (s.dir.to_array().map(f32::to_bits), s.pdf.to_bits(), s.radiance.to_array().map(f32::to_bits)))
    };
    for (name, img) in &maps {
        for (filter, rotation) in [(EnvFilter::Bilinear, 0.0), (EnvFilter::Bilinear, 37.0), (EnvFilter::Nearest, 37.0)]
        {
            let light = EnvLight::new(img, 1.5, rotation, filter, Some(Strategy::Env));
            let mut rng = rng_for(31, 2);
            let mut us: Vec<[f64; 2]> = (0..20_000).map(|_| next_2d(&mut rng)).collect();
            us.extend([[0.0, 0.0], [1.0 - 1e-16, 1.0 - 1e-16], [0.5, 0.0], [0.0, 0.5]]);
            let many = light.sample_many(&us);
            assert_eq!(many.len(), us.len());
            for (u, drawn) in us.iter().zip(&many) {
                assert_eq!(bits(drawn), bits(&light.sample(*u)), "{name} / {filter} / {rotation}: u {u:?}");
            }
            if *name != "black" && filter == EnvFilter::Bilinear {
                assert!(many.iter().filter(|s| s.is_some()).count() > 19_000, "{name}: draws land");
            }
            for k in 0..5000 {
                let d = if k < 4996 {
                    envscope::sampling::warp::sample_uniform_sphere(next_2d(&mut rng).map(|x| x as f32))
                } else {
                    [Vec3::Y, -Vec3::Y, Vec3::new(-1.0, 1e-7, -1e-7).normalize(), Vec3::X][k - 4996]
                };
                let whole = light.eval_with_pdf(d);
                if let Some(p) = light.prepare_lookup(d) {
                    let split = light.lookup_prepared(&p);
                    assert_eq!(
                        (whole.0.to_array().map(f32::to_bits), whole.1.to_bits()),
                        (split.0.to_array().map(f32::to_bits), split.1.to_bits()),
                        "{name} / {filter}: lookup at {d}"
                    );
                } else {
                    // Only the bilinear sampler prepares (a constant map has no sampler at all).
                    assert!(
                        filter == EnvFilter::Nearest || *name == "black" || *name == "sun 1e9 in 1x1",
                        "{name} / {filter}: the bilinear light prepares"
                    );
                }
            }
        }
    }
}
