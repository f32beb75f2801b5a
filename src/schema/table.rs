//! Input tables (CSV or Parquet files that studies and simulations name: input
//! profiles, and later trajectories and schedules): the Parquet record-batch reader
//! and the named-column reader of either format.

use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::Float64Type;
use arrow_array::RecordBatch;

/// Why a named-column table (CSV or Parquet) could not be read; every variant names
/// the file (and the line where there is one).
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The Parquet file could not be read.
    #[error("cannot read table: {0}")]
    Parquet(#[from] ReadError),
    /// The CSV file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        #[source]
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A Parquet table without rows, or a CSV file without a header.
    #[error("{path}: {what}")]
    Empty {
        /// The file.
        path: String,
        /// "the table has no rows" or "empty file".
        what: &'static str,
    },
    /// A column name given twice (the second would silently shadow the first).
    #[error("{path}: column '{column}' appears twice in the header")]
    DuplicateColumn {
        /// The file.
        path: String,
        /// The column's name.
        column: String,
    },
    /// A CSV row whose cell count differs from the header's.
    #[error("{path}:{line}: {cells} cells, the header has {header}")]
    Cells {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// Cells on the line.
        cells: usize,
        /// Cells in the header.
        header: usize,
    },
    /// A CSV cell that is not a number.
    #[error("{path}:{line}: column '{column}': '{cell}' is not a number")]
    NotANumber {
        /// The file.
        path: String,
        /// The line, from 1.
        line: usize,
        /// The column's name.
        column: String,
        /// The cell as written.
        cell: String,
    },
}

/// Why a table file could not be read: the file and the reader's message.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ReadError {
    /// The file.
    pub path: String,
    /// The reader's message.
    pub message: String,
}

/// Reads one Parquet file's record batches.
pub fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, ReadError> {
    let name = path.display().to_string();
    let err = |message: String| ReadError {
        path: name.clone(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| err(e.to_string()))?;
    reader.map(|b| b.map_err(|e| err(e.to_string()))).collect()
}

/// The named columns of an input table: a CSV file (a header row of names, then
/// comma-separated numbers; blank lines and `#` comments skipped) or a Parquet file
/// (Float64 columns; a column of another type comes back empty so that asking for it
/// fails). Errors say which file, line and column.
#[allow(clippy::type_complexity)]
pub fn read_columns(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), TableError> {
    let shown = path.display().to_string();
    let (names, cols) = read_columns_unchecked(path, &shown)?;
    let mut seen = std::collections::BTreeSet::new();
    if let Some(d) = names.iter().find(|n| !seen.insert(n.as_str())) {
        return Err(TableError::DuplicateColumn {
            path: shown,
            column: d.clone(),
        });
    }
    Ok((names, cols))
}

#[allow(clippy::type_complexity)]
fn read_columns_unchecked(
    path: &Path,
    shown: &str,
) -> Result<(Vec<String>, Vec<Vec<f64>>), TableError> {
    let shown = shown.to_string();
    Ok(
        if path.extension().and_then(|e| e.to_str()) == Some("parquet") {
            let batches = read_parquet(path)?;
            let Some(first) = batches.first() else {
                return Err(TableError::Empty {
                    path: shown,
                    what: "the table has no rows",
                });
            };
            let schema = first.schema();
            let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
            let mut cols = vec![Vec::new(); names.len()];
            for b in &batches {
                for (i, col) in cols.iter_mut().enumerate() {
                    match b.column(i).as_primitive_opt::<Float64Type>() {
                        Some(a) => col.extend(a.iter().map(|x| x.unwrap_or(f64::NAN))),
                        // Non-float columns are unusable; mark them so a request fails.
                        None => col.clear(),
                    }
                }
            }
            (names, cols)
        } else {
            let text = std::fs::read_to_string(path).map_err(|source| TableError::Io {
                path: shown.clone(),
                source,
            })?;
            let mut lines = text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
            let Some((_, header)) = lines.next() else {
                return Err(TableError::Empty {
                    path: shown,
                    what: "empty file",
                });
            };
            let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
            let mut cols = vec![Vec::new(); names.len()];
            for (ln, l) in lines {
                let cells: Vec<&str> = l.split(',').collect();
                if cells.len() != names.len() {
                    return Err(TableError::Cells {
                        path: shown,
                        line: ln + 1,
                        cells: cells.len(),
                        header: names.len(),
                    });
                }
                for (i, c) in cells.iter().enumerate() {
                    let x: f64 = c.trim().parse().map_err(|_| TableError::NotANumber {
                        path: shown.clone(),
                        line: ln + 1,
                        column: names[i].clone(),
                        cell: c.trim().to_string(),
                    })?;
                    cols[i].push(x);
                }
            }
            (names, cols)
        },
    )
}
