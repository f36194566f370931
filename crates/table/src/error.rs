use std::path::PathBuf;

/// Errors of the table layer. Each names the file (and column) it is about.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a readable Parquet file: {source}")]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: {source}")]
    Arrow {
        path: PathBuf,
        source: arrow::error::ArrowError,
    },
    #[error("{path}: table `{table}`: missing required column `{column}` (expected {expected})")]
    MissingColumn {
        path: PathBuf,
        table: &'static str,
        column: String,
        expected: String,
    },
    #[error("{path}: table `{table}`: column `{column}`: expected {expected}, found {found}")]
    WrongType {
        path: PathBuf,
        table: &'static str,
        column: String,
        expected: String,
        found: String,
    },
    #[error("{path}: table `{table}`: unexpected column `{column}` ({found}); {hint}")]
    UnexpectedColumn {
        path: PathBuf,
        table: &'static str,
        column: String,
        found: String,
        hint: &'static str,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// Statistics asked of what is not there or holds no numbers; the message names the files.
    #[error("{message}")]
    Stats { message: String },
    /// An episode's row range does not hold that episode's frames.
    #[error("{path} episode {episode}: its frames {from}..{to} are not in frames.parquet; were the two tables written together?")]
    EpisodeFrames {
        path: PathBuf,
        episode: i64,
        from: i64,
        to: i64,
    },
}
