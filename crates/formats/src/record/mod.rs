//! Recording writers: messages in, real recordings out (MCAP, ROS 1 bags, ROS 2 bag folders),
//! which ROS tools, rosbags, the `mcap` packages and our own `ingest` all read.
//!
//! - [`types`]: every message type we write, with ROS 1 and ROS 2 definitions and md5sums;
//! - [`value`]: a message's content; [`cdr`] and [`ros1`] serialize it;
//! - one module per format behind [`RecordingWriter`]: [`create`] picks it.
//!
//! Every file or folder is written under a temporary name beside its target and renamed when
//! complete, so a reader never sees a half-written recording under the real name.

mod cdr;
mod mcap;
mod ros1;
mod ros1bag;
mod ros2bag;
pub mod types;
mod value;

use std::path::{Path, PathBuf};
pub use value::Value;

/// What went wrong writing a recording, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Sqlite { path: PathBuf, source: rusqlite::Error },
    /// The ROS 1 bag writer's own errors (they name the file).
    #[error(transparent)]
    Bag(#[from] crate::ReadError),
    /// Anything else: a message the writer refused, an MCAP error, a name already taken.
    #[error("{path}: {what}")]
    Invalid { path: PathBuf, what: String },
}

impl RecordError {
    /// A failure at `path`, in words.
    pub fn at(path: &Path, what: impl std::fmt::Display) -> Self {
        RecordError::Invalid {
            path: path.to_path_buf(),
            what: what.to_string(),
        }
    }

    pub fn io(path: &Path, source: std::io::Error) -> Self {
        RecordError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn sqlite(path: &Path, source: rusqlite::Error) -> Self {
        RecordError::Sqlite {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The recording formats `synth` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// ROS 2 CDR messages in one `.mcap` file (profile `ros2`, zstd chunks).
    Mcap,
    /// A ROS 1 bag (v2.0, lz4 chunks).
    Ros1,
    /// A ROS 2 bag folder: `metadata.yaml` and one SQLite `.db3`.
    Ros2Db3,
    /// A ROS 2 bag folder: `metadata.yaml` and one `.mcap`.
    Ros2Mcap,
}

impl Format {
    pub const ALL: [Format; 4] = [Format::Mcap, Format::Ros1, Format::Ros2Db3, Format::Ros2Mcap];

    pub fn name(self) -> &'static str {
        match self {
            Format::Mcap => "mcap",
            Format::Ros1 => "ros1",
            Format::Ros2Db3 => "ros2-db3",
            Format::Ros2Mcap => "ros2-mcap",
        }
    }

    pub fn parse(s: &str) -> Result<Format, String> {
        Format::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
            format!("unknown recording format `{s}`; the formats are {}", names.join(", "))
        })
    }

    /// The file or folder name of the recording `stem`.
    pub fn output_name(self, stem: &str) -> String {
        match self {
            Format::Mcap => format!("{stem}.mcap"),
            Format::Ros1 => format!("{stem}.bag"),
            Format::Ros2Db3 | Format::Ros2Mcap => stem.to_string(),
        }
    }
}

/// A finished recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The file, or the bag folder.
    pub path: PathBuf,
    pub messages: u64,
    /// Bytes on disk (all files of a folder).
    pub bytes: u64,
}

/// One recording being written. Topics are declared first, with a type [`types`] knows
/// (`pkg/Type`); messages are written in time order.
pub trait RecordingWriter {
    /// Declares `topic` of `type_name`; returns its id for [`RecordingWriter::write`].
    fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<u32, RecordError>;
    /// Writes `msg` on `topic` at `time_ns` (log time = publish time, ns since the epoch).
    fn write(&mut self, topic: u32, time_ns: i64, msg: &Value) -> Result<(), RecordError>;
    /// Completes the recording and moves it to its real name.
    fn finish(self: Box<Self>) -> Result<Written, RecordError>;
}

/// Starts the recording `stem` in `dir` (named by [`Format::output_name`]).
pub fn create(format: Format, dir: &Path, stem: &str) -> Result<Box<dyn RecordingWriter>, RecordError> {
    let target = dir.join(format.output_name(stem));
    Ok(match format {
        Format::Mcap => Box::new(mcap::McapWriter::create(&target)?),
        Format::Ros1 => Box::new(ros1bag::Ros1Writer::create(&target)?),
        Format::Ros2Db3 => Box::new(ros2bag::Ros2BagWriter::create(&target, ros2bag::Storage::Sqlite3)?),
        Format::Ros2Mcap => Box::new(ros2bag::Ros2BagWriter::create(&target, ros2bag::Storage::Mcap)?),
    })
}

/// Bytes on disk of a file, or of all files in a folder (one level: bag folders are flat).
pub fn disk_bytes(path: &Path) -> u64 {
    if path.is_dir() {
        std::fs::read_dir(path)
            .map(|rd| rd.flatten().filter_map(|e| e.metadata().ok()).map(|m| m.len()).sum())
            .unwrap_or(0)
    } else {
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
    }
}

/// Per-topic counts and the time range, for bag metadata and summaries.
#[derive(Debug, Default, Clone)]
pub struct Tally {
    /// (topic, type as `pkg/Type`, messages), in declaration order.
    pub topics: Vec<(String, String, u64)>,
    pub first: Option<i64>,
    pub last: Option<i64>,
    pub messages: u64,
}

impl Tally {
    pub fn add_topic(&mut self, topic: &str, type_name: &str) -> u32 {
        self.topics.push((topic.to_string(), type_name.to_string(), 0));
        // Topics are a handful per recording.
        u32::try_from(self.topics.len() - 1).unwrap_or(u32::MAX)
    }

    /// Counts one message; an unknown topic id is an error naming `path`.
    pub fn count(&mut self, path: &Path, topic: u32, time_ns: i64) -> Result<(), RecordError> {
        let t = self
            .topics
            .get_mut(topic as usize)
            .ok_or_else(|| RecordError::at(path, format!("no topic {topic} was declared")))?;
        t.2 += 1;
        self.messages += 1;
        self.first = Some(self.first.map_or(time_ns, |f| f.min(time_ns)));
        self.last = Some(self.last.map_or(time_ns, |l| l.max(time_ns)));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_one(format: Format, dir: &Path, finish: bool) -> Result<(), RecordError> {
        let mut w = create(format, dir, "rec")?;
        let t = w.add_topic("/chatter", "std_msgs/String")?;
        w.write(t, 1_767_225_600_000_000_000, &Value::Msg(vec![Value::Str("hi".into())]))?;
        if finish {
            let written = w.finish()?;
            assert_eq!(written.messages, 1);
            assert!(written.bytes > 0);
        }
        Ok(())
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn an_unfinished_recording_leaves_nothing_and_a_finished_one_only_itself() {
        for format in Format::ALL {
            let dir = tempfile::tempdir().unwrap();
            write_one(format, dir.path(), false).unwrap();
            assert!(entries(dir.path()).is_empty(), "{format:?}: {:?}", entries(dir.path()));
            write_one(format, dir.path(), true).unwrap();
            assert_eq!(entries(dir.path()), vec![format.output_name("rec")], "{format:?}");
            // Written again: replaced in place.
            write_one(format, dir.path(), true).unwrap();
            assert_eq!(entries(dir.path()), vec![format.output_name("rec")], "{format:?}");
        }
    }

    #[test]
    fn unknown_types_topics_and_formats_are_errors_not_panics() {
        let dir = tempfile::tempdir().unwrap();
        for format in Format::ALL {
            let mut w = create(format, dir.path(), "bad").unwrap();
            let e = w.add_topic("/x", "nope/Nope").unwrap_err().to_string();
            assert!(e.contains("nope/Nope"), "{e}");
            assert!(w.write(7, 0, &Value::U8(1)).is_err());
        }
        let e = Format::parse("ros3").unwrap_err();
        assert!(e.contains("ros2-db3"), "{e}");
    }
}
