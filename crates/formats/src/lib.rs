//! lfdpipe-formats: robot recordings as bytes and records, without Arrow.
//!
//! - the readers ([`read_mcap`], [`read_ros1_bag`], [`read_ros2_bag`], and [`read_recording`]
//!   for any of them), each streaming [`Event`]s (channels and messages) to a [`Sink`] and
//!   surviving damage under [`ReadOptions::recover`]; the MCAP and ROS 1 readers also read bytes
//!   in memory ([`read_mcap_bytes`], [`read_ros1_bag_bytes`]);
//! - which [`Format`] a path is ([`detect`]), its files, size and content hash;
//! - [`inspect_recording`]: topics, types, counts and time ranges without decoding;
//! - `.msg` definitions (ROS 1 and ROS 2, [`parse_bundle`]) and the bundled standard ones;
//! - [`WireCursor`]: the ROS 1 wire format's and CDR's primitives, for the decoders above;
//! - the writers ([`create_writer`] for a [`WriteFormat`], [`BagWriter`]) that `synth` and the
//!   tests use.
//!
//! Must never depend on Arrow, Parquet, burn or any other lfdpipe crate but `lfdpipe-fsx`: the
//! readers' fuzz targets build this crate alone.

mod error;
mod inspect;
mod msg;
mod record;
mod recording;
mod source;
mod wire;

pub use error::ReadError;
pub use inspect::{inspect_recording, RecordingInfo, TopicInfo};
pub use msg::{parse_bundle, standard_definition, ArrayKind, Dialect, FieldDef, MsgDef, Prim, Registry, TypeRef};
pub use record::{
    create as create_writer, disk_bytes, Format as WriteFormat, RecordError, RecordingWriter, Tally, Value, Written,
};
pub use recording::{detect, digest, files_of, read as read_recording, size_of, Format};
pub use source::mcap::{read as read_mcap, read_bytes as read_mcap_bytes};
pub use source::ros1bag::{
    read as read_ros1_bag, read_bytes as read_ros1_bag_bytes, BagWriter, Compression, DEFAULT_CHUNK_BYTES,
};
pub use source::ros2bag::{is_bag_dir, read as read_ros2_bag};
pub use source::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
pub use wire::Cursor as WireCursor;

/// Results of reading recordings.
pub type Result<T, E = ReadError> = std::result::Result<T, E>;
