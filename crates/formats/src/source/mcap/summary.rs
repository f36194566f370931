//! An MCAP file's summary section, read for `inspect` without touching the data section. It
//! answers only where it can alone: writers may leave out the statistics, or not repeat the
//! channels or schemas there (they are optional in the summary), and then the caller scans.

use super::{op, records, Fields, MAGIC, MAX_CHUNK_BYTES};
use std::collections::{HashMap, HashSet};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// What an MCAP summary section says: channels (id, topic, schema name, encoding), message
/// counts per channel, and the time range.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub channels: Vec<(u16, String, String, String)>,
    pub counts: HashMap<u16, u64>,
    pub message_start_time: u64,
    pub message_end_time: u64,
}

/// The Statistics record's fields that a summary answer needs.
struct Statistics {
    message_count: u64,
    channel_count: u32,
    start: u64,
    end: u64,
    counts: HashMap<u16, u64>,
}

fn statistics(body: &[u8]) -> Option<Statistics> {
    let mut f = Fields::new(body);
    let message_count = f.u64().ok()?;
    let _schema_count = f.u16().ok()?;
    let channel_count = f.u32().ok()?;
    let (_attachments, _metadata, _chunks) = (f.u32().ok()?, f.u32().ok()?, f.u32().ok()?);
    let start = f.u64().ok()?;
    let end = f.u64().ok()?;
    let map = f.bytes32().ok()?;
    let mut m = Fields::new(map);
    let mut counts = HashMap::new();
    while m.pos < map.len() {
        let (id, n) = (m.u16().ok()?, m.u64().ok()?);
        counts.insert(id, n);
    }
    Some(Statistics {
        message_count,
        channel_count,
        start,
        end,
        counts,
    })
}

/// The summary section's records, if the footer points at one.
fn summary_bytes(path: &Path) -> Option<Vec<u8>> {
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
    Some(buf)
}

/// Read the summary section, if it can say alone what the file holds: it has statistics, and
/// repeats every channel they count and the schema of each. `None` otherwise (no summary, no
/// statistics, channels or schemas left to the data section, counts that do not add up): the
/// caller then scans the file.
pub fn read_summary(path: &Path) -> Option<Summary> {
    let buf = summary_bytes(path)?;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: Vec<(u16, u16, String, String)> = Vec::new();
    let mut stats = None;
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
                channels.push((id, sid, topic, enc));
            }
            op::STATISTICS => stats = Some(statistics(body)?),
            _ => {}
        }
    }
    let stats = stats?;
    let mut ids = HashSet::new();
    let mut summary = Summary {
        channels: Vec::new(),
        counts: stats.counts,
        message_start_time: stats.start,
        message_end_time: stats.end,
    };
    for (id, sid, topic, enc) in channels {
        if !ids.insert(id) {
            continue;
        }
        let type_name = match sid {
            0 => String::new(),
            sid => schemas.get(&sid)?.clone(),
        };
        summary.channels.push((id, topic, type_name, enc));
    }
    let counted = summary.counts.values().try_fold(0u64, |sum, &n| sum.checked_add(n));
    let complete = ids.len() as u64 >= u64::from(stats.channel_count)
        && summary.counts.keys().all(|id| ids.contains(id))
        && counted == Some(stats.message_count);
    complete.then_some(summary)
}
