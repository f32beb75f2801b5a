//! The tuned design as files the study runs directly: tuned vehicle files, a tuned
//! flight (its gain schedule from the knots, its mass states with their tuned control
//! values and the structural changes), and the tuned study naming them. Every file is
//! written to a temporary name and renamed, so none is left half-written.

use std::path::{Path, PathBuf};

use super::{params, TuneError, Tuning};

/// Files a tuning writes beside the study: the tuned vehicle files and the tuned study
/// that runs them.
#[derive(Debug, Clone)]
pub struct TunedFiles {
    /// The tuned study file.
    pub study: PathBuf,
    /// The tuned vehicle files.
    pub vehicles: Vec<PathBuf>,
}

/// `<stem>-tuned.toml` beside `p`.
fn tuned_name(p: &Path) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    p.with_file_name(format!("{stem}-tuned.toml"))
}

/// Writes the tuned design: each vehicle file the study names, with the tuned values,
/// as `<vehicle>-tuned.toml` beside it, and the study as `<study>-tuned.toml` beside
/// it naming those (every other relative path of the study still resolves). Each file
/// is written to a temporary name and renamed, so none is left half-written.
pub fn write_tuned(t: &Tuning, values: &[f64]) -> Result<TunedFiles, TuneError> {
    let study_path = PathBuf::from(&t.study.path);
    let dir = study_path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let wr = |p: &Path, e: String| TuneError::Write {
        path: p.display().to_string(),
        reason: e,
    };
    let tuned = params::study_at(&t.study, &t.params, values);
    let text = std::fs::read_to_string(&study_path).map_err(|e| wr(&study_path, e.to_string()))?;
    let mut st: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| wr(&study_path, e.to_string()))?;
    let mut vehicles = Vec::new();
    let conds = st
        .get_mut("conditions")
        .and_then(|c| c.as_array_mut())
        .ok_or_else(|| wr(&study_path, "no [[conditions]]".into()))?;
    for c in conds.iter_mut() {
        if let Some(rel) = c.get("flight").and_then(|v| v.as_str()).map(str::to_string) {
            let out = write_tuned_flight(t, &dir.join(&rel), values)?;
            vehicles.push(out);
            let new_rel = tuned_name(Path::new(&rel));
            c.as_table_mut()
                .ok_or_else(|| wr(&study_path, "a [[conditions]] entry is not a table".into()))?
                .insert(
                    "flight".into(),
                    toml::Value::String(new_rel.to_string_lossy().into_owned()),
                );
            continue;
        }
        let Some(rel) = c
            .get("vehicle")
            .and_then(|v| v.as_str())
            .map(str::to_string)
        else {
            continue;
        };
        let src = dir.join(&rel);
        let sc = tuned
            .vehicles
            .iter()
            .find(|sc| Path::new(&sc.path) == src)
            .ok_or_else(|| wr(&src, "not among the study's analysed vehicles".into()))?;
        let out = tuned_name(&src);
        if !vehicles.contains(&out) {
            let mut def = sc.nominal.clone();
            def.name = format!("{}-tuned", def.name);
            let body = toml::to_string(&def).map_err(|e| wr(&out, e.to_string()))?;
            let mut head = format!("# {rel} tuned by `flexmc tune {}`:\n", t.source);
            for ch in &t.file.structure {
                head.push_str(&format!(
                    "#   {} {} (structure)\n",
                    ch.path,
                    structure_verb(ch)
                ));
            }
            for (p, v) in t.params.iter().zip(values) {
                head.push_str(&format!("#   {} = {v}\n", p.path));
            }
            write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
            vehicles.push(out.clone());
        }
        let new_rel = tuned_name(Path::new(&rel));
        c.as_table_mut()
            .ok_or_else(|| wr(&study_path, "a [[conditions]] entry is not a table".into()))?
            .insert(
                "vehicle".into(),
                toml::Value::String(new_rel.to_string_lossy().into_owned()),
            );
    }
    if let Some(n) = st.get("name").and_then(|n| n.as_str()).map(str::to_string) {
        st.insert("name".into(), toml::Value::String(format!("{n}-tuned")));
    }
    let out = tuned_name(&study_path);
    let body = toml::to_string(&st).map_err(|e| wr(&out, e.to_string()))?;
    let head = format!(
        "# The study {} with the design tuned by `flexmc tune {}`.\n",
        study_path.display(),
        t.source
    );
    write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
    Ok(TunedFiles {
        study: out,
        vehicles,
    })
}

/// The tuned flight beside `flight`: its gain schedule with every tuned column
/// (`[[schedule]]` knots, linear between, held beyond the ends) written as
/// `<schedule>-tuned.csv` on the union of the schedule's rows and the knots (the other
/// columns interpolated there, which the flight's linear interpolation leaves
/// unchanged), and `<flight>-tuned.toml` naming it.
fn write_tuned_flight(t: &Tuning, flight: &Path, values: &[f64]) -> Result<PathBuf, TuneError> {
    let wr = |p: &Path, e: String| TuneError::Write {
        path: p.display().to_string(),
        reason: e,
    };
    let fdir = flight.parent().unwrap_or(Path::new("."));
    let text = std::fs::read_to_string(flight).map_err(|e| wr(flight, e.to_string()))?;
    let mut ft: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| wr(flight, e.to_string()))?;
    let knots = t.params.iter().any(|p| p.knot_s.is_some());
    if knots {
        write_tuned_schedule(t, flight, fdir, &mut ft, values)?;
    }
    let states = write_tuned_states(t, flight, fdir, &mut ft, values)?;
    if let Some(n) = ft.get("name").and_then(|n| n.as_str()).map(str::to_string) {
        ft.insert("name".into(), toml::Value::String(format!("{n}-tuned")));
    }
    let out = tuned_name(flight);
    let body = toml::to_string(&ft).map_err(|e| wr(&out, e.to_string()))?;
    let what = match (knots, states) {
        (true, true) => "its gain schedule and mass states",
        (true, false) => "its gain schedule",
        _ => "its mass states",
    };
    let head = format!(
        "# The flight {} with {what} tuned by `flexmc tune {}`.\n",
        flight.display(),
        t.source
    );
    write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
    Ok(out)
}

/// The flight's gain schedule with every `[[schedule]]` column from its knots, as
/// `<schedule>-tuned.csv`, named in `ft`.
fn write_tuned_schedule(
    t: &Tuning,
    flight: &Path,
    fdir: &Path,
    ft: &mut toml::Table,
    values: &[f64],
) -> Result<(), TuneError> {
    let wr = |p: &Path, e: String| TuneError::Write {
        path: p.display().to_string(),
        reason: e,
    };
    let sched_rel = ft
        .get("schedule")
        .and_then(|s| s.get("file"))
        .and_then(|f| f.as_str())
        .map(str::to_string);
    let (mut names, mut cols) = match &sched_rel {
        Some(r) => crate::schema::table::read_columns(&fdir.join(r))
            .map_err(|e| wr(&fdir.join(r), e.to_string()))?,
        None => (vec!["t_s".to_string()], vec![Vec::new()]),
    };
    if names.first().map(String::as_str) != Some("t_s") {
        return Err(wr(
            flight,
            "the gain schedule is not over t_s: knots in flight time cannot be written into it"
                .into(),
        ));
    }
    // Tuned columns: (path, knots, values).
    let mut tuned: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
    for (p, v) in t.params.iter().zip(values) {
        let Some(tk) = p.knot_s else { continue };
        for path in &p.paths {
            match tuned.iter_mut().find(|c| c.0 == *path) {
                Some(c) => {
                    c.1.push(tk);
                    c.2.push(*v);
                }
                None => tuned.push((path.clone(), vec![tk], vec![*v])),
            }
        }
    }
    let mut times: Vec<f64> = cols[0].clone();
    for c in &tuned {
        times.extend(&c.1);
    }
    times.sort_by(f64::total_cmp);
    times.dedup();
    let old_t = cols[0].clone();
    for c in cols.iter_mut().skip(1) {
        let pairs: Vec<(f64, f64)> = old_t.iter().copied().zip(c.iter().copied()).collect();
        *c = times.iter().map(|&x| params::interp(&pairs, x)).collect();
    }
    cols[0] = times.clone();
    for (path, knots, vals) in &tuned {
        let col: Vec<f64> = times
            .iter()
            .map(|&x| {
                (0..knots.len())
                    .map(|j| params::hat(knots, j, x) * vals[j])
                    .sum()
            })
            .collect();
        match names.iter().position(|n| n == path) {
            Some(i) => cols[i] = col,
            None => {
                names.push(path.clone());
                cols.push(col);
            }
        }
    }
    let sched_out = fdir.join(match &sched_rel {
        Some(r) => {
            let p = Path::new(r);
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            p.with_file_name(format!("{stem}-tuned.csv"))
        }
        None => PathBuf::from("schedule-tuned.csv"),
    });
    let mut csv = format!(
        "# Gain schedule tuned by `flexmc tune {}` (knot columns: {}).\n{}\n",
        t.source,
        tuned
            .iter()
            .map(|c| c.0.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        names.join(",")
    );
    for r in 0..times.len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{}", c[r])).collect();
        csv.push_str(&row.join(","));
        csv.push('\n');
    }
    write_atomic(&sched_out, &csv).map_err(|e| wr(&sched_out, e.to_string()))?;
    let rel = sched_out
        .strip_prefix(fdir)
        .map(|p| p.to_string_lossy().into_owned())
        .unwrap_or_else(|_| sched_out.display().to_string());
    let mut tab = toml::Table::new();
    tab.insert("file".into(), toml::Value::String(rel));
    ft.insert("schedule".into(), toml::Value::Table(tab));
    Ok(())
}

/// With structural changes or per-state parameters: every mass state's vehicle file
/// as written, with the structural changes and the state's tuned values set in it,
/// as `<file>-tuned.toml` beside it (`<file>-tuned-<k>.toml` when several states
/// share the file), named by the state in `ft`; a state's `set` of a tuned path is
/// dropped (the tuned value replaces it). Whether anything was written.
fn write_tuned_states(
    t: &Tuning,
    flight: &Path,
    fdir: &Path,
    ft: &mut toml::Table,
    values: &[f64],
) -> Result<bool, TuneError> {
    let wr = |p: &Path, e: String| TuneError::Write {
        path: p.display().to_string(),
        reason: e,
    };
    let mine: Vec<(&params::StateSlot, &[String], f64)> = t
        .params
        .iter()
        .zip(values)
        .filter_map(|(p, v)| p.state.as_ref().map(|s| (s, &p.paths[..], *v)))
        .filter(|(s, _, _)| Path::new(&s.flight) == flight)
        .collect();
    if t.file.structure.is_empty() && mine.is_empty() {
        return Ok(false);
    }
    let states = ft
        .get_mut("mass_states")
        .and_then(|m| m.as_array_mut())
        .ok_or_else(|| wr(flight, "no [[mass_states]]".into()))?;
    // Each state's file, the previous state's when it names none.
    let mut files: Vec<String> = Vec::with_capacity(states.len());
    for (k, ms) in states.iter().enumerate() {
        match ms.get("vehicle").and_then(|v| v.as_str()) {
            Some(f) => files.push(f.to_string()),
            None => match files.last() {
                Some(f) => files.push(f.clone()),
                None => return Err(wr(flight, format!("mass_states[{k}] names no vehicle"))),
            },
        }
    }
    for (k, ms) in states.iter_mut().enumerate() {
        let rel = Path::new(&files[k]);
        let src = fdir.join(rel);
        let text = std::fs::read_to_string(&src).map_err(|e| wr(&src, e.to_string()))?;
        let raw: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| wr(&src, e.to_string()))?;
        let mut root = serde_json::to_value(&raw).map_err(|e| wr(&src, e.to_string()))?;
        let name = src.display().to_string();
        params::change_structure(&t.source, &t.file.structure, &mut root, &name)?;
        let mut head = format!(
            "# {} (mass state {k} of {}) tuned by `flexmc tune {}`:\n",
            files[k],
            flight.display(),
            t.source
        );
        for ch in &t.file.structure {
            head.push_str(&format!(
                "#   {} {} (structure)\n",
                ch.path,
                structure_verb(ch)
            ));
        }
        let table = ms
            .as_table_mut()
            .ok_or_else(|| wr(flight, format!("mass_states[{k}] is not a table")))?;
        for (_, paths, v) in mine.iter().filter(|(s, _, _)| s.index == k) {
            for p in paths.iter() {
                params::set_number(&mut root, p, *v).map_err(|r| wr(&src, r))?;
                if let Some(set) = table.get_mut("set").and_then(|s| s.as_table_mut()) {
                    set.remove(p);
                }
                head.push_str(&format!("#   {p} = {v}\n"));
            }
        }
        let shared = files.iter().filter(|f| **f == files[k]).count() > 1;
        let stem = rel
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let out_rel = rel.with_file_name(if shared {
            format!("{stem}-tuned-{k}.toml")
        } else {
            format!("{stem}-tuned.toml")
        });
        let out = fdir.join(&out_rel);
        let tuned: toml::Table =
            serde_json::from_value(root).map_err(|e| wr(&out, e.to_string()))?;
        let body = toml::to_string(&tuned).map_err(|e| wr(&out, e.to_string()))?;
        write_atomic(&out, &(head + &body)).map_err(|e| wr(&out, e.to_string()))?;
        table.insert(
            "vehicle".into(),
            toml::Value::String(out_rel.to_string_lossy().into_owned()),
        );
    }
    Ok(true)
}

/// "replaced" or "appended to", for file headers.
fn structure_verb(ch: &crate::schema::tune::StructureChange) -> &'static str {
    if ch.append.is_some() {
        "appended to"
    } else {
        "replaced"
    }
}

fn write_atomic(p: &Path, text: &str) -> std::io::Result<()> {
    let tmp = p.with_file_name(format!(
        "{}.tmp",
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    ));
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, p).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}
