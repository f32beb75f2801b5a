//! The dataset's identity file and locks: `dataset.json` written durably, created or
//! joined under the identity lock, lock files that name their holder.

use super::{
    io, layout, File, Manifest, Path, RunError, RunOptions, CHUNK_TABLES, LOCKS, MANIFEST,
};

/// Opens (creating) a lock file.
pub(super) fn lock_file(path: &Path) -> Result<File, RunError> {
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(path)
        .map_err(io(path))
}

/// Records who holds a lock (for `flexmc status`): host, pid, start time.
pub(super) fn note_holder(f: &mut File) {
    use std::io::{Seek, Write};
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "?".into());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let _ = f.set_len(0);
    let _ = f.seek(std::io::SeekFrom::Start(0));
    let _ = write!(
        f,
        "host={host} pid={} since_unix_s={now}",
        std::process::id()
    );
}

/// Writes `dataset.json` durably: temporary file, fsync, rename, fsync of the directory.
pub(super) fn write_manifest(out: &Path, m: &Manifest) -> Result<(), RunError> {
    let mpath = out.join(MANIFEST);
    let tmp = layout::tmp_of(&mpath);
    {
        use std::io::Write;
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(
            serde_json::to_string_pretty(m)
                .expect("manifest serializes")
                .as_bytes(),
        )
        .map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, &mpath).map_err(io(&mpath))?;
    layout::sync_dir(out).map_err(io(out))
}

/// Creates the dataset `out` with identity `m`, or joins it when it already holds the
/// same identity, under the identity lock, so runs started at the same instant agree
/// on one dataset. Refuses another identity (naming what differs) or an unrelated
/// non-empty directory unless `force`; `force` is refused while another process
/// writes. Returns the writers lock, held shared for the whole run.
pub(super) fn join_or_create(
    out: &Path,
    m: &Manifest,
    opts: &RunOptions,
) -> Result<File, RunError> {
    let mpath = out.join(MANIFEST);
    // A creator writes dataset.json before any table directory, so a listing that
    // shows other entries while dataset.json is still absent afterwards is not ours.
    let foreign = |dir: &Path| -> Result<bool, RunError> {
        if !dir.exists() || dir.join(MANIFEST).exists() {
            return Ok(false);
        }
        let others = std::fs::read_dir(dir).map_err(io(dir))?.flatten().any(|e| {
            let n = e.file_name();
            n != LOCKS && n != layout::tmp_of(Path::new(MANIFEST)).as_os_str()
        });
        Ok(others && !dir.join(MANIFEST).exists())
    };
    // Checked before anything is created in a directory that is not ours.
    if !opts.force && foreign(out)? {
        return Err(RunError::NotADataset {
            dir: out.display().to_string(),
        });
    }
    let locks = out.join(LOCKS);
    std::fs::create_dir_all(&locks).map_err(io(&locks))?;
    let ipath = layout::identity_lock(out);
    let identity = lock_file(&ipath)?;
    identity.lock().map_err(io(&ipath))?;
    let wpath = layout::writers_lock(out);
    let writers = lock_file(&wpath)?;
    let existing = if mpath.exists() {
        Some(crate::dataset::integrity::read_manifest(out))
    } else {
        None
    };
    let create = match existing {
        Some(Ok(old)) => {
            let diffs = old.identity_differences(m);
            if diffs.is_empty() && !opts.force {
                false
            } else if !opts.force {
                let whose = if old.study_hash == m.study_hash {
                    "this study".to_string()
                } else {
                    format!("another study ('{}')", old.study_name)
                };
                return Err(RunError::OtherDataset {
                    dir: out.display().to_string(),
                    whose,
                    differences: diffs,
                });
            } else {
                true
            }
        }
        Some(Err(e)) if !opts.force => return Err(e.into()),
        Some(Err(_)) => true,
        None => {
            if opts.resume {
                return Err(RunError::NothingToResume {
                    dir: out.display().to_string(),
                });
            }
            true
        }
    };
    if create {
        if opts.force {
            match writers.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    return Err(RunError::WriterActive {
                        dir: out.display().to_string(),
                    })
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(&wpath)(e)),
            }
            // The marker goes first: a crash part-way leaves no dataset, not a mixed one.
            if mpath.exists() {
                std::fs::remove_file(&mpath).map_err(io(&mpath))?;
            }
            for t in CHUNK_TABLES
                .iter()
                .chain(&layout::DERIVED)
                .chain(&[layout::SEALS])
            {
                let d = out.join(t);
                if d.exists() {
                    std::fs::remove_dir_all(&d).map_err(io(&d))?;
                }
            }
            writers.unlock().map_err(io(&wpath))?;
        }
        write_manifest(out, m)?;
        for t in m.tables.iter().map(String::as_str).chain([layout::SEALS]) {
            let d = out.join(t);
            std::fs::create_dir_all(&d).map_err(io(&d))?;
        }
    }
    writers.lock_shared().map_err(io(&wpath))?;
    drop(identity);
    Ok(writers)
}
