//! Recordings → Parquet: one table per (recording, topic) and an inventory of them. Each
//! recording's tables are written into a temporary folder and moved into place only when the
//! whole recording has been read, so a failure never leaves half a recording behind.

use super::decode::{ChannelDecoder, DefinitionSource};
use super::raw::RawDecoder;
use super::table_writer::TableWriter;
use super::IngestError;
use arrow::array::{ArrayRef, RecordBatch, UInt32Array};
use arrow::datatypes::{DataType, Field, FieldRef, Schema};
use lfdpipe_formats::ReadError;
use lfdpipe_formats::{self as formats, Format};
use lfdpipe_formats::{Channel, Encoding, Event, Message, ReadReport};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterPropertiesBuilder};
use parquet::schema::types::ColumnPath;
use rustc_hash::FxHashMap;
use std::collections::{BTreeSet, HashMap};
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;

/// Rows buffered per topic before they are written out: bounds memory per topic.
const BATCH_ROWS: usize = 16 * 1024;
/// …or bytes of message data, whichever comes first (images, point clouds).
const BATCH_BYTES: usize = 8 << 20;
// Each batch is written as one row group (table_writer), so memory is bounded by topics ×
// BATCH_BYTES plus the writer queue, whatever the recording's size.
/// zstd level 1: most of level 3's ratio on sensor data at about twice the speed.
const ZSTD_LEVEL: i32 = 1;

#[derive(Debug, Clone, Default)]
pub struct IngestOptions {
    /// Only these topics (all when empty).
    pub topics: Vec<String>,
    pub recover: bool,
    /// What to do with a topic that cannot be decoded.
    pub undecodable: Undecodable,
    /// Polled while reading: `true` stops the ingest with [`IngestError::Interrupted`] (the
    /// CLI's Ctrl-C), leaving nothing of it behind.
    pub interrupted: Option<fn() -> bool>,
}

/// What to do with a topic lfdpipe cannot decode (an unknown encoding, no usable definition).
/// Whatever the choice, a topic with no messages never fails a recording.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Undecodable {
    /// Stop with an error naming the topic (the default; `--recover` skips instead).
    #[default]
    Fail,
    /// Leave the topic out; the inventory lists it with its count and the reason.
    Skip,
    /// Keep its messages undecoded: times, sequence and payload bytes.
    Raw,
}

impl Undecodable {
    pub const NAMES: [&'static str; 3] = ["fail", "skip", "raw"];
}

impl std::str::FromStr for Undecodable {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fail" => Ok(Undecodable::Fail),
            "skip" => Ok(Undecodable::Skip),
            "raw" => Ok(Undecodable::Raw),
            _ => Err(format!("`{s}` is none of {}", Undecodable::NAMES.join(", "))),
        }
    }
}

/// How a topic ended up in the tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kept {
    /// Decoded into columns shaped like the message.
    Decoded,
    /// Kept as payload bytes (`--undecodable raw`).
    Raw,
    /// Left out (`--undecodable skip`, `--recover`, or an undecodable topic with no messages).
    Skipped,
}

impl Kept {
    pub fn name(self) -> &'static str {
        match self {
            Kept::Decoded => "decoded",
            Kept::Raw => "raw",
            Kept::Skipped => "skipped",
        }
    }
}

/// One topic of one recording, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSummary {
    pub topic: String,
    pub type_name: String,
    pub encoding: String,
    pub count: u64,
    pub first_log_time: Option<i64>,
    pub last_log_time: Option<i64>,
    /// The table, relative to the output directory (`None`: the topic was skipped).
    pub path: Option<String>,
    pub definition: &'static str,
    /// Messages not written: skipped under `recover` because they did not decode, or all of a
    /// skipped topic's.
    pub decode_errors: u64,
    pub kept: Kept,
    /// Why the topic was kept raw or skipped.
    pub reason: Option<String>,
}

#[derive(Debug, Clone)]
pub struct RecordingSummary {
    /// The input path, as given.
    pub recording: String,
    pub blake3: String,
    pub format: &'static str,
    pub topics: Vec<TopicSummary>,
    pub report: ReadReport,
    /// Problems skipped under `recover`, in words (the reader's and the decoders').
    pub skipped: Vec<String>,
    /// Every topic the recording has, asked for or not (sorted): what a `--topics` that
    /// matched nothing could have named.
    pub recording_topics: Vec<String>,
}

struct TopicTable {
    summary: TopicSummary,
    decoder: TopicDecoder,
    tmp_path: PathBuf,
    /// Whether the writer thread has this table's file open.
    opened: bool,
    pending_bytes: usize,
}

/// A file name for a topic: `/robot/odom` → `robot__odom`.
pub fn topic_file_stem(topic: &str) -> String {
    let t = topic.trim_start_matches('/');
    let s: String = t
        .replace('/', "__")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "root".into()
    } else {
        s
    }
}

/// Leaf columns of the given kind reachable through structs.
fn leaf_columns(schema: &arrow::datatypes::Schema, want: fn(&DataType) -> bool) -> Vec<ColumnPath> {
    fn visit(
        f: &arrow::datatypes::Field,
        prefix: &mut Vec<String>,
        want: fn(&DataType) -> bool,
        out: &mut Vec<ColumnPath>,
    ) {
        prefix.push(f.name().clone());
        match f.data_type() {
            DataType::Struct(children) => children.iter().for_each(|c| visit(c, prefix, want, out)),
            t if want(t) => out.push(ColumnPath::new(prefix.clone())),
            _ => {}
        }
        prefix.pop();
    }
    let mut out = Vec::new();
    for f in schema.fields() {
        visit(f, &mut Vec::new(), want, &mut out);
    }
    out
}

/// Columns whose statistics readers use to skip data: times, integers, flags and text.
fn prunable(t: &DataType) -> bool {
    t.is_integer()
        || matches!(
            t,
            DataType::Timestamp(..) | DataType::Duration(_) | DataType::Boolean | DataType::Utf8
        )
}

/// Byte-array columns (images, point clouds, compressed frames).
fn blob_columns(schema: &arrow::datatypes::Schema) -> Vec<ColumnPath> {
    leaf_columns(schema, |t| matches!(t, DataType::Binary | DataType::FixedSizeBinary(_)))
}

/// Text columns (frame ids, names): the ones that repeat, where a dictionary pays.
fn text_columns(schema: &arrow::datatypes::Schema) -> Vec<ColumnPath> {
    leaf_columns(schema, |t| matches!(t, DataType::Utf8))
}

/// Sensor blobs are large and rarely repeat: a dictionary and min/max statistics only cost time,
/// and LZ4 keeps up with the decoder where zstd would not.
fn blob_settings(props: WriterPropertiesBuilder, col: ColumnPath) -> WriterPropertiesBuilder {
    props
        .set_column_dictionary_enabled(col.clone(), false)
        .set_column_statistics_enabled(col.clone(), EnabledStatistics::None)
        .set_column_compression(col, Compression::LZ4_RAW)
}

/// A table's rows being built: decoded, or kept as bytes.
enum TopicDecoder {
    /// `sequence` holds MCAP's sequence numbers of the rows decoded so far (None for bags,
    /// which keep none): the table's `sequence` column.
    Decoded {
        decoder: ChannelDecoder,
        sequence: Option<Vec<u32>>,
    },
    /// Boxed: four builders, and far fewer raw tables than decoded ones.
    Raw(Box<RawDecoder>),
}

impl TopicDecoder {
    fn decode(&mut self, m: &Message<'_>) -> Result<(), String> {
        match self {
            TopicDecoder::Decoded { decoder, sequence } => {
                decoder.decode(m.log_time, m.publish_time, m.data)?;
                if let Some(sequence) = sequence {
                    sequence.push(m.sequence.unwrap_or(0));
                }
                Ok(())
            }
            TopicDecoder::Raw(r) => {
                r.push(m.log_time, m.publish_time, m.sequence, m.data);
                Ok(())
            }
        }
    }
    fn rows(&self) -> usize {
        match self {
            TopicDecoder::Decoded { decoder, .. } => decoder.rows(),
            TopicDecoder::Raw(r) => r.rows(),
        }
    }
    fn take_batch(&mut self) -> Result<RecordBatch, String> {
        match self {
            TopicDecoder::Decoded { decoder, sequence } => {
                let batch = decoder.take_batch()?;
                match sequence {
                    Some(sequence) => with_sequence(batch, std::mem::take(sequence)),
                    None => Ok(batch),
                }
            }
            TopicDecoder::Raw(r) => r.take_batch(),
        }
    }
}

/// Work for the writer thread: a batch for a topic's table (the first one opens the file).
struct Job {
    table: usize,
    path: PathBuf,
    metadata: Vec<KeyValue>,
    batch: RecordBatch,
}

/// The decoder's end of the writer's queue, counting the batches waiting in it.
struct JobSender {
    jobs: SyncSender<Job>,
    queued: Arc<AtomicUsize>,
}

impl JobSender {
    fn send(&self, job: Job) -> Result<(), IngestError> {
        self.queued.fetch_add(1, Ordering::Relaxed);
        self.jobs.send(job).map_err(|_| IngestError::Writer("stopped"))
    }
}

impl TopicTable {
    /// Hand the rows decoded so far to the writer thread.
    fn flush(&mut self, table: usize, writer: &JobSender) -> Result<(), IngestError> {
        if self.decoder.rows() == 0 && self.opened {
            return Ok(());
        }
        let batch = self.decoder.take_batch().map_err(IngestError::Batch)?;
        let metadata = if self.opened {
            vec![]
        } else {
            vec![
                KeyValue::new("lfdpipe.table".into(), "\"messages\"".to_string()),
                KeyValue::new("topic".into(), self.summary.topic.clone()),
                KeyValue::new("type".into(), self.summary.type_name.clone()),
                KeyValue::new("encoding".into(), self.summary.encoding.clone()),
                KeyValue::new("definition".into(), self.summary.definition.to_string()),
                KeyValue::new("kept".into(), self.summary.kept.name().to_string()),
            ]
        };
        self.opened = true;
        self.pending_bytes = 0;
        writer.send(Job {
            table,
            path: self.tmp_path.clone(),
            metadata,
            batch,
        })
    }
}

fn writer_properties(
    schema: &arrow::datatypes::Schema,
    metadata: Vec<KeyValue>,
) -> Result<WriterProperties, parquet::errors::ParquetError> {
    let level = ZstdLevel::try_new(ZSTD_LEVEL)?;
    let mut props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_key_value_metadata(Some(metadata))
        // Sensor numbers seldom repeat: a dictionary costs more than it saves, so it is kept
        // for text only (measured: the dictionary attempt was the largest cost).
        .set_dictionary_enabled(false);
    for col in text_columns(schema) {
        props = props.set_column_dictionary_enabled(col, true);
    }
    // Values go to the column encoders 64 Ki at a time instead of 1 Ki: fewer per-batch
    // gathers and page checks (~5 % of ingest's time on the bench bag); a page may then
    // overshoot its 1 MiB target by one such batch.
    props = props.set_write_batch_size(64 * 1024);
    // Min/max statistics are what readers prune row groups and pages with: worth keeping on
    // times, counters, ids and names, but on sensor floats (poses, covariances, ranges) nobody
    // filters by them and they cost 15 % of the ingest time (measured on the bench bag).
    props = props.set_statistics_enabled(EnabledStatistics::None);
    for col in leaf_columns(schema, prunable) {
        props = props.set_column_statistics_enabled(col, EnabledStatistics::Page);
    }
    for col in blob_columns(schema) {
        props = blob_settings(props, col);
    }
    Ok(props.build())
}

/// The writer thread: Parquet encoding and compression run here, beside the decoding.
///
/// While batches wait in the queue the writer is what holds ingest back, and the decoder sits
/// blocked on a full queue: a batch's columns are then encoded in parallel, on the core the
/// decoder leaves idle. Otherwise the decoder is the slower side, and encoding in parallel
/// would take CPU from it (measured: 12 % slower on the TF-heavy benchmark mix), so the batch
/// is encoded on this thread alone.
fn write_tables(jobs: Receiver<Job>, queued: &AtomicUsize) -> Result<(), IngestError> {
    let mut writers: HashMap<usize, (PathBuf, TableWriter)> = HashMap::new();
    let pq = |path: &Path, source: parquet::errors::ParquetError| IngestError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    for job in jobs {
        let backlog = queued.fetch_sub(1, Ordering::Relaxed) > 1;
        if let std::collections::hash_map::Entry::Vacant(slot) = writers.entry(job.table) {
            let props = writer_properties(&job.batch.schema(), job.metadata).map_err(|e| pq(&job.path, e))?;
            let file = File::create(&job.path).map_err(|e| IngestError::Io {
                path: job.path.clone(),
                source: e,
            })?;
            let w = TableWriter::try_new(file, job.batch.schema(), props).map_err(|e| pq(&job.path, e))?;
            slot.insert((job.path.clone(), w));
        }
        let (path, w) = writers.get_mut(&job.table).expect("inserted above");
        if job.batch.num_rows() > 0 {
            w.write(&job.batch, backlog).map_err(|e| pq(path, e))?;
        }
    }
    for (_, (path, w)) in writers {
        w.close().map_err(|e| pq(&path, e))?;
    }
    Ok(())
}

/// Ingest one recording into `out` (tables under `out/<name>/`). `name` must be unique among
/// the recordings written to `out`.
pub fn ingest_recording(
    input: &Path,
    display: &str,
    name: &str,
    out: &Path,
    opts: &IngestOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<RecordingSummary, IngestError> {
    let (summary, staged) = stage_recording(input, display, name, out, opts, progress)?;
    staged.commit()?;
    Ok(summary)
}

/// A recording's tables written into a temporary folder beside their place: [`Staged::commit`]
/// moves them into place; dropped uncommitted, the folder is removed, so a failed ingest leaves
/// nothing of itself behind.
pub(crate) struct Staged {
    tmp_dir: PathBuf,
    final_dir: PathBuf,
    committed: bool,
}

impl Staged {
    pub(crate) fn commit(mut self) -> Result<(), IngestError> {
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |e| IngestError::Io { path: p, source: e }
        };
        if self.final_dir.exists() {
            fs::remove_dir_all(&self.final_dir).map_err(io(&self.final_dir))?;
        }
        fs::rename(&self.tmp_dir, &self.final_dir).map_err(io(&self.final_dir))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_dir_all(&self.tmp_dir);
        }
    }
}

/// [`ingest_recording`] up to the move into place.
pub(crate) fn stage_recording(
    input: &Path,
    display: &str,
    name: &str,
    out: &Path,
    opts: &IngestOptions,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<(RecordingSummary, Staged), IngestError> {
    let format = formats::detect(input)?;
    let total_bytes: u64 = formats::files_of(input, format)?
        .iter()
        .filter_map(|f| fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let tmp_dir = out.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = fs::remove_dir_all(&tmp_dir);
    fs::create_dir_all(&tmp_dir).map_err(|e| IngestError::Io {
        path: tmp_dir.clone(),
        source: e,
    })?;
    let staged = Staged {
        tmp_dir,
        final_dir: out.join(name),
        committed: false,
    };
    // Hash on another thread while decoding: the two read the same (cached) pages.
    let (digest, read) = rayon::join(
        || formats::digest(input, format),
        || {
            let job = RecordingJob {
                input,
                format,
                name,
                tmp_dir: &staged.tmp_dir,
                opts,
                total_bytes,
                progress,
            };
            read_tables(&job)
        },
    );
    let digest = digest?;
    let (report, mut topics, skipped, recording_topics) = read?;
    topics.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.type_name.cmp(&b.type_name)));
    let summary = RecordingSummary {
        recording: display.to_string(),
        blake3: digest,
        format: format.name(),
        topics,
        report,
        skipped,
        recording_topics: recording_topics.into_iter().collect(),
    };
    Ok((summary, staged))
}

type Tables = (ReadReport, Vec<TopicSummary>, Vec<String>, BTreeSet<String>);

/// One recording being read into tables in `tmp_dir`.
struct RecordingJob<'a> {
    input: &'a Path,
    format: Format,
    name: &'a str,
    tmp_dir: &'a Path,
    opts: &'a IngestOptions,
    total_bytes: u64,
    progress: &'a (dyn Fn(u64, u64) + Sync),
}

fn read_tables(job: &RecordingJob) -> Result<Tables, IngestError> {
    // Decoding runs here; Parquet encoding on a writer thread, fed through a short queue so
    // that memory stays bounded when the writer falls behind.
    let (jobs, queue) = sync_channel::<Job>(2);
    let queued = Arc::new(AtomicUsize::new(0));
    let jobs = JobSender {
        jobs,
        queued: queued.clone(),
    };
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || write_tables(queue, &queued));
        let decoded = decode_tables(job, &jobs);
        drop(jobs);
        let written = writer.join().map_err(|_| IngestError::Writer("crashed"))?;
        // A writer error explains a decode-side "writer stopped", so it comes first.
        written?;
        decoded
    })
}

/// Where a channel's messages go.
#[derive(Debug, Clone, Copy)]
enum Slot {
    /// Not asked for (`--topics`).
    Filtered,
    /// Into table i.
    Table(usize),
    /// Counted only: left-out topic i.
    Skipped(usize),
    /// Undecodable under `--undecodable fail`: its first message stops the read, but a topic
    /// with no messages never fails the recording.
    Refused(usize),
}

/// A topic with no table: skipped, or refused until it turns out to have messages.
struct LeftOut {
    summary: TopicSummary,
    /// Why it cannot be decoded (taken by the refusal that stops the read).
    error: Option<IngestError>,
}

/// The tables of one recording as they are being decoded.
#[derive(Default)]
struct Topics {
    tables: Vec<TopicTable>,
    left_out: Vec<LeftOut>,
    by_key: HashMap<(String, String), Slot>,
    stems: HashMap<String, usize>,
    /// Problems skipped under `recover` or `--undecodable skip`, in words.
    skipped: Vec<String>,
    /// Whether decoded tables get a `sequence` column (the recording is MCAP).
    sequence: bool,
    /// Every topic of the recording, asked for or not.
    seen: BTreeSet<String>,
}

fn decode_tables(job: &RecordingJob, jobs: &JobSender) -> Result<Tables, IngestError> {
    let RecordingJob {
        input,
        format,
        name,
        tmp_dir,
        opts,
        total_bytes,
        progress,
    } = *job;
    let mut topics = Topics {
        sequence: carries_sequence(input, format)?,
        ..Topics::default()
    };
    let mut by_channel: FxHashMap<u32, Slot> = FxHashMap::default();
    let mut messages = 0u64;
    let mut handle = |ev: Event<'_>| -> Result<(), IngestError> {
        match ev {
            Event::Channel(ch) => {
                let slot = topics.open(ch, input, name, tmp_dir, opts)?;
                by_channel.insert(ch.id, slot);
            }
            Event::Message(m) => {
                messages += 1;
                if messages.is_multiple_of(4096) {
                    progress(m.offset.min(total_bytes), messages);
                    if opts.interrupted.is_some_and(|stop| stop()) {
                        return Err(IngestError::Interrupted {
                            recording: input.to_path_buf(),
                        });
                    }
                }
                match by_channel.get(&m.channel).copied() {
                    None | Some(Slot::Filtered) => {}
                    Some(Slot::Table(i)) => topics.decode(i, &m, input, opts, jobs)?,
                    Some(Slot::Skipped(i)) => topics.left_out[i].summary.decode_errors += 1,
                    Some(Slot::Refused(i)) => return Err(topics.refusal(i)),
                }
            }
        }
        Ok(())
    };
    let mut sink = |ev: Event<'_>| handle(ev).map_err(ReadError::from);
    let report = formats::read_recording(
        input,
        format,
        lfdpipe_formats::ReadOptions { recover: opts.recover },
        &mut sink,
    )?;
    progress(total_bytes, messages);
    let mut summaries = Vec::new();
    for (i, mut t) in topics.tables.into_iter().enumerate() {
        t.flush(i, jobs)?;
        summaries.push(t.summary);
    }
    // Refused topics that never had a message are listed as skipped; they fail nothing.
    summaries.extend(topics.left_out.into_iter().map(|l| l.summary));
    Ok((report, summaries, topics.skipped, topics.seen))
}

impl Topics {
    /// Decodes message `m` into table `i`.
    fn decode(
        &mut self,
        i: usize,
        m: &Message<'_>,
        input: &Path,
        opts: &IngestOptions,
        jobs: &JobSender,
    ) -> Result<(), IngestError> {
        let t = &mut self.tables[i];
        match t.decoder.decode(m) {
            Ok(()) => {
                let s = &mut t.summary;
                s.count += 1;
                s.first_log_time = Some(s.first_log_time.map_or(m.log_time, |f| f.min(m.log_time)));
                s.last_log_time = Some(s.last_log_time.map_or(m.log_time, |l| l.max(m.log_time)));
                t.pending_bytes += m.data.len();
                if t.decoder.rows() >= BATCH_ROWS || t.pending_bytes >= BATCH_BYTES {
                    t.flush(i, jobs)?;
                }
            }
            Err(what) => {
                let err = ReadError::Decode {
                    path: input.to_path_buf(),
                    topic: t.summary.topic.clone(),
                    type_name: t.summary.type_name.clone(),
                    offset: m.offset,
                    what,
                };
                if !opts.recover {
                    return Err(err.into());
                }
                if t.summary.decode_errors == 0 {
                    self.skipped.push(format!(
                        "{err}; skipped (further errors on this topic are only counted)"
                    ));
                }
                t.summary.decode_errors += 1;
            }
        }
        Ok(())
    }

    /// The error for the first message of refused topic `i`, naming the other undecodable
    /// topics seen so far and what to pass instead.
    fn refusal(&mut self, i: usize) -> IngestError {
        let others: Vec<String> = (self.left_out.iter().enumerate())
            .filter(|(k, _)| *k != i)
            .map(|(_, l)| l.summary.topic.clone())
            .collect();
        let l = &mut self.left_out[i];
        let error =
            (l.error.take()).unwrap_or_else(|| IngestError::Input(l.summary.reason.clone().unwrap_or_default()));
        IngestError::Undecodable {
            cause: Box::new(error),
            others,
        }
    }

    /// Opens the table for channel `ch` (or finds it: a topic and type seen before share one).
    fn open(
        &mut self,
        ch: &Channel,
        input: &Path,
        name: &str,
        tmp_dir: &Path,
        opts: &IngestOptions,
    ) -> Result<Slot, IngestError> {
        if !self.seen.contains(&ch.topic) {
            self.seen.insert(ch.topic.clone());
        }
        if !opts.topics.is_empty() && !opts.topics.iter().any(|t| t == &ch.topic) {
            return Ok(Slot::Filtered);
        }
        let key = (ch.topic.clone(), ch.type_name.clone());
        if let Some(&slot) = self.by_key.get(&key) {
            return Ok(slot);
        }
        let slot = match channel_decoder(ch, input) {
            Ok(decoder) => {
                let sequence = self.sequence.then(Vec::new);
                self.add_table(ch, name, tmp_dir, TopicDecoder::Decoded { decoder, sequence }, None)
            }
            Err(e) if opts.undecodable == Undecodable::Raw => self.add_table(
                ch,
                name,
                tmp_dir,
                TopicDecoder::Raw(Box::default()),
                Some(e.to_string()),
            ),
            Err(e) => {
                let skip = opts.recover || opts.undecodable == Undecodable::Skip;
                if skip {
                    self.skipped.push(format!("{e}; topic skipped"));
                }
                self.left_out.push(LeftOut {
                    summary: TopicSummary {
                        path: None,
                        kept: Kept::Skipped,
                        reason: Some(if skip {
                            e.to_string()
                        } else {
                            format!("no messages; {e}")
                        }),
                        ..topic_summary(ch, "recording")
                    },
                    error: Some(e),
                });
                let i = self.left_out.len() - 1;
                if skip {
                    Slot::Skipped(i)
                } else {
                    Slot::Refused(i)
                }
            }
        };
        self.by_key.insert(key, slot);
        Ok(slot)
    }

    fn add_table(
        &mut self,
        ch: &Channel,
        name: &str,
        tmp_dir: &Path,
        decoder: TopicDecoder,
        reason: Option<String>,
    ) -> Slot {
        // Two types on one topic get two tables.
        let mut stem = topic_file_stem(&ch.topic);
        let n = self.stems.entry(stem.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            stem = format!("{stem}.{n}");
        }
        let file = format!("{stem}.parquet");
        let (definition, kept) = match &decoder {
            TopicDecoder::Decoded { decoder, .. } => match decoder.definition() {
                DefinitionSource::Recording => ("recording", Kept::Decoded),
                DefinitionSource::Bundled => ("bundled", Kept::Decoded),
            },
            TopicDecoder::Raw(_) => ("none", Kept::Raw),
        };
        self.tables.push(TopicTable {
            summary: TopicSummary {
                path: Some(format!("{name}/{file}")),
                kept,
                reason,
                ..topic_summary(ch, definition)
            },
            decoder,
            tmp_path: tmp_dir.join(&file),
            opened: false,
            pending_bytes: 0,
        });
        Slot::Table(self.tables.len() - 1)
    }
}

/// A summary of a topic with nothing written yet.
fn topic_summary(ch: &Channel, definition: &'static str) -> TopicSummary {
    TopicSummary {
        topic: ch.topic.clone(),
        type_name: ch.type_name.clone(),
        encoding: ch.encoding.name().to_string(),
        count: 0,
        first_log_time: None,
        last_log_time: None,
        path: None,
        definition,
        decode_errors: 0,
        kept: Kept::Decoded,
        reason: None,
    }
}

/// Whether the recording's messages carry MCAP's sequence numbers: an MCAP file, or a ROS 2
/// bag stored as MCAP.
fn carries_sequence(input: &Path, format: Format) -> Result<bool, IngestError> {
    Ok(match format {
        Format::Mcap => true,
        Format::Ros1Bag => false,
        Format::Ros2Bag => formats::files_of(input, format)?
            .iter()
            .any(|f| f.extension().is_some_and(|e| e == "mcap")),
    })
}

/// `batch` with a `sequence` column after its two time columns; a message field of that name
/// becomes `msg_sequence`, as fields named like the time columns get `msg_`.
fn with_sequence(batch: RecordBatch, sequence: Vec<u32>) -> Result<RecordBatch, String> {
    let schema = batch.schema();
    let mut fields: Vec<FieldRef> = Vec::with_capacity(schema.fields().len() + 1);
    let mut columns = batch.columns().to_vec();
    for (i, f) in schema.fields().iter().enumerate() {
        if i == 2 {
            fields.push(Arc::new(Field::new("sequence", DataType::UInt32, false)));
        }
        if i >= 2 && f.name() == "sequence" {
            fields.push(Arc::new(f.as_ref().clone().with_name("msg_sequence")));
        } else {
            fields.push(f.clone());
        }
    }
    if schema.fields().len() == 2 {
        fields.push(Arc::new(Field::new("sequence", DataType::UInt32, false)));
    }
    columns.insert(2, Arc::new(UInt32Array::from(sequence)) as ArrayRef);
    let schema = Arc::new(Schema::new_with_metadata(fields, schema.metadata().clone()));
    RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
}

/// The decoder for `ch`'s messages, or why there is none (names the file and topic).
fn channel_decoder(ch: &Channel, input: &Path) -> Result<ChannelDecoder, IngestError> {
    match ch.encoding {
        Encoding::Ros1 | Encoding::Cdr | Encoding::Json | Encoding::Protobuf => ChannelDecoder::for_channel(ch)
            .map_err(|what| {
                IngestError::Read(ReadError::Definition {
                    path: input.to_path_buf(),
                    topic: ch.topic.clone(),
                    type_name: ch.type_name.clone(),
                    what,
                })
            }),
        ref e => Err(IngestError::Read(ReadError::UnknownEncoding {
            path: input.to_path_buf(),
            topic: ch.topic.clone(),
            encoding: e.name().to_string(),
        })),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{AsArray, Int32Array, TimestampNanosecondArray};
    use arrow::datatypes::{TimeUnit, UInt32Type};

    #[test]
    fn sequence_follows_the_times_and_a_field_of_that_name_is_renamed() {
        let ts = DataType::Timestamp(TimeUnit::Nanosecond, None);
        let schema = Arc::new(Schema::new(vec![
            Field::new("log_time", ts.clone(), false),
            Field::new("publish_time", ts, false),
            Field::new("sequence", DataType::Int32, false),
        ]));
        let times = || Arc::new(TimestampNanosecondArray::from(vec![1, 2])) as ArrayRef;
        let batch =
            RecordBatch::try_new(schema, vec![times(), times(), Arc::new(Int32Array::from(vec![7, 8]))]).unwrap();
        let out = with_sequence(batch, vec![41, 42]).unwrap();
        let names: Vec<&str> = out.schema_ref().fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(names, ["log_time", "publish_time", "sequence", "msg_sequence"]);
        assert_eq!(out.column(2).as_primitive::<UInt32Type>().values(), &[41, 42]);
        assert_eq!(out.column(3).len(), 2);
        // A message type without fields: the sequence comes last.
        let bare = RecordBatch::try_new(
            Arc::new(Schema::new(out.schema_ref().fields()[..2].to_vec())),
            vec![times(), times()],
        )
        .unwrap();
        assert_eq!(with_sequence(bare, vec![1, 2]).unwrap().num_columns(), 3);
    }
}
