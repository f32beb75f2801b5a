//! The blend of a cached plant: B = W P_y Δ_a M at the axes (W P_y at the
//! actuators), the part of the loop matrix that the sensor weights, the mixer and the
//! actuator delays fix and the filters and gains do not.

use nalgebra::DMatrix;

use super::{cz, Plant};
use crate::frequency::loops::{delay_groups, masked, BreakAt, LoopError, C64};
use crate::linalg::blockdiag::Folded;
use crate::linalg::kernel::Kernel;
use crate::model::control::ControlSystem;

/// Largest relative difference (to the largest entry at that frequency) between the
/// residue form of the blend and the Schur kernel at which the residue form is used.
/// The rate blend of a vehicle whose gyros null the bending slopes cancels by about
/// 1e3 at the bending frequencies, so the residue form's 1e-12 shows as up to 3e-9
/// there (heavy-lift, 183 dispersed conditions); 1e-8 in B moves a gain by < 1e-7 dB
/// and a phase by < 1e-6°.
pub const BLEND_TOL: f64 = 1e-8;

/// What the blend depends on besides the plant: the sensor weights, the mixer and the
/// actuator delays.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct BlendKey {
    /// 2·n_loops × ny: row 2l the attitude blend of loop l, row 2l + 1 its rate blend.
    pub(super) w: DMatrix<f64>,
    pub(super) mixing: DMatrix<f64>,
    pub(super) actuator_delays_s: Vec<f64>,
}

impl BlendKey {
    pub(super) fn of(ctrl: &ControlSystem, ny: usize) -> BlendKey {
        let nl = ctrl.loops.len();
        let mut w = DMatrix::zeros(2 * nl, ny);
        for (l, lp) in ctrl.loops.iter().enumerate() {
            for &(i, x) in &lp.attitude {
                w[(2 * l, i)] += x;
            }
            for &(i, x) in &lp.rate {
                w[(2 * l + 1, i)] += x;
            }
        }
        BlendKey {
            w,
            mixing: ctrl.mixing.clone(),
            actuator_delays_s: ctrl.actuators.iter().map(|a| a.delay_s).collect(),
        }
    }
}

/// The blend B(jω): at the axes Σ_g e^{−jωτ_g} W P_y M_g (2n_l × n_l, the mixer split
/// by actuator-delay group g), at the actuators W P_y (2n_l × n_a, the delays applied
/// after). Residue sums where they reproduce the Schur kernel, else the kernel.
#[derive(Debug, Clone)]
pub(super) struct Blend {
    pub(super) key: BlendKey,
    pub(super) cols: usize,
    /// Per delay group (one group at the actuators): delay and folded residues.
    pub(super) fast: Option<Vec<(f64, Folded)>>,
    /// The mode monitors' rows of P, folded like the blend (P_mon M_g at the axes,
    /// P_mon at the actuators).
    pub(super) monitors: Option<Vec<(f64, Folded)>>,
    /// The same per group by the Schur kernel (outputs W y, inputs M_g): the
    /// reference the residue form is checked against.
    slow: Vec<(f64, Kernel)>,
    /// B on the cache's frequencies (exact delays), 2n_l × cols row-major each.
    pub(super) values: Vec<C64>,
}

impl Blend {
    pub(super) fn new(
        plant: &Plant,
        key: BlendKey,
        at: BreakAt,
        ws: &[f64],
    ) -> Result<Blend, LoopError> {
        let (nl2, na) = (key.w.nrows(), key.mixing.nrows());
        let nl = key.mixing.ncols();
        let p_rows = plant.kernel.ct.nrows();
        let left = DMatrix::from_fn(
            nl2,
            p_rows,
            |i, j| {
                if j < plant.ny {
                    key.w[(i, j)]
                } else {
                    0.0
                }
            },
        );
        let mon_rows: Vec<usize> = (plant.ny..p_rows).collect();
        let groups: Vec<(f64, DMatrix<f64>)> = match at {
            BreakAt::Axes => delay_groups(&key.actuator_delays_s)
                .into_iter()
                .map(|(tau, idx)| (tau, masked(&key.mixing, |i, _| idx.contains(&i))))
                .collect(),
            BreakAt::Actuators => vec![(0.0, DMatrix::identity(na, na))],
        };
        let cols = match at {
            BreakAt::Axes => nl,
            BreakAt::Actuators => na,
        };
        let (fast, monitors) = match &plant.bd {
            Some(bd) => {
                let f: Vec<(f64, Folded)> = groups
                    .iter()
                    .map(|(t, r)| (*t, bd.fold(&left, r)))
                    .collect();
                let m: Vec<(f64, Folded)> = groups
                    .iter()
                    .map(|(t, r)| (*t, bd.fold_rows(&mon_rows, r)))
                    .collect();
                (Some(f), Some(m))
            }
            None => (None, None),
        };
        let slow = groups
            .iter()
            .map(|(t, r)| (*t, plant.kernel.with_io(&left, r)))
            .collect();
        let mut b = Blend {
            key,
            cols,
            fast,
            monitors,
            slow,
            values: Vec::new(),
        };
        if !b.reproduces_kernel(plant) {
            b.fast = None;
            b.monitors = None;
        }
        let size = nl2 * cols;
        let mut values = vec![cz(0.0); ws.len() * size];
        for (i, &w) in ws.iter().enumerate() {
            let v = b.eval(plant, w, Delays::Exact)?;
            values[i * size..(i + 1) * size].copy_from_slice(&v);
        }
        b.values = values;
        Ok(b)
    }

    /// The residue form against the Schur kernel at the check frequencies (relative
    /// to the largest entry, [`crate::frequency::loops::FAST_TOL`]).
    fn reproduces_kernel(&self, plant: &Plant) -> bool {
        if self.fast.is_none() {
            return false;
        }
        plant.check.iter().all(|&w| {
            let (Ok(fast), Ok(slow)) = (
                self.eval_fast(w, Delays::Exact, plant),
                self.eval_kernel(plant, w, Delays::Exact),
            ) else {
                return false;
            };
            let scale = slow.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let err = fast
                .iter()
                .zip(&slow)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            err <= BLEND_TOL * scale.max(f64::MIN_POSITIVE)
        })
    }

    pub(super) fn eval(
        &self,
        plant: &Plant,
        w: f64,
        delays: Delays,
    ) -> Result<Vec<C64>, LoopError> {
        if self.fast.is_some() {
            self.eval_fast(w, delays, plant)
        } else {
            self.eval_kernel(plant, w, delays)
        }
    }

    fn eval_fast(&self, w: f64, delays: Delays, plant: &Plant) -> Result<Vec<C64>, LoopError> {
        let fast = self.fast.as_ref().expect("the residue form");
        let mut acc = vec![cz(0.0); self.key.w.nrows() * self.cols];
        for (tau, f) in fast {
            let factor = if *tau > 0.0 {
                delay_factor(delays, *tau, w)
            } else {
                cz(1.0)
            };
            if !f.add_into(w, factor, &mut acc) {
                return Err(LoopError::Singular(plant.name.clone(), w));
            }
        }
        Ok(acc)
    }

    /// The blend by the Schur kernel (the reference the residue form is checked
    /// against, and its replacement where it is not accurate).
    fn eval_kernel(&self, plant: &Plant, w: f64, delays: Delays) -> Result<Vec<C64>, LoopError> {
        let mut acc = vec![cz(0.0); self.key.w.nrows() * self.cols];
        let rows: Vec<usize> = (0..self.key.w.nrows()).collect();
        for (tau, k) in &self.slow {
            let factor = if *tau > 0.0 {
                delay_factor(delays, *tau, w)
            } else {
                cz(1.0)
            };
            let h = k
                .eval_by_rows(w, &rows)
                .ok_or_else(|| LoopError::Singular(plant.name.clone(), w))?;
            for i in 0..h.nrows() {
                for j in 0..h.ncols() {
                    acc[i * self.cols + j] += factor * h[(i, j)];
                }
            }
        }
        Ok(acc)
    }
}

/// How a delayed channel is represented.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Delays {
    Exact,
    Pade(usize),
}

/// e^{−jωτ}, or its Padé approximant of `order` at jω.
pub(super) fn delay_factor(delays: Delays, tau: f64, w: f64) -> C64 {
    match delays {
        Delays::Exact => C64::from_polar(1.0, -w * tau),
        Delays::Pade(n) => {
            // Σ c_k (−jωτ)^k / Σ c_k (jωτ)^k, c_k = (2N−k)! N! / ((2N)! k! (N−k)!).
            let fact = |k: usize| (1..=k).fold(1.0f64, |a, b| a * b as f64);
            let s = C64::new(0.0, w * tau);
            let (mut num, mut den, mut pow) = (cz(0.0), cz(0.0), cz(1.0));
            for k in 0..=n {
                let ck = fact(2 * n - k) * fact(n) / (fact(2 * n) * fact(k) * fact(n - k));
                let sign = if k % 2 == 1 { -1.0 } else { 1.0 };
                num += pow * (ck * sign);
                den += pow * ck;
                pow *= s;
            }
            num / den
        }
    }
}
