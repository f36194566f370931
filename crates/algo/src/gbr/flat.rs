//! forust's trees laid out for prediction. forust walks its own nodes (88 bytes each, with the
//! training statistics) one tree at a time over every row, through a parallel iterator per tree:
//! on 95,000 rows × 2 outputs × 200 trees, predicting took longer than fitting. Here a node is
//! 40 bytes, a block of rows goes through one tree at a time while it is in cache, eight rows
//! side by side, without branches. The result is forust's bit
//! for bit: the same comparisons, and each row's sum in tree order from the base score.

use forust_ml::tree::Tree;
use rayon::prelude::*;

#[derive(Debug, Clone, Copy)]
struct FlatNode {
    /// Rows with `x[feature] < split` go left (forust's rule).
    split: f64,
    /// The leaf's weight (forust's f32, widened as forust widens it); unused for a split.
    value: f64,
    feature: u32,
    left: u32,
    right: u32,
    missing: u32,
}

#[derive(Debug, Clone)]
pub(super) struct FlatTrees {
    base_score: f64,
    /// NaN: a NaN value is missing (forust's default); otherwise values equal to it are.
    missing: f64,
    /// Every tree's nodes, one after the other. A leaf points to itself on every side (and
    /// reads feature 0), so a walk can take as many steps as the tree is deep, with no test
    /// for having arrived.
    nodes: Vec<FlatNode>,
    /// Per tree: its root, and the steps from the root to its deepest leaf.
    roots: Vec<(u32, u32)>,
}

/// Rows walked side by side: their walks are independent, so the loads of one hide the
/// latency of another's.
const LANES: usize = 8;

/// Rows per block of parallel work.
const BLOCK: usize = 4096;

/// Deeper than any tree grown here (depth is a param of at most a few tens); a malformed tree
/// with a cycle stops the depth walk here instead of looping.
const MAX_DEPTH: u32 = 1024;

impl FlatTrees {
    pub(super) fn new(trees: &[Tree], base_score: f64, missing: f64) -> FlatTrees {
        let mut nodes = Vec::new();
        let mut roots = Vec::with_capacity(trees.len());
        for tree in trees {
            let at = nodes.len() as u32;
            // The deepest leaf, by a walk from the root (no assumption on the numbering).
            let mut deepest = 0u32;
            let mut stack = vec![(0usize, 0u32)];
            while let Some((i, d)) = stack.pop() {
                match tree.nodes.get(i) {
                    Some(n) if !n.is_leaf && d < MAX_DEPTH => {
                        stack.extend([n.left_child, n.right_child, n.missing_node].map(|c| (c, d + 1)));
                    }
                    _ => deepest = deepest.max(d),
                }
            }
            roots.push((at, deepest));
            nodes.extend(tree.nodes.iter().enumerate().map(|(i, n)| {
                let me = at + i as u32;
                if n.is_leaf {
                    FlatNode {
                        split: 0.0,
                        value: f64::from(n.weight_value),
                        feature: 0,
                        left: me,
                        right: me,
                        missing: me,
                    }
                } else {
                    FlatNode {
                        split: n.split_value,
                        value: 0.0,
                        feature: n.split_feature as u32,
                        left: at + n.left_child as u32,
                        right: at + n.right_child as u32,
                        missing: at + n.missing_node as u32,
                    }
                }
            }));
        }
        FlatTrees {
            base_score,
            missing,
            nodes,
            roots,
        }
    }

    pub(super) fn truncate(&mut self, trees: usize) {
        if let Some(&(end, _)) = self.roots.get(trees) {
            self.nodes.truncate(end as usize);
        }
        self.roots.truncate(trees);
    }

    /// One step from node `i` for the value `v`: forust's rule (missing, then `v < split`).
    #[inline(always)]
    fn step(&self, i: usize, v: f64) -> usize {
        let n = &self.nodes[i];
        let missing = if self.missing.is_nan() {
            v.is_nan()
        } else {
            v == self.missing
        };
        let next = if v < n.split { n.left } else { n.right };
        (if missing { n.missing } else { next }) as usize
    }

    /// Adds trees `trees`, in order, to `acc` (rows `from..from + acc.len()` of the
    /// column-major `x`), a tree at a time over the block so that its nodes stay in cache.
    fn add_trees(&self, trees: std::ops::Range<usize>, x: &[f64], rows: usize, from: usize, acc: &mut [f64]) {
        let value = |i: usize, r: usize| x[self.nodes[i].feature as usize * rows + r];
        for &(root, depth) in &self.roots[trees] {
            let root = root as usize;
            let mut lanes = acc.chunks_exact_mut(LANES);
            let mut r0 = from;
            for lane in lanes.by_ref() {
                let mut at = [root; LANES];
                for _ in 0..depth {
                    for (k, i) in at.iter_mut().enumerate() {
                        *i = self.step(*i, value(*i, r0 + k));
                    }
                }
                for (a, i) in lane.iter_mut().zip(at) {
                    *a += self.nodes[i].value;
                }
                r0 += LANES;
            }
            for (k, a) in lanes.into_remainder().iter_mut().enumerate() {
                let mut i = root;
                for _ in 0..depth {
                    i = self.step(i, value(i, r0 + k));
                }
                *a += self.nodes[i].value;
            }
        }
    }

    /// One prediction per row of the column-major `x` (`rows` rows).
    pub(super) fn predict(&self, x: &[f64], rows: usize) -> Vec<f64> {
        let mut out = vec![self.base_score; rows];
        out.par_chunks_mut(BLOCK).enumerate().for_each(|(c, block)| {
            self.add_trees(0..self.roots.len(), x, rows, c * BLOCK, block);
        });
        out
    }

    /// Calls `f(t, predictions)` after adding tree t, for every t in order.
    pub(super) fn for_each_stage(&self, x: &[f64], rows: usize, mut f: impl FnMut(usize, &[f64])) {
        let mut p = vec![self.base_score; rows];
        for t in 0..self.roots.len() {
            p.par_chunks_mut(BLOCK).enumerate().for_each(|(c, block)| {
                self.add_trees(t..t + 1, x, rows, c * BLOCK, block);
            });
            f(t, &p);
        }
    }
}
