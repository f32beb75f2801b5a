//! One evaluation of the tuning objective: every design plant of a shipped tuning (its
//! design set and the nominal, at every design flight time) analysed and judged by the
//! acceptance check at the starting design — controller-only, on the plants
//! `Objective::new` assembled once, with the closed-loop eigenvalues the stability
//! requirement reads. The Greensite max-q tuning and the heavy-lift whole-ascent
//! tuning. Run: `cargo bench --bench tune`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tune");
    g.sample_size(10);
    for (name, file) in [
        ("greensite-maxq", "dispersions/tune/greensite-maxq.toml"),
        (
            "heavy-lift-ascent",
            "dispersions/tune/heavy-lift-ascent.toml",
        ),
    ] {
        let t = flexmc::tune::Tuning::load(Path::new(file)).expect("tuning file");
        let obj = flexmc::tune::Objective::new(
            &t.source,
            &t.file,
            &t.study,
            &t.design_baseline(),
            t.params.clone(),
        )
        .expect("objective");
        let x: Vec<f64> = t.params.iter().map(|p| p.initial).collect();
        g.bench_function(
            format!(
                "{name}: one objective evaluation ({} design plants and the nominal x {} conditions or flight times)",
                obj.plants.len(),
                t.study.vehicles.len()
            ),
            |b| b.iter(|| black_box(obj.slacks(black_box(&x)).expect("slacks").len())),
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
