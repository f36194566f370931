//! `lfdpipe inspect RECORDING`: topics, types, message counts and time range, without decoding.
//! An MCAP file's summary section answers at once where it can alone (it has statistics and
//! repeats the channels and their schemas); other recordings, and MCAP files whose summary
//! cannot answer (none, cut short, channels or schemas left out of it), are scanned.

use super::recording::{self, Format};
use super::source::{Event, ReadOptions};
use crate::ReadError;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub topic: String,
    pub type_name: String,
    pub encoding: String,
    pub count: u64,
    pub first_log_time: Option<i64>,
    pub last_log_time: Option<i64>,
}

#[derive(Debug, Clone)]
pub struct RecordingInfo {
    pub path: String,
    pub format: &'static str,
    pub bytes: u64,
    pub messages: u64,
    pub first_log_time: Option<i64>,
    pub last_log_time: Option<i64>,
    /// Whether the answer came from an index (MCAP summary) rather than a scan.
    pub from_index: bool,
    pub topics: Vec<TopicInfo>,
    /// Damage found on the way (the scan goes on past it).
    pub problems: Vec<String>,
}

/// One entry per channel of the summary, if the summary can answer alone (see
/// [`read_summary`](super::source::mcap::read_summary)); per-topic times are not in it.
fn from_mcap_summary(path: &Path) -> Option<(Vec<TopicInfo>, i64, i64)> {
    let summary = super::source::mcap::read_summary(path)?;
    let topics = summary
        .channels
        .iter()
        .map(|(id, topic, type_name, encoding)| TopicInfo {
            topic: topic.clone(),
            type_name: type_name.clone(),
            encoding: encoding.clone(),
            count: summary.counts.get(id).copied().unwrap_or(0),
            first_log_time: None,
            last_log_time: None,
        })
        .collect();
    Some((
        topics,
        summary.message_start_time as i64,
        summary.message_end_time as i64,
    ))
}

/// Channels that share a topic and type as one topic (MCAP may declare a topic once per file
/// or more), sorted by topic and type.
fn merge(channels: impl IntoIterator<Item = TopicInfo>) -> Vec<TopicInfo> {
    let mut merged: BTreeMap<(String, String), TopicInfo> = BTreeMap::new();
    for t in channels {
        let e = merged
            .entry((t.topic.clone(), t.type_name.clone()))
            .or_insert(TopicInfo {
                count: 0,
                first_log_time: None,
                last_log_time: None,
                ..t.clone()
            });
        e.count += t.count;
        e.first_log_time = [e.first_log_time, t.first_log_time].into_iter().flatten().min();
        e.last_log_time = [e.last_log_time, t.last_log_time].into_iter().flatten().max();
    }
    merged.into_values().collect()
}

pub fn inspect_recording(path: &Path) -> Result<RecordingInfo, ReadError> {
    let format = recording::detect(path)?;
    let bytes = recording::files_of(path, format)?
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let mut info = RecordingInfo {
        path: path.display().to_string(),
        format: format.name(),
        bytes,
        messages: 0,
        first_log_time: None,
        last_log_time: None,
        from_index: false,
        topics: vec![],
        problems: vec![],
    };
    if format == Format::Mcap {
        if let Some((topics, start, end)) = from_mcap_summary(path) {
            info.topics = merge(topics);
            info.messages = info.topics.iter().map(|t| t.count).sum();
            if info.messages > 0 {
                info.first_log_time = Some(start);
                info.last_log_time = Some(end);
            }
            info.from_index = true;
            return Ok(info);
        }
    }
    let mut channels: BTreeMap<u32, TopicInfo> = BTreeMap::new();
    let mut sink = |ev: Event<'_>| -> Result<(), ReadError> {
        match ev {
            Event::Channel(c) => {
                channels.entry(c.id).or_insert(TopicInfo {
                    topic: c.topic.clone(),
                    type_name: c.type_name.clone(),
                    encoding: c.encoding.name().to_string(),
                    count: 0,
                    first_log_time: None,
                    last_log_time: None,
                });
            }
            Event::Message(m) => {
                if let Some(t) = channels.get_mut(&m.channel) {
                    t.count += 1;
                    t.first_log_time = Some(t.first_log_time.map_or(m.log_time, |f| f.min(m.log_time)));
                    t.last_log_time = Some(t.last_log_time.map_or(m.log_time, |l| l.max(m.log_time)));
                }
            }
        }
        Ok(())
    };
    let report = recording::read(path, format, ReadOptions { recover: true }, &mut sink)?;
    info.problems = report.skipped;
    info.topics = merge(channels.into_values());
    info.messages = info.topics.iter().map(|t| t.count).sum();
    info.first_log_time = info.topics.iter().filter_map(|t| t.first_log_time).min();
    info.last_log_time = info.topics.iter().filter_map(|t| t.last_log_time).max();
    Ok(info)
}
