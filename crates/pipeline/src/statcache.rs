//! The stat cache: (size, mtime, ctime, inode, device) → digest, so unchanged files are not
//! rehashed. An entry is trusted only when the file's times are safely older than the moment
//! it was hashed: a file rewritten within the same timestamp tick would otherwise look
//! unchanged (git's "racily clean" problem).

use super::digest::{hash_file, Digest};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs;
use std::io;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

/// Entries whose file changed less than this long before hashing are not trusted.
const RACY_WINDOW_NS: i64 = 2_000_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileStat {
    pub size: u64,
    pub mtime_ns: i64,
    pub ctime_ns: i64,
    pub ino: u64,
    pub dev: u64,
}

impl FileStat {
    pub fn of(meta: &fs::Metadata) -> Self {
        FileStat {
            size: meta.len(),
            mtime_ns: meta.mtime() * 1_000_000_000 + meta.mtime_nsec(),
            ctime_ns: meta.ctime() * 1_000_000_000 + meta.ctime_nsec(),
            ino: meta.ino(),
            dev: meta.dev(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Entry {
    stat: FileStat,
    digest: Digest,
    hashed_at_ns: i64,
}

impl Entry {
    fn trusted_for(&self, stat: &FileStat) -> bool {
        self.stat == *stat && stat.mtime_ns.max(stat.ctime_ns) + RACY_WINDOW_NS < self.hashed_at_ns
    }
}

pub fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Thread-safe stat cache, loaded once per run and saved (merged) at the end.
pub struct StatCache {
    file: Option<PathBuf>,
    entries: Mutex<HashMap<PathBuf, Entry>>,
    changed: Mutex<HashMap<PathBuf, Entry>>,
    hashed: std::sync::atomic::AtomicU64,
}

impl StatCache {
    /// Load from `file` (a missing or unreadable file is an empty cache: it only saves time).
    pub fn load(file: Option<PathBuf>) -> Self {
        let entries = file.as_deref().map(read_entries).unwrap_or_default();
        StatCache {
            file,
            entries: Mutex::new(entries),
            changed: Mutex::default(),
            hashed: Default::default(),
        }
    }

    /// Number of files actually hashed (not answered from the cache) so far.
    pub fn files_hashed(&self) -> u64 {
        self.hashed.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The digest and size of `path` (absolute), from the cache when the file is unchanged.
    pub fn digest(&self, path: &Path) -> io::Result<(Digest, u64)> {
        let meta = fs::metadata(path)?;
        let stat = FileStat::of(&meta);
        if let Some(e) = self.lookup(path) {
            if e.trusted_for(&stat) {
                return Ok((e.digest, stat.size));
            }
        }
        let hashed_at_ns = now_ns();
        let (digest, size) = hash_file(path)?;
        self.hashed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // Re-stat: if the file changed while we read it, do not remember the digest.
        let after = FileStat::of(&fs::metadata(path)?);
        if after == stat {
            self.remember(path, stat, digest, hashed_at_ns);
        }
        Ok((digest, size))
    }

    /// Record a digest known by other means (a file we just wrote from a verified store object).
    pub fn record(&self, path: &Path, digest: Digest) {
        if let Ok(meta) = fs::metadata(path) {
            self.remember(path, FileStat::of(&meta), digest, now_ns());
        }
    }

    fn lookup(&self, path: &Path) -> Option<Entry> {
        if let Some(e) = self.changed.lock().ok()?.get(path) {
            return Some(e.clone());
        }
        self.entries.lock().ok()?.get(path).cloned()
    }

    fn remember(&self, path: &Path, stat: FileStat, digest: Digest, hashed_at_ns: i64) {
        if let Ok(mut c) = self.changed.lock() {
            c.insert(
                path.to_path_buf(),
                Entry {
                    stat,
                    digest,
                    hashed_at_ns,
                },
            );
        }
    }

    /// Merge this run's new entries into the file on disk (which another run may have updated).
    pub fn save(&self) -> io::Result<()> {
        let Some(file) = &self.file else {
            return Ok(());
        };
        let changed = std::mem::take(
            &mut *self
                .changed
                .lock()
                .map_err(|_| io::Error::other("stat cache lock poisoned"))?,
        );
        if changed.is_empty() {
            return Ok(());
        }
        let lock_path = file.with_extension("lock");
        let lock = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)?;
        lock.lock()?;
        let mut merged = read_entries(file);
        // Drop entries of files that no longer exist, so the cache does not grow forever.
        merged.retain(|p, _| p.exists());
        merged.extend(changed);
        let bytes = serde_json::to_vec(&merged.into_iter().collect::<Vec<_>>()).map_err(io::Error::other)?;
        lfdpipe_fsx::write_atomic(file, &bytes)?;
        drop(lock);
        Ok(())
    }
}

fn read_entries(file: &Path) -> HashMap<PathBuf, Entry> {
    fs::read(file)
        .ok()
        .and_then(|b| serde_json::from_slice::<Vec<(PathBuf, Entry)>>(&b).ok())
        .map(|v| v.into_iter().collect())
        .unwrap_or_default()
}
