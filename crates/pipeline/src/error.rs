use std::path::PathBuf;

/// Errors found before or while running a pipeline. Each names the file, stage or path involved.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The cause's text is part of the message (it is not a `source`, so a printer of the
    /// chain does not show it twice).
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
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
    /// Several errors of one pipeline file (or invocation), in the order a reader meets them:
    /// `--set` overrides first, then by line. Display is one error a line; [`PipelineError::errors`]
    /// gives them one by one.
    #[error("{}", many_text(.0))]
    Many(Vec<PipelineError>),
}

fn many_text(errors: &[PipelineError]) -> String {
    errors.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n")
}

impl PipelineError {
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        PipelineError::Io {
            path: path.into(),
            error,
        }
    }

    /// The single errors this one stands for: itself, or each of [`PipelineError::Many`].
    pub fn errors(&self) -> Vec<&PipelineError> {
        match self {
            PipelineError::Many(all) => all.iter().flat_map(|e| e.errors()).collect(),
            one => vec![one],
        }
    }

    /// The single errors this one stands for, owned.
    pub fn into_errors(self) -> Vec<PipelineError> {
        match self {
            PipelineError::Many(all) => all.into_iter().flat_map(|e| e.into_errors()).collect(),
            one => vec![one],
        }
    }

    /// The line of the pipeline file the error points at, if any.
    pub fn line(&self) -> Option<usize> {
        match self {
            PipelineError::Parse { line, .. } | PipelineError::Stage { line, .. } => Some(*line),
            _ => None,
        }
    }

    /// One error from several: `Ok` when there are none, the error itself when there is one,
    /// [`PipelineError::Many`] (flattened) otherwise.
    pub fn collect(errors: Vec<PipelineError>) -> Result<(), PipelineError> {
        let mut flat: Vec<PipelineError> = Vec::new();
        for e in errors {
            match e {
                PipelineError::Many(inner) => flat.extend(inner),
                one => flat.push(one),
            }
        }
        match flat.len() {
            0 => Ok(()),
            1 => Err(flat.remove(0)),
            _ => Err(PipelineError::Many(flat)),
        }
    }
}
