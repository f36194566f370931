//! The data model: Arrow schemas of every table lfdpipe writes, Parquet read/write with
//! validation, column statistics, and the dataset view (frames + episodes, opened once).
//!
//! Must never depend on another lfdpipe crate but `lfdpipe-fsx`: the tables are the contract
//! between the layers, and they know nothing of recordings, algorithms or the pipeline.
//!
//! Everything is exported below by name, except [`tables`]: the catalogue of the tables' specs,
//! a namespace by design (`tables::frames()`, `tables::by_name("metrics")`).

mod dataset;
mod error;
mod frames;
mod gbr_features;
mod inspect;
pub mod lerobot;
mod mdp;
mod metrics;
mod parquet_io;
mod predictions;
mod segments;
mod spec;
mod stats;
pub mod tables;

pub use dataset::Dataset;
pub use error::TableError;
pub use frames::{episodes_batch, read_episodes, write_episodes, Episode, Frames, Label};
pub use gbr_features::{GbrFeatures, PARAMS_KEY as GBR_PARAMS_KEY};
pub use inspect::{inspect as inspect_table, is_parquet, ColumnInfo, Inspection};
pub use lfdpipe_fsx::iso8601_utc;
pub use mdp::{
    read_expectation_settings, read_expectations, read_features, read_initial, read_policy, read_steps,
    read_transitions, write_expectations, write_features, write_initial, write_policy, write_reward, write_steps,
    write_transitions, write_weights, ChainSettings, Expectation, FeatureRows, MdpInfo, Step, TransitionRows,
};
pub use metrics::{Column as MetricsColumn, Metrics, MetricsTable};
pub use parquet_io::{
    read_parquet, read_validated, validate_schema, with_schema_metadata, write_parquet, ParquetTable,
};
pub use predictions::Predictions;
pub use segments::Segments;
pub use spec::{f32_vector, same_shape, struct_of, timestamp_ns, type_name, utf8_list};
pub use spec::{ColumnSpec, ColumnType, Extra, TableSpec};
pub use stats::{quantile_sorted, table_stats, to_lerobot_json, ElementStats, Skipped, StatsAccumulator, QUANTILES};

/// Results of the table layer.
pub type Result<T, E = TableError> = std::result::Result<T, E>;
