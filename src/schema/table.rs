//! Input tables (CSV or Parquet files that studies and simulations name: input
//! profiles, and later trajectories and schedules): the Parquet record-batch reader.

use std::path::Path;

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
