//! The OP2 binary output of a SOL 103 run (`PARAM,POST,-1` or `-2`).
//!
//! An OP2 file is a Fortran unformatted sequential stream: each record is its byte
//! count as a 4-byte integer, the data, and the count again. Words are 4 or 8 bytes
//! (integers i32/i64, reals f32/f64), in either byte order; the first record (one word
//! long) tells both. "Keys" are one-word records that give the next record's length in
//! words, or mark structure (−1, −2, … record numbers; 0 ends a table or the file).
//!
//! After an optional header (key 3, the date, key 7, `NASTRAN FORT TAPE ID CODE - `,
//! key 2, an 8-character label, keys −1 and 0) come data blocks, each: key 2, its
//! 8-character name, key −1, key 7, the 7-word trailer, keys −2 1 0 n, the header
//! record, keys −3 1 and the kind (0 a table, else a matrix). A table's records follow,
//! each `n`, the data (continued while the next key is positive), then −r 1 0; key 0
//! ends it. A matrix's columns are strings of records ended the same way. flexmc reads
//! two tables and skips every other block by this structure alone:
//!
//! - `LAMA`: real eigenvalues, after its identification record 7 words per mode (mode,
//!   extraction order, eigenvalue, radians, cycles, generalized mass and stiffness);
//! - `OUGV1`, `BOUGV1` (basic system, preferred when both are there) or `OUG1`: per
//!   mode an identification record (word 1 approach code × 10 + device code, 2 table
//!   code, 4 subcase, 5 mode, 6 eigenvalue, 9 format code, 10 words per point) and a
//!   data record of 8 words per point (ID × 10 + device code, point type, T1 … R3).

use std::collections::BTreeMap;

use super::{FemMode, FemModes, PunchError};

/// The byte stream and where it is.
struct Stream<'a> {
    b: &'a [u8],
    pos: usize,
    /// Records read so far (the current one's number, 1-based, in errors).
    rec: usize,
    big_endian: bool,
    /// Bytes per word: 4 or 8.
    w: usize,
    path: &'a str,
}

impl<'a> Stream<'a> {
    fn err(&self, reason: String) -> PunchError {
        PunchError {
            path: self.path.to_string(),
            line: self.rec,
            reason: format!("record {} (byte {}): {reason}", self.rec, self.pos),
        }
    }

    fn int32(&mut self) -> Result<i32, PunchError> {
        let s = self
            .b
            .get(self.pos..self.pos + 4)
            .ok_or_else(|| self.err("the file ends inside a record marker (truncated?)".into()))?;
        let a: [u8; 4] = s.try_into().expect("four bytes");
        self.pos += 4;
        Ok(if self.big_endian {
            i32::from_be_bytes(a)
        } else {
            i32::from_le_bytes(a)
        })
    }

    /// One Fortran record's data, its two markers checked.
    fn record(&mut self) -> Result<&'a [u8], PunchError> {
        self.rec += 1;
        let n = self.int32()?;
        let n = usize::try_from(n).map_err(|_| self.err(format!("negative record length {n}")))?;
        let start = self.pos;
        let data = self.b.get(start..start + n).ok_or_else(|| {
            self.err(format!(
                "the file ends inside a {n}-byte record (truncated?)"
            ))
        })?;
        self.pos += n;
        let end = self.int32()?;
        if end as usize != n {
            return Err(self.err(format!(
                "record markers disagree ({n} before, {end} after): not an OP2 file, or damaged"
            )));
        }
        Ok(data)
    }

    fn word_int(&self, s: &[u8]) -> i64 {
        match (self.w, self.big_endian) {
            (4, false) => i32::from_le_bytes(s[..4].try_into().expect("4")) as i64,
            (4, true) => i32::from_be_bytes(s[..4].try_into().expect("4")) as i64,
            (_, false) => i64::from_le_bytes(s[..8].try_into().expect("8")),
            (_, true) => i64::from_be_bytes(s[..8].try_into().expect("8")),
        }
    }

    fn word_real(&self, s: &[u8]) -> f64 {
        match (self.w, self.big_endian) {
            (4, false) => f32::from_le_bytes(s[..4].try_into().expect("4")) as f64,
            (4, true) => f32::from_be_bytes(s[..4].try_into().expect("4")) as f64,
            (_, false) => f64::from_le_bytes(s[..8].try_into().expect("8")),
            (_, true) => f64::from_be_bytes(s[..8].try_into().expect("8")),
        }
    }

    /// A one-word key record.
    fn key(&mut self) -> Result<i64, PunchError> {
        let r = self.record()?;
        if r.len() != self.w {
            return Err(self.err(format!(
                "expected a one-word key, got a {}-byte record",
                r.len()
            )));
        }
        Ok(self.word_int(r))
    }

    fn expect(&mut self, want: i64, what: &str) -> Result<(), PunchError> {
        let k = self.key()?;
        if k != want {
            return Err(self.err(format!("expected key {want} ({what}), got {k}")));
        }
        Ok(())
    }

    fn at_end(&self) -> bool {
        self.pos >= self.b.len()
    }
}

/// The words of a data record.
struct Words<'s, 'a> {
    s: &'s Stream<'a>,
    data: Vec<u8>,
}

impl Words<'_, '_> {
    fn len(&self) -> usize {
        self.data.len() / self.s.w
    }
    fn int(&self, i: usize) -> i64 {
        self.s.word_int(&self.data[i * self.s.w..])
    }
    fn real(&self, i: usize) -> f64 {
        self.s.word_real(&self.data[i * self.s.w..])
    }
}

/// Reads an OP2 file's real eigenvalues and eigenvectors; `path` names it in errors.
pub fn read_op2(b: &[u8], path: &str) -> Result<FemModes, PunchError> {
    let mut s = open(b, path)?;
    header(&mut s)?;
    let mut lama: BTreeMap<u32, (f64, f64)> = BTreeMap::new();
    // Eigenvector tables by name, in file order.
    let mut tables: Vec<(String, Vec<FemMode>)> = Vec::new();
    let mut scalars = 0;
    while !s.at_end() {
        let k = s.key()?;
        if k == 0 {
            break;
        }
        let name: String = s
            .record()?
            .iter()
            .filter(|c| c.is_ascii_alphanumeric() || **c == b'_')
            .map(|c| *c as char)
            .collect();
        s.expect(-1, "after the data block name")?;
        s.expect(7, "the trailer's length")?;
        s.record()?;
        for (want, what) in [(-2, "record −2"), (1, "record −2"), (0, "record −2")] {
            s.expect(want, what)?;
        }
        s.key()?;
        s.record()?;
        s.expect(-3, "record −3")?;
        s.expect(1, "record −3")?;
        if s.key()? != 0 {
            skip_matrix(&mut s)?;
            continue;
        }
        let records = table_records(&mut s)?;
        match name.as_str() {
            "LAMA" => read_lama(&s, &records, &mut lama)?,
            "OUGV1" | "BOUGV1" | "OUG1" => {
                let modes = read_oug(&s, &name, &records, &mut scalars)?;
                tables.push((name, modes));
            }
            _ => {}
        }
    }
    // BOUGV1 (basic system) over OUGV1 / OUG1 when a file has both.
    let pick = tables
        .iter()
        .position(|t| t.0 == "BOUGV1")
        .or_else(|| (!tables.is_empty()).then_some(0));
    let Some(i) = pick else {
        return Err(PunchError {
            path: path.into(),
            line: 0,
            reason:
                "no eigenvector table (OUGV1, BOUGV1 or OUG1): not SOL 103 output with DISP=ALL?"
                    .into(),
        });
    };
    let (table, mut modes) = tables.swap_remove(i);
    for m in &mut modes {
        if let Some((gm, _)) = lama.get(&m.mode) {
            m.gen_mass = Some(*gm);
        }
    }
    Ok(FemModes {
        title: path.to_string(),
        modes,
        scalar_points_skipped: scalars,
        gpwg: None,
        in_basic: table == "BOUGV1",
    })
}

/// The byte order and word size from the first record marker (4 or 8).
fn open<'a>(b: &'a [u8], path: &'a str) -> Result<Stream<'a>, PunchError> {
    let first = b.get(..4).ok_or_else(|| PunchError {
        path: path.into(),
        line: 0,
        reason: "empty or shorter than one record marker: not an OP2 file".into(),
    })?;
    let a: [u8; 4] = first.try_into().expect("four bytes");
    let (le, be) = (i32::from_le_bytes(a), i32::from_be_bytes(a));
    let (big_endian, w) = match (le, be) {
        (4 | 8, _) => (false, le as usize),
        (_, 4 | 8) => (true, be as usize),
        _ => {
            return Err(PunchError {
                path: path.into(),
                line: 1,
                reason: format!("record 1: a first record of {le} bytes: not an OP2 file (it starts with a 4- or 8-byte key)"),
            })
        }
    };
    Ok(Stream {
        b,
        pos: 0,
        rec: 0,
        big_endian,
        w,
        path,
    })
}

/// The optional file header (date, tape code, label).
fn header(s: &mut Stream) -> Result<(), PunchError> {
    let k = s.key()?;
    if k != 3 {
        // No header: the first data block starts here.
        s.pos = 0;
        s.rec = 0;
        return Ok(());
    }
    s.record()?;
    s.expect(7, "the tape code's length")?;
    let code = s.record()?;
    if !String::from_utf8_lossy(code).contains("NASTRAN FORT TAPE ID CODE") {
        return Err(s.err("the header has no 'NASTRAN FORT TAPE ID CODE'".into()));
    }
    s.expect(2, "the label's length")?;
    s.record()?;
    s.expect(-1, "end of header")?;
    s.expect(0, "end of header")?;
    Ok(())
}

/// A table's records after its header, each with the number of its first Fortran
/// record: a record continues while the next key is positive, then −r 1 0; key 0 ends
/// the table.
fn table_records(s: &mut Stream) -> Result<Vec<(usize, Vec<u8>)>, PunchError> {
    let mut out = Vec::new();
    loop {
        if s.key()? == 0 {
            return Ok(out);
        }
        let first = s.rec + 1;
        let mut data = s.record()?.to_vec();
        loop {
            let k = s.key()?;
            if k > 0 {
                data.extend_from_slice(s.record()?);
            } else {
                break;
            }
        }
        s.key()?;
        s.key()?;
        out.push((first, data));
    }
}

/// Skips a matrix's columns (strings of records, each string ended by a key ≤ 0 and
/// two more keys, the last 0 after the last column) and its end-of-block key.
fn skip_matrix(s: &mut Stream) -> Result<(), PunchError> {
    let mut more = 1;
    while more > 0 {
        let mut k = s.key()?;
        while k > 0 {
            s.record()?;
            k = s.key()?;
        }
        s.key()?;
        more = s.key()?;
    }
    s.key()?;
    Ok(())
}

fn words<'s, 'a>(s: &'s Stream<'a>, data: &[u8]) -> Words<'s, 'a> {
    Words {
        s,
        data: data.to_vec(),
    }
}

/// LAMA: after its identification record, one record of 7 words per mode.
fn read_lama(
    s: &Stream,
    records: &[(usize, Vec<u8>)],
    lama: &mut BTreeMap<u32, (f64, f64)>,
) -> Result<(), PunchError> {
    for (rec, data) in records.iter().skip(1).step_by(2) {
        let w = words(s, data);
        if !w.len().is_multiple_of(7) {
            return Err(PunchError {
                path: s.path.into(),
                line: *rec,
                reason: format!(
                    "record {rec}: LAMA data of {} words is not 7 per mode (complex eigenvalues?)",
                    w.len()
                ),
            });
        }
        for r in 0..w.len() / 7 {
            let mode = u32::try_from(w.int(7 * r)).map_err(|_| PunchError {
                path: s.path.into(),
                line: *rec,
                reason: format!(
                    "record {rec}: LAMA mode number {} is not a mode",
                    w.int(7 * r)
                ),
            })?;
            lama.insert(mode, (w.real(7 * r + 5), w.real(7 * r + 2)));
        }
    }
    Ok(())
}

/// An eigenvector table: per mode an identification record and a data record.
fn read_oug(
    s: &Stream,
    name: &str,
    records: &[(usize, Vec<u8>)],
    scalars: &mut usize,
) -> Result<Vec<FemMode>, PunchError> {
    let refuse = |rec: usize, reason: String| PunchError {
        path: s.path.into(),
        line: rec,
        reason: format!("record {rec}: {name}: {reason}"),
    };
    if !records.len().is_multiple_of(2) {
        return Err(refuse(
            records.last().map(|r| r.0).unwrap_or(0),
            "an identification record without its data record".into(),
        ));
    }
    let mut modes: Vec<FemMode> = Vec::new();
    for pair in records.chunks(2) {
        let ((rec, ident), (drec, data)) = (&pair[0], &pair[1]);
        let id = words(s, ident);
        if id.len() < 10 {
            return Err(refuse(
                *rec,
                format!("identification record of {} words (at least 10)", id.len()),
            ));
        }
        let (acode, tcode, format, num_wide) = (id.int(0), id.int(1), id.int(8), id.int(9));
        if acode / 10 != 2 {
            return Err(refuse(
                *rec,
                format!(
                    "approach code {} is not real eigenvalues (SOL 103)",
                    acode / 10
                ),
            ));
        }
        if tcode != 7 || format != 1 || num_wide != 8 {
            return Err(refuse(
                *rec,
                format!("table code {tcode}, format code {format}, {num_wide} words per point: not real SORT1 eigenvectors (table code 7, format 1, 8 words)"),
            ));
        }
        let mode = u32::try_from(id.int(4))
            .map_err(|_| refuse(*rec, format!("mode number {}", id.int(4))))?;
        let subcase =
            u32::try_from(id.int(3)).map_err(|_| refuse(*rec, format!("subcase {}", id.int(3))))?;
        if modes.iter().any(|m| m.mode == mode && m.subcase == subcase) {
            return Err(refuse(
                *rec,
                format!("mode {mode} appears twice (subcase {subcase})"),
            ));
        }
        let mut m = FemMode {
            mode,
            eigenvalue: id.real(5),
            subcase,
            superelement: 0,
            gen_mass: None,
            damping: None,
            grids: BTreeMap::new(),
        };
        let d = words(s, data);
        if !d.len().is_multiple_of(8) {
            return Err(refuse(
                *drec,
                format!("data of {} words is not 8 per point", d.len()),
            ));
        }
        for p in 0..d.len() / 8 {
            let grid = d.int(8 * p) / 10;
            match d.int(8 * p + 1) {
                1 => {
                    let v: [f64; 6] = std::array::from_fn(|c| d.real(8 * p + 2 + c));
                    if v.iter().any(|x| !x.is_finite()) {
                        return Err(refuse(
                            *drec,
                            format!("mode {mode} grid {grid}: a component is not finite"),
                        ));
                    }
                    if grid <= 0 || m.grids.insert(grid as u64, v).is_some() {
                        return Err(refuse(
                            *drec,
                            format!("mode {mode}: grid {grid} is not a grid ID or appears twice"),
                        ));
                    }
                }
                // Scalar, extra and Lagrange points.
                2 | 3 | 7 => *scalars += 1,
                t => {
                    return Err(refuse(
                        *drec,
                        format!("point {grid}: unknown point type {t}"),
                    ))
                }
            }
        }
        modes.push(m);
    }
    Ok(modes)
}
