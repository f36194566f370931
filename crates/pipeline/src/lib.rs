//! Pipeline files, the stage DAG, the content-addressed cache and the runner. Knows no
//! algorithm: stage kinds come from a [`Registry`] that the caller fills.
//!
//! Must never depend on another lfdpipe crate but `lfdpipe-fsx`, nor on Arrow or burn: a
//! stage's error carries its own message, context and source, so no other crate's error type
//! is needed here.

mod dag;
mod digest;
mod error;
mod key;
mod load;
mod plan;
mod resolve;
mod runner;
mod spec;
mod stage;
mod statcache;
mod store;

pub use dag::Dag;
pub use error::PipelineError;
pub use load::load;
pub use runner::{plan, run, RunOptions, RunReport, StageReport, Status, STAGE_THREAD_PREFIX};
pub use spec::{Located, PipelineSpec, StageSpec};
pub use stage::{
    unknown_param, KindDoc, NoProgress, ParamDecl, ParamDefault, ParamType, Progress, Registry, Stage, StageContext,
    StageError, StageResultExt,
};
