//! Parquet output: column tables with units in the field metadata and a run
//! description in the file metadata, zstd-compressed, written atomically and durably
//! (temporary file, fsync, rename, fsync of the directory) so a failure or a crash
//! leaves nothing half-written.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

#[derive(Debug, thiserror::Error)]
/// Why a table could not be written, read or appended.
pub enum OutputError {
    #[error("{path}: {source}")]
    /// A file operation failed.
    Io {
        /// The file.
        path: String,
        #[source]
        /// The operating system's error.
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    /// The Parquet or Arrow library refused the file or the data.
    Parquet {
        /// The file.
        path: String,
        /// The library's message.
        message: String,
    },
    /// Two tables that cannot be stacked: the column that differs and how.
    #[error("appending a table: column {column}: {reason}")]
    Append {
        /// The first column that differs.
        column: String,
        /// How it differs.
        reason: String,
    },
}

/// One column's values.
#[derive(Debug, Clone)]
pub enum Values {
    /// Nullable floats (None is a missing value).
    F64(Vec<Option<f64>>),
    /// Unsigned integers (sample ids, counts).
    U64(Vec<u64>),
    /// Strings (names, statuses).
    Str(Vec<String>),
    /// Strings as runs of one value (value, count): the same Utf8 column as `Str`,
    /// without a heap string per row for columns like a response table's loop name.
    Runs(Vec<(String, usize)>),
    /// Booleans.
    Bool(Vec<bool>),
}

impl Values {
    fn type_name(&self) -> &'static str {
        match self {
            Values::F64(_) => "f64",
            Values::U64(_) => "u64",
            Values::Str(_) | Values::Runs(_) => "string",
            Values::Bool(_) => "bool",
        }
    }
    fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::U64(v) => v.len(),
            Values::Str(v) => v.len(),
            Values::Runs(v) => v.iter().map(|r| r.1).sum(),
            Values::Bool(v) => v.len(),
        }
    }
}

/// A table under construction.
#[derive(Debug, Clone, Default)]
pub struct Table {
    /// (name, unit, values) of each column, in order.
    pub columns: Vec<(String, String, Values)>,
    /// File (and Arrow schema) metadata: run description, study hash, sample range.
    pub metadata: BTreeMap<String, String>,
}

impl Table {
    /// An empty table.
    pub fn new() -> Table {
        Table::default()
    }
    /// Adds a column; `unit` goes into the field metadata (empty: none).
    pub fn col(&mut self, name: &str, unit: &str, values: Values) -> &mut Self {
        self.columns
            .push((name.to_string(), unit.to_string(), values));
        self
    }
    /// Sets a file-metadata entry.
    pub fn meta(&mut self, key: &str, value: impl Into<String>) -> &mut Self {
        self.metadata.insert(key.to_string(), value.into());
        self
    }
    /// Appends another table with the same columns (names, in order, and types);
    /// anything else is an error naming the first column that differs, and `self` is
    /// left unchanged.
    pub fn append(&mut self, other: &Table) -> Result<(), OutputError> {
        let err = |column: &str, reason: String| OutputError::Append {
            column: column.to_string(),
            reason,
        };
        for (i, (name, _, a)) in self.columns.iter().enumerate() {
            let Some((oname, _, b)) = other.columns.get(i) else {
                return Err(err(name, "missing from the appended table".into()));
            };
            if oname != name {
                return Err(err(
                    name,
                    format!("the appended table has '{oname}' in its place"),
                ));
            }
            if a.type_name() != b.type_name() {
                return Err(err(
                    name,
                    format!("types differ ({} vs {})", a.type_name(), b.type_name()),
                ));
            }
        }
        if let Some((oname, _, _)) = other.columns.get(self.columns.len()) {
            return Err(err(oname, "not in the table appended to".into()));
        }
        for ((_, _, a), (_, _, b)) in self.columns.iter_mut().zip(&other.columns) {
            match (a, b) {
                (Values::F64(a), Values::F64(b)) => a.extend_from_slice(b),
                (Values::U64(a), Values::U64(b)) => a.extend_from_slice(b),
                (Values::Str(a), Values::Str(b)) => a.extend_from_slice(b),
                (Values::Runs(a), Values::Runs(b)) => a.extend_from_slice(b),
                (Values::Str(a), Values::Runs(b)) => a.extend(
                    b.iter()
                        .flat_map(|(s, n)| std::iter::repeat_n(s.clone(), *n)),
                ),
                (Values::Runs(a), Values::Str(b)) => a.extend(b.iter().map(|s| (s.clone(), 1))),
                (Values::Bool(a), Values::Bool(b)) => a.extend_from_slice(b),
                _ => unreachable!("column types were compared above"),
            }
        }
        Ok(())
    }
    /// Number of rows (of the first column).
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.2.len())
    }

    pub(crate) fn batch(&self) -> Result<RecordBatch, arrow_schema::ArrowError> {
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        for (name, unit, v) in &self.columns {
            let (dt, arr): (DataType, ArrayRef) = match v {
                // Straight from the slices: cloning the vectors first allocated every
                // string again.
                Values::F64(x) => (
                    DataType::Float64,
                    Arc::new(x.iter().copied().collect::<Float64Array>()),
                ),
                Values::U64(x) => (
                    DataType::UInt64,
                    Arc::new(UInt64Array::from_iter_values(x.iter().copied())),
                ),
                Values::Str(x) => (
                    DataType::Utf8,
                    Arc::new(StringArray::from_iter_values(x.iter().map(String::as_str))),
                ),
                Values::Runs(x) => (
                    DataType::Utf8,
                    Arc::new(StringArray::from_iter_values(
                        x.iter()
                            .flat_map(|(s, n)| std::iter::repeat_n(s.as_str(), *n)),
                    )),
                ),
                Values::Bool(x) => (DataType::Boolean, Arc::new(BooleanArray::from(x.clone()))),
            };
            let nullable = matches!(v, Values::F64(_));
            let mut f = Field::new(name, dt, nullable);
            if !unit.is_empty() {
                f = f.with_metadata(BTreeMap::from([("unit".to_string(), unit.clone())]));
            }
            fields.push(f);
            arrays.push(arr);
        }
        // Schema-level metadata too: readers that take the embedded Arrow schema
        // (pyarrow, polars) show it from there.
        let schema = Arc::new(Schema::new(fields).with_metadata(self.metadata.clone()));
        RecordBatch::try_new(schema, arrays)
    }

    /// Writes the table to `path` (zstd level 1); returns its seal (rows, bytes and
    /// the content hash of the file as written).
    pub fn write(&self, path: &Path) -> Result<crate::dataset::seal::PartSeal, OutputError> {
        let name = path.display().to_string();
        let perr = |m: String| OutputError::Parquet {
            path: name.clone(),
            message: m,
        };
        let batch = self.batch().map_err(|e| perr(e.to_string()))?;
        let kv: Vec<KeyValue> = self
            .metadata
            .iter()
            .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
            .collect();
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(1).map_err(|e| perr(e.to_string()))?,
            ))
            .set_key_value_metadata(Some(kv));
        // Float columns: no dictionary (measurements rarely repeat, so building one is
        // wasted work) and BYTE_STREAM_SPLIT, which zstd compresses best.
        for (name, _, v) in &self.columns {
            if matches!(v, Values::F64(_)) {
                let col = parquet::schema::types::ColumnPath::from(name.as_str());
                props = props
                    .set_column_dictionary_enabled(col.clone(), false)
                    .set_column_encoding(col, parquet::basic::Encoding::BYTE_STREAM_SPLIT);
            }
        }
        let props = props.build();
        let tmp = crate::dataset::layout::tmp_of(path);
        let io = |source| OutputError::Io {
            path: name.clone(),
            source,
        };
        let file = std::fs::File::create(&tmp).map_err(io)?;
        let result = (|| {
            let hashing = crate::dataset::seal::HashingWriter::new(file);
            let mut w = ArrowWriter::try_new(hashing, batch.schema(), Some(props))
                .map_err(|e| e.to_string())?;
            w.write(&batch).map_err(|e| e.to_string())?;
            // Durable before the rename makes it visible: a crash never leaves a
            // complete-looking name over incomplete data.
            let (file, bytes, blake3) = w.into_inner().map_err(|e| e.to_string())?.finish();
            file.sync_all().map_err(|e| e.to_string())?;
            Ok::<_, String>(crate::dataset::seal::PartSeal {
                rows: batch.num_rows() as u64,
                bytes,
                blake3,
            })
        })();
        let seal = match result {
            Ok(s) => s,
            Err(m) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(perr(m));
            }
        };
        std::fs::rename(&tmp, path).map_err(io)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            crate::dataset::layout::sync_dir(dir).map_err(io)?;
        }
        Ok(seal)
    }
}

/// Standard file metadata: flexmc version and creation time.
pub fn stamp(t: &mut Table) {
    t.meta("flexmc_version", env!("CARGO_PKG_VERSION"));
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    t.meta("created_unix_s", secs.to_string());
}

/// Reads every part file of a dataset table directory, in file-name (sample) order.
pub fn read_parts(dir: &Path) -> Result<Vec<RecordBatch>, OutputError> {
    let name = dir.display().to_string();
    let io = |source| OutputError::Io {
        path: name.clone(),
        source,
    };
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|x| x.to_str()) == Some("parquet"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        out.extend(read_file(&f)?);
    }
    Ok(out)
}

/// Reads one Parquet file's record batches.
pub fn read_file(path: &Path) -> Result<Vec<RecordBatch>, OutputError> {
    crate::schema::table::read_parquet(path).map_err(|e| OutputError::Parquet {
        path: e.path,
        message: e.message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(cols: &[(&str, Values)]) -> Table {
        let mut t = Table::new();
        for (n, v) in cols {
            t.col(n, "", v.clone());
        }
        t
    }

    /// Appending a table whose columns differ is an error naming the column
    /// (it used to panic on a type mismatch and silently truncate when names or column
    /// counts differed), and leaves the table unchanged.
    #[test]
    fn append_refuses_mismatched_columns_and_names_the_column() {
        let base = || {
            table(&[
                ("id", Values::U64(vec![1])),
                ("pm_deg", Values::F64(vec![Some(40.0)])),
            ])
        };
        let cases = [
            (
                table(&[
                    ("id", Values::U64(vec![2])),
                    ("pm_deg", Values::Str(vec!["x".into()])),
                ]),
                "column pm_deg: types differ (f64 vs string)",
            ),
            (
                table(&[
                    ("id", Values::U64(vec![2])),
                    ("gm_db", Values::F64(vec![None])),
                ]),
                "column pm_deg: the appended table has 'gm_db' in its place",
            ),
            (
                table(&[("id", Values::U64(vec![2]))]),
                "column pm_deg: missing from the appended table",
            ),
            (
                table(&[
                    ("id", Values::U64(vec![2])),
                    ("pm_deg", Values::F64(vec![None])),
                    ("extra", Values::Bool(vec![true])),
                ]),
                "column extra: not in the table appended to",
            ),
        ];
        for (other, want) in cases {
            let mut t = base();
            let e = t.append(&other).unwrap_err().to_string();
            assert_eq!(e, format!("appending a table: {want}"));
            assert_eq!(t.n_rows(), 1, "unchanged after the error");
        }
        let mut t = base();
        t.append(&table(&[
            ("id", Values::U64(vec![2])),
            ("pm_deg", Values::F64(vec![None])),
        ]))
        .unwrap();
        assert_eq!(t.n_rows(), 2);
        assert!(matches!(&t.columns[1].2, Values::F64(v) if v == &vec![Some(40.0), None]));
    }

    /// A run-length string column is the same Arrow column as the strings written out,
    /// and appends to and from plain strings row for row.
    #[test]
    fn runs_are_the_same_utf8_column_as_the_strings_they_stand_for() {
        let runs = table(&[(
            "loop",
            Values::Runs(vec![("pitch".into(), 2), ("yaw".into(), 1)]),
        )]);
        let strs = table(&[(
            "loop",
            Values::Str(vec!["pitch".into(), "pitch".into(), "yaw".into()]),
        )]);
        assert_eq!(runs.n_rows(), 3);
        assert_eq!(runs.batch().unwrap(), strs.batch().unwrap());
        let mut a = runs.clone();
        a.append(&strs).unwrap();
        let mut b = strs.clone();
        b.append(&runs).unwrap();
        assert_eq!(a.n_rows(), 6);
        assert_eq!(a.batch().unwrap(), b.batch().unwrap());
        let col = a.batch().unwrap();
        let col = col
            .column(0)
            .as_any()
            .downcast_ref::<StringArray>()
            .unwrap();
        let got: Vec<&str> = col.iter().map(|s| s.unwrap()).collect();
        assert_eq!(got, ["pitch", "pitch", "yaw", "pitch", "pitch", "yaw"]);
    }
}
