//! The three planners the learners plan with, over one demonstration's scene: RRT* afresh
//! (RLT*-NC), RRT* over a cached sampling phase (RLT*), and A* on a grid (MMP). Each returns
//! the planned path and its feature sums as the planner saw them (the F(ρ̃*) of eq 4.11).

use super::features::{dot, FeatureMap, Scene, Social, K};
use super::margin::Margin;
use crate::plan::astar::{astar, Grid};
use crate::plan::rrt_star::{
    default_gamma, edge_summary, plan_cached, rrt_star, sample_extensions, Extension, Params, Problem, Tree,
};
use crate::plan::{Pose, Robot, Steer};
use crate::{AlgoError, Result};

/// What the sampling phase keeps of a steered edge: its feature sums and its margin loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeSums {
    pub f: [f64; K],
    pub loss: f64,
}

/// How the planners plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    pub robot: Robot,
    /// RRT*: vertices per tree (the planning budget; RLT*'s cache size).
    pub vertices: usize,
    /// RRT*: the steer step η.
    pub eta: f64,
    /// RRT*: γ_RRT* (None: `default_gamma` for the room).
    pub gamma: Option<f64>,
    pub goal_bias: f64,
    /// The goal region's radius (m).
    pub goal_radius: f64,
    /// Straight-line steering samples a path every this many metres.
    pub steer_step: f64,
    /// A*: the grid resolution (m).
    pub grid_resolution: f64,
    /// Edge costs are at least this much per metre (see `augmented_cost`).
    pub cost_floor: f64,
}

impl PlannerConfig {
    pub fn new(robot: Robot) -> PlannerConfig {
        PlannerConfig {
            robot,
            vertices: 1000,
            eta: 1.0,
            gamma: None,
            goal_bias: 0.05,
            goal_radius: 0.3,
            steer_step: 0.05,
            grid_resolution: 0.2,
            cost_floor: 1e-3,
        }
    }

    fn steer(&self) -> Steer {
        Steer::for_robot(self.robot, self.steer_step)
    }

    fn problem<'a>(&self, scene: &'a Scene) -> Problem<'a> {
        Problem {
            robot: self.robot,
            map: &scene.map,
            steer: self.steer(),
            start: scene.start,
            goal: scene.goal,
            goal_radius: self.goal_radius,
        }
    }

    fn params(&self, scene: &Scene, seed: u64) -> Params {
        Params {
            vertices: self.vertices,
            eta: self.eta,
            gamma: self.gamma.unwrap_or_else(|| default_gamma(self.robot, &scene.map)),
            goal_bias: self.goal_bias,
            seed,
        }
    }
}

/// The loss-augmented edge cost wᵀF − μ·L of eq 4.12, floored at `floor` per metre (plus a
/// hair, for edges that only turn on the spot): RRT* needs positive edge costs, and a margin
/// larger than the cost would otherwise reward detours without bound.
pub fn augmented_cost(w: &[f64; K], mu: f64, e: &EdgeSums, floor: f64) -> f64 {
    (dot(w, &e.f) - mu * e.loss).max(floor * e.f[0]) + 1e-12
}

/// A planned path: dense poses and the feature sums the planner computed for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub path: Vec<Pose>,
    pub features: [f64; K],
}

fn summariser<'a>(
    scene: &'a Scene,
    social: Social,
    margin: Option<&'a Margin>,
) -> impl FnMut(&[Pose]) -> EdgeSums + 'a {
    let features = FeatureMap::new(scene, social);
    move |path: &[Pose]| EdgeSums {
        f: features.path(path),
        loss: margin.map_or(0.0, |m| m.path_loss(path)),
    }
}

fn best_path(cfg: &PlannerConfig, scene: &Scene, tree: &Tree, exts: &[Extension<EdgeSums>]) -> Result<Planned> {
    let goal = tree.best_in_goal(&scene.goal, cfg.goal_radius).ok_or_else(|| {
        AlgoError::no_path(format!(
            "RRT* with {} vertices did not reach the goal region (radius {} m): raise the vertices or the goal radius",
            tree.len() - 1,
            cfg.goal_radius
        ))
    })?;
    let mut features = [0.0; K];
    for (_, edge) in tree.path_to(goal) {
        if let Some(e) = edge {
            for (t, v) in features.iter_mut().zip(edge_summary(exts, e).f) {
                *t += v;
            }
        }
    }
    Ok(Planned {
        path: tree.dense_path(&cfg.steer(), goal)?,
        features,
    })
}

/// The sampling phase of one scene, once (thesis Alg 2).
pub struct Cache {
    extensions: Vec<Extension<EdgeSums>>,
}

impl Cache {
    pub fn build(
        cfg: &PlannerConfig,
        scene: &Scene,
        social: Social,
        margin: Option<&Margin>,
        seed: u64,
    ) -> Result<Cache> {
        let extensions = sample_extensions(
            &cfg.problem(scene),
            cfg.params(scene, seed),
            summariser(scene, social, margin),
        )?;
        Ok(Cache { extensions })
    }

    /// Configurations in the cache (the start excluded).
    pub fn len(&self) -> usize {
        self.extensions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.extensions.is_empty()
    }

    /// Cached edges (forward and backward), for reporting the cache's size.
    pub fn edges(&self) -> usize {
        self.extensions
            .iter()
            .map(|e| 1 + e.forward.len() + e.backward.len())
            .sum()
    }

    /// Thesis Alg 3: wiring only, under the cost (w, μ).
    pub fn plan(&self, cfg: &PlannerConfig, scene: &Scene, w: &[f64; K], mu: f64) -> Result<Planned> {
        let tree = plan_cached(scene.start, &self.extensions, |e: &EdgeSums| {
            augmented_cost(w, mu, e, cfg.cost_floor)
        })?;
        best_path(cfg, scene, &tree, &self.extensions)
    }
}

/// RRT* from scratch under the cost (w, μ) (RLT*-NC's planner; also the demonstrator's).
pub fn plan_fresh(
    cfg: &PlannerConfig,
    scene: &Scene,
    social: Social,
    margin: Option<&Margin>,
    seed: u64,
    w: &[f64; K],
    mu: f64,
) -> Result<Planned> {
    let (tree, exts) = rrt_star(
        &cfg.problem(scene),
        cfg.params(scene, seed),
        summariser(scene, social, margin),
        |e: &EdgeSums| augmented_cost(w, mu, e, cfg.cost_floor),
    )?;
    best_path(cfg, scene, &tree, &exts)
}

/// A* over a grid of one scene, with the feature densities and margin losses of its nodes
/// computed once. An edge a → b costs |ab|·max(wᵀf(b) − μ·ℓ(b), floor), the right Riemann sum
/// of the continuous planners over one grid step.
pub struct GridPlanner {
    grid: Grid,
    free: Vec<bool>,
    features: Vec<[f64; K]>,
    loss: Vec<f64>,
}

impl GridPlanner {
    pub fn new(cfg: &PlannerConfig, scene: &Scene, social: Social, margin: Option<&Margin>) -> Result<GridPlanner> {
        if cfg.robot != Robot::Holonomic {
            return Err(AlgoError::config(
                "MMP plans on a grid, which has no motion constraints: it needs robot = holonomic",
            ));
        }
        let grid = Grid::over(&scene.map.bounds, cfg.grid_resolution)?;
        let poses: Vec<Pose> = (0..grid.len()).map(|v| grid.pose(v)).collect();
        Ok(GridPlanner {
            grid,
            free: poses.iter().map(|p| scene.map.is_free(p.x, p.y)).collect(),
            features: {
                let map = FeatureMap::new(scene, social);
                poses.iter().map(|p| map.point(p.x, p.y)).collect()
            },
            loss: poses
                .iter()
                .map(|p| margin.map_or(0.0, |m| m.density(p.x, p.y)))
                .collect(),
        })
    }

    fn nearest_free(&self, p: &Pose) -> Option<usize> {
        let v = self.grid.nearest_node(p.x, p.y);
        if self.free[v] {
            return Some(v);
        }
        (0..self.grid.len()).filter(|&u| self.free[u]).min_by(|&a, &b| {
            let (da, db) = (
                self.grid.pose(a).planar_distance(p),
                self.grid.pose(b).planar_distance(p),
            );
            da.total_cmp(&db)
        })
    }

    pub fn plan(&self, cfg: &PlannerConfig, scene: &Scene, w: &[f64; K], mu: f64) -> Result<Planned> {
        let density: Vec<f64> = self
            .features
            .iter()
            .zip(&self.loss)
            .map(|(f, l)| (dot(w, f) - mu * l).max(cfg.cost_floor))
            .collect();
        let lower_bound = (0..density.len())
            .filter(|&v| self.free[v])
            .map(|v| density[v])
            .fold(f64::INFINITY, f64::min);
        let (s, g) = match (self.nearest_free(&scene.start), self.nearest_free(&scene.goal)) {
            (Some(s), Some(g)) => (s, g),
            _ => return Err(AlgoError::no_path("MMP: the grid has no free node")),
        };
        let grid = &self.grid;
        let edge = |a: usize, b: usize| grid.pose(a).planar_distance(&grid.pose(b)) * density[b];
        let (nodes, _) = astar(grid, s, g, |v| self.free[v], edge, lower_bound.max(0.0))?
            .ok_or_else(|| AlgoError::no_path("MMP: A* found no path from the start to the goal on the grid"))?;
        let mut features = [0.0; K];
        for w2 in nodes.windows(2) {
            let len = grid.pose(w2[0]).planar_distance(&grid.pose(w2[1]));
            for (t, v) in features.iter_mut().zip(self.features[w2[1]]) {
                *t += len * v;
            }
        }
        // The dense path: start, the grid nodes, the goal, each leg steered straight.
        let steer = cfg.steer();
        let mut corners = vec![scene.start];
        corners.extend(nodes.iter().map(|&v| grid.pose(v)));
        corners.push(scene.goal);
        let mut path = vec![scene.start];
        for c in corners.windows(2) {
            if let Some(leg) = steer.path(&c[0], &c[1]) {
                path.extend_from_slice(&leg[1..]);
            }
        }
        Ok(Planned { path, features })
    }
}
