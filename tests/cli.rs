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
    for key in ["width", "height", "layout", "channels", "min", "max", "mean_luminance", "total_power", "brightest", "nan_texels", "inf_texels", "negative_texels", "ldr"] {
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
    ok(&envscope(&["convert", p(&dir.path().join("faces_pz.exr")), p(&back), "--layout", "cube-faces", "--to", "equirect", "--size", "512"]));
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
    for (to, w, h) in [("equirect", 64, 32), ("cube-cross", 64, 48), ("cube-vcross", 48, 64), ("octahedral", 32, 32), ("equal-area", 32, 32)] {
        let size = if to.starts_with("cube") { "16" } else if to == "equirect" { "64" } else { "32" };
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
fn no_subcommand_prints_help() {
    let text = ok(&envscope(&[]));
    assert!(text.contains("info") && text.contains("convert"), "{text}");
}

#[test]
fn bad_arguments_exit_nonzero() {
    let out = envscope(&["convert", "a.exr", "b.exr", "--to", "sphere"]);
    assert!(!out.status.success());
}
