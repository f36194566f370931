//! A* on an 8-connected grid (the planner of MMP, thesis §4.5): nodes at a fixed resolution
//! over the room, edges to the 8 neighbours, costs from the caller.

use super::obstacles::Rect;
use super::pose::Pose;
use crate::{AlgoError, Result};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Grid nodes at `origin + (i, j)·resolution`, i < nx, j < ny; node index j·nx + i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub x0: f64,
    pub y0: f64,
    pub resolution: f64,
    pub nx: usize,
    pub ny: usize,
}

impl Grid {
    /// The grid covering a rectangle at a resolution.
    pub fn over(bounds: &Rect, resolution: f64) -> Result<Grid> {
        if !(resolution > 0.0 && resolution.is_finite()) {
            return Err(AlgoError::config(format!(
                "grid resolution must be > 0 (got {resolution})"
            )));
        }
        let nx = (bounds.width() / resolution).floor() as usize + 1;
        let ny = (bounds.height() / resolution).floor() as usize + 1;
        if nx.saturating_mul(ny) > 50_000_000 {
            return Err(AlgoError::too_large(format!(
                "grid of {nx}×{ny} nodes at resolution {resolution} is too large"
            )));
        }
        Ok(Grid {
            x0: bounds.x0,
            y0: bounds.y0,
            resolution,
            nx,
            ny,
        })
    }

    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    pub fn pose(&self, node: usize) -> Pose {
        let (i, j) = (node % self.nx, node / self.nx);
        Pose::new(
            self.x0 + i as f64 * self.resolution,
            self.y0 + j as f64 * self.resolution,
            0.0,
        )
    }

    /// The node nearest to (x, y), clamped to the grid.
    pub fn nearest_node(&self, x: f64, y: f64) -> usize {
        let i = ((x - self.x0) / self.resolution)
            .round()
            .clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = ((y - self.y0) / self.resolution)
            .round()
            .clamp(0.0, (self.ny - 1) as f64) as usize;
        j * self.nx + i
    }

    /// The up to 8 neighbours of a node.
    pub fn neighbours(&self, node: usize) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = ((node % self.nx) as i64, (node / self.nx) as i64);
        const STEPS: [(i64, i64); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];
        STEPS.iter().filter_map(move |&(di, dj)| {
            let (a, b) = (i + di, j + dj);
            (a >= 0 && b >= 0 && (a as usize) < self.nx && (b as usize) < self.ny)
                .then(|| b as usize * self.nx + a as usize)
        })
    }
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    node: usize,
}
impl Eq for Open {}
impl Ord for Open {
    // Min-heap on f, then on the node index so that ties break the same way every run.
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then_with(|| other.node.cmp(&self.node))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The cheapest path from `start` to `goal` over the free nodes, with its cost; None when the
/// goal cannot be reached. `edge_cost(a, b)` must be ≥ 0. The heuristic is
/// `heuristic_per_metre` × the straight-line distance to the goal: a lower bound on the cost
/// per metre keeps it admissible (and the result optimal); 0 makes this Dijkstra's algorithm.
pub fn astar(
    grid: &Grid,
    start: usize,
    goal: usize,
    free: impl Fn(usize) -> bool,
    mut edge_cost: impl FnMut(usize, usize) -> f64,
    heuristic_per_metre: f64,
) -> Result<Option<(Vec<usize>, f64)>> {
    let n = grid.len();
    if start >= n || goal >= n {
        return Err(AlgoError::input(format!(
            "A*: start {start} or goal {goal} outside the grid of {n} nodes"
        )));
    }
    if !(heuristic_per_metre >= 0.0 && heuristic_per_metre.is_finite()) {
        return Err(AlgoError::config("A*: the heuristic scale must be ≥ 0"));
    }
    if !free(start) || !free(goal) {
        return Ok(None);
    }
    let goal_pose = grid.pose(goal);
    let h = |v: usize| heuristic_per_metre * grid.pose(v).planar_distance(&goal_pose);
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    g[start] = 0.0;
    open.push(Open {
        f: h(start),
        node: start,
    });
    while let Some(Open { node, .. }) = open.pop() {
        if closed[node] {
            continue;
        }
        if node == goal {
            let mut path = vec![goal];
            while *path.last().unwrap_or(&start) != start {
                path.push(parent[*path.last().unwrap_or(&start)]);
            }
            path.reverse();
            return Ok(Some((path, g[goal])));
        }
        closed[node] = true;
        for m in grid.neighbours(node) {
            if closed[m] || !free(m) {
                continue;
            }
            let c = edge_cost(node, m);
            if c.is_nan() || c < 0.0 {
                return Err(AlgoError::input(format!(
                    "A*: edge cost {c} between nodes {node} and {m} is negative or NaN"
                )));
            }
            let cand = g[node] + c;
            if cand < g[m] {
                g[m] = cand;
                parent[m] = node;
                open.push(Open {
                    f: cand + h(m),
                    node: m,
                });
            }
        }
    }
    Ok(None)
}
