//! Reading a loop file's forms: names and delays, grids, matrices, the state-space
//! form and its checks, and transfer functions as num/den or zeros/poles/gain.

use super::{Cx, DMatrix, InputError, LoopFileDef, LoopModel, Rational, Root, TfDef, C64};

pub(super) fn names_or_default(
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

pub(super) fn delays_of(d: Option<&Vec<f64>>, n: usize, cx: Cx) -> Result<Vec<f64>, InputError> {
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
pub(super) fn grid_hz(f: &[f64], field: &str, cx: Cx) -> Result<Vec<f64>, InputError> {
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

pub(super) fn matrix(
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
pub(super) fn state_space_def(
    def: &LoopFileDef,
    cx: Cx,
) -> Result<(Vec<String>, LoopModel), InputError> {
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

/// Most states a loop file's state space may have.
pub const MAX_LOOP_STATES: usize = 2_000;

pub(super) fn check_state_space(
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    e: Option<DMatrix<f64>>,
    delay_s: Vec<f64>,
    cx: Cx,
) -> Result<LoopModel, InputError> {
    let n = a.nrows();
    if n > MAX_LOOP_STATES {
        // The analysis is O(n³) per Schur form and O(n²) per frequency: refused before
        // minutes of work and gigabytes of memory.
        return Err(cx.err(
            "A",
            format!("{n} states: at most {MAX_LOOP_STATES} (reduce the model first, e.g. a balanced truncation)"),
        ));
    }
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
pub(super) fn finite_coef(cx: Cx, field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(cx.err(field, format!("must be a finite number, got {v}")))
    }
}

/// A transfer function from its fields, validated: one of num/den or zeros/poles/gain,
/// proper, finite, complex roots with their conjugates.
pub(super) fn rational(t: &TfDef, field: &str, cx: Cx) -> Result<Rational, InputError> {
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
        if num.is_empty() {
            // An empty or all-zero numerator is L = 0: no loop to have margins.
            return Err(cx.err(
                format!("{field}.num"),
                "empty or all zero: L = 0 has no crossing and no margin (give the loop's numerator)",
            ));
        }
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
