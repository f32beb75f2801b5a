//! The layer rule of ARCHITECTURE.md, enforced: every `crate::…` path
//! in every library source file names a module of a lower layer, or its own module.
//! Siblings of one layer (`frequency` and `sim`; `stats` and `report` are not siblings:
//! `report` sits above `stats`) do not import each other.
//!
//! The checker reads the source text, so the rule cannot rot: a new back-import fails
//! this test with the offending file, line and text.

use std::path::{Path, PathBuf};

/// Layers, lowest first; a module of layer i may import modules of layers < i and its
/// own module.
const LAYERS: &[&[&str]] = &[
    &["linalg"],
    &["schema"],
    &["model"],
    &["dynamics"],
    &["frequency", "sim"],
    &["study"],
    &["dataset"],
    &["stats"],
    &["report"],
    // The Python bindings: a front end like the CLI, above every library layer.
    &["python"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// The top-level module a library source file belongs to (`src/frequency/margins.rs` →
/// `frequency`, `src/linalg.rs` → `linalg`); `None` for lib.rs, which only re-exports.
fn module_of(rel: &Path) -> Option<String> {
    let mut parts = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned());
    let first = parts.next()?;
    if rel.components().count() == 1 {
        let stem = first.trim_end_matches(".rs").to_string();
        return (stem != "lib").then_some(stem);
    }
    Some(first)
}

/// The top-level modules named by `crate::` paths on one line: `crate::a::b`, and the
/// groups of `use crate::{a::x, b::{y, z}}`.
fn imported_modules(line: &str) -> Vec<String> {
    let code = match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    };
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        // Not part of a longer identifier (`flexmc_crate::`).
        let before = rest[..i].chars().last();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            // Top-level items of the brace group.
            let mut depth = 0;
            let mut item = String::new();
            for ch in group.chars() {
                match ch {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(first_segment(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(ch);
            }
            if !item.trim().is_empty() {
                out.push(first_segment(&item));
            }
        } else {
            out.push(first_segment(rest));
        }
    }
    out.retain(|m| !m.is_empty());
    out
}

fn first_segment(s: &str) -> String {
    s.trim()
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

/// Violations of the rule in one file's text: "file:line: text (module → imported)".
fn violations(rel: &Path, text: &str) -> Vec<String> {
    let Some(module) = module_of(rel) else {
        return Vec::new();
    };
    let Some(own) = layer_of(&module) else {
        return vec![format!(
            "{}: module '{module}' is in no layer of ARCHITECTURE.md",
            rel.display()
        )];
    };
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("//") {
            continue;
        }
        for m in imported_modules(line) {
            if m == module || m == "self" || m == "super" {
                continue;
            }
            let ok = match layer_of(&m) {
                Some(l) => l < own,
                None => false,
            };
            if !ok {
                out.push(format!(
                    "{}:{}: {} ({module} may not import {m})",
                    rel.display(),
                    n + 1,
                    line.trim()
                ));
            }
        }
    }
    out
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().and_then(|x| x.to_str()) == Some("rs") {
            out.push(p);
        }
    }
}

#[test]
fn every_library_import_goes_down_the_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let mut bad = Vec::new();
    let mut checked = 0;
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        // The command-line front end (the binary: main.rs and cli/) is the top layer
        // and imports the library by name, not through `crate::`.
        if rel == Path::new("main.rs") || rel.starts_with("cli") {
            continue;
        }
        checked += 1;
        bad.extend(violations(rel, &std::fs::read_to_string(f).unwrap()));
    }
    assert!(
        checked > 20,
        "only {checked} source files found under {}",
        src.display()
    );
    assert!(bad.is_empty(), "layer rule broken:\n{}", bad.join("\n"));
}

#[test]
fn a_back_import_is_reported_with_its_file_and_line() {
    // A kernel importing the study layer, a model importing a sibling's layer above it,
    // and a grouped import with one bad member.
    let fixture = "use crate::linalg::Lti;\n\
                   // use crate::cli::run; (a comment: not an import)\n\
                   use crate::study::evaluate_sample;\n";
    let v = violations(Path::new("linalg/blockdiag.rs"), fixture);
    assert_eq!(v.len(), 1, "{v:?}");
    assert_eq!(
        v[0],
        "linalg/blockdiag.rs:3: use crate::study::evaluate_sample; (linalg may not import study)"
    );
    let v = violations(
        Path::new("frequency/margins.rs"),
        "use crate::{dynamics::linear::LinearModel, sim::{integrate, simulate}};",
    );
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].ends_with("(frequency may not import sim)"), "{v:?}");
    let v = violations(
        Path::new("model/vehicle.rs"),
        "let x = crate::dataset::Table::new();",
    );
    assert_eq!(v.len(), 1, "{v:?}");
    // Imports down the layers and within a module are fine.
    assert!(violations(
        Path::new("stats/check.rs"),
        "use crate::{dataset::read_parts, stats::summarize, linalg::C64};"
    )
    .is_empty());
    assert!(violations(Path::new("lib.rs"), "pub use crate::cli::x;").is_empty());
}
