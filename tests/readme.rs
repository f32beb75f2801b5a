//! The documentation's sample outputs are what the program prints: every fenced block
//! in README.md and `docs/*.md` whose first line is `$ flexmc …` is run, and its stdout
//! must equal the rest of the block line for line; every relative link of README.md,
//! ARCHITECTURE.md and `docs/*.md` resolves (the file, and the heading of an anchor).

use std::process::Command;

/// (command line, expected stdout lines) of each `$ flexmc` block.
fn command_blocks(readme: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut lines = readme.lines();
    while let Some(line) = lines.next() {
        if !line.starts_with("```") {
            continue;
        }
        let body: Vec<&str> = lines
            .by_ref()
            .take_while(|l| !l.starts_with("```"))
            .collect();
        if let Some(cmd) = body.first().and_then(|l| l.strip_prefix("$ flexmc ")) {
            out.push((
                cmd.to_string(),
                body[1..].iter().map(|s| s.to_string()).collect(),
            ));
        }
    }
    out
}

/// README.md, ARCHITECTURE.md and every `docs/*.md`, as (path relative to the
/// repository, text).
fn documents() -> Vec<(String, String)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut names = vec!["README.md".to_string(), "ARCHITECTURE.md".to_string()];
    let mut docs: Vec<String> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    names.extend(docs);
    names
        .into_iter()
        .map(|n| {
            let text = std::fs::read_to_string(root.join(&n)).unwrap();
            (n, text)
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, spaces to `-`, punctuation dropped.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The relative links `[text](target)` of a Markdown text, outside code blocks.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            let Some(end) = rest.find(')') else { break };
            let target = &rest[..end];
            if !target.contains("://") && !target.starts_with("mailto:") {
                out.push(target.to_string());
            }
            rest = &rest[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_of_the_documentation_resolves() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for (name, text) in documents() {
        let dir = root.join(&name).parent().unwrap().to_path_buf();
        for target in links(&text) {
            let (file, frag) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target.as_str(), None),
            };
            let path = if file.is_empty() {
                root.join(&name)
            } else {
                dir.join(file)
            };
            assert!(
                path.exists(),
                "{name}: link to {target}: no {}",
                path.display()
            );
            if let Some(a) = frag {
                let t = std::fs::read_to_string(&path).unwrap();
                assert!(
                    t.lines()
                        .filter_map(|l| l
                            .trim_start_matches('#')
                            .strip_prefix(' ')
                            .filter(|_| l.starts_with('#')))
                        .any(|h| anchor(h) == a),
                    "{name}: link to {target}: no heading with anchor #{a}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 10, "only {checked} links found");
}

#[test]
fn link_anchors_follow_the_heading_text() {
    assert_eq!(anchor("Margins of any loop"), "margins-of-any-loop");
    assert_eq!(
        anchor("Beyond the paper: the `exact` fidelity"),
        "beyond-the-paper-the-exact-fidelity"
    );
    assert_eq!(
        links("a [b](c.md#d) `x` [e](https://f)\n```\n[g](h)\n```"),
        vec!["c.md#d"]
    );
}

#[test]
fn readme_command_outputs_are_what_the_binary_prints() {
    let docs = documents();
    let blocks: Vec<(String, Vec<String>)> =
        docs.iter().flat_map(|(_, t)| command_blocks(t)).collect();
    assert!(
        command_blocks(&docs[0].1)
            .iter()
            .any(|(c, _)| c.starts_with("margins ")),
        "README shows no `$ flexmc margins` block"
    );
    for (cmd, want) in blocks {
        let o = Command::new(env!("CARGO_BIN_EXE_flexmc"))
            .args(cmd.split_whitespace())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "flexmc {cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let got: Vec<String> = String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(String::from)
            .collect();
        assert_eq!(
            got, want,
            "README block of `flexmc {cmd}` differs from the binary's output"
        );
    }
}

#[test]
fn a_drifted_readme_block_is_found() {
    let text = "intro\n```text\n$ flexmc margins v.toml\nloop disk α\n```\n```sh\ncargo run\n```\n";
    let b = command_blocks(text);
    assert_eq!(
        b,
        vec![(
            "margins v.toml".to_string(),
            vec!["loop disk α".to_string()]
        )]
    );
}

/// The table of how the nominal margins change between the `paper` and `exact`
/// fidelities (docs/theory.md) is computed here from the library (FLEXMC_BLESS=1
/// prints it); the document must hold it verbatim.
#[test]
fn readme_fidelity_table_is_what_the_library_computes() {
    use flexmc::frequency::{
        analysis::analyze,
        margins::{GridOptions, MarginReport},
    };
    use flexmc::schema::vehicle::Fidelity;
    let root = env!("CARGO_MANIFEST_DIR");
    let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    let peak = |r: &MarginReport, lp: &str, kind: &str| {
        r.modes
            .iter()
            .filter(|m| m.loop_name == lp && (m.kind.as_str() == "slosh") == (kind == "slosh"))
            .map(|m| m.peak_gain_db)
            .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.max(b))))
    };
    let mut table = String::from(
        "| vehicle | loop | fidelity | GMlow dB | GMhighAll dB | PM deg | disk α | max bending peak dB | max slosh peak dB |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for (file, lp) in [
        ("greensite-maxq", "pitch"),
        ("heavy-lift-liftoff", "pitch"),
        ("heavy-lift-maxq", "pitch"),
        ("heavy-lift-prestaging", "pitch"),
        ("heavy-lift-maxq", "roll"),
        ("fin-missile", "pitch"),
    ] {
        for fidelity in [Fidelity::Paper, Fidelity::Exact] {
            let v =
                flexmc::model::vehicle::load(format!("{root}/dispersions/vehicles/{file}.toml"))
                    .unwrap()
                    .with_fidelity(fidelity);
            let ctrl = v.control().unwrap().clone();
            let r = analyze(
                &v.condition(0).unwrap().with_control(&ctrl),
                Default::default(),
                &GridOptions::default(),
            )
            .unwrap();
            let l = r.loops.iter().find(|l| l.loop_name == lp).unwrap();
            table.push_str(&format!(
                "| {file} | {lp} | {} | {} | {} | {} | {:.4} | {} | {} |\n",
                if fidelity == Fidelity::Paper {
                    "paper"
                } else {
                    "exact"
                },
                f(l.classical.gm_low_db),
                f(l.classical.gm_high_all_db),
                f(l.classical.pm_deg),
                l.disk.alpha,
                f(peak(&r, lp, "elastic")),
                f(peak(&r, lp, "slosh")),
            ));
        }
    }
    if std::env::var("FLEXMC_BLESS").is_ok() {
        println!("{table}");
    }
    let theory = std::fs::read_to_string(format!("{root}/docs/theory.md")).unwrap();
    assert!(
        theory.contains(&table),
        "docs/theory.md's fidelity table differs from the library's:\n{table}"
    );
}
