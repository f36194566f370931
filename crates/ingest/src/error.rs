use lfdpipe_formats::ReadError;
use lfdpipe_table::TableError;
use std::path::PathBuf;

/// Errors of turning recordings into tables. Each names the file and, where it applies, the
/// topic, and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// Reading the recording failed (damage, a definition that does not fit, …).
    #[error(transparent)]
    Read(ReadError),
    /// Writing or checking one of the tables failed.
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// Stopped on request (Ctrl-C) while reading `recording`; nothing of the run was kept.
    #[error("interrupted while reading {recording}")]
    Interrupted { recording: PathBuf },
    #[error("{path}: cannot write Parquet: {source}")]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    /// Arrow refused to put columns together: a bug, or columns the decoder could not make
    /// agree. `what` says which step.
    #[error("{what}: {source}")]
    Arrow {
        what: String,
        source: arrow::error::ArrowError,
    },
    /// What the user asked for does not fit the recordings: a glob that matches nothing, a
    /// topic with two types under a map, a labels file that does not parse, no frames at all.
    #[error("{0}")]
    Input(String),
    /// The decoded rows could not be assembled into a batch (names the topic).
    #[error("{0}")]
    Batch(String),
    /// The Parquet writer thread ended before the decoder did (its own error comes first).
    #[error("the Parquet writer {0}")]
    Writer(&'static str),
    /// A topic that has messages cannot be decoded, and `--undecodable fail` (the default) is in
    /// force. `others` are the other undecodable topics seen so far. (`cause` is shown in the
    /// message, not as a source, so that printers of error chains show it once.)
    #[error(
        "{cause}\n  to ingest the rest, pass --undecodable skip (leaves such topics out and lists them in \
         inventory.parquet) or --undecodable raw (keeps their messages' bytes){}",
        also(others)
    )]
    Undecodable {
        cause: Box<IngestError>,
        others: Vec<String>,
    },
    #[error("cannot start the worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

/// A read stopped by ingest's own sink gives back ingest's error, as the sink raised it.
impl From<ReadError> for IngestError {
    fn from(e: ReadError) -> Self {
        match e.into_sink_error::<IngestError>() {
            Ok(own) => own,
            Err(read) => IngestError::Read(read),
        }
    }
}

impl From<IngestError> for ReadError {
    fn from(e: IngestError) -> Self {
        match e {
            IngestError::Read(read) => read,
            other => ReadError::sink(other),
        }
    }
}

/// The other undecodable topics, for the refusal's message.
fn also(others: &[String]) -> String {
    if others.is_empty() {
        String::new()
    } else {
        format!("; also undecodable: {}", others.join(", "))
    }
}
