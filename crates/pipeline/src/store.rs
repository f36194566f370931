//! The content-addressed store and the action records.
//!
//! Layout of a cache directory:
//! - `objects/ab/cdef…`: file contents, named by their BLAKE3 digest; written to `tmp/` and
//!   renamed into place, so an object is either complete or absent;
//! - `actions/<key>.json`: what a stage with that key produced (output paths → digests);
//!   written last and create-only (hard link of a finished temp file), so a crash never
//!   leaves a record a later run would trust;
//! - `locks/`: advisory locks that keep two runs from executing the same stage at once;
//! - `stat.json`: the stat cache.

use super::digest::{copy_hashing, Digest};
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

pub const RECORD_VERSION: u32 = 1;

/// One file of an output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileRecord {
    /// Relative to the output path ("" when the output is the file itself).
    pub path: String,
    pub digest: Digest,
    pub size: u64,
}

/// One declared output of a stage: a file, or a directory and every file in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutRecord {
    /// Relative to the pipeline directory, as declared.
    pub path: String,
    pub is_dir: bool,
    pub files: Vec<FileRecord>,
}

/// What a stage run with a given key produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActionRecord {
    pub version: u32,
    pub key: String,
    pub stage: String,
    pub kind: String,
    pub outs: Vec<OutRecord>,
    pub seconds: f64,
    pub created_unix: u64,
}

/// Why a restore from the store could not be done.
#[derive(Debug)]
pub enum RestoreError {
    Missing(Digest),
    Corrupt(Digest),
    Io(PathBuf, io::Error),
}

impl std::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RestoreError::Missing(d) => write!(f, "store object {} is missing", &d.hex()[..16]),
            RestoreError::Corrupt(d) => write!(
                f,
                "store object {} is corrupt (its bytes do not match its digest); it was removed",
                &d.hex()[..16]
            ),
            RestoreError::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

pub struct Store {
    root: PathBuf,
}

impl Store {
    pub fn open(root: &Path) -> io::Result<Self> {
        for sub in ["objects", "actions", "tmp", "locks"] {
            fs::create_dir_all(root.join(sub))?;
        }
        Ok(Store {
            root: root.to_path_buf(),
        })
    }

    // The store's API for push, pull and gc (a remote cache), which no command calls yet.
    #[allow(dead_code)]
    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn stat_cache_file(&self) -> PathBuf {
        self.root.join("stat.json")
    }

    pub fn object_path(&self, d: &Digest) -> PathBuf {
        let hex = d.hex();
        self.root.join("objects").join(&hex[..2]).join(&hex[2..])
    }

    fn record_path(&self, key: &str) -> PathBuf {
        self.root.join("actions").join(format!("{key}.json"))
    }

    fn temp(&self, what: &str) -> PathBuf {
        lfdpipe_fsx::temp_path_for(&self.root.join("tmp").join(what))
    }

    /// Remove the temporary files this process left in the store (an interrupted run); other
    /// runs' are theirs.
    pub fn remove_own_temps(&self) {
        let own = format!(".tmp-{}-", std::process::id());
        let Ok(entries) = fs::read_dir(self.root.join("tmp")) else {
            return;
        };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().contains(&own) {
                let _ = fs::remove_file(e.path());
            }
        }
    }

    /// Copy `src` into the store while hashing it. Returns its digest and size.
    pub fn insert_file(&self, src: &Path) -> io::Result<(Digest, u64)> {
        let tmp = self.temp("object");
        let result = (|| {
            let input = File::open(src)?;
            let mut out = File::create(&tmp)?;
            let mut hasher = blake3::Hasher::new();
            let size = copy_hashing(input, &mut hasher, Some(&mut out))?;
            out.sync_all()?;
            let digest = Digest(*hasher.finalize().as_bytes());
            let dst = self.object_path(&digest);
            if dst.exists() {
                fs::remove_file(&tmp)?;
            } else {
                if let Some(p) = dst.parent() {
                    fs::create_dir_all(p)?;
                }
                // Identical content from a concurrent run may land first; rename replaces it
                // with the same bytes, so either way the object is complete.
                fs::rename(&tmp, &dst)?;
            }
            Ok((digest, size))
        })();
        if result.is_err() {
            let _ = fs::remove_file(&tmp);
        }
        result
    }

    /// Write the object `digest` to `dst`, verifying its bytes on the way. A corrupt object
    /// is removed from the store so that the next run recomputes it.
    pub fn restore(&self, digest: &Digest, dst: &Path) -> Result<(), RestoreError> {
        let obj = self.object_path(digest);
        let input = match File::open(&obj) {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Err(RestoreError::Missing(*digest)),
            Err(e) => return Err(RestoreError::Io(obj, e)),
        };
        if let Some(p) = dst.parent() {
            fs::create_dir_all(p).map_err(|e| RestoreError::Io(p.to_path_buf(), e))?;
        }
        let tmp = lfdpipe_fsx::temp_path_for(dst);
        let io_err = |e| RestoreError::Io(dst.to_path_buf(), e);
        let copied = (|| {
            let mut out = File::create(&tmp)?;
            let mut hasher = blake3::Hasher::new();
            copy_hashing(input, &mut hasher, Some(&mut out as &mut dyn Write))?;
            out.sync_all()?;
            Ok::<_, io::Error>(Digest(*hasher.finalize().as_bytes()))
        })();
        match copied {
            Ok(d) if d == *digest => fs::rename(&tmp, dst).map_err(|e| {
                let _ = fs::remove_file(&tmp);
                io_err(e)
            }),
            Ok(_) => {
                let _ = fs::remove_file(&tmp);
                let _ = fs::remove_file(&obj);
                Err(RestoreError::Corrupt(*digest))
            }
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                Err(io_err(e))
            }
        }
    }

    /// Whether an object is present and its bytes match its digest.
    // The store's API for push, pull and gc (a remote cache), which no command calls yet.
    #[allow(dead_code)]
    pub fn verify_object(&self, digest: &Digest) -> io::Result<bool> {
        match super::digest::hash_file(&self.object_path(digest)) {
            Ok((d, _)) => Ok(d == *digest),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// The record for `key`, if one exists and parses. A record that does not parse (it never
    /// should: records are written whole) is treated as absent.
    pub fn read_record(&self, key: &str) -> Option<ActionRecord> {
        let bytes = fs::read(self.record_path(key)).ok()?;
        let rec: ActionRecord = serde_json::from_slice(&bytes).ok()?;
        (rec.version == RECORD_VERSION && rec.key == key).then_some(rec)
    }

    /// Write a record create-only: if another run wrote the same key first, keep theirs.
    pub fn write_record(&self, rec: &ActionRecord) -> io::Result<()> {
        let dst = self.record_path(&rec.key);
        let tmp = self.temp("record");
        let result = (|| {
            let mut f = File::create(&tmp)?;
            f.write_all(&serde_json::to_vec_pretty(rec).map_err(io::Error::other)?)?;
            f.sync_all()?;
            match fs::hard_link(&tmp, &dst) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(()),
                Err(e) => Err(e),
            }
        })();
        let _ = fs::remove_file(&tmp);
        result
    }

    /// Every record in the store.
    // The store's API for push, pull and gc (a remote cache), which no command calls yet.
    #[allow(dead_code)]
    pub fn records(&self) -> io::Result<Vec<ActionRecord>> {
        let mut out = Vec::new();
        for e in fs::read_dir(self.root.join("actions"))? {
            let e = e?;
            if let Some(key) = e.file_name().to_str().and_then(|n| n.strip_suffix(".json")) {
                if let Some(r) = self.read_record(key) {
                    out.push(r);
                }
            }
        }
        Ok(out)
    }

    /// An exclusive lock named `name`, held until the returned file is dropped. Blocks while
    /// another process holds it.
    pub fn lock(&self, name: &str) -> io::Result<File> {
        let path = self.root.join("locks").join(format!("{name}.lock"));
        let f = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)?;
        f.lock()?;
        Ok(f)
    }

    /// Like [`Store::lock`], but returns `None` at once when another process holds it.
    pub fn try_lock(&self, name: &str) -> io::Result<Option<File>> {
        let path = self.root.join("locks").join(format!("{name}.lock"));
        let f = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)?;
        match f.try_lock() {
            Ok(()) => Ok(Some(f)),
            Err(fs::TryLockError::WouldBlock) => Ok(None),
            Err(fs::TryLockError::Error(e)) => Err(e),
        }
    }
}
