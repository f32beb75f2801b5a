//! NASTRAN real-eigenvalue (SOL 103) output as data: the punch file (`.pch`) of
//! `$EIGENVECTOR` blocks (DOMAIN.md §8). Each block starts with `$TITLE`, `$SUBTITLE`,
//! `$LABEL`, `$EIGENVECTOR`, `$REAL OUTPUT`, `$SUBCASE ID = n` and `$EIGENVALUE = λ
//! MODE = m` records; each grid point is a `G` record (ID, type, T1 T2 T3) and a
//! `-CONT-` record (R1 R2 R3); a scalar point is one `S` record and is skipped (and
//! counted). Columns 73–80 hold NASTRAN's record sequence number and are ignored, so
//! the values are read as whitespace-separated fields (small and large field output
//! alike). Also the neutral modal table (CSV or Parquet: `mode, freq_hz, gen_mass,
//! grid, t1, t2, t3, r1, r2, r3`, optional `damping`) for programs whose FEM tool is not
//! NASTRAN. This module reads; mapping grids, frames, units and normalization into a
//! vehicle is the model layer's job.

use std::collections::BTreeMap;

/// Why a punch file could not be read: the file, the line (1-based) and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}:{line}: {reason}")]
pub struct PunchError {
    /// The file.
    pub path: String,
    /// The line, 1-based (0: the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// One mode's eigenvector.
#[derive(Debug, Clone, PartialEq)]
pub struct FemMode {
    /// Mode number (`MODE =`).
    pub mode: u32,
    /// Eigenvalue λ = ω², (rad/s)².
    pub eigenvalue: f64,
    /// Subcase (`$SUBCASE ID =`; 0 in a neutral table).
    pub subcase: u32,
    /// Generalized mass as the FEM printed it (the f06 table or a neutral table's
    /// `gen_mass`; a punch file has none).
    pub gen_mass: Option<f64>,
    /// Modal damping ratio ζ, when the source gives one.
    pub damping: Option<f64>,
    /// Grid ID → [T1, T2, T3, R1, R2, R3] in the FEM's output frame and units.
    pub grids: BTreeMap<u64, [f64; 6]>,
}

impl FemMode {
    /// Natural frequency, Hz (√λ / 2π; a slightly negative λ of a rigid-body mode
    /// gives 0).
    pub fn freq_hz(&self) -> f64 {
        self.eigenvalue.max(0.0).sqrt() / std::f64::consts::TAU
    }
}

/// Normal modes read from a FEM output: a punch file's eigenvectors or a neutral table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FemModes {
    /// `$TITLE` of the first block.
    pub title: String,
    /// Every mode, in file order.
    pub modes: Vec<FemMode>,
    /// Scalar-point records skipped.
    pub scalar_points_skipped: usize,
}

/// Reads punch text; `path` names it in errors.
pub fn parse_punch(text: &str, path: &str) -> Result<FemModes, PunchError> {
    let err = |line: usize, reason: String| PunchError {
        path: path.to_string(),
        line,
        reason,
    };
    let num = |s: &str, line: usize, what: &str| -> Result<f64, PunchError> {
        let v: f64 = s
            .parse()
            .map_err(|_| err(line, format!("{what}: '{s}' is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(err(line, format!("{what}: '{s}' is not finite")))
        }
    };
    let mut out = FemModes::default();
    let mut subcase = 0u32;
    let mut in_vectors = false;
    let mut current: Option<FemMode> = None;
    // A grid record waiting for its -CONT- record: (grid, T1..T3, its line).
    let mut pending: Option<(u64, [f64; 3], usize)> = None;
    let finish = |m: Option<FemMode>, out: &mut FemModes| {
        if let Some(m) = m {
            out.modes.push(m);
        }
    };
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        // Columns 73–80: the record sequence number.
        let rec: String = raw.chars().take(72).collect();
        let rec = rec.trim_end();
        if rec.trim().is_empty() {
            continue;
        }
        if let Some(h) = rec.strip_prefix('$') {
            if let Some((g, _, gl)) = pending.take() {
                return Err(err(gl, format!("grid {g}: no -CONT- record with R1 R2 R3")));
            }
            let h = h.trim();
            let (key, val) = match h.split_once('=') {
                Some((a, b)) => (a.trim().to_ascii_uppercase(), b.trim()),
                None => (h.to_ascii_uppercase(), ""),
            };
            match key.as_str() {
                "TITLE" => {
                    if out.title.is_empty() {
                        out.title = val.to_string();
                    }
                }
                "SUBTITLE" | "LABEL" => {}
                "EIGENVECTOR" => in_vectors = true,
                "REAL OUTPUT" => {}
                k if k.contains("REAL-IMAGINARY") || k.contains("MAGNITUDE-PHASE") => {
                    return Err(err(
                        line,
                        format!(
                            "complex output (${}) where real eigenvectors are expected (SOL 103)",
                            h
                        ),
                    ));
                }
                "SUBCASE ID" => {
                    subcase = val
                        .split_whitespace()
                        .next()
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| err(line, format!("bad subcase '{val}'")))?;
                }
                "EIGENVALUE" => {
                    // "$EIGENVALUE = λ  MODE = m"
                    let mut parts = val.split_whitespace();
                    let ev = parts
                        .next()
                        .ok_or_else(|| err(line, "no eigenvalue".into()))?;
                    let ev = num(ev, line, "eigenvalue")?;
                    let rest: Vec<&str> = parts.collect();
                    let mode = match rest.as_slice() {
                        ["MODE", "=", m, ..] => m.parse::<u32>().ok(),
                        [m, ..] if m.starts_with("MODE=") => m[5..].parse::<u32>().ok(),
                        _ => None,
                    }
                    .ok_or_else(|| err(line, "$EIGENVALUE record without MODE = n".into()))?;
                    finish(current.take(), &mut out);
                    current = Some(FemMode {
                        mode,
                        eigenvalue: ev,
                        subcase,
                        gen_mass: None,
                        damping: None,
                        grids: BTreeMap::new(),
                    });
                }
                _ => {
                    // Other headers of other result types end an eigenvector block.
                    in_vectors = key.contains("EIGENVECTOR");
                }
            }
            continue;
        }
        if !in_vectors {
            continue;
        }
        let f: Vec<&str> = rec.split_whitespace().collect();
        let Some(mode) = current.as_mut() else {
            return Err(err(
                line,
                "eigenvector data before any $EIGENVALUE record".into(),
            ));
        };
        if f.first() == Some(&"-CONT-") {
            let Some((g, t, _)) = pending.take() else {
                return Err(err(
                    line,
                    "-CONT- record without a grid record before it".into(),
                ));
            };
            if f.len() != 4 {
                return Err(err(
                    line,
                    format!(
                        "grid {g}: -CONT- needs R1 R2 R3, got {} fields",
                        f.len() - 1
                    ),
                ));
            }
            let r = [
                num(f[1], line, "R1")?,
                num(f[2], line, "R2")?,
                num(f[3], line, "R3")?,
            ];
            if mode
                .grids
                .insert(g, [t[0], t[1], t[2], r[0], r[1], r[2]])
                .is_some()
            {
                return Err(err(
                    line,
                    format!("grid {g} appears twice in mode {}", mode.mode),
                ));
            }
            continue;
        }
        if let Some((g, _, gl)) = pending.take() {
            return Err(err(gl, format!("grid {g}: no -CONT- record with R1 R2 R3")));
        }
        if f.len() < 2 {
            return Err(err(line, format!("unreadable record '{}'", rec.trim())));
        }
        let id: u64 = f[0]
            .parse()
            .map_err(|_| err(line, format!("'{}' is not a grid ID", f[0])))?;
        match f[1] {
            "G" => {
                if f.len() != 5 {
                    return Err(err(
                        line,
                        format!("grid {id}: needs T1 T2 T3, got {} fields", f.len() - 2),
                    ));
                }
                let t = [
                    num(f[2], line, "T1")?,
                    num(f[3], line, "T2")?,
                    num(f[4], line, "T3")?,
                ];
                pending = Some((id, t, line));
            }
            "S" => out.scalar_points_skipped += 1,
            other => {
                return Err(err(
                    line,
                    format!("point {id}: unknown point type '{other}' (G or S)"),
                ));
            }
        }
    }
    if let Some((g, _, gl)) = pending {
        return Err(err(
            gl,
            format!("grid {g}: the file ends before its -CONT- record"),
        ));
    }
    finish(current, &mut out);
    if out.modes.is_empty() {
        return Err(err(
            0,
            "no $EIGENVECTOR data (not a SOL 103 punch file?)".into(),
        ));
    }
    Ok(out)
}

/// Reads a neutral modal table: one row per (mode, grid) with the columns `mode,
/// freq_hz, gen_mass, grid, t1, t2, t3, r1, r2, r3` and optionally `damping`; a mode's
/// frequency, generalized mass and damping must agree on all its rows.
pub fn read_neutral(path: &std::path::Path) -> Result<FemModes, PunchError> {
    let shown = path.display().to_string();
    let err = |line: usize, reason: String| PunchError {
        path: shown.clone(),
        line,
        reason,
    };
    let (names, cols) = crate::schema::table::read_columns(path).map_err(|e| err(0, e))?;
    let col = |name: &str| -> Result<Option<&Vec<f64>>, PunchError> {
        match names.iter().position(|n| n == name) {
            Some(i) if cols[i].is_empty() && !cols.iter().all(|c| c.is_empty()) => {
                Err(err(0, format!("column {name}: not numeric")))
            }
            Some(i) => Ok(Some(&cols[i])),
            None => Ok(None),
        }
    };
    let need = |name: &str| -> Result<&Vec<f64>, PunchError> {
        col(name)?.ok_or_else(|| {
            err(
                0,
                format!("no column '{name}' (columns: {})", names.join(", ")),
            )
        })
    };
    let (mode, freq, gm, grid) = (
        need("mode")?,
        need("freq_hz")?,
        need("gen_mass")?,
        need("grid")?,
    );
    let comps = [
        need("t1")?,
        need("t2")?,
        need("t3")?,
        need("r1")?,
        need("r2")?,
        need("r3")?,
    ];
    let damping = col("damping")?;
    let mut out = FemModes {
        title: shown.clone(),
        ..Default::default()
    };
    let whole = |x: f64, what: &str, row: usize| -> Result<u64, PunchError> {
        if x.is_finite() && x >= 0.0 && x.fract() == 0.0 {
            Ok(x as u64)
        } else {
            Err(err(row, format!("{what}: {x} is not a whole number")))
        }
    };
    for r in 0..mode.len() {
        // Rows are numbered as in the file (header line 1) for CSV; as data rows for Parquet.
        let row = r + 2;
        let m = whole(mode[r], "mode", row)? as u32;
        let g = whole(grid[r], "grid", row)?;
        let (f, gmass) = (freq[r], gm[r]);
        if !(f.is_finite() && f >= 0.0) || !(gmass.is_finite() && gmass > 0.0) {
            return Err(err(
                row,
                format!(
                    "mode {m}: freq_hz {f} and gen_mass {gmass} must be finite, gen_mass positive"
                ),
            ));
        }
        let z = damping.map(|d| d[r]);
        let mut v = [0.0; 6];
        for (c, vals) in comps.iter().enumerate() {
            v[c] = vals[r];
            if !v[c].is_finite() {
                return Err(err(
                    row,
                    format!(
                        "mode {m} grid {g}: component {} is not finite",
                        ["t1", "t2", "t3", "r1", "r2", "r3"][c]
                    ),
                ));
            }
        }
        let idx = match out.modes.iter().position(|x| x.mode == m) {
            Some(i) => i,
            None => {
                out.modes.push(FemMode {
                    mode: m,
                    eigenvalue: (std::f64::consts::TAU * f).powi(2),
                    subcase: 0,
                    gen_mass: Some(gmass),
                    damping: z,
                    grids: BTreeMap::new(),
                });
                out.modes.len() - 1
            }
        };
        let md = &mut out.modes[idx];
        let f0 = md.freq_hz();
        if (f0 - f).abs() > 1e-12 * f.max(1.0) || md.gen_mass != Some(gmass) || md.damping != z {
            return Err(err(
                row,
                format!("mode {m}: freq_hz, gen_mass or damping differ from its first row"),
            ));
        }
        if md.grids.insert(g, v).is_some() {
            return Err(err(row, format!("grid {g} appears twice in mode {m}")));
        }
    }
    if out.modes.is_empty() {
        return Err(err(0, "no rows".into()));
    }
    Ok(out)
}
