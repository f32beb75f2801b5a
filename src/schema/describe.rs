//! Definition paths in words, for people reading a report: the fields a dispersion
//! target or a samples-table column names, with their units.

/// Words for a definition path (a dispersion target or samples-table column), for
/// people reading a report: `slosh[fuel].freq_hz` → "slosh 'fuel' frequency (Hz)",
/// `modes[*].damping#draw` → "every mode's damping ratio (draw)". Unknown fields keep
/// their own name, so any path reads.
pub fn describe(path: &str) -> String {
    let (path, draw) = match path.strip_suffix("#draw") {
        Some(p) => (p, " (draw)"),
        None => (path, ""),
    };
    let mut owner = String::new();
    let mut leaf = String::new();
    let segs: Vec<&str> = path.split('.').collect();
    for (k, seg) in segs.iter().enumerate() {
        let (name, sel) = match seg.find('[') {
            Some(i) => (&seg[..i], Some(&seg[i..])),
            None => (*seg, None),
        };
        let first_sel = sel.map(|s| s.trim_start_matches('[').split(']').next().unwrap_or(""));
        if k + 1 < segs.len() {
            let what = match name {
                "slosh" => "slosh",
                "modes" => "mode",
                "gridpoints" => "gridpoint",
                "effectors" => "effector",
                "sensors" => "sensor",
                "conditions" => "condition",
                "loops" => "loop",
                "base" | "aero" | "control" => "",
                other => other,
            };
            let part = match (what, first_sel) {
                ("", _) => String::new(),
                (w, Some("*")) => format!("every {w}'s"),
                (w, Some(s)) => format!("{w} '{s}'"),
                (w, None) => w.to_string(),
            };
            if !part.is_empty() {
                owner = if owner.is_empty() {
                    part
                } else {
                    format!("{owner}, {part}")
                };
            }
        } else {
            let idx: Vec<usize> = sel
                .map(|s| s.split(['[', ']']).filter_map(|x| x.parse().ok()).collect())
                .unwrap_or_default();
            let axis = |i: usize| ["x", "y", "z"].get(i).copied().unwrap_or("?");
            leaf = match (name, idx.as_slice()) {
                ("mass_kg", _) => "mass (kg)".into(),
                ("freq_hz", _) => "frequency (Hz)".into(),
                ("damping", _) => "damping ratio".into(),
                ("cm_m", [i]) => format!("centre of mass {} (m)", axis(*i)),
                ("inertia_kg_m2", [i, j]) => format!("inertia I{}{} (kg m²)", axis(*i), axis(*j)),
                ("inertia_kg_m2", _) => "inertia tensor (kg m²)".into(),
                ("cn_alpha", _) => "normal-force slope CNα (1/rad)".into(),
                ("cp_m", [i]) => format!("centre of pressure {} (m)", axis(*i)),
                ("thrust_n", _) => "thrust (N)".into(),
                ("effectiveness_m2_per_rad", _) => "effectiveness (m²/rad)".into(),
                ("psi", _) => "mode-shape rotations ψ".into(),
                ("phi", _) => "mode-shape translations φ".into(),
                (other, _) => format!("{other}{}", sel.unwrap_or("")),
            };
        }
    }
    let text = match (owner.is_empty(), path.starts_with("base.")) {
        (true, true) => format!("vehicle {leaf}"),
        (true, false) => leaf,
        (false, _) => format!("{owner} {leaf}"),
    };
    format!("{text}{draw}")
}

#[cfg(test)]
mod describe_tests {
    use super::describe;

    /// The shipped studies' targets read as words (and an unknown field as itself).
    #[test]
    fn paths_read_as_words() {
        for (p, want) in [
            ("base.mass_kg", "vehicle mass (kg)"),
            ("base.cm_m[0]", "vehicle centre of mass x (m)"),
            ("base.inertia_kg_m2[1][1]", "vehicle inertia Iyy (kg m²)"),
            ("slosh[fuel].freq_hz", "slosh 'fuel' frequency (Hz)"),
            ("modes[*].damping#draw", "every mode's damping ratio (draw)"),
            (
                "gridpoints[imu].psi#draw",
                "gridpoint 'imu' mode-shape rotations ψ (draw)",
            ),
            (
                "conditions[*].aero.cn_alpha",
                "every condition's normal-force slope CNα (1/rad)",
            ),
            ("effectors[engine].thrust_n", "effector 'engine' thrust (N)"),
            ("foo.bar_x", "foo bar_x"),
        ] {
            assert_eq!(describe(p), want, "{p}");
        }
    }
}
