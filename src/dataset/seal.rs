//! Seals: the content hash of every part file, written after the parts they cover.
//!
//! A chunk is complete when its seal (`seals/part-<first>-<last>.seal`) exists: it
//! names every part of the chunk with its rows, its size in bytes and the BLAKE3 hash of
//! its whole file, and it is written last (atomically, after the parts are durable), so
//! it is the chunk's completion record. A derived table (the envelopes) has its own
//! seal. Readers check sizes when they inspect a dataset and hashes before they use it;
//! any byte changed after the seal was written shows as a hash that differs.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// One part file as sealed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartSeal {
    /// Rows of the table in the file.
    pub rows: u64,
    /// Size of the file, bytes.
    pub bytes: u64,
    /// BLAKE3 of the whole file, hex.
    pub blake3: String,
}

/// The parts of one chunk (or one derived table), by table name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Seal {
    /// Table name → its part.
    pub parts: BTreeMap<String, PartSeal>,
}

/// A file that is not a plain file of the dataset: refused before it is opened (a
/// FIFO would block, a device or a link could point anywhere).
pub fn regular_file(path: &Path) -> Result<u64, String> {
    let md = std::fs::symlink_metadata(path).map_err(|e| e.to_string())?;
    if md.file_type().is_symlink() {
        return Err("a symbolic link, not a part file (readers open only regular files)".into());
    }
    if !md.file_type().is_file() {
        return Err(
            "not a regular file (a FIFO, device or directory; readers open only regular files)"
                .into(),
        );
    }
    Ok(md.len())
}

/// Size and BLAKE3 hash of a regular file, reading it once.
pub fn hash_file(path: &Path) -> Result<(u64, String), String> {
    regular_file(path)?;
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut h = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).map_err(|e| e.to_string())?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((n, h.finalize().to_hex().to_string()))
}

/// A writer that hashes what passes through it (the part file as it is written).
pub struct HashingWriter<W> {
    inner: W,
    hasher: blake3::Hasher,
    bytes: u64,
}

impl<W> HashingWriter<W> {
    /// Wraps `inner`.
    pub fn new(inner: W) -> Self {
        HashingWriter {
            inner,
            hasher: blake3::Hasher::new(),
            bytes: 0,
        }
    }

    /// The wrapped writer, the bytes written and their hash.
    pub fn finish(self) -> (W, u64, String) {
        (
            self.inner,
            self.bytes,
            self.hasher.finalize().to_hex().to_string(),
        )
    }
}

impl<W: std::io::Write> std::io::Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The first line of a seal file; the BLAKE3 of the rest of the file follows it, so
/// any byte changed anywhere in the seal shows.
const SEAL_HEADER: &str = "flexmc-seal blake3=";

/// Reads a seal, refusing anything but a regular file whose header hash matches the
/// JSON after it.
pub fn read_seal(path: &Path) -> Result<Seal, String> {
    regular_file(path)?;
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let (head, body) = text
        .split_once('\n')
        .ok_or_else(|| "not a seal (no header line)".to_string())?;
    let want = head
        .strip_prefix(SEAL_HEADER)
        .ok_or_else(|| format!("not a seal (the first line is not '{SEAL_HEADER}…')"))?;
    let got = blake3::hash(body.as_bytes()).to_hex();
    if got.as_str() != want {
        return Err(
            "the seal's own hash differs from its header (changed after it was written: corrupt)"
                .into(),
        );
    }
    serde_json::from_str(body).map_err(|e| format!("not a seal: {e}"))
}

/// The seal as written: a header line with the hash of the rest, then JSON with one
/// line per part (so a line-oriented diff shows which part changed).
pub fn seal_text(s: &Seal) -> String {
    let mut body = String::from("{\"parts\": {\n");
    let n = s.parts.len();
    for (i, (t, p)) in s.parts.iter().enumerate() {
        body.push_str(&format!(
            "  {}: {}{}\n",
            serde_json::to_string(t).expect("a string serializes"),
            serde_json::to_string(p).expect("a part seal serializes"),
            if i + 1 < n { "," } else { "" }
        ));
    }
    body.push_str("}}\n");
    format!(
        "{SEAL_HEADER}{}\n{body}",
        blake3::hash(body.as_bytes()).to_hex()
    )
}

/// Writes a seal atomically and durably: a temporary name, synced, renamed into place,
/// the directory synced (the chunk is complete once this returns).
pub fn write(path: &Path, seal: &Seal) -> std::io::Result<()> {
    use std::io::Write;
    let tmp = crate::dataset::layout::tmp_of(path);
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(seal_text(seal).as_bytes())?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)?;
    if let Some(d) = path.parent() {
        crate::dataset::layout::sync_dir(d)?;
    }
    Ok(())
}

/// Checks one sealed part: a regular file of the sealed size and, with `hash`, content.
pub fn check_part(path: &Path, p: &PartSeal, hash: bool) -> Result<(), String> {
    let size = regular_file(path)?;
    if size != p.bytes {
        return Err(format!(
            "{size} bytes, its seal says {} (changed after it was written: corrupt)",
            p.bytes
        ));
    }
    if hash {
        let (_, h) = hash_file(path)?;
        if h != p.blake3 {
            return Err(format!(
                "content hash {}… differs from its seal's {}… (changed after it was written: corrupt)",
                &h[..12],
                &p.blake3[..12.min(p.blake3.len())]
            ));
        }
    }
    Ok(())
}
