//! Recordings → tables: sources (MCAP, ROS 1 bags, ROS 2 bags), message definitions and
//! decoders (ROS 1 wire format, CDR, JSON, protobuf), straight into Arrow.

pub mod decode;
mod error;
pub mod msg;
pub mod source;

pub use error::IngestError;
