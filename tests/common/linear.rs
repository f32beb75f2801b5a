//! The analytic linear closed loop (plant, control law, Padé delays, servo actuators)
//! that the simulation tests compare the nonlinear simulation with.

use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::model::vehicle::Vehicle;
use flexmc::{Diagram, Lti, Signal};
use nalgebra::DMatrix;

/// The linear closed loop from the analytic model: plant (A, B, C, D) with every
/// state as an extra output, the control law, Padé loop delays, servo actuators
/// τ = K_a(δ_c − δ) − C_a δ̇; inputs are the actuator commands. Outputs: the linear
/// model's states then its sensor outputs, named like the simulation's channels.
pub fn linear_closed_loop(v: &Vehicle, pade_order: usize) -> (Lti, Vec<String>) {
    let ctrl = v.control().expect("control").clone();
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).expect("model");
    let ss = m.standard().expect("standard form");
    let (nx, ny, nh) = (m.n_states(), m.outputs.len(), m.inputs.len());
    let mut c = DMatrix::zeros(nx + ny, nx);
    c.view_mut((0, 0), (nx, nx)).fill_with_identity();
    c.view_mut((nx, 0), (ny, nx)).copy_from(&ss.c);
    let mut d = DMatrix::zeros(nx + ny, nh);
    d.view_mut((nx, 0), (ny, nh)).copy_from(&ss.d);
    let mut dg = Diagram::new();
    let ext: Vec<Signal> = ctrl.actuators.iter().map(|_| dg.input()).collect();
    let (pid, pout) = dg.deferred(Lti {
        a: ss.a,
        b: ss.b,
        c,
        d,
    });
    let law_in = (0..ny).map(|i| vec![(pout[nx + i], 1.0)]).collect();
    let law = dg.block(ctrl.law(ny), law_in);
    let cmds: Vec<Signal> = ctrl
        .loops
        .iter()
        .zip(law)
        .map(|(l, s)| {
            if l.delay_s > 0.0 {
                dg.block(Lti::pade(l.delay_s, pade_order), vec![vec![(s, 1.0)]])[0]
            } else {
                s
            }
        })
        .collect();
    let mut torque = vec![Vec::new(); nh];
    for (i, a) in ctrl.actuators.iter().enumerate() {
        let mut terms: Vec<(Signal, f64)> = vec![(ext[i], 1.0)];
        for (l, s) in cmds.iter().enumerate() {
            terms.push((*s, ctrl.mixing[(i, l)]));
        }
        let mut u = dg.sum(terms);
        if a.delay_s > 0.0 {
            u = dg.block(Lti::pade(a.delay_s, pade_order), vec![vec![(u, 1.0)]])[0];
        }
        if a.lag_s > 0.0 {
            u = dg.block(Lti::from_tf(&[1.0], &[a.lag_s, 1.0]), vec![vec![(u, 1.0)]])[0];
        }
        let h = a.hinge_index;
        torque[h] = vec![
            (u, a.k_a),
            (pout[3 + h], -a.k_a),
            (pout[m.layout.rate_of(3 + h)], -a.c_a),
        ];
    }
    for (h, t) in torque.into_iter().enumerate() {
        dg.connect(pid, h, t);
    }
    let outs: Vec<Vec<(Signal, f64)>> = (0..nx + ny).map(|i| vec![(pout[i], 1.0)]).collect();
    let names = m
        .states
        .iter()
        .chain(&m.outputs)
        .map(|c| c.name.clone())
        .collect();
    (dg.build(&outs).expect("no algebraic loop"), names)
}

/// The gimbal wavelet of the simulation tests on the Greensite engine's pitch hinge:
/// amplitude `amp_rad`, 1 Hz, three cycles from 0.1 s.
pub fn wavelet(amp_rad: f64) -> flexmc::schema::simulation::InputDef {
    flexmc::schema::simulation::InputDef::Wavelet {
        actuator: "engine_pitch".into(),
        amp_rad,
        freq_hz: 1.0,
        cycles: 3.0,
        t0_s: 0.1,
    }
}

/// The gimbal wavelet of the simulation tests (amplitude `amp_rad`, 1 Hz, three
/// cycles from 0.1 s) as the linear model's two actuator commands (pitch, yaw) at t.
pub fn wavelet_u(amp_rad: f64, t: f64) -> Vec<f64> {
    let tau = t - 0.1;
    let w = 2.0 * std::f64::consts::PI;
    let a = if (0.0..3.0).contains(&tau) {
        amp_rad * (w * tau).sin() * 0.5 * (1.0 - (w * tau / 3.0).cos())
    } else {
        0.0
    };
    vec![a, 0.0]
}
