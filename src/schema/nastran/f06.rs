//! The printed output (`.f06`) of a SOL 103 run, as either NASTRAN vendor writes it.
//!
//! Only three blocks are read: the real eigenvalue table, the real eigenvector tables
//! and the grid point weight generator ([`Gpwg`]). A table ends at the first line that
//! is not one of its rows (a page header, a carriage control not followed by a row, a
//! message, a blank, another title), so whatever a solver prints between or after the
//! tables (the deck echo, messages, OUTPUT2 notices and trailers, SPC force and load
//! resultants, element forces and stresses, strain energies) is skipped. A table
//! continued on the next page repeats its title, which reopens it. A fatal message
//! anywhere, and complex eigenvalue output, refuse the file.

use std::collections::BTreeMap;

use super::{FemMode, FemModes, PunchError, Src};

mod gpwg;

pub use gpwg::Gpwg;

/// The lines of a page header (after the `1` line) that may carry `SUBCASE n` and
/// `SUPERELEMENT n` labels.
const HEADER_LINES: usize = 3;

/// Which table the line before was in.
#[derive(Clone, Copy, PartialEq)]
enum State {
    Other,
    /// The eigenvalue table, with the rows read since its title.
    Eigenvalues {
        rows: usize,
    },
    /// The eigenvector table of `out.modes[i]`, with the rows read since its title.
    Vectors {
        i: usize,
        rows: usize,
    },
    /// The grid point weight generator block.
    Gpwg,
}

/// The eigenvalue table's row: mode → (generalized mass, eigenvalue, line), per
/// (superelement, subcase).
type EigenTable = BTreeMap<(u32, u32, u32), (f64, f64, usize)>;

/// The reading position: the labels of the page and the table being read.
struct Reader<'a> {
    src: Src<'a>,
    out: FemModes,
    table: EigenTable,
    state: State,
    subcase: u32,
    superelement: u32,
    header_left: usize,
    /// `EIGENVALUE =` just read, waiting for its eigenvector title.
    eigenvalue: Option<f64>,
    /// The last eigenvector table's mode, which a page break may continue.
    last: Option<usize>,
    gpwg: Option<gpwg::Parse>,
}

/// Reads the f06 printed output of a real-eigenvalue analysis: the `R E A L   E I G E N
/// V A L U E S` table (mode number, extraction order, eigenvalue ω², ω in rad/s, cycles
/// in Hz, generalized mass, generalized stiffness), every `R E A L   E I G E N V E C T O R
/// N O .  n` table (point ID, type, T1 T2 T3 R1 R2 R3) and the grid point weight
/// generator output, across page breaks; every mode is tagged with the subcase and
/// superelement its page header names. Generalized masses come from the eigenvalue
/// table; eigenvectors without a table entry keep `gen_mass` empty.
pub fn parse_f06(text: &str, path: &str) -> Result<FemModes, PunchError> {
    let r = read(text, path)?;
    let Reader {
        src,
        mut out,
        table,
        ..
    } = r;
    if out.modes.is_empty() {
        return Err(src.err(
            0,
            "no R E A L   E I G E N V E C T O R tables (not SOL 103 printed output?)".into(),
        ));
    }
    for m in &mut out.modes {
        // A table printed on a page without a subcase label belongs to its superelement.
        let row = table
            .get(&(m.superelement, m.subcase, m.mode))
            .or_else(|| table.get(&(m.superelement, 0, m.mode)));
        if let Some((gm, _, _)) = row {
            m.gen_mass = Some(*gm);
        }
    }
    Ok(out)
}

/// Reads every line into a [`Reader`].
fn read<'a>(text: &str, path: &'a str) -> Result<Reader<'a>, PunchError> {
    let mut r = Reader {
        src: Src { path },
        out: FemModes::default(),
        table: EigenTable::new(),
        state: State::Other,
        subcase: 0,
        superelement: 0,
        header_left: 0,
        eigenvalue: None,
        last: None,
        gpwg: None,
    };
    for (k, raw) in text.lines().enumerate() {
        r.line(k + 1, raw)?;
    }
    if let Some(g) = r.gpwg.take() {
        r.out.gpwg = Some(g.finish(&r.src)?);
    }
    Ok(r)
}

/// The grid point weight generator output of an f06 (any solution sequence).
pub fn parse_gpwg(text: &str, path: &str) -> Result<Gpwg, PunchError> {
    let r = read(text, path)?;
    r.out.gpwg.ok_or_else(|| {
        r.src.err(
            0,
            format!("no '{}' block (the run needs PARAM,GRDPNT)", gpwg::TITLE),
        )
    })
}

impl Reader<'_> {
    fn line(&mut self, line: usize, raw: &str) -> Result<(), PunchError> {
        let (cc, body) = match raw.chars().next() {
            Some(c @ ('1' | '0' | '+')) => (c, &raw[1..]),
            _ => (' ', raw),
        };
        let t = body.trim();
        if cc == '1' {
            self.page_header(t);
            return Ok(());
        }
        if t.starts_with("***") && t.contains("FATAL") {
            return Err(self.src.err(
                line,
                format!("the solver stopped with a fatal message: {t}"),
            ));
        }
        if t.contains("C O M P L E X   E I G E N") {
            return Err(self.src.err(
                line,
                "complex eigenvalue output where real modes are expected (SOL 103)".into(),
            ));
        }
        if self.header_left > 0 {
            self.header_left -= 1;
            if self.labels(t) {
                return Ok(());
            }
        }
        let f: Vec<&str> = t.split_whitespace().collect();
        // Inside a table: its rows, or (before the first row) blanks and column headers;
        // anything else ends it and is read as any other line.
        match self.state {
            State::Eigenvalues { rows } => {
                if let Some((m, ev, gm)) = eigen_row(&self.src, line, &f)? {
                    let key = (self.superelement, self.subcase, m);
                    if self.table.insert(key, (gm, ev, line)).is_some() {
                        return Err(self.src.err(
                            line,
                            format!("mode {m} appears twice in the eigenvalue table"),
                        ));
                    }
                    self.state = State::Eigenvalues { rows: rows + 1 };
                    return Ok(());
                }
                if rows == 0 && (f.is_empty() || matches!(f[0], "MODE" | "NO.")) {
                    return Ok(());
                }
                self.state = State::Other;
            }
            State::Vectors { i, rows } => {
                if self.vector_row(line, &f, i)? {
                    self.state = State::Vectors { i, rows: rows + 1 };
                    return Ok(());
                }
                // Before the first row: the table's own header lines, whichever order
                // the vendor prints them in.
                let header = t.starts_with("POINT ID")
                    || t.starts_with("EIGENVALUE =")
                    || t.starts_with("CYCLES =");
                if rows == 0 && (f.is_empty() || header) {
                    return Ok(());
                }
                self.state = State::Other;
            }
            State::Gpwg => {
                let g = self.gpwg.as_mut().expect("a GPWG block is being read");
                if g.line(&self.src, line, t, &f)? {
                    return Ok(());
                }
                self.state = State::Other;
            }
            State::Other => {}
        }
        self.other_line(line, t)
    }

    /// A page header: the title of the first, and the labels the next lines carry.
    fn page_header(&mut self, t: &str) {
        if self.out.title.is_empty() {
            self.out.title = t
                .split("  ")
                .find(|s| !s.trim().is_empty())
                .unwrap_or("")
                .trim()
                .to_string();
        }
        self.state = State::Other;
        // Each page names its superelement; pages of the residual structure do not.
        self.superelement = 0;
        self.header_left = HEADER_LINES;
        self.labels(t);
    }

    /// `SUBCASE n` and `SUPERELEMENT n` anywhere on a header line; true if it had one.
    fn labels(&mut self, t: &str) -> bool {
        let w: Vec<&str> = t.split_whitespace().collect();
        let mut found = false;
        for p in w.windows(2) {
            let Ok(n) = p[1].parse::<u32>() else {
                continue;
            };
            match p[0] {
                "SUBCASE" => {
                    self.subcase = n;
                    found = true;
                }
                "SUPERELEMENT" => {
                    self.superelement = n;
                    found = true;
                }
                _ => {}
            }
        }
        found
    }

    /// A line outside the tables: a table title, an `EIGENVALUE =` header, or
    /// anything else (skipped).
    fn other_line(&mut self, line: usize, t: &str) -> Result<(), PunchError> {
        if t.is_empty() {
            return Ok(());
        }
        if t.contains("R E A L   E I G E N V A L U E S") {
            self.state = State::Eigenvalues { rows: 0 };
            return Ok(());
        }
        if t.contains(gpwg::TITLE) {
            if self.gpwg.is_some() || self.out.gpwg.is_some() {
                return Err(self.src.err(
                    line,
                    "a second grid point weight generator block (one per file is read)".into(),
                ));
            }
            self.gpwg = Some(gpwg::Parse::new(line));
            self.state = State::Gpwg;
            return Ok(());
        }
        if let Some(v) = t.strip_prefix("EIGENVALUE =") {
            let v = v.split_whitespace().next().unwrap_or("");
            self.eigenvalue = Some(self.src.num(v, line, "EIGENVALUE")?);
            return Ok(());
        }
        if let Some(pos) = t.find("R E A L   E I G E N V E C T O R   N O .") {
            return self.vector_title(line, &t[pos..]);
        }
        if super::spaced_title(t) {
            // Another result table (forces, stresses, strain energy): its EIGENVALUE =
            // header is not an eigenvector's.
            self.eigenvalue = None;
        }
        Ok(())
    }

    /// `R E A L   E I G E N V E C T O R   N O .  n`: a new mode's table, or the same
    /// mode's continued after a page break.
    fn vector_title(&mut self, line: usize, t: &str) -> Result<(), PunchError> {
        let n: u32 = t
            .rsplit(' ')
            .next()
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| {
                self.src
                    .err(line, format!("no eigenvector number in '{t}'"))
            })?;
        let ev = self.eigenvalue.take();
        let (se, sc) = (self.superelement, self.subcase);
        let same = |m: &FemMode| m.mode == n && m.subcase == sc && m.superelement == se;
        if let Some(i) = self.last.filter(|&i| same(&self.out.modes[i])) {
            self.state = State::Vectors { i, rows: 0 };
            return Ok(());
        }
        if self.out.modes.iter().any(same) {
            return Err(self.src.err(
                line,
                format!("eigenvector {n} appears twice (subcase {sc}, superelement {se})"),
            ));
        }
        // Without its EIGENVALUE = line the eigenvalue table gives it.
        let eigenvalue = match ev.or_else(|| {
            self.table
                .get(&(se, sc, n))
                .or_else(|| self.table.get(&(se, 0, n)))
                .map(|r| r.1)
        }) {
            Some(v) => v,
            None => {
                return Err(self.src.err(
                    line,
                    format!("eigenvector {n} without an EIGENVALUE = line or a row of the eigenvalue table before it"),
                ))
            }
        };
        self.out.modes.push(FemMode {
            mode: n,
            eigenvalue,
            subcase: sc,
            superelement: se,
            gen_mass: None,
            damping: None,
            grids: BTreeMap::new(),
        });
        let i = self.out.modes.len() - 1;
        self.last = Some(i);
        self.state = State::Vectors { i, rows: 0 };
        Ok(())
    }

    /// One line of an eigenvector table: a grid row (`G`, six values) into mode `i`,
    /// a scalar point row (`S`, one to six values) counted and skipped. False if the
    /// line is not a row.
    fn vector_row(&mut self, line: usize, f: &[&str], i: usize) -> Result<bool, PunchError> {
        let (Some(id), Some(kind)) = (f.first(), f.get(1)) else {
            return Ok(false);
        };
        let Ok(id) = id.parse::<u64>() else {
            return Ok(false);
        };
        match *kind {
            "G" => {
                if f.len() != 8 {
                    if f[2..].iter().all(|v| real(v)) {
                        return Err(self.src.err(
                            line,
                            format!(
                                "grid {id}: needs T1 T2 T3 R1 R2 R3, got {} values",
                                f.len() - 2
                            ),
                        ));
                    }
                    return Ok(false);
                }
                if !f[2..].iter().all(|v| real(v)) {
                    return Ok(false);
                }
                let mut v = [0.0; 6];
                for (c, name) in ["T1", "T2", "T3", "R1", "R2", "R3"].iter().enumerate() {
                    v[c] = self.src.num(f[2 + c], line, name)?;
                }
                let m = &mut self.out.modes[i];
                if m.grids.insert(id, v).is_some() {
                    return Err(self.src.err(
                        line,
                        format!("grid {id} appears twice in eigenvector {}", m.mode),
                    ));
                }
                Ok(true)
            }
            "S" if f.len() >= 3 && f.len() <= 8 && f[2..].iter().all(|v| real(v)) => {
                self.out.scalar_points_skipped += 1;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

/// A printed real number: NASTRAN prints reals with a decimal point (`0.0`,
/// `-1.234568E-01`), never as bare integers.
fn real(s: &str) -> bool {
    s.contains('.') && s.parse::<f64>().is_ok()
}

/// A row of the eigenvalue table (mode number, extraction order, then five reals):
/// (mode, eigenvalue, generalized mass), or `None` for a line that is not a row.
fn eigen_row(src: &Src, line: usize, f: &[&str]) -> Result<Option<(u32, f64, f64)>, PunchError> {
    let (Some(Ok(m)), Some(Ok(_order))) = (
        f.first().map(|v| v.parse::<u32>()),
        f.get(1).map(|v| v.parse::<u32>()),
    ) else {
        return Ok(None);
    };
    if f.len() < 3 || !f[2..].iter().all(|v| real(v)) {
        return Ok(None);
    }
    if f.len() != 7 {
        // Numbers where a row stands, but not a whole row: a damaged table.
        return Err(src.err(
            line,
            format!(
                "eigenvalue table row of mode {m} needs 7 fields, got {}",
                f.len()
            ),
        ));
    }
    let ev = src.num(f[2], line, "EIGENVALUE")?;
    let gm = src.num(f[5], line, "GENERALIZED MASS")?;
    Ok(Some((m, ev, gm)))
}
