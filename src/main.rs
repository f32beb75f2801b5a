//! Thin command-line front end; all work happens in the library.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// `println!` that stops printing once stdout is a closed pipe (`flexmc margins … |
/// head`) instead of panicking: the command still finishes and writes its files. Any
/// other stdout error still panics, as `println!` does.
macro_rules! out {
    () => {
        write_stdout(format_args!(""))
    };
    ($($arg:tt)*) => {
        write_stdout(format_args!($($arg)*))
    };
}

fn write_stdout(args: std::fmt::Arguments) {
    use std::io::Write;
    let mut s = std::io::stdout().lock();
    match s.write_fmt(args).and_then(|_| s.write_all(b"\n")) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        Err(e) => panic!("failed printing to stdout: {e}"),
    }
}
use clap::{Parser, Subcommand};

use flexmc::frequency::response;
use flexmc::dynamics::linear::{self, LinearOptions};
use flexmc::model::vehicle;

#[derive(Parser)]
#[command(
    name = "flexmc",
    version,
    about = "Monte Carlo dispersion engine for flexible launch vehicles"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print a vehicle's derived quantities, its linear model's states and poles.
    Show {
        vehicle: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        /// Lock every hinge (the plant with the servos holding).
        #[arg(long)]
        lock_effectors: bool,
    },
    /// Stability margins of every loop, flex/slosh mode peaks, disk margins and
    /// closed-loop eigenvalues.
    Margins {
        vehicle: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        /// Break the loops at each actuator command instead of each axis command.
        #[arg(long)]
        at_actuators: bool,
        /// Per-loop margins as Parquet.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Per-(loop, mode) flex and slosh table as Parquet.
        #[arg(long)]
        modes: Option<PathBuf>,
        /// Open-loop responses (loop, freq_hz, gain_db, phase_deg) as Parquet, for Nichols plots.
        #[arg(long)]
        response: Option<PathBuf>,
        /// Also time the whole per-sample analysis (assembly, kernel, every loop on the
        /// full grid, mode peaks, disk margins, closed-loop eigenvalues) over N
        /// repetitions on this thread and print the figures.
        #[arg(long, value_name = "N")]
        timing: Option<usize>,
    },
    /// Free-free modes of a lumped-mass beam model, as vehicle-file [[modes]] and
    /// [[gridpoints]] TOML.
    Beam {
        beam: PathBuf,
        /// Number of elastic modes to keep.
        #[arg(long)]
        modes: usize,
        /// Modal damping ratio written for every mode.
        #[arg(long, default_value_t = 0.005)]
        damping: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a dispersion study: every sample's analyses on every core, written as a
    /// Parquet dataset (samples/, margins/, modes/ part files) in sample order.
    Run {
        study: PathBuf,
        #[arg(long)]
        samples: Option<u64>,
        #[arg(long)]
        seed: Option<u64>,
        /// Dataset directory (default: results/<study name>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        threads: Option<usize>,
        /// K/N: run one slice of N (also read from SLURM_ARRAY_TASK_ID/COUNT).
        #[arg(long)]
        shard: Option<String>,
        /// Complete an interrupted run of the same study.
        #[arg(long)]
        resume: bool,
        /// Overwrite an existing dataset.
        #[arg(long)]
        force: bool,
    },
    /// Evaluate the study's requirements on a dataset: exit 0 when all pass, 1 when
    /// any fails, 2 on bad input.
    Check {
        dataset: PathBuf,
        /// Requirements from this study file instead of the dataset's own study text.
        #[arg(long)]
        study: Option<PathBuf>,
        /// Also write the verdicts as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Also write the verdicts as Parquet (one row per requirement).
        #[arg(long)]
        parquet: Option<PathBuf>,
    },
    /// Per-metric summaries of a dataset (per condition and loop): count, mean, std,
    /// min, max, percentiles 0.135/2.275/50/97.725/99.865, worst sample ids; and the
    /// dispersed parameters ranked by Spearman correlation with each margin.
    Summary {
        dataset: PathBuf,
        /// Only these metrics (default: pm_deg, gm_low_db, gm_high_db, disk_alpha).
        #[arg(long, value_delimiter = ',')]
        metrics: Option<Vec<String>>,
        /// Parameters shown in each sensitivity ranking.
        #[arg(long, default_value_t = 5)]
        top: usize,
    },
    /// Re-run chosen samples with exactly their draws; writes each sample's margins,
    /// modes and full open-loop responses as Parquet, for debugging a failure.
    Rerun {
        dataset: PathBuf,
        #[arg(long, value_delimiter = ',')]
        samples: Vec<u64>,
        #[arg(long)]
        out: Option<PathBuf>,
        /// Study file, if it moved since the run.
        #[arg(long)]
        study: Option<PathBuf>,
    },
    /// A self-contained HTML report (inline SVG) of a dataset: acceptance table,
    /// margin histograms with limits and tolerance bounds, Nichols charts with the
    /// exclusion zones, time-history envelopes, sensitivity rankings.
    Report {
        dataset: PathBuf,
        /// Output file (default: <dataset>/report.html).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Study file, if it moved since the run.
        #[arg(long)]
        study: Option<PathBuf>,
        /// Most samples drawn per Nichols chart.
        #[arg(long, default_value_t = 200)]
        max_curves: usize,
    },
    /// Samples needed to show probability R at confidence C with k failures allowed.
    Plan {
        #[arg(long)]
        probability: f64,
        #[arg(long)]
        confidence: f64,
        #[arg(long, default_value_t = 0)]
        failures: u64,
    },
    /// Nonlinear time simulation of a vehicle (or a study's vehicle) with its servo
    /// actuators and, when it has one, its flight control system closed; one Parquet
    /// row per output time.
    Simulate {
        /// Vehicle file, or a study file (its first flight condition unless --condition).
        target: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        /// Simulation definition (TOML, the [simulation] schema); flags override it.
        #[arg(long)]
        sim: Option<PathBuf>,
        /// Simulated time, s.
        #[arg(long)]
        duration: Option<f64>,
        /// RK4 step, s (default 0.001).
        #[arg(long)]
        dt: Option<f64>,
        /// Output spacing, s (default 0.01).
        #[arg(long)]
        output_dt: Option<f64>,
        /// Adaptive Dormand-Prince 5(4) instead of RK4.
        #[arg(long)]
        adaptive: bool,
        #[arg(long, requires = "adaptive")]
        rtol: Option<f64>,
        #[arg(long, requires = "adaptive")]
        atol: Option<f64>,
        /// Largest adaptive step, s.
        #[arg(long, requires = "adaptive")]
        max_step: Option<f64>,
        /// Command profile TYPE:key=value,..., e.g.
        /// wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=2,cycles=3 (repeatable).
        #[arg(long = "input")]
        inputs: Vec<String>,
        /// Initial value NAME=VALUE, e.g. p_rad_s=1 or pitch_rad=0.01 (repeatable).
        #[arg(long = "init")]
        init: Vec<String>,
        /// 1-cosine gust amp_m_s=..,length_s=..[,t0_s=..][,direction=[0,0,1]].
        #[arg(long)]
        gust: Option<String>,
        /// Do not close the flight-control loops (servos still follow the inputs).
        #[arg(long)]
        open_loop: bool,
        /// Only these channels (t always comes first).
        #[arg(long, value_delimiter = ',')]
        keep: Option<Vec<String>>,
        /// Write every n-th output row.
        #[arg(long)]
        decimate: Option<usize>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Write the analytic linear descriptor model as JSON (E, A, B, C, D row-major).
    Linearize {
        vehicle: PathBuf,
        #[arg(long)]
        condition: Option<String>,
        #[arg(long)]
        out: PathBuf,
        /// Lock every hinge (the plant with the servos holding).
        #[arg(long)]
        lock_effectors: bool,
        /// Write the broken-loop system L (all loops open, Padé delays) instead of the
        /// plant: A, B, C, D, the loop names and flexmc's analysis grid (Hz).
        #[arg(long)]
        loops: bool,
        /// With --loops: break at the actuator commands instead of the axis commands.
        #[arg(long, requires = "loops")]
        at_actuators: bool,
    },
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if let Cmd::Check {
        dataset,
        study,
        json,
        parquet,
    } = &cli.cmd
    {
        return match check(
            dataset,
            study.as_deref(),
            json.as_deref(),
            parquet.as_deref(),
        ) {
            Ok(true) => std::process::ExitCode::SUCCESS,
            Ok(false) => std::process::ExitCode::from(1),
            Err(e) => {
                eprintln!("error: {e:#}");
                std::process::ExitCode::from(2)
            }
        };
    }
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Show {
            vehicle,
            condition,
            lock_effectors,
        } => show(&vehicle, condition.as_deref(), lock_effectors),
        Cmd::Margins {
            vehicle,
            condition,
            at_actuators,
            out,
            modes,
            response,
            timing,
        } => margins(
            &vehicle,
            condition.as_deref(),
            at_actuators,
            [out, modes, response],
            timing,
        ),
        Cmd::Run {
            study,
            samples,
            seed,
            out,
            threads,
            shard,
            resume,
            force,
        } => {
            let st = flexmc::study::Study::load(&study)?;
            let shard = flexmc::dataset::run::shard_from(shard.as_deref()).map_err(anyhow::Error::msg)?;
            let out = out.unwrap_or_else(|| PathBuf::from("results").join(&st.def.name));
            let opts = flexmc::dataset::run::RunOptions {
                out: out.clone(),
                threads,
                shard,
                resume,
                force,
                samples,
                seed,
            };
            let n = samples.unwrap_or(st.def.samples);
            let t0 = std::time::Instant::now();
            let mut last = 0.0;
            let mut progress = |done: u64, total: u64| {
                let el = t0.elapsed().as_secs_f64();
                if el - last > 0.5 || done == total {
                    last = el;
                    let rate = done as f64 / el.max(1e-9);
                    let eta = (total - done) as f64 / rate.max(1e-12);
                    eprint!(
                        "\r  chunks {done}/{total}  {:.1} chunks/s  ETA {:.0} s   ",
                        rate, eta
                    );
                }
            };
            let s = flexmc::dataset::run::run(&st, &opts, &mut progress)?;
            eprintln!();
            // Peak resident memory, for the bounded-memory check (Linux).
            if let Some(kb) = std::fs::read_to_string("/proc/self/status")
                .ok()
                .and_then(|t| {
                    t.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                        l.split_whitespace()
                            .nth(1)
                            .and_then(|x| x.parse::<u64>().ok())
                    })
                })
            {
                out!("peak RSS {kb} kB");
            }
            let el = t0.elapsed().as_secs_f64();
            out!(
                "{}: {} samples run ({} chunks, {} skipped as complete) of {} + nominal, shard {}/{}, in {:.1} s ({:.1} samples/s); rejected {}, failed {} -> {}",
                st.def.name,
                s.samples_run,
                s.chunks_run,
                s.chunks_skipped,
                n,
                shard.0 + 1,
                shard.1,
                el,
                s.samples_run as f64 / el.max(1e-9),
                s.rejected,
                s.failed,
                out.display()
            );
            Ok(())
        }
        Cmd::Check { .. } => unreachable!("handled in main"),
        Cmd::Simulate {
            target,
            condition,
            sim,
            duration,
            dt,
            output_dt,
            adaptive,
            rtol,
            atol,
            max_step,
            inputs,
            init,
            gust,
            open_loop,
            keep,
            decimate,
            out,
        } => {
            use flexmc::sim::simulate::{self as sm, IntegratorDef, SimDef};
            let (mut def, base) = match &sim {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    let def: SimDef = vehicle::parse_toml_as(&text, &p.display().to_string())?;
                    (
                        def,
                        p.parent()
                            .unwrap_or(std::path::Path::new("."))
                            .to_path_buf(),
                    )
                }
                None => (
                    SimDef {
                        duration_s: duration
                            .context("--duration is required (or give --sim FILE)")?,
                        output_dt_s: 0.01,
                        integrator: IntegratorDef::default(),
                        inputs: Vec::new(),
                        initial: Default::default(),
                        gust: None,
                        closed_loop: None,
                        keep: Vec::new(),
                        decimate: 1,
                    },
                    PathBuf::from("."),
                ),
            };
            if let Some(d) = duration {
                def.duration_s = d;
            }
            if let Some(d) = output_dt {
                def.output_dt_s = d;
            }
            anyhow::ensure!(
                !(adaptive && dt.is_some()),
                "--dt is the RK4 step; it cannot go with --adaptive"
            );
            if let Some(d) = dt {
                def.integrator = IntegratorDef::Rk4 { dt_s: d };
            }
            if adaptive {
                def.integrator = IntegratorDef::Dopri5 {
                    rtol: rtol.unwrap_or(1e-8),
                    atol: atol.unwrap_or(1e-10),
                    max_step_s: max_step.unwrap_or(0.0),
                };
            }
            for s in &inputs {
                def.inputs
                    .push(sm::input_from_spec(s).map_err(|e| anyhow::anyhow!("--input {e}"))?);
            }
            for s in &init {
                let (k, v) = s
                    .split_once('=')
                    .with_context(|| format!("--init '{s}': expected NAME=VALUE"))?;
                let v: f64 = v
                    .trim()
                    .parse()
                    .with_context(|| format!("--init '{s}': '{}' is not a number", v.trim()))?;
                def.initial.insert(k.trim().to_string(), v);
            }
            if let Some(g) = &gust {
                def.gust = Some(sm::gust_from_spec(g).map_err(|e| anyhow::anyhow!("--gust {e}"))?);
            }
            if open_loop {
                def.closed_loop = Some(false);
            }
            if let Some(k) = keep {
                def.keep = k;
            }
            if let Some(d) = decimate {
                def.decimate = d;
            }
            let (v, k) = load_vehicle_or_study(&target, condition.as_deref())?;
            let source = sim
                .as_ref()
                .map_or("command line".to_string(), |p| p.display().to_string());
            let t0 = std::time::Instant::now();
            let th = sm::simulate(&v, k, &def, &source, &base)?;
            let wall = t0.elapsed().as_secs_f64();
            let mut table = flexmc::dataset::tables::time_history_table(&th);
            flexmc::dataset::table::stamp(&mut table);
            table.write(&out)?;
            out!(
                "{} / {}: {:.3} s simulated in {:.3} s wall ({} steps, {} rejected, {} evaluations); {} rows x {} channels -> {}",
                v.def.name,
                v.def.conditions[k].name,
                def.duration_s,
                wall,
                th.stats.steps,
                th.stats.rejected,
                th.stats.evaluations,
                th.n_rows(),
                th.names.len(),
                out.display()
            );
            Ok(())
        }
        Cmd::Rerun {
            dataset,
            samples,
            out,
            study,
        } => {
            anyhow::ensure!(
                !samples.is_empty(),
                "--samples needs at least one sample id"
            );
            let out = out.unwrap_or_else(|| dataset.join("rerun"));
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            for case in flexmc::dataset::run::rerun(&dataset, study.as_deref(), &samples, true)? {
                let (id, cond) = (case.id, case.condition.clone());
                match case.outcome {
                    Ok((margins, history)) => {
                        if let Some(rep) = margins {
                            let (m, md, resp) = flexmc::dataset::tables::report_tables(&rep);
                            for (name, mut t) in [("margins", m), ("modes", md), ("response", resp)]
                            {
                                t.meta("sample_id", id.to_string());
                                t.write(&out.join(format!("sample-{id}-{cond}-{name}.parquet")))?;
                            }
                            for l in &rep.loops {
                                out!(
                                    "sample {id} {cond} {}: PM {} deg, GM low {} dB, GM high {} dB, disk alpha {:.4}",
                                    l.loop_name,
                                    opt(l.classical.pm_deg, 3),
                                    opt(l.classical.gm_low_db, 3),
                                    opt(l.classical.gm_high_db, 3),
                                    l.disk.alpha
                                );
                            }
                        }
                        if let Some(th) = history {
                            let mut t = flexmc::dataset::tables::time_history_table(&th);
                            t.meta("sample_id", id.to_string());
                            let p = out.join(format!("sample-{id}-{cond}-time_history.parquet"));
                            t.write(&p)?;
                            out!(
                                "sample {id} {cond}: time history, {} rows x {} channels",
                                th.columns.first().map_or(0, |c| c.len()),
                                th.names.len()
                            );
                        }
                    }
                    Err(msg) => out!("sample {id} {cond}: rejected or failed: {msg}"),
                }
            }
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        Cmd::Summary {
            dataset,
            metrics,
            top,
        } => {
            let want = metrics.unwrap_or_else(|| {
                ["pm_deg", "gm_low_db", "gm_high_db", "disk_alpha"]
                    .map(String::from)
                    .to_vec()
            });
            let params = flexmc::stats::check::parameters(&dataset)?;
            out!(
                "{:<10} {:<8} {:<12} {:>6} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}  worst ids",
                "condition", "loop", "metric", "count", "mean", "std", "min", "p0.135", "p2.275", "p50", "p97.725", "p99.865", "max"
            );
            let mut rankings = Vec::new();
            for m in flexmc::stats::check::margin_metrics(&dataset)? {
                if !want.contains(&m.metric) {
                    continue;
                }
                let Some(s) = flexmc::stats::summarize(&m.values, 5) else {
                    continue;
                };
                let p = s.percentiles;
                out!(
                    "{:<10} {:<8} {:<12} {:>6} {:>9.4} {:>8.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}  {:?}",
                    m.condition, m.loop_name, m.metric, s.count, s.mean, s.std, s.min, p[0], p[1], p[2], p[3], p[4], s.max, s.worst
                );
                let ids: Vec<u64> = m.values.iter().map(|v| v.0).collect();
                let y: Vec<f64> = m.values.iter().map(|v| v.1).collect();
                let cols: Vec<(String, Vec<f64>)> = params
                    .iter()
                    .map(|(n, map)| {
                        (
                            n.clone(),
                            ids.iter()
                                .map(|i| map.get(i).copied().unwrap_or(f64::NAN))
                                .collect(),
                        )
                    })
                    .collect();
                rankings.push((
                    format!("{} / {} / {}", m.condition, m.loop_name, m.metric),
                    flexmc::stats::sensitivity(&cols, &y),
                ));
            }
            out!("\nsensitivity (Spearman rank correlation with the margin):");
            for (what, r) in rankings {
                let shown: Vec<String> = r
                    .iter()
                    .take(top)
                    .map(|(n, r)| match r.dropped {
                        0 => format!("{n} {:+.3}", r.rho),
                        k => format!("{n} {:+.3} ({k} samples without a value left out)", r.rho),
                    })
                    .collect();
                out!("  {what}: {}", shown.join(", "));
            }
            Ok(())
        }
        Cmd::Report {
            dataset,
            out,
            study,
            max_curves,
        } => {
            anyhow::ensure!(max_curves > 0, "--max-curves must be at least 1");
            let opt = flexmc::report::ReportOptions { study, max_curves };
            let (html, summary) =
                flexmc::report::build(&dataset, &opt, &mut |stage| eprintln!("report: {stage}"))?;
            let out = out.unwrap_or_else(|| dataset.join("report.html"));
            write_atomic(&out, html.as_bytes())?;
            eprintln!(
                "wrote {} ({} figures, {} samples in the Nichols charts)",
                out.display(),
                summary.figures.len(),
                summary.nichols_samples.len()
            );
            Ok(())
        }
        Cmd::Plan {
            probability,
            confidence,
            failures,
        } => {
            anyhow::ensure!(
                probability > 0.0 && probability < 1.0 && confidence > 0.0 && confidence < 1.0,
                "--probability and --confidence must lie strictly between 0 and 1"
            );
            let n = flexmc::stats::required_samples(probability, confidence, failures);
            out!(
                "{n} samples show P(success) >= {probability} at {:.1} % confidence with at most {failures} failure(s)",
                100.0 * confidence
            );
            Ok(())
        }
        Cmd::Beam {
            beam,
            modes,
            damping,
            out,
        } => {
            anyhow::ensure!(
                damping.is_finite() && damping >= 0.0,
                "--damping must be a non-negative number"
            );
            let b = flexmc::model::beam::load(&beam, modes)?;
            write_atomic(&out, flexmc::model::beam::to_toml(&b, damping).as_bytes())?;
            for m in &b.modes {
                out!("{:<14} {:>10.4} Hz", m.name, m.freq_hz);
            }
            eprintln!(
                "{} rigid-body modes removed; {} elastic modes -> {}",
                b.rigid_removed,
                b.modes.len(),
                out.display()
            );
            Ok(())
        }
        Cmd::Linearize {
            vehicle,
            condition,
            out,
            lock_effectors,
            loops,
            at_actuators,
        } => {
            let v = vehicle::load(&vehicle)?;
            let k = v.condition_index(condition.as_deref())?;
            if loops {
                return export_loops(&v, k, at_actuators, &out);
            }
            let m = linear::assemble(&v, k, LinearOptions { lock_effectors })?;
            let text = serde_json::to_string(&m.to_json())?;
            write_atomic(&out, text.as_bytes())?;
            eprintln!(
                "{}: {} states, {} inputs, {} outputs -> {}",
                m.condition,
                m.n_states(),
                m.inputs.len(),
                m.outputs.len(),
                out.display()
            );
            Ok(())
        }
    }
}

/// `flexmc linearize --loops`: the broken-loop state space and the analysis grid.
fn export_loops(
    v: &vehicle::Vehicle,
    k: usize,
    at_actuators: bool,
    out: &std::path::Path,
) -> Result<()> {
    use flexmc::frequency::loops::{BreakAt, DelayModel, LoopSystem};
    let def = v
        .def
        .control
        .as_ref()
        .with_context(|| format!("{}: no [control] section", v.source))?;
    let ctrl = flexmc::model::control::validate(v, def)?;
    let at = if at_actuators {
        BreakAt::Actuators
    } else {
        BreakAt::Axes
    };
    let pade = LoopSystem::build(v, k, &ctrl, DelayModel::Pade(ctrl.pade_order))?;
    let exact = LoopSystem::build(v, k, &ctrl, DelayModel::Exact)?;
    let grid = flexmc::frequency::margins::analysis_grid(&exact, &Default::default())?;
    let l = pade.broken_loop_lti(at);
    let rows = |m: &nalgebra::DMatrix<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect()
    };
    let names = if at_actuators {
        pade.actuator_names.clone()
    } else {
        pade.loop_names.clone()
    };
    let json = serde_json::json!({
        "vehicle": v.def.name,
        "condition": v.def.conditions[k].name,
        "break_at": if at_actuators { "actuators" } else { "axes" },
        "loops": names,
        "delay_model": format!("pade {}", ctrl.pade_order),
        "A": rows(&l.a), "B": rows(&l.b), "C": rows(&l.c), "D": rows(&l.d),
        "freq_hz": grid.iter().map(|w| w / (2.0 * std::f64::consts::PI)).collect::<Vec<_>>(),
    });
    write_atomic(out, serde_json::to_string(&json)?.as_bytes())?;
    eprintln!(
        "{} / {}: broken-loop system, {} states, {} loops, {} grid points -> {}",
        v.def.name,
        v.def.conditions[k].name,
        l.n_states(),
        names.len(),
        grid.len(),
        out.display()
    );
    Ok(())
}

/// A vehicle file, or a study file's flight condition (by condition name; default the
/// first).
fn load_vehicle_or_study(
    path: &std::path::Path,
    condition: Option<&str>,
) -> Result<(vehicle::Vehicle, usize)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let is_study = text
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| t.get("conditions").and_then(|c| c.as_array()).cloned())
        .and_then(|c| c.first().and_then(|c| c.get("vehicle")).map(|_| ()))
        .is_some();
    if !is_study {
        let v = vehicle::load(path)?;
        let k = v.condition_index(condition)?;
        return Ok((v, k));
    }
    let st = flexmc::study::Study::load(path)?;
    let mut known = Vec::new();
    for (vp, vf, k) in &st.vehicles {
        let name = &vf.conditions[*k].name;
        if condition.is_none() || condition == Some(name.as_str()) {
            return Ok((vehicle::Vehicle::new(vf.clone(), vp.clone())?, *k));
        }
        known.push(name.clone());
    }
    anyhow::bail!(
        "{}: no flight condition '{}' (conditions: {})",
        path.display(),
        condition.unwrap_or(""),
        known.join(", ")
    )
}

/// Writes through a temporary file and a rename, so a failure never leaves a
/// half-written output behind.
fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp-flexmc");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn show(path: &std::path::Path, condition: Option<&str>, lock_effectors: bool) -> Result<()> {
    let v = vehicle::load(path)?;
    let k = v.condition_index(condition)?;
    out!("vehicle  {}  ({})", v.def.name, v.source);
    out!("condition {}", v.def.conditions[k].name);
    out!("m_T      {:.6e} kg", v.m_total);
    let c = v.cm_struct;
    out!(
        "CM       [{:.6}, {:.6}, {:.6}] m (structural frame)",
        c.x,
        c.y,
        c.z
    );
    let j = v.j_total;
    out!(
        "J_T      diag [{:.6e}, {:.6e}, {:.6e}] kg m^2",
        j[(0, 0)],
        j[(1, 1)],
        j[(2, 2)]
    );
    let a = linear::thrust_accel(&v, k);
    out!("a_B      [{:.4}, {:.4}, {:.4}] m/s^2", a.x, a.y, a.z);
    for w in &v.warnings {
        out!("warning: {w}");
    }
    let m = linear::assemble(&v, k, LinearOptions { lock_effectors })?;
    out!(
        "linear model: {} states, {} inputs, {} outputs",
        m.n_states(),
        m.inputs.len(),
        m.outputs.len()
    );
    out!(
        "states:  {}",
        m.states
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    out!(
        "inputs:  {}",
        m.inputs
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    out!(
        "outputs: {}",
        m.outputs
            .iter()
            .map(|s| s.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    );
    out!("open-loop poles (rad/s):");
    for p in response::poles(&m)? {
        if p.im >= 0.0 {
            let wn = p.norm();
            let zeta = if wn > 0.0 { -p.re / wn } else { 0.0 };
            out!(
                "  {:>12.5} {:+12.5}j   |s| = {:9.4}  zeta = {:8.5}",
                p.re,
                p.im,
                wn,
                zeta
            );
        }
    }
    Ok(())
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.prec$}"))
}

fn margins(
    path: &std::path::Path,
    condition: Option<&str>,
    at_actuators: bool,
    outs: [Option<PathBuf>; 3],
    timing: Option<usize>,
) -> Result<()> {
    use flexmc::frequency::loops::BreakAt;
    use flexmc::frequency::margins::{analyze, GridOptions};
    let v = vehicle::load(path)?;
    let k = v.condition_index(condition)?;
    let def = v
        .def
        .control
        .as_ref()
        .with_context(|| format!("{}: no [control] section", v.source))?;
    let ctrl = flexmc::model::control::validate(&v, def)?;
    let at = if at_actuators {
        BreakAt::Actuators
    } else {
        BreakAt::Axes
    };
    let r = analyze(&v, k, &ctrl, at, &GridOptions::default())?;
    if let Some(n) = timing {
        anyhow::ensure!(n > 0, "--timing: the repetition count must be at least 1");
        let mut times = Vec::with_capacity(n);
        for _ in 0..n {
            let t0 = std::time::Instant::now();
            std::hint::black_box(analyze(&v, k, &ctrl, at, &GridOptions::default())?);
            times.push(t0.elapsed().as_secs_f64());
        }
        times.sort_by(|a, b| a.total_cmp(b));
        let mean = times.iter().sum::<f64>() / n as f64;
        out!(
            "timing: {n} repetitions, per sample mean {:.3} ms, median {:.3} ms, min {:.3} ms",
            1e3 * mean,
            1e3 * times[n / 2],
            1e3 * times[0]
        );
    }
    out!(
        "{} / {}  (loops broken at {})",
        r.vehicle,
        r.condition,
        r.break_at
    );
    out!(
        "{:<14} {:>9} {:>8} {:>9} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8}",
        "loop",
        "GMlow dB",
        "at Hz",
        "GMhigh dB",
        "at Hz",
        "PM deg",
        "at Hz",
        "DM s",
        "disk a",
        "dGM dB",
        "dPM deg"
    );
    for l in &r.loops {
        let c = &l.classical;
        out!(
            "{:<14} {:>9} {:>8} {:>9} {:>8} {:>8} {:>8} {:>9} {:>8.4} {:>8.2} {:>8.2}",
            l.loop_name,
            opt(c.gm_low_db, 2),
            opt(c.gm_low_freq_hz, 3),
            opt(c.gm_high_db, 2),
            opt(c.gm_high_freq_hz, 3),
            opt(c.pm_deg, 2),
            opt(c.pm_freq_hz, 3),
            opt(c.delay_margin_s, 4),
            l.disk.alpha,
            l.disk.gain_db,
            l.disk.phase_deg
        );
    }
    let m = &r.multiloop_disk;
    out!(
        "multi-loop disk margin: alpha {:.4}, +/-{:.2} dB, +/-{:.2} deg at {:.3} Hz",
        m.alpha,
        m.gain_db,
        m.phase_deg,
        m.freq_hz
    );
    out!(
        "{:<14} {:<14} {:>9} {:>10} {:>9} {:<17} {:>8}",
        "loop",
        "mode",
        "freq Hz",
        "peak dB",
        "phase",
        "class",
        "PM deg"
    );
    for md in &r.modes {
        out!(
            "{:<14} {:<14} {:>9.4} {:>10.2} {:>9.1} {:<17} {:>8}",
            md.loop_name,
            md.mode,
            md.freq_hz,
            md.peak_gain_db,
            md.phase_deg,
            md.class,
            opt(md.pm_deg, 1)
        );
    }
    let e = &r.eigen;
    out!(
        "closed loop: {} states, stable {}, max Re {:.4e} 1/s, min damping {:.4} at {:.3} Hz",
        e.n_states,
        e.stable,
        e.max_real,
        e.min_damping,
        e.min_damping_freq_hz
    );
    let (tm, tmd, tr) = flexmc::dataset::tables::report_tables(&r);
    for (table, path) in [tm, tmd, tr].iter_mut().zip(outs) {
        if let Some(p) = path {
            table.meta("vehicle_file", v.source.clone());
            table.write(&p)?;
            eprintln!("wrote {} ({} rows)", p.display(), table.n_rows());
        }
    }
    Ok(())
}

fn check(
    dataset: &std::path::Path,
    study: Option<&std::path::Path>,
    json: Option<&std::path::Path>,
    parquet: Option<&std::path::Path>,
) -> Result<bool> {
    let (_, st) = flexmc::stats::check::load(dataset, study)?;
    anyhow::ensure!(
        !st.requirements.is_empty(),
        "the study has no [[requirements]]"
    );
    let v = flexmc::stats::check::check(dataset, &st.requirements)?;
    out!(
        "{:<32} {:<34} {:>6} {:>5} {:>8} {:>10} {:>11} {:>8} {:>6}",
        "requirement",
        "rule",
        "N",
        "fail",
        "success",
        "p_fail UB",
        "tol. bound",
        "N need",
        "result"
    );
    for r in &v {
        out!(
            "{:<32} {:<34} {:>6} {:>5} {:>8.5} {:>10.3e} {:>11} {:>8} {:>6}",
            r.name,
            format!("{} {} {}", r.metric, r.comparator, r.limit),
            r.n,
            r.failures,
            r.success_fraction,
            r.failure_upper_bound,
            r.tolerance_bound
                .map_or("-".to_string(), |t| format!("{t:.4}")),
            r.n_needed,
            if r.pass { "PASS" } else { "FAIL" }
        );
        if r.rejected_or_failed > 0 || r.missing > 0 {
            out!(
                "{:<32} ({} rejected/failed samples{}, {} without the metric counted as passing)",
                "",
                r.rejected_or_failed,
                if r.rejected_or_failed > 0 {
                    " counted as failures"
                } else {
                    ""
                },
                r.missing
            );
        }
    }
    out!(
        "(R = probability, C = confidence per requirement: {})",
        v.iter()
            .map(|r| format!("{} @ {}", r.probability, r.confidence))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(p) = parquet {
        flexmc::stats::check::verdict_table(&v).write(p)?;
    }
    if let Some(p) = json {
        write_atomic(p, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    Ok(v.iter().all(|r| r.pass))
}
