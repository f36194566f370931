//! lfdpipe-ingest: recordings decoded straight into Arrow.
//!
//! - [`Decoder`]: message bytes (ROS 1 wire format, CDR, JSON, protobuf) into Arrow columns;
//! - [`ingest_all`] (over [`expand_inputs`]): one Parquet table per topic and an inventory,
//!   recordings in parallel;
//! - [`ingest_trajectories`]: a [`TrajectoryMap`]'s topics aligned onto one frame grid: frames and
//!   episodes.
//!
//! Reading the recordings is `lfdpipe-formats`' job, the tables' schemas `lfdpipe-table`'s.
//! Must never depend on the pipeline, the algorithms or burn, and never changes process-wide
//! settings (the allocator's, the global thread pool's): its caller decides those.

mod decode;
mod error;
mod export;
mod float_chunks;
mod raw;
mod run;
mod table_writer;
mod trajectory;

pub use decode::columns::Col as DecodeColumn;
pub use decode::plan::message as compile_message;
pub use decode::{ChannelDecoder, Decoder, DefinitionSource};
pub use error::IngestError;
pub use export::{ingest_recording, topic_file_stem, IngestOptions, Kept, RecordingSummary, TopicSummary, Undecodable};
pub use run::{expand_inputs, ingest_all, write_inventory, Input};
pub use trajectory::map::{
    Align, Clock, ExtraColumn, LabelSource, MapError, SketchSource, Source, Split, TopicField, TrajectoryMap,
    VectorPart,
};
pub use trajectory::{ingest_trajectories, tf_tree, LabelCounts, TfTree, Timings, TrajectorySummary, TreeLink};

/// Results of ingest.
pub type Result<T, E = IngestError> = std::result::Result<T, E>;
