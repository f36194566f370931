//! One IRLF iteration (thesis Algorithm 1, lines 8–15) at the size of the thesis' real navigation
//! MDP — 837,808 states, 9 actions, 1,401 features, horizon 15 — against a vectorised
//! numpy/scipy.sparse implementation of the same iteration on the same MDP, in the same run.
//!
//! The MDP is random and seeded: each (s, a) has 1..=8 successors with random probabilities;
//! each state has ~10 binary features out of 1,401. One iteration = reward → soft value
//! iteration (h = 15) → μ^π|_D and μ^π|_F (one joint forward pass) → lines 12–13 and λ.
//! Reported: median of the repeats, peak RSS (VmHWM) of this process; the peer's same numbers;
//! the ratio; and μ^π|_D, μ^π|_F, w^D, w^F compared between the two (relative 1e-6).
//!
//! Run: `cargo bench --bench irlf_iteration` (needs `pip install numpy scipy`).
//!
//! Measured 2026-12-13 on the 2-core development VM (shared with another engineer; this run had
//! the machine to itself, load average 1.3–1.7 from the bench alone): lfdpipe 4.09 s per
//! iteration (median of 3, range 4.06–4.15; soft VI ~2.45 s, forward D+F ~1.6 s), peak RSS
//! 1.07 GiB (the MDP ~0.6 GiB, the f32 policy 0.45 GiB); numpy/scipy 16.2 s, peak RSS
//! 2.35 GiB: 4.0×. Results agree to 1e-9 relative. With the machine shared, 4.9 s and 3.3×.
//!
//! Re-measured after the flat soft-VI backup (see `soft::expected_values`), same VM, load
//! average 1.3–1.6 and the other engineer's jobs coming and going (their processes are not
//! visible from here; the numpy peer ran 17.4–20.2 s against 16.2 s before, so the machine was
//! busier): lfdpipe 4.65 s median of 3 (4.23–4.65; soft VI 2.38–2.70, forward 1.81–1.93),
//! 1.07 GiB; numpy 17.7 s, 2.35 GiB: 3.8×; results agree to 1.6e-9 relative. Old and new
//! binaries back to back in one window: 5.00 s → 4.37 s per iteration, soft VI 2.89–3.06 →
//! 2.44–2.50, forward unchanged (1.8–2.3 vs 1.7–1.9); with one thread, soft VI 5.1–5.3 →
//! 4.5 s. The process uses ~8.4 CPU s per 4.4 s iteration: both cores are busy throughout.
//!
//! What bounds it, measured with a C microbenchmark on this VM (one core, 34 M entries, the
//! 837,808-entry V in f64): streaming next + prob 0.06 s; gathering p·V[next] in a flat loop
//! 0.17–0.18 s (~5 ns an entry; the same over a 1 MB array: 0.065 s, so it is L2 misses);
//! software prefetch gives nothing in the flat loop (0.19 s at distances 8–128) and ~5 % on
//! the scatter (0.23–0.25 s); V in f32 (3.3 MB, still over the 2 MB L2) is no faster; THP
//! madvise no change. One soft-VI step therefore costs at least ~0.17 s gather + ~0.08 s stream
//! (next, prob, ptr, reward, π) per core-equivalent — ~250 ms single-threaded, ~1.8 s for the
//! 14 backups on 2 cores against the 2.45 s measured; the old row-by-row loop paid ~2× the
//! gather cost because the branch at the end of each 1..=8-entry row mispredicts and discards
//! the gathers issued past it. The forward scatter is already at its floor (~0.25 s a step
//! single-threaded). Tried and dropped: a flat scatter loop with prefetch in the forward pass
//! (no gain), per-entry prefetch in soft VI (slower). The goal (< 2 s, ≥ 10×) is not reached
//! and is not reachable with one random access per entry per step: it would need tiling T by
//! target blocks that fit L2 (re-laid-out copy of T, ~+0.5 GiB) or f32 probabilities (changes
//! the model by ≤ 6e-8 relative per entry; saves ~25 % of the stream only).
//!
//! Re-measured 2026-12-14 after tiling the transitions (`algo::mdp` `blocks.rs`: each pass takes
//! one L2-sized block of target states at a time, so V and the visitations are no longer read
//! and written at random over 6.7 MB), same VM, idle: lfdpipe 2.40 s median of 3 (2.40–2.63;
//! soft VI 1.38–1.62, forward D+F 0.93–0.99), peak RSS 1.63 GiB (+0.54 GiB for the tiled copy);
//! numpy/scipy 15.4 s (14.9–17.3), 2.35 GiB: 6.4×; results agree to 1.6e-9 relative. Of the soft
//! VI, ~0.55 s is the softmax (one libm `exp` per (s, a); a branch-free polynomial exp was
//! slower than glibc's FMA one without vector target features) and ~0.8 s the tiled gather.
//! Still short of < 2 s and ≥ 10×.
//!
//! Re-measured 2026-12-14 later in the day, same VM, after (1) a vectorised `exp` for the
//! softmax (`algo::mdp` `softmax.rs`: one flat loop over a chunk's Q values, AVX-512 here),
//! (2) tiles with row and target offsets (14 bytes an entry instead of 16) in chunks of 128 K
//! rows, (3) planning into the previous iteration's policy and keeping freed memory, as
//! `irl::learn` and the irl stage now do (page faults had cost ~0.4 CPU s an iteration),
//! (4) prefetching the policy and target lines in the forward push, and (5) a reward per state
//! (`Mdp::compact_reward`; the peer broadcasts its own per-state reward likewise). Repeats
//! after a first, cold one (both tools; the peer runs with the same malloc thresholds); five
//! runs, median of 3 each: lfdpipe 1.42, 1.47, 1.42, 1.53, 1.50 s (soft VI ~0.73, forward
//! D+F ~0.68), peak RSS 1.52 GiB; numpy/scipy 14.1, 14.0, 14.0, 14.5, 12.8 s, 2.36–2.43 GiB:
//! 9.9×, 9.5×, 9.8×, 9.5×, 8.6×. The first, cold iteration took 1.9–3.0 s. Results agree to
//! 1.6e-9 relative, as before. The < 2 s and < 4 GiB goals are met; ≥ 10× is not, by ~5 %.
//! Where the rest goes: the soft-VI gather ~2.4 ns an entry per core (1.7 ns in isolation with
//! every array cache-resident), the forward push ~3 ns (a random read-modify-write of the
//! target's two visitations), the softmax ~0.15 s. `f32` probabilities, sorting tiles by
//! target, AVX-512 gathers with conflict detection (slower than scalar: 2.3 vs 1.7 ns),
//! removing every bounds check, prefetching V in soft VI or d in the push, and transparent huge
//! pages were each measured and gained nothing.
//!
//! Re-measured 2026-12-14 on a fresh VM of the same kind (2 cores, Ice Lake, 1.25 MB L2 a
//! core), where the code above ran 1.76 s against numpy's 11.1 s (6.3×: this machine runs
//! the L2-bound tiled passes slower and numpy's memory-bound ones faster than the last). After
//! (1) tiles of 64 K rows × 32 K states with `u16` row offsets (12 bytes an entry; a C model
//! of both loops showed these sizes 20 % and 10 % faster here than 128 K × 20 K), (2) a soft
//! maximum that shifts every state by the same amount where the reward is per state and
//! V_{t+1} spans at most 700/γ (no per-state maximum and no Q pass; `softmax.rs`), and (3) the
//! `exp` polynomial in fused multiply-adds: three runs, median of 3 each, lfdpipe 1.52, 1.58,
//! 1.58 s (soft VI ~0.75–0.81, forward D+F ~0.76–0.78), peak RSS 1.45 GiB; numpy/scipy 11.7,
//! 11.6, 11.5 s, 2.4 GiB: 7.7×, 7.3×, 7.3×. Results agree to 1.6e-9 relative, as before. On
//! this VM the ≥ 10× goal would need ~1.15 s. Where it goes (perf): the forward push ~0.75 s
//! (~3.4 ns an entry per core; with the row side kept cache-resident it is still ~2.9 ns), the
//! soft-VI gather ~0.5 s (~2.2 ns), the soft maximum ~0.2 s. Tried and dropped here: two
//! blocks per push task (slower: out no longer fits in L2), a push split into a contribution
//! pass and a scatter pass (15 % slower), prefetching 128 entries ahead (slower than 64) or
//! not at all (forward +10 %), Estrin's scheme for the `exp` (no faster than Horner's with
//! FMA), per-action-count compiled soft maxima (slower: the compiler vectorised them across
//! states with gathers). `f32` probabilities in the tiles would save ~0.1 s but change the
//! model by up to 6e-8 per entry, and are not used.
//!
//! Where the floor is, measured the next day on the same VM with a C model of both passes
//! (same tiles, 2 threads): reading the 407 MB of tile entries alone takes 18.3 ms a pass
//! (22 GB/s; 11.9 GB/s on one core), so the 28 tiled passes of an iteration cannot take less
//! than ~0.51 s at 12 bytes an entry. A backup takes 36–40 ms: the stream is half of it, and
//! neither V read from L1 (35 ms) nor the row sums kept in registers (33 ms) takes much more
//! off. A forward step takes 57 ms and scales with the cores (117 ms on one): with its row side
//! (π, d) L2-resident it is still 53 ms, with a cache-resident stream 54 ms, without the π reads
//! 43, without the d reads 48, without the scatter 45 — no single access dominates; each entry
//! simply costs ~3.3 ns of one core. Tried there and dropped: tiles sorted within by target
//! sub-block (67–80 ms), blocks of 24 K–48 K states (55–69 ms), non-temporal prefetches for
//! the stream (66–74 ms; the backup 42–58 ms), one 128-bit update of the two visitations
//! (56 ms, and it would change the bits), contributions batched before the scatter (68–79 ms),
//! a pull (transposed tiles, targets in order, the row side gathered at random: 82–128 ms); in
//! the bench, a flat loop over each reached state's entries for the sparse first steps (no
//! gain: their cost is the random updates, not branches). Re-measured with the peer: lfdpipe
//! 1.64 s (soft VI 0.83, forward 0.81), numpy/scipy 12.0 s: 7.3× (this VM was a little slower
//! than the day before for both).
//!
//! Environment: LFDPIPE_BENCH_STATES (default 837808), LFDPIPE_BENCH_REPEATS (default 3),
//! LFDPIPE_BENCH_DIR (where the MDP is written for the peer; default a temp dir),
//! LFDPIPE_BENCH_SKIP_PEER=1 to time lfdpipe alone.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use lfdpipe_algo::mdp::{
    model_feature_expectations_many, soft_value_iteration_into, Features, Mdp, SoftPolicy, Transition,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const N_ACTIONS: usize = 9;
const N_FEATURES: usize = 1401;
const HORIZON: usize = 15;
const MAX_SUCCESSORS: usize = 8;
const FEATURES_PER_STATE: usize = 10;
const START_STATES: usize = 100;
const LEARNING_RATE: f64 = 0.08;
const LAMBDA: f64 = 5.0;
const DISCOUNT: f64 = 1.0;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Random transitions in row order, generated lazily (no 34 M-entry intermediate list).
struct RandomTransitions {
    rng: ChaCha8Rng,
    n_states: usize,
    row: usize,
    pending: Vec<Transition>,
}

impl Iterator for RandomTransitions {
    type Item = Transition;
    fn next(&mut self) -> Option<Transition> {
        while self.pending.is_empty() {
            if self.row == self.n_states * N_ACTIONS {
                return None;
            }
            let (s, a) = (self.row / N_ACTIONS, self.row % N_ACTIONS);
            let m = self.rng.random_range(1..=MAX_SUCCESSORS);
            let weights: Vec<f64> = (0..m).map(|_| self.rng.random_range(0.01..1.0)).collect();
            let total: f64 = weights.iter().sum();
            for w in weights {
                let next = self.rng.random_range(0..self.n_states);
                self.pending.push(Transition {
                    s,
                    a,
                    next,
                    p: w / total,
                });
            }
            self.row += 1;
        }
        self.pending.pop()
    }
}

fn build_mdp(n_states: usize, seed: u64) -> Mdp {
    let transitions = RandomTransitions {
        rng: ChaCha8Rng::seed_from_u64(seed),
        n_states,
        row: 0,
        pending: Vec::new(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    let rows = (0..n_states)
        .map(|_| {
            let mut row: Vec<(u32, f64)> = (0..FEATURES_PER_STATE)
                .map(|_| (rng.random_range(0..N_FEATURES as u32), 1.0))
                .collect();
            row.sort_unstable_by_key(|e| e.0);
            row.dedup_by_key(|e| e.0);
            row
        })
        .collect();
    Mdp::new(
        n_states,
        N_ACTIONS,
        transitions,
        Features::StateSparse { k: N_FEATURES, rows },
    )
    .expect("random MDP")
}

fn start_distribution(n_states: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut p = vec![0.0; n_states];
    for _ in 0..START_STATES {
        p[rng.random_range(0..n_states)] += 1.0 / START_STATES as f64;
    }
    p
}

struct Problem {
    initial_d: Vec<f64>,
    initial_f: Vec<f64>,
    mu_tilde_d: Vec<f64>,
    mu_tilde_f: Vec<f64>,
    w_d: Vec<f64>,
    w_f: Vec<f64>,
}

struct Outcome {
    mu_d: Vec<f64>,
    mu_f: Vec<f64>,
    w_d: Vec<f64>,
    w_f: Vec<f64>,
    seconds: [f64; 3], // reward, soft value iteration, forward passes
}

/// Lines 8–13 of Algorithm 1 (λ is constant for one iteration from λ_0). `policy` is planned
/// into, reusing its memory from the previous repeat, as `irl::learn` does from one iteration
/// to the next.
fn iteration(mdp: &Mdp, pb: &Problem, policy: &mut SoftPolicy) -> Outcome {
    let t0 = Instant::now();
    let w: Vec<f64> = pb.w_d.iter().zip(&pb.w_f).map(|(a, b)| a + b).collect();
    let reward = mdp.compact_reward(&w).expect("reward");
    let t1 = Instant::now();
    soft_value_iteration_into(mdp, &reward, HORIZON, DISCOUNT, policy).expect("soft VI");
    drop(reward);
    let t2 = Instant::now();
    let mut mus =
        model_feature_expectations_many(mdp, policy, &[&pb.initial_d, &pb.initial_f], DISCOUNT).expect("forward");
    let t3 = Instant::now();
    let mu_f = mus.pop().expect("F");
    let mu_d = mus.pop().expect("D");
    let w_d = pb
        .w_d
        .iter()
        .zip(mu_d.iter().zip(&pb.mu_tilde_d))
        .map(|(w, (m, e))| w - LEARNING_RATE * (m - e))
        .collect();
    let w_f = mu_f.iter().zip(&pb.mu_tilde_f).map(|(m, e)| (m - e) / LAMBDA).collect();
    let secs = |a: Instant, b: Instant| (b - a).as_secs_f64();
    Outcome {
        mu_d,
        mu_f,
        w_d,
        w_f,
        seconds: [secs(t0, t1), secs(t1, t2), secs(t2, t3)],
    }
}

/// CPU seconds (user + system) of this process so far, from /proc/self/stat; 0 where unreadable.
/// Reported next to the wall times: on a shared machine it shows what the work itself cost.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // After the parenthesised command name come fields 3, 4, …; utime and stime are 14 and 15,
    // in clock ticks (100 a second on Linux).
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn peak_rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

fn write_raw<T, const N: usize>(dir: &Path, name: &str, values: impl Iterator<Item = T>, to_bytes: fn(T) -> [u8; N]) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(dir.join(name)).expect("create"));
    for v in values {
        out.write_all(&to_bytes(v)).expect("write");
    }
    out.flush().expect("flush");
}

/// The MDP and the problem as little-endian raw arrays plus meta.json, for the peer.
fn write_problem(dir: &Path, mdp: &Mdp, pb: &Problem, repeats: usize) {
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let f64s = f64::to_le_bytes;
    let mut indptr = Vec::with_capacity(n * na + 1);
    indptr.push(0i64);
    for s in 0..n {
        for a in 0..na {
            indptr.push(indptr.last().copied().unwrap_or(0) + mdp.successors(s, a).count() as i64);
        }
    }
    write_raw(dir, "t_indptr.i64", indptr.into_iter(), i64::to_le_bytes);
    let all = || (0..n).flat_map(move |s| (0..na).flat_map(move |a| mdp.successors(s, a)));
    write_raw(dir, "t_indices.i32", all().map(|e| e.0 as i32), i32::to_le_bytes);
    write_raw(dir, "t_data.f64", all().map(|e| e.1), f64s);
    let mut fptr = vec![0i64];
    for s in 0..n {
        fptr.push(fptr.last().copied().unwrap_or(0) + mdp.features_of(s, 0).count() as i64);
    }
    write_raw(dir, "f_indptr.i64", fptr.into_iter(), i64::to_le_bytes);
    let feats = || (0..n).flat_map(move |s| mdp.features_of(s, 0));
    write_raw(dir, "f_indices.i32", feats().map(|e| e.0 as i32), i32::to_le_bytes);
    write_raw(dir, "f_data.f64", feats().map(|e| e.1), f64s);
    for (name, v) in [
        ("initial_d.f64", &pb.initial_d),
        ("initial_f.f64", &pb.initial_f),
        ("mu_tilde_d.f64", &pb.mu_tilde_d),
        ("mu_tilde_f.f64", &pb.mu_tilde_f),
        ("w_d.f64", &pb.w_d),
        ("w_f.f64", &pb.w_f),
    ] {
        write_raw(dir, name, v.iter().copied(), f64s);
    }
    let meta = serde_json::json!({
        "n_states": n, "n_actions": na, "n_features": mdp.n_features(), "horizon": HORIZON,
        "discount": DISCOUNT, "learning_rate": LEARNING_RATE, "lambda": LAMBDA, "repeats": repeats,
    });
    std::fs::write(dir.join("meta.json"), meta.to_string()).expect("meta");
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// ‖a − b‖ / ‖b‖.
fn relative(a: &[f64], b: &[f64]) -> f64 {
    let diff: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm.max(f64::MIN_POSITIVE)
}

fn floats(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .expect(key)
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn main() {
    let n_states = env_usize("LFDPIPE_BENCH_STATES", 837_808);
    let repeats = env_usize("LFDPIPE_BENCH_REPEATS", 3).max(1);
    lfdpipe::memory::keep_freed_memory(); // as the irl stage does
    eprintln!(
        "IRLF iteration: {n_states} states × {N_ACTIONS} actions, {N_FEATURES} features, h = {HORIZON}, {} threads",
        rayon::current_num_threads()
    );
    let t = Instant::now();
    let mdp = build_mdp(n_states, 42);
    let build = t.elapsed().as_secs_f64();
    eprintln!("built the MDP ({} transitions) in {build:.1}s", mdp.n_transitions());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let initial_d = start_distribution(n_states, &mut rng);
    let initial_f = start_distribution(n_states, &mut rng);
    let mut random = |scale: f64| -> Vec<f64> { (0..N_FEATURES).map(|_| rng.random_range(-scale..scale)).collect() };
    let pb = Problem {
        mu_tilde_d: random(1.0).iter().map(|x| x.abs() * 0.2).collect(),
        mu_tilde_f: random(1.0).iter().map(|x| x.abs() * 0.2).collect(),
        w_d: random(1.0),
        w_f: random(0.1),
        initial_d,
        initial_f,
    };
    // Run 0 allocates the policy (452 MB, page faults included); the repeats after it plan into
    // the same memory, as every IRL iteration after the first does. The median is over those.
    let mut times = Vec::new();
    let mut ours = None;
    let mut policy = SoftPolicy::default();
    for i in 0..=repeats {
        let (t, cpu) = (Instant::now(), cpu_seconds());
        let out = iteration(&mdp, &pb, &mut policy);
        let secs = t.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - cpu;
        let [r, vi, fw] = out.seconds;
        let what = if i == 0 { " (first: fresh memory)" } else { "" };
        eprintln!(
            "  lfdpipe run {i}{what}: {secs:.3}s (reward {r:.3}, soft VI {vi:.3}, forward D+F {fw:.3}; {cpu:.2} CPU s)"
        );
        if i > 0 {
            times.push(secs);
        }
        ours = Some(out);
    }
    let ours = ours.expect("at least one repeat");
    let ours_s = median(times);
    let ours_rss = peak_rss_bytes();
    println!(
        "lfdpipe: {ours_s:.3} s per IRLF iteration (median of {repeats}), peak RSS {:.2} GiB (MDP build {build:.1}s)",
        ours_rss as f64 / (1u64 << 30) as f64
    );
    if std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok_and(|v| v == "1") {
        return;
    }
    let dir = std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join(format!("lfdpipe-bench-irlf-{n_states}")));
    std::fs::create_dir_all(&dir).expect("bench dir");
    write_problem(&dir, &mdp, &pb, repeats);
    drop(mdp); // the peer gets the machine's memory to itself
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/irlf_numpy.py");
    // The peer gets the allocator settings lfdpipe's IRL stage sets for itself (freed blocks
    // up to 256 MiB kept for reuse; `memory::keep_freed_memory`), so neither pays page faults
    // the other is spared.
    let threshold = (256u32 << 20).to_string();
    let out = Command::new("python3")
        .arg(&peer)
        .arg(&dir)
        .env("MALLOC_MMAP_THRESHOLD_", &threshold)
        .env("MALLOC_TRIM_THRESHOLD_", &threshold)
        .output()
        .expect("run python3");
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "peer failed");
    let text = String::from_utf8_lossy(&out.stdout);
    let json: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or("{}")).expect("peer JSON");
    let numpy_s = json["seconds_median"].as_f64().expect("seconds_median");
    let numpy_rss = json["peak_rss_bytes"].as_f64().expect("peak_rss_bytes");
    println!(
        "numpy/scipy: {numpy_s:.3} s per IRLF iteration (median of {repeats}), peak RSS {:.2} GiB",
        numpy_rss / (1u64 << 30) as f64
    );
    println!("ratio: lfdpipe is {:.1}× numpy/scipy", numpy_s / ours_s);
    let mut worst: f64 = 0.0;
    for (name, a, key) in [
        ("μ^π|_D", &ours.mu_d, "mu_d"),
        ("μ^π|_F", &ours.mu_f, "mu_f"),
        ("w^D", &ours.w_d, "w_d"),
        ("w^F", &ours.w_f, "w_f"),
    ] {
        let rel = relative(a, &floats(&json, key));
        println!("  {name}: relative difference {rel:.2e}");
        worst = worst.max(rel);
    }
    assert!(
        worst < 1e-6,
        "lfdpipe and numpy disagree: relative difference {worst:.2e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
