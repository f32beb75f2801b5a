//! `dataset.json`, the identity of a dataset: which study (name, hash, text, path),
//! how many samples with which seed, the chunk size, the flexmc version. The runner
//! writes it; every reader checks a dataset against it.

use serde::{Deserialize, Serialize};

/// `dataset.json`: what a dataset directory holds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// The study's name.
    pub study_name: String,
    /// FNV-1a hash of the study text.
    pub study_hash: String,
    /// Dispersed samples N (ids 1..=N; 0 is the nominal).
    pub samples: u64,
    /// Master seed.
    pub seed: u64,
    /// Samples per part file.
    pub chunk_samples: u64,
    /// The flexmc version that created the dataset.
    pub flexmc_version: String,
    /// The study file's text.
    pub study_text: String,
    /// Absolute path of the study file (vehicle paths are relative to it).
    #[serde(default)]
    pub study_path: String,
}
