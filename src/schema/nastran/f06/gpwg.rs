//! The grid point weight generator block of an f06 (`PARAM,GRDPNT`): the FEM's rigid
//! mass properties.
//!
//! The block prints `REFERENCE POINT = n`, the 6 × 6 rigid-body mass matrix MO about
//! that point in the basic system, the mass-axis transformation S, the mass and the
//! centre of gravity per direction, the inertia I(S) about the CG, the principal
//! inertias I(Q) and their axes Q. flexmc takes the mass, CG and inertia from MO, whose
//! meaning is fixed by mechanics alone: for a rigid body of mass m whose CG lies at r
//! from the reference point, with translations then rotations as its coordinates,
//!
//! ```text
//! MO = | m·1     −m·[r×]          |      J_O = J_cg − m·[r×]²
//!      | m·[r×]   J_O             |
//! ```
//!
//! and checks the printed CG and I(S) against it (S = 1 only: a model with
//! direction-dependent masses has no single mass to give a rigid base body). The
//! generator prints mass in the model's input units divided by `PARAM,WTMASS`.

use super::super::{PunchError, Src};

/// The block's title.
pub(super) const TITLE: &str =
    "O U T P U T   F R O M   G R I D   P O I N T   W E I G H T   G E N E R A T O R";

/// The FEM's rigid mass properties from the grid point weight generator, in the FEM's
/// units (mass as printed: multiply by `PARAM,WTMASS` when the model used one) and its
/// basic system.
#[derive(Debug, Clone, PartialEq)]
pub struct Gpwg {
    /// `REFERENCE POINT =`: the grid MO is taken about (0: the basic origin).
    pub reference_point: u64,
    /// Mass.
    pub mass: f64,
    /// CG relative to the reference point, basic axes.
    pub cg_from_reference: [f64; 3],
    /// Inertia tensor about the CG, basic axes (products of inertia with their sign in
    /// the tensor, i.e. J_xy = −Σ m x y).
    pub inertia_cg: [[f64; 3]; 3],
    /// The line of the block's title.
    pub line: usize,
}

/// Which matrix the block's `*  …  *` rows belong to.
#[derive(Clone, Copy, PartialEq)]
enum Part {
    None,
    Mo,
    S,
    Is,
    Iq,
    Q,
}

/// The block being read.
pub(super) struct Parse {
    line: usize,
    reference: Option<u64>,
    part: Part,
    mo: Vec<[f64; 6]>,
    s: Vec<[f64; 3]>,
    is: Vec<[f64; 3]>,
    /// Direction rows: (mass, x-cg, y-cg, z-cg) for X, Y, Z.
    dirs: Vec<[f64; 4]>,
    q_rows: usize,
}

impl Parse {
    pub(super) fn new(line: usize) -> Parse {
        Parse {
            line,
            reference: None,
            part: Part::None,
            mo: Vec::new(),
            s: Vec::new(),
            is: Vec::new(),
            dirs: Vec::new(),
            q_rows: 0,
        }
    }

    /// One line after the title; false when the line is not the block's (it ends).
    pub(super) fn line(
        &mut self,
        src: &Src,
        line: usize,
        t: &str,
        f: &[&str],
    ) -> Result<bool, PunchError> {
        if self.q_rows == 3 {
            return Ok(false);
        }
        if t.is_empty() || t == "DIRECTION" || t.starts_with("MASS AXIS SYSTEM") {
            return Ok(true);
        }
        if let Some(v) = t.strip_prefix("REFERENCE POINT =") {
            let v = v.trim();
            self.reference =
                Some(v.parse().map_err(|_| {
                    src.err(line, format!("REFERENCE POINT = '{v}' is not a grid ID"))
                })?);
            return Ok(true);
        }
        let part = match t {
            "M O" => Some(Part::Mo),
            "S" => Some(Part::S),
            "I(S)" => Some(Part::Is),
            "I(Q)" => Some(Part::Iq),
            "Q" => Some(Part::Q),
            _ => None,
        };
        if let Some(p) = part {
            self.part = p;
            return Ok(true);
        }
        if t.starts_with('*') && t.ends_with('*') && t.len() > 1 {
            let inner = &t[1..t.len() - 1];
            let v: Vec<f64> = inner
                .split_whitespace()
                .map(|x| src.num(x, line, "grid point weight generator"))
                .collect::<Result<_, _>>()?;
            return self.matrix_row(src, line, &v).map(|()| true);
        }
        if matches!(f.first(), Some(&("X" | "Y" | "Z"))) && f.len() == 5 {
            let mut row = [0.0; 4];
            for (c, x) in f[1..].iter().enumerate() {
                row[c] = src.num(x, line, "grid point weight generator mass table")?;
            }
            self.dirs.push(row);
            return Ok(true);
        }
        Ok(false)
    }

    fn matrix_row(&mut self, src: &Src, line: usize, v: &[f64]) -> Result<(), PunchError> {
        let bad = |n: usize| {
            src.err(
                line,
                format!(
                    "grid point weight generator: a matrix row needs {n} numbers, got {}",
                    v.len()
                ),
            )
        };
        match self.part {
            Part::Mo => {
                let r: [f64; 6] = v.try_into().map_err(|_| bad(6))?;
                self.mo.push(r);
            }
            Part::S | Part::Is => {
                let r: [f64; 3] = v.try_into().map_err(|_| bad(3))?;
                if self.part == Part::S {
                    self.s.push(r);
                } else {
                    self.is.push(r);
                }
            }
            // Principal values and axes: not needed (MO says it all).
            Part::Iq => {}
            Part::Q => self.q_rows += 1,
            Part::None => {
                return Err(src.err(
                    line,
                    "grid point weight generator: a matrix row before any matrix label".into(),
                ))
            }
        }
        Ok(())
    }

    /// The mass properties, checked against the printed CG and I(S).
    pub(super) fn finish(self, src: &Src) -> Result<Gpwg, PunchError> {
        let err =
            |reason: String| src.err(self.line, format!("grid point weight generator: {reason}"));
        if self.mo.len() != 6 || self.s.len() != 3 || self.is.len() != 3 || self.dirs.len() != 3 {
            return Err(err(format!(
                "incomplete block (MO {} of 6 rows, S {} of 3, mass table {} of 3, I(S) {} of 3)",
                self.mo.len(),
                self.s.len(),
                self.dirs.len(),
                self.is.len()
            )));
        }
        let reference = self
            .reference
            .ok_or_else(|| err("no REFERENCE POINT = line".into()))?;
        let mo = &self.mo;
        let m = mo[0][0];
        let scale = m.abs().max(f64::MIN_POSITIVE);
        let tol = 1e-5;
        if !(m > 0.0) || (mo[1][1] - m).abs() > tol * scale || (mo[2][2] - m).abs() > tol * scale {
            return Err(err(format!(
                "the translational masses {}, {}, {} are not one positive mass",
                mo[0][0], mo[1][1], mo[2][2]
            )));
        }
        for (i, row) in self.s.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                if (v - want).abs() > 1e-6 {
                    return Err(err(
                        "the mass axis system S is not the basic system (direction-dependent masses): no single rigid mass to read".into(),
                    ));
                }
            }
        }
        // MO's lower-left block (rotation rows, translation columns) is m·[r×], with
        // [r×] = [[0, −z, y], [z, 0, −x], [−y, x, 0]].
        let r = [mo[5][1] / m, mo[3][2] / m, mo[4][0] / m];
        let cross = [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]];
        let mut j = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                let rr: f64 = (0..3).map(|k| cross[a][k] * cross[k][b]).sum();
                j[a][b] = mo[3 + a][3 + b] + m * rr;
            }
        }
        // The printed CG per direction (each direction's other two coordinates) and
        // I(S) agree with MO: a garbled block is refused rather than half-read. The CG
        // is compared about the basic origin only (elsewhere it needs the grid's place).
        let printed_cg = [self.dirs[1][1], self.dirs[0][2], self.dirs[0][3]];
        let length = r
            .iter()
            .chain(&printed_cg)
            .fold(1e-9_f64, |a, x| a.max(x.abs()));
        for k in 0..3 {
            if reference == 0 && (printed_cg[k] - r[k]).abs() > 1e-4 * length {
                return Err(err(format!(
                    "the printed CG {printed_cg:?} differs from MO's {r:?}"
                )));
            }
        }
        let big = j.iter().flatten().fold(1e-300_f64, |a, x| a.max(x.abs()));
        for a in 0..3 {
            for b in 0..3 {
                // Products of inertia: either sign convention of the printout.
                if (self.is[a][b].abs() - j[a][b].abs()).abs() > 1e-4 * big {
                    return Err(err(format!(
                        "the printed I(S) {:?} differs from the inertia about the CG from MO {j:?}",
                        self.is
                    )));
                }
            }
        }
        Ok(Gpwg {
            reference_point: reference,
            mass: m,
            cg_from_reference: r,
            inertia_cg: j,
            line: self.line,
        })
    }
}
