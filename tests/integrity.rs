//! Datasets you can trust overnight. Every hostile thing that happens to a
//! dataset directory — SIGKILLs during chunk writes and during the envelope phase,
//! truncated, zero-byte and foreign part files, a deleted `margins/` part, a second
//! `--force` writer, concurrent shards and concurrent copies of one run, SIGINT and
//! SIGTERM — ends either in a dataset identical (every table, by value) to the
//! uninterrupted run or in a clear refusal; nothing reports PASS on incomplete data.
//! Any byte changed after a part was sealed is corrupt (the seeded test below).

mod common;

use std::path::{Path, PathBuf};

use common::flexmc;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_flexmc")
}

/// The gust study (margins, a simulation and envelopes) with `samples`, chunks of 8.
fn gust_study(dir: &Path, samples: u64) -> PathBuf {
    let text = std::fs::read_to_string("dispersions/greensite-maxq-gust.toml").unwrap();
    let root = std::fs::canonicalize("dispersions").unwrap();
    let text = text
        .replace("samples = 200", &format!("samples = {samples}"))
        .replace("chunk_samples = 32", "chunk_samples = 8")
        .replace("\"vehicles/", &format!("\"{}/vehicles/", root.display()));
    let p = dir.join("gust.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn spawn(args: &[&str]) -> Child {
    Command::new(exe())
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn parts(dir: &Path, table: &str) -> usize {
    std::fs::read_dir(dir.join(table))
        .map(|r| {
            r.flatten()
                .filter(|e| e.path().extension().is_some_and(|x| x == "parquet"))
                .count()
        })
        .unwrap_or(0)
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < Duration::from_secs(120), "timed out: {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

const TABLES: [&str; 3] = ["samples", "margins", "modes"];

fn tables(dir: &Path, t: &[&str]) -> Vec<(String, Vec<common::Col>)> {
    common::dataset_columns(dir, t)
}

/// Every reader refuses the dataset as incomplete (exit 2, naming it), and status
/// exits 1 (incomplete) or 2 (corrupt).
fn assert_refused(dir: &Path) {
    let d = dir.to_str().unwrap();
    for cmd in [vec!["check", d], vec!["summary", d], vec!["report", d]] {
        let (code, out, err) = flexmc(&cmd);
        assert_eq!(code, 2, "{cmd:?} on an incomplete dataset: {out}{err}");
        if err.contains("corrupt dataset") {
            // Changed after it was written: no option reads it.
            assert!(err.contains("the next `flexmc run`"), "{cmd:?}: {err}");
        } else {
            assert!(err.contains("incomplete dataset"), "{cmd:?}: {err}");
            // The command line says which option uses the complete chunks anyway.
            assert!(
                err.contains("(pass --allow-incomplete to use the "),
                "{cmd:?}: {err}"
            );
        }
        assert!(!out.contains("PASS"), "{cmd:?}: {out}");
    }
    let (code, out, _) = flexmc(&["status", d]);
    assert!(code == 1 || code == 2, "status: {out}");
}

#[test]
fn sigkills_during_chunk_writes_and_envelopes_end_in_the_uninterrupted_dataset() {
    let d = common::scratch("integrity", "kills");
    let s = gust_study(&d, 40);
    let s = s.to_str().unwrap();
    let full = d.join("full");
    let (code, _, err) = flexmc(&["run", s, "--out", full.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let all = ["samples", "margins", "modes", "time_histories", "envelopes"];
    let want = tables(&full, &all);
    // Kill points spread over the run: after k complete chunks (k = 0..5 of 6), and
    // at the envelope phase (every chunk present, envelopes not yet written).
    let out = d.join("killed");
    let o = out.to_str().unwrap();
    let mut kills = 0;
    for k in [0usize, 1, 2, 3, 4, 5, 6] {
        let mut child = spawn(&["run", s, "--threads", "1", "--out", o]);
        wait_for("a chunk boundary", || {
            parts(&out, "samples") > k
                || child.try_wait().unwrap().is_some()
                || (k == 6 && parts(&out, "samples") == 6)
        });
        let _ = child.kill(); // SIGKILL
        let status = child.wait().unwrap();
        if status.success() {
            continue; // finished before the kill landed
        }
        kills += 1;
        if parts(&out, "envelopes") == 0 {
            assert_refused(&out);
        }
    }
    // The same command line completes it.
    let (code, out_text, err) = flexmc(&["run", s, "--out", o]);
    assert_eq!(code, 0, "{err}");
    println!("{kills} SIGKILLs; final run: {out_text}");
    assert!(kills >= 3, "too few kills landed ({kills})");
    assert_eq!(tables(&out, &all), want);
    let (code, status, _) = flexmc(&["status", o]);
    assert_eq!(code, 0, "{status}");
    // No temporary files or chunk locks are left.
    for t in all.iter().chain(&["locks"]) {
        for e in std::fs::read_dir(out.join(t)).unwrap().flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            assert!(
                !n.contains(".tmp-flexmc") && !n.starts_with("chunk-"),
                "{t}/{n}"
            );
        }
    }
}

/// Damages one dataset copy with `damage`, checks the readers refuse it (or, for a
/// stray file, ignore it), then shows the same run command repairs it exactly.
fn damaged_then_repaired(name: &str, damage: impl Fn(&Path), refused: bool) {
    let d = common::scratch("integrity", name);
    let s = common::greensite_study(&d, 40);
    let s = s.to_str().unwrap();
    let full = d.join("full");
    assert_eq!(flexmc(&["run", s, "--out", full.to_str().unwrap()]).0, 0);
    let want = tables(&full, &TABLES);
    let (_, want_check, _) = flexmc(&["check", full.to_str().unwrap()]);
    let out = d.join("damaged");
    let o = out.to_str().unwrap();
    assert_eq!(flexmc(&["run", s, "--out", o]).0, 0);
    damage(&out);
    let (code, status, _) = flexmc(&["status", o]);
    if refused {
        assert_eq!(code, 2, "status names the corruption: {status}");
        assert_refused(&out);
        let (code, run_out, err) = flexmc(&["run", s, "--out", o]);
        assert_eq!(code, 0, "{err}");
        assert!(run_out.contains("1 bad chunks recomputed"), "{run_out}");
        assert_eq!(tables(&out, &TABLES), want, "{name}: repaired exactly");
        assert_eq!(flexmc(&["status", o]).0, 0);
    } else {
        // A stray file: reported (a warning, not corruption), never read.
        assert_eq!(code, 0, "status reports the stray file: {status}");
        assert!(status.contains("stray"), "{status}");
        let (code, check, err) = flexmc(&["check", o]);
        assert!(code == 0 || code == 1, "{err}");
        assert!(err.contains("not part of the dataset"), "{err}");
        assert_eq!(check, want_check, "the stray file was not read");
    }
}

fn part(dir: &Path, table: &str, first: u64, last: u64) -> PathBuf {
    dir.join(table)
        .join(flexmc::dataset::layout::part_name(first, last))
}

#[test]
fn truncated_margins_part_is_refused_then_recomputed() {
    damaged_then_repaired(
        "truncated",
        |d| {
            let p = part(d, "margins", 8, 15);
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        },
        true,
    );
}

#[test]
fn zero_byte_samples_part_is_refused_then_recomputed() {
    damaged_then_repaired(
        "zero",
        |d| std::fs::write(part(d, "samples", 16, 23), b"").unwrap(),
        true,
    );
}

#[test]
fn deleted_margins_part_whose_samples_part_remains_is_refused_then_recomputed() {
    damaged_then_repaired(
        "deleted",
        |d| std::fs::remove_file(part(d, "margins", 24, 31)).unwrap(),
        true,
    );
}

#[test]
fn foreign_part_file_is_refused_then_recomputed() {
    // The same chunk of a dataset with another seed, put in place of this one's.
    damaged_then_repaired(
        "foreign",
        |d| {
            let other = d.parent().unwrap().join("other");
            let s = d.parent().unwrap().join("study.toml");
            let (code, _, err) = flexmc(&[
                "run",
                s.to_str().unwrap(),
                "--seed",
                "7",
                "--out",
                other.to_str().unwrap(),
            ]);
            assert_eq!(code, 0, "{err}");
            std::fs::copy(part(&other, "modes", 8, 15), part(d, "modes", 8, 15)).unwrap();
        },
        true,
    );
}

#[test]
fn stray_part_file_is_reported_and_never_read() {
    damaged_then_repaired(
        "stray",
        |d| {
            std::fs::copy(
                part(d, "margins", 0, 7),
                d.join("margins").join("part-copy.parquet"),
            )
            .unwrap();
        },
        false,
    );
}

#[test]
fn force_is_refused_while_another_process_writes_and_the_dataset_completes() {
    let d = common::scratch("integrity", "force");
    let s = common::greensite_study(&d, 120);
    let s = s.to_str().unwrap();
    let full = d.join("full");
    assert_eq!(flexmc(&["run", s, "--out", full.to_str().unwrap()]).0, 0);
    let out = d.join("busy");
    let o = out.to_str().unwrap();
    let mut a = spawn(&["run", s, "--threads", "1", "--out", o]);
    wait_for("the first chunk", || parts(&out, "samples") >= 1);
    let (code, _, err) = flexmc(&["run", s, "--seed", "7", "--force", "--out", o]);
    let finished_first = a.try_wait().unwrap().is_some();
    assert!(finished_first || code == 2, "--force while writing: {err}");
    if !finished_first {
        assert!(err.contains("another flexmc process is writing"), "{err}");
        let (code, status, _) = flexmc(&["status", o]);
        assert_eq!(code, 1, "{status}");
        assert!(
            status.contains("writer: host"),
            "live writer shown: {status}"
        );
    }
    assert!(a.wait().unwrap().success());
    assert_eq!(tables(&out, &TABLES), tables(&full, &TABLES));
}

#[test]
fn concurrent_shards_and_concurrent_copies_fill_one_dataset_without_resume() {
    let d = common::scratch("integrity", "concurrent");
    let s = common::greensite_study(&d, 80);
    let s = s.to_str().unwrap();
    let full = d.join("full");
    assert_eq!(flexmc(&["run", s, "--out", full.to_str().unwrap()]).0, 0);
    let want = tables(&full, &TABLES);
    // Four shards started at the same instant, one command line each, no --resume.
    let out = d.join("shards");
    let o = out.to_str().unwrap();
    let kids: Vec<Child> = (1..=4)
        .map(|k| {
            spawn(&[
                "run",
                s,
                "--threads",
                "1",
                "--shard",
                &format!("{k}/4"),
                "--out",
                o,
            ])
        })
        .collect();
    for k in kids {
        let o = k.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(tables(&out, &TABLES), want);
    // Two unsharded copies share the work: every chunk computed once.
    let out = d.join("copies");
    let o = out.to_str().unwrap();
    let kids: Vec<Child> = (0..2)
        .map(|_| spawn(&["run", s, "--threads", "1", "--out", o]))
        .collect();
    let mut run_chunks = 0;
    for k in kids {
        let o = k.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let line = String::from_utf8_lossy(&o.stdout).to_string();
        let n: u64 = line
            .split("samples run (")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        run_chunks += n;
    }
    assert_eq!(
        run_chunks, 11,
        "81 samples in chunks of 8: each computed once"
    );
    assert_eq!(tables(&out, &TABLES), want);
}

#[test]
fn sigint_and_sigterm_stop_cleanly_with_a_resume_hint_and_exit_130_143() {
    let d = common::scratch("integrity", "signals");
    let s = common::greensite_study(&d, 400);
    let s = s.to_str().unwrap();
    for (sig, code) in [("INT", 130), ("TERM", 143)] {
        let out = d.join(sig);
        let o = out.to_str().unwrap();
        let child = spawn(&["run", s, "--threads", "1", "--out", o]);
        wait_for("the first chunk", || parts(&out, "samples") >= 1);
        let ok = Command::new("kill")
            .args([&format!("-{sig}"), &child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        let o2 = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o2.stderr);
        assert_eq!(o2.status.code(), Some(code), "SIG{sig}: {err}");
        assert!(
            err.contains("interrupted: ")
                && err.contains("chunks complete")
                && err.contains("--resume"),
            "SIG{sig}: {err}"
        );
        assert_refused(&out);
        let (code, _, err) = flexmc(&["run", s, "--out", o, "--resume"]);
        assert_eq!(code, 0, "{err}");
        assert_eq!(flexmc(&["status", o]).0, 0);
    }
    assert_eq!(
        tables(&d.join("INT"), &TABLES),
        tables(&d.join("TERM"), &TABLES)
    );
}

/// Library errors carry the facts and name no command-line option: the CLI and the
/// Python package each add the hint in their own words.
#[test]
fn library_errors_name_no_command_line_option() {
    use flexmc::dataset::integrity::IntegrityError;
    use flexmc::dataset::run::RunError;
    let incomplete = IntegrityError::Incomplete {
        dir: "d".into(),
        detail: "chunk 3 missing".into(),
        complete: 8,
        total: 12,
    };
    let errors: Vec<Box<dyn std::error::Error>> = vec![
        Box::new(incomplete),
        Box::new(RunError::NotADataset { dir: "d".into() }),
        Box::new(RunError::OtherDataset {
            dir: "d".into(),
            whose: "this study".into(),
            differences: vec!["seed 7 vs 8".into()],
        }),
        Box::new(RunError::WriterActive { dir: "d".into() }),
    ];
    for e in errors {
        let m = e.to_string();
        assert!(!m.contains("--") && !m.contains("`flexmc"), "{m}");
    }
    // A front end finds the refusal and its facts however the error is wrapped.
    use flexmc::dataset::run::{refusal, Refusal};
    let wrapped = RunError::Integrity(IntegrityError::Incomplete {
        dir: "d".into(),
        detail: "chunk 3 missing".into(),
        complete: 8,
        total: 12,
    });
    assert_eq!(
        refusal(&wrapped),
        Some(Refusal::Incomplete {
            message: "d: incomplete dataset: chunk 3 missing (8 complete samples of 12)".into(),
            complete: 8,
            total: 12
        })
    );
    assert_eq!(refusal(&RunError::EmptyChunks), None);
}

/// 1,000 seeded corruptions — one flipped byte, or an 8- or 256-byte run overwritten,
/// at a random offset of a random part file (samples, margins, modes, or a seal): every
/// one is corrupt for `status --verify` and refused by every reader (`Dataset::open`),
/// none yields a verdict; a few of them through the command line too, where the next
/// `run` restores the dataset exactly. Prints the verification speed.
#[test]
fn any_byte_changed_after_sealing_is_corrupt_and_the_next_run_repairs_it() {
    use flexmc::dataset::integrity::Dataset;
    use rand::{RngExt, SeedableRng};
    let d = common::scratch("integrity", "seeded-corruption");
    let s = common::greensite_study(&d, 40);
    let s = s.to_str().unwrap();
    let out = d.join("ds");
    let o = out.to_str().unwrap();
    assert_eq!(flexmc(&["run", s, "--out", o]).0, 0);
    let want = tables(&out, &TABLES);
    let mut files: Vec<PathBuf> = Vec::new();
    for t in ["samples", "margins", "modes", "seals"] {
        for e in std::fs::read_dir(out.join(t)).unwrap().flatten() {
            files.push(e.path());
        }
    }
    files.sort();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x0C02_20F7);
    let t0 = Instant::now();
    let mut hashed = 0u64;
    for case in 0..1000 {
        let f = &files[rng.random_range(0..files.len())];
        let orig = std::fs::read(f).unwrap();
        let mut bad = orig.clone();
        let len = [1usize, 8, 256][case % 3].min(bad.len());
        let at = rng.random_range(0..=bad.len() - len);
        for b in &mut bad[at..at + len] {
            *b ^= rng.random_range(1..=255u8);
        }
        std::fs::write(f, &bad).unwrap();
        let mut ds = Dataset::inspect(&out).unwrap();
        hashed += ds.verify(None);
        assert!(
            !ds.corruption().is_empty(),
            "case {case}: {} bytes at {at} of {} unnoticed",
            len,
            f.display()
        );
        let e = Dataset::open(&out, true).unwrap_err().to_string();
        assert!(e.contains("corrupt dataset"), "case {case}: {e}");
        if case % 200 == 0 {
            // Through the command line: status --verify says corrupt, check gives no
            // verdict, the next run recomputes the chunk exactly.
            let (code, status, _) = flexmc(&["status", o, "--verify"]);
            assert_eq!(code, 2, "{status}");
            assert!(status.contains("status: corrupt"), "{status}");
            let (code, check, err) = flexmc(&["check", o, "--allow-incomplete"]);
            assert_eq!(code, 2, "{err}");
            assert!(
                !check.contains("PASS") && err.contains("corrupt dataset"),
                "{check}{err}"
            );
            let (code, _, err) = flexmc(&["run", s, "--out", o]);
            assert_eq!(code, 0, "case {case}: {err}");
            assert_eq!(tables(&out, &TABLES), want, "case {case}: repaired exactly");
            assert_eq!(flexmc(&["status", o, "--verify"]).0, 0);
            // The repaired chunk has new part files: take the current bytes as pristine.
            continue;
        }
        std::fs::write(f, &orig).unwrap();
    }
    let s_total = t0.elapsed().as_secs_f64();
    println!(
        "1000 corruptions detected; verification hashed {:.1} MB in {s_total:.2} s with the inspections ({:.0} MB/s)",
        hashed as f64 / 1e6,
        hashed as f64 / 1e6 / s_total
    );
    let (code, status, _) = flexmc(&["status", o, "--verify"]);
    assert_eq!(code, 0, "{status}");
}
