//! ROS 2 messages in MCAP, as `ros2 bag record -s mcap` writes them: profile `ros2`, schemas
//! `pkg/msg/Type` in `ros2msg` encoding (the full definition bundle), channels in `cdr`, zstd
//! chunks, and the summary section with indexes and statistics (the `mcap` crate's writer).

use super::types::{definition_bundle, ros2_name, Dialect};
use super::{cdr, disk_bytes, RecordError, RecordingWriter, Tally, Value, Written};
use lfdpipe_fsx::AtomicFile;
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub struct McapWriter {
    path: PathBuf,
    writer: ::mcap::Writer<BufWriter<AtomicFile>>,
    schemas: HashMap<String, u16>,
    channels: Vec<u16>,
    sequences: Vec<u32>,
    pub(super) tally: Tally,
}

impl McapWriter {
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let file = AtomicFile::create(path).map_err(|e| RecordError::io(path, e))?;
        let writer = ::mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("lfdpipe ", env!("CARGO_PKG_VERSION")))
            .compression(Some(::mcap::Compression::Zstd))
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| RecordError::at(path, e))?;
        Ok(McapWriter {
            path: path.to_path_buf(),
            writer,
            schemas: HashMap::new(),
            channels: Vec::new(),
            sequences: Vec::new(),
            tally: Tally::default(),
        })
    }

    /// Completes the file and moves it into place; returns its tally.
    pub fn close(mut self) -> Result<(PathBuf, Tally), RecordError> {
        let path = self.path.clone();
        self.writer.finish().map_err(|e| RecordError::at(&path, e))?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| RecordError::at(&path, e.into_error()))?;
        file.commit().map_err(|e| RecordError::io(&path, e))?;
        Ok((path, self.tally))
    }
}

impl RecordingWriter for McapWriter {
    fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<u32, RecordError> {
        let schema = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let text = definition_bundle(type_name, Dialect::Ros2).map_err(|e| RecordError::at(&self.path, e))?;
                let id = self
                    .writer
                    .add_schema(&ros2_name(type_name), "ros2msg", text.as_bytes())
                    .map_err(|e| RecordError::at(&self.path, e))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        // rosbag2 gives every channel its QoS; empty means "the defaults" to its player.
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let channel = self
            .writer
            .add_channel(schema, topic, "cdr", &metadata)
            .map_err(|e| RecordError::at(&self.path, e))?;
        self.channels.push(channel);
        self.sequences.push(0);
        Ok(self.tally.add_topic(topic, type_name))
    }

    fn write(&mut self, topic: u32, time_ns: i64, msg: &Value) -> Result<(), RecordError> {
        self.tally.count(&self.path, topic, time_ns)?;
        let (Some(&channel_id), Ok(time)) = (self.channels.get(topic as usize), u64::try_from(time_ns)) else {
            return Err(RecordError::at(&self.path, format!("time {time_ns} ns is before 1970")));
        };
        let data = cdr::encode(msg).map_err(|e| RecordError::at(&self.path, e))?;
        let seq = &mut self.sequences[topic as usize];
        *seq = seq.wrapping_add(1);
        let header = ::mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| RecordError::at(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<Written, RecordError> {
        let (path, tally) = self.close()?;
        Ok(Written {
            bytes: disk_bytes(&path),
            path,
            messages: tally.messages,
        })
    }
}
