//! A 10-s closed-loop nonlinear simulation (RK4, 1 ms steps, 10 ms output) of each
//! shipped vehicle with a gimbal wavelet, one core, including building the plant, at
//! the vehicle's fidelity (`exact`) and at `paper`; 10 s of the heavy-lift ascent
//! flight through max q, time-varying and frozen; one point of a simulated
//! frequency response; time-domain margins.
//! Run: `cargo bench --bench simulate`.

use criterion::{criterion_group, criterion_main, Criterion};
use flexmc::schema::simulation::InputDef;
use flexmc::sim::simulate::{simulate, IntegratorDef, SimDef};
use std::hint::black_box;
use std::path::Path;

/// 10 s, RK4 at 1 ms, a 0.1° three-cycle 1-Hz wavelet on `actuator` at 0.1 s.
fn wavelet_def(actuator: &str) -> SimDef {
    SimDef {
        integrator: IntegratorDef::Rk4 { dt_s: 1e-3 },
        inputs: vec![InputDef::Wavelet {
            actuator: actuator.into(),
            amp_rad: 0.1f64.to_radians(),
            freq_hz: 1.0,
            cycles: 3.0,
            t0_s: 0.1,
        }],
        ..SimDef::new(10.0)
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate");
    g.sample_size(20);
    for (file, actuator) in [
        ("dispersions/vehicles/greensite-maxq.toml", "engine_pitch"),
        (
            "dispersions/vehicles/heavy-lift-maxq.toml",
            "e_center_pitch",
        ),
    ] {
        let v = flexmc::model::vehicle::load(file).expect("vehicle");
        let def = wavelet_def(actuator);
        g.bench_function(format!("{}: 10 s, RK4 1 ms", v.definition().name), |b| {
            b.iter(|| {
                simulate(
                    &black_box(&v).condition(0).unwrap(),
                    &def,
                    "bench",
                    Path::new("."),
                )
                .unwrap()
            })
        });
        // The same at the paper's constant generalized mass (`exact` must
        // stay within 0.3 s on heavy-lift).
        let paper = v
            .clone()
            .with_fidelity(flexmc::schema::vehicle::Fidelity::Paper);
        g.bench_function(
            format!("{}: 10 s, RK4 1 ms, paper", v.definition().name),
            |b| {
                b.iter(|| {
                    simulate(
                        &black_box(&paper).condition(0).unwrap(),
                        &def,
                        "bench",
                        Path::new("."),
                    )
                    .unwrap()
                })
            },
        );
    }
    // Time-varying: 10 s of the heavy-lift ascent flight from 75 s through
    // max q, knots every 0.1 s (and every trajectory/schedule row), against the same
    // vehicle frozen at 75 s.
    let flight = flexmc::model::flight::Flight::load(std::path::Path::new(
        "dispersions/vehicles/heavy-lift-ascent/flight.toml",
    ))
    .expect("flight");
    let mut def = wavelet_def("e_center_pitch");
    let frozen = flight.tracked_vehicle_at(75.0).expect("vehicle at 75 s");
    g.bench_function("heavy-lift-ascent: 10 s frozen at 75 s, RK4 1 ms", |b| {
        b.iter(|| {
            simulate(
                &black_box(&frozen).condition(0).unwrap(),
                &def,
                "bench",
                Path::new("."),
            )
            .unwrap()
        })
    });
    def.start_s = Some(75.0);
    g.bench_function(
        "heavy-lift-ascent: 10 s time-varying from 75 s, knots 0.1 s, RK4 1 ms",
        |b| {
            b.iter(|| {
                flexmc::sim::varying::simulate_flight(
                    black_box(&flight),
                    None,
                    &def,
                    "bench",
                    Path::new("."),
                )
                .unwrap()
            })
        },
    );
    g.finish();
}

/// Time-history write throughput: one chunk part file of the gust study's shape (64
/// samples × 401 rows: sample_id, condition, t and 7 channels), zstd, atomic rename.
fn write(c: &mut Criterion) {
    use flexmc::dataset::table::{Table, Values};
    let (samples, rows, channels) = (64u64, 401usize, 7usize);
    let n = samples as usize * rows;
    let mut t = Table::new();
    t.col(
        "sample_id",
        "",
        Values::U64(
            (0..samples)
                .flat_map(|s| std::iter::repeat_n(s, rows))
                .collect(),
        ),
    )
    .col("condition", "", Values::Str(vec!["max-q".into(); n]))
    .col(
        "t",
        "s",
        Values::F64((0..n).map(|i| Some((i % rows) as f64 * 0.01)).collect()),
    );
    for k in 0..channels {
        let v = (0..n)
            .map(|i| Some(((i * (k + 3)) as f64 * 1e-3).sin() * 1e-2))
            .collect();
        t.col(&format!("ch{k}"), "rad", Values::F64(v));
    }
    let dir = std::env::temp_dir().join(format!("flexmc-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("part.parquet");
    let mut g = c.benchmark_group("time_history_write");
    g.sample_size(20);
    g.throughput(criterion::Throughput::Elements(n as u64));
    g.bench_function("64 samples x 401 rows x 7 channels", |b| {
        b.iter(|| t.write(black_box(&path)).unwrap())
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

/// One point of a simulated frequency response (`flexmc sim-response`): Greensite
/// max-q's pitch loop at 0.45 Hz (its crossover) and 3 Hz (first bending), 1e-3 rad,
/// the default settling (20 s, then 4-period blocks until two agree), one core.
fn response(c: &mut Criterion) {
    use flexmc::sim::response::{sim_response, SineStream};
    let v =
        flexmc::model::vehicle::load("dispersions/vehicles/greensite-maxq.toml").expect("vehicle");
    let mut g = c.benchmark_group("sim_response");
    g.sample_size(10);
    for f in [0.45, 3.0] {
        let s = SineStream::new(vec![f], 1e-3);
        g.bench_function(format!("greensite-maxq pitch, one point at {f} Hz"), |b| {
            b.iter(|| {
                sim_response(&black_box(&v).condition(0).unwrap(), "pitch", &s, "bench").unwrap()
            })
        });
    }
    g.finish();
}

/// Time-domain margins (`flexmc sim-margins`): one trial of Greensite max-q's pitch
/// loop at +9 dB (0.3 dB inside its gain margin: the full 320 s, as the bisection's
/// trials near a margin run), and the whole search of the fin missile's roll loop
/// (GM low, GM high and delay margin; 2 s windows), one core.
fn margins(c: &mut Criterion) {
    use flexmc::sim::time_margins::{pulse_trial, sim_margins, SimMarginOptions};
    let load = |f: &str| flexmc::model::vehicle::load(f).expect("vehicle");
    let gs = load("dispersions/vehicles/greensite-maxq.toml");
    let fm = load("dispersions/vehicles/fin-missile.toml");
    let mut g = c.benchmark_group("sim_margins");
    g.sample_size(10);
    let o = SimMarginOptions::default();
    let k = 10f64.powf(9.0 / 20.0);
    g.bench_function("greensite-maxq pitch, one trial near the margin", |b| {
        b.iter(|| {
            let c = black_box(&gs).condition(0).unwrap();
            pulse_trial(&c, "pitch", k, 0.0, &o, "bench").unwrap()
        })
    });
    let o = SimMarginOptions {
        window_s: 2.0,
        pulse_s: 0.05,
        ..SimMarginOptions::default()
    };
    g.bench_function("fin-missile roll, all three margins", |b| {
        b.iter(|| {
            let c = black_box(&fm).condition(0).unwrap();
            sim_margins(&c, &["roll".to_string()], &o, "bench").unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench, write, response, margins);
criterion_main!(benches);
