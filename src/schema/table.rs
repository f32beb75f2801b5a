//! Input tables (CSV or Parquet files that studies and simulations name: input
//! profiles, and later trajectories and schedules): the Parquet record-batch reader
//! and the named-column reader of either format.

use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::Float64Type;
use arrow_array::RecordBatch;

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
pub fn read_columns(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    let shown = path.display().to_string();
    Ok(
        if path.extension().and_then(|e| e.to_str()) == Some("parquet") {
            let batches = read_parquet(path).map_err(|e| format!("cannot read table: {e}"))?;
            let Some(first) = batches.first() else {
                return Err(format!("{shown}: the table has no rows"));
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
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("cannot read {shown}: {e}"))?;
            let mut lines = text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
            let Some((_, header)) = lines.next() else {
                return Err(format!("{shown}: empty file"));
            };
            let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
            let mut cols = vec![Vec::new(); names.len()];
            for (ln, l) in lines {
                let cells: Vec<&str> = l.split(',').collect();
                if cells.len() != names.len() {
                    return Err(format!(
                        "{shown}:{}: {} cells, the header has {}",
                        ln + 1,
                        cells.len(),
                        names.len()
                    ));
                }
                for (i, c) in cells.iter().enumerate() {
                    let x: f64 = c.trim().parse().map_err(|_| {
                        format!(
                            "{shown}:{}: column '{}': '{}' is not a number",
                            ln + 1,
                            names[i],
                            c.trim()
                        )
                    })?;
                    cols[i].push(x);
                }
            }
            (names, cols)
        },
    )
}
