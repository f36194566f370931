//! The RLT* experiment stage through the binary: a tiny run (4 demonstrations, one split,
//! small trees) writes a row per (method, budget) and the gradient inner products, and bad
//! params are refused before anything runs.

use crate::common;

const PIPELINE: &str = r#"
[stages.exp]
kind = "rlt-experiment"
outs = ["out/m.parquet", "out/g.parquet"]
[stages.exp.params]
robot = "holonomic"
methods = ["rlt", "rlt-nc", "mmp"]
rrt_vertices = [150]
grid_resolutions = [0.4]
demos = 4
demo_vertices = 400
train = 2
splits = 1
iterations = 3
"#;

#[test]
fn a_tiny_experiment_writes_a_row_per_setting_and_the_gradients() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st, common::expect(&[("exp", "ran")]));
    let m = lfdpipe_table::MetricsTable::read(&ws.path("out/m.parquet")).unwrap();
    assert_eq!(m.rows, 3);
    assert_eq!(m.text("method").unwrap(), &["rlt", "rlt-nc", "mmp"]);
    assert_eq!(m.number("budget").unwrap(), &[Some(150.0), Some(150.0), Some(0.4)]);
    for col in ["cost_diff", "initial_cost_diff", "learn_seconds", "w_length", "w_s1_on"] {
        assert!(
            m.number(col).unwrap().iter().all(|x| x.is_some_and(f64::is_finite)),
            "{col}"
        );
    }
    let g = lfdpipe_table::MetricsTable::read(&ws.path("out/g.parquet")).unwrap();
    // 3 settings × (3 iterations − 1) successive pairs.
    assert_eq!(g.rows, 6);
}

#[test]
fn bad_params_are_refused_before_anything_runs() {
    let cases = [
        (
            PIPELINE.replace("\"holonomic\"", "\"unicycle\""),
            "needs robot = \"holonomic\"",
        ),
        (PIPELINE.replace("\"holonomic\"", "\"tank\""), "holonomic and unicycle"),
        (PIPELINE.replace("\"rlt-nc\"", "\"apprenticeship\""), "rlt, rlt-nc, mmp"),
        (PIPELINE.replace("train = 2", "train = 4"), "1 ≤ train < demos"),
        (
            PIPELINE.replace("splits = 1", "splits = 1\nepochs = 3"),
            "unknown param `epochs`",
        ),
        (PIPELINE.replace("[0.4]", "[\"fine\"]"), "`grid_resolutions`"),
    ];
    for (pipeline, needle) in cases {
        let ws = common::Workspace::new(&pipeline);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "`{needle}` not in: {err}");
        assert!(!ws.path("out/m.parquet").exists());
    }
}

/// synth → ingest → rlt → rlt-costmap at a quick size: recordings of 6 ground-truth
/// demonstrations, ingested with their map file; RLT* learns on 4 and is scored on 2.
const DATA_PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "socialnav-holonomic-unknown-weights"
episodes = 6
seed = 3

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"

[stages.learn]
kind = "rlt"
deps = ["out/data"]
outs = ["out/w.parquet", "out/p.parquet", "out/m.parquet"]
[stages.learn.params]
method = "rlt"
robot = "holonomic"
scenario = "unknown-weights"
budget = 600
train = 4
iterations = 30
seed = 1

[stages.costmap]
kind = "rlt-costmap"
deps = ["out/data", "out/w.parquet", "out/p.parquet"]
outs = ["out/costmap.png"]
[stages.costmap.params]
cells = 40
"#;

#[test]
fn rlt_learns_from_ingested_recordings_and_draws_the_cost_map() {
    use lfdpipe_table::MetricsTable;
    let ws = common::Workspace::new(DATA_PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(
        st,
        common::expect(&[("rec", "ran"), ("data", "ran"), ("learn", "ran"), ("costmap", "ran")])
    );
    let m = MetricsTable::read(&ws.path("out/m.parquet")).unwrap();
    assert_eq!(m.rows, 1);
    assert_eq!(m.text("method").unwrap(), &["rlt"]);
    assert_eq!(m.text("scenario").unwrap(), &["unknown-weights"]);
    let (after, before) = (
        m.number("cost_diff").unwrap()[0].unwrap(),
        m.number("initial_cost_diff").unwrap()[0].unwrap(),
    );
    // The learned cost plans the held-out scenes closer to the demonstrations (under the
    // ground truth) than the shortest-path cost it starts from.
    assert!(after < 0.8 * before, "cost_diff {after} vs initial {before}");
    let w = MetricsTable::read(&ws.path("out/w.parquet")).unwrap();
    assert_eq!(w.rows, 8);
    let weight = |name: &str| {
        let i = w.text("feature").unwrap().iter().position(|f| f == name).unwrap();
        w.number("weight").unwrap()[i].unwrap()
    };
    // People matter to the demonstrator: the learner puts weight on passing through them.
    assert!(weight("s1_on") > 0.0);
    let p = MetricsTable::read(&ws.path("out/p.parquet")).unwrap();
    let kinds = p.text("path").unwrap();
    for k in ["demonstrated", "learned", "initial"] {
        assert!(kinds.iter().any(|x| x == k), "{k}");
    }
    let episodes: std::collections::BTreeSet<i64> = p
        .number("episode_index")
        .unwrap()
        .iter()
        .map(|e| e.unwrap() as i64)
        .collect();
    assert_eq!(episodes.len(), 2, "the test split");
    assert!(std::fs::read(ws.path("out/costmap.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
}

#[test]
fn rlt_refuses_bad_params_before_anything_runs() {
    let cases = [
        (
            DATA_PIPELINE.replace("method = \"rlt\"", "method = \"maxent\""),
            "rlt, rlt-nc, mmp",
        ),
        (DATA_PIPELINE.replace("budget = 600", "budget = 0.5"), "param `budget`"),
        (
            DATA_PIPELINE.replace("scenario = \"unknown-weights\"", "scenario = \"crowd\""),
            "param `scenario`",
        ),
        (
            DATA_PIPELINE
                .replace("method = \"rlt\"", "method = \"mmp\"")
                .replace("\"holonomic\"", "\"unicycle\""),
            "needs robot = \"holonomic\"",
        ),
        (DATA_PIPELINE.replace("cells = 40", "cells = 2"), "param `cells`"),
    ];
    for (pipeline, needle) in cases {
        let ws = common::Workspace::new(&pipeline);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "`{needle}` not in: {err}");
        assert!(!ws.path("out/rec").exists());
    }
}
