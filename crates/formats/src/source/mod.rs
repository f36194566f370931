//! Recording sources. Each streams its content as [`Event`]s to a sink, never holding the
//! whole recording in memory: channels as they are declared, messages in recording order.

pub mod mcap;
pub mod ros1bag;
pub mod ros2bag;

use crate::ReadError;

/// How a channel's message bytes are encoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 serialization.
    Ros1,
    /// ROS 2 CDR (XCDR1, little or big endian as its header says).
    Cdr,
    Json,
    Protobuf,
    Other(String),
}

impl Encoding {
    /// The encoding's name as recordings spell it: `ros1`, `cdr`, `json`, `protobuf`, or the
    /// recording's own word for one lfdpipe does not read.
    /// The encoding a recording names (MCAP's `message_encoding`); the inverse of
    /// [`Encoding::name`].
    pub fn from_name(s: &str) -> Encoding {
        match s {
            "ros1" => Encoding::Ros1,
            "cdr" => Encoding::Cdr,
            "json" => Encoding::Json,
            "protobuf" => Encoding::Protobuf,
            other => Encoding::Other(other.to_string()),
        }
    }

    pub fn name(&self) -> &str {
        match self {
            Encoding::Ros1 => "ros1",
            Encoding::Cdr => "cdr",
            Encoding::Json => "json",
            Encoding::Protobuf => "protobuf",
            Encoding::Other(s) => s,
        }
    }
}

/// A topic of a recording, with the definition its messages are decoded with.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Unique within the recording.
    pub id: u32,
    pub topic: String,
    /// e.g. `geometry_msgs/Twist` (ROS 1) or `geometry_msgs/msg/Twist` (ROS 2).
    pub type_name: String,
    pub encoding: Encoding,
    /// `ros1msg`, `ros2msg`, `protobuf`, `jsonschema`, or empty when the recording carries none.
    pub schema_encoding: String,
    /// The definition text (or bytes: a protobuf FileDescriptorSet).
    pub schema: Vec<u8>,
    /// ROS 1 md5sum of the definition, where known.
    pub md5sum: Option<String>,
}

/// One message, borrowed from the source's buffer.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    pub channel: u32,
    /// Nanoseconds since the Unix epoch.
    pub log_time: i64,
    pub publish_time: i64,
    /// MCAP's per-channel sequence number, as the writer set it; `None` where the format has
    /// none (ROS 1 bags and `.db3` storage keep no sequence outside the message's own fields).
    pub sequence: Option<u32>,
    pub data: &'a [u8],
    /// Byte offset in the file of the record holding the message (for error messages).
    pub offset: u64,
}

#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    Channel(&'a Channel),
    Message(Message<'a>),
}

/// What a read found, besides the messages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadReport {
    pub messages: u64,
    pub bytes: u64,
    /// Problems skipped under `recover` (truncation, corrupt chunks), in words.
    pub skipped: Vec<String>,
    /// Messages lost to skipped problems, where countable.
    pub lost_messages: u64,
}

/// How to treat damage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Keep going past truncation and corrupt records, reporting what was skipped.
    pub recover: bool,
}

/// A sink for events; returning an error stops the read.
pub type Sink<'s> = dyn FnMut(Event<'_>) -> Result<(), ReadError> + 's;

#[cfg(test)]
mod bytes_tests {
    //! Reading a recording from memory must see exactly what reading the file sees: the same
    //! events, report and errors, whole, cut short and damaged, with and without `recover`.

    use super::{mcap, ros1bag, Event, ReadOptions, ReadReport};
    use crate::ReadError;
    use std::path::{Path, PathBuf};

    type Reader = fn(&Path, ReadOptions, &mut super::Sink<'_>) -> Result<ReadReport, ReadError>;
    type BytesReader = fn(&[u8], &Path, ReadOptions, &mut super::Sink<'_>) -> Result<ReadReport, ReadError>;

    fn fixtures(ext: &str) -> Vec<PathBuf> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/recordings");
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .collect();
        v.sort();
        assert!(!v.is_empty(), "no .{ext} fixtures");
        v
    }

    /// Every event as text (channels with their definitions, messages with their bytes and
    /// offsets), then the report or the error.
    fn run(read: impl FnOnce(&mut super::Sink<'_>) -> Result<ReadReport, ReadError>) -> (Vec<String>, String) {
        let mut events = Vec::new();
        let result = read(&mut |ev: Event<'_>| {
            events.push(format!("{ev:?}"));
            Ok(())
        });
        (events, format!("{result:?}"))
    }

    fn same_from_bytes(ext: &str, from_file: Reader, from_bytes: BytesReader) {
        let scratch = tempfile::tempdir().unwrap();
        for path in fixtures(ext) {
            let whole = std::fs::read(&path).unwrap();
            let mut damaged = whole.clone();
            let mid = damaged.len() / 2;
            damaged[mid] ^= 0x5a;
            let cuts = [whole.len() / 3, whole.len() - 1];
            let variants: Vec<Vec<u8>> = std::iter::once(whole.clone())
                .chain(std::iter::once(damaged))
                .chain(cuts.iter().map(|&k| whole[..k].to_vec()))
                .collect();
            for (k, bytes) in variants.iter().enumerate() {
                let file = scratch.path().join(format!("v{k}.{ext}"));
                std::fs::write(&file, bytes).unwrap();
                for recover in [false, true] {
                    let opts = ReadOptions { recover };
                    let a = run(|sink| from_file(&file, opts, sink));
                    let b = run(|sink| from_bytes(bytes, &file, opts, sink));
                    assert_eq!(a, b, "{} variant {k}, recover {recover}", path.display());
                }
            }
        }
    }

    #[test]
    fn ros1_bags_read_from_memory_as_from_their_files() {
        same_from_bytes("bag", ros1bag::read, ros1bag::read_bytes);
    }

    #[test]
    fn mcap_files_read_from_memory_as_from_their_files() {
        same_from_bytes("mcap", mcap::read, mcap::read_bytes);
    }
}
