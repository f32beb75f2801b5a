//! The whole-ascent study per sample-time: one dispersed sample of
//! `dispersions/heavy-lift-ascent.toml` at all 161 flight times (draws applied,
//! dispersed vehicle validated, every loop's margins on the full grid, mode peaks, disk
//! margins, closed-loop eigenvalues), one core; divide by 161 for the figure per
//! sample-time. Also its two parts at one time: the dispersed vehicle (apply +
//! validate) and the margins analysis; and the same sample's 161 times re-evaluated
//! controller-only on plants assembled once (what `flexmc tune` does per candidate),
//! with and without the closed-loop eigenvalues. Run: `cargo bench --bench ascent`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::frequency::analysis::analyze;
use flexmc::study::dispersion::Sampler;
use flexmc::study::evaluate::Evaluator;
use flexmc::study::Study;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let study =
        Study::load(std::path::Path::new("dispersions/heavy-lift-ascent.toml")).expect("study");
    assert_eq!(study.vehicles.len(), 161);
    let ev = Evaluator::new(&study, 2000, study.definition().seed).expect("evaluator");
    let mut g = c.benchmark_group("ascent");
    g.sample_size(10);
    g.bench_function("one sample at 161 flight times", |b| {
        b.iter(|| {
            let r = ev.evaluate(&study, black_box(7));
            assert_eq!(r.status.as_str(), "ok");
            r
        })
    });
    let sc = &study.vehicles[80];
    let sampler = Sampler::new(
        &study.path,
        &sc.nominal,
        &study.definition().dispersions,
        &study.definition().correlations,
        2000,
        study.definition().seed,
        study.definition().scheme,
    )
    .expect("sampler");
    g.bench_function("t = 80 s: dispersed vehicle (apply + validate)", |b| {
        b.iter(|| {
            sampler
                .apply(&sc.nominal, &sc.path, black_box(7))
                .vehicle
                .expect("valid")
        })
    });
    let v = sampler
        .apply(&sc.nominal, &sc.path, 7)
        .vehicle
        .expect("valid");
    let ctrl = v.control().expect("control").clone();
    let (at, grid) = study.analysis_settings();
    g.bench_function("t = 80 s: margins", |b| {
        b.iter(|| {
            analyze(
                &black_box(&v)
                    .condition(sc.cond)
                    .unwrap()
                    .with_control(&ctrl),
                at,
                &grid,
            )
            .expect("margins")
        })
    });
    let cached = ev.cache_sample(&study, 7);
    for eigen in [true, false] {
        g.bench_function(
            format!(
                "one sample at 161 flight times, controller-only ({})",
                if eigen {
                    "eigenvalues"
                } else {
                    "Nyquist verdict"
                }
            ),
            |b| {
                b.iter(|| {
                    let r = ev.evaluate_cached(&study, black_box(&cached), eigen);
                    assert_eq!(r.status.as_str(), "ok");
                    r
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
