//! MCAP files, read by a parser of our own: the record layouts are small, and the `mcap`
//! crate's readers panic (or try to allocate petabytes) on damaged input, which fuzzing found.
//! We walk the top-level records, decompress one chunk at a time (zstd, lz4 frames, or none),
//! check its size and CRC, and walk the records inside it. Damage stays local: a truncated
//! file keeps every complete record before the cut, and a corrupt chunk can be skipped under
//! `recover` while the chunks after it are still read. No length read from the file is trusted
//! before it has been checked against what is there.

use super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const STATISTICS: u8 = 0x0B;
}

/// A chunk may not claim to decompress to more than this (real chunks are a few MiB).
const MAX_CHUNK_BYTES: u64 = 4 << 30;

/// Little-endian fields of one record body, every read bounds-checked.
struct Fields<'a> {
    b: &'a [u8],
    pos: usize,
}

type Parsed<T> = Result<T, String>;

impl<'a> Fields<'a> {
    fn new(b: &'a [u8]) -> Self {
        Fields { b, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Parsed<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len()).ok_or_else(|| {
            format!(
                "a field of {n} bytes at {} runs past the end of its {}-byte record",
                self.pos,
                self.b.len()
            )
        })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self) -> Parsed<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u16(&mut self) -> Parsed<u16> {
        Ok(u16::from_le_bytes(self.array()?))
    }
    fn u32(&mut self) -> Parsed<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    fn u64(&mut self) -> Parsed<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    fn bytes32(&mut self) -> Parsed<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    fn string(&mut self) -> Parsed<String> {
        String::from_utf8(self.bytes32()?.to_vec()).map_err(|_| "a string field is not UTF-8".to_string())
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.pos..];
        self.pos = self.b.len();
        s
    }
}

/// Records inside a byte buffer (a chunk's records or the summary section): (opcode, body, offset).
fn records(buf: &[u8]) -> impl Iterator<Item = Parsed<(u8, &[u8], usize)>> {
    let mut pos = 0usize;
    std::iter::from_fn(move || {
        if pos >= buf.len() {
            return None;
        }
        let at = pos;
        let Some(head) = buf.get(pos..pos + 9) else {
            pos = buf.len();
            return Some(Err(format!("a record header at {at} is cut short")));
        };
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        let end = (pos as u64 + 9).checked_add(len).filter(|&e| e <= buf.len() as u64);
        let Some(end) = end else {
            pos = buf.len();
            return Some(Err(format!("a record at {at} claims {len} bytes, more than there are")));
        };
        let body = &buf[pos + 9..end as usize];
        pos = end as usize;
        Some(Ok((head[0], body, at)))
    })
}

fn encoding_of(s: &str) -> Encoding {
    match s {
        "ros1" => Encoding::Ros1,
        "cdr" => Encoding::Cdr,
        "json" => Encoding::Json,
        "protobuf" => Encoding::Protobuf,
        other => Encoding::Other(other.to_string()),
    }
}

/// What the reader knows about schemas and channels so far.
#[derive(Default)]
struct State {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, Channel>,
    messages: u64,
    /// Reused decompression buffer.
    chunk: Vec<u8>,
}

impl State {
    fn schema(&mut self, body: &[u8]) -> Parsed<()> {
        let mut f = Fields::new(body);
        let id = f.u16()?;
        let name = f.string()?;
        let encoding = f.string()?;
        let data = f.bytes32()?.to_vec();
        self.schemas.entry(id).or_insert((name, encoding, data));
        Ok(())
    }

    fn channel(&mut self, body: &[u8], sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        let parsed = (|| {
            let mut f = Fields::new(body);
            Ok((f.u16()?, f.u16()?, f.string()?, f.string()?))
        })();
        let (id, schema_id, topic, message_encoding) = match parsed {
            Ok(v) => v,
            Err(e) => return Ok(Err(e)),
        };
        if self.channels.contains_key(&id) {
            return Ok(Ok(()));
        }
        let (type_name, schema_encoding, schema) = match schema_id {
            0 => (String::new(), String::new(), Vec::new()),
            sid => match self.schemas.get(&sid) {
                Some(s) => s.clone(),
                None => {
                    return Ok(Err(format!(
                        "channel `{topic}` refers to schema {sid}, which has not been defined"
                    )))
                }
            },
        };
        let channel = Channel {
            id: id as u32,
            topic,
            type_name,
            encoding: encoding_of(&message_encoding),
            schema_encoding,
            schema,
            md5sum: None,
        };
        sink(Event::Channel(&channel))?;
        self.channels.insert(id, channel);
        Ok(Ok(()))
    }

    fn message(&mut self, body: &[u8], offset: u64, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        let mut f = Fields::new(body);
        let parsed = (|| Ok::<_, String>((f.u16()?, f.u32()?, f.u64()?, f.u64()?)))();
        let (channel, _sequence, log_time, publish_time) = match parsed {
            Ok(v) => v,
            Err(e) => return Ok(Err(e)),
        };
        if !self.channels.contains_key(&channel) {
            return Ok(Err(format!(
                "a message on channel {channel}, which has not been defined"
            )));
        }
        let data = f.rest();
        sink(Event::Message(Message {
            channel: channel as u32,
            log_time: log_time as i64,
            publish_time: publish_time as i64,
            data,
            offset,
        }))?;
        self.messages += 1;
        Ok(Ok(()))
    }

    /// One record at the top level or inside a chunk. The outer `Result` is the sink's; the
    /// inner one is damage in the record.
    fn record(&mut self, opcode: u8, body: &[u8], offset: u64, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        match opcode {
            op::SCHEMA => Ok(self.schema(body)),
            op::CHANNEL => self.channel(body, sink),
            op::MESSAGE => self.message(body, offset, sink),
            _ => Ok(Ok(())),
        }
    }

    /// Decompress and check a chunk, then handle the records inside it.
    fn chunk(&mut self, body: &[u8], offset: u64, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        let mut buf = std::mem::take(&mut self.chunk);
        let result = (|| {
            if let Err(e) = decompress_chunk(body, &mut buf) {
                return Ok(Err(e));
            }
            for rec in records(&buf) {
                let (opcode, inner, _) = match rec {
                    Ok(r) => r,
                    Err(e) => return Ok(Err(format!("inside the chunk: {e}"))),
                };
                if let Err(e) = self.record(opcode, inner, offset, sink)? {
                    return Ok(Err(format!("inside the chunk: {e}")));
                }
            }
            Ok(Ok(()))
        })();
        self.chunk = buf;
        result
    }
}

/// A chunk's records, decompressed into `out` and checked against its size and CRC.
fn decompress_chunk(body: &[u8], out: &mut Vec<u8>) -> Parsed<()> {
    let mut f = Fields::new(body);
    let _start = f.u64()?;
    let _end = f.u64()?;
    let size = f.u64()?;
    let crc = f.u32()?;
    let compression = f.string()?;
    let n = f.u64()? as usize;
    let data = f.take(n)?;
    if size > MAX_CHUNK_BYTES {
        return Err(format!("a chunk claims to hold {size} bytes uncompressed"));
    }
    out.clear();
    match compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            // Streamed, growing with the real output, so a lying size cannot reserve gigabytes.
            out.reserve((size as usize).min(64 << 20));
            let dec = zstd::stream::read::Decoder::new(data).map_err(|e| format!("bad zstd data: {e}"))?;
            dec.take(size + 1)
                .read_to_end(out)
                .map_err(|e| format!("bad zstd data: {e}"))?;
        }
        "lz4" => {
            // Grow with the real output: a lying size field must not become an allocation.
            out.reserve((size as usize).min(64 << 20));
            let mut dec = lz4_flex::frame::FrameDecoder::new(data).take(size + 1);
            dec.read_to_end(out).map_err(|e| format!("bad lz4 data: {e}"))?;
        }
        other => {
            return Err(format!(
                "chunk compression `{other}` is not supported (zstd, lz4 and none are)"
            ))
        }
    }
    if out.len() as u64 != size {
        return Err(format!(
            "the chunk decompressed to {} bytes, not the {size} its header says",
            out.len()
        ));
    }
    if crc != 0 && crc32fast::hash(out) != crc {
        return Err("the chunk's CRC does not match its content".into());
    }
    Ok(())
}

fn read_exact_or_eof(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Stream an MCAP file's channels and messages to `sink`, in file order.
pub fn read(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let io = |e| ReadError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    read_from(BufReader::with_capacity(1 << 20, file), len, path, opts, sink)
}

/// [`read`] over an MCAP file already in memory; `name` stands for it in errors (the fuzz
/// targets and damage tests read bytes, no file).
pub fn read_bytes(bytes: &[u8], name: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    read_from(bytes, bytes.len() as u64, name, opts, sink)
}

/// The reader proper, over any byte stream of `len` bytes.
fn read_from(
    mut r: impl Read,
    len: u64,
    path: &Path,
    opts: ReadOptions,
    sink: &mut Sink,
) -> Result<ReadReport, ReadError> {
    let io = |e| ReadError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut magic = [0u8; 8];
    if read_exact_or_eof(&mut r, &mut magic).map_err(io)? < 8 || &magic != MAGIC {
        return Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "no MCAP magic at the start".into(),
        });
    }
    let mut state = State::default();
    let mut report = ReadReport::default();
    let mut pos = 8u64;
    let mut body = Vec::new();
    let truncated = |state: &State, offset: u64| ReadError::Truncated {
        path: path.to_path_buf(),
        offset,
        len,
        complete: state.messages,
    };
    loop {
        let mut head = [0u8; 9];
        let got = read_exact_or_eof(&mut r, &mut head).map_err(io)?;
        if got < 9 {
            // The file ends without its footer: cut short (at a record boundary when got == 0).
            if opts.recover {
                report.skipped.push(format!(
                    "the file ends at byte {len} without a footer; everything before was read"
                ));
                break;
            }
            return Err(truncated(&state, pos + got as u64));
        }
        let opcode = head[0];
        let rec_len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
        if rec_len > len.saturating_sub(pos + 9) {
            if opts.recover {
                report.skipped.push(format!(
                    "record at byte {pos} runs past the end of the file (cut short); skipped"
                ));
                break;
            }
            return Err(truncated(&state, pos));
        }
        body.resize(rec_len as usize, 0);
        r.read_exact(&mut body).map_err(io)?;
        let damage = match opcode {
            op::CHUNK => state.chunk(&body, pos, sink)?,
            _ => state.record(opcode, &body, pos, sink)?,
        };
        if let Err(what) = damage {
            let what = format!("bad record (opcode 0x{opcode:02x}): {what}");
            if !opts.recover {
                return Err(ReadError::Corrupt {
                    path: path.to_path_buf(),
                    offset: pos,
                    what,
                });
            }
            report.skipped.push(format!("byte {pos}: {what}; skipped"));
        }
        pos += 9 + rec_len;
        if opcode == op::FOOTER {
            break;
        }
    }
    report.messages = state.messages;
    report.bytes = len;
    Ok(report)
}

/// Whether `path` starts with the MCAP magic.
pub fn sniff(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}

/// What an MCAP summary section says: channels (id, topic, schema name, encoding), message
/// counts per channel, and the time range.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub channels: Vec<(u16, String, String, String)>,
    pub counts: HashMap<u16, u64>,
    pub message_start_time: u64,
    pub message_end_time: u64,
}

/// Read the summary section, if the file has one with statistics; `None` otherwise (the
/// caller then scans the file).
pub fn read_summary(path: &Path) -> Option<Summary> {
    let mut file = File::open(path).ok()?;
    let len = file.metadata().ok()?.len();
    // Footer record (1 + 8 + 20 bytes) then the closing magic.
    let footer_at = len.checked_sub(8 + 29)?;
    file.seek(SeekFrom::Start(footer_at)).ok()?;
    let mut tail = [0u8; 37];
    file.read_exact(&mut tail).ok()?;
    if &tail[29..] != MAGIC || tail[0] != op::FOOTER {
        return None;
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().ok()?);
    if summary_start == 0 || summary_start >= footer_at || footer_at - summary_start > MAX_CHUNK_BYTES {
        return None;
    }
    file.seek(SeekFrom::Start(summary_start)).ok()?;
    let mut buf = vec![0u8; (footer_at - summary_start) as usize];
    file.read_exact(&mut buf).ok()?;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut summary = Summary::default();
    let mut have_stats = false;
    for rec in records(&buf) {
        let (opcode, body, _) = rec.ok()?;
        let mut f = Fields::new(body);
        match opcode {
            op::SCHEMA => {
                let id = f.u16().ok()?;
                schemas.insert(id, f.string().ok()?);
            }
            op::CHANNEL => {
                let (id, sid, topic, enc) = (f.u16().ok()?, f.u16().ok()?, f.string().ok()?, f.string().ok()?);
                summary
                    .channels
                    .push((id, topic, schemas.get(&sid).cloned().unwrap_or_default(), enc));
            }
            op::STATISTICS => {
                let _messages = f.u64().ok()?;
                let (_schemas, _channels, _attachments, _metadata, _chunks) = (
                    f.u16().ok()?,
                    f.u32().ok()?,
                    f.u32().ok()?,
                    f.u32().ok()?,
                    f.u32().ok()?,
                );
                summary.message_start_time = f.u64().ok()?;
                summary.message_end_time = f.u64().ok()?;
                let map = f.bytes32().ok()?;
                let mut m = Fields::new(map);
                while m.pos < map.len() {
                    let (id, n) = (m.u16().ok()?, m.u64().ok()?);
                    summary.counts.insert(id, n);
                }
                have_stats = true;
            }
            _ => {}
        }
    }
    have_stats.then_some(summary)
}
