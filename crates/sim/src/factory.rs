//! The Factory problem (Dearden & Boutilier 1997; thesis §3.3.2, benchmarks.md §2): two parts
//! are cleaned, shaped, painted, drilled and joined, each step succeeding with some
//! probability. 9 binary variables → 512 states; 10 actions.

use super::tabular::{Scenario, TabularWorld};

pub const N_STATES: usize = 512;
pub const N_ACTIONS: usize = 10;

/// Bit of each state variable in the state index (`Σ v_i·2^i`).
pub mod var {
    pub const A_CLEAN: usize = 0;
    pub const B_CLEAN: usize = 1;
    pub const A_SHAPED: usize = 2;
    pub const B_SHAPED: usize = 3;
    pub const A_PAINTED: usize = 4;
    pub const B_PAINTED: usize = 5;
    pub const A_DRILLED: usize = 6;
    pub const B_DRILLED: usize = 7;
    pub const JOINED: usize = 8;
}

pub const ACTIONS: [&str; N_ACTIONS] = [
    "paint_a", "paint_b", "shape_a", "shape_b", "drill_a", "drill_b", "wash_a", "wash_b", "bolt", "glue",
];

/// The state variables in index order (bit i of the state index).
pub const VARIABLES: [&str; 9] = [
    "a_clean",
    "b_clean",
    "a_shaped",
    "b_shaped",
    "a_painted",
    "b_painted",
    "a_drilled",
    "b_drilled",
    "joined",
];

pub const FEATURES: [&str; 5] = ["a_clean", "b_clean", "a_painted", "b_painted", "joined"];

/// A change to some variables: (variable, new value).
type Effect = &'static [(usize, bool)];

fn has(s: usize, v: usize) -> bool {
    s >> v & 1 == 1
}

fn apply(s: usize, effect: &[(usize, bool)]) -> usize {
    effect
        .iter()
        .fold(s, |s, &(v, on)| if on { s | 1 << v } else { s & !(1 << v) })
}

/// The outcomes of `action` in `s`, as (probability, effect); they sum to 1.
fn outcomes(s: usize, action: usize) -> Vec<(f64, Vec<(usize, bool)>)> {
    use var::*;
    let same = || Vec::new();
    let one = |p: f64, e: Effect| (p, e.to_vec());
    // Part X's variables: (clean, shaped, painted, drilled).
    let part = |x: usize| {
        if x == 0 {
            (A_CLEAN, A_SHAPED, A_PAINTED, A_DRILLED)
        } else {
            (B_CLEAN, B_SHAPED, B_PAINTED, B_DRILLED)
        }
    };
    let joined = has(s, JOINED);
    match action {
        0 | 1 => {
            let (clean, _, painted, _) = part(action);
            if !has(s, clean) {
                return vec![(1.0, same())];
            }
            // 0.75, 0.25, 0.05 normalised by their sum 1.05.
            vec![
                (0.75 / 1.05, vec![(painted, true)]),
                (0.25 / 1.05, vec![(clean, false)]),
                (0.05 / 1.05, same()),
            ]
        }
        2 | 3 => {
            let (clean, shaped, painted, drilled) = part(action - 2);
            if joined {
                return vec![(1.0, vec![(painted, false), (shaped, true)])];
            }
            vec![
                (0.8, vec![(painted, false), (shaped, true)]),
                (
                    0.1,
                    vec![(painted, false), (clean, false), (shaped, false), (drilled, false)],
                ),
                (0.1, vec![(painted, false)]),
            ]
        }
        4 | 5 => {
            let (_, _, _, drilled) = part(action - 4);
            if joined {
                return vec![(1.0, same())];
            }
            vec![(0.9, vec![(drilled, true)]), (0.1, same())]
        }
        6 | 7 => {
            let (clean, _, _, _) = part(action - 6);
            vec![(0.9, vec![(clean, true)]), (0.1, same())]
        }
        8 => {
            if [A_SHAPED, B_SHAPED, A_DRILLED, B_DRILLED].iter().all(|&v| has(s, v)) {
                vec![one(0.8, &[(JOINED, true)]), (0.2, same())]
            } else {
                vec![(1.0, same())]
            }
        }
        _ => {
            if has(s, A_SHAPED) && has(s, B_SHAPED) {
                vec![
                    one(0.35, &[(JOINED, true), (A_CLEAN, false), (B_CLEAN, false)]),
                    one(0.35, &[(JOINED, true)]),
                    one(0.15, &[(A_CLEAN, false), (B_CLEAN, false)]),
                    (0.15, same()),
                ]
            } else if !has(s, A_SHAPED) {
                vec![one(0.5, &[(A_CLEAN, false), (B_CLEAN, false)]), (0.5, same())]
            } else {
                vec![(1.0, same())]
            }
        }
    }
}

/// `(next state, probability)` of `action` in `s`; outcomes reaching the same state are added.
pub fn successors(s: usize, action: usize) -> Vec<(usize, f64)> {
    let mut out: Vec<(usize, f64)> = Vec::new();
    for (p, effect) in outcomes(s, action) {
        let n = apply(s, &effect);
        match out.iter_mut().find(|(m, _)| *m == n) {
            Some((_, q)) => *q += p,
            None => out.push((n, p)),
        }
    }
    out
}

pub fn features(s: usize) -> [f64; 5] {
    use var::*;
    [A_CLEAN, B_CLEAN, A_PAINTED, B_PAINTED, JOINED].map(|v| if has(s, v) { 1.0 } else { 0.0 })
}

pub fn world() -> TabularWorld {
    let mut transitions = Vec::new();
    let mut feats = Vec::with_capacity(N_STATES * 5);
    for s in 0..N_STATES {
        for a in 0..N_ACTIONS {
            transitions.extend(successors(s, a).into_iter().map(|(n, p)| (s, a, n, p)));
        }
        feats.extend_from_slice(&features(s));
    }
    TabularWorld {
        name: "factory",
        n_states: N_STATES,
        n_actions: N_ACTIONS,
        action_names: ACTIONS.to_vec(),
        state_vars: VARIABLES.iter().map(|&v| (v, 2)).collect(),
        feature_names: FEATURES.iter().map(|f| f.to_string()).collect(),
        transitions,
        features: feats,
    }
}

/// Thesis Table 3.1: w^D* = [0.1, 0.1, 0.2, 0.2, 0.4], w^F* = [1, −0.1, 0.4, 0, −2].
pub fn scenario() -> Scenario {
    Scenario {
        name: "factory",
        w_success: vec![0.1, 0.1, 0.2, 0.2, 0.4],
        w_failure: vec![1.0, -0.1, 0.4, 0.0, -2.0],
    }
}

#[cfg(test)]
mod tests {
    use super::var::*;
    use super::*;

    fn state(vars: &[usize]) -> usize {
        vars.iter().map(|v| 1 << v).sum()
    }

    #[test]
    fn every_action_is_a_distribution() {
        world().check().unwrap();
    }

    #[test]
    fn outcomes_follow_the_definition() {
        // Paint a clean part: 0.75/1.05 painted, 0.25/1.05 dirty, 0.05/1.05 unchanged.
        let s = state(&[A_CLEAN]);
        let mut got = successors(s, 0);
        got.sort_by_key(|x| x.0);
        assert_eq!(got.len(), 3);
        assert!((got[0].1 - 0.25 / 1.05).abs() < 1e-12 && got[0].0 == 0);
        assert_eq!(got[2].0, state(&[A_CLEAN, A_PAINTED]));
        // Painting a dirty part does nothing.
        assert_eq!(successors(0, 1), vec![(0, 1.0)]);
        // Shaping an unpainted, unshaped part: "paint removed" and "unchanged" are the same
        // state here, and add up.
        let s = state(&[A_CLEAN]);
        let got = successors(s, 2);
        let p_same: f64 = got.iter().filter(|(n, _)| *n == s).map(|x| x.1).sum();
        assert!((p_same - 0.1).abs() < 1e-12, "{got:?}");
        // Bolt needs both parts shaped and drilled.
        let ready = state(&[A_SHAPED, B_SHAPED, A_DRILLED, B_DRILLED]);
        assert_eq!(successors(ready, 8).len(), 2);
        assert_eq!(
            successors(state(&[A_SHAPED, B_SHAPED]), 8),
            vec![(state(&[A_SHAPED, B_SHAPED]), 1.0)]
        );
        // Glue with a shaped but b unshaped: nothing; with a unshaped: may dirty both.
        assert_eq!(successors(state(&[A_SHAPED]), 9), vec![(state(&[A_SHAPED]), 1.0)]);
        assert_eq!(successors(state(&[A_CLEAN, B_CLEAN]), 9).len(), 2);
        // Once joined, shaping is deterministic and drilling does nothing.
        let j = state(&[JOINED, A_PAINTED]);
        assert_eq!(successors(j, 2), vec![(state(&[JOINED, A_SHAPED]), 1.0)]);
        assert_eq!(successors(j, 4), vec![(j, 1.0)]);
        assert_eq!(features(state(&[B_CLEAN, JOINED])), [0.0, 1.0, 0.0, 0.0, 1.0]);
    }
}
