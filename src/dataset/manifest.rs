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
    /// The table directories the study writes (`envelopes` among them when it
    /// simulates).
    #[serde(default)]
    pub tables: Vec<String>,
}

impl Manifest {
    /// How `other` (a run about to join this dataset) differs in identity: the fields
    /// that differ, with both values; empty when it may join.
    pub fn identity_differences(&self, other: &Manifest) -> Vec<String> {
        let mut d = Vec::new();
        let mut cmp = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("{name} {a} (this run: {b})"));
            }
        };
        cmp(
            "study hash",
            self.study_hash.clone(),
            other.study_hash.clone(),
        );
        cmp(
            "samples",
            self.samples.to_string(),
            other.samples.to_string(),
        );
        cmp("seed", self.seed.to_string(), other.seed.to_string());
        cmp(
            "chunk_samples",
            self.chunk_samples.to_string(),
            other.chunk_samples.to_string(),
        );
        cmp(
            "flexmc version",
            self.flexmc_version.clone(),
            other.flexmc_version.clone(),
        );
        d
    }
}
