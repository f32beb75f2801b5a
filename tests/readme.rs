//! README's sample outputs are what the program prints (issue 15): every fenced block
//! in README.md whose first line is `$ flexmc …` is run, and its stdout must equal the
//! rest of the block line for line.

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

#[test]
fn readme_command_outputs_are_what_the_binary_prints() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let blocks = command_blocks(&readme);
    assert!(
        blocks.iter().any(|(c, _)| c.starts_with("margins ")),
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

/// Issue 17: README's table of how the nominal margins change between the `paper`
/// and `exact` fidelities is computed here from the library (FLEXMC_BLESS=1 prints
/// it); the README must hold it verbatim.
#[test]
fn readme_fidelity_table_is_what_the_library_computes() {
    use flexmc::frequency::margins::{analyze, GridOptions, MarginReport};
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
            let mut v =
                flexmc::model::vehicle::load(format!("{root}/dispersions/vehicles/{file}.toml"))
                    .unwrap();
            v.def.model.fidelity = fidelity;
            let ctrl =
                flexmc::model::control::validate(&v, v.def.control.as_ref().unwrap()).unwrap();
            let r = analyze(&v, 0, &ctrl, Default::default(), &GridOptions::default()).unwrap();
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
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    assert!(
        readme.contains(&table),
        "README's fidelity table differs from the library's:\n{table}"
    );
}
