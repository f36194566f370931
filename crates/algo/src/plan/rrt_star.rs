//! RRT* (Karaman & Frazzoli 2011; thesis §4.2), split into its two phases so that RLT* can
//! cache the first (thesis §4.4.2):
//!
//! - the **sampling phase** (`Grower`, Alg 2 lines 4–20): sample a free configuration, find
//!   the nearest vertex, steer towards the sample (at most η), find the near vertices within
//!   min(γ(log|V|/|V|)^(1/d), η), steer from each near vertex to the new one and back, keep
//!   the collision-free paths. None of this depends on the cost function; every steered path
//!   is reduced to a caller-chosen summary `E` (its length, or its feature sums);
//! - the **wiring phase** (`Tree::wire`, Alg 3 lines 7–23): pick the cheapest parent among
//!   the nearest and forward neighbours, then rewire the backward neighbours through the new
//!   vertex when that lowers their cost. Only this phase sees the cost function.
//!
//! RRT* interleaves the two (`rrt_star`); the cached planner runs the sampling phase once
//! (`sample_extensions`) and only the wiring under each new cost (`plan_cached`). Given the
//! same seed, both build the same tree under the same costs.
//!
//! A rewired vertex passes its change of cost on to its whole subtree (the thesis' Alg 3 does
//! not say so; without it the stored costs of descendants go stale and the minimum-cost path
//! is taken on wrong numbers). Edge costs must be positive: with positive costs a vertex can
//! never be rewired through one of its descendants, so rewiring cannot make a cycle.

use super::neighbours::Neighbours;
use super::obstacles::ObstacleMap;
use super::pose::{Pose, Robot};
use super::steer::Steer;
use crate::{AlgoError, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// A planning query.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    pub robot: Robot,
    pub map: &'a ObstacleMap,
    pub steer: Steer,
    pub start: Pose,
    pub goal: Pose,
    /// The goal region: poses within this planar distance of the goal (heading free).
    pub goal_radius: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// The tree grows to this many vertices besides the start (the cache size of RLT*).
    pub vertices: usize,
    /// The steer step size η: new vertices are at most η from their nearest vertex, and the
    /// near radius never exceeds η.
    pub eta: f64,
    /// γ_RRT* of the near radius (`default_gamma` gives Karaman & Frazzoli's bound).
    pub gamma: f64,
    /// Probability of sampling the goal itself, so that the tree reaches the goal region.
    pub goal_bias: f64,
    pub seed: u64,
}

impl Params {
    fn validate(&self) -> Result<()> {
        if self.vertices == 0 || !(self.eta > 0.0 && self.gamma > 0.0) || !(0.0..1.0).contains(&self.goal_bias) {
            return Err(AlgoError::config(format!(
                "RRT* needs vertices ≥ 1, η > 0, γ > 0 and a goal bias in [0, 1) (got {self:?})"
            )));
        }
        Ok(())
    }
}

/// γ_RRT* = 2(1 + 1/d)^(1/d)·(μ(X)/ζ_d)^(1/d) with μ(X) the measure of the configuration
/// space (the room's area, times the heading circle's 2πκ for a unicycle, obstacles not
/// subtracted: a slight over-estimate keeps the bound valid) and ζ_d the unit ball's volume.
pub fn default_gamma(robot: Robot, map: &ObstacleMap) -> f64 {
    let area = map.bounds.area();
    let (measure, zeta) = match robot {
        Robot::Holonomic => (area, PI),
        Robot::Unicycle { heading_scale } => (area * 2.0 * PI * heading_scale, 4.0 / 3.0 * PI),
    };
    let d = robot.dimension() as f64;
    2.0 * (1.0 + 1.0 / d).powf(1.0 / d) * (measure / zeta).powf(1.0 / d)
}

/// A steered, collision-free path between a new vertex and another vertex, reduced to its
/// summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge<E> {
    /// The other end: the parent candidate of a forward edge, the rewiring candidate of a
    /// backward one.
    pub vertex: usize,
    pub summary: E,
}

/// What the sampling phase found for one new vertex (one entry of the thesis' cache P).
#[derive(Debug, Clone, PartialEq)]
pub struct Extension<E> {
    pub pose: Pose,
    /// nearest → new.
    pub nearest: Edge<E>,
    /// near → new, for the near vertices other than the nearest one.
    pub forward: Vec<Edge<E>>,
    /// new → near, for the near vertices whose forward path is free too.
    pub backward: Vec<Edge<E>>,
}

/// The sampling phase of RRT*, one new vertex per call.
pub struct Grower<'a, S> {
    problem: &'a Problem<'a>,
    params: Params,
    summarise: S,
    rng: ChaCha8Rng,
    index: Neighbours,
    poses: Vec<Pose>,
    attempts_left: usize,
}

impl<'a, E, S: FnMut(&[Pose]) -> E> Grower<'a, S> {
    pub fn new(problem: &'a Problem<'a>, params: Params, summarise: S) -> Result<Grower<'a, S>> {
        params.validate()?;
        problem.steer.validate()?;
        if !problem.map.is_free(problem.start.x, problem.start.y) {
            return Err(AlgoError::input(format!("the start {:?} is not free", problem.start)));
        }
        if !(problem.goal_radius > 0.0 && problem.goal_radius.is_finite()) {
            return Err(AlgoError::config("the goal radius must be > 0"));
        }
        let mut index = Neighbours::new(problem.robot);
        index.add(&problem.start)?;
        Ok(Grower {
            problem,
            params,
            summarise,
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            index,
            poses: vec![problem.start],
            // Rejected samples (in collision, unreachable) are retried, but not forever: a
            // start boxed in by obstacles must end the run, not hang it.
            attempts_left: params.vertices.saturating_mul(50),
        })
    }

    fn sample_free(&mut self) -> Option<Pose> {
        let p = self.problem;
        if self.rng.random::<f64>() < self.params.goal_bias {
            return Some(p.goal);
        }
        let b = &p.map.bounds;
        for _ in 0..1000 {
            let x = self.rng.random_range(b.x0..=b.x1);
            let y = self.rng.random_range(b.y0..=b.y1);
            let theta = match p.robot {
                Robot::Holonomic => 0.0,
                Robot::Unicycle { .. } => self.rng.random_range(-PI..PI),
            };
            if p.map.is_free(x, y) {
                return Some(Pose::new(x, y, theta));
            }
        }
        None
    }

    /// The sample moved to within η of the nearest vertex (the thesis' `Get`).
    fn towards(&self, from: &Pose, to: &Pose) -> Pose {
        let d = self.problem.robot.distance(from, to);
        if d <= self.params.eta {
            return *to;
        }
        let t = self.params.eta / d;
        Pose::new(from.x + t * (to.x - from.x), from.y + t * (to.y - from.y), to.theta)
    }

    fn safe_path(&self, from: &Pose, to: &Pose) -> Option<Vec<Pose>> {
        self.problem
            .steer
            .path(from, to)
            .filter(|path| self.problem.map.path_is_free(path))
    }

    /// The next new vertex, or None once the tree has its vertices (or ran out of attempts).
    pub fn next_extension(&mut self) -> Result<Option<Extension<E>>> {
        while self.poses.len() <= self.params.vertices && self.attempts_left > 0 {
            self.attempts_left -= 1;
            let Some(rand) = self.sample_free() else { continue };
            let nearest = self
                .index
                .nearest(&rand)
                .ok_or_else(|| AlgoError::internal("empty tree"))?;
            let new = self.towards(&self.poses[nearest], &rand);
            // A sample on top of a vertex (the goal, sampled again) would add a zero-length
            // edge; it adds nothing to the tree either.
            if self.problem.robot.distance(&self.poses[nearest], &new) < 1e-9 {
                continue;
            }
            let Some(path) = self.safe_path(&self.poses[nearest], &new) else {
                continue;
            };
            let nearest_edge = Edge {
                vertex: nearest,
                summary: (self.summarise)(&path),
            };
            let n = self.poses.len() as f64;
            let d = self.problem.robot.dimension() as f64;
            let radius = (self.params.gamma * (n.ln() / n).powf(1.0 / d)).min(self.params.eta);
            let (mut forward, mut backward) = (Vec::new(), Vec::new());
            for j in self.index.within(&new, radius) {
                let near = self.poses[j];
                if j != nearest {
                    let Some(path) = self.safe_path(&near, &new) else {
                        continue;
                    };
                    forward.push(Edge {
                        vertex: j,
                        summary: (self.summarise)(&path),
                    });
                }
                if let Some(path) = self.safe_path(&new, &near) {
                    backward.push(Edge {
                        vertex: j,
                        summary: (self.summarise)(&path),
                    });
                }
            }
            self.index.add(&new)?;
            self.poses.push(new);
            return Ok(Some(Extension {
                pose: new,
                nearest: nearest_edge,
                forward,
                backward,
            }));
        }
        Ok(None)
    }
}

/// Which cached edge joins a vertex to its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeRef {
    /// `extensions[ext].nearest`.
    Nearest { ext: usize },
    /// `extensions[ext].forward[k]`.
    Forward { ext: usize, k: usize },
    /// `extensions[ext].backward[k]`.
    Backward { ext: usize, k: usize },
}

/// The summary of a cached edge.
pub fn edge_summary<E>(extensions: &[Extension<E>], r: EdgeRef) -> &E {
    match r {
        EdgeRef::Nearest { ext } => &extensions[ext].nearest.summary,
        EdgeRef::Forward { ext, k } => &extensions[ext].forward[k].summary,
        EdgeRef::Backward { ext, k } => &extensions[ext].backward[k].summary,
    }
}

/// The tree under one cost function. Vertex 0 is the start; vertex v ≥ 1 is the pose of
/// extension v − 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub poses: Vec<Pose>,
    /// Parent vertex and the edge from it (None for the start).
    pub parent: Vec<Option<(usize, EdgeRef)>>,
    /// Cost-to-come.
    pub cost: Vec<f64>,
    children: Vec<Vec<usize>>,
}

impl Tree {
    pub fn new(start: Pose) -> Tree {
        Tree {
            poses: vec![start],
            parent: vec![None],
            cost: vec![0.0],
            children: vec![Vec::new()],
        }
    }

    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Adds extension number `ext` (it must be the next one) and rewires around it.
    pub fn wire<E>(&mut self, ext: usize, e: &Extension<E>, cost: &impl Fn(&E) -> f64) -> Result<()> {
        let v = self.len();
        if ext + 1 != v {
            return Err(AlgoError::input(format!(
                "extension {ext} wired out of order (tree has {v} vertices)"
            )));
        }
        let edge_cost = |summary: &E| -> Result<f64> {
            let c = cost(summary);
            if c > 0.0 && c.is_finite() {
                Ok(c)
            } else {
                Err(AlgoError::input(format!("edge cost {c} is not positive and finite")))
            }
        };
        let mut best = (e.nearest.vertex, EdgeRef::Nearest { ext });
        let mut best_cost = self.cost[e.nearest.vertex] + edge_cost(&e.nearest.summary)?;
        for (k, f) in e.forward.iter().enumerate() {
            let c = self.cost[f.vertex] + edge_cost(&f.summary)?;
            if c < best_cost {
                best = (f.vertex, EdgeRef::Forward { ext, k });
                best_cost = c;
            }
        }
        self.poses.push(e.pose);
        self.parent.push(Some(best));
        self.cost.push(best_cost);
        self.children.push(Vec::new());
        self.children[best.0].push(v);
        for (k, b) in e.backward.iter().enumerate() {
            let c = best_cost + edge_cost(&b.summary)?;
            if c < self.cost[b.vertex] {
                self.reparent(b.vertex, v, EdgeRef::Backward { ext, k }, c);
            }
        }
        Ok(())
    }

    fn reparent(&mut self, child: usize, parent: usize, edge: EdgeRef, cost: f64) {
        if let Some((old, _)) = self.parent[child] {
            self.children[old].retain(|&c| c != child);
        }
        self.parent[child] = Some((parent, edge));
        self.children[parent].push(child);
        let delta = cost - self.cost[child];
        let mut stack = vec![child];
        while let Some(u) = stack.pop() {
            self.cost[u] += delta;
            stack.extend_from_slice(&self.children[u]);
        }
    }

    /// The vertices from the start to `v`, with the edge into each (None for the start).
    pub fn path_to(&self, v: usize) -> Vec<(usize, Option<EdgeRef>)> {
        let mut out = vec![(v, self.parent[v].map(|p| p.1))];
        let mut u = v;
        while let Some((p, _)) = self.parent[u] {
            out.push((p, self.parent[p].map(|q| q.1)));
            u = p;
        }
        out.reverse();
        out
    }

    /// The cheapest vertex in the goal region (the thesis' `minCostPath`).
    pub fn best_in_goal(&self, goal: &Pose, radius: f64) -> Option<usize> {
        (0..self.len())
            .filter(|&v| self.poses[v].planar_distance(goal) <= radius)
            .min_by(|&a, &b| self.cost[a].total_cmp(&self.cost[b]))
    }

    /// The dense path from the start to `v`: each tree edge steered again (steering is
    /// deterministic, so this is the path whose summary was cached).
    pub fn dense_path(&self, steer: &Steer, v: usize) -> Result<Vec<Pose>> {
        let vertices = self.path_to(v);
        let mut out = vec![self.poses[vertices[0].0]];
        for w in vertices.windows(2) {
            let (a, b) = (self.poses[w[0].0], self.poses[w[1].0]);
            let path = steer
                .path(&a, &b)
                .ok_or_else(|| AlgoError::internal(format!("tree edge {:?} → {:?} no longer steers", a, b)))?;
            out.extend_from_slice(&path[1..]);
        }
        Ok(out)
    }
}

/// Alg 2 (cacheRRT): the sampling phase alone, every extension kept.
pub fn sample_extensions<E>(
    problem: &Problem,
    params: Params,
    summarise: impl FnMut(&[Pose]) -> E,
) -> Result<Vec<Extension<E>>> {
    let mut grower = Grower::new(problem, params, summarise)?;
    let mut out = Vec::with_capacity(params.vertices);
    while let Some(e) = grower.next_extension()? {
        out.push(e);
    }
    Ok(out)
}

/// Alg 3 (planCachedRRT*): the wiring of cached extensions under a cost function.
pub fn plan_cached<E>(start: Pose, extensions: &[Extension<E>], cost: impl Fn(&E) -> f64) -> Result<Tree> {
    let mut tree = Tree::new(start);
    for (i, e) in extensions.iter().enumerate() {
        tree.wire(i, e, &cost)?;
    }
    Ok(tree)
}

/// RRT*: sampling and wiring interleaved. Returns the tree and the extensions its edges refer
/// to.
pub fn rrt_star<E>(
    problem: &Problem,
    params: Params,
    summarise: impl FnMut(&[Pose]) -> E,
    cost: impl Fn(&E) -> f64,
) -> Result<(Tree, Vec<Extension<E>>)> {
    let mut grower = Grower::new(problem, params, summarise)?;
    let mut tree = Tree::new(problem.start);
    let mut extensions = Vec::with_capacity(params.vertices);
    while let Some(e) = grower.next_extension()? {
        tree.wire(extensions.len(), &e, &cost)?;
        extensions.push(e);
    }
    Ok((tree, extensions))
}
