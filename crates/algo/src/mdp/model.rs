//! The finite MDP: transitions in compressed sparse rows, features in compressed sparse rows.
//!
//! Rows are state-action pairs `r = s·n_actions + a`. Successor indices are `u32` (the thesis'
//! largest MDP has 837,808 states) so the transition table of a large MDP is 12 bytes per entry;
//! probabilities stay `f64` because the backups sum many of them and the rows must sum to 1.

use super::blocks::Tiles;
use crate::{AlgoError, Result};
use rayon::prelude::*;

/// One entry of the transition function T(s, a, next) = p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub s: usize,
    pub a: usize,
    pub next: usize,
    pub p: f64,
}

/// The features φ(s, a) (or φ(s), shared by all actions of a state); `k` features.
#[derive(Debug, Clone, PartialEq)]
pub enum Features {
    /// `n_states × k`, row-major.
    StateDense { k: usize, values: Vec<f64> },
    /// Per state: (feature, value) pairs.
    StateSparse { k: usize, rows: Vec<Vec<(u32, f64)>> },
    /// `(n_states·n_actions) × k`, row `s·n_actions + a`.
    StateActionDense { k: usize, values: Vec<f64> },
    /// Per state-action row `s·n_actions + a`: (feature, value) pairs.
    StateActionSparse { k: usize, rows: Vec<Vec<(u32, f64)>> },
}

/// Features in CSR form; dense input is stored without its zeros.
#[derive(Debug, Clone)]
pub(crate) struct FeatureRows {
    /// true: one row per state (φ(s)); false: one row per state-action pair.
    pub(crate) per_state: bool,
    pub(crate) k: usize,
    pub(crate) ptr: Vec<usize>,
    pub(crate) idx: Vec<u32>,
    pub(crate) val: Vec<f64>,
}

impl FeatureRows {
    pub(crate) fn row(&self, r: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let span = self.ptr[r]..self.ptr[r + 1];
        self.idx[span.clone()]
            .iter()
            .map(|&i| i as usize)
            .zip(self.val[span].iter().copied())
    }

    /// Σ_rows weight[row]·φ(row): feature expectations from a visitation (per state or per pair).
    pub(crate) fn weighted_sum(&self, weight: &[f64]) -> Vec<f64> {
        let mut mu = vec![0.0; self.k];
        for (r, &w) in weight.iter().enumerate() {
            if w != 0.0 {
                for (i, v) in self.row(r) {
                    mu[i] += w * v;
                }
            }
        }
        mu
    }
}

/// A finite MDP with features. Built only through [`Mdp::new`], which validates everything, so
/// the algorithms can index without checks.
#[derive(Debug, Clone)]
pub struct Mdp {
    n_states: usize,
    n_actions: usize,
    /// Row r's successors are `next[ptr[r]..ptr[r+1]]`, sorted, without duplicates or zeros.
    pub(crate) ptr: Vec<usize>,
    pub(crate) next: Vec<u32>,
    pub(crate) prob: Vec<f64>,
    pub(crate) features: FeatureRows,
    /// The same entries cut into tiles, for large MDPs (see `blocks`).
    pub(crate) tiles: Option<Tiles>,
}

/// How far a row's probabilities may sum from 1.
const ROW_SUM_TOLERANCE: f64 = 1e-6;

impl Mdp {
    /// Validates the transitions (indices in range, p ≥ 0 and finite, every (s, a) row summing to
    /// 1 within 1e-6 — a row without transitions is an error naming s and a) and the features
    /// (shape, indices < k, finite values). Duplicate (s, a, next) entries are ADDED; entries
    /// with p = 0 are dropped (so that 0·(−∞) never arises in a backup).
    pub fn new(
        n_states: usize,
        n_actions: usize,
        transitions: impl IntoIterator<Item = Transition>,
        features: Features,
    ) -> Result<Mdp> {
        if n_states == 0 || n_actions == 0 {
            return Err(AlgoError::input(format!(
                "Mdp: n_states ({n_states}) and n_actions ({n_actions}) must both be at least 1"
            )));
        }
        if n_states > u32::MAX as usize {
            return Err(AlgoError::too_large(format!(
                "Mdp: n_states {n_states} exceeds the supported {}",
                u32::MAX
            )));
        }
        let n_rows = n_states.checked_mul(n_actions).ok_or_else(|| {
            AlgoError::too_large(format!("Mdp: n_states·n_actions ({n_states}·{n_actions}) overflows"))
        })?;
        if n_rows > u32::MAX as usize {
            return Err(AlgoError::too_large(format!(
                "Mdp: {n_rows} state-action pairs exceed the supported {}",
                u32::MAX
            )));
        }
        let (ptr, next, prob) = build_rows(n_states, n_actions, n_rows, transitions)?;
        let features = build_features(n_states, n_rows, features)?;
        let tiles = Tiles::build(n_states, n_actions, &ptr, &next, &prob);
        Ok(Mdp {
            n_states,
            n_actions,
            ptr,
            next,
            prob,
            features,
            tiles,
        })
    }

    /// This MDP with its tiles rebuilt at (chunk, block) states each (`None`: without), so
    /// tests can run the tiled passes on small MDPs and compare them with the plain ones.
    #[cfg(test)]
    pub(crate) fn with_tiles(mut self, sizes: Option<(usize, usize)>) -> Mdp {
        let (n, na) = (self.n_states, self.n_actions);
        self.tiles = sizes.and_then(|s| Tiles::with_sizes(n, na, s, &self.ptr, &self.next, &self.prob));
        self
    }

    pub fn n_states(&self) -> usize {
        self.n_states
    }

    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    pub fn n_features(&self) -> usize {
        self.features.k
    }

    /// Whether the features are φ(s) (the same for every action of a state).
    pub fn state_features(&self) -> bool {
        self.features.per_state
    }

    /// Number of stored (s, a, next) entries.
    pub fn n_transitions(&self) -> usize {
        self.next.len()
    }

    /// (next, p) for the pair (s, a), sorted by next. Out-of-range s or a yields nothing.
    pub fn successors(&self, s: usize, a: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let span = if s < self.n_states && a < self.n_actions {
            let r = s * self.n_actions + a;
            self.ptr[r]..self.ptr[r + 1]
        } else {
            0..0
        };
        self.next[span.clone()]
            .iter()
            .map(|&n| n as usize)
            .zip(self.prob[span].iter().copied())
    }

    /// The nonzero features (index, value) of (s, a). Out-of-range s or a yields nothing.
    pub fn features_of(&self, s: usize, a: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let row = if s >= self.n_states || a >= self.n_actions {
            None
        } else if self.features.per_state {
            Some(s)
        } else {
            Some(s * self.n_actions + a)
        };
        row.into_iter().flat_map(|r| self.features.row(r))
    }

    /// r(s, a) = wᵀφ(s, a), indexed s·n_actions + a. Non-finite weights are an error (a −∞
    /// reward is meant to be built by the caller, not to come out of a diverged weight).
    pub fn reward(&self, w: &[f64]) -> Result<Vec<f64>> {
        if self.features.per_state {
            let per_state = self.compact_reward(w)?;
            Ok(per_state
                .iter()
                .flat_map(|&r| std::iter::repeat_n(r, self.n_actions))
                .collect())
        } else {
            self.check_weights(w, "w")?;
            Ok((0..self.n_states * self.n_actions)
                .map(|r| self.feature_dot(r, w))
                .collect())
        }
    }

    /// φ(row)·w for one feature row (a state's or a pair's, as the features are stored).
    fn feature_dot(&self, row: usize, w: &[f64]) -> f64 {
        self.features.row(row).map(|(i, v)| w[i] * v).sum()
    }

    /// The reward in its smallest form for [`super::soft_value_iteration`]: one entry per state
    /// where the features are state features (every action of a state has the same reward), as
    /// [`Self::reward`] otherwise. At the thesis' size 6.7 MB instead of 60 MB, read once per
    /// backup.
    pub fn compact_reward(&self, w: &[f64]) -> Result<Vec<f64>> {
        if self.features.per_state {
            self.check_weights(w, "w")?;
            Ok((0..self.n_states)
                .into_par_iter()
                .map(|s| self.feature_dot(s, w))
                .collect())
        } else {
            self.reward(w)
        }
    }

    pub(crate) fn check_weights(&self, w: &[f64], name: &str) -> Result<()> {
        if w.len() != self.features.k {
            return Err(AlgoError::input(format!(
                "{name}: {} weights given, the MDP has {} features; pass one weight per feature",
                w.len(),
                self.features.k
            )));
        }
        if let Some(i) = w.iter().position(|x| !x.is_finite()) {
            return Err(AlgoError::input(format!("{name}[{i}] = {} is not finite", w[i])));
        }
        Ok(())
    }

    /// Checks a distribution over states: length n_states, entries ≥ 0 and finite, sum 1.
    pub(crate) fn check_distribution(&self, p: &[f64], name: &str) -> Result<()> {
        if p.len() != self.n_states {
            return Err(AlgoError::input(format!(
                "{name}: {} entries given, the MDP has {} states; pass one probability per state",
                p.len(),
                self.n_states
            )));
        }
        if let Some(i) = p.iter().position(|x| !x.is_finite() || *x < 0.0) {
            return Err(AlgoError::input(format!(
                "{name}[{i}] = {} must be finite and ≥ 0",
                p[i]
            )));
        }
        let sum: f64 = p.iter().sum();
        if (sum - 1.0).abs() > ROW_SUM_TOLERANCE {
            return Err(AlgoError::input(format!("{name} sums to {sum}, not 1; normalise it")));
        }
        Ok(())
    }
}

type Rows = (Vec<usize>, Vec<u32>, Vec<f64>);

fn build_rows(
    n_states: usize,
    n_actions: usize,
    n_rows: usize,
    transitions: impl IntoIterator<Item = Transition>,
) -> Result<Rows> {
    // One buffered copy (16 bytes an entry) and in-place compaction: the thesis-sized MDP has
    // ~34 M entries, so per-row vectors or a second copy would cost more than the result.
    let mut rows: Vec<u32> = Vec::new();
    let mut next: Vec<u32> = Vec::new();
    let mut prob: Vec<f64> = Vec::new();
    let mut count = vec![0usize; n_rows + 1];
    let mut in_order = true;
    for t in transitions {
        if t.s >= n_states || t.a >= n_actions || t.next >= n_states {
            return Err(AlgoError::input(format!(
                "transition (s={}, a={}, next={}) is out of range: the MDP has {n_states} states and {n_actions} actions",
                t.s, t.a, t.next
            )));
        }
        if !t.p.is_finite() || t.p < 0.0 {
            return Err(AlgoError::input(format!(
                "transition (s={}, a={}, next={}) has probability {}; probabilities must be finite and ≥ 0",
                t.s, t.a, t.next, t.p
            )));
        }
        if t.p == 0.0 {
            continue;
        }
        let r = (t.s * n_actions + t.a) as u32;
        in_order &= rows.last().is_none_or(|&last| last <= r);
        count[r as usize + 1] += 1;
        rows.push(r);
        next.push(t.next as u32);
        prob.push(t.p);
    }
    for r in 0..n_rows {
        count[r + 1] += count[r];
    }
    if !in_order {
        // Counting sort by row (stable), only when the caller did not list rows in order.
        let mut fill = count.clone();
        let mut sorted_next = vec![0u32; next.len()];
        let mut sorted_prob = vec![0f64; prob.len()];
        for (i, &r) in rows.iter().enumerate() {
            let at = &mut fill[r as usize];
            sorted_next[*at] = next[i];
            sorted_prob[*at] = prob[i];
            *at += 1;
        }
        next = sorted_next;
        prob = sorted_prob;
    }
    drop(rows);
    // Sort each row by successor, add duplicates, and compact in place (the write position never
    // passes the read position).
    let mut ptr = Vec::with_capacity(n_rows + 1);
    ptr.push(0);
    let mut row: Vec<(u32, f64)> = Vec::new();
    let mut w = 0;
    for r in 0..n_rows {
        row.clear();
        row.extend(
            next[count[r]..count[r + 1]]
                .iter()
                .copied()
                .zip(prob[count[r]..count[r + 1]].iter().copied()),
        );
        row.sort_unstable_by_key(|e| e.0);
        let start = w;
        let mut sum = 0.0;
        for &(n, p) in &row {
            sum += p;
            if w > start && next[w - 1] == n {
                prob[w - 1] += p;
            } else {
                next[w] = n;
                prob[w] = p;
                w += 1;
            }
        }
        let (s, a) = (r / n_actions, r % n_actions);
        if w == start {
            return Err(AlgoError::input(format!(
                "state {s} action {a} has no transitions; every (s, a) needs successors summing to 1 (add a self-loop for an absorbing state)"
            )));
        }
        if (sum - 1.0).abs() > ROW_SUM_TOLERANCE {
            return Err(AlgoError::input(format!(
                "transitions of state {s} action {a} sum to {sum}, not 1 (tolerance {ROW_SUM_TOLERANCE})"
            )));
        }
        ptr.push(w);
    }
    next.truncate(w);
    prob.truncate(w);
    next.shrink_to_fit();
    prob.shrink_to_fit();
    Ok((ptr, next, prob))
}

fn build_features(n_states: usize, n_rows: usize, features: Features) -> Result<FeatureRows> {
    let (per_state, k) = match &features {
        Features::StateDense { k, .. } | Features::StateSparse { k, .. } => (true, *k),
        Features::StateActionDense { k, .. } | Features::StateActionSparse { k, .. } => (false, *k),
    };
    let rows = if per_state { n_states } else { n_rows };
    let what = if per_state { "states" } else { "state-action pairs" };
    if k > u32::MAX as usize {
        return Err(AlgoError::too_large(format!(
            "features: k = {k} exceeds the supported {}",
            u32::MAX
        )));
    }
    let mut out = FeatureRows {
        per_state,
        k,
        ptr: Vec::with_capacity(rows + 1),
        idx: Vec::new(),
        val: Vec::new(),
    };
    out.ptr.push(0);
    match features {
        Features::StateDense { values, .. } | Features::StateActionDense { values, .. } => {
            if values.len() != rows * k {
                return Err(AlgoError::input(format!(
                    "features: dense values have {} entries, expected {rows} {what} × {k} features = {}",
                    values.len(),
                    rows * k
                )));
            }
            for r in 0..rows {
                for (i, &v) in values[r * k..(r + 1) * k].iter().enumerate() {
                    push_feature(&mut out, r, i as u32, v)?;
                }
                out.ptr.push(out.idx.len());
            }
        }
        Features::StateSparse { rows: given, .. } | Features::StateActionSparse { rows: given, .. } => {
            if given.len() != rows {
                return Err(AlgoError::input(format!(
                    "features: {} sparse rows given, expected one per {what} ({rows})",
                    given.len()
                )));
            }
            for (r, mut row) in given.into_iter().enumerate() {
                row.sort_unstable_by_key(|e| e.0);
                if let Some(w) = row.windows(2).find(|w| w[0].0 == w[1].0) {
                    return Err(AlgoError::input(format!(
                        "features: row {r} lists feature {} twice",
                        w[0].0
                    )));
                }
                for (i, v) in row {
                    push_feature(&mut out, r, i, v)?;
                }
                out.ptr.push(out.idx.len());
            }
        }
    }
    Ok(out)
}

fn push_feature(out: &mut FeatureRows, r: usize, i: u32, v: f64) -> Result<()> {
    if i as usize >= out.k {
        return Err(AlgoError::input(format!(
            "features: row {r} has feature index {i}, but k = {}",
            out.k
        )));
    }
    if !v.is_finite() {
        return Err(AlgoError::input(format!(
            "features: row {r} feature {i} is {v}; feature values must be finite"
        )));
    }
    if v != 0.0 {
        out.idx.push(i);
        out.val.push(v);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: usize, a: usize, next: usize, p: f64) -> Transition {
        Transition { s, a, next, p }
    }

    fn feats(n: usize) -> Features {
        Features::StateDense {
            k: 1,
            values: vec![1.0; n],
        }
    }

    #[test]
    fn duplicates_add_and_rows_sort() {
        let m = Mdp::new(
            2,
            1,
            [t(0, 0, 1, 0.25), t(0, 0, 0, 0.5), t(0, 0, 1, 0.25), t(1, 0, 1, 1.0)],
            feats(2),
        )
        .expect("valid");
        assert_eq!(m.successors(0, 0).collect::<Vec<_>>(), vec![(0, 0.5), (1, 0.5)]);
        assert_eq!(m.n_transitions(), 3);
    }

    #[test]
    fn rows_given_out_of_order_are_sorted() {
        let m = Mdp::new(
            2,
            2,
            [
                t(1, 1, 0, 1.0),
                t(0, 1, 1, 0.5),
                t(0, 0, 0, 1.0),
                t(1, 0, 1, 1.0),
                t(0, 1, 0, 0.5),
            ],
            feats(2),
        )
        .expect("valid");
        assert_eq!(m.successors(0, 1).collect::<Vec<_>>(), vec![(0, 0.5), (1, 0.5)]);
        assert_eq!(m.successors(1, 1).collect::<Vec<_>>(), vec![(0, 1.0)]);
        assert_eq!(m.successors(1, 0).collect::<Vec<_>>(), vec![(1, 1.0)]);
    }

    #[test]
    fn errors_name_the_problem() {
        let err = |r: Result<Mdp>| r.expect_err("should fail");
        assert!(err(Mdp::new(2, 1, [t(0, 0, 2, 1.0), t(1, 0, 1, 1.0)], feats(2)))
            .to_string()
            .contains("out of range"));
        assert!(err(Mdp::new(2, 1, [t(0, 1, 0, 1.0), t(1, 0, 1, 1.0)], feats(2)))
            .to_string()
            .contains("out of range"));
        assert!(err(Mdp::new(2, 1, [t(0, 0, 0, 0.9), t(1, 0, 1, 1.0)], feats(2)))
            .to_string()
            .contains("state 0 action 0 sum"));
        assert!(err(Mdp::new(2, 1, [t(0, 0, 0, f64::NAN), t(1, 0, 1, 1.0)], feats(2)))
            .to_string()
            .contains("NaN"));
        assert!(err(Mdp::new(2, 1, [t(0, 0, 0, -0.5), t(1, 0, 1, 1.0)], feats(2)))
            .to_string()
            .contains("≥ 0"));
        assert!(err(Mdp::new(2, 1, [t(0, 0, 0, 1.0)], feats(2)))
            .to_string()
            .contains("state 1 action 0 has no transitions"));
        let ok = [t(0, 0, 0, 1.0), t(1, 0, 1, 1.0)];
        assert!(err(Mdp::new(
            2,
            1,
            ok,
            Features::StateDense {
                k: 2,
                values: vec![0.0; 3]
            }
        ))
        .to_string()
        .contains("dense"));
        let bad_index = Features::StateSparse {
            k: 2,
            rows: vec![vec![(2, 1.0)], vec![]],
        };
        assert!(err(Mdp::new(2, 1, ok, bad_index))
            .to_string()
            .contains("feature index 2"));
        let nan = Features::StateSparse {
            k: 2,
            rows: vec![vec![(0, f64::NAN)], vec![]],
        };
        assert!(err(Mdp::new(2, 1, ok, nan)).to_string().contains("finite"));
        assert!(err(Mdp::new(0, 1, [], feats(0))).to_string().contains("at least 1"));
    }

    #[test]
    fn reward_and_features_views() {
        let ok = [t(0, 0, 0, 1.0), t(0, 1, 1, 1.0), t(1, 0, 1, 1.0), t(1, 1, 0, 1.0)];
        let f = Features::StateActionSparse {
            k: 2,
            rows: vec![vec![(1, 2.0)], vec![], vec![(0, 1.0), (1, 1.0)], vec![]],
        };
        let m = Mdp::new(2, 2, ok, f).expect("valid");
        assert_eq!(m.reward(&[10.0, 1.0]).expect("ok"), vec![2.0, 0.0, 11.0, 0.0]);
        assert_eq!(m.features_of(1, 0).collect::<Vec<_>>(), vec![(0, 1.0), (1, 1.0)]);
        assert!(m.reward(&[1.0]).expect_err("short").to_string().contains("2 features"));
        let s = Mdp::new(
            2,
            2,
            ok,
            Features::StateDense {
                k: 2,
                values: vec![1.0, 0.0, 0.0, 3.0],
            },
        )
        .expect("valid");
        assert_eq!(s.reward(&[1.0, 2.0]).expect("ok"), vec![1.0, 1.0, 6.0, 6.0]);
        assert_eq!(s.features_of(1, 1).collect::<Vec<_>>(), vec![(1, 3.0)]);
    }
}
