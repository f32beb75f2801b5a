//! NASTRAN real-eigenvalue (SOL 103) output as data: the punch file (`.pch`) of
//! `$EIGENVECTOR` blocks (DOMAIN.md §8). Each block starts with `$TITLE`, `$SUBTITLE`,
//! `$LABEL`, `$EIGENVECTOR`, `$REAL OUTPUT`, `$SUBCASE ID = n` and `$EIGENVALUE = λ
//! MODE = m` records; each grid point is a `G` record (ID, type, T1 T2 T3) and a
//! `-CONT-` record (R1 R2 R3); a scalar point is one `S` record and is skipped (and
//! counted). Columns 73–80 hold NASTRAN's record sequence number and are ignored, so
//! the values are read as whitespace-separated fields (small and large field output
//! alike). This module reads; mapping grids, frames, units and normalization into a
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
pub struct PunchMode {
    /// Mode number (`MODE =`).
    pub mode: u32,
    /// Eigenvalue λ = ω², (rad/s)².
    pub eigenvalue: f64,
    /// Subcase (`$SUBCASE ID =`).
    pub subcase: u32,
    /// Grid ID → [T1, T2, T3, R1, R2, R3] in the FEM's output frame and units.
    pub grids: BTreeMap<u64, [f64; 6]>,
}

impl PunchMode {
    /// Natural frequency, Hz (√λ / 2π; a slightly negative λ of a rigid-body mode
    /// gives 0).
    pub fn freq_hz(&self) -> f64 {
        self.eigenvalue.max(0.0).sqrt() / std::f64::consts::TAU
    }
}

/// A punch file's eigenvectors.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Punch {
    /// `$TITLE` of the first block.
    pub title: String,
    /// Every mode, in file order.
    pub modes: Vec<PunchMode>,
    /// Scalar-point records skipped.
    pub scalar_points_skipped: usize,
}

/// Reads punch text; `path` names it in errors.
pub fn parse_punch(text: &str, path: &str) -> Result<Punch, PunchError> {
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
    let mut out = Punch::default();
    let mut subcase = 0u32;
    let mut in_vectors = false;
    let mut current: Option<PunchMode> = None;
    // A grid record waiting for its -CONT- record: (grid, T1..T3, its line).
    let mut pending: Option<(u64, [f64; 3], usize)> = None;
    let finish = |m: Option<PunchMode>, out: &mut Punch| {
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
                    current = Some(PunchMode {
                        mode,
                        eigenvalue: ev,
                        subcase,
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
