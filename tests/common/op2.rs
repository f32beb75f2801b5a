//! An independent OP2 writer for the import tests, from the documented record layout
//! (docs/nastran.md): Fortran unformatted records (4-byte byte count, data, the count
//! again), one-word keys, a header, data blocks of name, trailer, header record and
//! table records each ended by −r 1 0, and a matrix block, in either byte order with
//! 4- or 8-byte words. It shares no code with `src/`.

use super::fem::Mode;

pub struct Op2 {
    pub out: Vec<u8>,
    pub big_endian: bool,
    /// Bytes per word: 4 or 8.
    pub w: usize,
}

impl Op2 {
    pub fn new(big_endian: bool, w: usize) -> Op2 {
        Op2 {
            out: Vec::new(),
            big_endian,
            w,
        }
    }

    fn marker(&mut self, n: usize) {
        let n = n as i32;
        let b = if self.big_endian {
            n.to_be_bytes()
        } else {
            n.to_le_bytes()
        };
        self.out.extend_from_slice(&b);
    }

    pub fn rec(&mut self, data: &[u8]) {
        self.marker(data.len());
        self.out.extend_from_slice(data);
        self.marker(data.len());
    }

    pub fn int(&self, v: i64) -> Vec<u8> {
        match (self.w, self.big_endian) {
            (4, false) => (v as i32).to_le_bytes().to_vec(),
            (4, true) => (v as i32).to_be_bytes().to_vec(),
            (_, false) => v.to_le_bytes().to_vec(),
            (_, true) => v.to_be_bytes().to_vec(),
        }
    }

    pub fn real(&self, v: f64) -> Vec<u8> {
        match (self.w, self.big_endian) {
            (4, false) => (v as f32).to_le_bytes().to_vec(),
            (4, true) => (v as f32).to_be_bytes().to_vec(),
            (_, false) => v.to_le_bytes().to_vec(),
            (_, true) => v.to_be_bytes().to_vec(),
        }
    }

    /// Text in whole words, blank-padded: 4 characters per word, each word widened to
    /// the word size with blanks.
    pub fn text(&self, s: &str, words: usize) -> Vec<u8> {
        let mut b: Vec<u8> = s.bytes().collect();
        b.resize(4 * words, b' ');
        b.chunks(4)
            .flat_map(|c| {
                let mut v = c.to_vec();
                v.resize(self.w, b' ');
                v
            })
            .collect()
    }

    pub fn key(&mut self, v: i64) {
        let b = self.int(v);
        self.rec(&b);
    }

    /// The file header: date, tape code, label.
    pub fn header(&mut self, label: &str) {
        self.key(3);
        let date: Vec<u8> = [12, 24, 26].iter().flat_map(|v| self.int(*v)).collect();
        self.rec(&date);
        self.key(7);
        self.rec(b"NASTRAN FORT TAPE ID CODE - ");
        self.key(2);
        let l = self.text(label, 2);
        self.rec(&l);
        self.key(-1);
        self.key(0);
    }

    /// The block's name, trailer and header record, up to the table/matrix kind.
    fn block_start(&mut self, name: &str, kind: i64) {
        self.key(2);
        let n = self.text(name, 2);
        self.rec(&n);
        self.key(-1);
        self.key(7);
        let trailer: Vec<u8> = [101, 1, 2, 3, 4, 5, 6]
            .iter()
            .flat_map(|v| self.int(*v))
            .collect();
        self.rec(&trailer);
        self.key(-2);
        self.key(1);
        self.key(0);
        let mut h = self.text(name, 2);
        h.extend(self.int(170));
        self.key((h.len() / self.w) as i64);
        self.rec(&h);
        self.key(-3);
        self.key(1);
        self.key(kind);
    }

    /// A table of `records`, each written in segments of at most `segment` words.
    pub fn table(&mut self, name: &str, records: &[Vec<u8>], segment: usize) {
        self.block_start(name, 0);
        for (r, data) in records.iter().enumerate() {
            let chunks: Vec<&[u8]> = data.chunks(segment * self.w).collect();
            for c in chunks {
                self.key((c.len() / self.w) as i64);
                self.rec(c);
            }
            self.key(-(4 + r as i64));
            self.key(1);
            self.key(0);
        }
        self.key(0);
    }

    /// A matrix block of `cols` columns, each one record (row index, values).
    pub fn matrix(&mut self, name: &str, cols: &[Vec<f64>]) {
        self.block_start(name, 1);
        for (c, col) in cols.iter().enumerate() {
            let mut d = self.int(1);
            for v in col {
                d.extend(self.real(*v));
            }
            self.key((d.len() / self.w) as i64);
            self.rec(&d);
            self.key(-(4 + c as i64));
            self.key(1);
            self.key(if c + 1 < cols.len() { 1 } else { 0 });
        }
        self.key(0);
    }

    /// The end of the file.
    pub fn end(&mut self) {
        self.key(0);
    }

    /// A 146-word identification record: approach × 10 + device, table code, 0,
    /// subcase, mode, eigenvalue, cycles, 0, format code, words per point, zeros, and
    /// the title in words 51–82.
    pub fn ident(
        &self,
        (acode, tcode): (i64, i64),
        (subcase, mode, lambda): (i64, i64, f64),
        (format, num_wide): (i64, i64),
    ) -> Vec<u8> {
        let mut d = Vec::new();
        for v in [acode, tcode, 0, subcase, mode] {
            d.extend(self.int(v));
        }
        d.extend(self.real(lambda));
        d.extend(self.real(lambda.abs().sqrt() / std::f64::consts::TAU));
        for v in [0, format, num_wide] {
            d.extend(self.int(v));
        }
        for _ in 10..50 {
            d.extend(self.int(0));
        }
        d.extend(self.text("FIN MISSILE FREE-FREE NORMAL MODES", 96));
        d
    }

    /// LAMA: its identification record, then 7 words per mode.
    pub fn lama(&self, modes: &[Mode]) -> Vec<Vec<u8>> {
        let mut d = Vec::new();
        for (k, m) in modes.iter().enumerate() {
            let w = m.lambda.abs().sqrt();
            d.extend(self.int(m.id as i64));
            d.extend(self.int(k as i64 + 1));
            for v in [
                m.lambda,
                w,
                w / std::f64::consts::TAU,
                m.gen_mass,
                m.gen_mass * m.lambda,
            ] {
                d.extend(self.real(v));
            }
        }
        vec![self.ident((21, 7), (1, 0, 0.0), (1, 7)), d]
    }

    /// OUGV1: per mode its identification record and 8 words per grid (ID × 10 + 1,
    /// type 1, T1 … R3), plus one scalar point (type 2).
    pub fn oug(&self, modes: &[Mode], subcase: i64) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for m in modes {
            out.push(self.ident((21, 7), (subcase, m.id as i64, m.lambda), (1, 8)));
            let mut d = Vec::new();
            for (g, v) in &m.grids {
                d.extend(self.int(*g as i64 * 10 + 1));
                d.extend(self.int(1));
                for x in v {
                    d.extend(self.real(*x));
                }
            }
            d.extend(self.int(9001 * 10 + 1));
            d.extend(self.int(2));
            d.extend(self.real(0.5));
            for _ in 0..5 {
                d.extend(self.real(0.0));
            }
            out.push(d);
        }
        out
    }

    /// A table that is neither LAMA nor an eigenvector table: records of other shapes
    /// (element stresses), some longer than one segment.
    pub fn other_table(&mut self, name: &str) {
        let recs: Vec<Vec<u8>> = (0..3)
            .map(|r| {
                (0..(40 + 50 * r))
                    .flat_map(|i| self.real(i as f64 * 0.5))
                    .collect()
            })
            .collect();
        self.table(name, &recs, 25);
    }
}

/// A whole OP2 file of `modes`: the header, a geometry-like table, a matrix, LAMA,
/// OUGV1 (each mode's data record split into segments), a stress table, the end.
pub fn file(modes: &[Mode], big_endian: bool, w: usize) -> Vec<u8> {
    let mut o = Op2::new(big_endian, w);
    o.header("XXXXXXXX");
    o.other_table("GEOM1S");
    o.matrix("KAA", &[vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0]]);
    let l = o.lama(modes);
    o.table("LAMA", &l, 1000);
    let u = o.oug(modes, 1);
    o.table("OUGV1", &u, 37);
    o.other_table("OES1X1");
    o.end();
    o.out
}
