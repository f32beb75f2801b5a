//! Margins per sample: loop assembly, Schur kernel, every loop's response on the full
//! grid (2000 points plus mode points), refined crossings, mode peaks, disk margins and
//! closed-loop eigenvalues, one core. Run: `cargo bench --bench margins`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::frequency::loops::BreakAt;
use flexmc::frequency::margins::{analyze, GridOptions};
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
        let ctrl = flexmc::model::control::validate(&v, v.def.control.as_ref().expect("control"))
            .expect("control");
        g.bench_function(
            format!("{}: all loops, full grid, eigenvalues", v.def.name),
            |b| {
                b.iter(|| {
                    analyze(
                        black_box(&v),
                        0,
                        &ctrl,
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
