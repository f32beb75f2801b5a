//! Margins per sample: loop assembly, Schur kernel, every loop's response on the full
//! grid (2000 points plus mode points), refined crossings, mode peaks, disk margins and
//! closed-loop eigenvalues, one core; and a controller-only re-evaluation of the same
//! vehicle (new gains and filter frequencies on the cached plant: the law, the loop
//! algebra, the margins and the Nyquist verdict). Run: `cargo bench --bench margins`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::frequency::loops::BreakAt;
use flexmc::frequency::reeval::PlantCache;
use flexmc::frequency::{analysis::analyze, margins::GridOptions};
use flexmc::schema::control::Filter;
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
        // A retune: gains ×1.1 / ×0.9, every filter frequency ×1.05.
        let mut def = v.definition().control.clone().expect("control");
        for l in &mut def.loops {
            l.kp *= 1.1;
            l.kd *= 0.9;
            for f in l
                .command_filter
                .iter_mut()
                .chain(l.attitude_filter.iter_mut())
            {
                if let Filter::Notch { freq_hz, .. } | Filter::Lowpass2 { freq_hz, .. } = f {
                    *freq_hz *= 1.05;
                }
            }
        }
        let retuned = v.control_for(&def).expect("retuned control");
        let cache = PlantCache::new(
            &v.condition(0).unwrap(),
            &GridOptions::default(),
            BreakAt::Axes,
        )
        .expect("plant cache");
        g.bench_function(
            format!(
                "{}: controller-only re-evaluation (Nyquist verdict)",
                v.definition().name
            ),
            |b| b.iter(|| cache.evaluate(black_box(&retuned)).unwrap()),
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
