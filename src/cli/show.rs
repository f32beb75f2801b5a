//! `flexmc show`: print a vehicle's derived quantities, its linear model's states and
//! poles.

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dynamics::linear::LinearOptions;

/// The arguments of `flexmc show`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub vehicle: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// Lock every hinge (the plant with the servos holding).
    #[arg(long)]
    pub lock_effectors: bool,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        vehicle,
        condition,
        lock_effectors,
        model,
    } = args;
    show(&vehicle, condition.as_deref(), lock_effectors, model)
}

fn show(
    path: &std::path::Path,
    condition: Option<&str>,
    lock_effectors: bool,
    model: super::ModelArgs,
) -> Result<()> {
    let v = model.load(path)?;
    let k = v.condition_index(condition)?;
    let report = flexmc::frequency::response::plant_report(
        &v.condition(k)?,
        LinearOptions { lock_effectors },
    )?;
    out!("{report}");
    Ok(())
}
