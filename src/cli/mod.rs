//! The command-line front end: one file per subcommand, each building options,
//! calling the library and printing; all work happens in the library.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use flexmc::model::vehicle;

/// `println!` that stops printing once stdout is a closed pipe (`flexmc margins … |
/// head`) instead of panicking: the command still finishes and writes its files. Any
/// other stdout error still panics, as `println!` does.
macro_rules! out {
    () => {
        crate::cli::write_stdout(format_args!(""))
    };
    ($($arg:tt)*) => {
        crate::cli::write_stdout(format_args!($($arg)*))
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

mod beam;
mod check;
mod linearize;
mod loop_margins;
mod margins;
mod modes;
mod plan;
mod rare_event;
mod report;
mod rerun;
mod run;
mod show;
mod sim_margins;
mod sim_response;
mod simulate;
mod status;
mod summary;
mod tune;
mod worst_case;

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
    Show(show::Args),
    /// Stability margins of every loop, flex/slosh mode peaks, disk margins and
    /// closed-loop eigenvalues.
    Margins(margins::Args),
    /// Margins of a loop from elsewhere: a state space (`flexmc linearize --loops`
    /// JSON, or TOML), transfer functions (num/den or zeros/poles/gain, SISO or a
    /// matrix) or a measured frequency response (CSV/Parquet); classical margins with
    /// every crossing, skewed and multi-loop disk margins, closed-loop stability.
    LoopMargins(loop_margins::Args),
    /// Free-free modes of a lumped-mass beam model, as vehicle-file [[modes]] and
    /// [[gridpoints]] TOML.
    Beam(beam::Args),
    /// FEM normal modes (NASTRAN punch or f06, or a neutral table) as vehicle-file
    /// [[modes]] and [[gridpoints]] TOML (`flexmc modes import FILE --map MAP --out OUT`).
    Modes(modes::Args),
    /// Run a dispersion study: every sample's analyses on every core, written as a
    /// Parquet dataset (samples/, margins/, modes/ part files) in sample order.
    Run(run::Args),
    /// Evaluate the study's requirements on a dataset: exit 0 when all pass, 1 when
    /// any fails, 2 on bad input.
    Check(check::Args),
    /// Per-metric summaries of a dataset (per condition and loop): count, mean, std,
    /// min, max, percentiles 0.135/2.275/50/97.725/99.865, worst sample ids; what drives
    /// each margin (variance-based indices with intervals) and each requirement's
    /// failures (Kolmogorov–Smirnov distances with their significance threshold).
    Summary(summary::Args),
    /// Re-run chosen samples with exactly their draws; writes each sample's margins,
    /// modes and full open-loop responses as Parquet, for debugging a failure.
    Rerun(rerun::Args),
    /// A self-contained HTML report (inline SVG) of a dataset: acceptance table,
    /// margin histograms with limits and tolerance bounds, Nichols charts with the
    /// exclusion zones, time-history envelopes, what drives each requirement and its
    /// failures.
    Report(report::Args),
    /// A dataset's state for the operator: identity, chunks present/missing per table,
    /// sample statuses, live writers, rate and ETA; exit 0 complete, 1 incomplete, 2
    /// corrupt.
    Status(status::Args),
    /// Samples needed to show probability R at confidence C with k failures allowed.
    Plan(plan::Args),
    /// Nonlinear time simulation of a vehicle (or a study's vehicle) with its servo
    /// actuators and, when it has one, its flight control system closed; one Parquet
    /// row per output time.
    Simulate(Box<simulate::Args>),
    /// One loop's broken-loop frequency response measured from the nonlinear
    /// simulation by injected sinusoids at its command (a sinestream), as the table
    /// `loop-margins` reads.
    SimResponse(sim_response::Args),
    /// Time-domain gain and delay margins of each loop in the nonlinear closed loop:
    /// a gain factor or an added delay at the loop's command, raised by bisection
    /// until a pulse's response no longer dies out.
    SimMargins(sim_margins::Args),
    /// Write the analytic linear descriptor model as JSON (E, A, B, C, D row-major).
    Linearize(linearize::Args),
    /// Tune gains and filters so that a study's requirements hold over a design set of
    /// dispersed plants; write the tuned files and verify them on a fresh Monte Carlo:
    /// exit 0 when the tuned design passes, 1 when it does not.
    Tune(tune::Args),
    /// The worst combination of dispersions within a radius (σ) for one requirement,
    /// and its FORM design point (reliability index β, P(fail) ≈ Φ(−β)).
    WorstCase(worst_case::Args),
    /// The probability that one requirement fails, by subset simulation (levels of
    /// conditional samples), for probabilities too small for plain Monte Carlo.
    RareEvent(rare_event::Args),
}

/// Parses the command line, runs the command, and maps the outcome to the exit code:
/// 0 done (for `check`: every requirement passes), 1 a requirement fails, 2 bad input
/// or any other error.
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Check(a) => check::run(a),
        Cmd::Show(a) => show::run(a).map(|_| true),
        Cmd::Margins(a) => margins::run(a).map(|_| true),
        Cmd::LoopMargins(a) => loop_margins::run(a).map(|_| true),
        Cmd::Beam(a) => beam::run(a).map(|_| true),
        Cmd::Modes(a) => modes::run(a).map(|_| true),
        Cmd::Run(a) => match run::run(a) {
            Ok(Err(run::Interrupted(code))) => return std::process::ExitCode::from(code),
            r => r.map(|_| true),
        },
        Cmd::Summary(a) => summary::run(a).map(|_| true),
        Cmd::Rerun(a) => rerun::run(a).map(|_| true),
        Cmd::Report(a) => report::run(a).map(|_| true),
        Cmd::Plan(a) => plan::run(a).map(|_| true),
        Cmd::Status(a) => match status::run(a) {
            Ok(code) => return std::process::ExitCode::from(code),
            Err(e) => Err(e),
        },
        Cmd::Simulate(a) => simulate::run(*a).map(|_| true),
        Cmd::SimResponse(a) => sim_response::run(a).map(|_| true),
        Cmd::SimMargins(a) => sim_margins::run(a).map(|_| true),
        Cmd::Linearize(a) => linearize::run(a).map(|_| true),
        Cmd::Tune(a) => tune::run(a),
        Cmd::WorstCase(a) => worst_case::run(a),
        Cmd::RareEvent(a) => rare_event::run(a),
    };
    match result {
        Ok(true) => std::process::ExitCode::SUCCESS,
        Ok(false) => std::process::ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            std::process::ExitCode::from(2)
        }
    }
}

/// An error and its causes on one line, each cause only once: library errors already
/// quote their source (`path: No such file (os error 2)`), which `{:#}` repeated.
fn error_text(e: &anyhow::Error) -> String {
    let mut msg = with_hint(e);
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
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
    for sc in &st.vehicles {
        let name = &sc.nominal.conditions[sc.cond].name;
        if condition.is_none() || condition == Some(name.as_str()) {
            return Ok((
                vehicle::Vehicle::new(sc.nominal.clone(), sc.path.clone())?,
                sc.cond,
            ));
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

/// `--fidelity exact|paper`: overrides the vehicle file's `[model] fidelity`.
#[derive(clap::Args, Clone, Copy)]
pub struct ModelArgs {
    /// Model fidelity: exact (the accelerating frame on displaced masses too) or
    /// paper (the paper's equations); default: the vehicle file's, else exact.
    #[arg(long)]
    pub fidelity: Option<flexmc::schema::vehicle::Fidelity>,
    /// Flight time, s, when the file is a flight definition (mass states
    /// interpolated, modes tracked).
    #[arg(long = "t", value_name = "T_S", allow_negative_numbers = true)]
    pub t_s: Option<f64>,
}

impl ModelArgs {
    fn apply(self, v: vehicle::Vehicle) -> vehicle::Vehicle {
        match self.fidelity {
            Some(f) => v.with_fidelity(f),
            None => v,
        }
    }

    /// The vehicle of `path`: a vehicle file, or a flight definition at `--t`.
    fn load(self, path: &std::path::Path) -> Result<vehicle::Vehicle> {
        use flexmc::model::flight::{load_vehicle_or_flight, VehicleOrFlightError as E};
        let v = match load_vehicle_or_flight(path, self.t_s) {
            Ok(v) => v,
            Err(E::NeedsTime { path }) => {
                anyhow::bail!("{path} is a flight definition: give the flight time with --t")
            }
            Err(E::TimeForVehicle { path }) => {
                anyhow::bail!("--t is for flight definitions; {path} is a vehicle file")
            }
            Err(E::Input(e)) => return Err(e.into()),
        };
        Ok(self.apply(v))
    }
}

/// The vehicle and condition index of a command's target: a vehicle file, a study
/// file (its first flight condition unless `condition`), or a flight definition at
/// `--t`.
fn target_condition(
    path: &std::path::Path,
    condition: Option<&str>,
    model: ModelArgs,
) -> Result<(vehicle::Vehicle, usize)> {
    if flexmc::model::flight::is_flight_file(path) {
        anyhow::ensure!(condition.is_none(), "a flight has no --condition");
        return Ok((model.load(path)?, 0));
    }
    let (v, k) = load_vehicle_or_study(path, condition)?;
    Ok((model.apply(v), k))
}

/// The vehicle's validated control system, and where its loops break.
fn control_of(
    v: &vehicle::Vehicle,
    at_actuators: bool,
) -> Result<(
    &flexmc::model::control::ControlSystem,
    flexmc::frequency::loops::BreakAt,
)> {
    use flexmc::frequency::loops::BreakAt;
    let ctrl = v
        .control()
        .with_context(|| format!("{}: no [control] section", v.source))?;
    let at = if at_actuators {
        BreakAt::Actuators
    } else {
        BreakAt::Axes
    };
    Ok((ctrl, at))
}

/// Flight times: `a:step:b` (both ends included when on the grid) or a list `a,b,c`.
fn parse_times(s: &str) -> Result<Vec<f64>> {
    flexmc::schema::flight::parse_times(s).map_err(|e| anyhow::anyhow!("--times {e}"))
}

/// Opens a dataset for reading: refuses an incomplete or mixed one unless
/// `allow_incomplete`; warns about stray files (which are never read).
fn open_dataset(
    dir: &std::path::Path,
    allow_incomplete: bool,
) -> Result<flexmc::dataset::integrity::Dataset> {
    let ds = flexmc::dataset::integrity::Dataset::open(dir, allow_incomplete)?;
    for p in ds.stray.iter().take(5) {
        eprintln!("warning: {}: not part of the dataset; ignored", p.display());
    }
    if ds.stray.len() > 5 {
        eprintln!("warning: and {} more stray files", ds.stray.len() - 5);
    }
    Ok(ds)
}

/// Writes through a temporary file and a rename, so a failure never leaves a
/// half-written output behind.
fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    // A directory (or anything but a file) in the way: refused before a temporary
    // file is made, so nothing is left behind.
    anyhow::ensure!(
        !path.is_dir(),
        "{} is a directory: give the file to write",
        path.display()
    );
    let tmp = path.with_extension("tmp-flexmc");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("renaming to {}", path.display()));
    }
    Ok(())
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.prec$}"))
}

/// An error's message with what to do about it on the command line: the library's
/// errors carry the facts, the options that change them are this front end's.
fn with_hint(e: &anyhow::Error) -> String {
    use flexmc::dataset::run::{refusal, Refusal};
    let msg = e.to_string();
    let (inner, hinted) = match refusal(e.as_ref()) {
        Some(Refusal::Incomplete {
            message,
            complete,
            total,
        }) => {
            let hinted = message.replace(
                &format!("({complete} complete samples of {total})"),
                &format!("(pass --allow-incomplete to use the {complete} complete samples of {total} anyway)"),
            );
            (message, hinted)
        }
        Some(Refusal::NotADataset { message }) => {
            let h = format!("{message} (use another --out, or --force)");
            (message, h)
        }
        Some(Refusal::OtherDataset { message }) => {
            let h = format!("{message} (use another --out, or --force to replace it)");
            (message, h)
        }
        Some(Refusal::WriterActive { message, dir }) => {
            let h = format!("{message} (see `flexmc status {dir}`); --force refused");
            (message, h)
        }
        None => return msg,
    };
    msg.replace(&inner, &hinted)
}
