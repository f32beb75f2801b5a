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
    /// A subset-simulation dataset's levels (`scheme = "subset"`); `samples` is then
    /// the most points it can hold, (max_levels + 1) × per_level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subset: Option<SubsetLayout>,
}

/// How a subset-simulation dataset lays out its levels: level l holds sample ids
/// l·N + 1 ..= (l + 1)·N (the nominal, id 0, joins level 0's first chunk), each level
/// in chunks of whole chains.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SubsetLayout {
    /// Points per level N.
    pub per_level: u64,
    /// Most levels after level 0.
    pub max_levels: u64,
    /// States per chain (1/p₀): a chunk holds whole chains.
    pub chain: u64,
    /// Conditional probability of each intermediate level p₀.
    pub p0: f64,
    /// The requirement whose failure probability the levels estimate.
    pub requirement: String,
}

impl SubsetLayout {
    /// Samples per chunk: `chunk_samples` rounded down to whole chains (at least one
    /// chain), at most a level.
    pub fn chunk(&self, chunk_samples: u64) -> u64 {
        let c = (chunk_samples / self.chain).max(1) * self.chain;
        c.min(self.per_level)
    }

    /// The level of sample `id` (the nominal: 0).
    pub fn level_of(&self, id: u64) -> u64 {
        id.saturating_sub(1) / self.per_level
    }

    /// `(first, last)` of every chunk of levels `0..levels`.
    pub fn chunks(&self, chunk_samples: u64, levels: u64) -> Vec<(u64, u64)> {
        let c = self.chunk(chunk_samples);
        let mut out = Vec::new();
        for l in 0..levels {
            let base = 1 + l * self.per_level;
            let mut j = 0;
            while j < self.per_level {
                let last = base + (j + c).min(self.per_level) - 1;
                let first = if l == 0 && j == 0 { 0 } else { base + j };
                out.push((first, last));
                j += c;
            }
        }
        out
    }
}

impl Manifest {
    /// `(first, last)` of every chunk: of `0..=samples` in chunks of `chunk_samples`,
    /// or a subset dataset's chunks of its first `levels` levels (None: all it can hold).
    pub fn chunks(&self, levels: Option<u64>) -> Vec<(u64, u64)> {
        match &self.subset {
            Some(s) => s.chunks(self.chunk_samples, levels.unwrap_or(s.max_levels + 1)),
            None => super::layout::chunks(self.samples, self.chunk_samples).collect(),
        }
    }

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
