//! Test helpers shared by the algorithm tests: tiny random MDPs and brute-force enumeration.

use super::mdp::{Features, Mdp, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random MDP: each (s, a) has 1..=max_succ successors with random probabilities; features
/// dense random in [0, 1) with about half zeros, per state or per state-action pair.
pub(crate) fn random_mdp(seed: u64, n: usize, na: usize, k: usize, max_succ: usize, per_state: bool) -> Mdp {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut transitions = Vec::new();
    for s in 0..n {
        for a in 0..na {
            let m = rng.random_range(1..=max_succ.min(n));
            let mut next: Vec<usize> = (0..m).map(|_| rng.random_range(0..n)).collect();
            next.sort_unstable();
            next.dedup();
            let w: Vec<f64> = next.iter().map(|_| rng.random_range(0.05..1.0)).collect();
            let total: f64 = w.iter().sum();
            for (nx, p) in next.into_iter().zip(w) {
                transitions.push(Transition {
                    s,
                    a,
                    next: nx,
                    p: p / total,
                });
            }
        }
    }
    let rows = if per_state { n } else { n * na };
    let values: Vec<f64> = (0..rows * k)
        .map(|_| {
            if rng.random_bool(0.5) {
                rng.random_range(0.0..1.0)
            } else {
                0.0
            }
        })
        .collect();
    let features = if per_state {
        Features::StateDense { k, values }
    } else {
        Features::StateActionDense { k, values }
    };
    Mdp::new(n, na, transitions, features).expect("random MDP is valid")
}

pub(crate) fn random_vec(seed: u64, len: usize, scale: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..len).map(|_| rng.random_range(-scale..scale)).collect()
}

pub(crate) fn random_distribution(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
    let total: f64 = w.iter().sum();
    w.into_iter().map(|x| x / total).collect()
}

/// Receives (probability, [(s_t, a_t)]) for each enumerated trajectory.
pub(crate) type Visit<'a> = dyn FnMut(f64, &[(usize, usize)]) + 'a;

/// Every trajectory of `h` steps from `initial` under the policy `pi(t, s, a)`, visited as
/// (probability, [(s_t, a_t)]). Plain recursion over the tree of outcomes: no dynamic
/// programming, so it checks the recursions of the code under test independently.
pub(crate) fn enumerate(
    mdp: &Mdp,
    h: usize,
    initial: &[f64],
    pi: &dyn Fn(usize, usize, usize) -> f64,
    visit: &mut Visit,
) {
    fn rec(
        mdp: &Mdp,
        h: usize,
        s: usize,
        prob: f64,
        path: &mut Vec<(usize, usize)>,
        pi: &dyn Fn(usize, usize, usize) -> f64,
        visit: &mut Visit,
    ) {
        let t = path.len();
        for a in 0..mdp.n_actions() {
            let pa = prob * pi(t, s, a);
            if pa == 0.0 {
                continue;
            }
            path.push((s, a));
            if t + 1 == h {
                visit(pa, path);
            } else {
                for (nx, p) in mdp.successors(s, a) {
                    rec(mdp, h, nx, pa * p, path, pi, visit);
                }
            }
            path.pop();
        }
    }
    let mut path = Vec::with_capacity(h);
    for (s, &p) in initial.iter().enumerate() {
        if p > 0.0 {
            rec(mdp, h, s, p, &mut path, pi, visit);
        }
    }
}
