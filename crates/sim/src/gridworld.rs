//! The IRLF gridworld (thesis §3.3.1, benchmarks.md §1): a robot heads for a fixed target at
//! (4, 4) on a 5×5 grid while an obstacle moves in a fixed direction, wrapping at the edges.
//!
//! State (rx, ry, ox, oy, dir), index `rx + 5·ry + 25·ox + 125·oy + 625·dir`: 3,125 states.
//! Actions: 0 stay, 1 x+1, 2 x−1, 3 y+1, 4 y−1; the robot is clamped at the walls; the obstacle
//! moves one cell per step (dir 0 stopped, 1 x+1, 2 x−1, 3 y+1, 4 y−1) and never turns.
//! Deterministic. Features: four one-hot blocks of 5 over |rx−4|, |ry−4|, |rx−ox|, |ry−oy|.

use super::tabular::{Scenario, TabularWorld};
use crate::{Result, SimError};

pub const SIZE: usize = 5;
pub const N_STATES: usize = SIZE * SIZE * SIZE * SIZE * 5;
pub const N_ACTIONS: usize = 5;
pub const N_FEATURES: usize = 20;
pub const TARGET: (usize, usize) = (4, 4);
/// Horizon of the thesis' experiments.
pub const HORIZON: usize = 15;

pub fn state_index(rx: usize, ry: usize, ox: usize, oy: usize, dir: usize) -> usize {
    rx + SIZE * ry + 25 * ox + 125 * oy + 625 * dir
}

/// (rx, ry, ox, oy, dir) of a state index.
pub fn decode(s: usize) -> (usize, usize, usize, usize, usize) {
    (s % 5, (s / 5) % 5, (s / 25) % 5, (s / 125) % 5, s / 625)
}

/// One move in direction `d` (0 none, 1 x+1, 2 x−1, 3 y+1, 4 y−1) as (dx, dy).
fn delta(d: usize) -> (i64, i64) {
    match d {
        1 => (1, 0),
        2 => (-1, 0),
        3 => (0, 1),
        4 => (0, -1),
        _ => (0, 0),
    }
}

/// The next state: the robot moves (clamped), the obstacle moves (wrapping).
pub fn next_state(s: usize, a: usize) -> usize {
    let (rx, ry, ox, oy, dir) = decode(s);
    let (dx, dy) = delta(a);
    let clamp = |v: usize, d: i64| (v as i64 + d).clamp(0, SIZE as i64 - 1) as usize;
    let wrap = |v: usize, d: i64| (v as i64 + d).rem_euclid(SIZE as i64) as usize;
    let (odx, ody) = delta(dir);
    state_index(clamp(rx, dx), clamp(ry, dy), wrap(ox, odx), wrap(oy, ody), dir)
}

/// The 20 binary features of a state.
pub fn features(s: usize) -> [f64; N_FEATURES] {
    let (rx, ry, ox, oy, _) = decode(s);
    let mut f = [0.0; N_FEATURES];
    f[rx.abs_diff(TARGET.0)] = 1.0;
    f[5 + ry.abs_diff(TARGET.1)] = 1.0;
    f[10 + rx.abs_diff(ox)] = 1.0;
    f[15 + ry.abs_diff(oy)] = 1.0;
    f
}

pub fn feature_names() -> Vec<String> {
    let blocks = ["|rx-4|", "|ry-4|", "|rx-ox|", "|ry-oy|"];
    blocks
        .iter()
        .flat_map(|b| (0..5).map(move |v| format!("{b}={v}")))
        .collect()
}

pub fn world() -> TabularWorld {
    let mut transitions = Vec::with_capacity(N_STATES * N_ACTIONS);
    let mut feats = Vec::with_capacity(N_STATES * N_FEATURES);
    for s in 0..N_STATES {
        for a in 0..N_ACTIONS {
            transitions.push((s, a, next_state(s, a), 1.0));
        }
        feats.extend_from_slice(&features(s));
    }
    TabularWorld {
        name: "irlf-gridworld",
        n_states: N_STATES,
        n_actions: N_ACTIONS,
        action_names: vec!["stay", "x+1", "x-1", "y+1", "y-1"],
        state_vars: vec![("rx", 5), ("ry", 5), ("ox", 5), ("oy", 5), ("dir", 5)],
        feature_names: feature_names(),
        transitions,
        features: feats,
    }
}

/// The named ground-truth weight vectors of benchmarks.md §1 (all start from −7).
pub fn weights(name: &str) -> Option<Vec<f64>> {
    let mut w = vec![-7.0; N_FEATURES];
    let set: &[(usize, f64)] = match name {
        "target" => &[(0, -3.0), (5, -3.0)],
        "avoid_reach" => &[(0, 0.0), (5, 0.0), (10, -10.0), (15, -10.0)],
        "obstacle2" => &[(10, 1.0), (15, 1.0), (11, 0.0), (16, 0.0)],
        "obstacle2_reach" => &[(0, 1.0), (5, 1.0), (10, -1.0), (15, -1.0), (11, -7.0), (16, -7.0)],
        _ => return None,
    };
    for &(i, v) in set {
        w[i] = v;
    }
    Some(w)
}

pub const SCENARIOS: [&str; 3] = ["contrasting", "overlapping", "complementary"];

/// (w^D*, w^F*) of a scenario: contrasting = (avoid_reach, obstacle2), overlapping =
/// (avoid_reach, obstacle2_reach), complementary = (target, obstacle2).
pub fn scenario(name: &str) -> Result<Scenario> {
    let (d, f, name) = match name {
        "contrasting" => ("avoid_reach", "obstacle2", "contrasting"),
        "overlapping" => ("avoid_reach", "obstacle2_reach", "overlapping"),
        "complementary" => ("target", "obstacle2", "complementary"),
        other => {
            return Err(SimError::config(format!(
                "unknown gridworld scenario `{other}`; the scenarios are {}",
                SCENARIOS.join(", ")
            )))
        }
    };
    Ok(Scenario {
        name,
        w_success: weights(d).expect("named"),
        w_failure: weights(f).expect("named"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trips_and_the_model_is_a_distribution() {
        for s in 0..N_STATES {
            let (rx, ry, ox, oy, d) = decode(s);
            assert_eq!(state_index(rx, ry, ox, oy, d), s);
        }
        let w = world();
        w.check().unwrap();
        assert_eq!(w.decode(state_index(1, 2, 3, 4, 0)), vec![1, 2, 3, 4, 0]);
    }

    #[test]
    fn robot_clamps_obstacle_wraps_and_keeps_its_direction() {
        // Robot at the east wall moving east stays; obstacle moving x−1 from 0 wraps to 4.
        let s = state_index(4, 2, 0, 3, 2);
        assert_eq!(decode(next_state(s, 1)), (4, 2, 4, 3, 2));
        // y+1 from the top edge wraps the obstacle to 0; the robot moves down.
        let s = state_index(1, 1, 2, 4, 3);
        assert_eq!(decode(next_state(s, 4)), (1, 0, 2, 0, 3));
        // A stopped obstacle stays.
        let s = state_index(0, 0, 3, 3, 0);
        assert_eq!(decode(next_state(s, 3)), (0, 1, 3, 3, 0));
    }

    #[test]
    fn features_are_four_one_hot_blocks() {
        let f = features(state_index(4, 4, 2, 1, 0));
        assert_eq!(f.iter().sum::<f64>(), 4.0);
        assert_eq!((f[0], f[5], f[12], f[18]), (1.0, 1.0, 1.0, 1.0));
        assert_eq!(feature_names()[12], "|rx-ox|=2");
        let c = scenario("contrasting").unwrap();
        assert_eq!((c.w_success[10], c.w_failure[10], c.w_failure[11]), (-10.0, 1.0, 0.0));
        assert!(scenario("nope")
            .unwrap_err()
            .to_string()
            .contains("contrasting, overlapping, complementary"));
    }
}
