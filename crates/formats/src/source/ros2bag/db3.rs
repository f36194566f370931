//! rosbag2's SQLite storage (`.db3`): a `topics` table, a `messages` table of (topic id,
//! timestamp, payload) and, from Iron on, `message_definitions`.

use super::super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use std::collections::HashMap;
use std::path::Path;

const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// Whether the first bytes of a file are an SQLite database's.
pub fn sniff(head: &[u8]) -> bool {
    head.starts_with(SQLITE_MAGIC)
}

fn corrupt(path: &Path, offset: u64, what: String) -> ReadError {
    ReadError::Corrupt {
        path: path.to_path_buf(),
        offset,
        what,
    }
}

/// Checks the 100-byte SQLite header against the file's length: an empty file and another
/// kind of file are errors (`Err`); one cut shorter than the pages its header counts is
/// described (`Ok(Some)`), an error unless the caller recovers. SQLite itself would call all
/// three "not a database" or "malformed".
fn check_header(path: &Path) -> Result<Option<(u64, String)>, ReadError> {
    use std::io::Read;
    let io = |e| ReadError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut header = Vec::with_capacity(100);
    file.take(100).read_to_end(&mut header).map_err(io)?;
    if len == 0 {
        return Err(corrupt(
            path,
            0,
            "the storage file is empty (0 bytes; its recorder stopped before writing it)".into(),
        ));
    }
    if !sniff(&header) {
        return Err(corrupt(
            path,
            0,
            "not an SQLite database (no `SQLite format 3` header)".into(),
        ));
    }
    if header.len() < 100 {
        return Ok(Some((
            len,
            format!("the SQLite header is cut short at {len} of 100 bytes"),
        )));
    }
    let be16 = |i: usize| u16::from_be_bytes([header[i], header[i + 1]]);
    let be32 = |i: usize| u32::from_be_bytes([header[i], header[i + 1], header[i + 2], header[i + 3]]);
    let page_size = match be16(16) {
        1 => 65536,
        n => u64::from(n),
    };
    // The page count is valid when the change counter matches `version-valid-for`.
    let pages = u64::from(be32(28));
    let promised = pages * page_size;
    if be32(24) == be32(92) && len < promised {
        return Ok(Some((
            len,
            format!("the SQLite file is cut short: {len} of the {promised} bytes its header counts"),
        )));
    }
    Ok(None)
}

/// Opens a storage file read-only. Without a write-ahead log holding data (a `-wal` file
/// beside it that is not empty), as immutable: SQLite then takes no locks and writes no
/// `-shm` index beside it, as for any file we only read.
fn open(path: &Path) -> Result<rusqlite::Connection, ReadError> {
    use rusqlite::OpenFlags;
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    let wal_has_data = std::fs::metadata(&wal).is_ok_and(|m| m.len() > 0);
    let opened = match path.to_str() {
        Some(p) if !wal_has_data => {
            let escaped = p.replace('%', "%25").replace('?', "%3f").replace('#', "%23");
            rusqlite::Connection::open_with_flags(
                format!("file:{escaped}?immutable=1"),
                flags | OpenFlags::SQLITE_OPEN_URI,
            )
        }
        _ => rusqlite::Connection::open_with_flags(path, flags),
    };
    opened.map_err(|e| corrupt(path, 0, format!("SQLite cannot open it ({e})")))
}

/// Streams one `.db3` file's topics and messages (in timestamp order) to `sink`.
pub fn read(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let cut = check_header(path)?;
    if let Some((at, what)) = &cut {
        if !opts.recover {
            return Err(corrupt(path, *at, what.clone()));
        }
    }
    let read = read_tables(path, opts, sink);
    let Some((at, what)) = cut else {
        return read;
    };
    // Under recover a file cut short is read as far as SQLite can.
    match read {
        Ok(mut report) => {
            let kept = format!(
                "{}: {what}; {} message(s) read from what is there",
                path.display(),
                report.messages
            );
            report.skipped.insert(0, kept);
            Ok(report)
        }
        Err(ReadError::Sink(e)) => Err(ReadError::Sink(e)),
        Err(ReadError::Corrupt { what: why, .. } | ReadError::NotARecording { what: why, .. }) => Err(corrupt(
            path,
            at,
            format!("{what}, and what is there does not read ({why})"),
        )),
        Err(e) => Err(e),
    }
}

fn read_tables(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let conn = open(path)?;
    let failed = |what: &str, e: rusqlite::Error| corrupt(path, 0, format!("cannot read {what}: {e}"));
    let has_table = |name: &str| -> Result<bool, ReadError> {
        match conn.query_row(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?1",
            [name],
            |_| Ok(()),
        ) {
            Ok(()) => Ok(true),
            Err(rusqlite::Error::QueryReturnedNoRows) => Ok(false),
            Err(e) => Err(failed("its schema", e)),
        }
    };
    if !has_table("topics")? || !has_table("messages")? {
        return Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "an SQLite file without rosbag2's topics and messages tables".into(),
        });
    }
    let definitions = if has_table("message_definitions")? {
        definitions(&conn).map_err(|e| failed("message_definitions", e))?
    } else {
        HashMap::new()
    };
    let ids = topics(&conn, &definitions, sink, &|e| failed("topics", e))?;
    let mut report = messages(&conn, path, &ids, opts, sink)?;
    report.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(report)
}

/// Definitions by type, where the bag stores them (rosbag2 from Iron on).
fn definitions(conn: &rusqlite::Connection) -> rusqlite::Result<HashMap<String, (String, Vec<u8>)>> {
    let mut st = conn.prepare("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")?;
    let rows = st.query_map([], |r| {
        Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?))
    })?;
    Ok(rows
        .flatten()
        .map(|(ty, enc, def)| (ty, (enc, def.into_bytes())))
        .collect())
}

/// Declares every topic to `sink`; returns topic id → channel id.
fn topics(
    conn: &rusqlite::Connection,
    definitions: &HashMap<String, (String, Vec<u8>)>,
    sink: &mut Sink,
    failed: &dyn Fn(rusqlite::Error) -> ReadError,
) -> Result<HashMap<i64, u32>, ReadError> {
    let mut st = conn
        .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
        .map_err(failed)?;
    let topics: Vec<(i64, String, String, String)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .map_err(failed)?
        .collect::<Result<_, _>>()
        .map_err(failed)?;
    let mut ids = HashMap::new();
    for (id, name, ty, format) in topics {
        let (schema_encoding, schema) = definitions.get(&ty).cloned().unwrap_or_default();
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
    Ok(ids)
}

/// Streams the messages table, with its recover paths.
fn messages(
    conn: &rusqlite::Connection,
    path: &Path,
    ids: &HashMap<i64, u32>,
    opts: ReadOptions,
    sink: &mut Sink,
) -> Result<ReadReport, ReadError> {
    let mut report = ReadReport::default();
    let mut st = conn
        .prepare("SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(|e| corrupt(path, 0, format!("cannot read messages: {e}")))?;
    let mut rows = st
        .query([])
        .map_err(|e| corrupt(path, 0, format!("cannot read messages: {e}")))?;
    loop {
        let row = match rows.next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) if opts.recover => {
                report.skipped.push(format!(
                    "{}: SQLite stopped after {} message(s): {e}",
                    path.display(),
                    report.messages
                ));
                break;
            }
            Err(e) => return Err(corrupt(path, 0, format!("after {} message(s): {e}", report.messages))),
        };
        let get = || -> rusqlite::Result<(i64, i64, i64, &[u8])> {
            Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get_ref(3)?.as_blob()?))
        };
        let (rowid, topic_id, t, data) = get().map_err(|e| corrupt(path, 0, format!("bad message row: {e}")))?;
        let Some(&channel) = ids.get(&topic_id) else {
            let what = format!("message row {rowid} names topic id {topic_id}, which does not exist");
            if opts.recover {
                report.skipped.push(format!("{}: {what}", path.display()));
                report.lost_messages += 1;
                continue;
            }
            return Err(corrupt(path, 0, what));
        };
        sink(Event::Message(Message {
            channel,
            log_time: t,
            publish_time: t,
            sequence: None,
            data,
            offset: rowid as u64,
        }))?;
        report.messages += 1;
    }
    Ok(report)
}
