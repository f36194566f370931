//! The integration tests of the `lfdpipe` binary and of the layers working together, as one test
//! binary (one link instead of one per file): each module is one area, `common` their helpers.

// Tests unwrap: a panic is the test failing, with its message (clippy.toml allows it only in #[test] fns).
#![allow(clippy::unwrap_used)]

mod bc_peers;
mod bc_stages;
mod cli_read;
mod common;
mod dbsoc_stages;
mod gbr_peers;
mod ingest_damage;
mod ingest_peers;
mod ingest_undecodable;
mod irl_data_path;
mod irlf_stages;
mod lerobot_export;
mod mcap_conformance;
mod people_tracks;
mod pipeline_cache;
mod pipeline_errors;
mod python_peers;
mod rlt_recorded;
mod rlt_stages;
mod ros1bag_peers;
mod rosbag2_corpus;
mod social_recordings;
mod synth_recordings;
mod tables;
mod taco_offline;
mod taco_stages;
mod tf_lookups;
mod thesis_pipeline;
mod trajectories;
