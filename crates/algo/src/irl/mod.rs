//! Maximum causal entropy IRL and IRL from failure (IRLF), thesis Algorithm 1.
//!
//! Each iteration: R = (w^D + w^F)ᵀφ → soft value iteration → μ^π|_D (and μ^π|_F) → updates
//! - line 12: w^D ← w^D − α(μ^π|_D − μ̃^D). This is gradient DESCENT on the dual
//!   L(w) = Σ_s P(s)·V_0(s) − wᵀμ̃, which is convex with gradient μ^π|_D − μ̃^D (eq 3.13/3.30),
//!   i.e. w ← w + α(μ̃ − μ^π): a feature the policy visits less than the demonstrations gets
//!   a larger weight. The printed sign is the converging one (checked in the tests).
//! - line 13: w^F ← (μ^π|_F − μ̃^F)/λ, exactly as printed (eq 3.32; benchmarks.md: the authors'
//!   code flips it in its annealed mode, a bug there). It rewards features the policy visits
//!   MORE than the failed demonstrations, so it pushes μ^π|_F away from μ̃^F (tests show it).
//! - annealed: λ ← max(α_λ·λ, λ_min) while λ > λ_min (the thesis decreases while λ > λ_min;
//!   flooring keeps λ ≥ λ_min exactly, so λ_i = max(λ_0·α_λ^i, λ_min)).
//!
//! IRL is the same without F (w^F = 0).

use super::mdp::{model_feature_expectations_many, soft_value_iteration_into, Mdp, SoftPolicy};
use crate::{AlgoError, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[cfg(test)]
mod tests;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Maximum causal entropy IRL (successful demonstrations only).
    Irl,
    /// IRLF with a constant λ.
    Irlf,
    /// IRLF with λ annealed from `lambda` by `lambda_decay` down to `lambda_min`.
    IrlfAnnealed,
}

#[derive(Debug, Clone)]
pub struct Config {
    pub method: Method,
    /// α (thesis: 0.08).
    pub learning_rate: f64,
    pub iterations: usize,
    /// Seeds the initial w^D.
    pub seed: u64,
    pub horizon: usize,
    /// 1.0 for the thesis' undiscounted finite horizon; used for planning and feature expectations.
    pub discount: f64,
    /// λ (Irlf) or λ_0 (IrlfAnnealed); unused by Irl.
    pub lambda: f64,
    /// α_λ (thesis 0.96).
    pub lambda_decay: f64,
    /// λ_min (thesis 1/0.7).
    pub lambda_min: f64,
    /// w^D starts uniform in [−init_scale, init_scale] drawn from `seed`; 0 starts at zero.
    pub init_scale: f64,
    /// Stop early once ‖μ^π|_D − μ̃^D‖ < tolerance; 0 = run all iterations.
    pub tolerance: f64,
    /// Adapt α from `learning_rate` as the run goes ("bold driver"): ×1.1 after an iteration
    /// whose gradient is smaller than the last, ×0.5 after one whose gradient grew. A fixed α
    /// that suits one dataset's feature scale overshoots or crawls on another (sums over a
    /// 15-step horizon of one-hot bins); the thesis' runs use the fixed α.
    pub adaptive_step: bool,
}

impl Config {
    /// The thesis' gridworld settings (§3.3.1): α 0.08, 60 iterations, h 15, λ_0 5, α_λ 0.96,
    /// λ_min 1/0.7, undiscounted.
    pub fn thesis(method: Method, seed: u64) -> Config {
        Config {
            method,
            learning_rate: 0.08,
            iterations: 60,
            seed,
            horizon: 15,
            discount: 1.0,
            lambda: 5.0,
            lambda_decay: 0.96,
            lambda_min: 1.0 / 0.7,
            init_scale: 1.0,
            tolerance: 0.0,
            adaptive_step: false,
        }
    }

    fn check(&self) -> Result<()> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !positive(self.learning_rate) {
            return Err(AlgoError::config(format!(
                "learning_rate {} must be finite and > 0 (thesis: 0.08)",
                self.learning_rate
            )));
        }
        if self.iterations == 0 {
            return Err(AlgoError::config("iterations must be at least 1"));
        }
        if self.horizon == 0 {
            return Err(AlgoError::config("horizon must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return Err(AlgoError::config(format!(
                "discount {} must be in [0, 1]",
                self.discount
            )));
        }
        if !(self.init_scale.is_finite() && self.init_scale >= 0.0) {
            return Err(AlgoError::config(format!(
                "init_scale {} must be finite and ≥ 0",
                self.init_scale
            )));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(AlgoError::config(format!(
                "tolerance {} must be finite and ≥ 0 (0 = never stop early)",
                self.tolerance
            )));
        }
        if self.method != Method::Irl && !positive(self.lambda) {
            return Err(AlgoError::config(format!(
                "lambda {} must be finite and > 0 for IRLF (thesis λ_0: 5)",
                self.lambda
            )));
        }
        if self.method == Method::IrlfAnnealed {
            if !(self.lambda_decay > 0.0 && self.lambda_decay <= 1.0) {
                return Err(AlgoError::config(format!(
                    "lambda_decay {} must be in (0, 1] (thesis: 0.96)",
                    self.lambda_decay
                )));
            }
            if !positive(self.lambda_min) {
                return Err(AlgoError::config(format!(
                    "lambda_min {} must be finite and > 0 (thesis: 1/0.7)",
                    self.lambda_min
                )));
            }
        }
        Ok(())
    }
}

/// One dataset as the learner sees it: μ̃ (eq 2.7) and P(s_1) (normalised first-state counts).
#[derive(Debug, Clone)]
pub struct Demos {
    pub feature_expectations: Vec<f64>,
    pub initial: Vec<f64>,
}

/// What one iteration computed. `w_d`, `w_f` are the weights that produced this iteration's
/// policy (before the iteration's updates); `mu_d`, `mu_f` that policy's feature expectations.
#[derive(Debug, Clone)]
pub struct Iteration {
    pub iteration: usize,
    /// ‖μ^π|_D − μ̃^D‖₂.
    pub grad_norm: f64,
    /// The λ used in this iteration's line 13 (None for IRL).
    pub lambda: Option<f64>,
    pub w_d: Vec<f64>,
    pub w_f: Vec<f64>,
    pub mu_d: Vec<f64>,
    pub mu_f: Option<Vec<f64>>,
}

/// The result: `policy` is the last iteration's policy and `weights` = `w_d` + `w_f` the reward
/// weights that produced it (the last iteration's pre-update weights, so the pair is consistent
/// and no extra planning is spent).
#[derive(Debug, Clone)]
pub struct Learned {
    pub weights: Vec<f64>,
    pub w_d: Vec<f64>,
    pub w_f: Vec<f64>,
    pub policy: SoftPolicy,
    pub history: Vec<Iteration>,
}

/// Algorithm 1 of the thesis (see the module notes for the signs). `f` is required by the IRLF
/// methods and ignored by IRL. `on_iteration` sees each iteration and its policy (to compute
/// test values); it runs before the iteration's updates are applied.
pub fn learn(
    mdp: &Mdp,
    d: &Demos,
    f: Option<&Demos>,
    cfg: &Config,
    on_iteration: impl FnMut(&Iteration, &SoftPolicy),
) -> Result<Learned> {
    learn_with_line_13_sign(mdp, d, f, cfg, 1.0, on_iteration)
}

/// [`learn`] with line 13 as w^F ← sign·(μ^π|_F − μ̃^F)/λ: sign = 1 is the thesis; the tests
/// use −1 (the authors' annealed-mode code) to show what each sign does.
pub(crate) fn learn_with_line_13_sign(
    mdp: &Mdp,
    d: &Demos,
    f: Option<&Demos>,
    cfg: &Config,
    sign: f64,
    mut on_iteration: impl FnMut(&Iteration, &SoftPolicy),
) -> Result<Learned> {
    cfg.check()?;
    let k = mdp.n_features();
    check_demos(mdp, d, "D")?;
    let f = match (cfg.method, f) {
        (Method::Irl, _) => None,
        (_, Some(f)) => {
            check_demos(mdp, f, "F")?;
            Some(f)
        }
        (_, None) => {
            return Err(AlgoError::input(
                "IRLF needs failed demonstrations: pass Some(F demos), or use Method::Irl",
            ))
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut w_d: Vec<f64> = (0..k)
        .map(|_| {
            if cfg.init_scale > 0.0 {
                rng.random_range(-cfg.init_scale..=cfg.init_scale)
            } else {
                0.0
            }
        })
        .collect();
    let mut w_f = vec![0.0; k];
    let mut lambda = cfg.lambda;
    let mut history = Vec::with_capacity(cfg.iterations);
    // One policy, planned into again every iteration: its memory (452 MB at thesis scale) is
    // reused instead of freed and faulted in afresh.
    let mut policy = SoftPolicy::default();
    let (mut step, mut last_grad_norm) = (cfg.learning_rate, f64::INFINITY);
    for i in 0..cfg.iterations {
        let w: Vec<f64> = w_d.iter().zip(&w_f).map(|(a, b)| a + b).collect();
        let reward = mdp.compact_reward(&w).map_err(|e| AlgoError::Diverged {
            iteration: i,
            source: Box::new(e),
        })?;
        soft_value_iteration_into(mdp, &reward, cfg.horizon, cfg.discount, &mut policy).map_err(|e| {
            AlgoError::InIteration {
                iteration: i,
                source: Box::new(e),
            }
        })?;
        drop(reward);
        let initials: Vec<&[f64]> = std::iter::once(&d.initial[..])
            .chain(f.map(|f| &f.initial[..]))
            .collect();
        let mut mus = model_feature_expectations_many(mdp, &policy, &initials, cfg.discount)?;
        let mu_f = if f.is_some() { mus.pop() } else { None };
        let mu_d = mus.pop().expect("μ_D is always computed");
        let grad: Vec<f64> = mu_d.iter().zip(&d.feature_expectations).map(|(m, e)| m - e).collect();
        let grad_norm = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
        let it = Iteration {
            iteration: i,
            grad_norm,
            lambda: f.map(|_| lambda),
            w_d: w_d.clone(),
            w_f: w_f.clone(),
            mu_d,
            mu_f,
        };
        on_iteration(&it, &policy);
        let converged = cfg.tolerance > 0.0 && grad_norm < cfg.tolerance;
        let done = converged || i + 1 == cfg.iterations;
        if !done {
            if cfg.adaptive_step && i > 0 {
                step *= if grad_norm < last_grad_norm { 1.1 } else { 0.5 };
            }
            last_grad_norm = grad_norm;
            // Line 12 (descent on the convex dual), then line 13 and the λ schedule.
            for (w, g) in w_d.iter_mut().zip(&grad) {
                *w -= step * g;
            }
            if let (Some(f), Some(mu_f)) = (f, &it.mu_f) {
                for ((w, m), e) in w_f.iter_mut().zip(mu_f).zip(&f.feature_expectations) {
                    *w = sign * (m - e) / lambda;
                }
                if cfg.method == Method::IrlfAnnealed && lambda > cfg.lambda_min {
                    lambda = (cfg.lambda_decay * lambda).max(cfg.lambda_min);
                }
            }
        }
        history.push(it);
        if done {
            break;
        }
    }
    // The last iteration applied no update, so w_d, w_f are the weights of its policy.
    // Every iteration that plans records itself.
    if history.is_empty() {
        return Err(AlgoError::internal("no iteration ran"));
    }
    let weights = w_d.iter().zip(&w_f).map(|(a, b)| a + b).collect();
    Ok(Learned {
        weights,
        w_d,
        w_f,
        policy,
        history,
    })
}

fn check_demos(mdp: &Mdp, demos: &Demos, name: &str) -> Result<()> {
    let k = mdp.n_features();
    if demos.feature_expectations.len() != k {
        return Err(AlgoError::input(format!(
            "{name} demos: {} feature expectations given, the MDP has {k} features",
            demos.feature_expectations.len()
        )));
    }
    if let Some(i) = demos.feature_expectations.iter().position(|x| !x.is_finite()) {
        return Err(AlgoError::input(format!(
            "{name} demos: feature expectation {i} is not finite"
        )));
    }
    mdp.check_distribution(&demos.initial, &format!("{name} demos' initial distribution"))
}
