//! `check-samples`: another renderer's samples checked against a map, and the classic bugs
//! named. Every buggy sampler here is written in this file (an equirect env sampler of its own,
//! not envscope's), so the diagnosis is tested against samplers it has never seen.

mod support;

use envscope::mapping::Layout;
use envscope::progress::Silent;
use envscope::sampling::check::{check, CheckOptions, UserSamples};
use envscope::HdrImage;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// The bugs a sampler here can have.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Bug {
    None,
    FlipV,
    MirrorU,
    ShiftUHalf,
    HalfTexelShift,
    SwapYZ,
    MissingSinTheta,
    Uniform,
    PdfUvMeasure,
    PdfScale,
}

/// An equirect environment sampler: texel weight = luminance x solid angle, uniform in solid
/// angle inside the texel, pdf = P(texel) / Omega(texel).
struct Sampler {
    w: usize,
    h: usize,
    cdf: Vec<f64>,
    prob: Vec<f64>,
    /// Luminance alone, uniform in uv (the missing-sin-theta bug).
    cdf_no_sin: Vec<f64>,
}

fn luminance(p: [f32; 3]) -> f64 {
    let c = p.map(|v| if v.is_finite() && v > 0.0 { v as f64 } else { 0.0 });
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

fn omega(w: usize, h: usize, y: usize) -> f64 {
    let (t0, t1) = (PI * y as f64 / h as f64, PI * (y + 1) as f64 / h as f64);
    (t0.cos() - t1.cos()) * 2.0 * PI / w as f64
}

fn cdf_of(weights: &[f64]) -> Vec<f64> {
    let total: f64 = weights.iter().sum();
    let mut acc = 0.0;
    weights
        .iter()
        .map(|w| {
            acc += w / total;
            acc
        })
        .collect()
}

impl Sampler {
    fn new(img: &HdrImage) -> Sampler {
        let (w, h) = (img.width(), img.height());
        let weights: Vec<f64> = (0..w * h).map(|i| luminance(img.pixels()[i]) * omega(w, h, i / w)).collect();
        let total: f64 = weights.iter().sum();
        let plain: Vec<f64> = (0..w * h).map(|i| luminance(img.pixels()[i])).collect();
        Sampler {
            w,
            h,
            cdf: cdf_of(&weights),
            prob: weights.iter().map(|x| x / total).collect(),
            cdf_no_sin: cdf_of(&plain),
        }
    }

    fn pick(cdf: &[f64], u: f64) -> usize {
        cdf.partition_point(|&c| c <= u).min(cdf.len() - 1)
    }

    fn dir(u: f64, v: f64) -> Vec3 {
        let phi = 2.0 * PI * (u - 0.5);
        let theta = PI * v;
        Vec3::new((theta.sin() * phi.cos()) as f32, theta.cos() as f32, (theta.sin() * phi.sin()) as f32)
    }

    fn uv(d: Vec3) -> (f64, f64) {
        let d = d.as_dvec3().normalize();
        (d.z.atan2(d.x) / (2.0 * PI) + 0.5, d.y.clamp(-1.0, 1.0).acos() / PI)
    }

    /// One draw with its bug: the direction and the pdf the buggy code would report.
    fn draw(&self, rng: &mut impl Rng, bug: Bug) -> (Vec3, f64) {
        let (w, h) = (self.w as f64, self.h as f64);
        if bug == Bug::Uniform {
            let y = 1.0 - 2.0 * rng.random::<f64>();
            let phi = 2.0 * PI * rng.random::<f64>();
            let r = (1.0 - y * y).max(0.0).sqrt();
            return (Vec3::new((r * phi.cos()) as f32, y as f32, (r * phi.sin()) as f32), 1.0 / (4.0 * PI));
        }
        if bug == Bug::MissingSinTheta {
            let i = Self::pick(&self.cdf_no_sin, rng.random());
            let (x, y) = ((i % self.w) as f64, (i / self.w) as f64);
            return (Self::dir((x + rng.random::<f64>()) / w, (y + rng.random::<f64>()) / h), 0.0);
        }
        let i = Self::pick(&self.cdf, rng.random());
        let (x, y) = (i % self.w, i / self.w);
        let (c0, c1) = ((PI * y as f64 / h).cos(), (PI * (y + 1) as f64 / h).cos());
        let cos_t = c0 - rng.random::<f64>() * (c0 - c1);
        let phi = 2.0 * PI * ((x as f64 + rng.random::<f64>()) / w - 0.5);
        let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let d = Vec3::new((sin_t * phi.cos()) as f32, cos_t as f32, (sin_t * phi.sin()) as f32);
        let pdf = self.prob[i] / omega(self.w, self.h, y);
        match bug {
            Bug::FlipV => (Vec3::new(d.x, -d.y, d.z), pdf),
            Bug::MirrorU => (Vec3::new(d.x, d.y, -d.z), pdf),
            Bug::ShiftUHalf => (Vec3::new(-d.x, d.y, -d.z), pdf),
            Bug::HalfTexelShift => {
                let (u, v) = Self::uv(d);
                (Self::dir((u + 0.5 / w).rem_euclid(1.0), (v + 0.5 / h).min(1.0)), pdf)
            }
            // A z-up renderer's direction (up = z, forward = -y), read as y-up.
            Bug::SwapYZ => (Vec3::new(d.x, -d.z, d.y), pdf),
            Bug::PdfUvMeasure => (d, pdf * 2.0 * PI * PI * sin_t),
            Bug::PdfScale => (d, pdf * 0.5),
            _ => (d, pdf),
        }
    }

    fn samples(&self, n: usize, seed: u64, bug: Bug) -> UserSamples {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let (dirs, pdf): (Vec<Vec3>, Vec<f32>) = (0..n)
            .map(|_| {
                let (d, p) = self.draw(&mut rng, bug);
                (d, p as f32)
            })
            .unzip();
        // A pdf column where the pdf is that of the direction before its bug.
        let with_pdf = !matches!(bug, Bug::MissingSinTheta | Bug::Uniform);
        UserSamples { rows: n as u64, dirs, pdf: with_pdf.then_some(pdf), rejected_rows: 0, columns: "x,y,z".into() }
    }
}

fn expected_name(bug: Bug) -> &'static str {
    match bug {
        Bug::None => "as-expected",
        Bug::FlipV => "flip-v",
        Bug::MirrorU => "mirror-u",
        Bug::ShiftUHalf => "shift-u-half",
        Bug::HalfTexelShift => "half-texel-shift",
        Bug::SwapYZ => "swap-y-z",
        Bug::MissingSinTheta => "missing-sin-theta",
        Bug::Uniform => "other-strategy",
        Bug::PdfUvMeasure => "pdf-uv-measure",
        Bug::PdfScale => "pdf-scale",
    }
}

const BUGS: [Bug; 10] = [
    Bug::None,
    Bug::FlipV,
    Bug::MirrorU,
    Bug::ShiftUHalf,
    Bug::HalfTexelShift,
    Bug::SwapYZ,
    Bug::MissingSinTheta,
    Bug::Uniform,
    Bug::PdfUvMeasure,
    Bug::PdfScale,
];

fn stiff_map() -> HdrImage {
    support::hot_texel(7, 13, 5, 4, 0.5, 500.0)
}

#[test]
fn every_bug_is_named_on_a_real_map_and_a_stiff_one() {
    let sunset = envscope::io::load_default().image;
    for (name, img) in [("sunset", sunset), ("7x13 one-texel sun", stiff_map())] {
        let sampler = Sampler::new(&img);
        for bug in BUGS {
            let samples = sampler.samples(100_000, 7, bug);
            let r = check(&img, Layout::Equirect, &samples, &CheckOptions::default(), &Silent::default()).unwrap();
            let p: Vec<String> = r
                .diagnosis
                .iter()
                .map(|h| format!("{} {:?} {}", h.hypothesis, h.p_value.map(|p| (p * 1e4).round() / 1e4), h.pass))
                .collect();
            eprintln!("{name} {bug:?}: best {} | {}", r.best_match, p.join(" | "));
            assert_eq!(r.best_match, expected_name(bug), "{name} {bug:?}: {p:?}");
            // Undoing the direction bug puts the pdf column right.
            let undoable =
                matches!(bug, Bug::FlipV | Bug::MirrorU | Bug::ShiftUHalf | Bug::HalfTexelShift | Bug::SwapYZ);
            if undoable {
                let u = r.pdf_after_undo.as_ref().unwrap_or_else(|| panic!("{name} {bug:?}: no pdf after undo"));
                assert_eq!(u.hypothesis, expected_name(bug));
                assert!(u.median_rel_error < 1e-5 && u.off_fraction < 0.01, "{name} {bug:?}: {u:?}");
            } else {
                assert!(r.pdf_after_undo.is_none(), "{name} {bug:?}");
            }
        }
    }
}

/// The closing-note study (minutes; run by hand with `--ignored --nocapture`): over 20 seeds at
/// 10^5 samples, each bug is named at least 19 times on both maps; printed per bug: the median
/// p-value of its own hypothesis (for the pdf bugs, of the directions as expected), the smallest,
/// the largest p-value of any other bug's direction hypothesis, and how often it was named.
#[test]
#[ignore = "a 400-check study; run by hand"]
fn best_match_accuracy_over_twenty_seeds() {
    let sunset = envscope::io::load_default().image;
    for (name, img) in [("sunset", sunset), ("7x13 one-texel sun", stiff_map())] {
        let sampler = Sampler::new(&img);
        for bug in BUGS {
            let want = expected_name(bug);
            let mut named = 0;
            let mut p_own = Vec::new();
            let mut rival_max = 0.0f64;
            for seed in 1..=20 {
                let samples = sampler.samples(100_000, 1000 + seed, bug);
                let r = check(&img, Layout::Equirect, &samples, &CheckOptions::default(), &Silent::default()).unwrap();
                named += usize::from(r.best_match == want);
                let own = if want.starts_with("pdf-") { "as-expected" } else { want };
                p_own
                    .push(r.diagnosis.iter().find(|h| h.hypothesis == own).and_then(|h| h.p_value).unwrap_or(f64::NAN));
                // The best p-value of the direction hypotheses that are not this bug's (or the truth).
                let rival = r
                    .diagnosis
                    .iter()
                    .filter(|h| h.hypothesis != own && h.hypothesis != "as-expected")
                    .filter_map(|h| h.p_value)
                    .fold(0.0, f64::max);
                rival_max = rival_max.max(rival);
            }
            p_own.sort_by(f64::total_cmp);
            let (lo, med) = (p_own[0], p_own[p_own.len() / 2]);
            println!("| {name} | {want} | {med:.3} | {lo:.3} | {rival_max:.1e} | {named}/20 |");
            assert!(named >= 19, "{name} {bug:?}: named {named}/20");
        }
    }
}

fn envscope(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_envscope")).args(args).output().unwrap()
}

fn parse(text: &str) -> Result<UserSamples, String> {
    envscope::sampling::check::parse_csv(std::io::Cursor::new(text), Default::default()).map_err(|e| e.to_string())
}

#[test]
fn bad_sample_files_say_which_line_and_what() {
    let cases = [
        ("", "empty"),
        ("\n\n", "empty"),
        ("0.1,0.2,0.3\n0.4,0.5,0.6\n", "line 1: \"0.1,0.2,0.3\" is data, not a header"),
        ("a,b,c\n1,2,3\n", "names no directions"),
        ("x,y,z\n", "a header and no data rows"),
        ("x,y,z\n0,1,0\n0,1\n", "line 3: 2 columns, the header names 3"),
        ("x,y,z,pdf\n0,1,0,0.5\n0,abc,0,0.5\n", "line 3: column y: \"abc\" is not a number"),
    ];
    for (text, want) in cases {
        let e = parse(text).err().unwrap_or_else(|| panic!("{text:?} parsed"));
        assert!(e.contains(want), "{text:?}: {e}");
    }
    // Rows without a usable direction are counted, not fatal.
    let s = parse("u,v,pdf\n0.5,0.5,1\n1.5,0.5,1\nnan,0.5,1\n0.25,0.75,inf\n0.1,0.2,0.3\n").unwrap();
    assert_eq!((s.rows, s.rejected_rows, s.dirs.len()), (5, 3, 2));
    let s = parse("x,y,z\n0,0,0\n0,2,0\n").unwrap();
    assert_eq!((s.rejected_rows, s.dirs[0]), (1, Vec3::Y));
    // z-up files are turned to y-up: their +Z is our +Y.
    let z = envscope::sampling::check::parse_csv(
        std::io::Cursor::new("x,y,z\n0,0,1\n0,1,0\n"),
        envscope::sampling::check::Frame::ZUp,
    )
    .unwrap();
    assert_eq!(z.dirs, [Vec3::Y, Vec3::new(0.0, 0.0, -1.0)]);
    // The CLI names the file and the line, and exits 1.
    let dir = support::temp_dir();
    let map = dir.path().join("sky.exr");
    envscope::io::save(&map, &support::gradient(32, 16), &Default::default()).unwrap();
    let csv = dir.path().join("broken.csv");
    std::fs::write(&csv, "x,y,z\n0,1,0\n0,oops,0\n").unwrap();
    let out = envscope(&["check-samples", map.to_str().unwrap(), csv.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("broken.csv") && err.contains("line 3") && err.contains("oops"), "{err}");
}

#[test]
fn ten_million_rows_are_read_and_checked_within_memory() {
    let dir = support::temp_dir();
    let csv = dir.path().join("big.csv");
    {
        use std::io::Write;
        let mut f = std::io::BufWriter::new(std::fs::File::create(&csv).unwrap());
        writeln!(f, "x,y,z").unwrap();
        for i in 0..10_000_000u32 {
            // A fixed set of directions spread over the sphere.
            let k = (i % 1000) as f32;
            writeln!(f, "{},{},{}", (k * 0.7).cos(), (k / 500.0 - 1.0), (k * 0.7).sin()).unwrap();
        }
    }
    let samples = envscope::sampling::check::read_csv(&csv, Default::default()).unwrap();
    assert_eq!((samples.rows, samples.dirs.len()), (10_000_000, 10_000_000));
    let r =
        check(&support::constant(8, 4, 1.0), Layout::Equirect, &samples, &CheckOptions::default(), &Silent::default())
            .unwrap();
    assert_eq!(r.n, 10_000_000);
    assert!(!r.chi2.pass, "a thousand repeated directions are not uniform");
}

#[test]
fn the_cli_takes_the_csv_that_sample_writes_and_reports_in_json() {
    let dir = support::temp_dir();
    let map = dir.path().join("sun.exr");
    envscope::io::save(&map, &support::hot_texel(64, 32, 40, 10, 1.0, 400.0), &Default::default()).unwrap();
    let csv = dir.path().join("s.csv");
    let m = map.to_str().unwrap();
    assert!(envscope(&["sample", m, "--n", "100000", "--seed", "3", "--out", csv.to_str().unwrap()]).status.success());
    let res = dir.path().join("res.png");
    let out = envscope(&["check-samples", m, csv.to_str().unwrap(), "--json", "--residual", res.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "n",
        "rejected_rows",
        "chi2",
        "dof",
        "p_value",
        "pass",
        "pdf_median_rel_error",
        "pdf_max_rel_error",
        "diagnosis",
        "best_match",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["n"], 100000);
    assert_eq!(v["best_match"], "as-expected");
    assert!(v["pdf_max_rel_error"].as_f64().unwrap() < 1e-4, "{}", v["pdf_max_rel_error"]);
    let names: Vec<&str> =
        v["diagnosis"].as_array().unwrap().iter().map(|h| h["hypothesis"].as_str().unwrap()).collect();
    for h in [
        "as-expected",
        "flip-v",
        "mirror-u",
        "shift-u-half",
        "half-texel-shift",
        "swap-y-z",
        "missing-sin-theta",
        "other-strategy",
        "pdf-uv-measure",
        "pdf-scale",
    ] {
        assert!(names.contains(&h), "{h} not in {names:?}");
    }
    assert_eq!(envscope::io::FileFormat::sniff(&std::fs::read(&res).unwrap()), Some(envscope::io::FileFormat::Png));
    // The residual as EXR holds the residual, the observed and the expected counts.
    let exr = dir.path().join("res.exr");
    assert!(envscope(&["check-samples", m, csv.to_str().unwrap(), "--residual", exr.to_str().unwrap()])
        .status
        .success());
    let img = envscope::io::load(&exr, &Default::default()).unwrap().image;
    assert_eq!((img.width(), img.height()), (101, 51));
    let observed: f64 = img.pixels().iter().map(|p| p[1] as f64).sum();
    assert!((observed - 100000.0).abs() < 1.0, "{observed}");
    // With no samples' worth of a verdict the check still runs and says so.
    let few = dir.path().join("few.csv");
    std::fs::write(&few, "x,y,z\n0,1,0\n").unwrap();
    let out = envscope(&["check-samples", m, few.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
