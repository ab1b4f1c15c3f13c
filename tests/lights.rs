//! Lights in an HDRI: detection on maps with known suns (direction, angular size, profile,
//! strength), a clipped sun, two softboxes, an overcast sky, a sun across the seam and one at
//! the pole, other layouts; extraction's power balance; the stiff suite; colour temperature;
//! the glTF fragment; and sun lights in the tracer (an analytic plane under a sun, and the
//! extracted suns over the residual rendering like the original map).

mod support;

use envscope::image::{luminance, HdrImage};
use envscope::lights::{self, correlated_colour_temperature, detect, khr_lights_punctual};
use envscope::mapping::{equirect, resample, Layout};
use envscope::progress::Silent;
use envscope::scene::{LightDesc, Scene, SunDesc};
use envscope::stats::Statistics;
use envscope::trace::{LightStrategy, TraceOptions, Tracer};
use glam::DVec3;

const SUB: usize = 4;

/// Direction from elevation and azimuth in degrees (the report's conventions).
fn dir(elevation: f64, azimuth: f64) -> DVec3 {
    let (e, a) = (elevation.to_radians(), azimuth.to_radians());
    DVec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin())
}

fn sky(d: DVec3) -> [f32; 3] {
    if d.y >= 0.0 {
        let s = (0.4 + 0.6 * d.y) as f32;
        [0.6 * s, 0.8 * s, 1.0 * s]
    } else {
        [0.15, 0.12, 0.1]
    }
}

/// A map `w x h` of `background` plus a sun of `diameter` degrees at `centre` with peak
/// luminance-ish radiance `peak` (white, limb-darkened: I = 1 - 0.6 (1 - mu)), supersampled
/// 4x4 per texel so edge texels get their partial coverage. Returns the map and the sun's
/// power (luminance x sr it adds).
fn map_with_sun(
    w: usize,
    h: usize,
    centre: DVec3,
    diameter: f64,
    peak: f32,
    background: impl Fn(DVec3) -> [f32; 3] + Sync,
) -> (HdrImage, f64) {
    let cos_r = (0.5 * diameter).to_radians().cos();
    let r = (0.5 * diameter).to_radians();
    let added = |x: usize, y: usize| -> f64 {
        let mut s = 0.0;
        for j in 0..SUB {
            for i in 0..SUB {
                let u = (x as f64 + (i as f64 + 0.5) / SUB as f64) / w as f64;
                let v = (y as f64 + (j as f64 + 0.5) / SUB as f64) / h as f64;
                let d = equirect::uv_to_dir_f64(u, v);
                let c = d.dot(centre);
                if c >= cos_r {
                    let rho = c.clamp(-1.0, 1.0).acos() / r;
                    let mu = (1.0 - rho * rho).max(0.0).sqrt();
                    s += 1.0 - 0.6 * (1.0 - mu);
                }
            }
        }
        s / (SUB * SUB) as f64
    };
    let img = HdrImage::from_fn(w, h, |x, y| {
        let d = equirect::uv_to_dir_f64((x as f64 + 0.5) / w as f64, (y as f64 + 0.5) / h as f64);
        let b = background(d);
        let a = added(x, y) as f32 * peak;
        [b[0] + a, b[1] + a, b[2] + a]
    });
    let mut power = 0.0;
    for y in 0..h {
        let om = equirect::texel_solid_angle(w, h, y);
        for x in 0..w {
            power += added(x, y) * peak as f64 * om;
        }
    }
    (img, power)
}

fn angle_deg(a: [f64; 3], b: DVec3) -> f64 {
    DVec3::from(a).normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

fn cap(diameter: f64) -> f64 {
    2.0 * std::f64::consts::PI * (1.0 - (0.5 * diameter).to_radians().cos())
}

#[test]
fn a_clear_sky_has_one_sun_where_it_was_put() {
    let centre = dir(30.0, 40.0);
    let (img, power) = map_with_sun(512, 256, centre, 3.0, 5e4, sky);
    let det = detect(&img, Layout::Equirect);
    let r = &det.report;
    assert_eq!(r.lights.len(), 1, "one light: {:?}", r.lights);
    let l = &r.lights[0];
    let err = angle_deg(l.direction, centre);
    assert!(err < 0.5, "direction off by {err} deg");
    assert!((l.elevation_deg - 30.0).abs() < 0.5 && (l.azimuth_deg - 40.0).abs() < 0.5, "{l:?}");
    // The disk at its peak: the limb-darkened disk's mean is 0.8 of its centre.
    let true_omega = cap(3.0) * 0.8;
    let rel = l.solid_angle_sr / true_omega - 1.0;
    assert!(rel.abs() < 0.25, "solid angle {} vs {true_omega}: {rel:+.3}", l.solid_angle_sr);
    let true_share = power / r.total_power;
    assert!((l.power_share - true_share).abs() < 0.03, "share {} vs {true_share}", l.power_share);
    assert!(!l.clipped, "a peaked profile is not clipped");
    assert!(l.irradiance_share > l.power_share && l.irradiance_share < 1.0);
    assert!(l.cct_kelvin.is_some_and(|t| (t - 6504.0).abs() < 300.0), "white sun at D65: {:?}", l.cct_kelvin);
    assert!(r.dynamic_range_ev > 10.0, "{} EV", r.dynamic_range_ev);
}

#[test]
fn a_clipped_sun_is_flagged_with_its_plateau() {
    let centre = dir(45.0, -100.0);
    let (mut img, _) = map_with_sun(512, 256, centre, 4.0, 5e4, sky);
    for p in img.pixels_mut() {
        *p = p.map(|c| c.min(2000.0));
    }
    let det = detect(&img, Layout::Equirect);
    assert_eq!(det.report.lights.len(), 1);
    let l = &det.report.lights[0];
    assert!(l.clipped, "clipped: {l:?}");
    assert!((l.clip_value.unwrap() - 2000.0).abs() < 1.0);
    assert!(l.clipped_fraction > 0.3);
    let warn = det.report.clipping_warnings();
    assert!(warn[0].contains("clipped at 2000") && warn[0].contains("true strength is unknown"), "{warn:?}");
    assert!(angle_deg(l.direction, centre) < 0.5);
}

#[test]
fn two_softboxes_are_two_lights_and_an_overcast_sky_none() {
    let boxes = [(20.0, 30.0), (35.0, -120.0)];
    let img = HdrImage::from_fn(512, 256, |x, y| {
        let d = equirect::uv_to_dir_f64((x as f64 + 0.5) / 512.0, (y as f64 + 0.5) / 256.0);
        let el = d.y.asin().to_degrees();
        let az = d.z.atan2(d.x).to_degrees();
        for (i, &(e, a)) in boxes.iter().enumerate() {
            if (el - e).abs() < 6.0 && (az - a).abs() < 12.0 {
                let v = 40.0 + 20.0 * i as f32;
                return [v, v, v * 0.9];
            }
        }
        [0.05, 0.05, 0.05]
    });
    let r = detect(&img, Layout::Equirect).report;
    assert_eq!(r.lights.len(), 2, "{:?}", r.lights);
    for &(e, a) in &boxes {
        let hit = r.lights.iter().map(|l| angle_deg(l.direction, dir(e, a))).fold(f64::INFINITY, f64::min);
        assert!(hit < 0.5, "softbox at ({e}, {a}) found {hit} deg away");
    }
    let shares: f64 = r.lights.iter().map(|l| l.power_share).sum();
    assert!(shares > 0.7, "the boxes carry most of the power: {shares}");

    // Overcast: a smooth sky three times brighter at the zenith, a darker ground.
    let overcast = HdrImage::from_fn(512, 256, |x, y| {
        let d = equirect::uv_to_dir_f64((x as f64 + 0.5) / 512.0, (y as f64 + 0.5) / 256.0);
        let v = if d.y > 0.0 { 1.0 + 2.0 * d.y as f32 } else { 0.3 };
        [v, v, v]
    });
    let r = detect(&overcast, Layout::Equirect).report;
    assert!(r.lights.is_empty(), "overcast: {:?}", r.lights);
}

#[test]
fn suns_across_the_seam_and_at_the_pole_are_one_light_each() {
    for (name, centre) in [("seam", dir(10.0, 180.0)), ("pole", DVec3::Y), ("near pole", dir(88.5, 70.0))] {
        let (img, power) = map_with_sun(512, 256, centre, 5.0, 2e4, sky);
        let r = detect(&img, Layout::Equirect).report;
        assert_eq!(r.lights.len(), 1, "{name}: {:?}", r.lights);
        let l = &r.lights[0];
        let err = angle_deg(l.direction, centre);
        assert!(err < 0.5, "{name}: off by {err} deg");
        assert!((l.power_share - power / r.total_power).abs() < 0.03, "{name}: share {}", l.power_share);
        let rel = l.solid_angle_sr / (cap(5.0) * 0.8) - 1.0;
        assert!(rel.abs() < 0.25, "{name}: solid angle {rel:+.3}");
    }
}

#[test]
fn other_layouts_find_the_same_sun() {
    let centre = dir(25.0, 60.0);
    let (img, _) = map_with_sun(512, 256, centre, 4.0, 2e4, sky);
    let eq = detect(&img, Layout::Equirect).report;
    for layout in [Layout::CubeCross, Layout::Octahedral] {
        let (w, h) = layout.dims_for_size(128);
        let other = resample::resample(&img, Layout::Equirect, layout, w, h, None).unwrap();
        let r = detect(&other, layout).report;
        assert_eq!(r.lights.len(), 1, "{layout}: {:?}", r.lights);
        let l = &r.lights[0];
        assert!(angle_deg(l.direction, centre) < 0.5, "{layout}: {}", angle_deg(l.direction, centre));
        assert!((l.power_share - eq.lights[0].power_share).abs() < 0.03, "{layout}");
    }
}

#[test]
fn extraction_conserves_power_and_removes_the_light() {
    let centre = dir(30.0, 40.0);
    let (img, _) = map_with_sun(512, 256, centre, 3.0, 5e4, sky);
    let det = detect(&img, Layout::Equirect);
    let residual = det.residual(&img);
    let total = Statistics::of(&img, Layout::Equirect).total_power;
    let rest = Statistics::of(&residual, Layout::Equirect).total_power;
    let lights: f64 = det.report.lights.iter().map(|l| l.power).sum();
    let balance = (rest + lights) / total - 1.0;
    assert!(balance.abs() < 0.005, "residual + lights = total within 0.5%: {balance:+.2e}");
    assert!((det.report.residual_power / rest - 1.0).abs() < 1e-4);
    assert!(detect(&residual, Layout::Equirect).report.lights.is_empty(), "the residual has no light left");
    // Outside the light the map is untouched.
    let members: std::collections::HashSet<u32> = det.members.iter().flatten().copied().collect();
    for (i, (a, b)) in img.pixels().iter().zip(residual.pixels()).enumerate() {
        if !members.contains(&(i as u32)) {
            assert_eq!(a, b);
        }
    }
}

#[test]
fn stiff_maps_give_no_light_or_sensible_ones_and_never_panic() {
    let black = support::constant(64, 32, 0.0);
    let r = detect(&black, Layout::Equirect).report;
    assert!(r.lights.is_empty() && r.total_power == 0.0 && r.dynamic_range_ev == 0.0);
    let mut bad = support::gradient(64, 32);
    bad.set(3, 4, [f32::NAN, 1.0, 1.0]);
    bad.set(9, 9, [f32::INFINITY, 0.0, 0.0]);
    bad.set(20, 20, [-0.01, -5.0, 0.2]);
    bad.set(40, 10, [f32::NEG_INFINITY, 1.0, 1.0]);
    let r = detect(&bad, Layout::Equirect).report;
    for l in &r.lights {
        assert!(l.power.is_finite() && l.direction.iter().all(|c| c.is_finite()));
    }
    assert!(r.total_power.is_finite() && r.dynamic_range_ev.is_finite());
    let one = support::constant(1, 1, 3.0);
    assert!(detect(&one, Layout::Equirect).report.lights.is_empty());
    // 7x13 with a one-texel sun: one light at its texel, all finite.
    let odd = support::hot_texel(7, 13, 2, 5, 0.5, 1e6);
    let r = detect(&odd, Layout::Equirect).report;
    assert_eq!(r.lights.len(), 1);
    let l = &r.lights[0];
    let texel_dir = Layout::Equirect.texel_dir(7, 13, 2, 5).unwrap().as_dvec3();
    assert!(angle_deg(l.direction, texel_dir) < 0.01);
    assert!(l.power_share > 0.9 && l.power_share <= 1.0);
    assert!(l.solid_angle_sr > 0.0 && l.solid_angle_sr.is_finite());
}

#[test]
fn colour_temperature_follows_the_planckian_locus() {
    let (t, duv) = correlated_colour_temperature([1.0, 1.0, 1.0]).unwrap();
    assert!((t - 6504.0).abs() < 100.0 && duv.abs() < 0.005, "D65 white: {t} K, duv {duv}");
    // Warmer (more red) is lower, bluer is higher.
    let (warm, _) = correlated_colour_temperature([1.0, 0.6, 0.3]).unwrap();
    let (cool, _) = correlated_colour_temperature([0.8, 0.9, 1.2]).unwrap();
    assert!(warm < 4000.0 && cool > 8000.0, "{warm} {cool}");
    let (_, green) = correlated_colour_temperature([0.2, 1.0, 0.2]).unwrap();
    assert!(green.abs() > lights::DUV_LIMIT, "saturated green is off the locus: {green}");
    assert!(correlated_colour_temperature([0.0; 3]).is_none());
}

#[test]
fn the_gltf_fragment_points_each_light_and_carries_its_illuminance() {
    let centre = dir(30.0, 40.0);
    let (img, _) = map_with_sun(256, 128, centre, 4.0, 2e4, sky);
    let r = detect(&img, Layout::Equirect).report;
    let v = khr_lights_punctual(&r);
    let light = &v["extensions"]["KHR_lights_punctual"]["lights"][0];
    assert_eq!(light["type"], "directional");
    let color: Vec<f64> = light["color"].as_array().unwrap().iter().map(|c| c.as_f64().unwrap()).collect();
    assert!(color.iter().all(|c| (0.0..=1.0).contains(c)) && color.contains(&1.0));
    let q = &v["nodes"][0]["rotation"];
    let q = glam::DQuat::from_xyzw(
        q[0].as_f64().unwrap(),
        q[1].as_f64().unwrap(),
        q[2].as_f64().unwrap(),
        q[3].as_f64().unwrap(),
    );
    // The light shines along its node's -Z, away from the direction toward it.
    let travel = q * DVec3::NEG_Z;
    assert!(angle_deg(r.lights[0].direction, -travel) < 1e-6);
    let l = &r.lights[0];
    let intensity = light["intensity"].as_f64().unwrap();
    let lum_color = luminance([color[0] as f32, color[1] as f32, color[2] as f32]) as f64;
    // A small disk's illuminance at normal incidence is about its power.
    assert!((intensity * lum_color / l.power - 1.0).abs() < 0.01, "{} vs {}", intensity * lum_color, l.power);
    assert!(v["extras"]["unit_scale"].as_str().unwrap().contains("lux"));
}

fn plane_scene(suns: Vec<SunDesc>) -> Scene {
    let mut s = Scene::from_json_str(
        r#"{"camera": {"position": [0, 3, 0.001], "target": [0, 0, 0], "fov": 20},
            "image": {"width": 16, "height": 16}, "max_depth": 2,
            "ground": {"type": "disk", "center": [0, 0, 0], "radius": 100,
                       "material": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}}}"#,
    )
    .unwrap();
    s.lights = suns.into_iter().map(LightDesc::Sun).collect();
    s
}

#[test]
fn a_diffuse_plane_under_a_sun_is_lit_by_its_exact_irradiance() {
    // Irradiance of a uniform cap of half-angle a at angle t from the normal (fully above the
    // horizon): L pi sin^2(a) cos(t). The map is black, so the sun is all there is.
    let black = support::constant(16, 8, 0.0);
    for (strategy, diameter, spp) in [
        (LightStrategy::Mis, 1.0f64, 8),
        (LightStrategy::Env, 1.0, 8),
        (LightStrategy::Uniform, 0.53, 8),
        (LightStrategy::MisCompensated, 2.0, 8),
        (LightStrategy::Bsdf, 40.0, 1024),
    ] {
        let elevation: f64 = 50.0;
        let sun = SunDesc {
            direction: dir(elevation, 30.0).as_vec3().to_array(),
            angular_diameter_deg: diameter as f32,
            radiance: [1e4, 2e4, 3e4],
        };
        let s = plane_scene(vec![sun]);
        let r = Tracer::new(&s, &black, TraceOptions { strategy, ..Default::default() })
            .render(spp, 5, &Silent::default())
            .unwrap();
        let a = (0.5 * diameter).to_radians();
        let e = std::f64::consts::PI * a.sin().powi(2) * (90.0 - elevation).to_radians().cos();
        let m = r.mean_rgb();
        for k in 0..3 {
            let expect = 0.5 / std::f64::consts::PI * e * [1e4, 2e4, 3e4][k];
            let tol = if strategy == LightStrategy::Bsdf { 0.03 } else { 0.005 };
            assert!((m[k] / expect - 1.0).abs() < tol, "{strategy} channel {k}: {} vs {expect}", m[k]);
        }
        assert_eq!(r.non_finite_samples, 0);
    }
}

#[test]
fn each_sun_samples_its_cone_uniformly_with_an_exact_pdf() {
    let s = plane_scene(vec![
        SunDesc { direction: [0.3, 1.0, 0.2], angular_diameter_deg: 5.0, radiance: [1.0; 3] },
        SunDesc { direction: [0.32, 1.0, 0.2], angular_diameter_deg: 3.0, radiance: [5.0; 3] },
        SunDesc { direction: [-1.0, 0.1, 0.0], angular_diameter_deg: 0.01, radiance: [1e9; 3] },
    ]);
    let suns = envscope::trace::sun::SunLights::of_scene(&s);
    assert_eq!(suns.suns.len(), 3);
    let mut rng = envscope::sampling::rng_for(3, 0);
    use rand::Rng;
    for sun in &suns.suns {
        // A 0.01-degree sun keeps its solid angle: 2 pi (1 - cos a) with 1 - cos a ~ 7.6e-9.
        let want = std::f64::consts::TAU * (1.0 - (0.5 * 0.01f64).to_radians().cos());
        if sun.radiance.x > 1e8 {
            assert!((sun.solid_angle() as f64 / want - 1.0).abs() < 1e-3, "{} vs {want}", sun.solid_angle());
        }
        assert!(sun.pdf().is_finite() && sun.pdf() > 0.0);
        // Uniform in solid angle: 1 - cos(theta) is uniform on [0, 1 - cos a], so its mean is
        // half of that; every sample is inside the cone.
        let n = 20000;
        let mut mean = 0.0f64;
        for _ in 0..n {
            let d = sun.sample([rng.random::<f32>() * 0.999, rng.random::<f32>()]);
            assert!(sun.contains(d), "sample outside its cone");
            mean += 0.5 * (d - sun.dir).length_squared() as f64 / n as f64;
        }
        let half = 0.5 * sun.one_minus_cos as f64;
        assert!((mean / half - 1.0).abs() < 0.03, "mean 1 - cos {mean} vs {half}");
    }
    // Overlapping cones: eval adds both, and the weighted eval with weight 1 is eval.
    let d = suns.suns[1].dir;
    assert_eq!(suns.eval(d), suns.suns[0].radiance + suns.suns[1].radiance);
    assert_eq!(suns.eval_weighted(d, |_| 1.0), suns.eval(d));
    assert_eq!(suns.eval_weighted(d, |_| 0.0), glam::Vec3::ZERO);
    assert_eq!(suns.eval(-d), glam::Vec3::ZERO);
}

#[test]
fn the_residual_with_its_suns_renders_like_the_original_map() {
    let centre = dir(40.0, 120.0);
    let (img, _) = map_with_sun(256, 128, centre, 4.0, 1e4, sky);
    let det = detect(&img, Layout::Equirect);
    assert_eq!(det.report.lights.len(), 1);
    let residual = det.residual(&img);
    let mut original = Scene::builtin("balls").unwrap();
    original.image = envscope::scene::ImageSize { width: 32, height: 24 };
    original.max_depth = 3;
    let mut split = original.clone();
    split.lights = det.report.suns().into_iter().map(LightDesc::Sun).collect();
    let o = TraceOptions::default();
    let a_tracer = Tracer::new(&original, &img, o);
    let b_tracer = Tracer::new(&split, &residual, o);
    let k = 24;
    let a: Vec<HdrImage> = (0..k).map(|i| a_tracer.render(16, 10 + i, &Silent::default()).unwrap().image).collect();
    let b: Vec<HdrImage> = (0..k).map(|i| b_tracer.render(16, 500 + i, &Silent::default()).unwrap().image).collect();
    let (sa, sb) = (support::region_stats(&a), support::region_stats(&b));
    let (worst, sum_z2) = support::region_z(&sa, &sb, k as usize, |m| 1e-6 * m.abs().max(1e-6));
    let ((ma, va), (_, vb)) = (&sa, &sb);
    let image_means = |renders: &[HdrImage]| -> (f64, f64) {
        let m: Vec<f64> = renders
            .iter()
            .map(|img| {
                img.pixels().iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).sum::<f64>() / img.pixels().len() as f64
            })
            .collect();
        let mean = m.iter().sum::<f64>() / k as f64;
        let var = m.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k as f64 - 1.0);
        (mean, var)
    };
    let ((mean_a, var_a), (mean_b, var_b)) = (image_means(&a), image_means(&b));
    let z_mean = (mean_a - mean_b) / ((var_a + var_b) / k as f64).sqrt();
    eprintln!(
        "original vs residual + sun: image means {mean_a:.5} / {mean_b:.5} (z {z_mean:+.2}), worst region |z| {worst:.2}, sum z^2 {sum_z2:.1} over {} regions; variance of the image mean {:.3}x lower with the sun light, per region {:.3}x",
        ma.len(),
        var_a / var_b,
        va.iter().sum::<f64>() / vb.iter().sum::<f64>()
    );
    assert!(z_mean.abs() < 4.0, "image means {mean_a} vs {mean_b}: z {z_mean:.2}");
    assert!(worst < 5.0 && sum_z2 < 2.0 * ma.len() as f64, "worst |z| {worst:.2}, sum z^2 {sum_z2:.1}");
}
