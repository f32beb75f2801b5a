//! Margins per sample: loop assembly, Schur kernel, every loop's response on the full
//! grid (2000 points plus mode points), refined crossings, mode peaks, disk margins and
//! closed-loop eigenvalues, one core. Run: `cargo bench --bench margins`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::frequency::loops::BreakAt;
use flexmc::frequency::{analysis::analyze, margins::GridOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("margins");
    g.sample_size(10);
    for file in [
        "dispersions/vehicles/greensite-maxq.toml",
        "dispersions/vehicles/fin-missile.toml",
        "dispersions/vehicles/heavy-lift-maxq.toml",
    ] {
        let v = flexmc::model::vehicle::load(file).expect("vehicle");
        let ctrl = v.control().expect("control").clone();
        g.bench_function(
            format!("{}: all loops, full grid, eigenvalues", v.definition().name),
            |b| {
                b.iter(|| {
                    analyze(
                        &black_box(&v).condition(0).unwrap().with_control(&ctrl),
                        BreakAt::Axes,
                        &GridOptions::default(),
                    )
                    .unwrap()
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
