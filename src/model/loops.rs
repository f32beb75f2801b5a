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

mod forms;
use forms::{check_state_space, delays_of, grid_hz, names_or_default, rational, state_space_def};

type C64 = Complex<f64>;

/// A rational transfer function.
#[derive(Debug, Clone, PartialEq)]
pub enum Rational {
    /// num(s)/den(s), descending powers of s, leading zeros stripped, `den[0]` ≠ 0.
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
                        reason: m.to_string(),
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
        // A column of another type reads empty while the others have rows.
        let rows = data.iter().map(Vec::len).max().unwrap_or(0);
        let column = |i: usize| -> Result<&Vec<f64>, InputError> {
            let c = &data[i];
            if c.is_empty() && rows > 0 {
                return Err(cx.err(
                    &cols[i],
                    "not a column of numbers (a Parquet table needs Float64 columns)",
                ));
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
        if freq.len() < MIN_RESPONSE_POINTS {
            return Err(cx.err(
                "freq_hz",
                format!(
                    "{} measured frequencies: the analysis interpolates between points and needs at least {MIN_RESPONSE_POINTS}",
                    freq.len()
                ),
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

/// Fewest frequencies of a measured response the analysis accepts (crossings and
/// peaks are interpolated between neighbouring points).
pub const MIN_RESPONSE_POINTS: usize = 8;
