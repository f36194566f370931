//! The learning algorithms of the thesis, pure: no files, no clocks, no global state. Inputs are
//! validated and errors returned as an [`AlgoError`] whose variant says what went wrong (a
//! setting out of range, data that does not fit, a search that found nothing, weights that do
//! not fit, …) and whose message names the parameter; nothing here panics on bad input.
//!
//! Must never depend on another lfdpipe crate, on files, clocks or process-wide settings; burn
//! only behind the default-on `nn` feature.
//!
//! The API is one namespace per algorithm family, below; each lists its items with `pub use` and
//! keeps its parts private (`taco::train`, not `taco::train::train`), so what a caller may use
//! is what the namespace's list says. Families share words (`irl::Method`, `rlt::Method`;
//! `taco::Demo`, `rlt::Demo`), which is why they are not flattened into one.
//!
//! - [`mdp`]: finite MDPs, soft value iteration, forward passes, feature expectations.
//! - [`irl`]: maximum causal entropy IRL and IRL from failure (thesis chapter 3, Algorithm 1).
//! - [`nn`]: neural sub-policies (burn) and their behavioural cloning, for TACO (thesis §6.4).
//! - [`plan`]: RRT* (straight-line and POSQ steering, a cacheable sampling phase) and A*.
//! - [`rlt`]: RLT*, RLT*-NC and MMP: planner cost functions learned from demonstrated paths
//!   (thesis chapter 4).
//! - [`gbr`]: gradient-boosted regression trees (forust-ml), the GBR baseline of chapter 5.
//! - [`social`]: tracked people and the learners' inputs for social behaviour cloning (chapter 5).
//! - [`cloning`]: behaviour cloning on any trajectory dataset (gbr, mlp or lstm regressors of the
//!   action on windows of the observations), with splits, standardisation and metrics.

#[cfg(feature = "nn")]
pub mod cloning;
mod error;
pub mod estimate;
pub mod gbr;
pub mod irl;
pub mod mdp;
#[cfg(feature = "nn")]
pub mod nn;
pub mod plan;
pub mod rlt;
pub mod social;
pub mod taco;
#[cfg(test)]
pub(crate) mod testing;

pub use error::AlgoError;

/// Results of the algorithms.
pub type Result<T, E = AlgoError> = std::result::Result<T, E>;
