//! Forward passes: visitation and model feature expectations μ^π|_P (thesis eq 2.8).
//!
//! d_0 = P, D_t(s,a) = d_t(s)·π_t(a|s), d_{t+1}(s') = Σ_{s,a} D_t(s,a)·T(s,a,s').
//! Several start distributions share one pass (IRLF needs D and F every iteration): the
//! transition table and the policy, which dominate memory traffic, are then read once.

use super::blocks::{Entries, RowToState, Tiles};
use super::soft::{check_discount, check_policy, SoftPolicy, STATE_BLOCK};
use super::Mdp;
use crate::Result;
use rayon::prelude::*;

/// Σ_t γ^t D_t(s,a), indexed s·n_actions + a, from the initial distribution `initial`.
pub fn visitation(mdp: &Mdp, policy: &SoftPolicy, initial: &[f64], discount: f64) -> Result<Vec<f64>> {
    check(mdp, policy, &[initial], discount)?;
    Ok(forward(mdp, policy, &[initial], discount, true)
        .pop()
        .expect("one distribution in, one out"))
}

/// μ^π|_P = Σ_t γ^t Σ_{s,a} D_t(s,a)·φ(s,a) (thesis eq 2.8; γ = 1 for the thesis).
pub fn model_feature_expectations(mdp: &Mdp, policy: &SoftPolicy, initial: &[f64], discount: f64) -> Result<Vec<f64>> {
    Ok(model_feature_expectations_many(mdp, policy, &[initial], discount)?
        .pop()
        .expect("one in, one out"))
}

/// μ^π|_P for several initial distributions in one forward pass.
pub fn model_feature_expectations_many(
    mdp: &Mdp,
    policy: &SoftPolicy,
    initials: &[&[f64]],
    discount: f64,
) -> Result<Vec<Vec<f64>>> {
    check(mdp, policy, initials, discount)?;
    // With φ(s) the action sum Σ_a D_t(s,a) = d_t(s) is all that is needed: S entries instead
    // of S·A per distribution.
    let per_pair = !mdp.features.per_state;
    let visits = forward(mdp, policy, initials, discount, per_pair);
    // One distribution per thread (D and F for IRLF).
    Ok(visits.par_iter().map(|v| mdp.features.weighted_sum(v)).collect())
}

fn check(mdp: &Mdp, policy: &SoftPolicy, initials: &[&[f64]], discount: f64) -> Result<()> {
    check_policy(mdp, policy)?;
    check_discount(discount)?;
    for (j, p) in initials.iter().enumerate() {
        let name = if initials.len() == 1 {
            "initial".to_string()
        } else {
            format!("initial #{j}")
        };
        mdp.check_distribution(p, &name)?;
    }
    Ok(())
}

/// The shared pass. Returns per distribution Σ_t γ^t d_t(s) (S entries) or, with `per_pair`,
/// Σ_t γ^t D_t(s,a) (S·A entries).
///
/// Parallel scatter: states are cut into `chunks` contiguous ranges, each scattering into its
/// own buffer, summed in a fixed order. Results are therefore identical run to run for a given
/// thread count (the chunk count follows it; at most 8, to bound the buffers).
fn forward(mdp: &Mdp, policy: &SoftPolicy, initials: &[&[f64]], discount: f64, per_pair: bool) -> Vec<Vec<f64>> {
    let (n, na, m) = (mdp.n_states(), mdp.n_actions(), initials.len());
    let h = policy.horizon();
    // Interleaved: entry s·m + j is distribution j at state s, so one read of a CSR row serves all.
    let mut d = vec![0f64; n * m];
    for (j, p) in initials.iter().enumerate() {
        for (s, &x) in p.iter().enumerate() {
            d[s * m + j] = x;
        }
    }
    let acc_len = if per_pair { n * na * m } else { n * m };
    let mut acc = vec![0f64; acc_len];
    let chunks = rayon::current_num_threads().clamp(1, 8);
    let span = n.div_ceil(chunks);
    let mut bufs: Vec<Vec<f64>> = (0..chunks).map(|_| vec![0f64; n * m]).collect();
    let mut d_next: Vec<f64> = Vec::new();
    let mut weight = 1.0;
    let mut tiled = false;
    for t in 0..h {
        let pi = policy.step(t);
        // Accumulate γ^t d_t (or γ^t D_t) — parallel over states, each writes its own entries.
        if per_pair {
            acc.par_chunks_mut(STATE_BLOCK * na * m)
                .enumerate()
                .for_each(|(b, out)| {
                    for (i, cell) in out.chunks_mut(na * m).enumerate() {
                        let s = b * STATE_BLOCK + i;
                        for a in 0..na {
                            let pr = pi[s * na + a] as f64;
                            for j in 0..m {
                                cell[a * m + j] += weight * d[s * m + j] * pr;
                            }
                        }
                    }
                });
        } else {
            acc.par_iter_mut()
                .zip(d.par_iter())
                .for_each(|(x, &y)| *x += weight * y);
        }
        if t + 1 == h {
            break;
        }
        // Pushed tile by tile once most states are reached; before that (the first steps
        // from a few start states) the row-ordered scatter, which skips unreached states, does
        // far less work. Once tiled, tiled to the end (no more counting).
        tiled = tiled || (mdp.tiles.is_some() && d.iter().filter(|&&x| x != 0.0).count() * 8 >= d.len());
        if let Some(tiles) = mdp.tiles.as_ref().filter(|_| tiled) {
            d_next.resize(n * m, 0.0);
            push_tiled(mdp, tiles, pi, &d, &mut d_next, m);
            std::mem::swap(&mut d, &mut d_next);
            weight *= discount;
            continue;
        }
        bufs.par_iter_mut().enumerate().for_each(|(c, buf)| {
            let states = c * span..((c + 1) * span).min(n);
            // The distribution count as a constant for the usual cases (μ_D alone, μ_D with
            // μ_F): the scatter's inner loop then compiles to straight-line code.
            match m {
                1 => scatter::<1>(mdp, pi, &d, buf, states),
                2 => scatter::<2>(mdp, pi, &d, buf, states),
                _ => scatter_any(mdp, pi, &d, buf, states, m),
            }
        });
        // d_{t+1} = Σ_c buf_c, clearing the buffers for the next step in the same sweep.
        let mut all: Vec<&mut Vec<f64>> = bufs.iter_mut().collect();
        sum_and_clear(&mut d, &mut all, m);
        weight *= discount;
    }
    (0..m)
        .map(|j| acc.iter().skip(j).step_by(m).copied().collect())
        .collect()
}

/// buf[s'·M + j] += Σ_{s in states, a} d[s·M + j]·π(a|s)·T(s,a,s') for M distributions.
fn scatter<const M: usize>(mdp: &Mdp, pi: &[f32], d: &[f64], buf: &mut [f64], states: std::ops::Range<usize>) {
    let na = mdp.n_actions();
    for s in states {
        let ds: [f64; M] = std::array::from_fn(|j| d[s * M + j]);
        if ds.iter().all(|&x| x == 0.0) {
            continue; // unreached (common in the first steps from a few start states)
        }
        for a in 0..na {
            let r = s * na + a;
            let pr = pi[r] as f64;
            if pr == 0.0 {
                continue;
            }
            let mass: [f64; M] = std::array::from_fn(|j| ds[j] * pr);
            let row = mdp.ptr[r]..mdp.ptr[r + 1];
            for (&nx, &p) in mdp.next[row.clone()].iter().zip(&mdp.prob[row]) {
                let at = nx as usize * M;
                if let Some(dst) = buf.get_mut(at..at + M) {
                    for (o, x) in dst.iter_mut().zip(mass) {
                        *o += p * x;
                    }
                }
            }
        }
    }
}

/// out[s'·M + j] = Σ_{s, a} d[s·M + j]·π(a|s)·T(s,a,s'), a few target blocks per task taking
/// their tiles chunk by chunk: each task writes only its blocks (no per-thread buffers to sum;
/// the result does not depend on the thread count) and reads the row side in increasing order.
fn push_tiled(mdp: &Mdp, tiles: &Tiles, pi: &[f32], d: &[f64], out: &mut [f64], m: usize) {
    let to_state = tiles.row_to_state();
    let (chunk, block) = (tiles.chunk_states(), tiles.block_states());
    let chunk_rows = chunk * mdp.n_actions();
    debug_assert_eq!(pi.chunks(chunk_rows).len(), tiles.n_chunks());
    // Several blocks per task, so the row side is read fewer times.
    let group = (PUSH_STATES / block).max(1);
    out.par_chunks_mut(group * block * m).enumerate().for_each(|(g, out)| {
        out.fill(0.0);
        for (c, (pi, d)) in pi.chunks(chunk_rows).zip(d.chunks(chunk * m)).enumerate() {
            for (i, out) in out.chunks_mut(block * m).enumerate() {
                let pushed = Pushed {
                    entries: tiles.tile(c, g * group + i),
                    pi,
                    d,
                    to_state,
                };
                match m {
                    1 => pushed.add_into::<1>(out),
                    2 => pushed.add_into::<2>(out),
                    _ => pushed.add_into_any(out, m),
                }
            }
        }
    });
}

/// Target states one forward task pushes into: one block, 512 KB of two interleaved
/// visitations, in L2. Each task reads the whole row side (π and d, 43 MB a step on the
/// thesis-sized MDP), so fewer, larger groups would read less, but they no longer stay in L2:
/// with 32 K-state blocks, two per task (1 MB) measured ~20 % slower in a C model of the
/// loop; with the earlier 20 K ones, 80 K states 25 % slower. Those policy reads are what the
/// push waits on (see `PREFETCH_AHEAD`).
#[cfg(not(test))]
const PUSH_STATES: usize = 32_768;
/// In tests, two blocks of the small test tiles, so that several groups are pushed.
#[cfg(test)]
const PUSH_STATES: usize = 80;

/// How many entries ahead the push asks for the policy and target lines it will touch. The
/// policy's lines are the push's stall (each tile reads a chunk's π sparsely, every ninth
/// row or so, which the hardware prefetcher does not follow); asking for them and for the
/// target's visitations 64 entries ahead took the forward pass ~0.78 → ~0.67 s on the
/// thesis-sized MDP. Asking for d's lines as well, or for V's in soft VI, was slower.
const PREFETCH_AHEAD: usize = 64;

/// Ask for the cache line of `xs[i]` ahead of its use; nothing where `i` is out of range.
#[inline(always)]
fn prefetch<T>(xs: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < xs.len() {
        // SAFETY: a prefetch is a hint that never faults, and the address is in `xs`.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(xs.as_ptr().add(i).cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (xs, i);
}

/// One tile's entries and what their sources carry: the policy and distributions of the
/// tile's chunk of states.
struct Pushed<'a> {
    entries: Entries<'a>,
    pi: &'a [f32],
    d: &'a [f64],
    to_state: RowToState,
}

impl Pushed<'_> {
    /// For M distributions, M known at compile time (the IRLF case, D and F together, is 2):
    /// the interleaved values are taken as arrays, one bounds check per entry and side.
    fn add_into<const M: usize>(&self, out: &mut [f64]) {
        let (out, _) = out.as_chunks_mut::<M>();
        let (d, _) = self.d.as_chunks::<M>();
        let e = &self.entries;
        for (i, ((&r, &nx), &p)) in e.row.iter().zip(e.next).zip(e.prob).enumerate() {
            if let (Some(&ahead), Some(&to)) = (e.row.get(i + PREFETCH_AHEAD), e.next.get(i + PREFETCH_AHEAD)) {
                prefetch(self.pi, ahead as usize);
                prefetch(out, to as usize);
            }
            let (ds, pr) = (&d[self.to_state.state(r)], self.pi[r as usize] as f64);
            let o = &mut out[nx as usize];
            for j in 0..M {
                o[j] += p * (ds[j] * pr);
            }
        }
    }

    /// The same for any number of distributions (not a hot path: no prefetching).
    fn add_into_any(&self, out: &mut [f64], m: usize) {
        let e = &self.entries;
        for ((&r, &nx), &p) in e.row.iter().zip(e.next).zip(e.prob) {
            let (s, pr) = (self.to_state.state(r), self.pi[r as usize] as f64);
            let at = nx as usize * m;
            for j in 0..m {
                out[at + j] += p * (self.d[s * m + j] * pr);
            }
        }
    }
}

/// [`scatter`] for any number of distributions.
fn scatter_any(mdp: &Mdp, pi: &[f32], d: &[f64], buf: &mut [f64], states: std::ops::Range<usize>, m: usize) {
    let na = mdp.n_actions();
    let mut mass = vec![0f64; m];
    for s in states {
        let ds = &d[s * m..(s + 1) * m];
        if ds.iter().all(|&x| x == 0.0) {
            continue;
        }
        for a in 0..na {
            let r = s * na + a;
            let pr = pi[r] as f64;
            if pr == 0.0 {
                continue;
            }
            for (x, &y) in mass.iter_mut().zip(ds) {
                *x = y * pr;
            }
            let row = mdp.ptr[r]..mdp.ptr[r + 1];
            for (&nx, &p) in mdp.next[row.clone()].iter().zip(&mdp.prob[row]) {
                let dst = &mut buf[nx as usize * m..(nx as usize + 1) * m];
                for (o, &x) in dst.iter_mut().zip(&mass) {
                    *o += p * x;
                }
            }
        }
    }
}

/// out[i] = Σ_c bufs[c][i] (in chunk order) and bufs[c][i] = 0, in parallel over blocks.
fn sum_and_clear(out: &mut [f64], bufs: &mut [&mut Vec<f64>], m: usize) {
    let block = STATE_BLOCK * m;
    let mut slices: Vec<std::slice::ChunksMut<'_, f64>> = bufs.iter_mut().map(|b| b.chunks_mut(block)).collect();
    let mut work: Vec<(&mut [f64], Vec<&mut [f64]>)> = Vec::new();
    for o in out.chunks_mut(block) {
        let parts: Vec<&mut [f64]> = slices.iter_mut().map(|it| it.next().expect("same length")).collect();
        work.push((o, parts));
    }
    work.into_par_iter().for_each(|(o, mut parts)| {
        for (i, x) in o.iter_mut().enumerate() {
            let mut sum = 0.0;
            for part in parts.iter_mut() {
                sum += part[i];
                part[i] = 0.0;
            }
            *x = sum;
        }
    });
}
