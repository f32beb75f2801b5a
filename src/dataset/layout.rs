//! Where everything of a dataset directory lives: `dataset.json`, one directory per
//! table with one part file per chunk of consecutive samples, the envelopes file,
//! `seals/` (each chunk's and derived table's content hashes, the completion record),
//! and `locks/` (the advisory locks of live writers). Writers, readers and `status` all
//! name files through here, so a file that is not on this map is a stray.

use std::path::{Path, PathBuf};

/// The per-chunk tables, in the order a chunk's parts are written (`samples` last: its
/// part lists its siblings' row counts; the chunk's seal, written after all of them,
/// marks it complete).
pub const CHUNK_TABLES: [&str; 4] = ["margins", "modes", "time_histories", "samples"];

/// The dataset-wide envelopes table's directory.
pub const ENVELOPES: &str = "envelopes";

/// The identity file.
pub const MANIFEST: &str = "dataset.json";

/// The lock directory.
pub const LOCKS: &str = "locks";

/// The seal directory.
pub const SEALS: &str = "seals";

/// The seal of chunk `first..=last`: every part's rows, size and content hash.
pub fn seal_file(dir: &Path, first: u64, last: u64) -> PathBuf {
    dir.join(SEALS)
        .join(format!("part-{first:09}-{last:09}.seal"))
}

/// A subset-simulation dataset's end record: the levels its run ended with (written
/// when the last level is complete; until then the dataset is incomplete).
pub fn levels_file(dir: &Path) -> PathBuf {
    dir.join(SEALS).join("levels.json")
}

/// The seal of a derived table (`name` one of [`DERIVED`]).
pub fn derived_seal(dir: &Path, name: &str) -> PathBuf {
    dir.join(SEALS).join(format!("{name}.seal"))
}

/// flexmc outputs that live in a dataset directory but are not part of the dataset
/// (`flexmc rerun`'s default directory, `flexmc report`'s page).
pub const SIDE_OUTPUTS: [&str; 2] = ["rerun", "report.html"];

/// Suffix of a file being written (renamed into place when complete).
pub const TMP_SUFFIX: &str = ".tmp-flexmc";

/// Metadata key of a `samples` part listing every part of its chunk and its row count,
/// e.g. `margins=12;modes=48;samples=6`.
pub const PARTS_KEY: &str = "chunk_parts";

/// The part file name of samples `first..=last`.
pub fn part_name(first: u64, last: u64) -> String {
    format!("part-{first:09}-{last:09}.parquet")
}

/// `(first, last)` of every chunk of samples `0..=n` in chunks of `chunk`.
pub fn chunks(n: u64, chunk: u64) -> impl Iterator<Item = (u64, u64)> {
    let count = n.saturating_add(1).div_ceil(chunk.max(1));
    (0..count).map(move |c| (c * chunk, ((c + 1) * chunk - 1).min(n)))
}

/// The margins envelopes table's directory (datasets with flight conditions).
pub const MARGINS_ENVELOPES: &str = "margins_envelopes";

/// Tables computed from the complete chunks by the run that completes the dataset.
pub const DERIVED: [&str; 2] = [ENVELOPES, MARGINS_ENVELOPES];

/// The dataset's envelopes file.
pub fn envelopes_file(dir: &Path) -> PathBuf {
    derived_file(dir, ENVELOPES)
}

/// A derived table's file (`name` one of [`DERIVED`]).
pub fn derived_file(dir: &Path, name: &str) -> PathBuf {
    dir.join(name).join(format!("{name}.parquet"))
}

/// The lock file a writer holds while it computes and writes chunk `first..=last`.
pub fn chunk_lock(dir: &Path, first: u64, last: u64) -> PathBuf {
    dir.join(LOCKS)
        .join(format!("chunk-{first:09}-{last:09}.lock"))
}

/// Held exclusively while a process creates, checks or deletes the dataset identity.
pub fn identity_lock(dir: &Path) -> PathBuf {
    dir.join(LOCKS).join("identity.lock")
}

/// Held shared by every live writer for its whole run; replacing the dataset needs it exclusively.
pub fn writers_lock(dir: &Path) -> PathBuf {
    dir.join(LOCKS).join("writers.lock")
}

/// Held while the envelopes are computed and written.
pub fn envelopes_lock(dir: &Path) -> PathBuf {
    dir.join(LOCKS).join("envelopes.lock")
}

/// The temporary name a file is written under before its rename.
pub fn tmp_of(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(TMP_SUFFIX);
    PathBuf::from(s)
}

/// Makes a completed write durable: the file's data, then (after the rename) the
/// directory entry.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}
