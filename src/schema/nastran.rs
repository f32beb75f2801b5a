//! NASTRAN real-eigenvalue (SOL 103) output as data: the punch file (`.pch`) of
//! `$EIGENVECTOR` blocks (formats: docs/nastran.md). Each block starts with `$TITLE`, `$SUBTITLE`,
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

/// The file being read: its errors and its numbers.
struct Src<'a> {
    path: &'a str,
}

impl Src<'_> {
    fn err(&self, line: usize, reason: String) -> PunchError {
        PunchError {
            path: self.path.to_string(),
            line,
            reason,
        }
    }

    /// A finite number, or an error naming the line and the field.
    fn num(&self, s: &str, line: usize, what: &str) -> Result<f64, PunchError> {
        let v: f64 = s
            .parse()
            .map_err(|_| self.err(line, format!("{what}: '{s}' is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(line, format!("{what}: '{s}' is not finite")))
        }
    }
}

/// Reads punch text; `path` names it in errors.
pub fn parse_punch(text: &str, path: &str) -> Result<FemModes, PunchError> {
    let src = Src { path };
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
                return Err(src.err(gl, format!("grid {g}: no -CONT- record with R1 R2 R3")));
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
                    return Err(src.err(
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
                        .ok_or_else(|| src.err(line, format!("bad subcase '{val}'")))?;
                }
                "EIGENVALUE" => {
                    finish(current.take(), &mut out);
                    current = Some(punch_eigenvalue(&src, line, val, subcase)?);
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
            return Err(src.err(
                line,
                "eigenvector data before any $EIGENVALUE record".into(),
            ));
        };
        if f.first() == Some(&"-CONT-") {
            punch_cont(&src, line, &f, pending.take(), mode)?;
            continue;
        }
        if let Some((g, _, gl)) = pending.take() {
            return Err(src.err(gl, format!("grid {g}: no -CONT- record with R1 R2 R3")));
        }
        if f.len() < 2 {
            return Err(src.err(line, format!("unreadable record '{}'", rec.trim())));
        }
        let id: u64 = f[0]
            .parse()
            .map_err(|_| src.err(line, format!("'{}' is not a grid ID", f[0])))?;
        match f[1] {
            "G" => {
                if f.len() != 5 {
                    return Err(src.err(
                        line,
                        format!("grid {id}: needs T1 T2 T3, got {} fields", f.len() - 2),
                    ));
                }
                let t = [
                    src.num(f[2], line, "T1")?,
                    src.num(f[3], line, "T2")?,
                    src.num(f[4], line, "T3")?,
                ];
                pending = Some((id, t, line));
            }
            "S" => out.scalar_points_skipped += 1,
            other => {
                return Err(src.err(
                    line,
                    format!("point {id}: unknown point type '{other}' (G or S)"),
                ));
            }
        }
    }
    if let Some((g, _, gl)) = pending {
        return Err(src.err(
            gl,
            format!("grid {g}: the file ends before its -CONT- record"),
        ));
    }
    finish(current, &mut out);
    if out.modes.is_empty() {
        return Err(src.err(0, "no $EIGENVECTOR data (not a SOL 103 punch file?)".into()));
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
    let (names, cols) =
        crate::schema::table::read_columns(path).map_err(|e| err(0, e.to_string()))?;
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
        if !(f.is_finite() && f >= 0.0 && gmass.is_finite() && gmass > 0.0) {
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

/// True for a NASTRAN spaced title such as `R E A L   E I G E N V A L U E S`: a run of
/// at least six single capitals each followed by a blank.
fn spaced_title(line: &str) -> bool {
    let b = line.as_bytes();
    let mut run = 0;
    let mut i = 0;
    while i + 1 < b.len() {
        if b[i].is_ascii_uppercase() && b[i + 1] == b' ' && (i == 0 || b[i - 1] == b' ') {
            run += 1;
            if run >= 6 {
                return true;
            }
            i += 2;
            while i < b.len() && b[i] == b' ' {
                i += 1;
            }
        } else {
            run = 0;
            i += 1;
        }
    }
    false
}

/// Reads the f06 printed output of a real-eigenvalue analysis: the `R E A L   E I G E N
/// V A L U E S` table (mode, extraction order, eigenvalue, radians, cycles, generalized
/// mass, generalized stiffness) and every `R E A L   E I G E N V E C T O R   N O .  n`
/// table (point ID, type, T1 T2 T3 R1 R2 R3), across page breaks: a line whose first
/// character is `1` starts a page (title, date, `PAGE n`), `0` is a blank-line carriage
/// control, and a table that continues on the next page repeats its `EIGENVALUE =` /
/// `CYCLES =` header. Generalized masses come from the eigenvalue table; eigenvectors
/// without a table entry keep `gen_mass` empty.
pub fn parse_f06(text: &str, path: &str) -> Result<FemModes, PunchError> {
    let src = Src { path };
    #[derive(PartialEq)]
    enum State {
        Other,
        Table,
        Vectors,
    }
    let mut state = State::Other;
    let mut out = FemModes::default();
    // (mode → generalized mass, eigenvalue) from the eigenvalue table.
    let mut table: BTreeMap<u32, (f64, f64, usize)> = BTreeMap::new();
    let mut subcase = 0u32;
    let mut eigenvalue: Option<(f64, usize)> = None;
    let mut current: Option<usize> = None;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let (cc, body) = match raw.chars().next() {
            Some(c @ ('1' | '0' | '+')) => (c, &raw[1..]),
            _ => (' ', raw),
        };
        if cc == '1' {
            // Page header: title, date, page number.
            if out.title.is_empty() {
                out.title = body
                    .split("  ")
                    .find(|s| !s.trim().is_empty())
                    .unwrap_or("")
                    .trim()
                    .to_string();
            }
            continue;
        }
        let t = body.trim();
        if t.is_empty() {
            continue;
        }
        if t.contains("C O M P L E X") {
            return Err(src.err(
                line,
                "complex eigenvalue output where real modes are expected (SOL 103)".into(),
            ));
        }
        if let Some(rest) = t.strip_prefix("SUBCASE") {
            if let Some(v) = rest.split_whitespace().next().and_then(|v| v.parse().ok()) {
                subcase = v;
            }
            continue;
        }
        if t.contains("R E A L   E I G E N V A L U E S") {
            state = State::Table;
            continue;
        }
        if let Some(v) = t.strip_prefix("EIGENVALUE =") {
            let v = v.split_whitespace().next().unwrap_or("");
            eigenvalue = Some((src.num(v, line, "EIGENVALUE")?, line));
            state = State::Vectors;
            continue;
        }
        if t.starts_with("CYCLES =") && t.contains("R E A L   E I G E N V E C T O R   N O .") {
            let n: u32 = t
                .rsplit(' ')
                .next()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| src.err(line, format!("no eigenvector number in '{t}'")))?;
            let (ev, _) = eigenvalue.take().ok_or_else(|| {
                src.err(
                    line,
                    format!("eigenvector {n} without an EIGENVALUE = line before it"),
                )
            })?;
            state = State::Vectors;
            // The same number again: the table continues after a page break.
            let same = current.map(|i| out.modes[i].mode == n && out.modes[i].subcase == subcase);
            if same != Some(true) {
                if out
                    .modes
                    .iter()
                    .any(|m| m.mode == n && m.subcase == subcase)
                {
                    return Err(src.err(
                        line,
                        format!("eigenvector {n} appears twice (subcase {subcase})"),
                    ));
                }
                out.modes.push(FemMode {
                    mode: n,
                    eigenvalue: ev,
                    subcase,
                    gen_mass: None,
                    damping: None,
                    grids: BTreeMap::new(),
                });
                current = Some(out.modes.len() - 1);
            }
            continue;
        }
        if spaced_title(t) {
            // Another result table: the eigenvector (or eigenvalue) data end here.
            state = State::Other;
            current = None;
            continue;
        }
        let f: Vec<&str> = t.split_whitespace().collect();
        match state {
            State::Other => {}
            State::Table => f06_table_row(&src, line, &f, &mut table)?,
            State::Vectors => f06_vector_row(&src, line, &f, current, &mut out)?,
        }
    }
    if out.modes.is_empty() {
        return Err(src.err(
            0,
            "no R E A L   E I G E N V E C T O R tables (not SOL 103 printed output?)".into(),
        ));
    }
    for m in &mut out.modes {
        if let Some((gm, _, _)) = table.get(&m.mode) {
            m.gen_mass = Some(*gm);
        }
    }
    Ok(out)
}

/// Every mode must carry the same grid points: a mode with fewer is a truncated file or
/// a lost page.
pub fn check_complete(m: &FemModes, path: &str) -> Result<(), PunchError> {
    let Some(first) = m.modes.first() else {
        return Ok(());
    };
    for md in &m.modes[1..] {
        if md.grids.len() != first.grids.len() || !md.grids.keys().eq(first.grids.keys()) {
            let missing: Vec<String> = first
                .grids
                .keys()
                .filter(|g| !md.grids.contains_key(g))
                .take(5)
                .map(|g| g.to_string())
                .collect();
            return Err(PunchError {
                path: path.to_string(),
                line: 0,
                reason: format!(
                    "mode {} has {} grid points, mode {} has {}{} (a truncated file or a lost page?)",
                    md.mode,
                    md.grids.len(),
                    first.mode,
                    first.grids.len(),
                    if missing.is_empty() {
                        String::new()
                    } else {
                        format!("; missing grids {}", missing.join(", "))
                    }
                ),
            });
        }
    }
    Ok(())
}

/// One line of the f06 eigenvalue table: a row (mode number, extraction order, then
/// five numbers) into `table` (mode → generalized mass, eigenvalue, line); headers
/// are skipped.
fn f06_table_row(
    src: &Src,
    line: usize,
    f: &[&str],
    table: &mut BTreeMap<u32, (f64, f64, usize)>,
) -> Result<(), PunchError> {
    // Rows: MODE NO., EXTRACTION ORDER, then five numbers; headers skipped.
    if let (Some(m), true) = (f[0].parse::<u32>().ok(), f.len() == 7) {
        let ev = src.num(f[2], line, "EIGENVALUE")?;
        let gm = src.num(f[5], line, "GENERALIZED MASS")?;
        if table.insert(m, (gm, ev, line)).is_some() {
            return Err(src.err(
                line,
                format!("mode {m} appears twice in the eigenvalue table"),
            ));
        }
    } else if f[0].parse::<u32>().is_ok() {
        return Err(src.err(
            line,
            format!("eigenvalue table row needs 7 fields, got {}", f.len()),
        ));
    }
    Ok(())
}

/// One line of an f06 eigenvector table: a grid row (`G`, six values) into the
/// current mode, a scalar point (`S`) counted and skipped; headers skipped.
fn f06_vector_row(
    src: &Src,
    line: usize,
    f: &[&str],
    current: Option<usize>,
    out: &mut FemModes,
) -> Result<(), PunchError> {
    let Ok(id) = f[0].parse::<u64>() else {
        // Column headers (POINT ID. TYPE T1 …) and messages.
        return Ok(());
    };
    let Some(i) = current else {
        return Err(src.err(
            line,
            "eigenvector data before any eigenvector header".into(),
        ));
    };
    match f.get(1) {
        Some(&"G") => {
            if f.len() != 8 {
                return Err(src.err(
                    line,
                    format!(
                        "grid {id}: needs T1 T2 T3 R1 R2 R3, got {} values",
                        f.len() - 2
                    ),
                ));
            }
            let mut v = [0.0; 6];
            for (c, name) in ["T1", "T2", "T3", "R1", "R2", "R3"].iter().enumerate() {
                v[c] = src.num(f[2 + c], line, name)?;
            }
            let m = &mut out.modes[i];
            if m.grids.insert(id, v).is_some() {
                return Err(src.err(
                    line,
                    format!("grid {id} appears twice in eigenvector {}", m.mode),
                ));
            }
        }
        Some(&"S") => out.scalar_points_skipped += 1,
        other => {
            return Err(src.err(
                line,
                format!(
                    "point {id}: unknown point type '{}' (G or S)",
                    other.unwrap_or(&"")
                ),
            ));
        }
    }
    Ok(())
}

/// A punch `$EIGENVALUE = λ  MODE = m` record's value part: the mode it starts.
fn punch_eigenvalue(
    src: &Src,
    line: usize,
    val: &str,
    subcase: u32,
) -> Result<FemMode, PunchError> {
    let mut parts = val.split_whitespace();
    let ev = parts
        .next()
        .ok_or_else(|| src.err(line, "no eigenvalue".into()))?;
    let ev = src.num(ev, line, "eigenvalue")?;
    let rest: Vec<&str> = parts.collect();
    let mode = match rest.as_slice() {
        ["MODE", "=", m, ..] => m.parse::<u32>().ok(),
        [m, ..] if m.starts_with("MODE=") => m[5..].parse::<u32>().ok(),
        _ => None,
    }
    .ok_or_else(|| src.err(line, "$EIGENVALUE record without MODE = n".into()))?;
    Ok(FemMode {
        mode,
        eigenvalue: ev,
        subcase,
        gen_mass: None,
        damping: None,
        grids: BTreeMap::new(),
    })
}

/// A punch `-CONT-` record: R1 R2 R3 of the grid record before it (`pending`: grid,
/// translations, line), stored in `mode`.
fn punch_cont(
    src: &Src,
    line: usize,
    f: &[&str],
    pending: Option<(u64, [f64; 3], usize)>,
    mode: &mut FemMode,
) -> Result<(), PunchError> {
    let Some((g, t, _)) = pending else {
        return Err(src.err(line, "-CONT- record without a grid record before it".into()));
    };
    if f.len() != 4 {
        return Err(src.err(
            line,
            format!(
                "grid {g}: -CONT- needs R1 R2 R3, got {} fields",
                f.len() - 1
            ),
        ));
    }
    let r = [
        src.num(f[1], line, "R1")?,
        src.num(f[2], line, "R2")?,
        src.num(f[3], line, "R3")?,
    ];
    if mode
        .grids
        .insert(g, [t[0], t[1], t[2], r[0], r[1], r[2]])
        .is_some()
    {
        return Err(src.err(
            line,
            format!("grid {g} appears twice in mode {}", mode.mode),
        ));
    }
    Ok(())
}
