//! A bag folder's `metadata.yaml` (versions 1–9 of rosbag2's format; every field we use has a
//! default, so older and newer files read alike): which storage files make up the bag, in which
//! order, how they are compressed and how many messages each should hold.

use crate::ReadError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct BagInfo {
    // Options: a key left empty (`relative_file_paths:`) is null in YAML.
    storage_identifier: Option<String>,
    relative_file_paths: Option<Vec<String>>,
    compression_format: Option<String>,
    compression_mode: Option<String>,
    files: Option<Vec<FileInfo>>,
}

/// One entry of `files:` (metadata version 5 on).
#[derive(Deserialize, Default)]
#[serde(default)]
struct FileInfo {
    path: String,
    message_count: Option<u64>,
}

/// How a bag's storage is compressed (`compression_mode` with `compression_format: zstd`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None,
    /// Each storage file is one zstd stream (`NAME_0.db3.zstd`, `NAME_0.mcap.zstd`).
    File,
    /// Each message's payload is a zstd frame; the storage files themselves are plain.
    Message,
}

/// A storage file of a bag, as metadata.yaml names it.
#[derive(Debug, Clone)]
pub struct StorageFile {
    /// Where it is, or, when it is not in the folder, where metadata.yaml says it is.
    pub path: PathBuf,
    pub present: bool,
    /// The messages metadata.yaml says the file holds, where it says (version 5 on).
    pub expected_messages: Option<u64>,
}

/// What a bag's metadata.yaml says about its storage.
#[derive(Debug, Clone)]
pub struct Bag {
    pub files: Vec<StorageFile>,
    pub compression: Compression,
}

fn invalid(meta_path: &Path, what: String) -> ReadError {
    ReadError::Other(format!(
        "{}: {what}; fix metadata.yaml (or give a storage file of the bag alone)",
        meta_path.display()
    ))
}

fn compression(meta_path: &Path, info: &BagInfo) -> Result<Compression, ReadError> {
    let mode = info
        .compression_mode
        .as_deref()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let format = info.compression_format.as_deref().unwrap_or("").trim();
    let compression = match mode.as_str() {
        "" | "none" => return Ok(Compression::None),
        "file" => Compression::File,
        "message" => Compression::Message,
        other => {
            return Err(invalid(
                meta_path,
                format!("compression_mode `{other}` is none of FILE, MESSAGE or none"),
            ))
        }
    };
    if format != "zstd" {
        return Err(invalid(
            meta_path,
            format!("compression_format `{format}` with compression_mode {mode}: lfdpipe reads zstd only"),
        ));
    }
    Ok(compression)
}

/// Where a listed storage file is: relative to the folder as written, or, as rosbag2 wrote it
/// before Foxy (`NAME/NAME_0.db3`, the folder's own name as a prefix) and as it is found after
/// the folder was renamed, by its file name in the folder.
fn locate(dir: &Path, listed: &str) -> Option<PathBuf> {
    let direct = dir.join(listed);
    if direct.is_file() {
        return Some(direct);
    }
    let by_name = dir.join(Path::new(listed).file_name()?);
    by_name.is_file().then_some(by_name)
}

/// The storage files of a folder whose metadata.yaml lists none: by extension, sorted.
fn found_in(dir: &Path, info: &BagInfo, compression: Compression) -> Result<Vec<PathBuf>, ReadError> {
    let mut ext = if info.storage_identifier.as_deref() == Some("mcap") {
        ".mcap".to_string()
    } else {
        ".db3".to_string()
    };
    if compression == Compression::File {
        ext.push_str(".zstd");
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| ReadError::Io {
            path: dir.to_path_buf(),
            source: e,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.to_string_lossy().ends_with(&ext))
        .collect();
    found.sort();
    Ok(found)
}

/// Reads `dir/metadata.yaml`: the storage files (each looked for), their compression and
/// expected counts.
pub fn read(dir: &Path) -> Result<Bag, ReadError> {
    let meta_path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&meta_path).map_err(|e| ReadError::Io {
        path: meta_path.clone(),
        source: e,
    })?;
    let meta: Metadata = serde_yaml_ng::from_str(&text).map_err(|e| ReadError::NotARecording {
        path: meta_path.clone(),
        what: format!("metadata.yaml does not describe a ROS 2 bag ({e})"),
    })?;
    let info = meta.rosbag2_bagfile_information;
    let compression = compression(&meta_path, &info)?;
    let expected = |path: &Path| -> Option<u64> {
        let name = path.file_name()?;
        info.files
            .iter()
            .flatten()
            .find(|f| Path::new(&f.path).file_name() == Some(name))
            .and_then(|f| f.message_count)
    };
    let listed_files = info.relative_file_paths.as_deref().unwrap_or_default();
    let paths: Vec<(PathBuf, bool)> = if listed_files.is_empty() {
        found_in(dir, &info, compression)?
            .into_iter()
            .map(|p| (p, true))
            .collect()
    } else {
        listed_files
            .iter()
            .map(|listed| match locate(dir, listed) {
                Some(p) => (p, true),
                None => (dir.join(listed), false),
            })
            .collect()
    };
    if paths.is_empty() {
        return Err(invalid(&meta_path, "the bag has no storage files".into()));
    }
    Ok(Bag {
        files: paths
            .into_iter()
            .map(|(path, present)| StorageFile {
                expected_messages: expected(&path),
                present,
                path,
            })
            .collect(),
        compression,
    })
}

/// A storage file metadata.yaml lists and the folder lacks, in words.
pub fn missing(dir: &Path, file: &StorageFile) -> String {
    let name = file.path.strip_prefix(dir).unwrap_or(&file.path);
    format!(
        "{}: metadata.yaml names the storage file `{}`, which is not in the folder",
        dir.display(),
        name.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bag(files: &[&str], yaml_tail: &str) -> (tempfile::TempDir, Result<Bag, ReadError>) {
        let dir = tempfile::tempdir().unwrap();
        for f in files {
            let p = dir.path().join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, b"x").unwrap();
        }
        let yaml = format!("rosbag2_bagfile_information:\n  version: 4\n  storage_identifier: sqlite3\n{yaml_tail}");
        std::fs::write(dir.path().join("metadata.yaml"), yaml).unwrap();
        let b = read(dir.path());
        (dir, b)
    }

    #[test]
    fn listed_files_are_found_with_or_without_the_folder_prefix() {
        let (dir, b) = bag(
            &["b_0.db3", "sub/b_1.db3"],
            "  relative_file_paths:\n    - oldname/b_0.db3\n    - sub/b_1.db3\n",
        );
        let files: Vec<PathBuf> = b.unwrap().files.into_iter().map(|f| f.path).collect();
        assert_eq!(files, vec![dir.path().join("b_0.db3"), dir.path().join("sub/b_1.db3")]);
    }

    #[test]
    fn compression_and_counts_are_read() {
        let (_d, b) = bag(
            &["b_0.db3.zstd"],
            "  compression_format: zstd\n  compression_mode: FILE\n  relative_file_paths:\n    - b_0.db3.zstd\n  \
             files:\n    - path: b_0.db3.zstd\n      message_count: 7\n",
        );
        let b = b.unwrap();
        assert_eq!(b.compression, Compression::File);
        assert_eq!(b.files[0].expected_messages, Some(7));
        let (_d, b) = bag(
            &["b_0.db3"],
            "  compression_format: zstd\n  compression_mode: message\n",
        );
        assert_eq!(b.unwrap().compression, Compression::Message);
    }

    #[test]
    fn what_cannot_be_read_is_named() {
        let (d, b) = bag(
            &["b_0.db3"],
            "  relative_file_paths:\n    - b_0.db3\n    - gone_1.db3\n",
        );
        let b = b.unwrap();
        assert_eq!(b.files.iter().map(|f| f.present).collect::<Vec<_>>(), [true, false]);
        let e = missing(d.path(), &b.files[1]);
        assert!(e.contains("`gone_1.db3`"), "{e}");
        let (_d, b) = bag(&["b_0.db3"], "  compression_format: lz4\n  compression_mode: FILE\n");
        let e = b.unwrap_err().to_string();
        assert!(e.contains("lz4") && e.contains("metadata.yaml"), "{e}");
        let (_d, b) = bag(&[], "");
        let e = b.unwrap_err().to_string();
        assert!(e.contains("no storage files"), "{e}");
    }
}
