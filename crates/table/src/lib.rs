//! The data model: Arrow schemas of every table lfdpipe writes, Parquet read/write with
//! validation, column statistics, and the dataset view (frames + episodes, opened once).
//!
//! Must never depend on another lfdpipe crate but `lfdpipe-fsx`: the tables are the contract
//! between the layers, and they know nothing of recordings, algorithms or the pipeline.

mod dataset;
mod error;
pub mod frames;
pub mod gbr_features;
pub mod inspect;
pub mod mdp;
pub mod metrics;
pub mod parquet_io;
pub mod predictions;
pub mod segments;
pub mod spec;
pub mod stats;
pub mod tables;

pub use dataset::Dataset;
pub use error::TableError;
pub use frames::{read_episodes, write_episodes, Episode, Frames, Label};
pub use parquet_io::{read_parquet, read_validated, write_parquet, ParquetTable};
pub use spec::type_name;
pub use spec::{ColumnSpec, ColumnType, TableSpec};

/// Results of the table layer.
pub type Result<T, E = TableError> = std::result::Result<T, E>;
