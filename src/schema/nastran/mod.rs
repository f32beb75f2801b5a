//! FEM normal-mode output as data (formats: docs/nastran.md): NASTRAN SOL 103 punch
//! files ([`parse_punch`]), OP2 binary output ([`read_op2`]), printed output ([`parse_f06`], with the grid point weight
//! generator, [`Gpwg`]), grid positions from the bulk data ([`read_bulk`]), and the neutral
//! modal table ([`read_neutral`]) for FEM tools other than NASTRAN. Each reader takes
//! the modal tables and skips every other block a solver writes around them. This
//! module reads; mapping grids, frames, units and normalization into a vehicle is the
//! model layer's job.

mod bulk;
mod f06;
mod neutral;
mod op2;
mod punch;

pub use bulk::{read_bulk, Bulk, BulkGrid, CoordSys};
pub use f06::{parse_f06, parse_gpwg, Gpwg};
pub use neutral::read_neutral;
pub use op2::read_op2;
pub use punch::parse_punch;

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
    /// Superelement (0: the residual structure, and files without superelements).
    pub superelement: u32,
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
    /// The f06's grid point weight generator output, when it has one.
    pub gpwg: Option<Gpwg>,
    /// Eigenvector components already in the basic system (OP2 `BOUGV1`), not in each
    /// grid's output system.
    pub in_basic: bool,
}

/// The file being read: its errors and its numbers.
pub(super) struct Src<'a> {
    pub(super) path: &'a str,
}

impl Src<'_> {
    pub(super) fn err(&self, line: usize, reason: String) -> PunchError {
        PunchError {
            path: self.path.to_string(),
            line,
            reason,
        }
    }

    /// A finite number, or an error naming the line and the field.
    pub(super) fn num(&self, s: &str, line: usize, what: &str) -> Result<f64, PunchError> {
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

/// True for a NASTRAN spaced title such as `R E A L   E I G E N V A L U E S`: a run of
/// at least six single capitals each followed by a blank.
pub(super) fn spaced_title(line: &str) -> bool {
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
