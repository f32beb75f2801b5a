//! One evaluation of the tuning objective: every design plant of the shipped Greensite
//! tuning (its design set, the nominal) analysed and judged by the acceptance check at
//! the baseline design — controller-only, on the plants `Objective::new` assembled
//! once, with the closed-loop eigenvalues its stability requirement reads. Run:
//! `cargo bench --bench tune`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let t = flexmc::tune::Tuning::load(Path::new("dispersions/tune/greensite-maxq.toml"))
        .expect("tuning file");
    let obj =
        flexmc::tune::Objective::new(&t.source, &t.file, &t.study, &t.baseline, t.params.clone())
            .expect("objective");
    let x: Vec<f64> = t.params.iter().map(|p| p.initial).collect();
    let mut g = c.benchmark_group("tune");
    g.sample_size(10);
    g.bench_function(
        format!(
            "greensite-maxq: one objective evaluation ({} design plants + nominal)",
            obj.plants.len()
        ),
        |b| b.iter(|| black_box(obj.slacks(black_box(&x)).expect("slacks").len())),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
