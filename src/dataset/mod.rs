//! Parquet datasets: column tables with units and run metadata, the chunked parallel
//! runner with checkpoint/resume and shards, re-runs, and time-history envelopes.

pub mod envelope;
pub mod integrity;
pub mod layout;
pub mod manifest;
pub mod run;
pub mod seal;
pub mod table;
pub mod tables;
