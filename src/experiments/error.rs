//! The experiments' errors: their own checks of settings and data, and the algorithms' and
//! worlds' errors passed through with `?`.

use lfdpipe_algo::AlgoError;
use lfdpipe_sim::SimError;

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A setting is out of range or unknown (a method's name, a split fraction, a count).
    #[error("{0}")]
    Config(String),
    /// The data does not fit the experiment (lengths that disagree, too few demonstrations).
    #[error("{0}")]
    Input(String),
    /// An algorithm refused or failed.
    #[error(transparent)]
    Algo(#[from] AlgoError),
    /// A simulated world refused or failed.
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl ExperimentError {
    pub fn config(message: impl Into<String>) -> Self {
        ExperimentError::Config(message.into())
    }
    pub fn input(message: impl Into<String>) -> Self {
        ExperimentError::Input(message.into())
    }
}

/// Results of the experiments.
pub type Result<T, E = ExperimentError> = std::result::Result<T, E>;
