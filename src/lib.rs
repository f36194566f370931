//! lfdpipe: recorded robot demonstrations → Parquet trajectory tables → learned behaviour.
//!
//! Layers, each depending only on the ones below it (see README "Architecture"):
//! `cli` → `pipeline` → `stages` → `table` (+ later `ingest`, `sim`, `algo`, `report`).
//! `pipeline` knows no algorithm; `stages` are thin adapters; `table` is the data model.

pub mod cli;
pub mod fsx;
pub mod ingest;
pub mod pipeline;
pub mod stages;
pub mod table;
