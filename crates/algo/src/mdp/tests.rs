//! Soft value iteration and the forward pass against brute-force enumeration on tiny MDPs.

use super::*;
use crate::testing::{enumerate, random_distribution, random_mdp, random_vec};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn assert_all_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(*g, *w, tol), "{what}[{i}]: got {g}, want {w}");
    }
}

/// A deterministic MDP: with γ = 1 maximum causal entropy equals maximum entropy over action
/// sequences, so π_0(a|s) = Σ_{τ from s, a_0 = a} e^{R(τ)} / Z(s) and V_0(s) = log Z(s).
#[test]
fn policy_matches_the_partition_function_of_a_deterministic_mdp() {
    let mdp = random_mdp(1, 3, 2, 3, 1, false);
    let reward = mdp.reward(&random_vec(2, 3, 2.0)).expect("reward");
    for h in 1..=4 {
        let policy = soft_value_iteration(&mdp, &reward, h, 1.0).expect("plan");
        for s0 in 0..3 {
            let mut start = vec![0.0; 3];
            start[s0] = 1.0;
            let (mut z, mut z_a) = (0.0, [0.0; 2]);
            // Uniform action weights enumerate every action sequence once (prob = 2^-h each).
            enumerate(&mdp, h, &start, &|_, _, _| 1.0, &mut |_, path| {
                let ret: f64 = path.iter().map(|&(s, a)| reward[s * 2 + a]).sum::<f64>();
                z += ret.exp();
                z_a[path[0].1] += ret.exp();
            });
            assert!(close(policy.soft_values()[s0], z.ln(), 1e-12), "V_0 h={h} s={s0}");
            for (a, z_a) in z_a.iter().enumerate() {
                assert!(close(policy.prob(0, s0, a), z_a / z, 1e-6), "π_0 h={h} s={s0} a={a}");
            }
        }
        // π_t of horizon h is π_0 of horizon h − t (time-indexed, V_h = 0).
        for t in 0..h {
            let shorter = soft_value_iteration(&mdp, &reward, h - t, 1.0).expect("plan");
            for s in 0..3 {
                assert_eq!(policy.values_at(t, s), shorter.values_at(0, s), "h={h} t={t} s={s}");
            }
        }
    }
}

/// Stochastic transitions, γ = 1 and 0.9: the soft value is the expected discounted
/// reward-plus-entropy of the policy, computed by enumerating all trajectories, and no
/// perturbed policy does better (the policy is the maximum causal entropy optimum).
#[test]
fn soft_values_are_the_optimal_entropy_regularised_return() {
    for (seed, discount) in [(3, 1.0), (4, 0.9)] {
        let mdp = random_mdp(seed, 3, 2, 3, 3, false);
        let reward = mdp.reward(&random_vec(seed + 10, 3, 2.0)).expect("reward");
        let initial = random_distribution(seed + 20, 3);
        let h = 4;
        let policy = soft_value_iteration(&mdp, &reward, h, discount).expect("plan");
        let objective = |pi: &dyn Fn(usize, usize, usize) -> f64| {
            let mut j = 0.0;
            enumerate(&mdp, h, &initial, pi, &mut |p, path| {
                let mut g = 1.0;
                for (t, &(s, a)) in path.iter().enumerate() {
                    j += p * g * (reward[s * 2 + a] - pi(t, s, a).ln());
                    g *= discount;
                }
            });
            j
        };
        // Renormalised in f64: the stored f32 rows sum to 1 only within ~1e-7, which would leak
        // probability mass and bias the comparison with the perturbed (exactly normalised) ones.
        let soft = |t: usize, s: usize, a: usize| policy.prob(t, s, a) / (policy.prob(t, s, 0) + policy.prob(t, s, 1));
        let ours = objective(&soft);
        let dual: f64 = initial.iter().zip(policy.soft_values()).map(|(p, v)| p * v).sum();
        assert!(
            close(ours, dual, 1e-6),
            "γ={discount}: enumerated {ours} vs Σ P·V_0 {dual}"
        );
        for k in 0..20u64 {
            let eps = random_vec(100 + k, h * 3, 0.3);
            let other = |t: usize, s: usize, a: usize| {
                let p0 = (soft(t, s, 0) + eps[t * 3 + s]).clamp(0.01, 0.99);
                if a == 0 {
                    p0
                } else {
                    1.0 - p0
                }
            };
            assert!(
                objective(&other) <= ours + 1e-9,
                "γ={discount}: perturbation {k} beats the soft policy"
            );
        }
    }
}

/// Visitation and μ^π|_P against Σ_τ P(τ) Σ_t γ^t (indicator, φ), for both feature kinds.
/// Tolerance 1e-6: enumerating whole trajectories also counts the ~1e-7 by which each stored
/// f32 policy row misses 1 at the later steps, which the forward pass (correctly) does not.
#[test]
fn forward_pass_matches_enumeration() {
    for (seed, discount, per_state) in [(5, 1.0, false), (6, 0.9, false), (7, 0.9, true), (8, 1.0, true)] {
        let (n, na, k, h) = (3, 2, 4, 4);
        let mdp = random_mdp(seed, n, na, k, 3, per_state);
        let reward = mdp.reward(&random_vec(seed + 10, k, 1.5)).expect("reward");
        let initial = random_distribution(seed + 20, n);
        let policy = soft_value_iteration(&mdp, &reward, h, discount).expect("plan");
        let (mut visits, mut mu) = (vec![0.0; n * na], vec![0.0; k]);
        enumerate(&mdp, h, &initial, &|t, s, a| policy.prob(t, s, a), &mut |p, path| {
            let mut g = 1.0;
            for &(s, a) in path {
                visits[s * na + a] += p * g;
                for (i, v) in mdp.features_of(s, a) {
                    mu[i] += p * g * v;
                }
                g *= discount;
            }
        });
        let what = format!("seed {seed} γ={discount} per_state={per_state}");
        assert_all_close(
            &visitation(&mdp, &policy, &initial, discount).expect("visits"),
            &visits,
            1e-6,
            &what,
        );
        assert_all_close(
            &model_feature_expectations(&mdp, &policy, &initial, discount).expect("mu"),
            &mu,
            1e-6,
            &what,
        );
    }
}

#[test]
fn several_initial_distributions_in_one_pass_equal_separate_passes() {
    let mdp = random_mdp(9, 20, 3, 5, 4, true);
    let policy = soft_value_iteration(&mdp, &mdp.reward(&random_vec(1, 5, 1.0)).expect("r"), 6, 1.0).expect("plan");
    let (p, q) = (random_distribution(2, 20), random_distribution(3, 20));
    let both = model_feature_expectations_many(&mdp, &policy, &[&p, &q], 1.0).expect("many");
    assert_all_close(
        &both[0],
        &model_feature_expectations(&mdp, &policy, &p, 1.0).expect("p"),
        1e-14,
        "P",
    );
    assert_all_close(
        &both[1],
        &model_feature_expectations(&mdp, &policy, &q, 1.0).expect("q"),
        1e-14,
        "Q",
    );
}

/// The maximum causal entropy dual L(w) = Σ_s P(s)·V_0(s) − wᵀμ̃ has gradient μ^π|_P − μ̃.
#[test]
fn dual_gradient_matches_central_differences() {
    for (discount, per_state) in [(1.0, false), (0.9, true)] {
        let (k, h) = (4, 5);
        let mdp = random_mdp(11, 5, 3, k, 3, per_state);
        let initial = random_distribution(12, 5);
        let mu_tilde = random_vec(13, k, 2.0);
        let w = random_vec(14, k, 1.0);
        let dual = |w: &[f64]| {
            let policy = soft_value_iteration(&mdp, &mdp.reward(w).expect("r"), h, discount).expect("plan");
            let z: f64 = initial.iter().zip(policy.soft_values()).map(|(p, v)| p * v).sum();
            z - w.iter().zip(&mu_tilde).map(|(a, b)| a * b).sum::<f64>()
        };
        let policy = soft_value_iteration(&mdp, &mdp.reward(&w).expect("r"), h, discount).expect("plan");
        let mu = model_feature_expectations(&mdp, &policy, &initial, discount).expect("mu");
        for i in 0..k {
            let step = 1e-5;
            let (mut up, mut down) = (w.clone(), w.clone());
            up[i] += step;
            down[i] -= step;
            let numeric = (dual(&up) - dual(&down)) / (2.0 * step);
            let analytic = mu[i] - mu_tilde[i];
            // f32 policy storage bounds μ's accuracy at ~1e-7 relative.
            assert!(
                close(numeric, analytic, 1e-6),
                "γ={discount} ∂L/∂w{i}: numeric {numeric} vs {analytic}"
            );
        }
    }
}

#[test]
fn minus_infinity_rewards_forbid_actions_without_nan() {
    let mdp = random_mdp(15, 4, 3, 2, 3, false);
    let mut reward = mdp.reward(&[1.0, -1.0]).expect("r");
    reward[3] = f64::NEG_INFINITY; // state 1, action 0
    for a in 0..3 {
        reward[2 * 3 + a] = f64::NEG_INFINITY; // state 2: every action forbidden
    }
    for discount in [1.0, 0.5, 0.0] {
        let policy = soft_value_iteration(&mdp, &reward, 5, discount).expect("plan");
        for t in 0..5 {
            assert_eq!(policy.prob(t, 1, 0), 0.0, "γ={discount} t={t}");
            for s in 0..4 {
                let row = policy.values_at(t, s);
                assert!(row.iter().all(|p| p.is_finite()), "γ={discount} t={t} s={s}: {row:?}");
                assert!((row.iter().map(|&p| p as f64).sum::<f64>() - 1.0).abs() < 1e-6);
            }
            let third = 1.0f32 / 3.0;
            assert_eq!(policy.values_at(t, 2), &[third; 3], "all-forbidden state is uniform");
        }
        assert_eq!(policy.soft_values()[2], f64::NEG_INFINITY);
        let mu = model_feature_expectations(&mdp, &policy, &random_distribution(1, 4), discount).expect("mu");
        assert!(mu.iter().all(|x| x.is_finite()), "{mu:?}");
    }
    reward[0] = f64::NAN;
    assert!(soft_value_iteration(&mdp, &reward, 3, 1.0)
        .expect_err("NaN")
        .to_string()
        .contains("reward[0]"));
    reward[0] = f64::INFINITY;
    assert!(soft_value_iteration(&mdp, &reward, 3, 1.0).is_err());
}

#[test]
fn bad_arguments_are_errors() {
    let mdp = random_mdp(16, 3, 2, 2, 2, true);
    let r = mdp.reward(&[0.0, 0.0]).expect("r");
    assert!(soft_value_iteration(&mdp, &r[1..], 3, 1.0)
        .expect_err("short")
        .to_string()
        .contains("reward"));
    assert!(soft_value_iteration(&mdp, &r, 0, 1.0)
        .expect_err("h")
        .to_string()
        .contains("horizon"));
    assert!(soft_value_iteration(&mdp, &r, 3, 1.5)
        .expect_err("γ")
        .to_string()
        .contains("discount"));
    let policy = soft_value_iteration(&mdp, &r, 3, 1.0).expect("plan");
    assert!(visitation(&mdp, &policy, &[0.5, 0.5], 1.0)
        .expect_err("len")
        .to_string()
        .contains("3 states"));
    assert!(visitation(&mdp, &policy, &[0.5, 0.6, 0.0], 1.0)
        .expect_err("sum")
        .to_string()
        .contains("sums to"));
    let other = random_mdp(16, 4, 2, 2, 2, true);
    assert!(visitation(&other, &policy, &[0.25; 4], 1.0)
        .expect_err("mdp")
        .to_string()
        .contains("plan it on this MDP"));
}

#[test]
fn empirical_expectations_and_initial_distribution() {
    let mdp = random_mdp(17, 3, 2, 2, 2, false);
    let demos = vec![vec![(0, 1), (2, 0)], vec![(1, 1)]];
    let mu = empirical_feature_expectations(&mdp, &demos, 0.5).expect("mu");
    let phi = |s: usize, a: usize, i: usize| mdp.features_of(s, a).find(|e| e.0 == i).map_or(0.0, |e| e.1);
    for (i, mu_i) in mu.iter().enumerate() {
        let want = (phi(0, 1, i) + 0.5 * phi(2, 0, i) + phi(1, 1, i)) / 2.0;
        assert!(close(*mu_i, want, 1e-15));
    }
    assert_eq!(initial_distribution(3, &demos).expect("P"), vec![0.5, 0.5, 0.0]);
    assert!(empirical_feature_expectations(&mdp, &[], 1.0).is_err());
    assert!(empirical_feature_expectations(&mdp, &[vec![(0, 2)]], 1.0)
        .expect_err("a")
        .to_string()
        .contains("trajectory 0 step 0"));
    assert!(initial_distribution(3, &[vec![]])
        .expect_err("empty")
        .to_string()
        .contains("trajectory 0 is empty"));
    assert!(initial_distribution(3, &[vec![(3, 0)]]).is_err());
}

/// Sampled demonstrations of a soft policy average to its feature expectations.
#[test]
fn sampled_trajectories_follow_the_policy() {
    use rand::SeedableRng;
    let mdp = random_mdp(18, 4, 3, 3, 3, false);
    let policy = soft_value_iteration(&mdp, &mdp.reward(&[1.0, -1.0, 0.5]).expect("r"), 5, 1.0).expect("plan");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let demos: Vec<_> = (0..20_000)
        .map(|_| sample_trajectory(&mdp, &policy, 2, &mut rng).expect("sample"))
        .collect();
    assert!(demos.iter().all(|d| d.len() == 5 && d[0].0 == 2));
    let empirical = empirical_feature_expectations(&mdp, &demos, 1.0).expect("mu~");
    let model = model_feature_expectations(&mdp, &policy, &[0.0, 0.0, 1.0, 0.0], 1.0).expect("mu");
    for (e, m) in empirical.iter().zip(&model) {
        assert!((e - m).abs() < 0.03, "sampled {e} vs exact {m}");
    }
    assert!(sample_trajectory(&mdp, &policy, 4, &mut rng).is_err());
}

/// The flat, per-group backup against a plain row-by-row one, on an MDP with several groups of
/// states and rows longer than 8 entries (up to 20): the same additions in the same order, so
/// the values agree to the bit and the policies exactly.
#[test]
fn soft_value_iteration_matches_a_row_by_row_backup() {
    let (n, na, h) = (150, 3, 5);
    let mdp = random_mdp(11, n, na, 4, 20, true);
    let mut reward = mdp.reward(&random_vec(12, 4, 1.0)).expect("reward");
    reward[7] = f64::NEG_INFINITY;
    let policy = soft_value_iteration(&mdp, &reward, h, 0.95).expect("plan");
    let mut v = vec![0f64; n];
    for t in (0..h).rev() {
        let mut v_t = vec![0f64; n];
        for s in 0..n {
            let q: Vec<f64> = (0..na)
                .map(|a| {
                    let r = reward[s * na + a];
                    if t + 1 == h || r == f64::NEG_INFINITY {
                        return r;
                    }
                    let mut ev = 0.0;
                    for (nx, p) in mdp.successors(s, a) {
                        ev += p * v[nx];
                    }
                    r + 0.95 * ev
                })
                .collect();
            let m = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // With the backup's own exp (within 2.5e-16 of libm's; tested in `softmax`).
            let mut e: Vec<f64> = q.iter().map(|x| x - m).collect();
            super::softmax::exp_in_place(&mut e);
            let sum: f64 = e.iter().sum();
            v_t[s] = m + sum.ln();
            for (a, e_a) in e.iter().enumerate() {
                assert_eq!(
                    policy.prob(t, s, a),
                    (e_a * (1.0 / sum)) as f32 as f64,
                    "π t={t} s={s} a={a}"
                );
            }
        }
        v = v_t;
    }
    assert_eq!(policy.soft_values(), &v[..]);
}

/// The tiled passes (what large MDPs use) against the row-ordered ones, on an MDP cut into
/// chunks of 45 source states (the last of 5) × blocks of 37 target states (the last of 19):
/// soft value iteration to the bit, the forward pass to rounding (its sums are grouped
/// differently), from a dense start (tiled from the first step) and from a single state
/// (row-ordered first, tiled once most states are reached).
#[test]
fn tiled_passes_match_the_row_ordered_ones() {
    let (n, na, h) = (500, 4, 6);
    let plain = random_mdp(21, n, na, 5, 12, true).with_tiles(None);
    let blocked = plain.clone().with_tiles(Some((45, 37)));
    let shape = blocked.tiles.as_ref().map(|t| (t.n_chunks(), t.n_blocks()));
    assert_eq!(shape, Some((12, 14)));
    let mut reward = plain.reward(&random_vec(22, 5, 1.0)).expect("reward");
    reward[9] = f64::NEG_INFINITY;
    for discount in [1.0, 0.9] {
        let p0 = soft_value_iteration(&plain, &reward, h, discount).expect("plan");
        let p1 = soft_value_iteration(&blocked, &reward, h, discount).expect("plan");
        assert_eq!(p0.soft_values(), p1.soft_values(), "V_0, γ = {discount}");
        for t in 0..h {
            assert_eq!(p0.step(t), p1.step(t), "π_{t}, γ = {discount}");
        }
        let mut one = vec![0.0; n];
        one[17] = 1.0;
        let dense = random_distribution(23, n);
        for initial in [&dense, &one] {
            let v0 = visitation(&plain, &p0, initial, discount).expect("visits");
            let v1 = visitation(&blocked, &p1, initial, discount).expect("visits");
            assert_all_close(&v1, &v0, 1e-12, "visitation");
            // Two distributions (the IRLF case, a specialised loop) and three (the general one).
            for many in [&[&dense[..], &one[..]][..], &[&one[..], &dense[..], initial][..]] {
                let m0 = model_feature_expectations_many(&plain, &p0, many, discount).expect("μ");
                let m1 = model_feature_expectations_many(&blocked, &p1, many, discount).expect("μ");
                for (a, b) in m1.iter().zip(&m0) {
                    assert_all_close(a, b, 1e-12, "μ");
                }
            }
        }
    }
}

/// A reward given per state (state features, `Mdp::compact_reward`) plans as the same reward
/// repeated for every action, row-ordered and tiled, −∞ states included: to rounding where the
/// soft maximum takes one shift for all states (`softmax::soft_max_shared_shift`), to the bit
/// where V_{t+1} is spread too widely for that and it falls back to each state's maximum. A
/// reward of any other length is refused with both expected lengths named.
#[test]
fn a_per_state_reward_plans_as_the_same_reward_per_pair() {
    let (n, na, h) = (300, 3, 5);
    let plain = random_mdp(31, n, na, 4, 9, true).with_tiles(None);
    let w = random_vec(32, 4, 1.0);
    let mut per_state = plain.compact_reward(&w).expect("reward");
    assert_eq!(per_state.len(), n);
    per_state[5] = f64::NEG_INFINITY;
    let expand = |r: &[f64]| -> Vec<f64> { r.iter().flat_map(|&x| std::iter::repeat_n(x, na)).collect() };
    let per_pair = expand(&per_state);
    let expanded = plain.reward(&w).expect("reward");
    assert_eq!(&expanded[..15], &per_pair[..15]);
    // The same rewards with a few states 2,000 above the rest: V_{t+1} then spans more than
    // the shared shift allows.
    let mut wide = per_state.clone();
    for s in [3, 150, 299] {
        wide[s] += 2000.0;
    }
    for mdp in [plain.clone(), plain.clone().with_tiles(Some((20, 30)))] {
        for discount in [1.0, 0.5, 0.0] {
            let a = soft_value_iteration(&mdp, &per_state, h, discount).expect("plan");
            let b = soft_value_iteration(&mdp, &per_pair, h, discount).expect("plan");
            for (s, (x, y)) in a.soft_values().iter().zip(b.soft_values()).enumerate() {
                let same = x == y || close(*x, *y, 1e-13);
                assert!(same, "V_0({s}), γ = {discount}: {x} vs {y}");
            }
            for t in 0..h {
                for (i, (x, y)) in a.step(t).iter().zip(b.step(t)).enumerate() {
                    // π in f32: the two roundings may differ by one unit in the last place.
                    let same = (x - y).abs() <= 2.5e-7 * y.abs() + 1e-30;
                    assert!(same, "π_{t}[{i}], γ = {discount}: {x} vs {y}");
                }
            }
            let a = soft_value_iteration(&mdp, &wide, h, discount).expect("plan");
            let b = soft_value_iteration(&mdp, &expand(&wide), h, discount).expect("plan");
            assert_eq!(a.soft_values(), b.soft_values(), "wide, γ = {discount}");
            for t in 0..h {
                assert_eq!(a.step(t), b.step(t), "wide: π_{t}, γ = {discount}");
            }
        }
    }
    let err = soft_value_iteration(&plain, &per_pair[..n + 1], h, 1.0).unwrap_err();
    assert!(
        err.to_string().contains("900") && err.to_string().contains("n_states"),
        "{err}"
    );
    per_state[7] = f64::NAN;
    let err = soft_value_iteration(&plain, &per_state, h, 1.0).unwrap_err();
    assert!(err.to_string().contains("reward[7] (state 7)"), "{err}");
}

/// The mean log-likelihood is the plain mean of ln π_t(a|s) over the steps inside the horizon
/// (recomputed here from `prob`), and a zero probability counts as f32's smallest.
#[test]
fn mean_log_likelihood_of_demonstration_steps() {
    let mdp = random_mdp(21, 4, 3, 3, 2, false);
    let policy = soft_value_iteration(&mdp, &mdp.reward(&random_vec(22, 3, 1.0)).unwrap(), 3, 1.0).unwrap();
    let steps = [(0, 1, 2), (1, 3, 0), (2, 0, 1), (3, 0, 0), (0, 9, 0)];
    let inside = &steps[..3];
    let want = inside.iter().map(|&(t, s, a)| policy.prob(t, s, a).ln()).sum::<f64>() / 3.0;
    let (got, n) = policy.mean_log_likelihood(steps).unwrap();
    assert_eq!(n, 3, "t = 3 is past the horizon, s = 9 is not a state");
    assert!(close(got, want, 1e-12), "{got} vs {want}");
    assert!(policy.mean_log_likelihood([(5, 0, 0)]).is_none());
}
