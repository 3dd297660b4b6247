//! `interaug augment merge`: the folders of N shards into one.
//!
//! Every folder must hold a complete shard of the same run (spec, blob,
//! backend, formats, joint names); shards `0 … N−1` each exactly once, and
//! together every motion of the spec exactly once. Each file is checked
//! against the size and CRC-32 its manifest records, then copied; the merged
//! manifest is the one an unsharded run writes, byte for byte.

use std::path::{Path, PathBuf};

use super::lock::{Lock, LOCK};
use super::manifest::{crc_text, in_shard, Manifest, Record, FORMAT, MANIFEST};
use super::spec::Shard;
use crate::error::{Error, Result};
use crate::safe_write::{self, OutputSet};

/// What [`merge`] did.
#[derive(Clone, Debug)]
pub struct MergeSummary {
    /// Shards merged.
    pub shards: usize,
    /// Motions in the merged manifest.
    pub motions: usize,
    /// Files copied.
    pub files: usize,
    /// The merged manifest.
    pub manifest: PathBuf,
}

fn refuse(dir: &Path, reason: impl Into<String>) -> Error {
    Error::Augment {
        dir: dir.to_owned(),
        reason: reason.into(),
    }
}

/// Merges the shard folders `dirs` into `out` (new, or an empty folder),
/// all of it or, on an error, nothing.
pub fn merge(dirs: &[PathBuf], out: &Path, break_lock: bool) -> Result<MergeSummary> {
    let Some(first_dir) = dirs.first() else {
        return Err(Error::Spec {
            input: "augment merge".into(),
            reason: "no shard folders given".into(),
        });
    };
    let out_r = safe_write::resolve(out);
    for d in dirs {
        let r = safe_write::resolve(d);
        if r.starts_with(&out_r) || out_r.starts_with(&r) {
            return Err(refuse(
                out,
                format!(
                    "--out is {} or inside it; merge into a new folder",
                    d.display()
                ),
            ));
        }
    }
    let not_empty = || {
        refuse(
            out,
            "exists and is not an empty folder; merge into a new folder",
        )
    };
    if out.exists() && !out.is_dir() {
        return Err(not_empty());
    }
    // One writer at a time; the lock goes (and `out`, if it made it and
    // nothing was merged) when `_lock` is dropped.
    let _lock = Lock::acquire(out, "augment merge", break_lock)?;
    let empty = std::fs::read_dir(out)
        .map(|rd| rd.flatten().all(|e| e.file_name() == LOCK))
        .unwrap_or(false);
    if !empty {
        return Err(not_empty());
    }

    let mut shards: Vec<(PathBuf, Manifest)> = Vec::with_capacity(dirs.len());
    for d in dirs {
        let m = Manifest::read(d)?.ok_or_else(|| {
            refuse(
                d,
                format!("has no {MANIFEST}: not an augment output, or its run has not started"),
            )
        })?;
        if !m.complete {
            return Err(refuse(
                d,
                format!(
                    "shard {} is not complete ({} of {} motions); run its command again to finish it",
                    m.shard,
                    m.motions.len(),
                    m.motions_in_shard
                ),
            ));
        }
        shards.push((d.clone(), m));
    }
    let first = shards[0].1.clone();
    let count = first.shard.count;
    for (d, m) in &shards[1..] {
        if let Some(diff) = first.differs(&m.identity) {
            return Err(refuse(
                d,
                format!(
                    "is a shard of another run than {}: {diff}",
                    first_dir.display()
                ),
            ));
        }
        if m.shard.count != count {
            return Err(refuse(
                d,
                format!(
                    "is shard {} but {} is shard {}: shards of different N",
                    m.shard,
                    first_dir.display(),
                    first.shard
                ),
            ));
        }
    }
    let mut owner: Vec<Option<&Path>> = vec![None; count];
    for (d, m) in &shards {
        if let Some(Some(other)) = owner.get(m.shard.index) {
            return Err(refuse(
                d,
                format!(
                    "is shard {}, and so is {}: a shard given twice",
                    m.shard,
                    other.display()
                ),
            ));
        }
        if let Some(slot) = owner.get_mut(m.shard.index) {
            *slot = Some(d);
        }
    }
    let missing: Vec<String> = owner
        .iter()
        .enumerate()
        .filter(|(_, o)| o.is_none())
        .map(|(k, _)| format!("{k}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(refuse(
            out,
            format!(
                "shards missing: {} (K is 0-based; every shard 0 to {} is needed)",
                missing.join(", "),
                count - 1
            ),
        ));
    }

    let total = first.identity.motions_total;
    let mut all: Vec<Option<(&Path, &Record)>> = vec![None; total];
    for (d, m) in &shards {
        let want = in_shard(total, m.shard);
        if m.motions.len() != want || m.motions_in_shard != want {
            return Err(refuse(
                d,
                format!(
                    "shard {} lists {} motions; it has {want}",
                    m.shard,
                    m.motions.len()
                ),
            ));
        }
        for r in &m.motions {
            if r.index >= total || !m.shard.has(r.index) {
                return Err(refuse(
                    d,
                    format!(
                        "lists motion {} ({}), which is not in shard {}",
                        r.index, r.name, m.shard
                    ),
                ));
            }
            if let Some((other, _)) = all[r.index] {
                return Err(refuse(
                    d,
                    format!(
                        "lists motion {} ({}) that {} lists too",
                        r.index,
                        r.name,
                        other.display()
                    ),
                ));
            }
            all[r.index] = Some((d, r));
        }
    }
    if let Some(i) = all.iter().position(Option::is_none) {
        return Err(refuse(out, format!("no shard lists motion {i}")));
    }

    let mut set = OutputSet::new();
    set.create_dir(out)?;
    let mut records = Vec::with_capacity(total);
    let mut files = 0;
    for (d, r) in all.into_iter().flatten() {
        for f in &r.files {
            let src = d.join(&f.path);
            let bytes = std::fs::read(&src).map_err(|source| Error::Io {
                path: src.clone(),
                source,
            })?;
            let crc = crc_text(interaug_runtime::format::crc32(&bytes));
            if bytes.len() as u64 != f.bytes || crc != f.crc32 {
                return Err(refuse(
                    d,
                    format!(
                        "{} has {} bytes, CRC-32 {crc}, but its manifest says {} bytes, {}: it changed after it was written; run that shard's command again",
                        f.path,
                        bytes.len(),
                        f.bytes,
                        f.crc32
                    ),
                ));
            }
            set.stage(&out.join(&f.path), &bytes)?;
            files += 1;
        }
        records.push(r.clone());
    }
    let merged = Manifest {
        format: FORMAT.to_owned(),
        complete: true,
        identity: first.identity.clone(),
        shard: Shard::ALL,
        motions_in_shard: total,
        motions: records,
    };
    let manifest = out.join(MANIFEST);
    set.stage(&manifest, &merged.to_bytes()?)?;
    set.commit()?;
    Ok(MergeSummary {
        shards: shards.len(),
        motions: total,
        files,
        manifest,
    })
}
