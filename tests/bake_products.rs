//! Whole bakes: plan skipping, white furnace, mip 0, rough mips under a sun, file formats.

mod support;

use envscope::bake::plan::{plan, SceneNeeds};
use envscope::bake::prefilter::{bake_mip, reference, ChainSource, PrefilterSource};
use envscope::bake::run::{bake, export, BakeOptions};
use envscope::mapping::{resample, Layout};
use envscope::progress::Silent;
use serde_json::json;

fn small_opts() -> BakeOptions {
    BakeOptions {
        size: 16,
        samples: 32,
        lut_size: 16,
        lut_samples: 256,
        irradiance_size: 4,
        exr: true,
        dds: true,
        ..Default::default()
    }
}

#[test]
fn diffuse_only_scene_skips_specular_and_lut_files() {
    let scene = SceneNeeds::from_json(&json!({
        "camera": {"position": [0, 1, 4], "target": [0, 1, 0], "fov": 40.0},
        "image": {"width": 64, "height": 48},
        "max_depth": 3,
        "spheres": [{"center": [0, 1, 0], "radius": 1, "material": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}}],
        "ground": {"type": "disk", "center": [0, 0, 0], "radius": 10, "material": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}},
        "env": {"hide": true}}))
    .unwrap();
    let img = support::gradient(64, 32);
    let opts = small_opts();
    let baked = bake(&img, Layout::Equirect, Some(&scene), &opts, &Silent::default()).unwrap();
    assert!(baked.mips.iter().all(Option::is_none), "no specular mips for an all-diffuse scene");
    assert!(baked.lut.is_none() && baked.sh.is_some() && baked.irradiance.is_some());
    let dir = support::temp_dir();
    export(&baked, &envscope::bake::run::BakeSource::of(&img), dir.path(), &opts).unwrap();
    for absent in ["specular.ktx2", "brdf_lut.ktx2", "specular.dds", "specular_mip0.exr", "brdf_lut.exr"] {
        assert!(!dir.path().join(absent).exists(), "{absent} must not be written");
    }
    for present in ["irradiance.ktx2", "sh9.json", "plan.json", "irradiance.exr", "irradiance.dds"] {
        assert!(dir.path().join(present).exists(), "{present} missing");
    }
    let plan_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan.json")).unwrap()).unwrap();
    // EXT_lights_image_based requires specular images: no glTF, and the plan says why.
    assert!(!dir.path().join("ibl.gltf").exists());
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".png")));
    let why = plan_json["gltf"]["skipped"].as_str().unwrap();
    assert!(why.contains("specular"), "{why}");
    let entries = plan_json["plan"]["entries"].as_array().unwrap();
    let lut = entries.iter().find(|e| e["product"] == "brdf LUT").unwrap();
    assert_eq!(lut["needed"], false);
    assert_eq!(lut["reason"], "no glossy material");
    assert!(plan_json["products"].as_array().unwrap().iter().all(|p| p["seconds"].as_f64().is_some()));
}

#[test]
fn plan_keeps_only_the_neighbouring_roughness_levels() {
    let scene =
        SceneNeeds::from_json(&json!([{"type": "conductor", "roughness": 0.3}, {"type": "conductor", "alpha": 0.0}]))
            .unwrap();
    let p = plan(Some(&scene), 9);
    // roughness 0.3 sits at 0.3 * 8 = 2.4: mips 2 and 3; the mirror needs mip 0.
    assert_eq!(p.mips_needed, vec![0, 2, 3]);
    assert!(p.lut && !p.sh && !p.irradiance);
    let mip5 = p.entries.iter().find(|e| e.product == envscope::bake::plan::Product::SpecularMip(5)).unwrap();
    assert!(!mip5.needed && mip5.reason.contains("roughness"));
    // No scene: everything.
    let all = plan(None, 9);
    assert_eq!(all.mips_needed.len(), 9);
    assert!(all.lut && all.sh && all.irradiance);
    assert!(SceneNeeds::from_json(&json!([{"type": "plastic"}])).is_err());
}

#[test]
fn white_furnace_bake_is_constant() {
    let img = support::constant(64, 32, 0.75);
    let baked = bake(&img, Layout::Equirect, None, &small_opts(), &Silent::default()).unwrap();
    for mip in baked.mips.iter().flatten() {
        assert!(mip.strip.pixels().iter().all(|p| *p == [0.75; 3]), "mip {} not constant", mip.level);
    }
    let cube = baked.irradiance.unwrap();
    for p in cube.strip.pixels() {
        for &c in p {
            assert!((c as f64 - std::f64::consts::PI * 0.75).abs() < 1e-3);
        }
    }
}

/// Radiance x solid angle summed over an image.
fn power(img: &envscope::HdrImage, layout: Layout) -> f64 {
    let omegas = layout.texel_solid_angles(img.width(), img.height());
    img.pixels().iter().zip(&omegas).map(|(p, o)| envscope::luminance(*p) as f64 * o).sum()
}

#[test]
fn mip0_is_the_source_averaged_over_each_cube_texel() {
    // Splatting keeps the power to within the sub-texels' quantisation, also with a one-texel
    // sun, and each texel stays close to the supersampled box filter.
    for img in [support::gradient(64, 32), support::hot_texel(64, 32, 17, 9, 0.5, 3e4)] {
        let src = PrefilterSource::new(&img, Layout::Equirect);
        let chain = ChainSource::new(&src, 16);
        let mip = bake_mip(&chain, 0, 5, 8);
        let (p_src, p_mip) = (power(&img, Layout::Equirect), power(&mip.strip, Layout::CubeStrip));
        assert!((p_mip - p_src).abs() <= 0.01 * p_src, "power {p_mip} vs {p_src}");
        let boxed = resample::resample(&img, Layout::Equirect, Layout::CubeStrip, 96, 16, None).unwrap();
        let mean_rel: f64 = mip
            .strip
            .pixels()
            .iter()
            .zip(boxed.pixels())
            .map(|(a, b)| {
                ((envscope::luminance(*a) - envscope::luminance(*b)).abs() / envscope::luminance(*b).max(1e-6)) as f64
            })
            .sum::<f64>()
            / boxed.pixels().len() as f64;
        assert!(mean_rel < 0.02, "mean relative difference from the box filter {mean_rel}");
    }
}

#[test]
fn mip0_keeps_a_one_texel_suns_power() {
    // The sun's texel splits into 16 sub-texels that land on a few cube texels; dividing its
    // power by the solid angle those texels received (rather than their own) lost 7.4% of the
    // map's power here. The hot part now goes over exact solid angles: within 0.1%.
    let img = support::hot_texel(128, 64, 90, 20, 0.5, 3e4);
    let src = PrefilterSource::new(&img, Layout::Equirect);
    let chain = ChainSource::new(&src, 32);
    let mip = bake_mip(&chain, 0, 5, 8);
    let (p_src, p_mip) = (power(&img, Layout::Equirect), power(&mip.strip, Layout::CubeStrip));
    assert!((p_mip - p_src).abs() <= 1e-3 * p_src, "power {p_mip} vs {p_src}");
}

#[test]
fn rough_mips_under_a_sun_stay_within_bound_of_brute_force() {
    // A sun of 30000 over a dim sky: no texel of the rough mips more than 2% above the exact
    // value (no fireflies), and the mean within 1% (the sun is not lost). The hot texels are
    // mip 0's, which places the sun to within one of its texels, so texels with the sun within
    // 0.2 of their horizon (where that shift moves `cos` the most) are left out of the bound.
    let img = support::hot_texel(128, 64, 90, 20, 0.5, 30000.0);
    let src = PrefilterSource::new(&img, Layout::Equirect);
    let chain = ChainSource::new(&src, 64);
    let sun = Layout::Equirect.texel_dir(128, 64, 90, 20).unwrap();
    let mips = 7;
    // Levels whose lobe spans several mip-0 texels.
    for level in 3..mips {
        let mip = bake_mip(&chain, level, mips, 32);
        let alpha = mip.roughness * mip.roughness;
        let (w, h) = (mip.strip.width(), mip.strip.height());
        let (mut worst, mut mean) = (0.0f32, 0.0f64);
        for y in 0..h {
            for x in 0..w {
                let n = Layout::CubeStrip.texel_dir(w, h, x, y).unwrap();
                let want = envscope::luminance(reference(&img.sanitized().0, Layout::Equirect, n, alpha));
                let got = envscope::luminance(mip.strip.get(x, y));
                assert!(got.is_finite());
                if n.dot(sun).abs() > 0.2 {
                    worst = worst.max(got / want);
                }
                mean += ((got - want).abs() / want) as f64 / (w * h) as f64;
            }
        }
        assert!(worst <= 1.02, "mip {level} (roughness {}): a texel is {worst}x its brute-force value", mip.roughness);
        assert!(mean <= 0.01, "mip {level} (roughness {}): mean error {mean}", mip.roughness);
    }
}

#[test]
fn the_default_chain_reads_within_one_percent_as_an_engine_reads_it() {
    // The goal of the default chain: under a 3e4 sun, every level of roughness >= 0.2 read with
    // seamless bilinear lookups at random directions has a median error below 1% and no
    // direction off by 10%, against the brute-force sum over every source texel (here at
    // directions of another seed than the report's, so the check is independent of it).
    // A one-texel sun of 3.3e4 holding about half the power (as in a clear-sky HDRI), a sky
    // gradient and a checkered ground.
    let mut img = envscope::HdrImage::from_fn(512, 256, |x, y| {
        let v = (y as f32 + 0.5) / 256.0;
        let sky = if v < 0.5 { 0.4 + 0.6 * (1.0 - v) } else { 0.05 + 0.1 * ((x / 32 + y / 32) % 2) as f32 };
        [sky * 0.8, sky * 0.9, sky]
    });
    img.set(121, 61, [3.3e4, 3.0e4, 2.6e4]);
    let opts = BakeOptions { measure_errors: true, ..Default::default() };
    assert_eq!(opts.mip_count(), 5, "256 px faces down to 16 px");
    let baked = bake(&img, Layout::Equirect, None, &opts, &Silent::default()).unwrap();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let dirs: Vec<glam::Vec3> =
        (0..64).map(|_| envscope::sampling::warp::sample_uniform_sphere([uniform(), uniform()])).collect();
    let sanitized = img.sanitized().0;
    for (mip, report) in baked.mips.iter().flatten().zip(&baked.mip_errors).filter(|(m, _)| m.roughness >= 0.2) {
        let alpha = mip.roughness * mip.roughness;
        let mut errs: Vec<f32> = dirs
            .iter()
            .map(|&d| {
                let got = envscope::luminance(resample::sample_seamless_bilinear(&mip.strip, Layout::CubeStrip, d));
                let want = envscope::luminance(reference(&sanitized, Layout::Equirect, d, alpha));
                (got - want).abs() / want
            })
            .collect();
        errs.sort_by(f32::total_cmp);
        let (median, worst) = (errs[errs.len() / 2], errs[errs.len() - 1]);
        assert!(
            median < 0.01 && worst < 0.1,
            "level {} (roughness {}): median {median}, worst {worst}",
            mip.level,
            mip.roughness
        );
        assert!(
            report.lookup_median_relative_error < 0.01 && report.lookup_max_relative_error < 0.1,
            "the report of level {}: {report:?}",
            mip.level
        );
    }
}

#[test]
fn ktx2_and_dds_files_read_back() {
    let img = support::gradient(64, 32);
    let opts = small_opts();
    let baked = bake(&img, Layout::Equirect, None, &opts, &Silent::default()).unwrap();
    let dir = support::temp_dir();
    export(&baked, &envscope::bake::run::BakeSource::of(&img), dir.path(), &opts).unwrap();
    let bytes = std::fs::read(dir.path().join("specular.ktx2")).unwrap();
    let reader = ktx2::Reader::new(&bytes[..]).expect("valid KTX2");
    let header = reader.header();
    assert_eq!(header.format, ktx2::Format::new(97));
    assert_eq!((header.pixel_width, header.pixel_height, header.face_count), (16, 16, 6));
    assert_eq!(header.level_count as usize, opts.mip_count());
    let levels: Vec<_> = reader.levels().collect();
    for (m, level) in levels.iter().enumerate() {
        let s = (16usize >> m).max(1);
        assert_eq!(level.data.len(), 6 * s * s * 8, "level {m} size");
    }
    // Level 0, face +X, texel (0, 0) holds mip 0's first texel as half floats.
    let mip0 = baked.mips[0].as_ref().unwrap();
    let r = half::f16::from_le_bytes([levels[0].data[0], levels[0].data[1]]).to_f32();
    assert!((r - mip0.strip.get(0, 0)[0]).abs() <= 1e-3 * r.abs().max(1.0));
    let kv: Vec<_> = reader.key_value_data().map(|(k, _)| k.to_string()).collect();
    assert!(kv.contains(&"KTXorientation".to_string()) && kv.contains(&"envscope:roughness-per-level".to_string()));
    let lut = std::fs::read(dir.path().join("brdf_lut.ktx2")).unwrap();
    let lut_reader = ktx2::Reader::new(&lut[..]).unwrap();
    assert_eq!(lut_reader.header().format, ktx2::Format::new(83));
    assert!(lut_reader
        .key_value_data()
        .any(|(k, v)| k == "envscope:axes" && String::from_utf8_lossy(v).contains("row j = 0")));
    let dds = std::fs::read(dir.path().join("specular.dds")).unwrap();
    assert_eq!(&dds[..4], b"DDS ");
    let texels: usize = (0..opts.mip_count()).map(|m| (16usize >> m).max(1).pow(2)).sum();
    assert_eq!(dds.len(), 4 + 124 + 20 + 6 * texels * 8);
    let sh: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("sh9.json")).unwrap()).unwrap();
    assert_eq!(sh["irradiance_coefficients"].as_array().unwrap().len(), 9);
}

/// The glTF image-based light: a complete asset that names only files that exist, one square
/// power-of-two RGBD PNG per face per level down to roughness 1, read back (RGBD decoded, the
/// extension's flip undone) within RGBD's stated bound of the baked faces, and each PNG's top
/// row the face's bottom row.
#[test]
fn gltf_ibl_is_complete_and_its_rgbd_faces_read_back_within_the_bound() {
    use envscope::bake::gltf::{read_face, rgbd_error_bound, RGBD_MAX};
    // A sun well above RGBD's range, and a map with no symmetry (so a missing or wrong flip
    // is caught).
    let mut img = support::gradient(64, 32);
    for (i, p) in img.pixels_mut().iter_mut().enumerate() {
        p[0] += (i % 7) as f32 * 0.3;
    }
    img.pixels_mut()[10 * 64 + 40] = [2.0e4, 1.8e4, 1.5e4];
    let opts = small_opts();
    let baked = bake(&img, Layout::Equirect, None, &opts, &Silent::default()).unwrap();
    let dir = support::temp_dir();
    let out = export(&baked, &envscope::bake::run::BakeSource::of(&img), dir.path(), &opts).unwrap();
    let gltf: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("ibl.gltf")).unwrap()).unwrap();
    assert_eq!(gltf["asset"]["version"], "2.0");
    assert_eq!(gltf["extensionsUsed"], json!(["EXT_lights_image_based"]));
    let scene = gltf["scene"].as_u64().unwrap() as usize;
    assert_eq!(gltf["scenes"][scene]["extensions"]["EXT_lights_image_based"]["light"], 0);
    let light = &gltf["extensions"]["EXT_lights_image_based"]["lights"][0];
    assert_eq!(light["specularImageSize"], 16);
    let sh = baked.sh.as_ref().unwrap().irradiance_coefficients();
    let coefficients = light["irradianceCoefficients"].as_array().unwrap();
    assert_eq!(coefficients.len(), 9);
    for (c, want) in coefficients.iter().zip(sh) {
        for (v, w) in c.as_array().unwrap().iter().zip(want) {
            assert!((v.as_f64().unwrap() - w).abs() <= 1e-12 * w.abs().max(1.0), "{c} vs {want:?}");
        }
    }
    let levels = light["specularImages"].as_array().unwrap();
    assert_eq!(levels.len(), opts.mip_count());
    // The last level is the chain's roughness 1.
    assert_eq!(baked.mips.last().unwrap().as_ref().unwrap().roughness, 1.0);
    let images = gltf["images"].as_array().unwrap();
    let mut checked = 0;
    for (m, level) in levels.iter().enumerate() {
        let faces = resample::split_faces(&baked.mips[m].as_ref().unwrap().strip, Layout::CubeStrip).unwrap();
        let refs = level.as_array().unwrap();
        assert_eq!(refs.len(), 6);
        for (f, r) in refs.iter().enumerate() {
            let image = &images[r.as_u64().unwrap() as usize];
            assert_eq!(image["mimeType"], "image/png");
            let path = dir.path().join(image["uri"].as_str().unwrap());
            let png = image::open(&path).unwrap();
            assert_eq!(png.color(), image::ColorType::Rgba8, "RGBD needs 4 channels: {}", path.display());
            assert_eq!((png.width() as usize, png.height() as usize), (16 >> m, 16 >> m));
            let rgba = png.to_rgba8();
            let n = 16u32 >> m;
            for x in 0..n {
                let want = envscope::bake::gltf::rgbd_encode(faces[f].get(x as usize, (n - 1) as usize)).0;
                assert_eq!(
                    rgba.get_pixel(x, 0).0,
                    want,
                    "level {m} face {f}: the PNG's top row is the face's bottom row"
                );
            }
            let back = read_face(&path).unwrap();
            for (p, q) in faces[f].pixels().iter().zip(back.pixels()) {
                let top = p[0].max(p[1]).max(p[2]);
                if top > RGBD_MAX {
                    assert!(q.iter().all(|v| *v <= RGBD_MAX + 1e-3));
                    continue;
                }
                let bound = rgbd_error_bound(top) * top * 1.01 + 1e-9;
                for i in 0..3 {
                    assert!((q[i] - p[i]).abs() <= bound, "level {m} face {f}: {p:?} read back as {q:?}");
                }
                checked += 1;
            }
        }
    }
    assert_eq!(images.len(), 6 * levels.len());
    assert!(checked > 1500, "{checked} texels checked");
    // The report counts the sun it clamped and times the encode.
    let report = match out.gltf.unwrap() {
        envscope::bake::run::GltfOutcome::Written(r) => r,
        other => panic!("{other:?}"),
    };
    assert!(report.clamped_texels >= 1 && report.clamped_power_share > 0.0 && report.brightest > RGBD_MAX);
    assert!(report.mean_relative_error < 0.01 && report.encode_seconds > 0.0, "{report:?}");
}

/// A chain the plan cut short (only some roughness levels) maps unevenly to roughness, so it
/// is not written as glTF; the plan says why.
#[test]
fn gltf_ibl_is_not_written_for_a_partial_chain() {
    let scene = SceneNeeds::from_json(&json!([{"type": "conductor", "roughness": 0.3}, {"type": "diffuse"}])).unwrap();
    let img = support::gradient(64, 32);
    let opts = small_opts();
    let baked = bake(&img, Layout::Equirect, Some(&scene), &opts, &Silent::default()).unwrap();
    assert!(baked.mips.iter().any(Option::is_none));
    let dir = support::temp_dir();
    export(&baked, &envscope::bake::run::BakeSource::of(&img), dir.path(), &opts).unwrap();
    assert!(!dir.path().join("ibl.gltf").exists());
    let plan_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan.json")).unwrap()).unwrap();
    assert!(plan_json["gltf"]["skipped"].as_str().unwrap().contains("skipped level"), "{}", plan_json["gltf"]);
}

#[test]
fn cli_bakes_a_folder_into_one_subfolder_per_map() {
    let dir = support::temp_dir();
    let maps = dir.path().join("maps");
    std::fs::create_dir(&maps).unwrap();
    for name in ["a", "b"] {
        envscope::io::save(maps.join(format!("{name}.exr")), &support::gradient(32, 16), &Default::default()).unwrap();
    }
    let out = dir.path().join("out");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args(["bake"])
        .arg(&maps)
        .arg("--out")
        .arg(&out)
        .args(["--size", "8", "--samples", "8", "--lut-size", "8"])
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    for name in ["a", "b"] {
        for f in ["specular.ktx2", "irradiance.ktx2", "brdf_lut.ktx2", "sh9.json", "plan.json"] {
            assert!(out.join(name).join(f).exists(), "{name}/{f}");
        }
    }
}

/// A 256 x 128 sky with a 4-degree uniform sun of 2e3 at (elevation 35, azimuth 70).
fn disk_sun_map() -> envscope::image::HdrImage {
    let (e, a) = (35f64.to_radians(), 70f64.to_radians());
    let c = glam::DVec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin());
    let cos_r = 2f64.to_radians().cos();
    envscope::image::HdrImage::from_fn(256, 128, |x, y| {
        // 4x4 sub-points so the disk's edge texels get their share.
        let mut sun = 0.0;
        for j in 0..4 {
            for i in 0..4 {
                let d = envscope::mapping::equirect::uv_to_dir_f64(
                    (x as f64 + (i as f64 + 0.5) / 4.0) / 256.0,
                    (y as f64 + (j as f64 + 0.5) / 4.0) / 128.0,
                );
                sun += (d.dot(c) >= cos_r) as u32 as f32 / 16.0;
            }
        }
        let d = envscope::mapping::equirect::uv_to_dir_f64((x as f64 + 0.5) / 256.0, (y as f64 + 0.5) / 128.0);
        let sky = if d.y > 0.0 { 0.4 + 0.6 * d.y as f32 } else { 0.2 };
        [sky + 2e3 * sun, sky + 1.8e3 * sun, sky + 1.5e3 * sun]
    })
}

#[test]
fn split_lights_bakes_the_residual_and_adds_the_sun_exactly() {
    let img = disk_sun_map();
    let opts =
        BakeOptions { size: 32, samples: 32, lut_size: 16, lut_samples: 256, irradiance_size: 8, ..Default::default() };
    let plain =
        bake(&img, Layout::Equirect, None, &BakeOptions { measure_errors: true, ..opts.clone() }, &Silent::default())
            .unwrap();
    let split = bake(
        &img,
        Layout::Equirect,
        None,
        &BakeOptions { measure_errors: true, split_lights: true, ..opts.clone() },
        &Silent::default(),
    )
    .unwrap();
    let s = split.split_lights.as_ref().expect("split lights report");
    assert_eq!(s.suns.len(), 1, "{}", s.note);
    assert!((s.suns[0].angular_diameter_deg - 4.0).abs() < 1.0, "{}", s.suns[0].angular_diameter_deg);
    assert!(s.power_share > 0.5);
    // Every level, read as an engine reads it, is as close to the original map's brute force
    // as the plain bake's (the sun is a disk in both; small faces limit both alike).
    for (p, q) in plain.mip_errors.iter().zip(&split.mip_errors) {
        assert_eq!(p.level, q.level);
        if q.roughness >= 0.25 {
            assert!(
                q.lookup_median_relative_error <= 1.25 * p.lookup_median_relative_error + 0.002,
                "level {}: split {:.4} vs plain {:.4}",
                q.level,
                q.lookup_median_relative_error,
                p.lookup_median_relative_error
            );
        }
    }
    // Mip 0 keeps the power; the irradiance matches the plain bake's.
    let power = |m: &envscope::bake::prefilter::Mip| {
        let om = Layout::CubeStrip.texel_solid_angles(m.strip.width(), m.strip.height());
        m.strip.pixels().iter().zip(&om).map(|(p, o)| envscope::luminance(*p) as f64 * o).sum::<f64>()
    };
    let (p0, s0) = (plain.mips[0].as_ref().unwrap(), split.mips[0].as_ref().unwrap());
    assert!((power(s0) / power(p0) - 1.0).abs() < 0.01, "{} vs {}", power(s0), power(p0));
    for d in envscope::bake::sh::fibonacci_sphere(32) {
        let (a, b) = (plain.irradiance.as_ref().unwrap().lookup(d), split.irradiance.as_ref().unwrap().lookup(d));
        let (ya, yb) = (envscope::luminance(a), envscope::luminance(b));
        assert!((yb / ya - 1.0).abs() < 0.02, "irradiance at {d}: {yb} vs {ya}");
        let (a, b) = (plain.sh.as_ref().unwrap().irradiance(d), split.sh.as_ref().unwrap().irradiance(d));
        assert!((envscope::luminance(b) / envscope::luminance(a) - 1.0).abs() < 0.02);
    }
    // A map with no light bakes as it is and says so.
    let flat = support::gradient(64, 32);
    let b =
        bake(&flat, Layout::Equirect, None, &BakeOptions { split_lights: true, ..opts }, &Silent::default()).unwrap();
    assert!(b.split_lights.unwrap().note.contains("no light"));
}
