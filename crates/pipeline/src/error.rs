use std::path::PathBuf;

/// Errors found before or while running a pipeline. Each names the file, stage or path involved.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}:{line}: stage `{stage}`: {message}")]
    Stage {
        file: PathBuf,
        line: usize,
        stage: String,
        message: String,
    },
    #[error("{file}: the stages form a cycle: {cycle}. A stage cannot depend, directly or through others, on its own outputs.")]
    Cycle { file: PathBuf, cycle: String },
    #[error("{0}")]
    Invalid(String),
}

impl PipelineError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        PipelineError::Io {
            path: path.into(),
            source,
        }
    }
}
