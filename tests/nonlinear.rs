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
    fn eval(&mut self, _t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), String> {
        self.p.eval(x, &self.tau, &Vector3::zeros(), dx)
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
/// (issue 17: the exact accelerating-frame terms are linearized in `linear.rs`).
#[test]
fn finite_difference_jacobian_equals_the_analytic_linear_model() {
    use flexmc::schema::vehicle::Fidelity;
    for fidelity in [Fidelity::Exact, Fidelity::Paper] {
        println!("fidelity {fidelity:?}:");
        let mut v = every_element();
        v.def.model.fidelity = fidelity;
        jacobian_check(&v);
    }
}

fn jacobian_check(v: &Vehicle) {
    let v = v.clone();
    let lin = assemble(&v, 0, LinearOptions::default()).unwrap();
    let ss = lin.standard().unwrap();
    let mut p = NonlinearPlant::new(&v, 0, &NonlinearOptions::default()).unwrap();
    let n = lin.n_states();
    let nu = lin.inputs.len();
    let ny = lin.outputs.len();
    assert_eq!(p.dim(), n + 4);
    let x0 = vec![0.0; n];
    // Trim: the servos hold each nozzle's weight in the acceleration field,
    // τ0 = Hᵀ (m r_e × a_B) (the linear model leaves such constants out).
    let a_b = thrust_accel(&v, 0);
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
    // Not vacuous: the model has nozzle, slosh, bending, aero and accelerometer terms.
    assert!(ss.a.abs().max() > 1.0 && lin.d.abs().max() > 0.0);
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
    let mut def = every_element().def;
    def.slosh.clear();
    let v = Vehicle::new(def, "every-element without slosh").unwrap();
    let opt = NonlinearOptions {
        lock_effectors: true,
        ..conservative()
    };
    (v, opt)
}

#[test]
fn angular_momentum_is_conserved_with_every_element_moving() {
    let v = every_element();
    let mut p = NonlinearPlant::new(&v, 0, &conservative()).unwrap();
    let x0 = tumbling(&mut p);
    let (p0, h0) = p.momentum(&x0);
    assert!(p0.norm() < 1e-9 * h0.norm());
    let states = integrate(&mut p, &x0, 10.0, 100);
    let (dh, de) = drifts(&mut p, &states);
    // The energy figure is reported, not asserted: with a constant E, the transport
    // terms ω×p of the slosh (46) and nozzle (47) momenta do work that the exact
    // system would take from the configuration-dependent inertia the paper freezes.
    println!("every element, 10 s: max |ΔH|/|H| = {dh:.2e}, max |ΔE|/E = {de:.2e}");
    assert!(dh < 1e-9, "angular momentum drift {dh:e}");
}

#[test]
fn rigid_flexible_vehicle_conserves_angular_momentum_and_energy() {
    let (v, opt) = rigid_flexible();
    let mut p = NonlinearPlant::new(&v, 0, &opt).unwrap();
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
    let mut p = NonlinearPlant::new(&v, 0, &opt).unwrap();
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
    let mut p = NonlinearPlant::new(&v, 0, &opt).unwrap();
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

/// Issue 17, item 3: a nozzle locked at δ makes the vehicle one rigid body, whose
/// pitch acceleration is (h − c) × F / J_yy about the *true* CM c (the nozzle CM
/// turned by δ), with the thrust F along the turned nozzle axis (the y axis stays
/// principal: everything lies in the x–z plane). At `exact` fidelity the field on the
/// turned nozzle CM supplies the CM shift's first-order moment m_e (C(δ) r_e − r_e) ×
/// (−a): agreement to 1e-4 (the constant generalized mass leaves O(δ²)); the paper's
/// model misses that term by m_e l_e a / (R l) ≈ 2.4e-3 here. At small δ both tend to
/// the classical R l δ / J_T.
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
        let mut p = NonlinearPlant::new(&v, 0, &opt).unwrap();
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
        rel(q_exact) < 1e-4,
        "exact fidelity off by {:e}",
        rel(q_exact)
    );
    assert!(
        rel(q_paper) > 1e-3,
        "the paper's model misses the CM-shift moment"
    );
    assert!((q_exact - classical).abs() / classical.abs() < 5e-3);
}
