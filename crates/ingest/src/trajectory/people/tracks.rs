//! A tracker topic's decoded messages → each message's people in the robot frame (id, ρ, φ,
//! ρ̇, φ̇), and an episode's frames of them → the `observation.people` column. The geometry
//! is [`super::geometry`]'s; this is the wiring: fields out of Arrow, the frame check, the TF
//! lookup at each message's time, ids interned or made by association.

use super::geometry::{self, Polar, Sighting};
use super::section::{frame_id_path, PeopleSpec, Primary};
use crate::trajectory::collect::TopicSamples;
use crate::trajectory::fieldpath::{normalize_name, FieldPath};
use crate::trajectory::rotation::Transform;
use crate::trajectory::streams::TfStream;
use crate::trajectory::tf::TfBuffer;
use arrow::array::{Array, ArrayRef, AsArray, BooleanArray, Float32Array, ListArray, RecordBatch, StructArray};
use arrow::buffer::OffsetBuffer;
use arrow::datatypes::{DataType, Field, Float64Type, Schema};
use std::collections::HashMap;
use std::sync::Arc;

/// One person in one tracker message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Index into [`PeopleTracks::ids`].
    pub id: usize,
    pub polar: Polar,
}

/// The people of every message of a tracker topic.
#[derive(Debug, Clone, Default)]
pub struct PeopleTracks {
    /// Per row of the topic's samples; `None` where the TF lookup has no transform for the
    /// message's time (that message is no sample of the people).
    pub messages: Vec<Option<Vec<Track>>>,
    /// The track ids, as the tracker names them (or 0, 1, … from association).
    pub ids: Vec<String>,
}

/// The numbers of a point field (x, y and, if present, z) per element.
fn point(col: &ArrayRef, what: &str) -> Result<[Vec<Option<f64>>; 3], String> {
    let not = || {
        format!(
            "`{what}` is {}, not a point or vector with fields x and y",
            lfdpipe_table::type_name(col.data_type())
        )
    };
    let s = col.as_struct_opt().ok_or_else(not)?;
    let axis = |n: &str| -> Result<Option<Vec<Option<f64>>>, String> {
        let Some(c) = s.column_by_name(n) else { return Ok(None) };
        let f = arrow::compute::cast(c, &DataType::Float64).map_err(|_| not())?;
        let f = f.as_primitive::<Float64Type>();
        Ok(Some(
            (0..s.len())
                .map(|i| (s.is_valid(i) && f.is_valid(i)).then(|| f.value(i)))
                .collect(),
        ))
    };
    let (x, y) = (axis("x")?.ok_or_else(not)?, axis("y")?.ok_or_else(not)?);
    let z = axis("z")?.unwrap_or_else(|| vec![Some(0.0); s.len()]);
    Ok([x, y, z])
}

/// The elements of the people array of every message: (offsets per row, the elements as a
/// batch whose columns are their fields).
fn elements(list: &ArrayRef, what: &str) -> Result<(Vec<usize>, RecordBatch), String> {
    let not = || {
        format!(
            "`{what}` is {}, not an array of people (messages with fields)",
            lfdpipe_table::type_name(list.data_type())
        )
    };
    let (offsets, values): (Vec<usize>, ArrayRef) = match list.data_type() {
        DataType::List(_) => {
            let l = list.as_list::<i32>();
            (
                l.value_offsets().iter().map(|&o| o as usize).collect(),
                l.values().clone(),
            )
        }
        DataType::LargeList(_) => {
            let l = list.as_list::<i64>();
            (
                l.value_offsets().iter().map(|&o| o as usize).collect(),
                l.values().clone(),
            )
        }
        _ => return Err(not()),
    };
    let s: &StructArray = values.as_struct_opt().ok_or_else(not)?;
    let (fields, columns, _) = s.clone().into_parts();
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).map_err(|e| e.to_string())?;
    Ok((offsets, batch))
}

/// Why the messages' frame does not fit the section, if it does not.
fn check_frames(spec: &PeopleSpec, samples: &TopicSamples, rec: &str) -> Result<(), String> {
    let Some(robot) = spec.frame.as_deref() else {
        return Ok(());
    };
    let want = spec.tracker_frame.as_deref().unwrap_or(robot);
    let col = samples.column(&frame_id_path());
    let ids = arrow::compute::cast(col, &DataType::Utf8).map_err(|e| e.to_string())?;
    let ids = ids.as_string::<i32>();
    let Some(got) = (0..ids.len())
        .map(|r| normalize_name(ids.value(r)))
        .find(|f| *f != want)
    else {
        return Ok(());
    };
    let topic = &spec.topic;
    let shown = if got.is_empty() {
        "an empty header.frame_id".to_string()
    } else {
        format!("frame `{got}` (header.frame_id)")
    };
    Err(match &spec.tracker_frame {
        None if !got.is_empty() => format!(
            "{rec}: topic `{topic}` has positions in {shown}, but [people] frame = \"{robot}\": set people.tracker_frame = \"{got}\" to look them up in `{robot}` through TF, or correct people.frame"
        ),
        None => format!(
            "{rec}: topic `{topic}` has positions in {shown}, but [people] frame = \"{robot}\": leave people.frame out if they are in the robot frame"
        ),
        Some(tf) => format!(
            "{rec}: topic `{topic}` has positions in {shown}, but people.tracker_frame = \"{tf}\"; correct people.tracker_frame"
        ),
    })
}

/// The robot-frame transform of each message's tracker frame (all identity without a lookup).
fn transforms(
    spec: &PeopleSpec,
    times: &[i64],
    tf: Option<&TfBuffer>,
    rec: &str,
) -> Result<Vec<Option<Transform>>, String> {
    let Some((robot, tracker)) = spec.lookup() else {
        return Ok(vec![Some(Transform::IDENTITY); times.len()]);
    };
    let tf = tf.ok_or_else(|| format!("{rec}: tf({robot}, {tracker}): the TF topics were not read"))?;
    let stream = TfStream::new(tf, robot, tracker, rec)?;
    Ok(stream.at_times(times, spec.max_staleness_ns))
}

fn element_field(batch: &RecordBatch, path: &FieldPath, written: &str) -> Result<ArrayRef, String> {
    path.extract(batch).map_err(|e| {
        let e = e.replace("; the message has", "; a person has");
        format!("`{written}`: {e}")
    })
}

impl PeopleTracks {
    /// The people of every message of `samples` (the people topic, read for `spec.paths()`).
    // Long by design: the fields, the frame check, the lookup and the rates of one topic share their locals.
    #[allow(clippy::too_many_lines)]
    pub fn new(
        spec: &PeopleSpec,
        samples: &TopicSamples,
        tf: Option<&TfBuffer>,
        rec: &str,
    ) -> Result<PeopleTracks, String> {
        let n = samples.times.len();
        if n == 0 {
            return Ok(PeopleTracks::default());
        }
        let topic = &spec.topic;
        let at = |e: String| format!("{rec}: topic `{topic}`: {e}");
        let (offsets, batch) = elements(samples.column(&spec.array), &spec.array.to_string()).map_err(at)?;
        let position = point(
            &element_field(&batch, &spec.position, &spec.written(&spec.position)).map_err(at)?,
            &spec.written(&spec.position),
        )
        .map_err(at)?;
        let velocity = match &spec.velocity {
            Some(v) => Some(
                point(
                    &element_field(&batch, v, &spec.written(v)).map_err(at)?,
                    &spec.written(v),
                )
                .map_err(at)?,
            ),
            None => None,
        };
        let names = match &spec.ids {
            Some(p) => {
                let written = spec.written(p);
                let col = element_field(&batch, p, &written).map_err(at)?;
                let text = arrow::compute::cast(&col, &DataType::Utf8).map_err(|_| {
                    at(format!(
                        "`{written}` is {}, not an id (a name or a number)",
                        lfdpipe_table::type_name(col.data_type())
                    ))
                })?;
                Some(text)
            }
            None => None,
        };
        check_frames(spec, samples, rec)?;
        let transforms = transforms(spec, &samples.times, tf, rec)?;
        // Per usable message: (element, robot-frame x, y) of each person with a position.
        let mut usable: Vec<usize> = Vec::new();
        let mut people: Vec<Vec<(usize, [f64; 2])>> = Vec::new();
        for (r, t) in transforms.iter().enumerate() {
            let Some(t) = t else { continue };
            let mut here = Vec::new();
            let span = offsets[r]..offsets[r + 1];
            let [xs, ys, zs] = [0, 1, 2].map(|k| &position[k][span.clone()]);
            for (e, ((x, y), z)) in span.zip(xs.iter().zip(ys).zip(zs)) {
                let (Some(x), Some(y), Some(z)) = (*x, *y, *z) else {
                    continue;
                };
                let p = t.rotation.rotate([x, y, z]);
                here.push((e, [p[0] + t.translation[0], p[1] + t.translation[1]]));
            }
            usable.push(r);
            people.push(here);
        }
        // Track ids per person of each usable message (None: a person without an id, left out).
        let mut ids: Vec<String> = Vec::new();
        let track_ids: Vec<Vec<Option<usize>>> = match (&names, spec.gate) {
            (Some(text), _) => {
                let text = text.as_string::<i32>();
                let mut index: HashMap<String, usize> = HashMap::new();
                people
                    .iter()
                    .map(|here| {
                        here.iter()
                            .map(|&(e, _)| {
                                if text.is_null(e) {
                                    return None;
                                }
                                let name = text.value(e);
                                Some(*index.entry(name.to_string()).or_insert_with(|| {
                                    ids.push(name.to_string());
                                    ids.len() - 1
                                }))
                            })
                            .collect()
                    })
                    .collect()
            }
            (None, gate) => {
                // Association in the frame the tracker published in: there a person standing
                // still stays put however the robot moves.
                let published: Vec<Vec<[f64; 2]>> = people
                    .iter()
                    .map(|here| {
                        here.iter()
                            .map(|&(e, _)| [position[0][e].unwrap_or(0.0), position[1][e].unwrap_or(0.0)])
                            .collect()
                    })
                    .collect();
                let (assigned, count) = geometry::associate_nearest(&published, gate.unwrap_or(0.0));
                ids = (0..count).map(|k| k.to_string()).collect();
                assigned
                    .into_iter()
                    .map(|a| a.into_iter().map(Some).collect())
                    .collect()
            }
        };
        let sightings: Vec<Vec<Sighting>> = people
            .iter()
            .zip(&track_ids)
            .map(|(here, idx)| {
                here.iter()
                    .zip(idx)
                    .filter_map(|(&(_, p), id)| {
                        let (rho, phi) = geometry::range_bearing(p);
                        id.map(|id| Sighting { id, rho, phi })
                    })
                    .collect()
            })
            .collect();
        let times: Vec<i64> = usable.iter().map(|&r| samples.times[r]).collect();
        let from_tracks = geometry::rates_from_tracks(&times, &sightings);
        let mut messages: Vec<Option<Vec<Track>>> = vec![None; n];
        for (k, &r) in usable.iter().enumerate() {
            let with_ids = people[k]
                .iter()
                .zip(&track_ids[k])
                .filter_map(|(p, id)| id.map(|id| (p, id)));
            let tracks = with_ids
                .zip(&sightings[k])
                .zip(&from_tracks[k])
                .map(|(((&(e, p), id), s), &(rd, pd))| {
                    // A message's velocity where it has one, else the track's differences.
                    let given = velocity.as_ref().and_then(|v| Some([v[0][e]?, v[1][e]?]));
                    let (rho_dot, phi_dot) = given.map_or((rd, pd), |v| geometry::rates_from_velocity(p, v));
                    Track {
                        id,
                        polar: Polar {
                            rho: s.rho,
                            phi: s.phi,
                            rho_dot,
                            phi_dot,
                        },
                    }
                })
                .collect();
            messages[r] = Some(tracks);
        }
        if let Primary::Id(want) = &spec.primary {
            if !ids.iter().any(|i| i == want) {
                let mut shown: Vec<&str> = ids.iter().take(20).map(String::as_str).collect();
                if ids.len() > 20 {
                    shown.push("…");
                }
                let present = if ids.is_empty() {
                    "it tracks nobody here".to_string()
                } else {
                    format!("the ids it tracks are {}", shown.join(", "))
                };
                return Err(format!(
                    "{rec}: [people] primary = {{ id = \"{want}\" }}: no message of `{topic}` tracks a person with that id; {present} (check people.primary and people.ids)"
                ));
            }
        }
        Ok(PeopleTracks { messages, ids })
    }

    /// Whether message `row` is a sample of the people (it had a transform).
    pub fn usable(&self, row: usize) -> bool {
        self.messages.get(row).is_some_and(Option::is_some)
    }

    /// The id flagged primary in an episode whose frames take messages `rows`.
    fn primary_of(&self, rows: &[usize], primary: &Primary) -> Option<usize> {
        match primary {
            Primary::Id(name) => self.ids.iter().position(|i| i == name),
            Primary::Nearest => rows
                .iter()
                .filter_map(|&r| self.messages[r].as_ref())
                .find(|m| !m.is_empty())
                .and_then(|m| m.iter().min_by(|a, b| a.polar.rho.total_cmp(&b.polar.rho)))
                .map(|t| t.id),
        }
    }

    /// The `observation.people` column of an episode whose frames take messages `rows`
    /// (as-of picks, all usable): per frame its message's people in their order.
    pub fn column(&self, rows: &[usize], primary: &Primary) -> ArrayRef {
        let chosen = self.primary_of(rows, primary);
        let mut lengths = Vec::with_capacity(rows.len());
        let (mut rho, mut phi, mut rho_dot, mut phi_dot, mut flag) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for &r in rows {
            let m = self.messages[r].as_deref().unwrap_or_default();
            lengths.push(m.len());
            for t in m {
                rho.push(t.polar.rho as f32);
                phi.push(t.polar.phi as f32);
                rho_dot.push(t.polar.rho_dot as f32);
                phi_dot.push(t.polar.phi_dot as f32);
                flag.push(Some(t.id) == chosen);
            }
        }
        let person = lfdpipe_table::tables::person_type();
        let DataType::Struct(fields) = &person else {
            unreachable!("person_type is a struct")
        };
        let f = |v: Vec<f32>| Arc::new(Float32Array::from(v)) as ArrayRef;
        let items = StructArray::new(
            fields.clone(),
            vec![
                f(rho),
                f(phi),
                f(rho_dot),
                f(phi_dot),
                Arc::new(BooleanArray::from(flag)) as ArrayRef,
            ],
            None,
        );
        Arc::new(ListArray::new(
            Arc::new(Field::new("item", person, false)),
            OffsetBuffer::from_lengths(lengths),
            Arc::new(items),
            None,
        ))
    }
}
