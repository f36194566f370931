//! Behaviour cloning on a lab's own recordings (issue 23): demonstrations of a known controller
//! (a unicycle driven to a goal, Gaussian noise σ on its commands) recorded by rosbags as a
//! robot would (tests/peers/unicycle_bags.py: /odom, /tf, /goal, /cmd_vel, episode markers and
//! outcomes; one ROS 1 bag per episode, and one ROS 2 bag folder holding them all).
//!
//! Now: `ingest --map` of both, with map.toml (state: the goal in the robot's frame, by a TF
//! lookup) and map_world.toml (state: the odometry pose and the goal), gives exactly the frames
//! the script says the controller saw and commanded (count, times, state, action, labels), the
//! same for ROS 1 and ROS 2; and the case is learnable: LightGBM and scikit-learn get within
//! 1.5 σ² on a features.parquet made by hand in the stage's layout.
//!
//! With the `bc` stage: each model (gbr, mlp, lstm) learns the
//! controller to within its noise (test MSE ≤ 1.5 σ², and no lower than the noise itself could
//! allow: a leak of the targets into the inputs would show), its out directory keeps the
//! contract (model.json, predictions, metrics, features), `lfdpipe predict` gives the stage's
//! predictions again, and the gbr model's test MSE is within 5 % of LightGBM's and scikit-learn's
//! refit on its own feature matrix (tests/peers/check_bc.py).

use crate::common;

use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Field, Float32Type, Float64Type, Int64Type};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

/// The noise on the expert's commands (the script's SIGMA; checked against its truth.json).
const SIGMA: f64 = 0.05;

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers").join(name)
}

/// `unicycle_bags.py write DIR …`: the recordings, map files and truth.json; its summary line.
fn write_recordings(dir: &Path, episodes: usize, storage: &str, extra: &[&str]) -> Value {
    let out = Command::new("python3")
        .arg(script("unicycle_bags.py"))
        .arg("write")
        .arg(dir)
        .args(["--episodes", &episodes.to_string(), "--storage", storage])
        .args(extra)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "unicycle_bags.py write failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script's summary is JSON")
}

/// `lfdpipe ingest INPUT --map MAP --out OUT --json`, which must succeed; its report.
fn ingest_map(input: &Path, map: &Path, out: &Path) -> Value {
    let run = common::ingest(input, out, &["--map", map.to_str().unwrap(), "--json"]);
    assert!(
        run.status.success(),
        "ingest {} --map {}: {}",
        input.display(),
        map.display(),
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_slice(&run.stdout).expect("ingest --json prints JSON")
}

fn close(got: f32, want: f64) -> bool {
    // f32 rounding of a float64 value (and of one product or sum before it).
    (f64::from(got) - want).abs() <= 2e-7 * want.abs().max(1.0)
}

fn wrapped(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The frames of `out` against the truth (`state_key`: "state" for map.toml, "state_world" for
/// map_world.toml), row by row.
fn check_frames(what: &str, out: &Path, truth: &Value, state_key: &str) -> lfdpipe_table::Frames {
    let frames = lfdpipe_table::Frames::read(&out.join("frames.parquet")).unwrap();
    let episodes = lfdpipe_table::read_episodes(&out.join("episodes.parquet")).unwrap();
    let names = |k: &str| -> Vec<String> {
        truth[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect()
    };
    let state_names = names(if state_key == "state" {
        "state_names"
    } else {
        "state_world_names"
    });
    assert_eq!(frames.state_names, state_names, "{what}");
    assert_eq!(frames.action_names, names("action_names"), "{what}");
    assert_eq!(frames.fps, truth["fps"].as_f64().unwrap(), "{what}");
    let want = truth["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), want.len(), "{what}: episodes");
    let mut row = 0;
    for (k, (e, w)) in episodes.iter().zip(want).enumerate() {
        let t_ns = w["t_ns"].as_array().unwrap();
        assert_eq!(e.episode_index, k as i64, "{what}");
        assert_eq!(e.length as usize, t_ns.len(), "{what}: episode {k}'s length");
        assert_eq!(e.dataset_from_index as usize, row, "{what}: episode {k}");
        assert_eq!(
            e.label,
            lfdpipe_table::Label::parse(w["label"].as_str().unwrap()).unwrap(),
            "{what}: episode {k}'s label"
        );
        for (j, t) in t_ns.iter().enumerate() {
            let at = format!("{what}: episode {k} frame {j}");
            assert_eq!(frames.episode_index[row], k as i64, "{at}");
            assert_eq!(frames.frame_index[row], j as i64, "{at}");
            assert_eq!(frames.t_ns[row], t.as_i64().unwrap(), "{at}: t_ns");
            let state: Vec<f64> = w[state_key][j]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let got = frames.state_of(row);
            assert_eq!(got.len(), state.len(), "{at}");
            for (i, (&g, &s)) in got.iter().zip(&state).enumerate() {
                // The yaw of map_world.toml (element 2) is compared as an angle: ±π are one.
                let ok = if state_key == "state_world" && i == 2 {
                    wrapped(f64::from(g) - s).abs() <= 4e-7
                } else {
                    close(g, s)
                };
                assert!(ok, "{at}: {}[{i}] = {g}, the controller saw {s}", frames.state_names[i]);
            }
            for (i, &g) in frames.action_of(row).iter().enumerate() {
                let a = w["action"][j][i].as_f64().unwrap();
                assert!(close(g, a), "{at}: action[{i}] = {g}, the controller commanded {a}");
            }
            row += 1;
        }
    }
    assert_eq!(row, frames.len(), "{what}: no frames beyond the controller's ticks");
    frames
}

#[test]
fn unicycle_recordings_ingest_to_the_frames_the_controller_saw_ros1_and_ros2() {
    if !common::peers_available("rosbags, numpy") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    const EPISODES: usize = 12;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let summary = write_recordings(d, EPISODES, "sqlite3", &[]);
    let truth: Value = serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["sigma"].as_f64(), Some(SIGMA), "the script's noise is the test's");
    let frames_total = summary["frames"].as_u64().unwrap();
    assert_eq!(frames_total, truth["frames"].as_u64().unwrap());
    assert!(frames_total >= 30 * EPISODES as u64, "{summary}");
    let commands = summary["messages"]["/cmd_vel"].as_u64().unwrap();
    assert_eq!(commands, frames_total, "one frame per command: {summary}");
    let labels: BTreeMap<String, u64> =
        truth["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .fold(BTreeMap::new(), |mut m, e| {
                *m.entry(e["label"].as_str().unwrap().to_string()).or_default() += 1;
                m
            });

    for (map, state_key) in [("map.toml", "state"), ("map_world.toml", "state_world")] {
        let mut both = Vec::new();
        for variant in ["ros1", "ros2"] {
            let what = format!("{variant} --map {map}");
            let out = d.join(format!("out_{variant}_{map}"));
            let report = ingest_map(&d.join(variant), &d.join(map), &out);
            let recordings = if variant == "ros1" { EPISODES } else { 1 };
            assert_eq!(report["recordings"], recordings, "{what}: {report}");
            assert_eq!(report["episodes"], EPISODES, "{what}: {report}");
            assert_eq!(report["frames"], frames_total, "{what}: {report}");
            assert_eq!(report["dropped_frames"], 0, "{what}: {report}");
            assert_eq!(report["warnings"].as_array().map(Vec::len), Some(0), "{what}: {report}");
            for (label, n) in &labels {
                assert_eq!(report["labels"][label], *n, "{what}: {report}");
            }
            let cmd = report["topics"]
                .as_array()
                .unwrap()
                .iter()
                .find(|t| t["topic"] == "/cmd_vel")
                .unwrap_or_else(|| panic!("{what}: no /cmd_vel in {report}"));
            assert_eq!(cmd["samples"], commands, "{what}: every command is a frame's: {report}");
            both.push(check_frames(&what, &out, &truth, state_key));
        }
        let (a, b) = (&both[0], &both[1]);
        assert_eq!(a.episode_index, b.episode_index, "{map}: ROS 1 and ROS 2");
        assert_eq!(a.frame_index, b.frame_index, "{map}: ROS 1 and ROS 2");
        assert_eq!(a.t_ns, b.t_ns, "{map}: ROS 1 and ROS 2");
        assert_eq!(a.state, b.state, "{map}: ROS 1 and ROS 2, bit for bit");
        assert_eq!(a.action, b.action, "{map}: ROS 1 and ROS 2, bit for bit");
        eprintln!(
            "{map}: {} frames in {EPISODES} episodes, ROS 1 (one bag per episode) and ROS 2 (sqlite3, episode markers) identical",
            a.len()
        );
    }
}

/// Episodes of the bc check: enough that every model can get within 1.5 σ² (LightGBM at the
/// gbr params below: 1.67 σ² with 60 episodes, 1.18 σ² with 100, 1.10 σ² with 200).
const BC_EPISODES: usize = 100;

/// The premise of the bc check, before the stage exists: at BC_EPISODES and the gbr params of
/// BC_PIPELINE, LightGBM and scikit-learn (tests/peers/check_bc.py) get within 1.5 σ² on a
/// features.parquet made by hand in the stage's layout (unicycle_bags.py features), and no lower
/// than the noise on the test frames (the metrics' "oracle": the controller without its noise).
#[test]
fn the_bc_test_case_is_learnable_to_within_its_noise_by_lightgbm_and_sklearn() {
    if !common::peers_available("rosbags, numpy, pyarrow, sklearn, lightgbm") {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_recordings(d, BC_EPISODES, "mcap", &["--no-ros1"]);
    ingest_map(&d.join("ros2"), &d.join("map.toml"), &d.join("data"));
    let run = Command::new("python3")
        .arg(script("unicycle_bags.py"))
        .arg("features")
        .arg(d.join("data"))
        .arg(d.join("bc"))
        .args([
            "--model",
            "gbr",
            "--history",
            "1",
            "--test-fraction",
            "0.2",
            "--validation-fraction",
            "0.1",
        ])
        .args([
            "--seed",
            "1",
            "--iterations",
            "200",
            "--learning-rate",
            "0.1",
            "--max-depth",
            "6",
        ])
        .args(["--min-leaf-size", "20"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "features: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let run = Command::new("python3")
        .arg(script("check_bc.py"))
        .arg(d.join("bc"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "check_bc.py: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let peers: Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(peers["ours_model"], "oracle", "{peers}");
    assert_eq!(peers["ours_test_frames"], peers["test_rows"], "{peers}");
    let noise = peers["ours_test_mse"].as_f64().unwrap();
    let sigma2 = SIGMA * SIGMA;
    for peer in ["lightgbm", "sklearn"] {
        let mse = peers[format!("{peer}_test_mse")].as_f64().unwrap();
        eprintln!(
            "{peer}: test MSE {mse:.5} = {:.3} σ² (noise on the test frames {noise:.5} = {:.3} σ²)",
            mse / sigma2,
            noise / sigma2
        );
        assert!(mse <= 1.5 * sigma2, "{peer}: {mse} > 1.5 σ²: {peers}");
        assert!(mse >= 0.9 * noise, "{peer}: {mse} is below the noise {noise}: {peers}");
    }
}

// ---------------------------------------------------------------------------------------------
// The bc stage (issue 23), against its out-directory contract.
// ---------------------------------------------------------------------------------------------

/// The pipeline: ingest the ROS 2 bag with map.toml, then one bc stage per model (params as
/// `lfdpipe kinds bc` documents them).
const BC_PIPELINE: &str = include_str!("peers/bc_pipeline.toml");

fn column<'a>(b: &'a RecordBatch, name: &str, file: &str) -> &'a Arc<dyn Array> {
    b.column_by_name(name).unwrap_or_else(|| {
        panic!(
            "{file} has no column `{name}` (columns: {:?})",
            b.schema().fields().iter().map(|f| f.name()).collect::<Vec<_>>()
        )
    })
}

fn strings(b: &RecordBatch, name: &str, file: &str) -> Vec<String> {
    let a = arrow::compute::cast(column(b, name, file), &DataType::Utf8).unwrap();
    a.as_string::<i32>()
        .iter()
        .map(|s| s.unwrap_or("").to_string())
        .collect()
}

fn ints(b: &RecordBatch, name: &str, file: &str) -> Vec<i64> {
    let a = arrow::compute::cast(column(b, name, file), &DataType::Int64).unwrap();
    a.as_primitive::<Int64Type>().values().to_vec()
}

fn floats(b: &RecordBatch, name: &str, file: &str) -> Vec<f64> {
    let a = arrow::compute::cast(column(b, name, file), &DataType::Float64).unwrap();
    a.as_primitive::<Float64Type>().values().to_vec()
}

fn vectors(b: &RecordBatch, name: &str, file: &str) -> Vec<Vec<f32>> {
    let want = DataType::List(Arc::new(Field::new("item", DataType::Float32, true)));
    let a = arrow::compute::cast(column(b, name, file), &want).unwrap();
    let l = a.as_list::<i32>();
    (0..l.len())
        .map(|i| l.value(i).as_primitive::<Float32Type>().values().to_vec())
        .collect()
}

fn read(path: &Path) -> (RecordBatch, BTreeMap<String, String>) {
    let t = lfdpipe_table::read_parquet(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (t.concat().unwrap(), t.metadata.clone())
}

/// model.json's episode lists per split: `{"split": {"train": [..], "validation": [..], ..}}`.
fn split_episodes(model: &Value) -> BTreeMap<String, BTreeSet<i64>> {
    let list = |v: &Value| -> BTreeSet<i64> { v.as_array().unwrap().iter().map(|e| e.as_i64().unwrap()).collect() };
    let mut out = BTreeMap::new();
    for s in ["train", "validation", "test"] {
        let v = model
            .get("split")
            .and_then(|x| x.get(s))
            .unwrap_or_else(|| panic!("model.json has no episode list for `{s}`: {model}"));
        out.insert(s.to_string(), list(v));
    }
    out
}

/// One model's out directory against the contract and the truth; returns its test MSE.
#[allow(clippy::too_many_lines)] // one pass over the four files of the contract
fn check_bc_out(name: &str, out: &Path, data: &lfdpipe_table::Frames, truth: &Value) -> f64 {
    // model.json
    let model: Value = serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(model["format"], "lfdpipe-bc", "{name}: {model}");
    assert_eq!(model["fps"].as_f64(), Some(data.fps), "{name}");
    let names = |k: &str| -> Vec<String> {
        model[k]
            .as_array()
            .unwrap_or_else(|| panic!("{name}: model.json has no {k}"))
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names("state_names"), data.state_names, "{name}");
    assert_eq!(names("action_names"), data.action_names, "{name}");
    let splits = split_episodes(&model);
    let all: BTreeSet<i64> = data.episode_index.iter().copied().collect();
    let mut seen = BTreeSet::new();
    for (s, eps) in &splits {
        assert!(!eps.is_empty(), "{name}: no {s} episodes");
        assert!(
            eps.iter().all(|e| seen.insert(*e)),
            "{name}: {s} shares episodes with another split"
        );
    }
    assert_eq!(seen, all, "{name}: the splits cover the dataset's episodes");
    let split_of = |e: i64| {
        splits
            .iter()
            .find(|(_, v)| v.contains(&e))
            .map(|(s, _)| s.as_str())
            .unwrap()
    };

    // predictions.parquet: the recorded action of every row, and its split by episode.
    let file = "predictions.parquet";
    let (p, _) = read(&out.join(file));
    let (p_split, p_ep, p_fi) = (
        strings(&p, "split", file),
        ints(&p, "episode_index", file),
        ints(&p, "frame_index", file),
    );
    let (p_action, p_pred) = (vectors(&p, "action", file), vectors(&p, "action_pred", file));
    let row_of: BTreeMap<(i64, i64), usize> = (0..data.len())
        .map(|r| ((data.episode_index[r], data.frame_index[r]), r))
        .collect();
    let clean_of = |e: i64, f: i64| -> Vec<f64> {
        truth["episodes"][e as usize]["clean_action"][f as usize]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (mut sq, mut oracle, mut n) = (0.0, 0.0, 0usize);
    for i in 0..p.num_rows() {
        let r = *row_of
            .get(&(p_ep[i], p_fi[i]))
            .unwrap_or_else(|| panic!("{name}: prediction row {i} is no frame of the dataset"));
        assert_eq!(
            p_action[i],
            data.action_of(r),
            "{name}: row {i}'s action is the recorded one"
        );
        assert_eq!(
            p_split[i],
            split_of(p_ep[i]),
            "{name}: row {i}'s split is its episode's"
        );
        assert_eq!(p_pred[i].len(), data.action_names.len(), "{name}");
        if p_split[i] == "test" {
            let clean = clean_of(p_ep[i], p_fi[i]);
            for j in 0..p_pred[i].len() {
                let a = f64::from(p_action[i][j]);
                sq += (f64::from(p_pred[i][j]) - a).powi(2);
                oracle += (clean[j] - a).powi(2);
                n += 1;
            }
        }
    }
    assert!(n > 0, "{name}: no test rows in predictions.parquet");
    let (recomputed, oracle) = (sq / n as f64, oracle / n as f64);

    // metrics.parquet: our recomputation from the predictions, and the threshold.
    let file = "metrics.parquet";
    let (m, _) = read(&out.join(file));
    let (m_model, m_split, m_elem) = (
        strings(&m, "model", file),
        strings(&m, "split", file),
        strings(&m, "element", file),
    );
    let (m_mse, m_frames) = (floats(&m, "mse", file), ints(&m, "frames", file));
    for col in ["mae", "r2"] {
        floats(&m, col, file);
    }
    let at = |split: &str, element: &str| {
        (0..m.num_rows())
            .find(|&i| m_split[i] == split && m_elem[i] == element)
            .unwrap_or_else(|| panic!("{name}: metrics.parquet has no {split}/{element} row"))
    };
    let test = at("test", "all");
    assert_eq!(m_model[test], name, "{name}: metrics' model");
    for e in &data.action_names {
        at("test", e);
    }
    let mse = m_mse[test];
    assert_eq!(
        m_frames[test] as usize * data.action_names.len(),
        n,
        "{name}: test frames"
    );
    assert!(
        (mse - recomputed).abs() <= 1e-5 * recomputed,
        "{name}: metrics' test MSE {mse} is not the predictions' {recomputed}"
    );
    let sigma2 = SIGMA * SIGMA;
    eprintln!(
        "bc {name}: test MSE {mse:.5} = {:.3} σ² (the noise on these frames: {oracle:.5} = {:.3} σ²)",
        mse / sigma2,
        oracle / sigma2
    );
    assert!(
        mse <= 1.5 * sigma2,
        "{name}: test MSE {mse} is above 1.5 σ² = {}",
        1.5 * sigma2
    );
    assert!(
        mse >= 0.9 * oracle,
        "{name}: test MSE {mse} is below the noise on the test frames ({oracle}): do the targets leak into the inputs?"
    );

    // features.parquet: the targets are the recorded actions, the params are the stage's.
    let file = "features.parquet";
    let (f, meta) = read(&out.join(file));
    let params: Value = serde_json::from_str(meta.get("bc.params").expect("features.parquet has bc.params")).unwrap();
    assert_eq!(params["model"], name, "{name}: bc.params {params}");
    assert!(
        meta.contains_key("bc.inputs"),
        "{name}: features.parquet has no bc.inputs"
    );
    let (f_ep, f_fi, f_split) = (
        ints(&f, "episode_index", file),
        ints(&f, "frame_index", file),
        strings(&f, "split", file),
    );
    let ys: Vec<Vec<f64>> = (0..data.action_names.len())
        .map(|j| floats(&f, &format!("y_{j}"), file))
        .collect();
    let xs = f
        .schema()
        .fields()
        .iter()
        .filter(|c| c.name().starts_with("x_"))
        .count();
    let history = params["history"].as_u64().unwrap() as usize;
    assert!(
        xs >= history * data.state_names.len(),
        "{name}: {xs} inputs for a history of {history}"
    );
    for i in 0..f.num_rows() {
        let r = row_of[&(f_ep[i], f_fi[i])];
        assert_eq!(f_split[i], split_of(f_ep[i]), "{name}: features row {i}");
        for (j, y) in ys.iter().enumerate() {
            assert_eq!(y[i] as f32, data.action_of(r)[j], "{name}: features row {i}'s y_{j}");
        }
    }
    mse
}

fn bc_is_a_kind() -> bool {
    let out = Command::new(common::bin()).args(["kinds", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    v["kinds"].as_array().unwrap().iter().any(|k| k["kind"] == "bc")
}

#[test]
fn bc_stage_clones_the_unicycle_controller_to_within_its_noise() {
    assert!(
        bc_is_a_kind(),
        "`lfdpipe kinds` lists no `bc`: this test needs the bc stage of issue 23 (and `lfdpipe predict`), which is not in this build"
    );
    assert!(
        common::peers_available("rosbags, numpy, pyarrow, sklearn, lightgbm"),
        "the bc check needs its peers: pip install -r tests/peers/requirements.txt"
    );
    let ws = common::Workspace::new(BC_PIPELINE);
    write_recordings(&ws.path("bags"), BC_EPISODES, "mcap", &["--no-ros1"]);
    let truth: Value = serde_json::from_str(&ws.read("bags/truth.json")).unwrap();
    let (code, statuses, json) = ws.run(&[]);
    assert_eq!(code, 0, "{json}");
    for s in ["data", "gbr", "mlp", "lstm"] {
        assert_eq!(statuses.get(s).map(String::as_str), Some("ran"), "{json}");
    }
    let data = lfdpipe_table::Frames::read(&ws.path("data/frames.parquet")).unwrap();
    assert_eq!(data.len() as u64, truth["frames"].as_u64().unwrap());
    let mut mse = BTreeMap::new();
    for name in ["gbr", "mlp", "lstm"] {
        mse.insert(
            name,
            check_bc_out(name, &ws.path(&format!("out/{name}")), &data, &truth),
        );
    }

    // `lfdpipe predict` with the saved model gives the stage's predictions again.
    let out = ws.cmd(&["predict", "out/gbr", "data", "--out", "predicted"]);
    assert!(
        out.status.success(),
        "predict: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = "predictions.parquet";
    let (stage, _) = read(&ws.path("out/gbr/predictions.parquet"));
    let (again, _) = read(&ws.path("predicted/predictions.parquet"));
    let key = |b: &RecordBatch| -> BTreeMap<(i64, i64), Vec<f32>> {
        let (e, f, p) = (
            ints(b, "episode_index", file),
            ints(b, "frame_index", file),
            vectors(b, "action_pred", file),
        );
        (0..b.num_rows()).map(|i| ((e[i], f[i]), p[i].clone())).collect()
    };
    let (stage, again) = (key(&stage), key(&again));
    for (k, p) in &stage {
        let q = again
            .get(k)
            .unwrap_or_else(|| panic!("predict has no row for episode/frame {k:?}"));
        for (a, b) in p.iter().zip(q) {
            assert!(
                (a - b).abs() <= 1e-5 * a.abs().max(1.0),
                "{k:?}: stage {p:?}, predict {q:?}"
            );
        }
    }

    // A second and third opinion on the gbr model: LightGBM and scikit-learn on its own matrix.
    let run = Command::new("python3")
        .arg(script("check_bc.py"))
        .arg(ws.path("out/gbr"))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "check_bc.py: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let peers: Value = serde_json::from_slice(&run.stdout).unwrap();
    let ours = peers["ours_test_mse"].as_f64().unwrap();
    assert_eq!(ours, mse["gbr"], "{peers}");
    assert_eq!(peers["ours_test_frames"], peers["test_rows"], "{peers}");
    for peer in ["lightgbm", "sklearn"] {
        let theirs = peers[format!("{peer}_test_mse")].as_f64().unwrap();
        eprintln!(
            "bc gbr test MSE {ours:.5}, {peer} {theirs:.5}, ratio {:.3}",
            ours / theirs
        );
        assert!(
            ours <= 1.05 * theirs,
            "bc gbr's test MSE {ours} is more than 5 % above {peer}'s {theirs}: {peers}"
        );
    }
}
