//! From tables to algorithm inputs: what the stage kinds learn from, read through the table
//! layer's dataset view and checked, with errors that name the file, the episode and the
//! column. No stage kind lives here, and no algorithm: each module turns one family of
//! tables into one algorithm's inputs (or, for `taco_model`, a trained model's files back
//! into its networks).

pub mod bc;
pub mod columns;
pub mod rlt;
pub mod social;
pub mod tabular;
pub mod taco;
pub mod taco_model;
