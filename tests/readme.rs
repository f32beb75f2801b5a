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
