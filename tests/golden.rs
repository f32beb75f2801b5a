//! Golden outputs: everything a user sees from the shipped files —
//! every shipped study run in full (every table of the dataset, rows sorted, compared by
//! value, floats bit for bit), `check`/`summary` output and the report's figure count,
//! and `show`/`margins`/`linearize`/`simulate`/`beam` of every shipped vehicle — recorded
//! before the module redesign and compared after every change since.
//!
//! These are regression records, not physics checks: they prove that a restructuring or
//! a speed-up changed nothing, and the physics tests elsewhere say whether the recorded
//! numbers are right. A deliberate change of output re-records them with
//! `FLEXMC_BLESS=1 cargo test --release --test golden` and says why in its commit.
//!
//! The dataset reader here is written against the parquet/arrow crates directly, not
//! flexmc's own reader, so that moving flexmc's code cannot move the reference.

use std::path::{Path, PathBuf};
use std::process::Command;

use arrow_array::{Array, BooleanArray, Float64Array, StringArray, UInt64Array};

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_flexmc")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("golden")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs flexmc; returns (exit code, stdout, stderr) with `dir` replaced by `<DIR>`.
fn flexmc(args: &[&str], dir: &Path) -> (i32, String, String) {
    let o = Command::new(exe())
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_COUNT")
        .output()
        .unwrap();
    let d = dir.display().to_string();
    let clean = |b: &[u8]| {
        String::from_utf8_lossy(b)
            .replace(&d, "<DIR>")
            .replace(env!("CARGO_MANIFEST_DIR"), "<ROOT>")
    };
    (
        o.status.code().unwrap_or(-1),
        clean(&o.stdout),
        clean(&o.stderr),
    )
}

/// Wall-clock figures out of a line: the `in X s (Y samples/s)` of `run` and the
/// `in X s wall` of `simulate`; the peak-RSS and progress (rate, ETA) lines go.
fn without_timing(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("peak RSS") || line.contains("chunks/s") {
            continue;
        }
        let mut l = line.to_string();
        for (start, end) in [(" in ", " samples/s)"), (" simulated in ", " s wall")] {
            if let (Some(a), Some(b)) = (l.find(start), l.find(end)) {
                if a < b {
                    l = format!(
                        "{}{} <TIME>{}",
                        &l[..a],
                        start.trim_end(),
                        &l[b + end.len()..]
                    );
                }
            }
        }
        out.push_str(&l);
        out.push('\n');
    }
    out
}

/// One Parquet file's columns as text lines: a header with names, types and units, then
/// one line per row (floats in shortest round-trip form, so equal text is equal bits).
fn parquet_rows(path: &Path) -> (String, Vec<String>) {
    let file = std::fs::File::open(path).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut header = String::new();
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.unwrap();
        let schema = batch.schema();
        header = schema
            .fields()
            .iter()
            .map(|f| {
                format!(
                    "{}:{}:{}",
                    f.name(),
                    f.data_type(),
                    f.metadata().get("unit").map_or("", |u| u.as_str())
                )
            })
            .collect::<Vec<_>>()
            .join(" ");
        let cols: Vec<Vec<String>> = batch
            .columns()
            .iter()
            .map(|c| column_text(c.as_ref()))
            .collect();
        for r in 0..batch.num_rows() {
            rows.push(
                cols.iter()
                    .map(|c| c[r].as_str())
                    .collect::<Vec<_>>()
                    .join("\t"),
            );
        }
    }
    (header, rows)
}

fn column_text(c: &dyn Array) -> Vec<String> {
    let any = c.as_any();
    let n = c.len();
    let cell = |i: usize, f: &dyn Fn(usize) -> String| {
        if c.is_null(i) {
            "null".to_string()
        } else {
            f(i)
        }
    };
    if let Some(a) = any.downcast_ref::<Float64Array>() {
        (0..n)
            .map(|i| cell(i, &|i| format!("{:?}", a.value(i))))
            .collect()
    } else if let Some(a) = any.downcast_ref::<UInt64Array>() {
        (0..n)
            .map(|i| cell(i, &|i| a.value(i).to_string()))
            .collect()
    } else if let Some(a) = any.downcast_ref::<StringArray>() {
        (0..n)
            .map(|i| cell(i, &|i| format!("{:?}", a.value(i))))
            .collect()
    } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
        (0..n)
            .map(|i| cell(i, &|i| a.value(i).to_string()))
            .collect()
    } else {
        panic!("golden reader: column type {} not handled", c.data_type())
    }
}

/// Every file under `dir` (relative paths, sorted); Parquet tables grouped by their
/// directory (a dataset table's part files together), rows sorted; JSON/text files
/// verbatim except the lines that carry a creation time or the machine's paths.
fn dump_tree(dir: &Path) -> String {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    let rel = |p: &Path| p.strip_prefix(dir).unwrap().display().to_string();
    let mut out = String::from("files:\n");
    for f in &files {
        out.push_str(&format!("  {}\n", rel(f)));
    }
    // Parquet tables by directory.
    let mut groups: std::collections::BTreeMap<String, (Vec<String>, Vec<String>)> =
        Default::default();
    for f in &files {
        match f.extension().and_then(|e| e.to_str()) {
            Some("parquet") => {
                let key = if f.parent() == Some(dir) {
                    rel(f)
                } else {
                    rel(f.parent().unwrap())
                };
                let (h, rows) = parquet_rows(f);
                let g = groups.entry(key).or_default();
                if !g.0.contains(&h) {
                    g.0.push(h);
                }
                g.1.extend(rows);
            }
            Some("html") => {
                // The report: its size in figures, not its bytes (it embeds times).
                let html = std::fs::read_to_string(f).unwrap();
                out.push_str(&format!(
                    "{}: {} <svg elements\n",
                    rel(f),
                    html.matches("<svg").count()
                ));
            }
            _ => {
                let text = std::fs::read_to_string(f).unwrap_or_default();
                out.push_str(&format!("{}:\n", rel(f)));
                for line in text.lines() {
                    // Creation times, and the content hashes of files that hold them.
                    if line.contains("created") || line.contains("_unix") || line.contains("blake3")
                    {
                        continue;
                    }
                    let line = line
                        .replace(&dir.display().to_string(), "<DIR>")
                        .replace(env!("CARGO_MANIFEST_DIR"), "<ROOT>");
                    out.push_str(&format!("  {line}\n"));
                }
            }
        }
    }
    for (name, (headers, mut rows)) in groups {
        rows.sort();
        out.push_str(&format!("table {name} ({} rows)\n", rows.len()));
        for h in headers {
            out.push_str(&format!("  columns {h}\n"));
        }
        for r in rows {
            out.push_str(&r);
            out.push('\n');
        }
    }
    out
}

fn golden_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.txt.zst"))
}

/// Compares `actual` with the recorded golden text (or records it under FLEXMC_BLESS=1),
/// reporting the first differing lines.
fn compare(name: &str, actual: &str) {
    let path = golden_path(name);
    if std::env::var_os("FLEXMC_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let z = zstd::encode_all(actual.as_bytes(), 19).unwrap();
        std::fs::write(&path, z).unwrap();
        return;
    }
    let z = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (record with FLEXMC_BLESS=1)", path.display()));
    let expected = String::from_utf8(zstd::decode_all(&z[..]).unwrap()).unwrap();
    if expected == actual {
        return;
    }
    let (e, a): (Vec<&str>, Vec<&str>) = (expected.lines().collect(), actual.lines().collect());
    let mut report = format!(
        "{name}: output differs from {} ({} vs {} lines)\n",
        path.display(),
        e.len(),
        a.len()
    );
    let mut shown = 0;
    for i in 0..e.len().max(a.len()) {
        let (x, y) = (e.get(i).copied(), a.get(i).copied());
        if x != y {
            report.push_str(&format!(
                "line {}:\n  golden: {:?}\n  now:    {:?}\n",
                i + 1,
                x,
                y
            ));
            shown += 1;
            if shown == 12 {
                break;
            }
        }
    }
    panic!("{report}");
}

fn shipped_vehicles() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir("dispersions/vehicles")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    v.push(PathBuf::from("tests/vehicles/every-element.toml"));
    v.sort();
    v
}

fn stem(p: &Path) -> String {
    p.file_stem().unwrap().to_string_lossy().into_owned()
}

fn section(out: &mut String, title: &str, (code, stdout, stderr): (i32, String, String)) {
    out.push_str(&format!("== {title} (exit {code})\n-- stdout\n"));
    out.push_str(&without_timing(&stdout));
    out.push_str("-- stderr\n");
    out.push_str(&without_timing(&stderr));
}

/// `show`, `margins` (both break points, all three tables), `linearize` (plant, locked
/// hinges, broken loops) and a closed-loop `simulate` of every shipped vehicle.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn vehicle_commands_match_their_golden_outputs() {
    for v in shipped_vehicles() {
        let name = stem(&v);
        let d = scratch(&format!("vehicle-{name}"));
        let vs = v.to_str().unwrap();
        let p = |f: &str| d.join(f).display().to_string();
        let mut out = String::new();
        section(&mut out, "show", flexmc(&["show", vs], &d));
        section(
            &mut out,
            "show --lock-effectors",
            flexmc(&["show", vs, "--lock-effectors"], &d),
        );
        section(
            &mut out,
            "margins",
            flexmc(
                &[
                    "margins",
                    vs,
                    "--out",
                    &p("margins.parquet"),
                    "--modes",
                    &p("modes.parquet"),
                    "--response",
                    &p("response.parquet"),
                ],
                &d,
            ),
        );
        section(
            &mut out,
            "margins --at-actuators",
            flexmc(
                &[
                    "margins",
                    vs,
                    "--at-actuators",
                    "--out",
                    &p("margins-act.parquet"),
                ],
                &d,
            ),
        );
        section(
            &mut out,
            "linearize",
            flexmc(&["linearize", vs, "--out", &p("plant.json")], &d),
        );
        section(
            &mut out,
            "linearize --lock-effectors",
            flexmc(
                &[
                    "linearize",
                    vs,
                    "--lock-effectors",
                    "--out",
                    &p("plant-locked.json"),
                ],
                &d,
            ),
        );
        section(
            &mut out,
            "linearize --loops",
            flexmc(&["linearize", vs, "--loops", "--out", &p("loops.json")], &d),
        );
        section(
            &mut out,
            "simulate",
            flexmc(
                &[
                    "simulate",
                    vs,
                    "--duration",
                    "1",
                    "--init",
                    "q_rad_s=0.01",
                    "--out",
                    &p("sim.parquet"),
                ],
                &d,
            ),
        );
        section(
            &mut out,
            "simulate --adaptive --open-loop",
            flexmc(
                &[
                    "simulate",
                    vs,
                    "--duration",
                    "0.5",
                    "--adaptive",
                    "--open-loop",
                    "--init",
                    "r_rad_s=0.01",
                    "--out",
                    &p("sim-adaptive.parquet"),
                ],
                &d,
            ),
        );
        out.push_str(&dump_tree(&d));
        compare(&format!("vehicle-{name}"), &out);
    }
}

/// The beam mode generator on every shipped beam file.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn beam_generator_matches_its_golden_outputs() {
    let mut beams: Vec<PathBuf> = std::fs::read_dir("dispersions/vehicles/beams")
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    beams.sort();
    let d = scratch("beams");
    let mut out = String::new();
    for b in beams {
        let o = d.join(format!("{}.toml", stem(&b)));
        section(
            &mut out,
            &format!("beam {}", stem(&b)),
            flexmc(
                &[
                    "beam",
                    b.to_str().unwrap(),
                    "--modes",
                    "8",
                    "--out",
                    o.to_str().unwrap(),
                ],
                &d,
            ),
        );
    }
    out.push_str(&dump_tree(&d));
    compare("beams", &out);
}

/// Every shipped study run in full, then `check`, `summary`, `report` and a `rerun` of
/// two samples on its dataset.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn shipped_studies_match_their_golden_datasets() {
    let mut studies: Vec<PathBuf> = std::fs::read_dir("dispersions")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .collect();
    studies.sort();
    for s in studies {
        let name = stem(&s);
        let d = scratch(&format!("study-{name}"));
        let ds = d.join("dataset");
        let dss = ds.to_str().unwrap();
        let mut out = String::new();
        // A study over flight times ships with its full sample count (2,000 × 161
        // sample-times, the overnight job); its golden takes the first 16.
        let over_flight = std::fs::read_to_string(&s)
            .unwrap()
            .lines()
            .any(|l| l.trim_start().starts_with("flight ="));
        let mut args = vec!["run", s.to_str().unwrap(), "--out", dss];
        if over_flight {
            args.extend(["--samples", "16"]);
        }
        section(&mut out, "run", flexmc(&args, &d));
        section(
            &mut out,
            "check",
            flexmc(
                &[
                    "check",
                    dss,
                    "--json",
                    &d.join("verdicts.json").display().to_string(),
                ],
                &d,
            ),
        );
        section(&mut out, "summary", flexmc(&["summary", dss], &d));
        section(&mut out, "report", flexmc(&["report", dss], &d));
        section(
            &mut out,
            "rerun",
            flexmc(&["rerun", dss, "--samples", "0,3"], &d),
        );
        out.push_str(&dump_tree(&d));
        compare(&format!("study-{name}"), &out);
    }
}
