//! A 10-s closed-loop nonlinear simulation (RK4, 1 ms steps, 10 ms output) of each
//! shipped vehicle with a gimbal wavelet, one core, including building the plant.
//! Run: `cargo bench --bench simulate`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::analysis::simulate::{simulate, InputDef, IntegratorDef, SimDef};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate");
    g.sample_size(20);
    for (file, actuator) in [("dispersions/vehicles/greensite-maxq.toml", "engine_pitch")] {
        let v = flexmc::vehicle::load(file).expect("vehicle");
        let def = SimDef {
            duration_s: 10.0,
            output_dt_s: 0.01,
            integrator: IntegratorDef::Rk4 { dt_s: 1e-3 },
            inputs: vec![InputDef::Wavelet {
                actuator: actuator.into(),
                amp_rad: 0.1f64.to_radians(),
                freq_hz: 1.0,
                cycles: 3.0,
                t0_s: 0.1,
            }],
            initial: Default::default(),
            gust: None,
            closed_loop: None,
        };
        g.bench_function(format!("{}: 10 s, RK4 1 ms", v.def.name), |b| {
            b.iter(|| simulate(black_box(&v), 0, &def, "bench", Path::new(".")).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
