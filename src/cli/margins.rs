//! `flexmc margins`: stability margins of every loop, flex/slosh mode peaks, disk
//! margins and closed-loop eigenvalues.

use std::path::PathBuf;

use anyhow::{Context, Result};

use flexmc::model::vehicle;

/// The arguments of `flexmc margins`.
#[derive(clap::Args)]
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
        model,
    } = args;
    margins(
        &vehicle,
        condition.as_deref(),
        at_actuators,
        [out, modes, response],
        timing,
        brief,
        model,
    )
}

fn margins(
    path: &std::path::Path,
    condition: Option<&str>,
    at_actuators: bool,
    outs: [Option<PathBuf>; 3],
    timing: Option<usize>,
    brief: bool,
    model: super::ModelArgs,
) -> Result<()> {
    use flexmc::frequency::loops::BreakAt;
    use flexmc::frequency::margins::{analyze, GridOptions};
    let mut v = vehicle::load(path)?;
    model.apply(&mut v);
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
        let t = flexmc::frequency::margins::time_analysis(&v, k, &ctrl, at, n)?;
        out!("{t}");
    }
    if brief {
        out!("{}", flexmc::frequency::text::Brief(&r));
    } else {
        out!("{r}");
    }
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
