//! Behaviour cloning's speed (issue 23, "Speed"), in one run, as ratios against the tools a lab
//! would otherwise use, on the unicycle demonstrations of tests/bc_peers.rs at a larger size:
//!
//! - gbr: the `bc` stage (model = "gbr") against LightGBM (and scikit-learn's
//!   HistGradientBoostingRegressor) fitting the same feature matrix (the stage's own
//!   features.parquet) with the same depth, trees, learning rate and leaf size
//!   (benches/peers/bc_lightgbm.py, with tests/peers/check_bc.py's settings). Goal: within 1.5×
//!   LightGBM's time at equal test MSE.
//! - mlp and lstm: training frames per second of the stage against PyTorch on the CPU training
//!   the same network (same hidden sizes, Adam, batch size, epochs, standardisation) on the same
//!   rows of features.parquet (benches/peers/bc_torch.py). Goals: ≥ 1× PyTorch for the mlp,
//!   ≥ 0.67× for the lstm. Skipped, with a message, where torch is not importable (it is not
//!   in tests/peers/requirements.txt: benches/peers/requirements-torch.txt says why).
//! - `lfdpipe predict`: frames per second over the whole dataset, per model (the process, its
//!   reading of the dataset and its writing included).
//!
//! The data: `tests/peers/unicycle_bags.py write` (`LFDPIPE_BENCH_EPISODES` episodes, 200 by
//! default: ~9,300 frames at 10 Hz, one ROS 2 MCAP bag) → `ingest --map` → one `bc` stage per
//! model, through the binary in a temp dir (`LFDPIPE_BENCH_DIR` to keep it). What is timed for
//! lfdpipe is each bc stage's wall time as `run --json` reports it: reading the dataset,
//! building the features, training, predicting and writing, so the ratios are conservative
//! (the peers' times are their fits alone). Throughput: train rows × epochs / seconds.
//! `LFDPIPE_BENCH_THREADS` (default: every core) is the threads LightGBM and scikit-learn get;
//! `LFDPIPE_BENCH_TORCH_THREADS` (default 1) PyTorch's. `LFDPIPE_BENCH_SKIP_PEER=1`: lfdpipe alone.
//!
//! Run: `cargo bench --bench bc_vs_peers` (needs the bc stage and `lfdpipe predict`; the bench
//! says so and stops when `lfdpipe kinds` has no `bc`).
//!
//! Last measured: the README, "Behaviour cloning" (two runs, with PyTorch 2.15 CPU from a venv).

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_lfdpipe")
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The stages of the bench: the peer test's pipeline, with fewer epochs set on the command line
/// (`EPOCHS`), so that the two do not drift apart.
const PIPELINE: &str = include_str!("../tests/peers/bc_pipeline.toml");
const EPOCHS: [&str; 4] = ["--set", "mlp.epochs=20", "--set", "lstm.epochs=10"];

/// Stdout lines of a python3 peer as JSON, or why there are none.
fn peer(script: &str, args: &[String]) -> Result<Vec<Value>, String> {
    let out = Command::new("python3")
        .arg(repo(script))
        .args(args)
        .output()
        .map_err(|e| format!("python3 does not run: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "{script} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).map_err(|e| format!("{script}: not JSON ({e}): {l}")))
        .collect()
}

fn importable(modules: &str) -> Result<(), String> {
    match Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
    {
        Ok(o) if o.status.success() => Ok(()),
        Ok(_) => Err(format!("python3 cannot import {modules}")),
        Err(e) => Err(format!("python3 does not run: {e}")),
    }
}

/// The test/all MSE, the train rows and the params of a bc out dir (metrics.parquet,
/// features.parquet and its `bc.params`).
fn test_mse_train_rows_params(out: &Path) -> (f64, usize, Value) {
    use arrow::array::AsArray;
    use arrow::datatypes::{DataType, Float64Type};
    let text = |b: &arrow::array::RecordBatch, c: &str| -> Vec<String> {
        let a = arrow::compute::cast(b.column_by_name(c).unwrap(), &DataType::Utf8).unwrap();
        a.as_string::<i32>()
            .iter()
            .map(|s| s.unwrap_or("").to_string())
            .collect()
    };
    let m = lfdpipe_table::read_parquet(&out.join("metrics.parquet"))
        .unwrap()
        .concat()
        .unwrap();
    let (split, element) = (text(&m, "split"), text(&m, "element"));
    let mse = arrow::compute::cast(m.column_by_name("mse").unwrap(), &DataType::Float64).unwrap();
    let i = (0..m.num_rows())
        .find(|&i| split[i] == "test" && element[i] == "all")
        .expect("metrics.parquet has a test/all row");
    let features = lfdpipe_table::read_parquet(&out.join("features.parquet")).unwrap();
    let params: Value = serde_json::from_str(features.metadata.get("bc.params").expect("bc.params")).unwrap();
    let f = features.concat().unwrap();
    let train = text(&f, "split").iter().filter(|s| *s == "train").count();
    (mse.as_primitive::<Float64Type>().value(i), train, params)
}

fn main() {
    let kinds = Command::new(bin()).args(["kinds", "--json"]).output().unwrap();
    let kinds: Value = serde_json::from_slice(&kinds.stdout).unwrap();
    if !kinds["kinds"].as_array().unwrap().iter().any(|k| k["kind"] == "bc") {
        println!(
            "bc_vs_peers: `lfdpipe kinds` has no `bc` (issue 23's stage is not in this build); nothing to measure"
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().to_path_buf());
    std::fs::create_dir_all(&dir).unwrap();
    let episodes = env_or("LFDPIPE_BENCH_EPISODES", "200");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()).to_string();
    let threads = env_or("LFDPIPE_BENCH_THREADS", &cores);
    let torch_threads = env_or("LFDPIPE_BENCH_TORCH_THREADS", "1");
    let skip_peer = std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok_and(|v| v == "1");

    // The recordings (not timed) and the pipeline.
    let started = Instant::now();
    let written = peer(
        "tests/peers/unicycle_bags.py",
        &[
            "write".into(),
            dir.join("bags").display().to_string(),
            "--episodes".into(),
            episodes.clone(),
            "--storage".into(),
            "mcap".into(),
            "--no-ros1".into(),
        ],
    )
    .unwrap_or_else(|e| panic!("the recordings: {e}"));
    println!(
        "bc_vs_peers: {episodes} episodes, {} frames written by rosbags in {:.1} s",
        written[0]["frames"],
        started.elapsed().as_secs_f64()
    );
    std::fs::write(dir.join("lfdpipe.toml"), PIPELINE).unwrap();
    let run = Command::new(bin())
        .args(["run", "--json", "--jobs", "1"])
        .args(EPOCHS)
        .current_dir(&dir)
        .env_remove("LFDPIPE_CACHE")
        .output()
        .unwrap();
    let report: Value = serde_json::from_slice(&run.stdout)
        .unwrap_or_else(|e| panic!("run --json ({e}): {}", String::from_utf8_lossy(&run.stderr)));
    assert!(run.status.success(), "the bench pipeline failed: {report}");
    let seconds = |stage: &str| -> f64 {
        report["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == stage)
            .and_then(|s| s["seconds"].as_f64())
            .unwrap_or_else(|| panic!("no seconds for stage {stage}: {report}"))
    };
    let frames = lfdpipe_table::Frames::read(&dir.join("data/frames.parquet"))
        .unwrap()
        .len();
    println!("ingest --map: {frames} frames in {:.2} s", seconds("data"));

    // gbr against LightGBM and scikit-learn.
    let out = |m: &str| dir.join("out").join(m);
    let (gbr_mse, _, _) = test_mse_train_rows_params(&out("gbr"));
    let gbr_s = seconds("gbr");
    println!("| model | who | threads | seconds | peer s / lfdpipe s | test MSE |");
    println!("|---|---|---|---|---|---|");
    println!("| gbr | lfdpipe bc stage (whole stage) | - | {gbr_s:.3} | 1 | {gbr_mse:.5} |");
    if let Err(e) = if skip_peer {
        Err("LFDPIPE_BENCH_SKIP_PEER=1".to_string())
    } else {
        importable("lightgbm, sklearn, pyarrow")
    } {
        println!("gbr peers skipped: {e} (pip install -r tests/peers/requirements.txt)");
    } else {
        let args = [out("gbr").display().to_string(), "--threads".into(), threads.clone()];
        match peer("benches/peers/bc_lightgbm.py", &args) {
            Ok(rows) => {
                for r in rows {
                    let s = r["seconds"].as_f64().unwrap_or(f64::NAN);
                    println!(
                        "| gbr | {} {} (fit) | {} | {s:.3} | {:.2} | {:.5} |",
                        r["peer"].as_str().unwrap_or("?"),
                        r["version"].as_str().unwrap_or(""),
                        r["threads"],
                        s / gbr_s,
                        r["test_mse"].as_f64().unwrap_or(f64::NAN)
                    );
                    if r["peer"] == "lightgbm" {
                        println!(
                            "gbr: lfdpipe takes {:.2}× LightGBM's time (goal ≤ 1.5×) at test MSE {gbr_mse:.5} vs {:.5}",
                            gbr_s / s,
                            r["test_mse"].as_f64().unwrap_or(f64::NAN)
                        );
                    }
                }
            }
            Err(e) => println!("gbr peers failed: {e}"),
        }
    }

    // mlp and lstm against PyTorch on the CPU: training frames per second.
    let torch = if skip_peer {
        Err("LFDPIPE_BENCH_SKIP_PEER=1".to_string())
    } else {
        importable("torch, pyarrow").map_err(|e| format!("{e} (benches/peers/requirements-torch.txt)"))
    };
    if let Err(e) = &torch {
        println!("PyTorch peer skipped: {e}");
    }
    for (m, goal) in [("mlp", 1.0), ("lstm", 0.67)] {
        let (mse, train, params) = test_mse_train_rows_params(&out(m));
        let epochs = params["epochs"]
            .as_u64()
            .unwrap_or_else(|| panic!("{m}: bc.params has no epochs: {params}"));
        let s = seconds(m);
        let ours = (train as u64 * epochs) as f64 / s;
        println!("| {m} | lfdpipe bc stage (whole stage) | 1 | {s:.3} | {ours:.0} frames/s | {mse:.5} |");
        if torch.is_err() {
            continue;
        }
        let args = [
            out(m).display().to_string(),
            "--model".into(),
            m.into(),
            "--threads".into(),
            torch_threads.clone(),
        ];
        match peer("benches/peers/bc_torch.py", &args) {
            Ok(rows) => {
                let r = &rows[0];
                let theirs = r["frames_per_s"].as_f64().unwrap_or(f64::NAN);
                println!(
                    "| {m} | PyTorch {} (training) | {} | {:.3} | {theirs:.0} frames/s | {:.5} |",
                    r["torch"].as_str().unwrap_or("?"),
                    r["threads"],
                    r["seconds"].as_f64().unwrap_or(f64::NAN),
                    r["test_mse"].as_f64().unwrap_or(f64::NAN)
                );
                println!(
                    "{m}: lfdpipe / PyTorch training frames/s = {:.2} (goal ≥ {goal})",
                    ours / theirs
                );
            }
            Err(e) => println!("{m}: PyTorch peer failed: {e}"),
        }
    }

    // `lfdpipe predict`: frames per second over the whole dataset, best of 3.
    for m in ["gbr", "mlp", "lstm"] {
        let mut best = f64::INFINITY;
        for k in 0..3 {
            let target = dir.join(format!("predicted_{m}_{k}"));
            let started = Instant::now();
            let o = Command::new(bin())
                .arg("predict")
                .arg(out(m))
                .arg(dir.join("data"))
                .arg("--out")
                .arg(&target)
                .output()
                .unwrap();
            let s = started.elapsed().as_secs_f64();
            assert!(
                o.status.success(),
                "predict {m}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            best = best.min(s);
        }
        println!(
            "predict {m}: {frames} frames in {best:.3} s = {:.0} frames/s (the process included)",
            frames as f64 / best
        );
    }
}
