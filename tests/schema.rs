//! The file schema: fields that take one of a few words are enums, so a
//! wrong word is refused while parsing, with the file, line, column and field path.

fn study_with(dir: &std::path::Path, from: &str, to: &str) -> Result<flexmc::study::Study, String> {
    let text = std::fs::read_to_string("dispersions/heavy-lift.toml").unwrap();
    assert!(text.contains(from), "{from}");
    let text = text.replace(from, to).replace(
        "vehicle = \"vehicles/",
        &format!(
            "vehicle = \"{}/dispersions/vehicles/",
            env!("CARGO_MANIFEST_DIR")
        ),
    );
    let p = dir.join("study.toml");
    std::fs::write(&p, text).unwrap();
    flexmc::study::Study::load(&p).map_err(|e| e.to_string())
}

#[test]
fn comparator_and_break_point_words_are_checked_where_they_are_written() {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("schema-enums");
    std::fs::create_dir_all(&d).unwrap();
    let e = study_with(&d, "comparator = \">=\"", "comparator = \"=>\"").unwrap_err();
    assert!(
        e.contains("study.toml:") && e.contains("requirements[0].comparator"),
        "{e}"
    );
    assert!(
        e.contains("unknown variant `=>`, expected `>=` or `<=`"),
        "{e}"
    );
    let e = study_with(&d, "break_at = \"axes\"", "break_at = \"wings\"").unwrap_err();
    assert!(
        e.contains("analysis.break_at") && e.contains("expected `axes` or `actuators`"),
        "{e}"
    );
    let s = study_with(&d, "break_at = \"axes\"", "break_at = \"actuators\"").unwrap();
    assert_eq!(
        s.analysis_settings().0,
        flexmc::frequency::loops::BreakAt::Actuators
    );
    assert_eq!(s.definition().requirements[3].comparator.to_string(), "<=");
}

/// Every validated input reports one error type: file, field, reason.
#[test]
fn validation_errors_name_the_file_the_field_and_the_reason() {
    let text = std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let bad = text.replacen("mass_kg = ", "mass_kg = -", 1);
    let mut def = flexmc::model::vehicle::parse_toml(&bad, "bad.toml").unwrap();
    def.control = None;
    let e = flexmc::model::vehicle::Vehicle::new(def, "bad.toml").unwrap_err();
    match e {
        flexmc::schema::InputError::Invalid(f) => {
            assert_eq!(f.path, "bad.toml");
            assert_eq!(f.field, "base.mass_kg");
            assert!(f.reason.contains("positive"), "{}", f.reason);
        }
        other => panic!("{other}"),
    }
}

/// The validated model is built from the schema type by `TryFrom`, with the same
/// checks as `Vehicle::new`.
#[test]
fn vehicle_is_built_from_its_file_definition_by_try_from() {
    let text = std::fs::read_to_string("dispersions/vehicles/greensite-maxq.toml").unwrap();
    let def = flexmc::model::vehicle::parse_toml(&text, "g.toml").unwrap();
    let v = flexmc::Vehicle::try_from(def.clone()).unwrap();
    let w = flexmc::Vehicle::new(def.clone(), "g.toml").unwrap();
    assert_eq!(v.m_total.to_bits(), w.m_total.to_bits());
    assert_eq!(v.source, "greensite-maxq");
    let mut bad = def;
    bad.base.mass_kg = f64::NAN;
    let e = flexmc::Vehicle::try_from(bad).unwrap_err().to_string();
    assert_eq!(
        e,
        "greensite-maxq: base.mass_kg: must be a finite number, got NaN"
    );
}
