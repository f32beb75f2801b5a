//! `flexmc margins`: stability margins of every loop, flex/slosh mode peaks, disk
//! margins and closed-loop eigenvalues.

use std::path::PathBuf;

use anyhow::Result;

use flexmc::model::vehicle;

/// The arguments of `flexmc margins`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub vehicle: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// Break the loops at each actuator command instead of each axis command.
    #[arg(long)]
    pub at_actuators: bool,
    /// Per-loop margins as Parquet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Per-(loop, mode) flex and slosh table as Parquet.
    #[arg(long)]
    pub modes: Option<PathBuf>,
    /// Open-loop responses (loop, freq_hz, gain_db, phase_deg) as Parquet, for Nichols plots.
    #[arg(long)]
    pub response: Option<PathBuf>,
    /// Also time the whole per-sample analysis (assembly, kernel, every loop on the
    /// full grid, mode peaks, disk margins, closed-loop eigenvalues) over N
    /// repetitions on this thread and print the figures.
    #[arg(long, value_name = "N")]
    pub timing: Option<usize>,
    /// Print the loop margins and the closed-loop summary without the mode table.
    #[arg(long)]
    pub brief: bool,
    /// Analyse with the delays as Padé blocks (the control file's pade_order) instead
    /// of exact: the loop `flexmc linearize --loops` exports, for comparison with
    /// `flexmc loop-margins` on that export.
    #[arg(long)]
    pub pade: bool,
    /// With a flight definition: the flight times to analyse, `start:step:end` or a
    /// list `a,b,c` (s); the tables gain a t_s column, one block per time.
    #[arg(long, allow_hyphen_values = true)]
    pub times: Option<String>,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        vehicle,
        condition,
        at_actuators,
        out,
        modes,
        response,
        timing,
        brief,
        pade,
        times,
        model,
    } = args;
    let Some(times) = times else {
        return margins(
            &vehicle,
            condition.as_deref(),
            at_actuators,
            [out, modes, response],
            (timing, brief, pade),
            model,
        );
    };
    anyhow::ensure!(model.t_s.is_none(), "give --t or --times, not both");
    anyhow::ensure!(timing.is_none(), "--timing analyses one time: use --t");
    let times = super::parse_times(&times)?;
    anyhow::ensure!(
        flexmc::model::flight::is_flight_file(&vehicle),
        "--times needs a flight definition (mass states over flight time); {} is a vehicle file (analyse it without --times)",
        vehicle.display()
    );
    let flight = flexmc::model::flight::Flight::load(&vehicle)?;
    // The times on every core; each time's report printed and its tables stacked in
    // the order of the times.
    use rayon::prelude::*;
    let blocks: Vec<(f64, String, [flexmc::dataset::table::Table; 3])> = times
        .par_iter()
        .map(|&t| -> Result<_> {
            let v = model.apply(flight.vehicle_at(t)?);
            let (r, text) = analyze_one(&v, condition.as_deref(), at_actuators, brief, pade)?;
            let (tm, tmd, tr) = flexmc::dataset::tables::report_tables(&r);
            Ok((t, text, [tm, tmd, tr]))
        })
        .collect::<Result<_>>()?;
    let mut stacked = Vec::with_capacity(blocks.len());
    for (t, text, ts) in blocks {
        out!("== t = {t} s");
        out!("{text}");
        stacked.push((t, ts));
    }
    let tables = flexmc::dataset::tables::stack_blocks(stacked, ("t_s", "s"))?;
    write_tables(
        tables,
        [out, modes, response],
        ("flight_file", &flight.source),
    )
}

/// Writes each table that has a path, with one file-metadata entry.
fn write_tables(
    tables: [flexmc::dataset::table::Table; 3],
    paths: [Option<PathBuf>; 3],
    meta: (&str, &str),
) -> Result<()> {
    for (mut table, path) in tables.into_iter().zip(paths) {
        if let Some(p) = path {
            table.meta(meta.0, meta.1);
            table.write(&p)?;
            eprintln!("wrote {} ({} rows)", p.display(), table.n_rows());
        }
    }
    Ok(())
}

/// Margins of one vehicle: the report and its text.
fn analyze_one(
    v: &vehicle::Vehicle,
    condition: Option<&str>,
    at_actuators: bool,
    brief: bool,
    pade: bool,
) -> Result<(flexmc::frequency::margins::MarginReport, String)> {
    use flexmc::frequency::loops::DelayModel;
    use flexmc::frequency::{analysis::analyze_with_delays, margins::GridOptions};
    let (k, ctrl, at) = setup(v, condition, at_actuators)?;
    let delays = if pade {
        DelayModel::Pade(ctrl.pade_order)
    } else {
        DelayModel::Exact
    };
    let r = analyze_with_delays(&v.condition(k)?, at, &GridOptions::default(), delays)?;
    let text = if brief {
        flexmc::frequency::text::Brief(&r).to_string()
    } else {
        r.to_string()
    };
    Ok((r, text))
}

fn margins(
    path: &std::path::Path,
    condition: Option<&str>,
    at_actuators: bool,
    outs: [Option<PathBuf>; 3],
    (timing, brief, pade): (Option<usize>, bool, bool),
    model: super::ModelArgs,
) -> Result<()> {
    let v = model.load(path)?;
    if let Some(n) = timing {
        anyhow::ensure!(n > 0, "--timing: the repetition count must be at least 1");
        let (k, _, at) = setup(&v, condition, at_actuators)?;
        let t = flexmc::frequency::analysis::time_analysis(&v.condition(k)?, at, n)?;
        out!("{t}");
    }
    let (r, text) = analyze_one(&v, condition, at_actuators, brief, pade)?;
    out!("{text}");
    let (tm, tmd, tr) = flexmc::dataset::tables::report_tables(&r);
    write_tables([tm, tmd, tr], outs, ("vehicle_file", &v.source))
}

/// The condition index, the validated control system and where the loops break.
fn setup<'v>(
    v: &'v vehicle::Vehicle,
    condition: Option<&str>,
    at_actuators: bool,
) -> Result<(
    usize,
    &'v flexmc::model::control::ControlSystem,
    flexmc::frequency::loops::BreakAt,
)> {
    let k = v.condition_index(condition)?;
    let (ctrl, at) = super::control_of(v, at_actuators)?;
    Ok((k, ctrl, at))
}
