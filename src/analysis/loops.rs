//! The flight-control loop system of one vehicle at one flight condition, and its
//! frequency response at the loop-breaking points.
//!
//! Everything (plant, actuators, sensor blending, filters, gains, mixer) is
//! interconnected into one *open* system O whose inputs are
//! `[c_in (axis commands), a_in (actuator commands), d_in (delay outputs)]` and whose
//! outputs are `[c_out, a_out, d_out (delay inputs)]`. The real loop closes
//! c_in = c_out, a_in = a_out and d_in = e^{−sτ} d_out. In frequency response the
//! delays are closed exactly (e^{−jωτ}); in state-space work (eigenvalues) each delay
//! is a Padé block inside O instead.
//!
//! Kernel: O's A matrix is reduced once to real Schur form A = Q T Qᵀ; each frequency
//! is a quasi-triangular back-substitution, O(n²) per input channel, exact for
//! defective matrices (rigid-body double integrators) and checked against a dense
//! complex solve.

use nalgebra::{Complex, DMatrix};

use crate::control::lti::{Diagram, Lti, Signal};
use crate::control::ControlSystem;
use crate::dynamics::linear::{assemble, LinearOptions, ModelError};
use crate::vehicle::Vehicle;

pub type C64 = Complex<f64>;

#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}: the loop interconnection has a singular algebraic loop")]
    AlgebraicLoop(String),
    #[error("{0}: real Schur decomposition did not converge")]
    Schur(String),
    #[error("{0}: closing the loops is singular at ω = {1} rad/s")]
    Singular(String, f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DelayModel {
    /// e^{−jωτ} in frequency response (delays as channels closed per frequency).
    Exact,
    /// Padé approximation of the given order inside the state-space system.
    Pade(usize),
}

/// Where the loops are broken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BreakAt {
    /// At each axis command (between control law and mixer): the default.
    Axes,
    /// At each actuator command (between mixer and actuator).
    Actuators,
}

/// Frequency-response kernel of a state-space system via real Schur form.
#[derive(Debug, Clone)]
pub struct Kernel {
    t: DMatrix<f64>,
    bt: DMatrix<f64>,
    ct: DMatrix<f64>,
    d: DMatrix<f64>,
    /// Start index of each diagonal block and its size (1 or 2).
    blocks: Vec<(usize, usize)>,
}

impl Kernel {
    pub fn new(sys: &Lti) -> Option<Kernel> {
        let n = sys.n_states();
        let (q, t) = if n == 0 {
            (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0))
        } else {
            nalgebra::linalg::Schur::try_new(sys.a.clone(), 1e-14, 10_000)?.unpack()
        };
        let mut blocks = Vec::new();
        let mut i = 0;
        while i < n {
            if i + 1 < n && t[(i + 1, i)] != 0.0 {
                if i + 2 < n && t[(i + 2, i + 1)] != 0.0 {
                    return None; // not quasi-triangular
                }
                blocks.push((i, 2));
                i += 2;
            } else {
                blocks.push((i, 1));
                i += 1;
            }
        }
        Some(Kernel {
            bt: q.transpose() * &sys.b,
            ct: &sys.c * &q,
            t,
            d: sys.d.clone(),
            blocks,
        })
    }

    /// Eigenvalues from the diagonal blocks of T.
    pub fn poles(&self) -> Vec<C64> {
        let mut out = Vec::new();
        for &(i, s) in &self.blocks {
            if s == 1 {
                out.push(C64::new(self.t[(i, i)], 0.0));
            } else {
                let (a, b, c, d) = (
                    self.t[(i, i)],
                    self.t[(i, i + 1)],
                    self.t[(i + 1, i)],
                    self.t[(i + 1, i + 1)],
                );
                let tr = 0.5 * (a + d);
                let det = a * d - b * c;
                let disc = C64::new(tr * tr - det, 0.0).sqrt();
                out.push(tr + disc);
                out.push(tr - disc);
            }
        }
        out
    }

    /// H(jω) = C (jωI − A)⁻¹ B + D.
    pub fn eval(&self, w: f64) -> Option<DMatrix<C64>> {
        let n = self.t.nrows();
        let m = self.bt.ncols();
        let jw = C64::new(0.0, w);
        // X row-major n × m.
        let mut x = vec![C64::new(0.0, 0.0); n * m];
        for &(i, s) in self.blocks.iter().rev() {
            // rhs_r = bt[r] + Σ_{k ≥ i+s} T[r,k] X[k]
            let mut r0 = vec![C64::new(0.0, 0.0); m];
            let mut r1 = vec![C64::new(0.0, 0.0); m];
            for c in 0..m {
                r0[c] = C64::new(self.bt[(i, c)], 0.0);
                if s == 2 {
                    r1[c] = C64::new(self.bt[(i + 1, c)], 0.0);
                }
            }
            for k in (i + s)..n {
                let t0 = self.t[(i, k)];
                let t1 = if s == 2 { self.t[(i + 1, k)] } else { 0.0 };
                let xk = &x[k * m..(k + 1) * m];
                for c in 0..m {
                    r0[c] += xk[c] * t0;
                    if s == 2 {
                        r1[c] += xk[c] * t1;
                    }
                }
            }
            if s == 1 {
                let piv = jw - self.t[(i, i)];
                if piv.norm() == 0.0 {
                    return None;
                }
                let inv = piv.inv();
                for c in 0..m {
                    x[i * m + c] = r0[c] * inv;
                }
            } else {
                // [jw − a, −b; −c, jw − d] [x0; x1] = [r0; r1]
                let (a, b, cc, d) = (
                    self.t[(i, i)],
                    self.t[(i, i + 1)],
                    self.t[(i + 1, i)],
                    self.t[(i + 1, i + 1)],
                );
                let m00 = jw - a;
                let m01 = C64::new(-b, 0.0);
                let m10 = C64::new(-cc, 0.0);
                let m11 = jw - d;
                let det = m00 * m11 - m01 * m10;
                if det.norm() == 0.0 {
                    return None;
                }
                let inv = det.inv();
                for c in 0..m {
                    x[i * m + c] = (m11 * r0[c] - m01 * r1[c]) * inv;
                    x[(i + 1) * m + c] = (m00 * r1[c] - m10 * r0[c]) * inv;
                }
            }
        }
        let p = self.ct.nrows();
        let mut h = DMatrix::from_fn(p, m, |r, c| C64::new(self.d[(r, c)], 0.0));
        for r in 0..p {
            for k in 0..n {
                let ck = self.ct[(r, k)];
                if ck != 0.0 {
                    let xk = &x[k * m..(k + 1) * m];
                    for c in 0..m {
                        h[(r, c)] += xk[c] * ck;
                    }
                }
            }
        }
        Some(h)
    }
}

/// The loop system: O, its kernel, and the channel bookkeeping.
#[derive(Debug, Clone)]
pub struct LoopSystem {
    pub name: String,
    pub loop_names: Vec<String>,
    pub actuator_names: Vec<String>,
    pub delay_model: DelayModel,
    /// Exact-mode delays, one per delay channel.
    pub delays_s: Vec<f64>,
    pub open: Lti,
    pub kernel: Kernel,
    pub plant_states: usize,
    /// Monitor outputs appended after the loop channels: for each vehicle mode (name,
    /// kind, output rows of its coordinate rates) — used to tell which loop a mode
    /// couples into.
    pub monitors: Vec<(String, String, Vec<usize>)>,
}

fn c(x: f64) -> C64 {
    C64::new(x, 0.0)
}

impl LoopSystem {
    pub fn build(
        v: &Vehicle,
        cond: usize,
        ctrl: &ControlSystem,
        delay: DelayModel,
    ) -> Result<LoopSystem, LoopError> {
        let plant = assemble(v, cond, LinearOptions::default())?;
        let ss = plant.standard()?;
        let nh = plant.inputs.len();
        let ny = plant.outputs.len();
        let nx = plant.n_states();
        let lay = &plant.layout;
        // Plant outputs: sensors, hinge angles, hinge rates, then every state (for
        // monitors).
        let mut cp = DMatrix::zeros(ny + 2 * nh + nx, nx);
        cp.view_mut((0, 0), (ny, nx)).copy_from(&ss.c);
        for k in 0..nh {
            cp[(ny + k, 3 + k)] = 1.0;
            cp[(ny + nh + k, lay.rate_of(3 + k))] = 1.0;
        }
        for k in 0..nx {
            cp[(ny + 2 * nh + k, k)] = 1.0;
        }
        let mut dp = DMatrix::zeros(ny + 2 * nh + nx, nh);
        dp.view_mut((0, 0), (ny, nh)).copy_from(&ss.d);
        let plant_lti = Lti {
            a: ss.a,
            b: ss.b,
            c: cp,
            d: dp,
        };

        let nl = ctrl.loops.len();
        let na = ctrl.actuators.len();
        let exact = delay == DelayModel::Exact;
        let mut delays = Vec::new();
        if exact {
            delays.extend(ctrl.loops.iter().map(|l| l.delay_s).filter(|d| *d > 0.0));
            delays.extend(
                ctrl.actuators
                    .iter()
                    .map(|a| a.delay_s)
                    .filter(|d| *d > 0.0),
            );
        }
        let mut dg = Diagram::new();
        let c_in: Vec<Signal> = (0..nl).map(|_| dg.input()).collect();
        let a_in: Vec<Signal> = (0..na).map(|_| dg.input()).collect();
        let d_in: Vec<Signal> = (0..delays.len()).map(|_| dg.input()).collect();
        let mut d_out: Vec<Vec<(Signal, f64)>> = Vec::new();
        let mut next_delay = 0;
        let pade_order = match delay {
            DelayModel::Pade(n) => n,
            DelayModel::Exact => 0,
        };

        let (pid, pout) = dg.deferred(plant_lti);
        // Control law per loop.
        let mut c_out: Vec<Vec<(Signal, f64)>> = Vec::new();
        for l in &ctrl.loops {
            let att: Vec<(Signal, f64)> = l.attitude.iter().map(|(i, w)| (pout[*i], *w)).collect();
            let rate: Vec<(Signal, f64)> = l.rate.iter().map(|(i, w)| (pout[*i], *w)).collect();
            let mut terms = Vec::new();
            if !att.is_empty() {
                let fa = dg.block(l.attitude_filter.clone(), vec![att])[0];
                if l.kp != 0.0 {
                    terms.push((fa, l.kp));
                }
                if l.ki != 0.0 {
                    let integ =
                        dg.block(Lti::from_tf(&[1.0], &[1.0, 0.0]), vec![vec![(fa, 1.0)]])[0];
                    terms.push((integ, l.ki));
                }
            }
            if !rate.is_empty() && l.kd != 0.0 {
                let fr = dg.block(l.rate_filter.clone(), vec![rate])[0];
                terms.push((fr, l.kd));
            }
            let cmd = dg.block(l.command_filter.clone(), vec![terms])[0];
            if l.delay_s > 0.0 && exact {
                d_out.push(vec![(cmd, -1.0)]);
                c_out.push(vec![(d_in[next_delay], 1.0)]);
                next_delay += 1;
            } else if l.delay_s > 0.0 {
                let p = dg.block(Lti::pade(l.delay_s, pade_order), vec![vec![(cmd, -1.0)]])[0];
                c_out.push(vec![(p, 1.0)]);
            } else {
                c_out.push(vec![(cmd, -1.0)]);
            }
        }
        // Mixer: a_out = M c_in.
        let a_out: Vec<Vec<(Signal, f64)>> = (0..na)
            .map(|i| {
                (0..nl)
                    .filter(|&l| ctrl.mixing[(i, l)] != 0.0)
                    .map(|l| (c_in[l], ctrl.mixing[(i, l)]))
                    .collect()
            })
            .collect();
        // Actuators.
        let mut torque: Vec<Vec<(Signal, f64)>> = vec![Vec::new(); nh];
        for (i, a) in ctrl.actuators.iter().enumerate() {
            let mut x = a_in[i];
            if a.delay_s > 0.0 && exact {
                d_out.push(vec![(x, 1.0)]);
                x = d_in[next_delay];
                next_delay += 1;
            } else if a.delay_s > 0.0 {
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
        let mut outputs = c_out;
        outputs.extend(a_out);
        outputs.extend(d_out);
        // Monitors: modal and slosh coordinate rates straight from the plant states.
        let n_mon0 = outputs.len();
        let mut monitors = Vec::new();
        let mut extra_rows = Vec::new();
        for (k, name) in v.mode_names.iter().enumerate() {
            extra_rows.push(lay.rate_of(lay.eta() + k));
            monitors.push((
                name.clone(),
                "elastic".to_string(),
                vec![n_mon0 + extra_rows.len() - 1],
            ));
        }
        for (j, s) in v.slosh.iter().enumerate() {
            let rows: Vec<usize> = (0..2)
                .map(|c| {
                    extra_rows.push(lay.rate_of(lay.xi(j) + c));
                    n_mon0 + extra_rows.len() - 1
                })
                .collect();
            monitors.push((s.name.clone(), "slosh".to_string(), rows));
        }
        let state0 = ny + 2 * nh;
        for r in &extra_rows {
            outputs.push(vec![(pout[state0 + r], 1.0)]);
        }
        let open = dg
            .build(&outputs)
            .ok_or_else(|| LoopError::AlgebraicLoop(v.source.clone()))?
            .balanced();
        let kernel = Kernel::new(&open).ok_or_else(|| LoopError::Schur(v.source.clone()))?;
        Ok(LoopSystem {
            name: format!("{} / {}", v.def.name, v.def.conditions[cond].name),
            loop_names: ctrl.loop_names(),
            actuator_names: ctrl.actuator_names(),
            delay_model: delay,
            delays_s: delays,
            open,
            kernel,
            plant_states: nx,
            monitors,
        })
    }

    pub fn n_loops(&self) -> usize {
        self.loop_names.len()
    }
    pub fn n_actuators(&self) -> usize {
        self.actuator_names.len()
    }
    pub fn n_states(&self) -> usize {
        self.open.n_states()
    }

    /// G(jω): [c_in; a_in] → [c_out; a_out] with the delays closed exactly.
    pub fn g(&self, w: f64) -> Result<DMatrix<C64>, LoopError> {
        let h = self
            .kernel
            .eval(w)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        let nb = self.n_loops() + self.n_actuators();
        let nd = self.delays_s.len();
        if nd == 0 {
            return Ok(h.view((0, 0), (nb, nb)).into_owned());
        }
        let hbb = h.view((0, 0), (nb, nb)).into_owned();
        let hbd = h.view((0, nb), (nb, nd)).into_owned();
        let hdb = h.view((nb, 0), (nd, nb)).into_owned();
        let hdd = h.view((nb, nb), (nd, nd)).into_owned();
        let delta = DMatrix::from_fn(nd, nd, |i, j| {
            if i == j {
                C64::from_polar(1.0, -w * self.delays_s[i])
            } else {
                c(0.0)
            }
        });
        let m = DMatrix::<C64>::identity(nd, nd) - &hdd * &delta;
        let sol = m
            .lu()
            .solve(&hdb)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        Ok(hbb + hbd * delta * sol)
    }

    fn break_indices(&self, at: BreakAt) -> (Vec<usize>, Vec<usize>) {
        let nl = self.n_loops();
        let na = self.n_actuators();
        let axes: Vec<usize> = (0..nl).collect();
        let acts: Vec<usize> = (nl..nl + na).collect();
        match at {
            BreakAt::Axes => (axes, acts),
            BreakAt::Actuators => (acts, axes),
        }
    }

    /// The MIMO loop transfer matrix L(jω) at the break set, negative-feedback
    /// convention (closed loop: (I + L)⁻¹), with the other set closed.
    pub fn loop_matrix(&self, w: f64, at: BreakAt) -> Result<DMatrix<C64>, LoopError> {
        let g = self.g(w)?;
        let (b, o) = self.break_indices(at);
        let sel = |r: &[usize], cidx: &[usize]| {
            DMatrix::from_fn(r.len(), cidx.len(), |i, j| g[(r[i], cidx[j])])
        };
        let gbb = sel(&b, &b);
        let gbo = sel(&b, &o);
        let gob = sel(&o, &b);
        let goo = sel(&o, &o);
        let m = DMatrix::<C64>::identity(o.len(), o.len()) - goo;
        let sol = m
            .lu()
            .solve(&gob)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        Ok(-(gbb + gbo * sol))
    }

    /// Loop-at-a-time L_k(jω): loop k of the break set broken, every other loop closed.
    pub fn loop_response(&self, w: f64, at: BreakAt, k: usize) -> Result<C64, LoopError> {
        let l = self.loop_matrix(w, at)?;
        Ok(single_loop(&l, k).ok_or_else(|| LoopError::Singular(self.name.clone(), w))?)
    }

    /// Closed-loop state matrix with loop k of the break set scaled by a complex
    /// factor (1 = nominal), all loops closed. Delays must be in Padé form.
    pub fn closed_loop(&self, at: BreakAt, k: Option<usize>, factor: C64) -> Option<DMatrix<C64>> {
        assert!(
            self.delays_s.is_empty(),
            "closed-loop matrices need the Padé delay model"
        );
        let nb = self.n_loops() + self.n_actuators();
        let (b, _) = self.break_indices(at);
        let mut f = DMatrix::<C64>::identity(nb, nb);
        if let Some(k) = k {
            f[(b[k], b[k])] = factor;
        }
        let a = self.open.a.map(c);
        let bm = self.open.b.map(c);
        let cm = self.open.c.rows(0, nb).map(c);
        let d = self.open.d.rows(0, nb).map(c);
        // u = F z, z = C x + D u → u = F (I − D F)⁻¹ C x.
        let m = DMatrix::<C64>::identity(nb, nb) - &d * &f;
        let sol = m.lu().solve(&cm)?;
        Some(a + bm * f * sol)
    }

    /// Real closed-loop state matrix (all loops closed, nominal gains).
    pub fn closed_loop_real(&self) -> Option<DMatrix<f64>> {
        assert!(
            self.delays_s.is_empty(),
            "closed-loop matrices need the Padé delay model"
        );
        let nb = self.n_loops() + self.n_actuators();
        let m = DMatrix::<f64>::identity(nb, nb) - self.open.d.rows(0, nb);
        let sol = m.lu().solve(&self.open.c.rows(0, nb).into_owned())?;
        let acl = &self.open.a + &self.open.b * sol;
        let d = crate::control::lti::balance_scaling(&acl);
        Some(DMatrix::from_fn(acl.nrows(), acl.ncols(), |i, j| {
            acl[(i, j)] * d[j] / d[i]
        }))
    }
}

/// L_k with the other loops of L (negative-feedback convention) closed:
/// with G = −L, g_k = G_kk + G_ko (I − G_oo)⁻¹ G_ok and L_k = −g_k.
pub fn single_loop(l: &DMatrix<C64>, k: usize) -> Option<C64> {
    let n = l.nrows();
    if n == 1 {
        return Some(l[(0, 0)]);
    }
    let o: Vec<usize> = (0..n).filter(|&i| i != k).collect();
    let g = -l.clone();
    let goo = DMatrix::from_fn(o.len(), o.len(), |i, j| g[(o[i], o[j])]);
    let gko = DMatrix::from_fn(1, o.len(), |_, j| g[(k, o[j])]);
    let gok = DMatrix::from_fn(o.len(), 1, |i, _| g[(o[i], k)]);
    let m = DMatrix::<C64>::identity(o.len(), o.len()) - goo;
    let sol = m.lu().solve(&gok)?;
    let gk = g[(k, k)] + (gko * sol)[(0, 0)];
    Some(-gk)
}

impl LoopSystem {
    /// Magnitude of a vehicle mode's coordinate-rate response to loop k's command at
    /// ω (delays closed exactly, other loops closed): how strongly the loop drives it.
    pub fn mode_coupling(
        &self,
        w: f64,
        at: BreakAt,
        k: usize,
        monitor: usize,
    ) -> Result<f64, LoopError> {
        let h = self
            .kernel
            .eval(w)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        let nb = self.n_loops() + self.n_actuators();
        let nd = self.delays_s.len();
        // Inject at break channel b with every loop closed: u = (I − G_full)⁻¹ e_b, where
        // G_full includes the delay closure; monitors read H_m,· u.
        let n_in = nb + nd;
        let mut f = DMatrix::<C64>::identity(n_in, n_in);
        for (i, tau) in self.delays_s.iter().enumerate() {
            f[(nb + i, nb + i)] = C64::from_polar(1.0, -w * tau);
        }
        let hz = h.view((0, 0), (n_in, n_in)).into_owned();
        let (b, _) = self.break_indices(at);
        let mut e = DMatrix::<C64>::zeros(n_in, 1);
        e[(b[k], 0)] = c(1.0);
        // u = F z + e, z = H u → u = (I − F H)⁻¹ e.
        let m = DMatrix::<C64>::identity(n_in, n_in) - &f * &hz;
        let u = m
            .lu()
            .solve(&e)
            .ok_or_else(|| LoopError::Singular(self.name.clone(), w))?;
        let rows = &self.monitors[monitor].2;
        let mut mag: f64 = 0.0;
        for r in rows {
            let mut acc = c(0.0);
            for j in 0..n_in {
                acc += h[(*r, j)] * u[(j, 0)];
            }
            mag = mag.max(acc.norm());
        }
        Ok(mag)
    }
}
