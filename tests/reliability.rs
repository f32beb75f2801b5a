//! The worst-case search and the FORM design point against limit states solved in
//! closed form, determinism whatever the thread count, and on a shipped study against
//! a plain Monte Carlo ten times its cost.

mod common;

use flexmc::reliability::{design_point, study_worst_case, worst_case, SearchSettings, StudyLimit};
use flexmc::study::dispersion::norm_cdf;

fn settings() -> SearchSettings {
    SearchSettings {
        radius: 3.0,
        random_starts: 3,
        tolerance: 1e-8,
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

/// A search that runs out of evaluations says so: 12 evaluations per start cannot
/// converge in 5 dimensions.
#[test]
fn a_search_out_of_evaluations_reports_it() {
    let g = |x: &[f64]| 4.0 - x.iter().sum::<f64>();
    let s = SearchSettings {
        evaluations_per_start: 12,
        ..settings()
    };
    let w = worst_case(5, g, &s);
    assert!(w.converged.iter().all(|c| !*c), "{:?}", w.converged);
    let p = design_point(5, g, std::slice::from_ref(&w.xi), 8.0, &s);
    assert!(p.is_none_or(|p| !p.converged));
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

/// Greensite's rigid phase margin: the worst case within 3σ is at least as bad as the
/// worst of a 20,000-sample Monte Carlo restricted to the same ball (the samples whose
/// standard-normal point has ‖ξ‖ ≤ 3), found with at most 2,000 evaluations; the worst
/// point's value is reproduced by a fresh evaluator.
#[test]
#[ignore = "full tier: cargo test --release -- --include-ignored (.ci/run)"]
fn the_worst_case_within_3_sigma_is_at_least_as_bad_as_a_ten_times_larger_monte_carlo() {
    let dir = std::env::temp_dir().join(format!("flexmc-worst-mc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let study_path = "dispersions/greensite-maxq.toml";
    let (ok, _, err) = common::flexmc_run(&[
        study_path,
        "--samples",
        "20000",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let study = flexmc::Study::load(std::path::Path::new(study_path)).unwrap();
    let limit = StudyLimit::new(&study, Some("rigid phase margin")).unwrap();
    let ds = flexmc::dataset::integrity::Dataset::open(&dir, false).unwrap();
    let v = flexmc::stats::check::check(&ds, std::slice::from_ref(&limit.requirement)).unwrap();
    let ev = flexmc::Evaluator::new(&study, 20000, study.definition().seed).unwrap();
    let (mut inside, mut worst_mc) = (0, f64::INFINITY);
    for (id, x) in &v[0].samples {
        let xi = ev.sampler().normals(*id);
        if *id > 0 && xi.iter().map(|v| v * v).sum::<f64>() <= 9.0 {
            inside += 1;
            worst_mc = worst_mc.min(*x);
        }
    }
    // Five starts (the nominal and four random), at most 391 evaluations each.
    let settings = SearchSettings {
        evaluations_per_start: 390,
        ..Default::default()
    };
    let w = study_worst_case(&limit, &settings).unwrap();
    println!(
        "Monte Carlo: {inside} of 20000 samples within 3 sigma, worst PM {worst_mc}; search: {} in {} evaluations",
        w.worst_value, w.worst.evaluations
    );
    assert!(inside > 1000, "{inside}");
    assert!(w.worst.evaluations <= 2000, "{}", w.worst.evaluations);
    assert!(w.worst_value <= worst_mc, "{} > {worst_mc}", w.worst_value);
    assert_eq!(
        w.verified_value.map(f64::to_bits),
        Some(w.worst_value.to_bits())
    );
    let _ = std::fs::remove_dir_all(&dir);
}
