//! DBSoC training throughput against PyTorch on the CPU, and the streaming predictor's rate.
//!
//! The thesis' network (3 × [conv 10 × 3×3 "same", ReLU, max-pool 2] → LSTM 200 → LSTM 100 →
//! dense 2) on `LFDPIPE_BENCH_IMAGE`² ternary images, trained with truncated BPTT on chunks of
//! T = 20 steps, `LFDPIPE_BENCH_BATCH` lanes (32), Adam (lr 1e-3, burn's defaults β 0.9/0.999,
//! ε 1e-5), MSE. The data: `LFDPIPE_BENCH_EPISODES` (64) synthetic episodes of
//! `LFDPIPE_BENCH_STEPS` (400) steps, three people moving on straight lines painted as 2×2
//! blobs (one primary, value 2), targets a smooth function of them. Throughput does not depend
//! on what the images show (dense convolutions), only on their number and size.
//!
//! The peer (`benches/peers/dbsoc_torch.py`) trains the same architecture in PyTorch (Conv2d
//! padding 1, nn.LSTM, nn.Linear) on the same frames (written as raw f32 before timing), with
//! the same lanes and state carrying (its own random order), the same number of threads (1:
//! lfdpipe's flex backend trains on one core), `LFDPIPE_BENCH_EPOCHS` (3) epochs. Reported:
//! sequences (chunks of T) per second, training only, and the ratio lfdpipe / torch. Then the
//! streaming predictor: frames per second answering one frame at a time (what the robot needs
//! at 10 Hz), lfdpipe and torch, one thread.
//!
//! `LFDPIPE_BENCH_PROFILE=1` adds a breakdown of one lfdpipe gradient step (CNN forward, LSTM
//! forward, backward, Adam). `LFDPIPE_BENCH_SKIP_PEER=1`: lfdpipe alone.
//! Run: `cargo bench --bench dbsoc_train`.
//!
//! Measured 2026-12-14 on the 2-core development VM shared with four other sessions (load
//! average in brackets; lfdpipe and torch run one after the other, so the load can differ),
//! 32×32 images, batch 32, T = 20, one thread each:
//!
//! | run                               | lfdpipe seq/s | torch seq/s | ratio | streaming frames/s (lfdpipe / torch) |
//! |-----------------------------------|---------------|-------------|-------|--------------------------------------|
//! | 32 episodes × 1 epoch (5.6)       | 75.1          | 120.7       | 0.62  | 2309 / 993                           |
//! | 32 episodes × 1 epoch (3.3)       | 119.9         | 202.0       | 0.59  | 4635 / 1207                          |
//! | 64 episodes × 3 epochs (7.9–7.2)  | 71.8          | 138.4       | 0.52  | 3341 / 933                           |
//!
//! So PyTorch trained 1.6–1.9× faster then: the goal (within 1.5×) was not met. Where
//! lfdpipe's time went (`LFDPIPE_BENCH_PROFILE=1`, one gradient step of 32 × 20 at load 3.3):
//! forward 115 ms, backward 161 ms, Adam 2 ms; the CNN alone (+ the dense head) 92 + 119 ms of
//! it. Two changes since (crates/algo/src/nn/dbsoc/pool.rs, src/memory.rs):
//! - 2×2 max-pooling as a backend extension of our own, one direct pass each way (burn-flex
//!   pools through its general 3-D kernel): CNN forward 93 → 72 ms. Pooling as reshape +
//!   max_dim or as the max of four strided slices had been faster forward but slower through
//!   autodiff (224 / 317 ms).
//! - glibc's thresholds raised so that freed tensors stay in the process: each step's fresh
//!   tensors had been page-faulted in and zeroed by the kernel again (116 → 137 sequences/s).
//!
//! Re-measured 2026-12-14, same VM, each run with another lfdpipe training (one thread) on the
//! other core:
//!
//! | run                               | lfdpipe seq/s | torch seq/s | ratio | streaming frames/s (lfdpipe / torch) |
//! |-----------------------------------|---------------|-------------|-------|--------------------------------------|
//! | 32 episodes × 1 epoch (2.1)       | 133.1         | 175.5       | 0.76  | 5800 / 1476                          |
//! | 64 episodes × 3 epochs (1.4)      | 140.4         | 208.4       | 0.67  | 6167 / 1482                          |
//!
//! The goal (≥ 0.67) is met, narrowly at the default size. A step is now forward 77 ms,
//! backward 149 ms, Adam 2 ms, and burn-flex's convolutions are most of it (their backward ~44 %
//! of the time, forward ~24 %; the pooling ~6 %). burn's `simd` feature (macerator kernels for
//! element-wise ops) changed nothing measurable (120 vs 123 seq/s) and is not enabled. The LSTMs
//! are a fused-gate layer of ours (two products per step instead of burn Lstm's eight; see
//! crates/algo/src/nn/dbsoc/lstm.rs). The streaming predictor answers a frame in 0.16–0.4 ms on one
//! thread, 250–600× the robot's 10 Hz.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use lfdpipe_algo::nn::dbsoc::Predictor;
use lfdpipe_algo::nn::dbsoc::{train, Episodes, TrainConfig};
use lfdpipe_algo::nn::dbsoc::{DbsocConfig, Variant};
use lfdpipe_algo::nn::{cpu_autodiff, seeded};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Synthetic episodes: frames `episodes × steps × side²` and targets `× 2`.
fn synthetic(episodes: usize, steps: usize, side: usize) -> (Vec<f32>, Vec<f32>) {
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let mut frames = Vec::with_capacity(episodes * steps * side * side);
    let mut targets = Vec::with_capacity(episodes * steps * 2);
    for _ in 0..episodes {
        let people: Vec<[f32; 4]> = (0..3)
            .map(|_| [uniform(), uniform(), (uniform() - 0.5) * 0.01, (uniform() - 0.5) * 0.01])
            .collect();
        for t in 0..steps {
            let mut img = vec![0.0f32; side * side];
            let mut centre = [0.0f32; 2];
            for (k, p) in people.iter().enumerate() {
                let x = (p[0] + p[2] * t as f32).rem_euclid(1.0);
                let y = (p[1] + p[3] * t as f32).rem_euclid(1.0);
                centre[0] += x / 3.0;
                centre[1] += y / 3.0;
                let (i, j) = ((y * (side - 1) as f32) as usize, (x * (side - 1) as f32) as usize);
                for (di, dj) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (a, b) = ((i + di).min(side - 1), (j + dj).min(side - 1));
                    img[a * side + b] = if k == 0 { 2.0 } else { 1.0 };
                }
            }
            frames.extend(img);
            targets.extend([centre[0] - 0.5, (centre[1] - 0.5) * 2.0]);
        }
    }
    (frames, targets)
}

fn write_f32(path: &Path, values: &[f32]) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create bench data"));
    for v in values {
        f.write_all(&v.to_le_bytes()).expect("write bench data");
    }
}

fn run_peer(dir: &Path) -> Result<serde_json::Value, String> {
    match Command::new("python3").args(["-c", "import torch"]).output() {
        Ok(o) if o.status.success() => {}
        Ok(_) => return Err("torch is not importable by python3 (benches/peers/requirements-torch.txt)".into()),
        Err(e) => return Err(format!("python3 does not run: {e}")),
    }
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/dbsoc_torch.py");
    let out = Command::new("python3")
        .arg(&peer)
        .arg(dir)
        .output()
        .map_err(|e| format!("run python3: {e}"))?;
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        return Err(format!("the PyTorch peer failed ({})", out.status));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("{}")).map_err(|e| format!("peer JSON: {e}"))
}

/// Wall time of the parts of one gradient step, averaged over `reps` steps.
fn profile(cfg: &DbsocConfig, data: &Episodes, batch: usize, chunk: usize) {
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::tensor::{Tensor, TensorData};
    let device = cpu_autodiff();
    let mut model = seeded(&device, 1, || cfg.init(&device).expect("init"));
    let mut opt = AdamConfig::new().with_epsilon(1e-5).init();
    let d = data.input_len;
    let x: Vec<f32> = data.inputs[..batch * chunk * d].to_vec();
    let y: Vec<f32> = data.targets[..batch * chunk * 2].to_vec();
    let reps = 5;
    let (mut fwd, mut bwd, mut step) = (0.0, 0.0, 0.0);
    for _ in 0..reps {
        let xt = Tensor::<3>::from_data(TensorData::new(x.clone(), [batch, chunk, d]), &device);
        let yt = Tensor::<3>::from_data(TensorData::new(y.clone(), [batch, chunk, 2]), &device);
        let t0 = Instant::now();
        let (pred, _) = model.forward(xt, None);
        let diff = pred - yt;
        let loss = (diff.clone() * diff).mean();
        let _ = loss.clone().into_data();
        let t1 = Instant::now();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let t2 = Instant::now();
        model = opt.step(1e-3, model, grads);
        let t3 = Instant::now();
        fwd += (t1 - t0).as_secs_f64();
        bwd += (t2 - t1).as_secs_f64();
        step += (t3 - t2).as_secs_f64();
    }
    let ms = |s: f64| 1e3 * s / reps as f64;
    println!(
        "profile, one gradient step of {batch} × {chunk}: forward {:.1} ms, backward {:.1} ms, Adam {:.1} ms",
        ms(fwd),
        ms(bwd),
        ms(step)
    );
    // The CNN alone, forward and backward, on the same batch of images.
    let cnn_only = DbsocConfig {
        variant: Variant::Conv,
        ..cfg.clone()
    };
    let conv = seeded(&device, 1, || cnn_only.init(&device).expect("init"));
    let (mut f, mut b) = (0.0, 0.0);
    for _ in 0..reps {
        let xt = Tensor::<3>::from_data(TensorData::new(x.clone(), [batch, chunk, d]), &device);
        let t0 = Instant::now();
        let (pred, _) = conv.forward(xt, None);
        let loss = pred.sum();
        let _ = loss.clone().into_data();
        let t1 = Instant::now();
        let _ = loss.backward();
        f += (t1 - t0).as_secs_f64();
        b += t1.elapsed().as_secs_f64();
    }
    println!(
        "profile, the CNN (+ dense) alone on those {} images: forward {:.1} ms, backward {:.1} ms",
        batch * chunk,
        ms(f),
        ms(b)
    );
}

fn main() {
    // As the dbsoc stage does before training.
    lfdpipe::memory::keep_freed_memory();
    let side = env("LFDPIPE_BENCH_IMAGE", 32);
    let episodes = env("LFDPIPE_BENCH_EPISODES", 64);
    let steps = env("LFDPIPE_BENCH_STEPS", 400);
    let batch = env("LFDPIPE_BENCH_BATCH", 32);
    let epochs = env("LFDPIPE_BENCH_EPOCHS", 3);
    let chunk = 20;
    let (frames, targets) = synthetic(episodes, steps, side);
    let lengths = vec![steps; episodes];
    let data = Episodes {
        inputs: &frames,
        input_len: side * side,
        targets: &targets,
        lengths: &lengths,
    };
    let cfg = DbsocConfig::thesis(Variant::Dbsoc, [side, side]);
    let train_cfg = TrainConfig {
        epochs,
        batch_size: batch,
        chunk,
        learning_rate: 1e-3,
        weight_decay: 0.0,
        seed: 1,
    };
    let skip_peer = std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok_and(|v| v == "1");
    let dir = std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join(format!("lfdpipe-bench-dbsoc-{side}")));
    if !skip_peer {
        std::fs::create_dir_all(&dir).expect("bench dir");
        write_f32(&dir.join("frames.f32"), &frames);
        write_f32(&dir.join("targets.f32"), &targets);
        let settings = serde_json::json!({
            "image": side, "episodes": episodes, "steps": steps, "batch": batch, "chunk": chunk,
            "epochs": epochs, "filters": 10, "conv_layers": 3, "hidden": [200, 100],
            "learning_rate": 1e-3, "adam_betas": [0.9, 0.999], "adam_eps": 1e-5, "threads": 1,
        });
        std::fs::write(dir.join("settings.json"), settings.to_string()).expect("settings.json");
    }
    if std::env::var("LFDPIPE_BENCH_PROFILE").is_ok_and(|v| v == "1") {
        profile(&cfg, &data, batch, chunk);
    }
    let device = cpu_autodiff();
    let model = seeded(&device, 1, || cfg.init(&device).expect("init"));
    let started = Instant::now();
    let trained = train(model, &data, &train_cfg, &device, &mut |e, l, _| {
        eprintln!("lfdpipe epoch {e}: MSE {l:.5}");
    })
    .expect("train");
    let secs = started.elapsed().as_secs_f64();
    let sequences = (episodes * steps.div_ceil(chunk) * epochs) as f64;
    let ours = sequences / secs;
    println!(
        "lfdpipe (burn flex, 1 thread): {episodes} episodes × {steps} steps, {side}×{side} images, batch {batch}, T {chunk}, {epochs} epochs: {secs:.1} s = {ours:.1} sequences/s; MSE {:.5} → {:.5}",
        trained.epoch_loss[0],
        trained.epoch_loss.last().unwrap()
    );
    let mut robot = Predictor::new(&trained.model);
    let n = 2000.min(episodes * steps);
    let d = side * side;
    let started = Instant::now();
    for t in 0..n {
        robot.step(&frames[t * d..(t + 1) * d]).expect("step");
    }
    let fps = n as f64 / started.elapsed().as_secs_f64();
    println!(
        "lfdpipe streaming predictor: {fps:.0} frames/s on one thread ({:.2} ms per frame)",
        1e3 / fps
    );
    if skip_peer {
        return;
    }
    drop(trained);
    match run_peer(&dir) {
        Ok(json) => {
            let f = |k: &str| json[k].as_f64().unwrap_or(f64::NAN);
            let theirs = f("sequences_per_s");
            println!(
                "PyTorch CPU (torch {}, {} thread): {:.1} s = {theirs:.1} sequences/s; MSE {:.5} → {:.5}; streaming {:.0} frames/s",
                json["torch"].as_str().unwrap_or("?"),
                json["threads"],
                f("seconds"),
                f("mse_first"),
                f("mse_last"),
                f("stream_fps"),
            );
            println!(
                "ratio lfdpipe / torch sequences/s: {:.2} (goal: ≥ 0.67, within 1.5×)",
                ours / theirs
            );
        }
        Err(e) => println!("PyTorch peer skipped: {e}"),
    }
    if std::env::var_os("LFDPIPE_BENCH_DIR").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
