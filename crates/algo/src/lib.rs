//! The learning algorithms of the thesis, pure: no files, no clocks, no global state. Inputs are
//! validated and errors returned as messages naming the parameter; nothing here panics on bad
//! input.
//!
//! Must never depend on another lfdpipe crate, on files, clocks or process-wide settings; burn
//! only behind the default-on `nn` feature.
//!
//! - [`mdp`]: finite MDPs, soft value iteration, forward passes, feature expectations.
//! - [`irl`]: maximum causal entropy IRL and IRL from failure (thesis chapter 3, Algorithm 1).
//! - [`nn`]: neural sub-policies (burn) and their behavioural cloning, for TACO (thesis §6.4).
//! - [`plan`]: RRT* (straight-line and POSQ steering, a cacheable sampling phase) and A*.
//! - [`rlt`]: RLT*, RLT*-NC and MMP: planner cost functions learned from demonstrated paths
//!   (thesis chapter 4).
//! - [`gbr`]: gradient-boosted regression trees (forust-ml), the GBR baseline of chapter 5.
//! - [`social`]: tracked people and the learners' inputs for social behaviour cloning (chapter 5).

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
