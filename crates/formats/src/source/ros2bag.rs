//! ROS 2 bag folders: `metadata.yaml` plus `.db3` (SQLite) or `.mcap` storage files. Old
//! `.db3` bags carry no message definitions; the decoders then fall back to the bundled
//! standard ones.

use super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use serde::Deserialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(Deserialize)]
struct BagInfo {
    #[serde(default)]
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
}

/// Whether `dir` looks like a ROS 2 bag folder.
pub fn is_bag_dir(dir: &Path) -> bool {
    dir.is_dir() && dir.join("metadata.yaml").is_file()
}

/// The storage files of a bag folder, in order.
pub fn storage_files(dir: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let meta_path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&meta_path).map_err(|e| ReadError::Io {
        path: meta_path.clone(),
        source: e,
    })?;
    let meta: Metadata = serde_yaml_ng::from_str(&text).map_err(|e| ReadError::NotARecording {
        path: meta_path.clone(),
        what: format!("metadata.yaml does not describe a ROS 2 bag ({e})"),
    })?;
    let info = meta.rosbag2_bagfile_information;
    let mut files: Vec<PathBuf> = info.relative_file_paths.iter().map(|f| dir.join(f)).collect();
    if files.is_empty() {
        let ext = if info.storage_identifier == "mcap" {
            "mcap"
        } else {
            "db3"
        };
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| ReadError::Io {
                path: dir.to_path_buf(),
                source: e,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == ext))
            .collect();
        found.sort();
        files = found;
    }
    if let Some(missing) = files.iter().find(|f| !f.is_file()) {
        return Err(ReadError::NotARecording {
            path: missing.clone(),
            what: "a storage file named in metadata.yaml is missing".into(),
        });
    }
    Ok(files)
}

/// Stream every storage file of the bag folder.
pub fn read(dir: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let mut total = ReadReport::default();
    for (k, file) in storage_files(dir)?.iter().enumerate() {
        // Channel ids are per file: keep them apart across the files of one bag.
        let base = (k as u32) << 16;
        let mut remap = |ev: Event<'_>| -> Result<(), ReadError> {
            match ev {
                Event::Channel(c) => {
                    let mut c = c.clone();
                    c.id += base;
                    sink(Event::Channel(&c))
                }
                Event::Message(mut m) => {
                    m.channel += base;
                    sink(Event::Message(m))
                }
            }
        };
        let report = if file.extension().is_some_and(|e| e == "mcap") {
            super::mcap::read(file, opts, &mut remap)?
        } else {
            read_db3(file, opts, &mut remap)?
        };
        total.messages += report.messages;
        total.bytes += report.bytes;
        total.lost_messages += report.lost_messages;
        total.skipped.extend(report.skipped);
    }
    Ok(total)
}

// Long by design: one pass over the SQLite rows with its recover paths; split, the damage handling would be spread over several functions.
#[allow(clippy::too_many_lines)]
fn read_db3(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let corrupt = |what: String| ReadError::Corrupt {
        path: path.to_path_buf(),
        offset: 0,
        what,
    };
    let conn = rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| ReadError::NotARecording {
        path: path.to_path_buf(),
        what: format!("not an SQLite file ({e})"),
    })?;
    let has_table = |name: &str| -> bool {
        conn.query_row(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?1",
            [name],
            |_| Ok(()),
        )
        .is_ok()
    };
    if !has_table("topics") || !has_table("messages") {
        return Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "an SQLite file without rosbag2's topics and messages tables".into(),
        });
    }
    // Definitions by type, where the bag stores them (rosbag2 from Iron on).
    let mut definitions: HashMap<String, (String, Vec<u8>)> = HashMap::new();
    if has_table("message_definitions") {
        let mut st = conn
            .prepare("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")
            .map_err(|e| corrupt(format!("cannot read message_definitions: {e}")))?;
        let rows = st
            .query_map([], |r| {
                Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?))
            })
            .map_err(|e| corrupt(format!("cannot read message_definitions: {e}")))?;
        for row in rows.flatten() {
            definitions.insert(row.0, (row.1, row.2.into_bytes()));
        }
    }
    let mut st = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(|e| corrupt(format!("cannot read topics: {e}")))?;
    let topics: Vec<(i64, String, String, String)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .map_err(|e| corrupt(format!("cannot read topics: {e}")))?
        .collect::<Result<_, _>>()
        .map_err(|e| corrupt(format!("cannot read topics: {e}")))?;
    let mut ids = HashMap::new();
    for (id, name, ty, format) in topics {
        let (schema_encoding, schema) = match definitions.get(&ty) {
            Some((enc, def)) if enc == "ros2msg" => (enc.clone(), def.clone()),
            Some((enc, def)) => (enc.clone(), def.clone()),
            None => (String::new(), Vec::new()),
        };
        let encoding = if format == "cdr" {
            Encoding::Cdr
        } else {
            Encoding::Other(format)
        };
        let ch = Channel {
            id: (id as u32) & 0xffff,
            topic: name,
            type_name: ty,
            encoding,
            schema_encoding,
            schema,
            md5sum: None,
        };
        sink(Event::Channel(&ch))?;
        ids.insert(id, ch.id);
    }
    let mut report = ReadReport::default();
    let mut st = conn
        .prepare("SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| corrupt(format!("cannot read messages: {e}")))?;
    let mut rows = st
        .query([])
        .map_err(|e| corrupt(format!("cannot read messages: {e}")))?;
    loop {
        let row = match rows.next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) if opts.recover => {
                report
                    .skipped
                    .push(format!("SQLite stopped after {} message(s): {e}", report.messages));
                break;
            }
            Err(e) => return Err(corrupt(format!("after {} message(s): {e}", report.messages))),
        };
        let get = || -> rusqlite::Result<(i64, i64, i64, &[u8])> {
            Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get_ref(3)?.as_blob()?))
        };
        let (rowid, topic_id, t, data) = get().map_err(|e| corrupt(format!("bad message row: {e}")))?;
        let Some(&channel) = ids.get(&topic_id) else {
            if opts.recover {
                report.skipped.push(format!(
                    "message row {rowid} names topic id {topic_id}, which does not exist"
                ));
                continue;
            }
            return Err(corrupt(format!(
                "message row {rowid} names topic id {topic_id}, which does not exist"
            )));
        };
        sink(Event::Message(Message {
            channel,
            log_time: t,
            publish_time: t,
            data,
            offset: rowid as u64,
        }))?;
        report.messages += 1;
    }
    report.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(report)
}
