//! A learned IRL policy applied to a trajectory dataset: each frame's state and action binned
//! as the MDP bins them, and the policy's probabilities of every action there. The step t of a
//! frame counts from its episode's start (a hole in `frame_index` starts again at 0, as the
//! feature expectations do); beyond the policy's horizon its last step's probabilities apply
//! (the finite-horizon soft policy has no later decisions to give).

use lfdpipe_algo::estimate::Discretizer;
use lfdpipe_table::Frames;

/// π_t(a | s) as a dense table.
pub struct Policy {
    pub horizon: usize,
    pub n_states: usize,
    pub n_actions: usize,
    p: Vec<f64>,
}

impl Policy {
    /// From (t, s, a, p) rows; refused when the table would not fit in memory.
    pub fn from_rows(
        horizon: usize,
        n_states: usize,
        n_actions: usize,
        rows: &[(usize, usize, usize, f64)],
    ) -> Result<Policy, String> {
        let size = horizon
            .checked_mul(n_states)
            .and_then(|x| x.checked_mul(n_actions))
            .filter(|&n| n <= 1 << 28)
            .ok_or_else(|| {
                format!("a policy of {horizon} steps × {n_states} states × {n_actions} actions is too large to apply")
            })?;
        if horizon == 0 {
            return Err("the policy has no steps (horizon 0)".into());
        }
        let mut p = vec![0.0; size];
        for &(t, s, a, q) in rows {
            if t >= horizon || s >= n_states || a >= n_actions {
                return Err(format!(
                    "policy row (t {t}, s {s}, a {a}) is outside {horizon} × {n_states} × {n_actions}"
                ));
            }
            p[(t * n_states + s) * n_actions + a] = q;
        }
        Ok(Policy {
            horizon,
            n_states,
            n_actions,
            p,
        })
    }

    /// The action probabilities at step `t` (the last step's beyond the horizon) in state `s`.
    pub fn at(&self, t: usize, s: usize) -> &[f64] {
        let t = t.min(self.horizon - 1);
        let start = (t * self.n_states + s) * self.n_actions;
        &self.p[start..start + self.n_actions]
    }
}

/// One frame's prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePrediction {
    pub episode_index: i64,
    pub frame_index: i64,
    pub t: usize,
    pub s: usize,
    pub a: usize,
    /// π_t(· | s).
    pub probabilities: Vec<f64>,
}

impl FramePrediction {
    /// The most probable action (the first of equals).
    pub fn argmax(&self) -> usize {
        let mut best = 0;
        for (a, p) in self.probabilities.iter().enumerate() {
            if *p > self.probabilities[best] {
                best = a;
            }
        }
        best
    }
}

/// Every frame of `frames`, binned and scored.
pub fn predict(
    frames: &Frames,
    states: &Discretizer,
    actions: &Discretizer,
    policy: &Policy,
) -> Result<Vec<FramePrediction>, String> {
    if states.size() != policy.n_states || actions.size() != policy.n_actions {
        return Err(format!(
            "the MDP's bins give {} states × {} actions but the policy has {} × {}",
            states.size(),
            actions.size(),
            policy.n_states,
            policy.n_actions
        ));
    }
    let to_f64 = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    let mut out = Vec::with_capacity(frames.len());
    let mut t = 0;
    for row in 0..frames.len() {
        let (e, f) = (frames.episode_index[row], frames.frame_index[row]);
        let continues = row > 0 && frames.episode_index[row - 1] == e && frames.frame_index[row - 1] + 1 == f;
        t = if continues { t + 1 } else { 0 };
        let s = states
            .index(&to_f64(frames.state_of(row)))
            .map_err(|err| format!("frame {row}: observation.state: {err}"))?;
        let a = actions
            .index(&to_f64(frames.action_of(row)))
            .map_err(|err| format!("frame {row}: action: {err}"))?;
        out.push(FramePrediction {
            episode_index: e,
            frame_index: f,
            t,
            s,
            a,
            probabilities: policy.at(t, s).to_vec(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_restart_at_holes_and_hold_the_last_step_beyond_the_horizon() {
        let d = Discretizer::new(vec![vec![0.5]]).unwrap();
        let rows = vec![
            (0, 0, 0, 0.9),
            (0, 0, 1, 0.1),
            (1, 0, 0, 0.2),
            (1, 0, 1, 0.8),
            (0, 1, 1, 1.0),
            (1, 1, 1, 1.0),
        ];
        let pol = Policy::from_rows(2, 2, 2, &rows).unwrap();
        let mut f = Frames {
            fps: 1.0,
            state_names: vec!["x".into()],
            action_names: vec!["a".into()],
            ..Default::default()
        };
        for (k, frame) in [0i64, 1, 2, 4].iter().enumerate() {
            f.push(0, *frame, k as i64, &[0.0], &[1.0]);
        }
        let p = predict(&f, &d, &d, &pol).unwrap();
        let ts: Vec<usize> = p.iter().map(|x| x.t).collect();
        assert_eq!(ts, [0, 1, 2, 0]);
        assert_eq!(p[2].probabilities, [0.2, 0.8], "step 2 uses the last step");
        assert_eq!((p[0].a, p[0].argmax(), p[1].argmax()), (1, 0, 1));
        assert!(Policy::from_rows(2, 2, 2, &[(2, 0, 0, 1.0)]).is_err());
    }
}
