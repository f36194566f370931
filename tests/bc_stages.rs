//! The `bc` and `predict` stages and `lfdpipe predict` through the binary, on a dataset written
//! here: a unicycle driven to a goal by a smooth law, with Gaussian noise (σ = 0.05) on the
//! recorded (and executed) actions. The state is (x, y, yaw, gx, gy); the goal in the robot's
//! frame is a second observation column, `observation.goal`, which the law reads. Each model
//! (quick profiles, so the test stays fast in a debug build) must reach a test MSE near the
//! noise floor σ²; the tables have their shapes; `predict` on the training dataset reproduces
//! the stage's test predictions bit for bit; a dataset that differs, an unknown param and an
//! input column the frames lack are refused, naming what is wrong.

use crate::common;

use arrow::array::{AsArray, FixedSizeListArray, Float32Array};
use arrow::datatypes::{DataType, Field, Float32Type, Int64Type};
use lfdpipe_table::{write_episodes, Episode, Frames, Label, MetricsTable};
use std::sync::Arc;

const SIGMA: f64 = 0.05;
const FPS: f64 = 10.0;

/// The expert's law: forward speed and turn rate from the goal in the robot's frame.
fn law(ex: f32, ey: f32) -> [f32; 2] {
    [0.6 * (ex).tanh(), 1.5 * (1.5 * ey).tanh()]
}

/// `episodes` episodes of `len` frames, written as `dir/frames.parquet` + `episodes.parquet`;
/// `state_names` name the state (to write a dataset that differs).
fn write_dataset(dir: &std::path::Path, episodes: usize, len: usize, seed: u64, state_names: [&str; 5], fps: f64) {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut uniform = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let gauss = move |u: &mut dyn FnMut() -> f64| {
        let (a, b) = (u().max(1e-300), u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    };
    let mut frames = Frames {
        fps,
        state_names: state_names.iter().map(|n| n.to_string()).collect(),
        action_names: vec!["v".into(), "w".into()],
        ..Frames::default()
    };
    let mut goal_rel: Vec<f32> = Vec::new();
    let mut eps = Vec::new();
    for e in 0..episodes {
        let (mut x, mut y, mut yaw) = (uniform() * 4.0 - 2.0, uniform() * 4.0 - 2.0, uniform() * 6.0 - 3.0);
        let (gx, gy) = (uniform() * 4.0 - 2.0, uniform() * 4.0 - 2.0);
        let from = frames.len() as i64;
        for k in 0..len {
            let (dx, dy) = (gx - x, gy - y);
            let ex = (yaw.cos() * dx + yaw.sin() * dy) as f32;
            let ey = (-yaw.sin() * dx + yaw.cos() * dy) as f32;
            let [v, w] = law(ex, ey);
            let v = v + (SIGMA * gauss(&mut uniform)) as f32;
            let w = w + (SIGMA * gauss(&mut uniform)) as f32;
            let state = [x as f32, y as f32, yaw as f32, gx as f32, gy as f32];
            frames.push(e as i64, k as i64, (k as f64 * 1e9 / fps) as i64, &state, &[v, w]);
            goal_rel.extend([ex, ey]);
            let dt = 1.0 / FPS;
            x += f64::from(v) * yaw.cos() * dt;
            y += f64::from(v) * yaw.sin() * dt;
            yaw += f64::from(w) * dt;
        }
        eps.push(Episode {
            episode_index: e as i64,
            source: format!("sim_{e}"),
            source_blake3: String::new(),
            label: Label::Success,
            sketch: Vec::new(),
            length: len as i64,
            dataset_from_index: from,
            dataset_to_index: frames.len() as i64,
            t_start_ns: 0,
            t_end_ns: ((len - 1) as f64 * 1e9 / fps) as i64,
        });
    }
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let goal = FixedSizeListArray::try_new(item.clone(), 2, Arc::new(Float32Array::from(goal_rel)), None).unwrap();
    frames.columns.push((
        Field::new("observation.goal", DataType::FixedSizeList(item, 2), false),
        Arc::new(goal),
    ));
    std::fs::create_dir_all(dir).unwrap();
    frames.write(&dir.join("frames.parquet")).unwrap();
    write_episodes(&dir.join("episodes.parquet"), &eps).unwrap();
}

const STATE: [&str; 5] = ["x", "y", "yaw", "gx", "gy"];

fn stage(name: &str, params: &str) -> String {
    format!(
        "\n[stages.{name}]\nkind = \"bc\"\ndeps = [\"data\"]\nouts = [\"out/{name}\"]\n[stages.{name}.params]\n\
         inputs = [\"observation.state\", \"observation.goal\"]\n{params}\n"
    )
}

fn pipeline() -> String {
    [
        stage(
            "gbr",
            "model = \"gbr\"\nhistory = 2\niterations = 150\nmax_depth = 4\nmin_leaf_size = 10",
        ),
        stage(
            "mlp",
            "model = \"mlp\"\nhidden = [16]\nactivation = \"tanh\"\nepochs = 80\nbatch_size = 32\nlearning_rate = 0.01\n\
             early_stopping_patience = 10",
        ),
        stage(
            "lstm",
            "model = \"lstm\"\nhidden = [16]\nepochs = 40\nbatch_size = 4\nbptt = 20\nlearning_rate = 0.01",
        ),
        "\n[stages.apply]\nkind = \"predict\"\ndeps = [\"out/mlp\", \"data\"]\nouts = [\"out/apply\"]\n".to_string(),
    ]
    .concat()
}

fn table(path: &std::path::Path) -> arrow::array::RecordBatch {
    lfdpipe_table::read_parquet(path).unwrap().concat().unwrap()
}

fn texts(b: &arrow::array::RecordBatch, name: &str) -> Vec<String> {
    b.column_by_name(name)
        .unwrap()
        .as_string::<i32>()
        .iter()
        .map(|s| s.unwrap().to_string())
        .collect()
}

fn ints(b: &arrow::array::RecordBatch, name: &str) -> Vec<i64> {
    b.column_by_name(name)
        .unwrap()
        .as_primitive::<Int64Type>()
        .values()
        .to_vec()
}

/// A fixed-size float32 list column, flattened.
fn vectors(b: &arrow::array::RecordBatch, name: &str) -> (usize, Vec<f32>) {
    let list = b.column_by_name(name).unwrap().as_fixed_size_list();
    let values = list.values().as_primitive::<Float32Type>().values().to_vec();
    (list.value_length() as usize, values)
}

fn metric(m: &MetricsTable, split: &str, element: &str, column: &str) -> f64 {
    let (s, e) = (m.text("split").unwrap(), m.text("element").unwrap());
    let row = (0..m.rows).find(|&i| s[i] == split && e[i] == element).unwrap();
    m.number(column).unwrap()[row].unwrap()
}

#[test]
fn each_model_clones_a_noisy_unicycle_and_predict_reproduces_it() {
    let ws = common::Workspace::new(&pipeline());
    let (episodes, len) = (100, 40);
    write_dataset(&ws.path("data"), episodes, len, 1, STATE, FPS);
    let started = std::time::Instant::now();
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    eprintln!("bc stages: {:.1} s", started.elapsed().as_secs_f64());
    let n = episodes * len;
    let sigma2 = SIGMA * SIGMA;
    for (model, bound) in [("gbr", 1.5), ("mlp", 1.5), ("lstm", 1.5)] {
        check_outputs(&ws, model, n, bound * sigma2);
    }
    // features.parquet: the exact un-normalised matrix (history 2: the previous frame first).
    let f = lfdpipe_table::read_parquet(&ws.path("out/gbr/features.parquet")).unwrap();
    let inputs: Vec<String> = serde_json::from_str(&f.metadata["bc.inputs"]).unwrap();
    assert_eq!(inputs.len(), 14);
    assert_eq!(inputs[0], "observation.state[0]@t-1");
    assert_eq!(inputs[13], "observation.goal[1]@t");
    let params: serde_json::Value = serde_json::from_str(&f.metadata["bc.params"]).unwrap();
    assert_eq!(
        (params["model"].as_str(), params["iterations"].as_u64()),
        (Some("gbr"), Some(150))
    );
    let fb = f.concat().unwrap();
    assert_eq!(fb.num_columns(), 3 + 14 + 2);
    let frames = Frames::read(&ws.path("data/frames.parquet")).unwrap();
    let col = |name: &str| {
        fb.column_by_name(name)
            .unwrap()
            .as_primitive::<Float32Type>()
            .values()
            .to_vec()
    };
    let (x5, x7, y1) = (col("x_5"), col("x_7"), col("y_1"));
    for row in [0usize, 1, 61] {
        let prev = if row % len == 0 { row } else { row - 1 };
        assert_eq!(
            x5[row],
            goal(&frames, prev)[0],
            "row {row}: x_5 is the goal's x a frame back"
        );
        assert_eq!(x7[row], frames.state_of(row)[0]);
        assert_eq!(y1[row], frames.action_of(row)[1]);
    }

    check_predict(&ws, n);
    check_refusals(&ws);
}

/// One bc stage's outs: shapes, splits, metrics recomputed, the test MSE under `bound`, the
/// curve, model.json.
fn check_outputs(ws: &common::Workspace, model: &str, n: usize, bound: f64) {
    let sigma2 = SIGMA * SIGMA;
    let dir = ws.path(&format!("out/{model}"));
    let pred = table(&dir.join("predictions.parquet"));
    assert_eq!(pred.num_rows(), n, "{model}: a prediction per frame");
    let split = texts(&pred, "split");
    let episode = ints(&pred, "episode_index");
    assert_eq!(ints(&pred, "frame_index")[..3], [0, 1, 2]);
    // Whole episodes per split: 20 test, 10 validation, 70 train.
    let mut of: std::collections::BTreeMap<i64, &str> = Default::default();
    for (e, s) in episode.iter().zip(&split) {
        assert_eq!(
            *of.entry(*e).or_insert(s),
            s.as_str(),
            "{model}: episode {e} in two splits"
        );
    }
    let count = |w: &str| of.values().filter(|s| **s == w).count();
    assert_eq!(
        (count("train"), count("validation"), count("test")),
        (70, 10, 20),
        "{model}"
    );
    let (w, action) = vectors(&pred, "action");
    let (_, action_pred) = vectors(&pred, "action_pred");
    assert_eq!((w, action.len(), action_pred.len()), (2, 2 * n, 2 * n));
    let m = MetricsTable::read(&dir.join("metrics.parquet")).unwrap();
    assert_eq!(m.rows, 9, "{model}: 3 splits × (v, w, all)");
    for c in ["method", "model", "split", "element", "mse", "mae", "r2", "frames"] {
        assert!(m.names.iter().any(|x| x == c), "{model}: no column {c}");
    }
    assert!(m.text("model").unwrap().iter().all(|x| x == model));
    // The metrics are the predictions' own (recomputed here).
    let test_rows: Vec<usize> = (0..n).filter(|&i| split[i] == "test").collect();
    let mse: f64 = test_rows
        .iter()
        .flat_map(|&i| [2 * i, 2 * i + 1])
        .map(|k| f64::from(action_pred[k] - action[k]).powi(2))
        .sum::<f64>()
        / (2 * test_rows.len()) as f64;
    let reported = metric(&m, "test", "all", "mse");
    assert!((mse - reported).abs() < 1e-9, "{model}: {mse} vs {reported}");
    assert_eq!(metric(&m, "test", "v", "frames") as usize, test_rows.len());
    eprintln!(
        "{model}: test MSE {reported:.5} = {:.2} σ² (v {:.5}, w {:.5}; R² {:.4})",
        reported / sigma2,
        metric(&m, "test", "v", "mse"),
        metric(&m, "test", "w", "mse"),
        metric(&m, "test", "all", "r2")
    );
    assert!(
        reported < bound,
        "{model}: test MSE {reported} against the bound {bound} (σ² = {sigma2})"
    );
    // The learning curve: one row per epoch or iteration run, validation scored.
    let curve = MetricsTable::read(&dir.join("curve.parquet")).unwrap();
    let epochs = curve.number("epoch").unwrap();
    let json: serde_json::Value = serde_json::from_str(&ws.read(&format!("out/{model}/model.json"))).unwrap();
    match model {
        "gbr" => assert_eq!(curve.rows, 150),
        "lstm" => assert_eq!(curve.rows, 40),
        // Early stopping: 10 epochs past the best, or all 80.
        _ => assert!(curve.rows > 10 && curve.rows <= 80, "{}", curve.rows),
    }
    assert_eq!(epochs[0], Some(1.0));
    assert!(curve.number("validation_loss").unwrap().iter().all(Option::is_some));
    let kept = json["kept_epoch"].as_u64().unwrap() as usize;
    let val = metric(&m, "validation", "all", "mse");
    let curve_val = curve.number("validation_loss").unwrap()[kept - 1].unwrap();
    assert!(
        (val - curve_val).abs() < 1e-9,
        "{model}: kept epoch {kept}: {val} vs {curve_val}"
    );
    // model.json: the contract a peer and `predict` read.
    assert_eq!(json["format"], "lfdpipe-bc");
    assert_eq!(json["model"], model);
    assert_eq!(json["state_names"], serde_json::json!(STATE));
    assert_eq!(json["action_names"], serde_json::json!(["v", "w"]));
    assert_eq!(json["fps"], 10.0);
    assert_eq!(json["inputs"][1]["column"], "observation.goal");
    assert_eq!(json["split"]["test"].as_array().unwrap().len(), 20);
    assert_eq!(
        json["normalisation"]["mean"].as_array().unwrap().len(),
        7 * json["history"].as_u64().unwrap() as usize
    );
    let weights = if model == "gbr" {
        "gbr_1.json"
    } else {
        "weights.safetensors"
    };
    assert!(dir.join(weights).is_file(), "{model}: {weights}");
}

/// `lfdpipe predict` on the training dataset: the stage's test predictions, bit for bit.
fn check_predict(ws: &common::Workspace, n: usize) {
    for model in ["gbr", "mlp", "lstm"] {
        let out = ws.cmd(&[
            "predict",
            &format!("out/{model}"),
            "data",
            "--out",
            &format!("out/p-{model}"),
            "--json",
        ]);
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(summary["frames"], n);
        let staged = table(&ws.path(&format!("out/{model}/predictions.parquet")));
        let again = table(&ws.path(&format!("out/p-{model}/predictions.parquet")));
        assert!(texts(&again, "split").iter().all(|s| s == "all"));
        let split = texts(&staged, "split");
        let (_, a) = vectors(&staged, "action_pred");
        let (_, b) = vectors(&again, "action_pred");
        // Every row, the test rows among them.
        assert!(split.iter().filter(|s| *s == "test").count() > 0);
        assert_eq!((a.len(), b.len()), (2 * n, 2 * n));
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x.to_bits(), y.to_bits(), "{model}: row {} ({})", k / 2, split[k / 2]);
        }
        let m = MetricsTable::read(&ws.path(&format!("out/p-{model}/metrics.parquet"))).unwrap();
        assert_eq!(m.rows, 3);
    }
    // The predict stage wrote the same as the command.
    let (_, a) = vectors(&table(&ws.path("out/apply/predictions.parquet")), "action_pred");
    let (_, b) = vectors(&table(&ws.path("out/p-mlp/predictions.parquet")), "action_pred");
    assert_eq!(a, b);
}

/// A dataset that differs, or a directory that is no model, is refused (exit 2), naming why.
fn check_refusals(ws: &common::Workspace) {
    let mut renamed = STATE;
    renamed[2] = "theta";
    write_dataset(&ws.path("other"), 3, 20, 2, renamed, FPS);
    let out = ws.cmd(&["predict", "out/mlp", "other", "--out", "out/p-other"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("state names differ: model has [x, y, yaw, gx, gy], dataset has [x, y, theta, gx, gy]"),
        "{err}"
    );
    assert!(!ws.path("out/p-other/predictions.parquet").exists());
    write_dataset(&ws.path("fast"), 3, 20, 2, STATE, 20.0);
    let out = ws.cmd(&["predict", "out/gbr", "fast", "--out", "out/p-fast"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("fps differs: model was trained at 10 fps, dataset has 20 fps"),
        "{err}"
    );
    let out = ws.cmd(&["predict", "data", "data", "--out", "out/p-none"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("model.json: not found"));
}

/// `observation.goal` of frame `row`.
fn goal(frames: &Frames, row: usize) -> [f32; 2] {
    let list = frames.column("observation.goal").unwrap().as_fixed_size_list();
    let v = list.values().as_primitive::<Float32Type>();
    [v.value(2 * row), v.value(2 * row + 1)]
}

#[test]
fn bad_params_and_missing_columns_are_refused() {
    // Refused before anything runs (exit 2), naming the param.
    let cases = [
        ("model = \"svm\"", "param `model` must be \"gbr\", \"mlp\" or \"lstm\""),
        ("model = \"mlp\"\nlayers = 2", "unknown param `layers`"),
        (
            "model = \"gbr\"\nbptt = 5",
            "param `bptt` does not apply to model = \"gbr\"",
        ),
        ("model = \"mlp\"\nhistory = 0", "param `history`"),
        (
            "model = \"mlp\"\ninputs = [\"action\"]",
            "`action` is a key or the target",
        ),
        ("model = \"mlp\"\ntest_fraction = 1.0", "param `test_fraction`"),
        ("model = \"lstm\"\nhidden = [0]", "param `hidden`"),
        ("model = \"mlp\"\nepochs = 0", "param `epochs`"),
        (
            "model = \"gbr\"\ntest_episodes = [1]\ntest_fraction = 0.3",
            "param `test_fraction` cannot be given",
        ),
    ];
    for (params, expected) in cases {
        let ws = common::Workspace::new(&format!(
            "[stages.t]\nkind = \"bc\"\ndeps = [\"data\"]\nouts = [\"out/t\"]\n[stages.t.params]\n{params}\n"
        ));
        std::fs::create_dir_all(ws.path("data")).unwrap();
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{params}: {err}");
        assert!(err.contains(expected), "{params}: {err}");
    }
    // An input column the frames lack, and an episode list naming an episode there is not, are
    // refused when the stage reads the dataset (exit 2: the pipeline must change), naming the
    // column and what there is; nothing is written.
    for (params, expected) in [
        (
            "model = \"mlp\"\ninputs = [\"observation.state\", \"observation.velocity\"]",
            "input column `observation.velocity`: the frames have no such column; inputs (param `inputs`) can be: observation.state, observation.goal",
        ),
        ("model = \"gbr\"\ntest_episodes = [7]", "param `test_episodes`: the dataset has no episode 7"),
    ] {
        let ws = common::Workspace::new(&format!(
            "[stages.t]\nkind = \"bc\"\ndeps = [\"data\"]\nouts = [\"out/t\"]\n[stages.t.params]\n{params}\n"
        ));
        write_dataset(&ws.path("data"), 3, 10, 3, STATE, FPS);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(expected), "{err}");
        assert!(!ws.path("out/t/model.json").exists());
    }
}
