//! The punch file (`.pch`) of a SOL 103 run.

use std::collections::BTreeMap;

use super::{FemMode, FemModes, PunchError, Src};

/// What the records after a punch block's `$` headers are.
#[derive(Clone, Copy, PartialEq)]
enum Block {
    /// Before any result header (or after `$TITLE` restarts the header).
    Unknown,
    /// `$EIGENVECTOR` with `$REAL OUTPUT`: the modes.
    Vectors,
    /// `$DISPLACEMENTS`: a SOL 103 run's modes when an `$EIGENVALUE` record follows,
    /// otherwise a static result, skipped.
    Displacements,
    /// Any other result (`$ELEMENT FORCES`, `$ELEMENT STRESSES`, `$SPCF`, `$OLOAD`, …):
    /// skipped whatever its records look like.
    Other,
}

/// Reads punch text; `path` names it in errors. Only `$EIGENVECTOR` (and a SOL 103
/// run's `$DISPLACEMENTS`) blocks of `$REAL OUTPUT` are read; every other punched
/// result is skipped by its `$` header, whatever its records look like. Each block's
/// header starts at `$TITLE`; the mode starts at its `$EIGENVALUE = λ MODE = m` record.
pub fn parse_punch(text: &str, path: &str) -> Result<FemModes, PunchError> {
    let src = Src { path };
    let mut out = FemModes::default();
    let mut subcase = 0u32;
    let mut block = Block::Unknown;
    let mut current: Option<FemMode> = None;
    // A grid record waiting for its -CONT- records: (grid, the values so far, its line).
    let mut pending: Option<(u64, Vec<f64>, usize)> = None;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        // Columns 73–80: the record sequence number.
        let rec: String = raw.chars().take(72).collect();
        let rec = rec.trim_end();
        if rec.trim().is_empty() {
            continue;
        }
        if let Some(h) = rec.strip_prefix('$') {
            if let Some(p) = pending.take() {
                return Err(incomplete(&src, p));
            }
            punch_header(
                &src,
                line,
                h.trim(),
                &mut block,
                &mut subcase,
                &mut current,
                &mut out,
            )?;
            continue;
        }
        if block == Block::Other || block == Block::Unknown {
            continue;
        }
        let f: Vec<&str> = rec.split_whitespace().collect();
        let Some(mode) = current.as_mut() else {
            if block == Block::Displacements {
                continue;
            }
            return Err(src.err(
                line,
                "eigenvector data before any $EIGENVALUE record".into(),
            ));
        };
        if f.first() == Some(&"-CONT-") {
            pending = punch_cont(&src, line, &f, pending.take(), mode)?;
            continue;
        }
        if let Some(p) = pending.take() {
            return Err(incomplete(&src, p));
        }
        pending = punch_point(&src, line, &f, &mut out.scalar_points_skipped)?;
        if pending.as_ref().is_some_and(|p| p.1.len() == 6) {
            // All six on one record: nothing continues it.
            pending = punch_cont(&src, line, &["-CONT-"], pending.take(), mode)?;
        }
    }
    if let Some((g, _, gl)) = pending {
        return Err(src.err(
            gl,
            format!("grid {g}: the file ends before its -CONT- record"),
        ));
    }
    out.modes.extend(current);
    if out.modes.is_empty() {
        return Err(src.err(0, "no $EIGENVECTOR data (not a SOL 103 punch file?)".into()));
    }
    Ok(out)
}

/// One `$` header record (`h` without the `$`): the block kind, the subcase, and the
/// mode an `$EIGENVALUE` record of an eigenvector block starts.
fn punch_header(
    src: &Src,
    line: usize,
    h: &str,
    block: &mut Block,
    subcase: &mut u32,
    current: &mut Option<FemMode>,
    out: &mut FemModes,
) -> Result<(), PunchError> {
    let (key, val) = match h.split_once('=') {
        Some((a, b)) => (a.trim().to_ascii_uppercase(), b.trim()),
        None => (h.to_ascii_uppercase(), ""),
    };
    match key.as_str() {
        "TITLE" => {
            if out.title.is_empty() {
                out.title = val.to_string();
            }
            *block = Block::Unknown;
        }
        "SUBTITLE" | "LABEL" => {}
        "EIGENVECTOR" => {
            out.modes.extend(current.take());
            *block = Block::Vectors;
        }
        "DISPLACEMENTS" | "DISPLACEMENT" => {
            out.modes.extend(current.take());
            *block = Block::Displacements;
        }
        "REAL OUTPUT" => {}
        k if k.contains("REAL-IMAGINARY") || k.contains("MAGNITUDE-PHASE") => {
            if matches!(*block, Block::Vectors | Block::Displacements) {
                return Err(src.err(
                    line,
                    format!("complex output (${h}) where real eigenvectors are expected (SOL 103)"),
                ));
            }
        }
        "SUBCASE ID" => {
            *subcase = val
                .split_whitespace()
                .next()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| src.err(line, format!("bad subcase '{val}'")))?;
        }
        "EIGENVALUE" if matches!(*block, Block::Vectors | Block::Displacements) => {
            out.modes.extend(current.take());
            let mode = punch_eigenvalue(src, line, val, *subcase)?;
            if out
                .modes
                .iter()
                .any(|m| m.mode == mode.mode && m.subcase == mode.subcase)
            {
                return Err(src.err(
                    line,
                    format!(
                        "mode {} appears twice (subcase {})",
                        mode.mode, mode.subcase
                    ),
                ));
            }
            *current = Some(mode);
        }
        // A mode's element forces, stresses or SPC forces carry $EIGENVALUE too.
        "EIGENVALUE" | "ELEMENT TYPE" | "ELEMENT ID" => {}
        _ => {
            // Any other result type: its records are not eigenvectors.
            out.modes.extend(current.take());
            *block = Block::Other;
        }
    }
    Ok(())
}

/// A point record of an eigenvector block: a grid (`G`, T1 T2 T3, waiting for its
/// `-CONT-`) or a scalar point (`S`, counted and skipped).
fn punch_point(
    src: &Src,
    line: usize,
    f: &[&str],
    scalars: &mut usize,
) -> Result<Option<(u64, Vec<f64>, usize)>, PunchError> {
    if f.len() < 2 {
        return Err(src.err(line, format!("unreadable record '{}'", f.join(" "))));
    }
    let id: u64 = f[0]
        .parse()
        .map_err(|_| src.err(line, format!("'{}' is not a grid ID", f[0])))?;
    match f[1] {
        "G" => {
            // T1 T2 T3 in small field; the rest on -CONT- records.
            if f.len() < 3 || f.len() > 8 {
                return Err(src.err(
                    line,
                    format!("grid {id}: needs T1 T2 T3, got {} fields", f.len() - 2),
                ));
            }
            let names = ["T1", "T2", "T3", "R1", "R2", "R3"];
            let v = f[2..]
                .iter()
                .zip(names)
                .map(|(x, n)| src.num(x, line, n))
                .collect::<Result<Vec<f64>, _>>()?;
            Ok(Some((id, v, line)))
        }
        "S" => {
            *scalars += 1;
            Ok(None)
        }
        other => Err(src.err(
            line,
            format!("point {id}: unknown point type '{other}' (G or S)"),
        )),
    }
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
        superelement: 0,
        gen_mass: None,
        damping: None,
        grids: BTreeMap::new(),
    })
}

/// A grid whose values ended before its sixth.
fn incomplete(src: &Src, (g, v, gl): (u64, Vec<f64>, usize)) -> PunchError {
    src.err(
        gl,
        format!(
            "grid {g}: {} of its 6 values (T1 T2 T3 R1 R2 R3): no -CONT- record with R1 R2 R3",
            v.len()
        ),
    )
}

/// A punch `-CONT-` record: more values of the grid record before it (`pending`:
/// grid, values so far, line); with all six, the grid is stored in `mode` and nothing
/// is pending any more. Small field has R1 R2 R3 on one continuation; wider fields
/// spread the six values over more records.
fn punch_cont(
    src: &Src,
    line: usize,
    f: &[&str],
    pending: Option<(u64, Vec<f64>, usize)>,
    mode: &mut FemMode,
) -> Result<Option<(u64, Vec<f64>, usize)>, PunchError> {
    let Some((g, mut v, gl)) = pending else {
        return Err(src.err(line, "-CONT- record without a grid record before it".into()));
    };
    let names = ["T1", "T2", "T3", "R1", "R2", "R3"];
    if (f.len() < 2 && v.len() < 6) || v.len() + f.len() - 1 > 6 {
        return Err(src.err(
            line,
            format!(
                "grid {g}: -CONT- needs R1 R2 R3, got {} fields",
                f.len() - 1
            ),
        ));
    }
    for x in &f[1..] {
        let n = names[v.len()];
        v.push(src.num(x, line, n)?);
    }
    if v.len() < 6 {
        return Ok(Some((g, v, gl)));
    }
    let row: [f64; 6] = v.try_into().expect("six values");
    if mode.grids.insert(g, row).is_some() {
        return Err(src.err(
            line,
            format!("grid {g} appears twice in mode {}", mode.mode),
        ));
    }
    Ok(None)
}
