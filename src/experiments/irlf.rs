//! The thesis' IRLF experiments (§3.3.1 Fig 3.2–3.3, §3.3.2 Fig 3.5) as a protocol over a
//! tabular world and a scenario: experts are maximum causal entropy policies for w^D* and
//! w^F*; each run draws training initial states, takes the experts' feature expectations from
//! them, learns with each method, and scores every iteration's policy on the test initial
//! states: V_D,test = w^D*ᵀ μ^π|test and V_F,test = w^F*ᵀ μ^π|test (higher V_D and lower V_F
//! are better).

use crate::algo::irl::{learn, Config, Demos, Method};
use crate::algo::mdp::{
    empirical_feature_expectations, model_feature_expectations, sample_trajectory, soft_value_iteration, Features, Mdp,
    SoftPolicy, Transition,
};
use crate::sim::tabular::{Scenario, TabularWorld};
use rand::seq::index::sample;
use rayon::prelude::*;

/// How the experiment is run (defaults: the thesis' gridworld protocol).
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    pub runs: usize,
    pub iterations: usize,
    /// Training initial states drawn for the successful and the failed demonstrations.
    pub train_states_d: usize,
    pub train_states_f: usize,
    /// Demonstrations sampled from each training state; 0 = the experts' exact feature
    /// expectations from those states (the thesis' protocol).
    pub demos_per_state: usize,
    pub horizon: usize,
    pub discount: f64,
    pub learning_rate: f64,
    /// λ_0 of the annealed IRLF.
    pub lambda0: f64,
    pub lambda_decay: f64,
    pub lambda_min: f64,
    /// λ of IRLF without annealing (the thesis does not give it; λ_min, where the annealed
    /// version ends, by default).
    pub lambda_fixed: f64,
    /// w^D starts uniform in ±init_scale.
    pub init_scale: f64,
    pub seed: u64,
}

impl Default for Protocol {
    fn default() -> Self {
        Protocol {
            runs: 20,
            iterations: 60,
            train_states_d: 5,
            train_states_f: 5,
            demos_per_state: 0,
            horizon: 15,
            discount: 1.0,
            learning_rate: 0.08,
            lambda0: 5.0,
            lambda_decay: 0.96,
            lambda_min: 1.0 / 0.7,
            lambda_fixed: 1.0 / 0.7,
            init_scale: 1.0,
            seed: 0,
        }
    }
}

pub fn method_name(m: Method) -> &'static str {
    match m {
        Method::Irl => "irl",
        Method::Irlf => "irlf",
        Method::IrlfAnnealed => "irlf-annealed",
    }
}

pub fn parse_method(s: &str) -> Result<Method, String> {
    match s {
        "irl" => Ok(Method::Irl),
        "irlf" => Ok(Method::Irlf),
        "irlf-annealed" => Ok(Method::IrlfAnnealed),
        other => Err(format!(
            "unknown method `{other}`; the methods are irl, irlf, irlf-annealed"
        )),
    }
}

/// One scored iteration. `method` is also `expert-d` / `expert-f` for the experts' own values
/// (the reference lines of the figures; iteration-independent).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub scenario: String,
    pub method: String,
    pub run: usize,
    pub iteration: usize,
    pub train_states_d: usize,
    pub v_d_test: f64,
    pub v_f_test: f64,
    pub grad_norm: f64,
    pub lambda: Option<f64>,
}

/// The MDP of a tabular world.
pub fn mdp_of(world: &TabularWorld) -> Result<Mdp, String> {
    let transitions = world
        .transitions
        .iter()
        .map(|&(s, a, next, p)| Transition { s, a, next, p });
    let features = Features::StateDense {
        k: world.n_features(),
        values: world.features.clone(),
    };
    Mdp::new(world.n_states, world.n_actions, transitions, features)
}

fn uniform_over(n_states: usize, states: &[usize]) -> Vec<f64> {
    let mut p = vec![0.0; n_states];
    for &s in states {
        p[s] += 1.0 / states.len() as f64;
    }
    p
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The feature expectations and initial distribution of an expert's demonstrations from `states`.
fn demos_from(
    mdp: &Mdp,
    expert: &SoftPolicy,
    states: &[usize],
    p: &Protocol,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<Demos, String> {
    let initial = uniform_over(mdp.n_states(), states);
    let feature_expectations = if p.demos_per_state == 0 {
        model_feature_expectations(mdp, expert, &initial, p.discount)?
    } else {
        let mut trajectories = Vec::new();
        for &s in states {
            for _ in 0..p.demos_per_state {
                trajectories.push(sample_trajectory(mdp, expert, s, rng)?);
            }
        }
        empirical_feature_expectations(mdp, &trajectories, p.discount)?
    };
    Ok(Demos {
        feature_expectations,
        initial,
    })
}

/// Run the protocol for one scenario: rows for every (method, run, iteration), plus the
/// experts' reference values (run 0 only, one row per iteration so they plot as lines).
pub fn run(
    mdp: &Mdp,
    scenario: &Scenario,
    methods: &[Method],
    p: &Protocol,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<Row>, String> {
    if p.runs == 0 || p.iterations == 0 {
        return Err("runs and iterations must be at least 1".into());
    }
    let n = mdp.n_states();
    for (what, k) in [
        ("train_states_d", p.train_states_d),
        ("train_states_f", p.train_states_f),
    ] {
        if k == 0 || k > n {
            return Err(format!("{what} = {k} must be between 1 and the {n} states"));
        }
    }
    let plan =
        |w: &[f64]| -> Result<SoftPolicy, String> { soft_value_iteration(mdp, &mdp.reward(w)?, p.horizon, p.discount) };
    let expert_d = plan(&scenario.w_success)?;
    let expert_f = plan(&scenario.w_failure)?;
    // The thesis draws test states uniformly over the state space: use all of them.
    let test = vec![1.0 / n as f64; n];
    let score = |policy: &SoftPolicy| -> Result<(f64, f64), String> {
        let mu = model_feature_expectations(mdp, policy, &test, p.discount)?;
        Ok((dot(&scenario.w_success, &mu), dot(&scenario.w_failure, &mu)))
    };
    let mut rows = Vec::new();
    for (name, expert) in [("expert-d", &expert_d), ("expert-f", &expert_f)] {
        let (v_d, v_f) = score(expert)?;
        rows.extend((0..p.iterations).map(|iteration| Row {
            scenario: scenario.name.to_string(),
            method: name.to_string(),
            run: 0,
            iteration,
            train_states_d: p.train_states_d,
            v_d_test: v_d,
            v_f_test: v_f,
            grad_norm: 0.0,
            lambda: None,
        }));
    }
    let jobs: Vec<(usize, Method)> = (0..p.runs).flat_map(|r| methods.iter().map(move |&m| (r, m))).collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Vec<Row>, String>> = jobs
        .par_iter()
        .map(|&(r, method)| {
            // Every method of a run sees the same training states and demonstrations.
            let mut rng = crate::sim::episode_rng(p.seed, r as u64);
            let d_states = sample(&mut rng, n, p.train_states_d).into_vec();
            let f_states = sample(&mut rng, n, p.train_states_f).into_vec();
            let d = demos_from(mdp, &expert_d, &d_states, p, &mut rng)?;
            let f = demos_from(mdp, &expert_f, &f_states, p, &mut rng)?;
            let cfg = Config {
                method,
                learning_rate: p.learning_rate,
                iterations: p.iterations,
                seed: p.seed ^ (r as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
                horizon: p.horizon,
                discount: p.discount,
                lambda: if method == Method::IrlfAnnealed {
                    p.lambda0
                } else {
                    p.lambda_fixed
                },
                lambda_decay: p.lambda_decay,
                lambda_min: p.lambda_min,
                init_scale: p.init_scale,
                tolerance: 0.0,
            };
            let mut out = Vec::with_capacity(p.iterations);
            let mut failed = None;
            learn(mdp, &d, Some(&f), &cfg, |it, policy| match score(policy) {
                Ok((v_d, v_f)) => out.push(Row {
                    scenario: scenario.name.to_string(),
                    method: method_name(method).to_string(),
                    run: r,
                    iteration: it.iteration,
                    train_states_d: p.train_states_d,
                    v_d_test: v_d,
                    v_f_test: v_f,
                    grad_norm: it.grad_norm,
                    lambda: it.lambda,
                }),
                Err(e) => failed = Some(e),
            })?;
            if let Some(e) = failed {
                return Err(e);
            }
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            Ok(out)
        })
        .collect();
    for r in results {
        rows.extend(r?);
    }
    Ok(rows)
}

/// Mean final-iteration values per (scenario, method), for the claims.
pub fn final_means(rows: &[Row]) -> Vec<(String, String, usize, f64, f64)> {
    let last = rows.iter().map(|r| r.iteration).max().unwrap_or(0);
    let mut keys: Vec<(String, String, usize)> = Vec::new();
    for r in rows.iter().filter(|r| r.iteration == last) {
        let k = (r.scenario.clone(), r.method.clone(), r.train_states_d);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(s, m, n)| {
            let sel: Vec<&Row> = rows
                .iter()
                .filter(|r| r.iteration == last && r.scenario == s && r.method == m && r.train_states_d == n)
                .collect();
            let k = sel.len() as f64;
            let v_d = sel.iter().map(|r| r.v_d_test).sum::<f64>() / k;
            let v_f = sel.iter().map(|r| r.v_f_test).sum::<f64>() / k;
            (s, m, n, v_d, v_f)
        })
        .collect()
}

/// The thesis' claims, checked on the final iteration's means: IRLF (both variants) reaches a
/// higher V_D,test than IRL in every scenario, and a lower V_F,test in the complementary one
/// (and on Factory).
pub fn claims(rows: &[Row], world: &str) -> serde_json::Value {
    let means = final_means(rows);
    let get = |s: &str, m: &str, n: usize| {
        means
            .iter()
            .find(|x| x.0 == s && x.1 == m && x.2 == n)
            .map(|x| (x.3, x.4))
    };
    let mut checks = Vec::new();
    for (s, m, n, _, _) in means.iter().filter(|x| x.1 == "irl") {
        for variant in ["irlf", "irlf-annealed"] {
            let (Some((irl_d, irl_f)), Some((v_d, v_f))) = (get(s, m, *n), get(s, variant, *n)) else {
                continue;
            };
            checks.push(serde_json::json!({
                "claim": format!("{variant} V_D,test > irl V_D,test"),
                "scenario": s, "train_states_d": n, "irl": irl_d, variant: v_d, "holds": v_d > irl_d,
            }));
            if s == "complementary" || world == "factory" {
                checks.push(serde_json::json!({
                    "claim": format!("{variant} V_F,test < irl V_F,test"),
                    "scenario": s, "train_states_d": n, "irl": irl_f, variant: v_f, "holds": v_f < irl_f,
                }));
            }
        }
    }
    let all = checks.iter().all(|c| c["holds"] == true);
    serde_json::json!({ "world": world, "all_hold": all, "checks": checks })
}
