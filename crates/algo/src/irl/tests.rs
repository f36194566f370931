//! IRL and IRLF (Algorithm 1) on tiny random MDPs.

use super::*;
use crate::mdp::{model_feature_expectations, soft_value_iteration};
use crate::testing::{random_distribution, random_mdp, random_vec};

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Exact demonstrations of the soft-optimal expert for `w_star`: its μ from `initial`.
fn expert(mdp: &Mdp, w_star: &[f64], initial: Vec<f64>, h: usize, discount: f64) -> Demos {
    let policy = soft_value_iteration(mdp, &mdp.reward(w_star).expect("r"), h, discount).expect("plan");
    let feature_expectations = model_feature_expectations(mdp, &policy, &initial, discount).expect("mu");
    Demos {
        feature_expectations,
        initial,
    }
}

fn config(method: Method) -> Config {
    Config {
        method,
        learning_rate: 0.1,
        iterations: 3000,
        seed: 7,
        horizon: 6,
        discount: 1.0,
        lambda: 5.0,
        lambda_decay: 0.96,
        lambda_min: 1.0 / 0.7,
        init_scale: 0.5,
        tolerance: 0.0,
        adaptive_step: false,
    }
}

/// The adaptive step reaches the tolerance from a step far too large for the fixed rule
/// (which then oscillates without converging) and from one far too small.
#[test]
fn adaptive_step_converges_where_a_fixed_step_does_not() {
    let mdp = random_mdp(11, 8, 3, 4, 3, false);
    let d = expert(&mdp, &random_vec(12, 4, 1.5), random_distribution(13, 8), 6, 1.0);
    let run = |rate: f64, adaptive: bool| {
        let mut cfg = config(Method::Irl);
        cfg.learning_rate = rate;
        cfg.iterations = 2000;
        cfg.tolerance = 1e-6;
        cfg.adaptive_step = adaptive;
        let learned = learn(&mdp, &d, None, &cfg, |_, _| {}).expect("learn");
        let last = learned.history.last().expect("history").grad_norm;
        (last, learned.history.len())
    };
    let (fixed_big, _) = run(50.0, false);
    assert!(fixed_big > 1e-3, "α = 50 fixed should not converge here: {fixed_big}");
    for rate in [50.0, 1e-3] {
        let (last, iterations) = run(rate, true);
        assert!(
            last < 1e-6,
            "adaptive from α = {rate}: ‖μ^π − μ̃‖ = {last} after {iterations}"
        );
    }
    let (fixed_small, _) = run(1e-3, false);
    assert!(fixed_small > 1e-3, "α = 0.001 fixed crawls: {fixed_small}");
}

fn dual(mdp: &Mdp, d: &Demos, w: &[f64], h: usize) -> f64 {
    let policy = soft_value_iteration(mdp, &mdp.reward(w).expect("r"), h, 1.0).expect("plan");
    let z: f64 = d.initial.iter().zip(policy.soft_values()).map(|(p, v)| p * v).sum();
    z - w.iter().zip(&d.feature_expectations).map(|(a, b)| a * b).sum::<f64>()
}

/// Convergence: IRL on the exact feature expectations of a known soft-optimal expert matches
/// them to 1e-4 (and stops early there), for state-action and state features.
#[test]
fn irl_recovers_the_feature_expectations_of_a_known_expert() {
    for (seed, per_state, discount) in [(1, false, 1.0), (2, true, 1.0), (3, false, 0.9)] {
        let mdp = random_mdp(seed, 8, 3, 4, 3, per_state);
        let d = expert(
            &mdp,
            &random_vec(seed + 1, 4, 1.5),
            random_distribution(seed + 2, 8),
            6,
            discount,
        );
        let mut cfg = config(Method::Irl);
        cfg.discount = discount;
        cfg.tolerance = 1e-4;
        let mut seen = 0;
        let learned = learn(&mdp, &d, None, &cfg, |_, _| seen += 1).expect("learn");
        let last = learned.history.last().expect("history");
        assert!(
            last.grad_norm < 1e-4,
            "seed {seed}: ‖μ^π − μ̃‖ = {} after {} iterations",
            last.grad_norm,
            seen
        );
        assert!(
            learned.history.len() < cfg.iterations,
            "seed {seed}: stopped early at the tolerance"
        );
        assert_eq!(seen, learned.history.len());
        let mu = model_feature_expectations(&mdp, &learned.policy, &d.initial, discount).expect("mu");
        let gap: Vec<f64> = mu.iter().zip(&d.feature_expectations).map(|(a, b)| a - b).collect();
        assert!(norm(&gap) < 1e-4, "returned policy is the converged one");
        assert!(learned.w_f.iter().all(|&x| x == 0.0));
    }
}

/// Line 12's printed sign, w ← w − α(μ^π − μ̃), lowers the (convex) dual; the opposite sign
/// raises it. So the thesis' sign is the converging one.
#[test]
fn line_12_descends_the_dual() {
    let mdp = random_mdp(4, 6, 3, 3, 3, false);
    let d = expert(&mdp, &[1.0, -2.0, 0.5], random_distribution(5, 6), 5, 1.0);
    let w = random_vec(6, 3, 1.0);
    let policy = soft_value_iteration(&mdp, &mdp.reward(&w).expect("r"), 5, 1.0).expect("plan");
    let mu = model_feature_expectations(&mdp, &policy, &d.initial, 1.0).expect("mu");
    let g: Vec<f64> = mu.iter().zip(&d.feature_expectations).map(|(a, b)| a - b).collect();
    let step = |sign: f64| -> Vec<f64> { w.iter().zip(&g).map(|(w, g)| w - sign * 0.05 * g).collect() };
    let here = dual(&mdp, &d, &w, 5);
    assert!(dual(&mdp, &d, &step(1.0), 5) < here, "thesis sign lowers the dual");
    assert!(dual(&mdp, &d, &step(-1.0), 5) > here, "flipped sign raises it");
}

/// IRLF follows Algorithm 1 to the bit: line 12 for w^D, line 13 for w^F with the iteration's
/// μ^π|_F and λ, and λ_i = max(λ_0·α_λ^i, λ_min) when annealed (constant otherwise).
#[test]
fn irlf_updates_follow_algorithm_1() {
    let mdp = random_mdp(8, 6, 3, 4, 3, true);
    let d = expert(&mdp, &[1.0, -1.0, 0.5, 0.0], random_distribution(9, 6), 6, 1.0);
    let f = expert(&mdp, &[-1.0, 1.0, 0.0, 1.0], random_distribution(10, 6), 6, 1.0);
    for method in [Method::Irlf, Method::IrlfAnnealed] {
        let mut cfg = config(method);
        cfg.iterations = 60;
        cfg.learning_rate = 0.08;
        let mut its: Vec<Iteration> = Vec::new();
        let learned = learn(&mdp, &d, Some(&f), &cfg, |it, _| its.push(it.clone())).expect("learn");
        assert_eq!(its.len(), 60);
        assert!(its[0].w_f.iter().all(|&x| x == 0.0), "line 5: w^F starts at 0");
        for i in 1..its.len() {
            let (prev, it) = (&its[i - 1], &its[i]);
            let lambda = prev.lambda.expect("IRLF has λ");
            let mu_f = prev.mu_f.as_ref().expect("IRLF has μ_F");
            for (k, mu_f_k) in mu_f.iter().enumerate() {
                assert_eq!(
                    it.w_f[k],
                    (mu_f_k - f.feature_expectations[k]) / lambda,
                    "line 13, iteration {i}"
                );
                let g = prev.mu_d[k] - d.feature_expectations[k];
                assert_eq!(it.w_d[k], prev.w_d[k] - cfg.learning_rate * g, "line 12, iteration {i}");
            }
            let want = match method {
                Method::IrlfAnnealed => (5.0 * 0.96f64.powi(i as i32)).max(1.0 / 0.7),
                _ => 5.0,
            };
            let got = it.lambda.expect("λ");
            assert!(
                (got - want).abs() < 1e-12 * want,
                "{method:?} λ_{i} = {got}, want {want}"
            );
            assert!(got >= cfg.lambda_min || method == Method::Irlf);
        }
        let last = its.last().expect("last");
        let sum: Vec<f64> = last.w_d.iter().zip(&last.w_f).map(|(a, b)| a + b).collect();
        assert_eq!(learned.weights, sum);
        let replanned = soft_value_iteration(&mdp, &mdp.reward(&sum).expect("r"), 6, 1.0).expect("plan");
        assert_eq!(
            replanned.values_at(3, 2),
            learned.policy.values_at(3, 2),
            "policy belongs to the weights"
        );
    }
}

/// What line 13 does: w^F_k > 0 exactly when the policy visits feature k more than the failed
/// demonstrations, which raises that feature's reward and so visits it more still: μ^π|_F is
/// pushed away from μ̃^F. Against plain IRL on the same data (annealed IRLF, thesis settings,
/// 60 iterations), the thesis' sign ends farther from μ̃^F and the flipped sign (the authors'
/// annealed-mode code) ends closer to it, in nearly every trial (the effect is a few percent).
#[test]
fn line_13_pushes_away_from_the_failed_demonstrations() {
    let (mut farther, mut closer_flipped) = (0, 0);
    let trials = 12;
    for seed in 0..trials {
        let mdp = random_mdp(20 + seed, 8, 3, 4, 3, true);
        let start = random_distribution(30 + seed, 8);
        let d = expert(&mdp, &random_vec(40 + seed, 4, 1.0), start.clone(), 6, 1.0);
        let f = expert(&mdp, &random_vec(50 + seed, 4, 1.0), start, 6, 1.0);
        let mut cfg = config(Method::IrlfAnnealed);
        cfg.iterations = 60;
        cfg.learning_rate = 0.08;
        let mut distance_to_f = |method, sign| {
            cfg.method = method;
            let learned = learn_with_line_13_sign(&mdp, &d, Some(&f), &cfg, sign, |_, _| {}).expect("learn");
            let mu = model_feature_expectations(&mdp, &learned.policy, &f.initial, 1.0).expect("mu");
            let gap: Vec<f64> = mu.iter().zip(&f.feature_expectations).map(|(a, b)| a - b).collect();
            norm(&gap)
        };
        let irl = distance_to_f(Method::Irl, 1.0);
        farther += usize::from(distance_to_f(Method::IrlfAnnealed, 1.0) > irl);
        closer_flipped += usize::from(distance_to_f(Method::IrlfAnnealed, -1.0) < irl);
    }
    assert!(
        farther >= 10,
        "thesis sign: farther from μ̃^F than IRL in only {farther} of {trials}"
    );
    assert!(
        closer_flipped >= 10,
        "flipped sign: closer to μ̃^F than IRL in only {closer_flipped} of {trials}"
    );
}

#[test]
fn same_seed_same_result_and_initialisation_in_range() {
    let mdp = random_mdp(11, 5, 2, 3, 2, false);
    let d = expert(&mdp, &[1.0, 0.0, -1.0], random_distribution(12, 5), 4, 1.0);
    let mut cfg = config(Method::Irl);
    cfg.iterations = 5;
    cfg.init_scale = 0.25;
    let a = learn(&mdp, &d, None, &cfg, |_, _| {}).expect("a");
    let b = learn(&mdp, &d, None, &cfg, |_, _| {}).expect("b");
    assert_eq!(a.weights, b.weights);
    assert!(a.history[0].w_d.iter().all(|w| w.abs() <= 0.25));
    cfg.seed += 1;
    assert_ne!(
        learn(&mdp, &d, None, &cfg, |_, _| {}).expect("c").history[0].w_d,
        a.history[0].w_d
    );
}

#[test]
fn bad_configuration_and_demos_are_errors() {
    let mdp = random_mdp(13, 4, 2, 3, 2, false);
    let d = expert(&mdp, &[1.0, 0.0, -1.0], random_distribution(14, 4), 4, 1.0);
    let run = |cfg: &Config, d: &Demos, f: Option<&Demos>| learn(&mdp, d, f, cfg, |_, _| {}).map(|_| ());
    let err = |cfg: Config| run(&cfg, &d, Some(&d)).expect_err("bad config");
    assert!(run(&config(Method::Irlf), &d, None)
        .expect_err("no F")
        .to_string()
        .contains("failed demonstrations"));
    assert!(err(Config {
        learning_rate: -1.0,
        ..config(Method::Irl)
    })
    .to_string()
    .contains("learning_rate"));
    assert!(err(Config {
        iterations: 0,
        ..config(Method::Irl)
    })
    .to_string()
    .contains("iterations"));
    assert!(err(Config {
        lambda: 0.0,
        ..config(Method::Irlf)
    })
    .to_string()
    .contains("lambda"));
    assert!(err(Config {
        lambda_decay: 1.5,
        ..config(Method::IrlfAnnealed)
    })
    .to_string()
    .contains("lambda_decay"));
    assert!(err(Config {
        discount: f64::NAN,
        ..config(Method::Irl)
    })
    .to_string()
    .contains("discount"));
    let short = Demos {
        feature_expectations: vec![0.0; 2],
        initial: d.initial.clone(),
    };
    assert!(run(&config(Method::Irl), &short, None)
        .expect_err("k")
        .to_string()
        .contains("3 features"));
    let unnormalised = Demos {
        feature_expectations: d.feature_expectations.clone(),
        initial: vec![0.5; 4],
    };
    assert!(run(&config(Method::Irlf), &d, Some(&unnormalised))
        .expect_err("P_F")
        .to_string()
        .contains("F demos"));
    // A learning rate that blows the weights up is reported, not a NaN policy.
    let wild = Config {
        learning_rate: f64::MAX,
        iterations: 10,
        ..config(Method::Irl)
    };
    assert!(run(&wild, &d, None)
        .expect_err("diverged")
        .to_string()
        .contains("learning_rate"));
}
