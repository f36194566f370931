//! lfdpipe-formats: robot recordings as bytes and records, without Arrow.
//!
//! - [`source`]: the readers (MCAP, ROS 1 bags, ROS 2 bag folders), each streaming channels and
//!   messages to a sink, surviving damage under `recover`;
//! - [`recording`]: which format a path is, opening and hashing it;
//! - [`inspect`]: topics, types, counts and time ranges without decoding;
//! - [`msg`]: `.msg` definitions (ROS 1 and ROS 2) and the bundled standard ones;
//! - [`wire`]: the ROS 1 wire format's and CDR's primitives, for the decoders above this crate;
//! - [`record`]: the writers (MCAP, ROS 1 bags, ROS 2 bag folders) that `synth` and the tests use.
//!
//! Must never depend on Arrow, Parquet, burn or any other lfdpipe crate but `lfdpipe-fsx`: the
//! readers' fuzz targets build this crate alone.

mod error;
pub mod inspect;
pub mod msg;
pub mod record;
pub mod recording;
pub mod source;
pub mod wire;

pub use error::ReadError;

/// Results of reading recordings.
pub type Result<T, E = ReadError> = std::result::Result<T, E>;
