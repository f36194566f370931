//! ROS 2 bags: a folder of `metadata.yaml` plus `.db3` (SQLite) or `.mcap` storage files, or one
//! `.db3` (or `.db3.zstd`, `.mcap.zstd`) storage file given alone; an `.mcap` one alone is an
//! MCAP file. Old `.db3` bags carry no message definitions; the decoders then fall back to the
//! bundled standard ones.
//!
//! metadata.yaml's `compression_mode` is honoured: FILE (each storage file one zstd stream,
//! decompressed to a scratch file beside the system's temporary files and read from there) and
//! MESSAGE (each payload a zstd frame, decompressed before it reaches the sink). Under
//! `recover`, a storage file that cannot be read (empty, cut short, not SQLite) is skipped and
//! reported, and the bag's other files are kept.

mod db3;
mod metadata;

use super::{Event, Message, ReadOptions, ReadReport, Sink};
use crate::ReadError;
use metadata::Compression;
use std::io::Read;
use std::path::{Path, PathBuf};

pub use db3::sniff as sniff_db3;

/// The zstd frame magic (RFC 8878), little endian on disk.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];
/// No message is decompressed past this (Arrow's columns hold at most 2 GiB per batch anyway).
const MAX_MESSAGE_BYTES: u64 = 1 << 31;

/// Whether `dir` looks like a ROS 2 bag folder.
pub fn is_bag_dir(dir: &Path) -> bool {
    dir.is_dir() && dir.join("metadata.yaml").is_file()
}

/// Whether a file is a storage file of a bag compressed in FILE mode (`NAME_0.db3.zstd`,
/// `NAME_0.mcap.zstd`): a zstd stream under such a name.
pub fn is_compressed_storage(path: &Path, head: &[u8]) -> bool {
    let name = path.to_string_lossy();
    head.starts_with(&ZSTD_MAGIC) && (name.ends_with(".db3.zstd") || name.ends_with(".mcap.zstd"))
}

/// The storage files of a bag, in order: a folder's (as its metadata.yaml lists them), or the
/// one storage file given.
pub fn storage_files(path: &Path) -> Result<Vec<PathBuf>, ReadError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    Ok(metadata::read(path)?
        .files
        .into_iter()
        .filter(|f| f.present)
        .map(|f| f.path)
        .collect())
}

/// Stream every storage file of the bag (a folder, or one `.db3` file).
pub fn read(path: &Path, opts: ReadOptions, sink: &mut Sink) -> Result<ReadReport, ReadError> {
    if path.is_file() {
        return read_file(path, Compression::None, opts, sink);
    }
    let bag = metadata::read(path)?;
    let present = bag.files.iter().filter(|f| f.present).count();
    let mut total = ReadReport::default();
    for (k, file) in bag.files.iter().enumerate() {
        if !file.present {
            let what = metadata::missing(path, file);
            if !opts.recover {
                return Err(ReadError::Other(format!(
                    "{what}; restore it, or use --recover to read the {present} storage file(s) that are there"
                )));
            }
            total.lost_messages += file.expected_messages.unwrap_or(0);
            total.skipped.push(format!("{what}; skipped"));
            continue;
        }
        // Channel ids are per file: keep them apart across the files of one bag.
        let base = (k as u32) << 16;
        let mut delivered = 0u64;
        let mut remap = |ev: Event<'_>| -> Result<(), ReadError> {
            match ev {
                Event::Channel(c) => {
                    let mut c = c.clone();
                    c.id += base;
                    sink(Event::Channel(&c))
                }
                Event::Message(mut m) => {
                    m.channel += base;
                    delivered += 1;
                    sink(Event::Message(m))
                }
            }
        };
        match read_file(&file.path, bag.compression, opts, &mut remap) {
            Ok(report) => {
                total.messages += report.messages;
                total.bytes += report.bytes;
                total.lost_messages += report.lost_messages;
                total.skipped.extend(report.skipped);
            }
            // The sink's own errors are never damage to skip.
            Err(e) if opts.recover && !matches!(e, ReadError::Sink(_)) => {
                let lost = file.expected_messages.map(|n| n.saturating_sub(delivered));
                total.messages += delivered;
                total.lost_messages += lost.unwrap_or(0);
                total.bytes += std::fs::metadata(&file.path).map(|m| m.len()).unwrap_or(0);
                total.skipped.push(format!(
                    "{}; storage file skipped after {delivered} message(s){}",
                    cause(&e),
                    lost.map(|n| format!(" ({n} of the {} metadata.yaml counts in it lost)", n + delivered))
                        .unwrap_or_default()
                ));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(total)
}

/// An error as a cause, without the advice to use `--recover` (for what recover skipped).
fn cause(e: &ReadError) -> String {
    match e {
        ReadError::Corrupt { path, offset, what } => {
            format!("{}: corrupt data at byte {offset}: {what}", path.display())
        }
        ReadError::Truncated { path, offset, len, .. } => {
            format!("{}: cut short at byte {offset} (of {len})", path.display())
        }
        other => other.to_string(),
    }
}

fn head_of(path: &Path) -> Result<Vec<u8>, ReadError> {
    let mut head = Vec::with_capacity(16);
    std::fs::File::open(path)
        .and_then(|f| f.take(16).read_to_end(&mut head))
        .map_err(|e| ReadError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
    Ok(head)
}

/// One storage file: decompressed first if it is a zstd stream, its payloads decompressed
/// if the bag compresses messages.
fn read_file(
    path: &Path,
    compression: Compression,
    opts: ReadOptions,
    sink: &mut Sink,
) -> Result<ReadReport, ReadError> {
    let head = head_of(path)?;
    if head.starts_with(&ZSTD_MAGIC) {
        return read_compressed_file(path, compression, opts, sink);
    }
    if compression == Compression::File && path.to_string_lossy().ends_with(".zstd") {
        return Err(ReadError::Corrupt {
            path: path.to_path_buf(),
            offset: 0,
            what: "metadata.yaml says compression_mode FILE, but the file is no zstd stream".into(),
        });
    }
    if compression != Compression::Message {
        return read_storage(path, &head, path, opts, sink);
    }
    let mut unzip = Unzip::new(path, opts)?;
    let mut inner = |ev: Event<'_>| unzip.pass(ev, sink);
    let mut report = read_storage(path, &head, path, opts, &mut inner)?;
    unzip.account(&mut report);
    Ok(report)
}

/// A storage file, by its content: MCAP or SQLite. `shown` names it in errors.
fn read_storage(
    path: &Path,
    head: &[u8],
    shown: &Path,
    opts: ReadOptions,
    sink: &mut Sink,
) -> Result<ReadReport, ReadError> {
    if super::mcap::sniff(head) {
        super::mcap::read(path, opts, sink)
    } else if head.is_empty() || db3::sniff(head) {
        // db3 names an empty file plainly.
        db3::read(path, opts, sink)
    } else {
        Err(ReadError::Corrupt {
            path: shown.to_path_buf(),
            offset: 0,
            what: "a storage file that is neither SQLite (.db3) nor MCAP".into(),
        })
    }
}

/// Payload decompression for `compression_mode: MESSAGE`.
struct Unzip<'p> {
    path: &'p Path,
    recover: bool,
    bulk: zstd::bulk::Decompressor<'static>,
    buf: Vec<u8>,
    /// Messages that did not decompress (skipped under recover), and the first one's cause.
    bad: u64,
    first_bad: Option<String>,
}

impl<'p> Unzip<'p> {
    fn new(path: &'p Path, opts: ReadOptions) -> Result<Self, ReadError> {
        let bulk = zstd::bulk::Decompressor::new().map_err(|e| ReadError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Ok(Unzip {
            path,
            recover: opts.recover,
            bulk,
            buf: Vec::new(),
            bad: 0,
            first_bad: None,
        })
    }

    fn pass(&mut self, ev: Event<'_>, sink: &mut Sink) -> Result<(), ReadError> {
        let Event::Message(m) = ev else {
            return sink(ev);
        };
        match self.decompress(m.data) {
            Ok(()) => sink(Event::Message(Message { data: &self.buf, ..m })),
            Err(why) => {
                let what = format!(
                    "the payload of message {} does not decompress ({why}); metadata.yaml says compression_mode \
                     MESSAGE, so each payload should be one zstd frame",
                    m.offset
                );
                if !self.recover {
                    return Err(ReadError::Corrupt {
                        path: self.path.to_path_buf(),
                        offset: m.offset,
                        what,
                    });
                }
                self.bad += 1;
                self.first_bad.get_or_insert(what);
                Ok(())
            }
        }
    }

    fn decompress(&mut self, data: &[u8]) -> Result<(), String> {
        if !data.starts_with(&ZSTD_MAGIC) {
            return Err("it is no zstd frame".into());
        }
        self.buf.clear();
        if let Ok(Some(n)) = zstd::zstd_safe::get_frame_content_size(data) {
            if n > MAX_MESSAGE_BYTES {
                return Err(format!(
                    "its frame says {n} bytes, more than lfdpipe takes for one message"
                ));
            }
            self.buf.reserve(n as usize);
            if self.bulk.decompress_to_buffer(data, &mut self.buf).is_ok() {
                return Ok(());
            }
            // Several frames, or a wrong size in the header: the stream decoder sorts it out.
            self.buf.clear();
        }
        let decoder = zstd::stream::read::Decoder::with_buffer(data).map_err(|e| e.to_string())?;
        decoder
            .take(MAX_MESSAGE_BYTES + 1)
            .read_to_end(&mut self.buf)
            .map_err(|e| e.to_string())?;
        if self.buf.len() as u64 > MAX_MESSAGE_BYTES {
            return Err("it decompresses to more than lfdpipe takes for one message".into());
        }
        Ok(())
    }

    /// Moves the messages skipped from the reader's count to the lost ones.
    fn account(&self, report: &mut ReadReport) {
        if let Some(first) = &self.first_bad {
            report.messages = report.messages.saturating_sub(self.bad);
            report.lost_messages += self.bad;
            report.skipped.push(format!(
                "{}: {first}; {} message(s) skipped",
                self.path.display(),
                self.bad
            ));
        }
    }
}

/// A decompressed copy of a storage file, removed (with any SQLite side files) when dropped.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        for side in ["-wal", "-shm", "-journal"] {
            let mut p = self.0.as_os_str().to_owned();
            p.push(side);
            let _ = std::fs::remove_file(p);
        }
    }
}

/// A storage file that is one zstd stream (`compression_mode: FILE`): decompressed to a
/// scratch file, read from there, errors naming the compressed file.
fn read_compressed_file(
    path: &Path,
    compression: Compression,
    opts: ReadOptions,
    sink: &mut Sink,
) -> Result<ReadReport, ReadError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| ReadError::Io { path: p, source: e }
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".zstd").to_string())
        .unwrap_or_default();
    let scratch = Scratch(lfdpipe_fsx::temp_path_for(
        &std::env::temp_dir().join(format!("lfdpipe-{name}")),
    ));
    let mut out = std::fs::File::create_new(&scratch.0).map_err(io(&scratch.0))?;
    let input = std::fs::File::open(path).map_err(io(path))?;
    let mut decoder = zstd::stream::read::Decoder::new(input).map_err(io(path))?;
    let copied = std::io::copy(&mut decoder, &mut out);
    drop(out);
    let mut notes = Vec::new();
    if let Err(e) = copied {
        let what = format!("the zstd stream does not decompress to its end ({e})");
        if !opts.recover {
            return Err(ReadError::Corrupt {
                path: path.to_path_buf(),
                offset: 0,
                what: format!("{what}; metadata.yaml says compression_mode FILE"),
            });
        }
        notes.push(format!("{}: {what}; the part that does is read", path.display()));
    }
    let head = head_of(&scratch.0)?;
    let inner = if compression == Compression::Message {
        Compression::Message
    } else {
        Compression::None
    };
    let result = if inner == Compression::Message {
        let mut unzip = Unzip::new(path, opts)?;
        let mut pass = |ev: Event<'_>| unzip.pass(ev, sink);
        let r = read_storage(&scratch.0, &head, path, opts, &mut pass);
        r.map(|mut report| {
            unzip.account(&mut report);
            report
        })
    } else {
        read_storage(&scratch.0, &head, path, opts, sink)
    };
    let mut report = result.map_err(|e| renamed(e, &scratch.0, path))?;
    let shown = |s: &str| s.replace(&scratch.0.display().to_string(), &path.display().to_string());
    report.skipped = notes
        .into_iter()
        .chain(report.skipped.iter().map(|s| shown(s)))
        .collect();
    report.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(report)
}

/// `e` naming `real` where it names `scratch`.
fn renamed(e: ReadError, scratch: &Path, real: &Path) -> ReadError {
    let fix = |p: PathBuf| if p == scratch { real.to_path_buf() } else { p };
    match e {
        ReadError::Io { path, source } => ReadError::Io {
            path: fix(path),
            source,
        },
        ReadError::Truncated {
            path,
            offset,
            len,
            complete,
        } => ReadError::Truncated {
            path: fix(path),
            offset,
            len,
            complete,
        },
        ReadError::Corrupt { path, offset, what } => ReadError::Corrupt {
            path: fix(path),
            offset,
            what,
        },
        ReadError::NotARecording { path, what } => ReadError::NotARecording { path: fix(path), what },
        other => other,
    }
}

#[cfg(test)]
mod tests;
