//! Reading the topics a map needs out of one recording: each message is decoded, and only
//! the mapped fields are kept (one Arrow array per field path), with the sample times.

use super::fieldpath::{FieldPath, Seen};
use super::map::{is_static_tf_topic, Clock, TrajectoryMap};
use super::tf::TfBuffer;
use crate::decode::ChannelDecoder;
use crate::IngestError;
use arrow::array::{Array, ArrayRef, AsArray, RecordBatch, UInt32Array};
use arrow::datatypes::{DataType, Int64Type};
use lfdpipe_formats::ReadError;
use lfdpipe_formats::{self as formats, Format};
use lfdpipe_formats::{Encoding, Event, ReadOptions, ReadReport};
use std::collections::HashMap;
use std::path::Path;

/// Rows decoded before the mapped fields are taken out and the rest dropped.
const BATCH_ROWS: usize = 16 * 1024;

/// The samples of one topic: times (sorted) and the values of each requested field path.
#[derive(Debug, Clone)]
pub struct TopicSamples {
    pub topic: String,
    pub times: Vec<i64>,
    /// One array per requested path, `times.len()` long, in the order of `paths`.
    pub values: Vec<ArrayRef>,
    pub paths: Vec<FieldPath>,
    /// Whether times are the messages' header stamps (else log times).
    pub header_times: bool,
    /// Per path, the names seen at its selections by value.
    pub seen: Vec<Seen>,
}

impl TopicSamples {
    pub fn column(&self, path: &FieldPath) -> &ArrayRef {
        &self.values[self.path_index(path)]
    }

    pub fn path_index(&self, path: &FieldPath) -> usize {
        self.paths.iter().position(|p| p == path).expect("path was requested")
    }
}

/// What was read from one recording.
pub struct Collected {
    pub topics: HashMap<String, TopicSamples>,
    pub report: ReadReport,
    /// Messages on mapped topics that did not decode (skipped under --recover), in words.
    pub skipped: Vec<String>,
    /// The TF links, when the map has lookups (or the tree was asked for).
    pub tf: Option<TfBuffer>,
}

struct Pending {
    topic: String,
    type_name: String,
    decoder: ChannelDecoder,
    times: Vec<i64>,
    chunks: Vec<Vec<ArrayRef>>,
    decode_errors: u64,
    header: bool,
    seen: Vec<Seen>,
    /// A TF topic (its transforms go to the TF buffer).
    tf: bool,
}

/// The field paths each topic of the map is read for.
pub fn requested_paths(map: &TrajectoryMap) -> HashMap<String, Vec<FieldPath>> {
    let mut out: HashMap<String, Vec<FieldPath>> = HashMap::new();
    let mut add = |topic: &str, path: &FieldPath| {
        let v = out.entry(topic.to_string()).or_default();
        if !v.contains(path) {
            v.push(path.clone());
        }
    };
    for part in map.state.iter().chain(&map.action) {
        if let Some(topic) = part.source.topic() {
            for f in &part.fields {
                add(topic, &f.path);
            }
        }
    }
    for c in &map.columns {
        if let Some(topic) = c.source.topic() {
            add(topic, &c.field.path);
        }
    }
    if let Some(p) = &map.people {
        for path in p.paths() {
            add(&p.topic, &path);
        }
    }
    use super::map::{LabelSource, SketchSource, Split};
    if let Split::Marker(tf) = &map.split {
        add(&tf.topic, &tf.field);
    }
    if let LabelSource::Topic(tf) = &map.label {
        add(&tf.topic, &tf.field);
    }
    if let SketchSource::Topic(tf) = &map.sketch {
        add(&tf.topic, &tf.field);
    }
    if !map.lookups().is_empty() {
        for t in &map.tf_topics {
            out.entry(t.clone()).or_default();
        }
    }
    out
}

fn header_stamp() -> FieldPath {
    FieldPath::parse("header.stamp").expect("valid path")
}

impl Pending {
    /// Take the decoded rows out of the decoder, keeping only the requested fields.
    fn flush(
        &mut self,
        input: &Path,
        paths: &[FieldPath],
        clock: Clock,
        tf: &mut Option<TfBuffer>,
    ) -> Result<(), IngestError> {
        if self.decoder.rows() == 0 {
            return Ok(());
        }
        let batch = self.decoder.take_batch().map_err(IngestError::Batch)?;
        let bad = |what: String| IngestError::Input(format!("{}: topic `{}`: {what}", input.display(), self.topic));
        if let (true, Some(buffer)) = (self.tf, tf.as_mut()) {
            buffer
                .add_batch(&batch, &self.topic, is_static_tf_topic(&self.topic), clock)
                .map_err(|e| IngestError::Input(format!("{}: {e}", input.display())))?;
            if paths.is_empty() {
                return Ok(());
            }
        }
        self.header = clock == Clock::Header && batch.column_by_name("header").is_some();
        self.times.extend(times_of(&batch, clock).map_err(&bad)?);
        let mut arrays = Vec::with_capacity(paths.len());
        self.seen.resize(paths.len(), Seen::default());
        for (p, seen) in paths.iter().zip(&mut self.seen) {
            arrays.push(
                p.extract_seen(&batch, seen)
                    .map_err(|e| bad(format!("field `{p}`: {e}")))?,
            );
        }
        self.chunks.push(arrays);
        Ok(())
    }
}

/// Sample times of a batch. Under `clock = "header"`, messages without a header (commands
/// like geometry_msgs/Twist have none) are placed at their log time.
fn times_of(batch: &RecordBatch, clock: Clock) -> Result<Vec<i64>, String> {
    let use_header = clock == Clock::Header && batch.column_by_name("header").is_some();
    let col = if use_header {
        header_stamp().extract(batch).map_err(|e| {
            format!("clock = \"header\" needs header.stamp to be a time ({e}); use clock = \"log_time\"")
        })?
    } else {
        batch.column_by_name("log_time").cloned().ok_or("no log_time column")?
    };
    let ints = arrow::compute::cast(&col, &DataType::Int64).map_err(|e| format!("header.stamp: {e}"))?;
    let ints = ints.as_primitive::<Int64Type>();
    if ints.null_count() > 0 {
        return Err("a message without a time".into());
    }
    Ok(ints.values().to_vec())
}

/// Read `input`, decoding only the topics of `paths`; the transforms of `tf_topics` go to
/// `tf` (when given).
// Long by design: the sink closure holds the per-topic state of one read; splitting it would mean a struct of borrowed state for one caller.
#[allow(clippy::too_many_lines, clippy::too_many_arguments)]
pub fn collect(
    input: &Path,
    format: Format,
    paths: &HashMap<String, Vec<FieldPath>>,
    clock: Clock,
    recover: bool,
    progress: &(dyn Fn(u64) + Sync),
    mut tf: Option<TfBuffer>,
    tf_topics: &[String],
) -> Result<Collected, IngestError> {
    let mut pending: Vec<Pending> = Vec::new();
    let mut by_channel: HashMap<u32, Option<usize>> = HashMap::new();
    let mut skipped = Vec::new();
    let mut messages = 0u64;
    let mut handle = |ev: Event<'_>| -> Result<(), IngestError> {
        match ev {
            Event::Channel(ch) => {
                if !paths.contains_key(&ch.topic) {
                    by_channel.insert(ch.id, None);
                    return Ok(());
                }
                if let Some(i) = pending.iter().position(|p| p.topic == ch.topic) {
                    if pending[i].type_name != ch.type_name {
                        return Err(IngestError::Input(format!(
                            "{}: topic `{}` carries two types, `{}` and `{}`; a map reads one type per topic",
                            input.display(),
                            ch.topic,
                            pending[i].type_name,
                            ch.type_name
                        )));
                    }
                    by_channel.insert(ch.id, Some(i));
                    return Ok(());
                }
                let decoder = match &ch.encoding {
                    Encoding::Other(e) => Err(IngestError::Read(ReadError::UnknownEncoding {
                        path: input.to_path_buf(),
                        topic: ch.topic.clone(),
                        encoding: e.clone(),
                    })),
                    _ => ChannelDecoder::for_channel(ch).map_err(|what| {
                        IngestError::Read(ReadError::Definition {
                            path: input.to_path_buf(),
                            topic: ch.topic.clone(),
                            type_name: ch.type_name.clone(),
                            what,
                        })
                    }),
                }?;
                pending.push(Pending {
                    topic: ch.topic.clone(),
                    type_name: ch.type_name.clone(),
                    decoder,
                    times: Vec::new(),
                    chunks: Vec::new(),
                    decode_errors: 0,
                    header: false,
                    seen: Vec::new(),
                    tf: tf_topics.contains(&ch.topic),
                });
                by_channel.insert(ch.id, Some(pending.len() - 1));
            }
            Event::Message(m) => {
                messages += 1;
                if messages.is_multiple_of(4096) {
                    progress(m.offset);
                }
                let Some(Some(i)) = by_channel.get(&m.channel).copied() else {
                    return Ok(());
                };
                let p = &mut pending[i];
                if let Err(what) = p.decoder.decode(m.log_time, m.publish_time, m.data) {
                    let err = ReadError::Decode {
                        path: input.to_path_buf(),
                        topic: p.topic.clone(),
                        type_name: p.type_name.clone(),
                        offset: m.offset,
                        what,
                    };
                    if !recover {
                        return Err(err.into());
                    }
                    if p.decode_errors == 0 {
                        skipped.push(format!(
                            "{err}; skipped (further errors on this topic are only counted)"
                        ));
                    }
                    p.decode_errors += 1;
                } else if p.decoder.rows() >= BATCH_ROWS {
                    let topic_paths = &paths[&p.topic];
                    p.flush(input, topic_paths, clock, &mut tf)?;
                }
            }
        }
        Ok(())
    };
    let mut sink = |ev: Event<'_>| handle(ev).map_err(ReadError::from);
    let report = formats::read_recording(input, format, ReadOptions { recover }, &mut sink)?;
    let mut topics = HashMap::new();
    for mut p in pending {
        let topic_paths = paths[&p.topic].clone();
        p.flush(input, &topic_paths, clock, &mut tf)?;
        let values = (0..topic_paths.len())
            .map(|k| {
                let parts: Vec<&dyn Array> = p.chunks.iter().map(|c| c[k].as_ref()).collect();
                if parts.is_empty() {
                    return Ok(arrow::array::new_empty_array(&DataType::Null));
                }
                arrow::compute::concat(&parts).map_err(|source| IngestError::Arrow {
                    what: format!("{}: topic `{}`: joining its batches", input.display(), p.topic),
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut samples = TopicSamples {
            topic: p.topic.clone(),
            times: p.times,
            values,
            seen: {
                let mut seen = p.seen;
                seen.resize(topic_paths.len(), Seen::default());
                seen
            },
            paths: topic_paths,
            header_times: p.header,
        };
        sort_by_time(&mut samples)?;
        topics.insert(p.topic, samples);
    }
    if let Some(t) = tf.as_mut() {
        t.finish();
    }
    Ok(Collected {
        topics,
        report,
        skipped,
        tf,
    })
}

/// Recordings are in log order, but header stamps need not be, and MCAP chunks may overlap:
/// sort (stably, so equal times keep recording order) when needed.
fn sort_by_time(s: &mut TopicSamples) -> Result<(), IngestError> {
    if s.times.windows(2).all(|w| w[0] <= w[1]) {
        return Ok(());
    }
    let mut order: Vec<u32> = (0..s.times.len() as u32).collect();
    order.sort_by_key(|&i| s.times[i as usize]);
    s.times = order.iter().map(|&i| s.times[i as usize]).collect();
    let idx = UInt32Array::from(order);
    for v in &mut s.values {
        *v = arrow::compute::take(v.as_ref(), &idx, None).map_err(|source| IngestError::Arrow {
            what: format!("topic `{}`: ordering its messages by time", s.topic),
            source,
        })?;
    }
    Ok(())
}
