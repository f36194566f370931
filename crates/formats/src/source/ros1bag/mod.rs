//! ROS 1 bag format 2.0: a streaming reader that survives damage, and an indexed writer.
//!
//! A bag is the line `#ROSBAG V2.0\n`, a bag header record padded to 4096 bytes (so that a
//! writer can rewrite it in place once it knows where the index is), then records. Every record
//! is `header_len:u32 header data_len:u32 data`; a header is a run of `len:u32 name=value`
//! fields, and its `op` field says what the record is. Messages live in chunk records (plain,
//! bz2 or lz4), each chunk followed by one index data record per connection in it; the index
//! section at the header's `index_pos` repeats every connection record and lists the chunks.
//!
//! The reader walks the records in file order and never needs the index. Labs have bags that
//! were never indexed (a recorder killed mid-run leaves `index_pos = 0`) and bags cut short by
//! a full disk or an interrupted copy, and those are the ones we most need to read; that is why
//! this is not the `rosbag` crate, which refuses the first and panics on the second. Memory is
//! bounded by one decompressed chunk, and no length read from the file is trusted before it
//! has been checked against what is left of the file.

use super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use lfdpipe_fsx::AtomicFile;
use rustc_hash::{FxHashMap, FxHashSet};
use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// What every bag version's first line starts with (1.2 bags differ only after it).
const MAGIC_STEM: &[u8] = b"#ROSBAG V";
/// `header_len + data_len` of the bag header record, as ROS writes it (`FILE_HEADER_LENGTH`).
const BAG_HEADER_SPAN: usize = 4096;
/// No real record header comes near this (they hold a few numbers and a topic name); a larger
/// length is damage, and must not become an allocation.
const MAX_RECORD_HEADER: u32 = 1 << 20;
/// A connection record's data is a second header holding the message definition: definitions
/// run to tens of KiB with all their dependencies, never to this.
const MAX_CONNECTION_DATA: u32 = 64 << 20;
/// Reserve at most this much before decompressing a chunk; past it the buffer grows only as
/// real output arrives, so a lying `size` field cannot make us allocate gigabytes up front.
const MAX_RESERVE: usize = 64 << 20;
/// Chunk size that `rosbag record` uses by default.
pub const DEFAULT_CHUNK_BYTES: usize = 768 * 1024;

/// Record types (the `op` header field).
mod op {
    pub const MSG_DATA: u8 = 0x02;
    pub const BAG_HEADER: u8 = 0x03;
    pub const INDEX_DATA: u8 = 0x04;
    pub const CHUNK: u8 = 0x05;
    pub const CHUNK_INFO: u8 = 0x06;
    pub const CONNECTION: u8 = 0x07;
}

// ---------------------------------------------------------------------------------------------
// Bytes and header fields
// ---------------------------------------------------------------------------------------------

fn take_u32(buf: &[u8]) -> Option<(u32, &[u8])> {
    let (head, rest) = buf.split_first_chunk::<4>()?;
    Some((u32::from_le_bytes(*head), rest))
}

fn take_bytes(buf: &[u8], n: usize) -> Option<(&[u8], &[u8])> {
    (n <= buf.len()).then(|| buf.split_at(n))
}

fn lossy(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Splits one `len:u32 name=value` field off the front of a header.
fn next_field(buf: &[u8]) -> Result<(&[u8], &[u8]), String> {
    let (len, rest) = take_u32(buf).ok_or_else(|| format!("{} stray byte(s) at the end of a header", buf.len()))?;
    take_bytes(rest, len as usize).ok_or_else(|| {
        format!(
            "a header field of {len} bytes overruns its header ({} byte(s) left)",
            rest.len()
        )
    })
}

fn split_eq(field: &[u8]) -> Option<(&[u8], &[u8])> {
    let i = field.iter().position(|&b| b == b'=')?;
    Some((field.get(..i)?, field.get(i + 1..)?))
}

/// A record header, checked once by [`Fields::parse`] so that lookups need not fail.
#[derive(Clone, Copy)]
struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn parse(buf: &'a [u8]) -> Result<Self, String> {
        let mut rest = buf;
        while !rest.is_empty() {
            let (field, tail) = next_field(rest)?;
            if split_eq(field).is_none() {
                return Err(format!("header field `{}` has no `=`", lossy(field)));
            }
            rest = tail;
        }
        Ok(Fields(buf))
    }

    fn iter(self) -> impl Iterator<Item = (&'a [u8], &'a [u8])> {
        let mut rest = self.0;
        std::iter::from_fn(move || {
            // The end of the header is not an error: stop before `next_field` formats one.
            if rest.is_empty() {
                return None;
            }
            let (field, tail) = next_field(rest).ok()?;
            rest = tail;
            split_eq(field)
        })
    }

    /// The value of `name`; the last one wins when a name repeats, as in ROS and rosbags.
    fn get(self, name: &str) -> Option<&'a [u8]> {
        self.lookup([name])[0]
    }

    /// The values of several names in one pass over the header (a message record's `op`,
    /// `conn` and `time`: four passes were a twentieth of ingest's decoding thread).
    fn lookup<const K: usize>(self, names: [&str; K]) -> [Option<&'a [u8]>; K] {
        let mut found = [None; K];
        for (n, v) in self.iter() {
            if let Some(k) = names.iter().position(|want| want.as_bytes() == n) {
                found[k] = Some(v);
            }
        }
        found
    }

    fn fixed<const N: usize>(self, name: &str) -> Result<[u8; N], String> {
        fixed_value(name, self.get(name))
    }

    fn op(self) -> Result<u8, String> {
        self.fixed::<1>("op").map(|[b]| b)
    }

    fn u32(self, name: &str) -> Result<u32, String> {
        self.fixed(name).map(u32::from_le_bytes)
    }

    fn u64(self, name: &str) -> Result<u64, String> {
        self.fixed(name).map(u64::from_le_bytes)
    }

    fn text(self, name: &str) -> Result<String, String> {
        self.get(name).map(lossy).ok_or_else(|| format!("no `{name}` field"))
    }
}

fn fixed_value<const N: usize>(name: &str, value: Option<&[u8]>) -> Result<[u8; N], String> {
    let value = value.ok_or_else(|| format!("no `{name}` field"))?;
    value
        .try_into()
        .map_err(|_| format!("field `{name}` has {} byte(s), expected {N}", value.len()))
}

/// A message record's connection and time, from its header values. The time (u32 seconds,
/// u32 nanoseconds) becomes nanoseconds since the epoch; it cannot overflow: at most
/// 2³² s · 10⁹ + 2³² ns, about half of `i64::MAX`.
fn conn_and_time(conn: Option<&[u8]>, time: Option<&[u8]>) -> Result<(u32, i64), String> {
    let conn = u32::from_le_bytes(fixed_value("conn", conn)?);
    let [s0, s1, s2, s3, n0, n1, n2, n3] = fixed_value::<8>("time", time)?;
    let sec = u32::from_le_bytes([s0, s1, s2, s3]);
    let nsec = u32::from_le_bytes([n0, n1, n2, n3]);
    Ok((conn, i64::from(sec) * 1_000_000_000 + i64::from(nsec)))
}

/// Splits one `header_len header data_len data` record off the front of a decompressed chunk:
/// (header, data, bytes used).
fn split_record(buf: &[u8]) -> Result<(&[u8], &[u8], usize), String> {
    let (hlen, rest) = take_u32(buf).ok_or("the record length is cut short")?;
    let (header, rest) = take_bytes(rest, hlen as usize).ok_or_else(|| {
        format!(
            "a record header of {hlen} bytes overruns the chunk ({} left)",
            rest.len()
        )
    })?;
    let (dlen, rest) = take_u32(rest).ok_or("the data length is cut short")?;
    let (data, _) = take_bytes(rest, dlen as usize)
        .ok_or_else(|| format!("record data of {dlen} bytes overruns the chunk ({} left)", rest.len()))?;
    Ok((header, data, 8 + header.len() + data.len()))
}

/// A connection record: its header (`conn`, `topic`) and its data, a second header with
/// `type`, `md5sum` and `message_definition`.
fn parse_connection(fields: Fields<'_>, data: &[u8]) -> Result<Channel, String> {
    let id = fields.u32("conn")?;
    let conn = Fields::parse(data).map_err(|e| format!("connection {id}: {e}"))?;
    let topic = fields
        .text("topic")
        .or_else(|_| conn.text("topic"))
        .map_err(|e| format!("connection {id}: {e}"))?;
    let type_name = conn
        .text("type")
        .map_err(|e| format!("connection {id} (`{topic}`): {e}"))?;
    Ok(Channel {
        id,
        topic,
        type_name,
        encoding: Encoding::Ros1,
        schema_encoding: "ros1msg".into(),
        schema: conn.get("message_definition").unwrap_or_default().to_vec(),
        md5sum: conn.get("md5sum").map(lossy),
    })
}

// ---------------------------------------------------------------------------------------------
// Reader
// ---------------------------------------------------------------------------------------------

/// Reads the bag at `path`, sending its connections and messages to `sink` in file order.
///
/// Each connection is sent once, before its first message, whether it is declared in a chunk,
/// in the index section, or both. A message's `log_time` and `publish_time` are both the
/// record's `time` (ROS 1 keeps only one), and its `offset` is that of the chunk holding it.
/// The report's `bytes` counts message data bytes.
///
/// Damage: a file that does not start like a bag is [`ReadError::NotARecording`]. A file cut
/// short is [`ReadError::Truncated`] at the start of the cut record, `complete` counting the
/// messages sent before it. A chunk that does not decompress to its stated size, or any record
/// that does not parse, is [`ReadError::Corrupt`]. With `opts.recover` the read goes on past
/// all of these, keeping every complete message (those in the readable part of a cut chunk
/// too), and notes what it skipped in the report. An error from the sink stops the read and is
/// returned as it is.
pub fn read(path: &Path, opts: ReadOptions, sink: &mut Sink<'_>) -> Result<ReadReport, ReadError> {
    let io_err = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(io_err)?;
    let len = file.metadata().map_err(io_err)?.len();
    let mut reader = BagReader {
        path,
        recover: opts.recover,
        sink,
        input: Input {
            r: BufReader::with_capacity(1 << 16, file),
            pos: 0,
            len,
        },
        report: ReadReport::default(),
        emitted: FxHashSet::default(),
        from_index: FxHashMap::default(),
        orphans: BTreeMap::new(),
        counting_lost: false,
        stopped: false,
        chunk: Vec::new(),
        index_pos: 0,
    };
    reader.run()?;
    Ok(reader.finish())
}

/// The file, with the offset we are at and its length, against which every length is checked.
struct Input {
    r: BufReader<File>,
    pos: u64,
    len: u64,
}

impl Input {
    fn left(&self) -> u64 {
        self.len.saturating_sub(self.pos)
    }

    fn read_exact(&mut self, buf: &mut [u8]) -> io::Result<()> {
        self.r.read_exact(buf)?;
        self.pos += buf.len() as u64;
        Ok(())
    }

    fn read_u32(&mut self) -> io::Result<u32> {
        let mut b = [0; 4];
        self.read_exact(&mut b)?;
        Ok(u32::from_le_bytes(b))
    }

    /// Reads `n` bytes into `buf`; callers check `n` against [`Input::left`] first.
    fn read_into(&mut self, n: u32, buf: &mut Vec<u8>) -> io::Result<()> {
        buf.clear();
        buf.resize(n as usize, 0);
        self.read_exact(buf)
    }

    /// Moves forward to `end`, keeping the read buffer where it can.
    fn skip_to(&mut self, end: u64) -> io::Result<()> {
        let delta = i64::try_from(end.saturating_sub(self.pos))
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "seek too far"))?;
        self.r.seek_relative(delta)?;
        self.pos += delta.unsigned_abs();
        Ok(())
    }

    /// The file's bytes `at..at + len` mapped into memory, for data read once in place; `None`
    /// where the map fails (the caller reads instead). Like any map of a file, one that
    /// another process truncates meanwhile faults rather than reading short: the same
    /// exposure as the recording's hash.
    fn map(&self, at: u64, len: u32) -> Option<MappedBytes> {
        const PAGE: u64 = 4096;
        let start = at - at % PAGE;
        let skip = (at - start) as usize;
        // SAFETY: the map is read-only and dropped before the reader returns; see above for
        // what a concurrent truncation does.
        let map = unsafe {
            memmap2::MmapOptions::new()
                .offset(start)
                .len(skip + len as usize)
                .populate()
                .map(self.r.get_ref())
        }
        .ok()?;
        Some(MappedBytes { map, skip })
    }

    fn seek_to(&mut self, pos: u64) -> io::Result<()> {
        self.r.seek(SeekFrom::Start(pos))?;
        self.pos = pos;
        Ok(())
    }
}

/// A mapped region of the file, starting `skip` bytes into the map (maps start on pages).
struct MappedBytes {
    map: memmap2::Mmap,
    skip: usize,
}

impl std::ops::Deref for MappedBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.map[self.skip..]
    }
}

/// A record whose header and data length have been read; the input is at its data, which may
/// extend past the end of a cut file.
struct Head {
    offset: u64,
    header: Vec<u8>,
    data_len: u32,
    data_at: u64,
}

impl Head {
    fn data_end(&self) -> u64 {
        self.data_at + u64::from(self.data_len)
    }
}

/// What reading the next record's head found.
enum HeadRead {
    End,
    Head(Head),
    Damage(Damage),
}

/// A problem that `recover` may skip.
enum Damage {
    Truncated { offset: u64, what: String },
    Corrupt { offset: u64, what: String },
}

struct BagReader<'a, 's> {
    path: &'a Path,
    recover: bool,
    sink: &'a mut Sink<'s>,
    input: Input,
    report: ReadReport,
    /// Connection ids already sent to the sink.
    emitted: FxHashSet<u32>,
    /// Connections read ahead from the index section: ROS declares a connection only in the
    /// first chunk that uses it, so if that chunk is damaged, later messages still find their
    /// connection here.
    from_index: FxHashMap<u32, Channel>,
    /// Messages whose connection nobody declared (recover only): id → (first offset, count).
    orphans: BTreeMap<u32, (u64, u64)>,
    /// Set after a damaged chunk is skipped: the index data records that follow it say how many
    /// messages it held.
    counting_lost: bool,
    /// Set when recover gives up on the rest of the file.
    stopped: bool,
    /// The decompressed chunk, reused from chunk to chunk.
    chunk: Vec<u8>,
    /// Where the bag header says the index section starts (0: never indexed).
    index_pos: u64,
}

impl BagReader<'_, '_> {
    fn io(&self, source: io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.to_path_buf(),
            source,
        }
    }

    fn run(&mut self) -> Result<(), ReadError> {
        if !self.magic()? {
            return Ok(());
        }
        self.bag_header()?;
        while !self.stopped {
            match self.next_head()? {
                Some(head) => self.record(head)?,
                None => break,
            }
        }
        // A file that ends cleanly between records but before the index the header promises
        // was cut short there: chunks may be missing, and that must not pass silently.
        if !self.stopped && self.index_pos > 0 && self.input.pos < self.index_pos {
            let what = format!(
                "the chunks (the bag header says its index starts at byte {})",
                self.index_pos
            );
            self.stop(Damage::Truncated {
                offset: self.input.pos,
                what,
            })?;
        }
        Ok(())
    }

    fn finish(mut self) -> ReadReport {
        for (conn, (offset, count)) in std::mem::take(&mut self.orphans) {
            self.report.skipped.push(format!(
                "byte {offset}: {count} message(s) on connection {conn}, which no readable \
                 connection record declares; skipped"
            ));
        }
        self.report
    }

    // --- damage -------------------------------------------------------------------------

    fn error(&self, damage: Damage) -> ReadError {
        let path = self.path.to_path_buf();
        match damage {
            Damage::Truncated { offset, .. } => ReadError::Truncated {
                path,
                offset,
                len: self.input.len,
                complete: self.report.messages,
            },
            Damage::Corrupt { offset, what } => ReadError::Corrupt { path, offset, what },
        }
    }

    fn note(&mut self, damage: &Damage, then: &str) {
        let note = match damage {
            Damage::Truncated { offset, what } => format!(
                "byte {offset}: the file ends (at byte {}) inside {what}; {then}",
                self.input.len
            ),
            Damage::Corrupt { offset, what } => format!("byte {offset}: {what}; {then}"),
        };
        self.report.skipped.push(note);
    }

    /// Damage the read can step over (the record's lengths are sound): an error, or under
    /// recover a note.
    fn skip(&mut self, damage: Damage) -> Result<(), ReadError> {
        if !self.recover {
            return Err(self.error(damage));
        }
        self.note(&damage, "skipped");
        Ok(())
    }

    /// Damage after which nothing more can be read: an error, or under recover a note and the
    /// end of the read.
    fn stop(&mut self, damage: Damage) -> Result<(), ReadError> {
        if !self.recover {
            return Err(self.error(damage));
        }
        let then = format!("the rest of the file ({} bytes) is skipped", self.input.left());
        self.note(&damage, &then);
        self.stopped = true;
        Ok(())
    }

    // --- file structure -----------------------------------------------------------------

    /// Checks the first line. `false`: cut inside it, noted under recover.
    fn magic(&mut self) -> Result<bool, ReadError> {
        let n = self.input.len.min(MAGIC.len() as u64) as usize;
        let mut got = vec![0; n];
        self.input.read_exact(&mut got).map_err(|e| self.io(e))?;
        if MAGIC.starts_with(&got) && !got.is_empty() {
            if got.len() == MAGIC.len() {
                return Ok(true);
            }
            let what = "the `#ROSBAG V2.0` line".to_string();
            self.stop(Damage::Truncated { offset: 0, what })?;
            return Ok(false);
        }
        let what = if got.is_empty() {
            "the file is empty".to_string()
        } else if let Some(version) = got.strip_prefix(MAGIC_STEM) {
            format!(
                "a ROS bag of version {}; lfdpipe reads version 2.0, the format of every ROS 1 \
                 release since 2010",
                lossy(version).trim_end()
            )
        } else {
            "it does not start with `#ROSBAG V2.0`".to_string()
        };
        Err(ReadError::NotARecording {
            path: self.path.to_path_buf(),
            what,
        })
    }

    /// Reads the bag header record. Its index position is only a hint: it lets a message find
    /// its connection when the chunk declaring it is damaged.
    fn bag_header(&mut self) -> Result<(), ReadError> {
        let offset = self.input.pos;
        let head = match self.read_head()? {
            HeadRead::Head(head) if head.data_end() <= self.input.len => head,
            HeadRead::Damage(damage) => return self.stop(damage),
            _ => {
                let what = "the bag header record".to_string();
                return self.stop(Damage::Truncated { offset, what });
            }
        };
        let parsed = Fields::parse(&head.header).and_then(|f| {
            match f.op()? {
                op::BAG_HEADER => {}
                other => return Err(format!("op 0x{other:02x} where the bag header (op 0x03) belongs")),
            }
            if let Some(enc) = f.get("encryptor").filter(|e| !e.is_empty()) {
                return Ok(Err(lossy(enc)));
            }
            Ok(Ok(f.u64("index_pos").unwrap_or(0)))
        });
        let data_end = head.data_end();
        match parsed {
            Ok(Ok(index_pos)) => {
                self.index_pos = index_pos;
                self.input.skip_to(data_end).map_err(|e| self.io(e))?;
                self.read_ahead_connections(index_pos, data_end)
            }
            Ok(Err(encryptor)) => Err(ReadError::NotARecording {
                path: self.path.to_path_buf(),
                what: format!(
                    "an encrypted ROS bag (encryptor `{encryptor}`); decrypt it first with \
                     `rosbag decrypt`"
                ),
            }),
            Err(what) => {
                let what = format!("bag header: {what}");
                self.skip(Damage::Corrupt { offset, what })?;
                self.input.skip_to(data_end).map_err(|e| self.io(e))
            }
        }
    }

    /// Reads the connection records at `index_pos`, if it points inside the file, then comes
    /// back to `resume`. Best effort: a damaged index is not this read's problem.
    fn read_ahead_connections(&mut self, index_pos: u64, resume: u64) -> Result<(), ReadError> {
        if index_pos < resume || index_pos >= self.input.len {
            return Ok(());
        }
        self.input.seek_to(index_pos).map_err(|e| self.io(e))?;
        let mut data = Vec::new();
        while let HeadRead::Head(head) = self.read_head()? {
            let Ok(fields) = Fields::parse(&head.header) else {
                break;
            };
            let usable = fields.op() == Ok(op::CONNECTION)
                && head.data_len <= MAX_CONNECTION_DATA
                && head.data_end() <= self.input.len;
            if !usable {
                break;
            }
            self.input.read_into(head.data_len, &mut data).map_err(|e| self.io(e))?;
            if let Ok(channel) = parse_connection(fields, &data) {
                self.from_index.entry(channel.id).or_insert(channel);
            }
        }
        self.input.seek_to(resume).map_err(|e| self.io(e))
    }

    /// Reads a record's header and data length, checking each length against the file.
    fn read_head(&mut self) -> Result<HeadRead, ReadError> {
        let offset = self.input.pos;
        let cut = |what: &str| {
            Ok(HeadRead::Damage(Damage::Truncated {
                offset,
                what: what.to_string(),
            }))
        };
        match self.input.left() {
            0 => return Ok(HeadRead::End),
            1..=3 => return cut("a record length"),
            _ => {}
        }
        let hlen = self.input.read_u32().map_err(|e| self.io(e))?;
        if hlen > MAX_RECORD_HEADER {
            let what = format!(
                "a record header length of {hlen} bytes, which no record has (the most is \
                 {MAX_RECORD_HEADER})"
            );
            return Ok(HeadRead::Damage(Damage::Corrupt { offset, what }));
        }
        if u64::from(hlen) + 4 > self.input.left() {
            return cut("a record header");
        }
        let mut header = Vec::new();
        self.input.read_into(hlen, &mut header).map_err(|e| self.io(e))?;
        let data_len = self.input.read_u32().map_err(|e| self.io(e))?;
        Ok(HeadRead::Head(Head {
            offset,
            header,
            data_len,
            data_at: self.input.pos,
        }))
    }

    /// The next record's head; `None` at the end or when damage ends the read (recover).
    fn next_head(&mut self) -> Result<Option<Head>, ReadError> {
        match self.read_head()? {
            HeadRead::End => Ok(None),
            HeadRead::Head(head) => Ok(Some(head)),
            HeadRead::Damage(damage) => self.stop(damage).map(|()| None),
        }
    }

    /// Handles one top-level record and leaves the input after it.
    fn record(&mut self, head: Head) -> Result<(), ReadError> {
        let complete = head.data_end() <= self.input.len;
        let parsed = Fields::parse(&head.header).and_then(|f| Ok((f, f.op()?)));
        let (fields, op) = match parsed {
            Ok(x) => x,
            Err(what) if complete => {
                self.skip(Damage::Corrupt {
                    offset: head.offset,
                    what: format!("record header: {what}"),
                })?;
                return self.input.skip_to(head.data_end()).map_err(|e| self.io(e));
            }
            Err(_) => return self.cut_record(&head),
        };
        if op == op::CHUNK {
            return self.chunk(&head, fields);
        }
        if !complete {
            return self.cut_record(&head);
        }
        match op {
            op::MSG_DATA => self.top_level_message(&head, fields)?,
            op::CONNECTION => self.top_level_connection(&head, fields)?,
            op::INDEX_DATA if self.counting_lost => {
                self.report.lost_messages += u64::from(fields.u32("count").unwrap_or(0));
            }
            // The bag header again, chunk infos, or a type from a later format: not needed.
            _ => {}
        }
        self.input.skip_to(head.data_end()).map_err(|e| self.io(e))
    }

    fn cut_record(&mut self, head: &Head) -> Result<(), ReadError> {
        let what = format!("a record of {} data bytes", head.data_len);
        self.stop(Damage::Truncated {
            offset: head.offset,
            what,
        })
    }

    fn top_level_message(&mut self, head: &Head, fields: Fields<'_>) -> Result<(), ReadError> {
        let mut data = Vec::new();
        self.input.read_into(head.data_len, &mut data).map_err(|e| self.io(e))?;
        let parsed = conn_and_time(fields.get("conn"), fields.get("time"));
        self.message(parsed, &data, head.offset, None)
    }

    fn top_level_connection(&mut self, head: &Head, fields: Fields<'_>) -> Result<(), ReadError> {
        if head.data_len > MAX_CONNECTION_DATA {
            let what = format!(
                "connection record with {} data bytes (the most a definition could need is \
                 {MAX_CONNECTION_DATA})",
                head.data_len
            );
            return self.skip(Damage::Corrupt {
                offset: head.offset,
                what,
            });
        }
        let mut data = Vec::new();
        self.input.read_into(head.data_len, &mut data).map_err(|e| self.io(e))?;
        self.connection(fields, &data, head.offset, None)
    }

    // --- chunks -------------------------------------------------------------------------

    fn chunk(&mut self, head: &Head, fields: Fields<'_>) -> Result<(), ReadError> {
        let complete = head.data_end() <= self.input.len;
        let parsed = fields
            .get("compression")
            .ok_or_else(|| "no `compression` field".to_string())
            .and_then(|method| Ok((method, fields.u32("size")?)));
        let (method, size) = match parsed {
            Ok(x) => x,
            Err(_) if !complete => return self.cut_record(head),
            Err(what) => {
                self.counting_lost = true;
                let what = format!("chunk header: {what}");
                self.skip(Damage::Corrupt {
                    offset: head.offset,
                    what,
                })?;
                return self.input.skip_to(head.data_end()).map_err(|e| self.io(e));
            }
        };
        if !complete && !self.recover {
            return Err(self.error(Damage::Truncated {
                offset: head.offset,
                what: String::new(),
            }));
        }
        if complete && method == b"none" {
            if let Some(map) = self.input.map(head.data_at, head.data_len) {
                // Uncompressed, whole: the records are read where the page cache holds them
                // (the read copy was an eighth of ingest's time on uncompressed bags).
                self.input.skip_to(head.data_end()).map_err(|e| self.io(e))?;
                return self.whole_chunk(head.offset, method, size, Ok(()), &map);
            }
        }
        let mut buf = std::mem::take(&mut self.chunk);
        let decoded = self.decompress(method, head, size, &mut buf)?;
        let result = if complete {
            self.whole_chunk(head.offset, method, size, decoded, &buf)
        } else {
            self.cut_chunk(head, &buf)
        };
        self.chunk = buf;
        result
    }

    /// Decompresses a chunk's data (what the file holds of it) into `out`, leaving the input
    /// after it. The inner `Err` says why the data is unusable; the outer one is an I/O error.
    fn decompress(
        &mut self,
        method: &[u8],
        head: &Head,
        size: u32,
        out: &mut Vec<u8>,
    ) -> Result<Result<(), String>, ReadError> {
        out.clear();
        out.reserve((size as usize).min(MAX_RESERVE));
        // One byte more than the header promises shows a size mismatch while bounding what a
        // lying header or a decompression bomb can make us hold.
        let limit = u64::from(size) + 1;
        let end = head.data_end().min(self.input.len);
        let mut input = (&mut self.input.r).take(end - head.data_at);
        let decoded = match method {
            b"none" => read_limited(&mut input, limit, out),
            b"bz2" => read_limited(bzip2::bufread::BzDecoder::new(&mut input), limit, out),
            b"lz4" => read_limited(lz4_flex::frame::FrameDecoder::new(&mut input), limit, out),
            other => Err(format!(
                "unknown compression `{}` (ROS 1 bags use none, bz2 or lz4)",
                lossy(other)
            )),
        };
        let unread = input.limit();
        self.input.pos = end - unread;
        self.input.skip_to(end).map_err(|e| self.io(e))?;
        Ok(decoded)
    }

    fn whole_chunk(
        &mut self,
        offset: u64,
        method: &[u8],
        size: u32,
        decoded: Result<(), String>,
        buf: &[u8],
    ) -> Result<(), ReadError> {
        let checked = decoded.and_then(|()| match buf.len() as u64 {
            n if n == u64::from(size) => Ok(()),
            n if n > u64::from(size) => Err(format!("it decompresses to more than the {size} bytes its header says")),
            n => Err(format!("it decompresses to {n} bytes, its header says {size}")),
        });
        if let Err(what) = checked {
            // The index data records after it count the messages lost with it.
            self.counting_lost = true;
            let what = format!("{} chunk: {what}", lossy(method));
            return self.skip(Damage::Corrupt { offset, what });
        }
        self.counting_lost = false;
        self.chunk_records(buf, offset, false)
    }

    /// The readable start of a chunk that the end of the file cuts (recover only): every
    /// record in it that is complete is kept.
    fn cut_chunk(&mut self, head: &Head, buf: &[u8]) -> Result<(), ReadError> {
        let before = self.report.messages;
        self.chunk_records(buf, head.offset, true)?;
        let damage = Damage::Truncated {
            offset: head.offset,
            what: format!("a chunk of {} bytes", head.data_len),
        };
        let then = format!(
            "kept the {} complete message(s) before the cut",
            self.report.messages - before
        );
        self.note(&damage, &then);
        self.stopped = true;
        Ok(())
    }

    /// Sends the connections and messages of a decompressed chunk. `cut`: the chunk ends where
    /// the file did, so an incomplete last record is expected, not damage.
    fn chunk_records(&mut self, buf: &[u8], chunk_at: u64, cut: bool) -> Result<(), ReadError> {
        let mut at = 0;
        while let Some(rest) = buf.get(at..).filter(|r| !r.is_empty()) {
            let (header, data, used) = match split_record(rest) {
                Ok(x) => x,
                Err(_) if cut => return Ok(()),
                Err(what) => {
                    let what = format!(
                        "record at byte {at} of the decompressed chunk: {what}; the rest of the \
                         chunk is unusable"
                    );
                    return self.skip(Damage::Corrupt { offset: chunk_at, what });
                }
            };
            let parsed = Fields::parse(header).and_then(|f| {
                let [op, conn, time] = f.lookup(["op", "conn", "time"]);
                Ok((f, fixed_value::<1>("op", op)?[0], conn, time))
            });
            match parsed {
                Ok((_, op::MSG_DATA, conn, time)) => {
                    self.message(conn_and_time(conn, time), data, chunk_at, Some(at))?
                }
                Ok((fields, op::CONNECTION, ..)) => self.connection(fields, data, chunk_at, Some(at))?,
                Ok(_) => {}
                Err(what) => {
                    let what = format!("record at byte {at} of the decompressed chunk: {what}");
                    self.skip(Damage::Corrupt { offset: chunk_at, what })?;
                }
            }
            at += used;
        }
        Ok(())
    }

    // --- connections and messages -------------------------------------------------------

    fn connection(
        &mut self,
        fields: Fields<'_>,
        data: &[u8],
        offset: u64,
        in_chunk: Option<usize>,
    ) -> Result<(), ReadError> {
        match parse_connection(fields, data) {
            Ok(channel) => self.emit_channel(channel),
            Err(what) => {
                let what = format!("connection record{}: {what}", where_in_chunk(in_chunk));
                self.skip(Damage::Corrupt { offset, what })
            }
        }
    }

    fn emit_channel(&mut self, channel: Channel) -> Result<(), ReadError> {
        self.from_index.remove(&channel.id);
        if self.emitted.insert(channel.id) {
            (self.sink)(Event::Channel(&channel))?;
        }
        Ok(())
    }

    /// A message record, given its header's connection and time (or why they are unusable).
    fn message(
        &mut self,
        parsed: Result<(u32, i64), String>,
        data: &[u8],
        offset: u64,
        in_chunk: Option<usize>,
    ) -> Result<(), ReadError> {
        let (conn, time) = match parsed {
            Ok(x) => x,
            Err(what) => {
                let what = format!("message record{}: {what}", where_in_chunk(in_chunk));
                return self.skip(Damage::Corrupt { offset, what });
            }
        };
        if !self.emitted.contains(&conn) {
            match self.from_index.remove(&conn) {
                Some(channel) => self.emit_channel(channel)?,
                None => return self.orphan(conn, offset, in_chunk),
            }
        }
        self.report.messages += 1;
        self.report.bytes += data.len() as u64;
        (self.sink)(Event::Message(Message {
            channel: conn,
            log_time: time,
            publish_time: time,
            data,
            offset,
        }))
    }

    /// A message on a connection nobody declared: an error, or counted under recover.
    fn orphan(&mut self, conn: u32, offset: u64, in_chunk: Option<usize>) -> Result<(), ReadError> {
        if !self.recover {
            let what = format!(
                "message{} on connection {conn}, which no connection record before it declares",
                where_in_chunk(in_chunk)
            );
            return Err(self.error(Damage::Corrupt { offset, what }));
        }
        self.orphans.entry(conn).or_insert((offset, 0)).1 += 1;
        self.report.lost_messages += 1;
        Ok(())
    }
}

fn where_in_chunk(in_chunk: Option<usize>) -> String {
    in_chunk
        .map(|at| format!(" at byte {at} of the decompressed chunk"))
        .unwrap_or_default()
}

/// Reads at most `limit` bytes of `r` to `out`. On an error, what was read stays in `out`
/// (that is what a cut chunk keeps).
fn read_limited(r: impl Read, limit: u64, out: &mut Vec<u8>) -> Result<(), String> {
    r.take(limit).read_to_end(out).map(|_| ()).map_err(|e| e.to_string())
}

// ---------------------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------------------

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

    fn compress(self, data: &[u8]) -> io::Result<Vec<u8>> {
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
    redeclare: bool,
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
fn bag_header_record(index_pos: u64, conn_count: u32, chunk_count: u32) -> io::Result<Vec<u8>> {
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
fn fields_bytes(fields: &[(&str, &[u8])]) -> io::Result<Vec<u8>> {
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
fn put_record_head(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data_len: usize) -> io::Result<()> {
    let header = fields_bytes(fields)?;
    out.extend_from_slice(&len_u32(header.len())?.to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&len_u32(data_len)?.to_le_bytes());
    Ok(())
}

/// Nanoseconds since the epoch as a ROS `time`; `None` outside 1970..2106.
fn ros_time(ns: i64) -> Option<[u8; 8]> {
    let sec = u32::try_from(ns.div_euclid(1_000_000_000)).ok()?;
    let nsec = u32::try_from(ns.rem_euclid(1_000_000_000)).ok()?;
    let mut out = [0; 8];
    out[..4].copy_from_slice(&sec.to_le_bytes());
    out[4..].copy_from_slice(&nsec.to_le_bytes());
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use std::ops::Range;

    /// An event, owned.
    #[derive(Debug, Clone, PartialEq)]
    enum Got {
        Channel(Channel),
        Message {
            channel: u32,
            time: i64,
            data: Vec<u8>,
            offset: u64,
        },
    }

    type Msg = (u32, i64, Vec<u8>);

    fn collect(path: &Path, recover: bool) -> (Result<ReadReport, ReadError>, Vec<Got>) {
        let mut got = Vec::new();
        let result = read(path, ReadOptions { recover }, &mut |ev: Event<'_>| {
            got.push(match ev {
                Event::Channel(c) => Got::Channel(c.clone()),
                Event::Message(m) => Got::Message {
                    channel: m.channel,
                    time: m.log_time,
                    data: m.data.to_vec(),
                    offset: m.offset,
                },
            });
            Ok(())
        });
        (result, got)
    }

    fn messages(got: &[Got]) -> Vec<Msg> {
        got.iter()
            .filter_map(|g| match g {
                Got::Message {
                    channel, time, data, ..
                } => Some((*channel, *time, data.clone())),
                Got::Channel(_) => None,
            })
            .collect()
    }

    /// Every message's channel comes before it, and no channel comes twice.
    fn assert_channels_first(got: &[Got]) {
        let mut seen = HashSet::new();
        for g in got {
            match g {
                Got::Channel(c) => assert!(seen.insert(c.id), "channel {} sent twice", c.id),
                Got::Message { channel, .. } => {
                    assert!(seen.contains(channel), "message before its channel")
                }
            }
        }
    }

    const CONNECTIONS: [(&str, &str, &str, &str); 4] = [
        (
            "/joint_states",
            "sensor_msgs/JointState",
            "3066dcd76a6cfaef579bd0f34173e9fd",
            "Header header\nstring[] name\nfloat64[] position\n",
        ),
        (
            "/cmd_vel",
            "geometry_msgs/Twist",
            "9f195f881246fdfa2798d1d3eebca84a",
            "Vector3 linear\nVector3 angular\n",
        ),
        ("/tick", "std_msgs/Empty", "d41d8cd98f00b204e9800998ecf8427e", ""),
        // Declared, never written to: it exists only in the index section.
        (
            "/silent",
            "std_msgs/String",
            "992ce8a1687cec8c8bd883ec73ca41d1",
            "string data\n",
        ),
    ];

    /// `n` messages on the first three connections; those on `/tick` are empty.
    fn sample(n: usize) -> Vec<Msg> {
        (0..n)
            .map(|i| {
                let conn = (i % 3) as u32;
                // Pairs of messages share a time, as messages on different topics do.
                let time = 1_700_000_000_000_000_000 + (i as i64 / 2) * 1_000_037;
                let data = match conn {
                    2 => Vec::new(),
                    _ => {
                        let mut d = format!("msg-{i:05}-").into_bytes();
                        d.extend((0..i % 50).map(|k| (k * 7 + i) as u8));
                        d
                    }
                };
                (conn, time, data)
            })
            .collect()
    }

    fn write_with(path: &Path, compression: Compression, chunk_bytes: usize, msgs: &[Msg], redeclare: bool) {
        let mut w = BagWriter::create(path, compression, chunk_bytes).unwrap();
        w.redeclare = redeclare;
        for (topic, ty, md5, def) in CONNECTIONS {
            w.add_connection(topic, ty, md5, def);
        }
        for (conn, time, data) in msgs {
            w.write(*conn, *time, data).unwrap();
        }
        w.finish().unwrap();
    }

    fn write_bag(path: &Path, compression: Compression, chunk_bytes: usize, n: usize) -> Vec<Msg> {
        let msgs = sample(n);
        write_with(path, compression, chunk_bytes, &msgs, true);
        msgs
    }

    const ALL: [Compression; 3] = [Compression::None, Compression::Bz2, Compression::Lz4];

    /// A top-level record: its offset, op and data range.
    struct Rec {
        at: usize,
        op: u8,
        header: Range<usize>,
        data: Range<usize>,
    }

    fn walk(bytes: &[u8]) -> Vec<Rec> {
        let mut at = MAGIC.len();
        let mut out = Vec::new();
        while at < bytes.len() {
            let (header, data, used) = split_record(&bytes[at..]).unwrap();
            let op = Fields::parse(header).unwrap().op().unwrap();
            let header_at = at + 4;
            let data_at = header_at + header.len() + 4;
            out.push(Rec {
                at,
                op,
                header: header_at..header_at + header.len(),
                data: data_at..data_at + data.len(),
            });
            at += used;
        }
        out
    }

    fn chunks(bytes: &[u8]) -> Vec<Rec> {
        walk(bytes).into_iter().filter(|r| r.op == op::CHUNK).collect()
    }

    /// For a bag with uncompressed chunks: the file offset where each message record ends.
    fn message_ends(bytes: &[u8]) -> Vec<usize> {
        let mut ends = Vec::new();
        for chunk in chunks(bytes) {
            let mut at = 0;
            let inner = &bytes[chunk.data.clone()];
            while at < inner.len() {
                let (header, _, used) = split_record(&inner[at..]).unwrap();
                if Fields::parse(header).unwrap().op().unwrap() == op::MSG_DATA {
                    ends.push(chunk.data.start + at + used);
                }
                at += used;
            }
        }
        ends
    }

    fn record(fields: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        put_record_head(&mut out, fields, data.len()).unwrap();
        out.extend_from_slice(data);
        out
    }

    fn raw_bag(records: &[Vec<u8>]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend(bag_header_record(0, 0, 0).unwrap());
        for r in records {
            out.extend_from_slice(r);
        }
        out
    }

    fn set_index_pos(bytes: &mut [u8], value: u64) {
        let key = b"index_pos=";
        let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len();
        bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
    }

    #[test]
    fn round_trip_for_each_compression() {
        let dir = tempfile::tempdir().unwrap();
        for compression in ALL {
            let path = dir.path().join(format!("{}.bag", compression.name()));
            let msgs = write_bag(&path, compression, 1024, 300);
            let (result, got) = collect(&path, false);
            let report = result.unwrap();
            assert_eq!(messages(&got), msgs, "{compression:?}");
            assert_channels_first(&got);
            assert_eq!(report.messages, 300);
            assert_eq!(report.bytes, msgs.iter().map(|m| m.2.len() as u64).sum::<u64>());
            assert!(report.skipped.is_empty() && report.lost_messages == 0);

            let channels: Vec<&Channel> = got
                .iter()
                .filter_map(|g| match g {
                    Got::Channel(c) => Some(c),
                    Got::Message { .. } => None,
                })
                .collect();
            assert_eq!(channels.len(), CONNECTIONS.len());
            for c in channels {
                let (topic, ty, md5, def) = CONNECTIONS[c.id as usize];
                assert_eq!(c.topic, topic);
                assert_eq!(c.type_name, ty);
                assert_eq!(c.md5sum.as_deref(), Some(md5));
                assert_eq!(c.schema, def.as_bytes());
                assert_eq!(c.encoding, Encoding::Ros1);
                assert_eq!(c.schema_encoding, "ros1msg");
            }

            // Several chunks, and each message's offset is the chunk holding it.
            let bytes = fs::read(&path).unwrap();
            let starts: HashSet<u64> = chunks(&bytes).iter().map(|c| c.at as u64).collect();
            assert!(starts.len() > 3, "{compression:?}: {} chunks", starts.len());
            for g in &got {
                if let Got::Message { offset, .. } = g {
                    assert!(starts.contains(offset));
                }
            }
            // The header is 4096 bytes, says where the index is, and what it holds.
            let records = walk(&bytes);
            assert_eq!(records[0].data.end, MAGIC.len() + 8 + BAG_HEADER_SPAN);
            let head = Fields::parse(&bytes[records[0].header.clone()]).unwrap();
            let index_pos = head.u64("index_pos").unwrap() as usize;
            let first_after = records.iter().find(|r| r.at >= index_pos).unwrap();
            assert_eq!((first_after.at, first_after.op), (index_pos, op::CONNECTION));
            assert_eq!(head.u32("conn_count").unwrap(), 4);
            assert_eq!(head.u32("chunk_count").unwrap() as usize, starts.len());
        }
    }

    #[test]
    fn times_at_the_edges_of_ros_time_survive() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.bag");
        let max = i64::from(u32::MAX) * 1_000_000_000 + 999_999_999;
        let msgs = vec![(0, 0, vec![1]), (1, max, vec![2]), (0, 999_999_999, vec![])];
        write_with(&path, Compression::None, 1 << 20, &msgs, true);
        let (result, got) = collect(&path, false);
        result.unwrap();
        assert_eq!(messages(&got), msgs);
    }

    #[test]
    fn every_prefix_reads_or_says_truncated() {
        let dir = tempfile::tempdir().unwrap();
        for compression in ALL {
            let path = dir.path().join("full.bag");
            // Small, because every cut reads it twice; still three chunks and more.
            let msgs = write_bag(&path, compression, 200, 10);
            let bytes = fs::read(&path).unwrap();
            let chunk_ends: Vec<usize> = chunks(&bytes).iter().map(|c| c.data.end).collect();
            assert!(chunk_ends.len() >= 3);
            let ends = (compression == Compression::None).then(|| message_ends(&bytes));
            let (_, full) = collect(&path, false);
            let per_chunk: Vec<u64> = chunks(&bytes)
                .iter()
                .map(|c| {
                    full.iter()
                        .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == c.at as u64))
                        .count() as u64
                })
                .collect();
            let cut_path = dir.path().join("cut.bag");
            let mut last_recovered = 0;
            for cut in 0..=bytes.len() {
                fs::write(&cut_path, &bytes[..cut]).unwrap();
                let ctx = format!("{compression:?}, cut at {cut} of {}", bytes.len());

                let (result, got) = collect(&cut_path, false);
                let was_cut = matches!(result, Err(ReadError::Truncated { .. }));
                let got_msgs = messages(&got);
                assert_eq!(got_msgs[..], msgs[..got_msgs.len()], "{ctx}");
                assert_channels_first(&got);
                match result {
                    Ok(report) => assert_eq!(report.messages as usize, got_msgs.len(), "{ctx}"),
                    Err(ReadError::Truncated {
                        offset, len, complete, ..
                    }) => {
                        assert_eq!(len as usize, cut, "{ctx}");
                        assert!(offset as usize <= cut, "{ctx}");
                        assert_eq!(complete as usize, got_msgs.len(), "{ctx}");
                    }
                    Err(ReadError::NotARecording { .. }) if cut == 0 => {}
                    Err(e) => panic!("{ctx}: {e}"),
                }
                if cut == bytes.len() {
                    assert_eq!(got_msgs, msgs);
                }

                let (result, got) = collect(&cut_path, true);
                if cut == 0 {
                    assert!(matches!(result, Err(ReadError::NotARecording { .. })));
                    continue;
                }
                let report = result.unwrap_or_else(|e| panic!("{ctx}: {e}"));
                let got_msgs = messages(&got);
                assert_eq!(got_msgs[..], msgs[..got_msgs.len()], "{ctx}");
                assert_channels_first(&got);
                assert!(got_msgs.len() >= last_recovered, "{ctx}");
                last_recovered = got_msgs.len();
                // At least every message of the chunks that are whole.
                let whole: u64 = chunk_ends
                    .iter()
                    .zip(&per_chunk)
                    .filter(|(end, _)| **end <= cut)
                    .map(|(_, n)| n)
                    .sum();
                assert!(got_msgs.len() as u64 >= whole, "{ctx}");
                // Uncompressed: every message record that is whole, even in a cut chunk.
                if let Some(ends) = &ends {
                    let complete = ends.iter().filter(|e| **e <= cut).count();
                    assert_eq!(got_msgs.len(), complete, "{ctx}");
                }
                // A cut between records reads as an unindexed bag; any other is noted.
                assert_eq!(report.skipped.len(), usize::from(was_cut), "{ctx}");
            }
        }
    }

    #[test]
    fn flipped_bytes_in_a_compressed_chunk_are_corrupt() {
        let dir = tempfile::tempdir().unwrap();
        for compression in [Compression::Bz2, Compression::Lz4] {
            let path = dir.path().join("ok.bag");
            let msgs = write_bag(&path, compression, 600, 60);
            let bytes = fs::read(&path).unwrap();
            let (_, full) = collect(&path, false);
            let victim = &chunks(&bytes)[1];
            let in_victim: Vec<Got> = full
                .iter()
                .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == victim.at as u64))
                .cloned()
                .collect();
            let lost = messages(&in_victim);
            assert!(!lost.is_empty());
            let kept: Vec<Msg> = msgs.iter().filter(|m| !lost.contains(m)).cloned().collect();

            let span = victim.data.len();
            for k in 0..10 {
                let mut bad = bytes.clone();
                let at = victim.data.start + (span - 1) * k / 9;
                bad[at] ^= 0x5a;
                let bad_path = dir.path().join("bad.bag");
                fs::write(&bad_path, &bad).unwrap();
                let ctx = format!("{compression:?}, byte {at} flipped");

                let (result, _) = collect(&bad_path, false);
                match result {
                    Err(ReadError::Corrupt { offset, what, .. }) => {
                        assert_eq!(offset, victim.at as u64, "{ctx}: {what}")
                    }
                    other => panic!("{ctx}: {other:?}"),
                }
                let (result, got) = collect(&bad_path, true);
                let report = result.unwrap();
                assert_eq!(messages(&got), kept, "{ctx}");
                assert_eq!(report.lost_messages, lost.len() as u64, "{ctx}");
                assert_eq!(report.skipped.len(), 1, "{ctx}");
                assert!(report.skipped[0].starts_with(&format!("byte {}:", victim.at)));
            }
        }
    }

    #[test]
    fn a_chunk_whose_size_field_lies_is_corrupt() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("size.bag");
        write_bag(&path, Compression::None, 600, 30);
        let mut bytes = fs::read(&path).unwrap();
        let victim = &chunks(&bytes)[0];
        let key = b"size=";
        let at = victim.header.start
            + bytes[victim.header.clone()]
                .windows(key.len())
                .position(|w| w == key)
                .unwrap()
            + key.len();
        bytes[at] = bytes[at].wrapping_add(1);
        fs::write(&path, &bytes).unwrap();
        let (result, _) = collect(&path, false);
        assert!(
            matches!(&result, Err(ReadError::Corrupt { offset, .. }) if *offset == victim.at as u64),
            "{result:?}"
        );
        let (result, got) = collect(&path, true);
        let report = result.unwrap();
        assert!(report.lost_messages > 0);
        assert_eq!(messages(&got).len() as u64 + report.lost_messages, 30);
    }

    #[test]
    fn unindexed_bags_read_fully() {
        let dir = tempfile::tempdir().unwrap();
        for compression in ALL {
            let path = dir.path().join("bag.bag");
            let msgs = write_bag(&path, compression, 700, 100);
            let bytes = fs::read(&path).unwrap();
            let mut edited = bytes.clone();
            set_index_pos(&mut edited, 0);
            fs::write(&path, &edited).unwrap();
            let (result, got) = collect(&path, false);
            let report = result.unwrap();
            assert_eq!(messages(&got), msgs);
            assert!(report.skipped.is_empty());
            // An index promised past the end: the file was cut, so it is an error, and recover
            // still reads every message there is.
            for index_pos in [bytes.len() as u64 + 1000, u64::MAX] {
                let mut edited = bytes.clone();
                set_index_pos(&mut edited, index_pos);
                fs::write(&path, &edited).unwrap();
                let (result, _) = collect(&path, false);
                assert!(matches!(result, Err(ReadError::Truncated { .. })), "{result:?}");
                let (result, got) = collect(&path, true);
                assert_eq!(result.unwrap().skipped.len(), 1);
                assert_eq!(messages(&got), msgs);
            }
            // Cut where the index section starts: every message, no error.
            let index_pos = walk(&bytes).iter().find(|r| r.op == op::CONNECTION).unwrap().at;
            fs::write(&path, &bytes[..index_pos]).unwrap();
            let (result, got) = collect(&path, false);
            result.unwrap();
            assert_eq!(messages(&got), msgs);
        }
    }

    /// ROS declares a connection only in the first chunk that uses it. When that chunk is
    /// damaged, the index section still names the connection for the later chunks.
    #[test]
    fn connections_declared_once_are_found_in_the_index_when_their_chunk_is_lost() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ros.bag");
        let msgs = sample(60);
        write_with(&path, Compression::Bz2, 600, &msgs, false);
        let mut bytes = fs::read(&path).unwrap();
        let first = &chunks(&bytes)[0];
        let (_, full) = collect(&path, false);
        assert_eq!(messages(&full), msgs);
        let in_first = full
            .iter()
            .filter(|g| matches!(g, Got::Message { offset, .. } if *offset == first.at as u64))
            .count();
        let mid = first.data.start + first.data.len() / 2;
        bytes[mid] ^= 0xff;
        fs::write(&path, &bytes).unwrap();

        let (result, got) = collect(&path, true);
        let report = result.unwrap();
        assert_eq!(messages(&got), msgs[in_first..]);
        assert_channels_first(&got);
        assert_eq!(report.lost_messages, in_first as u64);

        // Without the index, the later messages have no connection: counted, not kept.
        set_index_pos(&mut bytes, 0);
        fs::write(&path, &bytes).unwrap();
        let (result, got) = collect(&path, true);
        let report = result.unwrap();
        let kept = messages(&got).len();
        assert_eq!(kept as u64 + report.lost_messages, 60);
        assert!(report
            .skipped
            .iter()
            .any(|s| s.contains("no readable connection record")));
        let (result, _) = collect(&path, false);
        assert!(matches!(result, Err(ReadError::Corrupt { .. })));
    }

    #[test]
    fn files_that_are_not_bags_say_so() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.bag");
        let cases: [(&[u8], &str); 4] = [
            (b"", "empty"),
            (b"hello, world\n", "does not start"),
            (b"#ROSBAG V1.2\nwhatever", "version 1.2"),
            (b"\x89PNG\r\n\x1a\n", "does not start"),
        ];
        for (bytes, want) in cases {
            fs::write(&path, bytes).unwrap();
            for recover in [false, true] {
                match collect(&path, recover).0 {
                    Err(ReadError::NotARecording { what, .. }) => {
                        assert!(what.contains(want), "{what}")
                    }
                    other => panic!("{other:?}"),
                }
            }
        }
        // An encrypted bag is a bag we cannot read, not corrupt data.
        let mut bytes = MAGIC.to_vec();
        bytes.extend(record(
            &[
                ("op", &[op::BAG_HEADER]),
                ("index_pos", &0u64.to_le_bytes()),
                ("encryptor", b"rosbag/AesCbcEncryptor"),
            ],
            &[b' '; 100],
        ));
        fs::write(&path, &bytes).unwrap();
        match collect(&path, true).0 {
            Err(ReadError::NotARecording { what, .. }) => assert!(what.contains("encrypted")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn impossible_lengths_are_errors_not_allocations() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.bag");
        let msgs = write_bag(&path, Compression::Lz4, 1000, 50);
        let good = fs::read(&path).unwrap();

        // A record header length of almost 4 GiB after the last record.
        let mut bytes = good.clone();
        bytes.extend([0xf0, 0xff, 0xff, 0xff]);
        bytes.extend([0u8; 100]);
        fs::write(&path, &bytes).unwrap();
        match collect(&path, false).0 {
            Err(ReadError::Corrupt { offset, .. }) => assert_eq!(offset, good.len() as u64),
            other => panic!("{other:?}"),
        }
        let (result, got) = collect(&path, true);
        assert_eq!(result.unwrap().skipped.len(), 1);
        assert_eq!(messages(&got), msgs);

        // A plausible header length, more than the file holds: the file was cut.
        let mut bytes = good.clone();
        bytes.extend(500u32.to_le_bytes());
        bytes.extend([0u8; 100]);
        fs::write(&path, &bytes).unwrap();
        assert!(matches!(collect(&path, false).0, Err(ReadError::Truncated { .. })));

        // A data length of 4 GiB in a file of a few KiB.
        let mut bytes = good.clone();
        bytes.extend(record(&[("op", &[op::CHUNK_INFO])], &[]));
        let n = bytes.len();
        bytes[n - 4..].copy_from_slice(&u32::MAX.to_le_bytes());
        fs::write(&path, &bytes).unwrap();
        assert!(matches!(collect(&path, false).0, Err(ReadError::Truncated { .. })));

        // A header field whose length overflows its header, in a chunk and at the top level.
        let bad_field = [0xff, 0xff, 0xff, 0xff, b'o', b'p', b'=', 2];
        let mut chunk = Vec::new();
        chunk.extend(8u32.to_le_bytes());
        chunk.extend(bad_field);
        chunk.extend(0u32.to_le_bytes());
        let size = (chunk.len() as u32).to_le_bytes();
        let chunk = record(
            &[("op", &[op::CHUNK]), ("compression", b"none"), ("size", &size)],
            &chunk,
        );
        let mut top = Vec::new();
        top.extend(8u32.to_le_bytes());
        top.extend(bad_field);
        top.extend(0u32.to_le_bytes());
        for bytes in [raw_bag(&[chunk]), raw_bag(&[top])] {
            fs::write(&path, &bytes).unwrap();
            match collect(&path, false).0 {
                Err(ReadError::Corrupt { what, .. }) => {
                    assert!(what.contains("overruns"), "{what}")
                }
                other => panic!("{other:?}"),
            }
            let report = collect(&path, true).0.unwrap();
            assert_eq!(report.skipped.len(), 1);
        }
    }

    #[test]
    fn top_level_records_and_unknown_ops_are_read_in_file_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("top.bag");
        let conn_data = fields_bytes(&[
            ("type", b"std_msgs/String"),
            ("md5sum", b"992ce8a1687cec8c8bd883ec73ca41d1"),
            ("message_definition", b"string data\n"),
        ])
        .unwrap();
        let time = ros_time(5_000_000_007).unwrap();
        let records = [
            record(
                &[
                    ("op", &[op::CONNECTION]),
                    ("conn", &7u32.to_le_bytes()),
                    ("topic", b"/a"),
                ],
                &conn_data,
            ),
            record(&[("op", &[0x42])], b"from a later format"),
            record(
                &[("op", &[op::MSG_DATA]), ("conn", &7u32.to_le_bytes()), ("time", &time)],
                b"hi",
            ),
        ];
        let bytes = raw_bag(&records);
        fs::write(&path, &bytes).unwrap();
        let (result, got) = collect(&path, false);
        result.unwrap();
        assert_eq!(messages(&got), vec![(7, 5_000_000_007, b"hi".to_vec())]);
        let Got::Message { offset, .. } = got[1] else { panic!() };
        assert_eq!(offset as usize, bytes.len() - records[2].len());
        let Got::Channel(c) = &got[0] else { panic!() };
        assert_eq!((c.topic.as_str(), c.type_name.as_str()), ("/a", "std_msgs/String"));
    }

    #[test]
    fn a_sink_error_stops_the_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.bag");
        write_bag(&path, Compression::None, 500, 40);
        let mut seen = 0;
        let result = read(&path, ReadOptions { recover: true }, &mut |ev: Event<'_>| {
            if let Event::Message(_) = ev {
                seen += 1;
                if seen == 5 {
                    return Err(ReadError::Other("enough".into()));
                }
            }
            Ok(())
        });
        assert!(matches!(result, Err(ReadError::Other(s)) if s == "enough"));
        assert_eq!(seen, 5);
    }

    /// Random damage, anywhere: never a panic. Without recover the error names the damage;
    /// with it, the read always completes unless the file no longer looks like a bag.
    #[test]
    fn random_damage_never_panics() {
        let dir = tempfile::tempdir().unwrap();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for compression in ALL {
            let path = dir.path().join("ok.bag");
            write_bag(&path, compression, 400, 40);
            let bytes = fs::read(&path).unwrap();
            let bad_path = dir.path().join("bad.bag");
            for round in 0..300 {
                let mut bad = bytes.clone();
                for _ in 0..1 + round % 4 {
                    let at = (next() as usize) % bad.len();
                    match next() % 3 {
                        0 => bad[at] ^= 1 << (next() % 8),
                        1 => {
                            let end = (at + 4).min(bad.len());
                            let word = (next() as u32).to_le_bytes();
                            bad[at..end].copy_from_slice(&word[..end - at]);
                        }
                        _ => bad.truncate(at.max(MAGIC.len())),
                    }
                }
                fs::write(&bad_path, &bad).unwrap();
                let ctx = format!("{compression:?}, round {round}");
                match collect(&bad_path, false).0 {
                    Ok(_)
                    | Err(ReadError::Truncated { .. })
                    | Err(ReadError::Corrupt { .. })
                    | Err(ReadError::NotARecording { .. }) => {}
                    Err(e) => panic!("{ctx}: {e}"),
                }
                match collect(&bad_path, true).0 {
                    Ok(_) | Err(ReadError::NotARecording { .. }) => {}
                    Err(e) => panic!("{ctx}: {e}"),
                }
            }
        }
    }

    /// roslz4, which ROS's own tools decompress with, takes only frames with independent
    /// blocks, a content checksum, no block checksums, no content size and a block size id of
    /// 4 to 7.
    #[test]
    fn lz4_frames_are_what_roslz4_accepts() {
        let data: Vec<u8> = (0..3_000_000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        let frame = Compression::Lz4.compress(&data).unwrap();
        assert_eq!(frame[..4], 0x184D2204u32.to_le_bytes());
        let (flg, bd) = (frame[4], frame[5]);
        assert_eq!(flg, 0b0110_0100, "version 1, independent blocks, content checksum only");
        assert!((4..=7).contains(&(bd >> 4)) && bd & 0x8f == 0, "BD {bd:#x}");
        let mut back = Vec::new();
        lz4_flex::frame::FrameDecoder::new(&frame[..])
            .read_to_end(&mut back)
            .unwrap();
        assert_eq!(back, data);
    }

    #[test]
    fn the_writer_publishes_only_on_finish() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.bag");
        let mut w = BagWriter::create(&path, Compression::Lz4, 100).unwrap();
        let c = w.add_connection(
            "/a",
            "std_msgs/String",
            "992ce8a1687cec8c8bd883ec73ca41d1",
            "string data\n",
        );
        for i in 0..100 {
            w.write(c, i * 1000, b"payload").unwrap();
        }
        assert!(!path.exists());
        assert!(w.write(c + 1, 0, b"").is_err(), "unknown connection");
        assert!(w.write(c, -1, b"").is_err(), "before 1970");
        assert!(w.write(c, i64::MAX, b"").is_err(), "after 2106");
        drop(w);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0, "temporary file left");

        let mut w = BagWriter::create(&path, Compression::None, 100).unwrap();
        w.add_connection(
            "/a",
            "std_msgs/String",
            "992ce8a1687cec8c8bd883ec73ca41d1",
            "string data\n",
        );
        w.finish().unwrap();
        let (result, got) = collect(&path, false);
        assert_eq!(result.unwrap().messages, 0);
        assert_eq!(got.len(), 1, "the connection, from the index section");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
