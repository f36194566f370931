//! MCAP files, read by a parser of our own: the record layouts are small, and the `mcap`
//! crate's readers panic (or try to allocate petabytes) on damaged input, which fuzzing found.
//! We walk the top-level records, decompress one chunk at a time (zstd, lz4 frames, or none),
//! check its size and CRC, and walk the records inside it. Damage stays local: a truncated
//! file keeps every complete record before the cut (those in the readable start of a cut
//! chunk too, stream-decompressed as far as its data goes), and a corrupt chunk can be skipped
//! under `recover` while the chunks after it are still read. No length read from the file is
//! trusted before it has been checked against what is there.

use super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use rustc_hash::FxHashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

mod summary;
#[cfg(test)]
mod tests;

pub use summary::read_summary;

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

/// What the reader knows about schemas and channels so far.
#[derive(Default)]
struct State {
    schemas: FxHashMap<u16, (String, String, Vec<u8>)>,
    /// Looked up once per message: SipHash was a twentieth of the reader's time.
    channels: FxHashMap<u16, Channel>,
    messages: u64,
    /// Reused decompression buffer.
    chunk: Vec<u8>,
    /// Set while the strict reader counts what `recover` would keep of a cut chunk, for its
    /// error: messages are counted and channels learnt, but nothing is sent.
    dry: bool,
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
            encoding: Encoding::from_name(&message_encoding),
            schema_encoding,
            schema,
            md5sum: None,
        };
        if !self.dry {
            sink(Event::Channel(&channel))?;
        }
        self.channels.insert(id, channel);
        Ok(Ok(()))
    }

    fn message(&mut self, body: &[u8], offset: u64, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        let mut f = Fields::new(body);
        let parsed = (|| Ok::<_, String>((f.u16()?, f.u32()?, f.u64()?, f.u64()?)))();
        let (channel, sequence, log_time, publish_time) = match parsed {
            Ok(v) => v,
            Err(e) => return Ok(Err(e)),
        };
        if !self.channels.contains_key(&channel) {
            return Ok(Err(format!(
                "a message on channel {channel}, which has not been defined"
            )));
        }
        let data = f.rest();
        if !self.dry {
            sink(Event::Message(Message {
                channel: channel as u32,
                log_time: log_time as i64,
                publish_time: publish_time as i64,
                sequence: Some(sequence),
                data,
                offset,
            }))?;
        }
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
        let result = match decompress_chunk(body, &mut buf) {
            Ok(()) => self.chunk_records(&buf, offset, false, sink),
            Err(e) => Ok(Err(e)),
        };
        self.chunk = buf;
        result
    }

    /// What the file holds of a chunk that its end cuts: the records decompressed as far as
    /// the data goes (a stream decoder gives every block before the cut), and each record that
    /// came out whole handled. A cut that leaves the records whole (it falls in padding after
    /// them) reads a whole chunk, checked as any other.
    fn cut_chunk(&mut self, body: &[u8], offset: u64, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        let mut buf = std::mem::take(&mut self.chunk);
        let result = match decompress_cut_chunk(body, &mut buf) {
            Ok(whole) => self.chunk_records(&buf, offset, !whole, sink),
            Err(e) => Ok(Err(e)),
        };
        self.chunk = buf;
        result
    }

    /// The records of a decompressed chunk. `cut`: the chunk ends where the file did, so an
    /// incomplete last record is the end, not damage.
    fn chunk_records(&mut self, buf: &[u8], offset: u64, cut: bool, sink: &mut Sink) -> Result<Parsed<()>, ReadError> {
        for rec in records(buf) {
            let (opcode, inner, _) = match rec {
                Ok(r) => r,
                Err(_) if cut => break,
                Err(e) => return Ok(Err(format!("inside the chunk: {e}"))),
            };
            if let Err(e) = self.record(opcode, inner, offset, sink)? {
                return Ok(Err(format!("inside the chunk: {e}")));
            }
        }
        Ok(Ok(()))
    }
}

/// A chunk record's fields; `data` is what the record holds of the compressed records, which
/// is less than `records_len` where the file is cut.
struct ChunkHead<'a> {
    size: u64,
    crc: u32,
    compression: String,
    records_len: u64,
    data: &'a [u8],
}

impl<'a> ChunkHead<'a> {
    /// The fields, as far as the record holds them; an error only where it is too short.
    fn fields(body: &'a [u8]) -> Parsed<Self> {
        let mut f = Fields::new(body);
        let _start = f.u64()?;
        let _end = f.u64()?;
        let size = f.u64()?;
        let crc = f.u32()?;
        let compression = f.string()?;
        let records_len = f.u64()?;
        let rest = f.rest();
        let data = &rest[..rest.len().min(usize::try_from(records_len).unwrap_or(usize::MAX))];
        Ok(ChunkHead {
            size,
            crc,
            compression,
            records_len,
            data,
        })
    }

    /// The fields, checked for what this reader can decompress.
    fn parse(body: &'a [u8]) -> Parsed<Self> {
        let head = Self::fields(body)?;
        if head.size > MAX_CHUNK_BYTES {
            return Err(format!("a chunk claims to hold {} bytes uncompressed", head.size));
        }
        if !matches!(head.compression.as_str(), "" | "zstd" | "lz4") {
            return Err(format!(
                "chunk compression `{}` is not supported (zstd, lz4 and none are)",
                head.compression
            ));
        }
        Ok(head)
    }

    fn whole(&self) -> bool {
        self.data.len() as u64 == self.records_len
    }

    /// Decompresses what there is of the records into `out`, at most one byte more than the
    /// chunk's size (which shows a size that lies, while bounding what a bomb can make us hold).
    /// On an error, what came out before it stays in `out`.
    fn inflate(&self, out: &mut Vec<u8>) -> Parsed<()> {
        out.clear();
        let limit = self.size + 1;
        // Streamed, growing with the real output, so a lying size cannot reserve gigabytes.
        let reserve = (self.size as usize).min(64 << 20);
        match self.compression.as_str() {
            "zstd" => {
                out.reserve(reserve);
                let dec = zstd::stream::read::Decoder::new(self.data).map_err(|e| format!("bad zstd data: {e}"))?;
                dec.take(limit)
                    .read_to_end(out)
                    .map_err(|e| format!("bad zstd data: {e}"))?;
            }
            "lz4" => {
                out.reserve(reserve);
                let dec = lz4_flex::frame::FrameDecoder::new(self.data);
                dec.take(limit)
                    .read_to_end(out)
                    .map_err(|e| format!("bad lz4 data: {e}"))?;
            }
            _ => out.extend_from_slice(&self.data[..self.data.len().min(limit as usize)]),
        }
        Ok(())
    }
}

/// A chunk's records, decompressed into `out` and checked against its size and CRC.
fn decompress_chunk(body: &[u8], out: &mut Vec<u8>) -> Parsed<()> {
    let head = ChunkHead::parse(body)?;
    if !head.whole() {
        return Err(format!(
            "its records field of {} bytes runs past the end of the {}-byte record",
            head.records_len,
            body.len()
        ));
    }
    head.inflate(out)?;
    if out.len() as u64 != head.size {
        return Err(format!(
            "the chunk decompressed to {} bytes, not the {} its header says",
            out.len(),
            head.size
        ));
    }
    if head.crc != 0 && crc32fast::hash(out) != head.crc {
        return Err("the chunk's CRC does not match its content".into());
    }
    Ok(())
}

/// What a cut chunk record (`body`, as far as the file goes) holds of its records,
/// decompressed into `out` as far as they go: `Ok(true)` when they are all there (and checked
/// as [`decompress_chunk`] checks them). A cut inside the chunk's header leaves nothing.
fn decompress_cut_chunk(body: &[u8], out: &mut Vec<u8>) -> Parsed<bool> {
    out.clear();
    if ChunkHead::fields(body).is_err() {
        // The cut falls in the chunk's own fields: there is nothing to read.
        return Ok(false);
    }
    let head = ChunkHead::parse(body)?;
    if head.whole() {
        return decompress_chunk(body, out).map(|()| true);
    }
    // The compressed data ends at the cut, so the decoder's error there is expected: what
    // came out before it is kept, and walked as far as its records are whole.
    let _ = head.inflate(out);
    Ok(false)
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
fn read_from(r: impl Read, len: u64, path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    let mut reader = Reader {
        r,
        len,
        path,
        opts,
        state: State::default(),
        report: ReadReport::default(),
        body: Vec::new(),
    };
    let mut magic = [0u8; 8];
    if read_exact_or_eof(&mut reader.r, &mut magic).map_err(|e| reader.io(e))? < 8 || &magic != MAGIC {
        return Err(ReadError::NotARecording {
            path: path.to_path_buf(),
            what: "no MCAP magic at the start".into(),
        });
    }
    reader.records(sink)?;
    let mut report = reader.report;
    report.messages = reader.state.messages;
    report.bytes = len;
    Ok(report)
}

/// A read in progress: the stream after the magic, and what it found.
struct Reader<'p, R> {
    r: R,
    len: u64,
    path: &'p Path,
    opts: ReadOptions,
    state: State,
    report: ReadReport,
    /// Reused record buffer.
    body: Vec<u8>,
}

impl<R: Read> Reader<'_, R> {
    fn io(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.to_path_buf(),
            source,
        }
    }

    /// The file is cut short at `offset`; the messages counted are those `recover` keeps.
    fn truncated(&self, offset: u64) -> ReadError {
        ReadError::Truncated {
            path: self.path.to_path_buf(),
            offset,
            len: self.len,
            complete: self.state.messages,
        }
    }

    /// The top-level records, up to the footer or the end of the file.
    fn records(&mut self, sink: &mut Sink) -> Result<(), ReadError> {
        let mut pos = 8u64;
        loop {
            let mut head = [0u8; 9];
            let got = read_exact_or_eof(&mut self.r, &mut head).map_err(|e| self.io(e))?;
            if got < 9 {
                // The file ends without its footer: cut short (at a record boundary when got == 0).
                if !self.opts.recover {
                    return Err(self.truncated(pos + got as u64));
                }
                self.report.skipped.push(format!(
                    "the file ends at byte {} without a footer; everything before was read",
                    self.len
                ));
                return Ok(());
            }
            let opcode = head[0];
            let rec_len = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
            let left = self.len.saturating_sub(pos + 9);
            if rec_len > left {
                return self.cut_record(opcode, pos, rec_len, left, sink);
            }
            self.body.resize(rec_len as usize, 0);
            self.r.read_exact(&mut self.body).map_err(|e| self.io(e))?;
            let damage = match opcode {
                op::CHUNK => self.state.chunk(&self.body, pos, sink)?,
                _ => self.state.record(opcode, &self.body, pos, sink)?,
            };
            if let Err(what) = damage {
                self.damage(pos, opcode, what)?;
            }
            pos += 9 + rec_len;
            if opcode == op::FOOTER {
                return Ok(());
            }
        }
    }

    /// A damaged record: an error, or under recover a note.
    fn damage(&mut self, pos: u64, opcode: u8, what: String) -> Result<(), ReadError> {
        let what = format!("bad record (opcode 0x{opcode:02x}): {what}");
        if !self.opts.recover {
            return Err(ReadError::Corrupt {
                path: self.path.to_path_buf(),
                offset: pos,
                what,
            });
        }
        self.report.skipped.push(format!("byte {pos}: {what}; skipped"));
        Ok(())
    }

    /// The file ends inside the record at `pos`, `left` bytes after its head. A cut chunk
    /// keeps every record of it that is whole; under recover the cut is noted, and without
    /// it the error counts what recover keeps (the chunk's messages are then counted, not
    /// sent).
    fn cut_record(&mut self, opcode: u8, pos: u64, rec_len: u64, left: u64, sink: &mut Sink) -> Result<(), ReadError> {
        if opcode != op::CHUNK {
            if !self.opts.recover {
                return Err(self.truncated(pos));
            }
            self.report.skipped.push(format!(
                "record at byte {pos} runs past the end of the file (cut short); skipped"
            ));
            return Ok(());
        }
        self.body.clear();
        (&mut self.r)
            .take(left)
            .read_to_end(&mut self.body)
            .map_err(|e| self.io(e))?;
        let before = self.state.messages;
        self.state.dry = !self.opts.recover;
        let damage = self.state.cut_chunk(&self.body, pos, sink);
        self.state.dry = false;
        if !self.opts.recover {
            // Damage before the cut ends what recover keeps of the chunk, as counted; the error
            // is the cut.
            let _damage = damage?;
            return Err(self.truncated(pos));
        }
        if let Err(what) = damage? {
            self.report
                .skipped
                .push(format!("byte {pos}: bad record (opcode 0x06): {what}; skipped"));
        }
        self.report.skipped.push(format!(
            "byte {pos}: the file ends (at byte {}) inside a chunk of {rec_len} bytes; kept the {} \
             complete message(s) before the cut",
            self.len,
            self.state.messages - before
        ));
        Ok(())
    }
}

/// Whether `path` starts with the MCAP magic.
pub fn sniff(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}
