//! Hostile input, bounded. Every class of nonsense a user (or a typo) can
//! feed `flexmc run` and `flexmc margins` is refused before any work starts — exit 2,
//! the file and field named, no dataset directory left behind — or runs bounded; no
//! case panics and none runs longer than its time limit. The test prints the table
//! the "Hostile input" section of docs/validation.md reports.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const VEHICLE: &str = "dispersions/vehicles/greensite-maxq.toml";
const STUDY: &str = "dispersions/greensite-maxq.toml";
const LIMIT: Duration = Duration::from_secs(20);

struct Outcome {
    code: Option<i32>,
    stderr: String,
    elapsed: Duration,
}

/// Runs flexmc with a time limit (killed past it: the case then fails as a hang).
fn flexmc(args: &[&str]) -> Outcome {
    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_flexmc"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        if let Some(_st) = child.try_wait().unwrap() {
            break;
        }
        if t0.elapsed() > LIMIT {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    Outcome {
        code: o.status.code(),
        stderr: String::from_utf8_lossy(&o.stderr).into(),
        elapsed: t0.elapsed(),
    }
}

/// [`flexmc`] with its address space limited to 2 GiB (`ulimit -v`): a case that
/// allocated before checking its count would abort instead of exiting 2.
fn flexmc_limited(args: &[&str]) -> Outcome {
    let t0 = Instant::now();
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 2097152; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_flexmc"))
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    Outcome {
        code: o.status.code(),
        stderr: String::from_utf8_lossy(&o.stderr).into(),
        elapsed: t0.elapsed(),
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("hostile")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The shipped vehicle with `from` replaced by `to` (exactly once).
fn vehicle_with(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(VEHICLE).unwrap();
    assert_eq!(text.matches(from).count(), 1, "'{from}' must occur once");
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p
}

/// The shipped study on vehicle `v`, with `from` replaced by `to` in the study text.
fn study_with(dir: &Path, name: &str, v: &Path, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(STUDY)
        .unwrap()
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", v.display().to_string()),
        )
        .replace("samples = 1000", "samples = 20");
    if !from.is_empty() {
        assert!(text.contains(from), "'{from}' not in the study");
    }
    let p = dir.join(format!("{name}-study.toml"));
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p
}

/// A refused case: exit 2, names `field`, no panic, in time, no dataset written.
fn refused(class: &str, case: &str, o: &Outcome, field: &str, out: Option<&Path>) {
    assert!(
        o.elapsed < LIMIT,
        "{class} / {case}: hung ({:?})",
        o.elapsed
    );
    assert!(
        !o.stderr.contains("panicked"),
        "{class} / {case}: panic: {}",
        o.stderr
    );
    assert_eq!(o.code, Some(2), "{class} / {case}: {}", o.stderr);
    assert!(
        o.stderr.contains(field),
        "{class} / {case}: the error does not name '{field}': {}",
        o.stderr
    );
    if let Some(out) = out {
        assert!(
            !out.exists(),
            "{class} / {case}: {} was created",
            out.display()
        );
    }
}

#[test]
fn every_class_of_bad_input_is_refused_with_its_field_named_or_bounded() {
    let d = scratch("all");
    let mut table: Vec<(&str, usize, &str)> = Vec::new();

    // 1. Physical vehicle fields: non-finite or beyond any physical magnitude.
    let fields = [
        ("mass_kg = 69800.0", "mass_kg"),
        ("thrust_n = 1.52e6", "thrust_n"),
        ("velocity_m_s = 937.7", "velocity_m_s"),
        ("dynamic_pressure_pa = 80000.0", "dynamic_pressure_pa"),
    ];
    let mut n = 0;
    for (line, field) in fields {
        for bad in ["nan", "inf", "-inf", "1e300", "-1e300", "1e16"] {
            let v = vehicle_with(
                &d,
                &format!("{field}-{n}"),
                line,
                &format!("{field} = {bad}"),
            );
            for cmd in ["margins", "run"] {
                let out = d.join(format!("ds-{field}-{n}-{cmd}"));
                let o = if cmd == "margins" {
                    flexmc(&["margins", v.to_str().unwrap()])
                } else {
                    let s = study_with(&d, &format!("{field}-{n}"), &v, "", "");
                    flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()])
                };
                refused(
                    "physical field",
                    &format!("{field} = {bad} ({cmd})"),
                    &o,
                    field,
                    Some(&out),
                );
                n += 1;
            }
        }
    }
    table.push(("non-finite or > 1e15 physical field (base mass, thrust, V, q): nan, ±inf, ±1e300, 1e16; margins and run", n, "refused, field named"));

    // 2. The nominal [control], refused by `run` at load as by `margins`.
    let control = [
        ("kp = 1.5", "kp = nan", "kp"),
        ("delay_s = 0.02", "delay_s = -0.02", "delay_s"),
        ("freq_hz = 3.03,", "freq_hz = 0.0,", "freq_hz"),
        (
            "bandwidth_hz = 11.140846016432674",
            "bandwidth_hz = 0.0",
            "bandwidth_hz",
        ),
        (
            "damping_ratio = 0.7",
            "damping_ratio = -0.7",
            "damping_ratio",
        ),
        ("pade_order = 4", "pade_order = 1000", "pade_order"),
        ("pade_order = 4", "pade_order = 0", "pade_order"),
        ("hinge = \"pitch\"", "hinge = \"tilt\"", "hinge"),
        (
            "effector = \"engine\"",
            "effector = \"engine2\"",
            "effector",
        ),
    ];
    let mut n = 0;
    for (i, (from, to, field)) in control.iter().enumerate() {
        let text = std::fs::read_to_string(VEHICLE).unwrap();
        let p = d.join(format!("control-{i}.toml"));
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let o = flexmc(&["margins", p.to_str().unwrap()]);
        refused("control", to, &o, field, None);
        let s = study_with(&d, &format!("control-{i}"), &p, "", "");
        let out = d.join(format!("ds-control-{i}"));
        let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        refused("control", to, &o, field, Some(&out));
        n += 2;
    }
    table.push(("bad nominal [control] (NaN gain, negative delay, zero notch/bandwidth, negative damping, Padé 0 or 1000, unknown hinge/effector), margins and run", n, "refused at load, field named"));

    // 3. Sizes: samples, threads, chunks, simulation length.
    let v = PathBuf::from(VEHICLE).canonicalize().unwrap();
    let s = study_with(&d, "sizes", &v, "", "");
    let ss = s.to_str().unwrap();
    let mut n = 0;
    for (args, field) in [
        (vec!["--samples", "1000000000000"], "samples"),
        (vec!["--samples", "18446744073709551615"], "samples"),
        (vec!["--threads", "0"], "--threads"),
    ] {
        let out = d.join(format!("ds-size-{n}"));
        let mut a = vec!["run", ss, "--out", out.to_str().unwrap()];
        a.extend(args.iter());
        let o = flexmc(&a);
        refused("sizes", &args.join(" "), &o, field, Some(&out));
        n += 1;
    }
    // Sampling schemes: a Saltelli design of correlated dispersions, or off its
    // blocks of d + 2; Sobol' replicates of zero.
    for (from, to, field) in [
        (
            "scheme = \"latin_hypercube\"",
            "scheme = \"saltelli\"",
            "correlations",
        ),
        (
            "scheme = \"latin_hypercube\"",
            "scheme = \"sobol\"\nreplicates = 0",
            "replicates",
        ),
    ] {
        let s = study_with(&d, &format!("scheme-{n}"), &v, from, to);
        let out = d.join(format!("ds-scheme-{n}"));
        let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        refused("sizes", to, &o, field, Some(&out));
        n += 1;
    }
    let text = std::fs::read_to_string(STUDY).unwrap();
    let independent: String = text
        .lines()
        .filter(|l| {
            !l.starts_with("group")
                && !l.starts_with("matrix")
                && !l.starts_with("[[correlations]]")
        })
        .map(|l| format!("{l}\n"))
        .collect::<String>()
        .replace("scheme = \"latin_hypercube\"", "scheme = \"saltelli\"")
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", v.display().to_string()),
        );
    let s = d.join("saltelli-study.toml");
    std::fs::write(&s, independent).unwrap();
    let out = d.join("ds-saltelli");
    let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(
        "sizes",
        "saltelli off its blocks",
        &o,
        "take 990 or 1005",
        Some(&out),
    );
    n += 1;
    // A subset study: its requirement unknown, chains not whole (also through
    // --samples), a simulation; refused before anything is written.
    let sub = std::fs::read_to_string("dispersions/greensite-maxq-subset.toml")
        .unwrap()
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", v.display().to_string()),
        );
    for (from, to, extra, field) in [
        (
            "requirement = \"rigid phase margin 30.5\"",
            "requirement = \"rigid phase margin\"",
            None,
            "subset.requirement",
        ),
        ("p0 = 0.1", "p0 = 0.07", None, "subset.p0"),
        ("p0 = 0.1", "p0 = 0.1", Some("15"), "15 points per level"),
        (
            "max_levels = 8",
            "max_levels = 1000",
            None,
            "subset.max_levels",
        ),
    ] {
        let s = d.join(format!("subset-{n}.toml"));
        std::fs::write(&s, sub.replace(from, to)).unwrap();
        let out = d.join(format!("ds-subset-{n}"));
        let mut a = vec!["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()];
        if let Some(k) = extra {
            a.extend(["--samples", k]);
        }
        let o = flexmc(&a);
        refused("sizes", to, &o, field, Some(&out));
        n += 1;
    }
    // Subset simulation settings.
    for (args, field) in [
        (["--p0", "0.3"], "p0 = 0.3"),
        (["--per-level", "0"], "--per-level"),
    ] {
        let mut a = vec!["rare-event", ss];
        a.extend(args.iter());
        let o = flexmc(&a);
        refused("sizes", &args.join(" "), &o, field, None);
        n += 1;
    }
    for (from, to, field) in [
        ("chunk_samples = 64", "chunk_samples = 0", "chunk_samples"),
        (
            "chunk_samples = 64",
            "chunk_samples = 1000000000",
            "chunk_samples",
        ),
    ] {
        let s = study_with(&d, &format!("chunk-{n}"), &v, from, to);
        let out = d.join(format!("ds-size-{n}"));
        let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        refused("sizes", to, &o, field, Some(&out));
        n += 1;
    }
    // --threads 10000 is capped (and says so), and runs in bounded time.
    let out = d.join("ds-threads");
    let o = flexmc(&[
        "run",
        ss,
        "--threads",
        "10000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.stderr.contains("using"), "{}", o.stderr);
    assert!(o.elapsed < LIMIT);
    n += 1;
    table.push((
        "sizes: --samples 1e12 and u64::MAX, --threads 0, chunk_samples 0 and 1e9; --threads 10000",
        n,
        "refused, field named; 10000 threads capped at 4 per core",
    ));

    // 4. Simulation: unbounded length, duplicate channel.
    let gust = std::fs::read_to_string("dispersions/greensite-maxq-gust.toml")
        .unwrap()
        .replace(
            "vehicle = \"vehicles/greensite-maxq.toml\"",
            &format!("vehicle = {:?}", v.display().to_string()),
        );
    let mut n = 0;
    for (from, to, field) in [
        ("duration_s = 4.0", "duration_s = 1e9", "output_dt_s"),
        ("output_dt_s = 0.01", "output_dt_s = 1e-9", "output_dt_s"),
        (
            "keep = [\"pitch_rad\", ",
            "keep = [\"pitch_rad\", \"pitch_rad\", ",
            "keep[1]",
        ),
    ] {
        let p = d.join(format!("sim-{n}.toml"));
        std::fs::write(&p, gust.replacen(from, to, 1)).unwrap();
        let out = d.join(format!("ds-sim-{n}"));
        let o = flexmc(&["run", p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        refused("simulation", to, &o, field, Some(&out));
        n += 1;
    }
    table.push((
        "[simulation] duration 1e9 s, output step 1e-9 s, a channel kept twice",
        n,
        "refused, field named",
    ));

    // 5. Requirements and names.
    let mut n = 0;
    let s = study_with(
        &d,
        "metric",
        &v,
        "metric = \"pm_deg\"",
        "metric = \"pm_dge\"",
    );
    let out = d.join("ds-metric");
    let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(
        "requirements",
        "unknown metric",
        &o,
        "requirements[0].metric",
        Some(&out),
    );
    n += 1;
    for (name, want) in [
        ("../../x", "_.._x"),
        ("/abs/olute", "_abs_olute"),
        ("", "study"),
    ] {
        let s = study_with(
            &d,
            &format!("name-{n}"),
            &v,
            "name = \"greensite-maxq\"",
            &format!("name = {name:?}"),
        );
        let cwd = d.join(format!("cwd-{n}"));
        std::fs::create_dir_all(&cwd).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_flexmc"))
            .args(["run", s.to_str().unwrap(), "--samples", "2"])
            .current_dir(&cwd)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let entries: Vec<String> = std::fs::read_dir(cwd.join("results"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .collect();
        assert_eq!(entries, vec![want.to_string()], "name {name:?}");
        n += 1;
    }
    table.push((
        "unknown requirement metric; study names '../../x', '/abs/olute', ''",
        n,
        "refused at load; names kept to one safe path component under results/",
    ));

    // 6. Malformed files: a duplicate key is named; an OS error is said once.
    let mut n = 0;
    let dup = d.join("dup.toml");
    std::fs::write(&dup, "name = \"a\"\nname = \"b\"\nsamples = 3\n").unwrap();
    let o = flexmc(&["run", dup.to_str().unwrap()]);
    refused(
        "malformed",
        "duplicate key",
        &o,
        "duplicate key `name`",
        None,
    );
    n += 1;
    for cmd in ["run", "margins", "check"] {
        let o = flexmc(&[cmd, "/nonexistent/flexmc-input.toml"]);
        refused(
            "malformed",
            "missing file",
            &o,
            "/nonexistent/flexmc-input.toml",
            None,
        );
        assert_eq!(
            o.stderr.matches("os error 2").count(),
            1,
            "{cmd}: {}",
            o.stderr
        );
        n += 1;
    }
    table.push((
        "malformed files: a duplicate key; a missing file (run, margins, check)",
        n,
        "refused, the key named, the OS error said once",
    ));

    println!("| bad-input class | cases | outcome |\n|---|---|---|");
    let mut total = 0;
    for (class, n, outcome) in &table {
        println!("| {class} | {n} | {outcome} |");
        total += n;
    }
    println!("total {total} cases: 0 panics, 0 hangs");
}

/// The cases a later hostile-input suite found: counts bounded before anything is
/// allocated (each refused in well under the time limit), a FIFO in place of a part
/// file, and nonsense that used to be accepted; every refusal names its field or
/// option. Prints its table (docs/validation.md).
#[test]
fn counts_are_bounded_before_allocating_and_the_last_nonsense_is_refused() {
    let d = scratch("bounded");
    let mut table: Vec<(&str, usize, &str)> = Vec::new();
    let fast = Duration::from_secs(5);
    let tf = |name: &str, body: &str| {
        let p = d.join(format!("{name}.toml"));
        std::fs::write(&p, body).unwrap();
        p
    };
    // Work and memory: a long delay, a huge grid, a tiny knot spacing, a huge plan.
    let delay = tf(
        "delay",
        "[[loop]]\nname = \"L\"\nnum = [1.0]\nden = [1.0, 1.0]\ndelay_s = 1e9\n",
    );
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["loop-margins".into(), delay.display().to_string()],
            "delay_s = 1000000000",
        ),
        (
            vec![
                "loop-margins".into(),
                tf(
                    "grid",
                    "[[loop]]\nname = \"L\"\nnum = [1.0]\nden = [1.0, 1.0]\n",
                )
                .display()
                .to_string(),
                "--f-min-hz".into(),
                "0.01".into(),
                "--f-max-hz".into(),
                "100".into(),
                "--points".into(),
                "1000000000".into(),
            ],
            "1000000000 points",
        ),
        (
            vec![
                "plan".into(),
                "--probability".into(),
                "0.99".into(),
                "--confidence".into(),
                "0.9".into(),
                "--failures".into(),
                "1000000000".into(),
            ],
            "--failures 1000000000",
        ),
        (
            vec![
                "simulate".into(),
                "dispersions/vehicles/heavy-lift-ascent/flight.toml".into(),
                "--from".into(),
                "0".into(),
                "--to".into(),
                "2".into(),
                "--param-dt".into(),
                "1e-12".into(),
                "--out".into(),
                d.join("th.parquet").display().to_string(),
            ],
            "param_dt_s",
        ),
    ];
    // Samples × times × output rows held per chunk.
    let root = std::fs::canonicalize("dispersions").unwrap();
    let gust = std::fs::read_to_string("dispersions/greensite-maxq-gust.toml")
        .unwrap()
        .replace("chunk_samples = 32", "chunk_samples = 10000")
        .replace("output_dt_s = 0.01", "output_dt_s = 0.001")
        .replace("\"vehicles/", &format!("\"{}/vehicles/", root.display()));
    let gust_path = d.join("gust-big-chunks.toml");
    std::fs::write(&gust_path, gust).unwrap();
    let o = flexmc_limited(&[
        "run",
        gust_path.to_str().unwrap(),
        "--out",
        d.join("ds-gust").to_str().unwrap(),
    ]);
    refused(
        "bounded",
        "chunk rows",
        &o,
        "output.chunk_samples",
        Some(&d.join("ds-gust")),
    );
    let mut n = 1;
    for (args, field) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = flexmc_limited(&a);
        refused("bounded", field, &o, field, None);
        assert!(o.elapsed < fast, "{field}: {:?}", o.elapsed);
        n += 1;
    }
    table.push((
        "counts: delay 1e9 s, --points 1e9, plan --failures 1e9, --param-dt 1e-12, 10,000-sample chunks of 4,001-row histories",
        n,
        "refused before allocating (< 5 s, in a 2 GiB address space), the field and the estimate named",
    ));

    // Nonsense once accepted.
    let mut n = 0;
    let empty_num = tf(
        "empty-num",
        "[[loop]]\nname = \"L\"\nnum = []\nden = [1.0, 1.0]\n",
    );
    let o = flexmc(&["loop-margins", empty_num.to_str().unwrap()]);
    refused("nonsense", "num = []", &o, "num", None);
    n += 1;
    let short = d.join("short.csv");
    std::fs::write(&short, "freq_hz,L_re,L_im\n1,0.5,-0.5\n2,0.2,-0.4\n").unwrap();
    let o = flexmc(&["loop-margins", short.to_str().unwrap()]);
    refused("nonsense", "a 2-row measured response", &o, "freq_hz", None);
    n += 1;
    let dup = d.join("dup.csv");
    let mut text = String::from("freq_hz,L_re,L_im,L_re\n");
    for i in 1..20 {
        text += &format!("{i},0.5,-0.5,0.1\n");
    }
    std::fs::write(&dup, text).unwrap();
    let o = flexmc(&["loop-margins", dup.to_str().unwrap()]);
    refused(
        "nonsense",
        "a column given twice",
        &o,
        "column 'L_re' appears twice",
        None,
    );
    n += 1;
    let v = PathBuf::from(VEHICLE).canonicalize().unwrap();
    let s = study_with(
        &d,
        "dup-req",
        &v,
        "[[requirements]]",
        "[[requirements]]\nname = \"rigid phase margin\"\nmetric = \"pm_deg\"\ncomparator = \">=\"\nlimit = 30.0\nprobability = 0.9973\nconfidence = 0.9\n\n[[requirements]]",
    );
    let out = d.join("ds-dup-req");
    let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(
        "nonsense",
        "two requirements of one name",
        &o,
        "requirements[1].name",
        Some(&out),
    );
    n += 1;
    let s = study_with(
        &d,
        "all-rejected",
        &v,
        "three_sigma = 0.05",
        "three_sigma = 1e300",
    );
    let out = d.join("ds-all-rejected");
    let o = flexmc(&["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(o.code, Some(0), "{}", o.stderr);
    assert!(
        o.stderr.contains("every one of the") && o.stderr.contains("rejected"),
        "{}",
        o.stderr
    );
    n += 1;
    let o = flexmc(&[
        "simulate",
        "dispersions/vehicles/heavy-lift-ascent/flight.toml",
        "--from",
        "10",
        "--to",
        "0",
        "--out",
        d.join("x.parquet").to_str().unwrap(),
    ]);
    refused(
        "nonsense",
        "--to before --from",
        &o,
        "--to 0 s is not after --from 10 s",
        None,
    );
    n += 1;
    let o = flexmc(&["margins", VEHICLE, "--times", "0:1:2"]);
    refused(
        "nonsense",
        "--times on a vehicle file",
        &o,
        "--times needs a flight definition",
        None,
    );
    n += 1;
    // Negative numbers after a space are values, not options.
    let o = flexmc(&[
        "simulate",
        "dispersions/vehicles/heavy-lift-ascent/flight.toml",
        "--from",
        "-50",
        "--to",
        "1",
        "--out",
        d.join("y.parquet").to_str().unwrap(),
    ]);
    assert!(!o.stderr.contains("unexpected argument"), "{}", o.stderr);
    n += 1;
    // Every subcommand reads a negative number as a value: the message is flexmc's.
    let o = flexmc(&[
        "simulate",
        VEHICLE,
        "--duration",
        "-1",
        "--out",
        d.join("z.parquet").to_str().unwrap(),
    ]);
    refused(
        "nonsense",
        "--duration -1",
        &o,
        "duration_s: must be positive, got -1",
        None,
    );
    n += 1;
    let o = flexmc(&["plan", "--probability", "-0.5", "--confidence", "0.9"]);
    refused(
        "nonsense",
        "--probability -0.5",
        &o,
        "--probability and --confidence must lie strictly between 0 and 1",
        None,
    );
    n += 1;
    table.push((
        "nonsense: num = [], 2 measured points, a duplicate column, duplicate requirement names, every sample rejected, --to before --from, --times on a vehicle, --from -50, --duration -1, --probability -0.5",
        n,
        "refused naming the field or option (a negative value is read as a value)",
    ));

    // A FIFO in place of a part file: refused promptly, never opened.
    let mut n = 0;
    let out = d.join("ds-fifo");
    let s = study_with(&d, "fifo", &v, "", "");
    assert_eq!(
        flexmc(&[
            "run",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--samples",
            "3"
        ])
        .code,
        Some(0)
    );
    let part = out
        .join("margins")
        .join(flexmc::dataset::layout::part_name(0, 3));
    std::fs::remove_file(&part).unwrap();
    let ok = Command::new("mkfifo")
        .arg(&part)
        .status()
        .unwrap()
        .success();
    assert!(ok);
    for cmd in ["status", "check", "summary", "report"] {
        let o = flexmc(&[cmd, out.to_str().unwrap()]);
        assert!(o.elapsed < fast, "{cmd} blocked on a FIFO");
        assert_eq!(o.code, Some(2), "{cmd}: {}", o.stderr);
        n += 1;
    }
    table.push((
        "a FIFO in place of a part file (status, check, summary, report)",
        n,
        "corrupt, named, returns at once",
    ));

    println!("| bad-input class | cases | outcome |\n|---|---|---|");
    for (class, n, outcome) in &table {
        println!("| {class} | {n} | {outcome} |");
    }
}

/// A 2,001-state loop is refused before its analysis (which is O(n³)); `modes import
/// --out` naming a directory is refused leaving no temporary file.
#[test]
fn oversized_loops_and_an_output_directory_are_refused_by_name() {
    use nalgebra::DMatrix;
    let n = 2001;
    let e = flexmc::model::loops::LoopInput::state_space(
        vec!["L".into()],
        DMatrix::identity(n, n) * -1.0,
        DMatrix::from_element(n, 1, 1.0),
        DMatrix::from_element(1, n, 1.0),
        DMatrix::zeros(1, 1),
        vec![0.0],
        "big.json",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("big.json") && e.contains("2001 states") && e.contains("at most 2000"),
        "{e}"
    );
    // freq_hz stored as text reads as an empty column: named, not "0 frequencies".
    let cols = vec![
        "freq_hz".to_string(),
        "L_re".to_string(),
        "L_im".to_string(),
    ];
    let data = vec![vec![], vec![0.5; 10], vec![-0.5; 10]];
    let e = flexmc::model::loops::LoopInput::from_columns(&cols, &data, "text.parquet")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("freq_hz") && e.contains("not a column of numbers"),
        "{e}"
    );
    let d = scratch("out-dir");
    let map = d.join("map.toml");
    std::fs::write(
        &map,
        "[modal]\nlength_unit = \"in\"\nmass_unit = \"slinch\"\naxes = [\"-x\", \"y\", \"-z\"]\ncount = 2\ndamping = 0.01\n\n[[gridpoints]]\nname = \"imu\"\nfem_grid = 205\nposition_m = [2.5, 0.0, 0.0]\n",
    )
    .unwrap();
    let o = flexmc(&[
        "modes",
        "import",
        "dispersions/vehicles/fem/fin-missile.pch",
        "--map",
        map.to_str().unwrap(),
        "--out",
        d.to_str().unwrap(),
    ]);
    refused("output", "--out a directory", &o, "is a directory", None);
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains("tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
