//! `lfdpipe inspect RECORDING --tf`: the TF tree of a recording, each link with its topic,
//! rate, count and time range (static links marked), and frames with two parents.

use super::collect;
use super::diagnose::iso;
use super::map::Clock;
use super::tf::TfBuffer;
use crate::IngestError;
use lfdpipe_formats as formats;
use std::collections::HashMap;
use std::path::Path;

/// One link of the tree.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TreeLink {
    pub parent: String,
    pub child: String,
    pub topic: String,
    #[serde(rename = "static")]
    pub is_static: bool,
    pub count: u64,
    /// Log times of the first and last transform.
    pub first_log_time: i64,
    pub last_log_time: i64,
    /// Transforms per second over the link's time range (None: static, or one transform).
    pub rate_hz: Option<f64>,
}

/// The TF tree of one recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TfTree {
    pub recording: String,
    /// The TF topics read (by type tf2_msgs/TFMessage, else /tf and /tf_static).
    pub topics: Vec<String>,
    /// Frames without a parent.
    pub roots: Vec<String>,
    /// Depth first from each root, children by name.
    pub links: Vec<TreeLink>,
    /// Frames that arrived with a second parent: (frame, parent kept, other parent, its topic).
    pub two_parents: Vec<(String, String, String, String)>,
}

/// The TF topics of a recording grouped into trees: `/tf` with `/tf_static`, `/robot1/tf` with
/// `/robot1/tf_static`, … (topics of type tf2_msgs/TFMessage; /tf and /tf_static if none).
fn tf_groups(info: &formats::RecordingInfo) -> Vec<Vec<String>> {
    let mut topics: Vec<String> = info
        .topics
        .iter()
        .filter(|t| t.type_name.ends_with("TFMessage") || t.type_name.ends_with("tfMessage"))
        .map(|t| t.topic.clone())
        .collect();
    if topics.is_empty() {
        topics = vec!["/tf".into(), "/tf_static".into()];
    }
    topics.sort();
    topics.dedup();
    let family = |t: &str| t.strip_suffix("_static").unwrap_or(t).to_string();
    let mut groups: Vec<(String, Vec<String>)> = Vec::new();
    for t in topics {
        let f = family(&t);
        match groups.iter_mut().find(|(g, _)| *g == f) {
            Some((_, v)) => v.push(t),
            None => groups.push((f, vec![t])),
        }
    }
    groups.into_iter().map(|(_, v)| v).collect()
}

/// Read the TF trees of `path`: one per family of TF topics (see [`tf_groups`]).
pub fn tf_tree(path: &Path) -> Result<Vec<TfTree>, IngestError> {
    let format = formats::detect(path)?;
    let info = formats::inspect_recording(path)?;
    let mut trees = Vec::new();
    for topics in tf_groups(&info) {
        let paths: HashMap<String, Vec<_>> = topics.iter().map(|t| (t.clone(), Vec::new())).collect();
        let c = collect::collect(
            path,
            format,
            &paths,
            Clock::LogTime,
            false,
            &|_| {},
            Some(TfBuffer::new(&[])),
            &topics,
        )?;
        let buffer = c.tf.unwrap_or_default();
        trees.push(TfTree::from_buffer(&path.display().to_string(), topics, &buffer));
    }
    Ok(trees)
}

impl TfTree {
    pub fn from_buffer(recording: &str, topics: Vec<String>, b: &TfBuffer) -> TfTree {
        let children_of = |f: &str| {
            let mut c: Vec<usize> = (0..b.links.len()).filter(|&i| b.links[i].parent == f).collect();
            c.sort_by(|&x, &y| b.links[x].child.cmp(&b.links[y].child));
            c
        };
        let has_parent = |f: &str| b.links.iter().any(|l| l.child == f);
        let mut roots: Vec<String> = b
            .links
            .iter()
            .map(|l| l.parent.clone())
            .filter(|f| !has_parent(f))
            .collect();
        roots.sort();
        roots.dedup();
        let mut links = Vec::new();
        let mut stack: Vec<usize> = roots
            .iter()
            .rev()
            .flat_map(|r| children_of(r).into_iter().rev())
            .collect();
        let mut done = vec![false; b.links.len()];
        while let Some(i) = stack.pop() {
            if std::mem::replace(&mut done[i], true) {
                continue;
            }
            let l = &b.links[i];
            links.push(TreeLink {
                parent: l.parent.clone(),
                child: l.child.clone(),
                topic: l.topic.clone(),
                is_static: l.is_static,
                count: l.count,
                first_log_time: l.first,
                last_log_time: l.last,
                rate_hz: (!l.is_static && l.count >= 2 && l.last > l.first)
                    .then(|| (l.count - 1) as f64 / ((l.last - l.first) as f64 / 1e9)),
            });
            stack.extend(children_of(&l.child).into_iter().rev());
        }
        // Links in a cycle have no root above them.
        for (i, l) in b.links.iter().enumerate() {
            if !done[i] {
                links.push(TreeLink {
                    parent: l.parent.clone(),
                    child: l.child.clone(),
                    topic: l.topic.clone(),
                    is_static: l.is_static,
                    count: l.count,
                    first_log_time: l.first,
                    last_log_time: l.last,
                    rate_hz: None,
                });
            }
        }
        TfTree {
            recording: recording.to_string(),
            topics,
            roots,
            links,
            two_parents: b
                .conflicts
                .iter()
                .map(|c| {
                    (
                        c.child.clone(),
                        c.parent.clone(),
                        c.other_parent.clone(),
                        c.other_topic.clone(),
                    )
                })
                .collect(),
        }
    }

    /// The tree as text, one frame per line.
    pub fn render(&self) -> String {
        let mut out = format!(
            "TF tree of {} on {} ({} link(s); times are log times)\n",
            self.recording,
            self.topics.join(" + "),
            self.links.len()
        );
        if self.links.is_empty() {
            out.push_str("  no transforms\n");
            return out;
        }
        // Depth first, with the branches drawn.
        let mut rows: Vec<(String, Option<&TreeLink>)> = Vec::new();
        fn walk<'a>(
            t: &'a TfTree,
            frame: &str,
            prefix: &str,
            rows: &mut Vec<(String, Option<&'a TreeLink>)>,
            depth: usize,
        ) {
            let children: Vec<&TreeLink> = t.links.iter().filter(|l| l.parent == frame).collect();
            for (i, l) in children.iter().enumerate() {
                let last = i + 1 == children.len();
                rows.push((
                    format!("{prefix}{}{}", if last { "└─ " } else { "├─ " }, l.child),
                    Some(l),
                ));
                if depth < t.links.len() {
                    let next = format!("{prefix}{}", if last { "   " } else { "│  " });
                    walk(t, &l.child, &next, rows, depth + 1);
                }
            }
        }
        for r in &self.roots {
            rows.push((r.clone(), None));
            walk(self, r, "", &mut rows, 0);
        }
        let width = rows.iter().map(|(n, _)| n.chars().count()).max().unwrap_or(0);
        let topic_width = self.links.iter().map(|l| l.topic.chars().count()).max().unwrap_or(0);
        for (name, l) in &rows {
            let Some(l) = l else {
                out.push_str(&format!("{name}\n"));
                continue;
            };
            let pad = width - name.chars().count();
            let rate = match (l.is_static, l.rate_hz) {
                (true, _) => "static".to_string(),
                (false, Some(r)) => format!("{r:.1} Hz"),
                (false, None) => "-".to_string(),
            };
            let span = if l.is_static {
                iso(l.first_log_time)
            } else {
                format!("{} … {}", iso(l.first_log_time), iso(l.last_log_time))
            };
            out.push_str(&format!(
                "{name}{}  {:<topic_width$}  {:>9}  {:>8}  {span}\n",
                " ".repeat(pad),
                l.topic,
                rate,
                l.count,
            ));
        }
        for (f, kept, other, topic) in &self.two_parents {
            out.push_str(&format!(
                "two parents: `{f}` has `{kept}` (shown) and `{other}` (on {topic}); a lookup through `{f}` is an error\n"
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::tf::tests::tf_batch;
    use super::*;

    #[test]
    fn renders_the_tree_with_rates_and_static_links() {
        let mut b = TfBuffer::new(&[]);
        let dynamic = tf_batch(&[
            (
                1_000_000_000,
                vec![("odom", "base_link", 1.0, 0.0), ("map", "odom", 0.0, 0.0)],
            ),
            (
                1_500_000_000,
                vec![
                    ("odom", "base_link", 1.0, 0.0),
                    ("base_footprint", "base_link", 0.0, 0.0),
                ],
            ),
            (2_000_000_000, vec![("odom", "base_link", 1.0, 0.0)]),
        ]);
        b.add_batch(&dynamic, "/tf", false, Clock::LogTime).unwrap();
        let stat = tf_batch(&[(900_000_000, vec![("base_link", "camera", 0.1, 0.0)])]);
        b.add_batch(&stat, "/tf_static", true, Clock::LogTime).unwrap();
        b.finish();
        assert!(
            b.links.iter().all(|l| l.times.is_empty()),
            "no lookups: no samples kept"
        );
        let t = TfTree::from_buffer("r.bag", vec!["/tf".into(), "/tf_static".into()], &b);
        assert_eq!(t.roots, vec!["map"]);
        let order: Vec<&str> = t.links.iter().map(|l| l.child.as_str()).collect();
        assert_eq!(order, vec!["odom", "base_link", "camera"]);
        assert_eq!(t.links[1].rate_hz, Some(2.0));
        assert!(t.links[2].is_static && t.links[2].rate_hz.is_none());
        let text = t.render();
        assert!(text.contains("map\n└─ odom"), "{text}");
        assert!(text.contains("      └─ camera") && text.contains("static"), "{text}");
        assert!(text.contains("   └─ base_link"), "{text}");
        assert!(text.contains("2.0 Hz"), "{text}");
        assert!(
            text.contains("two parents: `base_link` has `odom` (shown) and `base_footprint`"),
            "{text}"
        );
    }
}
