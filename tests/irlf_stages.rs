//! The IRLF experiment and plot stages through the binary: a tiny run's table has every row
//! it should, the figure is drawn, and bad params are refused before anything runs.

use crate::common;

const PIPELINE: &str = r#"
[stages.exp]
kind = "irlf-experiment"
outs = ["out/m.parquet", "out/claims.json"]
[stages.exp.params]
world = "irlf-gridworld"
scenarios = ["complementary"]
runs = 2
iterations = 3
demos_per_state = 1
discount = 0.9

[stages.fig]
kind = "plot"
deps = ["out/m.parquet"]
outs = ["out/fig.png", "out/fig.svg"]
[stages.fig.params]
y = ["v_d_test", "v_f_test"]
panel = "scenario"
"#;

#[test]
fn a_tiny_experiment_writes_every_row_and_a_figure() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st, common::expect(&[("exp", "ran"), ("fig", "ran")]));
    let m = lfdpipe_table::MetricsTable::read(&ws.path("out/m.parquet")).unwrap();
    // 2 experts × 3 iterations + 3 methods × 2 runs × 3 iterations.
    assert_eq!(m.rows, 6 + 18);
    let method = m.text("method").unwrap();
    let gap = m.number("v_d_gap").unwrap();
    let v_d = m.number("v_d_test").unwrap();
    for i in 0..m.rows {
        if method[i] == "expert-d" {
            assert_eq!(gap[i], Some(0.0), "the expert's own gap is 0");
        }
        assert!(v_d[i].unwrap().is_finite());
    }
    let lambda = m.number("lambda").unwrap();
    for i in 0..m.rows {
        match method[i].as_str() {
            "irlf-annealed" | "irlf" => assert!(lambda[i].is_some()),
            _ => assert!(lambda[i].is_none(), "{}", method[i]),
        }
    }
    let claims: serde_json::Value = serde_json::from_str(&ws.read("out/claims.json")).unwrap();
    let checks = claims["checks"].as_array().unwrap();
    assert_eq!(checks.len(), 4, "{claims}");
    for c in checks {
        assert_eq!(c["runs"], 2, "{c}");
        assert!(
            ["holds", "within noise", "fails"].contains(&c["verdict"].as_str().unwrap()),
            "{c}"
        );
    }
    assert!(claims["all_beyond_noise"].is_boolean());
    assert!(std::fs::read(ws.path("out/fig.png")).unwrap().starts_with(b"\x89PNG"));
    assert!(ws.read("out/fig.svg").contains("<svg"));
}

#[test]
fn bad_params_are_refused_before_anything_runs() {
    let cases = [
        (
            PIPELINE.replace("irlf-gridworld", "gridworld"),
            "irlf-gridworld and factory",
        ),
        (
            PIPELINE.replace("[\"complementary\"]", "[\"sideways\"]"),
            "contrasting, overlapping, complementary",
        ),
        (
            PIPELINE.replace("runs = 2", "runs = 2\nmethods = [\"maxent\"]"),
            "irl, irlf, irlf-annealed",
        ),
        (
            PIPELINE.replace("runs = 2", "runs = 2\nlearning_rate = \"fast\""),
            "`learning_rate`",
        ),
        (
            PIPELINE.replace("runs = 2", "runs = 2\nepochs = 3"),
            "unknown param `epochs`",
        ),
        (
            PIPELINE.replace("y = [\"v_d_test\", \"v_f_test\"]", ""),
            "param `y` is missing",
        ),
        (
            PIPELINE.replace("\"out/fig.png\", \"out/fig.svg\"", "\"out/fig.gif\""),
            ".png or .svg",
        ),
    ];
    for (pipeline, needle) in cases {
        let ws = common::Workspace::new(&pipeline);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needle}: {err}");
        assert!(err.contains(needle), "`{needle}` not in: {err}");
        assert!(!ws.path("out/m.parquet").exists());
    }
    // A column the table does not have fails the plot stage at run time, naming it.
    let ws = common::Workspace::new(&PIPELINE.replace("\"v_f_test\"]", "\"v_x\"]"));
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no column `v_x`") && err.contains("v_d_test"), "{err}");
}
