//! Recording sources. Each streams its content as [`Event`]s to a sink, never holding the
//! whole recording in memory: channels as they are declared, messages in recording order.

pub mod mcap;
pub mod ros1bag;
pub mod ros2bag;

use crate::ReadError;

/// How a channel's message bytes are encoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 serialization.
    Ros1,
    /// ROS 2 CDR (XCDR1, little or big endian as its header says).
    Cdr,
    Json,
    Protobuf,
    Other(String),
}

/// A topic of a recording, with the definition its messages are decoded with.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Unique within the recording.
    pub id: u32,
    pub topic: String,
    /// e.g. `geometry_msgs/Twist` (ROS 1) or `geometry_msgs/msg/Twist` (ROS 2).
    pub type_name: String,
    pub encoding: Encoding,
    /// `ros1msg`, `ros2msg`, `protobuf`, `jsonschema`, or empty when the recording carries none.
    pub schema_encoding: String,
    /// The definition text (or bytes: a protobuf FileDescriptorSet).
    pub schema: Vec<u8>,
    /// ROS 1 md5sum of the definition, where known.
    pub md5sum: Option<String>,
}

/// One message, borrowed from the source's buffer.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    pub channel: u32,
    /// Nanoseconds since the Unix epoch.
    pub log_time: i64,
    pub publish_time: i64,
    pub data: &'a [u8],
    /// Byte offset in the file of the record holding the message (for error messages).
    pub offset: u64,
}

#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    Channel(&'a Channel),
    Message(Message<'a>),
}

/// What a read found, besides the messages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadReport {
    pub messages: u64,
    pub bytes: u64,
    /// Problems skipped under `recover` (truncation, corrupt chunks), in words.
    pub skipped: Vec<String>,
    /// Messages lost to skipped problems, where countable.
    pub lost_messages: u64,
}

/// How to treat damage.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Keep going past truncation and corrupt records, reporting what was skipped.
    pub recover: bool,
}

/// A sink for events; returning an error stops the read.
pub type Sink<'s> = dyn FnMut(Event<'_>) -> Result<(), ReadError> + 's;
