//! The worst-case search and the FORM design point against limit states solved in
//! closed form, and determinism whatever the thread count.

use flexmc::reliability::{design_point, worst_case, SearchSettings};
use flexmc::study::dispersion::norm_cdf;

fn settings() -> SearchSettings {
    SearchSettings {
        radius: 3.0,
        random_starts: 3,
        ..Default::default()
    }
}

/// g(ξ) = b − aᵀξ: on the ball ‖ξ‖ ≤ β its minimum is b − β‖a‖ at ξ = β a/‖a‖; its
/// design point is (b/‖a‖²) a, β_HL = b/‖a‖, P(fail) = Φ(−b/‖a‖) exactly.
#[test]
fn linear_limit_state_worst_case_and_design_point_match_their_closed_forms() {
    let a = [0.8, -1.5, 0.3, 0.0, 2.0];
    let b = 4.0;
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let g = |x: &[f64]| b - a.iter().zip(x).map(|(a, x)| a * x).sum::<f64>();
    let s = settings();
    let w = worst_case(5, g, &s);
    assert!(
        (w.value - (b - 3.0 * na)).abs() < 1e-6,
        "{} vs {}",
        w.value,
        b - 3.0 * na
    );
    for (x, ak) in w.xi.iter().zip(&a) {
        assert!((x - 3.0 * ak / na).abs() < 1e-5, "{:?}", w.xi);
    }
    assert!(w.on_radius(3.0));
    let p = design_point(5, g, std::slice::from_ref(&w.xi), 8.0, &s).expect("a design point");
    assert!(
        (p.beta - b / na).abs() < 1e-6,
        "beta {} vs {}",
        p.beta,
        b / na
    );
    assert!((p.pf - norm_cdf(-b / na)).abs() < 1e-9);
    for (al, ak) in p.alpha.iter().zip(&a) {
        assert!((al - ak / na).abs() < 1e-5, "{:?}", p.alpha);
    }
}

/// g(ξ) = 3 − ξ₁ − ξ₂²/2 (a limit state curving toward the origin): with s = ξ₂² on the
/// sphere of radius 3, g = 3 − √(9 − s) − s/2 is least at s = 8, g = −2, ξ = (1, ±√8);
/// the nearest failure point minimizes (3 − s/2)² + s: s = 4, ξ = (1, ±2), β = √5 —
/// not the 3 a linearization at the origin gives.
#[test]
fn curved_limit_state_worst_case_and_design_point_match_their_closed_forms() {
    let g = |x: &[f64]| 3.0 - x[0] - 0.5 * x[1] * x[1];
    let s = settings();
    let w = worst_case(3, g, &s);
    assert!((w.value + 2.0).abs() < 1e-6, "{}", w.value);
    assert!((w.xi[0] - 1.0).abs() < 1e-4 && (w.xi[1].abs() - 8f64.sqrt()).abs() < 1e-4);
    assert!(w.xi[2].abs() < 1e-4, "{:?}", w.xi);
    let p = design_point(3, g, std::slice::from_ref(&w.xi), 8.0, &s).expect("a design point");
    assert!((p.beta - 5f64.sqrt()).abs() < 1e-6, "beta {}", p.beta);
    assert!((p.xi[0] - 1.0).abs() < 1e-4 && (p.xi[1].abs() - 2.0).abs() < 1e-4);
}

/// When the nominal point fails (g(0) < 0), β is minus the distance to the nearest safe
/// point and P(fail) = Φ(−β) > 1/2: g = ξ₁ − 1 gives β = −1.
#[test]
fn a_failing_origin_gives_a_negative_reliability_index() {
    let g = |x: &[f64]| x[0] - 1.0;
    let p = design_point(2, g, &[], 8.0, &settings()).expect("a design point");
    assert!((p.beta + 1.0).abs() < 1e-6, "{}", p.beta);
    assert!((p.pf - norm_cdf(1.0)).abs() < 1e-6);
}

/// A point where g has no value (NaN: a rejected vehicle) is never the worst case.
#[test]
fn points_without_a_value_are_avoided() {
    let g = |x: &[f64]| if x[0] > 2.0 { f64::NAN } else { 1.0 - x[0] };
    let w = worst_case(2, g, &settings());
    assert!(
        w.value.is_finite() && (w.value + 1.0).abs() < 1e-3,
        "{}",
        w.value
    );
}

/// Starts run in parallel but are taken in order: the same result on 1 and 2 threads.
#[test]
fn the_search_is_the_same_on_one_and_two_threads() {
    let g = |x: &[f64]| 2.0 - x[0] * x[1] + 0.1 * (3.0 * x[2]).sin();
    let run = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        pool.install(|| {
            let w = worst_case(3, g, &settings());
            let p = design_point(3, g, std::slice::from_ref(&w.xi), 8.0, &settings()).unwrap();
            (
                w.xi.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                w.value.to_bits(),
                p.beta.to_bits(),
            )
        })
    };
    assert_eq!(run(1), run(2));
}
