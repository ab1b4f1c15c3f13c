//! GPU tracer against its Rust twins and the CPU tracer, on whatever adapter wgpu finds
//! (lavapipe in CI). Without an adapter these tests skip with a message, unless
//! `ENVSCOPE_REQUIRE_GPU` is set (CI sets it), where a missing adapter fails them.
#![cfg(feature = "gpu")]

mod support;

use envscope::bake::device::{BakeDevice, Cpu};
use envscope::bake::prefilter::{ChainSource, LevelFilter, PrefilterSource, RestMethod};
use envscope::brdf::ggx::{self, Masking};
use envscope::gpu::bake::GpuBaker;
use envscope::gpu::light::{self as gpu_light, GpuLightTable};
use envscope::gpu::tracer::GpuTracer;
use envscope::gpu::Context;
use envscope::image::HdrImage;
use envscope::mapping::equirect;
use envscope::mapping::Layout;
use envscope::progress::Silent;
use envscope::sampling::{warp, Strategy};
use envscope::scene::Scene;
use envscope::trace::env::EnvLight;
use envscope::trace::material::{fresnel_schlick_rgb, power_heuristic};
use envscope::trace::{EnvFilter, LightStrategy, TraceOptions, Tracer};
use glam::Vec3;
use std::sync::{Arc, OnceLock};

fn gpu() -> Option<Arc<Context>> {
    static CTX: OnceLock<Result<Arc<Context>, String>> = OnceLock::new();
    match CTX.get_or_init(|| Context::new().map(Arc::new).map_err(|e| e.to_string())) {
        Ok(c) => Some(c.clone()),
        Err(e) if std::env::var_os("ENVSCOPE_REQUIRE_GPU").is_some() => panic!("ENVSCOPE_REQUIRE_GPU is set but {e}"),
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}

fn scene(name: &str, w: u32, h: u32) -> Scene {
    support::small(support::scene(name), w, h)
}

/// Three suns: two overlapping ones and a tiny one, in the map's frame.
fn with_suns(mut s: Scene) -> Scene {
    use envscope::scene::{LightDesc, SunDesc};
    s.env.rotation_y_deg = 30.0;
    s.lights = vec![
        LightDesc::Sun(SunDesc { direction: [0.3, 1.0, 0.2], angular_diameter_deg: 6.0, radiance: [40.0, 30.0, 20.0] }),
        LightDesc::Sun(SunDesc { direction: [0.33, 1.0, 0.2], angular_diameter_deg: 3.0, radiance: [100.0; 3] }),
        LightDesc::Sun(SunDesc { direction: [-1.0, 0.4, 0.3], angular_diameter_deg: 0.5, radiance: [3e3, 3e3, 2e3] }),
    ];
    s
}

/// Deterministic inputs in [0, 1).
fn uniforms(n: usize, seed: u64) -> Vec<[f32; 4]> {
    let img = support::noise(n, 1, seed, 1.0);
    let img2 = support::noise(n, 1, seed + 7, 1.0);
    (0..n)
        .map(|i| {
            let (a, b) = (img.get(i, 0), img2.get(i, 0));
            [a[0], a[1], a[2], b[0]]
        })
        .collect()
}

fn unit_dirs(n: usize, seed: u64) -> Vec<Vec3> {
    uniforms(n, seed).iter().map(|u| warp::sample_uniform_sphere([u[0], u[1]])).collect()
}

/// Worst |gpu - cpu| / (|cpu| + floor) over all components.
fn worst(gpu: &[[f32; 4]], cpu: &[[f32; 4]], comps: usize, floor: f32) -> f32 {
    gpu.iter()
        .zip(cpu)
        .flat_map(|(g, c)| (0..comps).map(move |k| (g[k] - c[k]).abs() / (c[k].abs() + floor)))
        .fold(0.0, f32::max)
}

#[test]
fn formulas_match_their_rust_twins() {
    let Some(ctx) = gpu() else { return };
    let s = with_suns(scene("balls", 32, 24));
    let env = support::sun_map();
    let opts = TraceOptions { strategy: LightStrategy::Mis, ..Default::default() };
    let tracer = GpuTracer::new(ctx, &s, &env, opts).unwrap();
    let n = 512;
    let u = uniforms(n, 3);
    let ub = uniforms(n, 11);
    let dirs = unit_dirs(n, 5);
    let v4 = |d: Vec3, w: f32| [d.x, d.y, d.z, w];
    let mut report = Vec::new();
    let mut failures: Vec<String> = Vec::new();
    let mut check =
        |name: &str, op: u32, a: Vec<[f32; 4]>, b: Vec<[f32; 4]>, cpu: Vec<[f32; 4]>, comps: usize, tol: f32| {
            let g = tracer.run_parity(op, &a, &b);
            let e = worst(&g, &cpu, comps, 1e-3);
            report.push(format!("{name}: {e:.2e}"));
            if e >= tol {
                failures.push(format!("{name}: worst relative error {e:.3e} >= {tol:.0e}"));
            }
        };
    // Mapping (away from the seam, where u jumps between 0 and 1).
    let off_seam: Vec<Vec3> = dirs
        .iter()
        .copied()
        .filter(|&d| {
            let u = equirect::dir_to_uv(d).x;
            u > 1e-4 && u < 1.0 - 1e-4
        })
        .collect();
    let a: Vec<_> = off_seam.iter().map(|&d| v4(d, 0.0)).collect();
    let cpu: Vec<_> = off_seam
        .iter()
        .map(|&d| {
            let uv = equirect::dir_to_uv_fast(d);
            [uv.x, uv.y, 0.0, 0.0]
        })
        .collect();
    check("dir_to_uv", 0, a.clone(), a.clone(), cpu, 2, 1e-5);
    let cpu: Vec<_> = u.iter().map(|p| v4(equirect::uv_to_dir(glam::Vec2::new(p[0], p[1])), 0.0)).collect();
    check("uv_to_dir", 1, u.clone(), u.clone(), cpu, 3, 1e-5);
    let cpu: Vec<_> = u.iter().map(|p| v4(warp::sample_uniform_sphere([p[0], p[1]]), 0.0)).collect();
    check("sample_uniform_sphere", 2, u.clone(), u.clone(), cpu, 3, 1e-5);
    let cpu: Vec<_> = u
        .iter()
        .map(|p| {
            let w = warp::sample_cosine_hemisphere([p[0], p[1]]);
            v4(w, warp::cosine_hemisphere_pdf(w))
        })
        .collect();
    check("sample_cosine_hemisphere", 3, u.clone(), u.clone(), cpu, 4, 1e-5);
    // GGX on upper-hemisphere directions with alpha in [0.01, 1].
    let upper: Vec<Vec3> = dirs
        .iter()
        .map(|d| Vec3::new(d.x, d.y.abs().max(0.02), d.z).normalize())
        .map(|d| Vec3::new(d.x, d.z, d.y))
        .collect();
    let alphas: Vec<f32> = u.iter().map(|p| 0.01 + 0.99 * p[3]).collect();
    let a: Vec<_> = upper.iter().zip(&alphas).map(|(&d, &al)| v4(d, al)).collect();
    let cpu: Vec<_> =
        upper.iter().zip(&alphas).map(|(&d, &al)| [ggx::d(d, al), ggx::lambda(d, al), ggx::g1(d, al), 0.0]).collect();
    check("ggx d/lambda/g1", 4, a.clone(), a.clone(), cpu, 3, 1e-5);
    let b: Vec<_> = upper.iter().rev().map(|&d| v4(d, 0.0)).collect();
    let cpu: Vec<_> = a
        .iter()
        .zip(&b)
        .map(|(l, v)| {
            let (l3, v3) = (Vec3::new(l[0], l[1], l[2]), Vec3::new(v[0], v[1], v[2]));
            [
                Masking::Separable.g2(l3, v3, l[3]),
                Masking::HeightCorrelated.g2(l3, v3, l[3]),
                Masking::Karis.g2(l3, v3, l[3]),
                0.0,
            ]
        })
        .collect();
    check("ggx g2 (3 maskings)", 5, a.clone(), b, cpu, 3, 1e-5);
    let cpu: Vec<_> = a
        .iter()
        .zip(&ub)
        .map(|(v, uu)| {
            let v3 = Vec3::new(v[0], v[1], v[2]);
            let h = warp::sample_ggx_vndf(v3, v[3], [uu[0], uu[1]]);
            v4(h, warp::ggx_vndf_pdf(v3, h, v[3]))
        })
        .collect();
    check("sample_ggx_vndf + pdf", 6, a.clone(), ub.clone(), cpu, 4, 2e-5);
    let pdfs: Vec<[f32; 4]> = u.iter().map(|p| [p[0] * 1e3, p[1] * 1e-2, 0.0, 0.0]).collect();
    let cpu: Vec<_> = u
        .iter()
        .zip(&pdfs)
        .map(|(p, q)| {
            let f = fresnel_schlick_rgb(Vec3::new(p[0], p[1], p[2]), p[3]);
            [f.x, f.y, f.z, power_heuristic(q[0], q[1])]
        })
        .collect();
    check("fresnel + power heuristic", 7, u.clone(), pdfs, cpu, 4, 1e-5);
    // The environment and the light table, against the same table built on the CPU.
    let light = EnvLight::new(&env, s.env.scale, s.env.rotation_y_deg, EnvFilter::Bilinear, None);
    let a: Vec<_> = off_seam.iter().map(|&d| v4(d, 0.0)).collect();
    let cpu: Vec<_> = off_seam.iter().map(|&d| v4(light.eval(d), 0.0)).collect();
    check("env_eval", 8, a.clone(), a.clone(), cpu, 3, 1e-5);
    let map = light.image();
    let luminance = HdrImage::from_fn(map.width(), map.height(), |x, y| {
        let l = envscope::luminance(map.get(x, y));
        [l, l, l]
    });
    let table = GpuLightTable::build_bilinear(&luminance, Strategy::Env);
    let cpu: Vec<_> = u
        .iter()
        .zip(&ub)
        .map(|(p, q)| {
            let (d, pdf) = gpu_light::light_sample(&table, [p[0], p[1], p[2], p[3], q[0], q[1]]);
            v4(d, pdf)
        })
        .collect();
    check("light_sample", 9, u.clone(), ub.clone(), cpu.clone(), 4, 1e-5);
    let sampled: Vec<[f32; 4]> = cpu.iter().map(|c| [c[0], c[1], c[2], 0.0]).collect();
    let cpu_pdf: Vec<_> =
        cpu.iter().map(|c| [gpu_light::light_pdf(&table, Vec3::new(c[0], c[1], c[2])), 0.0, 0.0, 0.0]).collect();
    check("light_pdf", 10, sampled.clone(), sampled, cpu_pdf, 1, 1e-5);
    // Geometry and camera.
    let origins: Vec<[f32; 4]> = dirs.iter().map(|d| v4(*d * 3.0 + Vec3::new(0.0, 0.6, 0.0), 0.0)).collect();
    let to_centre: Vec<[f32; 4]> =
        dirs.iter().zip(&u).map(|(d, p)| v4((-*d + Vec3::new(p[0], p[1], p[2]) * 0.3).normalize(), 0.0)).collect();
    let sphere = envscope::trace::geometry::Sphere { center: Vec3::new(0.0, 0.6, 0.0), radius: 0.6, material: 0 };
    let cpu: Vec<_> = origins
        .iter()
        .zip(&to_centre)
        .map(|(o, d)| {
            let ray = envscope::trace::geometry::Ray {
                origin: Vec3::new(o[0], o[1], o[2]),
                dir: Vec3::new(d[0], d[1], d[2]),
            };
            [envscope::trace::geometry::sphere_t(&sphere, &ray, f32::INFINITY).unwrap_or(-1.0), 0.0, 0.0, 0.0]
        })
        .collect();
    check("sphere_t", 11, origins, to_centre, cpu, 1, 1e-5);
    let cam = envscope::trace::render::Camera::from_scene(&s);
    let px: Vec<[f32; 4]> = u.iter().map(|p| [p[0] * 32.0, p[1] * 24.0, 0.0, 0.0]).collect();
    let cpu: Vec<_> = px.iter().map(|p| v4(cam.ray(p[0], p[1]).dir, 0.0)).collect();
    check("camera_dir", 12, px.clone(), px, cpu, 3, 1e-5);
    let a: Vec<_> = dirs.iter().map(|&d| v4(d, 0.0)).collect();
    let cpu: Vec<_> = dirs
        .iter()
        .map(|&d| {
            let (t, b) = envscope::sampling::warp::frame(d);
            v4(t, b.x)
        })
        .collect();
    check("frame", 13, a.clone(), a, cpu, 4, 1e-5);
    // Sun lights: each sun's samples, then radiance (plain and MIS-weighted) at the sampled
    // directions and at random ones.
    let suns = envscope::trace::sun::SunLights::of_scene(&s);
    let su: Vec<[f32; 4]> =
        u.iter().enumerate().map(|(i, p)| [p[0] * 0.999, p[1], 0.0, (i % suns.suns.len()) as f32]).collect();
    let cpu: Vec<_> = su
        .iter()
        .map(|p| {
            let sun = &suns.suns[p[3] as usize];
            v4(sun.sample([p[0], p[1]]), sun.pdf())
        })
        .collect();
    check("sun_sample", 14, su.clone(), su, cpu.clone(), 4, 1e-4);
    let probes: Vec<[f32; 4]> =
        cpu.iter().map(|c| [c[0], c[1], c[2], 0.0]).chain(dirs.iter().map(|&d| v4(d, 0.0))).collect();
    let cpu_eval: Vec<_> = probes.iter().map(|p| v4(suns.eval(Vec3::new(p[0], p[1], p[2])), 0.0)).collect();
    check("suns_eval", 15, probes.clone(), probes.clone(), cpu_eval, 3, 1e-5);
    let pdfs: Vec<[f32; 4]> = ub.iter().map(|q| [q[0] * 1e3, 0.0, 0.0, 0.0]).cycle().take(probes.len()).collect();
    let cpu_mis: Vec<_> = probes
        .iter()
        .zip(&pdfs)
        .map(|(p, q)| v4(suns.eval_weighted(Vec3::new(p[0], p[1], p[2]), |ps| power_heuristic(q[0], ps)), 0.0))
        .collect();
    check("suns_eval_mis", 16, probes.clone(), pdfs, cpu_mis, 3, 1e-5);
    eprintln!("GPU formula parity (worst relative error): {}", report.join(", "));
    assert!(failures.is_empty(), "{}", failures.join("; "));
}

/// Every strategy's GPU renders of `s` under `env` agree with the CPU tracer's per 4x4
/// region: `k` renders of 16 spp each side, every GPU pixel finite and non-negative, worst
/// |z| < 5 and sum z^2 < 120.
fn assert_gpu_agrees_with_cpu(ctx: &Arc<Context>, s: &Scene, env: &HdrImage, k: u64, what: &str) {
    for strategy in LightStrategy::ALL {
        let opts = TraceOptions { strategy, ..Default::default() };
        let cpu = Tracer::new(s, env, opts);
        let mut gpu = GpuTracer::new(ctx.clone(), s, env, opts).unwrap();
        let a: Vec<HdrImage> = (0..k).map(|i| cpu.render(16, 100 + i, &Silent::default()).unwrap().image).collect();
        let b: Vec<HdrImage> = (0..k).map(|i| gpu.render(16, 900 + i).image).collect();
        assert!(b.iter().all(|img| img.pixels().iter().flatten().all(|c| c.is_finite() && *c >= 0.0)));
        let (sa, sb) = (support::region_stats(&a), support::region_stats(&b));
        let (worst, sum_z2) = support::region_z(&sa, &sb, k as usize, |_| 1e-9);
        eprintln!("{strategy}{what}: GPU vs CPU worst |z| {worst:.2}, sum z^2 {sum_z2:.1} over {} regions", sa.0.len());
        assert!(
            worst < 5.0 && sum_z2 < 120.0,
            "{strategy}{what}: GPU and CPU disagree (worst |z| {worst:.2}, sum z^2 {sum_z2:.1})"
        );
    }
}

#[test]
fn gpu_renders_agree_with_the_cpu_tracer_per_region() {
    let Some(ctx) = gpu() else { return };
    let mut s = scene("balls", 32, 24);
    s.max_depth = 3;
    s.spheres[1].material =
        envscope::scene::MaterialDesc::Conductor { alpha: Some(0.0), roughness: None, f0: [0.9, 0.8, 0.6] };
    assert_gpu_agrees_with_cpu(&ctx, &s, &support::sun_map(), 48, "");
}

#[test]
fn gpu_renders_with_sun_lights_agree_with_the_cpu_tracer() {
    let Some(ctx) = gpu() else { return };
    let mut s = with_suns(scene("balls", 32, 24));
    s.max_depth = 3;
    assert_gpu_agrees_with_cpu(&ctx, &s, &support::sun_map(), 32, " with suns");
}

#[test]
fn gpu_split_sum_matches_the_cpu_split_sum() {
    let Some(ctx) = gpu() else { return };
    let s = scene("balls", 48, 36);
    let env = support::gradient(64, 32);
    let opts = envscope::bake::run::BakeOptions { size: 32, samples: 32, lut_samples: 256, ..Default::default() };
    let baked = envscope::bake::run::bake(
        &env,
        envscope::mapping::Layout::Equirect,
        Some(&envscope::bake::plan::SceneNeeds::from_scene(&s)),
        &opts,
        &Silent::default(),
    )
    .unwrap();
    let products = envscope::trace::split_sum::SplitSum::from_baked(&baked);
    let cpu =
        Tracer::new(&s, &env, TraceOptions::default()).render_split_sum(&products, 64, 1, &Silent::default()).unwrap();
    let mut gpu = GpuTracer::new(ctx, &s, &env, TraceOptions::default()).unwrap();
    gpu.set_split_sum(&products).unwrap();
    let g = gpu.render_split_sum(64, 2).unwrap();
    let e = envscope::trace::compare::compare(&g.image, &cpu.image).unwrap();
    eprintln!("GPU vs CPU split-sum: {e:?}");
    // Only the pixel jitter differs (64 spp each): edges carry the difference.
    assert!(e.relmse < 2e-3, "split-sum GPU vs CPU relMSE {}", e.relmse);
    assert!((g.mean() - cpu.mean()).abs() < 2e-3 * cpu.mean(), "means {} vs {}", g.mean(), cpu.mean());
}

#[test]
fn display_pass_matches_the_cpu_tone_map() {
    let Some(ctx) = gpu() else { return };
    let s = scene("balls", 40, 30);
    let env = support::sun_map();
    let mut gpu = GpuTracer::new(ctx, &s, &env, TraceOptions::default()).unwrap();
    gpu.render(4, 1);
    let img = gpu.read_image();
    for tm in [
        envscope::tonemap::ToneMap::Clamp,
        envscope::tonemap::ToneMap::Reinhard,
        envscope::tonemap::ToneMap::AcesFitted,
    ] {
        let rgba = gpu.display_rgba8(-0.5, tm).unwrap();
        let mut worst = 0i32;
        for (i, p) in img.pixels().iter().enumerate() {
            let c = envscope::tonemap::to_u8(tm.apply(*p, -0.5, 0.0));
            for k in 0..3 {
                worst = worst.max((c[k] as i32 - rgba[i * 4 + k] as i32).abs());
            }
        }
        assert!(worst <= 2, "{}: display pass differs from the CPU tone map by {worst}/255", tm.name());
    }
}

#[test]
fn stiff_maps_stay_finite_on_the_gpu() {
    let Some(ctx) = gpu() else { return };
    let s = scene("balls", 16, 12);
    let mut nan_map = support::gradient(32, 16);
    nan_map.set(3, 3, [f32::NAN, 1.0, 1.0]);
    nan_map.set(4, 3, [f32::INFINITY, 0.0, 0.0]);
    nan_map.set(5, 3, [-0.01, -2.0, 0.5]);
    for env in [
        support::hot_texel(256, 128, 100, 30, 0.1, 1e9),
        support::constant(32, 16, 0.0),
        nan_map,
        support::constant(1, 1, 0.7),
    ] {
        for strategy in LightStrategy::ALL {
            let mut t = GpuTracer::new(ctx.clone(), &s, &env, TraceOptions { strategy, ..Default::default() }).unwrap();
            let r = t.render(2, 3);
            assert!(
                r.image.pixels().iter().flatten().all(|c| c.is_finite() && *c >= 0.0),
                "{strategy}: non-finite GPU pixel"
            );
        }
    }
}

// ---- The bake on the GPU (src/gpu/bake.rs, shaders/bake.wgsl) against the CPU bake ----

fn baker() -> Option<GpuBaker> {
    gpu().map(|ctx| GpuBaker::new(ctx).expect("the bake pipelines build"))
}

/// The largest relative luminance difference between two images, luminances floored at
/// `floor` (so that black texels compare as equal).
fn max_rel_luminance(a: &HdrImage, b: &HdrImage, floor: f32) -> f64 {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    a.pixels()
        .iter()
        .zip(b.pixels())
        .map(|(p, q)| {
            let (x, y) = (envscope::luminance(*p).max(floor), envscope::luminance(*q).max(floor));
            ((x - y).abs() / y) as f64
        })
        .fold(0.0, f64::max)
}

fn cube_power(img: &HdrImage) -> f64 {
    let omegas = Layout::CubeStrip.texel_solid_angles(img.width(), img.height());
    img.pixels().iter().zip(&omegas).map(|(p, o)| envscope::luminance(*p) as f64 * o).sum()
}

#[test]
fn gpu_bake_lut_matches_the_cpu_for_every_masking() {
    // The same Hammersley points and formulas in f32 (the CPU sums in f64): within 1e-4 absolute.
    let Some(b) = baker() else { return };
    for masking in Masking::ALL {
        let gpu = b.lut(16, masking, 512).unwrap();
        let cpu = Cpu.lut(16, masking, 512).unwrap();
        let worst = gpu
            .pixels()
            .iter()
            .zip(cpu.pixels())
            .flat_map(|(g, c)| (0..3).map(move |k| (g[k] - c[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{masking:?}: LUT differs by {worst}");
        assert!(gpu.pixels().iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
    }
}

#[test]
fn gpu_irradiance_matches_the_cpu_under_a_sun() {
    let Some(b) = baker() else { return };
    let img = support::hot_texel(64, 32, 40, 9, 0.5, 3e4);
    let set = envscope::bake::texels::TexelSet::new(&img, Layout::Equirect);
    let (gpu, cpu) = (b.irradiance(&set, 8).unwrap(), Cpu.irradiance(&set, 8).unwrap());
    let worst = max_rel_luminance(&gpu, &cpu, 1e-6);
    assert!(worst < 1e-4, "irradiance differs by {worst} relative");
}

#[test]
fn gpu_glossy_levels_match_the_cpu_for_each_method() {
    // The same texel sets summed on both devices: one set and near-far, with a 3e4 sun, at
    // three roughnesses; within 1e-4 relative (f32 blocks added in f32 vs in f64).
    let Some(b) = baker() else { return };
    let img = support::hot_texel(128, 64, 90, 20, 0.5, 3e4);
    let src = PrefilterSource::new(&img, Layout::Equirect);
    let chain = ChainSource::new(&src, 64);
    for (roughness, face) in [(0.25f32, 32usize), (0.5, 16), (1.0, 8)] {
        for method in [RestMethod::Exact, RestMethod::NearFar] {
            let filter = LevelFilter::with_method(&chain, roughness, face, 16, method);
            if method == RestMethod::NearFar && filter.method() != RestMethod::NearFar {
                continue; // no coarse level to spare at this roughness
            }
            let cpu = filter.bake_strip(&chain, face);
            let gpu = b.level(&chain, &filter, face).unwrap();
            let worst = max_rel_luminance(&gpu, &cpu, 1e-6);
            assert!(worst < 1e-4, "roughness {roughness} {method:?}: {worst} relative");
        }
    }
    // The narrowest lobe does run near-far here (the test above is not empty).
    let nf = LevelFilter::with_method(&chain, 0.25, 32, 16, RestMethod::NearFar);
    assert_eq!(nf.method(), RestMethod::NearFar);
}

#[test]
fn gpu_mip0_averages_the_source_over_each_cube_texel() {
    // The GPU gathers sub-points where the CPU splats sub-texels: both average the source over
    // each cube texel. A smooth map agrees texel by texel within 0.5% (measured 0.38%); under
    // a one-texel sun of 3e4 the power of mip 0 and of its hot part agree within 0.1% (both
    // keep the source's power: the hot texels are splatted over exact solid angles), and the
    // rest (mip 0 less the hot part) never goes negative.
    let Some(b) = baker() else { return };
    let smooth = support::gradient(128, 64);
    let src = PrefilterSource::new(&smooth, Layout::Equirect);
    let (gpu, _) = b.mip0(&src, 32).unwrap();
    let (cpu, _) = Cpu.mip0(&src, 32).unwrap();
    let worst = max_rel_luminance(&gpu, &cpu, 1e-6);
    assert!(worst < 5e-3, "smooth map: mip 0 differs by {worst}");

    let sun = support::hot_texel(128, 64, 90, 20, 0.5, 3e4);
    let src = PrefilterSource::new(&sun, Layout::Equirect);
    let (gpu, gpu_hot) = b.mip0(&src, 32).unwrap();
    let (cpu, cpu_hot) = Cpu.mip0(&src, 32).unwrap();
    let (gpu_hot, cpu_hot) = (gpu_hot.expect("a hot part"), cpu_hot.expect("a hot part"));
    for (what, g, c) in [("mip 0", &gpu, &cpu), ("hot part", &gpu_hot, &cpu_hot)] {
        let (pg, pc) = (cube_power(g), cube_power(c));
        assert!((pg - pc).abs() <= 1e-3 * pc, "{what}: power {pg} on the GPU vs {pc}");
    }
    for (m, h) in gpu.pixels().iter().zip(gpu_hot.pixels()) {
        assert!((0..3).all(|k| h[k] <= m[k] * (1.0 + 1e-5) && h[k] >= 0.0), "hot {h:?} above mip 0 {m:?}");
    }

    // A source too large for one binding goes up in bands of rows: the same sums, bit for bit.
    let banded = GpuBaker::new(b.context().clone()).unwrap().with_band_bytes(10 * 128 * 12);
    let (gb, _) = banded.mip0(&src, 32).unwrap();
    assert_eq!(gb.pixels(), gpu.pixels(), "7 bands of 10 rows differ from one pass");

    // A cube-strip source is gathered through the cube mapping (48 px source faces to 32 px:
    // each cube texel overlaps 1.5 x 1.5 source texels, which 5 x 5 sub-points and the CPU's
    // sub-texels each quantise; measured 1.1%).
    let strip =
        envscope::mapping::resample::resample(&smooth, Layout::Equirect, Layout::CubeStrip, 6 * 48, 48, None).unwrap();
    let src = PrefilterSource::new(&strip, Layout::CubeStrip);
    let (gpu, _) = b.mip0(&src, 32).unwrap();
    let (cpu, _) = Cpu.mip0(&src, 32).unwrap();
    let worst = max_rel_luminance(&gpu, &cpu, 1e-6);
    assert!(worst < 0.02, "cube-strip source: mip 0 differs by {worst}");
}

#[test]
fn a_whole_gpu_bake_matches_the_cpu_bake() {
    // Every product of the default bake of a sun map, on both devices: mip 0's power within
    // 0.1%, glossy levels within 1e-3 relative luminance per texel (measured 1.4e-4: mip 0's
    // gather and splat differ by up to 0.5% per texel, which the lobes blur), the irradiance
    // cube within 1e-4, and the GPU's levels read within 1% median as an engine reads them.
    let Some(b) = baker() else { return };
    let img = support::hot_texel(256, 128, 180, 40, 0.5, 3e4);
    let opts = envscope::bake::run::BakeOptions { size: 64, ..Default::default() };
    let cpu = envscope::bake::run::bake(&img, Layout::Equirect, None, &opts, &Silent::default()).unwrap();
    let gpu = envscope::bake::run::bake_on(&img, Layout::Equirect, None, &opts, &Silent::default(), &b).unwrap();
    assert!(gpu.device.starts_with("gpu: "), "{}", gpu.device);
    assert_eq!(cpu.mips.len(), gpu.mips.len());
    for (c, g) in cpu.mips.iter().zip(&gpu.mips) {
        let (c, g) = (c.as_ref().unwrap(), g.as_ref().unwrap());
        if c.level == 0 {
            let (pc, pg) = (cube_power(&c.strip), cube_power(&g.strip));
            assert!((pg - pc).abs() <= 1e-3 * pc, "mip 0 power {pg} vs {pc}");
            continue;
        }
        let worst = max_rel_luminance(&g.strip, &c.strip, 1e-3);
        assert!(worst < 1e-3, "level {} (roughness {}): {worst} relative", c.level, c.roughness);
    }
    let (ci, gi) = (cpu.irradiance.as_ref().unwrap(), gpu.irradiance.as_ref().unwrap());
    assert!(max_rel_luminance(&gi.strip, &ci.strip, 1e-6) < 1e-4);
    for e in &gpu.mip_errors {
        assert!(e.lookup_median_relative_error < 0.01, "GPU level {}: {e:?}", e.level);
    }
}
