//! WGSL checks on the CPU (naga, no adapter): every module the GPU tracer builds parses and
//! validates, every file in `shaders/` is part of one, `Mirror:` comments point both ways
//! between the WGSL and its Rust twins, and the integer codes are compared by name.
#![cfg(feature = "gpu")]

use std::collections::BTreeSet;
use std::path::Path;

fn validate(name: &str, source: &str) -> naga::Module {
    let module =
        naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    module
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `(file name, text)` of every `.wgsl` file.
fn wgsl_files() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(root().join("shaders"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("wgsl"))
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    out.sort();
    out
}

/// Every Rust source under `src/`, with consecutive comment lines joined into one line so a
/// `Mirror:` reference that wraps reads as one.
fn rust_sources() -> String {
    fn collect(dir: &Path, out: &mut String) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                collect(&p, out);
            } else if p.extension().and_then(|e| e.to_str()) == Some("rs") {
                out.push_str(&std::fs::read_to_string(&p).unwrap());
                out.push('\n');
            }
        }
    }
    let mut raw = String::new();
    collect(&root().join("src"), &mut raw);
    let mut joined = String::new();
    let mut in_comment = false;
    for line in raw.lines() {
        let t = line.trim_start();
        let body = t.strip_prefix("///").or_else(|| t.strip_prefix("//!")).or_else(|| t.strip_prefix("//"));
        match body {
            Some(b) if in_comment => {
                joined.push(' ');
                joined.push_str(b.trim());
            }
            Some(b) => {
                joined.push('\n');
                joined.push_str("// ");
                joined.push_str(b.trim());
                in_comment = true;
            }
            None => {
                joined.push('\n');
                joined.push_str(line);
                in_comment = false;
            }
        }
    }
    joined
}

/// WGSL functions that are not entry points: `(file, name, the comment lines above it)`.
fn wgsl_functions() -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for (file, text) in wgsl_files() {
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let Some(rest) = line.strip_prefix("fn ") else { continue };
            let name = rest.split('(').next().unwrap().trim().to_string();
            let mut j = i;
            let mut entry_point = false;
            let mut comment = Vec::new();
            while j > 0 {
                j -= 1;
                let prev = lines[j].trim();
                if prev.starts_with('@') {
                    entry_point |=
                        prev.starts_with("@compute") || prev.starts_with("@vertex") || prev.starts_with("@fragment");
                } else if let Some(c) = prev.strip_prefix("//") {
                    comment.push(c.trim().to_string());
                } else {
                    break;
                }
            }
            if !entry_point {
                comment.reverse();
                out.push((file.clone(), name, comment.join(" ")));
            }
        }
    }
    out
}

#[test]
fn every_module_validates_and_every_file_is_built() {
    let modules = envscope::gpu::all_modules();
    for (name, source) in &modules {
        let module = validate(name, source);
        assert!(!module.entry_points.is_empty(), "{name} has no entry point");
    }
    for (file, text) in wgsl_files() {
        assert!(
            modules.iter().any(|(_, src)| src.contains(text.as_str())),
            "shaders/{file} is in no module the crate builds"
        );
    }
    let names: Vec<&str> = modules.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["trace", "parity", "split_sum", "bake", "tonemap"]);
}

#[test]
fn every_wgsl_function_names_its_rust_twin_or_says_it_has_none() {
    let rust = rust_sources();
    let defines = |item: &str| {
        ["fn ", "struct ", "const ", "enum "].iter().any(|k| {
            rust.contains(&format!("{k}{item}("))
                || rust.contains(&format!("{k}{item} "))
                || rust.contains(&format!("{k}{item}<"))
                || rust.contains(&format!("{k}{item}:"))
        })
    };
    let functions = wgsl_functions();
    assert!(functions.len() >= 40, "only {} WGSL functions found", functions.len());
    for (file, name, comment) in &functions {
        let has_twin = comment.contains("Mirror:");
        assert!(
            has_twin || comment.contains("GPU only:"),
            "shaders/{file}: fn {name} has neither a `Mirror:` comment naming its Rust twin nor a `GPU only:` reason"
        );
        if has_twin {
            let target = comment.split("Mirror:").nth(1).unwrap().split_whitespace().next().unwrap();
            let item = target.trim_end_matches(['.', ',', ')']).rsplit("::").next().unwrap();
            assert!(defines(item), "shaders/{file}: fn {name} names {target}, which no Rust source defines");
        }
    }
    // Structs and constants with twins name real Rust items too.
    for (file, text) in wgsl_files() {
        for line in text.lines().filter(|l| l.contains("Mirror:")) {
            let target = line.split("Mirror:").nth(1).unwrap().split_whitespace().next().unwrap();
            let item = target.trim_end_matches(['.', ',', ')']).rsplit("::").next().unwrap();
            assert!(defines(item), "shaders/{file}: `{line}` names {target}, which no Rust source defines");
        }
    }
}

#[test]
fn every_rust_mirror_names_wgsl_that_exists_and_every_twin_points_back() {
    let rust = rust_sources();
    let files = wgsl_files();
    let mut named: BTreeSet<(String, String)> = BTreeSet::new();
    let mut references = 0;
    for line in rust.lines().filter(|l| l.contains("Mirror: `")) {
        for part in line.split("Mirror: `").skip(1) {
            let (inside, after) = part.split_once('`').unwrap_or_else(|| panic!("unclosed Mirror reference: {line}"));
            // The file follows, possibly after more backticked names ("`fn a` and `fn b` in shaders/x.wgsl").
            let file = after
                .split("shaders/")
                .nth(1)
                .and_then(|f| f.split(".wgsl").next())
                .map(|f| format!("{f}.wgsl"))
                .unwrap_or_else(|| panic!("Mirror reference without a shaders/*.wgsl file: {line}"));
            let (_, text) = files
                .iter()
                .find(|(f, _)| *f == file)
                .unwrap_or_else(|| panic!("{line}: shaders/{file} does not exist"));
            let mut items: Vec<String> = vec![inside.to_string()];
            items.extend(after.split("shaders/").next().unwrap().split('`').skip(1).step_by(2).map(str::to_string));
            for item in items {
                let words: Vec<&str> = item.split_whitespace().collect();
                for w in words.windows(2) {
                    let (kind, name) = (w[0], w[1].trim_end_matches(['(', ')', ',']));
                    let found = match kind {
                        "fn" => text.lines().any(|l| l.starts_with(&format!("fn {name}("))),
                        "struct" => text.lines().any(|l| l.starts_with(&format!("struct {name} "))),
                        _ => continue,
                    };
                    assert!(found, "{line}: shaders/{file} has no {kind} {name}");
                    named.insert((file.clone(), name.to_string()));
                    references += 1;
                }
            }
        }
    }
    assert!(references >= 40, "only {references} Rust Mirror references");
    for (file, name, comment) in wgsl_functions() {
        if comment.contains("Mirror:") {
            assert!(
                named.contains(&(file.clone(), name.clone())),
                "shaders/{file}: fn {name} names a Rust twin, but no Rust doc comment points back at it \
                 (`Mirror: `fn {name}` in shaders/{file}`)"
            );
        }
    }
}

#[test]
fn shaders_compare_codes_by_name() {
    let constants = envscope::gpu::codes::wgsl_constants();
    let all: String = wgsl_files().into_iter().map(|(_, t)| t).collect();
    for (name, _) in envscope::gpu::codes::all() {
        assert!(constants.contains(&format!("const {name}: u32")));
        assert!(all.contains(name), "the generated code {name} is used by no shader");
    }
    // The fields that hold codes are never compared with a bare number.
    for field in ["strategy", "kind", "kind.x", "masking", "params.flags.y", "params.frame.w", "tm"] {
        for op in ["==", "!="] {
            for digit in 0..10 {
                let bare = format!("{field} {op} {digit}u");
                assert!(!all.contains(&bare), "a shader compares `{bare}`: use the generated name");
            }
        }
    }
}
