//! The thesis' IRLF experiments (§3.3.1 Fig 3.2–3.3, §3.3.2 Fig 3.5) as a protocol over a
//! tabular world and a scenario: experts are maximum causal entropy policies for w^D* and
//! w^F*; each run draws training initial states, takes the experts' feature expectations from
//! them, learns with each method, and scores every iteration's policy on the test initial
//! states: V_D,test = w^D*ᵀ μ^π|test and V_F,test = w^F*ᵀ μ^π|test (higher V_D and lower V_F
//! are better).

use super::error::{ExperimentError, Result};
use lfdpipe_algo::irl::{learn, Config, Demos, Method};
use lfdpipe_algo::mdp::{
    empirical_feature_expectations, model_feature_expectations, sample_trajectory, soft_value_iteration, Mdp,
    SoftPolicy,
};
use lfdpipe_sim::tabular::Scenario;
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

pub fn parse_method(s: &str) -> Result<Method> {
    match s {
        "irl" => Ok(Method::Irl),
        "irlf" => Ok(Method::Irlf),
        "irlf-annealed" => Ok(Method::IrlfAnnealed),
        other => Err(ExperimentError::config(format!(
            "unknown method `{other}`; the methods are irl, irlf, irlf-annealed"
        ))),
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
) -> Result<Demos> {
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
) -> Result<Vec<Row>> {
    if p.runs == 0 || p.iterations == 0 {
        return Err(ExperimentError::config("runs and iterations must be at least 1"));
    }
    let n = mdp.n_states();
    for (what, k) in [
        ("train_states_d", p.train_states_d),
        ("train_states_f", p.train_states_f),
    ] {
        if k == 0 || k > n {
            return Err(ExperimentError::config(format!(
                "{what} = {k} must be between 1 and the {n} states"
            )));
        }
    }
    let plan = |w: &[f64]| -> Result<SoftPolicy, lfdpipe_algo::AlgoError> {
        soft_value_iteration(mdp, &mdp.reward(w)?, p.horizon, p.discount)
    };
    let expert_d = plan(&scenario.w_success)?;
    let expert_f = plan(&scenario.w_failure)?;
    // The thesis draws test states uniformly over the state space: use all of them.
    let test = vec![1.0 / n as f64; n];
    let score = |policy: &SoftPolicy| -> Result<(f64, f64)> {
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
    let results: Vec<Result<Vec<Row>>> = jobs
        .par_iter()
        .map(|&(r, method)| {
            // Every method of a run sees the same training states and demonstrations.
            let mut rng = lfdpipe_sim::episode_rng(p.seed, r as u64);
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
                adaptive_step: false,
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

/// Final-iteration (run, V_D,test, V_F,test) per (scenario, method, train_states_d), in the
/// order the keys first appear.
type FinalRuns = Vec<((String, String, usize), Vec<(usize, f64, f64)>)>;

fn final_runs(rows: &[Row]) -> FinalRuns {
    let last = rows.iter().map(|r| r.iteration).max().unwrap_or(0);
    let mut out: FinalRuns = Vec::new();
    for r in rows.iter().filter(|r| r.iteration == last) {
        let key = (r.scenario.clone(), r.method.clone(), r.train_states_d);
        let value = (r.run, r.v_d_test, r.v_f_test);
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, runs)) => runs.push(value),
            None => out.push((key, vec![value])),
        }
    }
    out
}

/// How far a claimed improvement stands out of the runs' noise: the mean of the per-run
/// differences (every method of a run sees the same training states and demonstrations, so the
/// runs pair up) and its standard error. With one run there is no spread to judge by: the
/// standard error is 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedDifference {
    pub runs: usize,
    pub mean: f64,
    pub standard_error: f64,
}

impl PairedDifference {
    /// Over the runs present in both; `None` when they share none.
    pub fn of(improved: &[(usize, f64)], baseline: &[(usize, f64)]) -> Option<Self> {
        let diffs: Vec<f64> = improved
            .iter()
            .filter_map(|&(run, x)| baseline.iter().find(|b| b.0 == run).map(|b| x - b.1))
            .collect();
        let n = diffs.len();
        if n == 0 {
            return None;
        }
        let mean = diffs.iter().sum::<f64>() / n as f64;
        let standard_error = if n < 2 {
            0.0
        } else {
            let var = diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        };
        Some(PairedDifference {
            runs: n,
            mean,
            standard_error,
        })
    }

    /// "holds" when the mean improvement exceeds two standard errors, "fails" when it is below
    /// minus two, "within noise" between (where more runs would tell).
    pub fn verdict(&self) -> &'static str {
        let margin = 2.0 * self.standard_error;
        if self.mean > margin {
            "holds"
        } else if self.mean < -margin {
            "fails"
        } else {
            "within noise"
        }
    }
}

/// The thesis' claims, checked on the final iteration: IRLF (both variants) reaches a higher
/// V_D,test than IRL in every scenario, and a lower V_F,test in the complementary one (and on
/// Factory). Each check gives both means and `holds` (the thesis' reading: the means differ the
/// claimed way), and the paired difference over runs with its `verdict`, which says whether that
/// difference stands out of the runs' spread. `all_hold` reads the means, `all_beyond_noise` the
/// verdicts.
pub fn claims(rows: &[Row], world: &str) -> serde_json::Value {
    let finals = final_runs(rows);
    let get = |s: &str, m: &str, n: usize| finals.iter().find(|(k, _)| k.0 == s && k.1 == m && k.2 == n);
    let mean = |v: &[(usize, f64)]| v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64;
    let mut checks = Vec::new();
    for ((s, _, n), irl_runs) in finals.iter().filter(|(k, _)| k.1 == "irl") {
        for variant in ["irlf", "irlf-annealed"] {
            let Some((_, runs)) = get(s, variant, *n) else {
                continue;
            };
            let mut claim = |value: &str, sign: f64| {
                // Signed so that the claimed direction is positive: V_D up, V_F down.
                let pick = |v: &[(usize, f64, f64)]| -> Vec<(usize, f64)> {
                    v.iter()
                        .map(|&(r, d, f)| (r, sign * if value == "V_D" { d } else { f }))
                        .collect()
                };
                let (ours, theirs) = (pick(runs), pick(irl_runs));
                let Some(diff) = PairedDifference::of(&ours, &theirs) else {
                    return;
                };
                // The means, signed like the values; `sign ·` gives them back as they were.
                let (m_ours, m_irl) = (mean(&ours), mean(&theirs));
                let relation = if sign > 0.0 { ">" } else { "<" };
                checks.push(serde_json::json!({
                    "claim": format!("{variant} {value},test {relation} irl {value},test"),
                    "scenario": s, "train_states_d": n, "irl": sign * m_irl, variant: sign * m_ours,
                    "holds": m_ours > m_irl,
                    "runs": diff.runs, "mean_improvement": diff.mean, "standard_error": diff.standard_error,
                    "verdict": diff.verdict(),
                }));
            };
            claim("V_D", 1.0);
            if s == "complementary" || world == "factory" {
                claim("V_F", -1.0);
            }
        }
    }
    let all = checks.iter().all(|c| c["holds"] == true);
    let beyond_noise = checks.iter().all(|c| c["verdict"] == "holds");
    serde_json::json!({ "world": world, "all_hold": all, "all_beyond_noise": beyond_noise, "checks": checks })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_difference_pairs_runs_and_weighs_the_spread() {
        // Differences 2, 3, 0 over runs 0..3 (run 3 has no partner): mean 5/3, sample
        // variance 7/3, standard error √(7/9) ≈ 0.882, so 5/3 < 2·se: within noise.
        let ours = [(0, 3.0), (2, 4.0), (1, 5.0)];
        let base = [(0, 1.0), (1, 2.0), (2, 4.0), (3, 9.0)];
        let d = PairedDifference::of(&ours, &base).unwrap();
        assert_eq!(d.runs, 3);
        assert!((d.mean - 5.0 / 3.0).abs() < 1e-12);
        assert!((d.standard_error - (7.0f64 / 9.0).sqrt()).abs() < 1e-12);
        assert_eq!(d.verdict(), "within noise");
        // The same mean with no spread holds; its mirror fails; one run is judged by its sign.
        let tight = PairedDifference::of(&[(0, 2.0), (1, 3.0)], &[(0, 1.0), (1, 2.0)]).unwrap();
        assert_eq!((tight.standard_error, tight.verdict()), (0.0, "holds"));
        let worse = PairedDifference::of(&[(0, 1.0), (1, 2.0)], &[(0, 2.0), (1, 3.1)]).unwrap();
        assert_eq!(worse.verdict(), "fails");
        assert_eq!(
            PairedDifference::of(&[(4, -1.0)], &[(4, 0.0)]).unwrap().verdict(),
            "fails"
        );
        assert!(PairedDifference::of(&[(0, 1.0)], &[(1, 1.0)]).is_none());
    }

    fn row(scenario: &str, method: &str, run: usize, iteration: usize, v_d: f64, v_f: f64) -> Row {
        Row {
            scenario: scenario.into(),
            method: method.into(),
            run,
            iteration,
            train_states_d: 5,
            v_d_test: v_d,
            v_f_test: v_f,
            grad_norm: 0.0,
            lambda: None,
        }
    }

    #[test]
    fn claims_read_the_final_iteration_and_say_which_stand_out_of_the_noise() {
        let mut rows = Vec::new();
        for run in 0..3 {
            let r = run as f64;
            // An earlier iteration where IRL is ahead: ignored, only the last one counts.
            rows.push(row("complementary", "irl", run, 0, 0.0, -50.0));
            rows.push(row("complementary", "irl", run, 1, -10.0 - r, -5.0 - r));
            rows.push(row("complementary", "irlf", run, 0, -99.0, 0.0));
            // V_D up by 2 in every run (beyond noise); V_F down by 2.2, 0.2 and −1.8 (a mean
            // of 0.2 the claimed way, a standard error of 2/√3: within noise).
            rows.push(row("complementary", "irlf", run, 1, -8.0 - r, -7.2 + r));
        }
        let c = claims(&rows, "irlf-gridworld");
        let checks = c["checks"].as_array().unwrap();
        assert_eq!(checks.len(), 2, "{c}");
        assert_eq!(checks[0]["claim"], "irlf V_D,test > irl V_D,test");
        assert_eq!(checks[0]["verdict"], "holds");
        assert!((checks[0]["mean_improvement"].as_f64().unwrap() - 2.0).abs() < 1e-12);
        assert!((checks[0]["irl"].as_f64().unwrap() + 11.0).abs() < 1e-12);
        assert_eq!(checks[1]["claim"], "irlf V_F,test < irl V_F,test");
        assert_eq!(
            (checks[1]["holds"].as_bool(), checks[1]["verdict"].as_str()),
            (Some(true), Some("within noise"))
        );
        assert_eq!(
            (c["all_hold"].as_bool(), c["all_beyond_noise"].as_bool()),
            (Some(true), Some(false))
        );
    }
}
