//! What a dataset directory really holds, checked against its identity: every chunk's
//! parts (footer readable, row count and metadata as `dataset.json` and the chunk's
//! `samples` part say), the envelopes, and every file that should not be there.
//! Readers go through [`Dataset`], so an incomplete or mixed dataset is refused (or,
//! when allowed, read with its N of M stated) and a stray file is never read.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;

use super::layout::{self, CHUNK_TABLES, DERIVED, LOCKS, MANIFEST, PARTS_KEY, TMP_SUFFIX};
use super::manifest::Manifest;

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
    /// No `samples` part: never written, or its writer died before finishing.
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

/// The state of chunk `first..=last` of dataset `dir` with identity `m`.
pub fn chunk_state(dir: &Path, m: &Manifest, first: u64, last: u64) -> ChunkState {
    let name = layout::part_name(first, last);
    let range = format!("{first}-{last}");
    let sp = dir.join("samples").join(&name);
    if !sp.exists() {
        return ChunkState::Missing;
    }
    let bad = |p: &Path, r: String| ChunkState::Bad(format!("{}: {r}", p.display()));
    let (rows, kv) = match footer(&sp) {
        Ok(x) => x,
        Err(e) => return bad(&sp, e.to_string()),
    };
    if let Err(e) = check_meta(&kv, m, &range) {
        return bad(&sp, e.to_string());
    }
    if rows != last - first + 1 {
        return bad(
            &sp,
            format!("{rows} rows, the chunk has {}", last - first + 1),
        );
    }
    let Some(parts) = kv.get(PARTS_KEY) else {
        return bad(&sp, format!("metadata has no {PARTS_KEY}"));
    };
    let mut out = BTreeMap::new();
    for item in parts.split(';').filter(|s| !s.is_empty()) {
        let Some((t, n)) = item.split_once('=') else {
            return bad(&sp, format!("bad {PARTS_KEY} entry '{item}'"));
        };
        let Ok(n) = n.parse::<u64>() else {
            return bad(&sp, format!("bad {PARTS_KEY} entry '{item}'"));
        };
        if !CHUNK_TABLES.contains(&t) {
            return bad(&sp, format!("{PARTS_KEY} names an unknown table '{t}'"));
        }
        if t != "samples" {
            let p = dir.join(t).join(&name);
            match footer(&p) {
                Err(e) => return bad(&p, e.to_string()),
                Ok((r, kv)) => {
                    if let Err(e) = check_meta(&kv, m, &range) {
                        return bad(&p, e.to_string());
                    }
                    if r != n {
                        return bad(&p, format!("{r} rows, the chunk's samples part says {n}"));
                    }
                }
            }
        }
        out.insert(t.to_string(), n);
    }
    ChunkState::Complete(out)
}

/// Reads `dir/dataset.json`.
pub fn read_manifest(dir: &Path) -> Result<Manifest, IntegrityError> {
    let mp = dir.join(MANIFEST);
    let err = |reason: String| IntegrityError::Manifest {
        path: mp.display().to_string(),
        reason,
    };
    let text =
        std::fs::read_to_string(&mp).map_err(|e| err(format!("{e} (not a flexmc dataset?)")))?;
    serde_json::from_str(&text).map_err(|e| err(format!("not a flexmc dataset manifest: {e}")))
}

impl Dataset {
    /// Inspects every chunk, the envelopes and the directory tree of dataset `dir`.
    pub fn inspect(dir: &Path) -> Result<Dataset, IntegrityError> {
        let manifest = read_manifest(dir)?;
        let chunks: Vec<Chunk> = layout::chunks(manifest.samples, manifest.chunk_samples)
            .map(|(first, last)| Chunk {
                first,
                last,
                state: chunk_state(dir, &manifest, first, last),
            })
            .collect();
        let derived = |name: &str| {
            manifest.tables.iter().any(|t| t == name).then(|| {
                let p = layout::derived_file(dir, name);
                if !p.exists() {
                    return Err(DerivedProblem::NotWritten);
                }
                let bad = |problem| DerivedProblem::Bad {
                    path: p.clone(),
                    problem,
                };
                let (_, kv) = footer(&p).map_err(bad)?;
                check_meta(&kv, &manifest, &format!("0-{}", manifest.samples)).map_err(bad)
            })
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
        (complete, self.manifest.samples + 1)
    }

    /// Whether every chunk (and the envelopes, when the study has them) is complete.
    pub fn is_complete(&self) -> bool {
        self.chunks
            .iter()
            .all(|c| matches!(c.state, ChunkState::Complete(_)))
            && self.envelopes.as_ref().is_none_or(|e| e.is_ok())
            && self.margins_envelopes.as_ref().is_none_or(|e| e.is_ok())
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
        out
    }

    /// Opens a dataset for reading: refuses an incomplete one unless `allow_incomplete`.
    pub fn open(dir: &Path, allow_incomplete: bool) -> Result<Dataset, IntegrityError> {
        let ds = Dataset::inspect(dir)?;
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
