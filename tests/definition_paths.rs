//! The definition-path engine (`flexmc::schema::path`) addresses the typed vehicle
//! definition through hand-listed field tables (`Node`); serde's own serialization is
//! the independent reference they are checked against: on every shipped vehicle, each
//! real number of the serialized definition is reachable by its steps with the same
//! value, whole numbers are not (a count or an id cannot be set by a path), and writing
//! through a step changes exactly that number of the serialized form.

use flexmc::schema::path::{number_at, Step};
use flexmc::schema::vehicle::VehicleFile;
use serde_json::Value;

const VEHICLES: [&str; 9] = [
    "dispersions/vehicles/greensite-maxq.toml",
    "dispersions/vehicles/fin-missile.toml",
    "dispersions/vehicles/fin-missile-fem.toml",
    "dispersions/vehicles/heavy-lift-maxq.toml",
    "dispersions/vehicles/heavy-lift-liftoff.toml",
    "dispersions/vehicles/heavy-lift-prestaging.toml",
    "dispersions/vehicles/heavy-lift-ascent/t000.toml",
    "dispersions/vehicles/heavy-lift-ascent/t080.toml",
    "tests/vehicles/every-element.toml",
];

/// Every number of a serialized definition: (steps, value).
fn leaves(v: &Value, steps: &mut Vec<Step>, out: &mut Vec<(Vec<Step>, serde_json::Number)>) {
    match v {
        Value::Number(n) => out.push((steps.clone(), n.clone())),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                steps.push(Step::Index(i));
                leaves(x, steps, out);
                steps.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                steps.push(Step::Key(k.clone()));
                leaves(x, steps, out);
                steps.pop();
            }
        }
        _ => {}
    }
}

fn definition(file: &str) -> VehicleFile {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    flexmc::model::vehicle::load(&path)
        .unwrap_or_else(|e| panic!("{file}: {e}"))
        .into_definition()
}

#[test]
fn every_real_number_of_every_shipped_vehicle_is_reachable_by_its_steps() {
    let mut total = 0;
    for file in VEHICLES {
        let mut def = definition(file);
        let json = serde_json::to_value(&def).unwrap();
        let mut all = Vec::new();
        leaves(&json, &mut Vec::new(), &mut all);
        assert!(!all.is_empty(), "{file}");
        for (steps, n) in &all {
            let got = number_at(&mut def, steps).map(|x| *x);
            if n.is_f64() {
                assert_eq!(
                    got.map(f64::to_bits),
                    n.as_f64().map(f64::to_bits),
                    "{file}: {steps:?}"
                );
            } else {
                assert_eq!(got, None, "{file}: whole number at {steps:?} is settable");
            }
        }
        total += all.len();
    }
    eprintln!("{total} numbers checked over {} vehicles", VEHICLES.len());
}

#[test]
fn writing_through_a_step_changes_exactly_that_number_of_the_serialized_form() {
    for file in [VEHICLES[0], VEHICLES[1], VEHICLES[8]] {
        let def = definition(file);
        let json = serde_json::to_value(&def).unwrap();
        let mut all = Vec::new();
        leaves(&json, &mut Vec::new(), &mut all);
        for (steps, n) in all.iter().filter(|(_, n)| n.is_f64()) {
            let mut edited = def.clone();
            let new = n.as_f64().unwrap() * 1.5 + 0.25;
            *number_at(&mut edited, steps).unwrap() = new;
            let mut want = json.clone();
            let mut slot = &mut want;
            for s in steps {
                slot = match s {
                    Step::Key(k) => &mut slot[k.as_str()],
                    Step::Index(i) => &mut slot[*i],
                };
            }
            *slot = Value::from(new);
            assert_eq!(
                serde_json::to_value(&edited).unwrap(),
                want,
                "{file}: {steps:?}"
            );
        }
    }
}
