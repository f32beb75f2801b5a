//! `flexmc linearize`: write the analytic linear descriptor model as JSON (E, A, B, C,
//! D row-major).

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dynamics::linear::{self, LinearOptions};
use flexmc::model::vehicle;

use super::*;

/// The arguments of `flexmc linearize`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub vehicle: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    #[arg(long)]
    pub out: PathBuf,
    /// Lock every hinge (the plant with the servos holding).
    #[arg(long)]
    pub lock_effectors: bool,
    /// Write the broken-loop system L (all loops open, Padé delays) instead of the
    /// plant: A, B, C, D, the loop names and flexmc's analysis grid (Hz).
    #[arg(long)]
    pub loops: bool,
    /// With --loops: break at the actuator commands instead of the axis commands.
    #[arg(long, requires = "loops")]
    pub at_actuators: bool,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        vehicle,
        condition,
        out,
        lock_effectors,
        loops,
        at_actuators,
        model,
    } = args;
    let v = model.load(&vehicle)?;
    let k = v.condition_index(condition.as_deref())?;
    if loops {
        return export_loops(&v, k, at_actuators, &out);
    }
    let m = linear::assemble(&v.condition(k)?, LinearOptions { lock_effectors })?;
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

/// `flexmc linearize --loops`: the broken-loop state space and the analysis grid.
fn export_loops(
    v: &vehicle::Vehicle,
    k: usize,
    at_actuators: bool,
    out: &std::path::Path,
) -> Result<()> {
    let (ctrl, at) = super::control_of(v, at_actuators)?;
    let c = v.condition(k)?;
    let (json, size) = flexmc::frequency::export::broken_loop_json(&c, ctrl.pade_order, at)?;
    write_atomic(out, serde_json::to_string(&json)?.as_bytes())?;
    eprintln!(
        "{} / {}: broken-loop system, {} states, {} loops, {} grid points -> {}",
        v.name(),
        c.name(),
        size.states,
        size.loops,
        size.grid_points,
        out.display()
    );
    Ok(())
}
