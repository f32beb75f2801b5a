//! The flight's tables: trajectory, gain schedule and Mach aero table read and
//! checked at load, their definition-path columns compiled, and their rows applied at a
//! flight time (linear between rows).

use super::{
    defpath, mix, BTreeMap, Ctx, DefPath, InputError, Path, Step, Value, VehicleFile,
    TRAJECTORY_COLUMNS,
};

/// The row k with xs[k] ≤ x ≤ xs[k + 1] of a strictly increasing `xs` (≥ 2 rows) and
/// the weight w of row k + 1 (a column at x is (1 − w) y_k + w y_k+1); None when x is
/// outside the rows.
pub(super) fn bracket(xs: &[f64], x: f64) -> Option<(usize, f64)> {
    if !(x >= xs[0] && x <= xs[xs.len() - 1]) {
        return None;
    }
    let k = xs.partition_point(|a| *a <= x).clamp(1, xs.len() - 1) - 1;
    Some((k, (x - xs[k]) / (xs[k + 1] - xs[k])))
}

/// A column linear between the rows of a strictly increasing `xs`, at x (None
/// outside).
pub(super) fn table_at(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    let (k, w) = bracket(xs, x)?;
    Some(mix(ys[k], ys[k + 1], w))
}

/// The places of the definition a path column sets, resolved on `sample` (a state's
/// definition as JSON; every state and time has its shape): each a real number. A
/// `[*]` sets every element it picks.
pub(super) fn column_steps(
    sample: &Value,
    typed: &VehicleFile,
    p: &str,
) -> Result<Vec<Vec<Step>>, defpath::PathError> {
    let parsed = DefPath::parse(p)?;
    let matches = defpath::select(sample, &parsed)?;
    let mut typed = typed.clone();
    matches
        .into_iter()
        .map(|m| match m.value {
            Value::Null => Err(defpath::PathError::NotNumeric {
                at: m.display,
                reason: "not set in the definition".into(),
            }),
            v if v.is_number() && defpath::number_at(&mut typed, &m.steps).is_some() => Ok(m.steps),
            _ => Err(defpath::PathError::NotNumeric {
                at: m.display,
                reason: "not a number of the definition".into(),
            }),
        })
        .collect()
}

/// Sets the number at every place of `steps` to `x`.
pub(super) fn set_steps(def: &mut VehicleFile, steps: &[Vec<Step>], x: f64) {
    for s in steps {
        if let Some(slot) = defpath::number_at(def, s) {
            *slot = x;
        }
    }
}

/// A table's first column: at least two rows, finite and strictly increasing (the
/// row numbers in messages count the header as row 1).
pub(super) fn check_increasing(c: &Ctx, name: &str, xs: &[f64]) -> Result<(), InputError> {
    if xs.len() < 2 {
        return Err(c.err(name, "needs at least two rows"));
    }
    for (r, w) in xs.windows(2).enumerate() {
        if !(w[0].is_finite() && w[1] > w[0]) {
            return Err(c.err(
                name,
                format!(
                    "row {}: {} does not follow {} (strictly increasing, finite)",
                    r + 3,
                    w[1],
                    w[0]
                ),
            ));
        }
    }
    Ok(())
}

/// Reads a schedule table: the first column `t_s` or `dynamic_pressure_pa`, strictly
/// increasing; every other column a number of the definition (checked on `sample`).
pub(super) fn read_schedule(
    path: &Path,
    sample: &Value,
    typed: &VehicleFile,
    steps: &mut Vec<Vec<Vec<Step>>>,
) -> Result<(Vec<String>, Vec<Vec<f64>>), InputError> {
    let shown = path.display().to_string();
    let c = Ctx::new(&shown);
    let (names, cols) =
        crate::schema::table::read_columns(path).map_err(|e| c.err("schedule", e.to_string()))?;
    let first = names.first().map(String::as_str).unwrap_or("");
    if first != "t_s" && first != "dynamic_pressure_pa" {
        return Err(c.err(
            first,
            "the first column must be t_s or dynamic_pressure_pa (what the gains are scheduled on)",
        ));
    }
    if names.len() < 2 {
        return Err(c.err("schedule", "no parameter columns"));
    }
    check_increasing(&c, first, &cols[0])?;
    for (n, col) in names.iter().zip(&cols).skip(1) {
        steps.push(column_steps(sample, typed, n).map_err(|e| c.err(n.clone(), e.to_string()))?);
        if let Some((r, v)) = col.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(c.err(n.clone(), format!("row {}: {v} is not finite", r + 2)));
        }
    }
    Ok((names, cols))
}

/// Reads a trajectory table: `t_s` strictly increasing, `velocity_m_s` and
/// `dynamic_pressure_pa` required, the other [`TRAJECTORY_COLUMNS`] optional, and any
/// column named by a definition path with a dot (`effectors[e_center].thrust_n`,
/// `conditions[0].aero.c_tv[2][2]`: thrust per effector, the eq. 36 matrices), checked
/// on `sample`; nothing else (a misspelt column is refused, not ignored).
pub(super) fn read_trajectory(
    path: &Path,
    sample: &Value,
    typed: &VehicleFile,
    steps: &mut BTreeMap<String, Vec<Vec<Step>>>,
) -> Result<(Vec<String>, Vec<Vec<f64>>), InputError> {
    let shown = path.display().to_string();
    let c = Ctx::new(&shown);
    let (names, cols) =
        crate::schema::table::read_columns(path).map_err(|e| c.err("trajectory", e.to_string()))?;
    let mut out_names = vec!["t_s".to_string()];
    let mut out_cols = Vec::new();
    let find = |n: &str| names.iter().position(|x| x == n);
    let t = find("t_s").ok_or_else(|| {
        c.err(
            "t_s",
            format!("no t_s column (columns: {})", names.join(", ")),
        )
    })?;
    out_cols.push(cols[t].clone());
    let mut paths = Vec::new();
    for (i, n) in names.iter().enumerate() {
        if n.contains('.') {
            let s = column_steps(sample, typed, n).map_err(|e| c.err(n.clone(), e.to_string()))?;
            steps.insert(n.clone(), s);
            paths.push(i);
        } else if n != "t_s" && !TRAJECTORY_COLUMNS.contains(&n.as_str()) {
            return Err(c.err(
                n.clone(),
                format!(
                    "unknown trajectory column (known: t_s, {}, or a definition path such as effectors[NAME].thrust_n)",
                    TRAJECTORY_COLUMNS.join(", ")
                ),
            ));
        }
    }
    for n in TRAJECTORY_COLUMNS {
        match find(n) {
            Some(i) => {
                out_names.push(n.to_string());
                out_cols.push(cols[i].clone());
            }
            None if n == "velocity_m_s" || n == "dynamic_pressure_pa" => {
                return Err(c.err(n, "required column missing"));
            }
            None => {}
        }
    }
    for i in paths {
        out_names.push(names[i].clone());
        out_cols.push(cols[i].clone());
    }
    check_increasing(&c, "t_s", &out_cols[0])?;
    for (n, col) in out_names.iter().zip(&out_cols) {
        if let Some((r, v)) = col.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(c.err(n.clone(), format!("row {}: {v} is not finite", r + 2)));
        }
        let bad = match n.as_str() {
            "velocity_m_s" | "mass_kg" | "density_kg_m3" => col.iter().position(|v| *v <= 0.0),
            "dynamic_pressure_pa" | "throttle" => col.iter().position(|v| *v < 0.0),
            "flight_path_deg" => col.iter().position(|v| v.abs() > 90.0),
            _ => None,
        };
        if let Some(r) = bad {
            return Err(c.err(
                n.clone(),
                format!(
                    "row {}: {} must be {}",
                    r + 2,
                    col[r],
                    match n.as_str() {
                        "velocity_m_s" | "mass_kg" | "density_kg_m3" => "positive",
                        "flight_path_deg" => "within ±90 (the angle above the horizon)",
                        _ => "non-negative",
                    }
                ),
            ));
        }
    }
    Ok((out_names, out_cols))
}

/// Replaces `def`'s conditions by one: the first condition with the trajectory's
/// columns at `t_s` (linear in time between rows).
pub(super) fn apply_trajectory(
    def: &mut VehicleFile,
    names: &[String],
    cols: &[Vec<f64>],
    steps: &BTreeMap<String, Vec<Vec<Step>>>,
    t_s: f64,
    source: &str,
) -> Result<Option<f64>, InputError> {
    let c = Ctx::new(source);
    let ts = &cols[0];
    let (k, w) = bracket(ts, t_s).ok_or_else(|| {
        c.err(
            "trajectory",
            format!(
                "{t_s} s is outside the trajectory's {}..{} s",
                ts[0],
                ts[ts.len() - 1]
            ),
        )
    })?;
    let at = |col: &Vec<f64>| mix(col[k], col[k + 1], w);
    let Some(mut cond) = def.conditions.first().cloned() else {
        return Err(c.err(
            "conditions",
            "the mass states have no condition to take the rest from",
        ));
    };
    let mut mach = None;
    let mut throttle = None;
    let mut paths = Vec::new();
    for (n, col) in names.iter().zip(cols).skip(1) {
        let v = at(col);
        match n.as_str() {
            "throttle" => throttle = Some(v),
            p if p.contains('.') => paths.push((p, v)),
            "velocity_m_s" => cond.velocity_m_s = v,
            "dynamic_pressure_pa" => cond.dynamic_pressure_pa = v,
            "density_kg_m3" => cond.density_kg_m3 = Some(v),
            "axial_force_other_n" => cond.axial_force_other_n = v,
            "mach" => mach = Some(v),
            "mass_kg" => {} // sets the interpolation weight (definition_at)
            // Where a wind table against altitude is read, and how a wind by speed and
            // direction is projected (simulation).
            "altitude_m" | "heading_deg" | "flight_path_deg" => {}
            "cn_alpha" | "cp_x_m" => set_aero(&mut cond, n, v, &c)?,
            _ => unreachable!("read_trajectory keeps only known columns"),
        }
    }
    def.conditions = vec![cond];
    // A throttle fraction scales every effector's thrust (the mass state's, as
    // interpolated); a thrust path column then sets its effector's outright.
    if let Some(f) = throttle {
        for e in &mut def.effectors {
            if let Some(t) = e.thrust_n.as_mut() {
                *t *= f;
            }
        }
    }
    for (p, x) in paths {
        set_steps(def, &steps[p], x);
    }
    Ok(mach)
}

/// Sets `cn_alpha` or `cp_x_m` (the centre of pressure's x) of a condition's aero.
pub(super) fn set_aero(
    cond: &mut crate::schema::vehicle::FlightCondition,
    n: &str,
    v: f64,
    c: &Ctx,
) -> Result<(), InputError> {
    let Some(a) = cond.aero.as_mut() else {
        return Err(c.err(
            n,
            "the mass states' condition has no [conditions.aero] to set it in",
        ));
    };
    if n == "cn_alpha" {
        a.cn_alpha = Some(v);
    } else {
        let mut cp = a
            .cp_m
            .ok_or_else(|| c.err(n, "the condition's aero has no cp_m"))?;
        cp[0] = v;
        a.cp_m = Some(cp);
    }
    Ok(())
}

/// Reads an aero table: `mach` strictly increasing and non-negative, then `cn_alpha`
/// and/or `cp_x_m`, nothing else.
pub(super) fn read_aero_table(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), InputError> {
    let shown = path.display().to_string();
    let c = Ctx::new(&shown);
    let (names, cols) =
        crate::schema::table::read_columns(path).map_err(|e| c.err("aero_table", e.to_string()))?;
    if names.first().map(String::as_str) != Some("mach") {
        return Err(c.err("mach", "the first column must be mach"));
    }
    if names.len() < 2 {
        return Err(c.err("aero_table", "no coefficient columns (cn_alpha, cp_x_m)"));
    }
    for n in names.iter().skip(1) {
        if n != "cn_alpha" && n != "cp_x_m" {
            return Err(c.err(n.clone(), "unknown aero column (known: cn_alpha, cp_x_m)"));
        }
    }
    check_increasing(&c, "mach", &cols[0])?;
    if cols[0][0] < 0.0 {
        return Err(c.err("mach", format!("starts at {} (Mach ≥ 0)", cols[0][0])));
    }
    for (n, col) in names.iter().zip(&cols) {
        if let Some((r, v)) = col.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(c.err(n.clone(), format!("row {}: {v} is not finite", r + 2)));
        }
    }
    Ok((names, cols))
}
