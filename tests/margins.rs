//! Loop assembly, frequency-response kernel and stability margins against closed-form
//! results, eigenvalues, hand assembly and published disk-margin examples.

mod common;

use common::*;
use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::frequency::analysis::analyze;
use flexmc::frequency::loops::{BreakAt, DelayModel, LoopSystem};
use flexmc::frequency::margins::*;
use flexmc::model::control::*;
use flexmc::model::vehicle::*;
use flexmc::schema::control::*;
use flexmc::schema::vehicle::*;
use flexmc::test_support::Kernel;
use flexmc::Lti;
use nalgebra::{Complex, DMatrix};
use std::collections::BTreeMap;

type C = Complex<f64>;

fn greensite() -> Vehicle {
    flexmc::model::vehicle::load("dispersions/vehicles/greensite-maxq.toml").unwrap()
}

fn greensite_control(v: &Vehicle) -> ControlSystem {
    v.control().unwrap().clone()
}

fn log_grid(w0: f64, w1: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| w0 * (w1 / w0).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// Root of f on [a, b] by plain bisection (independent of the library's refiner).
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if (f(m) > 0.0) == (fa > 0.0) {
            a = m
        } else {
            b = m
        }
    }
    0.5 * (a + b)
}

#[test]
fn textbook_type1_loop() {
    // L = 2/(s(s+1)(s+2)): phase crossover at √2 with |L| = 1/3 → GM = 20 log10 3.
    let l = |w: f64| {
        let s = C::new(0.0, w);
        C::new(2.0, 0.0) / (s * (s + 1.0) * (s + 2.0))
    };
    let m = siso_margins(|w| Ok(l(w)), &log_grid(0.01, 100.0, 400), 1e-7).unwrap();
    let gm = 20.0 * 3f64.log10();
    assert!(
        (m.gm_high_db.unwrap() - gm).abs() < 0.01 * 1e-3,
        "{:?}",
        m.gm_high_db
    );
    assert!((m.gm_high_freq_hz.unwrap() * 2.0 * std::f64::consts::PI - 2f64.sqrt()).abs() < 1e-9);
    // |L| = 1: x = ω² solves x³ + 5x² + 4x − 4 = 0.
    let x = bisect(|x| x * x * x + 5.0 * x * x + 4.0 * x - 4.0, 0.0, 2.0);
    let wc = x.sqrt();
    let pm = 90.0 - wc.atan().to_degrees() - (wc / 2.0).atan().to_degrees();
    assert!(
        (m.pm_deg.unwrap() - pm).abs() < 1e-6,
        "{:?} vs {pm}",
        m.pm_deg
    );
    // No gain-reduction crossing at all: an infinite margin, not a missing one.
    assert_eq!(m.gm_low_db, Some(f64::INFINITY));
    assert!((m.delay_margin_s.unwrap() - pm.to_radians() / wc).abs() < 1e-9);
}

#[test]
fn textbook_loop_with_delay() {
    // L = K e^{−sτ}/s: ω_c = K, PM = 90° − Kτ; phase crossover at ω = π/(2τ), GM = −20 log10(2Kτ/π).
    let (k, tau) = (2.0, 0.1);
    let l = |w: f64| C::from_polar(k / w, -w * tau - std::f64::consts::FRAC_PI_2);
    let m = siso_margins(|w| Ok(l(w)), &log_grid(0.01, 100.0, 500), 1e-7).unwrap();
    let pm = 90.0 - (k * tau).to_degrees();
    let gm = -20.0 * (2.0 * k * tau / std::f64::consts::PI).log10();
    assert!((m.pm_deg.unwrap() - pm).abs() < 1e-6);
    assert!((m.gm_high_db.unwrap() - gm).abs() < 1e-6);
    assert!((m.delay_margin_s.unwrap() - pm.to_radians() / k).abs() < 1e-9);
}

/// Aero-unstable rigid vehicle with PD control and a second-order actuator, built as a
/// flexmc vehicle (negligible nozzle, angle-only aero) and run through the full loop
/// pipeline, against L = (K_p + K_d s) μ_c/(s² − μ_α) · ω_a²/(s² + 2ζω_a s + ω_a²).
/// The actuator's second-order response is a command filter in front of a very stiff
/// servo (10⁵ rad/s): a servo of 40 rad/s on a nozzle would feel the vehicle's angular
/// acceleration through the nozzle inertia (load coupling, physical and modelled) and
/// stop being the textbook transfer function. Closed form:
/// L(0) = −K_p μ_c/μ_α (aero margin at ω = 0); phase crossover where
/// ω² = ω_a² − 2ζω_a K_p/K_d; PM from |L| = 1.
#[test]
fn conditionally_stable_rigid_vehicle_with_pd_and_actuator() {
    let (t, lc, j) = (2.0e6, 11.0, 4.0e6);
    let (n_alpha, l_alpha) = (1.2e6, 9.0);
    let (kp, kd, wa, za) = (1.6, 0.5, 40.0, 0.6);
    let mut def = rigid(80_000.0, j, lc, 1e-6, 0.5, 1e-6, t);
    // Pitch hinge only: a free, unactuated yaw hinge on a thrusting nozzle diverges.
    def.effectors[0].hinge_axes = vec![[0.0, 1.0, 0.0]];
    def.effectors[0].hinge_names = vec!["pitch".into()];
    def.effectors[0].hinge_stiffness_n_m_rad = vec![0.0];
    def.effectors[0].hinge_damping_n_m_s_rad = vec![0.0];
    let mut k_rr = [[0.0; 3]; 3];
    k_rr[1][1] = -n_alpha * l_alpha;
    def.conditions[0].aero = Some(Aero {
        k_rr: Some(k_rr),
        moment_ref_m: Some([0.0; 3]),
        ..Default::default()
    });
    def.sensors = vec![
        Sensor {
            name: "rg".into(),
            kind: SensorKind::RateGyro,
            gridpoint: "g".into(),
            position_m: None,
        },
        Sensor {
            name: "ins".into(),
            kind: SensorKind::Attitude,
            gridpoint: "g".into(),
            position_m: None,
        },
    ];
    def.control = Some(ControlDef {
        loops: vec![LoopDef {
            axis: Axis::Pitch,
            attitude: vec![SensorWeight {
                sensor: "ins".into(),
                weight: 1.0,
            }],
            rate: vec![SensorWeight {
                sensor: "rg".into(),
                weight: 1.0,
            }],
            kp,
            kd,
            ki: 0.0,
            delay_s: 0.0,
            attitude_filter: vec![],
            rate_filter: vec![],
            command_filter: vec![Filter::Lowpass2 {
                freq_hz: wa / (2.0 * std::f64::consts::PI),
                damping: za,
            }],
        }],
        actuators: vec![ActuatorDef {
            effector: "n1".into(),
            hinge: "pitch".into(),
            stiffness_n_m_rad: None,
            damping_n_m_s_rad: None,
            bandwidth_hz: Some(1e5 / (2.0 * std::f64::consts::PI)),
            damping_ratio: Some(0.7),
            lag_s: 0.0,
            delay_s: 0.0,
            position_limit_rad: None,
            rate_limit_rad_s: None,
            torque_limit_n_m: None,
            mix: BTreeMap::from([(Axis::Pitch, -1.0)]),
        }],
        criteria: Criteria::default(),
        pade_order: 4,
    });
    let v = build(def);
    let jt = v.j_total[(1, 1)];
    let l_c = -v.effectors[0].r_g.x;
    let (mu_c, mu_a) = (t * l_c / jt, n_alpha * l_alpha / jt);
    let lform = |w: f64| {
        let s = C::new(0.0, w);
        let ws = 1e5;
        let servo = ws * ws / (s * s + 1.4 * ws * s + ws * ws);
        (kp + kd * s) * mu_c / (s * s - mu_a) * (wa * wa) / (s * s + 2.0 * za * wa * s + wa * wa)
            * servo
    };
    let ctrl = v.control().unwrap().clone();
    // The pipeline's loop equals the closed form (negligible nozzle inertia).
    let sys = LoopSystem::build(
        &v.condition(0).unwrap().with_control(&ctrl),
        DelayModel::Exact,
    )
    .unwrap();
    for w in [0.3, 2.0, 15.0] {
        let got = sys.loop_response(w, BreakAt::Axes, 0).unwrap();
        assert!(
            (got - lform(w)).norm() < 1e-6 * lform(w).norm(),
            "w={w}: {got} vs {}",
            lform(w)
        );
    }
    let r = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    let m = &r.loops[0].classical;
    let gm_low = 20.0 * (kp * mu_c / mu_a).log10();
    let w_pc = bisect(|w| lform(w).im, 10.0, 39.0); // ≈ √(ω_a² − 2ζω_a K_p/K_d) with the stiff servo's tiny lag
    let gm_high = -20.0 * lform(w_pc).norm().log10();
    let wc = bisect(|w| lform(w).norm() - 1.0, 1.0, 10.0);
    let pm = 180.0 + phase_deg(lform(wc));
    println!("GM low {gm_low:.4} dB at 0, GM high {gm_high:.4} dB at {w_pc:.4} rad/s, PM {pm:.4}° at {wc:.4} rad/s; got {m:?}");
    assert!((m.gm_low_db.unwrap() - gm_low).abs() < 0.01);
    assert_eq!(m.gm_low_freq_hz.unwrap(), 0.0);
    assert!((m.gm_high_db.unwrap() - gm_high).abs() < 0.01);
    assert!((m.gm_high_freq_hz.unwrap() * 2.0 * std::f64::consts::PI - w_pc).abs() < 1e-6 * w_pc);
    assert!((m.pm_deg.unwrap() - pm).abs() < 0.01);
    assert!((m.pm_freq_hz.unwrap() * 2.0 * std::f64::consts::PI - wc).abs() < 1e-6 * wc);
    assert!(r.eigen.stable, "{:?}", r.eigen);
}

/// Published example (Seiler, Packard & Gahinet, "An Introduction to Disk Margins",
/// IEEE CSM 2020, Example 1; also MATLAB diskmargin docs): L = 25/(s³+10s²+10s+10)
/// has symmetric disk margin α = 0.46 at 1.94 rad/s, i.e. ±4.05 dB and ±25.8°
/// (MATLAB reports α = 0.4581; a dense scan of |S − 1/2| puts the peak at 1.955 rad/s,
/// which the two-digit published frequency rounds).
#[test]
fn disk_margin_published_siso_example() {
    let l = |w: f64| {
        let s = C::new(0.0, w);
        C::new(25.0, 0.0) / (s * s * s + 10.0 * s * s + 10.0 * s + 10.0)
    };
    let d = siso_disk_margin(|w| Ok(l(w)), &log_grid(0.1, 100.0, 1001)).unwrap();
    println!("{d:?}");
    assert!((d.alpha - 0.4581).abs() < 1e-4);
    assert!((d.freq_hz * 2.0 * std::f64::consts::PI - 1.94).abs() < 0.02);
    assert!((d.gain_db - 4.05).abs() < 0.05);
    assert!((d.phase_deg - 25.8).abs() < 0.1);
}

/// Published multi-loop example (MATLAB diskmargin, "Disk Margins of MIMO Feedback
/// Loop", the spinning satellite with K = [1 −2; 0 1]; reproduced in python-control's
/// tests): multi-loop disk margin 0.3754 (MATLAB's bracket: lower bound 0.3754, upper
/// bound 0.3761), ±3.3 dB, ±21.26°, at ω → 0. For two scalar blocks the D-scaled μ
/// bound is exact, so flexmc lands on the bracket's upper end; an independent μ lower
/// bound (phase sweep of the spectral radius) confirms it.
#[test]
fn disk_margin_published_mimo_example() {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 10.0, -10.0, 0.0]);
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 10.0, -10.0, 1.0]);
    let k = DMatrix::from_row_slice(2, 2, &[1.0, -2.0, 0.0, 1.0]);
    let lo = |w: f64| {
        let m = a.map(|x| C::new(-x, 0.0)) + DMatrix::<C>::identity(2, 2) * C::new(0.0, w);
        let inv = m.try_inverse().unwrap();
        Ok(c.map(|x| C::new(x, 0.0)) * inv * k.map(|x| C::new(x, 0.0)))
    };
    let d = multiloop_disk_margin(lo, &log_grid(1e-6, 1e3, 1801)).unwrap();
    println!("{d:?}");
    assert!(
        d.alpha >= 0.3754 - 1e-4 && d.alpha <= 0.3761 + 1e-4,
        "{}",
        d.alpha
    );
    // μ lower bound at ω → 0: max over θ of ρ(M diag(1, e^{jθ})), M = S − I/2.
    let l0 = lo(1e-9).unwrap();
    let eye = DMatrix::<C>::identity(2, 2);
    let m = (&eye + l0).try_inverse().unwrap() - eye * C::new(0.5, 0.0);
    let mut lb: f64 = 0.0;
    for k in 0..36_000 {
        let e = C::from_polar(1.0, 2.0 * std::f64::consts::PI * k as f64 / 36_000.0);
        let (a, b, c2, d2) = (m[(0, 0)], m[(0, 1)] * e, m[(1, 0)], m[(1, 1)] * e);
        let tr = a + d2;
        let disc = (tr * tr - (a * d2 - b * c2) * 4.0).sqrt();
        lb = lb
            .max(((tr + disc) * 0.5).norm())
            .max(((tr - disc) * 0.5).norm());
    }
    assert!(
        (1.0 / lb - d.alpha).abs() < 1e-6,
        "lower bound {} vs {}",
        1.0 / lb,
        d.alpha
    );
    assert!((d.gain_db - 3.3).abs() < 0.05);
    assert!((d.phase_deg - 21.26).abs() < 0.05);
    // For a diagonal (decoupled) loop matrix the multi-loop margin is the worst loop's.
    let diag = |w: f64| {
        let s = C::new(0.0, w);
        let l1 = C::new(25.0, 0.0) / (s * s * s + 10.0 * s * s + 10.0 * s + 10.0);
        let l2 = C::new(2.0, 0.0) / (s * (s + 3.0));
        Ok(DMatrix::from_row_slice(
            2,
            2,
            &[l1, C::new(0.0, 0.0), C::new(0.0, 0.0), l2],
        ))
    };
    let g = log_grid(0.1, 100.0, 1001);
    let dm = multiloop_disk_margin(diag, &g).unwrap();
    let d1 = siso_disk_margin(|w| Ok(diag(w)?[(0, 0)]), &g).unwrap();
    let d2 = siso_disk_margin(|w| Ok(diag(w)?[(1, 1)]), &g).unwrap();
    assert!((dm.alpha - d1.alpha.min(d2.alpha)).abs() < 1e-9);
}

#[test]
fn schur_kernel_matches_dense_complex_solve() {
    let v = greensite();
    let ctrl = greensite_control(&v);
    let sys = LoopSystem::build(
        &v.condition(0).unwrap().with_control(&ctrl),
        DelayModel::Exact,
    )
    .unwrap();
    let o = &sys.open;
    let n = o.n_states();
    let mut worst: f64 = 0.0;
    for w in log_grid(
        0.01 * std::f64::consts::TAU,
        50.0 * std::f64::consts::TAU,
        300,
    ) {
        let fast = sys.kernel().unwrap().eval(w).unwrap();
        // The transposed (row) solve gives the same rows.
        let rows = sys.kernel().unwrap().eval_rows(w, &[0]).unwrap();
        for j in 0..fast.ncols() {
            assert!(
                (rows[(0, j)] - fast[(0, j)]).norm()
                    <= 1e-12 * fast.row(0).iter().map(|z| z.norm()).fold(0.0, f64::max)
            );
        }
        let lhs = DMatrix::<C>::identity(n, n) * C::new(0.0, w) - o.a.map(|x| C::new(x, 0.0));
        let x = lhs.lu().solve(&o.b.map(|x| C::new(x, 0.0))).unwrap();
        let direct = o.c.map(|x| C::new(x, 0.0)) * x + o.d.map(|x| C::new(x, 0.0));
        let scale = direct.iter().map(|z| z.norm()).fold(0.0, f64::max);
        for (a, b) in fast.iter().zip(direct.iter()) {
            worst = worst.max((a - b).norm() / scale);
        }
    }
    println!("max relative difference Schur kernel vs dense solve: {worst:.3e}");
    assert!(worst <= 1e-9);
    // The plant has an uncontrolled roll double integrator (defective): still exact.
    let zeros = sys
        .kernel()
        .unwrap()
        .poles()
        .iter()
        .filter(|p| p.norm() < 1e-9)
        .count();
    assert!(zeros >= 2);
}

/// Scaling the broken loop by the reported gain margins, or rotating it by the
/// reported phase margin, puts a closed-loop pole on the imaginary axis at the
/// crossing frequency (delay in its Padé form on both sides).
#[test]
fn margins_are_consistent_with_closed_loop_eigenvalues() {
    let v = greensite();
    let ctrl = greensite_control(&v);
    let sys = LoopSystem::build(
        &v.condition(0).unwrap().with_control(&ctrl),
        DelayModel::Pade(4),
    )
    .unwrap();
    let grid = analysis_grid(&sys, &GridOptions::default()).unwrap();
    let m = siso_margins(|w| sys.loop_response(w, BreakAt::Axes, 0), &grid, 1e-6).unwrap();
    let nearest = |factor: C, w: f64| {
        let a = sys.closed_loop(BreakAt::Axes, Some(0), factor).unwrap();
        let ev = a.eigenvalues().unwrap();
        ev.iter()
            .map(|z| (z - C::new(0.0, w)).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let two_pi = 2.0 * std::f64::consts::PI;
    let checks = [
        (
            C::new(10f64.powf(m.gm_high_db.unwrap() / 20.0), 0.0),
            m.gm_high_freq_hz.unwrap() * two_pi,
            "GM high",
        ),
        (
            C::new(10f64.powf(-m.gm_low_db.unwrap() / 20.0), 0.0),
            m.gm_low_freq_hz.unwrap() * two_pi,
            "GM low",
        ),
        (
            C::from_polar(1.0, -m.pm_deg.unwrap().to_radians()),
            m.pm_freq_hz.unwrap() * two_pi,
            "PM",
        ),
    ];
    for (factor, w, what) in checks {
        let d = nearest(factor, w);
        println!("{what}: nearest closed-loop pole {d:.3e} rad/s from j{w:.5}");
        assert!(d < 1e-6, "{what}: {d}");
    }
}

#[test]
fn lightly_damped_mode_between_grid_points_is_found() {
    // A ζ = 0.002 mode placed between two points of a coarse log grid.
    let grid = log_grid(0.1, 100.0, 200);
    let wn = (grid[120] * grid[121]).sqrt();
    let zeta = 0.002;
    let l = |w: f64| {
        let s = C::new(0.0, w);
        C::new(0.3, 0.0) / (s + 1.0)
            + C::new(0.01 * wn * wn, 0.0) / (s * s + 2.0 * zeta * wn * s + wn * wn)
    };
    // True peak by a dense scan of the closed form.
    let true_peak = (0..=200_001)
        .map(|i| wn * (1.0 - 0.02 + 0.04 * i as f64 / 200_001.0))
        .map(|w| 20.0 * l(w).norm().log10())
        .fold(f64::NEG_INFINITY, f64::max);
    let on_grid = grid
        .iter()
        .map(|&w| 20.0 * l(w).norm().log10())
        .fold(f64::NEG_INFINITY, f64::max);
    println!("true peak {true_peak:.4} dB, best grid point {on_grid:.4} dB");
    assert!(true_peak - on_grid > 1.0, "the coarse grid misses the peak");
    // The loop-system path adds points around lightly damped poles and refines.
    let sys_a = DMatrix::from_row_slice(
        3,
        3,
        &[
            -1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            -wn * wn,
            -2.0 * zeta * wn,
        ],
    );
    let lti = Lti {
        a: sys_a,
        b: DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 1.0]),
        c: DMatrix::from_row_slice(1, 3, &[0.3, 0.01 * wn * wn, 0.0]),
        d: DMatrix::zeros(1, 1),
    };
    let k = Kernel::new(&lti).unwrap();
    let (_, peak_db) = mode_peak(|w| Ok(k.eval(w).unwrap()[(0, 0)]), &k.poles(), wn).unwrap();
    assert!(
        (peak_db - true_peak).abs() < 0.01,
        "{peak_db} vs {true_peak}"
    );
}

#[test]
fn closed_loop_equals_hand_assembly_and_sensitivity_identity() {
    let v = greensite();
    let mut def = v.definition().control.clone().unwrap();
    // No filters or delays: the hand assembly is τ = K_a(δ_c − δ) − C_a δ̇ with
    // δ_c = −mix (k_p θ̂ + k_d ω̂).
    for l in &mut def.loops {
        l.command_filter.clear();
        l.delay_s = 0.0;
    }
    let ctrl = v.control_for(&def).unwrap();
    let plant = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let ss = plant.standard().unwrap();
    let n = plant.n_states();
    let mut kx = DMatrix::zeros(plant.inputs.len(), n);
    for (i, a) in ctrl.actuators.iter().enumerate() {
        let h = a.hinge_index;
        kx[(h, 3 + h)] -= a.k_a;
        kx[(h, plant.layout.rate_of(3 + h))] -= a.c_a;
        for (li, l) in ctrl.loops.iter().enumerate() {
            let mix = ctrl.mixing[(i, li)];
            for (out, w) in &l.attitude {
                for c in 0..n {
                    kx[(h, c)] += a.k_a * mix * -(l.kp * w * ss.c[(*out, c)]);
                }
            }
            for (out, w) in &l.rate {
                for c in 0..n {
                    kx[(h, c)] += a.k_a * mix * -(l.kd * w * ss.c[(*out, c)]);
                }
            }
        }
    }
    let hand = &ss.a + &ss.b * kx;
    let mut e_hand: Vec<C> = hand.complex_eigenvalues().iter().copied().collect();
    let sys = LoopSystem::build(
        &v.condition(0).unwrap().with_control(&ctrl),
        DelayModel::Pade(4),
    )
    .unwrap();
    let mut e_sys: Vec<C> = sys
        .closed_loop_real()
        .unwrap()
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect();
    let key = |z: &C| (z.re * 1e6).round() as i64 * 1_000_000_000 + (z.im * 1e3).round() as i64;
    e_hand.sort_by_key(key);
    e_sys.sort_by_key(key);
    assert_eq!(e_hand.len(), e_sys.len());
    for (a, b) in e_hand.iter().zip(&e_sys) {
        assert!((a - b).norm() < 1e-7 * (1.0 + a.norm()), "{a} vs {b}");
    }
    // Sensitivity: the closed-loop response from a signal e injected at the pitch
    // break point back to that point equals 1/(1 + L). With O: a_in → c_pre and the
    // mixer M: c_in = c_pre + e, a_in = M c_in.
    let o = &sys.open;
    let (nl, na) = (sys.n_loops(), sys.n_actuators());
    let n = o.n_states();
    let m = ctrl.mixing.map(|x| C::new(x, 0.0));
    let (cc, dd) = (
        o.c.rows(0, nl).map(|x| C::new(x, 0.0)),
        o.d.rows(0, nl).map(|x| C::new(x, 0.0)),
    );
    let q = (DMatrix::<C>::identity(na, na) - &m * &dd)
        .try_inverse()
        .unwrap();
    let mut e = DMatrix::<C>::zeros(nl, 1);
    e[(0, 0)] = C::new(1.0, 0.0);
    let acl = o.a.map(|x| C::new(x, 0.0)) + o.b.map(|x| C::new(x, 0.0)) * &q * &m * &cc;
    let bcl = o.b.map(|x| C::new(x, 0.0)) * &q * &m * &e;
    for w in [0.2, 2.0, 19.0] {
        let l = sys.loop_response(w, BreakAt::Axes, 0).unwrap();
        let x = (DMatrix::<C>::identity(n, n) * C::new(0.0, w) - &acl)
            .lu()
            .solve(&bcl)
            .unwrap();
        let a_in = &q * (&m * &cc * &x + &m * &e);
        let c_in = &cc * &x + &dd * &a_in + &e;
        let s = c_in[(0, 0)];
        let expect = C::new(1.0, 0.0) / (C::new(1.0, 0.0) + l);
        assert!(
            (s - expect).norm() < 1e-9 * expect.norm(),
            "w={w}: {s} vs {expect}"
        );
    }
}

/// Worst relative distance between two eigenvalue multisets, matched nearest first:
/// (over the pairs isolated in both sets, over all pairs).
fn spectrum_distance(e1: &[C], e2: &[C]) -> (f64, f64) {
    assert_eq!(e1.len(), e2.len());
    let rel = |y: &C, z: &C| (y - z).norm() / (1.0 + z.norm());
    let gap = |e: &[C], k: usize| {
        (0..e.len())
            .filter(|&i| i != k)
            .map(|i| rel(&e[i], &e[k]))
            .fold(f64::INFINITY, f64::min)
    };
    let mut free: Vec<usize> = (0..e2.len()).collect();
    let (mut worst_isolated, mut worst): (f64, f64) = (0.0, 0.0);
    for (k, z) in e1.iter().enumerate() {
        // Nearest unmatched partner (multiplicities respected).
        let (p, d) = free
            .iter()
            .enumerate()
            .map(|(p, &i)| (p, rel(&e2[i], z)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        worst = worst.max(d);
        if gap(e1, k) > 1e-3 && gap(e2, free[p]) > 1e-3 {
            worst_isolated = worst_isolated.max(d);
        }
        free.swap_remove(p);
    }
    (worst_isolated, worst)
}

/// The closed loop `analyze` uses (exact-delay system plus Padé blocks in series with
/// the mixing, a shared actuator delay moved before the mixing, the actuator-lag and
/// Padé coordinates the loops cannot reach taken out, the eigenvalues that leaves out
/// returned apart) against the closed loop of a Padé-mode build of the whole diagram
/// (every delay a block in the vehicle assembly, one per actuator, nothing taken out):
/// the same eigenvalues, counted with multiplicity.
#[test]
fn pade_closed_loop_from_the_exact_system_matches_a_pade_build() {
    for file in [
        "dispersions/vehicles/greensite-maxq.toml",
        "dispersions/vehicles/fin-missile.toml",
        "dispersions/vehicles/heavy-lift-liftoff.toml",
        "dispersions/vehicles/heavy-lift-maxq.toml",
        "dispersions/vehicles/heavy-lift-prestaging.toml",
    ] {
        let v = flexmc::model::vehicle::load(file).unwrap();
        let ctrl = v.control().unwrap().clone();
        for order in [1, ctrl.pade_order] {
            let exact = LoopSystem::build(
                &v.condition(0).unwrap().with_control(&ctrl),
                DelayModel::Exact,
            )
            .unwrap();
            let (a1, left_out) = exact.closed_loop_pade_real(order).unwrap();
            let pade = LoopSystem::build(
                &v.condition(0).unwrap().with_control(&ctrl),
                DelayModel::Pade(order),
            )
            .unwrap();
            let a2 = pade.closed_loop_real().unwrap();
            assert_eq!(a1.nrows() + left_out.len(), a2.nrows(), "{file}");
            if file.contains("heavy-lift") {
                // Ten actuators on three loops, one delay and one lag each: seven
                // actuators' worth of Padé states are left out, and seven lag
                // coordinates are autonomous rows (only their diagonal, −1/τ_lag).
                assert_eq!(left_out.len(), 7 * order, "{file}");
                let lag_rate = -1.0 / ctrl.actuators[0].lag_s;
                let autonomous = (0..a1.nrows())
                    .filter(|&i| {
                        a1[(i, i)] == lag_rate
                            && (0..a1.ncols()).all(|j| j == i || a1[(i, j)] == 0.0)
                    })
                    .count();
                assert_eq!(autonomous, 7, "{file}");
            }
            let e2 = flexmc::test_support::eigenvalues(&a2).unwrap();
            // A Padé-mode system has no delays left; from it the same function can
            // only separate first-order blocks the loops cannot reach (order-1 Padé
            // blocks are such; the lags follow a Padé block, so are not), and the
            // spectrum stays the same. Above order 1 it is the matrix itself.
            let (a3, out3) = pade.closed_loop_pade_real(order).unwrap();
            assert!(out3.is_empty());
            if order > 1 {
                let diff = (&a3 - &a2).amax();
                assert!(diff <= 1e-12 * a2.amax(), "{file}: {diff:e}");
            }
            for (label, a, out) in [("exact", a1, left_out), ("pade", a3, out3)] {
                let mut e1 = flexmc::test_support::eigenvalues(&a).unwrap();
                e1.extend(out);
                // Isolated eigenvalues are well conditioned and must agree to
                // round-off; members of a cluster (ten identical actuator Padé blocks
                // put a k-fold eigenvalue at −2N/τ; at order 1 with τ_lag = τ/2 each
                // lag makes it a 2×2 Jordan block) move by up to ε^(1/k).
                let (worst_isolated, worst) = spectrum_distance(&e1, &e2);
                println!(
                    "{file} Padé order {order}, from the {label} system: worst eigenvalue \
                     difference {worst_isolated:.2e} (isolated), {worst:.2e} (all)"
                );
                assert!(worst_isolated < 1e-10, "{file}: {worst_isolated}");
                assert!(worst < 1e-7, "{file}: {worst}");
            }
        }
    }
}

#[test]
fn greensite_nominal_margins_meet_heritage_criteria() {
    let v = greensite();
    let ctrl = greensite_control(&v);
    let r = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    assert!(r.eigen.stable);
    for l in &r.loops {
        let c = &l.classical;
        assert!(
            c.gm_low_db.unwrap() >= 6.0
                && c.gm_high_db.unwrap() >= 6.0
                && c.pm_deg.unwrap() >= 30.0,
            "{c:?}"
        );
    }
    for m in r.modes.iter().filter(|m| m.class != ModeClass::NotCoupled) {
        assert!(
            m.class == ModeClass::GainStabilized || m.class == ModeClass::PhaseStabilized,
            "{m:?}"
        );
    }
    // Pitch and yaw agree by symmetry.
    let (p, y) = (&r.loops[0].classical, &r.loops[1].classical);
    assert!((p.pm_deg.unwrap() - y.pm_deg.unwrap()).abs() < 1e-6);
    assert!((p.gm_high_db.unwrap() - y.gm_high_db.unwrap()).abs() < 1e-6);
}

fn greensite_text() -> String {
    std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap()
}

/// A bad `[control]` is refused when the vehicle is validated, naming the field.
fn control_error(text: &str) -> String {
    let def = parse_toml(text, "g.toml").unwrap();
    Vehicle::new(def, "g.toml").unwrap_err().to_string()
}

#[test]
fn bad_control_input_is_rejected_clearly() {
    let g = greensite_text();
    let singular = g.replace("mix = { yaw = -1.0 }", "mix = { pitch = -1.0 }");
    let e = control_error(&singular);
    assert!(e.contains("singular mixing matrix"), "{e}");
    let no_sensor = g.replacen(
        "attitude = [{ sensor = \"ins\" }]\nrate = [{ sensor = \"rg\" }]",
        "attitude = []\nrate = []",
        1,
    );
    let e = control_error(&no_sensor);
    assert!(
        e.contains("control.loops[pitch]") && e.contains("no sensor"),
        "{e}"
    );
    let unstable = g.replacen("command_filter = [{ type = \"notch\", freq_hz = 3.03, damping_num = 0.005, damping_den = 0.5 }]", "command_filter = [{ type = \"tf\", num = [1.0], den = [1.0, -2.0] }]", 1);
    let e = control_error(&unstable);
    assert!(
        e.contains("control.loops[pitch].command_filter[0]") && e.contains("unstable filter"),
        "{e}"
    );
    let delay = g.replacen("delay_s = 0.02", "delay_s = -0.02", 1);
    let e = control_error(&delay);
    assert!(
        e.contains("control.loops[pitch].delay_s") && e.contains("negative"),
        "{e}"
    );
    let wrong_kind = g.replacen(
        "rate = [{ sensor = \"rg\" }]",
        "rate = [{ sensor = \"ins\" }]",
        1,
    );
    let e = control_error(&wrong_kind);
    assert!(
        e.contains("rate[0].sensor") && e.contains("RateGyro"),
        "{e}"
    );
    let hinge = g.replacen("hinge = \"pitch\"", "hinge = \"roll\"", 1);
    let e = control_error(&hinge);
    assert!(
        e.contains("no effector hinge 'engine.roll'") && e.contains("engine.pitch"),
        "{e}"
    );
}

#[test]
fn breaking_at_actuators_matches_axes_for_one_to_one_mixing() {
    // Greensite mixes each axis to exactly one actuator (coefficient −1 on both), so
    // the loop broken at the actuator command is the same loop.
    let v = greensite();
    let ctrl = greensite_control(&v);
    let a = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    let b = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Actuators,
        &GridOptions::default(),
    )
    .unwrap();
    assert_eq!(b.loops[0].loop_name, "engine_pitch");
    for (x, y) in a.loops.iter().zip(&b.loops) {
        assert!((x.classical.pm_deg.unwrap() - y.classical.pm_deg.unwrap()).abs() < 1e-6);
        assert!((x.classical.gm_low_db.unwrap() - y.classical.gm_low_db.unwrap()).abs() < 1e-6);
        assert!((x.disk.alpha - y.disk.alpha).abs() < 1e-9);
    }
}

/// Seeded size sweep up to 300 states: random lightly damped modal systems with
/// rigid-body double integrators (defective, no eigenvector basis), rotated by a
/// random orthogonal matrix so nothing is diagonal: the Schur kernel equals a dense
/// complex solve to 1e-9 and the Schur factors reconstruct A.
/// A block-structured A in a random orthogonal basis, with random 3-input B and
/// 4-output C: (A, B, C, the Lti).
fn hide_in_random_basis(
    a: DMatrix<f64>,
    rng: &mut rand::rngs::StdRng,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, Lti) {
    use rand::RngExt;
    let n = a.nrows();
    let q = DMatrix::<f64>::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q();
    let a = &q * a * q.transpose();
    let b = DMatrix::<f64>::from_fn(n, 3, |_, _| rng.random_range(-1.0..1.0));
    let c = DMatrix::<f64>::from_fn(4, n, |_, _| rng.random_range(-1.0..1.0));
    let sys = Lti {
        a: a.clone(),
        b: b.clone(),
        c: c.clone(),
        d: DMatrix::zeros(4, 3),
    };
    (a, b, c, sys)
}

#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn schur_kernel_size_sweep_with_defective_blocks() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261214);
    for &n in &[10usize, 60, 150, 300] {
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut i = 0;
        // Two double integrators (Jordan blocks at 0), then damped pairs.
        for _ in 0..2 {
            a[(i, i + 1)] = 1.0;
            i += 2;
        }
        while i + 1 < n {
            let wn: f64 = 2.0 * std::f64::consts::PI * 10f64.powf(rng.random_range(-1.5..1.7));
            let z: f64 = 10f64.powf(rng.random_range(-3.0..-0.5));
            a[(i, i + 1)] = 1.0;
            a[(i + 1, i)] = -wn * wn;
            a[(i + 1, i + 1)] = -2.0 * z * wn;
            i += 2;
        }
        if i < n {
            a[(i, i)] = -1.0;
        }
        let (a, b, c, sys) = hide_in_random_basis(a, &mut rng);
        let k = Kernel::new(&sys).unwrap();
        let (qs, ts) = nalgebra::linalg::Schur::try_new(a.clone(), 1e-14, 10_000)
            .unwrap()
            .unpack();
        let recon = (&qs * ts * qs.transpose() - &a).abs().max() / a.abs().max();
        assert!(recon < 1e-12, "n={n}: reconstruction {recon:e}");
        let mut worst: f64 = 0.0;
        for w in log_grid(0.05, 300.0, 60) {
            let fast = k.eval(w).unwrap();
            let lhs = DMatrix::<C>::identity(n, n) * C::new(0.0, w) - a.map(|x| C::new(x, 0.0));
            let direct =
                c.map(|x| C::new(x, 0.0)) * lhs.lu().solve(&b.map(|x| C::new(x, 0.0))).unwrap();
            let scale = direct.iter().map(|z| z.norm()).fold(0.0, f64::max);
            for (x, y) in fast.iter().zip(direct.iter()) {
                worst = worst.max((x - y).norm() / scale);
            }
        }
        println!("n = {n}: Schur kernel vs dense solve {worst:.2e}, reconstruction {recon:.2e}");
        assert!(worst < 1e-9, "n={n}: {worst:e}");
    }
}

/// The block-diagonal kernel (bdschur-style, pole residues) on seeded random systems
/// with two double integrators, a triple integrator, exactly repeated (semisimple)
/// pairs and separated modes, against a dense complex solve of (jωI − A).
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn block_diagonal_kernel_size_sweep_against_dense_solve() {
    use flexmc::test_support::BlockDiag;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261215);
    for &n in &[12usize, 60, 150, 300] {
        let mut a = DMatrix::<f64>::zeros(n, n);
        // Two double integrators and a triple integrator (Jordan blocks at 0).
        a[(0, 1)] = 1.0;
        a[(2, 3)] = 1.0;
        a[(4, 5)] = 1.0;
        a[(5, 6)] = 1.0;
        let mut i = 7;
        while i + 3 < n {
            let wn: f64 = 2.0 * std::f64::consts::PI * 10f64.powf(rng.random_range(-1.5..1.7));
            let z: f64 = 10f64.powf(rng.random_range(-3.0..-0.5));
            // Every other mode twice: an exactly repeated pair (pitch = yaw).
            let copies = if i % 4 == 3 { 2 } else { 1 };
            for _ in 0..copies {
                if i + 1 < n {
                    a[(i, i + 1)] = 1.0;
                    a[(i + 1, i)] = -wn * wn;
                    a[(i + 1, i + 1)] = -2.0 * z * wn;
                    i += 2;
                }
            }
        }
        while i < n {
            a[(i, i)] = -rng.random_range(0.5..50.0);
            i += 1;
        }
        let (a, b, c, sys) = hide_in_random_basis(a, &mut rng);
        let k = Kernel::new(&sys).unwrap();
        let bd = BlockDiag::new(&k).unwrap();
        let folded = bd.fold(&DMatrix::identity(4, 4), &DMatrix::identity(3, 3));
        let (mut worst, mut worst_schur, mut excess): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for w in log_grid(0.05, 300.0, 60) {
            let lhs = DMatrix::<C>::identity(n, n) * C::new(0.0, w) - a.map(|x| C::new(x, 0.0));
            let direct =
                c.map(|x| C::new(x, 0.0)) * lhs.lu().solve(&b.map(|x| C::new(x, 0.0))).unwrap();
            let scale = direct.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let rel =
                |m: &DMatrix<C>| (m - &direct).iter().map(|z| z.norm()).fold(0.0, f64::max) / scale;
            // Rows 3 and 1 alone, in that order.
            let mut sub = vec![C::new(0.0, 0.0); 6];
            assert!(folded.add_rows_into(w, C::new(1.0, 0.0), &[3, 1], &mut sub));
            let sub_err = (0..3)
                .map(|j| {
                    (sub[j] - direct[(3, j)])
                        .norm()
                        .max((sub[3 + j] - direct[(1, j)]).norm())
                })
                .fold(0.0, f64::max)
                / scale;
            let e = rel(&folded.eval(w).unwrap())
                .max(rel(&bd.eval_rows(w, &[0, 1, 2, 3]).unwrap()))
                .max(sub_err);
            let es = rel(&k.eval(w).unwrap());
            worst = worst.max(e);
            worst_schur = worst_schur.max(es);
            // As accurate as the Schur kernel, and within 1e-9 wherever that one is.
            excess = excess.max(e / (1e-9f64).max(2.0 * es));
        }
        println!(
            "n = {n}: vs dense solve: block-diagonal {worst:.2e}, Schur {worst_schur:.2e}; \
             clusters {:?}, max |X| {:.1}",
            bd.cluster_sizes(),
            bd.max_transform
        );
        assert!(excess <= 1.0, "n={n}: {worst:e} vs Schur {worst_schur:e}");
        // The rigid chains (2 + 2 + 3 states) stay together; the repeated pairs decouple.
        assert!(bd.cluster_sizes().iter().sum::<usize>() >= 7);
        assert!(bd.cluster_sizes().iter().sum::<usize>() <= 7 + n / 10);
    }
}

/// Mode coupling (each loop's drive of a mode's coordinate rates, every loop closed,
/// delays exact) against the definition evaluated with a dense complex solve of the
/// open system: a = (I − M Δ_c H_c Δ_a)⁻¹ M e_k, rates = H_mon Δ_a a.
#[test]
fn mode_coupling_matches_its_definition_by_dense_solve() {
    for file in ["heavy-lift-maxq", "fin-missile"] {
        let v = flexmc::model::vehicle::load(format!("dispersions/vehicles/{file}.toml")).unwrap();
        let ctrl = v.control().unwrap().clone();
        let sys = LoopSystem::build(
            &v.condition(0).unwrap().with_control(&ctrl),
            DelayModel::Exact,
        )
        .unwrap();
        assert!(sys.fast_loop(BreakAt::Axes).is_some(), "{file}");
        let o = &sys.open;
        let (n, nl, na) = (o.n_states(), sys.n_loops(), sys.n_actuators());
        let cx = |m: &DMatrix<f64>| m.map(|x| C::new(x, 0.0));
        let mut worst: f64 = 0.0;
        for f_hz in [0.3, 2.1, 7.7, 19.0] {
            let w = 2.0 * std::f64::consts::PI * f_hz;
            let lhs = DMatrix::<C>::identity(n, n) * C::new(0.0, w) - cx(&o.a);
            let h = cx(&o.c) * lhs.lu().solve(&cx(&o.b)).unwrap() + cx(&o.d);
            let dc: Vec<C> = sys
                .loop_delays_s
                .iter()
                .map(|t| C::from_polar(1.0, -w * t))
                .collect();
            let da: Vec<C> = sys
                .actuator_delays_s
                .iter()
                .map(|t| C::from_polar(1.0, -w * t))
                .collect();
            let m = cx(&sys.mixing);
            let hc = DMatrix::from_fn(nl, na, |i, j| dc[i] * h[(i, j)] * da[j]);
            let lu = (DMatrix::<C>::identity(na, na) - &m * hc).lu();
            // (got, want) for every monitor; errors relative to the largest coupling at
            // this frequency (a mode no loop drives has rates at round-off level).
            let mut pairs = Vec::new();
            for (mi, (_, _, rows)) in sys.monitors.iter().enumerate() {
                let got = sys.mode_coupling(w, BreakAt::Axes, mi).unwrap();
                let want: Vec<f64> = (0..nl)
                    .map(|k| {
                        let a = lu.solve(&m.column(k).into_owned()).unwrap();
                        rows.iter()
                            .map(|&r| (0..na).map(|j| h[(r, j)] * da[j] * a[j]).sum::<C>().norm())
                            .fold(0.0, f64::max)
                    })
                    .collect();
                pairs.extend(got.into_iter().zip(want));
            }
            let scale = pairs.iter().map(|p| p.1).fold(0.0, f64::max);
            assert!(scale > 0.0);
            for (g, want) in pairs {
                worst = worst.max((g - want).abs() / scale);
            }
        }
        println!("{file}: mode coupling vs dense definition, worst {worst:.2e} (of the largest)");
        assert!(worst < 1e-9, "{file}: {worst}");
    }
}

/// The multi-loop disk margin's branch and bound (σ̄ and μ only where the bounds
/// require) finds the grid maximum of μ that evaluating μ at every grid point finds.
#[test]
fn multiloop_disk_margin_search_matches_exhaustive_mu() {
    for file in ["heavy-lift-maxq", "fin-missile", "greensite-maxq"] {
        let v = flexmc::model::vehicle::load(format!("dispersions/vehicles/{file}.toml")).unwrap();
        let ctrl = v.control().unwrap().clone();
        let sys = LoopSystem::build(
            &v.condition(0).unwrap().with_control(&ctrl),
            DelayModel::Exact,
        )
        .unwrap();
        let grid = analysis_grid(&sys, &GridOptions::default()).unwrap();
        let mats: Vec<DMatrix<C>> = grid
            .iter()
            .map(|&w| sys.loop_matrix(w, BreakAt::Axes).unwrap())
            .collect();
        let n = sys.n_loops();
        let eye = DMatrix::<C>::identity(n, n);
        let (mut i_best, mut mu_best) = (0, 0.0);
        for (i, l) in mats.iter().enumerate() {
            let m = (&eye + l).try_inverse().unwrap() - &eye * C::new(0.5, 0.0);
            let mu = mu_upper(&m);
            if mu > mu_best {
                (i_best, mu_best) = (i, mu);
            }
        }
        let d =
            multiloop_disk_margin_with(|w| sys.loop_matrix(w, BreakAt::Axes), &grid, Some(&mats))
                .unwrap();
        let w = d.freq_hz * 2.0 * std::f64::consts::PI;
        println!(
            "{file}: exhaustive grid max mu {mu_best:.6} at {:.4} Hz; search 1/alpha {:.6} at {:.4} Hz",
            grid[i_best] / (2.0 * std::f64::consts::PI),
            1.0 / d.alpha,
            d.freq_hz
        );
        // Refined from the same grid point: no lower, and within its grid cell.
        assert!(1.0 / d.alpha >= mu_best * (1.0 - 1e-12), "{file}");
        assert!(w >= grid[i_best.saturating_sub(1)] && w <= grid[(i_best + 1).min(grid.len() - 1)]);
    }
}

/// Which loop drives which mode, on the heavy-lift vehicle (symmetric, decoupled
/// axes): pitch bending in the pitch loop only, yaw bending in yaw only, torsion in
/// roll only, and the axial modes — which the linear model leaves untouched by the
/// lateral loops (their couplings are round-off, 1e-12 and below) — in none.
#[test]
fn heavy_lift_modes_couple_into_their_own_axis_only() {
    let v = flexmc::model::vehicle::load("dispersions/vehicles/heavy-lift-maxq.toml").unwrap();
    let ctrl = v.control().unwrap().clone();
    let r = analyze(
        &v.condition(0).unwrap().with_control(&ctrl),
        BreakAt::Axes,
        &GridOptions::default(),
    )
    .unwrap();
    let mut counts = BTreeMap::new();
    for m in &r.modes {
        let coupled = m.class != ModeClass::NotCoupled;
        let family = m
            .mode
            .trim_end_matches(|c: char| c.is_ascii_digit())
            .to_string();
        let own = match family.as_str() {
            "bend_pitch" => m.loop_name == "pitch",
            "bend_yaw" => m.loop_name == "yaw",
            "torsion" => m.loop_name == "roll",
            "axial" => false,
            _ => continue, // slosh: lateral in both pitch and yaw
        };
        assert_eq!(coupled, own, "{} in {}: {}", m.mode, m.loop_name, m.class);
        *counts.entry(family).or_insert(0) += 1;
    }
    println!("{counts:?}");
    assert!(counts["axial"] >= 3 * 10 && counts["bend_pitch"] >= 3 * 10);
}

/// Every shipped vehicle and condition: the fast path is taken (it passed its own
/// check against the Schur kernel) and its loop matrices on the whole analysis grid,
/// 0.01–50 Hz, agree with a dense complex solve of (jωI − A) for the same loop matrix
/// to 1e-9 — as does the Schur kernel.
#[test]
fn shipped_vehicles_use_the_fast_kernel_and_it_matches_dense_solves() {
    for file in [
        "greensite-maxq",
        "fin-missile",
        "heavy-lift-liftoff",
        "heavy-lift-maxq",
        "heavy-lift-prestaging",
    ] {
        let v = load(format!("dispersions/vehicles/{file}.toml")).unwrap();
        let ctrl = v.control().unwrap().clone();
        let sys = LoopSystem::build(
            &v.condition(0).unwrap().with_control(&ctrl),
            DelayModel::Exact,
        )
        .unwrap();
        let fast = sys.fast_loop(BreakAt::Axes).expect("fast path rejected");
        let o = &sys.open;
        let (n, nl, na) = (o.n_states(), sys.n_loops(), sys.n_actuators());
        let grid = analysis_grid(&sys, &GridOptions::default()).unwrap();
        let (mut worst, mut worst_schur, mut vs_schur): (f64, f64, f64) = (0.0, 0.0, 0.0);
        // Every 7th grid point (a dense solve at 300 states costs ~1 ms), and both ends.
        let mut ws: Vec<f64> = grid.iter().step_by(7).copied().collect();
        ws.push(*grid.last().unwrap());
        for &w in &ws {
            let lhs = DMatrix::<C>::identity(n, n) * C::new(0.0, w) - o.a.map(|x| C::new(x, 0.0));
            let x = lhs.lu().solve(&o.b.map(|x| C::new(x, 0.0))).unwrap();
            let mut h = o.c.rows(0, nl).map(|x| C::new(x, 0.0)) * x
                + o.d.rows(0, nl).map(|x| C::new(x, 0.0));
            for i in 0..nl {
                for j in 0..na {
                    h[(i, j)] *=
                        C::from_polar(1.0, -w * (sys.loop_delays_s[i] + sys.actuator_delays_s[j]));
                }
            }
            let direct = -(h * sys.mixing.map(|x| C::new(x, 0.0)));
            let got = fast.eval(w).unwrap();
            let schur = sys.loop_matrix_schur(w, BreakAt::Axes).unwrap();
            let scale = direct.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let rel = |a: &DMatrix<C>, b: &DMatrix<C>| {
                (a - b).iter().map(|z| z.norm()).fold(0.0, f64::max) / scale
            };
            worst = worst.max(rel(&got, &direct));
            worst_schur = worst_schur.max(rel(&schur, &direct));
            vs_schur = vs_schur.max(rel(&got, &schur));
        }
        println!(
            "{file}: n = {n}, 0.01–50 Hz: fast vs dense solve {worst:.2e}, Schur vs dense \
             {worst_schur:.2e}, fast vs Schur {vs_schur:.2e}; clusters {:?}",
            fast.clusters
        );
        assert!(worst <= 1e-9, "{file}: fast vs dense {worst:e}");
        assert!(
            worst_schur <= 1e-9,
            "{file}: Schur vs dense {worst_schur:e}"
        );
        assert!(vs_schur <= 1e-9, "{file}: fast vs Schur {vs_schur:e}");
    }
}

/// A type-2 loop (rigid axis under PD, L = K(1 + τs)/s²) starts on the negative real
/// axis at infinite gain: no gain reduction destabilizes it, so it has no low-frequency
/// gain margin (and no phase crossing at all); PM = atan(τω_c) at
/// ω_c² = (K²τ² + √(K⁴τ⁴ + 4K²))/2.
#[test]
fn type2_loop_has_no_low_frequency_gain_margin() {
    let (k, tau) = (4.0, 1.0);
    let l = |w: f64| {
        let s = C::new(0.0, w);
        Ok(k * (1.0 + tau * s) / (s * s))
    };
    let grid = log_grid(0.01, 100.0, 2000);
    let m = siso_margins(l, &grid, 1e-6).unwrap();
    // No phase crossing: both gain margins infinite (a value, not missing).
    assert_eq!(m.gm_low_db, Some(f64::INFINITY));
    assert_eq!(m.gm_high_db, Some(f64::INFINITY));
    assert_eq!(m.gm_any_db, Some(f64::INFINITY));
    let wc2 = 0.5 * (k * k * tau * tau + (k.powi(4) * tau.powi(4) + 4.0 * k * k).sqrt());
    let pm = (tau * wc2.sqrt()).atan().to_degrees();
    assert!(
        (m.pm_deg.unwrap() - pm).abs() < 0.01,
        "{:?} vs {pm}",
        m.pm_deg
    );
}

/// Parlett–Reinsch balancing as textbooks write it (EISPACK `balanc` without the
/// permutations): rescale a dense copy row and column after every accepted factor.
fn balance_dense_reference(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut m = a.clone();
    let mut d = vec![1.0; n];
    for _ in 0..100 {
        let mut done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            while c < r / 2.0 {
                f *= 2.0;
                c *= 4.0;
            }
            while c > r * 2.0 {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * s {
                done = false;
                d[i] *= f;
                for j in 0..n {
                    m[(j, i)] *= f;
                    m[(i, j)] /= f;
                }
            }
        }
        if done {
            break;
        }
    }
    d
}

/// The sparse balancing sweep gives the dense textbook sweep's scalings bit for bit on
/// sparse matrices whose entries span twenty decades, and it reduces the norm.
#[test]
fn balancing_matches_the_dense_textbook_sweep() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261215);
    for &n in &[5usize, 40, 120, 263] {
        let a = DMatrix::<f64>::from_fn(n, n, |_, _| {
            if rng.random_range(0.0..1.0) < 0.25 {
                rng.random_range(-1.0..1.0) * 10f64.powf(rng.random_range(-10.0..10.0))
            } else {
                0.0
            }
        });
        let d = flexmc::test_support::balance_scaling(&a);
        assert_eq!(d, balance_dense_reference(&a), "n = {n}");
        let b = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[j] / d[i]);
        assert!(b.norm() <= a.norm(), "n = {n}: {} > {}", b.norm(), a.norm());
        assert!(d.iter().any(|&x| x != 1.0), "n = {n}: nothing balanced");
    }
}

/// Block swaps of a real Schur form (dlaexc) for every size pair (1,1), (1,2), (2,1),
/// (2,2): the orthogonal transformation, tracked through Bᵗ = Qᵀ I, reconstructs the
/// original T to 1e-13, keeps T quasi-triangular, and exchanges the eigenvalues.
#[test]
fn real_schur_block_swaps_reconstruct_and_exchange_eigenvalues() {
    use flexmc::test_support::{block_sizes, SchurParts};
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let eig = |t: &DMatrix<f64>, j: usize, k: usize| -> (f64, f64) {
        if k == 1 {
            (t[(j, j)], 0.0)
        } else {
            let (a, b, c, d) = (t[(j, j)], t[(j, j + 1)], t[(j + 1, j)], t[(j + 1, j + 1)]);
            (
                0.5 * (a + d),
                (-(0.25 * (a - d) * (a - d) + b * c)).max(0.0).sqrt(),
            )
        }
    };
    for (n1, n2) in [(1, 1), (1, 2), (2, 1), (2, 2)] {
        for trial in 0..20 {
            // [pre block, n1 block, n2 block, post block] with random couplings.
            let sizes = [2usize, n1, n2, 1];
            let n: usize = sizes.iter().sum();
            let mut t = DMatrix::<f64>::zeros(n, n);
            let mut j = 0;
            for &k in &sizes {
                let re: f64 = rng.random_range(-5.0..5.0);
                if k == 1 {
                    t[(j, j)] = re;
                } else {
                    let im: f64 = rng.random_range(0.1..5.0);
                    let r: f64 = rng.random_range(0.3..3.0);
                    t[(j, j)] = re;
                    t[(j + 1, j + 1)] = re;
                    t[(j, j + 1)] = im * r;
                    t[(j + 1, j)] = -im / r;
                }
                for c in j + k..n {
                    for r in 0..j + k {
                        t[(r, c)] = rng.random_range(-2.0..2.0);
                    }
                }
                j += k;
            }
            let t0 = t.clone();
            let mut bt = DMatrix::<f64>::identity(n, n);
            let mut ct = DMatrix::<f64>::identity(n, n);
            let (e1, e2) = (eig(&t0, 2, n1), eig(&t0, 2 + n1, n2));
            let ok = SchurParts {
                t: &mut t,
                bt: &mut bt,
                ct: &mut ct,
            }
            .swap(2, n1, n2);
            assert!(ok, "({n1},{n2}) trial {trial}: swap refused");
            // bt = Qᵀ, ct = Q: Q T Qᵀ = T0.
            let q = bt.transpose();
            let recon = (&q * &t * q.transpose() - &t0).abs().max() / t0.abs().max();
            assert!(recon < 1e-13, "({n1},{n2}) trial {trial}: {recon:e}");
            assert!((&ct - &q).abs().max() < 1e-14);
            assert_eq!(
                block_sizes(&t),
                vec![2, n2, n1, 1],
                "({n1},{n2}) trial {trial}"
            );
            let (f1, f2) = (eig(&t, 2, n2), eig(&t, 2 + n2, n1));
            for (a, b) in [(e2, f1), (e1, f2)] {
                assert!(
                    (a.0 - b.0).abs() + (a.1 - b.1).abs() < 1e-12,
                    "{a:?} vs {b:?}"
                );
            }
        }
    }
}

/// Strongly connected components against a brute-force transitive closure (i and j
/// share a component iff each reaches the other), and their order makes the permuted
/// matrix block upper triangular.
#[test]
fn strong_components_match_reachability_and_triangularize() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for &(n, density) in &[(8usize, 0.15), (40, 0.05), (120, 0.02), (120, 0.2)] {
        let a = DMatrix::<f64>::from_fn(n, n, |_, _| {
            if rng.random_range(0.0..1.0) < density {
                rng.random_range(-1.0..1.0)
            } else {
                0.0
            }
        });
        let comps = flexmc::test_support::strong_components(&a);
        // reach[i][j]: a path from state j to state i (j drives i) of length ≥ 0.
        let mut reach = vec![vec![false; n]; n];
        for i in 0..n {
            reach[i][i] = true;
            for j in 0..n {
                if a[(i, j)] != 0.0 {
                    reach[i][j] = true;
                }
            }
        }
        for k in 0..n {
            for i in 0..n {
                if reach[i][k] {
                    for j in 0..n {
                        if reach[k][j] {
                            reach[i][j] = true;
                        }
                    }
                }
            }
        }
        let mut comp_of = vec![usize::MAX; n];
        for (c, members) in comps.iter().enumerate() {
            for &i in members {
                assert_eq!(comp_of[i], usize::MAX, "state {i} in two components");
                comp_of[i] = c;
            }
        }
        for i in 0..n {
            for j in 0..n {
                let same = reach[i][j] && reach[j][i];
                assert_eq!(same, comp_of[i] == comp_of[j], "n = {n}: ({i}, {j})");
                // Block upper triangular: a nonzero a_ij never lies below the blocks.
                if a[(i, j)] != 0.0 {
                    assert!(
                        comp_of[i] <= comp_of[j],
                        "n = {n}: a[{i},{j}] below the blocks"
                    );
                }
            }
        }
    }
}

/// The structured real Schur form (permutation by components, Hessenberg, double-shift
/// QR, Q never formed) on seeded block-triangular systems hidden by a random
/// permutation, with exact integrators: with B = C = I the carried factors are Qᵀ
/// and Q — orthogonal to 1e-13 and reconstructing A to 1e-13; T is quasi-triangular
/// with standard 2×2 blocks; its eigenvalues are faer's, and the integrators' zeros are
/// exactly zero.
#[test]
fn structured_schur_reconstructs_and_keeps_exact_zeros() {
    use flexmc::test_support::schur;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    for &n in &[6usize, 30, 90, 211] {
        // Diagonal blocks: dense random ones, integrators (zero diagonal) and damped
        // pairs; couplings only above the block diagonal.
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut starts = Vec::new();
        let mut i = 0;
        let mut integrators = 0;
        while i < n {
            let kind = rng.random_range(0..3);
            let size = match kind {
                0 => rng.random_range(3..=20).min(n - i),
                1 => 1,
                _ => 2.min(n - i),
            };
            // A damped pair of its own frequency (distinct eigenvalues, so faer's
            // unstructured QR is accurate enough to compare with).
            let (sigma, w, r0): (f64, f64, f64) = (
                rng.random_range(0.01..1.0),
                rng.random_range(0.5..40.0),
                rng.random_range(0.2..5.0),
            );
            for r in i..i + size {
                for c in i..i + size {
                    a[(r, c)] = match kind {
                        0 => rng.random_range(-3.0..3.0),
                        1 => 0.0,
                        _ => [[-sigma, w * r0], [-w / r0, -sigma]][r - i][c - i],
                    };
                }
            }
            if kind == 1 {
                integrators += 1;
            }
            starts.push((i, size));
            i += size;
        }
        for &(s, k) in &starts {
            for c in s + k..n {
                for r in s..s + k {
                    if rng.random_range(0.0..1.0) < 0.3 {
                        a[(r, c)] = rng.random_range(-1.0..1.0);
                    }
                }
            }
        }
        // Hide the structure by a random permutation.
        let mut perm: Vec<usize> = (0..n).collect();
        for k in (1..n).rev() {
            perm.swap(k, rng.random_range(0..=k));
        }
        let a = DMatrix::from_fn(n, n, |i, j| a[(perm[i], perm[j])]);
        let id = DMatrix::<f64>::identity(n, n);
        let (t, qt, q) = schur(&a, &id, &id).unwrap();
        assert!((&qt.transpose() - &q).abs().max() < 1e-13);
        let orth = (q.transpose() * &q - &id).abs().max();
        let recon = (&q * &t * q.transpose() - &a).abs().max() / a.abs().max();
        assert!(
            orth < 1e-13 && recon < 1e-13,
            "n = {n}: orth {orth:e} recon {recon:e}"
        );
        let mut j = 0;
        let mut zeros = 0;
        let mut ours = Vec::new();
        while j < n {
            for r in j + 2..n {
                assert_eq!(t[(r, j)], 0.0, "n = {n}: T[{r},{j}]");
            }
            if j + 1 < n && t[(j + 1, j)] != 0.0 {
                let (p, bb, c, d) = (t[(j, j)], t[(j, j + 1)], t[(j + 1, j)], t[(j + 1, j + 1)]);
                assert!(p == d && bb * c < 0.0, "n = {n}: block at {j} not standard");
                let im = (bb.abs() * c.abs()).sqrt();
                ours.push(C::new(p, im));
                ours.push(C::new(p, -im));
                j += 2;
            } else {
                if t[(j, j)] == 0.0 {
                    zeros += 1;
                }
                ours.push(C::new(t[(j, j)], 0.0));
                j += 1;
            }
        }
        assert!(
            zeros >= integrators,
            "n = {n}: {zeros} exact zeros, {integrators} integrators"
        );
        let fa = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
        let mut theirs: Vec<C> = fa
            .eigenvalues()
            .unwrap()
            .iter()
            .map(|z| C::new(z.re, z.im))
            .collect();
        // Coupled integrators are a defective zero eigenvalue: faer's unstructured QR
        // spreads it into an ε^{1/k} star, ours stays exactly 0. Compare the counts
        // near 0 and the rest one by one.
        let scale = a.abs().max();
        let small = |z: &C| z.norm() <= 1e-3 * scale;
        let count = |v: &[C]| v.iter().filter(|z| small(z)).count();
        assert_eq!(count(&ours), count(&theirs), "n = {n}: eigenvalues near 0");
        let key = |z: &C| (z.re, z.im);
        ours.retain(|z| !small(z));
        theirs.retain(|z| !small(z));
        ours.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
        theirs.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
        for (x, y) in ours.iter().zip(&theirs) {
            assert!((x - y).norm() <= 1e-7 * scale, "n = {n}: {x} vs {y}");
        }
    }
}

/// Double-shift QR eigenvalues (no Schur vectors) of seeded matrices with a known
/// spectrum — damped pairs and real poles of distinct frequencies, hidden by a random
/// orthogonal similarity — to 1e-9 of the spectral scale, n up to 263.
#[test]
fn dense_eigenvalues_match_known_spectra() {
    use flexmc::test_support::eigenvalues_dense;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(13);
    for &n in &[1usize, 2, 5, 50, 220, 263] {
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut known = Vec::new();
        let mut i = 0;
        while i < n {
            if i + 1 < n && rng.random_range(0.0..1.0) < 0.7 {
                let wn: f64 = 10f64.powf(rng.random_range(-1.0..3.0));
                let z: f64 = 10f64.powf(rng.random_range(-3.0..-0.3));
                let (re, im) = (-z * wn, wn * (1.0 - z * z).sqrt());
                a[(i, i)] = re;
                a[(i + 1, i + 1)] = re;
                a[(i, i + 1)] = im;
                a[(i + 1, i)] = -im;
                known.push(C::new(re, im));
                known.push(C::new(re, -im));
                i += 2;
            } else {
                let p = -10f64.powf(rng.random_range(-1.0..3.0));
                a[(i, i)] = p;
                known.push(C::new(p, 0.0));
                i += 1;
            }
        }
        let q = DMatrix::<f64>::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0))
            .qr()
            .q();
        let a = &q * a * q.transpose();
        let mut got = eigenvalues_dense(&a).unwrap();
        assert_eq!(got.len(), n);
        let key = |z: &C| (z.re, z.im);
        got.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
        known.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
        let scale = known.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let worst = got
            .iter()
            .zip(&known)
            .map(|(x, y)| (x - y).norm())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9 * scale, "n = {n}: {worst:e} of {scale:e}");
    }
}

/// The loop seen at channel k with the other loops closed, against its definition:
/// break only channel k of the negative-feedback loop u = −L y and read the response
/// from an injection at k, −(injected → returned), with a dense inverse; for one to
/// five loops (closed forms up to three, LU above).
#[test]
fn single_loop_matches_breaking_one_channel() {
    use flexmc::frequency::loops::single_loop;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(14);
    for n in 1..=5usize {
        for _ in 0..20 {
            let l = DMatrix::<C>::from_fn(n, n, |_, _| {
                C::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0))
            });
            for k in 0..n {
                // Signals e (n): e = r − L e with r = e_k injected and channel k cut:
                // e_i = −Σ_j L_ij e_j for i ≠ k, e_k = 1 → solve for the others, the
                // return at k is −Σ_j L_kj e_j and L_k = −return.
                let o: Vec<usize> = (0..n).filter(|&i| i != k).collect();
                let direct = if o.is_empty() {
                    l[(0, 0)]
                } else {
                    let a = DMatrix::from_fn(o.len(), o.len(), |i, j| {
                        l[(o[i], o[j])]
                            + if i == j {
                                C::new(1.0, 0.0)
                            } else {
                                C::new(0.0, 0.0)
                            }
                    });
                    let rhs = DMatrix::from_fn(o.len(), 1, |i, _| -l[(o[i], k)]);
                    let eo = a.try_inverse().unwrap() * rhs;
                    let ret: C =
                        -(l[(k, k)] + (0..o.len()).map(|j| l[(k, o[j])] * eo[(j, 0)]).sum::<C>());
                    -ret
                };
                let got = single_loop(&l, k).unwrap();
                assert!(
                    (got - direct).norm() <= 1e-12 * (1.0 + direct.norm()),
                    "n = {n}, k = {k}"
                );
            }
        }
    }
}

/// σ̄ by Jacobi rotations of MᴴM against nalgebra's SVD, 1×1 to 10×10 complex
/// matrices (including rank-deficient ones), to 1e-13 relative.
#[test]
fn largest_singular_value_matches_svd() {
    use flexmc::frequency::margins::sigma_max;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(15);
    for n in 1..=10usize {
        for trial in 0..20 {
            let mut m = DMatrix::<C>::from_fn(n, n, |_, _| {
                C::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))
            });
            if trial % 5 == 0 && n > 1 {
                // Rank one.
                let u =
                    DMatrix::<C>::from_fn(n, 1, |_, _| C::new(rng.random_range(-1.0..1.0), 0.5));
                let v =
                    DMatrix::<C>::from_fn(1, n, |_, _| C::new(0.3, rng.random_range(-1.0..1.0)));
                m = u * v;
            }
            let want = m.singular_values().max();
            let got = sigma_max(&m);
            assert!(
                (got - want).abs() <= 1e-13 * want,
                "n = {n}: {got} vs {want}"
            );
        }
    }
}

/// σ̄ by nalgebra's SVD (independent of flexmc's Jacobi σ̄).
fn svd_sigma(m: &DMatrix<C>, d: &[f64]) -> f64 {
    let n = m.nrows();
    let s = DMatrix::from_fn(n, n, |i, j| m[(i, j)] * (d[i] - d[j]).exp());
    s.singular_values().max()
}

/// Golden-section minimum of a convex function on [a, b] (100 iterations: the
/// bracket shrinks to 1e-19 of its width).
fn golden(mut f: impl FnMut(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..100 {
        if f1 < f2 {
            b = x2;
            (x2, f2) = (x1, f1);
            x1 = b - r * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            (x1, f1) = (x2, f2);
            x2 = a + r * (b - a);
            f2 = f(x2);
        }
    }
    f1.min(f2)
}

/// μ's upper bound min_D σ̄(D M D⁻¹) (three scalar blocks) against a reference
/// written here: σ̄(e^d M e^−d) is convex in d (Sezginer & Overton 1990), so nested
/// golden sections over (d1, d2) ∈ [−25, 25]² find its minimum, with σ̄ from nalgebra's
/// SVD. 150 seeded random complex 3×3 matrices: a third dense, a third with loop 0
/// weakly coupled to the others (1e-3: the optimum on a ridge of repeated σ̄, where a
/// plain coordinate search crawled for 36,000 steps on dispersed heavy-lift loops),
/// a third one-way coupled (lower triangle 1e-7: the infimum only as d → ∞). Agreement
/// to 1e-9 relative, never more than 1e-12 below the reference (it is an upper bound
/// of the same minimum); 2×2 matrices against the 1-D minimum likewise.
#[test]
fn mu_upper_bound_matches_a_convex_reference_search() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261218);
    let mut worst: f64 = 0.0;
    for k in 0..150 {
        let mut m = DMatrix::from_fn(3, 3, |_, _| {
            C::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
        });
        match k % 3 {
            1 => {
                for j in 1..3 {
                    m[(0, j)] *= 1e-3;
                    m[(j, 0)] *= 1e-3;
                }
            }
            2 => {
                for i in 0..3 {
                    for j in 0..i {
                        m[(i, j)] *= 1e-7;
                    }
                }
            }
            _ => {}
        }
        let reference = golden(
            |d1| golden(|d2| svd_sigma(&m, &[0.0, d1, d2]), -25.0, 25.0),
            -25.0,
            25.0,
        );
        let mu = mu_upper(&m);
        let rel = (mu - reference) / reference;
        assert!(
            rel < 1e-9 && rel > -1e-12,
            "matrix {k}: mu {mu:e} vs {reference:e} ({rel:e})"
        );
        worst = worst.max(rel.abs());
    }
    for _ in 0..50 {
        let m = DMatrix::from_fn(2, 2, |_, _| {
            C::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
        });
        let reference = golden(|d1| svd_sigma(&m, &[0.0, d1]), -25.0, 25.0);
        let rel = (mu_upper(&m) - reference) / reference;
        assert!(rel < 1e-9 && rel > -1e-12, "2x2: {rel:e}");
        worst = worst.max(rel.abs());
    }
    println!(
        "mu upper bound vs the nested golden reference: worst relative difference {worst:.2e}"
    );
}
