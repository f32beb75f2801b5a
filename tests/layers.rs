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
    &["tune", "reliability"],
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

// ---- The size rule: no function over 150 lines, no file over 800 ----

/// Most lines of one function, from its `fn` line to its closing brace.
const MAX_FN_LINES: usize = 150;
/// Most lines of one source file.
const MAX_FILE_LINES: usize = 800;
/// The only files the size rule spares: ports of LAPACK kernels, kept step for step
/// beside the routines they follow (`dlahqr`, `dlaexc`, the block diagonalization).
const SIZE_EXEMPT: [&str; 2] = ["linalg/realschur.rs", "linalg/blockdiag.rs"];

/// The text with comments, string and character literals blanked (newlines kept), so
/// that braces and `fn` inside them do not count.
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let keep_newlines = |s: &[char], out: &mut String| {
        for c in s {
            out.push(if *c == '\n' { '\n' } else { ' ' });
        }
    };
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        let prev_ident = i > 0 && (b[i - 1].is_alphanumeric() || b[i - 1] == '_');
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let (start, mut depth) = (i, 0);
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            keep_newlines(&b[start..i.min(b.len())], &mut out);
        } else if c == 'r' && !prev_ident && matches!(next, Some('"') | Some('#')) {
            // Raw string r"…" / r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let start = i;
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|h| b.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            keep_newlines(&b[start..j.min(b.len())], &mut out);
            i = j;
        } else if c == '"' {
            let start = i;
            i += 1;
            while i < b.len() && b[i] != '"' {
                i += if b[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
            keep_newlines(&b[start..i.min(b.len())], &mut out);
        } else if c == '\'' {
            // A character literal ('x', '\n', '\u{..}'), not a lifetime ('a).
            let end = if next == Some('\\') {
                (i + 2..b.len().min(i + 12)).find(|&k| b[k] == '\'')
            } else if b.get(i + 2) == Some(&'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    keep_newlines(&b[i..=e], &mut out);
                    i = e + 1;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// (name, first line, lines) of every function with a body in a source text.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text);
    let b: Vec<char> = code.chars().collect();
    let line_of = |k: usize| b[..k].iter().filter(|c| **c == '\n').count() + 1;
    let mut out = Vec::new();
    let mut i = 0;
    while i + 3 < b.len() {
        let is_fn = b[i] == 'f'
            && b[i + 1] == 'n'
            && b[i + 2].is_whitespace()
            && (i == 0 || !(b[i - 1].is_alphanumeric() || b[i - 1] == '_'));
        if !is_fn {
            i += 1;
            continue;
        }
        let name: String = b[i + 3..]
            .iter()
            .skip_while(|c| c.is_whitespace())
            .take_while(|c| c.is_alphanumeric() || **c == '_')
            .collect();
        // The body: the first `{` at bracket depth 0 of the signature (a `;` first: a
        // declaration without body).
        let mut j = i + 3;
        let mut depth = 0i32;
        while j < b.len() {
            match b[j] {
                '(' | '[' | '<' => depth += 1,
                ')' | ']' => depth -= 1,
                '>' if b[j - 1] != '-' && b[j - 1] != '=' => depth -= 1,
                '{' if depth <= 0 => break,
                ';' if depth <= 0 => break,
                _ => {}
            }
            j += 1;
        }
        if j >= b.len() || b[j] == ';' {
            i = j;
            continue;
        }
        let mut k = j;
        let mut braces = 0;
        while k < b.len() {
            if b[k] == '{' {
                braces += 1;
            } else if b[k] == '}' {
                braces -= 1;
                if braces == 0 {
                    break;
                }
            }
            k += 1;
        }
        let (l0, l1) = (line_of(i), line_of(k.min(b.len() - 1)));
        out.push((name, l0, l1 - l0 + 1));
        i += 3;
    }
    out
}

/// Breaks of the size rule in one file: "file: … lines" and "file:line: fn … lines".
fn size_violations(rel: &str, text: &str) -> Vec<String> {
    if SIZE_EXEMPT.contains(&rel) {
        return Vec::new();
    }
    let mut out = Vec::new();
    let n = text.lines().count();
    if n > MAX_FILE_LINES {
        out.push(format!("{rel}: {n} lines (at most {MAX_FILE_LINES})"));
    }
    for (name, line, len) in functions(text) {
        if len > MAX_FN_LINES {
            out.push(format!(
                "{rel}:{line}: fn {name} has {len} lines (at most {MAX_FN_LINES})"
            ));
        }
    }
    out
}

#[test]
fn no_function_over_150_lines_and_no_file_over_800_outside_the_ported_kernels() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let mut bad = Vec::new();
    let mut fns = 0;
    for f in &files {
        let rel = f
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let text = std::fs::read_to_string(f).unwrap();
        fns += functions(&text).len();
        bad.extend(size_violations(&rel, &text));
    }
    assert!(fns > 500, "only {fns} functions found");
    assert!(bad.is_empty(), "size rule broken:\n{}", bad.join("\n"));
}

#[test]
fn a_long_function_or_file_is_reported_and_the_scanner_skips_literals() {
    let body = |n: usize| "    let x = 1;\n".repeat(n);
    // 151 lines: the fn line, 149 body lines, the closing brace.
    let long = format!("fn long() {{\n{}}}\n", body(149));
    let v = size_violations("model/x.rs", &long);
    assert_eq!(v, vec!["model/x.rs:1: fn long has 151 lines (at most 150)"]);
    let ok = format!("fn fits() {{\n{}}}\n", body(148));
    assert!(size_violations("model/x.rs", &ok).is_empty());
    let file = "// a line\n".repeat(801);
    assert_eq!(
        size_violations("model/y.rs", &file),
        vec!["model/y.rs: 801 lines (at most 800)"]
    );
    assert!(size_violations("linalg/realschur.rs", &file).is_empty());
    // Braces and `fn` in strings, raw strings, chars and comments do not count; a
    // generic signature with `->` and a where clause finds its body.
    let tricky = "fn a<T: Into<f64>>(x: T) -> Vec<f64> where T: Copy {\n    let s = \"} fn b() {\";\n    let r = r#\"{\"#;\n    let c = '{';\n    // fn c() {\n    vec![x.into()]\n}\nfn d(&self) -> &'static str { \"x\" }\ntrait T { fn e(&self); }\n";
    let f = functions(tricky);
    assert_eq!(
        f,
        vec![("a".to_string(), 1, 7), ("d".to_string(), 8, 1)],
        "{f:?}"
    );
}

// ---- Within a layer: no two modules import each other ----

/// The module path of a library source file (`frequency/margins.rs` →
/// `frequency::margins`, `frequency/mod.rs` → `frequency`).
fn module_path(rel: &Path) -> String {
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if let Some(last) = parts.last_mut() {
        *last = last.trim_end_matches(".rs").to_string();
        if last == "mod" || last == "lib" {
            parts.pop();
        }
    }
    parts.join("::")
}

/// The known modules a source text names through `crate::…` or `super::…` paths
/// (comments skipped), each resolved to the longest module path it starts with.
fn module_refs(own: &str, text: &str, known: &[String]) -> Vec<String> {
    let code = code_only(text);
    let parent = own.rsplit_once("::").map_or("", |(p, _)| p);
    let mut out = Vec::new();
    for (prefix, base) in [("crate::", ""), ("super::", parent)] {
        let mut rest = code.as_str();
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            rest = &rest[i + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let path: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
            let full = |segs: &[&str]| {
                let tail = segs.join("::");
                match (base.is_empty(), tail.is_empty()) {
                    (true, _) => tail,
                    (false, true) => base.to_string(),
                    (false, false) => format!("{base}::{tail}"),
                }
            };
            while !segs.is_empty() && !known.contains(&full(&segs)) {
                segs.pop();
            }
            let m = full(&segs);
            if !m.is_empty() && m != own && known.contains(&m) {
                out.push(m);
            }
        }
    }
    out.sort();
    out.dedup();
    out
}

/// Pairs of modules that import each other, neither inside the other (a parent and
/// its own child files may share items both ways).
fn mutual_imports(files: &[(String, String)]) -> Vec<String> {
    let known: Vec<String> = files.iter().map(|(m, _)| m.clone()).collect();
    let refs: Vec<(String, Vec<String>)> = files
        .iter()
        .map(|(m, text)| (m.clone(), module_refs(m, text, &known)))
        .collect();
    let inside = |a: &str, b: &str| a.starts_with(&format!("{b}::"));
    let mut out = Vec::new();
    for (a, ra) in &refs {
        for b in ra {
            let back = refs.iter().any(|(m, rb)| m == b && rb.contains(a));
            if back && a < b && !inside(a, b) && !inside(b, a) {
                out.push(format!("{a} <-> {b}"));
            }
        }
    }
    out
}

#[test]
fn no_two_library_modules_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    sources(&src, &mut paths);
    paths.sort();
    let files: Vec<(String, String)> = paths
        .iter()
        .filter_map(|f| {
            let rel = f.strip_prefix(&src).unwrap();
            let lib = rel != Path::new("main.rs") && !rel.starts_with("cli");
            lib.then(|| (module_path(rel), std::fs::read_to_string(f).unwrap()))
        })
        .collect();
    assert!(files.len() > 20, "only {} source files", files.len());
    let cycles = mutual_imports(&files);
    assert!(
        cycles.is_empty(),
        "modules importing each other:\n{}",
        cycles.join("\n")
    );
}

#[test]
fn a_mutual_import_between_siblings_is_reported_and_a_parent_child_pair_is_not() {
    let f = |m: &str, t: &str| (m.to_string(), t.to_string());
    let files = vec![
        f("frequency", "pub mod disk;\npub mod margins;\n"),
        f(
            "frequency::margins",
            "pub use super::disk::*;\nuse super::TWO_PI;\n",
        ),
        f(
            "frequency::disk",
            "use crate::frequency::margins::refine;\n// use super::peaks;\n",
        ),
        f("frequency::margins::per_loop", "use super::*;\n"),
    ];
    assert_eq!(
        mutual_imports(&files),
        vec!["frequency::disk <-> frequency::margins".to_string()]
    );
    // The same files without the back import: nothing to report (margins → disk, and
    // margins with its own child per_loop both ways through `super::*`).
    let mut fixed = files.clone();
    fixed[2] = f("frequency::disk", "use super::TWO_PI;\n");
    fixed[1]
        .1
        .push_str("mod per_loop;\npub use per_loop::*;\nuse self::per_loop::x;\n");
    assert!(
        mutual_imports(&fixed).is_empty(),
        "{:?}",
        mutual_imports(&fixed)
    );
}
