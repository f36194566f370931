//! lfdpipe-ingest: recordings decoded straight into Arrow.
//!
//! - [`decode`]: message bytes (ROS 1 wire format, CDR, JSON, protobuf) into Arrow columns;
//! - [`export`] and [`run`]: one Parquet table per topic and an inventory, recordings in parallel;
//! - [`trajectory`]: a map file's topics aligned onto one frame grid: frames and episodes.
//!
//! Reading the recordings is `lfdpipe-formats`' job, the tables' schemas `lfdpipe-table`'s.
//! Must never depend on the pipeline, the algorithms or burn, and never changes process-wide
//! settings (the allocator's, the global thread pool's): its caller decides those.

pub mod decode;
mod error;
pub mod export;
mod float_chunks;
pub mod run;
mod table_writer;
pub mod trajectory;

pub use error::IngestError;

/// Results of ingest.
pub type Result<T, E = IngestError> = std::result::Result<T, E>;
