//! HDR-FLIP (`trace::flip`) against NVIDIA's reference implementation on shipped renders.
//!
//! Expected means from `flip_evaluator` 1.7 (NVIDIA's FLIP, PyPI) on `tests/data/flip/` (see
//! its README): `float` is `flip.evaluate(reference, test, "HDR")` as is; `8bit` is the same
//! exposures, ACES and clamping, with each tone-mapped exposure rounded to 8-bit sRGB and then
//! compared by the reference's LDR-FLIP, the maximum over exposures taken, which is what
//! envscope's path computes (`nv-flip` takes 8-bit images).

use envscope::io::{self, Limits};
use envscope::trace::flip::{default_pixels_per_degree, exposure_range, hdr_flip};

fn load(name: &str) -> envscope::HdrImage {
    io::load(format!("{}/tests/data/flip/{name}", env!("CARGO_MANIFEST_DIR")), &Limits::default()).unwrap().image
}

/// (test image, reference float mean, reference 8-bit mean)
const CASES: [(&str, f64, f64); 2] =
    [("path_traced_8spp.exr", 0.085875, 0.087243), ("split_sum.exr", 0.144596, 0.148139)];

#[test]
fn hdr_flip_matches_the_reference_implementation() {
    let reference = load("reference.exr");
    // The reference's exposure range for this image: -1.3478 to 2.6041 stops, 4 exposures.
    let (start, stop) = exposure_range(&reference);
    assert!((start - -1.347_827_6).abs() < 1e-4 && (stop - 2.604_137_2).abs() < 1e-4, "{start} {stop}");
    assert!((default_pixels_per_degree() - 67.020_645).abs() < 1e-3);
    for (name, float_mean, eight_bit_mean) in CASES {
        let r = hdr_flip(&load(name), &reference, default_pixels_per_degree()).unwrap();
        assert_eq!(r.exposures, 4);
        // Same inputs as the reference's LDR-FLIP sees them: equal to 6 decimals (its own
        // precision note: means agree to six decimal points across platforms).
        assert!((r.mean - eight_bit_mean).abs() <= 2e-6, "{name}: {} vs the reference's {eight_bit_mean}", r.mean);
        // Against the reference on float inputs the 8-bit step adds 1.6% / 2.5% here; bound 3%.
        let rel = (r.mean - float_mean) / float_mean;
        assert!((0.0..0.03).contains(&rel), "{name}: {} vs {float_mean} ({rel:+.4})", r.mean);
        assert!(r.error_map.iter().all(|v| (0.0..=1.0).contains(v)));
        assert!(r.median <= r.p99 && r.p99 <= r.max);
    }
}

#[test]
fn compare_cli_writes_flip_in_its_json_and_a_flip_heatmap() {
    let dir = tempfile::tempdir().unwrap();
    let heat = dir.path().join("flip.png");
    let data = format!("{}/tests/data/flip", env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args([
            "compare",
            &format!("{data}/split_sum.exr"),
            &format!("{data}/reference.exr"),
            "--json",
            "--metric",
            "flip",
        ])
        .arg("--heatmap")
        .arg(&heat)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["flip"]["mean"].as_f64().unwrap() - 0.148139).abs() < 2e-6, "{}", v["flip"]);
    assert!(v["relmse"].as_f64().unwrap() > 0.0);
    assert_eq!(v["metric"], "flip");
    let png = image::open(&heat).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (96, 72));
    // The magma map: black where there is no error, brighter where FLIP is large; the image
    // is not one colour.
    let first = png.get_pixel(0, 0);
    assert!(png.pixels().any(|p| p != first));
    // Without --json the default summary still reports FLIP beside relMSE.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args(["compare", &format!("{data}/split_sum.exr"), &format!("{data}/reference.exr")])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("relMSE") && text.contains("HDR-FLIP mean 0.148"), "{text}");
    // A ppd that is no viewing distance is refused by name.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_envscope"))
        .args(["compare", &format!("{data}/split_sum.exr"), &format!("{data}/reference.exr"), "--ppd", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--ppd"));
}
