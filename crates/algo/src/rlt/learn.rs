//! The learners (thesis Alg 4 and its ablations): approximate maximum margin planning with a
//! subgradient step on eq 4.14,
//!
//!   ∇_w = w + (λ/D)·Σ_i (F(ρ_i) − F(ρ̃*_i)),   w ← max(w − δ·∇_w, 0)     (eq 4.11, Alg 4 l.17–18)
//!
//! where ρ̃*_i is the path planned under the loss-augmented cost wᵀf − μ·ℓ_i. The projection
//! onto w ≥ 0 keeps every cost non-negative (all features are ≥ 0), which the planners need
//! (the thesis assumes positive costs, §4.3; it does not say how it keeps them so).
//!
//! - RLT*: one cached sampling phase per demonstration (Alg 2), only the wiring each iteration
//!   (Alg 3).
//! - RLT*-NC: a fresh RRT* per demonstration and iteration (new samples every time).
//! - MMP: A* on a grid per demonstration and iteration.
//!
//! Demonstrations are planned in parallel (rayon); results do not depend on the thread count
//! (every tree has its own seed, and the gradient is summed in demonstration order).

use super::features::{path_features, Scene, Social, K};
use super::margin::Margin;
use super::planner::{plan_fresh, Cache, GridPlanner, Planned, PlannerConfig};
use crate::plan::Pose;
use crate::{AlgoError, Result};
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Rlt,
    RltNc,
    Mmp,
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rlt => "rlt",
            Method::RltNc => "rlt-nc",
            Method::Mmp => "mmp",
        }
    }

    pub fn parse(s: &str) -> Result<Method> {
        match s {
            "rlt" => Ok(Method::Rlt),
            "rlt-nc" => Ok(Method::RltNc),
            "mmp" => Ok(Method::Mmp),
            other => Err(AlgoError::config(format!(
                "unknown method `{other}`; the methods are rlt, rlt-nc, mmp"
            ))),
        }
    }
}

/// A demonstration: its scene and the demonstrated path (densely sampled).
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    pub scene: Scene,
    pub path: Vec<Pose>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub method: Method,
    pub planner: PlannerConfig,
    pub iterations: usize,
    /// λ of eq 4.11 (the weight of the data term against ½‖w‖²).
    pub lambda: f64,
    /// δ, the step size.
    pub delta: f64,
    /// μ, the margin's scale (0: no loss augmentation).
    pub margin_scale: f64,
    /// r of the margin's loss density (m).
    pub margin_radius: f64,
    /// The initial weights (the thesis: shortest paths, e₀).
    pub initial: [f64; K],
    pub seed: u64,
}

impl Config {
    pub fn new(method: Method, planner: PlannerConfig) -> Config {
        let mut initial = [0.0; K];
        initial[0] = 1.0;
        Config {
            method,
            planner,
            iterations: 30,
            lambda: 10.0,
            delta: 0.01,
            margin_scale: 0.5,
            margin_radius: 0.5,
            initial,
            seed: 0,
        }
    }

    fn validate(&self) -> Result<()> {
        let ok = self.iterations > 0
            && self.lambda > 0.0
            && self.delta > 0.0
            && self.margin_scale >= 0.0
            && self.margin_radius > 0.0
            && self.initial.iter().all(|w| *w >= 0.0 && w.is_finite());
        if !ok {
            return Err(AlgoError::config(format!(
                "RLT config needs iterations ≥ 1, λ > 0, δ > 0, μ ≥ 0, r > 0 and finite initial weights ≥ 0 (got {self:?})"
            )));
        }
        Ok(())
    }
}

/// One iteration: the weights it planned with, and the subgradient it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Iteration {
    pub weights: [f64; K],
    pub gradient: [f64; K],
}

#[derive(Debug, Clone, PartialEq)]
pub struct Learned {
    pub weights: [f64; K],
    pub iterations: Vec<Iteration>,
}

/// A seed for tree `tree` of demonstration `demo`: distinct streams that do not depend on
/// how many demonstrations or iterations there are.
pub fn tree_seed(seed: u64, demo: usize, tree: usize) -> u64 {
    let mut z =
        seed ^ (demo as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (tree as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 30)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A method's planner, prepared for one demonstration's scene.
pub enum Prepared {
    Cached(Cache),
    Fresh,
    Grid(GridPlanner),
}

impl Prepared {
    pub fn new(
        method: Method,
        cfg: &PlannerConfig,
        scene: &Scene,
        social: Social,
        margin: Option<&Margin>,
        seed: u64,
    ) -> Result<Prepared> {
        Ok(match method {
            Method::Rlt => Prepared::Cached(Cache::build(cfg, scene, social, margin, seed)?),
            Method::RltNc => Prepared::Fresh,
            Method::Mmp => Prepared::Grid(GridPlanner::new(cfg, scene, social, margin)?),
        })
    }

    /// Plans under (w, μ); `seed` is used by the fresh planner only.
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        &self,
        cfg: &PlannerConfig,
        scene: &Scene,
        social: Social,
        margin: Option<&Margin>,
        seed: u64,
        w: &[f64; K],
        mu: f64,
    ) -> Result<Planned> {
        match self {
            Prepared::Cached(c) => c.plan(cfg, scene, w, mu),
            Prepared::Fresh => plan_fresh(cfg, scene, social, margin, seed, w, mu),
            Prepared::Grid(g) => g.plan(cfg, scene, w, mu),
        }
    }
}

/// Learns w from demonstrations whose costs use the social feature set `social`.
/// `on_iteration` sees each iteration as it ends (for progress and gradient statistics).
pub fn learn(
    demos: &[Demo],
    social: Social,
    cfg: &Config,
    mut on_iteration: impl FnMut(&Iteration),
) -> Result<Learned> {
    cfg.validate()?;
    if demos.is_empty() {
        return Err(AlgoError::input("RLT needs at least one demonstration"));
    }
    if demos.iter().any(|d| d.path.len() < 2) {
        return Err(AlgoError::input(
            "every demonstration needs a path of at least two poses",
        ));
    }
    let p = &cfg.planner;
    // Lines 4–8 of Alg 4: the demonstrations' feature sums, margins and (RLT*) caches.
    let prepared: Vec<(Margin, [f64; K], Prepared)> = demos
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            let margin = Margin::new(&d.path, &d.scene.map.bounds, cfg.margin_radius, 0.05)?;
            let f_demo = path_features(&d.scene, social, &d.path);
            let planner = Prepared::new(
                cfg.method,
                p,
                &d.scene,
                social,
                Some(&margin),
                tree_seed(cfg.seed, i, 0),
            )?;
            Ok((margin, f_demo, planner))
        })
        .collect::<Result<_>>()?;
    let mut w = cfg.initial;
    let mut history = Vec::with_capacity(cfg.iterations);
    let scale = cfg.lambda / demos.len() as f64;
    for it in 0..cfg.iterations {
        let planned: Vec<[f64; K]> = demos
            .par_iter()
            .zip(&prepared)
            .enumerate()
            .map(|(i, (d, (margin, _, planner)))| {
                let seed = tree_seed(cfg.seed, i, it + 1);
                Ok(planner
                    .plan(p, &d.scene, social, Some(margin), seed, &w, cfg.margin_scale)?
                    .features)
            })
            .collect::<Result<_>>()?;
        let mut gradient = w;
        for ((_, f_demo, _), f_plan) in prepared.iter().zip(&planned) {
            for k in 0..K {
                gradient[k] += scale * (f_demo[k] - f_plan[k]);
            }
        }
        let step = Iteration { weights: w, gradient };
        on_iteration(&step);
        history.push(step);
        for k in 0..K {
            w[k] = (w[k] - cfg.delta * gradient[k]).max(0.0);
        }
    }
    Ok(Learned {
        weights: w,
        iterations: history,
    })
}
