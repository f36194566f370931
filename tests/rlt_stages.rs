//! The RLT* experiment stage through the binary: a tiny run (4 demonstrations, one split,
//! small trees) writes a row per (method, budget) and the gradient inner products, and bad
//! params are refused before anything runs.

mod common;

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
    let m = lfdpipe::table::metrics::MetricsTable::read(&ws.path("out/m.parquet")).unwrap();
    assert_eq!(m.rows, 3);
    assert_eq!(m.text("method").unwrap(), &["rlt", "rlt-nc", "mmp"]);
    assert_eq!(m.number("budget").unwrap(), &[Some(150.0), Some(150.0), Some(0.4)]);
    for col in ["cost_diff", "initial_cost_diff", "learn_seconds", "w_length", "w_s1_on"] {
        assert!(
            m.number(col).unwrap().iter().all(|x| x.is_some_and(f64::is_finite)),
            "{col}"
        );
    }
    let g = lfdpipe::table::metrics::MetricsTable::read(&ws.path("out/g.parquet")).unwrap();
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
