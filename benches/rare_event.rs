//! Subset simulation against plain Monte Carlo on a margin failure near 1e-3: the
//! Greensite phase margin below 30.5° (its 1000-sample study has 2 below). Not a CI
//! test: 200,000 plain samples take minutes.
//!
//! `cargo bench --bench rare_event` (FLEXMC_RARE_MC sets the plain sample count).

use rand::RngExt;
use rayon::prelude::*;

use flexmc::reliability::{subset_simulation, StudyLimit, SubsetSettings};
use flexmc::study::dispersion::{norm_quantile, sample_rng};

const PM_LIMIT_DEG: f64 = 30.5;

fn main() {
    let n_mc: u64 = std::env::var("FLEXMC_RARE_MC")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200_000);
    let study = flexmc::Study::load(std::path::Path::new("dispersions/greensite-maxq.toml"))
        .expect("the shipped study loads");
    let limit = StudyLimit::new(&study, Some("rigid phase margin")).expect("its requirement");
    let d = limit.dims();
    let g = |x: &[f64]| {
        limit
            .value_of(&limit.result(x))
            .map_or(f64::NAN, |v| v - PM_LIMIT_DEG)
    };
    let t0 = std::time::Instant::now();
    let s = subset_simulation(d, g, &SubsetSettings::default()).expect("settings");
    let ts = t0.elapsed().as_secs_f64();
    // Nine more seeds: the spread of single runs against their stated CoV.
    let runs: Vec<f64> = std::iter::once(s.probability)
        .chain((2..=10).map(|seed| {
            let set = SubsetSettings {
                seed,
                ..Default::default()
            };
            subset_simulation(d, g, &set).expect("settings").probability
        }))
        .collect();
    let m = runs.iter().sum::<f64>() / runs.len() as f64;
    let sd = (runs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (runs.len() - 1) as f64).sqrt();
    let t0 = std::time::Instant::now();
    // Plain Monte Carlo in the same space: independent standard normals per sample.
    let fails: u64 = (0..n_mc)
        .into_par_iter()
        .map(|i| {
            let mut r = sample_rng(0xB0A7_0000_0000_0001, i + 1);
            let xi: Vec<f64> = (0..d)
                .map(|_| loop {
                    let u: f64 = r.random();
                    if u > 0.0 {
                        break norm_quantile(u);
                    }
                })
                .collect();
            let v = g(&xi);
            u64::from(v.is_nan() || v <= 0.0)
        })
        .sum();
    let tm = t0.elapsed().as_secs_f64();
    let p = fails as f64 / n_mc as f64;
    let se = (p * (1.0 - p) / n_mc as f64).sqrt();
    let z = (s.probability - p) / (se * se + (s.probability * s.cov).powi(2)).sqrt();
    println!("P(PM < {PM_LIMIT_DEG} deg), Greensite max-q, {d} dispersions:");
    println!(
        "  subset simulation: {:.4e} (CoV {:.3}), {} evaluations in {ts:.1} s",
        s.probability, s.cov, s.evaluations
    );
    println!(
        "  plain Monte Carlo: {p:.4e} (CoV {:.3}), {fails} of {n_mc} in {tm:.1} s",
        se / p
    );
    println!(
        "  difference {:.2} combined standard deviations; subset used {:.2} % of the plain evaluations",
        z,
        100.0 * s.evaluations as f64 / n_mc as f64
    );
    let zm = (m - p) / (se * se + sd * sd / runs.len() as f64).sqrt();
    println!(
        "  ten subset runs (seeds 1-10): mean {m:.4e}, observed CoV of one run {:.3}; mean against plain: {zm:.2} combined standard deviations",
        sd / m
    );
}
