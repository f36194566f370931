//! Recordings → tables: sources (MCAP, ROS 1 bags, ROS 2 bags), message definitions and
//! decoders (ROS 1 wire format, CDR, JSON, protobuf), straight into Arrow.

pub mod decode;
mod error;
pub mod export;
mod float_chunks;
pub mod inspect;
pub mod msg;
pub mod recording;
pub mod run;
pub mod source;
mod table_writer;
pub mod trajectory;

pub use error::IngestError;
