//! lfdpipe: recorded robot demonstrations → Parquet trajectory tables → learned behaviour.
//!
//! Layers, each depending only on the ones below it (see README "Architecture"):
//! `cli` → `pipeline` → `stages` → `table`, `ingest`, `synth` → `record`, `sim` (+ `algo`, pure, and later `report`).
//! `sim` is pure (no files); `synth` turns simulated episodes into recordings via `record`.
//! `pipeline` knows no algorithm; `stages` are thin adapters; `table` is the data model.

pub mod algo;
pub mod cli;
pub mod experiments;
pub mod fsx;
pub mod ingest;
pub mod memory;
pub mod pipeline;
pub mod record;
pub mod report;
pub mod sim;
pub mod stages;
pub mod synth;
pub mod table;
