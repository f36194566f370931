//! The TF tree of a recording: links (parent → child) read from tf2_msgs/TFMessage topics
//! (`/tf`, `/tf_static`, or the map's `[tf] topics`), and lookups `tf(PARENT, CHILD)` resolved
//! into the chain of links that composes them.
//!
//! The buffer keeps samples only of links a lookup may need: once a lookup's two frames are
//! joined by links (a frame has one parent, the first one seen, so the path between them never
//! changes), the links of its path; until then, every link. Samples of the others are dropped
//! as soon as that is known (at the first batch of a TF topic, as a rule).
//! Static links (topics ending in `tf_static`) keep their latest transform, valid for the
//! whole recording.

use super::fieldpath::normalize_name;
use super::map::Clock;
use super::rotation::{Quat, Transform};
use arrow::array::{Array, ArrayRef, AsArray, RecordBatch, StructArray};
use arrow::buffer::ScalarBuffer;
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use rustc_hash::FxHashMap;

/// Whether a link's samples are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Keep {
    /// On a lookup's path (or chain).
    Needed,
    /// Not known yet.
    Undecided,
    /// On no lookup's path, now or later.
    Excluded,
}

/// One link of the tree: the transform of `child` in `parent`'s frame over time.
#[derive(Debug, Clone)]
pub struct Link {
    pub parent: String,
    pub child: String,
    /// The topic it first came on.
    pub topic: String,
    pub is_static: bool,
    /// Transforms received (all of them, kept or not).
    pub count: u64,
    /// Time range of the transforms received, under the map's clock.
    pub first: i64,
    pub last: i64,
    keep: Keep,
    /// Kept samples (sorted by [`TfBuffer::finish`]); a static link keeps its latest one.
    pub times: Vec<i64>,
    pub values: Vec<Transform>,
}

/// A frame that arrived with a second parent (the first one wins; this is an error for a
/// lookup through it).
#[derive(Debug, Clone, PartialEq)]
pub struct Conflict {
    pub child: String,
    pub parent: String,
    pub other_parent: String,
    pub other_topic: String,
}

/// The links of a recording's TF topics, with the samples the lookups need.
#[derive(Debug, Clone, Default)]
pub struct TfBuffer {
    lookups: Vec<(String, String)>,
    pub links: Vec<Link>,
    by_child: FxHashMap<String, usize>,
    pub conflicts: Vec<Conflict>,
    /// Transforms whose quaternion was zero or not finite (not samples).
    pub invalid: u64,
    /// Topics that carried transforms.
    pub topics: Vec<String>,
    /// Seconds spent taking transforms out of decoded messages (for `--json`'s timings).
    pub seconds: f64,
}

/// A resolved lookup: the links to compose, in order (`true`: the inverse of the link).
#[derive(Debug, Clone, PartialEq)]
pub struct LookupPath {
    pub steps: Vec<(usize, bool)>,
}

/// One column of a struct by a path of names.
fn column(s: &StructArray, path: &[&str], topic: &str) -> Result<ArrayRef, String> {
    let mut current: ArrayRef = std::sync::Arc::new(s.clone());
    for name in path {
        let next = current
            .as_struct_opt()
            .and_then(|s| s.column_by_name(name).cloned())
            .ok_or_else(|| {
                format!(
                    "topic `{topic}`: transforms have no field `{}`; a TF topic carries tf2_msgs/TFMessage (check [tf] topics)",
                    path.join(".")
                )
            })?;
        current = next;
    }
    Ok(current)
}

fn floats(a: &ArrayRef, what: &str, topic: &str) -> Result<ScalarBuffer<f64>, String> {
    let f =
        arrow::compute::cast(a, &DataType::Float64).map_err(|e| format!("topic `{topic}`: transforms' {what}: {e}"))?;
    Ok(f.as_primitive::<Float64Type>().values().clone())
}

impl TfBuffer {
    /// A buffer for these lookups (parent, child); with none, only the links' counts and
    /// time ranges are kept (`lfdpipe inspect --tf`).
    pub fn new(lookups: &[(&str, &str)]) -> TfBuffer {
        TfBuffer {
            lookups: lookups
                .iter()
                .map(|(p, c)| (normalize_name(p).to_string(), normalize_name(c).to_string()))
                .collect(),
            ..Default::default()
        }
    }

    /// Add the transforms of a batch of TFMessages (`transforms` column, `log_time` per
    /// message); under `clock = "header"` each transform is placed at its own header.stamp.
    pub fn add_batch(&mut self, batch: &RecordBatch, topic: &str, is_static: bool, clock: Clock) -> Result<(), String> {
        let started = std::time::Instant::now();
        let r = self.add(batch, topic, is_static, clock);
        self.seconds += started.elapsed().as_secs_f64();
        r
    }

    // Long by design: the columns of one batch and the loop over its transforms share their locals.
    #[allow(clippy::too_many_lines)]
    fn add(&mut self, batch: &RecordBatch, topic: &str, is_static: bool, clock: Clock) -> Result<(), String> {
        let Some(list) = batch.column_by_name("transforms") else {
            return Err(format!(
                "topic `{topic}` has no field `transforms`: a TF topic carries tf2_msgs/TFMessage (check [tf] topics)"
            ));
        };
        let list = match list.data_type() {
            DataType::List(_) => list.as_list::<i32>(),
            _ => return Err(format!("topic `{topic}`: `transforms` is not an array of transforms")),
        };
        let items = list
            .values()
            .as_struct_opt()
            .ok_or_else(|| format!("topic `{topic}`: `transforms` is not an array of messages"))?;
        let parents = column(items, &["header", "frame_id"], topic)?;
        let children = column(items, &["child_frame_id"], topic)?;
        let (parents, children) = (parents.as_string_opt::<i32>(), children.as_string_opt::<i32>());
        let (Some(parents), Some(children)) = (parents, children) else {
            return Err(format!("topic `{topic}`: frame ids are not strings"));
        };
        let num = |p: &[&str]| -> Result<ScalarBuffer<f64>, String> {
            floats(&column(items, p, topic)?, &p.join("."), topic)
        };
        let t = [
            num(&["transform", "translation", "x"])?,
            num(&["transform", "translation", "y"])?,
            num(&["transform", "translation", "z"])?,
        ];
        let q = [
            num(&["transform", "rotation", "x"])?,
            num(&["transform", "rotation", "y"])?,
            num(&["transform", "rotation", "z"])?,
            num(&["transform", "rotation", "w"])?,
        ];
        let times: Vec<i64> = if clock == Clock::Header {
            let s = column(items, &["header", "stamp"], topic)?;
            let s = arrow::compute::cast(&s, &DataType::Int64)
                .map_err(|e| format!("topic `{topic}`: header.stamp: {e}"))?;
            s.as_primitive::<Int64Type>().values().to_vec()
        } else {
            Vec::new()
        };
        let log = batch
            .column_by_name("log_time")
            .ok_or("no log_time column")
            .and_then(|c| arrow::compute::cast(c, &DataType::Int64).map_err(|_| "log_time is no time"))?;
        let log = log.as_primitive::<Int64Type>().values();
        if !self.topics.iter().any(|x| x == topic) {
            self.topics.push(topic.to_string());
        }
        let offsets = list.value_offsets();
        let mut added = false;
        // The link at each position of the previous message: messages of one publisher
        // repeat their layout, so a string comparison mostly replaces the hash lookup.
        let mut layout: Vec<usize> = Vec::new();
        for (r, &log_time) in log.iter().enumerate() {
            if list.is_null(r) {
                continue;
            }
            let first = offsets[r] as usize;
            for e in first..offsets[r + 1] as usize {
                if parents.is_null(e) || children.is_null(e) {
                    continue;
                }
                let (parent, child) = (normalize_name(parents.value(e)), normalize_name(children.value(e)));
                let time = if clock == Clock::Header { times[e] } else { log_time };
                let slot = e - first;
                let cached = layout.get(slot).copied().filter(|&i| self.links[i].child == child);
                let i = match cached.or_else(|| self.by_child.get(child).copied()) {
                    Some(i) => i,
                    None => {
                        added = true;
                        self.links.push(Link {
                            parent: parent.to_string(),
                            child: child.to_string(),
                            topic: topic.to_string(),
                            is_static,
                            count: 0,
                            first: time,
                            last: time,
                            keep: if self.lookups.is_empty() {
                                Keep::Excluded
                            } else {
                                Keep::Undecided
                            },
                            times: Vec::new(),
                            values: Vec::new(),
                        });
                        self.by_child.insert(child.to_string(), self.links.len() - 1);
                        self.links.len() - 1
                    }
                };
                if layout.len() <= slot {
                    layout.resize(slot + 1, i);
                }
                layout[slot] = i;
                let link = &mut self.links[i];
                if link.parent != parent {
                    let known = self
                        .conflicts
                        .iter()
                        .any(|c| c.child == child && c.other_parent == parent);
                    if !known {
                        self.conflicts.push(Conflict {
                            child: child.to_string(),
                            parent: link.parent.clone(),
                            other_parent: parent.to_string(),
                            other_topic: topic.to_string(),
                        });
                    }
                    continue;
                }
                link.count += 1;
                link.first = link.first.min(time);
                link.last = link.last.max(time);
                // A link on a static topic and a dynamic one is dynamic.
                link.is_static &= is_static;
                if link.keep == Keep::Excluded {
                    continue;
                }
                let Some(rotation) = Quat::new(q[0][e], q[1][e], q[2][e], q[3][e]).normalized() else {
                    self.invalid += 1;
                    continue;
                };
                let value = Transform {
                    translation: [t[0][e], t[1][e], t[2][e]],
                    rotation,
                };
                if link.is_static {
                    link.times.clear();
                    link.values.clear();
                }
                link.times.push(time);
                link.values.push(value);
            }
        }
        if added {
            self.decide();
        }
        Ok(())
    }

    /// `frame`, its parent, its parent's parent, … as far as the links go.
    fn chain<'a>(&'a self, frame: &'a str) -> Vec<&'a str> {
        let mut out = vec![frame];
        let mut at = frame;
        while let Some(&i) = self.by_child.get(at) {
            at = &self.links[i].parent;
            if out.contains(&at) {
                break; // a cycle: resolve() names it
            }
            out.push(at);
        }
        out
    }

    /// Which links the lookups need, given the links known so far; frees the samples of those
    /// they cannot need.
    fn decide(&mut self) {
        let mut keep: Vec<Keep> = Vec::with_capacity(self.links.len());
        for link in &self.links {
            if link.keep == Keep::Excluded {
                keep.push(Keep::Excluded);
                continue;
            }
            let mut any_undecided = false;
            let mut needed = false;
            for (p, c) in &self.lookups {
                let (cp, cc) = (self.chain(p), self.chain(c));
                let x = link.child.as_str();
                match cc.iter().position(|f| cp.contains(f)) {
                    Some(lca) => {
                        let top = cc[lca];
                        let on_path = cc[..lca].contains(&x) || cp.iter().take_while(|f| **f != top).any(|f| *f == x);
                        needed |= on_path;
                    }
                    None if cc.contains(&x) || cp.contains(&x) => needed = true,
                    // Until the two frames are joined, any link may end up between them (the
                    // top of either chain may still get any parent).
                    None => any_undecided = true,
                }
            }
            keep.push(if needed {
                Keep::Needed
            } else if any_undecided {
                Keep::Undecided
            } else {
                Keep::Excluded
            });
        }
        for (link, k) in self.links.iter_mut().zip(keep) {
            link.keep = k;
            if k == Keep::Excluded {
                link.times = Vec::new();
                link.values = Vec::new();
            }
        }
    }

    /// After the last batch: drop what no lookup needs, and sort each link's samples by time
    /// (stably: of equal times the later-received one stays last).
    pub fn finish(&mut self) {
        self.decide();
        for link in &mut self.links {
            if link.keep != Keep::Needed {
                link.times = Vec::new();
                link.values = Vec::new();
                continue;
            }
            if link.times.windows(2).any(|w| w[0] > w[1]) {
                let mut order: Vec<usize> = (0..link.times.len()).collect();
                order.sort_by_key(|&i| link.times[i]);
                link.times = order.iter().map(|&i| link.times[i]).collect();
                link.values = order.iter().map(|&i| link.values[i]).collect();
            }
        }
    }

    /// Every frame of the tree, sorted.
    pub fn frames(&self) -> Vec<&str> {
        let mut f: Vec<&str> = self
            .links
            .iter()
            .flat_map(|l| [l.parent.as_str(), l.child.as_str()])
            .chain(self.conflicts.iter().map(|c| c.other_parent.as_str()))
            .collect();
        f.sort_unstable();
        f.dedup();
        f
    }

    fn frames_text(&self) -> String {
        if self.links.is_empty() {
            return "the TF topics hold no transforms in this recording".into();
        }
        format!("the tree's frames are {}", self.frames().join(", "))
    }

    /// The links that compose `tf(parent, child)`, or why there are none.
    pub fn resolve(&self, parent: &str, child: &str) -> Result<LookupPath, String> {
        let lookup = format!("tf({parent}, {child})");
        let known = |f: &str| self.links.iter().any(|l| l.parent == f || l.child == f);
        for f in [parent, child] {
            if !known(f) {
                return Err(format!(
                    "{lookup}: frame `{f}` is in no transform on {}; {}",
                    self.topics_text(),
                    self.frames_text()
                ));
            }
        }
        let (cp, cc) = (self.chain(parent), self.chain(child));
        for chain in [&cp, &cc] {
            for f in chain.iter() {
                if let Some(c) = self.conflicts.iter().find(|c| c.child == *f) {
                    return Err(format!(
                        "{lookup}: frame `{f}` has two parents, `{}` and `{}` (on {}); a frame has one parent in a TF tree: publish one of them, or look up a transform that does not pass through `{f}`",
                        c.parent, c.other_parent, c.other_topic
                    ));
                }
            }
            if let Some(&last) = chain.last() {
                if self.by_child.contains_key(last) {
                    return Err(format!("{lookup}: the TF links form a cycle through `{last}`"));
                }
            }
        }
        let Some(lca) = cc.iter().position(|f| cp.contains(f)) else {
            let (rp, rc) = (cp[cp.len() - 1], cc[cc.len() - 1]);
            return Err(format!(
                "{lookup}: no chain of transforms joins `{parent}` and `{child}`: `{child}` goes up to `{rc}` and `{parent}` to `{rp}`, and no transform has `{rc}` or `{rp}` as its child frame (the missing link is a parent of `{rc}` or of `{rp}`); {}",
                self.frames_text()
            ));
        };
        let top = cc[lca];
        let mut steps = Vec::new();
        for f in cp.iter().take_while(|f| **f != top) {
            steps.push((self.by_child[*f], true));
        }
        for f in cc[..lca].iter().rev() {
            steps.push((self.by_child[*f], false));
        }
        Ok(LookupPath { steps })
    }

    fn topics_text(&self) -> String {
        if self.topics.is_empty() {
            "the TF topics (none of them has messages here)".into()
        } else {
            self.topics.join(", ")
        }
    }
}

impl LookupPath {
    /// The composed transform, given each step's link transform.
    pub fn compose(&self, link: impl Fn(usize) -> Transform) -> Transform {
        let mut out = Transform::IDENTITY;
        for (k, &(_, inverse)) in self.steps.iter().enumerate() {
            let t = link(k);
            out = out.then(if inverse { t.inverse() } else { t });
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use arrow::array::{Float64Array, Int64Array, ListArray, StringArray, TimestampNanosecondArray};
    use arrow::buffer::OffsetBuffer;
    use arrow::datatypes::{Field, Schema};
    use std::sync::Arc;

    /// One transform of a test message: parent, child, translation, quaternion (x, y, z, w).
    pub(crate) type Tf<'a> = (&'a str, &'a str, [f64; 3], [f64; 4]);

    /// A transform about z: parent, child, x, yaw.
    pub(crate) type PlanarTf<'a> = (&'a str, &'a str, f64, f64);

    /// A batch of TFMessages: per message, its transforms (parent, child, x, yaw).
    pub(crate) fn tf_batch(messages: &[(i64, Vec<PlanarTf>)]) -> RecordBatch {
        let full: Vec<(i64, Vec<Tf>)> = messages
            .iter()
            .map(|(t, v)| {
                let v = v
                    .iter()
                    .map(|&(p, c, x, yaw)| (p, c, [x, 0.0, 0.0], [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]))
                    .collect();
                (*t, v)
            })
            .collect();
        tf_batch_full(&full)
    }

    /// A batch of TFMessages: per message (log time), its transforms; header stamps are the
    /// log time − 1 ns.
    pub(crate) fn tf_batch_full(messages: &[(i64, Vec<Tf>)]) -> RecordBatch {
        let all: Vec<&Tf> = messages.iter().flat_map(|m| &m.1).collect();
        let f64s = |v: Vec<f64>| Arc::new(Float64Array::from(v)) as ArrayRef;
        let field = |n: &str, a: &ArrayRef| Arc::new(Field::new(n, a.data_type().clone(), false));
        let strct = |cols: Vec<(&str, ArrayRef)>| -> ArrayRef {
            Arc::new(StructArray::from(
                cols.into_iter().map(|(n, a)| (field(n, &a), a)).collect::<Vec<_>>(),
            ))
        };
        let stamps: Vec<i64> = messages.iter().flat_map(|m| m.1.iter().map(move |_| m.0 - 1)).collect();
        let header = strct(vec![
            ("stamp", Arc::new(TimestampNanosecondArray::from(stamps)) as ArrayRef),
            (
                "frame_id",
                Arc::new(StringArray::from(all.iter().map(|t| t.0).collect::<Vec<_>>())) as ArrayRef,
            ),
        ]);
        let comp = |k: usize| f64s(all.iter().map(|t| t.2[k]).collect());
        let translation = strct(vec![("x", comp(0)), ("y", comp(1)), ("z", comp(2))]);
        let q = |k: usize| f64s(all.iter().map(|t| t.3[k]).collect());
        let rotation = strct(vec![("x", q(0)), ("y", q(1)), ("z", q(2)), ("w", q(3))]);
        let transform = strct(vec![("translation", translation), ("rotation", rotation)]);
        let item = strct(vec![
            ("header", header),
            (
                "child_frame_id",
                Arc::new(StringArray::from(all.iter().map(|t| t.1).collect::<Vec<_>>())) as ArrayRef,
            ),
            ("transform", transform),
        ]);
        let list = ListArray::new(
            Arc::new(Field::new("item", item.data_type().clone(), false)),
            OffsetBuffer::from_lengths(messages.iter().map(|m| m.1.len())),
            item,
            None,
        );
        let log = Arc::new(Int64Array::from(messages.iter().map(|m| m.0).collect::<Vec<_>>())) as ArrayRef;
        let log =
            arrow::compute::cast(&log, &DataType::Timestamp(arrow::datatypes::TimeUnit::Nanosecond, None)).unwrap();
        let schema = Schema::new(vec![
            Field::new("log_time", log.data_type().clone(), false),
            Field::new("transforms", list.data_type().clone(), false),
        ]);
        RecordBatch::try_new(Arc::new(schema), vec![log, Arc::new(list)]).unwrap()
    }

    #[test]
    fn keeps_only_the_links_on_the_lookup_path() {
        let mut b = TfBuffer::new(&[("odom", "base_link")]);
        // The wheel link arrives before its parent is known to be on the path.
        let batch = tf_batch(&[
            (10, vec![("base_link", "wheel", 0.1, 0.0)]),
            (20, vec![("/odom", "/base_link", 1.0, 0.5), ("map", "odom", 5.0, 0.0)]),
            (
                30,
                vec![("odom", "base_link", 2.0, 0.6), ("base_link", "wheel", 0.2, 0.0)],
            ),
        ]);
        b.add_batch(&batch, "/tf", false, Clock::LogTime).unwrap();
        b.finish();
        let link = |c: &str| b.links.iter().find(|l| l.child == c).unwrap();
        assert_eq!(link("base_link").times, vec![20, 30]);
        assert_eq!(link("base_link").parent, "odom", "ROS 1's leading / is dropped");
        assert!(link("wheel").times.is_empty() && link("wheel").count == 2);
        assert!(link("odom").times.is_empty(), "above the common ancestor");
        let path = b.resolve("odom", "base_link").unwrap();
        assert_eq!(path.steps.len(), 1);
        assert_eq!(b.frames(), vec!["base_link", "map", "odom", "wheel"]);
        // Header clock: each transform at its own stamp.
        let mut h = TfBuffer::new(&[("odom", "base_link")]);
        h.add_batch(&batch, "/tf", false, Clock::Header).unwrap();
        h.finish();
        assert_eq!(
            h.links.iter().find(|l| l.child == "base_link").unwrap().times,
            vec![19, 29]
        );
    }

    #[test]
    fn errors_name_the_missing_link_and_two_parents() {
        let mut b = TfBuffer::new(&[("map", "camera")]);
        let batch = tf_batch(&[
            (
                1,
                vec![("odom", "base_link", 1.0, 0.0), ("base_link", "camera", 0.1, 0.0)],
            ),
            (2, vec![("base_footprint", "base_link", 1.0, 0.0)]),
        ]);
        b.add_batch(&batch, "/tf", false, Clock::LogTime).unwrap();
        b.finish();
        let e = b.resolve("map", "camera").unwrap_err();
        assert!(
            e.contains("frame `map` is in no transform") && e.contains("base_footprint, base_link, camera, odom"),
            "{e}"
        );
        let e = b.resolve("odom", "camera").unwrap_err();
        assert!(e.contains("two parents, `odom` and `base_footprint`"), "{e}");
        let mut c = TfBuffer::new(&[("a", "d")]);
        c.add_batch(
            &tf_batch(&[(1, vec![("a", "b", 1.0, 0.0), ("c", "d", 1.0, 0.0)])]),
            "/tf",
            false,
            Clock::LogTime,
        )
        .unwrap();
        let e = c.resolve("a", "d").unwrap_err();
        assert!(
            e.contains("`d` goes up to `c` and `a` to `a`") && e.contains("child frame"),
            "{e}"
        );
    }
}
