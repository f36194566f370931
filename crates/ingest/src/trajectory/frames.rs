//! One recording's samples → episodes of fixed-rate frames: split into episodes, lay each
//! episode's frame grid over the span where every mapped topic has samples, align each topic
//! onto it, and drop (and count) the frames some topic is too stale for.

use super::align::{frame_grid, gaps, pick, Pick};
use super::collect::TopicSamples;
use super::fieldpath::{is_number, FieldPath};
use super::map::{Align, LabelSource, SketchSource, Split, TopicField, TrajectoryMap};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, UInt32Array};
use arrow::buffer::ScalarBuffer;
use arrow::datatypes::{DataType, Float64Type};
use lfdpipe_table::Label;
use std::borrow::Cow;
use std::collections::HashMap;

/// Frames of one episode, before global indices are assigned.
#[derive(Debug, Clone)]
pub struct EpisodeFrames {
    pub label: Label,
    pub sketch: Vec<String>,
    /// Step on the episode's grid (a dropped frame leaves a hole).
    pub frame_index: Vec<i64>,
    pub t_ns: Vec<i64>,
    pub state: Vec<f32>,
    pub action: Vec<f32>,
    /// One array per map column, one value per frame.
    pub columns: Vec<ArrayRef>,
}

/// How one topic fared over a recording's episodes.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TopicStats {
    pub topic: String,
    /// Samples inside the episodes' frame spans.
    pub samples: u64,
    /// Frames dropped because this topic had no fresh enough sample.
    pub dropped_frames: u64,
    /// Stretches without a sample longer than max_staleness.
    pub gaps: u64,
    pub longest_gap_s: f64,
}

#[derive(Debug, Clone, Default)]
pub struct RecordingFrames {
    pub episodes: Vec<EpisodeFrames>,
    pub topics: Vec<TopicStats>,
    /// Frames dropped (a frame stale on two topics counts once here).
    pub dropped_frames: u64,
    /// Episodes that gave no frames, in words.
    pub empty_episodes: Vec<String>,
}

/// A topic prepared for alignment: only samples whose mapped numbers are all present. In the
/// common case of no missing values nothing is copied: times and numbers are borrowed.
struct Aligned<'a> {
    samples: &'a TopicSamples,
    times: Cow<'a, [i64]>,
    /// Row of `samples` for each kept sample (`None`: all rows are kept).
    rows: Option<Vec<u32>>,
    /// Numbers of each state/action field of this topic, per kept sample.
    numbers: HashMap<FieldPath, ScalarBuffer<f64>>,
}

fn numbers_of(array: &ArrayRef, what: &str) -> Result<Float64Array, String> {
    if !is_number(array.data_type()) {
        return Err(format!(
            "`{what}` is {}, but state and action take numbers; map it under [columns] instead",
            lfdpipe_table::type_name(array.data_type())
        ));
    }
    let f = arrow::compute::cast(array, &DataType::Float64).map_err(|e| format!("`{what}`: {e}"))?;
    Ok(f.as_primitive::<Float64Type>().clone())
}

impl<'a> Aligned<'a> {
    fn new(samples: &'a TopicSamples, number_paths: &[FieldPath]) -> Result<Aligned<'a>, String> {
        let mut cols = Vec::new();
        for p in number_paths {
            cols.push(numbers_of(samples.column(p), &format!("{}:{p}", samples.topic))?);
        }
        if cols.iter().all(|c| c.null_count() == 0) {
            return Ok(Aligned {
                samples,
                times: Cow::Borrowed(&samples.times),
                rows: None,
                numbers: number_paths
                    .iter()
                    .cloned()
                    .zip(cols.iter().map(|c| c.values().clone()))
                    .collect(),
            });
        }
        let rows: Vec<u32> = (0..samples.times.len())
            .filter(|&r| cols.iter().all(|c| c.is_valid(r)))
            .map(|r| r as u32)
            .collect();
        let numbers = number_paths
            .iter()
            .zip(&cols)
            .map(|(p, c)| (p.clone(), rows.iter().map(|&r| c.value(r as usize)).collect()))
            .collect();
        Ok(Aligned {
            samples,
            times: Cow::Owned(rows.iter().map(|&r| samples.times[r as usize]).collect()),
            rows: Some(rows),
            numbers,
        })
    }

    /// The row of `samples` of kept sample `i`.
    fn row(&self, i: usize) -> u32 {
        match &self.rows {
            Some(rows) => rows[i],
            None => i as u32,
        }
    }

    /// Kept samples with times in `[from, to)`.
    fn range(&self, from: i64, to: i64) -> std::ops::Range<usize> {
        self.times.partition_point(|&t| t < from)..self.times.partition_point(|&t| t < to)
    }
}

/// Values of a field as text, for labels, sketches and episode markers.
fn texts(array: &ArrayRef) -> Result<Vec<Option<String>>, String> {
    let s = arrow::compute::cast(array, &DataType::Utf8).map_err(|e| e.to_string())?;
    Ok(s.as_string::<i32>().iter().map(|v| v.map(str::to_string)).collect())
}

fn parse_label(text: &str) -> Option<Label> {
    match text.trim().to_ascii_lowercase().as_str() {
        "success" | "succeeded" | "true" | "1" => Some(Label::Success),
        "failure" | "failed" | "false" | "0" => Some(Label::Failure),
        "unknown" | "" => Some(Label::Unknown),
        _ => None,
    }
}

fn topic<'a>(
    topics: &'a HashMap<String, TopicSamples>,
    tf: &TopicField,
    recording: &str,
) -> Result<&'a TopicSamples, String> {
    topics.get(&tf.topic).ok_or_else(|| missing_topic(&tf.topic, recording))
}

fn missing_topic(name: &str, recording: &str) -> String {
    format!("{recording}: the map reads topic `{name}`, which has no messages here (check the topic name with `lfdpipe inspect {recording}`)")
}

/// Episode spans `[start, end)` of a recording.
fn episode_spans(
    map: &TrajectoryMap,
    topics: &HashMap<String, TopicSamples>,
    rec: &str,
) -> Result<Vec<(i64, i64)>, String> {
    match &map.split {
        Split::Recording => Ok(vec![(i64::MIN, i64::MAX)]),
        Split::Marker(tf) => {
            let s = topic(topics, tf, rec)?;
            let values = texts(s.column(&tf.field)).map_err(|e| format!("{rec}: `{}:{}`: {e}", tf.topic, tf.field))?;
            let mut starts = Vec::new();
            let mut last: Option<&Option<String>> = None;
            for (i, v) in values.iter().enumerate() {
                if last != Some(v) {
                    starts.push(s.times[i]);
                }
                last = Some(v);
            }
            Ok(starts
                .iter()
                .enumerate()
                .map(|(k, &a)| (a, starts.get(k + 1).copied().unwrap_or(i64::MAX)))
                .collect())
        }
    }
}

fn in_span(s: &TopicSamples, from: i64, to: i64) -> std::ops::Range<usize> {
    s.times.partition_point(|&t| t < from)..s.times.partition_point(|&t| t < to)
}

fn episode_label(
    map: &TrajectoryMap,
    topics: &HashMap<String, TopicSamples>,
    span: (i64, i64),
    file_label: Option<Label>,
    rec: &str,
) -> Result<Label, String> {
    match &map.label {
        LabelSource::Fixed(l) => Ok(*l),
        LabelSource::File(_) => Ok(file_label.unwrap_or(Label::Unknown)),
        LabelSource::Topic(tf) => {
            let s = topic(topics, tf, rec)?;
            let r = in_span(s, span.0, span.1);
            let Some(last) = r.clone().last() else {
                return Ok(Label::Unknown);
            };
            let v = texts(&s.column(&tf.field).slice(last, 1))
                .map_err(|e| format!("{rec}: `{}:{}`: {e}", tf.topic, tf.field))?;
            let text = v[0].clone().unwrap_or_default();
            parse_label(&text).ok_or_else(|| {
                format!(
                    "{rec}: `{}:{}` = \"{text}\" is not a label; publish success/failure/unknown, true/false or 1/0",
                    tf.topic, tf.field
                )
            })
        }
    }
}

fn episode_sketch(
    map: &TrajectoryMap,
    topics: &HashMap<String, TopicSamples>,
    span: (i64, i64),
    rec: &str,
) -> Result<Vec<String>, String> {
    match &map.sketch {
        SketchSource::Fixed(s) => Ok(s.clone()),
        SketchSource::Topic(tf) => {
            let s = topic(topics, tf, rec)?;
            let r = in_span(s, span.0, span.1);
            let col = s.column(&tf.field);
            let what = |e: String| format!("{rec}: `{}:{}`: {e}", tf.topic, tf.field);
            match col.data_type() {
                DataType::List(_) | DataType::LargeList(_) | DataType::FixedSizeList(_, _) => {
                    let Some(first) = r.clone().next() else {
                        return Ok(Vec::new());
                    };
                    let row = col.slice(first, 1);
                    let values = match row.data_type() {
                        DataType::List(_) => row.as_list::<i32>().value(0),
                        DataType::LargeList(_) => row.as_list::<i64>().value(0),
                        _ => row.as_fixed_size_list().value(0),
                    };
                    Ok(texts(&values).map_err(what)?.into_iter().flatten().collect())
                }
                _ => Ok(texts(&col.slice(r.start, r.len()))
                    .map_err(what)?
                    .into_iter()
                    .flatten()
                    .collect()),
            }
        }
    }
}

/// Frames and episodes of one recording. `file_labels` are labels from a sidecar file, per
/// episode of this recording (missing ones are unknown).
// Long by design: one frame-grid build: the grid, the as-of alignment of every column and the episode cut share their locals.
#[allow(clippy::too_many_lines)]
pub fn build(
    map: &TrajectoryMap,
    topics: &HashMap<String, TopicSamples>,
    rec: &str,
    file_labels: &dyn Fn(usize) -> Option<Label>,
) -> Result<RecordingFrames, String> {
    let frame_topics = map.frame_topics();
    // State/action fields of each topic, to be read as numbers.
    let mut number_paths: HashMap<&str, Vec<FieldPath>> = HashMap::new();
    for part in map.state.iter().chain(&map.action) {
        let v = number_paths.entry(part.topic.as_str()).or_default();
        for f in &part.fields {
            if !v.contains(f) {
                v.push(f.clone());
            }
        }
    }
    let mut aligned: Vec<Aligned> = Vec::new();
    for t in &frame_topics {
        let s = topics.get(*t).ok_or_else(|| missing_topic(t, rec))?;
        aligned.push(
            Aligned::new(s, number_paths.get(t).map(Vec::as_slice).unwrap_or(&[]))
                .map_err(|e| format!("{rec}: {e}"))?,
        );
    }
    let index_of = |t: &str| frame_topics.iter().position(|x| *x == t).expect("frame topic");
    let mut out = RecordingFrames {
        topics: frame_topics
            .iter()
            .map(|t| TopicStats {
                topic: t.to_string(),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    for (k, span) in episode_spans(map, topics, rec)?.into_iter().enumerate() {
        let ranges: Vec<_> = aligned.iter().map(|a| a.range(span.0, span.1)).collect();
        if let Some(i) = ranges.iter().position(|r| r.is_empty()) {
            out.empty_episodes.push(format!(
                "{rec}: episode {k}: topic `{}` has no samples in it; no frames",
                frame_topics[i]
            ));
            continue;
        }
        let start = aligned
            .iter()
            .zip(&ranges)
            .map(|(a, r)| a.times[r.start])
            .max()
            .expect("topics");
        let end = aligned
            .iter()
            .zip(&ranges)
            .map(|(a, r)| a.times[r.end - 1])
            .min()
            .expect("topics");
        let grid = frame_grid(start, end, map.fps);
        if grid.is_empty() {
            out.empty_episodes.push(format!(
                "{rec}: episode {k}: the mapped topics never overlap in time (one ends before another starts); no frames"
            ));
            continue;
        }
        // Picks per topic, relative to the topic's range.
        let picks: Vec<Vec<Option<Pick>>> = aligned
            .iter()
            .zip(&ranges)
            .map(|(a, r)| pick(&a.times[r.clone()], &grid, map.align, map.max_staleness_ns))
            .collect();
        let keep: Vec<bool> = (0..grid.len()).map(|f| picks.iter().all(|p| p[f].is_some())).collect();
        for (i, (a, r)) in aligned.iter().zip(&ranges).enumerate() {
            let st = &mut out.topics[i];
            let times = &a.times[r.clone()];
            st.samples += times.iter().filter(|&&t| t >= start && t <= end).count() as u64;
            st.dropped_frames += picks[i].iter().filter(|p| p.is_none()).count() as u64;
            let (g, longest) = gaps(times, start, end, map.max_staleness_ns);
            st.gaps += g;
            st.longest_gap_s = st.longest_gap_s.max(longest as f64 / 1e9);
        }
        out.dropped_frames += keep.iter().filter(|k| !**k).count() as u64;
        let frames: Vec<usize> = (0..grid.len()).filter(|&f| keep[f]).collect();
        if frames.is_empty() {
            out.empty_episodes.push(format!(
                "{rec}: episode {k}: every frame was dropped as stale (max_staleness too small for the topics' rates?)"
            ));
            continue;
        }
        let vector = |parts: &[super::map::VectorPart]| -> Vec<f32> {
            // Resolve every element to (topic, its values) once, not once per frame.
            let aligned = &aligned;
            let elements: Vec<(usize, &[f64])> = parts
                .iter()
                .flat_map(|part| {
                    let i = index_of(&part.topic);
                    part.fields.iter().map(move |f| (i, &aligned[i].numbers[f][..]))
                })
                .collect();
            let mut v = Vec::with_capacity(frames.len() * elements.len());
            for &f in &frames {
                for &(i, values) in &elements {
                    let p = shift(picks[i][f].expect("kept"), ranges[i].start);
                    v.push(p.value(values) as f32);
                }
            }
            v
        };
        let state = vector(&map.state);
        let action = vector(&map.action);
        let mut columns = Vec::new();
        for c in &map.columns {
            let i = index_of(&c.source.topic);
            let a = &aligned[i];
            let base = ranges[i].start;
            let picked: Vec<Pick> = frames
                .iter()
                .map(|&f| shift(picks[i][f].expect("kept"), base))
                .collect();
            columns.push(column_values(a, &c.source.field, &picked, map.align).map_err(|e| {
                format!(
                    "{rec}: column `{}` from `{}:{}`: {e}",
                    c.name, c.source.topic, c.source.field
                )
            })?);
        }
        out.episodes.push(EpisodeFrames {
            label: episode_label(map, topics, span, file_labels(k), rec)?,
            sketch: episode_sketch(map, topics, span, rec)?,
            frame_index: frames.iter().map(|&f| f as i64).collect(),
            t_ns: frames.iter().map(|&f| grid[f]).collect(),
            state,
            action,
            columns,
        });
    }
    Ok(out)
}

fn shift(p: Pick, base: usize) -> Pick {
    match p {
        Pick::At(i) => Pick::At(i + base),
        Pick::Between(i, w) => Pick::Between(i + base, w),
    }
}

/// An extra column's value per frame: floats interpolate under `linear`, everything else
/// (integers, labels, lists, structs) is taken as-of.
fn column_values(a: &Aligned, field: &FieldPath, picks: &[Pick], align: Align) -> Result<ArrayRef, String> {
    let col = a.samples.column(field);
    let float = matches!(
        col.data_type(),
        DataType::Float16 | DataType::Float32 | DataType::Float64
    );
    if align == Align::Linear && float {
        let values = numbers_of(col, &field.to_string())?;
        // Interpolate only where both neighbours are present.
        let kept: Vec<Option<f64>> = (0..a.times.len())
            .map(|i| a.row(i) as usize)
            .map(|r| values.is_valid(r).then(|| values.value(r)))
            .collect();
        let out: Float64Array = picks
            .iter()
            .map(|p| match *p {
                Pick::At(i) => kept[i],
                Pick::Between(i, w) => match (kept[i], kept[i + 1]) {
                    (Some(x), Some(y)) => Some(x + (y - x) * w),
                    _ => None,
                },
            })
            .collect();
        return arrow::compute::cast(&out, col.data_type()).map_err(|e| e.to_string());
    }
    let rows: UInt32Array = picks.iter().map(|p| Some(a.row(p.at_or_before()))).collect();
    arrow::compute::take(col.as_ref(), &rows, None).map_err(|e| e.to_string())
}
