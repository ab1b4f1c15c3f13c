//! The CLI contract: `info --json` keys, `convert` layouts and naming, exit codes.

mod support;

use envscope::io::{self, SaveOptions};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn envscope(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_envscope")).args(args).output().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn info_json(path: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["info", p(path), "--json"];
    args.extend_from_slice(extra);
    serde_json::from_str(&ok(&envscope(&args))).unwrap()
}

#[test]
fn info_json_has_the_contract_keys() {
    let dir = support::temp_dir();
    let path = dir.path().join("c.exr");
    let mut img = support::constant(64, 32, 2.0);
    img.set(10, 5, [100.0, 50.0, 10.0]);
    img.set(0, 0, [f32::NAN, 0.0, 0.0]);
    img.set(1, 0, [-1.0, 0.0, 0.0]);
    io::save(&path, &img, &SaveOptions::default()).unwrap();
    let v = info_json(&path, &[]);
    for key in [
        "width",
        "height",
        "layout",
        "channels",
        "min",
        "max",
        "mean_luminance",
        "total_power",
        "brightest",
        "nan_texels",
        "inf_texels",
        "negative_texels",
        "ldr",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}: {v}");
    }
    assert_eq!(v["width"], 64);
    assert_eq!(v["height"], 32);
    assert_eq!(v["layout"], "equirect");
    assert_eq!(v["channels"], "RGB half");
    assert_eq!(v["ldr"], false);
    assert_eq!(v["nan_texels"], 1);
    assert_eq!(v["negative_texels"], 1);
    assert_eq!(v["inf_texels"], 0);
    let b = &v["brightest"];
    assert_eq!((b["x"].as_u64(), b["y"].as_u64()), (Some(10), Some(5)));
    assert_eq!(b["direction"].as_array().unwrap().len(), 3);
    assert_eq!(b["value"][0].as_f64(), Some(100.0));
    assert!(v["total_power"].as_f64().unwrap() > 4.0 * std::f64::consts::PI * 1.9);
}

#[test]
fn info_text_and_ldr_flag() {
    let dir = support::temp_dir();
    let path = dir.path().join("l.png");
    io::save(&path, &support::gradient(16, 8), &SaveOptions::default()).unwrap();
    assert_eq!(info_json(&path, &[])["ldr"], true);
    let text = ok(&envscope(&["info", p(&path)]));
    assert!(text.contains("total power"), "{text}");
}

#[test]
fn convert_cube_faces_and_back_preserves_power() {
    let dir = support::temp_dir();
    let src = dir.path().join("sky.exr");
    io::save(&src, &io::load_default().image.sanitized().0, &SaveOptions::default()).unwrap();
    let p0 = info_json(&src, &[])["total_power"].as_f64().unwrap();
    let out = dir.path().join("faces.exr");
    ok(&envscope(&["convert", p(&src), p(&out), "--to", "cube-faces", "--size", "128"]));
    for s in ["px", "nx", "py", "ny", "pz", "nz"] {
        let f = dir.path().join(format!("faces_{s}.exr"));
        let v = info_json(&f, &[]);
        assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(128), Some(128)), "{s}");
    }
    let back = dir.path().join("back.hdr");
    ok(&envscope(&[
        "convert",
        p(&dir.path().join("faces_pz.exr")),
        p(&back),
        "--layout",
        "cube-faces",
        "--to",
        "equirect",
        "--size",
        "512",
    ]));
    let v = info_json(&back, &[]);
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(512), Some(256)));
    let p1 = v["total_power"].as_f64().unwrap();
    assert!(support::rel_err(p1, p0) < 0.01, "power {p1} vs {p0}");
}

#[test]
fn convert_every_target_layout() {
    let dir = support::temp_dir();
    let src = dir.path().join("g.exr");
    io::save(&src, &support::gradient(128, 64), &SaveOptions::default()).unwrap();
    for (to, w, h) in [
        ("equirect", 64, 32),
        ("cube-cross", 64, 48),
        ("cube-vcross", 48, 64),
        ("octahedral", 32, 32),
        ("equal-area", 32, 32),
    ] {
        let size = if to.starts_with("cube") {
            "16"
        } else if to == "equirect" {
            "64"
        } else {
            "32"
        };
        let out = dir.path().join(format!("{to}.exr"));
        ok(&envscope(&["convert", p(&src), p(&out), "--to", to, "--size", size]));
        let layout_args = ["--layout", to];
        let v = info_json(&out, if to == "octahedral" || to == "equal-area" { &layout_args[..] } else { &[] });
        assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(w), Some(h)), "{to}");
        let expect_layout = if to == "equirect" { "equirect".to_string() } else { to.to_string() };
        assert_eq!(v["layout"], expect_layout.as_str());
    }
    // PNG preview with a tone map and exposure.
    let png = dir.path().join("preview.png");
    ok(&envscope(&["convert", p(&src), p(&png), "--to", "equirect", "--tonemap", "aces", "--exposure", "-1"]));
    assert!(io::load(&png, &io::Limits::default()).unwrap().ldr);
}

#[test]
fn octahedral_input_needs_square() {
    let dir = support::temp_dir();
    let src = dir.path().join("g.exr");
    io::save(&src, &support::gradient(64, 32), &SaveOptions::default()).unwrap();
    let out = envscope(&["info", p(&src), "--layout", "octahedral"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("square"), "{err}");
}

#[test]
fn help_lists_the_subcommands() {
    let text = ok(&envscope(&["--help"]));
    for cmd in ["view", "info", "convert", "sample", "bake", "render", "converge", "compare", "bench"] {
        assert!(text.contains(cmd), "--help lacks {cmd}: {text}");
    }
    // Without the app (core-only build) no arguments print the same help.
    #[cfg(not(feature = "gui"))]
    assert!(ok(&envscope(&[])).contains("convert"));
}

#[cfg(feature = "gui")]
#[test]
fn the_app_refuses_a_missing_file_before_opening_a_window() {
    let out = envscope(&["no-such-map.exr"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-map.exr"));
    let out = envscope(&["--panel", "mirrors", "--screenshot", "x.png"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("mirrors") && err.contains("convergence"), "{err}");
}

#[test]
fn bad_arguments_exit_nonzero() {
    let out = envscope(&["convert", "a.exr", "b.exr", "--to", "sphere"]);
    assert!(!out.status.success());
}

#[test]
fn sample_csv_chi2_json_and_pdf_exr() {
    let dir = support::temp_dir();
    let src = dir.path().join("g.exr");
    let mut img = support::gradient(64, 32);
    img.set(40, 10, [200.0; 3]);
    io::save(&src, &img, &SaveOptions::default()).unwrap();
    for strategy in ["env", "env-classic", "env-compensated", "uniform"] {
        let v: Value = serde_json::from_str(&ok(&envscope(&[
            "sample",
            p(&src),
            "--strategy",
            strategy,
            "--n",
            "200000",
            "--seed",
            "3",
            "--chi2",
            "--json",
        ])))
        .unwrap();
        for key in ["strategy", "n", "chi2", "dof", "p_value", "pass"] {
            assert!(v.get(key).is_some(), "{strategy}: missing {key}: {v}");
        }
        assert_eq!(v["strategy"], strategy);
        assert_eq!(v["n"], 200000);
        assert_eq!(v["pass"], true, "{v}");
    }
    let csv = dir.path().join("s.csv");
    ok(&envscope(&["sample", p(&src), "--n", "1000", "--out", p(&csv)]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,z,pdf,u,v"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 1000);
    for r in &rows {
        let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        assert!((len - 1.0).abs() < 1e-4 && r[3] > 0.0 && (0.0..=1.0).contains(&r[4]) && (0.0..=1.0).contains(&r[5]));
    }
    // Same seed, same samples.
    let csv2 = dir.path().join("s2.csv");
    ok(&envscope(&["sample", p(&src), "--n", "1000", "--out", p(&csv2)]));
    assert_eq!(std::fs::read(&csv).unwrap(), std::fs::read(&csv2).unwrap());

    let pdf = dir.path().join("pdf.exr");
    ok(&envscope(&["pdf", p(&src), "--strategy", "env", "--out", p(&pdf)]));
    let l = io::load(&pdf, &io::Limits::default()).unwrap();
    assert_eq!((l.image.width(), l.image.height()), (64, 32));
    // The pdf integrates to 1 over the equirect grid's solid angles.
    let total: f64 = (0..32)
        .flat_map(|y| (0..64).map(move |x| (x, y)))
        .map(|(x, y)| l.image.get(x, y)[0] as f64 * envscope::mapping::equirect::texel_solid_angle(64, 32, y))
        .sum();
    assert!((total - 1.0).abs() < 1e-4, "{total}");
    // The hot texel holds the highest pdf.
    let (mut best, mut at) = (0.0, (0, 0));
    for y in 0..32 {
        for x in 0..64 {
            if l.image.get(x, y)[0] > best {
                best = l.image.get(x, y)[0];
                at = (x, y);
            }
        }
    }
    assert_eq!(at, (40, 10));
}

#[test]
fn sample_reports_fallback_for_black_map() {
    let dir = support::temp_dir();
    let src = dir.path().join("black.hdr");
    io::save(&src, &support::constant(16, 8, 0.0), &SaveOptions::default()).unwrap();
    let out = envscope(&["sample", p(&src), "--n", "100"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("all-black"));
}

fn small_scene(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(format!("{}/assets/scenes/balls.json", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    v["image"] = serde_json::json!({"width": 24, "height": 18});
    let path = dir.join("small.json");
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

#[test]
fn render_writes_float_exr_and_json() {
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let hdri = dir.path().join("sky.exr");
    io::save(&hdri, &support::gradient(64, 32), &SaveOptions::default()).unwrap();
    let out = dir.path().join("r.exr");
    let text = ok(&envscope(&[
        "render",
        "--scene",
        p(&scene),
        "--hdri",
        p(&hdri),
        "--spp",
        "4",
        "--strategy",
        "mis",
        "--seed",
        "3",
        "--out",
        p(&out),
        "--threads",
        "2",
        "--json",
    ]));
    let v: Value = serde_json::from_str(&text).unwrap();
    for key in ["spp", "seconds", "samples_per_second", "mean"] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["spp"], 4);
    assert_eq!(v["sampler"], "independent");
    // The Sobol' sampler: same keys, the same image size, a mean near the independent one.
    let sobol_out = dir.path().join("sobol.exr");
    let sobol: Value = serde_json::from_str(&ok(&envscope(&[
        "render",
        "--scene",
        p(&scene),
        "--hdri",
        p(&hdri),
        "--spp",
        "4",
        "--sampler",
        "sobol",
        "--out",
        p(&sobol_out),
        "--json",
    ])))
    .unwrap();
    assert_eq!(sobol["sampler"], "sobol");
    let (a, b) = (v["mean"].as_f64().unwrap(), sobol["mean"].as_f64().unwrap());
    assert!((a - b).abs() < 0.05 * a, "means {a} vs {b}");
    let bad = envscope(&["render", "--scene", p(&scene), "--spp", "1", "--sampler", "halton", "--out", p(&sobol_out)]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("independent or sobol"));
    let img = io::load(&out, &io::Limits::default()).unwrap();
    assert_eq!((img.image.width(), img.image.height()), (24, 18));
    assert!(img.channels.contains("float"), "{}", img.channels);
    let mean: f64 = img.image.pixels().iter().map(|p| (p[0] + p[1] + p[2]) as f64 / 3.0).sum::<f64>() / (24.0 * 18.0);
    assert!((mean - v["mean"].as_f64().unwrap()).abs() < 1e-5);
    // Split-sum through a bake folder.
    let bake_dir = dir.path().join("bake");
    ok(&envscope(&[
        "bake",
        p(&hdri),
        "--out",
        p(&bake_dir),
        "--scene",
        p(&scene),
        "--size",
        "16",
        "--samples",
        "16",
        "--lut-size",
        "32",
    ]));
    let ss = dir.path().join("ss.exr");
    let text = ok(&envscope(&[
        "render",
        "--scene",
        p(&scene),
        "--hdri",
        p(&hdri),
        "--spp",
        "2",
        "--shading",
        "split-sum",
        "--bake",
        p(&bake_dir),
        "--out",
        p(&ss),
        "--json",
    ]));
    let v: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["shading"], "split-sum");
    // compare: JSON metrics and a heatmap the size of the image.
    let heat = dir.path().join("diff.png");
    let text = ok(&envscope(&["compare", p(&ss), p(&out), "--json", "--heatmap", p(&heat)]));
    let c: Value = serde_json::from_str(&text).unwrap();
    for key in ["rmse", "relmse", "mean_abs_error", "max_abs_error"] {
        assert!(c[key].as_f64().unwrap() > 0.0, "{key}: {c}");
    }
    let png = image::open(&heat).unwrap();
    assert_eq!((png.width(), png.height()), (24, 18));
}

#[test]
fn converge_reports_rows_csv_and_plot() {
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let report = dir.path().join("report.json");
    let csv = dir.path().join("rows.csv");
    let plot = dir.path().join("plot.png");
    ok(&envscope(&[
        "converge",
        "--scene",
        p(&scene),
        "--strategies",
        "bsdf,mis",
        "--samplers",
        "independent,sobol",
        "--reference-spp",
        "64",
        "--max-seconds",
        "0.05",
        "--max-spp",
        "64",
        "--out",
        p(&report),
        "--csv",
        p(&csv),
        "--plot",
        p(&plot),
    ]));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert!(rows.len() >= 2);
    for r in rows {
        for key in ["strategy", "sampler", "spp", "seconds", "rmse", "relmse"] {
            assert!(r.get(key).is_some(), "row lacks {key}: {r}");
        }
        assert!(r["relmse"].as_f64().unwrap() > 0.0);
    }
    assert!(rows.iter().any(|r| r["strategy"] == "bsdf") && rows.iter().any(|r| r["strategy"] == "mis"));
    assert!(rows.iter().any(|r| r["strategy"] == "mis" && r["sampler"] == "sobol"));
    assert_eq!(v["strategies"].as_array().unwrap().len(), 4, "each strategy under each sampler");
    assert!(v["reference"]["noise_relmse"].as_f64().unwrap() > 0.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("strategy,sampler,spp,seconds,rmse,relmse"));
    assert_eq!(text.lines().count(), rows.len() + 1);
    let img = image::open(&plot).unwrap().to_rgb8();
    let coloured = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(coloured > 1000, "plot looks blank ({coloured} non-white pixels)");
}

#[test]
fn render_errors_name_the_file() {
    let dir = support::temp_dir();
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"camera": {"position": [0,0,0], "target": [0,0,0], "fov": 40}, "image": {"width": 4, "height": 4}, "max_depth": 2}"#).unwrap();
    let out = envscope(&["render", "--scene", p(&bad), "--spp", "1"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("camera.position equals camera.target"), "{err}");
    let scene = small_scene(dir.path());
    let out =
        envscope(&["render", "--scene", p(&scene), "--shading", "split-sum", "--bake", p(&dir.path().join("nope"))]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));
}

#[cfg(feature = "gpu")]
#[test]
fn render_on_the_gpu_prints_the_same_json() {
    if envscope::gpu::Context::new().is_err() && std::env::var_os("ENVSCOPE_REQUIRE_GPU").is_none() {
        eprintln!("skipping: no GPU adapter");
        return;
    }
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let out = dir.path().join("g.exr");
    let text =
        ok(&envscope(&["render", "--scene", p(&scene), "--device", "gpu", "--spp", "8", "--out", p(&out), "--json"]));
    let v: Value = serde_json::from_str(&text).unwrap();
    for key in ["spp", "seconds", "samples_per_second", "mean", "device"] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    let cpu: Value =
        serde_json::from_str(&ok(&envscope(&["render", "--scene", p(&scene), "--spp", "64", "--json"]))).unwrap();
    let (g, c) = (v["mean"].as_f64().unwrap(), cpu["mean"].as_f64().unwrap());
    assert!((g - c).abs() < 0.1 * c, "GPU mean {g} vs CPU {c}");
    assert!(io::load(&out, &io::Limits::default()).is_ok());
}

#[test]
fn lights_finds_the_sun_and_extracts_a_residual_that_keeps_the_power() {
    let dir = support::temp_dir();
    let map = dir.path().join("sun.exr");
    // A sky of 0.5 with a 3x2-texel sun of 5e4 at texel (40..43, 20..22) of 128x64.
    let mut img = support::constant(128, 64, 0.5);
    for (x, y) in [(40, 20), (41, 20), (42, 20), (40, 21), (41, 21), (42, 21)] {
        img.set(x, y, [5e4, 4e4, 3e4]);
    }
    io::save(&map, &img, &SaveOptions::default()).unwrap();
    let out = dir.path().join("extracted");
    let v: Value = serde_json::from_str(&ok(&envscope(&["lights", p(&map), "--json", "--extract", p(&out)]))).unwrap();
    for key in ["total_power", "dynamic_range_ev", "lights"] {
        assert!(!v[key].is_null(), "missing {key}");
    }
    let lights = v["lights"].as_array().unwrap();
    assert_eq!(lights.len(), 1);
    for key in [
        "direction",
        "elevation_deg",
        "azimuth_deg",
        "solid_angle_sr",
        "angular_diameter_deg",
        "texels",
        "peak_luminance",
        "mean_radiance",
        "power",
        "power_share",
        "irradiance_share",
        "color",
        "cct_kelvin",
        "clipped",
        "clip_value",
        "clipped_fraction",
    ] {
        assert!(lights[0].get(key).is_some(), "light lacks {key}");
    }
    assert_eq!(lights[0]["texels"], 6);
    // Residual power + the lights' power == the map's total power.
    let residual = info_json(&out.join("residual.exr"), &[]);
    let total = v["total_power"].as_f64().unwrap();
    let balance = residual["total_power"].as_f64().unwrap() + lights[0]["power"].as_f64().unwrap();
    assert!((balance / total - 1.0).abs() < 0.005, "{balance} vs {total}");
    assert_eq!(residual["width"], 128);
    let lj: Value = serde_json::from_str(&std::fs::read_to_string(out.join("lights.json")).unwrap()).unwrap();
    assert_eq!(lj["scene_lights"][0]["type"], "sun");
    let gltf: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("khr_lights_punctual.json")).unwrap()).unwrap();
    assert_eq!(gltf["extensions"]["KHR_lights_punctual"]["lights"][0]["type"], "directional");
    // The text output names the light; a render takes the extracted suns with --lights.
    let text = ok(&envscope(&["lights", p(&map)]));
    assert!(text.contains("light 1") && text.contains("elevation") && text.contains("of the map"), "{text}");
    let scene = format!("{}/assets/scenes/furnace.json", env!("CARGO_MANIFEST_DIR"));
    let r: Value = serde_json::from_str(&ok(&envscope(&[
        "render",
        "--scene",
        &scene,
        "--hdri",
        p(&out.join("residual.exr")),
        "--lights",
        p(&out.join("lights.json")),
        "--spp",
        "1",
        "--json",
    ])))
    .unwrap();
    assert!(r["mean"].as_f64().unwrap().is_finite());
    // A broken map: a clear error naming the file, nothing written.
    let bad = dir.path().join("bad.exr");
    std::fs::write(&bad, b"not an exr").unwrap();
    let out2 = dir.path().join("nothing");
    let e = envscope(&["lights", p(&bad), "--extract", p(&out2)]);
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("bad.exr"));
    assert!(!out2.join("residual.exr").exists());
}

/// `bench sampling --json`: every rate a closing note quotes is there and positive, the batch
/// rates beside their same-run baselines and memory floors.
#[test]
fn bench_sampling_json_reports_the_batch_rates_with_their_baselines_and_floors() {
    let v: Value =
        serde_json::from_str(&ok(&envscope(&["bench", "sampling", "--size", "64x32", "--n", "20000", "--json"])))
            .unwrap();
    for key in [
        "batch_samples_per_second",
        "batch_alias_samples_per_second",
        "batch_uniform_samples_per_second",
        "batch_pdf_per_second",
        "batch_pdf_uniform_directions_per_second",
        "batch_eval_per_second",
        "batch_copy_per_second",
        "batch_pdf_gather_floor_per_second",
        "batch_eval_gather_floor_per_second",
        "cdf_build_seconds",
        "cdf_samples_per_second",
        "pdf_per_second",
    ] {
        let x = v[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {v}"));
        assert!(x.is_finite() && x > 0.0, "{key} = {x}");
    }
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(64), Some(32)));
}
