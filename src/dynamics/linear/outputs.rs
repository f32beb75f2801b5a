//! The linear model's channels: state, input and output names with units, and the
//! sensor rows (eqs. 49-53).

use super::{ch, skew, Channel, Layout, SensorKind, Vector3, Vehicle};

/// State and input names with units, in the layout's order: attitude, hinge angles,
/// slosh displacements, modal coordinates, then their rates; hinge torques.
pub(super) fn channel_names(v: &Vehicle, eff: &[(usize, usize)]) -> (Vec<Channel>, Vec<Channel>) {
    let mut states = vec![
        ch("roll_rad", "rad"),
        ch("pitch_rad", "rad"),
        ch("yaw_rad", "rad"),
    ];
    let mut rates = vec![
        ch("vt_x_m_s", "m/s"),
        ch("vt_y_m_s", "m/s"),
        ch("vt_z_m_s", "m/s"),
        ch("p_rad_s", "rad/s"),
        ch("q_rad_s", "rad/s"),
        ch("r_rad_s", "rad/s"),
    ];
    let mut inputs = Vec::new();
    for (i, e) in v.effectors.iter().enumerate() {
        for c in 0..eff[i].1 {
            let h = &e.hinge_names[c];
            states.push(ch(format!("{}_{h}_rad", e.name), "rad"));
            rates.push(ch(format!("{}_{h}_rate_rad_s", e.name), "rad/s"));
            inputs.push(ch(format!("{}_{h}_torque_n_m", e.name), "N m"));
        }
    }
    for s in &v.slosh {
        for b in &s.basis_names {
            states.push(ch(format!("{}_{b}_m", s.name), "m"));
            rates.push(ch(format!("{}_{b}_rate_m_s", s.name), "m/s"));
        }
    }
    for mname in &v.mode_names {
        states.push(ch(format!("{mname}_eta"), "kg^0.5 m"));
        rates.push(ch(format!("{mname}_eta_rate"), "kg^0.5 m/s"));
    }
    states.extend(rates);
    (states, inputs)
}

/// Sensor output rows y = Cx x + Cd ẋ (eqs. 51, 53), with their names; ẋ is
/// eliminated through E⁻¹ by the caller.
#[allow(clippy::type_complexity)]
pub(super) fn sensor_rows(
    v: &Vehicle,
    lay: &Layout,
    a_b: Vector3<f64>,
    nx: usize,
) -> (Vec<Channel>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let p = v.n_modes();
    let mut outputs = Vec::new();
    let mut cx_rows: Vec<Vec<f64>> = Vec::new();
    let mut cd_rows: Vec<Vec<f64>> = Vec::new();
    let (om, vt) = (lay.omega(), lay.v_t());
    let eta_q = lay.eta();
    let eta_v = lay.rate_of(eta_q);
    let eta_acc = eta_v; // ẋ index of η̈
    for s in &v.sensors {
        for (ax_i, axn) in ["x", "y", "z"].iter().enumerate() {
            let mut cx = vec![0.0; nx];
            let mut cd = vec![0.0; nx];
            match s.kind {
                SensorKind::RateGyro => {
                    // eq. (51): ω + Ψ_y η̇
                    cx[om + ax_i] = 1.0;
                    for k in 0..p {
                        cx[eta_v + k] = s.psi_y[(ax_i, k)];
                    }
                    outputs.push(ch(format!("{}_{axn}_rad_s", s.name), "rad/s"));
                }
                SensorKind::Attitude => {
                    // eq. (51): θ + Ψ_y η
                    cx[ax_i] = 1.0;
                    for k in 0..p {
                        cx[eta_q + k] = s.psi_y[(ax_i, k)];
                    }
                    outputs.push(ch(format!("{}_{axn}_rad", s.name), "rad"));
                }
                SensorKind::Accelerometer => {
                    // Linear part of eq. (53): v̇_B − r_y^× ω̇ + Φ_y η̈ + a_B^× Ψ_y η,
                    // with v̇_B = v̇_T + a_B^× θ_B. The last sign follows the physical
                    // rotation of the sensor by Ψ_y η (a vector fixed in B seen from
                    // the tilted sensor is (I − (Ψη)^×) v); see the module notes.
                    let rx = skew(&s.r_y);
                    let axm = skew(&a_b);
                    cd[vt + ax_i] = 1.0;
                    for c in 0..3 {
                        cd[om + c] = -rx[(ax_i, c)];
                        cx[c] += axm[(ax_i, c)];
                    }
                    for k in 0..p {
                        cd[eta_acc + k] = s.phi_y[(ax_i, k)];
                        let mut acc = 0.0;
                        for c in 0..3 {
                            acc += axm[(ax_i, c)] * s.psi_y[(c, k)];
                        }
                        cx[eta_q + k] += acc;
                    }
                    outputs.push(ch(format!("{}_{axn}_m_s2", s.name), "m/s^2"));
                }
            }
            cx_rows.push(cx);
            cd_rows.push(cd);
        }
    }
    (outputs, cx_rows, cd_rows)
}
