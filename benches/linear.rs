//! Linear-model assembly and the reference (dense complex LU) frequency-response
//! kernel on the shipped Greensite vehicle. Run: `cargo bench --bench linear`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::dynamics::linear::{assemble, LinearOptions};
use flexmc::frequency::response;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let v =
        flexmc::model::vehicle::load("dispersions/vehicles/greensite-maxq.toml").expect("vehicle");
    c.bench_function("greensite: validate + derive", |b| {
        b.iter(|| {
            flexmc::model::vehicle::Vehicle::new(black_box(v.definition().clone()), "g").unwrap()
        })
    });
    c.bench_function("greensite: assemble linear model (21 states)", |b| {
        b.iter(|| {
            assemble(
                &black_box(&v).condition(0).unwrap(),
                LinearOptions::default(),
            )
            .unwrap()
        })
    });
    let m = assemble(&v.condition(0).unwrap(), LinearOptions::default()).unwrap();
    let grid = response::log_grid_rad_s(0.01, 50.0, 2000);
    c.bench_function("greensite: dense LU response, 2000 frequencies", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &w in &grid {
                acc += response::response(&m, w).unwrap()[(1, 0)].norm();
            }
            acc
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
