//! `flexmc status`: what an overnight run's dataset holds, for the operator at a
//! terminal: identity, chunks per table, sample statuses, live writers, rate and ETA.
//! Exit 0 complete, 1 incomplete, 2 corrupt (a part or seal that changed after it was
//! written; stray files are reported, not corrupt).

use std::path::PathBuf;

use anyhow::Result;

use flexmc::dataset::integrity::{live_writers, ChunkState, Dataset};

/// The arguments of `flexmc status`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    pub dataset: PathBuf,
    /// Read every byte of every part and compare its content hash with its seal (by
    /// default: sizes of all parts, hashes of the samples parts status reads).
    #[arg(long)]
    pub verify: bool,
}

pub fn run(args: Args) -> Result<u8> {
    let mut ds = Dataset::inspect(&args.dataset)?;
    let t0 = std::time::Instant::now();
    let hashed = ds.verify(if args.verify {
        None
    } else {
        Some(&["samples"])
    });
    if args.verify {
        let s = t0.elapsed().as_secs_f64();
        out!(
            "verified: {:.1} MB of parts hashed in {s:.2} s ({:.0} MB/s)",
            hashed as f64 / 1e6,
            hashed as f64 / 1e6 / s.max(1e-9)
        );
    }
    let m = &ds.manifest;
    let size = size_line(&ds);
    out!(
        "dataset {}: study '{}' (hash {}), {size}, flexmc {}",
        ds.dir.display(),
        m.study_name,
        m.study_hash,
        m.flexmc_version
    );
    out!("study file: {}", m.study_path);
    let total = ds.chunks.len();
    let complete = ds
        .chunks
        .iter()
        .filter(|c| matches!(c.state, ChunkState::Complete(_)))
        .count();
    let bad: Vec<_> = ds
        .chunks
        .iter()
        .filter(|c| matches!(c.state, ChunkState::Bad(_)))
        .collect();
    out!(
        "chunks: {complete} complete, {} missing, {} bad, of {total}",
        total - complete - bad.len(),
        bad.len()
    );
    for t in m
        .tables
        .iter()
        .filter(|t| !flexmc::dataset::layout::DERIVED.contains(&t.as_str()))
    {
        let parts = ds.part_files(t).len();
        out!("  {t:<15} {parts} part files in complete chunks");
    }
    for (name, state) in [
        ("envelopes", &ds.envelopes),
        ("margins_envelopes", &ds.margins_envelopes),
    ] {
        match state {
            Some(Ok(())) => out!("  {name:<15} present"),
            Some(Err(e)) => out!("  {name:<15} {e}"),
            None => {}
        }
    }
    let counts = ds.status_counts()?;
    let get = |k: &str| counts.get(k).copied().unwrap_or(0);
    let (done, all) = ds.sample_counts();
    out!(
        "samples: {done} of {all} done: {} ok, {} rejected, {} failed",
        get("ok"),
        get("rejected"),
        get("failed")
    );
    let (live, writers) = live_writers(&ds.dir);
    if writers.is_empty() {
        out!(
            "writers: {}",
            if live {
                "a run holds the dataset (between chunks)"
            } else {
                "none running"
            }
        );
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    for w in &writers {
        let chunks: Vec<String> = w.chunks.iter().map(|(a, b)| format!("{a}-{b}")).collect();
        out!(
            "writer: host {} pid {} on chunk(s) {} ({} s)",
            w.host,
            w.pid,
            chunks.join(", "),
            now.saturating_sub(w.since_unix_s)
        );
    }
    // Rate from the samples parts completed in the last ten minutes.
    if live {
        let window_s = 600.0;
        let mut recent = 0u64;
        let mut oldest = 0.0f64;
        for c in ds
            .chunks
            .iter()
            .filter(|c| matches!(c.state, ChunkState::Complete(_)))
        {
            let p = ds
                .dir
                .join("samples")
                .join(flexmc::dataset::layout::part_name(c.first, c.last));
            let age = std::fs::metadata(&p)
                .and_then(|md| md.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .map_or(f64::INFINITY, |d| d.as_secs_f64());
            if age <= window_s {
                recent += c.last - c.first + 1;
                oldest = oldest.max(age);
            }
        }
        if recent > 0 && oldest > 0.0 {
            let rate = recent as f64 / oldest;
            out!(
                "rate: {rate:.1} samples/s over the last {oldest:.0} s; ETA {:.0} s",
                (all - done) as f64 / rate
            );
        }
    }
    for p in ds.problems().iter().take(10) {
        out!("problem: {p}");
    }
    for p in ds.stray.iter().take(10) {
        out!(
            "stray: {} (not part of the dataset; never read)",
            p.display()
        );
    }
    let corrupt = !ds.corruption().is_empty();
    let code = if corrupt {
        2
    } else if ds.is_complete() {
        0
    } else {
        1
    };
    out!(
        "status: {}",
        ["complete", "incomplete", "corrupt"][code as usize]
    );
    Ok(code)
}

/// The dataset's size as the first line gives it: samples, seed and chunks, or a subset
/// dataset's levels.
fn size_line(ds: &Dataset) -> String {
    let m = &ds.manifest;
    match (&m.subset, ds.subset_levels) {
        (Some(l), levels) => format!(
            "subset simulation of '{}': {} points per level, {} (at most {}), seed {}, chunks of {}",
            l.requirement,
            l.per_level,
            levels.map_or("run not ended".to_string(), |k| format!("{k} levels")),
            l.max_levels + 1,
            m.seed,
            l.chunk(m.chunk_samples)
        ),
        (None, _) => format!(
            "{} samples + nominal, seed {}, chunks of {}",
            m.samples, m.seed, m.chunk_samples
        ),
    }
}
