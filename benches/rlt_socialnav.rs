//! RLT* against RLT*-NC on the thesis' Table 4.1 workload: the unicycle robot with POSQ
//! steering in the social-navigation world (benchmarks.md §3), 20 ground-truth demonstrations
//! (RRT* under w_gt), 10 train / 10 test, RLT*'s cache and RLT*-NC's per-iteration budget the
//! same number of configurations (thesis: about 3000). Reported per method: learning time
//! (caching included), the test cost difference (eq 4.15) of the learned and of the initial
//! shortest-path cost, and the RLT*-NC / RLT* time ratio. The thesis (Python): RLT* 0.1 /
//! 1320 s, RLT*-NC 2.31 / 18530 s.
//!
//! Run: `cargo bench --bench rlt_socialnav`. Environment: LFDPIPE_BENCH_VERTICES (3000),
//! LFDPIPE_BENCH_DEMO_VERTICES (the ground truth's RRT*, 6000), LFDPIPE_BENCH_ITERATIONS (30),
//! LFDPIPE_BENCH_SPLITS (1), LFDPIPE_BENCH_ROBOT (unicycle | holonomic),
//! LFDPIPE_BENCH_METHODS (rlt,rlt-nc; mmp with LFDPIPE_BENCH_ROBOT=holonomic, at
//! LFDPIPE_BENCH_GRID metres, 0.2).
//!
//! Measured 2026-12-14 on the 2-core development VM, defaults (3000 vertices, ground truth
//! 6000, 30 iterations, 1 split, seed 7), release build. The machine was shared: another
//! engineer's pipeline held one core for most of the run (load average 3.5–5.6 during the
//! ground truth and RLT*, 0.9–3.8 during RLT*-NC), so both times are upper bounds:
//!   ground truth: 20 demonstrations in 150.2 s
//!   RLT*    learn  24.0 s (10 caches of 3000 configurations + 30 rewirings each),
//!           test cost difference 0.635
//!   RLT*-NC learn 489.6 s (300 fresh 3000-vertex RRT*s), test cost difference 0.317
//!   initial (shortest-path) cost difference 3.186; RLT*-NC / RLT*: 20.4× (thesis: 14×).
//! Both learners cut the cost difference by 5–10×; on this split RLT*-NC's is lower than
//! RLT*'s, unlike the thesis' Table 4.1 (0.1 against 2.31).
//!
//! Again with 3 splits (LFDPIPE_BENCH_SPLITS=3; load average ≈ 1.5–3 during RLT*, 3–5 during
//! RLT*-NC, so the ratio is inflated this time): ground truth 79.8 s; RLT* 12.0 / 11.7 / 14.4 s,
//! cost difference 0.635 / 1.383 / 0.713 (mean 0.910); RLT*-NC 522 / 618 / 648 s, 0.317 /
//! 1.366 / 0.655 (mean 0.779); initial 3.186 / 4.019 / 3.516 (mean 3.574); 47×. Peak RSS
//! 0.79 GB (30 caches of ~29 MB: 10 for training, 20 for testing). RLT*-NC is lower on every
//! split, by 0.02–0.32: the thesis' "caching also lowers the cost difference" does not hold
//! here; RLT* being ≥ 10× faster does.
//!
//! Holonomic (LFDPIPE_BENCH_ROBOT=holonomic, ground truth 8000 vertices, 3 splits, same VM,
//! load average 2–2.7): RLT* at 1000 vertices 0.6 s, cost difference 0.824; RLT*-NC 16.0 s,
//! 0.823 (24.8×); initial 3.948. MMP (LFDPIPE_BENCH_METHODS=mmp) at 0.2 m: 0.2 s, 1.963
//! (initial 3.924); at 0.1 m: 0.2 s, 1.779 (initial 4.009). An 8-connected grid path is
//! crooked (up to 8 % longer than the line it stands for), which the ground truth charges.
//!
//! Cache size against the fresh trees (2026-12-14, same VM, lighter load, seed 7, 1 split,
//! LFDPIPE_BENCH_METHODS=rlt): RLT* with 6000 configurations learns in 86.1 s to a test cost
//! difference of 0.330, with 12000 in 106.1 s to 0.272 — against RLT*-NC's 0.317 at 3000 in
//! 489.6 s. At the same budget the fresh trees fit better (each iteration sees new samples); at
//! the same time, RLT* with a larger cache is better: it is the faster learner for any target.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use lfdpipe::experiments::rlt::{run, Protocol, Row, Setting};
use lfdpipe_algo::plan::Robot;
use lfdpipe_algo::rlt::Method;
use lfdpipe_sim::socialnav::{Scenario, World};
use std::time::Instant;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn mean(rows: &[&Row], f: impl Fn(&Row) -> f64) -> f64 {
    rows.iter().map(|r| f(r)).sum::<f64>() / rows.len().max(1) as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let vertices = env("LFDPIPE_BENCH_VERTICES", 3000);
    let demo_vertices = env("LFDPIPE_BENCH_DEMO_VERTICES", 6000);
    let mut p = Protocol::unicycle(vertices);
    if std::env::var("LFDPIPE_BENCH_ROBOT").as_deref() == Ok("holonomic") {
        p.robot = Robot::Holonomic;
    }
    if let Ok(methods) = std::env::var("LFDPIPE_BENCH_METHODS") {
        p.settings = methods
            .split(',')
            .map(|m| {
                let method = Method::parse(m.trim())?;
                // MMP's budget is its grid resolution (m).
                let budget = match method {
                    Method::Mmp => std::env::var("LFDPIPE_BENCH_GRID")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(0.2),
                    _ => vertices as f64,
                };
                Ok(Setting { method, budget })
            })
            .collect::<Result<_, lfdpipe_algo::AlgoError>>()?;
    }
    p.iterations = env("LFDPIPE_BENCH_ITERATIONS", p.iterations);
    p.splits = env("LFDPIPE_BENCH_SPLITS", 1);
    println!(
        "rlt_socialnav: {} robot, {} vertices, ground truth {} vertices, {} iterations, {} split(s), {} threads",
        lfdpipe::experiments::rlt::robot_name(p.robot),
        vertices,
        demo_vertices,
        p.iterations,
        p.splits,
        rayon::current_num_threads()
    );
    let started = Instant::now();
    let demos = World::default().demonstrations(p.robot, Scenario::UnknownWeights, 20, demo_vertices, 7)?;
    println!(
        "ground truth: 20 demonstrations in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let results = run(
        &demos,
        &p,
        &|r| {
            println!(
                "  {} split {}: learn {:.1} s, cost difference {:.3} (initial {:.3})",
                r.method,
                r.split,
                r.learn_seconds,
                r.cost_diff.unwrap_or(f64::NAN),
                r.initial_cost_diff.unwrap_or(f64::NAN)
            )
        },
        &lfdpipe::clock::wall_seconds(),
    )?;
    let mut seconds = Vec::new();
    for s in &p.settings {
        let rows: Vec<&Row> = results.rows.iter().filter(|r| r.method == s.method.name()).collect();
        let t = mean(&rows, |r| r.learn_seconds);
        println!(
            "{:7} learn {:8.1} s   cost difference {:.3}   initial {:.3}",
            s.method.name(),
            t,
            mean(&rows, |r| r.cost_diff.unwrap_or(f64::NAN)),
            mean(&rows, |r| r.initial_cost_diff.unwrap_or(f64::NAN))
        );
        seconds.push((s.method, t));
    }
    let time = |m: Method| seconds.iter().find(|s| s.0 == m).map(|s| s.1);
    if let (Some(a), Some(b)) = (time(Method::Rlt), time(Method::RltNc)) {
        println!("RLT*-NC / RLT* learning time: {:.1}×", b / a);
    }
    Ok(())
}
