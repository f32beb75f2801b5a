//! A loop brought from elsewhere: a validated broken-loop model for
//! [`crate::frequency::anyloop::margins_of`] — state space, transfer functions or a
//! measured frequency response — from a loop file or built in code (the Python
//! package hands a python-control system over this way).
//!
//! Convention: L is the loop transfer matrix from the loop inputs to the loop
//! outputs, square, continuous time. Whether it is closed in negative or positive
//! feedback is an analysis option, not part of the loop.

use std::path::Path;

use nalgebra::{Complex, DMatrix};

use crate::schema::loops::{LoopFileDef, Root, TfDef};
use crate::schema::{Ctx, FieldError, InputError};

type C64 = Complex<f64>;

/// A rational transfer function.
#[derive(Debug, Clone, PartialEq)]
pub enum Rational {
    /// num(s)/den(s), descending powers of s, leading zeros stripped, den[0] ≠ 0.
    Poly {
        /// Numerator coefficients.
        num: Vec<f64>,
        /// Denominator coefficients.
        den: Vec<f64>,
    },
    /// k Π(s − z)/Π(s − p), complex roots with their conjugates.
    Zpk {
        /// Zeros, rad/s.
        zeros: Vec<C64>,
        /// Poles, rad/s.
        poles: Vec<C64>,
        /// Gain k.
        gain: f64,
    },
}

impl Rational {
    /// The value at s: Horner for polynomials, the product form for zeros/poles/gain.
    pub fn eval(&self, s: C64) -> C64 {
        match self {
            Rational::Poly { num, den } => horner(num, s) / horner(den, s),
            Rational::Zpk { zeros, poles, gain } => {
                let mut v = C64::new(*gain, 0.0);
                // Interleave the factors so the running product neither overflows nor
                // underflows on high orders.
                let (mut zi, mut pi) = (zeros.iter(), poles.iter());
                loop {
                    match (zi.next(), pi.next()) {
                        (None, None) => break,
                        (z, p) => {
                            if let Some(z) = z {
                                v *= s - z;
                            }
                            if let Some(p) = p {
                                v /= s - p;
                            }
                        }
                    }
                }
                v
            }
        }
    }

    /// Numerator and denominator polynomials (descending powers of s), the
    /// zeros/poles/gain form expanded.
    pub fn num_den(&self) -> (Vec<f64>, Vec<f64>) {
        match self {
            Rational::Poly { num, den } => (num.clone(), den.clone()),
            Rational::Zpk { zeros, poles, gain } => {
                let mut num = poly_from_roots(zeros);
                num.iter_mut().for_each(|c| *c *= gain);
                (num, poly_from_roots(poles))
            }
        }
    }

    /// The poles: the roots of the denominator (for the polynomial form, the
    /// eigenvalues of its companion matrix).
    pub fn poles(&self) -> Vec<C64> {
        match self {
            Rational::Zpk { poles, .. } => poles.clone(),
            Rational::Poly { den, .. } => roots(den),
        }
    }

    /// The zeros (empty for a zero transfer function).
    pub fn zeros(&self) -> Vec<C64> {
        match self {
            Rational::Zpk { zeros, .. } => zeros.clone(),
            Rational::Poly { num, .. } => roots(num),
        }
    }

    /// True when the transfer function is identically zero.
    pub fn is_zero(&self) -> bool {
        match self {
            Rational::Poly { num, .. } => num.is_empty(),
            Rational::Zpk { gain, .. } => *gain == 0.0,
        }
    }
}

fn horner(p: &[f64], s: C64) -> C64 {
    p.iter().fold(C64::new(0.0, 0.0), |acc, &c| acc * s + c)
}

/// Real polynomial (descending) with the given roots (closed under conjugation).
fn poly_from_roots(r: &[C64]) -> Vec<f64> {
    let mut p = vec![C64::new(1.0, 0.0)];
    for z in r {
        let mut q = vec![C64::new(0.0, 0.0); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            q[i] += c;
            q[i + 1] -= c * z;
        }
        p = q;
    }
    p.iter().map(|c| c.re).collect()
}

/// Roots of a real polynomial (descending, p[0] ≠ 0) from its companion matrix.
fn roots(p: &[f64]) -> Vec<C64> {
    let n = p.len().saturating_sub(1);
    if n == 0 {
        return Vec::new();
    }
    let comp = DMatrix::from_fn(n, n, |i, j| {
        if i == 0 {
            -p[j + 1] / p[0]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    crate::linalg::eigenvalues(&comp).unwrap_or_default()
}

/// The broken loop itself.
#[derive(Debug, Clone)]
pub enum LoopModel {
    /// ẋ = A x + B u, y = C x + D u (a descriptor E already folded in); `delay_s[j]`
    /// delays loop input j.
    StateSpace {
        /// State matrix.
        a: DMatrix<f64>,
        /// Input matrix.
        b: DMatrix<f64>,
        /// Output matrix.
        c: DMatrix<f64>,
        /// Feed-through matrix.
        d: DMatrix<f64>,
        /// Delay per loop input, s.
        delay_s: Vec<f64>,
    },
    /// A square matrix of transfer functions, `entries[output][input]`; `delay_s[j]`
    /// delays loop input j.
    Transfer {
        /// The entries.
        entries: Vec<Vec<Rational>>,
        /// Delay per loop input, s.
        delay_s: Vec<f64>,
    },
    /// A frequency response per loop (each loop broken alone, the others closed, as
    /// a rig measures it): `values[loop][i]` at `freq_rad_s[i]`.
    Response {
        /// Increasing positive frequencies, rad/s.
        freq_rad_s: Vec<f64>,
        /// Complex response per loop.
        values: Vec<Vec<C64>>,
    },
}

/// A validated loop: its names, model, an optional analysis grid and where it came
/// from.
#[derive(Debug, Clone)]
pub struct LoopInput {
    /// The input's name in messages and output metadata (its path, or "python").
    pub source: String,
    /// One name per loop channel.
    pub names: Vec<String>,
    /// The loop.
    pub model: LoopModel,
    /// Analysis frequencies given with the loop, Hz (else the analysis chooses).
    pub freq_hz: Option<Vec<f64>>,
    /// Descriptive fields from the file (vehicle, condition, break_at, delay_model).
    pub meta: Vec<(String, String)>,
}

type Cx<'a> = Ctx<'a, InputError>;

impl LoopInput {
    /// Reads a loop file by its extension: `.json`/`.toml` (state space or transfer
    /// functions), `.csv`/`.parquet` (frequency response).
    pub fn load(path: &Path) -> Result<LoopInput, InputError> {
        let name = path.display().to_string();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext {
            "json" | "toml" => {
                let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
                    path: name.clone(),
                    source,
                })?;
                let def: LoopFileDef = if ext == "json" {
                    crate::schema::parse_json_as(&text, &name)?
                } else {
                    crate::schema::parse_toml_as(&text, &name)?
                };
                LoopInput::from_def(&def, &name)
            }
            "csv" | "parquet" => {
                let (cols, data) = crate::schema::table::read_columns(path).map_err(|m| {
                    InputError::Invalid(FieldError {
                        path: name.clone(),
                        field: "(table)".into(),
                        reason: m,
                    })
                })?;
                LoopInput::from_columns(&cols, &data, &name)
            }
            _ => Err(Cx::new(&name).err(
                "(file)",
                format!(
                    "'.{ext}': expected a state-space or transfer-function loop (.json, .toml) or a frequency-response table (.csv, .parquet)"
                ),
            )),
        }
    }

    /// A loop from a parsed loop file.
    pub fn from_def(def: &LoopFileDef, source: &str) -> Result<LoopInput, InputError> {
        let cx = Cx::new(source);
        for (field, v) in [
            ("sample_time_s", def.sample_time_s),
            ("Ts", def.ts),
            ("dt", def.dt),
        ] {
            if let Some(t) = v {
                if t != 0.0 {
                    return Err(cx.err(
                        field,
                        format!("sample time {t} s: discrete-time loops are not analysed (continuous time only); give the continuous-time loop (d2c) or its frequency response"),
                    ));
                }
            }
        }
        let ss = def.A.is_some()
            || def.B.is_some()
            || def.C.is_some()
            || def.D.is_some()
            || def.E.is_some();
        let given = [ss, def.siso.is_some(), def.transfer.is_some()];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err(cx.err(
                "(loop)",
                "give exactly one of a state space (A, B, C, D), `loop` (SISO transfer functions) or `transfer` (a transfer matrix)",
            ));
        }
        let mut meta = Vec::new();
        for (k, v) in [
            ("vehicle", &def.vehicle),
            ("condition", &def.condition),
            ("break_at", &def.break_at),
            ("delay_model", &def.delay_model),
        ] {
            if let Some(v) = v {
                meta.push((k.to_string(), v.clone()));
            }
        }
        let (names, model) = if ss {
            state_space_def(def, cx)?
        } else if let Some(list) = &def.siso {
            if def.loops.is_some() || def.delay_s.is_some() {
                return Err(cx.err(
                    "loops",
                    "with [[loop]] each loop names itself and gives its own delay_s",
                ));
            }
            if list.is_empty() {
                return Err(cx.err("loop", "no loops"));
            }
            let n = list.len();
            let mut entries = vec![
                vec![
                    Rational::Poly {
                        num: vec![],
                        den: vec![1.0]
                    };
                    n
                ];
                n
            ];
            let mut delays = Vec::new();
            let mut names = Vec::new();
            for (i, l) in list.iter().enumerate() {
                let f = format!("loop[{i}]");
                entries[i][i] = rational(&l.tf(), &f, cx)?;
                delays.push(cx.non_negative(&format!("{f}.delay_s"), l.delay_s.unwrap_or(0.0))?);
                names.push(l.name.clone());
            }
            (
                names,
                LoopModel::Transfer {
                    entries,
                    delay_s: delays,
                },
            )
        } else {
            let rows = def.transfer.as_ref().expect("checked above");
            let n = rows.len();
            if n == 0 {
                return Err(cx.err("transfer", "an empty transfer matrix"));
            }
            let mut entries = Vec::new();
            for (i, r) in rows.iter().enumerate() {
                if r.len() != n {
                    return Err(cx.err(
                        format!("transfer[{i}]"),
                        format!(
                            "{} entries: a loop transfer matrix is square ({n} × {n})",
                            r.len()
                        ),
                    ));
                }
                entries.push(
                    r.iter()
                        .enumerate()
                        .map(|(j, t)| rational(t, &format!("transfer[{i}][{j}]"), cx))
                        .collect::<Result<Vec<_>, _>>()?,
                );
            }
            let names = names_or_default(def.loops.as_ref(), n, cx)?;
            let delays = delays_of(def.delay_s.as_ref(), n, cx)?;
            (
                names,
                LoopModel::Transfer {
                    entries,
                    delay_s: delays,
                },
            )
        };
        let freq_hz = match &def.freq_hz {
            Some(f) => Some(grid_hz(f, "freq_hz", cx)?),
            None => None,
        };
        let input = LoopInput {
            source: source.to_string(),
            names,
            model,
            freq_hz,
            meta,
        };
        input.check_names(cx)?;
        Ok(input)
    }

    /// A frequency-response loop from named columns: `freq_hz` or `freq_rad_s`, and
    /// per loop `<name>_re` + `<name>_im` or `<name>_gain_db` + `<name>_phase_deg`.
    pub fn from_columns(
        cols: &[String],
        data: &[Vec<f64>],
        source: &str,
    ) -> Result<LoopInput, InputError> {
        let cx = Cx::new(source);
        let find = |n: &str| cols.iter().position(|c| c == n);
        let (fi, scale) = match (find("freq_hz"), find("freq_rad_s")) {
            (Some(i), None) => (i, 1.0),
            (None, Some(i)) => (i, 1.0 / std::f64::consts::TAU),
            (Some(_), Some(_)) => {
                return Err(cx.err("freq_hz", "give freq_hz or freq_rad_s, not both"))
            }
            (None, None) => {
                return Err(cx.err(
                    "(columns)",
                    format!("no frequency column: expected freq_hz or freq_rad_s among {cols:?}"),
                ))
            }
        };
        let column = |i: usize| -> Result<&Vec<f64>, InputError> {
            let c = &data[i];
            if c.is_empty() && !data[fi].is_empty() {
                return Err(cx.err(&cols[i], "not a column of numbers"));
            }
            Ok(c)
        };
        let freq: Vec<f64> = column(fi)?.iter().map(|f| f * scale).collect();
        let freq = grid_hz(&freq, &cols[fi], cx)?;
        let mut names = Vec::new();
        let mut values = Vec::new();
        for (i, c) in cols.iter().enumerate() {
            let (name, polar) = if let Some(n) = c.strip_suffix("_re") {
                (n, false)
            } else if let Some(n) = c.strip_suffix("_gain_db") {
                (n, true)
            } else if i == fi || c.ends_with("_im") || c.ends_with("_phase_deg") {
                continue;
            } else {
                return Err(cx.err(
                    c,
                    "not a response column: expected <loop>_re/<loop>_im or <loop>_gain_db/<loop>_phase_deg",
                ));
            };
            let other = if polar {
                format!("{name}_phase_deg")
            } else {
                format!("{name}_im")
            };
            let Some(j) = find(&other) else {
                return Err(cx.err(c, format!("has no partner column '{other}'")));
            };
            let (x, y) = (column(i)?, column(j)?);
            let mut v = Vec::with_capacity(x.len());
            for (k, (a, b)) in x.iter().zip(y).enumerate() {
                cx.finite(&format!("{c}[{k}]"), *a)?;
                cx.finite(&format!("{other}[{k}]"), *b)?;
                let z = if polar {
                    C64::from_polar(10f64.powf(a / 20.0), b.to_radians())
                } else {
                    C64::new(*a, *b)
                };
                if z.norm() == 0.0 || !z.norm().is_finite() {
                    return Err(cx.err(
                        format!("{c}[{k}]"),
                        "a zero (or overflowing) response: gains are interpolated on a log scale",
                    ));
                }
                v.push(z);
            }
            names.push(name.to_string());
            values.push(v);
        }
        for c in cols {
            for (suffix, partner) in [("_im", "_re"), ("_phase_deg", "_gain_db")] {
                if let Some(n) = c.strip_suffix(suffix) {
                    if find(&format!("{n}{partner}")).is_none() {
                        return Err(cx.err(c, format!("has no partner column '{n}{partner}'")));
                    }
                }
            }
        }
        if names.is_empty() {
            return Err(cx.err(
                "(columns)",
                "no response columns (<loop>_re/<loop>_im or <loop>_gain_db/<loop>_phase_deg)",
            ));
        }
        let input = LoopInput {
            source: source.to_string(),
            names,
            model: LoopModel::Response {
                freq_rad_s: freq.iter().map(|f| f * std::f64::consts::TAU).collect(),
                values,
            },
            freq_hz: None,
            meta: Vec::new(),
        };
        input.check_names(cx)?;
        Ok(input)
    }

    /// A state-space loop built in code (validated as a loop file's).
    #[allow(clippy::too_many_arguments)]
    pub fn state_space(
        names: Vec<String>,
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        delay_s: Vec<f64>,
        source: &str,
    ) -> Result<LoopInput, InputError> {
        let cx = Cx::new(source);
        let model = check_state_space(a, b, c, d, None, delay_s, cx)?;
        let input = LoopInput {
            source: source.to_string(),
            names,
            model,
            freq_hz: None,
            meta: Vec::new(),
        };
        input.check_names(cx)?;
        Ok(input)
    }

    /// A transfer-matrix loop built in code, `entries[output][input]` (validated as a
    /// loop file's: square, proper, finite, complex roots in conjugate pairs).
    pub fn transfer(
        names: Vec<String>,
        entries: Vec<Vec<Rational>>,
        delay_s: Vec<f64>,
        source: &str,
    ) -> Result<LoopInput, InputError> {
        let cx = Cx::new(source);
        let n = entries.len();
        let mut checked = Vec::with_capacity(n);
        for (i, row) in entries.iter().enumerate() {
            if row.len() != n {
                return Err(cx.err(
                    format!("transfer[{i}]"),
                    format!(
                        "{} entries: a loop transfer matrix is square ({n} × {n})",
                        row.len()
                    ),
                ));
            }
            let mut r = Vec::with_capacity(n);
            for (j, e) in row.iter().enumerate() {
                let def = match e {
                    Rational::Poly { num, den } => TfDef {
                        num: Some(num.clone()),
                        den: Some(den.clone()),
                        ..Default::default()
                    },
                    Rational::Zpk { zeros, poles, gain } => {
                        let root = |z: &C64| Root::Complex([z.re, z.im]);
                        TfDef {
                            zeros: Some(zeros.iter().map(root).collect()),
                            poles: Some(poles.iter().map(root).collect()),
                            gain: Some(*gain),
                            ..Default::default()
                        }
                    }
                };
                r.push(rational(&def, &format!("transfer[{i}][{j}]"), cx)?);
            }
            checked.push(r);
        }
        let delay_s = delays_of(Some(&delay_s), n, cx)?;
        let input = LoopInput {
            source: source.to_string(),
            names,
            model: LoopModel::Transfer {
                entries: checked,
                delay_s,
            },
            freq_hz: None,
            meta: Vec::new(),
        };
        input.check_names(cx)?;
        Ok(input)
    }

    /// Number of loop channels.
    pub fn n_loops(&self) -> usize {
        self.names.len()
    }

    fn check_names(&self, cx: Cx) -> Result<(), InputError> {
        let n = match &self.model {
            LoopModel::StateSpace { b, .. } => b.ncols(),
            LoopModel::Transfer { entries, .. } => entries.len(),
            LoopModel::Response { values, .. } => values.len(),
        };
        if self.names.len() != n {
            return Err(cx.err(
                "loops",
                format!("{} names for {n} loop channels", self.names.len()),
            ));
        }
        for (i, a) in self.names.iter().enumerate() {
            if a.is_empty() {
                return Err(cx.err(format!("loops[{i}]"), "an empty loop name"));
            }
            if self.names[..i].contains(a) {
                return Err(cx.err(format!("loops[{i}]"), format!("loop '{a}' named twice")));
            }
        }
        Ok(())
    }
}

fn names_or_default(
    names: Option<&Vec<String>>,
    n: usize,
    cx: Cx,
) -> Result<Vec<String>, InputError> {
    match names {
        Some(v) => {
            if v.len() != n {
                return Err(cx.err("loops", format!("{} names for {n} loop channels", v.len())));
            }
            Ok(v.clone())
        }
        None if n == 1 => Ok(vec!["L".into()]),
        None => Ok((0..n).map(|i| format!("L{}", i + 1)).collect()),
    }
}

fn delays_of(d: Option<&Vec<f64>>, n: usize, cx: Cx) -> Result<Vec<f64>, InputError> {
    match d {
        None => Ok(vec![0.0; n]),
        Some(v) => {
            if v.len() != n {
                return Err(cx.err(
                    "delay_s",
                    format!("{} delays for {n} loop channels", v.len()),
                ));
            }
            v.iter()
                .enumerate()
                .map(|(i, t)| cx.non_negative(&format!("delay_s[{i}]"), *t))
                .collect()
        }
    }
}

/// Positive, finite, strictly increasing frequencies.
fn grid_hz(f: &[f64], field: &str, cx: Cx) -> Result<Vec<f64>, InputError> {
    if f.len() < 2 {
        return Err(cx.err(
            field,
            format!("{} frequencies: at least 2 are needed", f.len()),
        ));
    }
    for (i, x) in f.iter().enumerate() {
        cx.positive(&format!("{field}[{i}]"), *x)?;
        if i > 0 && *x <= f[i - 1] {
            return Err(cx.err(
                format!("{field}[{i}]"),
                format!("{x} after {}: frequencies must increase", f[i - 1]),
            ));
        }
    }
    Ok(f.to_vec())
}

fn matrix(
    rows: &[Vec<f64>],
    field: &str,
    cols: Option<usize>,
    cx: Cx,
) -> Result<DMatrix<f64>, InputError> {
    let nc = cols.unwrap_or_else(|| rows.first().map_or(0, |r| r.len()));
    for (i, r) in rows.iter().enumerate() {
        if r.len() != nc {
            return Err(cx.err(
                format!("{field}[{i}]"),
                format!("{} entries, expected {nc}", r.len()),
            ));
        }
        for (j, x) in r.iter().enumerate() {
            cx.finite(&format!("{field}[{i}][{j}]"), *x)?;
        }
    }
    Ok(DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j]))
}

#[allow(non_snake_case)]
fn state_space_def(def: &LoopFileDef, cx: Cx) -> Result<(Vec<String>, LoopModel), InputError> {
    let need = |m: &Option<Vec<Vec<f64>>>, f: &str| -> Result<Vec<Vec<f64>>, InputError> {
        m.clone().ok_or_else(|| {
            cx.err(
                f,
                "missing: a state-space loop gives A, B and C (D and E optional)",
            )
        })
    };
    let A = need(&def.A, "A")?;
    let n = A.len();
    let a = matrix(&A, "A", Some(n), cx)?;
    let B = need(&def.B, "B")?;
    if B.len() != n {
        return Err(cx.err("B", format!("{} rows, A has {n} states", B.len())));
    }
    let b = matrix(&B, "B", None, cx)?;
    let C = need(&def.C, "C")?;
    let c = matrix(&C, "C", Some(n), cx)?;
    let d = match &def.D {
        Some(D) => {
            if D.len() != c.nrows() {
                return Err(cx.err("D", format!("{} rows, C has {}", D.len(), c.nrows())));
            }
            matrix(D, "D", Some(b.ncols()), cx)?
        }
        None => DMatrix::zeros(c.nrows(), b.ncols()),
    };
    let e = match &def.E {
        Some(E) => {
            if E.len() != n {
                return Err(cx.err("E", format!("{} rows, A has {n} states", E.len())));
            }
            Some(matrix(E, "E", Some(n), cx)?)
        }
        None => None,
    };
    let m = b.ncols();
    let names = names_or_default(def.loops.as_ref(), m, cx)?;
    let delays = delays_of(def.delay_s.as_ref(), m, cx)?;
    Ok((names, check_state_space(a, b, c, d, e, delays, cx)?))
}

fn check_state_space(
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    e: Option<DMatrix<f64>>,
    delay_s: Vec<f64>,
    cx: Cx,
) -> Result<LoopModel, InputError> {
    let n = a.nrows();
    if a.ncols() != n || b.nrows() != n || c.ncols() != n {
        return Err(cx.err(
            "A",
            format!(
                "A {}×{}, B {}×{}, C {}×{}: A must be square and match B's rows and C's columns",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols(),
                c.nrows(),
                c.ncols()
            ),
        ));
    }
    let m = b.ncols();
    if m == 0 {
        return Err(cx.err("B", "no loop inputs"));
    }
    if c.nrows() != m {
        return Err(cx.err(
            "C",
            format!("{} outputs for {m} inputs: a broken loop maps each loop input back to its loop output (square)", c.nrows()),
        ));
    }
    if d.nrows() != m || d.ncols() != m {
        return Err(cx.err(
            "D",
            format!("{}×{}, expected {m}×{m}", d.nrows(), d.ncols()),
        ));
    }
    for x in a.iter().chain(b.iter()).chain(c.iter()).chain(d.iter()) {
        cx.finite("A", *x)?;
    }
    if delay_s.len() != m {
        return Err(cx.err(
            "delay_s",
            format!("{} delays for {m} loop channels", delay_s.len()),
        ));
    }
    for (i, t) in delay_s.iter().enumerate() {
        cx.non_negative(&format!("delay_s[{i}]"), *t)?;
    }
    let (a, b) = match e {
        None => (a, b),
        Some(e) => {
            let lu = e.lu();
            let (Some(ea), Some(eb)) = (lu.solve(&a), lu.solve(&b)) else {
                return Err(cx.err(
                    "E",
                    "singular: only descriptor loops with an invertible E are analysed (reduce the algebraic states first)",
                ));
            };
            (ea, eb)
        }
    };
    Ok(LoopModel::StateSpace {
        a,
        b,
        c,
        d,
        delay_s,
    })
}

/// `v` if finite. Transfer-function coefficients and gains are not bounded like
/// physical inputs: a twelfth-order loop with poles near 100 rad/s has coefficients
/// and gains of 1e24.
fn finite_coef(cx: Cx, field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(cx.err(field, format!("must be a finite number, got {v}")))
    }
}

/// A transfer function from its fields, validated: one of num/den or zeros/poles/gain,
/// proper, finite, complex roots with their conjugates.
fn rational(t: &TfDef, field: &str, cx: Cx) -> Result<Rational, InputError> {
    let poly = t.num.is_some() || t.den.is_some();
    let zpk = t.zeros.is_some() || t.poles.is_some() || t.gain.is_some();
    if poly == zpk {
        return Err(cx.err(field, "give num and den, or zeros, poles and gain"));
    }
    if poly {
        let (Some(num), Some(den)) = (&t.num, &t.den) else {
            return Err(cx.err(field, "give both num and den"));
        };
        let strip = |v: &[f64], f: &str| -> Result<Vec<f64>, InputError> {
            for (i, x) in v.iter().enumerate() {
                finite_coef(cx, &format!("{field}.{f}[{i}]"), *x)?;
            }
            let first = v.iter().position(|x| *x != 0.0).unwrap_or(v.len());
            Ok(v[first..].to_vec())
        };
        let (num, den) = (strip(num, "num")?, strip(den, "den")?);
        if den.is_empty() {
            return Err(cx.err(format!("{field}.den"), "a zero denominator"));
        }
        if num.len() > den.len() {
            return Err(cx.err(
                format!("{field}.num"),
                format!("degree {} over degree {}: an improper transfer function (more zeros than poles) has no state space", num.len() - 1, den.len() - 1),
            ));
        }
        return Ok(Rational::Poly { num, den });
    }
    let roots = |r: &Option<Vec<Root>>, f: &str| -> Result<Vec<C64>, InputError> {
        let v: Vec<C64> = r
            .iter()
            .flatten()
            .map(|x| {
                let (re, im) = x.parts();
                C64::new(re, im)
            })
            .collect();
        for (i, z) in v.iter().enumerate() {
            finite_coef(cx, &format!("{field}.{f}[{i}]"), z.re)?;
            finite_coef(cx, &format!("{field}.{f}[{i}]"), z.im)?;
            if z.im != 0.0 {
                let twins = v.iter().filter(|w| **w == *z).count();
                let conj = v.iter().filter(|w| **w == z.conj()).count();
                if twins != conj {
                    return Err(cx.err(
                        format!("{field}.{f}[{i}]"),
                        format!("{} {:+}j has no conjugate: a real system's complex roots come in conjugate pairs", z.re, z.im),
                    ));
                }
            }
        }
        Ok(v)
    };
    let zeros = roots(&t.zeros, "zeros")?;
    let poles = roots(&t.poles, "poles")?;
    let gain = finite_coef(cx, &format!("{field}.gain"), t.gain.unwrap_or(1.0))?;
    if zeros.len() > poles.len() {
        return Err(cx.err(
            format!("{field}.zeros"),
            format!(
                "{} zeros over {} poles: an improper transfer function has no state space",
                zeros.len(),
                poles.len()
            ),
        ));
    }
    Ok(Rational::Zpk { zeros, poles, gain })
}
