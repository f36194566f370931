//! Gradient-boosted regression trees (the thesis' GBR baseline, chapter 5) with forust-ml: one
//! squared-loss booster per output, fitted on a dense feature matrix.
//!
//! - [`params`]: the hyperparameters and their validation.
//! - [`features`]: the column-major feature matrix forust trains on, built from rows.
//! - [`regressor`]: fit, predict, and forust's own JSON format for a fitted model.

mod features;
mod flat;
mod params;
pub(crate) mod regressor;

pub use features::Features;
pub use params::GbrParams;
pub use regressor::mse;
pub use regressor::Regressor;
