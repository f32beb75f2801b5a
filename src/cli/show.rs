//! `flexmc show`: print a vehicle's derived quantities, its linear model's states and
//! poles.

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dynamics::linear::{self, LinearOptions};
use flexmc::frequency::response;
use flexmc::model::vehicle;

/// The arguments of `flexmc show`.
#[derive(clap::Args)]
pub struct Args {
    pub vehicle: PathBuf,
    #[arg(long)]
    pub condition: Option<String>,
    /// Lock every hinge (the plant with the servos holding).
    #[arg(long)]
    pub lock_effectors: bool,
}

pub fn run(args: Args) -> Result<()> {
    let Args {
        vehicle,
        condition,
        lock_effectors,
    } = args;
    show(&vehicle, condition.as_deref(), lock_effectors)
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
