//! TACO evaluated without a simulator, through the binary, on simulated Nav-World recordings:
//! synth → ingest → taco (TACO filtered, GT-BC Viterbi) → `taco-offline-eval` on held-out
//! episodes and `lfdpipe predict` on the model. A Python peer recomputes the metrics from
//! segments.parquet, the frames' ground truth and the model's files; predict on the training
//! dataset gives the taco stage's own segments; a dataset without ground truth gets null
//! ground-truth metrics; datasets that do not fit the model are refused (exit 2).

use crate::common;
use lfdpipe_table::MetricsTable;

const PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "navworld"
episodes = 12
seed = 3

[stages.held-rec]
kind = "synth"
outs = ["out/held-rec"]
[stages.held-rec.params]
world = "navworld"
episodes = 5
seed = 4

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"

[stages.held]
kind = "ingest"
deps = ["out/held-rec"]
outs = ["out/held"]
[stages.held.params]
map = "out/held-rec/map.toml"

[stages.taco]
kind = "taco"
deps = ["out/data"]
outs = ["out/taco"]
[stages.taco.params]
method = "taco"
epochs = 12
hidden = [16]

[stages.gt]
kind = "taco"
deps = ["out/data"]
outs = ["out/gt"]
[stages.gt.params]
method = "gt-bc"
epochs = 6
hidden = [16]
decode = "viterbi"

[stages.off]
kind = "taco-offline-eval"
deps = ["out/taco", "out/held"]
outs = ["out/off.parquet"]

[stages.off-gt]
kind = "taco-offline-eval"
deps = ["out/gt", "out/held"]
outs = ["out/off-gt.parquet"]

[stages.apply]
kind = "predict"
deps = ["out/taco", "out/held"]
outs = ["out/apply"]
"#;

/// `python3 check_taco_offline.py MODEL DATASET SEGMENTS METRICS`, which must agree.
fn python_agrees(ws: &common::Workspace, model: &str, dataset: &str, segments: &str, metrics: &str) {
    if !common::peers_available("numpy, pyarrow, pandas, safetensors") {
        return;
    }
    let out = std::process::Command::new("python3")
        .arg(common::peer_script("check_taco_offline.py"))
        .args([model, dataset, segments, metrics].map(|p| ws.path(p)))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{model} on {dataset}: {stdout}");
    assert!(
        out.status.success(),
        "{model} on {dataset}: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn all_row(m: &MetricsTable, col: &str) -> Option<f64> {
    m.number(col).unwrap()[0]
}

#[test]
fn offline_metrics_segments_and_refusals() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");

    // The held-out metrics: a row "all", then one per sub-task, in the model's order.
    let m = MetricsTable::read(&ws.path("out/off.parquet")).unwrap();
    assert_eq!(
        m.text("subtask").unwrap(),
        ["all", "landmark_0", "landmark_1", "landmark_2", "landmark_3"]
    );
    assert!(m.text("ground_truth").unwrap().iter().all(|g| g == "subtask_index"));
    assert_eq!(m.text("decode").unwrap()[0], "filtered");
    assert_eq!(
        lfdpipe_table::read_parquet(&ws.path("out/off-gt.parquet"))
            .unwrap()
            .num_rows(),
        5
    );
    let gt = MetricsTable::read(&ws.path("out/off-gt.parquet")).unwrap();
    assert_eq!(gt.text("decode").unwrap()[0], "viterbi", "the model's own decoding");
    for (name, table) in [("taco", &m), ("gt-bc", &gt)] {
        eprintln!(
            "{name} held out: log-likelihood/frame {:?}, action MSE {:?}, alignment {:?}, STOP P {:?} R {:?} F1 {:?}",
            all_row(table, "log_likelihood_per_frame"),
            all_row(table, "action_mse"),
            all_row(table, "alignment_acc"),
            all_row(table, "stop_precision"),
            all_row(table, "stop_recall"),
            all_row(table, "stop_f1"),
        );
        for col in ["alignment_acc", "stop_precision", "stop_recall", "stop_f1"] {
            let v = all_row(table, col).unwrap();
            assert!((0.0..=1.0).contains(&v), "{name} {col} {v}");
        }
    }
    // A sub-task's frames are those decoded to it: they add up to all frames.
    let frames = m.number("frames").unwrap();
    let sum: f64 = frames[1..].iter().map(|f| f.unwrap()).sum();
    assert_eq!(Some(sum), frames[0]);

    // The predict stage wrote the same table next to the held-out segments; the peer agrees.
    let applied = MetricsTable::read(&ws.path("out/apply/metrics.parquet")).unwrap();
    for col in [
        "log_likelihood_per_frame",
        "action_mse",
        "alignment_acc",
        "stop_recall",
        "boundaries_matched",
    ] {
        assert_eq!(applied.number(col).unwrap(), m.number(col).unwrap(), "{col}");
    }
    python_agrees(
        &ws,
        "out/taco",
        "out/held",
        "out/apply/segments.parquet",
        "out/apply/metrics.parquet",
    );
    let out = ws.cmd(&["predict", "out/gt", "out/held", "--out", "out/p-gt", "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (j["model"].as_str(), j["decode"].as_str()),
        (Some("taco"), Some("viterbi")),
        "{j}"
    );
    assert_eq!(j["metrics"]["alignment_acc"].as_f64(), all_row(&gt, "alignment_acc"));
    python_agrees(
        &ws,
        "out/gt",
        "out/held",
        "out/p-gt/segments.parquet",
        "out/p-gt/metrics.parquet",
    );

    same_segments_as_the_taco_stage(&ws);
    without_ground_truth(&ws);
    datasets_that_do_not_fit_are_refused(&ws);
}

/// `lfdpipe predict` on the training dataset: the taco stage's segments, row for row.
fn same_segments_as_the_taco_stage(ws: &common::Workspace) {
    for model in ["taco", "gt"] {
        let dir = format!("out/p-train-{model}");
        let out = ws.cmd(&["predict", &format!("out/{model}"), "out/data", "--out", &dir]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("alignment accuracy"), "{text}");
        let staged = lfdpipe_table::read_parquet(&ws.path(&format!("out/{model}/segments.parquet"))).unwrap();
        let again = lfdpipe_table::read_parquet(&ws.path(&format!("{dir}/segments.parquet"))).unwrap();
        assert_eq!(staged.num_rows(), again.num_rows());
        let all = |t: &lfdpipe_table::ParquetTable| arrow::compute::concat_batches(&t.schema, &t.batches).unwrap();
        assert_eq!(all(&staged), all(&again), "{model}: the same segments");
        assert_eq!(staged.metadata.get("decoder"), again.metadata.get("decoder"));
    }
}

/// Frames without `subtask_index`: segments and the metrics that need no ground truth; the
/// others null, and the output says so.
fn without_ground_truth(ws: &common::Workspace) {
    let map = ws.read("out/held-rec/map.toml");
    let blind: String = map
        .lines()
        .filter(|l| !l.contains("subtask_index"))
        .collect::<Vec<_>>()
        .join("\n");
    assert_ne!(blind.len(), map.trim_end().len(), "the map maps subtask_index");
    ws.write("blind-map.toml", &blind);
    let out = common::ingest(
        &ws.path("out/held-rec"),
        &ws.path("blind"),
        &["--map", &ws.path("blind-map.toml").display().to_string()],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = ws.cmd(&["predict", "out/taco", "blind", "--out", "out/p-blind"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("no ground truth"), "{text}");
    let m = MetricsTable::read(&ws.path("out/p-blind/metrics.parquet")).unwrap();
    assert!(m.text("ground_truth").unwrap().iter().all(|g| g == "none"));
    for col in [
        "alignment_acc",
        "stop_precision",
        "stop_recall",
        "stop_f1",
        "boundaries_true",
        "boundaries_matched",
    ] {
        assert!(
            m.number(col).unwrap().iter().all(Option::is_none),
            "{col}: absent, not 0"
        );
    }
    // Held-out log-likelihood and action errors do not need it: the same as with it.
    let with = MetricsTable::read(&ws.path("out/apply/metrics.parquet")).unwrap();
    for col in [
        "log_likelihood_per_frame",
        "action_mse",
        "boundaries_predicted",
        "frames",
    ] {
        assert_eq!(m.number(col).unwrap(), with.number(col).unwrap(), "{col}");
    }
    python_agrees(
        ws,
        "out/taco",
        "blind",
        "out/p-blind/segments.parquet",
        "out/p-blind/metrics.parquet",
    );
}

/// A dataset whose state size, or sketch sub-tasks, do not fit: refused naming the difference,
/// by `lfdpipe predict` and by the stage under `lfdpipe run` (exit 2), nothing written.
fn datasets_that_do_not_fit_are_refused(ws: &common::Workspace) {
    let map = ws.read("out/held-rec/map.toml");
    let narrow = map.replace(", \"relative[6]\", \"relative[7]\"", "");
    assert_ne!(narrow, map, "the map lists 8 state values");
    ws.write("narrow-map.toml", &narrow);
    let out = common::ingest(
        &ws.path("out/held-rec"),
        &ws.path("narrow"),
        &["--map", &ws.path("narrow-map.toml").display().to_string()],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = ws.cmd(&["predict", "out/taco", "narrow", "--out", "out/p-narrow"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("narrow does not fit the model in out/taco: the model takes 8 state values"),
        "{err}"
    );
    assert!(err.contains("the dataset has 6"), "{err}");
    assert!(!ws.path("out/p-narrow/segments.parquet").exists());

    // The demo fixture's sketches name `reach`, which the Nav-World model has no sub-policy for.
    std::fs::create_dir_all(ws.path("demo")).unwrap();
    for table in ["frames", "episodes"] {
        std::fs::copy(
            format!("{}/fixtures/demo/{table}.parquet", env!("CARGO_MANIFEST_DIR")),
            ws.path(&format!("demo/{table}.parquet")),
        )
        .unwrap();
    }
    ws.set_pipeline(&format!(
        "{PIPELINE}\n[stages.off-demo]\nkind = \"taco-offline-eval\"\ndeps = [\"out/taco\", \"demo\"]\nouts = [\"out/off-demo.parquet\"]\n"
    ));
    let out = ws.cmd(&["run", "--stage", "off-demo"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sub-task(s) reach that the model has no sub-policy for"),
        "{err}"
    );
    assert!(err.contains("landmark_0, landmark_1"), "{err}");
    assert!(!ws.path("out/off-demo.parquet").exists());
}
