//! Pipeline files, the stage DAG, the content-addressed cache and the runner. Knows no
//! algorithm: stage kinds come from a [`Registry`] that the caller fills.
//!
//! Must never depend on another lfdpipe crate but `lfdpipe-fsx`, nor on Arrow or burn: a
//! stage's error carries its own message, context and source, so no other crate's error type
//! is needed here.

pub mod dag;
pub mod digest;
mod error;
pub mod key;
pub mod plan;
pub mod resolve;
pub mod runner;
pub mod spec;
pub mod stage;
pub mod statcache;
pub mod store;

pub use error::PipelineError;
pub use spec::{PipelineSpec, StageSpec};
pub use stage::{Registry, Stage, StageContext, StageError};
