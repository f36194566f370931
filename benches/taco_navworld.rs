//! TACO on Nav-World at the thesis' scale: train on N demonstrations for E epochs (thesis:
//! 400 demonstrations, 400 epochs, batch 10, MLP [100], lr 0.005) and report wall time,
//! epochs/s and the alignment accuracy on 100 held-out demonstrations. The PyTorch peer the
//! issue asks for is not here yet (torch's CPU wheels are not on PyPI).
//!
//! Run: `cargo bench --bench taco_navworld` (`LFDPIPE_BENCH_DEMOS`, `LFDPIPE_BENCH_EPOCHS`).
//!
//! Measured 2026-12-14 on the 2-core development VM (nothing else running): 400 × 400 in
//! 258.7 s (1.55 epochs/s), 98.6 % alignment accuracy (filtered argmax; Viterbi 98.5 %);
//! 400 × 40 in 25.7 s, 97.5 %.

use lfdpipe::algo::nn::mlp::Nonlinearity;
use lfdpipe::algo::nn::policy::{ActionSpace, SubPolicyConfig};
use lfdpipe::algo::taco::train::{align_demos, train, Decode, TacoConfig};
use lfdpipe::experiments::taco::{navworld_demos, pooled_alignment_accuracy, positions};
use std::time::Instant;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() {
    let n = env("LFDPIPE_BENCH_DEMOS", 400) as u64;
    let epochs = env("LFDPIPE_BENCH_EPOCHS", 400);
    let (train_set, _) = navworld_demos(1, 0..n);
    let (test_set, truth) = navworld_demos(1, 100_000..100_100);
    let cfg = TacoConfig {
        n_subtasks: 4,
        policy: SubPolicyConfig {
            state_dim: 8,
            action: ActionSpace::Continuous { dim: 2, scale: 0.05 },
            action_hidden: vec![100],
            stop_hidden: vec![100],
            nonlinearity: Nonlinearity::Tanh,
            stop_dropout: 0.3,
        },
        epochs,
        batch: 10,
        learning_rate: 0.005,
        seed: 1,
    };
    let started = Instant::now();
    let taco = train(&train_set, &cfg, &lfdpipe::algo::nn::cpu_autodiff()).expect("train");
    let secs = started.elapsed().as_secs_f64();
    for decode in [Decode::Filtered, Decode::Viterbi] {
        let decoded = positions(align_demos(&taco.policies, &test_set, 8, decode).expect("align"));
        let acc = pooled_alignment_accuracy(&decoded, &truth).expect("accuracy");
        println!("{decode:?} alignment accuracy on 100 held-out: {:.1} %", 100.0 * acc);
    }
    println!(
        "TACO {n} demonstrations × {epochs} epochs: {secs:.1} s = {:.2} epochs/s; nll/demo {:.2} → {:.2}",
        epochs as f64 / secs,
        taco.epoch_nll[0],
        taco.epoch_nll.last().unwrap()
    );
}
