//! Behaviour cloning on any trajectory dataset: regress the demonstrated action on each frame's
//! inputs (state and other numeric observations, a window of the last frames), with gradient-
//! boosted trees, an MLP or an LSTM. Pure, like the rest of the crate: rows in, a model and
//! numbers out; the dataset's columns and files are the caller's.
//!
//! - [`split`]: which episodes train, validate and test (seeded fractions or explicit lists).
//! - [`window`]: history windows within an episode, and their column names.
//! - [`standardize`]: per-element input standardisation from the training rows.
//! - [`metrics`]: MSE, MAE and R² per action element and overall.
//! - [`model`]: [`fit`] (gbr: forust per element; mlp: `nn`'s MLP with Adam; lstm: DBSoC's LSTM
//!   layers trained by its truncated-BPTT loop), early stopping on validation, and the fitted
//!   [`Model`], which predicts and saves to (and loads from) a JSON header plus files.

mod lstm;
mod metrics;
mod mlp;
mod model;
mod split;
mod standardize;
#[cfg(test)]
mod tests;
mod window;

pub use metrics::{scores, Score};
pub use model::{fit, gbr_file, CurvePoint, Files, FitConfig, Fitted, Model, ModelKind, Rows, WEIGHTS_FILE};
pub use split::{split_episodes, Split, SplitPlan};
pub use standardize::Standardizer;
pub use window::{lagged_name, window_names, windows};
