//! TACO's alignment of a demonstration with its sketch (thesis §6.3, eqs 6.7–6.11), in f64.
//!
//! A path ζ gives each step t a sketch position l_t ∈ 1..L, starting at 1, ending at L, and
//! advancing by 0 or 1 per step. Its probability is the product of the sub-policies' action
//! likelihoods π_{b_{l_t}}(a_t | s_t) and of the STOP decisions: moving from l−1 to l at step
//! t costs π_{b_{l−1}}(STOP | s_t), staying at l costs 1 − π_{b_l}(STOP | s_t). The forward
//! variables (eq 6.10)
//!
//! ```text
//! α_1(l) = π_{b_1}(a_1|s_1) if l = 1, else 0                                    (6.9)
//! α_t(l) = π_{b_l}(a_t|s_t) [α_{t−1}(l−1) π_{b_{l−1}}(STOP|s_t) + α_{t−1}(l)(1 − π_{b_l}(STOP|s_t))]
//! ```
//!
//! are normalised by their sum C_t at every step (the authors' implementation), and a time
//! mask removes positions from which L can no longer be reached (l < L − (T − t)), so the path
//! ends in the last sub-task with no final STOP. Then log p(τ, a | s) = Σ_t log C_t.
//!
//! Gradients: the derivative of the log-likelihood with respect to each log-probability input
//! is the posterior weight of that term (forward–backward); training with those weights as
//! fixed coefficients of the per-step log-likelihoods gives the exact gradient.

use crate::{AlgoError, Result};

/// One demonstration's inputs, each `T × L` row-major (row t, column l = sketch position):
/// `log_pi[t][l] = log π_{b_l}(a_t | s_t)` (a log-density for continuous actions: may be > 0), `log_stop[t][l] = log π_{b_l}(STOP | s_t)`,
/// `log_go[t][l] = log(1 − π_{b_l}(STOP | s_t))`.
#[derive(Debug, Clone, PartialEq)]
pub struct Inputs {
    pub steps: usize,
    pub positions: usize,
    pub log_pi: Vec<f64>,
    pub log_stop: Vec<f64>,
    pub log_go: Vec<f64>,
}

/// The posterior weights: d log p / d input, same layout as [`Inputs`]. `stop[t][l]` weighs
/// `log_stop[t][l]` (the switch from l to l+1 at step t), `go[t][l]` weighs `log_go[t][l]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Posteriors {
    pub pi: Vec<f64>,
    pub stop: Vec<f64>,
    pub go: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// log p(τ, a | s); −∞ when no path is possible (T < L, or zero-probability terms).
    pub log_likelihood: f64,
    /// Normalised forward variables α̂_t(l), `T × L`.
    pub alpha: Vec<f64>,
    /// The normalisers C_t = Σ_l α_t(l) (α computed from α̂_{t−1}).
    pub norm: Vec<f64>,
}

impl Inputs {
    fn check(&self) -> Result<()> {
        let n = self.steps * self.positions;
        if self.positions == 0 || self.steps == 0 {
            return Err(AlgoError::input(
                "an alignment needs at least one step and one sub-task",
            ));
        }
        for (name, v) in [
            ("log_pi", &self.log_pi),
            ("log_stop", &self.log_stop),
            ("log_go", &self.log_go),
        ] {
            if v.len() != n {
                return Err(AlgoError::input(format!(
                    "{name} has {} values, expected steps × positions = {n}",
                    v.len()
                )));
            }
        }
        // Continuous actions have densities, whose logs may be positive; STOP is a probability.
        if self.log_pi.iter().any(|x| x.is_nan() || *x == f64::INFINITY) {
            return Err(AlgoError::input(
                "log_pi must hold log-likelihoods (finite or −∞, not NaN)",
            ));
        }
        for (name, v) in [("log_stop", &self.log_stop), ("log_go", &self.log_go)] {
            if v.iter().any(|x| x.is_nan() || *x > 1e-9) {
                return Err(AlgoError::input(format!(
                    "{name} must hold log-probabilities (≤ 0, not NaN)"
                )));
            }
        }
        Ok(())
    }

    fn at(v: &[f64], positions: usize, t: usize, l: usize) -> f64 {
        v[t * positions + l].exp()
    }

    /// Whether position l is allowed at step t: reachable from the start (l ≤ t) and still
    /// able to reach the last position by the end (l ≥ L − (T − t)).
    fn allowed(&self, t: usize, l: usize) -> bool {
        l <= t && l + (self.steps - 1 - t) >= self.positions - 1
    }
}

/// The forward recursion with per-step normalisation and the end mask.
pub fn forward(x: &Inputs) -> Result<Alignment> {
    x.check()?;
    let (t_max, l_max) = (x.steps, x.positions);
    let mut alpha = vec![0.0; t_max * l_max];
    let impossible = || Alignment {
        log_likelihood: f64::NEG_INFINITY,
        alpha: vec![0.0; t_max * l_max],
        norm: vec![0.0; t_max],
    };
    if t_max < l_max {
        return Ok(impossible());
    }
    let mut norm = Vec::with_capacity(t_max);
    let mut log_likelihood = 0.0;
    for t in 0..t_max {
        for l in 0..l_max {
            if !x.allowed(t, l) {
                continue;
            }
            let pi = Inputs::at(&x.log_pi, l_max, t, l);
            let v = if t == 0 {
                pi
            } else {
                let stay = alpha[(t - 1) * l_max + l] * Inputs::at(&x.log_go, l_max, t, l);
                let come = if l > 0 {
                    alpha[(t - 1) * l_max + l - 1] * Inputs::at(&x.log_stop, l_max, t, l - 1)
                } else {
                    0.0
                };
                pi * (stay + come)
            };
            alpha[t * l_max + l] = v;
        }
        let c: f64 = alpha[t * l_max..(t + 1) * l_max].iter().sum();
        if c <= 0.0 || !c.is_finite() {
            return Ok(impossible());
        }
        alpha[t * l_max..(t + 1) * l_max].iter_mut().for_each(|a| *a /= c);
        log_likelihood += c.ln();
        norm.push(c);
    }
    Ok(Alignment {
        log_likelihood,
        alpha,
        norm,
    })
}

/// Forward–backward: the alignment and d log p / d (each log-probability input).
pub fn posteriors(x: &Inputs) -> Result<(Alignment, Posteriors)> {
    let a = forward(x)?;
    let (t_max, l_max) = (x.steps, x.positions);
    let n = t_max * l_max;
    let mut post = Posteriors {
        pi: vec![0.0; n],
        stop: vec![0.0; n],
        go: vec![0.0; n],
    };
    if a.log_likelihood == f64::NEG_INFINITY {
        return Ok((a, post));
    }
    // β̂_t(l) = p(a_{t+1..T} | l at t) / Π_{u>t} C_u, so that α̂_t(l) β̂_t(l) = P(l at t | all).
    let c = &a.norm;
    let mut beta = vec![0.0; n];
    beta[(t_max - 1) * l_max + l_max - 1] = 1.0;
    for t in (0..t_max - 1).rev() {
        for l in 0..l_max {
            if !x.allowed(t, l) {
                continue;
            }
            let next = t + 1;
            let mut b = 0.0;
            if x.allowed(next, l) {
                b += Inputs::at(&x.log_go, l_max, next, l)
                    * Inputs::at(&x.log_pi, l_max, next, l)
                    * beta[next * l_max + l];
            }
            if l + 1 < l_max && x.allowed(next, l + 1) {
                b += Inputs::at(&x.log_stop, l_max, next, l)
                    * Inputs::at(&x.log_pi, l_max, next, l + 1)
                    * beta[next * l_max + l + 1];
            }
            beta[t * l_max + l] = b / c[next];
        }
    }
    for t in 0..t_max {
        for l in 0..l_max {
            post.pi[t * l_max + l] = a.alpha[t * l_max + l] * beta[t * l_max + l];
        }
        if t == 0 {
            continue;
        }
        for l in 0..l_max {
            // Staying at l from t−1 to t, and switching from l to l+1.
            if x.allowed(t, l) {
                post.go[t * l_max + l] = a.alpha[(t - 1) * l_max + l]
                    * Inputs::at(&x.log_go, l_max, t, l)
                    * Inputs::at(&x.log_pi, l_max, t, l)
                    * beta[t * l_max + l]
                    / c[t];
            }
            if l + 1 < l_max && x.allowed(t, l + 1) {
                post.stop[t * l_max + l] = a.alpha[(t - 1) * l_max + l]
                    * Inputs::at(&x.log_stop, l_max, t, l)
                    * Inputs::at(&x.log_pi, l_max, t, l + 1)
                    * beta[t * l_max + l + 1]
                    / c[t];
            }
        }
    }
    Ok((a, post))
}

/// Per-step sketch position by the forward-filtered argmax (as the thesis evaluates).
pub fn decode_filtered(a: &Alignment, positions: usize) -> Vec<usize> {
    a.alpha
        .chunks(positions)
        .map(|row| {
            row.iter()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |best, (l, &v)| if v > best.1 { (l, v) } else { best },
                )
                .0
        })
        .collect()
}

/// The most likely path (Viterbi), or None when no path is possible.
pub fn viterbi(x: &Inputs) -> Result<Option<Vec<usize>>> {
    x.check()?;
    let (t_max, l_max) = (x.steps, x.positions);
    if t_max < l_max {
        return Ok(None);
    }
    let idx = |t: usize, l: usize| t * l_max + l;
    let mut score = vec![f64::NEG_INFINITY; t_max * l_max];
    let mut from_prev = vec![false; t_max * l_max];
    for t in 0..t_max {
        for l in 0..l_max {
            if !x.allowed(t, l) {
                continue;
            }
            let pi = x.log_pi[idx(t, l)];
            if t == 0 {
                score[idx(t, l)] = pi;
                continue;
            }
            let stay = score[idx(t - 1, l)] + x.log_go[idx(t, l)];
            let come = if l > 0 {
                score[idx(t - 1, l - 1)] + x.log_stop[idx(t, l - 1)]
            } else {
                f64::NEG_INFINITY
            };
            let (best, switched) = if come > stay { (come, true) } else { (stay, false) };
            score[idx(t, l)] = best + pi;
            from_prev[idx(t, l)] = switched;
        }
    }
    if score[idx(t_max - 1, l_max - 1)] == f64::NEG_INFINITY {
        return Ok(None);
    }
    let mut path = vec![0; t_max];
    let mut l = l_max - 1;
    for t in (0..t_max).rev() {
        path[t] = l;
        if t > 0 && from_prev[idx(t, l)] {
            l -= 1;
        }
    }
    Ok(Some(path))
}

/// How a segmentation is read off the alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decode {
    /// argmax_l α̂_t(l): the thesis' evaluation (no look-ahead).
    Filtered,
    /// The most likely path.
    Viterbi,
}

/// A decoded segmentation: per step, the sketch position and its probability (the filtered
/// α̂_t(l) for [`Decode::Filtered`], the smoothed posterior γ_t(l) for [`Decode::Viterbi`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    pub positions: Vec<usize>,
    pub probability: Vec<f64>,
}

/// Decode one demonstration; an error when no alignment is possible (fewer steps than
/// sub-tasks, or zero-probability terms everywhere).
pub fn decode(x: &Inputs, how: Decode) -> Result<Segmentation> {
    let l_max = x.positions;
    let (positions, table) = match how {
        Decode::Filtered => {
            let a = forward(x)?;
            if a.log_likelihood == f64::NEG_INFINITY {
                return Err(AlgoError::NoAlignment);
            }
            (decode_filtered(&a, l_max), a.alpha)
        }
        Decode::Viterbi => {
            let path = viterbi(x)?.ok_or(AlgoError::NoAlignment)?;
            (path, posteriors(x)?.1.pi)
        }
    };
    let probability = positions
        .iter()
        .enumerate()
        .map(|(t, &l)| table[t * l_max + l])
        .collect();
    Ok(Segmentation { positions, probability })
}

/// The posteriors of one known path (per-step sketch positions): weight 1 on each term the path
/// uses, 0 elsewhere. Behavioural cloning on a fixed segmentation (GT-BC, CTC-BC) is TACO's loss
/// with these in place of the alignment posteriors: the action term of the path's position at
/// every step, and at every later step either a continue (same position) or, where the path
/// advances, the previous sub-task's STOP at the state where the next one starts (eq 6.10).
pub fn path_posteriors(path: &[usize], positions: usize) -> Result<Posteriors> {
    let valid = !path.is_empty()
        && path[0] == 0
        && path.last() == Some(&(positions.max(1) - 1))
        && path.windows(2).all(|w| w[1] == w[0] || w[1] == w[0] + 1);
    if positions == 0 || !valid {
        return Err(AlgoError::input(format!(
            "a segmentation must start at sketch position 0, end at {} and advance by at most one per step",
            positions.max(1) - 1
        )));
    }
    let n = path.len() * positions;
    let mut post = Posteriors {
        pi: vec![0.0; n],
        stop: vec![0.0; n],
        go: vec![0.0; n],
    };
    for (t, &l) in path.iter().enumerate() {
        post.pi[t * positions + l] = 1.0;
        if t == 0 {
            continue;
        }
        let before = path[t - 1];
        if before == l {
            post.go[t * positions + l] = 1.0;
        } else {
            post.stop[t * positions + before] = 1.0;
        }
    }
    Ok(post)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64)
    }

    fn random(steps: usize, positions: usize, seed: &mut u64) -> Inputs {
        let n = steps * positions;
        let p_stop: Vec<f64> = (0..n).map(|_| 0.05 + 0.9 * lcg(seed)).collect();
        Inputs {
            steps,
            positions,
            log_pi: (0..n).map(|_| (0.05 + 0.95 * lcg(seed)).ln()).collect(),
            log_stop: p_stop.iter().map(|p| p.ln()).collect(),
            log_go: p_stop.iter().map(|p| (1.0 - p).ln()).collect(),
        }
    }

    /// Every monotone path from position 0 at t = 0 to L−1 at t = T−1, with its probability.
    fn all_paths(x: &Inputs) -> Vec<(Vec<usize>, f64)> {
        let (t_max, l_max) = (x.steps, x.positions);
        let mut out = Vec::new();
        let mut path = vec![0usize];
        fn rec(x: &Inputs, path: &mut Vec<usize>, out: &mut Vec<(Vec<usize>, f64)>, t_max: usize, l_max: usize) {
            if path.len() == t_max {
                if *path.last().unwrap() == l_max - 1 {
                    let l = x.positions;
                    let mut logp = x.log_pi[path[0]];
                    for t in 1..t_max {
                        let (p, c) = (path[t - 1], path[t]);
                        logp += if c == p {
                            x.log_go[t * l + c]
                        } else {
                            x.log_stop[t * l + p]
                        };
                        logp += x.log_pi[t * l + c];
                    }
                    out.push((path.clone(), logp.exp()));
                }
                return;
            }
            let last = *path.last().unwrap();
            for next in [last, last + 1] {
                if next < l_max {
                    path.push(next);
                    rec(x, path, out, t_max, l_max);
                    path.pop();
                }
            }
        }
        rec(x, &mut path, &mut out, t_max, l_max);
        out
    }

    #[test]
    fn likelihood_equals_the_sum_over_all_alignments() {
        let mut seed = 3;
        for (t, l) in [(1, 1), (3, 1), (3, 2), (4, 3), (6, 3), (7, 4), (5, 5), (3, 4)] {
            let x = random(t, l, &mut seed);
            let paths = all_paths(&x);
            let brute: f64 = paths.iter().map(|p| p.1).sum();
            let a = forward(&x).unwrap();
            if paths.is_empty() {
                assert_eq!(a.log_likelihood, f64::NEG_INFINITY);
                continue;
            }
            assert!(
                (a.log_likelihood - brute.ln()).abs() < 1e-12,
                "T{t} L{l}: {} vs {}",
                a.log_likelihood,
                brute.ln()
            );
        }
    }

    #[test]
    fn posteriors_are_the_brute_force_marginals_and_the_gradient() {
        let mut seed = 11;
        for (t_max, l_max) in [(4, 2), (6, 3), (7, 4)] {
            let x = random(t_max, l_max, &mut seed);
            let paths = all_paths(&x);
            let z: f64 = paths.iter().map(|p| p.1).sum();
            let (_, post) = posteriors(&x).unwrap();
            for t in 0..t_max {
                for l in 0..l_max {
                    let occ: f64 = paths.iter().filter(|p| p.0[t] == l).map(|p| p.1).sum::<f64>() / z;
                    assert!((post.pi[t * l_max + l] - occ).abs() < 1e-12, "occupancy t{t} l{l}");
                    if t > 0 {
                        let stay: f64 = paths
                            .iter()
                            .filter(|p| p.0[t - 1] == l && p.0[t] == l)
                            .map(|p| p.1)
                            .sum::<f64>()
                            / z;
                        let switch: f64 = paths
                            .iter()
                            .filter(|p| p.0[t - 1] == l && p.0[t] == l + 1)
                            .map(|p| p.1)
                            .sum::<f64>()
                            / z;
                        assert!((post.go[t * l_max + l] - stay).abs() < 1e-12);
                        assert!((post.stop[t * l_max + l] - switch).abs() < 1e-12);
                    }
                }
            }
            // The posteriors are d log p / d inputs: central differences agree.
            let h = 1e-6;
            for which in 0..3 {
                for i in 0..t_max * l_max {
                    let mut plus = x.clone();
                    let mut minus = x.clone();
                    let (vp, vm) = match which {
                        0 => (&mut plus.log_pi, &mut minus.log_pi),
                        1 => (&mut plus.log_stop, &mut minus.log_stop),
                        _ => (&mut plus.log_go, &mut minus.log_go),
                    };
                    // Keep inputs ≤ 0 (log-probabilities); the likelihood is smooth in them.
                    vp[i] -= h;
                    vm[i] -= 3.0 * h;
                    let fd =
                        (forward(&plus).unwrap().log_likelihood - forward(&minus).unwrap().log_likelihood) / (2.0 * h);
                    let g = match which {
                        0 => post.pi[i],
                        1 => post.stop[i],
                        _ => post.go[i],
                    };
                    assert!((fd - g).abs() < 1e-5, "input {which} #{i}: fd {fd} vs posterior {g}");
                }
            }
        }
    }

    #[test]
    fn viterbi_finds_the_best_path_and_decoding_recovers_a_planted_segmentation() {
        let mut seed = 5;
        for (t, l) in [(5, 2), (7, 3), (8, 4)] {
            let x = random(t, l, &mut seed);
            let best = all_paths(&x).into_iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
            assert_eq!(viterbi(&x).unwrap(), Some(best));
        }
        // Planted: sub-policy l explains steps of segment l far better than the others, and
        // STOP is likely exactly at the boundaries.
        let truth = [0, 0, 0, 1, 1, 2, 2, 2, 2, 3];
        let (t_max, l_max) = (truth.len(), 4);
        let mut x = Inputs {
            steps: t_max,
            positions: l_max,
            log_pi: vec![0.01f64.ln(); t_max * l_max],
            log_stop: vec![0.1f64.ln(); t_max * l_max],
            log_go: vec![0.9f64.ln(); t_max * l_max],
        };
        for (t, &l) in truth.iter().enumerate() {
            x.log_pi[t * l_max + l] = 0.9f64.ln();
        }
        assert_eq!(viterbi(&x).unwrap().unwrap(), truth.to_vec());
        let a = forward(&x).unwrap();
        assert_eq!(decode_filtered(&a, l_max), truth.to_vec());
    }

    #[test]
    fn impossible_alignments_and_bad_inputs() {
        let mut seed = 1;
        let x = random(2, 3, &mut seed);
        assert_eq!(forward(&x).unwrap().log_likelihood, f64::NEG_INFINITY);
        assert_eq!(viterbi(&x).unwrap(), None);
        let mut bad = random(3, 2, &mut seed);
        bad.log_stop[0] = 0.5;
        assert!(forward(&bad).unwrap_err().to_string().contains("log-probabilities"));
        bad.log_stop[0] = -0.5;
        bad.log_pi[0] = 3.0; // a density above 1 is a valid likelihood
        assert!(forward(&bad).is_ok());
        bad.log_pi[0] = f64::NAN;
        assert!(forward(&bad).is_err());
        bad.log_pi[0] = -0.5;
        bad.log_pi.pop();
        assert!(forward(&bad).unwrap_err().to_string().contains("expected"));
        // A zero-probability action everywhere in the last sub-task: no path.
        let mut zero = random(4, 2, &mut seed);
        for t in 0..4 {
            zero.log_pi[t * 2 + 1] = f64::NEG_INFINITY;
        }
        assert_eq!(forward(&zero).unwrap().log_likelihood, f64::NEG_INFINITY);
        let (_, post) = posteriors(&zero).unwrap();
        assert!(post.pi.iter().all(|v| *v == 0.0));
    }
    #[test]
    fn a_paths_posteriors_pick_exactly_the_terms_of_its_probability() {
        let mut seed = 11;
        let x = random(6, 3, &mut seed);
        let paths = all_paths(&x);
        assert_eq!(paths.len(), 10); // C(5, 2) ways to place the two advances
        for (path, p) in &paths {
            let w = path_posteriors(path, 3).unwrap();
            let dot =
                |w: &[f64], v: &[f64]| -> f64 { w.iter().zip(v).filter(|(w, _)| **w != 0.0).map(|(w, v)| w * v).sum() };
            let logp = dot(&w.pi, &x.log_pi) + dot(&w.stop, &x.log_stop) + dot(&w.go, &x.log_go);
            assert!((logp - p.ln()).abs() < 1e-12, "{path:?}: {logp} vs {}", p.ln());
        }
        // With as many steps as positions there is one path, and the posteriors are its own.
        let x = random(3, 3, &mut seed);
        let (_, post) = posteriors(&x).unwrap();
        let only = path_posteriors(&[0, 1, 2], 3).unwrap();
        for (a, b) in post
            .pi
            .iter()
            .chain(&post.stop)
            .chain(&post.go)
            .zip(only.pi.iter().chain(&only.stop).chain(&only.go))
        {
            assert!((a - b).abs() < 1e-12);
        }
        for bad in [&[1, 1, 2][..], &[0, 2, 2], &[0, 1, 1], &[0, 1, 0, 1, 2], &[]] {
            assert!(path_posteriors(bad, 3).is_err(), "{bad:?}");
        }
    }
}
