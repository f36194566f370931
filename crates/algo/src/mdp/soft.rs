//! Finite-horizon soft value iteration (thesis eq 3.12) and the time-indexed policy it yields.

use super::blocks::Tiles;
use super::softmax::{soft_max_shared_shift, soft_max_states, MAX_SHARED_SPREAD};
use super::Mdp;
use crate::{AlgoError, Result};
use rayon::prelude::*;

/// States per parallel task: large enough that the scratch buffer and task overhead vanish,
/// small enough that two cores stay balanced on the 837,808-state MDP.
pub(crate) const STATE_BLOCK: usize = 2048;

/// π_t(a|s) for t = 0..horizon (t = 0 is the first decision).
///
/// Probabilities are stored as `f32`: the thesis-sized policy (15 × 837,808 × 9) is 113 M
/// entries, 452 MB in `f32` against 905 MB in `f64`. They are computed in `f64` and rounded
/// once, so each is within a relative 6e-8 of the exact value; all sums over them (visitations,
/// feature expectations) are accumulated in `f64`.
///
/// `SoftPolicy::default()` is empty (horizon 0, no states): something to plan into with
/// [`soft_value_iteration_into`].
#[derive(Debug, Clone, Default)]
pub struct SoftPolicy {
    horizon: usize,
    n_states: usize,
    n_actions: usize,
    probs: Vec<f32>,
    /// V_0(s), the soft value of the first decision (log partition function per start state).
    values0: Vec<f64>,
}

impl SoftPolicy {
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    pub fn n_states(&self) -> usize {
        self.n_states
    }

    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// π_t(a|s); 0 when t, s or a is out of range.
    pub fn prob(&self, t: usize, s: usize, a: usize) -> f64 {
        if t < self.horizon && s < self.n_states && a < self.n_actions {
            self.probs[(t * self.n_states + s) * self.n_actions + a] as f64
        } else {
            0.0
        }
    }

    /// The n_actions probabilities π_t(·|s); empty when t or s is out of range.
    pub fn values_at(&self, t: usize, s: usize) -> &[f32] {
        if t < self.horizon && s < self.n_states {
            let at = (t * self.n_states + s) * self.n_actions;
            &self.probs[at..at + self.n_actions]
        } else {
            &[]
        }
    }

    /// The mean of ln π_t(a|s) over demonstration steps (t, s, a) with t inside the horizon,
    /// and how many steps that was; None when no step is inside. A probability that rounds to
    /// 0 in f32 counts as the smallest positive f32 (ln ≈ −103), so one such step weighs as a
    /// very unlikely action rather than making the mean −∞.
    pub fn mean_log_likelihood(&self, steps: impl IntoIterator<Item = (usize, usize, usize)>) -> Option<(f64, usize)> {
        let (mut total, mut n) = (0.0, 0usize);
        for (t, s, a) in steps {
            if t < self.horizon && s < self.n_states && a < self.n_actions {
                total += self.prob(t, s, a).max(f64::from(f32::MIN_POSITIVE)).ln();
                n += 1;
            }
        }
        (n > 0).then(|| (total / n as f64, n))
    }

    /// All probabilities of step t, indexed s·n_actions + a.
    pub(crate) fn step(&self, t: usize) -> &[f32] {
        let len = self.n_states * self.n_actions;
        &self.probs[t * len..(t + 1) * len]
    }

    /// V_0(s) = log Σ_a exp Q_0(s, a): the soft value of each start state. Σ_s P(s)·V_0(s) is
    /// the log partition function of the maximum causal entropy dual; −∞ where every action of
    /// s leads to a −∞ reward.
    pub fn soft_values(&self) -> &[f64] {
        &self.values0
    }
}

/// Finite-horizon soft value iteration (thesis eq 3.12) with V_h = 0:
/// Q_t(s,a) = r(s,a) + γ Σ_s' T(s,a,s') V_{t+1}(s'), V_t(s) = log Σ_a exp Q_t(s,a),
/// π_t(a|s) = exp(Q_t(s,a) − V_t(s)). `discount` = 1.0 is the thesis' undiscounted horizon.
///
/// `reward` is indexed s·n_actions + a (see [`Mdp::reward`]), or has one entry per state,
/// shared by all its actions (see [`Mdp::compact_reward`]; 1/n_actions of the memory and of
/// the traffic per backup). −∞ entries forbid an action: it gets probability 0 and no NaN
/// arises. A state whose actions are all −∞ has V_t = −∞ and gets
/// the uniform policy (any choice is infinitely bad there; uniform keeps the forward pass a
/// proper distribution). NaN and +∞ rewards are errors.
pub fn soft_value_iteration(mdp: &Mdp, reward: &[f64], horizon: usize, discount: f64) -> Result<SoftPolicy> {
    let mut policy = SoftPolicy::default();
    soft_value_iteration_into(mdp, reward, horizon, discount, &mut policy)?;
    Ok(policy)
}

/// [`soft_value_iteration`] into an existing policy, whose memory is reused when it has the
/// same size (an IRL loop plans once per iteration; at the thesis' size the policy is 452 MB,
/// and fresh pages cost ~0.2 s an iteration in page faults). On error `policy` is left empty.
pub fn soft_value_iteration_into(
    mdp: &Mdp,
    reward: &[f64],
    horizon: usize,
    discount: f64,
    policy: &mut SoftPolicy,
) -> Result<()> {
    let mut probs = std::mem::take(&mut policy.probs);
    let mut v_next = std::mem::take(&mut policy.values0);
    *policy = SoftPolicy::default();
    let (n, na) = (mdp.n_states(), mdp.n_actions());
    let per_state = reward.len() == n && na > 1;
    if !per_state && reward.len() != n * na {
        return Err(AlgoError::input(format!(
            "reward: {} entries given, expected n_states·n_actions = {}·{} = {} (or n_states, one \
             per state for all its actions)",
            reward.len(),
            n,
            na,
            n * na
        )));
    }
    if let Some(i) = reward.iter().position(|r| r.is_nan() || *r == f64::INFINITY) {
        let at = if per_state {
            format!("state {i}")
        } else {
            format!("state {}, action {}", i / na, i % na)
        };
        return Err(AlgoError::input(format!(
            "reward[{i}] ({at}) is {}; rewards must be finite or −∞",
            reward[i]
        )));
    }
    let reward = Rewards {
        values: reward,
        per_state,
        na,
    };
    if horizon == 0 {
        return Err(AlgoError::config("horizon must be at least 1"));
    }
    check_discount(discount)?;
    let len = n
        .checked_mul(na)
        .and_then(|l| l.checked_mul(horizon))
        .ok_or_else(|| AlgoError::too_large("horizon × n_states × n_actions overflows"))?;
    // Every entry is written below (each step fills all its states), so reused memory needs
    // no clearing; V_h = 0.
    probs.resize(len, 0.0);
    v_next.clear();
    v_next.resize(n, 0.0);
    let mut v_cur = vec![0f64; n];
    for t in (0..horizon).rev() {
        // At the last step V_{t+1} = 0 and with γ = 0 the future never counts: skipping the
        // backup there also avoids 0·(−∞).
        let future = t + 1 < horizon && discount != 0.0;
        let finish = Finish {
            reward,
            discount: future.then_some(discount),
            shared_hi: (future && reward.per_state)
                .then(|| shared_shift(&v_next, discount))
                .flatten(),
        };
        let step = &mut probs[t * n * na..(t + 1) * n * na];
        if let (true, Some(tiles)) = (future, &mdp.tiles) {
            let backup = Backup {
                mdp,
                finish,
                v_next: &v_next,
            };
            backup.tiled(tiles, step, &mut v_cur);
            std::mem::swap(&mut v_cur, &mut v_next);
            continue;
        }
        step.par_chunks_mut(STATE_BLOCK * na)
            .zip(v_cur.par_chunks_mut(STATE_BLOCK))
            .enumerate()
            .for_each(|(b, (pi, v))| {
                let mut ev = vec![0f64; GROUP * na];
                let mut row_of: Vec<u32> = Vec::new();
                let first = b * STATE_BLOCK;
                for g in (0..v.len()).step_by(GROUP) {
                    let states = g..(g + GROUP).min(v.len());
                    let rows = (first + states.start) * na..(first + states.end) * na;
                    let q = &mut ev[..rows.len()];
                    if future {
                        expected_values(mdp, &v_next, rows.clone(), &mut row_of, q);
                    }
                    finish.soft_max(q, rows.start, &mut pi[g * na..states.end * na], &mut v[states]);
                }
            });
        std::mem::swap(&mut v_cur, &mut v_next);
    }
    // After the final swap V_0 is in v_next.
    *policy = SoftPolicy {
        horizon,
        n_states: n,
        n_actions: na,
        probs,
        values0: v_next,
    };
    Ok(())
}

/// One backup Q_t = r + γ·T·V_{t+1}, V_t = softmax, over the tiles.
struct Backup<'a> {
    mdp: &'a Mdp,
    finish: Finish<'a>,
    v_next: &'a [f64],
}

impl Backup<'_> {
    /// One task per chunk of states: its rows' expected values are summed tile by tile (one
    /// block of V at a time, so that block and the chunk's sums stay in L2) into a scratch
    /// buffer, then turned into Q, V and π in place.
    fn tiled(&self, tiles: &Tiles, pi: &mut [f32], v_cur: &mut [f64]) {
        let na = self.mdp.n_actions();
        let span = tiles.chunk_states();
        pi.par_chunks_mut(span * na)
            .zip(v_cur.par_chunks_mut(span))
            .enumerate()
            .for_each_init(Vec::new, |ev, (c, (pi, v))| {
                let r0 = c * span * na;
                ev.clear();
                ev.resize(pi.len(), 0.0);
                let block = tiles.block_states();
                debug_assert_eq!(self.v_next.chunks(block).len(), tiles.n_blocks());
                for (b, v_block) in self.v_next.chunks(block).enumerate() {
                    let e = tiles.tile(c, b);
                    for ((&r, &nx), &p) in e.row.iter().zip(e.next).zip(e.prob) {
                        ev[r as usize] += p * v_block[nx as usize];
                    }
                }
                self.finish.soft_max(ev, r0, pi, v);
            });
    }
}

/// States whose expected values are computed in one flat pass: ~40 entries each on the
/// thesis-sized MDP, so the scratch stays in L1.
const GROUP: usize = 64;

/// ev[r − rows.start] = Σ_j prob[j]·v[next[j]] over the entries j of row r, for r in rows.
///
/// One flat loop over the rows' entries, each adding into its row's slot, rather than a loop per
/// row: rows have 1..=8 entries in random order, and the branch mispredicted at the end of each
/// row discards the gathers issued beyond it, so a row-wise loop has ~4 cache misses in flight
/// instead of dozens (~2× slower on the thesis-sized MDP). The additions per row happen in the
/// same order, from 0, as in a row-wise loop: the result is the same to the bit.
fn expected_values(mdp: &Mdp, v: &[f64], rows: std::ops::Range<usize>, row_of: &mut Vec<u32>, ev: &mut [f64]) {
    let ptr = &mdp.ptr[rows.start..=rows.end];
    let (base, end) = (ptr[0], ptr[ptr.len() - 1]);
    // The row of each entry. Rows are written in order, each over 8 slots from its start
    // (overwritten by the rows after it), so rows of up to 8 entries need no branch on their
    // length; longer rows complete theirs in a loop.
    row_of.clear();
    row_of.resize(end - base + 8, 0);
    for (i, w) in ptr.windows(2).enumerate() {
        let (lo, hi) = (w[0] - base, w[1] - base);
        row_of[lo..lo + 8].fill(i as u32);
        for x in row_of.iter_mut().take(hi).skip(lo + 8) {
            *x = i as u32;
        }
    }
    let ev = &mut ev[..rows.len()];
    ev.fill(0.0);
    for ((&nx, &p), &i) in mdp.next[base..end]
        .iter()
        .zip(&mdp.prob[base..end])
        .zip(&row_of[..end - base])
    {
        ev[i as usize] += p * v[nx as usize];
    }
}

/// The rewards of a soft VI, per (s, a) row or per state.
#[derive(Clone, Copy)]
struct Rewards<'a> {
    values: &'a [f64],
    per_state: bool,
    na: usize,
}

impl Rewards<'_> {
    /// For the rows from `first_row` on (whole states), q = r + γ·q in place, the expected
    /// values becoming Q values, or q = r where there is no future (`None`). A −∞ reward stays
    /// −∞ (never −∞ + γ·x, and never 0·(−∞)).
    fn into_q(self, q: &mut [f64], first_row: usize, discount: Option<f64>) {
        let q_value = |r: f64, ev: f64| match discount {
            Some(g) if r != f64::NEG_INFINITY => r + g * ev,
            _ => r,
        };
        if self.per_state {
            let states = q.chunks_exact_mut(self.na).zip(&self.values[first_row / self.na..]);
            for (qs, &r) in states {
                for x in qs {
                    *x = q_value(r, *x);
                }
            }
        } else {
            for (x, &r) in q.iter_mut().zip(&self.values[first_row..]) {
                *x = q_value(r, *x);
            }
        }
    }
}

/// How one step turns expected values into Q, V and π.
#[derive(Clone, Copy)]
struct Finish<'a> {
    reward: Rewards<'a>,
    /// γ where the step has a future (`None` at the last step, or with γ = 0).
    discount: Option<f64>,
    /// The largest finite V_{t+1}, where the rewards are per state and the finite V_{t+1} lie
    /// close enough together for [`soft_max_shared_shift`].
    shared_hi: Option<f64>,
}

impl Finish<'_> {
    /// For the rows from `first_row` on (whole states), whose expected values are in `q`
    /// (overwritten): V and π of their states.
    fn soft_max(self, q: &mut [f64], first_row: usize, pi: &mut [f32], v: &mut [f64]) {
        let na = self.reward.na;
        match (self.shared_hi, self.discount) {
            (Some(hi), Some(g)) => soft_max_shared_shift(q, na, (g, hi), &self.reward.values[first_row / na..], pi, v),
            _ => {
                self.reward.into_q(q, first_row, self.discount);
                soft_max_states(q, na, pi, v);
            }
        }
    }
}

/// The largest finite value of `v` where γ·(largest − smallest) over the finite values is at
/// most [`MAX_SHARED_SPREAD`] (0 where none is finite: every expected value is then −∞).
fn shared_shift(v: &[f64], discount: f64) -> Option<f64> {
    let (lo, hi) = v
        .par_iter()
        .filter(|x| x.is_finite())
        .fold(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |(lo, hi), &x| (lo.min(x), hi.max(x)),
        )
        .reduce(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    if lo > hi {
        return Some(0.0);
    }
    (discount * (hi - lo) <= MAX_SHARED_SPREAD).then_some(hi)
}

pub(crate) fn check_discount(discount: f64) -> Result<()> {
    if !(0.0..=1.0).contains(&discount) {
        return Err(AlgoError::config(format!(
            "discount {discount} must be in [0, 1] (1 = the thesis' undiscounted horizon)"
        )));
    }
    Ok(())
}

pub(crate) fn check_policy(mdp: &Mdp, policy: &SoftPolicy) -> Result<()> {
    if policy.n_states != mdp.n_states() || policy.n_actions != mdp.n_actions() {
        return Err(AlgoError::input(format!(
            "policy is for {} states × {} actions but the MDP has {} × {}; plan it on this MDP",
            policy.n_states,
            policy.n_actions,
            mdp.n_states(),
            mdp.n_actions()
        )));
    }
    Ok(())
}
