//! Every WGSL file in `shaders/` parses and validates with naga (CPU only, no adapter): entry
//! files are validated as the GPU tracer builds them, prefixed with `common.wgsl`, unless they
//! say `// envscope: standalone`.

use std::path::Path;

fn validate(name: &str, source: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    module
}

#[test]
fn every_wgsl_file_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let common = std::fs::read_to_string(dir.join("common.wgsl")).unwrap();
    let mut seen = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let source = if name == "common.wgsl" || text.contains("// envscope: standalone") { text.clone() } else { format!("{common}\n{text}") };
        let module = validate(&name, &source);
        if name != "common.wgsl" {
            assert!(!module.entry_points.is_empty(), "{name} has no entry point");
        }
        seen.push(name);
    }
    seen.sort();
    for expected in ["common.wgsl", "parity.wgsl", "split_sum.wgsl", "tonemap.wgsl", "trace.wgsl"] {
        assert!(seen.iter().any(|s| s == expected), "missing {expected}; found {seen:?}");
    }
}

#[test]
fn every_mirror_comment_names_a_rust_item_that_exists() {
    // `// Mirror: path::to::item` in WGSL must name something the Rust sources define, and the
    // twins' doc comments must point back at the WGSL.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut rust = String::new();
    fn collect(dir: &Path, out: &mut String) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                collect(&p, out);
            } else if p.extension().and_then(|e| e.to_str()) == Some("rs") {
                out.push_str(&std::fs::read_to_string(&p).unwrap());
            }
        }
    }
    collect(&root.join("src"), &mut rust);
    let mut checked = 0;
    for entry in std::fs::read_dir(root.join("shaders")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines().filter(|l| l.contains("// Mirror:") || l.contains(" Mirror: ")) {
            let target = line.split("Mirror:").nth(1).unwrap().split_whitespace().next().unwrap();
            let item = target.rsplit("::").next().unwrap();
            let defined = [format!("fn {item}"), format!("struct {item}"), format!("const {item}"), format!("enum {item}")]
                .iter()
                .any(|d| rust.contains(d.as_str()));
            assert!(defined, "{}: `{line}` names {item}, which no Rust source defines", path.display());
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} Mirror: comments");
    assert!(rust.matches("Mirror:").count() >= 10, "Rust twins must point back at the WGSL");
}
