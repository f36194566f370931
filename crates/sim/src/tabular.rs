//! A world as a tabular MDP, before it becomes an `algo::mdp::Mdp`: transitions as
//! `(s, a, s', p)` and state features, with the ground-truth reward weights of its scenarios.

use crate::{Result, SimError};
use lfdpipe_algo::mdp::{Features, Mdp, Transition};

/// A finite world: its transition model and state features.
#[derive(Debug, Clone, PartialEq)]
pub struct TabularWorld {
    pub name: &'static str,
    pub n_states: usize,
    pub n_actions: usize,
    pub action_names: Vec<&'static str>,
    /// State variables and their number of values; the index is mixed radix, first variable
    /// fastest: s = v_0 + n_0·(v_1 + n_1·(…)).
    pub state_vars: Vec<(&'static str, usize)>,
    pub feature_names: Vec<String>,
    /// `(s, a, s', p)`; outcomes of one `(s, a)` that lead to the same `s'` are added up.
    pub transitions: Vec<(usize, usize, usize, f64)>,
    /// `n_states × feature_names.len()`, row-major (state-only features).
    pub features: Vec<f64>,
}

impl TabularWorld {
    pub fn n_features(&self) -> usize {
        self.feature_names.len()
    }

    /// The values of the state variables of state `s`.
    pub fn decode(&self, mut s: usize) -> Vec<usize> {
        self.state_vars
            .iter()
            .map(|&(_, n)| {
                let v = s % n;
                s /= n;
                v
            })
            .collect()
    }

    pub fn features_of(&self, s: usize) -> &[f64] {
        let k = self.n_features();
        &self.features[s * k..(s + 1) * k]
    }

    /// Check the model: indices in range, each (s, a) a distribution.
    pub fn check(&self) -> Result<()> {
        let mut sums = vec![0.0; self.n_states * self.n_actions];
        for &(s, a, n, p) in &self.transitions {
            if s >= self.n_states || n >= self.n_states || a >= self.n_actions {
                return Err(SimError::world(format!(
                    "{}: transition ({s}, {a}, {n}) out of range",
                    self.name
                )));
            }
            if !(p.is_finite() && p >= 0.0) {
                return Err(SimError::world(format!(
                    "{}: transition ({s}, {a}, {n}) has probability {p}",
                    self.name
                )));
            }
            sums[s * self.n_actions + a] += p;
        }
        if let Some(r) = sums.iter().position(|x| (x - 1.0).abs() > 1e-9) {
            return Err(SimError::world(format!(
                "{}: the outcomes of state {} action {} sum to {}, not 1",
                self.name,
                r / self.n_actions,
                r % self.n_actions,
                sums[r]
            )));
        }
        if self.features.len() != self.n_states * self.n_features() {
            return Err(SimError::world(format!(
                "{}: feature table has the wrong size",
                self.name
            )));
        }
        Ok(())
    }
}

/// Ground-truth reward weights of a scenario: the successful expert's w^D* and the failed
/// expert's w^F*.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: &'static str,
    pub w_success: Vec<f64>,
    pub w_failure: Vec<f64>,
}

/// The MDP of a tabular world.
pub fn mdp_of(world: &TabularWorld) -> Result<Mdp> {
    let transitions = world
        .transitions
        .iter()
        .map(|&(s, a, next, p)| Transition { s, a, next, p });
    let features = Features::StateDense {
        k: world.n_features(),
        values: world.features.clone(),
    };
    Ok(Mdp::new(world.n_states, world.n_actions, transitions, features)?)
}
