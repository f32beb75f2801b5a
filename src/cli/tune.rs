//! `flexmc tune FILE`: fit the control values a tuning file declares so that its
//! study's requirements hold with the most room on a design set of dispersed plants,
//! write the tuned vehicle and study files beside the originals, then run the study's
//! Monte Carlo with a fresh seed on the baseline and the tuned design and check both.
//! Exit 0 when the tuned design passes that verification, 1 when it does not.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Result;

use flexmc::tune::{self, TuneResult, Tuning};

/// The arguments of `flexmc tune`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The tuning file (`[tune]`: study, parameters, design set, goals).
    pub file: PathBuf,
    /// Directory for the iteration history and the verification datasets (default:
    /// results/<study name>-tune).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Add the worst samples of this dataset of the study to the design set (overrides
    /// the tuning file's `design.from_dataset`).
    #[arg(long)]
    pub from_dataset: Option<PathBuf>,
    /// Samples per requirement taken from `--from-dataset` (default 10).
    #[arg(long)]
    pub worst: Option<usize>,
    /// Stop after the search and the tuned files (no verification Monte Carlo).
    #[arg(long)]
    pub no_verify: bool,
    /// Continue an interrupted search from `<out>/checkpoint.jsonl` (every evaluation
    /// is recorded there; the resumed search retraces them and goes on, ending where
    /// the uninterrupted one would).
    #[arg(long)]
    pub resume: bool,
    /// Show progress on stderr even when it is not a terminal.
    #[arg(long)]
    pub progress: bool,
}

pub fn run(args: Args) -> Result<bool> {
    let mut t = Tuning::load(&args.file)?;
    if let Some(d) = &args.from_dataset {
        // Absolute: the tuning file's own path is relative to the tuning file.
        let abs = std::fs::canonicalize(d)
            .map_err(|e| anyhow::anyhow!("--from-dataset {}: {e}", d.display()))?;
        t.file.design.from_dataset = Some(abs.display().to_string());
    }
    if let Some(n) = args.worst {
        t.file.design.worst = n;
    }
    anyhow::ensure!(
        args.threads != Some(0),
        "--threads 0: need at least 1 (leave it out for one per core)"
    );
    let (nthreads, _) = flexmc::dataset::run::worker_threads(args.threads);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(nthreads)
        .build()?;
    let name = t.study.definition().name.clone();
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("results").join(format!(
            "{}-tune",
            flexmc::study::definition::dir_name(&name)
        ))
    });
    std::fs::create_dir_all(&out)?;
    let checkpoint = out.join("checkpoint.jsonl");
    anyhow::ensure!(
        !args.resume || checkpoint.exists(),
        "--resume: no checkpoint {} to continue from",
        checkpoint.display()
    );
    // A signal stops the search with the best design so far.
    let cancel = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, cancel.clone())?;
        signal_hook::flag::register(sig, cancel.clone())?;
    }
    let show = args.progress || std::io::stderr().is_terminal();
    let t0 = std::time::Instant::now();
    let mut shown = false;
    let (result, objective) = pool.install(|| {
        // anyhow inside: TuneError is large (it can carry a run's error).
        let control = tune::RunControl {
            cancel: Some(&cancel),
            checkpoint: Some(checkpoint.clone()),
            resume: args.resume,
        };
        tune::tune(&t, &control, &mut |p| {
            if show {
                eprint!(
                    "\r  evaluation {}/{}  best: smallest slack {:+.4}, violation {:.4}  {:.1} s   ",
                    p.evaluations,
                    p.max_evaluations,
                    p.best,
                    p.violation,
                    t0.elapsed().as_secs_f64()
                );
                shown = true;
            }
        })
        .map_err(anyhow::Error::from)
    })?;
    if shown {
        eprintln!();
    }
    let el = t0.elapsed().as_secs_f64();
    let evals = result.history.len();
    out!(
        "{}: {} design plants (design seed {}, {} left out as rejected){} + nominal, {} constraints; {evals} evaluations in {el:.1} s ({:.1} ms each){}",
        t.source,
        result.plants.0.len(),
        t.file.design.seed,
        result.plants.1.len(),
        if result.dataset_plants.is_empty() {
            String::new()
        } else {
            format!(" + {} worst samples of a dataset", result.dataset_plants.len())
        },
        result.constraints.len(),
        1e3 * el / evals.max(1) as f64,
        if result.budget_exhausted {
            "; evaluation budget used up"
        } else {
            ""
        }
    );
    out!("candidates evaluated {}", objective.evaluation);
    print_parameters(&result);
    print_constraints(&result);
    let hist = out.join("history.parquet");
    let mut table = result.history_table(&objective);
    flexmc::dataset::table::stamp(&mut table);
    table
        .meta("tuning_file", t.source.clone())
        .meta("design_seed", t.file.design.seed.to_string())
        .meta("design_samples", t.file.design.samples.to_string())
        .meta("evaluation", objective.evaluation.clone());
    table.write(&hist)?;
    let files = tune::write_tuned(&t, &result.tuned)?;
    out!(
        "history -> {}; tuned study -> {} (vehicles: {})",
        hist.display(),
        files.study.display(),
        files
            .vehicles
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let (slack, binding) = result.binding();
    if !result.feasible() {
        let sc = result.score(&result.slacks_tuned);
        out!(
            "{}: best smallest slack {slack:+.4}, binding '{}' ({} {} {}) on {}{}",
            if sc.violation < 0.0 {
                "infeasible on the design set for this structure (a goal or feasibility requirement cannot be met in the bounds)"
            } else {
                "no design found that meets every requirement on the design set"
            },
            binding.name,
            binding.metric,
            binding.comparator,
            short(binding.bound),
            binding.plant_name,
            if result.budget_exhausted {
                " (the evaluation budget ran out)"
            } else {
                ""
            }
        );
    }
    if cancel.load(std::sync::atomic::Ordering::SeqCst) {
        out!(
            "stopped: the best design so far is written; `flexmc tune {} --resume` continues the search",
            args.file.display()
        );
        return Ok(false);
    }
    if args.no_verify {
        return Ok(result.feasible());
    }
    verify(&t, &files.study, &out, nthreads, &cancel)
}

/// A bound with at most 6 significant digits (goal bounds are products like 0.9 × f).
fn short(x: f64) -> String {
    let s = format!("{x:.6e}");
    let v: f64 = s.parse().unwrap_or(x);
    format!("{v}")
}

fn print_parameters(r: &TuneResult) {
    let w = r
        .paths
        .iter()
        .map(|p| p.chars().count())
        .max()
        .unwrap_or(0)
        .max(9);
    out!("{:<w$} {:>14} {:>14}", "parameter", "initial", "tuned");
    for ((p, a), b) in r.paths.iter().zip(&r.initial).zip(&r.tuned) {
        out!("{p:<w$} {a:>14.6} {b:>14.6}");
    }
}

/// Per requirement and goal: the smallest slack before and after, and where.
fn print_constraints(r: &TuneResult) {
    let w = r
        .constraints
        .iter()
        .map(|c| c.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(18);
    out!(
        "{:<w$} {:<18} {:>10} {:>10}  {}",
        "requirement / goal",
        "metric",
        "slack before",
        "after",
        "binding plant after"
    );
    let mut names: Vec<&str> = Vec::new();
    for c in &r.constraints {
        if !names.contains(&c.name.as_str()) {
            names.push(&c.name);
        }
    }
    for n in names {
        let idx: Vec<usize> = (0..r.constraints.len())
            .filter(|&j| r.constraints[j].name == n)
            .collect();
        let before = idx
            .iter()
            .map(|&j| r.slacks_initial[j])
            .fold(f64::INFINITY, f64::min);
        let (after, at) = idx
            .iter()
            .map(|&j| (r.slacks_tuned[j], j))
            .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
        let c = &r.constraints[at];
        out!(
            "{:<w$} {:<18} {:>+10.4} {:>+10.4}  {}{}",
            n,
            format!("{} {} {}", c.metric, c.comparator, short(c.bound)),
            before,
            after,
            c.plant_name,
            if c.goal {
                " (goal)"
            } else if c.hard {
                " (feasibility)"
            } else {
                ""
            }
        );
    }
}

/// The study's Monte Carlo with its own N and a fresh seed, on the baseline and on the
/// tuned design; both checked. True when the tuned design passes.
fn verify(
    t: &Tuning,
    tuned_study: &std::path::Path,
    out: &std::path::Path,
    threads: usize,
    cancel: &Arc<AtomicBool>,
) -> Result<bool> {
    let seed = tune::verification_seed(t);
    let samples = t.file.verify.samples;
    let tuned = flexmc::study::Study::load(tuned_study)?;
    let mut verdicts = Vec::new();
    for (label, st) in [("baseline", &t.baseline), ("tuned", &tuned)] {
        let dir = out.join(format!("verify-{label}"));
        let opts = flexmc::dataset::run::RunOptions {
            out: dir.clone(),
            threads: Some(threads),
            shard: (0, 1),
            force: true,
            samples,
            seed: Some(seed),
            cancel: Some(cancel.clone()),
            evaluated: None,
            ..Default::default()
        };
        let s = flexmc::dataset::run::run(st, &opts, &mut |_| {})?;
        anyhow::ensure!(!s.interrupted, "verification interrupted");
        let ds = flexmc::dataset::integrity::Dataset::open(&dir, false)?;
        let v = flexmc::stats::check::check(&ds, &st.definition().requirements)?;
        out!(
            "verification of the {label} design: {} samples + nominal, seed {seed} (study seed {}, design seed {}) -> {}",
            samples.unwrap_or(st.definition().samples),
            t.study.definition().seed,
            t.file.design.seed,
            dir.display()
        );
        out!("{}", flexmc::stats::check::VerdictText(&v));
        verdicts.push(v);
    }
    let pass = verdicts[1].iter().all(|v| v.pass);
    let w = verdicts[0]
        .iter()
        .map(|v| v.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(11);
    out!(
        "{:<w$} {:>18} {:>18}",
        "requirement",
        "baseline failures",
        "tuned failures"
    );
    let ws = verdicts[0]
        .iter()
        .map(|v| v.status.as_str().len())
        .max()
        .unwrap_or(4);
    for (a, b) in verdicts[0].iter().zip(&verdicts[1]) {
        out!(
            "{:<w$} {:>12}/{:<5} {:<ws$} {:>12}/{:<5} {}",
            a.name,
            a.failures,
            a.n,
            a.status.as_str(),
            b.failures,
            b.n,
            b.status
        );
    }
    out!(
        "tuned design {} its requirements on the verification run",
        if pass { "passes" } else { "does NOT pass" }
    );
    out!(
        "report: flexmc report {} --tuning {} --baseline {}",
        out.join("verify-tuned").display(),
        out.join("history.parquet").display(),
        out.join("verify-baseline").display()
    );
    Ok(pass)
}
