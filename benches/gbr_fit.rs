//! GBR fit time on the group task at the thesis' size (~27k frames × 120 features, benchmarks.md
//! §4) against the tools a user would otherwise pick: scikit-learn's GradientBoostingRegressor
//! (exact splits) and HistGradientBoostingRegressor, and LightGBM, with the same depth,
//! iterations, learning rate, minimum leaf size and L2 (benches/peers/gbr_sklearn.py), on the same
//! matrix, in the same run. Timed: fitting both outputs (v and ω, one ensemble each) on the train
//! rows; not timed: loading, predicting. Ratios printed are peer seconds / lfdpipe seconds, at
//! the same thread count; test MSEs come with them.
//!
//! The matrix is the `gbr` stage's own gbr_features.parquet: by default the bench runs
//! synth social-group (90 episodes) → ingest → gbr through the lfdpipe binary in a temp dir
//! (the stage's defaults: 100 trees of depth 6, learning rate 0.1, leaves ≥ 20 rows), or it reads
//! `LFDPIPE_BENCH_FEATURES` (a gbr_features.parquet, e.g. out/dbsoc-social/gbr-group/). Env:
//! `LFDPIPE_BENCH_EPISODES` (90), `LFDPIPE_BENCH_THREADS` (comma list, default "cores,1"),
//! `LFDPIPE_BENCH_SKIP_EXACT=1` (leave out GradientBoostingRegressor, minutes at this size),
//! `LFDPIPE_BENCH_SKIP_PEER=1`. The peers need scikit-learn and lightgbm
//! (tests/peers/requirements.txt); without them the bench says so and times lfdpipe alone.
//!
//! Run: `cargo bench --bench gbr_fit`.
//!
//! Measured 2026-12-14 04:13–04:17 on the 2-core development VM (load average 5–6 from other
//! engineers' builds: every wall time inflated, ratios within ±20 %), the dbsoc-social pipeline's
//! group features (27 000 rows, 21 600 train, × 120), 100 trees, depth 6, lr 0.1, leaves ≥ 20,
//! OMP_WAIT_POLICY=PASSIVE, best of 3 fits for lfdpipe, one for the peers:
//!
//! | threads | fit of v and ω                      | seconds | peer s / lfdpipe s | test MSE |
//! |---------|-------------------------------------|---------|--------------------|----------|
//! | 2       | lfdpipe (forust-ml 0.8)             | 6.22    | 1                  | 0.00419  |
//! | 2       | LightGBM 4.7.0                      | 4.46    | 0.72               | 0.00425  |
//! | 2       | scikit-learn 1.9.1 HistGradientBoosting | 5.97 | 0.96              | 0.00426  |
//! | 1       | scikit-learn 1.9.1 GradientBoosting (exact) | 189.7 | 30.5         | 0.00424  |
//! | 1       | lfdpipe (forust-ml 0.8)             | 4.07    | 1                  | 0.00419  |
//! | 1       | LightGBM 4.7.0                      | 2.51    | 0.62               | 0.00425  |
//! | 1       | scikit-learn 1.9.1 HistGradientBoosting | 3.60 | 0.88              | 0.00426  |
//!
//! LightGBM is 1.40× faster on 2 threads (the goal, within 1.5×, met) and 1.62× on one (missed).
//! `perf` on one fit (v, 1 thread): 40 % building histograms, 41 % evaluating splits
//! (forust's `MissingImputerSplitter::evaluate_split` + `best_feature_split`): forust scores
//! every bin of every feature at every node with a general per-bin routine (missing-value
//! direction, monotone constraints, leaf-weight bounds) where LightGBM's split finder is a
//! tight loop over the histogram; with no missing values here, that work is wasted. forust's
//! `tiled_histograms` option changed the time by ~10 % at most on a synthetic matrix of this
//! shape (same MSE), so it is left off.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use lfdpipe_algo::gbr::mse;
use lfdpipe_algo::gbr::{Features, GbrParams, Regressor};
use lfdpipe_table::GbrFeatures;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

/// The stage's feature matrix, made by the binary unless given.
fn features_file(tmp: &Path) -> PathBuf {
    if let Ok(p) = std::env::var("LFDPIPE_BENCH_FEATURES") {
        return PathBuf::from(p);
    }
    let episodes = env_or("LFDPIPE_BENCH_EPISODES", "90");
    let pipeline = format!(
        r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "social-group"
episodes = {episodes}
seed = 1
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
"#
    );
    std::fs::write(tmp.join("lfdpipe.toml"), pipeline).expect("write bench pipeline");
    let started = Instant::now();
    let status = Command::new(env!("CARGO_BIN_EXE_lfdpipe"))
        .args(["run", "--jobs", "1"])
        .current_dir(tmp)
        .env_remove("LFDPIPE_CACHE")
        .status()
        .expect("run lfdpipe");
    assert!(status.success(), "the bench pipeline failed");
    eprintln!("synth + ingest + gbr stage: {:.1} s", started.elapsed().as_secs_f64());
    tmp.join("out/gbr/gbr_features.parquet")
}

fn params_of(json: &str) -> GbrParams {
    let v: serde_json::Value = serde_json::from_str(json).expect("gbr.params JSON");
    let int = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("gbr.params.{k}")) as usize;
    let num = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("gbr.params.{k}"));
    GbrParams {
        iterations: int("iterations"),
        learning_rate: num("learning_rate"),
        max_depth: int("max_depth"),
        min_leaf_size: int("min_leaf_size"),
        subsample: num("subsample"),
        l2: num("l2"),
        seed: int("seed") as u64,
    }
}

struct Ours {
    seconds: f64,
    mse: f64,
}

/// Fit both outputs on `threads` threads; the best wall time of `repeats` fits.
fn time_ours(f: &GbrFeatures, params: &GbrParams, threads: usize, repeats: usize) -> Ours {
    let rows = |s: &str| (0..f.split.len()).filter(|&i| f.split[i] == s).collect::<Vec<_>>();
    let (train, test) = (rows("train"), rows("test"));
    let matrix = |rows: &[usize]| Features::from_rows(&rows.iter().map(|&i| &f.x[i][..]).collect::<Vec<_>>()).unwrap();
    let pick = |y: &[f64], rows: &[usize]| rows.iter().map(|&i| y[i]).collect::<Vec<_>>();
    let (x_train, x_test) = (matrix(&train), matrix(&test));
    let targets = [pick(&f.y_v, &train), pick(&f.y_w, &train)];
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut best = f64::INFINITY;
    let mut models = Vec::new();
    for _ in 0..repeats {
        let started = Instant::now();
        models = pool.install(|| {
            targets
                .iter()
                .map(|y| Regressor::fit(&x_train, y, params).unwrap())
                .collect::<Vec<_>>()
        });
        best = best.min(started.elapsed().as_secs_f64());
    }
    let mse_v = mse(&models[0].predict(&x_test), &pick(&f.y_v, &test));
    let mse_w = mse(&models[1].predict(&x_test), &pick(&f.y_w, &test));
    Ours {
        seconds: best,
        mse: (mse_v + mse_w) / 2.0,
    }
}

fn run_peers(path: &Path, threads: usize, skip_exact: bool) -> Result<Vec<serde_json::Value>, String> {
    let probe = Command::new("python3")
        .args(["-c", "import sklearn, lightgbm, pyarrow"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(_) => {
            return Err("python3 lacks scikit-learn or lightgbm (pip install -r tests/peers/requirements.txt)".into())
        }
        Err(e) => return Err(format!("python3 does not run: {e}")),
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/gbr_sklearn.py");
    let mut cmd = Command::new("python3");
    cmd.arg(script).arg(path).args(["--threads", &threads.to_string()]);
    if skip_exact {
        cmd.arg("--skip-exact");
    }
    let out = cmd.output().map_err(|e| format!("run python3: {e}"))?;
    if !out.status.success() {
        return Err(format!("the peer failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).map_err(|e| format!("peer JSON: {e}")))
        .collect()
}

fn main() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = features_file(tmp.path());
    let f = GbrFeatures::read(&path).expect("read gbr_features");
    let params = params_of(&f.params_json);
    let train = f.split.iter().filter(|s| *s == "train").count();
    println!(
        "gbr_fit: {} rows ({} train) × {} features; {} trees, depth {}, lr {}, leaves ≥ {}, l2 {}",
        f.x.len(),
        train,
        f.x.first().map_or(0, Vec::len),
        params.iterations,
        params.max_depth,
        params.learning_rate,
        params.min_leaf_size,
        params.l2
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads: Vec<usize> = env_or("LFDPIPE_BENCH_THREADS", "cores,1")
        .split(',')
        .map(|t| {
            if t == "cores" {
                cores
            } else {
                t.parse().expect("LFDPIPE_BENCH_THREADS")
            }
        })
        .collect();
    let skip_peer = std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok_and(|v| v == "1");
    let mut skip_exact = std::env::var("LFDPIPE_BENCH_SKIP_EXACT").is_ok_and(|v| v == "1");
    println!("| threads | fit (both outputs) | seconds | peer s / lfdpipe s | test MSE |");
    println!("|---|---|---|---|---|");
    for &n in &threads {
        let ours = time_ours(&f, &params, n, 3);
        println!(
            "| {n} | lfdpipe (forust-ml 0.8) | {:.3} | 1 | {:.5} |",
            ours.seconds, ours.mse
        );
        if skip_peer {
            continue;
        }
        match run_peers(&path, n, skip_exact) {
            Ok(rows) => {
                for r in rows {
                    let s = r["seconds"].as_f64().unwrap_or(f64::NAN);
                    println!(
                        "| {} | {} {} | {s:.3} | {:.2} | {:.5} |",
                        r["threads"],
                        r["peer"].as_str().unwrap_or("?"),
                        r["version"].as_str().unwrap_or(""),
                        s / ours.seconds,
                        r["mse"].as_f64().unwrap_or(f64::NAN)
                    );
                }
            }
            Err(e) => println!("peers skipped: {e}"),
        }
        // The exact learner is single-threaded: once is enough.
        skip_exact = true;
    }
}
