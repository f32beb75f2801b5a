//! The generalized forces of the linear model: thrust, aerodynamics and the
//! accelerating frame on displaced masses, on every state and input.

use super::{
    add_block, add_block3, aero_matrices, dyn3, skew, thrust_accel, Condition, DMatrix,
    EffectorForce, Fidelity, Matrix3, Structure,
};
use crate::schema::vehicle::Gimbal;

/// Generalized forces Q = Kp π + Kv ν + Bf τ (rows indexed like ν): the
/// trajectory-relative translation (eq. 35), effector forces (eqs. 33–34), hinge
/// springs and dampers, aerodynamics (eq. 36), slosh springs and dampers (eq. 46) and
/// bending (eq. 48).
pub(super) fn generalized_forces(c: &Condition, st: &Structure) -> (DMatrix<f64>, DMatrix<f64>) {
    let v = c.vehicle();
    let p = v.n_modes();
    let q_dyn = c.dynamic_pressure_pa();
    let a_b = thrust_accel(c);
    let (fv, fw, fe, nf) = (st.fv(), st.fw(), st.fe(), st.nf);
    let fg = |i: usize| st.fg(i);
    let fs = |j: usize| st.fs(j);
    let m = &st.m;
    let np = nf - 3;
    let mut kp = DMatrix::zeros(nf, np);
    let mut kv = DMatrix::zeros(nf, nf);
    let pth = 0; // θ_B in π
    let pg = |i: usize| fg(i) - 3;
    let ps = |j: usize| fs(j) - 3;
    let pe = fe - 3;

    // Trajectory-relative translation (eq. 35): −M[:, v_B] a_B^×.
    let ax = dyn3(&skew(&a_b));
    let m_vb = m.columns(fv, 3).into_owned();
    add_block(&mut kp, 0, pth, &(-(&m_vb * &ax)));

    // Exact fidelity: the accelerating frame's field −m a_B on each displaced mass
    // (docs/theory.md, the accelerating frame), which the paper's energy lacks. An effector's CM offset r_e
    // turned by θ_G moves by θ_G × r_e; the moment m_e (θ_G × r_e) × (−a_B) =
    // −m_e a_B^× r_e^× θ_G acts on the hinge and on the whole vehicle (the ω rows are
    // the vehicle's total moment). A slosh displacement ρ adds m_s ρ × (−a_B) =
    // m_s a_B^× ρ to the ω rows: the classical planar a Σ m_s ξ_s. The linearization
    // of `nonlinear::NonlinearPlant`'s exact terms. The hinge rows also see the
    // static field moment M = −m_e r_e × a_B (its part along a hinge axis held by
    // the servo at trim, the rest by the bearing) through the hinge's partial angular
    // velocities G_c(δ), the generalized force of δ_c being G_c · M. `exp`:
    // G_c = J_l(θ_G) a_c, J_lᵀ ≈ I − ½ θ_G^×, adding ½ M^× θ_G. `ring`: G_c = C_{<c} a_c
    // ≈ a_c + Σ_{j<c} δ_j a_j × a_c, adding a_cᵀ M^× a_j δ_j for the inner axis c
    // of each outer axis j. The two agree unless M has a part along no hinge axis
    // (the nozzle's own axis, for two): a lateral thrust acceleration on an offset CM.
    if c.fidelity() == Fidelity::Exact {
        for (i, e) in v.effectors.iter().enumerate() {
            let k = dyn3(&(-e.mass * skew(&a_b) * skew(&e.r_e)));
            add_block(&mut kp, fw, pg(i), &k);
            add_block(&mut kp, fg(i), pg(i), &k);
            let mx = skew(&(-e.mass * e.r_e.cross(&a_b)));
            let hold = match e.gimbal {
                Gimbal::Exp => 0.5 * mx,
                Gimbal::Ring => {
                    let a = |c: usize| e.axes.fixed_view::<3, 1>(0, c).into_owned();
                    let mut h = Matrix3::zeros();
                    for c in 0..e.axes.ncols() {
                        for j in 0..c {
                            h += a(c) * (a(c).transpose() * mx * a(j)) * a(j).transpose();
                        }
                    }
                    h
                }
            };
            add_block(&mut kp, fg(i), pg(i), &dyn3(&hold));
        }
        for (j, sl) in v.slosh.iter().enumerate() {
            add_block(&mut kp, fw, ps(j), &(&ax * sl.mass));
        }
    }

    // Effector forces (eqs. 33–34; aerosurface: angle-dependent force).
    for (i, e) in v.effectors.iter().enumerate() {
        // f = Fg θ_G + Fe η.
        let (fg_m, fe_m): (DMatrix<f64>, DMatrix<f64>) = match &e.force {
            EffectorForce::Nozzle { thrust_n, dir } => {
                let rux = dyn3(&(-*thrust_n * skew(dir)));
                let fe_m = &rux * &e.psi_g;
                (rux, fe_m)
            }
            EffectorForce::Aerosurface { effectiveness } => {
                let g = effectiveness * e.axes.transpose() * q_dyn;
                let fe_m = &g * &e.psi_g;
                (g, fe_m)
            }
        };
        let rgx = dyn3(&skew(&e.r_g));
        add_block(&mut kp, fv, pg(i), &fg_m);
        add_block(&mut kp, fw, pg(i), &(&rgx * &fg_m));
        if p > 0 {
            add_block(&mut kp, fv, pe, &fe_m);
            add_block(&mut kp, fw, pe, &(&rgx * &fe_m));
            let pt = e.phi_g.transpose();
            add_block(&mut kp, fe, pg(i), &(&pt * &fg_m));
            add_block(&mut kp, fe, pe, &(&pt * &fe_m));
        }
        // Hinge stiffness and damping about the hinge axes.
        let mut kh = DMatrix::zeros(3, 3);
        let mut dh = DMatrix::zeros(3, 3);
        for c in 0..e.axes.ncols() {
            let a = e.axes.column(c);
            kh += e.k_hinge[c] * a * a.transpose();
            dh += e.d_hinge[c] * a * a.transpose();
        }
        add_block(&mut kp, fg(i), pg(i), &(-kh));
        add_block(&mut kv, fg(i), fg(i), &(-dh));
    }

    // Aerodynamics (eq. 36).
    let [k_tr, c_tv, c_tw, k_rr, c_rv, c_rw] = aero_matrices(c);
    add_block3(&mut kp, fv, pth, &(-k_tr));
    add_block3(&mut kp, fw, pth, &(-k_rr));
    add_block3(&mut kv, fv, fv, &(-c_tv));
    add_block3(&mut kv, fv, fw, &(-c_tw));
    add_block3(&mut kv, fw, fv, &(-c_rv));
    add_block3(&mut kv, fw, fw, &(-c_rw));

    // Slosh springs and dampers (eq. 46, scaled by m_s): in-plane only after reduction.
    for (j, s) in v.slosh.iter().enumerate() {
        let k = s.mass * s.omega_rad_s * s.omega_rad_s;
        let d = s.mass * 2.0 * s.zeta * s.omega_rad_s;
        add_block3(&mut kp, fs(j), ps(j), &(-k * Matrix3::identity()));
        add_block3(&mut kv, fs(j), fs(j), &(-d * Matrix3::identity()));
    }
    // Bending (eq. 48).
    if p > 0 {
        add_block(&mut kp, fe, pe, &(-&v.k_b));
        add_block(&mut kv, fe, fe, &(-&v.d_b));
    }
    (kp, kv)
}
