//! Applying one sample's draws: the sampler's draws written into the nominal vehicle
//! definition and the dispersed vehicle validated (what every sample pays before its
//! analysis), for the shipped studies. Run: `cargo bench --bench dispersion`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::study::definition::Study;
use flexmc::study::dispersion::Sampler;
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("dispersion");
    for file in [
        "dispersions/greensite-maxq.toml",
        "dispersions/heavy-lift.toml",
    ] {
        let study = Study::load(Path::new(file)).expect("study");
        let cond = &study.vehicles[0];
        let s = &study.definition();
        let sampler = Sampler::new(
            &study.path,
            &cond.nominal,
            &s.dispersions,
            &s.correlations,
            s.samples,
            s.seed,
            s.scheme,
        )
        .expect("sampler");
        let mut id = 0;
        g.bench_function(format!("{file}: apply one sample's draws"), |b| {
            b.iter(|| {
                id = id % s.samples + 1;
                let a = sampler.apply(black_box(&cond.nominal), &cond.path, id);
                black_box(a.values.len())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
