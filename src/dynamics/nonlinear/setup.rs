//! What the nonlinear plant is built from: each effector's axes, force model and
//! hinge stiffness, and the configuration-dependent mass of `exact` fidelity.

use super::{
    Condition, DMatrix, Eff, EffectorForce, Force, Matrix3, ModelError, NonlinearOptions, Sl,
    Vector3,
};

/// Each effector's hinge axes, locked offset, force model (thrust, or aerosurface
/// effectiveness at the condition's q̄) and hinge stiffness and damping; and the hinge
/// names.
pub(super) fn effector_models(
    c: &Condition,
    lay: &crate::dynamics::linear::Layout,
    opt: &NonlinearOptions,
) -> Result<(Vec<Eff>, Vec<String>), ModelError> {
    let v = c.vehicle();
    let n_axes: usize = v.effectors.iter().map(|e| e.axes.ncols()).sum();
    if !opt.locked_rad.is_empty() && opt.locked_rad.len() != n_axes {
        return Err(ModelError::UnknownChannel {
            name: format!("locked_rad has {} values", opt.locked_rad.len()),
            known: format!("{n_axes} hinge axes"),
        });
    }
    let mut effs = Vec::new();
    let mut hinge_names = Vec::new();
    let mut li = 0;
    for (i, e) in v.effectors.iter().enumerate() {
        let k = e.axes.ncols();
        let col = |c: usize| Vector3::new(e.axes[(0, c)], e.axes[(1, c)], e.axes[(2, c)]);
        let held_rad = if opt.locked_rad.is_empty() {
            vec![0.0; k]
        } else {
            opt.locked_rad[li..li + k].to_vec()
        };
        li += k;
        let axes: Vec<_> = (0..lay.eff[i].1).map(col).collect();
        let hinge = crate::dynamics::gimbal::Hinge {
            kind: e.gimbal,
            axes: (0..k).map(col).collect(),
            held_rad,
            free: axes.len(),
        };
        for c in 0..lay.eff[i].1 {
            hinge_names.push(format!("{}_{}", e.name, e.hinge_names[c]));
        }
        let force = match &e.force {
            EffectorForce::Nozzle { thrust_n, dir } => Force::Thrust(*thrust_n * dir),
            EffectorForce::Aerosurface { effectiveness } => {
                let g = effectiveness * e.axes.transpose() * c.dynamic_pressure_pa();
                Force::Aero(Matrix3::from_fn(|r, c| g[(r, c)]))
            }
        };
        let mut kh = Matrix3::zeros();
        let mut dh = Matrix3::zeros();
        for c in 0..k {
            let a = col(c);
            kh += e.k_hinge[c] * a * a.transpose();
            dh += e.d_hinge[c] * a * a.transpose();
        }
        effs.push(Eff {
            r_g: e.r_g,
            axes,
            off: lay.eff[i].0,
            hinge,
            force,
            phi_g: e.phi_g.clone(),
            psi_g: e.psi_g.clone(),
            kh,
            dh,
        });
    }
    Ok((effs, hinge_names))
}

/// The configuration-dependent generalized mass of `exact` fidelity (None for
/// `paper`): the effectors and slosh masses as bodies beside the paper's M.
pub(super) fn exact_mass(
    c: &Condition,
    effs: &[Eff],
    slosh: &[Sl],
    mr_paper: &DMatrix<f64>,
    lay: &crate::dynamics::linear::Layout,
) -> Result<Option<crate::dynamics::exact::ExactMass>, ModelError> {
    let v = c.vehicle();
    Ok(if c.fidelity() == crate::schema::vehicle::Fidelity::Exact {
        let bodies = effs
            .iter()
            .zip(&v.effectors)
            .map(|(e, m)| crate::dynamics::exact::EffBody {
                r_g: e.r_g,
                r_e: m.r_e,
                mass: m.mass,
                j_cm: m.j_cm,
                hinge: e.hinge.clone(),
                off: e.off,
            })
            .collect();
        let sl = v
            .slosh
            .iter()
            .enumerate()
            .map(|(j, s)| crate::dynamics::exact::SloshBody {
                r_s: s.r_s,
                mass: s.mass,
                basis: slosh[j].basis,
                at: 6 + lay.n_hinge + 2 * j,
            })
            .collect();
        Some(
            crate::dynamics::exact::ExactMass::new(mr_paper, bodies, sl, lay.p)
                .ok_or_else(|| ModelError::SingularMass(v.source.clone()))?,
        )
    } else {
        None
    })
}
