//! What demonstrations give the learner: empirical feature expectations (thesis eq 2.7), the
//! initial state distribution, and sampled trajectories (for simulated demonstrators).

use super::{Mdp, SoftPolicy};
use crate::{AlgoError, Result};
use rand::Rng;

/// μ̃ = (1/N) Σ_τ Σ_t γ^t φ(s_t, a_t) (thesis eq 2.7 with γ = 1); trajectories are (s, a) pairs.
pub fn empirical_feature_expectations(
    mdp: &Mdp,
    trajectories: &[Vec<(usize, usize)>],
    discount: f64,
) -> Result<Vec<f64>> {
    super::soft::check_discount(discount)?;
    if trajectories.is_empty() {
        return Err(AlgoError::input(
            "empirical feature expectations: no trajectories given",
        ));
    }
    let mut mu = vec![0.0; mdp.n_features()];
    for (i, tau) in trajectories.iter().enumerate() {
        check_trajectory(mdp.n_states(), Some(mdp.n_actions()), i, tau)?;
        let mut weight = 1.0;
        for &(s, a) in tau {
            for (k, v) in mdp.features_of(s, a) {
                mu[k] += weight * v;
            }
            weight *= discount;
        }
    }
    let inv = 1.0 / trajectories.len() as f64;
    mu.iter_mut().for_each(|x| *x *= inv);
    Ok(mu)
}

/// P(s_1 = s) = N_1(s)/N, the normalised counts of first states.
pub fn initial_distribution(n_states: usize, trajectories: &[Vec<(usize, usize)>]) -> Result<Vec<f64>> {
    if trajectories.is_empty() {
        return Err(AlgoError::input("initial distribution: no trajectories given"));
    }
    let mut p = vec![0.0; n_states];
    for (i, tau) in trajectories.iter().enumerate() {
        check_trajectory(n_states, None, i, tau)?;
        p[tau[0].0] += 1.0;
    }
    let inv = 1.0 / trajectories.len() as f64;
    p.iter_mut().for_each(|x| *x *= inv);
    Ok(p)
}

fn check_trajectory(n_states: usize, n_actions: Option<usize>, i: usize, tau: &[(usize, usize)]) -> Result<()> {
    if tau.is_empty() {
        return Err(AlgoError::input(format!(
            "trajectory {i} is empty; every demonstration needs at least one (state, action)"
        )));
    }
    for (t, &(s, a)) in tau.iter().enumerate() {
        if s >= n_states || n_actions.is_some_and(|na| a >= na) {
            return Err(AlgoError::input(format!(
                "trajectory {i} step {t}: (state {s}, action {a}) is out of range ({n_states} states{})",
                n_actions.map(|na| format!(", {na} actions")).unwrap_or_default()
            )));
        }
    }
    Ok(())
}

/// A trajectory of `policy.horizon()` (s, a) steps from s0: a_t ~ π_t(·|s_t), s_{t+1} ~ T(s_t, a_t, ·).
pub fn sample_trajectory(mdp: &Mdp, policy: &SoftPolicy, s0: usize, rng: &mut impl Rng) -> Result<Vec<(usize, usize)>> {
    super::soft::check_policy(mdp, policy)?;
    if s0 >= mdp.n_states() {
        return Err(AlgoError::input(format!(
            "s0 = {s0} is out of range: the MDP has {} states",
            mdp.n_states()
        )));
    }
    let mut out = Vec::with_capacity(policy.horizon());
    let mut s = s0;
    for t in 0..policy.horizon() {
        let probs = policy.values_at(t, s);
        let a = pick(probs.iter().map(|&p| p as f64), rng.random::<f64>()).unwrap_or(0);
        out.push((s, a));
        if t + 1 < policy.horizon() {
            let draw = rng.random::<f64>();
            let succ: Vec<(usize, f64)> = mdp.successors(s, a).collect();
            let at = pick(succ.iter().map(|e| e.1), draw).unwrap_or(0);
            s = succ[at].0;
        }
    }
    Ok(out)
}

/// The first index whose cumulative weight exceeds u·total (inverse CDF). Rounding can leave
/// the cumulative sum just below the target: then the last index with positive weight, so a
/// zero-probability choice is never made. None only if no weight is positive.
fn pick(weights: impl Iterator<Item = f64> + Clone, u: f64) -> Option<usize> {
    let total: f64 = weights.clone().sum();
    let target = u * total;
    let mut cum = 0.0;
    let mut last = None;
    for (i, w) in weights.enumerate() {
        if w > 0.0 {
            cum += w;
            last = Some(i);
            if target < cum {
                return last;
            }
        }
    }
    last
}
