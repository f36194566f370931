//! Turning a stage's declared deps into the exact files it reads, with their digests.

use super::digest::Digest;
use super::spec::{absolute, is_glob};
use super::statcache::StatCache;
use rayon::prelude::*;
use std::collections::HashMap;
use std::fs;
use std::io;
use std::path::Path;

/// Digests of files that upstream stages produced in this run (or recorded, when planning),
/// by pipeline-relative path. They take precedence over the workspace, which may not hold
/// them yet when a plan is made.
pub type Known = HashMap<String, (Digest, u64)>;

/// One declared dep, resolved.
#[derive(Debug, Clone)]
pub struct ResolvedDep {
    // The dep as written, for messages that name it (read by none yet).
    #[allow(dead_code)]
    pub dep: String,
    /// (pipeline-relative path, digest, size), sorted by path.
    pub files: Vec<(String, Digest, u64)>,
    /// Digest over the paths and digests of `files`.
    pub digest: Digest,
}

/// Directories never looked into when expanding a dep.
fn skipped_dir(name: &str) -> bool {
    name == ".lfdpipe" || name == ".git"
}

fn rel_of(dir: &Path, abs: &Path) -> String {
    match abs.strip_prefix(dir) {
        Ok(r) => r.to_string_lossy().into_owned(),
        Err(_) => abs.to_string_lossy().into_owned(),
    }
}

fn walk(dir: &Path, root: &Path, out: &mut Vec<String>) -> io::Result<()> {
    let md = fs::metadata(root)?;
    if md.is_file() {
        out.push(rel_of(dir, root));
    } else if md.is_dir() {
        walk_dir(dir, root, out)?;
    }
    Ok(())
}

/// The files under a directory. Entry types come from the directory listing itself, so a
/// file costs no stat here (the stat cache stats it once, later); only symlinks are followed.
fn walk_dir(dir: &Path, root: &Path, out: &mut Vec<String>) -> io::Result<()> {
    for entry in fs::read_dir(root)? {
        let entry = entry?;
        if skipped_dir(&entry.file_name().to_string_lossy()) {
            continue;
        }
        let ty = entry.file_type()?;
        let path = entry.path();
        if ty.is_file() {
            out.push(rel_of(dir, &path));
        } else if ty.is_dir() {
            walk_dir(dir, &path, out)?;
        } else if ty.is_symlink() {
            walk(dir, &path, out)?;
        }
    }
    Ok(())
}

/// Every file a dep names: the file itself, the files under a directory, or a glob's matches
/// (and the files under matched directories), plus upstream outputs it covers.
pub fn expand(dir: &Path, dep: &str, known: &Known) -> io::Result<Vec<String>> {
    let mut files = Vec::new();
    if is_glob(dep) {
        let pattern = absolute(dir, dep);
        let pattern_text = pattern.to_string_lossy().into_owned();
        let paths = glob::glob(&pattern_text)
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, format!("bad glob `{dep}`: {e}")))?;
        for p in paths.flatten() {
            walk(dir, &p, &mut files)?;
        }
        if let Ok(pat) = glob::Pattern::new(dep) {
            files.extend(known.keys().filter(|k| pat.matches(k)).cloned());
        }
    } else {
        let abs = absolute(dir, dep);
        match walk(dir, &abs, &mut files) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        let prefix = format!("{dep}/");
        files.extend(
            known
                .keys()
                .filter(|k| *k == dep || k.starts_with(&prefix) || dep == ".")
                .cloned(),
        );
    }
    files.sort();
    files.dedup();
    Ok(files)
}

/// Resolve a dep to files and digests. Unchanged files are answered by the stat cache.
pub fn resolve(dir: &Path, dep: &str, known: &Known, stat: &StatCache) -> io::Result<ResolvedDep> {
    let names = expand(dir, dep, known)?;
    if names.is_empty() && !is_glob(dep) && !absolute(dir, dep).exists() {
        return Err(io::Error::new(
            io::ErrorKind::NotFound,
            format!("dep `{dep}` does not exist and no stage made it"),
        ));
    }
    let files: Vec<(String, Digest, u64)> = names
        .into_par_iter()
        .map(|name| {
            if let Some((d, s)) = known.get(&name) {
                return Ok((name, *d, *s));
            }
            let abs = absolute(dir, &name);
            let (d, s) = stat
                .digest(&abs)
                .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", abs.display())))?;
            Ok((name, d, s))
        })
        .collect::<io::Result<_>>()?;
    let mut h = blake3::Hasher::new();
    for (name, d, _) in &files {
        h.update(name.as_bytes());
        h.update(&[0]);
        h.update(&d.0);
    }
    Ok(ResolvedDep {
        dep: dep.to_string(),
        files,
        digest: Digest(*h.finalize().as_bytes()),
    })
}
