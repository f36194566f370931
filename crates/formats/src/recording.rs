//! Recognising a recording (MCAP, ROS 1 bag, ROS 2 bag folder) and reading it as events.

use super::source::{self, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Mcap,
    Ros1Bag,
    Ros2Bag,
}

impl Format {
    pub fn name(&self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Ros1Bag => "ros1-bag",
            Format::Ros2Bag => "ros2-bag",
        }
    }
}

/// What kind of recording `path` is, from its content (not its name).
pub fn detect(path: &Path) -> Result<Format, ReadError> {
    if path.is_dir() {
        if source::ros2bag::is_bag_dir(path) {
            return Ok(Format::Ros2Bag);
        }
        return Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "a directory without metadata.yaml".into(),
        });
    }
    let mut head = [0u8; 32];
    let n = File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| ReadError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
    let head = &head[..n];
    if source::mcap::sniff(head) {
        Ok(Format::Mcap)
    } else if let Some(bag) = source::ros1bag::sniff(head) {
        bag.map(|()| Format::Ros1Bag).map_err(|what| ReadError::NotARecording {
            path: path.to_path_buf(),
            what,
        })
    } else if source::ros2bag::sniff_db3(head) || source::ros2bag::is_compressed_storage(path, head) {
        // A ROS 2 bag's storage file given alone (without its folder's metadata.yaml).
        Ok(Format::Ros2Bag)
    } else {
        Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "unknown file format".into(),
        })
    }
}

/// Stream a recording's channels and messages.
pub fn read(path: &Path, format: Format, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    match format {
        Format::Mcap => source::mcap::read(path, opts, sink),
        Format::Ros1Bag => source::ros1bag::read(path, opts, sink),
        Format::Ros2Bag => source::ros2bag::read(path, opts, sink),
    }
}

/// The files that make up a recording (one, or a bag folder's storage files), for digests.
pub fn files_of(path: &Path, format: Format) -> Result<Vec<PathBuf>, ReadError> {
    match format {
        // A storage file given alone is the recording.
        Format::Ros2Bag if path.is_file() => Ok(vec![path.to_path_buf()]),
        Format::Ros2Bag => {
            let mut files = vec![path.join("metadata.yaml")];
            files.extend(source::ros2bag::storage_files(path)?);
            Ok(files)
        }
        _ => Ok(vec![path.to_path_buf()]),
    }
}

/// Bytes hashed per mapped window.
const HASH_WINDOW: u64 = 64 << 20;

/// BLAKE3 of a file, through memory maps of one window at a time: no copy into a buffer
/// (the read copy cost ~4 % of ingest's CPU time), and, since each window is unmapped before
/// the next, resident memory stays at one window whatever the file's size (blake3's own
/// `update_mmap`, which the pipeline's content hashes use, maps the whole file, and its pages
/// would count towards ingest's memory up to the recording's size). As with any file
/// map, a file truncated by another process while it is hashed would fault (SIGBUS); recorders
/// append to their files, they do not cut them. Windows are populated when mapped (one call
/// instead of a page fault per 64 KiB: those were a sixth of the hash's time).
fn hash_file(file: &File) -> std::io::Result<blake3::Hash> {
    let len = file.metadata()?.len();
    let mut h = blake3::Hasher::new();
    let mut offset = 0;
    while offset < len {
        let window = HASH_WINDOW.min(len - offset);
        // SAFETY: the map is read only and dropped before the next window is mapped; the one
        // hazard, another process truncating the file meanwhile, is described above.
        let map = unsafe {
            memmap2::MmapOptions::new()
                .offset(offset)
                .len(window as usize)
                .populate()
                .map(file)?
        };
        h.update(&map);
        offset += window;
    }
    Ok(h.finalize())
}

/// BLAKE3 of a recording: of the file, or of a bag folder's files in order.
pub fn digest(path: &Path, format: Format) -> Result<String, ReadError> {
    let files = files_of(path, format)?;
    let mut digests = Vec::new();
    for f in &files {
        let io = |e| ReadError::Io {
            path: f.clone(),
            source: e,
        };
        digests.push(hash_file(&File::open(f).map_err(io)?).map_err(io)?);
    }
    if let [one] = digests.as_slice() {
        return Ok(one.to_hex().to_string());
    }
    let mut h = blake3::Hasher::new();
    for (f, d) in files.iter().zip(&digests) {
        h.update(
            f.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
                .as_bytes(),
        );
        h.update(d.as_bytes());
    }
    Ok(h.finalize().to_hex().to_string())
}

/// Bytes of a recording on disk (0 when it cannot be read; only for progress).
pub fn size_of(path: &Path) -> u64 {
    detect(path)
        .and_then(|f| files_of(path, f))
        .map(|files| {
            files
                .iter()
                .filter_map(|f| std::fs::metadata(f).ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}
