//! Nearest and radius queries over a growing set of poses (kiddo k-d trees). A holonomic
//! robot's poses go in a 2-d tree; a unicycle's in a 4-d one over (x, y, κ cos θ, κ sin θ)
//! (see `Robot::embed`).

use super::pose::{Pose, Robot};
use crate::{AlgoError, Result};
use kiddo::{MutableKdTree, SquaredEuclidean};

enum Tree {
    Planar(MutableKdTree<f64, 2>),
    Posed(MutableKdTree<f64, 4>),
}

pub struct Neighbours {
    robot: Robot,
    tree: Tree,
    len: usize,
}

impl Neighbours {
    pub fn new(robot: Robot) -> Neighbours {
        let tree = match robot {
            Robot::Holonomic => Tree::Planar(MutableKdTree::default()),
            Robot::Unicycle { .. } => Tree::Posed(MutableKdTree::default()),
        };
        Neighbours { robot, tree, len: 0 }
    }

    /// Adds a pose; its index is the number of poses added before it.
    pub fn add(&mut self, p: &Pose) -> Result<()> {
        let e = self.robot.embed(p);
        let item = u32::try_from(self.len).map_err(|_| AlgoError::too_large("more than 2^32 vertices"))?;
        let added = match &mut self.tree {
            Tree::Planar(t) => t.add(&[e[0], e[1]], item),
            Tree::Posed(t) => t.add(&e, item),
        };
        added?;
        self.len += 1;
        Ok(())
    }

    /// The index of the pose nearest to `p` (None while empty).
    pub fn nearest(&self, p: &Pose) -> Option<usize> {
        if self.len == 0 {
            return None;
        }
        let e = self.robot.embed(p);
        let item = match &self.tree {
            Tree::Planar(t) => {
                t.query(&[e[0], e[1]])
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute()
                    .item
            }
            Tree::Posed(t) => t.query(&e).nearest_one::<SquaredEuclidean<f64>>().execute().item,
        };
        Some(item as usize)
    }

    /// The indices of the poses within `radius` of `p`, in increasing index order (so that
    /// the planners' results do not depend on the tree's traversal order).
    pub fn within(&self, p: &Pose, radius: f64) -> Vec<usize> {
        let e = self.robot.embed(p);
        let r2 = radius * radius;
        let mut found: Vec<usize> = match &self.tree {
            Tree::Planar(t) => t
                .query(&[e[0], e[1]])
                .within::<SquaredEuclidean<f64>>(r2)
                .unsorted()
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect(),
            Tree::Posed(t) => t
                .query(&e)
                .within::<SquaredEuclidean<f64>>(r2)
                .unsorted()
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect(),
        };
        found.sort_unstable();
        found
    }
}
