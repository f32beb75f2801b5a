//! On a real Slurm: the job-array script, submitted verbatim to a
//! single-node Slurm started from the distribution's packages (`tests/slurm/start.sh`;
//! needs root, which CI has), fills one dataset identical, table by table, to a
//! single-process run; a task cancelled mid-run (`scancel`) and resubmitted alone
//! completes it identically. Without root and outside CI the test says so on one line
//! and passes; under `CI=true` that is a failure.

mod common;

use std::path::{Path, PathBuf};

use common::flexmc;
use std::process::Command;
use std::time::{Duration, Instant};

const SCRIPT: &str = "tests/slurm/array.sh";

/// Stops the daemons this test started (by their pid files) when dropped.
struct Daemons(Vec<String>);

impl Drop for Daemons {
    fn drop(&mut self) {
        for f in self.0.iter().rev() {
            if let Ok(pid) = std::fs::read_to_string(f) {
                let _ = Command::new("kill").arg(pid.trim()).status();
            }
        }
    }
}

fn start_slurm() -> Result<Daemons, String> {
    let o = Command::new("bash")
        .arg("tests/slurm/start.sh")
        .output()
        .map_err(|e| format!("slurm test: cannot run tests/slurm/start.sh: {e}"))?;
    if !o.status.success() {
        return Err(String::from_utf8_lossy(&o.stderr).trim().to_string());
    }
    Ok(Daemons(
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(str::to_string)
            .collect(),
    ))
}

/// `sbatch ARGS` with flexmc on the PATH and the dataset directory in OUT.
fn sbatch(out: &Path, logs: &Path, args: &[&str]) -> String {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_flexmc"));
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = Command::new("sbatch")
        .arg("--parsable")
        .arg("-o")
        .arg(logs.join("slurm-%A_%a.out"))
        .args(args)
        .env("PATH", path)
        .env("OUT", out)
        .output()
        .expect("sbatch runs");
    assert!(
        o.status.success(),
        "sbatch {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

fn tables(dir: &Path) -> Vec<(String, Vec<common::Col>)> {
    common::dataset_columns(dir, &["samples", "margins", "modes"])
}

fn wait_until(what: &str, limit_s: u64, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(
            t0.elapsed().as_secs() < limit_s,
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn job_finished(id: &str) -> bool {
    let o = Command::new("squeue")
        .args(["-h", "-j", id])
        .output()
        .expect("squeue runs");
    String::from_utf8_lossy(&o.stdout).trim().is_empty()
}

#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn readme_job_array_on_a_real_slurm_equals_one_process_and_survives_scancel() {
    // The script submitted is the one docs/studies.md shows, byte for byte.
    let readme = std::fs::read_to_string("docs/studies.md").unwrap();
    let script = std::fs::read_to_string(SCRIPT).unwrap();
    assert!(
        readme.contains(&format!("```sh\n{script}```")),
        "docs/studies.md's job script and {SCRIPT} differ"
    );
    assert!(!script.contains("sleep") && !script.contains("--resume"));
    let _daemons = match start_slurm() {
        Ok(d) => d,
        Err(msg) if std::env::var("CI").as_deref() != Ok("true") => {
            println!("{msg}; skipped (it runs under CI=true, as root)");
            return;
        }
        Err(msg) => panic!("{msg}"),
    };
    let d = common::scratch("slurm", "array");
    let study = "dispersions/greensite-maxq.toml";

    // 1. Four array tasks started by one command line vs one process.
    let t0 = Instant::now();
    let (code, _, err) = flexmc(&[
        "run",
        study,
        "--samples",
        "500",
        "--out",
        d.join("one").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let t_one = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let id = sbatch(
        &d.join("array"),
        &d,
        &["--wait", SCRIPT, "--samples", "500"],
    );
    let t_array = t0.elapsed().as_secs_f64();
    for task in 0..4 {
        let log =
            std::fs::read_to_string(d.join(format!("slurm-{id}_{task}.out"))).unwrap_or_default();
        assert!(
            log.contains(&format!("shard {}/4", task + 1)),
            "task {task}: {log}"
        );
    }
    assert_eq!(tables(&d.join("one")), tables(&d.join("array")));
    let (code, status, _) = flexmc(&["status", d.join("array").to_str().unwrap()]);
    assert_eq!(code, 0, "{status}");
    println!(
        "slurm array of 4 (1 cpu each) vs one process: identical tables; {t_array:.1} s vs {t_one:.1} s (500 samples)"
    );

    // 2. Cancel task 1 once it has written a chunk; the others finish; the dataset is
    //    incomplete and refused; task 1 resubmitted alone completes it identically.
    let out = d.join("cancel");
    let (code, _, err) = flexmc(&[
        "run",
        study,
        "--samples",
        "1500",
        "--out",
        d.join("one1500").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let id = sbatch(&out, &d, &[SCRIPT, "--samples", "1500"]);
    // Shard 2/4 holds chunk 1 (samples 64-127) and every fourth after it.
    let first_of_task1 = out.join("samples").join("part-000000064-000000127.parquet");
    wait_until("task 1's first chunk", 300, || first_of_task1.exists());
    let o = Command::new("scancel")
        .arg(format!("{id}_1"))
        .status()
        .unwrap();
    assert!(o.success());
    wait_until("the array to end", 600, || job_finished(&id));
    let log1 = std::fs::read_to_string(d.join(format!("slurm-{id}_1.out"))).unwrap_or_default();
    println!("cancelled task's log: {}", log1.trim());
    let (code, status, _) = flexmc(&["status", out.to_str().unwrap()]);
    assert_eq!(code, 1, "incomplete after scancel: {status}");
    let (code, _, err) = flexmc(&["check", out.to_str().unwrap()]);
    assert_eq!(code, 2, "check refuses the incomplete dataset: {err}");
    assert!(err.contains("incomplete dataset"), "{err}");
    sbatch(
        &out,
        &d,
        &[
            "--wait",
            "--array=1",
            SCRIPT,
            "--samples",
            "1500",
            "--shard",
            "2/4",
        ],
    );
    assert_eq!(tables(&d.join("one1500")), tables(&out));
    let (code, status, _) = flexmc(&["status", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{status}");
}
