//! The actuated plant: the vehicle's linear model with outputs for the sensors, the
//! hinge angles and rates and the mode monitors, and its servos closed around the
//! hinges — shared by the whole loop system and the cached plant of a re-evaluation.

use nalgebra::DMatrix;

use super::ModeKind;
use crate::dynamics::linear::{LinearModel, StateSpace};
use crate::linalg::lti::{Diagram, Lti, Signal};

/// The plant with its servos closed around the hinges, added to `dg`: the actuator
/// command inputs (one per actuator, before any delay) and the plant's outputs —
/// sensors, hinge angles, hinge rates, then the modal and slosh coordinate rates the
/// mode monitors read (only those: every extra output widens the interconnection
/// products). Delays are Padé blocks unless `exact` (then they are channel factors
/// outside).
pub(crate) fn actuated_plant(
    dg: &mut Diagram,
    plant: &LinearModel,
    ss: &StateSpace,
    actuators: &[crate::model::control::Actuator],
    exact: bool,
    pade_order: usize,
) -> (Vec<Signal>, Vec<Signal>) {
    let (a_in, pid, pout) = plant_block(dg, plant, ss, actuators.len());
    close_servos(dg, plant, actuators, &a_in, pid, &pout, exact, pade_order);
    (a_in, pout)
}

/// The actuator command inputs and the (not yet driven) plant block of
/// [`actuated_plant`]: (inputs, plant block, plant outputs).
pub(crate) fn plant_block(
    dg: &mut Diagram,
    plant: &LinearModel,
    ss: &StateSpace,
    n_actuators: usize,
) -> (Vec<Signal>, usize, Vec<Signal>) {
    let nh = plant.inputs.len();
    let ny = plant.outputs.len();
    let nx = plant.n_states();
    let lay = &plant.layout;
    let mut monitored: Vec<usize> = (0..lay.p).map(|k| lay.rate_of(lay.eta() + k)).collect();
    for j in 0..lay.n_slosh {
        for cc in 0..2 {
            monitored.push(lay.rate_of(lay.xi(j) + cc));
        }
    }
    let nm = monitored.len();
    let mut cp = DMatrix::zeros(ny + 2 * nh + nm, nx);
    cp.view_mut((0, 0), (ny, nx)).copy_from(&ss.c);
    for k in 0..nh {
        cp[(ny + k, 3 + k)] = 1.0;
        cp[(ny + nh + k, lay.rate_of(3 + k))] = 1.0;
    }
    for (r, &k) in monitored.iter().enumerate() {
        cp[(ny + 2 * nh + r, k)] = 1.0;
    }
    let mut dp = DMatrix::zeros(ny + 2 * nh + nm, nh);
    dp.view_mut((0, 0), (ny, nh)).copy_from(&ss.d);
    let plant_lti = Lti {
        a: ss.a.clone(),
        b: ss.b.clone(),
        c: cp,
        d: dp,
    };
    let a_in: Vec<Signal> = (0..n_actuators).map(|_| dg.input()).collect();
    let (pid, pout) = dg.deferred(plant_lti);
    (a_in, pid, pout)
}

/// The servos of [`actuated_plant`]: each actuator's command (delayed, lagged) drives
/// its hinge torque τ = K_a(δ_c − δ) − C_a δ̇ of the plant block `pid`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn close_servos(
    dg: &mut Diagram,
    plant: &LinearModel,
    actuators: &[crate::model::control::Actuator],
    a_in: &[Signal],
    pid: usize,
    pout: &[Signal],
    exact: bool,
    pade_order: usize,
) {
    let nh = plant.inputs.len();
    let ny = plant.outputs.len();
    let mut torque: Vec<Vec<(Signal, f64)>> = vec![Vec::new(); nh];
    for (i, a) in actuators.iter().enumerate() {
        let mut x = a_in[i];
        if a.delay_s > 0.0 && !exact {
            x = dg.block(Lti::pade(a.delay_s, pade_order), vec![vec![(x, 1.0)]])[0];
        }
        if a.lag_s > 0.0 {
            x = dg.block(Lti::from_tf(&[1.0], &[a.lag_s, 1.0]), vec![vec![(x, 1.0)]])[0];
        }
        let h = a.hinge_index;
        torque[h] = vec![
            (x, a.k_a),
            (pout[ny + h], -a.k_a),
            (pout[ny + nh + h], -a.c_a),
        ];
    }
    for (h, t) in torque.into_iter().enumerate() {
        dg.connect(pid, h, t);
    }
}

/// Appends the mode monitors to `outputs` (modal and slosh coordinate rates straight
/// from the plant outputs from `first`, in [`actuated_plant`]'s order): per vehicle
/// mode its name, kind and output rows.
pub(crate) fn monitor_outputs(
    v: &crate::model::vehicle::Vehicle,
    pout: &[Signal],
    first: usize,
    outputs: &mut Vec<Vec<(Signal, f64)>>,
) -> Vec<(String, ModeKind, Vec<usize>)> {
    let mut monitors = Vec::new();
    let mut next = first;
    for name in &v.mode_names {
        outputs.push(vec![(pout[next], 1.0)]);
        next += 1;
        monitors.push((name.clone(), ModeKind::Elastic, vec![outputs.len() - 1]));
    }
    for s in &v.slosh {
        let mut rows = Vec::new();
        for _ in 0..2 {
            outputs.push(vec![(pout[next], 1.0)]);
            next += 1;
            rows.push(outputs.len() - 1);
        }
        monitors.push((s.name.clone(), ModeKind::Slosh, rows));
    }
    monitors
}
