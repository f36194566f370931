//! The ROS 1 bag writer: indexed bags as `rosbag record` writes them (see the reader's docs in
//! the parent module for the layout).

use super::{op, BAG_HEADER_SPAN, MAGIC};
use crate::ReadError;
use lfdpipe_fsx::AtomicFile;
use std::collections::{BTreeMap, HashSet};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None,
    Bz2,
    /// The LZ4 frame format, as `roslz4` writes it: independent blocks, a content checksum,
    /// no block checksums and no content size (roslz4 rejects frames with either).
    Lz4,
}

impl Compression {
    /// The name in the chunk header.
    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Bz2 => "bz2",
            Compression::Lz4 => "lz4",
        }
    }

    pub(super) fn compress(self, data: &[u8]) -> io::Result<Vec<u8>> {
        match self {
            Compression::None => Ok(data.to_vec()),
            Compression::Bz2 => {
                // The smallest bz2 block (100 kB steps; ROS always takes 900 kB) that holds the
                // whole chunk, with room for bzip2's run-length step to grow it by a quarter:
                // the same compression, and a decoder allocates 4 bytes per block byte.
                let level = u32::try_from(data.len() / 80_000 + 1).unwrap_or(9).min(9);
                let level = bzip2::Compression::try_new(level).unwrap_or(bzip2::Compression::best());
                let mut enc = bzip2::write::BzEncoder::new(Vec::new(), level);
                enc.write_all(data)?;
                enc.finish()
            }
            Compression::Lz4 => {
                use lz4_flex::frame::{BlockMode, BlockSize, FrameEncoder, FrameInfo};
                let info = FrameInfo::new()
                    .block_size(BlockSize::Max1MB)
                    .block_mode(BlockMode::Independent)
                    .block_checksums(false)
                    .content_checksum(true)
                    .content_size(None);
                let mut enc = FrameEncoder::with_frame_info(info, Vec::new());
                enc.write_all(data)?;
                enc.finish().map_err(io::Error::other)
            }
        }
    }
}

struct Connection {
    topic: String,
    type_name: String,
    md5sum: String,
    definition: String,
}

/// The chunk being filled: its records, uncompressed, and the index entries for them.
#[derive(Default)]
struct OpenChunk {
    data: Vec<u8>,
    /// Connection → (time, offset of its message record in `data`), in write order.
    index: BTreeMap<u32, Vec<([u8; 8], u32)>>,
    /// Connections whose record is in `data`.
    declared: HashSet<u32>,
    start: i64,
    end: i64,
}

/// A written chunk, for its chunk info record.
struct ChunkInfo {
    pos: u64,
    start: i64,
    end: i64,
    counts: Vec<(u32, u32)>,
}

/// Writes an indexed ROS 1 bag (format 2.0), as `rosbag record` does: chunks holding
/// connection and message records, each followed by its index data, then the connection and
/// chunk info records, and finally the bag header rewritten to point at them.
///
/// The bag is written under a temporary name beside `path` and renamed on [`BagWriter::finish`],
/// so nothing half-written ever carries the real name. A writer dropped without `finish`
/// removes its temporary file.
pub struct BagWriter {
    path: PathBuf,
    out: BufWriter<AtomicFile>,
    pos: u64,
    compression: Compression,
    chunk_bytes: usize,
    connections: Vec<Connection>,
    chunk: OpenChunk,
    chunks: Vec<ChunkInfo>,
    /// Connections whose record some chunk holds.
    declared_ever: HashSet<u32>,
    /// Repeat a connection's record in every chunk that uses it (ROS writes it only in the
    /// first): then any chunk can be read alone, and losing one damaged chunk loses nothing
    /// but its own messages, even in a bag that was never indexed. Off only in tests, to
    /// write bags the way ROS does.
    pub(super) redeclare: bool,
}

impl BagWriter {
    /// Starts a bag at `path`; chunks are closed once they hold `chunk_bytes` uncompressed
    /// bytes ([`DEFAULT_CHUNK_BYTES`] is what ROS uses).
    pub fn create(path: impl AsRef<Path>, compression: Compression, chunk_bytes: usize) -> Result<Self, ReadError> {
        let path = path.as_ref().to_path_buf();
        let file = AtomicFile::create(&path).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        let mut writer = BagWriter {
            out: BufWriter::with_capacity(1 << 16, file),
            pos: 0,
            compression,
            chunk_bytes: chunk_bytes.max(1),
            connections: Vec::new(),
            chunk: OpenChunk::default(),
            chunks: Vec::new(),
            declared_ever: HashSet::new(),
            redeclare: true,
            path,
        };
        // A placeholder header of the final size: a writer killed before `finish` leaves an
        // unindexed bag in its temporary file, which `read` still reads.
        let header = bag_header_record(0, 0, 0).map_err(|e| writer.io(e))?;
        writer.put(MAGIC)?;
        writer.put(&header)?;
        Ok(writer)
    }

    /// Declares a connection and returns its id for [`BagWriter::write`]. Nothing is written
    /// until a message uses it, or until `finish` for one that none does.
    pub fn add_connection(&mut self, topic: &str, type_name: &str, md5sum: &str, definition: &str) -> u32 {
        self.connections.push(Connection {
            topic: topic.into(),
            type_name: type_name.into(),
            md5sum: md5sum.into(),
            definition: definition.into(),
        });
        // Four billion connections would need far more memory than any machine has.
        u32::try_from(self.connections.len() - 1).unwrap_or(u32::MAX)
    }

    /// Writes one serialized message at `time_ns` (nanoseconds since the epoch).
    pub fn write(&mut self, conn: u32, time_ns: i64, data: &[u8]) -> Result<(), ReadError> {
        let time = ros_time(time_ns).ok_or_else(|| {
            self.invalid(format!(
                "time {time_ns} ns is outside what a ROS 1 bag holds (1970 to 2106)"
            ))
        })?;
        if conn as usize >= self.connections.len() {
            return Err(self.invalid(format!("no connection {conn} was added")));
        }
        // A chunk holds at most 4 GiB: close the open one first if this would not fit.
        let max = u32::MAX as usize;
        if !self.chunk.data.is_empty() && self.chunk.data.len() + self.room_for(conn, data) > max {
            self.flush_chunk()?;
        }
        if self.room_for(conn, data) > max {
            return Err(self.invalid(format!(
                "a message of {} bytes does not fit in a ROS 1 bag chunk (at most 4 GiB)",
                data.len()
            )));
        }
        if self.must_declare(conn) {
            self.declare(conn).map_err(|e| self.io(e))?;
        }
        self.append_message(conn, time_ns, time, data).map_err(|e| self.io(e))?;
        if self.chunk.data.len() >= self.chunk_bytes {
            self.flush_chunk()?;
        }
        Ok(())
    }

    /// Closes the last chunk, writes the index and moves the bag to its real name.
    pub fn finish(mut self) -> Result<(), ReadError> {
        self.flush_chunk()?;
        let index_pos = self.pos;
        for id in 0..self.connections.len() {
            let (header, data) = self.connection_record(id as u32).map_err(|e| self.io(e))?;
            self.put(&header)?;
            self.put(&data)?;
        }
        for i in 0..self.chunks.len() {
            let record = self.chunk_info_record(i).map_err(|e| self.io(e))?;
            self.put(&record)?;
        }
        let counts = (u32::try_from(self.connections.len()), u32::try_from(self.chunks.len()));
        let (Ok(conn_count), Ok(chunk_count)) = counts else {
            return Err(self.invalid("more than 2³² connections or chunks".into()));
        };
        let header = bag_header_record(index_pos, conn_count, chunk_count).map_err(|e| self.io(e))?;
        let BagWriter { path, out, .. } = self;
        let io_err = |source| ReadError::Io {
            path: path.clone(),
            source,
        };
        let mut file = out.into_inner().map_err(|e| io_err(e.into_error()))?;
        file.file().seek(SeekFrom::Start(MAGIC.len() as u64)).map_err(io_err)?;
        file.write_all(&header).map_err(io_err)?;
        file.commit().map_err(io_err)
    }

    /// Whether the open chunk needs `conn`'s record before a message on it.
    fn must_declare(&self, conn: u32) -> bool {
        !self.chunk.declared.contains(&conn) && (self.redeclare || !self.declared_ever.contains(&conn))
    }

    /// An upper bound on the bytes a message adds to the open chunk, its connection record
    /// included.
    fn room_for(&self, conn: u32, data: &[u8]) -> usize {
        let declaration = match self.connections.get(conn as usize) {
            Some(c) if self.must_declare(conn) => {
                128 + 2 * c.topic.len() + c.type_name.len() + c.md5sum.len() + c.definition.len()
            }
            _ => 0,
        };
        64 + data.len() + declaration
    }

    fn io(&self, source: io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn invalid(&self, what: String) -> ReadError {
        self.io(io::Error::new(io::ErrorKind::InvalidInput, what))
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), ReadError> {
        self.out.write_all(bytes).map_err(|e| self.io(e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// A connection record: header (`op`, `conn`, `topic`) with its length and the data
    /// length, and the data (the connection header).
    fn connection_record(&self, id: u32) -> io::Result<(Vec<u8>, Vec<u8>)> {
        let c = self
            .connections
            .get(id as usize)
            .ok_or_else(|| io::Error::other("no such connection"))?;
        let data = fields_bytes(&[
            ("topic", c.topic.as_bytes()),
            ("type", c.type_name.as_bytes()),
            ("md5sum", c.md5sum.as_bytes()),
            ("message_definition", c.definition.as_bytes()),
        ])?;
        let mut head = Vec::new();
        put_record_head(
            &mut head,
            &[
                ("op", &[op::CONNECTION]),
                ("conn", &id.to_le_bytes()),
                ("topic", c.topic.as_bytes()),
            ],
            data.len(),
        )?;
        Ok((head, data))
    }

    fn declare(&mut self, conn: u32) -> io::Result<()> {
        let (head, data) = self.connection_record(conn)?;
        self.chunk.data.extend_from_slice(&head);
        self.chunk.data.extend_from_slice(&data);
        self.chunk.declared.insert(conn);
        self.declared_ever.insert(conn);
        Ok(())
    }

    fn append_message(&mut self, conn: u32, time_ns: i64, time: [u8; 8], data: &[u8]) -> io::Result<()> {
        let chunk = &mut self.chunk;
        let offset = u32::try_from(chunk.data.len()).map_err(|_| io::Error::other("chunk over 4 GiB"))?;
        put_record_head(
            &mut chunk.data,
            &[("op", &[op::MSG_DATA]), ("conn", &conn.to_le_bytes()), ("time", &time)],
            data.len(),
        )?;
        chunk.data.extend_from_slice(data);
        let first = chunk.index.is_empty();
        chunk.index.entry(conn).or_default().push((time, offset));
        chunk.start = if first { time_ns } else { chunk.start.min(time_ns) };
        chunk.end = if first { time_ns } else { chunk.end.max(time_ns) };
        Ok(())
    }

    /// Writes the open chunk and its index data records, if it holds any message.
    fn flush_chunk(&mut self) -> Result<(), ReadError> {
        let chunk = std::mem::take(&mut self.chunk);
        if chunk.index.is_empty() {
            return Ok(());
        }
        let pos = self.pos;
        let packed = self.compression.compress(&chunk.data).map_err(|e| self.io(e))?;
        let size = u32::try_from(chunk.data.len()).map_err(|_| self.invalid("chunk over 4 GiB".into()))?;
        let mut head = Vec::new();
        put_record_head(
            &mut head,
            &[
                ("op", &[op::CHUNK]),
                ("compression", self.compression.name().as_bytes()),
                ("size", &size.to_le_bytes()),
            ],
            packed.len(),
        )
        .map_err(|e| self.io(e))?;
        self.put(&head)?;
        self.put(&packed)?;
        let mut counts = Vec::with_capacity(chunk.index.len());
        for (conn, entries) in &chunk.index {
            let record = index_data_record(*conn, entries).map_err(|e| self.io(e))?;
            self.put(&record)?;
            counts.push((*conn, entries.len() as u32));
        }
        self.chunks.push(ChunkInfo {
            pos,
            start: chunk.start,
            end: chunk.end,
            counts,
        });
        Ok(())
    }

    fn chunk_info_record(&self, i: usize) -> io::Result<Vec<u8>> {
        let info = self.chunks.get(i).ok_or_else(|| io::Error::other("no such chunk"))?;
        let data: Vec<u8> = info
            .counts
            .iter()
            .flat_map(|(conn, count)| [conn.to_le_bytes(), count.to_le_bytes()])
            .flatten()
            .collect();
        let time = |ns| ros_time(ns).ok_or_else(|| io::Error::other("time out of range"));
        let mut record = Vec::new();
        put_record_head(
            &mut record,
            &[
                ("op", &[op::CHUNK_INFO]),
                ("ver", &1u32.to_le_bytes()),
                ("chunk_pos", &info.pos.to_le_bytes()),
                ("start_time", &time(info.start)?),
                ("end_time", &time(info.end)?),
                ("count", &(info.counts.len() as u32).to_le_bytes()),
            ],
            data.len(),
        )?;
        record.extend_from_slice(&data);
        Ok(record)
    }
}

/// One index data record (version 1): a connection's (time, offset in chunk) entries.
///
/// The header has exactly the fields `op`, `ver`, `conn` and `count`, always in this order:
/// rosbags reads index data headers as 47 fixed bytes, with the field positions it found in
/// the first one.
fn index_data_record(conn: u32, entries: &[([u8; 8], u32)]) -> io::Result<Vec<u8>> {
    let count = u32::try_from(entries.len()).map_err(|_| io::Error::other("index too long"))?;
    let mut record = Vec::new();
    put_record_head(
        &mut record,
        &[
            ("op", &[op::INDEX_DATA]),
            ("ver", &1u32.to_le_bytes()),
            ("conn", &conn.to_le_bytes()),
            ("count", &count.to_le_bytes()),
        ],
        entries.len() * 12,
    )?;
    for (time, offset) in entries {
        record.extend_from_slice(time);
        record.extend_from_slice(&offset.to_le_bytes());
    }
    Ok(record)
}

/// The bag header record, padded with spaces so that `header_len + data_len` is 4096 whatever
/// the values: `finish` rewrites it in place.
pub(super) fn bag_header_record(index_pos: u64, conn_count: u32, chunk_count: u32) -> io::Result<Vec<u8>> {
    let fields = fields_bytes(&[
        ("op", &[op::BAG_HEADER]),
        ("index_pos", &index_pos.to_le_bytes()),
        ("conn_count", &conn_count.to_le_bytes()),
        ("chunk_count", &chunk_count.to_le_bytes()),
    ])?;
    let pad = BAG_HEADER_SPAN.saturating_sub(fields.len());
    let mut record = Vec::with_capacity(8 + BAG_HEADER_SPAN);
    record.extend_from_slice(&len_u32(fields.len())?.to_le_bytes());
    record.extend_from_slice(&fields);
    record.extend_from_slice(&len_u32(pad)?.to_le_bytes());
    record.resize(record.len() + pad, b' ');
    Ok(record)
}

fn len_u32(n: usize) -> io::Result<u32> {
    u32::try_from(n).map_err(|_| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{n} bytes do not fit a ROS 1 bag length (at most 4 GiB)"),
        )
    })
}

/// Header fields `len:u32 name=value`, concatenated.
pub(super) fn fields_bytes(fields: &[(&str, &[u8])]) -> io::Result<Vec<u8>> {
    let mut out = Vec::new();
    for (name, value) in fields {
        out.extend_from_slice(&len_u32(name.len() + 1 + value.len())?.to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.push(b'=');
        out.extend_from_slice(value);
    }
    Ok(out)
}

/// Appends `header_len header data_len` to `out`; the caller appends the data.
pub(super) fn put_record_head(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data_len: usize) -> io::Result<()> {
    let header = fields_bytes(fields)?;
    out.extend_from_slice(&len_u32(header.len())?.to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&len_u32(data_len)?.to_le_bytes());
    Ok(())
}

/// Nanoseconds since the epoch as a ROS `time`; `None` outside 1970..2106.
pub(super) fn ros_time(ns: i64) -> Option<[u8; 8]> {
    let sec = u32::try_from(ns.div_euclid(1_000_000_000)).ok()?;
    let nsec = u32::try_from(ns.rem_euclid(1_000_000_000)).ok()?;
    let mut out = [0; 8];
    out[..4].copy_from_slice(&sec.to_le_bytes());
    out[4..].copy_from_slice(&nsec.to_le_bytes());
    Some(out)
}
