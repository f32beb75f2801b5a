//! Convergence of a mean under Sobol' sampling against plain random sampling: the
//! Greensite pitch phase margin (a smooth metric of a shipped study), its mean over the
//! first N points for N = 2^7 … 2^13, RMS error over eight independent scrambles /
//! seeds against a 2^20-point (1,048,576) scrambled Sobol' reference, and the fitted
//! slope of log error against log N (random sampling's is −½). Not a CI test: the
//! reference takes about a quarter of an hour on two cores.
//!
//! `cargo bench --bench sobol_convergence` (FLEXMC_SOBOL_REF_LOG2 sets the reference
//! size, default 20).

use rayon::prelude::*;

use flexmc::schema::dispersion::Scheme;
use flexmc::study::dispersion::Sampler;
use flexmc::study::evaluate::Evaluator;
use flexmc::Study;

const REPS: u64 = 8;
const MAX_LOG2: u32 = 13;

fn sampler(study: &Study, n: u64, seed: u64, scheme: Scheme) -> Sampler {
    let d = study.definition();
    Sampler::new(
        "bench",
        &study.vehicles[0].nominal,
        &d.dispersions,
        &d.correlations,
        n,
        seed,
        scheme,
    )
    .expect("the shipped study's sampler")
}

/// The pitch loop's phase margin of sample `id` of `s` (NaN without one).
fn pm_deg(ev: &Evaluator, study: &Study, s: &Sampler, id: u64) -> f64 {
    let draws = s.draws(id).expect("a dispersed sample");
    let r = ev.evaluate_draws(study, id, &draws);
    r.conditions
        .first()
        .and_then(|c| c.margins.as_ref())
        .and_then(|m| m.loops.iter().find(|l| l.loop_name == "pitch"))
        .and_then(|l| l.classical.pm_deg)
        .unwrap_or(f64::NAN)
}

fn values(ev: &Evaluator, study: &Study, s: &Sampler, n: u64) -> Vec<f64> {
    (1..=n)
        .into_par_iter()
        .map(|id| pm_deg(ev, study, s, id))
        .collect()
}

fn fit_slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    sxy / sxx
}

fn main() {
    let ref_log2: u32 = std::env::var("FLEXMC_SOBOL_REF_LOG2")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let study =
        Study::load(std::path::Path::new("dispersions/greensite-maxq.toml")).expect("loads");
    let ev = Evaluator::new(&study, 1 << MAX_LOG2, 1).expect("evaluator");
    let t0 = std::time::Instant::now();
    let n_ref = 1u64 << ref_log2;
    let reference_values = values(
        &ev,
        &study,
        &sampler(&study, n_ref, 424_242, Scheme::Sobol),
        n_ref,
    );
    assert!(
        reference_values.iter().all(|v| v.is_finite()),
        "every sample has a phase margin"
    );
    let reference = reference_values.iter().sum::<f64>() / n_ref as f64;
    println!("reference: mean pitch PM over {n_ref} scrambled Sobol' points = {reference:.8} deg ({:.0} s)", t0.elapsed().as_secs_f64());
    let sizes: Vec<u32> = (7..=MAX_LOG2).collect();
    let mut rms = [vec![0.0; sizes.len()], vec![0.0; sizes.len()]];
    for (k, scheme) in [Scheme::Random, Scheme::Sobol].into_iter().enumerate() {
        for rep in 0..REPS {
            let s = sampler(&study, 1 << MAX_LOG2, 9_000 + 17 * rep + k as u64, scheme);
            let v = values(&ev, &study, &s, 1 << MAX_LOG2);
            for (j, &m) in sizes.iter().enumerate() {
                let n = 1usize << m;
                let mean = v[..n].iter().sum::<f64>() / n as f64;
                rms[k][j] += (mean - reference).powi(2) / REPS as f64;
            }
        }
    }
    println!("{:>6} {:>14} {:>14}", "N", "random RMS", "Sobol' RMS");
    for (j, &m) in sizes.iter().enumerate() {
        println!(
            "{:>6} {:>14.3e} {:>14.3e}",
            1u64 << m,
            rms[0][j].sqrt(),
            rms[1][j].sqrt()
        );
    }
    let lx: Vec<f64> = sizes
        .iter()
        .map(|&m| m as f64 * std::f64::consts::LN_2)
        .collect();
    let slope = |k: usize| {
        fit_slope(
            &lx,
            &rms[k].iter().map(|e| 0.5 * e.ln()).collect::<Vec<_>>(),
        )
    };
    println!(
        "slope of log RMS error against log N: random {:.3}, Sobol' {:.3} ({:.0} s in all)",
        slope(0),
        slope(1),
        t0.elapsed().as_secs_f64()
    );
}
