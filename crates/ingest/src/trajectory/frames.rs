//! One recording's samples → episodes of fixed-rate frames: split into episodes, lay each
//! episode's frame grid over the span where every stream has samples, align each stream onto
//! it ([`super::streams`]), and drop (and count) the frames some stream is too stale for. When
//! an episode gives no frames, or fewer than half of what its length allows, say why
//! ([`super::diagnose`]).

use super::align::{frame_grid, gaps, pick, Pick};
use super::collect::TopicSamples;
use super::diagnose::{diagnose, UnitRange};
use super::fieldpath::FieldPath;
use super::map::{Align, LabelSource, SketchSource, Split, TopicField, TrajectoryMap};
use super::people::PeopleTracks;
use super::streams::{tf_struct, ColumnRef, Plan, Prepared, TopicStream};
use super::tf::TfBuffer;
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, UInt32Array};
use arrow::datatypes::{DataType, Float64Type};
use lfdpipe_table::Label;
use std::collections::HashMap;
use std::sync::Arc;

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

/// How one stream (a topic, a selection of one, or a TF lookup) fared over a recording's
/// episodes.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TopicStats {
    /// The topic; `topic:selection` for the messages holding a selected element;
    /// `tf(PARENT, CHILD)` for a lookup.
    pub topic: String,
    /// Samples inside the episodes' frame spans (a lookup: of its dynamic links).
    pub samples: u64,
    /// Frames dropped because this stream had no fresh enough sample.
    pub dropped_frames: u64,
    /// Stretches without a sample longer than max_staleness.
    pub gaps: u64,
    pub longest_gap_s: f64,
    /// A lookup's dynamic links, each with its own count of stale frames.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub links: Vec<LinkStats>,
}

/// One dynamic link of a TF lookup.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LinkStats {
    /// `parent → child`
    pub link: String,
    pub topic: String,
    pub samples: u64,
    pub dropped_frames: u64,
    pub gaps: u64,
    pub longest_gap_s: f64,
}

impl TopicStats {
    /// Add another recording's counts of the same stream.
    pub fn add(&mut self, t: &TopicStats) {
        self.samples += t.samples;
        self.dropped_frames += t.dropped_frames;
        self.gaps += t.gaps;
        self.longest_gap_s = self.longest_gap_s.max(t.longest_gap_s);
        for l in &t.links {
            match self.links.iter_mut().find(|x| x.link == l.link) {
                Some(x) => {
                    x.samples += l.samples;
                    x.dropped_frames += l.dropped_frames;
                    x.gaps += l.gaps;
                    x.longest_gap_s = x.longest_gap_s.max(l.longest_gap_s);
                }
                None => self.links.push(l.clone()),
            }
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct RecordingFrames {
    pub episodes: Vec<EpisodeFrames>,
    pub topics: Vec<TopicStats>,
    /// Frames dropped (a frame stale on two topics counts once here).
    pub dropped_frames: u64,
    /// Episodes that gave no frames or few, in words (with the diagnosis).
    pub warnings: Vec<String>,
    /// Episodes that gave no frames.
    pub empty: usize,
    /// Seconds spent on TF lookups (their links' alignment and the composition).
    pub tf_s: f64,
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
// Long by design: one frame-grid build: the grid, the alignment of every stream and the episode cut share their locals.
#[allow(clippy::too_many_lines)]
pub fn build(
    map: &TrajectoryMap,
    topics: &HashMap<String, TopicSamples>,
    tf: Option<&TfBuffer>,
    rec: &str,
    file_labels: &dyn Fn(usize) -> Option<Label>,
) -> Result<RecordingFrames, String> {
    let plan = Plan::new(map);
    let mut tf_s = 0.0;
    let timed = |tf_s: &mut f64, is_tf: bool, started: std::time::Instant| {
        if is_tf {
            *tf_s += started.elapsed().as_secs_f64();
        }
    };
    let is_tf: Vec<bool> = plan
        .streams
        .iter()
        .map(|d| matches!(d.source, super::map::Source::Tf { .. }))
        .collect();
    let prepared: Vec<Prepared> = plan
        .streams
        .iter()
        .map(|d| Prepared::new(d, topics, tf, rec, &|t| missing_topic(t, rec)))
        .collect::<Result<_, _>>()?;
    // The tracker's people, per message, once per recording (the rates from tracks need the
    // messages around each one, episode or not).
    let people: Option<(usize, PeopleTracks)> = match (&map.people, plan.people) {
        (Some(spec), Some(s)) => {
            let samples = prepared[s]
                .topic()
                .map(|t| t.samples)
                .ok_or_else(|| format!("{rec}: the people stream is not a topic (a bug in the map's plan)"))?;
            Some((s, PeopleTracks::new(spec, samples, tf, rec)?))
        }
        _ => None,
    };
    let units: Vec<_> = prepared.iter().map(Prepared::units).collect();
    if units.iter().all(Vec::is_empty) {
        return Err(format!(
            "{rec}: every key of the map is a TF lookup through static links only: frames need a topic or a dynamic link to run along"
        ));
    }
    let mut out = RecordingFrames {
        topics: plan
            .streams
            .iter()
            .zip(&units)
            .zip(&prepared)
            .map(|((d, us), p)| TopicStats {
                topic: d.name.clone(),
                links: match p {
                    Prepared::Tf(_) => us
                        .iter()
                        .map(|u| LinkStats {
                            link: u.name.clone(),
                            topic: u.topic.clone(),
                            ..Default::default()
                        })
                        .collect(),
                    Prepared::Topic(_) => Vec::new(),
                },
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    for (k, span) in episode_spans(map, topics, rec)?.into_iter().enumerate() {
        // Per stream, per unit: its samples in the episode.
        let ranges: Vec<Vec<std::ops::Range<usize>>> = units
            .iter()
            .map(|us| us.iter().map(|u| in_range(u.times, span.0, span.1)).collect())
            .collect();
        let diag = |kept: usize, stale: &[(String, u64)], grid: usize| {
            let ranges: Vec<UnitRange> = units
                .iter()
                .zip(&ranges)
                .flat_map(|(us, rs)| us.iter().zip(rs))
                .map(|(u, r)| UnitRange {
                    name: u.name.clone(),
                    first_last: (!r.is_empty()).then(|| (u.times[r.start], u.times[r.end - 1])),
                    count: r.len(),
                    header_times: u.header_times,
                })
                .collect();
            diagnose(&ranges, stale, map.clock, kept, grid)
        };
        let empty_unit = units
            .iter()
            .zip(&ranges)
            .flat_map(|(us, rs)| us.iter().zip(rs))
            .find(|(_, r)| r.is_empty());
        if let Some((u, _)) = empty_unit {
            out.empty += 1;
            out.warnings.push(format!(
                "{rec}: episode {k}: `{}` has no samples in it; no frames{}",
                u.name,
                diag(0, &[], 0)
            ));
            continue;
        }
        // A latched stream (only `once` columns read it) starts the frames but does not end them.
        let firsts = units.iter().zip(&ranges).zip(&plan.streams).flat_map(|((us, rs), d)| {
            us.iter().zip(rs).map(|(u, r)| {
                let last = if d.latched { i64::MAX } else { u.times[r.end - 1] };
                (u.times[r.start], last)
            })
        });
        let (start, end) = firsts.fold((i64::MIN, i64::MAX), |(s, e), (a, b)| (s.max(a), e.min(b)));
        let grid = frame_grid(start, end, map.fps);
        if grid.is_empty() {
            out.empty += 1;
            out.warnings.push(format!(
                "{rec}: episode {k}: the mapped topics never overlap in time (one ends before another starts); no frames{}",
                diag(0, &[], 0)
            ));
            continue;
        }
        // Picks per stream, per unit, relative to the unit's range.
        let mut picks: Vec<Vec<Vec<Option<Pick>>>> = plan
            .streams
            .iter()
            .zip(&units)
            .zip(&ranges)
            .enumerate()
            .map(|(i, ((d, us), rs))| {
                let started = std::time::Instant::now();
                let p = us
                    .iter()
                    .zip(rs)
                    .map(|(u, r)| pick(&u.times[r.clone()], &grid, d.align, d.max_staleness_ns))
                    .collect();
                timed(&mut tf_s, is_tf[i], started);
                p
            })
            .collect();
        if let Some((s, tracks)) = &people {
            // A tracker message without a transform for its time is no sample: the frames that
            // would take it are stale on the people topic.
            let (stream, base) = (prepared[*s].topic(), ranges[*s][0].start);
            for p in picks[*s][0].iter_mut() {
                let row = (*p).zip(stream).map(|(p, t)| t.row(p.at_or_before() + base) as usize);
                if row.is_some_and(|r| !tracks.usable(r)) {
                    *p = None;
                }
            }
        }
        let fresh: Vec<Vec<bool>> = picks
            .iter()
            .map(|ps| (0..grid.len()).map(|f| ps.iter().all(|p| p[f].is_some())).collect())
            .collect();
        let keep: Vec<bool> = (0..grid.len()).map(|f| fresh.iter().all(|s| s[f])).collect();
        let mut stale: Vec<(String, u64)> = Vec::new();
        for (i, d) in plan.streams.iter().enumerate() {
            let st = &mut out.topics[i];
            let dropped = fresh[i].iter().filter(|x| !**x).count() as u64;
            st.dropped_frames += dropped;
            for (j, (u, r)) in units[i].iter().zip(&ranges[i]).enumerate() {
                let times = &u.times[r.clone()];
                let samples = times.iter().filter(|&&t| t >= start && t <= end).count() as u64;
                let (g, longest) = gaps(times, start, end, d.max_staleness_ns);
                st.samples += samples;
                st.gaps += g;
                st.longest_gap_s = st.longest_gap_s.max(longest as f64 / 1e9);
                let unit_dropped = picks[i][j].iter().filter(|p| p.is_none()).count() as u64;
                if let Some(l) = st.links.get_mut(j) {
                    l.samples += samples;
                    l.dropped_frames += unit_dropped;
                    l.gaps += g;
                    l.longest_gap_s = l.longest_gap_s.max(longest as f64 / 1e9);
                }
                let name = if st.links.is_empty() {
                    d.name.clone()
                } else {
                    format!("{} ({})", d.name, u.name)
                };
                stale.push((name, unit_dropped));
            }
        }
        out.dropped_frames += keep.iter().filter(|k| !**k).count() as u64;
        let frames: Vec<usize> = (0..grid.len()).filter(|&f| keep[f]).collect();
        // What the episode's length allows: its topics' whole span at the frame rate.
        let (lo, hi) = units
            .iter()
            .zip(&ranges)
            .flat_map(|(us, rs)| us.iter().zip(rs).map(|(u, r)| (u.times[r.start], u.times[r.end - 1])))
            .fold((i64::MAX, i64::MIN), |(s, e), (a, b)| (s.min(a), e.max(b)));
        let allowed = (hi.saturating_sub(lo) as f64 * map.fps / 1e9).floor() as usize + 1;
        if frames.is_empty() {
            out.empty += 1;
            out.warnings.push(format!(
                "{rec}: episode {k}: every frame was dropped as stale (max_staleness too small for the topics' rates?){}",
                diag(0, &stale, grid.len())
            ));
            continue;
        }
        if frames.len() * 2 < allowed {
            out.warnings.push(format!(
                "{rec}: episode {k}: {} frame(s), fewer than half of the {allowed} its {:.3} s allow{}",
                frames.len(),
                hi.saturating_sub(lo) as f64 / 1e9,
                diag(frames.len(), &stale, grid.len())
            ));
        }
        // Each stream's picks at the kept frames, per unit, relative to the whole series.
        let kept_picks: Vec<Vec<Vec<Pick>>> = picks
            .iter()
            .zip(&ranges)
            .map(|(ps, rs)| {
                ps.iter()
                    .zip(rs)
                    .map(|(p, r)| frames.iter().map(|&f| shift(p[f].expect("kept"), r.start)).collect())
                    .collect()
            })
            .collect();
        let numbers: Vec<Vec<Vec<f64>>> = plan
            .streams
            .iter()
            .zip(&prepared)
            .zip(&kept_picks)
            .enumerate()
            .map(|(i, ((d, p), kp))| {
                let started = std::time::Instant::now();
                let n = p.numbers(d, kp, frames.len());
                timed(&mut tf_s, is_tf[i], started);
                n
            })
            .collect();
        let vector = |elements: &[(usize, usize)]| -> Vec<f32> {
            let columns: Vec<&[f64]> = elements.iter().map(|&(s, n)| &numbers[s][n][..]).collect();
            let mut v = Vec::with_capacity(frames.len() * elements.len());
            for f in 0..frames.len() {
                v.extend(columns.iter().map(|c| c[f] as f32));
            }
            v
        };
        let state = vector(&plan.state);
        let action = vector(&plan.action);
        let mut columns = Vec::new();
        for (c, r) in map.columns.iter().zip(&plan.columns) {
            let what = |e: String| format!("{rec}: column `{}` from `{}:{}`: {e}", c.name, c.topic, c.field);
            let col = match *r {
                ColumnRef::Field { stream, field } => {
                    let t = prepared[stream].topic().ok_or_else(|| {
                        what("its stream is a TF lookup, not a topic (a bug in the map's plan)".into())
                    })?;
                    let d = &plan.streams[stream];
                    let picks = &kept_picks[stream][0];
                    // A `once` column: the first frame's pick only; the rest null.
                    let picks = if c.once { &picks[..1] } else { &picks[..] };
                    column_values(t, &d.fields[field], picks, d.align).map_err(what)?
                }
                ColumnRef::Number { stream, number } => {
                    Arc::new(Float64Array::from(numbers[stream][number].clone())) as ArrayRef
                }
                ColumnRef::TfStruct { stream, rotation } => {
                    let started = std::time::Instant::now();
                    let c = tf_struct(
                        &prepared[stream].transforms(&kept_picks[stream], frames.len()),
                        rotation,
                    );
                    timed(&mut tf_s, true, started);
                    c
                }
            };
            let col = if c.once {
                first_only(&col.slice(0, 1), frames.len()).map_err(what)?
            } else {
                col
            };
            columns.push(col);
        }
        if let (Some((s, tracks)), Some(spec)) = (&people, &map.people) {
            let stream = prepared[*s].topic();
            let rows: Vec<usize> = kept_picks[*s][0]
                .iter()
                .filter_map(|p| stream.map(|t| t.row(p.at_or_before()) as usize))
                .collect();
            columns.push(tracks.column(&rows, &spec.primary));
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
    out.tf_s = tf_s;
    Ok(out)
}

fn in_range(times: &[i64], from: i64, to: i64) -> std::ops::Range<usize> {
    times.partition_point(|&t| t < from)..times.partition_point(|&t| t < to)
}

fn shift(p: Pick, base: usize) -> Pick {
    match p {
        Pick::At(i) => Pick::At(i + base),
        Pick::Between(i, w) => Pick::Between(i + base, w),
    }
}

fn numbers_of(array: &ArrayRef, what: &str) -> Result<Float64Array, String> {
    let f = arrow::compute::cast(array, &DataType::Float64).map_err(|e| format!("`{what}`: {e}"))?;
    Ok(f.as_primitive::<Float64Type>().clone())
}

/// An extra column's value per frame: floats interpolate under `linear`, everything else
/// (integers, labels, lists, structs) is taken as-of.
fn column_values(a: &TopicStream, field: &FieldPath, picks: &[Pick], align: Align) -> Result<ArrayRef, String> {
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

/// `first` (one value) at the first of `n` frames, null at the others.
fn first_only(first: &ArrayRef, n: usize) -> Result<ArrayRef, String> {
    let rows: UInt32Array = (0..n).map(|f| (f == 0).then_some(0)).collect();
    arrow::compute::take(first.as_ref(), &rows, None).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::super::fieldpath::Seen;
    use super::*;
    use arrow::array::{Float64Builder, ListBuilder, RecordBatch, StringBuilder, StructArray};
    use arrow::datatypes::{Field, Schema};
    use std::path::Path;

    /// A topic's samples as collect() makes them: `paths` extracted from `batch`.
    fn samples(topic: &str, batch: &RecordBatch, times: Vec<i64>, paths: &[&str]) -> TopicSamples {
        let paths: Vec<FieldPath> = paths.iter().map(|p| FieldPath::parse(p).unwrap()).collect();
        let mut seen = vec![Seen::default(); paths.len()];
        let values = paths
            .iter()
            .zip(&mut seen)
            .map(|(p, s)| p.extract_seen(batch, s).unwrap())
            .collect();
        TopicSamples {
            topic: topic.into(),
            times,
            values,
            paths,
            header_times: false,
            seen,
        }
    }

    /// JointState-like messages: per message, (name, position) pairs in its own order.
    fn joints(messages: &[Vec<(&str, f64)>]) -> RecordBatch {
        let mut names = ListBuilder::new(StringBuilder::new());
        let mut pos = ListBuilder::new(Float64Builder::new());
        for m in messages {
            for (n, p) in m {
                names.values().append_value(n);
                pos.values().append_value(*p);
            }
            names.append(true);
            pos.append(true);
        }
        let (names, pos) = (names.finish(), pos.finish());
        let schema = Schema::new(vec![
            Field::new("name", names.data_type().clone(), true),
            Field::new("position", pos.data_type().clone(), true),
        ]);
        RecordBatch::try_new(Arc::new(schema), vec![Arc::new(names), Arc::new(pos)]).unwrap()
    }

    fn scalar(v: Vec<f64>) -> RecordBatch {
        let a = Arc::new(Float64Array::from(v)) as ArrayRef;
        RecordBatch::try_new(
            Arc::new(Schema::new(vec![Field::new("data", DataType::Float64, false)])),
            vec![a],
        )
        .unwrap()
    }

    const MS: i64 = 1_000_000;

    #[test]
    fn a_selected_joint_samples_only_the_messages_holding_it() {
        let map = |joint: &str| {
            TrajectoryMap::parse(
                &format!("fps = 10\nmax_staleness = 0.05\n[state]\n\"/joints\" = ['position[name=\"{joint}\"]']\n[action]\n\"/cmd\" = [\"data\"]\n"),
                Path::new("m.toml"),
            )
            .unwrap()
        };
        let j = joints(&[
            vec![("elbow", 1.0), ("wrist", 9.0)],
            vec![("wrist", 9.1), ("/elbow", 1.1), ("shoulder", 5.0)],
            vec![("wrist", 9.2)],
            vec![("shoulder", 5.3), ("elbow", 1.3)],
        ]);
        let times = vec![0, 100 * MS, 200 * MS, 300 * MS];
        let mut topics = HashMap::new();
        topics.insert(
            "/joints".to_string(),
            samples(
                "/joints",
                &j,
                times.clone(),
                &["position[name=\"elbow\"]", "position[name=\"knee\"]"],
            ),
        );
        topics.insert(
            "/cmd".to_string(),
            samples("/cmd", &scalar(vec![0.0, 0.1, 0.2, 0.3]), times, &["data"]),
        );
        let out = build(&map("elbow"), &topics, None, "r.bag", &|_| None).unwrap();
        let e = &out.episodes[0];
        // The message at 200 ms has no elbow: that frame is stale, not a sample of 9.2.
        assert_eq!(e.frame_index, vec![0, 1, 3]);
        assert_eq!(e.state, vec![1.0, 1.1, 1.3]);
        assert_eq!(out.topics[0].topic, "/joints:position[name=\"elbow\"]");
        assert_eq!(out.topics[0].dropped_frames, 1);
        let err = build(&map("knee"), &topics, None, "r.bag", &|_| None).err().unwrap();
        assert!(
            err.contains("r.bag: topic `/joints`")
                && err.contains("name = \"knee\"")
                && err.contains("the names present are elbow, shoulder, wrist"),
            "{err}"
        );
    }

    /// Orientations turning about z at 1 rad per 100 ms, as a quaternion struct column.
    fn orientations(n: usize) -> RecordBatch {
        let f = |v: Vec<f64>| Arc::new(Float64Array::from(v)) as ArrayRef;
        let yaw: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let q = StructArray::from(vec![
            (Arc::new(Field::new("x", DataType::Float64, false)), f(vec![0.0; n])),
            (Arc::new(Field::new("y", DataType::Float64, false)), f(vec![0.0; n])),
            (
                Arc::new(Field::new("z", DataType::Float64, false)),
                f(yaw.iter().map(|y| (y / 2.0).sin()).collect()),
            ),
            (
                Arc::new(Field::new("w", DataType::Float64, false)),
                f(yaw.iter().map(|y| (y / 2.0).cos()).collect()),
            ),
        ]);
        let schema = Schema::new(vec![Field::new("orientation", q.data_type().clone(), false)]);
        RecordBatch::try_new(Arc::new(schema), vec![Arc::new(q)]).unwrap()
    }

    #[test]
    fn yaw_unwraps_and_slerps_and_a_slow_topic_has_its_own_staleness() {
        let map = TrajectoryMap::parse(
            "fps = 20\nmax_staleness = 0.1\nalign = \"linear\"\n[state]\n\"/pose\" = [\"yaw(orientation)\", \"unwrap(yaw(orientation))\"]\n\"/slow\" = { fields = [\"data\"], max_staleness = 1.0, align = \"asof\" }\n[action]\n\"/cmd\" = [\"data\"]\n",
            Path::new("m.toml"),
        )
        .unwrap();
        let n = 8;
        let times: Vec<i64> = (0..n as i64).map(|i| i * 100 * MS).collect();
        let mut topics = HashMap::new();
        topics.insert(
            "/pose".to_string(),
            samples("/pose", &orientations(n), times.clone(), &["orientation"]),
        );
        topics.insert(
            "/cmd".to_string(),
            samples("/cmd", &scalar(vec![0.0; n]), times.clone(), &["data"]),
        );
        topics.insert(
            "/slow".to_string(),
            samples("/slow", &scalar(vec![7.0, 8.0]), vec![0, 500 * MS], &["data"]),
        );
        let out = build(&map, &topics, None, "r", &|_| None).unwrap();
        let e = &out.episodes[0];
        // From 0 to 500 ms (the slow topic's last sample), every 50 ms; nothing stale.
        assert_eq!(e.frame_index, (0..11).collect::<Vec<_>>());
        for (f, s) in e.state.chunks(3).enumerate() {
            let turned = f as f64 * 0.5; // rad, halfway frames slerped
            let wrapped = (turned + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            assert!((s[0] as f64 - wrapped).abs() < 1e-6, "frame {f}: {s:?}");
            assert!((s[1] as f64 - turned).abs() < 1e-6, "frame {f}: {s:?}");
            assert_eq!(s[2], if f < 10 { 7.0 } else { 8.0 }, "as-of on its own");
        }
        assert!(out.warnings.is_empty(), "{:?}", out.warnings);
    }

    #[test]
    fn few_frames_are_diagnosed() {
        let map = TrajectoryMap::parse(
            "fps = 10\nmax_staleness = 0.15\n[state]\n\"/amcl\" = [\"data\"]\n[action]\n\"/cmd\" = [\"data\"]\n",
            Path::new("m.toml"),
        )
        .unwrap();
        let fast: Vec<i64> = (0..=100).map(|i| i * 100 * MS).collect();
        let mut topics = HashMap::new();
        topics.insert(
            "/cmd".to_string(),
            samples("/cmd", &scalar(vec![0.0; 101]), fast, &["data"]),
        );
        topics.insert(
            "/amcl".to_string(),
            samples(
                "/amcl",
                &scalar(vec![1.0; 11]),
                (0..=10).map(|i| i * 1000 * MS).collect(),
                &["data"],
            ),
        );
        let out = build(&map, &topics, None, "r.bag", &|_| None).unwrap();
        let w = out.warnings.join("\n");
        assert!(
            w.contains("r.bag: episode 0: 21 frame(s), fewer than half of the 101"),
            "{w}"
        );
        assert!(w.contains("`/amcl` made most frames stale (80 of 101"), "{w}");
        assert!(w.contains("1970-01-01T00:00:10.000Z"), "{w}");
    }

    /// A latched topic (one message, at the start) under `once = true`: the frames run on past
    /// its only sample, and its value is at the first frame only; without `once` that one
    /// sample would end the frames there.
    #[test]
    fn a_once_column_is_at_the_first_frame_only_and_does_not_end_the_frames() {
        let map = |once: &str| {
            TrajectoryMap::parse(
                &format!("fps = 10\nmax_staleness = 0.15\n[state]\n\"/x\" = [\"data\"]\n[action]\n\"/cmd\" = [\"data\"]\n[columns]\n\"observation.map\" = {{ topic = \"/map\", field = \"data\"{once} }}\n"),
                Path::new("m.toml"),
            )
            .unwrap()
        };
        let times: Vec<i64> = (0..6).map(|i| i * 100 * MS).collect();
        let mut topics = HashMap::new();
        for t in ["/x", "/cmd"] {
            topics.insert(
                t.to_string(),
                samples(t, &scalar(vec![1.0; 6]), times.clone(), &["data"]),
            );
        }
        topics.insert(
            "/map".to_string(),
            samples("/map", &scalar(vec![42.0]), vec![0], &["data"]),
        );
        let out = build(&map(", once = true"), &topics, None, "r", &|_| None).unwrap();
        let e = &out.episodes[0];
        assert_eq!(e.frame_index, (0..6).collect::<Vec<_>>());
        let col = e.columns[0].as_primitive::<Float64Type>();
        assert_eq!(
            col.iter().collect::<Vec<_>>(),
            vec![Some(42.0), None, None, None, None, None]
        );
        let plain = build(&map(""), &topics, None, "r", &|_| None).unwrap();
        assert_eq!(plain.episodes[0].frame_index, vec![0]);
    }
}
