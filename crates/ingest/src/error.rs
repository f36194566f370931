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
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Other(String),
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
