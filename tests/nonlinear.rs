//! The nonlinear model against independent references: its finite-difference
//! Jacobian against the analytic linear model, conservation laws, the analytic
//! torque-free nutation rate, and the rigid pitch acceleration R l δ / J.

use flexmc::dynamics::linear::{assemble, thrust_accel, LinearOptions};
use flexmc::dynamics::nonlinear::{NonlinearOptions, NonlinearPlant};
use flexmc::model::vehicle::{load, Vehicle};
use flexmc::sim::integrate::{dopri5, Rhs, Tolerance};
use nalgebra::{DMatrix, Vector3};

mod common;

fn every_element() -> Vehicle {
    load("tests/vehicles/every-element.toml").expect("test vehicle loads")
}

/// Plant with zero hinge torque and no gust, as an ODE.
struct Free<'a> {
    p: &'a mut NonlinearPlant,
    tau: Vec<f64>,
}

impl Rhs for Free<'_> {
    fn dim(&self) -> usize {
        self.p.dim()
    }
    fn eval(
        &mut self,
        _t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        Ok(self.p.eval(x, &self.tau, &Vector3::zeros(), dx)?)
    }
}

/// f(x_lin, τ) → (ẋ_lin, y) through the nonlinear plant.
fn f_lin(p: &mut NonlinearPlant, xl: &[f64], tau: &[f64], ny: usize) -> (Vec<f64>, Vec<f64>) {
    let x = p.from_linear(xl);
    let mut dx = vec![0.0; p.dim()];
    p.eval(&x, tau, &Vector3::zeros(), &mut dx).expect("eval");
    let r = p.rate_to_linear(&x, &dx);
    let mut y = vec![0.0; ny];
    p.sensors(&x, true, &mut y);
    (r, y)
}

/// Fourth-order central difference of column j.
fn fd_column<F: FnMut(f64) -> (Vec<f64>, Vec<f64>)>(mut f: F, h: f64) -> (Vec<f64>, Vec<f64>) {
    let (a1, b1) = f(h);
    let (a2, b2) = f(-h);
    let (a3, b3) = f(2.0 * h);
    let (a4, b4) = f(-2.0 * h);
    let d = |p: &[f64], m: &[f64], p2: &[f64], m2: &[f64]| -> Vec<f64> {
        (0..p.len())
            .map(|i| (8.0 * (p[i] - m[i]) - (p2[i] - m2[i])) / (12.0 * h))
            .collect()
    };
    (d(&a1, &a2, &a3, &a4), d(&b1, &b2, &b3, &b4))
}

fn compare(name: &str, fd: &DMatrix<f64>, an: &DMatrix<f64>, worst: &mut (f64, String)) {
    for i in 0..an.nrows() {
        for j in 0..an.ncols() {
            let (a, b) = (fd[(i, j)], an[(i, j)]);
            let excess = (a - b).abs() / (1e-9 + 1e-6 * b.abs());
            if excess > worst.0 {
                *worst = (
                    excess,
                    format!("{name}[{i},{j}]: fd {a:e} vs analytic {b:e}"),
                );
            }
        }
    }
}

/// The analytic linear model is the nonlinear model's Jacobian at both fidelities
/// (the exact accelerating-frame terms are linearized in `linear.rs`).
#[test]
fn finite_difference_jacobian_equals_the_analytic_linear_model() {
    use flexmc::schema::vehicle::Fidelity;
    for fidelity in [Fidelity::Exact, Fidelity::Paper] {
        println!("fidelity {fidelity:?}:");
        let v = every_element().with_fidelity(fidelity);
        jacobian_check(&v);
        // Not vacuous: the model has accelerometer (feed-through) terms too.
        assert!(
            assemble(&v.condition(0).unwrap(), LinearOptions::default())
                .unwrap()
                .d
                .abs()
                .max()
                > 0.0
        );
    }
}

/// A lateral thrust acceleration: two nozzles hinged at the CM station, their thrust
/// canted 5° about z while their hinge axes stay y and z, each CM 5 cm off the nozzle
/// axis in z. The static field moment m r_e × a_B then has a part along the nozzle's
/// own axis (held by the bearing, not the servos), which the exact gimbal kinematics
/// pass to the hinges at first order through J_l(θ)ᵀ — the −½ m (r_e × a_B)^× θ term of
/// the linear model for the exponential map, and a_cᵀ M^× a_j δ_j on the inner axis
/// c of each outer axis j for a ring gimbal (the one place the two kinematics differ
/// at first order). The base CM is placed so the zero state is an equilibrium.
#[test]
fn finite_difference_jacobian_with_a_lateral_thrust_acceleration() {
    use flexmc::schema::vehicle::Gimbal;
    let mut a_mats = Vec::new();
    for gimbal in [Gimbal::Ring, Gimbal::Exp] {
        println!("gimbal {gimbal:?}:");
        let v = lateral_thrust_vehicle(gimbal);
        jacobian_check(&v);
        let lin = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
        a_mats.push(lin.standard().unwrap().a);
    }
    // Not vacuous: the hinge rows differ between the kinematics here.
    let diff = (&a_mats[0] - &a_mats[1]).abs().max();
    println!("largest A difference ring vs exp: {diff:.3e}");
    assert!(diff > 1e-2);
}

/// The linear model is the same for `ring` and `exp` on every shipped vehicle and the
/// every-element test vehicle (no static moment along a nozzle's own axis there):
/// identical matrices, the gimbal kinematics entering the nonlinear model only.
#[test]
fn ring_and_exp_gimbals_give_the_same_linear_model_on_every_shipped_vehicle() {
    use flexmc::schema::vehicle::Fidelity;
    let mut files: Vec<String> = std::fs::read_dir("dispersions/vehicles")
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension().is_some_and(|x| x == "toml")).then(|| p.display().to_string())
        })
        .collect();
    files.sort();
    files.push("tests/vehicles/every-element.toml".into());
    for f in files {
        let v = load(&f).unwrap().with_fidelity(Fidelity::Exact);
        let mut def = v.definition().clone();
        for e in &mut def.effectors {
            e.gimbal = Some(flexmc::schema::vehicle::Gimbal::Exp);
        }
        let two_axis = v.effectors.iter().filter(|e| e.axes.ncols() > 1).count();
        let w = Vehicle::new(def, f.clone())
            .unwrap()
            .with_fidelity(Fidelity::Exact);
        assert!(v
            .effectors
            .iter()
            .all(|e| e.gimbal == flexmc::schema::vehicle::Gimbal::Ring));
        assert!(w
            .effectors
            .iter()
            .all(|e| e.gimbal == flexmc::schema::vehicle::Gimbal::Exp));
        for i in 0..v.n_conditions() {
            let a = assemble(&v.condition(i).unwrap(), LinearOptions::default()).unwrap();
            let b = assemble(&w.condition(i).unwrap(), LinearOptions::default()).unwrap();
            let (sa, sb) = (a.standard().unwrap(), b.standard().unwrap());
            assert!(
                sa.a == sb.a && sa.b == sb.b && a.c == b.c && a.d == b.d,
                "{f}"
            );
        }
        println!("{f}: {two_axis} multi-axis effectors, linear model identical");
    }
}

fn lateral_thrust_vehicle(gimbal: flexmc::schema::vehicle::Gimbal) -> Vehicle {
    let (m_b, m_n, l_e, eps) = (30_000.0, 600.0, 0.8, 0.05);
    let mut def = common::rigid(m_b, 4.0e5, 0.0, m_n, l_e, 300.0, 1.0e6);
    def.base.cm_m = [2.0 * m_n * l_e / m_b, 0.0, -2.0 * m_n * eps / m_b];
    let c = 5f64.to_radians();
    let template = def.effectors[0].clone();
    def.effectors = [2.0, -2.0]
        .iter()
        .enumerate()
        .map(|(k, &y)| {
            let mut e = template.clone();
            e.name = format!("n{k}");
            e.hinge_m = Some([0.0, y, 0.0]);
            e.cm_offset_m = [-l_e, 0.0, eps];
            e.thrust_dir = Some([c.cos(), c.sin(), 0.0]);
            e.gimbal = Some(gimbal);
            e
        })
        .collect();
    let v = common::build(def);
    let a_b = thrust_accel(&v.condition(0).unwrap());
    let e = &v.effectors[0];
    let along_axis = e.r_e.cross(&a_b).dot(&Vector3::x()) * e.mass;
    println!("field moment along the nozzle axis {along_axis:.3e} N m (a_B = {a_b:?})");
    assert!(along_axis.abs() > 1.0 && e.r_g.norm() > 1.0);
    v
}

fn jacobian_check(v: &Vehicle) {
    let v = v.clone();
    let lin = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let ss = lin.standard().unwrap();
    let mut p =
        NonlinearPlant::new(&v.condition(0).unwrap(), &NonlinearOptions::default()).unwrap();
    let n = lin.n_states();
    let nu = lin.inputs.len();
    let ny = lin.outputs.len();
    assert_eq!(p.dim(), n + 4);
    let x0 = vec![0.0; n];
    // Trim: the servos hold each nozzle's weight in the acceleration field,
    // τ0 = Hᵀ (m r_e × a_B) (the linear model leaves such constants out).
    let a_b = thrust_accel(&v.condition(0).unwrap());
    let mut u0 = Vec::new();
    for e in &v.effectors {
        let hold = e.mass * e.r_e.cross(&a_b);
        for c in 0..e.axes.ncols() {
            u0.push(e.axes.column(c).dot(&hold));
        }
    }
    let (r0, _) = f_lin(&mut p, &x0, &u0, ny);
    let r0_max = r0.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(
        r0_max < 1e-9,
        "the zero state is not an equilibrium: max |ẋ| = {r0_max:e}"
    );
    let mut ja = DMatrix::zeros(n, n);
    let mut jc = DMatrix::zeros(ny, n);
    for j in 0..n {
        let (a, c) = fd_column(
            |h| {
                let mut x = x0.clone();
                x[j] += h;
                f_lin(&mut p, &x, &u0, ny)
            },
            1e-4,
        );
        ja.set_column(j, &nalgebra::DVector::from_vec(a));
        jc.set_column(j, &nalgebra::DVector::from_vec(c));
    }
    let mut jb = DMatrix::zeros(n, nu);
    let mut jd = DMatrix::zeros(ny, nu);
    for j in 0..nu {
        let (b, d) = fd_column(
            |h| {
                let mut u = u0.clone();
                u[j] += h * 1e4;
                f_lin(&mut p, &x0, &u, ny)
            },
            1e-4,
        );
        // The step was h·1e4 N m: rescale to per N m.
        jb.set_column(j, &(nalgebra::DVector::from_vec(b) / 1e4));
        jd.set_column(j, &(nalgebra::DVector::from_vec(d) / 1e4));
    }
    let mut worst = (0.0, String::new());
    for (name, fd, an) in [
        ("A", &ja, &ss.a),
        ("B", &jb, &ss.b),
        ("C", &jc, &lin.c),
        ("D", &jd, &lin.d),
    ] {
        let mut w = (0.0, String::new());
        compare(name, fd, an, &mut w);
        println!("{name}: worst entry {:.3} of the tolerance ({})", w.0, w.1);
        if w.0 > worst.0 {
            worst = w;
        }
    }
    assert!(worst.0 <= 1.0, "{}", worst.1);
    assert!(ss.a.abs().max() > 1.0);
}

fn conservative() -> NonlinearOptions {
    NonlinearOptions {
        thrust: false,
        aero: false,
        damping: false,
        ..Default::default()
    }
}

/// Initial state: spinning and tumbling, every internal coordinate moving, and the
/// total linear momentum zero (so H about the origin is H about the system CM).
fn tumbling(p: &mut NonlinearPlant) -> Vec<f64> {
    let mut x = p.trim();
    let xw = p.xw();
    let nv = p.dim() - xw;
    x[xw + 3] = 0.8;
    x[xw + 4] = 0.15;
    x[xw + 5] = -0.1;
    for k in 6..nv {
        x[xw + k] = 0.01 * ((k as f64) * 0.7).sin();
    }
    for k in 7..xw {
        x[k] = 0.002 * ((k as f64) * 1.3).cos();
    }
    // Cancel linear momentum with v_T.
    let (pm, _) = p.momentum(&x);
    let m = p.mass_total();
    for c in 0..3 {
        x[xw + c] -= pm[c] / m;
    }
    x
}

fn integrate(p: &mut NonlinearPlant, x0: &[f64], t_end: f64, n: usize) -> Vec<Vec<f64>> {
    let grid: Vec<f64> = (0..=n).map(|i| t_end * i as f64 / n as f64).collect();
    let mut states = Vec::new();
    let tau = vec![0.0; p.n_hinge()];
    let tol = Tolerance {
        rtol: 1e-12,
        atol: 1e-14,
        ..Default::default()
    };
    dopri5(&mut Free { p, tau }, x0, &grid, tol, |_, x| {
        states.push(x.to_vec())
    })
    .unwrap();
    states
}

/// Max relative drift of |H| about the system CM and of T + V over the states.
fn drifts(p: &mut NonlinearPlant, states: &[Vec<f64>]) -> (f64, f64) {
    let (_, h0) = p.momentum(&states[0]);
    let (t0, v0) = p.energy(&states[0]);
    let e0 = t0 + v0;
    let (mut dh, mut de) = (0.0f64, 0.0f64);
    for x in states {
        let (_, h) = p.momentum(x);
        let (t, v) = p.energy(x);
        dh = dh.max((h - h0).norm() / h0.norm());
        de = de.max((t + v - e0).abs() / e0);
    }
    (dh, de)
}

/// The every-element vehicle without slosh and with the effectors locked: rigid body
/// plus elastic modes, where the constant-mass equations are exactly conservative.
fn rigid_flexible() -> (Vehicle, NonlinearOptions) {
    let mut def = every_element().into_definition();
    def.slosh.clear();
    let v = Vehicle::new(def, "every-element without slosh").unwrap();
    let opt = NonlinearOptions {
        lock_effectors: true,
        ..conservative()
    };
    (v, opt)
}

/// With hinges, slosh and modes all moving freely (no thrust, aero or
/// damping), the `exact` model is the Boltzmann–Hamel/Lagrange system of one kinetic
/// energy: energy and angular momentum hold to 1e-10 over 10 s. The paper's constant
/// mass conserves the angular momentum but not the energy (figure printed, asserted
/// open at 1e-5).
#[test]
fn angular_momentum_and_energy_are_conserved_with_every_element_moving() {
    use flexmc::schema::vehicle::Fidelity;
    for fidelity in [Fidelity::Exact, Fidelity::Paper] {
        let v = every_element().with_fidelity(fidelity);
        let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &conservative()).unwrap();
        let x0 = tumbling(&mut p);
        let (p0, h0) = p.momentum(&x0);
        assert!(p0.norm() < 1e-9 * h0.norm());
        let states = integrate(&mut p, &x0, 10.0, 100);
        let (dh, de) = drifts(&mut p, &states);
        let xw = p.xw();
        let moved = (7..xw)
            .flat_map(|k| states.iter().map(move |x| x[k].abs()))
            .fold(0.0f64, f64::max);
        println!(
            "{fidelity:?}, every element, 10 s: max |ΔH|/|H| = {dh:.2e}, max |ΔE|/E = {de:.2e}; internal coordinates up to {moved:.3e}"
        );
        assert!(dh < 1e-10, "angular momentum drift {dh:e}");
        if fidelity == Fidelity::Exact {
            assert!(de < 1e-10, "energy drift {de:e}");
        } else {
            assert!(
                de > 1e-5,
                "the paper's constant mass should not conserve energy"
            );
        }
    }
}

#[test]
fn rigid_flexible_vehicle_conserves_angular_momentum_and_energy() {
    let (v, opt) = rigid_flexible();
    let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &opt).unwrap();
    let x0 = tumbling(&mut p);
    let states = integrate(&mut p, &x0, 10.0, 100);
    let (dh, de) = drifts(&mut p, &states);
    println!("rigid + 3 modes, 10 s: max |ΔH|/|H| = {dh:.2e}, max |ΔE|/E = {de:.2e}");
    assert!(dh < 1e-9, "angular momentum drift {dh:e}");
    assert!(de < 1e-9, "energy drift {de:e}");
    // Not vacuous: strain energy swings while the total stays put.
    let pe: Vec<f64> = states.iter().map(|x| p.energy(x).1).collect();
    let (lo, hi) = pe
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi - lo > 0.1 * hi, "strain energy {lo}..{hi}");
}

#[test]
fn with_damping_energy_never_increases() {
    let (v, mut opt) = rigid_flexible();
    opt.damping = true;
    let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &opt).unwrap();
    let x0 = tumbling(&mut p);
    let states = integrate(&mut p, &x0, 10.0, 400);
    let e: Vec<f64> = states
        .iter()
        .map(|x| {
            let (t, v) = p.energy(x);
            t + v
        })
        .collect();
    for k in 1..e.len() {
        assert!(
            e[k] <= e[k - 1] * (1.0 + 1e-12),
            "energy rose at sample {k}: {} -> {}",
            e[k - 1],
            e[k]
        );
    }
    assert!(
        e[e.len() - 1] < e[0] * (1.0 - 1e-6),
        "damping dissipated nothing"
    );
}

/// The every-element vehicle with thrust and hinge torques, aero and damping off,
/// integrated with the work and impulse of the external loads alongside, all in the
/// inertial frame (the trajectory frame moves at V(t) = a_B t, X(t) = ½ a_B t²).
struct Powered<'a> {
    p: &'a mut NonlinearPlant,
    v: &'a Vehicle,
    a_b: Vector3<f64>,
}

impl Powered<'_> {
    /// Hinge torques: a servo on each hinge coordinate (8 Hz, ζ 0.7 on a 2000 kg m²
    /// hinge inertia) following a 1° sine command.
    fn tau(&self, t: f64, x: &[f64]) -> Vec<f64> {
        let xw = self.p.xw();
        let w = std::f64::consts::TAU * 8.0;
        let (k, c) = (2.0e3 * w * w, 2.0 * 0.7 * w * 2.0e3);
        (0..self.p.n_hinge())
            .map(|j| {
                let cmd = 1f64.to_radians() * (2.1 * t + j as f64).sin();
                k * (cmd - x[7 + j]) - c * x[xw + 6 + j]
            })
            .collect()
    }

    /// Each nozzle's thrust (body axes) and the velocity of its hinge point relative to
    /// the trajectory frame, from the vehicle data: the thrust along the nozzle axis
    /// turned by the hinge rotation and the elastic tilt Ψ_G η, applied at the hinge
    /// (velocity v + ω × r_G + Φ_G η̇), as the model's equations (32)–(34) define it.
    fn loads(&self, x: &[f64]) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
        use nalgebra::Rotation3;
        let lay = self.p.layout().clone();
        let xw = self.p.xw();
        let eta = &x[7 + lay.eta() - 3..7 + lay.eta() - 3 + lay.p];
        let eta_d = &x[xw + lay.nv - lay.p..xw + lay.nv];
        let (v, w) = (
            Vector3::new(x[xw], x[xw + 1], x[xw + 2]),
            Vector3::new(x[xw + 3], x[xw + 4], x[xw + 5]),
        );
        let mut out = Vec::new();
        for (i, e) in self.v.effectors.iter().enumerate() {
            let flexmc::model::vehicle::EffectorForce::Nozzle { thrust_n, dir } = &e.force else {
                continue;
            };
            let (off, k) = lay.eff[i];
            let tilt = &e.psi_g * nalgebra::DVector::from_column_slice(eta);
            let f = Rotation3::new(Vector3::new(tilt[0], tilt[1], tilt[2]))
                * (hinge_rotation(e, &x[7 + off..7 + off + k]) * (dir * *thrust_n));
            let phid = &e.phi_g * nalgebra::DVector::from_column_slice(eta_d);
            let vh = v + w.cross(&e.r_g) + Vector3::new(phid[0], phid[1], phid[2]);
            out.push((f, e.r_g, vh));
        }
        out
    }

    /// The body-axes first moment of mass about the base origin: Σ m_e C(θ) r_e +
    /// Σ m_s ρ (zero at zero deflection; the modes leave it alone, eq. 27's mean axes).
    fn first_moment(&self, x: &[f64]) -> Vector3<f64> {
        let lay = self.p.layout().clone();
        let mut s = Vector3::zeros();
        for (i, e) in self.v.effectors.iter().enumerate() {
            let (off, k) = lay.eff[i];
            s += e.mass * (hinge_rotation(e, &x[7 + off..7 + off + k]) * e.r_e - e.r_e);
        }
        for (j, sl) in self.v.slosh.iter().enumerate() {
            let xi = 7 + lay.n_hinge + 2 * j;
            for c in 0..2 {
                s += sl.mass
                    * x[xi + c]
                    * Vector3::new(sl.basis[(0, c)], sl.basis[(1, c)], sl.basis[(2, c)]);
            }
        }
        s
    }

    /// Inertial kinetic energy + spring energy, and inertial angular momentum about the
    /// inertial origin, at time t.
    /// Also returns the energy and angular momentum of the motion relative to the
    /// trajectory frame, the scale the balances are judged against (the frame's bulk
    /// motion, ½ m V² and the like, would hide any internal error).
    fn invariants(&mut self, t: f64, x: &[f64]) -> (f64, Vector3<f64>, f64, f64) {
        let (vel, big_x) = (self.a_b * t, self.a_b * (0.5 * t * t));
        let (t_rel, springs) = self.p.energy(x);
        let (pm, h_rel) = self.p.momentum(x);
        let m = self.p.mass_total();
        let q = flexmc::dynamics::nonlinear::attitude(x);
        let r_cm = Vector3::new(x[0], x[1], x[2]) + q * self.first_moment(x) / m;
        let t_in = t_rel + vel.dot(&pm) + 0.5 * m * vel.norm_squared();
        let h_in = h_rel + big_x.cross(&pm) + (r_cm * m).cross(&vel) + (big_x * m).cross(&vel);
        (t_in + springs, h_in, t_rel + springs, h_rel.norm())
    }
}

impl Rhs for Powered<'_> {
    fn dim(&self) -> usize {
        self.p.dim() + 4
    }
    fn eval(
        &mut self,
        t: f64,
        x: &[f64],
        dx: &mut [f64],
    ) -> Result<(), flexmc::sim::integrate::RhsError> {
        let n = self.p.dim();
        let tau = self.tau(t, &x[..n]);
        self.p
            .eval(&x[..n], &tau, &Vector3::zeros(), &mut dx[..n])?;
        let xs = &x[..n];
        let q = flexmc::dynamics::nonlinear::attitude(xs);
        let xw = self.p.xw();
        let (vel, big_x) = (self.a_b * t, self.a_b * (0.5 * t * t));
        let r_t = Vector3::new(x[0], x[1], x[2]);
        // Work rate of the thrusts and the hinge torques; moment about the inertial origin.
        let mut power = 0.0;
        let mut moment = Vector3::zeros();
        for (f, r_g, vh) in self.loads(xs) {
            let ft = q * f;
            power += ft.dot(&(q * vh + vel));
            moment += (big_x + r_t + q * r_g).cross(&ft);
        }
        let f_other = q * Vector3::new(
            self.v.definition().conditions[0].axial_force_other_n,
            0.0,
            0.0,
        );
        power += f_other.dot(&(q * Vector3::new(x[xw], x[xw + 1], x[xw + 2]) + vel));
        moment += (big_x + r_t).cross(&f_other);
        for (k, t) in tau.iter().enumerate() {
            power += t * x[xw + 6 + k];
        }
        dx[n] = power;
        dx[n + 1..n + 4].copy_from_slice(moment.as_slice());
        Ok(())
    }
}

/// The nozzle's rotation at hinge angles `d`, from the vehicle data: a ring turns
/// about each axis in turn, outer first, each later axis carried by the rings before
/// it (the product of the axis rotations); the exponential map turns once about
/// θ = Σ a_c δ_c.
fn hinge_rotation(
    e: &flexmc::model::vehicle::EffectorModel,
    d: &[f64],
) -> nalgebra::Rotation3<f64> {
    use flexmc::schema::vehicle::Gimbal;
    use nalgebra::{Rotation3, Unit};
    let axis = |c: usize| Vector3::new(e.axes[(0, c)], e.axes[(1, c)], e.axes[(2, c)]);
    match e.gimbal {
        Gimbal::Ring => d
            .iter()
            .enumerate()
            .fold(Rotation3::identity(), |r, (c, a)| {
                r * Rotation3::from_axis_angle(&Unit::new_normalize(axis(c)), *a)
            }),
        Gimbal::Exp => Rotation3::new(d.iter().enumerate().map(|(c, a)| axis(c) * *a).sum()),
    }
}

/// With thrust: over 10 s of the every-element vehicle under thrust
/// and open-loop hinge torques (slosh, modes and hinges all moving), the inertial
/// energy changes by the work of the thrusts and torques, and the angular momentum by
/// the angular impulse of the thrusts, to 1e-9 of the energy and angular momentum of
/// the motion relative to the trajectory frame, with ring gimbals and with the
/// exponential map. At `paper` fidelity the constant mass leaves both balances open.
#[test]
fn with_thrust_energy_and_angular_momentum_balance_the_work_and_impulse() {
    use flexmc::schema::vehicle::{Fidelity, Gimbal};
    for (fidelity, gimbal) in [
        (Fidelity::Exact, Gimbal::Ring),
        (Fidelity::Exact, Gimbal::Exp),
        (Fidelity::Paper, Gimbal::Ring),
    ] {
        let mut def = every_element().definition().clone();
        for e in &mut def.effectors {
            e.gimbal = Some(gimbal);
        }
        let v = Vehicle::new(def, "every-element")
            .unwrap()
            .with_fidelity(fidelity);
        let opt = NonlinearOptions {
            aero: false,
            damping: false,
            ..Default::default()
        };
        let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &opt).unwrap();
        let a_b = p.accel_b;
        let x0 = tumbling(&mut p);
        let mut sys = Powered {
            p: &mut p,
            v: &v,
            a_b,
        };
        let mut xa = x0.clone();
        xa.extend([0.0; 4]);
        let (e0, h0, ..) = sys.invariants(0.0, &x0);
        let grid: Vec<f64> = (0..=100).map(|i| 0.1 * i as f64).collect();
        let mut states = Vec::new();
        let tol = Tolerance {
            rtol: 1e-12,
            atol: 1e-14,
            ..Default::default()
        };
        dopri5(&mut sys, &xa, &grid, tol, |t, x| {
            states.push((t, x.to_vec()))
        })
        .unwrap();
        let n = x0.len();
        let (mut de, mut dh, mut work_max) = (0.0f64, 0.0f64, 0.0f64);
        let (mut e_rel, mut h_rel) = (0.0f64, 0.0f64);
        for (t, x) in &states {
            let (e, h, er, hr) = sys.invariants(*t, &x[..n]);
            let (w, imp) = (x[n], Vector3::new(x[n + 1], x[n + 2], x[n + 3]));
            e_rel = e_rel.max(er);
            h_rel = h_rel.max(hr);
            work_max = work_max.max(w.abs());
            de = de.max(((e - e0) - w).abs());
            dh = dh.max(((h - h0) - imp).norm());
        }
        let (de, dh) = (de / e_rel, dh / h_rel);
        let hinge_max = (7..7 + sys.p.n_hinge())
            .flat_map(|k| states.iter().map(move |(_, x)| x[k].abs()))
            .fold(0.0f64, f64::max);
        println!(
            "{fidelity:?} {gimbal:?}: |ΔE − W| {de:.2e} of the relative-motion energy {e_rel:.3e} J (work {work_max:.3e} J); |ΔH − ∫M| {dh:.2e} of the relative |H| {h_rel:.3e} N m s; hinge angles up to {hinge_max:.3} rad"
        );
        if fidelity == Fidelity::Exact {
            assert!(de < 1e-9, "energy balance {de:e}");
            assert!(dh < 1e-9, "angular momentum balance {dh:e}");
            // Not vacuous: the hinges moved, and the loads did work.
            assert!(hinge_max > 1e-2 && work_max > e_rel);
        } else {
            assert!(
                de > 1e-6,
                "paper fidelity should leave the energy balance open"
            );
        }
    }
}

/// Common rigid vehicle (tests/common): base body at the origin, axisymmetric about x,
/// one nozzle on the axis; hand-computed CM offset and inertias.
struct RigidData {
    m_v: f64,
    j_v: f64,
    l_c: f64,
    m_e: f64,
    l_e: f64,
    i_e: f64,
    thrust: f64,
}

const RD: RigidData = RigidData {
    m_v: 50_000.0,
    j_v: 2.0e6,
    l_c: 10.0,
    m_e: 1_200.0,
    l_e: 1.0,
    i_e: 1_500.0,
    thrust: 1.0e6,
};

impl RigidData {
    fn def(&self) -> flexmc::model::vehicle::VehicleFile {
        common::rigid(
            self.m_v,
            self.j_v,
            self.l_c,
            self.m_e,
            self.l_e,
            self.i_e,
            self.thrust,
        )
    }
    /// CM x (structural frame): base at 0, nozzle CM at −(l_c + l_e).
    fn x_cm(&self) -> f64 {
        -self.m_e * (self.l_c + self.l_e) / (self.m_v + self.m_e)
    }
    /// Roll inertia: base 0.2 j_v, nozzle 0.3 i_e (common::rigid), both on the axis.
    fn j_x(&self) -> f64 {
        0.2 * self.j_v + 0.3 * self.i_e
    }
    /// Transverse inertia about the CM with the parallel-axis terms.
    fn j_t(&self) -> f64 {
        let xc = self.x_cm();
        self.j_v + self.m_v * xc * xc + self.i_e + self.m_e * (self.l_c + self.l_e + xc).powi(2)
    }
}

#[test]
fn torque_free_spin_nutates_at_the_analytic_body_rate() {
    let v = common::build(RD.def());
    let opt = NonlinearOptions {
        lock_effectors: true,
        ..conservative()
    };
    let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &opt).unwrap();
    let spin = 2.0;
    let mut x0 = p.trim();
    let xw = p.xw();
    x0[xw + 3] = spin;
    x0[xw + 4] = 0.01;
    let t_end = 10.0;
    let states = integrate(&mut p, &x0, t_end, 1000);
    // Unwrapped angle of the transverse rate (q, r) in body axes.
    let mut angle = 0.0;
    let mut prev = 0.0f64;
    for x in &states {
        let a = x[xw + 5].atan2(x[xw + 4]);
        let mut d = a - prev;
        while d > std::f64::consts::PI {
            d -= 2.0 * std::f64::consts::PI;
        }
        while d < -std::f64::consts::PI {
            d += 2.0 * std::f64::consts::PI;
        }
        angle += d;
        prev = a;
    }
    let measured = angle / t_end;
    let expected = (RD.j_x() - RD.j_t()) / RD.j_t() * spin;
    let rel = (measured - expected).abs() / expected.abs();
    println!(
        "nutation rate {measured:.9} rad/s, analytic {expected:.9} rad/s, rel. error {rel:.1e}"
    );
    assert!(rel < 1e-6, "nutation rate off by {rel:e}");
    // The spin itself is constant for an axisymmetric body.
    let p_end = states[states.len() - 1][xw + 3];
    assert!((p_end - spin).abs() < 1e-9);
}

/// A nozzle locked at δ makes the vehicle one rigid body, whose
/// pitch acceleration is (h − c) × F / J_yy about the *true* CM c (the nozzle CM
/// turned by δ), with the thrust F along the turned nozzle axis (the y axis stays
/// principal: everything lies in the x–z plane). At `exact` fidelity the field on the
/// turned nozzle CM is where the nozzle really is and the generalized mass is the
/// deflected one: agreement to rounding (1e-12); the paper's model misses the CM
/// shift's moment m_e (C(δ) r_e − r_e) × (−a) by m_e l_e a / (R l) ≈ 2.4e-3 here. At
/// small δ both tend to the classical R l δ / J_T.
#[test]
fn locked_gimbal_gives_the_rigid_pitch_acceleration() {
    let delta = 1.0f64.to_radians();
    // The exact rigid body, in the structural frame (base CM at the origin).
    let (cd, sd) = (delta.cos(), delta.sin());
    let h = Vector3::new(-RD.l_c, 0.0, 0.0);
    let r_e = Vector3::new(-RD.l_e * cd, 0.0, RD.l_e * sd); // R_y(δ) (−l_e, 0, 0)
    let p_n = h + r_e;
    let m_t = RD.m_v + RD.m_e;
    let c = p_n * (RD.m_e / m_t);
    let f = Vector3::new(cd, 0.0, -sd) * RD.thrust; // R_y(δ) x̂ T
    let moment = (h - c).cross(&f);
    let j_yy = RD.j_v
        + RD.m_v * (c.x * c.x + c.z * c.z)
        + RD.i_e
        + RD.m_e * ((p_n - c).x.powi(2) + (p_n - c).z.powi(2));
    let exact = moment.y / j_yy;
    let classical = -RD.thrust * (RD.l_c + RD.x_cm()) * delta / RD.j_t();
    let pitch_accel = |fidelity| {
        let mut def = RD.def();
        def.model.fidelity = fidelity;
        let v = common::build(def);
        let opt = NonlinearOptions {
            lock_effectors: true,
            locked_rad: vec![delta, 0.0],
            ..Default::default()
        };
        let mut p = NonlinearPlant::new(&v.condition(0).unwrap(), &opt).unwrap();
        let x = p.trim();
        let mut dx = vec![0.0; p.dim()];
        p.eval(&x, &[], &Vector3::zeros(), &mut dx).unwrap();
        dx[p.xw() + 4]
    };
    use flexmc::schema::vehicle::Fidelity;
    let (q_exact, q_paper) = (pitch_accel(Fidelity::Exact), pitch_accel(Fidelity::Paper));
    let rel = |q: f64| (q - exact).abs() / exact.abs();
    println!(
        "pitch acceleration: rigid body {exact:.9e}, exact fidelity {q_exact:.9e} (rel {:.1e}), paper {q_paper:.9e} (rel {:.1e}), classical R l δ / J_T {classical:.9e}",
        rel(q_exact),
        rel(q_paper)
    );
    assert!(
        rel(q_exact) < 1e-12,
        "exact fidelity off by {:e}",
        rel(q_exact)
    );
    assert!(
        rel(q_paper) > 1e-3,
        "the paper's model misses the CM-shift moment"
    );
    assert!((q_exact - classical).abs() / classical.abs() < 5e-3);
}
