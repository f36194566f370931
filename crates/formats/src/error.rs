use std::path::PathBuf;

/// Errors of reading recordings. Each names the file and, where it applies, the topic and the
/// byte offset, and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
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
    #[error("{path}: not a recording lfdpipe can read ({what}); expected an MCAP file (.mcap), a ROS 1 bag (.bag), a ROS 2 bag folder (metadata.yaml + .db3/.mcap) or a .db3 storage file")]
    NotARecording { path: PathBuf, what: String },
    #[error("{0}")]
    Other(String),
    /// The consumer of the events (the sink) stopped the read with an error of its own, which
    /// it can take back with [`ReadError::into_sink_error`].
    #[error("{0}")]
    Sink(Box<dyn std::error::Error + Send + Sync>),
}

impl ReadError {
    /// Wraps a sink's own error, to stop a read with it.
    pub fn sink(error: impl std::error::Error + Send + Sync + 'static) -> Self {
        ReadError::Sink(Box::new(error))
    }

    /// The sink's error of type `E` that stopped the read, or this error itself when the read
    /// stopped for another reason.
    pub fn into_sink_error<E: std::error::Error + 'static>(self) -> Result<E, ReadError> {
        match self {
            ReadError::Sink(boxed) => match boxed.downcast::<E>() {
                Ok(own) => Ok(*own),
                Err(other) => Err(ReadError::Sink(other)),
            },
            other => Err(other),
        }
    }
}
