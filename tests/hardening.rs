//! What a hostile (or unlucky) user does to every subcommand: outputs that would destroy their
//! inputs, stale bake folders, values above the half-float range, NaN images, absurd numbers,
//! streams instead of files, cut-short files. Each case gets a clear error (or a correct
//! result) and never a panic, a lost file or an Inf in an output.

mod support;

use envscope::error::ErrorKind;
use envscope::io::{self, FileFormat, Limits, SaveOptions};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn envscope(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_envscope")).args(args).output().unwrap()
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The command failed with a message (exit 1 for a refusal, 2 for a bad argument), without a
/// panic (101) or an abort (134), and the message contains every one of `words`.
fn refused(out: &Output, code: i32, words: &[&str]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(code), "exit status {:?}; stderr: {err}", out.status.code());
    for w in words {
        assert!(err.contains(w), "{w:?} not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", stderr(out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn save(path: &Path, img: &envscope::HdrImage) {
    io::save(path, img, &SaveOptions { exr_precision: io::exr::ExrPrecision::Float, ..Default::default() }).unwrap();
}

fn small_scene(dir: &Path) -> PathBuf {
    let path = dir.join("scene.json");
    let mut s = envscope::scene::Scene::builtin("balls").unwrap();
    s.image.width = 16;
    s.image.height = 12;
    std::fs::write(&path, serde_json::to_string(&s).unwrap()).unwrap();
    path
}

/// Every non-finite value in a decoded KTX2 file.
fn ktx2_non_finite(path: &Path) -> usize {
    let k = io::ktx2::decode(&std::fs::read(path).unwrap(), &Limits::default()).unwrap();
    k.levels.iter().flatten().flat_map(|f| f.pixels().iter().flatten()).filter(|c| !c.is_finite()).count()
}

fn ktx2_max(path: &Path, level: usize) -> f32 {
    let k = io::ktx2::decode(&std::fs::read(path).unwrap(), &Limits::default()).unwrap();
    k.levels[level].iter().flat_map(|f| f.pixels().iter().flatten()).copied().fold(0.0, f32::max)
}

// ---------------------------------------------------------------------------------------
// Files lost or mixed up

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_survives() {
    let dir = support::temp_dir();
    let input = dir.path().join("in.exr");
    save(&input, &support::gradient(32, 16));
    let before = std::fs::read(&input).unwrap();
    let scene = small_scene(dir.path());
    let reference = dir.path().join("ref.exr");
    save(&reference, &support::gradient(32, 16));
    // The same file under another name: a hard link and a symlink.
    let hard = dir.path().join("hard.exr");
    std::fs::hard_link(&input, &hard).unwrap();
    let soft = dir.path().join("soft.exr");
    std::os::unix::fs::symlink(&input, &soft).unwrap();
    let mut cases = vec![
        vec!["convert", p(&input), p(&input), "--to", "equirect"],
        vec!["convert", p(&input), p(&hard), "--to", "equirect"],
        vec!["convert", p(&input), p(&soft), "--to", "cube-cross"],
        vec!["pdf", p(&input), "--out", p(&input)],
        vec!["render", "--scene", p(&scene), "--hdri", p(&input), "--out", p(&input), "--spp", "1"],
        vec!["render", "--scene", p(&scene), "--hdri", p(&input), "--out", p(&scene), "--spp", "1"],
        vec!["compare", p(&input), p(&reference), "--heatmap", p(&input)],
    ];
    if cfg!(feature = "gui") {
        cases.push(vec![p(&input), "--screenshot", p(&input)]);
        cases.push(vec!["view", p(&input), "--screenshot", p(&hard)]);
    }
    for args in cases {
        refused(&envscope(&args), 1, &["refusing to overwrite the input"]);
        assert_eq!(std::fs::read(&input).unwrap(), before, "{args:?} changed the input");
    }
    // Two outputs that are one file.
    let out = dir.path().join("o.json");
    let out = envscope(&["converge", "--scene", p(&scene), "--reference-spp", "2", "--out", p(&out), "--csv", p(&out)]);
    refused(&out, 1, &["two outputs"]);
}

#[test]
fn outputs_are_written_by_their_extension_or_refused() {
    let dir = support::temp_dir();
    let input = dir.path().join("in.exr");
    save(&input, &support::gradient(32, 16));
    let reference = dir.path().join("ref.exr");
    save(&reference, &support::gradient(32, 16));
    if cfg!(feature = "gui") {
        refused(&envscope(&[p(&input), "--screenshot", p(&dir.path().join("shot.exr"))]), 1, &["shot.exr", ".png"]);
    }
    refused(&envscope(&["compare", p(&input), p(&reference), "--heatmap", p(&dir.path().join("h.exr"))]), 1, &[".png"]);
    refused(&envscope(&["convert", p(&input), p(&dir.path().join("x.jpg")), "--to", "equirect"]), 1, &[".exr"]);
    refused(&envscope(&["sample", p(&input), "--out", p(&dir.path().join("s.exr"))]), 1, &[".csv"]);
    // By extension: a .png pdf is a tone-mapped picture, an .exr one float values.
    ok(&envscope(&["pdf", p(&input), "--out", p(&dir.path().join("pdf.png"))]));
    let png = std::fs::read(dir.path().join("pdf.png")).unwrap();
    assert_eq!(FileFormat::sniff(&png), Some(FileFormat::Png));
}

#[test]
fn inputs_with_one_stem_bake_into_separate_folders() {
    let dir = support::temp_dir();
    let maps = dir.path().join("maps");
    std::fs::create_dir(&maps).unwrap();
    save(&maps.join("sky.exr"), &support::gradient(32, 16));
    io::save(maps.join("sky.hdr"), &support::constant(32, 16, 2.0), &Default::default()).unwrap();
    let out = dir.path().join("out");
    let run = envscope(&["bake", p(&maps), "--out", p(&out), "--size", "8", "--samples", "4"]);
    ok(&run);
    assert!(stderr(&run).contains("shares its name"), "{}", stderr(&run));
    let plan = |d: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(d).join("plan.json")).unwrap()).unwrap()
    };
    let (a, b) = (plan("sky_exr"), plan("sky_hdr"));
    assert!(a["source"]["path"].as_str().unwrap().ends_with("sky.exr"));
    assert!(b["source"]["path"].as_str().unwrap().ends_with("sky.hdr"));
    assert_ne!(a["source"]["content_hash"], b["source"]["content_hash"]);
    assert!(!out.join("sky").exists());
}

#[test]
fn a_second_bake_into_a_folder_leaves_nothing_of_the_first() {
    let dir = support::temp_dir();
    let (first, second) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
    save(&first, &support::gradient(32, 16));
    save(&second, &support::hot_texel(32, 16, 5, 5, 0.5, 50.0));
    let out = dir.path().join("bake");
    ok(&envscope(&["bake", p(&first), "--out", p(&out), "--size", "8", "--samples", "4", "--format", "ktx2,exr,dds"]));
    let before = std::fs::read_dir(&out).unwrap().count();
    let diffuse = dir.path().join("diffuse.json");
    std::fs::write(&diffuse, r#"[{"type": "diffuse"}]"#).unwrap();
    let run =
        envscope(&["bake", p(&second), "--out", p(&out), "--scene", p(&diffuse), "--size", "8", "--samples", "4"]);
    ok(&run);
    assert!(stderr(&run).contains("removed"), "{}", stderr(&run));
    let plan: Value = serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    let listed: Vec<&str> = plan["files"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    let present: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(present.len() < before, "{before} files before, {} after", present.len());
    for f in &present {
        assert!(listed.contains(&f.as_str()), "{f} is left from the first bake (listed: {listed:?})");
    }
    assert!(plan["source"]["path"].as_str().unwrap().ends_with("b.exr"));
    let k = io::ktx2::decode(&std::fs::read(out.join("irradiance.ktx2")).unwrap(), &Limits::default()).unwrap();
    assert_eq!(k.value("envscope:bake-id"), plan["bake_id"].as_str());
    assert_eq!(k.value("envscope:source-hash"), plan["source"]["content_hash"].as_str());
    // This diffuse-only bake has no glTF light (the extension requires specular images): the
    // first bake's glTF and PNGs are gone with it, and the plan says why.
    assert!(!out.join("ibl.gltf").exists() && !out.join("ibl_specular_m0_px.png").exists());
    assert!(plan["gltf"]["skipped"].as_str().unwrap().contains("specular images"));
}

#[test]
fn a_bake_folder_is_read_only_for_its_own_map_and_only_whole() {
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
    save(&a, &support::gradient(32, 16));
    save(&b, &support::constant(32, 16, 3.0));
    let (bake_a, bake_b) = (dir.path().join("bake_a"), dir.path().join("bake_b"));
    ok(&envscope(&["bake", p(&a), "--out", p(&bake_a), "--size", "8", "--samples", "4"]));
    ok(&envscope(&["bake", p(&b), "--out", p(&bake_b), "--size", "8", "--samples", "4"]));
    let render = |hdri: &Path, bake: &Path| {
        envscope(&[
            "render",
            "--scene",
            p(&scene),
            "--hdri",
            p(hdri),
            "--shading",
            "split-sum",
            "--bake",
            p(bake),
            "--spp",
            "1",
        ])
    };
    ok(&render(&a, &bake_a));
    let wrong = render(&b, &bake_a);
    refused(&wrong, 1, &["baked from another map", "a.exr"]);
    assert_eq!(stderr(&wrong).matches(p(&bake_a)).count(), 1, "the folder is named once: {}", stderr(&wrong));
    // One product swapped in from another bake.
    std::fs::copy(bake_b.join("brdf_lut.ktx2"), bake_a.join("brdf_lut.ktx2")).unwrap();
    refused(&render(&a, &bake_a), 1, &["brdf_lut.ktx2", "belongs to another bake"]);
    // A folder that lacks what the scene needs says so, naming the folder once.
    let diffuse = dir.path().join("diffuse.json");
    std::fs::write(&diffuse, r#"[{"type": "diffuse"}]"#).unwrap();
    let bake_c = dir.path().join("bake_c");
    ok(&envscope(&["bake", p(&a), "--out", p(&bake_c), "--scene", p(&diffuse), "--size", "8"]));
    let lacking = render(&a, &bake_c);
    refused(&lacking, 1, &["no BRDF LUT"]);
    assert_eq!(stderr(&lacking).matches(p(&bake_c)).count(), 1, "{}", stderr(&lacking));
}

#[test]
fn an_interrupted_run_leaves_no_output_behind() {
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let out = dir.path().join("render.exr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args(["render", "--scene", p(&scene), "--spp", "1000000", "--out", p(&out)])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: `child.id()` is the pid of a process this test spawned and has not reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "Ctrl-C did not stop the render");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(130));
    let left: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(left, ["scene.json"], "an interrupted render left files behind");
}

// ---------------------------------------------------------------------------------------
// Inf and NaN written silently

/// Whether the GPU tracer can run here (in CI it must: `ENVSCOPE_REQUIRE_GPU`).
fn gpu_works() -> bool {
    #[cfg(feature = "gpu")]
    {
        envscope::gpu::Context::new().is_ok() || std::env::var_os("ENVSCOPE_REQUIRE_GPU").is_some()
    }
    #[cfg(not(feature = "gpu"))]
    {
        false
    }
}

#[test]
fn suns_above_the_half_range_are_clamped_and_reported_never_infinite() {
    let dir = support::temp_dir();
    let map = dir.path().join("sun.exr");
    save(&map, &support::hot_texel(64, 32, 20, 10, 1.0, 2e5));
    let out = dir.path().join("half");
    let run =
        envscope(&["bake", p(&map), "--out", p(&out), "--size", "16", "--samples", "8", "--format", "ktx2,exr,dds"]);
    ok(&run);
    assert!(stderr(&run).contains("65504"), "{}", stderr(&run));
    for f in ["specular.ktx2", "irradiance.ktx2"] {
        assert_eq!(ktx2_non_finite(&out.join(f)), 0, "{f} holds Inf or NaN");
    }
    assert_eq!(ktx2_max(&out.join("specular.ktx2"), 0), 65504.0);
    let cross = io::load(out.join("specular_mip0.exr"), &Limits::default()).unwrap().image;
    assert!(cross.pixels().iter().flatten().all(|c| c.is_finite()));
    let plan: Value = serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    let clamped = plan["half_float"]["clamped"].as_array().unwrap();
    let mip0 = clamped.iter().find(|c| c["product"] == "specular mip 0").expect("mip 0 reported");
    assert!(mip0["texels"].as_u64().unwrap() >= 1 && mip0["power_share"].as_f64().unwrap() > 0.0, "{mip0}");
    // --float32 keeps them, in every product.
    let out32 = dir.path().join("float");
    let run = envscope(&[
        "bake",
        p(&map),
        "--out",
        p(&out32),
        "--size",
        "16",
        "--samples",
        "8",
        "--float32",
        "--format",
        "ktx2,exr",
    ]);
    ok(&run);
    assert!(ktx2_max(&out32.join("specular.ktx2"), 0) > 65504.0);
    let cross = io::load(out32.join("specular_mip0.exr"), &Limits::default()).unwrap();
    assert_eq!(cross.channels, "RGB float");
    assert!(cross.image.pixels().iter().flatten().copied().fold(0.0, f32::max) > 65504.0);
    // A 1e30 texel: the irradiance cube stays finite.
    let huge = dir.path().join("huge.exr");
    save(&huge, &support::hot_texel(16, 8, 3, 3, 1.0, 1e30));
    let out_huge = dir.path().join("huge");
    ok(&envscope(&["bake", p(&huge), "--out", p(&out_huge), "--size", "8", "--samples", "4"]));
    assert_eq!(ktx2_non_finite(&out_huge.join("irradiance.ktx2")), 0);
    // convert --half clamps too, and says so.
    let half = dir.path().join("half.exr");
    let run = envscope(&["convert", p(&map), p(&half), "--to", "equirect", "--half"]);
    ok(&run);
    assert!(stderr(&run).contains("clamped"), "{}", stderr(&run));
    let img = io::load(&half, &Limits::default()).unwrap().image;
    assert!(img.pixels().iter().flatten().all(|c| c.is_finite()));
    assert_eq!(img.pixels().iter().flatten().copied().fold(0.0, f32::max), 65504.0);
}

#[test]
fn a_map_near_the_float_maximum_renders_finite_with_the_same_words_on_both_devices() {
    let dir = support::temp_dir();
    let scene = small_scene(dir.path());
    let map = dir.path().join("bright.exr");
    save(&map, &support::constant(16, 8, 3e38));
    let mut bright_scale: envscope::scene::Scene =
        serde_json::from_str(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    bright_scale.env.scale = 3e38;
    let scaled = dir.path().join("scaled.json");
    std::fs::write(&scaled, serde_json::to_string(&bright_scale).unwrap()).unwrap();
    let gpu = gpu_works();
    let devices: &[&str] = if gpu { &["cpu", "gpu"] } else { &["cpu"] };
    for (scene_path, hdri) in [(&scene, Some(&map)), (&scaled, None)] {
        let mut notes = Vec::new();
        for device in devices {
            let mut args = vec!["render", "--scene", p(scene_path), "--spp", "4", "--json", "--device", device];
            if let Some(h) = hdri {
                args.extend(["--hdri", p(h)]);
            }
            let v: Value = serde_json::from_str(&ok(&envscope(&args))).unwrap();
            let mean = v["mean"].as_f64().unwrap_or_else(|| panic!("{device}: mean is {}", v["mean"]));
            assert!(mean.is_finite() && mean > 0.0, "{device}: mean {mean}");
            let plan = v["plan"].to_string();
            assert!(plan.contains("clamped"), "{device}: {plan}");
            assert!(!plan.contains("all-black"), "{device}: a bright map is not black: {plan}");
            notes.push(
                v["plan"].as_array().unwrap().iter().find(|n| n["component"] == "map sanitizing").unwrap()["reason"]
                    .clone(),
            );
        }
        assert!(notes.windows(2).all(|w| w[0] == w[1]), "the devices word it differently: {notes:?}");
    }
}

#[test]
fn compare_and_converge_refuse_non_finite_images() {
    let dir = support::temp_dir();
    let nan = dir.path().join("nan.exr");
    save(&nan, &support::constant(16, 8, f32::NAN));
    let good = dir.path().join("good.exr");
    save(&good, &support::constant(16, 8, 1.0));
    refused(&envscope(&["compare", p(&nan), p(&good), "--json"]), 1, &["non-finite", "nan.exr"]);
    refused(&envscope(&["compare", p(&good), p(&nan)]), 1, &["non-finite", "nan.exr"]);
    refused(&envscope(&["compare", p(&nan), p(&good), "--skip-non-finite"]), 1, &["nothing to compare"]);
    let mut some = support::constant(16, 8, 1.0);
    some.set(3, 3, [f32::INFINITY, 0.0, 0.0]);
    let some_path = dir.path().join("some.exr");
    save(&some_path, &some);
    let v: Value =
        serde_json::from_str(&ok(&envscope(&["compare", p(&some_path), p(&good), "--json", "--skip-non-finite"])))
            .unwrap();
    assert_eq!((v["non_finite_pixels"].as_u64(), v["compared_pixels"].as_u64()), (Some(1), Some(127)));
    assert_eq!(v["relmse"].as_f64(), Some(0.0));
    let scene = small_scene(dir.path());
    let nan_ref = dir.path().join("nanref.exr");
    save(&nan_ref, &support::constant(16, 12, f32::NAN));
    let out = dir.path().join("c.json");
    refused(
        &envscope(&[
            "converge",
            "--scene",
            p(&scene),
            "--reference",
            p(&nan_ref),
            "--out",
            p(&out),
            "--max-seconds",
            "0.1",
        ]),
        1,
        &["non-finite", "nanref.exr"],
    );
    assert!(!out.exists());
}

#[test]
fn a_chi_square_test_without_degrees_of_freedom_has_no_verdict() {
    let dir = support::temp_dir();
    let map = dir.path().join("sky.exr");
    save(&map, &support::gradient(32, 16));
    let out = envscope(&["sample", p(&map), "--n", "1", "--chi2", "--json"]);
    refused(&out, 1, &["no verdict", "need about"]);
    let v: Value = serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    assert_eq!(
        (v["pass"].as_bool(), v["verdict"].as_str(), v["dof"].as_u64()),
        (Some(false), Some("NO VERDICT"), Some(0))
    );
    let r = envscope::sampling::chi2::test(&[3.0, 0.0], &[1.0, 0.0], 0.01, 1);
    assert!(!r.pass && !r.has_verdict, "{r:?}");
}

// ---------------------------------------------------------------------------------------
// Numbers checked before work starts

#[test]
fn absurd_and_empty_numbers_are_refused_with_their_range() {
    let dir = support::temp_dir();
    let map = dir.path().join("sky.exr");
    save(&map, &support::gradient(32, 16));
    let scene = small_scene(dir.path());
    let (m, s) = (p(&map).to_string(), p(&scene).to_string());
    let out = dir.path().join("o.exr");
    let o = p(&out).to_string();
    let bake_out = dir.path().join("b");
    let b = p(&bake_out).to_string();
    let json = dir.path().join("c.json");
    let j = p(&json).to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["sample", &m, "--n", "18446744073709551615", "--chi2"], "1..=2147483648"),
        (vec!["sample", &m, "--n", "0"], "1..=2147483648"),
        (vec!["pdf", &m, "--width", "9223372036854775807", "--out", &o], "1..=32768"),
        (vec!["pdf", &m, "--width", "65536", "--out", &o], "1..=32768"),
        (vec!["pdf", &m, "--width", "0", "--out", &o], "1..=32768"),
        (vec!["bake", &m, "--out", &b, "--size", "65536"], "1..=8192"),
        (vec!["bake", &m, "--out", &b, "--size", "0"], "1..=8192"),
        (vec!["bake", &m, "--out", &b, "--lut-size", "100000"], "1..=4096"),
        (vec!["bake", &m, "--out", &b, "--lut-size", "0"], "1..=4096"),
        (vec!["bake", &m, "--out", &b, "--samples", "4000000000"], "1..=65536"),
        (vec!["bake", &m, "--out", &b, "--samples", "0"], "1..=65536"),
        (vec!["bake", &m, "--out", &b, "--mips", "0"], "1..=14"),
        (vec!["bake", &m, "--out", &b, "--mips", "100"], "1..=14"),
        (vec!["convert", &m, &o, "--to", "equirect", "--supersample", "100000"], "1..=64"),
        (vec!["convert", &m, &o, "--to", "equirect", "--exposure", "NaN"], "not a finite number"),
        (vec!["render", "--scene", &s, "--spp", "4294967295"], "1..=1048576"),
        (vec!["render", "--scene", &s, "--spp", "0"], "1..=1048576"),
        (vec!["render", "--scene", &s, "--threads", "5000"], "1..=1024"),
        (vec!["converge", "--scene", &s, "--reference-spp", "0", "--out", &j], "2..=1048576"),
        (vec!["converge", "--scene", &s, "--reference-spp", "8", "--max-spp", "0", "--out", &j], "1..=1048576"),
        (
            vec!["converge", "--scene", &s, "--reference-spp", "8", "--max-seconds", "NaN", "--out", &j],
            "not a finite number",
        ),
        (vec!["sample", &m, "--alpha", "-1", "--chi2"], "not in (0, 1)"),
        (vec!["sample", &m, "--alpha", "NaN", "--chi2"], "not a finite number"),
    ];
    let mut cases = cases;
    if cfg!(feature = "gpu") {
        cases.push((vec!["render", "--scene", &s, "--spp", "0", "--device", "gpu"], "1..=1048576"));
    }
    for (args, range) in cases {
        let t0 = Instant::now();
        let out = envscope(&args);
        refused(&out, 2, &[range]);
        assert!(t0.elapsed() < Duration::from_secs(10), "{args:?} ran before refusing");
    }
    // More levels than the face has.
    refused(&envscope(&["bake", &m, "--out", &b, "--size", "16", "--mips", "6"]), 1, &["log2(16) + 1 = 5"]);
    assert!(!out.exists() && !bake_out.exists() && !json.exists());
}

#[test]
fn work_that_needs_more_memory_than_the_machine_has_is_refused_with_the_figure() {
    let Some(mem) = envscope::alloc::memory() else { return };
    let dir = support::temp_dir();
    let map = dir.path().join("sky.exr");
    save(&map, &support::gradient(32, 16));
    // 2^31 samples with a CSV: about 190 GB.
    let needed = (1u64 << 31) * 96;
    if needed <= mem.available {
        eprintln!("skipping: this machine has {} bytes available", mem.available);
        return;
    }
    let csv = dir.path().join("s.csv");
    let out = envscope(&["sample", p(&map), "--n", "2147483648", "--out", p(&csv)]);
    refused(&out, 1, &["needs", "GB", "this machine has"]);
    assert!(!csv.exists());
}

// ---------------------------------------------------------------------------------------
// Inputs

#[test]
fn streams_and_devices_are_not_read() {
    let dir = support::temp_dir();
    let fifo = dir.path().join("f.exr");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let urandom = dir.path().join("noise.hdr");
    std::os::unix::fs::symlink("/dev/urandom", &urandom).unwrap();
    for (path, kind) in [(&fifo, "a FIFO"), (&urandom, "a character device")] {
        let t0 = Instant::now();
        refused(&envscope(&["info", p(path)]), 1, &["not a regular file", kind]);
        assert!(t0.elapsed() < Duration::from_secs(10));
        let e = io::load(path, &Limits::default()).err().unwrap();
        assert!(matches!(e.kind, ErrorKind::NotRegularFile(_)), "{e}");
    }
    // A file larger than any image within the limits is not read whole.
    let big = dir.path().join("big.hdr");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(128 << 20).unwrap(); // sparse: takes no space
    let small = Limits { max_width: 64, max_height: 64, max_texels: 64 };
    let e = io::load(&big, &small).err().unwrap();
    assert!(matches!(e.kind, ErrorKind::FileTooLarge { .. }), "{e}");
}

#[test]
fn a_cut_short_jpeg_is_reported() {
    let dir = support::temp_dir();
    let mut jpeg = Vec::new();
    image::RgbImage::from_fn(32, 32, |x, y| image::Rgb([(x * 8) as u8, (y * 8) as u8, 128]))
        .write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg)
        .unwrap();
    let whole = dir.path().join("whole.jpg");
    std::fs::write(&whole, &jpeg).unwrap();
    io::load(&whole, &Limits::default()).unwrap();
    let cut = dir.path().join("cut.jpg");
    std::fs::write(&cut, &jpeg[..jpeg.len() / 3]).unwrap();
    let e = io::load(&cut, &Limits::default()).err().unwrap();
    assert!(matches!(e.kind, ErrorKind::Truncated(_)), "{e}");
    refused(&envscope(&["info", p(&cut)]), 1, &["cut.jpg", "truncated"]);
    refused(&envscope(&["convert", p(&cut), p(&dir.path().join("x.exr")), "--to", "equirect"]), 1, &["truncated"]);
}

// ---------------------------------------------------------------------------------------
// Messages

#[test]
fn a_cut_short_exr_says_truncated_and_where() {
    let dir = support::temp_dir();
    let bytes = io::save_bytes(&support::gradient(64, 32), FileFormat::Exr, &SaveOptions::default()).unwrap();
    let mut wheres = std::collections::BTreeSet::new();
    for cut in (5..bytes.len()).step_by(3) {
        let path = dir.path().join("t.exr");
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let e = io::load(&path, &Limits::default()).err().unwrap_or_else(|| panic!("cut at {cut} loaded"));
        let msg = e.to_string();
        assert!(matches!(e.kind, ErrorKind::Truncated(_)), "cut at {cut}: {msg}");
        assert!(!msg.contains("missing bytes"), "{msg}");
        for w in ["header", "offset table", "chunk"] {
            if msg.contains(w) {
                wheres.insert(w);
            }
        }
    }
    assert_eq!(wheres.len(), 3, "every place a file can end is named: {wheres:?}");
}

#[test]
fn an_empty_exr_data_window_and_a_lying_extension_say_so() {
    let dir = support::temp_dir();
    let mut bytes = io::save_bytes(&support::gradient(8, 4), FileFormat::Exr, &SaveOptions::default()).unwrap();
    let at = bytes.windows(16).position(|w| w == b"dataWindow\0box2i").unwrap() + 16 + 1 + 4;
    bytes[at + 8..at + 12].copy_from_slice(&(-5i32).to_le_bytes()); // xmax below xmin
    let path = dir.path().join("dw.exr");
    std::fs::write(&path, &bytes).unwrap();
    let e = io::load(&path, &Limits::default()).err().unwrap();
    assert!(e.to_string().contains("data window") && e.to_string().contains("max below its min"), "{e}");
    let exr = io::save_bytes(&support::gradient(8, 4), FileFormat::Exr, &SaveOptions::default()).unwrap();
    let liar = dir.path().join("really_exr.png");
    std::fs::write(&liar, &exr).unwrap();
    refused(
        &envscope(&["info", p(&liar)]),
        1,
        &["the extension says .png but the content is OpenEXR", "rename the file to .exr"],
    );
}

#[test]
fn a_bad_material_names_its_place_and_its_own_value() {
    let dir = support::temp_dir();
    let map = dir.path().join("sky.exr");
    save(&map, &support::gradient(32, 16));
    let list = dir.path().join("m.json");
    std::fs::write(&list, r#"[{"type": "diffuse"}, {"type": "conductor", "roughness": -3}]"#).unwrap();
    let out = envscope(&["bake", p(&map), "--out", p(&dir.path().join("b")), "--scene", p(&list)]);
    refused(&out, 1, &["m.json", "materials[1].roughness", "-3"]);
    assert!(!stderr(&out).contains("alpha 9"), "{}", stderr(&out));
}

#[test]
fn bad_ktx2_files_say_what_is_wrong() {
    let mut not_ktx2 = b"\xabKTX 11\xbb\r\n\x1a\n".to_vec();
    not_ktx2.resize(200, b'.');
    let e = io::ktx2::decode(&not_ktx2, &Limits::default()).err().unwrap();
    assert!(e.to_string().contains("KTX 2.0 identifier"), "{e}");
    let img = support::gradient(8, 8);
    let good =
        io::ktx2::encode(&[io::ktx2::KtxLevel { faces: vec![&img] }], io::ktx2::KtxFormat::Rgba16F, &[]).unwrap();
    let e = io::ktx2::decode(&good[..good.len() - 40], &Limits::default()).err().unwrap();
    assert!(matches!(e, ErrorKind::Truncated(_) | ErrorKind::Invalid(_)), "{e}");
    assert!(!format!("{e}").contains("UnexpectedEnd"), "{e}");
    let e = io::ktx2::decode(&good[..60], &Limits::default()).err().unwrap();
    assert!(e.to_string().contains("ends") && !e.to_string().contains("UnexpectedEnd"), "{e}");
}

#[test]
fn written_files_leave_no_temporaries() {
    let dir = support::temp_dir();
    let path = dir.path().join("x.exr");
    save(&path, &support::gradient(8, 4));
    save(&path, &support::gradient(8, 4));
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["x.exr"]);
    // A write into a folder that does not exist fails and names the file.
    let e = io::save(dir.path().join("nope/y.exr"), &support::gradient(8, 4), &Default::default()).err().unwrap();
    assert!(e.to_string().contains("y.exr"), "{e}");
}
