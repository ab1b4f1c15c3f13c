//! The CPU reference tracer: white furnace, unbiasedness per strategy against a long render
//! and against an exact integral under a one-texel sun, MIS weights, stiff maps, thread-count
//! independence, the alpha-0 mirror, and the split-sum mode against its analytic cases.

mod support;

use envscope::bake::plan::{Material as PlanMaterial, SceneNeeds};
use envscope::bake::run::{bake, export, BakeOptions};
use envscope::image::HdrImage;
use envscope::mapping::Layout;
use envscope::progress::Silent;
use envscope::scene::Scene;
use envscope::trace::geometry::Ray;
use envscope::trace::material::power_heuristic;
use envscope::trace::sampler::PathSampler;
use envscope::trace::split_sum::SplitSum;
use envscope::trace::{EnvFilter, LightStrategy, SamplerKind, TraceOptions, Tracer};
use glam::Vec3;

const ALL: [LightStrategy; 6] = LightStrategy::ALL;

fn opts(strategy: LightStrategy) -> TraceOptions {
    TraceOptions { strategy, ..Default::default() }
}

fn render(s: &Scene, env: &HdrImage, o: TraceOptions, spp: u32, seed: u64) -> envscope::trace::Render {
    Tracer::new(s, env, o).render(spp, seed, &Silent::default()).unwrap()
}

/// Mean and standard error of the mean.
fn mean_se(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

fn pixel_values(img: &HdrImage) -> Vec<f64> {
    img.pixels().iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).collect()
}

#[test]
fn white_furnace_is_exact_with_bsdf_sampling() {
    let s = support::small(support::scene("furnace"), 24, 24);
    let env = support::constant(8, 4, 0.5);
    let r = render(&s, &env, opts(LightStrategy::Bsdf), 3, 7);
    for p in r.image.pixels() {
        for c in p {
            assert!((c - 0.5).abs() <= 2e-6, "furnace pixel {c} != 0.5");
        }
    }
}

#[test]
fn white_furnace_holds_for_every_light_sampling_strategy() {
    let s = support::small(support::scene("furnace"), 32, 32);
    let env = support::constant(16, 8, 0.5);
    for strategy in ALL {
        let tracer = Tracer::new(&s, &env, opts(strategy));
        // A constant map needs no table: the sampler is uniform and the plan says so.
        if strategy != LightStrategy::Bsdf {
            let note = tracer.notes().iter().find(|n| n.component == "light sampler").unwrap();
            assert!(
                note.reason.contains("no tables built") || strategy == LightStrategy::Uniform,
                "{strategy}: {}",
                note.reason
            );
        }
        for sampler in SamplerKind::ALL {
            let tracer = Tracer::new(&s, &env, TraceOptions { sampler, ..opts(strategy) });
            let r = tracer.render(4, 11, &Silent::default()).unwrap();
            let values = pixel_values(&r.image);
            let (m, se) = mean_se(&values);
            assert!(values.iter().all(|v| v.is_finite() && *v >= 0.0));
            assert!((m - 0.5).abs() <= 5.0 * se + 1e-6, "{strategy} {sampler}: furnace mean {m} vs 0.5 (se {se})");
        }
    }
}

#[test]
fn every_strategy_is_unbiased_against_a_long_render_under_a_sun() {
    let mut s = support::small(support::scene("balls"), 32, 24);
    s.max_depth = 3;
    // The middle ball becomes a coloured mirror (delta paths through MIS); the alpha-0.05
    // lobe it replaces makes light-only sampling heavy-tailed enough that 4-spp means are far
    // from normal, which this test's z-scores assume.
    s.spheres[1].material =
        envscope::scene::MaterialDesc::Conductor { alpha: Some(0.0), roughness: None, f0: [0.9, 0.8, 0.6] };
    let env = support::sun_map();
    // Reference: 32 independent 32-spp MIS renders (1024 spp; 32 renders so that its variance
    // estimate has enough degrees of freedom).
    let reference: Vec<HdrImage> =
        (0..32).map(|k| render(&s, &env, opts(LightStrategy::Mis), 32, 1000 + k).image).collect();
    let runs = ALL.map(|st| (st, SamplerKind::Independent)).into_iter().chain(
        [LightStrategy::Bsdf, LightStrategy::Env, LightStrategy::Mis, LightStrategy::Ris]
            .map(|st| (st, SamplerKind::Sobol)),
    );
    for (strategy, sampler) in runs {
        let tracer = Tracer::new(&s, &env, TraceOptions { strategy, sampler, ..Default::default() });
        // Uniform light sampling meets the sun rarely (heavy tails): twice the renders.
        let count = if strategy == LightStrategy::Uniform { 512 } else { 256 };
        let renders: Vec<HdrImage> =
            (0..count).map(|k| tracer.render(4, 5000 + k, &Silent::default()).unwrap().image).collect();
        assert_regions_agree(&renders, &reference, &format!("{strategy} {sampler}"));
    }
}

/// The region means of `renders` agree with `reference`'s within their standard errors:
/// over 48 regions the Sidak-corrected two-sided 1e-3 bound is |z| < 4.4, and the sum of z^2
/// is chi-square-like with 48 dof (the 1e-4 quantile is about 95).
fn assert_regions_agree(renders: &[HdrImage], reference: &[HdrImage], what: &str) {
    let (ref_mean, ref_var) = support::region_stats(reference);
    let (mean, var) = support::region_stats(renders);
    let mut worst = 0.0f64;
    let mut sum_z2 = 0.0;
    for r in 0..mean.len() {
        let se = (var[r] / renders.len() as f64 + ref_var[r] / reference.len() as f64).sqrt();
        let z = (mean[r] - ref_mean[r]) / se.max(1e-12);
        worst = worst.max(z.abs());
        sum_z2 += z * z;
    }
    assert!(worst < 4.6, "{what}: worst region z = {worst:.2}");
    assert!(sum_z2 < 110.0, "{what}: sum of z^2 = {sum_z2:.1} over {} regions", mean.len());
}

/// `E(n) = integral L(w) max(0, n.w) dw` of a piecewise-constant equirect map, by 16x16
/// equal-solid-angle sub-samples per texel (f64).
fn exact_irradiance(img: &HdrImage, n: Vec3) -> [f64; 3] {
    let (w, h) = (img.width(), img.height());
    let mut e = [0.0f64; 3];
    let sub = 16;
    let dphi = std::f64::consts::TAU / w as f64;
    for y in 0..h {
        let c0 = (std::f64::consts::PI * y as f64 / h as f64).cos();
        let c1 = (std::f64::consts::PI * (y + 1) as f64 / h as f64).cos();
        for x in 0..w {
            let mut lobe = 0.0;
            for j in 0..sub {
                let cos_t = c0 + (c1 - c0) * (j as f64 + 0.5) / sub as f64;
                let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
                for i in 0..sub {
                    let phi = (x as f64 + (i as f64 + 0.5) / sub as f64) * dphi - std::f64::consts::PI;
                    let d = [sin_t * phi.cos(), cos_t, sin_t * phi.sin()];
                    lobe += (n.x as f64 * d[0] + n.y as f64 * d[1] + n.z as f64 * d[2]).max(0.0);
                }
            }
            let omega = dphi * (c0 - c1);
            let p = img.get(x, y);
            for k in 0..3 {
                e[k] += p[k] as f64 * lobe / (sub * sub) as f64 * omega;
            }
        }
    }
    e
}

#[test]
fn one_texel_sun_a_million_times_the_sky_stays_unbiased() {
    // A lone diffuse ball, one bounce; the camera ray hits the ball's centre head-on, so the
    // expected radiance is albedo / pi x E(+Z) of the nearest-filtered map exactly.
    let mut s = support::scene("furnace");
    s.max_depth = 2;
    let mut env = support::gradient(64, 32);
    env.set(44, 11, [2e6, 2e6, 2e6]);
    let expected = exact_irradiance(&env, Vec3::Z).map(|e| e / std::f64::consts::PI);
    let ray = Ray { origin: Vec3::new(0.0, 0.0, 3.0), dir: -Vec3::Z };
    let strategies = [LightStrategy::Env, LightStrategy::Mis, LightStrategy::MisCompensated, LightStrategy::Uniform];
    for (strategy, sampler) in strategies.into_iter().flat_map(|st| SamplerKind::ALL.map(|sa| (st, sa))) {
        let tracer = Tracer::new(
            &s,
            &env,
            TraceOptions { strategy, sampler, env_filter: EnvFilter::Nearest, ..Default::default() },
        );
        // 200 000 samples of one "pixel": under Sobol' past the 2^16 points of one sequence.
        let n = 200_000;
        let mut samples = PathSampler::new(sampler, 3, 0);
        let xs: Vec<f64> = (0..n)
            .map(|i| {
                samples.start_sample(i);
                tracer.radiance(ray, &mut samples).x as f64
            })
            .collect();
        // The standard error of independent draws (an overestimate for a stratified sequence).
        let (m, se) = mean_se(&xs);
        assert!(
            (m - expected[0]).abs() <= 5.0 * se + 1e-4 * expected[0],
            "{strategy} {sampler}: {m} vs exact {} (se {se})",
            expected[0]
        );
    }
}

#[test]
fn mis_weights_sum_to_one() {
    let pdfs = [0.0f32, 1e-30, 1e-6, 0.3, 1.0, 7.5, 1e4, 1e9, 3e19];
    for &a in &pdfs {
        for &b in &pdfs {
            let (wa, wb) = (power_heuristic(a, b), power_heuristic(b, a));
            assert!(wa.is_finite() && wb.is_finite() && (0.0..=1.0).contains(&wa));
            if a > 0.0 || b > 0.0 {
                assert!((wa + wb - 1.0).abs() < 1e-6, "w({a}, {b}) + w({b}, {a}) = {}", wa + wb);
            }
        }
    }
    // And with the densities the tracer pairs: a BSDF and the light sampler at real directions.
    let s = support::scene("balls");
    let env = support::sun_map();
    let tracer = Tracer::new(&s, &env, opts(LightStrategy::Mis));
    let bsdf = tracer.bsdfs()[1];
    let mut rng = envscope::sampling::rng_for(9, 0);
    let wo = Vec3::new(0.3, 0.2, 0.932).normalize();
    for _ in 0..1000 {
        use rand::Rng;
        let Some(bs) = bsdf.sample(wo, [rng.random(), rng.random()]) else { continue };
        let p_light = tracer.light().pdf(bs.wi);
        let sum = power_heuristic(bs.pdf, p_light) + power_heuristic(p_light, bsdf.pdf(wo, bs.wi));
        assert!((sum - 1.0).abs() < 1e-3, "sum {sum}: pdf {} vs re-evaluated {}", bs.pdf, bsdf.pdf(wo, bs.wi));
    }
}

#[test]
fn stiff_maps_give_finite_images() {
    let s = support::small(support::scene("balls"), 16, 12);
    let mut nan_map = support::gradient(32, 16);
    nan_map.set(3, 3, [f32::NAN, 1.0, 1.0]);
    nan_map.set(4, 3, [f32::INFINITY, 0.0, 0.0]);
    nan_map.set(5, 3, [-0.01, -2.0, 0.5]);
    let maps = [
        ("sun 1e9", support::hot_texel(256, 128, 100, 30, 0.1, 1e9)),
        ("black", support::constant(32, 16, 0.0)),
        ("nan/inf/negative", nan_map),
        ("1x1", support::constant(1, 1, 0.7)),
        ("3x2", support::noise(3, 2, 4, 2.0)),
        ("sun at the pole", support::hot_texel(64, 32, 0, 0, 0.0, 1e6)),
    ];
    for (name, env) in &maps {
        for strategy in ALL {
            let r = render(&s, env, opts(strategy), 2, 5);
            assert_eq!(r.non_finite_samples, 0, "{name} / {strategy}");
            assert!(
                r.image.pixels().iter().flatten().all(|c| c.is_finite() && *c >= 0.0),
                "{name} / {strategy}: non-finite or negative pixel"
            );
            if *name == "black" {
                assert!(r.image.pixels().iter().flatten().all(|&c| c == 0.0), "black map renders black");
            }
        }
    }
}

#[test]
fn renders_do_not_depend_on_the_thread_count() {
    let s = support::small(support::scene("balls"), 24, 18);
    let env = support::sun_map();
    let tracer = Tracer::new(&s, &env, opts(LightStrategy::Mis));
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| tracer.render(3, 42, &Silent::default()).unwrap());
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| tracer.render(3, 42, &Silent::default()).unwrap());
    assert!(one.image.pixels() == three.image.pixels(), "1 and 3 threads differ");
    let other_seed = tracer.render(3, 43, &Silent::default()).unwrap();
    assert!(one.image.pixels() != other_seed.image.pixels(), "the seed must matter");
    let sobol = Tracer::new(&s, &env, TraceOptions { sampler: SamplerKind::Sobol, ..opts(LightStrategy::Ris) });
    let [one, three] = [1, 3].map(|n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| sobol.render(6, 42, &Silent::default()).unwrap())
    });
    assert!(one.image.pixels() == three.image.pixels(), "sobol: 1 and 3 threads differ");
}

/// The Sobol' sampler exists to lower variance at the same spp: on a diffuse ball under a
/// sun (direct light and one bounce), every strategy's per-pixel variance over 24 seeds at
/// 16 spp must fall by at least the stated factor against the independent sampler, and the
/// means must agree within their standard errors.
#[test]
fn the_sobol_sampler_lowers_variance_at_equal_spp() {
    let mut s = support::small(support::scene("furnace"), 24, 24);
    s.max_depth = 2;
    let env = support::sun_map();
    for (strategy, min_ratio) in [(LightStrategy::Mis, 1.5), (LightStrategy::Ris, 1.2), (LightStrategy::Bsdf, 1.1)] {
        let stats = SamplerKind::ALL.map(|sampler| {
            let tracer = Tracer::new(&s, &env, TraceOptions { strategy, sampler, ..Default::default() });
            let renders: Vec<Vec<f64>> =
                (0..24).map(|k| pixel_values(&tracer.render(16, 900 + k, &Silent::default()).unwrap().image)).collect();
            let px = renders[0].len();
            let mut var_sum = 0.0;
            let mut mean_sum = 0.0;
            for p in 0..px {
                let (m, se) = mean_se(&renders.iter().map(|r| r[p]).collect::<Vec<_>>());
                var_sum += se * se * renders.len() as f64;
                mean_sum += m;
            }
            (var_sum / px as f64, mean_sum / px as f64)
        });
        let ratio = stats[0].0 / stats[1].0.max(1e-300);
        eprintln!("{strategy}: per-pixel variance independent / sobol = {ratio:.2}");
        assert!(ratio >= min_ratio, "{strategy}: variance ratio {ratio:.2} < {min_ratio}");
        let se = ((stats[0].0 + stats[1].0) / (24.0 * 576.0)).sqrt();
        assert!((stats[0].1 - stats[1].1).abs() < 5.0 * se + 1e-6, "{strategy}: means {:?}", stats);
    }
}

fn mirror_scene(alpha: f32, f0: [f32; 3]) -> Scene {
    let json = format!(
        r#"{{"camera": {{"position": [0, 0, 3], "target": [0, 0, 0], "fov": 40}}, "image": {{"width": 24, "height": 24}},
            "max_depth": 4, "spheres": [{{"center": [0, 0, 0], "radius": 1, "material": {{"type": "conductor", "alpha": {alpha}, "f0": [{}, {}, {}]}}}}]}}"#,
        f0[0], f0[1], f0[2]
    );
    Scene::from_json_str(&json).unwrap()
}

#[test]
fn alpha_zero_is_a_perfect_mirror() {
    // Under a constant sky a mirror with F0 = 1 returns the sky exactly.
    let env = support::constant(16, 8, 0.25);
    for strategy in ALL {
        let r = render(&mirror_scene(0.0, [1.0; 3]), &env, opts(strategy), 2, 1);
        assert!(r.image.pixels().iter().flatten().all(|c| (c - 0.25).abs() < 1e-6), "{strategy}");
    }
    // Delta lobes skip light sampling, so every strategy draws the same image.
    let env = support::gradient(64, 32);
    let s = mirror_scene(0.0, [0.9, 0.6, 0.3]);
    let base = render(&s, &env, opts(LightStrategy::Bsdf), 2, 3);
    for strategy in ALL {
        let r = render(&s, &env, opts(strategy), 2, 3);
        assert!(r.image.pixels() == base.image.pixels(), "{strategy} differs from bsdf on a mirror");
    }
    // A barely rough conductor (glossy code path, MIS) converges to the mirror.
    let mirror = render(&s, &env, opts(LightStrategy::Bsdf), 64, 3);
    let glossy = render(&mirror_scene(2e-4, [0.9, 0.6, 0.3]), &env, opts(LightStrategy::Mis), 64, 3);
    let e = envscope::trace::compare::compare(&glossy.image, &mirror.image).unwrap();
    assert!(e.relmse < 2e-3, "alpha 2e-4 vs mirror relMSE {}", e.relmse);
}

#[test]
fn rotation_turns_the_environment() {
    // A one-bounce ball lit by a map rotated by 90 degrees matches the unrotated map seen
    // from a camera turned the other way... checked through the light itself.
    let s = support::scene("furnace");
    let env = support::gradient(64, 32);
    let mut rotated = s.clone();
    rotated.env.rotation_y_deg = 90.0;
    let a = Tracer::new(&s, &env, opts(LightStrategy::Mis));
    let b = Tracer::new(&rotated, &env, opts(LightStrategy::Mis));
    // +X rotates toward -Z for a positive angle: the rotated light seen toward -Z is the
    // original seen toward +X.
    let (la, lb) = (a.light().eval(Vec3::X), b.light().eval(-Vec3::Z));
    assert!((la - lb).abs().max_element() < 1e-5, "{la} vs {lb}");
    // And its sampler's pdf moves with it.
    let (pa, pb) = (a.light().pdf(Vec3::new(0.6, 0.8, 0.0)), b.light().pdf(Vec3::new(0.0, 0.8, -0.6)));
    assert!((pa - pb).abs() <= 1e-4 * pa, "{pa} vs {pb}");
}

fn split_sum_products(env: &HdrImage, scene: &Scene) -> SplitSum {
    let opts = BakeOptions { size: 32, samples: 32, lut_samples: 256, ..Default::default() };
    SplitSum::from_baked(
        &bake(env, Layout::Equirect, Some(&SceneNeeds::from_scene(scene)), &opts, &Silent::default()).unwrap(),
    )
}

#[test]
fn split_sum_passes_the_white_furnace() {
    let s = support::small(support::scene("furnace"), 16, 16);
    // The irradiance cube sums texel centres; at 256x128 that is exact to 1e-4 for a constant.
    let env = support::constant(256, 128, 0.5);
    let tracer = Tracer::new(&s, &env, opts(LightStrategy::Mis));
    let r = tracer.render_split_sum(&split_sum_products(&env, &s), 1, 1, &Silent::default()).unwrap();
    for c in r.image.pixels().iter().flatten() {
        assert!((c - 0.5).abs() < 1e-3, "split-sum furnace {c}");
    }
}

#[test]
fn split_sum_matches_path_tracing_where_it_is_exact() {
    // One glossy ball, F0 = 1, constant sky, one bounce: the split sum is exact up to its LUT,
    // so both images agree on the ball.
    for alpha in [0.04f32, 0.25, 0.64] {
        let mut s = mirror_scene(alpha, [1.0; 3]);
        s.max_depth = 2;
        let env = support::constant(32, 16, 1.0);
        let tracer = Tracer::new(&s, &env, opts(LightStrategy::Bsdf));
        let path = tracer.render(256, 2, &Silent::default()).unwrap();
        let ss = tracer.render_split_sum(&split_sum_products(&env, &s), 4, 2, &Silent::default()).unwrap();
        let (mp, ms) = (path.mean(), ss.mean());
        assert!((mp - ms).abs() < 0.01 * mp, "alpha {alpha}: path {mp} vs split-sum {ms}");
    }
}

#[test]
fn split_sum_reads_an_exported_bake_and_names_what_is_missing() {
    let s = support::small(support::scene("balls"), 24, 18);
    let env = support::gradient(64, 32);
    let opts_bake = BakeOptions { size: 32, samples: 32, lut_samples: 256, float32: true, ..Default::default() };
    let baked =
        bake(&env, Layout::Equirect, Some(&SceneNeeds::from_scene(&s)), &opts_bake, &Silent::default()).unwrap();
    let dir = support::temp_dir();
    let source = envscope::bake::run::BakeSource::of(&env);
    export(&baked, &source, dir.path(), &opts_bake).unwrap();
    let tracer = Tracer::new(&s, &env, opts(LightStrategy::Mis));
    let from_memory = tracer.render_split_sum(&SplitSum::from_baked(&baked), 2, 4, &Silent::default()).unwrap();
    let from_disk = tracer
        .render_split_sum(
            &SplitSum::load_dir(dir.path(), Some(&source.content_hash)).unwrap(),
            2,
            4,
            &Silent::default(),
        )
        .unwrap();
    let e = envscope::trace::compare::compare(&from_disk.image, &from_memory.image).unwrap();
    assert!(e.max_abs_error < 1e-5, "disk vs memory: {e:?}");
    // A diffuse-only bake lacks what the conductors need.
    let diffuse_only = SceneNeeds { materials: vec![PlanMaterial::Diffuse], sky_visible: true };
    let baked = bake(&env, Layout::Equirect, Some(&diffuse_only), &opts_bake, &Silent::default()).unwrap();
    let err = tracer.render_split_sum(&SplitSum::from_baked(&baked), 1, 1, &Silent::default()).unwrap_err().to_string();
    assert!(err.contains("spheres[1]") && (err.contains("LUT") || err.contains("mip")), "{err}");
}

#[test]
fn plan_notes_say_what_was_left_out() {
    let env = support::gradient(32, 16);
    let diffuse_only = support::small(support::scene("furnace"), 8, 8);
    let t = Tracer::new(&diffuse_only, &env, opts(LightStrategy::Mis));
    let vndf = t.notes().iter().find(|n| n.component.contains("visible-normal")).unwrap();
    assert!(!vndf.used && vndf.reason.contains("no glossy"));
    let t = Tracer::new(&diffuse_only, &env, opts(LightStrategy::Bsdf));
    assert!(!t.light().can_sample(), "bsdf builds no light sampler");
    let t = Tracer::new(&mirror_scene(0.0, [1.0; 3]), &env, opts(LightStrategy::Mis));
    assert!(!t.light().can_sample(), "a mirror-only scene needs no light sampler");
    let t = Tracer::new(&diffuse_only, &support::constant(8, 4, 0.0), opts(LightStrategy::Mis));
    assert!(t.notes()[0].reason.contains("black"), "{:?}", t.notes()[0]);
}

/// The split-sum lookup reads cubes seamlessly: at roughness 1 (1 px faces) the prefiltered
/// radiance is continuous across all 12 cube edges, where a per-face clamped read jumps by the
/// difference between the faces (the "spheres look like cubes" facets).
#[test]
fn split_sum_lookups_are_continuous_across_cube_edges() {
    let mut env = support::gradient(64, 32);
    for (i, p) in env.pixels_mut().iter_mut().enumerate() {
        p[2] += (i % 64) as f32 / 16.0;
    }
    // The full chain down to 1 px faces, where a per-face read jumps the most.
    let opts = BakeOptions { size: 32, mips: Some(6), samples: 32, lut_samples: 256, ..Default::default() };
    let baked = bake(&env, Layout::Equirect, None, &opts, &Silent::default()).unwrap();
    let products = SplitSum::from_baked(&baked);
    let roughest = baked.mips.last().unwrap().as_ref().unwrap();
    assert_eq!(roughest.size, 1);
    let (mut worst_seamless, mut worst_clamped) = (0.0f32, 0.0f32);
    let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    for a in axes {
        for b in axes.iter().copied().filter(|b| a.dot(*b) == 0.0) {
            // A point on the edge between the faces of a and b, a third of the way along it,
            // and directions just inside each face.
            let along = a.cross(b);
            let edge = a + b + along * 0.3;
            let (da, db) = ((edge + a * 1e-3).normalize(), (edge + b * 1e-3).normalize());
            let (sa, sb) = (products.specular(da, 1.0), products.specular(db, 1.0));
            let scale = sa.max(sb).max_element();
            worst_seamless = worst_seamless.max((sa - sb).abs().max_element() / scale);
            let clamped = |d: Vec3| {
                Vec3::from(envscope::mapping::resample::sample_bilinear(&roughest.strip, Layout::CubeStrip, d))
            };
            let (ca, cb) = (clamped(da), clamped(db));
            worst_clamped = worst_clamped.max((ca - cb).abs().max_element() / ca.max(cb).max_element());
        }
    }
    assert!(worst_seamless < 0.01, "seamless lookup jumps {worst_seamless} across an edge");
    assert!(worst_clamped > 0.05, "the map should make per-face reads jump (they jump {worst_clamped})");
}

/// The moving camera's draft: white furnace exact (every block of a 0.5 furnace reads 0.5, the
/// split-sum draft too), blocks constant over their pixels (the odd edge ones included),
/// stiff maps finite, and each block's value an unbiased estimate of the block's mean: the
/// mean of 64 drafts of the balls scene under a gradient sky matches a 64-spp render's block
/// means within 4 standard errors.
#[test]
fn the_orbit_draft_is_a_block_preview_of_the_same_estimator() {
    let furnace = support::small(support::scene("furnace"), 17, 11);
    let env = support::constant(256, 128, 0.5);
    // BSDF sampling is exact per path in the furnace (as `white_furnace_is_exact_with_bsdf_sampling`).
    let tracer = Tracer::new(&furnace, &env, opts(LightStrategy::Bsdf));
    for img in
        [tracer.render_draft(2, 3), tracer.render_split_sum_draft(&split_sum_products(&env, &furnace), 2, 3).unwrap()]
    {
        assert_eq!((img.width(), img.height()), (17, 11));
        for c in img.pixels().iter().flatten() {
            assert!((c - 0.5).abs() < 1e-3, "furnace draft {c}");
        }
    }
    let balls = support::small(support::scene("balls"), 33, 25);
    let sky = support::gradient(128, 64);
    let tracer = Tracer::new(&balls, &sky, opts(LightStrategy::Mis));
    let d = tracer.render_draft(2, 9);
    for y in 0..25 {
        for x in 0..33 {
            assert_eq!(d.get(x, y), d.get(x / 2 * 2, y / 2 * 2), "pixel ({x}, {y}) is its block's value");
        }
    }
    let (bw, bh) = (17, 13);
    let block_mean = |img: &HdrImage, bx: usize, by: usize| {
        let mut sum = 0.0;
        let mut n = 0.0;
        for y in (2 * by)..(2 * by + 2).min(25) {
            for x in (2 * bx)..(2 * bx + 2).min(33) {
                let p = img.get(x, y);
                sum += (p[0] + p[1] + p[2]) as f64 / 3.0;
                n += 1.0;
            }
        }
        sum / n
    };
    let drafts: Vec<HdrImage> = (0..64).map(|s| tracer.render_draft(2, 1000 + s)).collect();
    let long = render(&balls, &sky, opts(LightStrategy::Mis), 256, 5).image;
    let mut worst = 0.0f64;
    for by in 0..bh {
        for bx in 0..bw {
            let xs: Vec<f64> = drafts.iter().map(|d| block_mean(d, bx, by)).collect();
            let (m, se) = mean_se(&xs);
            let truth = block_mean(&long, bx, by);
            // The long render's own noise is small beside 64 one-path draws.
            let z = (m - truth).abs() / (se + 1e-3 * truth.abs() + 1e-6);
            worst = worst.max(z);
        }
    }
    assert!(worst < 4.5, "a block's draft mean is {worst:.2} standard errors from the long render");
    // Stiff maps: nothing non-finite.
    for map in [support::hot_texel(64, 32, 10, 5, 1.0, 1e6), support::constant(8, 4, 0.0)] {
        let t = Tracer::new(&balls, &map, opts(LightStrategy::Mis));
        assert!(t.render_draft(2, 1).pixels().iter().flatten().all(|c| c.is_finite()));
    }
}

#[test]
fn a_live_study_reports_every_row_as_it_is_measured_and_ends_with_the_full_report() {
    use envscope::trace::converge::{converge, render_reference_with, ConvergeOptions};
    use std::sync::Mutex;
    let s = support::small(support::scene("balls"), 24, 16);
    let env = envscope::io::load_default().image;
    // The reference's tracer leaves its light (the env sampler's) in the cache the study reads.
    let mut lights = envscope::trace::render::LightCache::default();
    let (reference, info) =
        render_reference_with(&s, &env, opts(LightStrategy::Mis), 16, 7, &Silent::default(), &mut lights).unwrap();
    let options = ConvergeOptions {
        strategies: vec![LightStrategy::Bsdf, LightStrategy::Mis],
        samplers: vec![SamplerKind::Independent],
        max_seconds: 0.02,
        seed: 3,
        trace: TraceOptions::default(),
        max_spp: 64,
    };
    let updates = Mutex::new(Vec::new());
    let record = |r: &envscope::trace::converge::ConvergeReport| {
        updates
            .lock()
            .unwrap()
            .push((r.rows.iter().map(|row| (row.strategy, row.spp)).collect::<Vec<_>>(), r.strategies.len()))
    };
    let report = converge(&s, &env, &reference, info, &options, &Silent::default(), &mut lights, &record).unwrap();
    let updates = updates.into_inner().unwrap();
    let rows: Vec<_> = report.rows.iter().map(|row| (row.strategy, row.spp)).collect();
    // An update per doubling row measured and per run finished (a run's budget-sized render
    // comes with its summary), each adding to the last; every run's rows in an update are the
    // first of its final rows (runs sharing the reference's light sampler, mis here, run
    // first, the report keeps the order asked for); the last is the report itself.
    assert!(updates.len() > report.strategies.len() && updates.len() <= rows.len() + report.strategies.len());
    for pair in updates.windows(2) {
        let grew = pair[1].0.len() > pair[0].0.len() || pair[1].1 > pair[0].1;
        assert!(grew && pair[1].0.len() >= pair[0].0.len() && pair[1].1 >= pair[0].1, "{updates:?}");
    }
    let of =
        |rows: &[(LightStrategy, u32)], s: LightStrategy| rows.iter().filter(|r| r.0 == s).copied().collect::<Vec<_>>();
    for (so_far, _) in &updates {
        for strategy in [LightStrategy::Bsdf, LightStrategy::Mis] {
            let (part, whole) = (of(so_far, strategy), of(&rows, strategy));
            assert_eq!(part[..], whole[..part.len()]);
        }
    }
    assert_eq!(updates.last().unwrap(), &(rows.clone(), 2));
    assert_eq!(
        report.strategies.iter().map(|s| s.strategy).collect::<Vec<_>>(),
        [LightStrategy::Bsdf, LightStrategy::Mis]
    );
    assert_eq!(updates[0].0, [(LightStrategy::Mis, 1)], "mis (the reference's light) runs first");
    // The first update comes with the first row, before any run is finished.
    assert_eq!((updates[0].0.len(), updates[0].1), (1, 0));
    // With nothing in the cache (a reference read from a file) the runs go in the order asked
    // for, and the rows are the same.
    let first_run = Mutex::new(None);
    let note_first = |r: &envscope::trace::converge::ConvergeReport| {
        first_run.lock().unwrap().get_or_insert(r.rows[0].strategy);
    };
    let mut empty = envscope::trace::render::LightCache::default();
    let again =
        converge(&s, &env, &reference, report.reference.clone(), &options, &Silent::default(), &mut empty, &note_first)
            .unwrap();
    assert_eq!(first_run.into_inner().unwrap(), Some(LightStrategy::Bsdf));
    // Each run's first render (1 spp; the later ones depend on the timings).
    let firsts = |r: &envscope::trace::converge::ConvergeReport| {
        r.rows.iter().filter(|row| row.spp == 1).map(|row| (row.strategy, row.relmse)).collect::<Vec<_>>()
    };
    assert_eq!(firsts(&report), firsts(&again), "a run's renders do not depend on the order the runs went in");
    assert_eq!(firsts(&report).len(), 2);
}

/// The bar of a study (reference then runs) only moves forward: the renders inside report
/// within their share of it, not over it (a doubling render's own 0..1 used to pull it back).
#[test]
fn a_studys_progress_never_goes_backwards() {
    use envscope::trace::converge::{converge, render_reference_with, ConvergeOptions};
    use std::sync::Mutex;
    struct Record(Mutex<Vec<f64>>);
    impl envscope::progress::Progress for Record {
        fn update(&self, fraction: f64, _stage: &str) {
            self.0.lock().unwrap().push(fraction);
        }
    }
    let s = support::small(support::scene("balls"), 24, 16);
    let env = envscope::io::load_default().image;
    let mut lights = envscope::trace::render::LightCache::default();
    let reference_bar = Record(Mutex::new(Vec::new()));
    let (reference, info) =
        render_reference_with(&s, &env, opts(LightStrategy::Mis), 16, 7, &reference_bar, &mut lights).unwrap();
    let options = ConvergeOptions {
        strategies: vec![LightStrategy::Bsdf, LightStrategy::Mis],
        samplers: vec![SamplerKind::Independent],
        max_seconds: 0.05,
        seed: 3,
        trace: TraceOptions::default(),
        max_spp: 64,
    };
    let study_bar = Record(Mutex::new(Vec::new()));
    converge(&s, &env, &reference, info, &options, &study_bar, &mut lights, &|_| {}).unwrap();
    for (name, bar) in [("reference", reference_bar), ("study", study_bar)] {
        let f = bar.0.into_inner().unwrap();
        assert!(f.len() >= 2, "{name}: {f:?}");
        assert!(f.windows(2).all(|w| w[1] >= w[0]) && f.iter().all(|x| (0.0..=1.0).contains(x)), "{name}: {f:?}");
    }
}

#[test]
fn tracers_sharing_a_light_cache_share_the_light_and_render_as_if_built_alone() {
    use envscope::trace::render::LightCache;
    let s = support::small(support::scene("balls"), 16, 12);
    let env = envscope::io::load_default().image;
    let mut lights = LightCache::default();
    let mis = Tracer::with_lights(&s, &env, opts(LightStrategy::Mis), &mut lights);
    let ris = Tracer::with_lights(&s, &env, opts(LightStrategy::Ris), &mut lights);
    let compensated = Tracer::with_lights(&s, &env, opts(LightStrategy::MisCompensated), &mut lights);
    let nearest = Tracer::with_lights(
        &s,
        &env,
        TraceOptions { env_filter: EnvFilter::Nearest, ..opts(LightStrategy::Mis) },
        &mut lights,
    );
    // mis and ris draw from the same env sampler: one light; the compensated sampler and the
    // nearest lookup are lights of their own.
    assert!(std::ptr::eq(mis.light(), ris.light()));
    assert!(!std::ptr::eq(mis.light(), compensated.light()));
    assert!(!std::ptr::eq(mis.light(), nearest.light()));
    for (shared, strategy, filter) in [
        (&ris, LightStrategy::Ris, EnvFilter::Bilinear),
        (&compensated, LightStrategy::MisCompensated, EnvFilter::Bilinear),
        (&nearest, LightStrategy::Mis, EnvFilter::Nearest),
    ] {
        let alone = Tracer::new(&s, &env, TraceOptions { env_filter: filter, ..opts(strategy) });
        let (a, b) =
            (shared.render(4, 21, &Silent::default()).unwrap(), alone.render(4, 21, &Silent::default()).unwrap());
        assert_eq!(a.image.pixels(), b.image.pixels(), "{strategy} ({filter}) with a shared light renders differently");
    }
}

/// The wavefront (`radiance_batch`, what `render` traces) gives every path the bits of
/// `radiance_with`, one path at a time, and leaves each pixel's sampler where the single path
/// does: under every strategy and sampler, both lookup filters, with and without a light pool,
/// on stiff maps and on scenes where paths end at every depth.
#[test]
fn the_wavefront_traces_the_same_paths_as_one_path_at_a_time() {
    use envscope::trace::render::{Camera, LightPool};
    use rand::Rng;
    let mut nan_map = support::gradient(32, 16);
    nan_map.set(3, 3, [f32::NAN, 1.0, 1.0]);
    nan_map.set(5, 3, [-0.01, -2.0, 0.5]);
    let maps = [
        ("sun", support::sun_map()),
        ("sun 1e9", support::hot_texel(256, 128, 100, 30, 0.1, 1e9)),
        ("nan/negative", nan_map),
        ("black", support::constant(32, 16, 0.0)),
        ("1x1", support::constant(1, 1, 0.7)),
    ];
    let mut mirror = mirror_scene(0.0, [0.9, 0.9, 0.9]);
    mirror.max_depth = 5;
    let scenes = [
        ("balls", support::small(support::scene("balls"), 24, 16)),
        ("grid", support::small(support::scene("grid"), 24, 16)),
        ("mirror", mirror),
    ];
    let mut compared = 0usize;
    for (map_name, env) in &maps {
        for (scene_name, s) in &scenes {
            let camera = Camera::from_scene(s);
            let (w, h) = (s.image.width as usize, s.image.height as usize);
            let rays: Vec<Ray> = (0..w * h).map(|i| camera.ray((i % w) as f32 + 0.3, (i / w) as f32 + 0.6)).collect();
            for filter in [EnvFilter::Bilinear, EnvFilter::Nearest] {
                for strategy in ALL {
                    for sampler in [SamplerKind::Independent, SamplerKind::Sobol] {
                        let tracer = Tracer::new(
                            s,
                            env,
                            TraceOptions { strategy, sampler, env_filter: filter, ..Default::default() },
                        );
                        let mut pool_rng = envscope::trace::render::pixel_rng(3, 1);
                        let pool = tracer.light().can_sample().then(|| match sampler {
                            SamplerKind::Independent => LightPool::new(tracer.light(), 240, &mut pool_rng),
                            SamplerKind::Sobol => LightPool::net(tracer.light(), 256, &mut pool_rng),
                        });
                        for pool in [None, pool.as_ref()] {
                            let fresh =
                                || (0..rays.len()).map(|i| PathSampler::new(sampler, 11, i as u64)).collect::<Vec<_>>();
                            let (mut one, mut many) = (fresh(), fresh());
                            for sample in 0..2 {
                                for sp in one.iter_mut().chain(many.iter_mut()) {
                                    sp.start_sample(sample);
                                }
                                let single: Vec<Vec3> = rays
                                    .iter()
                                    .zip(one.iter_mut())
                                    .map(|(r, sp)| tracer.radiance_with(*r, sp, pool))
                                    .collect();
                                let mut batch = vec![Vec3::ZERO; rays.len()];
                                tracer.radiance_batch(&rays, &mut many, pool, &mut batch);
                                for (i, (a, b)) in single.iter().zip(&batch).enumerate() {
                                    let bits = |v: &Vec3| v.to_array().map(f32::to_bits);
                                    assert_eq!(
                                        bits(a),
                                        bits(b),
                                        "{map_name} / {scene_name} / {filter} / {strategy} / {sampler:?} / pool {}: path {i}",
                                        pool.is_some()
                                    );
                                }
                                compared += rays.len();
                            }
                            for (a, b) in one.iter_mut().zip(many.iter_mut()) {
                                assert_eq!(
                                    a.rng().random::<u64>(),
                                    b.rng().random::<u64>(),
                                    "{map_name} / {scene_name}: sampler state"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(compared > 200_000, "{compared} paths compared");
}

/// Grouped sphere tests (bounding spheres over groups of nearby spheres) find what the
/// index-order scan of `sphere_t` finds, bit for bit: the nearest hit, the lower index
/// among equal distances (duplicated spheres), and the same occlusion, for rays from inside,
/// outside and far away, grazing ones included.
#[test]
fn grouped_sphere_tests_find_what_the_index_order_scan_finds() {
    use envscope::trace::geometry::{disk_t, sphere_t, Geometry};
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg32::seed_from_u64(17);
    let mut s = support::scene("grid");
    let material = s.spheres[0].material.clone();
    for k in 0..40 {
        let center = [rng.random_range(-6.0..6.0), rng.random_range(-1.0..3.0), rng.random_range(-6.0..6.0)];
        let radius = if k % 7 == 0 { 1e-3 } else { rng.random_range(0.05..1.5) };
        s.spheres.push(envscope::scene::SphereDesc { center, radius, material: material.clone() });
    }
    // Two spheres at the same place: equal distances.
    let twin = s.spheres[3].clone();
    s.spheres.push(twin);
    let g = Geometry::from_scene(&s);
    let scan = |ray: &Ray| {
        let mut best: Option<(f32, usize)> = None;
        for (i, sp) in g.spheres().iter().enumerate() {
            if let Some(t) = sphere_t(sp, ray, best.map_or(f32::INFINITY, |b| b.0)) {
                best = Some((t, i));
            }
        }
        let best_t = best.map_or(f32::INFINITY, |b| b.0);
        match g.disk().and_then(|d| disk_t(d, ray, best_t)) {
            Some(t) => Some((t, usize::MAX)),
            None => best,
        }
    };
    let mut hits = 0;
    for k in 0..200_000 {
        let origin = match k % 4 {
            0 => Vec3::new(rng.random_range(-8.0..8.0), rng.random_range(0.01..4.0), rng.random_range(-8.0..8.0)),
            1 => g.spheres()[k % g.spheres().len()].center,
            2 => Vec3::new(rng.random_range(-1e4..1e4), rng.random_range(1.0..1e4), rng.random_range(-1e4..1e4)),
            _ => Vec3::new(0.0, 1.0, 9.0),
        };
        let target = g.spheres()[(k / 4) % g.spheres().len()];
        // Aimed at a sphere's rim (grazing), at its centre, or anywhere.
        let aim = match k % 3 {
            0 => target.center + target.radius * Vec3::new(1.0, rng.random_range(-1e-3..1e-3), 0.0),
            1 => target.center,
            _ => {
                origin
                    + Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
            }
        };
        let Some(dir) = (aim - origin).try_normalize() else { continue };
        let ray = Ray { origin, dir };
        let want = scan(&ray);
        let got = g.intersect(&ray);
        assert_eq!(want.map(|w| w.0.to_bits()), got.map(|h| h.t.to_bits()), "ray {k}: {ray:?}");
        if let (Some((_, i)), Some(h)) = (want, got) {
            if i != usize::MAX {
                let sp = g.spheres()[i];
                let normal = (ray.origin + h.t * ray.dir - sp.center).normalize_or(Vec3::Y);
                assert_eq!(
                    h.normal.to_array().map(f32::to_bits),
                    normal.to_array().map(f32::to_bits),
                    "ray {k}: sphere {i}"
                );
                assert_eq!(h.material, sp.material, "ray {k}: sphere {i} (each sphere has its own material)");
            }
            hits += 1;
        }
        let blocked = g.spheres().iter().any(|sp| sphere_t(sp, &ray, f32::INFINITY).is_some())
            || g.disk().is_some_and(|d| disk_t(d, &ray, f32::INFINITY).is_some());
        assert_eq!(g.occluded(&ray), blocked, "ray {k}: occlusion");
    }
    assert!(hits > 100_000, "{hits} hits");
}

/// Adaptive sampling keeps a constant integrand exact: under the white furnace every path
/// returns 0.5, so each pixel's pilot mean and rest mean are 0.5, and only weights that sum
/// to one (and rest sums divided by the samples actually taken) keep the pixel at 0.5.
#[test]
fn an_adaptive_render_passes_the_white_furnace_exactly() {
    let s = support::small(support::scene("furnace"), 24, 24);
    let env = support::constant(8, 4, 0.5);
    let r = render(&s, &env, opts(LightStrategy::Bsdf), 64, 7);
    let spread = r.samples_per_pixel.expect("64 spp adapts");
    assert_eq!(spread.pilot, 8);
    for p in r.image.pixels() {
        for c in p {
            assert!((c - 0.5).abs() <= 2e-6, "adaptive furnace pixel {c} != 0.5");
        }
    }
}

/// Adaptive renders estimate what even ones do: on the balls under a sun (a mirror ball,
/// direct light and two bounces), 48 adaptive 64-spp renders against 24 even ones, region by
/// region, for mis (independent) and ris (Sobol'). The pixel estimate weighs its pilot and
/// its rest by fixed shares of the spp; a mean over all a pixel's samples would not be
/// unbiased (a pilot that came out high draws more samples, which dilute it).
#[test]
fn adaptive_renders_are_unbiased_against_even_ones() {
    let mut s = support::small(support::scene("balls"), 32, 24);
    s.max_depth = 3;
    s.spheres[1].material =
        envscope::scene::MaterialDesc::Conductor { alpha: Some(0.0), roughness: None, f0: [0.9, 0.8, 0.6] };
    let env = support::sun_map();
    for (strategy, sampler) in
        [(LightStrategy::Mis, SamplerKind::Independent), (LightStrategy::Ris, SamplerKind::Sobol)]
    {
        let even = Tracer::new(&s, &env, TraceOptions { strategy, sampler, adaptive: false, ..Default::default() });
        let adaptive = Tracer::new(&s, &env, TraceOptions { strategy, sampler, adaptive: true, ..Default::default() });
        let reference: Vec<HdrImage> =
            (0..24).map(|k| even.render(64, 100 + k, &Silent::default()).unwrap().image).collect();
        let renders: Vec<HdrImage> = (0..48)
            .map(|k| {
                let r = adaptive.render(64, 7000 + k, &Silent::default()).unwrap();
                let spread = r.samples_per_pixel.expect("adaptive");
                assert!(spread.min > spread.pilot && spread.max > 64 && spread.min < 64, "{spread:?}");
                r.image
            })
            .collect();
        assert_regions_agree(&renders, &reference, &format!("adaptive {strategy} {sampler}"));
    }
}

/// An adaptive render depends on the seed only (not on the thread count), and below
/// `ADAPTIVE_MIN_SPP` it is the even render bit for bit.
#[test]
fn adaptive_renders_do_not_depend_on_the_thread_count() {
    let s = support::small(support::scene("balls"), 24, 18);
    let env = support::sun_map();
    for sampler in SamplerKind::ALL {
        let tracer = Tracer::new(&s, &env, TraceOptions { sampler, ..opts(LightStrategy::Mis) });
        let [one, three] = [1, 3].map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| tracer.render(64, 42, &Silent::default()).unwrap())
        });
        assert!(one.samples_per_pixel.is_some());
        assert!(one.image.pixels() == three.image.pixels(), "{sampler}: 1 and 3 threads differ");
        let even = Tracer::new(&s, &env, TraceOptions { sampler, adaptive: false, ..opts(LightStrategy::Mis) });
        let low = envscope::trace::render::ADAPTIVE_MIN_SPP - 1;
        let (a, b) =
            (tracer.render(low, 5, &Silent::default()).unwrap(), even.render(low, 5, &Silent::default()).unwrap());
        assert!(a.samples_per_pixel.is_none());
        assert!(
            a.image.pixels() == b.image.pixels(),
            "{sampler}: below the adaptive spp the render must be the even one"
        );
    }
}

/// The allocation: in proportion to sqrt(error / cost) averaged over a box, within its floor
/// and cap, at the even spread's total cost; even where no pixel shows an error.
#[test]
fn adaptive_allocation_follows_the_error_at_the_same_cost() {
    use envscope::trace::render::allocate_samples;
    let (w, h) = (40, 30);
    let n = w * h;
    // No error anywhere (or only NaN): even.
    for error in [vec![0.0; n], vec![f64::NAN; n]] {
        let counts = allocate_samples(w, h, &error, &vec![1.0; n], 64 * n as u64);
        assert!(counts.iter().all(|&c| c == 64), "{:?}", &counts[..4]);
    }
    // The left half 16x the error of the right, every pixel the same cost: far from the edge
    // between them, sqrt(16) = 4x the samples (the right's share stays above the floor, 1/4
    // of the mean share); the total stays the budget.
    let error: Vec<f64> = (0..n).map(|i| if i % w < w / 2 { 16.0 } else { 1.0 }).collect();
    let counts = allocate_samples(w, h, &error, &vec![1.0; n], 64 * n as u64);
    let total: u64 = counts.iter().map(|&c| c as u64).sum();
    assert!((total as f64 - 64.0 * n as f64).abs() <= n as f64, "total {total}");
    let (left, right) = (counts[15 * w + 2] as f64, counts[15 * w + w - 3] as f64);
    assert!((left / right - 4.0).abs() < 0.1, "left {left} right {right}");
    // Costs: where a sample costs 4x, sqrt(1/4) = half the samples at equal error, and the
    // total cost stays the even spread's.
    let cost: Vec<f64> = (0..n).map(|i| if i % w < w / 2 { 4.0 } else { 1.0 }).collect();
    let counts = allocate_samples(w, h, &vec![1.0; n], &cost, 64 * n as u64);
    let spent: f64 = counts.iter().zip(&cost).map(|(&c, &k)| c as f64 * k).sum();
    let even: f64 = cost.iter().map(|k| 64.0 * k).sum();
    assert!((spent / even - 1.0).abs() < 0.01, "spent {spent} vs {even}");
    let (left, right) = (counts[15 * w + 2] as f64, counts[15 * w + w - 3] as f64);
    assert!((right / left - 2.0).abs() < 0.05, "left {left} right {right}");
    // One hot pixel among silent ones: the box spreads it, the cap bounds it, every pixel keeps
    // at least the floor (1/4 of the mean) and one sample.
    let mut error = vec![0.0; n];
    error[15 * w + 20] = 1e12;
    let counts = allocate_samples(w, h, &error, &vec![1.0; n], 64 * n as u64);
    let max = *counts.iter().max().unwrap();
    let min = *counts.iter().min().unwrap();
    assert!(max as f64 <= 32.0 * 64.0 * 1.01 && min >= 1, "min {min} max {max}");
    assert!(counts[15 * w + 24] == max && counts[15 * w + 25] < max, "the box is 9 wide");
}
