//! TACO on Nav-World at the thesis' scale: train on N demonstrations for E epochs (thesis:
//! 400 demonstrations, 400 epochs, batch 10, MLP [100], lr 0.005) and report wall time,
//! epochs/s and the alignment accuracy on 100 held-out demonstrations; then the same training
//! in PyTorch on CPU (`benches/peers/taco_torch.py`: the same model, objective, batching,
//! dropout schedule and Adam settings; its own random streams) on the same demonstrations,
//! which this bench writes as Parquet (one row per step, plus the sketches and the held-out
//! ground truth) with a settings.json. The peer runs with as many threads as there are cores
//! and then with one; the ratio printed is torch seconds / lfdpipe seconds (training only,
//! loading and evaluation not timed, on either side).
//!
//! Run: `cargo bench --bench taco_navworld`. Environment: `LFDPIPE_BENCH_DEMOS` (400),
//! `LFDPIPE_BENCH_EPOCHS` (400), `LFDPIPE_BENCH_SKIP_PEER=1` (lfdpipe alone),
//! `LFDPIPE_BENCH_TORCH_THREADS` (comma list, default "cores,1"), `LFDPIPE_BENCH_TORCH_GRAD`
//! (`posteriors`, the default: forward–backward weights as lfdpipe does; or `autograd` through
//! the recursion), `LFDPIPE_BENCH_DIR` (keep the data there; default a temp dir, removed).
//! The peer needs torch (`pip install -r benches/peers/requirements-torch.txt`, ~5 GB with the
//! CUDA libraries PyPI's wheel needs even on CPU); without it the bench says so and skips it.
//!
//! Measured 2026-12-14 01:29–01:44 on the 2-core development VM (load average 1–2.5 from another
//! engineer's work), ReLU networks, one run, training only:
//!
//! | 400 demonstrations × 400 epochs | wall    | CPU s   | epochs/s | held-out alignment |
//! |---------------------------------|---------|---------|----------|--------------------|
//! | lfdpipe (burn flex, 1 thread)   | 64.7 s  | 63.5    | 6.18     | 98.0 % (Viterbi 98.7) |
//! | PyTorch 2.15, 2 threads         | 322.2 s | 291.6   | 1.24     | 98.1 %             |
//! | PyTorch 2.15, 1 thread          | 161.3 s | 147.9   | 2.48     | 98.1 %             |
//!
//! Ratio torch / lfdpipe: 4.98 (2 threads), 2.49 (1 thread); final nll per demonstration
//! −114.53 (lfdpipe) vs −114.82 (torch). Before lfdpipe ran each sub-policy once per batch (it
//! used to score with one forward pass and take the loss with a second) and with tanh layers,
//! the same run took 258.7 s and PyTorch on one thread was ~1.5× faster (the helper's table
//! below, tanh on both sides, shared VM).
//!
//! Earlier, with tanh, the PyTorch peer (torch 2.15.0 from PyPI, `posteriors` mode), 2026-12-14, same VM but
//! shared with other engineers' builds throughout (load averages in brackets; our process is
//! 1 of it), so every wall time here is inflated. Training only; "CPU s" is user + system time
//! of all the process's threads.
//!
//! | run                | lfdpipe              | torch, 2 threads      | torch, 1 thread             |
//! |--------------------|----------------------|-----------------------|-----------------------------|
//! | 400 × 40 (3.0)     | 25.9 s, 97.5 %       | 25.0 s, 97.5 % (0.96) | 17.3 s, 97.5 % (0.67)       |
//! | 400 × 40 (3.4–4.7) | 36.9 s, 25.5 CPU s   | 31.2 s, 22.7 CPU s    | 23.9 s, 16.0 CPU s (0.65)   |
//! | 400 × 400 (a)      | 281.8 s, 98.6 %      | 349.5 s, 97.8 % (1.24)| 236.1 s, 97.8 % (0.84)      |
//! | 400 × 400 (b)      | 352.2 s, 240.4 CPU s | not run               | 225.5 s, 160.4 CPU s (0.64) |
//!
//! (ratio = torch seconds / lfdpipe seconds; accuracy = filtered argmax on the 100 held-out; mean
//! load per phase: (a) 2.6 while lfdpipe ran, 4.9 and 5.2 while torch did; (b) 5.5 and 5.2.) Run
//! (a) is not a fair comparison: the load doubled while torch ran. Under the same load, PyTorch on
//! one thread was ~1.5× faster than lfdpipe then (wall 0.64–0.67, CPU 0.63–0.67), so the goal
//! (faster than PyTorch) was not met before the change above; lfdpipe's training uses one core (25.5 CPU s for 400 × 40
//! against 25.7 s wall on the free VM). Torch is slower on 2 threads than on 1 here (tiny ops; the
//! second core is not free); with libgomp's default active spin-wait, before the peer set
//! OMP_WAIT_POLICY=PASSIVE, 2 threads took 172.2 s for 400 × 40. The two implementations use
//! different random streams (initialisation, batch order, dropout), hence the different first-epoch
//! nll (lfdpipe −9.92, torch −28.85) and final accuracies; the last epoch's nll agrees (−113.02 vs
//! −113.05). In the peer, `autograd` mode is ~1.3× slower than `posteriors` (40 demonstrations × 10
//! epochs, 1 thread: 0.48 s vs 0.37 s), same result.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use arrow::array::{ArrayRef, Float32Array, UInt32Array};
use arrow::record_batch::RecordBatch;
use lfdpipe::experiments::taco::{navworld_demos, pooled_alignment_accuracy, positions};
use lfdpipe_algo::nn::Nonlinearity;
use lfdpipe_algo::nn::{ActionSpace, SubPolicyConfig};
use lfdpipe_algo::taco::{align_demos, train, Decode, Demo, TacoConfig};
use parquet::arrow::ArrowWriter;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

const STATE_DIM: usize = 8;
const ACTION_DIM: usize = 2;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn write_parquet(path: &Path, columns: Vec<(String, ArrayRef)>) {
    let batch = RecordBatch::try_from_iter(columns).expect("record batch");
    let file = std::fs::File::create(path).expect("create parquet file");
    let mut w = ArrowWriter::try_new(file, batch.schema(), None).expect("parquet writer");
    w.write(&batch).expect("write parquet");
    w.close().expect("close parquet");
}

/// `{name}.parquet`: one row per step (demo, t, state0..7, action0..1 and, with `truth`, the
/// ground-truth sketch position); `{name}_sketch.parquet`: demo, position, subtask.
fn write_demos(dir: &Path, name: &str, demos: &[Demo], truth: Option<&[Vec<usize>]>) {
    let (mut demo_col, mut t_col) = (Vec::new(), Vec::new());
    let mut states: Vec<Vec<f32>> = vec![Vec::new(); STATE_DIM];
    let mut actions: Vec<Vec<f32>> = vec![Vec::new(); ACTION_DIM];
    let (mut sk_demo, mut sk_pos, mut sk_sub) = (Vec::new(), Vec::new(), Vec::new());
    for (i, d) in demos.iter().enumerate() {
        let steps = d.states.len() / STATE_DIM;
        for t in 0..steps {
            demo_col.push(i as u32);
            t_col.push(t as u32);
            for (j, c) in states.iter_mut().enumerate() {
                c.push(d.states[t * STATE_DIM + j]);
            }
            for (j, c) in actions.iter_mut().enumerate() {
                c.push(d.actions[t * ACTION_DIM + j]);
            }
        }
        for (l, &b) in d.sketch.iter().enumerate() {
            sk_demo.push(i as u32);
            sk_pos.push(l as u32);
            sk_sub.push(b as u32);
        }
    }
    let u32s = |v: Vec<u32>| Arc::new(UInt32Array::from(v)) as ArrayRef;
    let mut cols = vec![("demo".to_string(), u32s(demo_col)), ("t".to_string(), u32s(t_col))];
    for (j, c) in states.into_iter().enumerate() {
        cols.push((format!("state{j}"), Arc::new(Float32Array::from(c)) as ArrayRef));
    }
    for (j, c) in actions.into_iter().enumerate() {
        cols.push((format!("action{j}"), Arc::new(Float32Array::from(c)) as ArrayRef));
    }
    if let Some(truth) = truth {
        cols.push((
            "truth".to_string(),
            u32s(truth.iter().flatten().map(|&l| l as u32).collect()),
        ));
    }
    write_parquet(&dir.join(format!("{name}.parquet")), cols);
    write_parquet(
        &dir.join(format!("{name}_sketch.parquet")),
        vec![
            ("demo".to_string(), u32s(sk_demo)),
            ("position".to_string(), u32s(sk_pos)),
            ("subtask".to_string(), u32s(sk_sub)),
        ],
    );
}

/// This process's user + system CPU time, all threads (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // After the parenthesised command name: utime and stime are fields 14 and 15, in ticks.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

/// The PyTorch peer on the data in `dir`: its JSON result, or why there is none.
fn run_peer(dir: &Path, threads: usize) -> Result<serde_json::Value, String> {
    let probe = Command::new("python3").args(["-c", "import torch"]).output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(_) => {
            return Err(
                "torch is not importable by python3 (pip install -r benches/peers/requirements-torch.txt)".into(),
            )
        }
        Err(e) => return Err(format!("python3 does not run: {e}")),
    }
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/taco_torch.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&peer).arg(dir).args(["--threads", &threads.to_string()]);
    if let Ok(mode) = std::env::var("LFDPIPE_BENCH_TORCH_GRAD") {
        cmd.args(["--grad", &mode]);
    }
    let out = cmd.output().map_err(|e| format!("run python3: {e}"))?;
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        return Err(format!("the PyTorch peer failed ({})", out.status));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("{}")).map_err(|e| format!("peer JSON: {e}"))
}

fn main() {
    let n = env("LFDPIPE_BENCH_DEMOS", 400) as u64;
    let epochs = env("LFDPIPE_BENCH_EPOCHS", 400);
    let (train_set, _) = navworld_demos(1, 0..n);
    let (test_set, truth) = navworld_demos(1, 100_000..100_100);
    let cfg = TacoConfig {
        n_subtasks: 4,
        policy: SubPolicyConfig {
            state_dim: STATE_DIM,
            action: ActionSpace::Continuous {
                dim: ACTION_DIM,
                scale: 0.05,
            },
            action_hidden: vec![100],
            stop_hidden: vec![100],
            nonlinearity: Nonlinearity::Relu,
            stop_dropout: 0.3,
        },
        epochs,
        batch: 10,
        learning_rate: 0.005,
        seed: 1,
    };
    let skip_peer = std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok_and(|v| v == "1");
    let dir = std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join(format!("lfdpipe-bench-taco-{n}")));
    if !skip_peer {
        // The same demonstrations and settings for the peer (written before timing anything).
        std::fs::create_dir_all(&dir).expect("bench dir");
        write_demos(&dir, "train", &train_set, None);
        write_demos(&dir, "test", &test_set, Some(&truth));
        let settings = serde_json::json!({
            "n_subtasks": cfg.n_subtasks,
            "state_dim": STATE_DIM,
            "action_dim": ACTION_DIM,
            "sigma": 0.05,
            "hidden": 100,
            "nonlinearity": "relu",
            "stop_dropout": cfg.policy.stop_dropout,
            "epochs": cfg.epochs,
            "batch": cfg.batch,
            "learning_rate": cfg.learning_rate,
            // burn's AdamConfig defaults, which lfdpipe trains with.
            "adam_betas": [0.9, 0.999],
            "adam_eps": 1e-5,
            "seed": cfg.seed,
        });
        std::fs::write(dir.join("settings.json"), settings.to_string()).expect("settings.json");
    }
    let (started, cpu_started) = (Instant::now(), cpu_seconds());
    let taco = train(&train_set, &cfg, &lfdpipe_algo::nn::cpu_autodiff()).expect("train");
    let secs = started.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu_started;
    let mut filtered = 0.0;
    for decode in [Decode::Filtered, Decode::Viterbi] {
        let decoded = positions(align_demos(&taco.policies, &test_set, STATE_DIM, decode).expect("align"));
        let acc = pooled_alignment_accuracy(&decoded, &truth).expect("accuracy");
        if decode == Decode::Filtered {
            filtered = acc;
        }
        println!("{decode:?} alignment accuracy on 100 held-out: {:.1} %", 100.0 * acc);
    }
    println!(
        "TACO {n} demonstrations × {epochs} epochs: {secs:.1} s ({cpu:.1} CPU s) = {:.2} epochs/s; nll/demo {:.2} → {:.2}",
        epochs as f64 / secs,
        taco.epoch_nll[0],
        taco.epoch_nll.last().unwrap()
    );
    if skip_peer {
        return;
    }
    drop(taco); // the peer gets the machine to itself
                // The cores, then one thread (on this 2-core VM torch is faster with one).
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads: Vec<usize> = match std::env::var("LFDPIPE_BENCH_TORCH_THREADS") {
        Ok(v) => v.split(',').filter_map(|x| x.trim().parse().ok()).collect(),
        Err(_) if cores > 1 => vec![cores, 1],
        Err(_) => vec![1],
    };
    for t in threads {
        match run_peer(&dir, t) {
            Ok(json) => {
                let f = |k: &str| json[k].as_f64().unwrap_or(f64::NAN);
                let torch_s = f("seconds");
                println!(
                    "PyTorch CPU (torch {}, {} threads, OMP_WAIT_POLICY {}, grad: {}): {torch_s:.1} s ({:.1} CPU s) = {:.2} epochs/s; nll/demo {:.2} → {:.2}; filtered alignment accuracy {:.1} %",
                    json["torch"].as_str().unwrap_or("?"),
                    json["threads"],
                    json["omp_wait_policy"].as_str().unwrap_or("?"),
                    json["grad"].as_str().unwrap_or("?"),
                    f("cpu_seconds"),
                    f("epochs_per_s"),
                    f("nll_first"),
                    f("nll_last"),
                    100.0 * f("alignment_acc"),
                );
                println!(
                    "  ratio (torch seconds / lfdpipe seconds): {:.2}; alignment accuracy lfdpipe {:.1} %, torch {:.1} %",
                    torch_s / secs,
                    100.0 * filtered,
                    100.0 * f("alignment_acc")
                );
            }
            Err(why) => {
                println!("PyTorch peer skipped: {why}");
                break;
            }
        }
    }
    if std::env::var_os("LFDPIPE_BENCH_DIR").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
