//! File formats as written: the serde definitions of vehicle, control, study,
//! simulation and dispersion files, the TOML/JSON parsers with field-path errors, and
//! the one error type and validation context every checked input shares. Nothing here
//! is validated against physics; [`crate::model`] and [`crate::study`] build checked
//! models from these.

pub mod beam;
pub mod control;
pub mod describe;
pub mod dispersion;
pub mod flight;
pub mod loops;
pub mod nastran;
pub mod path;
pub mod simulation;
pub mod study;
pub mod table;
pub mod tune;
pub mod vehicle;

use std::marker::PhantomData;

use nalgebra::Vector3;

/// A bad value in an input: the file (or other source) it came from, the field path
/// and the reason. Every model's validation error is, or wraps, this one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {field}: {reason}")]
pub struct FieldError {
    /// The input (file path, or "command line").
    pub path: String,
    /// The field path, e.g. `effectors[e1].mass_kg`.
    pub field: String,
    /// Why the value is refused.
    pub reason: String,
}

/// Errors from reading, parsing or validating an input file. Every variant names the
/// file, and the field path where one is known.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{path}: cannot read: {source}")]
    /// The file could not be read.
    Io {
        /// The file.
        path: String,
        #[source]
        /// The operating system's error.
        source: std::io::Error,
    },
    #[error("{path}:{line}:{column}: {field}: {message}")]
    /// The file is not valid TOML/JSON or does not fit the schema.
    Parse {
        /// The file.
        path: String,
        /// Line of the error (1-based; 0 when unknown).
        line: usize,
        /// Column of the error (1-based; 0 when unknown).
        column: usize,
        /// The field path, or `(syntax)`.
        field: String,
        /// The parser's message.
        message: String,
    },
    #[error(transparent)]
    /// A value is refused by validation.
    Invalid(#[from] FieldError),
}

/// The validation context of one input: builds errors (of the caller's type `E`) that
/// name the input and the field, and the checks every model shares.
pub struct Ctx<'a, E> {
    /// The input's name in messages (its path, or "command line").
    pub path: &'a str,
    _error: PhantomData<fn() -> E>,
}

/// Largest magnitude any checked input field takes: no physical quantity of a vehicle
/// in SI units comes near it (a dynamic pressure of 1e7 Pa, a mass of 1e7 kg, a
/// stiffness of 1e12 N/m), and beyond it the products the models form overflow.
pub const MAX_MAGNITUDE: f64 = 1e15;

impl<E> Clone for Ctx<'_, E> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<E> Copy for Ctx<'_, E> {}

impl<'a, E: From<FieldError>> Ctx<'a, E> {
    /// The context of the input named `path`.
    pub fn new(path: &'a str) -> Self {
        Ctx {
            path,
            _error: PhantomData,
        }
    }
    /// An error naming the input, the field and the reason.
    pub fn err(&self, field: impl Into<String>, reason: impl Into<String>) -> E {
        E::from(FieldError {
            path: self.path.to_string(),
            field: field.into(),
            reason: reason.into(),
        })
    }
    /// `v` if it is finite and within [`MAX_MAGNITUDE`].
    pub fn finite(&self, field: &str, v: f64) -> Result<f64, E> {
        if !v.is_finite() {
            Err(self.err(field, format!("must be a finite number, got {v}")))
        } else if v.abs() > MAX_MAGNITUDE {
            Err(self.err(
                field,
                format!("{v:e} is beyond any physical value in SI units (|x| ≤ {MAX_MAGNITUDE:e}); products of such values overflow"),
            ))
        } else {
            Ok(v)
        }
    }
    /// `v` if it is finite and positive (and, as every checked field, within
    /// [`MAX_MAGNITUDE`]).
    pub fn positive(&self, field: &str, v: f64) -> Result<f64, E> {
        if self.finite(field, v)? > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be positive, got {v}")))
        }
    }
    /// `v` if it is finite and not negative.
    pub fn non_negative(&self, field: &str, v: f64) -> Result<f64, E> {
        if self.finite(field, v)? >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must not be negative, got {v}")))
        }
    }
    /// A finite 3-vector.
    pub fn vec3(&self, field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, E> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *x)?;
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }
    /// A unit 3-vector (to 1e-6).
    pub fn unit(&self, field: &str, v: &[f64; 3]) -> Result<Vector3<f64>, E> {
        let u = self.vec3(field, v)?;
        if (u.norm() - 1.0).abs() > 1e-6 {
            return Err(self.err(
                field,
                format!("must be a unit vector, has norm {}", u.norm()),
            ));
        }
        Ok(u)
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, col)
}

/// Parses TOML text into `T`; errors carry the line, column and field path.
pub fn parse_toml_as<T: serde::de::DeserializeOwned>(
    text: &str,
    name: &str,
) -> Result<T, InputError> {
    let to_err = |e: &toml::de::Error, field: String| {
        let (line, column) = e.span().map_or((0, 0), |s| line_col(text, s.start));
        let mut message = e.message().to_string();
        // The toml crate's "duplicate key" does not say which: the key is the text the
        // error's span covers (or starts), e.g. `name = …`.
        if message.contains("duplicate key") {
            if let Some(sp) = e.span() {
                let rest = &text[sp.start.min(text.len())..];
                let key: String = rest
                    .chars()
                    .take_while(|c| !matches!(c, '=' | '\n' | ']'))
                    .collect();
                let key = key.trim().trim_start_matches('[').trim();
                if !key.is_empty() {
                    message = format!("duplicate key `{key}`");
                }
            }
        }
        InputError::Parse {
            path: name.to_string(),
            line,
            column,
            field,
            message,
        }
    };
    let de = toml::Deserializer::parse(text).map_err(|e| to_err(&e, "(syntax)".into()))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        to_err(e.inner(), field)
    })
}

/// Parses JSON text into `T`; errors carry the line, column and field path.
pub fn parse_json_as<T: serde::de::DeserializeOwned>(
    text: &str,
    name: &str,
) -> Result<T, InputError> {
    let mut de = serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.inner();
        InputError::Parse {
            path: name.to_string(),
            line: inner.line(),
            column: inner.column(),
            field,
            message: inner.to_string(),
        }
    })
}
