use std::path::PathBuf;

/// Errors of reading recordings. Each names the file and, where it applies, the topic and the
/// byte offset, and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// The file ends in the middle of a record.
    #[error("{path}: the recording is cut short at byte {offset} (of {len}); {complete} complete message(s) before that. Use --recover to keep them")]
    Truncated {
        path: PathBuf,
        offset: u64,
        len: u64,
        complete: u64,
    },
    /// A record is damaged (CRC mismatch, bad compression, impossible length…).
    #[error("{path}: corrupt data at byte {offset}: {what}. Use --recover to skip it and keep the rest")]
    Corrupt { path: PathBuf, offset: u64, what: String },
    /// The bytes of a message do not match its definition.
    #[error("{path}: topic `{topic}`: message at byte {offset} does not match its definition `{type_name}`: {what}")]
    Decode {
        path: PathBuf,
        topic: String,
        type_name: String,
        offset: u64,
        what: String,
    },
    /// A message definition could not be parsed or resolved.
    #[error("{path}: topic `{topic}`: cannot use the definition of `{type_name}`: {what}")]
    Definition {
        path: PathBuf,
        topic: String,
        type_name: String,
        what: String,
    },
    #[error("{path}: topic `{topic}`: unsupported message encoding `{encoding}` (lfdpipe reads ros1, cdr, json and protobuf)")]
    UnknownEncoding {
        path: PathBuf,
        topic: String,
        encoding: String,
    },
    #[error("{path}: not a recording lfdpipe can read ({what}); expected an MCAP file (.mcap), a ROS 1 bag (.bag) or a ROS 2 bag folder (metadata.yaml + .db3/.mcap)")]
    NotARecording { path: PathBuf, what: String },
    #[error("{0}")]
    Other(String),
}
