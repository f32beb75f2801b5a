//! What a dataset directory really holds, checked against its identity: every chunk's
//! seal and parts (regular files of the sealed sizes and, verified, content hashes;
//! footer readable, row count and metadata as `dataset.json` and the chunk's `samples`
//! part say), the envelopes, and every file that should not be there.
//! Readers go through [`Dataset`], so an incomplete or mixed dataset is refused (or,
//! when allowed, read with its N of M stated) and a stray file is never read.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;

use super::layout::{self, CHUNK_TABLES, DERIVED, LOCKS, MANIFEST, PARTS_KEY, TMP_SUFFIX};
use super::manifest::Manifest;
use super::seal;

#[derive(Debug, thiserror::Error)]
/// Why a dataset cannot be read as asked.
pub enum IntegrityError {
    #[error("{path}: {reason}")]
    /// The identity file is missing or unreadable.
    Manifest {
        /// `dataset.json`'s path.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    #[error("{dir}: incomplete dataset: {detail} ({complete} complete samples of {total})")]
    /// Chunks are missing or bad (a front end says how to use the complete ones).
    Incomplete {
        /// The dataset directory.
        dir: String,
        /// Which chunks and why (first few).
        detail: String,
        /// Samples in complete chunks.
        complete: u64,
        /// Samples in the dataset (N + 1 with the nominal).
        total: u64,
    },
    #[error("{dir}: corrupt dataset: {detail} (the next `flexmc run` of the dataset recomputes the chunks named)")]
    /// A part or seal changed after it was written (or is not a regular file): no
    /// reader uses such a dataset, complete chunks or not.
    Corrupt {
        /// The dataset directory.
        dir: String,
        /// The parts and why (first few).
        detail: String,
    },
    #[error("{path}: {message}")]
    /// A part file could not be read.
    Read {
        /// The file.
        path: String,
        /// The reader's message.
        message: String,
    },
}

/// The state of one chunk of samples.
#[derive(Debug, Clone, PartialEq)]
pub enum ChunkState {
    /// Every part present and consistent: rows per table.
    Complete(BTreeMap<String, u64>),
    /// No seal: never written, or its writer died before sealing it.
    Missing,
    /// Present but wrong (unreadable footer, wrong rows or metadata, missing sibling).
    Bad(String),
}

/// One chunk and its state.
#[derive(Debug, Clone)]
pub struct Chunk {
    /// First sample id.
    pub first: u64,
    /// Last sample id.
    pub last: u64,
    /// What is on disk.
    pub state: ChunkState,
}

/// Why one part file cannot be trusted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PartProblem {
    /// The file cannot be opened.
    #[error("{0}")]
    Open(String),
    /// The file is not readable Parquet.
    #[error("unreadable Parquet: {0}")]
    Unreadable(String),
    /// A metadata entry disagrees with the dataset's identity.
    #[error("metadata {key} = {found}, dataset.json says {expected}")]
    Mismatch {
        /// The metadata key.
        key: &'static str,
        /// Its value in the file.
        found: String,
        /// The value the manifest implies.
        expected: String,
    },
    /// A metadata entry is missing.
    #[error("metadata has no {key}")]
    NoKey {
        /// The metadata key.
        key: &'static str,
    },
}

/// The state of a derived file (the envelopes) that is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DerivedProblem {
    /// Not written yet: the run that completes the dataset writes it.
    #[error("not written yet (the run that completes the dataset writes it)")]
    NotWritten,
    /// Present but not consistent with the dataset.
    #[error("{}: {problem}", path.display())]
    Bad {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: PartProblem,
    },
}

/// A dataset directory, inspected.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The directory.
    pub dir: PathBuf,
    /// Its identity.
    pub manifest: Manifest,
    /// Every chunk of `0..=N`, in order.
    pub chunks: Vec<Chunk>,
    /// Envelopes: None when the study has no simulation, else whether a consistent
    /// envelopes file is present (or why not).
    pub envelopes: Option<Result<(), DerivedProblem>>,
    /// Whether the study has flight conditions, and then whether the margins
    /// envelopes file is present (or why not).
    pub margins_envelopes: Option<Result<(), DerivedProblem>>,
    /// Files that are not on the dataset's map (never read), and temporary files.
    pub stray: Vec<PathBuf>,
    /// A subset dataset's levels as its end record says (None: not a subset dataset,
    /// or its run has not ended).
    pub subset_levels: Option<u64>,
}

/// The levels of a subset dataset's end record, when it is there and readable.
pub fn read_levels(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(layout::levels_file(dir)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("levels")?.as_u64()
}

/// A Parquet file's key-value metadata.
pub type Metadata = BTreeMap<String, String>;

/// The footer of a part file: rows and key-value metadata.
pub fn footer(path: &Path) -> Result<(u64, Metadata), PartProblem> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let f = std::fs::File::open(path).map_err(|e| PartProblem::Open(e.to_string()))?;
    let r = SerializedFileReader::new(f).map_err(|e| PartProblem::Unreadable(e.to_string()))?;
    let md = r.metadata().file_metadata();
    let kv = md
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    Ok((u64::try_from(md.num_rows()).unwrap_or(0), kv))
}

/// Checks a part's metadata against the identity and its sample range.
fn check_meta(kv: &BTreeMap<String, String>, m: &Manifest, range: &str) -> Result<(), PartProblem> {
    let want = [
        ("study_hash", m.study_hash.clone()),
        ("master_seed", m.seed.to_string()),
        ("samples_total", m.samples.to_string()),
        ("sample_range", range.to_string()),
    ];
    for (k, v) in want {
        match kv.get(k) {
            Some(x) if *x == v => {}
            Some(x) => {
                return Err(PartProblem::Mismatch {
                    key: k,
                    found: x.clone(),
                    expected: v,
                })
            }
            None => return Err(PartProblem::NoKey { key: k }),
        }
    }
    Ok(())
}

/// The state of chunk `first..=last` of dataset `dir` with identity `m`: its seal
/// (the completion record) read, every sealed part a regular file of the sealed size
/// whose footer agrees with the identity and the seal's rows. Content hashes are
/// checked by [`Dataset::verify`].
pub fn chunk_state(dir: &Path, m: &Manifest, first: u64, last: u64) -> ChunkState {
    let name = layout::part_name(first, last);
    let range = format!("{first}-{last}");
    let seal_path = layout::seal_file(dir, first, last);
    if std::fs::symlink_metadata(&seal_path).is_err() {
        // Never written, or its writer died before sealing it.
        return ChunkState::Missing;
    }
    let bad = |p: &Path, r: String| ChunkState::Bad(format!("{}: {r}", p.display()));
    let seal = match seal::read_seal(&seal_path) {
        Ok(s) => s,
        Err(e) => return bad(&seal_path, e),
    };
    if !seal.parts.contains_key("samples") {
        return bad(&seal_path, "seals no samples part".into());
    }
    let mut listed = BTreeMap::new();
    for (t, part) in &seal.parts {
        if !CHUNK_TABLES.contains(&t.as_str()) {
            return bad(&seal_path, format!("seals an unknown table '{t}'"));
        }
        let p = dir.join(t).join(&name);
        if let Err(e) = seal::check_part(&p, part, false) {
            return bad(&p, e);
        }
        let (rows, kv) = match footer(&p) {
            Ok(x) => x,
            Err(e) => return bad(&p, e.to_string()),
        };
        if let Err(e) = check_meta(&kv, m, &range) {
            return bad(&p, e.to_string());
        }
        if rows != part.rows {
            return bad(&p, format!("{rows} rows, its seal says {}", part.rows));
        }
        if t == "samples" {
            if rows != last - first + 1 {
                return bad(
                    &p,
                    format!("{rows} rows, the chunk has {}", last - first + 1),
                );
            }
            match kv.get(PARTS_KEY) {
                Some(v) => listed = parse_parts(v),
                None => return bad(&p, format!("metadata has no {PARTS_KEY}")),
            }
        }
    }
    let sealed: BTreeMap<String, u64> = seal
        .parts
        .iter()
        .map(|(t, p)| (t.clone(), p.rows))
        .collect();
    if listed != sealed {
        return bad(
            &seal_path,
            format!("seals {sealed:?}, the samples part lists {listed:?}"),
        );
    }
    ChunkState::Complete(sealed)
}

/// [`chunk_state`] with every part's content hash checked too (what a writer deciding
/// whether to recompute a chunk needs).
pub fn verified_chunk_state(dir: &Path, m: &Manifest, first: u64, last: u64) -> ChunkState {
    let state = chunk_state(dir, m, first, last);
    if !matches!(state, ChunkState::Complete(_)) {
        return state;
    }
    let sp = layout::seal_file(dir, first, last);
    let s = match seal::read_seal(&sp) {
        Ok(s) => s,
        Err(e) => return ChunkState::Bad(format!("{}: {e}", sp.display())),
    };
    for (t, part) in &s.parts {
        let p = dir.join(t).join(layout::part_name(first, last));
        if let Err(e) = seal::check_part(&p, part, true) {
            return ChunkState::Bad(format!("{}: {e}", p.display()));
        }
    }
    state
}

/// A samples part's `chunk_parts` entry as table → rows (malformed entries dropped, so
/// the comparison with the seal fails).
fn parse_parts(v: &str) -> BTreeMap<String, u64> {
    v.split(';')
        .filter_map(|item| {
            let (t, n) = item.split_once('=')?;
            Some((t.to_string(), n.parse().ok()?))
        })
        .collect()
}

/// The state of derived table `name` (sealed like a chunk), checked as in
/// [`chunk_state`].
fn derived_state(dir: &Path, m: &Manifest, name: &str) -> Result<(), DerivedProblem> {
    let p = layout::derived_file(dir, name);
    let seal_path = layout::derived_seal(dir, name);
    if std::fs::symlink_metadata(&seal_path).is_err() {
        return Err(DerivedProblem::NotWritten);
    }
    let bad = |path: &Path, problem| DerivedProblem::Bad {
        path: path.to_path_buf(),
        problem,
    };
    let s = seal::read_seal(&seal_path).map_err(|e| bad(&seal_path, PartProblem::Open(e)))?;
    let part = s.parts.get(name).ok_or_else(|| {
        bad(
            &seal_path,
            PartProblem::Open(format!("seals no {name} part")),
        )
    })?;
    seal::check_part(&p, part, false).map_err(|e| bad(&p, PartProblem::Open(e)))?;
    let (_, kv) = footer(&p).map_err(|e| bad(&p, e))?;
    check_meta(&kv, m, &format!("0-{}", m.samples)).map_err(|e| bad(&p, e))
}

/// Reads `dir/dataset.json`.
pub fn read_manifest(dir: &Path) -> Result<Manifest, IntegrityError> {
    let mp = dir.join(MANIFEST);
    let err = |reason: String| IntegrityError::Manifest {
        path: mp.display().to_string(),
        reason,
    };
    seal::regular_file(&mp).map_err(|e| err(format!("{e} (not a flexmc dataset?)")))?;
    let text =
        std::fs::read_to_string(&mp).map_err(|e| err(format!("{e} (not a flexmc dataset?)")))?;
    serde_json::from_str(&text).map_err(|e| err(format!("not a flexmc dataset manifest: {e}")))
}

impl Dataset {
    /// Inspects every chunk, the envelopes and the directory tree of dataset `dir`.
    pub fn inspect(dir: &Path) -> Result<Dataset, IntegrityError> {
        let manifest = read_manifest(dir)?;
        let subset_levels = manifest
            .subset
            .as_ref()
            .and_then(|s| read_levels(dir).filter(|l| (1..=s.max_levels + 1).contains(l)));
        let chunks: Vec<Chunk> = manifest
            .chunks(subset_levels)
            .into_iter()
            .map(|(first, last)| Chunk {
                first,
                last,
                state: chunk_state(dir, &manifest, first, last),
            })
            .collect();
        let derived = |name: &str| {
            manifest
                .tables
                .iter()
                .any(|t| t == name)
                .then(|| derived_state(dir, &manifest, name))
        };
        let envelopes = derived(layout::ENVELOPES);
        let margins_envelopes = derived(layout::MARGINS_ENVELOPES);
        let mut ds = Dataset {
            dir: dir.to_path_buf(),
            manifest,
            chunks,
            envelopes,
            margins_envelopes,
            stray: Vec::new(),
            subset_levels,
        };
        ds.stray = ds.strays();
        Ok(ds)
    }

    /// Every file under the directory that is not on the dataset's map.
    fn strays(&self) -> Vec<PathBuf> {
        let mut expected: std::collections::BTreeSet<PathBuf> = Default::default();
        for c in &self.chunks {
            let name = layout::part_name(c.first, c.last);
            if let ChunkState::Complete(parts) = &c.state {
                for t in parts.keys() {
                    expected.insert(self.dir.join(t).join(&name));
                }
            }
        }
        for d in DERIVED {
            expected.insert(layout::derived_file(&self.dir, d));
        }
        let mut out = Vec::new();
        let Ok(top) = std::fs::read_dir(&self.dir) else {
            return out;
        };
        for e in top.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if name == MANIFEST || name == LOCKS || layout::SIDE_OUTPUTS.contains(&name.as_str()) {
                continue;
            }
            if name == layout::SEALS && p.is_dir() {
                out.extend(self.stray_seals(&p));
                continue;
            }
            let is_table =
                CHUNK_TABLES.contains(&name.as_str()) || DERIVED.contains(&name.as_str());
            if !(is_table && p.is_dir()) {
                out.push(p);
                continue;
            }
            if let Ok(rd) = std::fs::read_dir(&p) {
                for f in rd.flatten() {
                    let fp = f.path();
                    // Parts of incomplete chunks are not stray: a live writer may be
                    // writing them, and the next writer of the chunk replaces them.
                    let pending = fp
                        .file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| self.is_pending_part(n));
                    if !expected.contains(&fp) && !pending {
                        out.push(fp);
                    }
                }
            }
        }
        out.sort();
        out
    }

    /// Files in `seals/` that are no chunk's or derived table's seal (or its
    /// temporary).
    fn stray_seals(&self, seals: &Path) -> Vec<PathBuf> {
        let mut known: std::collections::BTreeSet<PathBuf> = self
            .chunks
            .iter()
            .map(|c| layout::seal_file(&self.dir, c.first, c.last))
            .collect();
        known.extend(DERIVED.iter().map(|d| layout::derived_seal(&self.dir, d)));
        if self.manifest.subset.is_some() {
            known.insert(layout::levels_file(&self.dir));
        }
        let Ok(rd) = std::fs::read_dir(seals) else {
            return Vec::new();
        };
        rd.flatten()
            .map(|f| f.path())
            .filter(|fp| {
                let base = fp
                    .to_str()
                    .map(|s| PathBuf::from(s.strip_suffix(TMP_SUFFIX).unwrap_or(s)));
                !base.is_some_and(|b| known.contains(&b))
            })
            .collect()
    }

    fn is_pending_part(&self, file: &str) -> bool {
        let base = file.strip_suffix(TMP_SUFFIX).unwrap_or(file);
        self.chunks.iter().any(|c| {
            !matches!(c.state, ChunkState::Complete(_))
                && base == layout::part_name(c.first, c.last)
        })
    }

    /// Samples (nominal included) of the dataset and of its complete chunks.
    pub fn sample_counts(&self) -> (u64, u64) {
        let complete = self
            .chunks
            .iter()
            .filter(|c| matches!(c.state, ChunkState::Complete(_)))
            .map(|c| c.last - c.first + 1)
            .sum();
        let total = match (&self.manifest.subset, self.subset_levels) {
            (Some(s), Some(l)) => l * s.per_level + 1,
            _ => self.manifest.samples + 1,
        };
        (complete, total)
    }

    /// Whether every chunk (and the envelopes, when the study has them) is complete.
    pub fn is_complete(&self) -> bool {
        self.chunks
            .iter()
            .all(|c| matches!(c.state, ChunkState::Complete(_)))
            && self.envelopes.as_ref().is_none_or(|e| e.is_ok())
            && self.margins_envelopes.as_ref().is_none_or(|e| e.is_ok())
            && (self.manifest.subset.is_none() || self.subset_levels.is_some())
    }

    /// Chunks that are not complete, with the reason.
    pub fn problems(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .chunks
            .iter()
            .filter_map(|c| match &c.state {
                ChunkState::Complete(_) => None,
                ChunkState::Missing => Some(format!("chunk {}-{} missing", c.first, c.last)),
                ChunkState::Bad(r) => Some(format!("chunk {}-{} bad: {r}", c.first, c.last)),
            })
            .collect();
        if let Some(Err(e)) = &self.envelopes {
            out.push(format!("envelopes: {e}"));
        }
        if let Some(Err(e)) = &self.margins_envelopes {
            out.push(format!("margins_envelopes: {e}"));
        }
        if self.manifest.subset.is_some() && self.subset_levels.is_none() {
            // The levels not yet run are listed above as missing; which of them the
            // run will need is known only when it reaches its last level.
            out.insert(
                0,
                "the subset simulation has not reached its last level (no seals/levels.json)"
                    .into(),
            );
        }
        out
    }

    /// Opens a dataset for reading: every sealed part's content hash checked; refuses
    /// a corrupt one always, an incomplete one unless `allow_incomplete`.
    pub fn open(dir: &Path, allow_incomplete: bool) -> Result<Dataset, IntegrityError> {
        let mut ds = Dataset::inspect(dir)?;
        ds.verify(None);
        let corrupt = ds.corruption();
        if !corrupt.is_empty() {
            let mut detail = corrupt
                .iter()
                .take(4)
                .cloned()
                .collect::<Vec<_>>()
                .join("; ");
            if corrupt.len() > 4 {
                detail.push_str(&format!("; and {} more", corrupt.len() - 4));
            }
            return Err(IntegrityError::Corrupt {
                dir: dir.display().to_string(),
                detail,
            });
        }
        if !ds.is_complete() && !allow_incomplete {
            let p = ds.problems();
            let mut detail = p.iter().take(4).cloned().collect::<Vec<_>>().join("; ");
            if p.len() > 4 {
                detail.push_str(&format!("; and {} more", p.len() - 4));
            }
            let (complete, total) = ds.sample_counts();
            return Err(IntegrityError::Incomplete {
                dir: dir.display().to_string(),
                detail,
                complete,
                total,
            });
        }
        Ok(ds)
    }

    /// Reads every byte of the sealed parts of `tables` (all when `None`) in complete
    /// chunks and derived tables and compares each hash with its seal: a part that
    /// differs makes its chunk bad (corrupt). Returns the bytes hashed.
    pub fn verify(&mut self, tables: Option<&[&str]>) -> u64 {
        let wanted = |t: &str| tables.is_none_or(|ts| ts.contains(&t));
        let mut bytes = 0;
        for c in &mut self.chunks {
            if !matches!(c.state, ChunkState::Complete(_)) {
                continue;
            }
            let sp = layout::seal_file(&self.dir, c.first, c.last);
            let Ok(s) = seal::read_seal(&sp) else {
                c.state =
                    ChunkState::Bad(format!("{}: seal changed while it was read", sp.display()));
                continue;
            };
            for (t, part) in s.parts.iter().filter(|(t, _)| wanted(t)) {
                let p = self.dir.join(t).join(layout::part_name(c.first, c.last));
                if let Err(e) = seal::check_part(&p, part, true) {
                    c.state = ChunkState::Bad(format!("{}: {e}", p.display()));
                    break;
                }
                bytes += part.bytes;
            }
        }
        for (name, state) in [
            (layout::ENVELOPES, &mut self.envelopes),
            (layout::MARGINS_ENVELOPES, &mut self.margins_envelopes),
        ] {
            if !matches!(state, Some(Ok(()))) || !wanted(name) {
                continue;
            }
            let p = layout::derived_file(&self.dir, name);
            let part = seal::read_seal(&layout::derived_seal(&self.dir, name))
                .map_err(PartProblem::Open)
                .and_then(|s| {
                    s.parts
                        .get(name)
                        .cloned()
                        .ok_or(PartProblem::Open("no part".into()))
                });
            let checked = part.and_then(|part| {
                bytes += part.bytes;
                seal::check_part(&p, &part, true).map_err(PartProblem::Open)
            });
            if let Err(problem) = checked {
                *state = Some(Err(DerivedProblem::Bad { path: p, problem }));
            }
        }
        bytes
    }

    /// What is corrupt: bad chunks and derived tables present but wrong.
    pub fn corruption(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .chunks
            .iter()
            .filter_map(|c| match &c.state {
                ChunkState::Bad(why) => Some(format!("samples {}-{}: {why}", c.first, c.last)),
                _ => None,
            })
            .collect();
        for (name, state) in [
            ("envelopes", &self.envelopes),
            ("margins_envelopes", &self.margins_envelopes),
        ] {
            if let Some(Err(e @ DerivedProblem::Bad { .. })) = state {
                out.push(format!("{name}: {e}"));
            }
        }
        out
    }

    /// A line for every output of a dataset read incomplete: "N of M samples".
    pub fn completeness_note(&self) -> Option<String> {
        if self.is_complete() {
            return None;
        }
        let (complete, total) = self.sample_counts();
        Some(format!(
            "INCOMPLETE dataset: {complete} of {total} samples (nominal included) in complete chunks; {} chunk(s) missing or bad",
            self.problems().len()
        ))
    }

    /// The part files of `table` of the complete chunks, in sample order (only files
    /// the chunk's `samples` part lists).
    pub fn part_files(&self, table: &str) -> Vec<PathBuf> {
        self.chunks
            .iter()
            .filter_map(|c| match &c.state {
                ChunkState::Complete(parts) if parts.contains_key(table) => Some(
                    self.dir
                        .join(table)
                        .join(layout::part_name(c.first, c.last)),
                ),
                _ => None,
            })
            .collect()
    }

    /// Samples per status (`ok`, `rejected`, `failed`) in the complete chunks.
    pub fn status_counts(&self) -> Result<BTreeMap<String, u64>, IntegrityError> {
        use arrow_array::cast::AsArray;
        let mut out = BTreeMap::new();
        for f in self.part_files("samples") {
            let bad = |message: String| IntegrityError::Read {
                path: f.display().to_string(),
                message,
            };
            for b in crate::schema::table::read_parquet(&f).map_err(|e| bad(e.message))? {
                let col = b
                    .column_by_name("status")
                    .ok_or_else(|| bad("no status column".into()))?;
                let col = col
                    .as_string_opt::<i32>()
                    .ok_or_else(|| bad("status is not a string column".into()))?;
                for v in col.iter().flatten() {
                    *out.entry(v.to_string()).or_insert(0) += 1;
                }
            }
        }
        Ok(out)
    }

    /// Every record batch of `table` from the complete chunks, in sample order.
    pub fn read_table(&self, table: &str) -> Result<Vec<RecordBatch>, IntegrityError> {
        let mut out = Vec::new();
        for f in self.part_files(table) {
            out.extend(crate::schema::table::read_parquet(&f).map_err(|e| {
                IntegrityError::Read {
                    path: e.path,
                    message: e.message,
                }
            })?);
        }
        Ok(out)
    }
}

/// A live writer of a dataset, from the chunk locks it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Writer {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u64,
    /// When it claimed its current chunk (Unix seconds).
    pub since_unix_s: u64,
    /// The chunks it holds, (first, last).
    pub chunks: Vec<(u64, u64)>,
}

/// Whether any process holds the dataset's writers lock (a run is live), and the
/// writers holding chunk locks now, read without disturbing them (a lock that is
/// free is released at once).
pub fn live_writers(dir: &Path) -> (bool, Vec<Writer>) {
    let held = |p: &Path| -> Option<std::fs::File> {
        let f = std::fs::OpenOptions::new().read(true).open(p).ok()?;
        match f.try_lock_shared() {
            Ok(()) => None,
            Err(std::fs::TryLockError::WouldBlock) => Some(f),
            Err(_) => None,
        }
    };
    let mut live = false;
    if let Ok(f) = std::fs::OpenOptions::new()
        .read(true)
        .open(layout::writers_lock(dir))
    {
        live = matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock));
    }
    let mut writers: Vec<Writer> = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir.join(LOCKS)) else {
        return (live, writers);
    };
    let mut files: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
    files.sort();
    for p in files {
        let Some(stem) = p
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("chunk-"))
            .and_then(|n| n.strip_suffix(".lock"))
        else {
            continue;
        };
        let Some((first, last)) = stem
            .split_once('-')
            .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
        else {
            continue;
        };
        if held(&p).is_none() {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap_or_default();
        let field = |k: &str| {
            text.split_whitespace()
                .find_map(|w| w.strip_prefix(k).map(str::to_string))
                .unwrap_or_default()
        };
        let (host, pid) = (field("host="), field("pid=").parse().unwrap_or(0));
        let since = field("since_unix_s=").parse().unwrap_or(0);
        match writers.iter_mut().find(|w| w.host == host && w.pid == pid) {
            Some(w) => {
                w.chunks.push((first, last));
                w.since_unix_s = w.since_unix_s.min(since);
            }
            None => writers.push(Writer {
                host,
                pid,
                since_unix_s: since,
                chunks: vec![(first, last)],
            }),
        }
    }
    (live, writers)
}
