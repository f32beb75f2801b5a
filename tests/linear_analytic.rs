//! Analytic facts of the rigid and aero-unstable vehicle (docs/theory.md, planar equations; docs/reference-vehicles.md) against
//! the assembled model. The classical formulas are the paper's model, so these checks
//! run at `paper` fidelity (at `exact` the nozzle's pendulum term in the thrust field
//! shifts them; `tests/linear_planar.rs` checks that term).

mod common;

use common::*;
use flexmc::dynamics::linear::{assemble, LinearModel, LinearOptions};
use flexmc::frequency::response::{poles, state_response};
use flexmc::model::vehicle::*;
use flexmc::schema::vehicle::*;
use nalgebra::Complex;

type C = Complex<f64>;

/// The vehicle at the paper's fidelity.
fn paper(mut def: VehicleFile) -> VehicleFile {
    def.model.fidelity = flexmc::schema::vehicle::Fidelity::Paper;
    def
}

/// θ_axis / δ_hinge for a torque on that hinge: the ratio of two responses to the
/// same input equals the response to a prescribed gimbal angle.
fn ratio(m: &LinearModel, state: &str, hinge: &str, w: f64) -> C {
    let s = m.state_index(state).unwrap();
    let d = m.state_index(&format!("{hinge}_rad")).unwrap();
    let u = m.input_index(&format!("{hinge}_torque_n_m")).unwrap();
    let g = state_response(m, &[s, d], w).unwrap();
    g[(0, u)] / g[(1, u)]
}

const T: f64 = 2.0e6;
const LC: f64 = 11.0;
const J: f64 = 4.0e6;

#[test]
fn rigid_vehicle_massless_nozzle_is_double_integrator() {
    // θ/δ = −T l_c / (J s²) (sign: +δ about +y tilts the thrust up at the tail, nose down).
    let v = build(rigid(80_000.0, J, LC, 1e-6, 0.5, 1e-6, T));
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    for w in [0.05, 0.7, 3.0, 40.0] {
        let s = C::new(0.0, w);
        let expect = -T * LC / (v.j_total[(1, 1)] * s * s);
        let got = ratio(&m, "pitch_rad", "n1_pitch", w);
        assert!(
            (got - expect).norm() / expect.norm() < 1e-9,
            "w={w}: {got} vs {expect}"
        );
    }
    // J_T with a negligible nozzle is the base inertia.
    assert!((v.j_total[(1, 1)] - J).abs() / J < 1e-9);
}

#[test]
fn tail_wags_dog_zero_pair() {
    let (m_e, l_e, i_e_cm) = (1500.0, 1.2, 1800.0);
    let v = build(paper(rigid(80_000.0, J, LC, m_e, l_e, i_e_cm, T)));
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let l_c = -v.effectors[0].r_g.x; // gimbal aft of the integrated CM
    let i_e = i_e_cm + m_e * l_e * l_e; // about the gimbal
    let c = i_e + m_e * l_e * l_c;
    let w_twd = (T * l_c / c).sqrt();
    // Exact transfer function θ/δ = −(T l_c + c s²)/(J_T s²).
    for w in [0.1, 1.0, 10.0, w_twd * 0.97, 60.0] {
        let s = C::new(0.0, w);
        let expect = -(T * l_c + c * s * s) / (v.j_total[(1, 1)] * s * s);
        let got = ratio(&m, "pitch_rad", "n1_pitch", w);
        assert!(
            (got - expect).norm() / expect.norm() < 1e-9,
            "w={w}: {got} vs {expect}"
        );
    }
    // The zero pair sits on the jω axis at ω_twd² = T l_c/(I_E + m_E l_E l_c).
    let at = ratio(&m, "pitch_rad", "n1_pitch", w_twd).norm();
    let near = ratio(&m, "pitch_rad", "n1_pitch", 0.5 * w_twd).norm();
    println!("ω_twd = {w_twd:.4} rad/s, |θ/δ| there {at:.3e} vs {near:.3e} at half");
    assert!(at < 1e-9 * near);
}

#[test]
fn aero_unstable_poles_at_plus_minus_sqrt_mu_alpha() {
    let n_alpha = 1.2e6;
    let l_alpha = 9.0;
    let mut def = paper(rigid(80_000.0, J, LC, 1500.0, 1.2, 1800.0, T));
    // Angle-only aero so the drift (ż/V) term does not enter: τ_y = N_α l_α θ_y.
    let mut k_rr = [[0.0; 3]; 3];
    k_rr[1][1] = -n_alpha * l_alpha;
    k_rr[2][2] = -n_alpha * l_alpha;
    def.conditions[0].aero = Some(Aero {
        k_rr: Some(k_rr),
        moment_ref_m: Some([0.0, 0.0, 0.0]),
        ..Default::default()
    });
    // Put the base CM so the integrated CM sits at the moment reference.
    let v0 = build(def.clone());
    let shift = v0.cm_struct;
    def.base.cm_m = [-shift.x * v0.m_total / 80_000.0, 0.0, 0.0];
    let v = build(def);
    assert!(v.cm_struct.norm() < 1e-9);
    let jt = v.j_total[(1, 1)];
    let mu_a = n_alpha * l_alpha / jt;
    // Locked nozzle: pitch is J θ̈ = N_α l_α θ, poles ±√μ_α exactly.
    let locked = assemble(
        &v.condition(0).unwrap(),
        LinearOptions {
            lock_effectors: true,
        },
    )
    .unwrap();
    let p = poles(&locked).unwrap();
    let top = p[0];
    println!("largest pole {top} vs √μ_α = {}", mu_a.sqrt());
    assert!((top.re - mu_a.sqrt()).abs() < 1e-9 * mu_a.sqrt() && top.im.abs() < 1e-9);
    assert!(p
        .iter()
        .any(|z| (z.re + mu_a.sqrt()).abs() < 1e-9 && z.im.abs() < 1e-9));
    // Free nozzle: θ/δ = −(T l_c + c s²)/(J s² − N_α l_α).
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let l_c = -v.effectors[0].r_g.x;
    let c = 1800.0 + 1500.0 * 1.2 * 1.2 + 1500.0 * 1.2 * l_c;
    for w in [0.05, 1.0, 8.0] {
        let s = C::new(0.0, w);
        let expect = -(T * l_c + c * s * s) / (jt * s * s - n_alpha * l_alpha);
        let got = ratio(&m, "pitch_rad", "n1_pitch", w);
        assert!((got - expect).norm() / expect.norm() < 1e-9, "w={w}");
    }
}

/// The published Greensite poles (docs/reference-vehicles.md): aero-unstable +1.84 rad/s and first
/// bending at 18.9 rad/s. The comparison is with the published data alone: the
/// shipped file's assumed slosh mass is folded back into the base body (same totals),
/// and the nozzle is locked, as in the published rigid-plus-bending model.
#[test]
fn greensite_open_loop_poles() {
    let text = std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let mut def = parse_toml(&text, "greensite").unwrap();
    let s = def.slosh.remove(0);
    let (mb, xb) = (def.base.mass_kg, def.base.cm_m[0]);
    let m_new = mb + s.mass_kg;
    let x_new = (mb * xb + s.mass_kg * s.position_m[0]) / m_new;
    let add = mb * (xb - x_new).powi(2) + s.mass_kg * (s.position_m[0] - x_new).powi(2);
    def.base.mass_kg = m_new;
    def.base.cm_m[0] = x_new;
    def.base.inertia_kg_m2[1][1] += add;
    def.base.inertia_kg_m2[2][2] += add;
    let v = build(def);
    assert!((v.m_total - 7.38e4).abs() < 1e-6);
    assert!((v.j_total[(1, 1)] - 3.28e6).abs() < 1e-3);
    assert!((v.cm_struct.x - 9.84).abs() < 1e-9);
    let m = assemble(
        &v.condition(0).unwrap(),
        LinearOptions {
            lock_effectors: true,
        },
    )
    .unwrap();
    let p = poles(&m).unwrap();
    let aero = p[0];
    println!("Greensite poles (rad/s): {:?}", p);
    // The published +1.84 rad/s is √μ_α, the short-period value without the drift
    // term N_α ż/V. With drift, the rigid planar equations
    //   m ẇ = (m a + N_α) θ − N_α w/V,   I θ̈ = N_α l_α (θ − w/V)
    // have the characteristic cubic I m s³ + (I N_α/V) s² − N_α l_α m s + N_α l_α m a/V;
    // the model's pole must be its positive root.
    let (mm, ii, na, la, vel): (f64, f64, f64, f64, f64) =
        (7.38e4, 3.28e6, 1.0675942252165542e6, 10.39, 937.7);
    let a = 1.71e6 / mm;
    let mu_alpha = na * la / ii;
    // The file's N_α reproduces the published μ_α = 3.3818 (its 1.07e6 is rounded).
    assert!((mu_alpha - 3.3818).abs() < 1e-9, "μ_α = {mu_alpha}");
    assert!(
        (v.definition().conditions[0]
            .aero
            .as_ref()
            .unwrap()
            .cn_alpha
            .unwrap()
            * 8e5
            - na)
            .abs()
            < 1e-6
    );
    assert!((mu_alpha.sqrt() - 1.84).abs() / 1.84 < 1e-3);
    let cubic = |s: f64| {
        ii * mm * s.powi(3) + ii * na / vel * s * s - na * la * mm * s + na * la * mm * a / vel
    };
    let (mut lo, mut hi) = (1.0, 2.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cubic(lo) * cubic(mid) <= 0.0 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let root = 0.5 * (lo + hi);
    println!(
        "aero pole {:.6} rad/s; drift-free √μ_α {:.6}; classical cubic root {root:.6}",
        aero.re,
        mu_alpha.sqrt()
    );
    assert!(aero.im.abs() < 1e-9);
    assert!(
        (aero.re - root).abs() / root < 1e-9,
        "aero pole {} vs cubic root {root}",
        aero.re
    );
    let bend: Vec<_> = p.iter().filter(|z| z.im > 1.0).collect();
    assert_eq!(bend.len(), 2, "pitch and yaw bending");
    for b in bend {
        assert!(
            (b.norm() - 18.9).abs() / 18.9 < 1e-3,
            "bending pole |s| = {}",
            b.norm()
        );
        assert!((-b.re / b.norm() - 0.005).abs() < 1e-6);
    }
    // Without the drift term (angle-only aero, V → ∞) the pole is √μ_α = 1.839.
    let mut def2 = v.definition().clone();
    def2.conditions[0].velocity_m_s = 1e12;
    let v2 = build(def2);
    let p2 = poles(
        &assemble(
            &v2.condition(0).unwrap(),
            LinearOptions {
                lock_effectors: true,
            },
        )
        .unwrap(),
    )
    .unwrap();
    println!("with V → ∞: {:.6}", p2[0].re);
    assert!((p2[0].re - mu_alpha.sqrt()).abs() / mu_alpha.sqrt() < 1e-6);
    assert!((p2[0].re - 1.84).abs() / 1.84 < 1e-3);
}
