//! The `gbr` stage through the binary on a small simulated group task (synth social-group →
//! ingest → gbr), checked by a second opinion: scikit-learn's HistGradientBoostingRegressor and
//! LightGBM refit on the exported gbr_features.parquet with the same depth, iterations, learning
//! rate, leaf size and L2, and our test MSE must be within 5 % of theirs
//! (tests/peers/check_gbr.py). Also: the metrics and predictions have their rows, the saved
//! models reproduce the predictions, a rerun is byte-identical, and bad params are refused.

use crate::common;

use lfdpipe_algo::gbr::{Features, Regressor};
use lfdpipe_table::GbrFeatures;
use lfdpipe_table::MetricsTable;
use std::path::Path;
use std::process::Command;

const PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "social-group"
episodes = 16
seed = 5
format = "mcap"

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"

[stages.gbr]
kind = "gbr"
deps = ["out/data"]
outs = ["out/gbr"]
[stages.gbr.params]
task = "group"
iterations = 60
learning_rate = 0.1
max_depth = 4
min_leaf_size = 20
split_seed = 1
"#;

fn number(t: &MetricsTable, col: &str, method: &str, split: &str) -> f64 {
    let methods = t.text("method").unwrap();
    let splits = t.text("split").unwrap();
    let i = (0..t.rows)
        .find(|&i| methods[i] == method && splits[i] == split)
        .unwrap_or_else(|| panic!("no {method} {split} row"));
    t.number(col).unwrap()[i].unwrap()
}

#[test]
fn gbr_stage_matches_sklearn_and_lightgbm() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, statuses, json) = ws.run(&[]);
    assert_eq!(code, 0, "{json}");
    assert_eq!(statuses.get("gbr").map(String::as_str), Some("ran"), "{json}");
    let out = ws.path("out/gbr");

    let metrics = MetricsTable::read(&out.join("metrics.parquet")).unwrap();
    assert_eq!(metrics.rows, 4, "gbr and hard-coded, train and test");
    assert!(metrics.text("task").unwrap().iter().all(|t| t == "group"));
    let ours = number(&metrics, "mse", "gbr", "test");
    let hard = number(&metrics, "mse", "hard-coded", "test");
    assert!(
        number(&metrics, "mse", "gbr", "train") < ours,
        "train MSE below test MSE"
    );
    assert!(
        ours < hard,
        "GBR ({ours}) learns the expert better than the hard-coded rule ({hard})"
    );

    // The saved models, reloaded, give the predictions the stage wrote, on the matrix it wrote.
    let features = GbrFeatures::read(&out.join("gbr_features.parquet")).unwrap();
    assert_eq!(features.x[0].len(), 120, "K = 4 × 6 features × T = 5");
    assert!(features.split.iter().any(|s| s == "test") && features.split.iter().any(|s| s == "train"));
    let x = Features::from_rows(&features.x).unwrap();
    let model = Regressor::from_json(&ws.read("out/gbr/model_v.json")).unwrap();
    let predictions = lfdpipe_table::read_parquet(&out.join("predictions.parquet")).unwrap();
    assert_eq!(predictions.num_rows(), features.x.len());
    let batch = predictions.concat().unwrap();
    let v_pred: Vec<f64> =
        arrow::array::AsArray::as_primitive::<arrow::datatypes::Float64Type>(batch.column_by_name("v_pred").unwrap())
            .values()
            .to_vec();
    assert_eq!(model.predict(&x), v_pred);

    // Deterministic: a forced rerun writes the same bytes.
    let before: Vec<Vec<u8>> = [
        "model_v.json",
        "model_w.json",
        "gbr_features.parquet",
        "metrics.parquet",
    ]
    .iter()
    .map(|f| std::fs::read(out.join(f)).unwrap())
    .collect();
    let (code, _, json) = ws.run(&["--force", "--stage", "gbr"]);
    assert_eq!(code, 0, "{json}");
    for (f, b) in [
        "model_v.json",
        "model_w.json",
        "gbr_features.parquet",
        "metrics.parquet",
    ]
    .iter()
    .zip(before)
    {
        assert_eq!(std::fs::read(out.join(f)).unwrap(), b, "{f} differs on a rerun");
    }

    if !common::peers_available("sklearn, lightgbm, pyarrow") {
        eprintln!("skipping the GBR peer check: python3 lacks scikit-learn or lightgbm (pip install -r tests/peers/requirements.txt)");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_gbr.py");
    let run = Command::new("python3")
        .arg(script)
        .arg(out.join("gbr_features.parquet"))
        .output()
        .expect("run python3");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let peers: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    for peer in ["sklearn-hist", "lightgbm"] {
        let theirs = peers[peer]["mse"].as_f64().unwrap();
        let ratio = ours / theirs;
        eprintln!("GBR test MSE {ours:.5}, {peer} {theirs:.5}, ratio {ratio:.3}");
        assert!(
            (ratio - 1.0).abs() <= 0.05,
            "test MSE {ours} is not within 5 % of {peer}'s {theirs}"
        );
    }
}

#[test]
fn bad_params_are_refused_up_front() {
    for (param, value, message) in [
        ("max_depth", "0", "max_depth"),
        ("subsample", "2.0", "subsample"),
        ("learning_rate", "-1", "learning_rate"),
        ("k", "0", "`k`"),
        ("test_fraction", "1.0", "test_fraction"),
        ("depth", "3", "unknown param `depth`"),
    ] {
        // Replace the param's line where the pipeline sets it, else add it.
        let pipeline: String = PIPELINE
            .lines()
            .filter(|l| !l.starts_with(&format!("{param} = ")))
            .map(|l| match l {
                "[stages.gbr.params]" => format!("{l}\n{param} = {value}\n"),
                _ => format!("{l}\n"),
            })
            .collect();
        let ws = common::Workspace::new(&pipeline);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(message), "{param}: {err}");
        assert!(
            !ws.path("out/rec").exists(),
            "{param}: nothing runs when a stage's params are bad"
        );
    }
}
