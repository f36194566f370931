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
use rustc_hash::{FxHashMap, FxHashSet};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// What the first line of every bag version starts with: `#ROSRECORD V1.1` and `V1.2` (ROS
/// before 2010, C Turtle), `#ROSBAG V1.3` and `V2.0`.
const MAGIC_STEMS: [&[u8]; 2] = [b"#ROSBAG V", b"#ROSRECORD V"];
/// Enough of the file's start to hold any version line.
const VERSION_LINE_MAX: usize = 32;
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

/// What the start of a file says of it as a ROS bag: `None` when it is not one (as far as
/// `head` goes), `Some(Ok(()))` for a bag of version 2.0 (or a file cut inside that first
/// line), and for a bag of another version `Some(Err(why))`, naming the version.
pub fn sniff(head: &[u8]) -> Option<Result<(), String>> {
    if head.starts_with(MAGIC) || (!head.is_empty() && MAGIC.starts_with(head)) {
        return Some(Ok(()));
    }
    let version = MAGIC_STEMS.iter().find_map(|stem| head.strip_prefix(*stem))?;
    let line = version.split(|&b| b == b'\n').next().unwrap_or_default();
    Some(Err(format!(
        "a ROS bag of format version {} (`{}`), which lfdpipe does not support: it reads \
         version 2.0, the format of every ROS 1 release since 2010 (ROS 1's `rosbag` reads \
         version 1.2 and writes 2.0: `rosbag filter OLD.bag NEW.bag True` rewrites it)",
        lossy(line).trim_end(),
        lossy(&head[..head.len() - version.len() + line.len()]).trim_end(),
    )))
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
    read_from(BufReader::with_capacity(1 << 16, file), len, path, opts, sink)
}

/// [`read`] over a bag already in memory; `name` stands for it in errors. Used where there is
/// no file (the fuzz targets, tests of damage); the records are borrowed, never copied out.
pub fn read_bytes(bytes: &[u8], name: &Path, opts: ReadOptions, sink: &mut Sink<'_>) -> Result<ReadReport, ReadError> {
    read_from(io::Cursor::new(bytes), bytes.len() as u64, name, opts, sink)
}

fn read_from<'b, S: BagSource<'b>>(
    source: S,
    len: u64,
    path: &Path,
    opts: ReadOptions,
    sink: &mut Sink<'_>,
) -> Result<ReadReport, ReadError> {
    let mut reader = BagReader {
        path,
        recover: opts.recover,
        sink,
        input: Input { r: source, pos: 0, len },
        report: ReadReport::default(),
        emitted: FxHashSet::default(),
        from_index: FxHashMap::default(),
        orphans: BTreeMap::new(),
        counting_lost: false,
        stopped: false,
        chunk: Vec::new(),
        index_pos: 0,
        promised_chunks: 0,
        chunks: 0,
        dry: false,
    };
    reader.run()?;
    Ok(reader.finish())
}

/// Where a bag's bytes come from: a reader that can seek, and where the bytes can be had in
/// place (a map of the file, or memory already holding them), a view of them.
trait BagSource<'b>: BufRead + Seek {
    /// Moves `delta` bytes forward, keeping any read buffer where it can.
    fn skip(&mut self, delta: i64) -> io::Result<()>;
    /// The bytes `at..at + len` in place; `None` where they can only be read.
    fn view(&self, at: u64, len: u32) -> Option<View<'b>>;
}

impl BagSource<'static> for BufReader<File> {
    fn skip(&mut self, delta: i64) -> io::Result<()> {
        self.seek_relative(delta)
    }

    /// The file's bytes mapped into memory, for data read once in place; `None` where the map
    /// fails (the caller reads instead). Like any map of a file, one that another process
    /// truncates meanwhile faults rather than reading short: the same exposure as the
    /// recording's hash.
    fn view(&self, at: u64, len: u32) -> Option<View<'static>> {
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
                .map(self.get_ref())
        }
        .ok()?;
        Some(View::Mapped { map, skip })
    }
}

impl<'b> BagSource<'b> for io::Cursor<&'b [u8]> {
    fn skip(&mut self, delta: i64) -> io::Result<()> {
        self.seek(SeekFrom::Current(delta)).map(|_| ())
    }

    fn view(&self, at: u64, len: u32) -> Option<View<'b>> {
        let bytes: &'b [u8] = self.get_ref();
        let from = usize::try_from(at).ok()?;
        bytes.get(from..from.checked_add(len as usize)?).map(View::Borrowed)
    }
}

/// Bytes of the bag seen in place: a mapped region of the file, starting `skip` bytes into the
/// map (maps start on pages), or a slice of a bag in memory.
enum View<'b> {
    Mapped { map: memmap2::Mmap, skip: usize },
    Borrowed(&'b [u8]),
}

impl std::ops::Deref for View<'_> {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            View::Mapped { map, skip } => &map[*skip..],
            View::Borrowed(bytes) => bytes,
        }
    }
}

/// The bag, with the offset we are at and its length, against which every length is checked.
struct Input<S> {
    r: S,
    pos: u64,
    len: u64,
}

impl<'b, S: BagSource<'b>> Input<S> {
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
        self.r.skip(delta)?;
        self.pos += delta.unsigned_abs();
        Ok(())
    }

    fn view(&self, at: u64, len: u32) -> Option<View<'b>> {
        self.r.view(at, len)
    }

    fn seek_to(&mut self, pos: u64) -> io::Result<()> {
        self.r.seek(SeekFrom::Start(pos))?;
        self.pos = pos;
        Ok(())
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

struct BagReader<'a, 's, S> {
    path: &'a Path,
    recover: bool,
    sink: &'a mut Sink<'s>,
    input: Input<S>,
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
    /// How many chunks the bag header says the file holds (0 until a recorder closes it).
    promised_chunks: u32,
    /// Chunk records found, whole or not.
    chunks: u64,
    /// Set while the strict reader counts what `recover` would keep of a cut chunk, for its
    /// error: messages are counted and connections learnt, but nothing is sent.
    dry: bool,
}

impl<'b, S: BagSource<'b>> BagReader<'_, '_, S> {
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
        if !self.stopped && self.chunks < u64::from(self.promised_chunks) {
            self.missing_chunks()?;
        }
        Ok(())
    }

    /// The bag header promises more chunks than the file holds: its index is damaged, or the
    /// chunks were lost (rosbags refuses such a bag). An error, or under recover a note, the
    /// messages there are kept.
    fn missing_chunks(&mut self) -> Result<(), ReadError> {
        let what = format!(
            "the bag header says the bag holds {} chunk(s), but the file holds {}: its index \
             is damaged or chunks are missing",
            self.promised_chunks,
            match self.chunks {
                0 => "none".to_string(),
                n => n.to_string(),
            }
        );
        let damage = Damage::Corrupt {
            offset: MAGIC.len() as u64,
            what,
        };
        if !self.recover {
            return Err(self.error(damage));
        }
        let then = format!("read the {} message(s) there are", self.report.messages);
        self.note(&damage, &then);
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
        let n = self.input.len.min(VERSION_LINE_MAX as u64) as usize;
        let mut got = vec![0; n];
        self.input.read_exact(&mut got).map_err(|e| self.io(e))?;
        let what = match sniff(&got) {
            Some(Ok(())) if got.len() >= MAGIC.len() => {
                self.input.seek_to(MAGIC.len() as u64).map_err(|e| self.io(e))?;
                return Ok(true);
            }
            Some(Ok(())) => {
                let what = "the `#ROSBAG V2.0` line".to_string();
                self.stop(Damage::Truncated { offset: 0, what })?;
                return Ok(false);
            }
            Some(Err(what)) => what,
            None if got.is_empty() => "the file is empty".to_string(),
            None => "it does not start with `#ROSBAG V2.0`".to_string(),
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
            Ok(Ok((f.u64("index_pos").unwrap_or(0), f.u32("chunk_count").unwrap_or(0))))
        });
        let data_end = head.data_end();
        match parsed {
            Ok(Ok((index_pos, chunk_count))) => {
                self.index_pos = index_pos;
                self.promised_chunks = chunk_count;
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
            self.chunks += 1;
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
            return self.count_cut_chunk(head, method, size);
        }
        if complete && method == b"none" {
            if let Some(map) = self.input.view(head.data_at, head.data_len) {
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

    /// A chunk that the end of the file cuts, without recover: an error, counting as complete
    /// what recover would keep (the whole records of its readable start too). They are found
    /// as recover finds them, counted but not sent.
    fn count_cut_chunk(&mut self, head: &Head, method: &[u8], size: u32) -> Result<(), ReadError> {
        self.recover = true;
        self.dry = true;
        let mut buf = std::mem::take(&mut self.chunk);
        let counted = self
            .decompress(method, head, size, &mut buf)
            .and_then(|_| self.chunk_records(&buf, head.offset, true));
        self.chunk = buf;
        self.recover = false;
        self.dry = false;
        counted?;
        Err(self.error(Damage::Truncated {
            offset: head.offset,
            what: String::new(),
        }))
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
        if self.emitted.insert(channel.id) && !self.dry {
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
        if self.dry {
            return Ok(());
        }
        (self.sink)(Event::Message(Message {
            channel: conn,
            log_time: time,
            publish_time: time,
            sequence: None,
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

mod writer;
#[cfg(test)]
use writer::{bag_header_record, fields_bytes, put_record_head, ros_time};
pub use writer::{BagWriter, Compression};

#[cfg(test)]
mod tests;
