//! Whole bakes: plan skipping, white furnace, mip 0, rough mips under a sun, file formats.

mod support;

use envscope::bake::plan::{plan, SceneNeeds};
use envscope::bake::prefilter::{bake_mip, reference, PrefilterSource};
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
    for present in ["irradiance.ktx2", "sh9.json", "plan.json", "irradiance.exr", "irradiance.dds", "gltf_ibl.json"] {
        assert!(dir.path().join(present).exists(), "{present} missing");
    }
    let plan_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan.json")).unwrap()).unwrap();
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

#[test]
fn mip0_is_the_resampled_source() {
    let img = support::gradient(64, 32);
    let src = PrefilterSource::new(&img, Layout::Equirect);
    let mip = bake_mip(&src, 16, 0, 5, 8);
    let expect = resample::resample(&img, Layout::Equirect, Layout::CubeStrip, 96, 16, None).unwrap();
    assert_eq!(mip.strip, expect);
}

#[test]
fn rough_mips_under_a_sun_stay_within_bound_of_brute_force() {
    // A sun of 30000 over a dim sky: every texel of the rough mips within 2% of the exact value.
    let img = support::hot_texel(128, 64, 90, 20, 0.5, 30000.0);
    let src = PrefilterSource::new(&img, Layout::Equirect);
    let mips = 6;
    for level in 3..mips {
        let mip = bake_mip(&src, 32, level, mips, 32);
        let alpha = mip.roughness * mip.roughness;
        let (w, h) = (mip.strip.width(), mip.strip.height());
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let n = Layout::CubeStrip.texel_dir(w, h, x, y).unwrap();
                let want = envscope::luminance(reference(&img.sanitized().0, Layout::Equirect, n, alpha));
                let got = envscope::luminance(mip.strip.get(x, y));
                assert!(got.is_finite());
                worst = worst.max(got / want);
            }
        }
        assert!(worst <= 1.02, "mip {level} (roughness {}): a texel is {worst}x its brute-force value", mip.roughness);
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
    let gltf: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("gltf_ibl.json")).unwrap()).unwrap();
    let light = &gltf["extensions"]["EXT_lights_image_based"]["lights"][0];
    assert_eq!(light["specularImages"].as_array().unwrap().len(), opts.mip_count());
    assert_eq!(light["irradianceCoefficients"].as_array().unwrap().len(), 9);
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
