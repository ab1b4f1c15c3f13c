//! Sampler consistency: pdf(sample) == sample.pdf, invert(sample(u)) == u, the pdf integrates
//! to 1, CDF and alias backends give the same distribution, distributions in isolation.

mod support;

use envscope::mapping::Layout;
use envscope::sampling::alias::AliasTable;
use envscope::sampling::distribution::{Distribution1D, Distribution2D};
use envscope::sampling::{self, Backend, EnvSampler, Strategy};
use envscope::HdrImage;

fn layouts_with_maps() -> Vec<(Layout, HdrImage)> {
    let src = support::gradient(64, 32);
    let mut v = vec![(Layout::Equirect, src.clone()), (Layout::Equirect, support::noise(37, 23, 3, 5.0))];
    for layout in [Layout::EqualArea, Layout::Octahedral, Layout::CubeCross] {
        let (w, h) = layout.dims_for_size(if layout.is_cube() { 8 } else { 16 });
        v.push((layout, envscope::mapping::resample::resample(&src, Layout::Equirect, layout, w, h, None).unwrap()));
    }
    v
}

#[test]
fn pdf_of_sample_matches_sample_pdf() {
    for (layout, img) in layouts_with_maps() {
        for strategy in Strategy::ALL {
            for backend in [Backend::Cdf, Backend::Alias] {
                let s = EnvSampler::build(&img, layout, strategy, backend);
                for smp in sampling::draw(&s, 20_000, 1) {
                    assert!(smp.direction.is_finite() && (smp.direction.length() - 1.0).abs() < 1e-4);
                    assert!(smp.pdf.is_finite() && smp.pdf >= 0.0);
                    if smp.pdf == 0.0 {
                        continue;
                    }
                    let p = s.pdf(smp.direction);
                    assert!(
                        (p - smp.pdf).abs() <= 1e-4 * smp.pdf,
                        "{layout} {strategy} {backend:?}: pdf {p} vs sample {}",
                        smp.pdf
                    );
                }
            }
        }
    }
}

#[test]
fn invert_returns_u() {
    for (layout, img) in layouts_with_maps() {
        for strategy in Strategy::ALL {
            let s = EnvSampler::build(&img, layout, strategy, Backend::Cdf);
            let mut rng = sampling::rng_for(3, 0);
            for _ in 0..20_000 {
                let u = sampling::next_2d(&mut rng);
                let smp = s.sample(u);
                if smp.pdf == 0.0 {
                    continue;
                }
                let back = s.invert(smp.direction).expect("CDF samplers invert");
                let err = (back[0] - u[0]).abs().max((back[1] - u[1]).abs());
                assert!(err < 2e-4, "{layout} {strategy}: u {u:?} -> {back:?}");
            }
        }
    }
}

/// Integral of the pdf over the sphere, on a grid 8x finer than the map with exact sub-texel
/// solid angles from the mapping module.
fn pdf_integral(s: &EnvSampler, layout: Layout, w: usize, h: usize) -> f64 {
    let k = 8;
    let (fw, fh) = (w * k, h * k);
    let mut total = 0.0;
    for y in 0..fh {
        for x in 0..fw {
            let omega = layout.texel_solid_angle(fw, fh, x, y);
            if omega == 0.0 {
                continue;
            }
            let d = layout.texel_dir(fw, fh, x, y).unwrap();
            total += s.pdf(d) as f64 * omega;
        }
    }
    total
}

#[test]
fn pdf_integrates_to_one() {
    for (layout, img) in layouts_with_maps() {
        for strategy in Strategy::ALL {
            let s = EnvSampler::build(&img, layout, strategy, Backend::Cdf);
            let total = pdf_integral(&s, layout, img.width(), img.height());
            assert!((total - 1.0).abs() < 1e-3, "{layout} {strategy}: integral {total}");
        }
    }
}

#[test]
fn cdf_and_alias_backends_agree_on_the_distribution() {
    for (layout, img) in layouts_with_maps() {
        for strategy in [Strategy::Env, Strategy::EnvClassic, Strategy::EnvCompensated] {
            let a = EnvSampler::build(&img, layout, strategy, Backend::Cdf);
            let b = EnvSampler::build(&img, layout, strategy, Backend::Alias);
            assert!(support::rel_err(a.report().total_weight, b.report().total_weight) < 1e-6);
            for smp in sampling::draw(&a, 5000, 9) {
                let (pa, pb) = (a.pdf(smp.direction), b.pdf(smp.direction));
                assert!((pa - pb).abs() <= 1e-5 * pa.max(1e-20), "{layout} {strategy}: {pa} vs {pb}");
            }
        }
    }
    // Same histogram: alias draws pass the chi-square test against the CDF sampler's cells.
    let img = support::gradient(48, 24);
    let cdf = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
    let alias = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Alias);
    let grid = sampling::chi2::Grid::default();
    let dirs: Vec<_> = sampling::draw(&alias, 500_000, 4).iter().map(|s| s.direction).collect();
    let r = sampling::chi2::test(&sampling::chi2::histogram(&grid, &dirs), &cdf.expected_cells(&grid, 8), 0.01, 1);
    assert!(r.pass, "{r:?}");
}

#[test]
fn distribution_1d_basics() {
    let d = Distribution1D::new(&[1.0, 0.0, 3.0, f32::NAN, -2.0, 4.0]);
    let total: f32 = (0..d.len()).map(|i| d.pmf(i)).sum();
    assert!((total - 1.0).abs() < 1e-6);
    assert_eq!(d.pmf(1), 0.0);
    assert_eq!(d.pmf(3), 0.0, "NaN weight counts as 0");
    assert_eq!(d.pmf(4), 0.0, "negative weight counts as 0");
    for i in 0..1000 {
        let u = (i as f64 + 0.5) / 1000.0;
        let s = d.sample_discrete(u);
        assert!(d.pmf(s.index) > 0.0, "never a zero-weight bin");
        let (x, pdf, _) = d.sample_continuous(u);
        assert!((pdf - d.pdf(x)).abs() < 1e-6);
        assert!((d.invert(x) - u).abs() < 1e-9);
    }
    let zero = Distribution1D::new(&[0.0; 4]);
    assert!(zero.is_degenerate());
    assert_eq!(zero.pmf(2), 0.25);
}

#[test]
fn distribution_2d_matches_weights() {
    let w: Vec<f32> = (0..12).map(|i| (i % 5) as f32).collect();
    let d = Distribution2D::new(&w, 4, 3);
    let sum: f32 = w.iter().sum();
    for y in 0..3 {
        for x in 0..4 {
            assert!((d.pmf(x, y) - w[y * 4 + x] / sum).abs() < 1e-7);
        }
    }
    let mut counts = [0u32; 12];
    let mut rng = sampling::rng_for(1, 0);
    let n = 200_000;
    for _ in 0..n {
        let t = d.sample_texel(sampling::next_2d(&mut rng));
        counts[t.y * 4 + t.x] += 1;
    }
    for i in 0..12 {
        let p = w[i] as f64 / sum as f64;
        let sigma = (n as f64 * p * (1.0 - p)).sqrt();
        assert!((counts[i] as f64 - n as f64 * p).abs() <= 5.0 * sigma + 1e-9, "bin {i}");
    }
}

#[test]
fn alias_table_frequencies() {
    let weights = [0.5f32, 3.0, 0.0, 1e-3, 7.0, 2.5];
    let t = AliasTable::new(&weights);
    let sum: f32 = weights.iter().sum();
    let mut counts = [0u32; 6];
    let mut rng = sampling::rng_for(2, 0);
    let n = 1_000_000;
    for _ in 0..n {
        let (i, r) = t.sample(sampling::next_2d(&mut rng)[0]);
        assert!((0.0..1.0).contains(&r));
        counts[i] += 1;
    }
    assert_eq!(counts[2], 0, "zero weight never drawn");
    for i in 0..6 {
        let p = (weights[i] / sum) as f64;
        assert!((t.pmf(i) as f64 - p).abs() < 1e-7);
        let sigma = (n as f64 * p * (1.0 - p)).sqrt();
        assert!(
            (counts[i] as f64 - n as f64 * p).abs() <= 5.0 * sigma + 1e-9,
            "bin {i}: {} vs {}",
            counts[i],
            n as f64 * p
        );
    }
}

#[test]
fn power_estimators_are_unbiased_on_smooth_maps() {
    for (layout, img) in layouts_with_maps() {
        let exact = envscope::stats::Statistics::of(&img, layout).total_power;
        let lookup = sampling::LuminanceLookup::new(&img, layout);
        for strategy in Strategy::ALL {
            let s = EnvSampler::build(&img, layout, strategy, Backend::Cdf);
            let e = sampling::estimate_power(&s, &lookup, 200_000, 17, Some(exact));
            assert!(e.mean.is_finite() && e.std_error.is_finite());
            assert!(
                (e.mean - exact).abs() <= 5.0 * e.std_error + 1e-6 * exact,
                "{layout} {strategy}: {} +- {} vs {exact}",
                e.mean,
                e.std_error
            );
        }
    }
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let img = support::noise(64, 32, 8, 3.0);
    let s = EnvSampler::build(&img, Layout::Equirect, Strategy::Env, Backend::Cdf);
    let one =
        rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| sampling::draw(&s, 100_000, 5));
    let many =
        rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap().install(|| sampling::draw(&s, 100_000, 5));
    assert_eq!(one, many);
}

#[test]
fn guided_search_matches_brute_force() {
    // Weights with zero runs, a spike and tiny values: every draw must be the bin that a
    // linear scan of the CDF finds.
    let mut weights = vec![0.0f32; 257];
    for (i, w) in weights.iter_mut().enumerate() {
        *w = match i % 7 {
            0 | 1 => 0.0,
            2 => 1e-9,
            _ => (i % 5) as f32,
        };
    }
    weights[100] = 1e9;
    let d = Distribution1D::new(&weights);
    let cdf = d.cdf();
    let mut rng = sampling::rng_for(8, 0);
    for k in 0..200_000 {
        let u = if k < 1000 { k as f64 / 1000.0 } else { sampling::next_2d(&mut rng)[0] };
        let s = d.sample_discrete(u);
        let brute = (0..weights.len()).filter(|&i| cdf[i] <= u).max().unwrap();
        assert_eq!(s.index, brute, "u = {u}");
        assert!(weights[s.index] > 0.0);
    }
}
