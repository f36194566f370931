//! ROS 2 bag folders, as `ros2 bag record` leaves them: `NAME/metadata.yaml` and one storage
//! file, `NAME/NAME_0.db3` (SQLite, rosbag2 schema 4: with `message_definitions`, so custom
//! types decode without installed packages) or `NAME/NAME_0.mcap`.
//!
//! The folder is built under a temporary name beside its target and renamed when complete.

use super::mcap::McapWriter;
use super::types::{definition_bundle, ros2_name, Dialect};
use super::{cdr, disk_bytes, RecordError, RecordingWriter, Tally, Value, Written};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// The storage plugin of a bag folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    Sqlite3,
    Mcap,
}

impl Storage {
    fn identifier(self) -> &'static str {
        match self {
            Storage::Sqlite3 => "sqlite3",
            Storage::Mcap => "mcap",
        }
    }
    fn extension(self) -> &'static str {
        match self {
            Storage::Sqlite3 => "db3",
            Storage::Mcap => "mcap",
        }
    }
}

/// rosbag2's metadata version 8 (Iron and later read it): per-topic `type_description_hash`,
/// `offered_qos_profiles` as a YAML string, `ros_distro`.
const METADATA_VERSION: u32 = 8;
/// The distribution whose standard definitions ours match (Header, geometry_msgs).
const ROS_DISTRO: &str = "jazzy";

const SQLITE_SCHEMA: &str = "
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL,
  encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
";

/// A folder that removes itself unless kept.
struct TempFolder {
    path: PathBuf,
    keep: bool,
}

impl Drop for TempFolder {
    fn drop(&mut self) {
        if !self.keep {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

enum Store {
    Sqlite3 {
        conn: rusqlite::Connection,
        defined: HashSet<String>,
    },
    Mcap(Box<McapWriter>),
}

pub struct Ros2BagWriter {
    target: PathBuf,
    tmp: TempFolder,
    storage: Storage,
    file_name: String,
    store: Store,
    tally: Tally,
}

impl Ros2BagWriter {
    pub fn create(target: &Path, storage: Storage) -> Result<Self, RecordError> {
        let at = |e: &dyn std::fmt::Display| RecordError::at(target, e);
        let stem = target
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .ok_or_else(|| at(&"a bag folder needs a name"))?;
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| at(&e))?;
        }
        let tmp = TempFolder {
            path: lfdpipe_fsx::temp_path_for(target),
            keep: false,
        };
        std::fs::create_dir(&tmp.path).map_err(|e| RecordError::io(&tmp.path, e))?;
        let file_name = format!("{stem}_0.{}", storage.extension());
        let file = tmp.path.join(&file_name);
        let store = match storage {
            Storage::Mcap => Store::Mcap(Box::new(McapWriter::create(&file)?)),
            Storage::Sqlite3 => {
                let sql = |e: rusqlite::Error| RecordError::sqlite(&file, e);
                let conn = rusqlite::Connection::open(&file).map_err(sql)?;
                conn.execute_batch(SQLITE_SCHEMA).map_err(sql)?;
                conn.execute(
                    "INSERT INTO schema(schema_version, ros_distro) VALUES (4, ?1)",
                    [ROS_DISTRO],
                )
                .map_err(sql)?;
                // One transaction for the whole bag: a bag is complete or not there at all.
                conn.execute_batch("BEGIN").map_err(sql)?;
                Store::Sqlite3 {
                    conn,
                    defined: HashSet::new(),
                }
            }
        };
        Ok(Ros2BagWriter {
            target: target.to_path_buf(),
            tmp,
            storage,
            file_name,
            store,
            tally: Tally::default(),
        })
    }

    fn storage_path(&self) -> PathBuf {
        self.tmp.path.join(&self.file_name)
    }

    fn metadata_yaml(&self) -> String {
        let q = |s: &str| serde_json::Value::String(s.to_string()).to_string();
        let start = self.tally.first.unwrap_or(0);
        let duration = self.tally.last.unwrap_or(0) - start;
        let mut y = format!(
            "rosbag2_bagfile_information:\n  version: {METADATA_VERSION}\n  storage_identifier: {}\n  \
             duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  \
             message_count: {}\n  topics_with_message_count:\n",
            self.storage.identifier(),
            self.tally.messages
        );
        for (topic, ty, count) in &self.tally.topics {
            y.push_str(&format!(
                "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        \
                 offered_qos_profiles: \"\"\n        type_description_hash: \"\"\n      message_count: {count}\n",
                q(topic),
                q(&ros2_name(ty))
            ));
        }
        y.push_str(&format!(
            "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {file}\n  files:\n    \
             - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        \
             nanoseconds: {duration}\n      message_count: {}\n  custom_data: ~\n  ros_distro: {ROS_DISTRO}\n",
            self.tally.messages,
            file = q(&self.file_name)
        ));
        y
    }
}

impl RecordingWriter for Ros2BagWriter {
    fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<u32, RecordError> {
        let id = self.tally.add_topic(topic, type_name);
        let file = self.storage_path();
        match &mut self.store {
            Store::Mcap(w) => {
                w.add_topic(topic, type_name)?;
            }
            Store::Sqlite3 { conn, defined } => {
                let sql = |e: rusqlite::Error| RecordError::sqlite(&file, e);
                let name = ros2_name(type_name);
                if defined.insert(type_name.to_string()) {
                    let text = definition_bundle(type_name, Dialect::Ros2).map_err(|e| RecordError::at(&file, e))?;
                    conn.execute(
                        "INSERT INTO message_definitions(topic_type, encoding, encoded_message_definition, \
                         type_description_hash) VALUES (?1, 'ros2msg', ?2, '')",
                        [&name, &text],
                    )
                    .map_err(sql)?;
                }
                // rosbag2 numbers topics from 1.
                conn.execute(
                    "INSERT INTO topics(id, name, type, serialization_format, offered_qos_profiles, \
                     type_description_hash) VALUES (?1, ?2, ?3, 'cdr', '', '')",
                    rusqlite::params![id as i64 + 1, topic, name],
                )
                .map_err(sql)?;
            }
        }
        Ok(id)
    }

    fn write(&mut self, topic: u32, time_ns: i64, msg: &Value) -> Result<(), RecordError> {
        let file = self.storage_path();
        self.tally.count(&file, topic, time_ns)?;
        match &mut self.store {
            Store::Mcap(w) => w.write(topic, time_ns, msg),
            Store::Sqlite3 { conn, .. } => {
                let data = cdr::encode(msg).map_err(|e| RecordError::at(&file, e))?;
                let mut st = conn
                    .prepare_cached("INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)")
                    .map_err(|e| RecordError::at(&file, e))?;
                st.execute(rusqlite::params![topic as i64 + 1, time_ns, data])
                    .map_err(|e| RecordError::at(&file, e))?;
                Ok(())
            }
        }
    }

    fn finish(self: Box<Self>) -> Result<Written, RecordError> {
        let yaml = self.metadata_yaml();
        let file = self.storage_path();
        let Ros2BagWriter {
            target,
            mut tmp,
            store,
            tally,
            ..
        } = *self;
        match store {
            Store::Mcap(w) => {
                w.close()?;
            }
            Store::Sqlite3 { conn, .. } => {
                let sql = |e: rusqlite::Error| RecordError::sqlite(&file, e);
                conn.execute(
                    "INSERT INTO metadata(metadata_version, metadata) VALUES (?1, ?2)",
                    rusqlite::params![METADATA_VERSION, yaml],
                )
                .map_err(sql)?;
                conn.execute_batch("COMMIT").map_err(sql)?;
                conn.close().map_err(|(_, e)| sql(e))?;
            }
        }
        let meta = tmp.path.join("metadata.yaml");
        lfdpipe_fsx::write_atomic(&meta, yaml.as_bytes()).map_err(|e| RecordError::io(&meta, e))?;
        // A bag folder of an earlier run is replaced; anything else under the name is kept.
        if target.exists() {
            if !target.join("metadata.yaml").is_file() {
                return Err(RecordError::at(
                    &target,
                    "exists and is no ROS 2 bag folder; move it away or choose another --out",
                ));
            }
            std::fs::remove_dir_all(&target).map_err(|e| RecordError::io(&target, e))?;
        }
        std::fs::rename(&tmp.path, &target).map_err(|e| RecordError::io(&target, e))?;
        tmp.keep = true;
        Ok(Written {
            bytes: disk_bytes(&target),
            path: target,
            messages: tally.messages,
        })
    }
}
