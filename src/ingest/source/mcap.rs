//! MCAP files. We walk the top-level records ourselves and hand each chunk to the `mcap`
//! crate's sans-io reader, so that damage stays local: a truncated file keeps every complete
//! record before the cut, and a corrupt chunk (CRC mismatch, bad compression) can be skipped
//! under `recover` while the chunks after it are still read. Memory: one chunk at a time.

use super::{Channel, Encoding, Event, Message, ReadOptions, ReadReport, Sink};
use crate::ingest::IngestError;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;

/// What the reader knows about schemas and channels so far.
#[derive(Default)]
struct State {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, Channel>,
    messages: u64,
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

impl State {
    /// Handle one record (top level or from inside a chunk).
    fn record(&mut self, path: &Path, rec: Record<'_>, offset: u64, sink: &mut Sink) -> Result<(), IngestError> {
        match rec {
            Record::Schema { header, data } => {
                self.schemas
                    .entry(header.id)
                    .or_insert((header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(ch) => {
                if self.channels.contains_key(&ch.id) {
                    return Ok(());
                }
                let (type_name, schema_encoding, schema) = match ch.schema_id {
                    0 => (String::new(), String::new(), Vec::new()),
                    id => self.schemas.get(&id).cloned().ok_or_else(|| IngestError::Corrupt {
                        path: path.to_path_buf(),
                        offset,
                        what: format!(
                            "channel `{}` refers to schema {id}, which has not been defined",
                            ch.topic
                        ),
                    })?,
                };
                let channel = Channel {
                    id: ch.id as u32,
                    topic: ch.topic,
                    type_name,
                    encoding: encoding_of(&ch.message_encoding),
                    schema_encoding,
                    schema,
                    md5sum: None,
                };
                sink(Event::Channel(&channel))?;
                self.channels.insert(ch.id, channel);
            }
            Record::Message { header, data } => {
                if !self.channels.contains_key(&header.channel_id) {
                    return Err(IngestError::Corrupt {
                        path: path.to_path_buf(),
                        offset,
                        what: format!("a message on channel {}, which has not been defined", header.channel_id),
                    });
                }
                sink(Event::Message(Message {
                    channel: header.channel_id as u32,
                    log_time: header.log_time as i64,
                    publish_time: header.publish_time as i64,
                    data: &data,
                    offset,
                }))?;
                self.messages += 1;
            }
            _ => {}
        }
        Ok(())
    }

    /// Read the records inside one chunk record (`raw` = opcode, length and body).
    fn chunk(&mut self, path: &Path, raw: &[u8], offset: u64, sink: &mut Sink) -> Result<(), IngestError> {
        let corrupt = |what: String| IngestError::Corrupt {
            path: path.to_path_buf(),
            offset,
            what,
        };
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true);
        let mut reader = LinearReader::new_with_options(options);
        let mut fed = 0usize;
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| corrupt(format!("bad chunk: {e}")))? {
                LinearReadEvent::ReadRequest(n) => {
                    let n = n.min(raw.len() - fed);
                    reader.insert(n).copy_from_slice(&raw[fed..fed + n]);
                    reader.notify_read(n);
                    fed += n;
                }
                LinearReadEvent::Record { opcode, data } => {
                    let rec =
                        mcap::parse_record(opcode, data).map_err(|e| corrupt(format!("bad record in chunk: {e}")))?;
                    self.record(path, rec, offset, sink)?;
                }
            }
        }
        Ok(())
    }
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
pub fn read(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, IngestError> {
    let io = |e| IngestError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut r = BufReader::with_capacity(1 << 20, file);
    let mut magic = [0u8; 8];
    if read_exact_or_eof(&mut r, &mut magic).map_err(io)? < 8 || &magic != MAGIC {
        return Err(IngestError::NotARecording {
            path: path.to_path_buf(),
            what: "no MCAP magic at the start".into(),
        });
    }
    let mut state = State::default();
    let mut report = ReadReport::default();
    let mut pos = 8u64;
    let mut body = Vec::new();
    let truncated = |state: &State, offset: u64| IngestError::Truncated {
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
        let rec_len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if rec_len > len.saturating_sub(pos + 9) {
            if opts.recover {
                report.skipped.push(format!(
                    "record at byte {pos} runs past the end of the file (cut short); skipped"
                ));
                break;
            }
            return Err(truncated(&state, pos));
        }
        body.resize(9 + rec_len as usize, 0);
        body[..9].copy_from_slice(&head);
        r.read_exact(&mut body[9..]).map_err(io)?;
        let result = if opcode == OP_CHUNK {
            state.chunk(path, &body, pos, sink)
        } else {
            match mcap::parse_record(opcode, &body[9..]) {
                Ok(rec) => state.record(path, rec, pos, sink),
                Err(e) => Err(IngestError::Corrupt {
                    path: path.to_path_buf(),
                    offset: pos,
                    what: format!("bad record (opcode 0x{opcode:02x}): {e}"),
                }),
            }
        };
        match result {
            Ok(()) => {}
            Err(IngestError::Corrupt { offset, what, .. }) if opts.recover => {
                report.skipped.push(format!("byte {offset}: {what}; skipped"));
            }
            Err(e) => return Err(e),
        }
        pos += 9 + rec_len;
        if opcode == OP_FOOTER {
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
