//! Light-traced caustics (`trace::caustics`): unbiased against the path tracer alone, lower
//! variance where casters throw caustics, the camera's area density against a pixel's exact
//! footprint, and the plan's reasons for leaving light tracing out.

mod support;

use envscope::image::HdrImage;
use envscope::progress::Silent;
use envscope::scene::{MaterialDesc, Scene};
use envscope::trace::caustics::camera_area_density;
use envscope::trace::render::Camera;
use envscope::trace::{LightStrategy, TraceOptions, Tracer};
use glam::Vec3;

/// The balls at 32x24, three segments: a coloured mirror in the middle (the delta branch of
/// the weights) or a sharp glossy lobe (the density branch), the alpha-0.3 ball beside it.
fn caster_scene(middle_alpha: f32) -> Scene {
    let mut s = support::small(support::scene("balls"), 32, 24);
    s.max_depth = 3;
    s.spheres[1].material = MaterialDesc::Conductor { alpha: Some(middle_alpha), roughness: None, f0: [0.9, 0.8, 0.6] };
    s
}

fn options(caustics: bool) -> TraceOptions {
    TraceOptions { strategy: LightStrategy::Mis, caustics, adaptive: false, ..Default::default() }
}

/// Region means of 48 64-spp renders with light-traced caustics against 48 of the path tracer
/// alone, within their standard errors (48 regions; Sidak-corrected two-sided 1e-3 bound |z| < 4.6,
/// the sum of z^2 chi-square-like with 48 dof), and the light tracer's share of the variance:
/// at least 1.1x less summed per-pixel relative variance at the same spp (measured: 1.29x
/// with the mirror, 1.19x with the glossy ball). Splatting the light paths unweighted
/// (counting the family twice) fails the z-test (worst z 7.3, checked).
#[test]
fn light_traced_caustics_are_unbiased_and_lower_the_variance() {
    let env = support::sun_map();
    for (alpha, what) in [(0.0, "mirror"), (0.1, "glossy")] {
        let s = caster_scene(alpha);
        let on = Tracer::new(&s, &env, options(true));
        let off = Tracer::new(&s, &env, options(false));
        let spp = 64;
        let with: Vec<HdrImage> = (0..48)
            .map(|k| {
                let r = on.render(spp, 100 + k, &Silent::default()).unwrap();
                assert!(r.light_paths > 0, "{what}: the plan light-traces");
                assert_eq!(r.non_finite_samples, 0);
                r.image
            })
            .collect();
        let without: Vec<HdrImage> = (0..48)
            .map(|k| {
                let r = off.render(spp, 900 + k, &Silent::default()).unwrap();
                assert_eq!(r.light_paths, 0);
                r.image
            })
            .collect();
        let (a, b) = (support::region_stats(&with), support::region_stats(&without));
        let (worst, sum_z2) = support::region_z(&a, &b, 48, |_| 1e-12);
        assert!(worst < 4.6, "{what}: worst region z = {worst:.2}");
        assert!(sum_z2 < 110.0, "{what}: sum of z^2 = {sum_z2:.1}");
        let variance = |renders: &[HdrImage]| -> f64 {
            let n = renders.len() as f64;
            (0..renders[0].pixels().len())
                .map(|i| {
                    let values: Vec<f64> =
                        renders.iter().map(|r| r.pixels()[i].iter().map(|&c| c as f64).sum::<f64>()).collect();
                    let mean = values.iter().sum::<f64>() / n;
                    values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) / (mean * mean + 1e-2)
                })
                .sum()
        };
        let (v_on, v_off) = (variance(&with), variance(&without));
        eprintln!("{what}: relative variance with light tracing {v_on:.4e}, without {v_off:.4e}");
        assert!(v_off > 1.1 * v_on, "{what}: variance with light tracing {v_on:.4e}, without {v_off:.4e}");
    }
}

/// The camera's area density of a pixel sample's hit is what the path tracer's pixel
/// sampling gives: over uniform points of a pixel, the mean of `1 / density` at the ground
/// hits is the pixel's footprint on the ground (the exact quadrilateral of its corner rays),
/// and each hit projects back into its pixel.
#[test]
fn the_camera_area_density_integrates_to_the_pixel_footprint() {
    let s = support::scene("balls");
    let camera = Camera::from_scene(&s);
    let ground = |px: f32, py: f32| -> Option<Vec3> {
        let ray = camera.ray(px, py);
        let t = -ray.origin.y / ray.dir.y;
        (t > 0.0).then(|| ray.origin + t * ray.dir)
    };
    let mut rng = 0x2545_f491_u64;
    let mut uniform = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    for (x, y) in [(128, 180), (3, 190), (250, 150), (60, 120)] {
        let (x0, y0) = (x as f32, y as f32);
        let corners =
            [(x0, y0), (x0 + 1.0, y0), (x0 + 1.0, y0 + 1.0), (x0, y0 + 1.0)].map(|(a, b)| ground(a, b).unwrap());
        // Shoelace in the ground plane (x, z).
        let footprint = (0..4)
            .map(|i| {
                let (p, q) = (corners[i], corners[(i + 1) % 4]);
                p.x as f64 * q.z as f64 - q.x as f64 * p.z as f64
            })
            .sum::<f64>()
            .abs()
            / 2.0;
        let n = 20_000;
        let mut inverse = Vec::with_capacity(n);
        for _ in 0..n {
            let (px, py) = (x0 + uniform(), y0 + uniform());
            let hit = ground(px, py).unwrap();
            let (qx, qy, density) = camera_area_density(&camera, hit, Vec3::Y).expect("a visible ground point");
            assert!((qx - px).abs() < 1e-2 && (qy - py).abs() < 1e-2, "({px}, {py}) projects to ({qx}, {qy})");
            inverse.push(1.0 / density as f64);
        }
        let mean = inverse.iter().sum::<f64>() / n as f64;
        let se = (inverse.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0) / n as f64).sqrt();
        assert!(
            (mean - footprint).abs() < 4.0 * se + 1e-4 * footprint,
            "pixel ({x}, {y}): mean 1/density {mean:.6e} vs footprint {footprint:.6e} (se {se:.1e})"
        );
    }
    // Behind the camera, off the image, or a face turned away: no density.
    assert!(camera_area_density(&camera, camera.origin - camera.forward, Vec3::Y).is_none());
    assert!(camera_area_density(&camera, Vec3::new(100.0, 0.0, 0.0), Vec3::Y).is_none());
    assert!(camera_area_density(&camera, Vec3::new(0.0, 0.0, 0.0), -Vec3::Y).is_none());
}

/// Light tracing is planned from the scene: used under mis with a sampled map, a caster and a
/// diffuse surface; left out, with the reason, for an all-diffuse scene, a constant map,
/// another strategy, paths too short to reach a caustic, and `caustics: false`.
#[test]
fn light_tracing_is_left_out_where_the_scene_needs_none() {
    let env = support::sun_map();
    let note = |t: &Tracer| t.notes().iter().find(|n| n.component == "caustic light tracing").cloned().unwrap();
    let balls = support::small(support::scene("balls"), 16, 12);
    let t = Tracer::new(&balls, &env, options(true));
    let used = note(&t);
    assert!(used.used, "{used:?}");
    assert!(used.reason.contains("2 glossy or mirror"), "{used:?}");
    assert!(t.render(2, 1, &Silent::default()).unwrap().light_paths > 0);
    let mut short = balls.clone();
    short.max_depth = 2;
    let mut all_diffuse = balls.clone();
    for s in &mut all_diffuse.spheres {
        s.material = MaterialDesc::Diffuse { albedo: [0.5; 3] };
    }
    let cases = [
        ("all diffuse", Tracer::new(&all_diffuse, &env, options(true)), "no glossy or mirror sphere"),
        ("constant map", Tracer::new(&balls, &support::constant(16, 8, 0.5), options(true)), "constant"),
        (
            "ris",
            Tracer::new(&balls, &env, TraceOptions { strategy: LightStrategy::Ris, ..options(true) }),
            "only under the mis",
        ),
        ("max_depth 2", Tracer::new(&short, &env, options(true)), "max_depth below 3"),
        ("off", Tracer::new(&balls, &env, options(false)), "off"),
    ];
    for (what, tracer, reason) in cases {
        let n = note(&tracer);
        assert!(!n.used && n.reason.contains(reason), "{what}: {n:?}");
        assert_eq!(tracer.render(2, 1, &Silent::default()).unwrap().light_paths, 0, "{what}");
    }
}
