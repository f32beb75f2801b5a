//! The configuration-dependent generalized mass of `exact` fidelity.
//!
//! The paper freezes the generalized mass at zero deflection ("the change in
//! integrated MOI due to effector motion is small"): the momenta (12), (18), (20),
//! (23) keep r_e, J_e and r_s at their reference values, and the transport terms ω×p
//! of (46), (47) stand in for the rest. At `exact` fidelity the kinetic energy is
//!
//!   T(q, w) = ½ wᵀ M_c w + Σ_b T_b(q_b, w),
//!
//! where each effector and slosh mass b is a rigid body (a point mass for slosh) in
//! its true configuration, and M_c is the paper's reduced mass M_r (eqs. 12–29
//! projected) with each body's reference contribution removed: the base body, the
//! elastic modes and the body–mode couplings (23), (29), (20) stay in the paper's
//! small-displacement form, because the modal data describe the structure about its
//! undeformed state and a mode shape says nothing of how it would change with a
//! gimbal angle (axial-load stiffening and the like belong in the modal data too).
//!
//! Body b in base axes, with C its hinge rotation and s = Σ G_c δ̇_c its relative
//! angular velocity (Ċ Cᵀ = s^× exactly; `gimbal`: a ring of axes or one exponential
//! map, both the paper's ω_G = H δ̇ at zero deflection):
//!
//! - effector: CM at R = r_G + C r_e, velocity u = v + ω × R + s × (C r_e), angular
//!   velocity Ω = ω + s, inertia C J_cm Cᵀ about its CM (eqs. 12, 18 with r_e → C r_e,
//!   J_e → C J_cm Cᵀ + m (C r_e)^×ᵀ(C r_e)^×);
//! - slosh mass: at R = r_s + ρ, velocity u = v + ω × R + ρ̇ (eq. 20 with r_s → r_s + ρ).
//!
//! Each body enters by Kane's equations, exact for any generalized speeds: with
//! u = V w, Ω = W w its partial velocities, the body adds m VᵀV + Wᵀ I W to the mass
//! matrix and m Vᵀ a° + Wᵀ (I α° + Ω × I Ω) to the inertia forces, where a°, α° are its
//! inertial accelerations with ẇ = 0 (the velocity products, and the trajectory
//! frame's acceleration g = C_BT a_B: the uniform field of eq. (35) on the body where
//! it really is). The constant part M_c enters by the Boltzmann–Hamel form (41) of
//! the base quasi-velocities, ṗ_v + ω × p_v, ṗ_ω + ω × p_ω + v × p_v, and Lagrange's
//! equations (43) for the rest. The whole is the Boltzmann–Hamel/Lagrange system of
//! one kinetic energy, so with no external work T + V is conserved exactly, and with
//! no hinge or slosh deflection it is the paper's model.
//!
//! Only the rows and columns of v, ω, δ, ξ depend on the configuration (the first
//! k = 6 + K + 2n of w); the elastic block is constant, so each evaluation solves
//! with the Schur complement S(q) = A(q) − B D⁻¹ Bᵀ of the k × k part (B D⁻¹ Bᵀ
//! precomputed) — one small Cholesky factorization, no allocation.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use super::gimbal::Hinge;
use super::state::{EvalError, Q0};
use crate::linalg::cholesky_solve_in_place;

/// Most generalized speeds one body touches: v, ω and three hinge axes.
const MAX_LOCAL: usize = 9;

/// One effector's rigid-body data (about the integrated CM).
#[derive(Debug, Clone)]
pub(super) struct EffBody {
    pub r_g: Vector3<f64>,
    pub r_e: Vector3<f64>,
    pub mass: f64,
    pub j_cm: Matrix3<f64>,
    /// Its hinge (no free axes when locked).
    pub hinge: Hinge,
    /// Offset of its hinge coordinates in the δ block.
    pub off: usize,
}

/// One slosh mass (about the integrated CM).
#[derive(Debug, Clone)]
pub(super) struct SloshBody {
    pub r_s: Vector3<f64>,
    pub mass: f64,
    pub basis: [Vector3<f64>; 2],
    /// Offset of its two coordinates in w (6 + K + 2j).
    pub at: usize,
}

/// One body's partial velocities and velocity-product accelerations at (q, w).
struct Kin {
    n: usize,
    idx: [usize; MAX_LOCAL],
    /// Columns of V (CM velocity per generalized speed), base axes.
    v: [Vector3<f64>; MAX_LOCAL],
    /// Columns of W (angular velocity per generalized speed).
    w: [Vector3<f64>; MAX_LOCAL],
    mass: f64,
    /// Inertia about the CM in base axes (zero for a point mass).
    inertia: Matrix3<f64>,
    /// CM velocity u and angular velocity Ω.
    u: Vector3<f64>,
    omega: Vector3<f64>,
    /// m a° and I α° + Ω × I Ω.
    f_rest: Vector3<f64>,
    l_rest: Vector3<f64>,
}

impl Kin {
    fn new() -> Kin {
        let z = Vector3::zeros();
        Kin {
            n: 6,
            idx: [0; MAX_LOCAL],
            v: [z; MAX_LOCAL],
            w: [z; MAX_LOCAL],
            mass: 0.0,
            inertia: Matrix3::zeros(),
            u: z,
            omega: z,
            f_rest: z,
            l_rest: z,
        }
    }

    /// The base speeds' columns for a body of `mass` with its CM at r (filled in place:
    /// the evaluation reuses one `Kin` for every body).
    fn reset(&mut self, mass: f64, r: &Vector3<f64>) {
        let z = Vector3::zeros();
        self.n = 6;
        self.mass = mass;
        self.inertia = Matrix3::zeros();
        (self.u, self.omega, self.f_rest, self.l_rest) = (z, z, z, z);
        for c in 0..3 {
            let e = Vector3::ith(c, 1.0);
            self.idx[c] = c;
            self.v[c] = e;
            self.w[c] = z;
            self.idx[3 + c] = 3 + c;
            // −R^× e = e × R.
            self.v[3 + c] = e.cross(r);
            self.w[3 + c] = e;
        }
    }

    fn push(&mut self, at: usize, v: Vector3<f64>, w: Vector3<f64>) {
        self.idx[self.n] = at;
        self.v[self.n] = v;
        self.w[self.n] = w;
        self.n += 1;
    }

    /// m VᵀV + Wᵀ I W into the lower triangle of the column-major k × k matrix `s`
    /// (the local order has increasing global indices: v, ω, own coordinates), all but
    /// the constant v–v block m I, which `ExactMass::new` keeps in the constant part.
    fn add_mass(&self, s: &mut [f64], k: usize) {
        // The v columns: V's first three columns are the unit vectors, W's are zero.
        for j in 0..3 {
            let col = &mut s[j * k..(j + 1) * k];
            for i in 3..self.n {
                col[self.idx[i]] += self.mass * self.v[i][j];
            }
        }
        let rigid = self.inertia != Matrix3::zeros();
        for j in 3..self.n {
            let iw = self.inertia * self.w[j];
            let col = &mut s[self.idx[j] * k..(self.idx[j] + 1) * k];
            for i in j..self.n {
                let mut m = self.mass * self.v[i].dot(&self.v[j]);
                if rigid {
                    m += self.w[i].dot(&iw);
                }
                col[self.idx[i]] += m;
            }
        }
    }

    /// Vᵀ f + Wᵀ l subtracted from `q` (the inertia forces moved to the right side).
    fn sub_rest(&self, q: &mut [f64]) {
        for i in 0..self.n {
            q[self.idx[i]] -= self.v[i].dot(&self.f_rest) + self.w[i].dot(&self.l_rest);
        }
    }

    /// The body's momenta Vᵀ m u + Wᵀ I Ω added into `p` (indices below `rows`).
    fn add_momenta(&self, p: &mut [f64], rows: usize) {
        let (mu, io) = (self.mass * self.u, self.inertia * self.omega);
        for i in 0..self.n {
            if self.idx[i] < rows {
                p[self.idx[i]] += self.v[i].dot(&mu) + self.w[i].dot(&io);
            }
        }
    }

    fn kinetic_energy(&self) -> f64 {
        0.5 * (self.mass * self.u.norm_squared() + self.omega.dot(&(self.inertia * self.omega)))
    }
}

/// The exact-fidelity mass and inertia terms of one nonlinear plant.
#[derive(Debug, Clone)]
pub(super) struct ExactMass {
    /// Configuration-dependent size k = 6 + K + 2n and modes p.
    k: usize,
    p: usize,
    /// Constant part M_c (n_v × n_v).
    mc: DMatrix<f64>,
    /// A_c − B D⁻¹ Bᵀ (k × k, column-major).
    s_c: Vec<f64>,
    /// D⁻¹ (p × p; its diagonal alone when D is diagonal, as modal masses are) and
    /// E = D⁻¹ Bᵀ (p × k), with B = M_c[a, b]: B D⁻¹ = Eᵀ.
    dinv: DMatrix<f64>,
    dinv_diag: Option<Vec<f64>>,
    e: DMatrix<f64>,
    /// The columns of E that are not zero (v and ω couple to no mode about mean axes).
    e_cols: Vec<usize>,
    /// Rows below which M_c's first six columns (the base body's) have all nonzeros.
    base_rows: usize,
    effs: Vec<EffBody>,
    slosh: Vec<SloshBody>,
    // Work buffer.
    s: Vec<f64>,
}

impl ExactMass {
    /// From the paper's reduced mass `mr` (at zero deflection) and the bodies; None
    /// when the constant part's elastic block is singular.
    pub fn new(
        mr: &DMatrix<f64>,
        effs: Vec<EffBody>,
        slosh: Vec<SloshBody>,
        p: usize,
    ) -> Option<ExactMass> {
        let nv = mr.nrows();
        let k = nv - p;
        let mut ex = ExactMass {
            k,
            p,
            mc: mr.clone(),
            s_c: Vec::new(),
            dinv: DMatrix::zeros(p, p),
            dinv_diag: None,
            e_cols: Vec::new(),
            base_rows: nv,
            e: DMatrix::zeros(p, k),
            effs,
            slosh,
            s: vec![0.0; k * k],
        };
        // M_c = M_r − Σ_b (body b at zero deflection, with ω_G = H δ̇).
        // The plant state is [r (3), quaternion (4), q after θ (n_v − 6), w (n_v)].
        let xw = nv + 1;
        let zero = vec![0.0; xw + nv];
        let mut refm = vec![0.0; k * k];
        let g = Vector3::zeros();
        for i in 0..ex.effs.len() {
            ex.effector(i, &zero, xw, &g, true).add_mass(&mut refm, k);
        }
        for j in 0..ex.slosh.len() {
            ex.slosh_kin(j, &zero, xw, &g).add_mass(&mut refm, k);
        }
        // `add_mass` fills the lower triangle, all but the v–v block.
        let bodies_mass: f64 = ex.effs.iter().map(|b| b.mass).sum::<f64>()
            + ex.slosh.iter().map(|b| b.mass).sum::<f64>();
        for c in 0..3 {
            refm[c * k + c] += bodies_mass;
        }
        for c in 0..k {
            for r in 0..c {
                refm[c * k + r] = refm[r * k + c];
            }
        }
        for c in 0..k {
            for r in 0..k {
                ex.mc[(r, c)] -= refm[c * k + r];
            }
        }
        let a = ex.mc.view((0, 0), (k, k)).into_owned();
        let b = ex.mc.view((0, k), (k, p)).into_owned();
        if p > 0 {
            let d = ex.mc.view((k, k), (p, p)).into_owned();
            let diagonal = (0..p).all(|c| (0..p).all(|r| r == c || d[(r, c)] == 0.0));
            ex.dinv = d.clone().cholesky()?.inverse();
            if diagonal {
                ex.dinv_diag = Some((0..p).map(|r| 1.0 / d[(r, r)]).collect());
            }
        }
        ex.e = &ex.dinv * b.transpose();
        ex.e_cols = (0..k)
            .filter(|&c| ex.e.column(c).iter().any(|x| *x != 0.0))
            .collect();
        ex.base_rows = (0..nv)
            .rev()
            .find(|&r| (0..6).any(|c| ex.mc[(r, c)] != 0.0))
            .map_or(0, |r| r + 1);
        let mut s_c = a - &b * &ex.e;
        // The bodies' v–v block m I does not depend on the configuration.
        for c in 0..3 {
            s_c[(c, c)] += bodies_mass;
        }
        ex.s_c = s_c.as_slice().to_vec();
        Some(ex)
    }

    /// Effector i at state x (velocities from `xw`); `reference` evaluates it at zero
    /// deflection whatever x holds in the hinge angles.
    fn effector(&self, i: usize, x: &[f64], xw: usize, g: &Vector3<f64>, reference: bool) -> Kin {
        let mut k = Kin::new();
        self.effector_into(i, x, xw, g, reference, None, &mut k);
        k
    }

    /// `rot`: the hinge rotation C(θ) when the caller has it (the plant's evaluation
    /// turns the thrust with the same rotation).
    #[allow(clippy::too_many_arguments)]
    fn effector_into(
        &self,
        i: usize,
        x: &[f64],
        xw: usize,
        g: &Vector3<f64>,
        reference: bool,
        rot: Option<&Rotation3<f64>>,
        k: &mut Kin,
    ) {
        let b = &self.effs[i];
        let (v, w) = (v3(&x[xw..]), v3(&x[xw + 3..]));
        let nf = b.hinge.free;
        let angles = (!reference).then(|| &x[Q0 + b.off..Q0 + b.off + nf]);
        let rates = &x[xw + 6 + b.off..xw + 6 + b.off + nf];
        let rot = rot.copied().unwrap_or_else(|| b.hinge.rotation(angles));
        let m = b.hinge.motion(angles, rates);
        let d = rot * b.r_e;
        let r = b.r_g + d;
        k.reset(b.mass, &r);
        k.inertia = rot.matrix() * b.j_cm * rot.matrix().transpose();
        for (c, gc) in m.g.iter().enumerate().take(nf) {
            // −d^× G_c = G_c × d.
            k.push(6 + b.off + c, gc.cross(&d), *gc);
        }
        let (s, sd) = (m.s, m.s_dot);
        k.u = v + w.cross(&r) + s.cross(&d);
        k.omega = w + s;
        let a_rest =
            w.cross(&s.cross(&d)) + sd.cross(&d) + s.cross(&s.cross(&d)) + w.cross(&k.u) + g;
        k.f_rest = b.mass * a_rest;
        k.l_rest = k.inertia * (sd + w.cross(&s)) + k.omega.cross(&(k.inertia * k.omega));
    }

    fn slosh_kin(&self, j: usize, x: &[f64], xw: usize, g: &Vector3<f64>) -> Kin {
        let mut k = Kin::new();
        self.slosh_into(j, x, xw, g, &mut k);
        k
    }

    fn slosh_into(&self, j: usize, x: &[f64], xw: usize, g: &Vector3<f64>, k: &mut Kin) {
        let s = &self.slosh[j];
        let (v, w) = (v3(&x[xw..]), v3(&x[xw + 3..]));
        let xi = Q0 - 6 + s.at;
        let rho = s.basis[0] * x[xi] + s.basis[1] * x[xi + 1];
        let rd = s.basis[0] * x[xw + s.at] + s.basis[1] * x[xw + s.at + 1];
        let r = s.r_s + rho;
        k.reset(s.mass, &r);
        let z = Vector3::zeros();
        k.push(s.at, s.basis[0], z);
        k.push(s.at + 1, s.basis[1], z);
        k.u = v + w.cross(&r) + rd;
        k.f_rest = s.mass * (w.cross(&rd) + w.cross(&k.u) + g);
    }

    fn bodies<'a>(
        &'a self,
        x: &'a [f64],
        xw: usize,
        g: &'a Vector3<f64>,
    ) -> impl Iterator<Item = Kin> + 'a {
        (0..self.effs.len())
            .map(move |i| self.effector(i, x, xw, g, false))
            .chain((0..self.slosh.len()).map(move |j| self.slosh_kin(j, x, xw, g)))
    }

    /// ẇ from the generalized forces `q` (reduced, hinge torques included; consumed)
    /// at state x, with g = C_BT a_B the frame's acceleration in base axes and `rots`
    /// each effector's hinge rotation at x.
    pub fn accel(
        &mut self,
        x: &[f64],
        xw: usize,
        g: &Vector3<f64>,
        rots: &[Rotation3<f64>],
        q: &mut [f64],
        wd: &mut [f64],
    ) -> Result<(), EvalError> {
        let (k, p) = (self.k, self.p);
        let nv = k + p;
        let wv = &x[xw..xw + nv];
        // The constant part: Boltzmann–Hamel terms of its base momenta, and its field.
        // M_c is symmetric: its rows v, ω are its first six columns (contiguous).
        let m = self.mc.as_slice();
        let nb = self.base_rows;
        let mut top = [0.0; 6];
        for (i, t) in top.iter_mut().enumerate() {
            *t = crate::linalg::dot4(&m[i * nv..i * nv + nb], &wv[..nb]);
        }
        let (pv, pw) = (v3(&top), v3(&top[3..]));
        let (v, w) = (v3(wv), v3(&wv[3..]));
        let bv = w.cross(&pv);
        let bw = w.cross(&pw) + v.cross(&pv);
        for c in 0..3 {
            q[c] -= bv[c];
            q[3 + c] -= bw[c];
        }
        let (c0, c1, c2) = (&m[..nv], &m[nv..2 * nv], &m[2 * nv..3 * nv]);
        for (r, qr) in q.iter_mut().enumerate().take(nb) {
            *qr -= c0[r] * g[0] + c1[r] * g[1] + c2[r] * g[2];
        }
        // The bodies.
        self.s.copy_from_slice(&self.s_c);
        let mut s = std::mem::take(&mut self.s);
        let mut kin = Kin::new();
        for i in 0..self.effs.len() {
            self.effector_into(i, x, xw, g, false, rots.get(i), &mut kin);
            kin.add_mass(&mut s, k);
            kin.sub_rest(q);
        }
        for j in 0..self.slosh.len() {
            self.slosh_into(j, x, xw, g, &mut kin);
            kin.add_mass(&mut s, k);
            kin.sub_rest(q);
        }
        // Schur complement on the elastic block: S x_a = q_a − Eᵀ q_b, then
        // x_b = D⁻¹ q_b − E x_a (column-major E: contiguous dots and axpys).
        let (qa, qb) = q.split_at_mut(k);
        let e = self.e.as_slice();
        if p > 0 {
            for &c in &self.e_cols {
                qa[c] -= crate::linalg::dot4(&e[c * p..(c + 1) * p], qb);
            }
        }
        let ok = cholesky_solve_in_place(&mut s, k, qa);
        self.s = s;
        if !ok {
            return Err(EvalError::MassNotPositiveDefinite);
        }
        wd[..k].copy_from_slice(qa);
        let xb = &mut wd[k..k + p];
        match &self.dinv_diag {
            Some(d) => {
                for ((x, q), d) in xb.iter_mut().zip(qb.iter()).zip(d) {
                    *x = q * d;
                }
            }
            None => {
                xb.iter_mut().for_each(|x| *x = 0.0);
                for (c, qc) in qb.iter().enumerate() {
                    let col = &self.dinv.as_slice()[c * p..(c + 1) * p];
                    for (x, dv) in xb.iter_mut().zip(col) {
                        *x += dv * qc;
                    }
                }
            }
        }
        for &c in &self.e_cols {
            let xc = qa[c];
            for (x, ev) in xb.iter_mut().zip(&e[c * p..(c + 1) * p]) {
                *x -= ev * xc;
            }
        }
        Ok(())
    }

    /// Kinetic energy ½ wᵀ M(q) w.
    pub fn kinetic_energy(&self, x: &[f64], xw: usize) -> f64 {
        let nv = self.k + self.p;
        let wv = DVector::from_column_slice(&x[xw..xw + nv]);
        let g = Vector3::zeros();
        0.5 * wv.dot(&(&self.mc * &wv))
            + self
                .bodies(x, xw, &g)
                .map(|b| b.kinetic_energy())
                .sum::<f64>()
    }

    /// The base momenta (p_v, p_ω) = rows v, ω of M(q) w.
    pub fn base_momenta(&self, x: &[f64], xw: usize) -> (Vector3<f64>, Vector3<f64>) {
        let nv = self.k + self.p;
        let wv = DVector::from_column_slice(&x[xw..xw + nv]);
        let top = self.mc.rows(0, 6) * &wv;
        let mut p = [0.0; 6];
        p.copy_from_slice(top.as_slice());
        let g = Vector3::zeros();
        for b in self.bodies(x, xw, &g) {
            b.add_momenta(&mut p, 6);
        }
        (v3(&p), v3(&p[3..]))
    }
}

fn v3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}
