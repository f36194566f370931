//! The thesis' experiment protocols: worlds (`sim`) and algorithms (`algo`) combined into rows
//! of results. Pure, like both: no files; stages write what these return.

pub mod bc;
pub mod dbsoc;
mod error;
pub mod irl_eval;
pub mod irl_predict;
pub mod irlf;
pub mod reward_grid;
pub mod rlt;
pub mod social_gbr;
pub mod social_split;
pub mod taco;
pub mod taco_offline;

pub use error::{ExperimentError, Result};
