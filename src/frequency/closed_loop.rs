//! The closed loop as a real state-space matrix: all loops closed through the mixer,
//! exact (for the analysis of the Padé-free system) or with the delays as Padé blocks
//! for the closed-loop eigenvalues, formed from the same open system as the frequency
//! responses.

use nalgebra::DMatrix;

use super::loops::{c, delay_groups, BreakAt, DelayModel, LoopSystem, C64};
use crate::linalg::lti::Lti;

impl LoopSystem {
    /// Closed-loop state matrix with loop k of the break set scaled by a complex
    /// factor (all loops closed). Delays must be in Padé form.
    pub fn closed_loop(&self, at: BreakAt, k: Option<usize>, factor: C64) -> Option<DMatrix<C64>> {
        assert!(
            self.delay_model != DelayModel::Exact
                || (self
                    .loop_delays_s
                    .iter()
                    .chain(&self.actuator_delays_s)
                    .all(|d| *d == 0.0)),
            "closed-loop matrices need the Padé delay model"
        );
        let (nl, na) = (self.n_loops(), self.n_actuators());
        let mut fc = DMatrix::<C64>::identity(nl, nl);
        let mut fa = DMatrix::<C64>::identity(na, na);
        if let Some(k) = k {
            match at {
                BreakAt::Axes => fc[(k, k)] = factor,
                BreakAt::Actuators => fa[(k, k)] = factor,
            }
        }
        // a_in = P c_pre with P = F_a M F_c; c_pre = C x + D a_in.
        let p = fa * self.mixing.map(c) * fc;
        let cm = self.open.c.rows(0, nl).map(c);
        let d = self.open.d.rows(0, nl).map(c);
        let lhs = DMatrix::<C64>::identity(na, na) - &p * &d;
        let sol = lhs.lu().solve(&(&p * cm))?;
        Some(self.open.a.map(c) + self.open.b.map(c) * sol)
    }

    /// Real closed-loop state matrix (all loops closed, nominal gains), balanced:
    /// [`LoopSystem::closed_loop`] with unit factors, in real arithmetic.
    pub fn closed_loop_real(&self) -> Option<DMatrix<f64>> {
        let nl = self.n_loops();
        let na = self.n_actuators();
        let p = &self.mixing;
        let lhs = DMatrix::<f64>::identity(na, na) - p * self.open.d.rows(0, nl);
        let sol = lhs.lu().solve(&(p * self.open.c.rows(0, nl)))?;
        let acl = &self.open.a + &self.open.b * sol;
        let d = crate::linalg::lti::balance_scaling(&acl);
        Some(DMatrix::from_fn(acl.nrows(), acl.ncols(), |i, j| {
            acl[(i, j)] * d[j] / d[i]
        }))
    }

    /// Closed loop with every delay of this system in its Padé form of `order`: a
    /// balanced real state matrix and the eigenvalues it leaves out — together the
    /// closed-loop eigenvalues of a [`DelayModel::Pade`] build, formed from this
    /// (exact-delay) system without assembling the vehicle a second time.
    ///
    /// The delays sit in series with the mixing, u = P_a M P_c y (P_c one block per
    /// loop, P_a one per actuator), closed around the open system (A, B, C, D) from
    /// actuator commands to loop commands: with K = (A_k, B_k, C_k, D_k) the series
    /// and E = (I − D_k D)⁻¹,
    /// A_cl = [A + B E D_k C, B E C_k; B_k (C + D E D_k C), A_k + B_k D E C_k].
    /// A group of c actuators sharing one delay τ, more than the l loops, is realized
    /// before its mixing share instead, p(s) M_g = M_g p(s) I_l: l Padé blocks instead
    /// of c. The per-actuator realization's closed loop has exactly the extra
    /// eigenvalues of the c − l blocks' worth of Padé poles (the part of the actuator
    /// delays the mixing cannot reach is autonomous), so they are returned as the
    /// second element and the eigenvalue problem shrinks by (c − l)·order. The
    /// actuator lags the mixing cannot reach are made autonomous 1×1 blocks
    /// (`LoopSystem::separate_autonomous_lags`).
    pub fn closed_loop_pade_real(&self, order: usize) -> Option<(DMatrix<f64>, Vec<C64>)> {
        let (nl, na) = (self.n_loops(), self.n_actuators());
        let m = &self.mixing;
        let pade_of = |t: f64| Lti::pade(t, order);
        // Loop delays: one block per loop (input y, output z).
        let pc: Vec<Lti> = self.loop_delays_s.iter().map(|&t| pade_of(t)).collect();
        // Actuator stage z → u: (A_s, B_s, C_s, D_s), block-diagonal A_s, from blocks
        // (Padé block, its input's weights over z, its output's weights over u).
        let mut stage_blocks: Vec<(Lti, Vec<f64>, Vec<f64>)> = Vec::new();
        let mut ds = DMatrix::<f64>::zeros(na, nl);
        let mut left_out = Vec::new();
        // Actuator groups whose commands are u_g = M_g w_g (one n_l-vector signal w_g
        // per group): no delay states after the mixing.
        let mut through_mixing: Vec<Vec<usize>> = Vec::new();
        for (tau, group) in delay_groups(&self.actuator_delays_s) {
            let p = pade_of(tau);
            let d = p.d[(0, 0)];
            if p.n_states() == 0 || group.len() > nl {
                through_mixing.push(group.clone());
            }
            if p.n_states() == 0 || group.len() <= nl {
                // After the mixing, one block per actuator.
                for &k in &group {
                    for j in 0..nl {
                        ds[(k, j)] += d * m[(k, j)];
                    }
                    if p.n_states() > 0 {
                        let bw: Vec<f64> = (0..nl).map(|j| m[(k, j)]).collect();
                        let cw: Vec<f64> =
                            (0..na).map(|r| if r == k { 1.0 } else { 0.0 }).collect();
                        stage_blocks.push((p.clone(), bw, cw));
                    }
                }
            } else {
                // Before the group's mixing share, one block per loop.
                for j in 0..nl {
                    let cw: Vec<f64> = (0..na)
                        .map(|r| if group.contains(&r) { m[(r, j)] } else { 0.0 })
                        .collect();
                    for r in 0..na {
                        ds[(r, j)] += d * cw[r];
                    }
                    let bw: Vec<f64> = (0..nl).map(|q| if q == j { 1.0 } else { 0.0 }).collect();
                    stage_blocks.push((p.clone(), bw, cw));
                }
                let poles = crate::linalg::eigenvalues(&p.a)?;
                for _ in 0..group.len() - nl {
                    left_out.extend_from_slice(&poles);
                }
            }
        }
        let nc: usize = pc.iter().map(|b| b.n_states()).sum();
        let nsd: usize = stage_blocks.iter().map(|b| b.0.n_states()).sum();
        // P_c realization.
        let (mut ac, mut bc, mut cc, mut dc) = (
            DMatrix::zeros(nc, nc),
            DMatrix::zeros(nc, nl),
            DMatrix::zeros(nl, nc),
            DMatrix::zeros(nl, nl),
        );
        let mut o = 0;
        for (j, b) in pc.iter().enumerate() {
            let n = b.n_states();
            ac.view_mut((o, o), (n, n)).copy_from(&b.a);
            bc.view_mut((o, j), (n, 1)).copy_from(&b.b);
            cc.view_mut((j, o), (1, n)).copy_from(&b.c);
            dc[(j, j)] = b.d[(0, 0)];
            o += n;
        }
        // Actuator stage realization.
        let (mut as_, mut bs, mut cs) = (
            DMatrix::zeros(nsd, nsd),
            DMatrix::zeros(nsd, nl),
            DMatrix::zeros(na, nsd),
        );
        let mut o = 0;
        for (b, bw, cw) in &stage_blocks {
            let n = b.n_states();
            as_.view_mut((o, o), (n, n)).copy_from(&b.a);
            for r in 0..n {
                for j in 0..nl {
                    bs[(o + r, j)] = b.b[(r, 0)] * bw[j];
                }
            }
            for q in 0..na {
                for r in 0..n {
                    cs[(q, o + r)] = cw[q] * b.c[(0, r)];
                }
            }
            o += n;
        }
        // K = stage ∘ P_c.
        let nk = nc + nsd;
        let mut ak = DMatrix::zeros(nk, nk);
        ak.view_mut((0, 0), (nc, nc)).copy_from(&ac);
        ak.view_mut((nc, nc), (nsd, nsd)).copy_from(&as_);
        ak.view_mut((nc, 0), (nsd, nc)).copy_from(&(&bs * &cc));
        let mut bk = DMatrix::zeros(nk, nl);
        bk.view_mut((0, 0), (nc, nl)).copy_from(&bc);
        bk.view_mut((nc, 0), (nsd, nl)).copy_from(&(&bs * &dc));
        let mut ck = DMatrix::zeros(na, nk);
        ck.view_mut((0, 0), (na, nc)).copy_from(&(&ds * &cc));
        ck.view_mut((0, nc), (na, nsd)).copy_from(&cs);
        let dk = &ds * &dc;
        let (a, b) = (&self.open.a, &self.open.b);
        let (c, d) = (self.open.c.rows(0, nl), self.open.d.rows(0, nl));
        let e = (DMatrix::<f64>::identity(na, na) - &dk * d).try_inverse()?;
        let ed = &e * &dk; // u = E C_k x_k + E D_k C x
        let ec = &e * &ck;
        let n = a.nrows();
        let mut acl = DMatrix::zeros(n + nk, n + nk);
        // In place: the n × n products are the large temporaries here.
        let mut top_left = acl.view_mut((0, 0), (n, n));
        top_left.copy_from(a);
        top_left.gemm(1.0, &(b * &ed), &c, 1.0);
        acl.view_mut((0, n), (n, nk)).copy_from(&(b * &ec));
        acl.view_mut((n, 0), (nk, n))
            .copy_from(&(&bk * (c + d * &ed * c)));
        acl.view_mut((n, n), (nk, nk))
            .copy_from(&(&ak + &bk * d * &ec));
        self.separate_autonomous_lags(&mut acl, &through_mixing);
        let s = crate::linalg::lti::balance_scaling(&acl);
        for j in 0..acl.ncols() {
            for i in 0..acl.nrows() {
                acl[(i, j)] = acl[(i, j)] * s[j] / s[i];
            }
        }
        Some((acl, left_out))
    }

    /// Actuator-lag coordinates of the closed loop the loops cannot reach, made
    /// autonomous in place.
    ///
    /// An open-system state whose row of A is only its diagonal λ and whose row of B
    /// has one entry β (actuator k's first-order lag, ẋ = λx + βu_k) is driven by
    /// u_k alone. For s > n_l such lags with one λ in a group whose commands are
    /// u_g = M_g w_g, the lag states obey ẋ_S = λ x_S + W w_g with W = diag(β) M_S
    /// (s × n_l), so in x_S = Q y (W = Q R, Q orthogonal) the last s − n_l coordinates
    /// are autonomous, ẏ = λ y: their rows of the transformed matrix are λ on the
    /// diagonal and zero elsewhere (set exactly, after a check that they are so to
    /// round-off), so each is a 1×1 block of the block triangular form the eigenvalue
    /// routine splits off ([`crate::linalg::strong_components`]) and the dense problem
    /// shrinks by s − n_l. A group that fails the check (it cannot for the systems
    /// this module builds) is left as it was.
    pub(crate) fn separate_autonomous_lags(&self, acl: &mut DMatrix<f64>, groups: &[Vec<usize>]) {
        let (a, b) = (&self.open.a, &self.open.b);
        let nl = self.n_loops();
        let (n, nt) = (a.nrows(), acl.nrows());
        for group in groups {
            // (λ, [(state, actuator)]) for the lags of this group, by exact λ.
            let mut lags: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
            for i in 0..n {
                if (0..n).any(|j| j != i && a[(i, j)] != 0.0) {
                    continue;
                }
                let mut driven = (0..b.ncols()).filter(|&k| b[(i, k)] != 0.0);
                let (Some(k), None) = (driven.next(), driven.next()) else {
                    continue;
                };
                if !group.contains(&k) {
                    continue;
                }
                let lam = a[(i, i)];
                match lags.iter_mut().find(|(l, _)| *l == lam) {
                    Some((_, v)) => v.push((i, k)),
                    None => lags.push((lam, vec![(i, k)])),
                }
            }
            for (lam, st) in lags.into_iter().filter(|(_, st)| st.len() > nl) {
                let s = st.len();
                let w = DMatrix::from_fn(s, nl, |r, j| {
                    b[(st[r].0, st[r].1)] * self.mixing[(st[r].1, j)]
                });
                let mut qt = DMatrix::<f64>::identity(s, s);
                w.qr().q_tr_mul(&mut qt);
                let idx: Vec<usize> = st.iter().map(|p| p.0).collect();
                let rows = &qt * acl.select_rows(&idx);
                // Rows n_l.. must be λ qᵀ on the lag columns and zero elsewhere.
                let scale = rows.amax().max(lam.abs());
                let tol = 64.0 * f64::EPSILON * s as f64 * scale;
                let mut on_lag = vec![None; nt];
                for (r, &i) in idx.iter().enumerate() {
                    on_lag[i] = Some(r);
                }
                let autonomous = (nl..s).all(|r| {
                    (0..nt).all(|c| {
                        let want = on_lag[c].map_or(0.0, |q| lam * qt[(r, q)]);
                        (rows[(r, c)] - want).abs() <= tol
                    })
                });
                if !autonomous {
                    continue;
                }
                for (r, &i) in idx.iter().enumerate() {
                    acl.row_mut(i).copy_from(&rows.row(r));
                }
                let cols = acl.select_columns(&idx) * qt.transpose();
                for (r, &i) in idx.iter().enumerate() {
                    acl.column_mut(i).copy_from(&cols.column(r));
                }
                for &i in &idx[nl..] {
                    acl.row_mut(i).fill(0.0);
                    acl[(i, i)] = lam;
                }
            }
        }
    }
}
