//! The neutral modal table (CSV or Parquet) for FEM tools other than NASTRAN.

use std::collections::BTreeMap;

use super::{FemMode, FemModes, PunchError};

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
                    superelement: 0,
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
