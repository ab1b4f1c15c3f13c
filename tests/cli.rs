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

#[test]
fn sample_csv_chi2_json_and_pdf_exr() {
    let dir = support::temp_dir();
    let src = dir.path().join("g.exr");
    let mut img = support::gradient(64, 32);
    img.set(40, 10, [200.0; 3]);
    io::save(&src, &img, &SaveOptions::default()).unwrap();
    for strategy in ["env", "env-classic", "env-compensated", "uniform"] {
        let v: Value = serde_json::from_str(&ok(&envscope(&["sample", p(&src), "--strategy", strategy, "--n", "200000", "--seed", "3", "--chi2", "--json"]))).unwrap();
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
