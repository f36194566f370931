//! ROS 1 bags, through the format's own bag writer ([`crate::source::ros1bag::BagWriter`], which
//! the ROS 1 tests and benchmarks use too): ROS 1 type names, definitions and md5sums from
//! [`super::types`], lz4 chunks.

use super::types::{definition_bundle, ros1_md5, Dialect};
use super::{disk_bytes, ros1, RecordError, RecordingWriter, Tally, Value, Written};
use crate::source::ros1bag::{BagWriter, Compression, DEFAULT_CHUNK_BYTES};
use std::path::{Path, PathBuf};

pub struct Ros1Writer {
    path: PathBuf,
    bag: BagWriter,
    connections: Vec<u32>,
    tally: Tally,
}

impl Ros1Writer {
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let bag = BagWriter::create(path, Compression::Lz4, DEFAULT_CHUNK_BYTES).map_err(RecordError::Bag)?;
        Ok(Ros1Writer {
            path: path.to_path_buf(),
            bag,
            connections: Vec::new(),
            tally: Tally::default(),
        })
    }
}

impl RecordingWriter for Ros1Writer {
    fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<u32, RecordError> {
        let at = |e| RecordError::at(&self.path, e);
        let definition = definition_bundle(type_name, Dialect::Ros1).map_err(at)?;
        let md5 = ros1_md5(type_name).map_err(at)?;
        let conn = self.bag.add_connection(topic, type_name, &md5, &definition);
        self.connections.push(conn);
        Ok(self.tally.add_topic(topic, type_name))
    }

    fn write(&mut self, topic: u32, time_ns: i64, msg: &Value) -> Result<(), RecordError> {
        self.tally.count(&self.path, topic, time_ns)?;
        let data = ros1::encode(msg).map_err(|e| RecordError::at(&self.path, e))?;
        let conn = self.connections[topic as usize];
        self.bag.write(conn, time_ns, &data).map_err(RecordError::Bag)
    }

    fn finish(self: Box<Self>) -> Result<Written, RecordError> {
        let Ros1Writer { path, bag, tally, .. } = *self;
        bag.finish().map_err(RecordError::Bag)?;
        Ok(Written {
            bytes: disk_bytes(&path),
            path,
            messages: tally.messages,
        })
    }
}
