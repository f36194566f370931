//! lfdpipe: recorded robot demonstrations → Parquet trajectory tables → learned behaviour.
//!
//! This crate is the top of the workspace: the stage kinds, the experiments of the thesis,
//! figures and the command line. The layers below it are crates of their own, so Cargo keeps
//! the layering (README "Architecture"):
//!
//! - `lfdpipe-fsx`: files written whole (temporary file and rename);
//! - `lfdpipe-formats`: MCAP, ROS 1 and ROS 2 bag readers and writers, `.msg` definitions;
//! - `lfdpipe-table`: the tables' Arrow schemas and validated Parquet I/O;
//! - `lfdpipe-ingest`: recordings decoded into tables and trajectories;
//! - `lfdpipe-algo`: the algorithms, pure (no files, clocks or process settings);
//! - `lfdpipe-sim`: the simulated worlds, and `synth`, their demonstrations as recordings;
//! - `lfdpipe-pipeline`: pipeline files, the DAG, the cache and the runner (no algorithm).
//!
//! Here: `cli` → `stages` (thin adapters, one file a kind) → `data` (tables into algorithm
//! inputs), `experiments` (the thesis' protocols over the worlds) and `report` (figures). `memory` holds
//! the one process-wide setting, which only this crate may change.

pub mod cli;
pub mod clock;
pub mod data;
pub mod experiments;
pub mod interrupt;
pub mod memory;
pub mod report;
pub mod stages;
