//! Rapidly Exploring Learning Trees (thesis chapter 4): learning the cost function
//! c(s_i, s_j) = wᵀf(s_i, s_j) of a planner from demonstrated paths, by approximate maximum
//! margin planning with RRT* in the inner loop, its sampling phase cached per demonstration.
//!
//! - [`features`]: the social-navigation features (S1, S2, goal distance, obstacle) over a
//!   scene given as data, and feature sums F(ρ).
//! - [`margin`]: the loss L_i of loss-augmented planning.
//! - [`planner`]: the planners per scene (cached RRT*, fresh RRT*, grid A*).
//! - [`mod@learn`]: RLT*, RLT*-NC and MMP (Alg 4, eq 4.11).
//! - [`compare`]: distances between a planned and a demonstrated path (recorded data has no
//!   ground-truth cost to score with).

pub mod compare;
pub(crate) mod features;
pub(crate) mod learn;
mod margin;
pub(crate) mod planner;

#[cfg(test)]
mod tests;

pub use features::{cost_grid, dot};
pub use features::{feature_names, path_features, Person, Scene, Social, K};
pub use learn::{learn, Config, Demo, Iteration, Learned, Method};
pub use learn::{tree_seed, Prepared};
pub use planner::plan_fresh;
pub use planner::{Cache, Planned, PlannerConfig};

/// The cost difference of eq 4.15, Q = w_gtᵀ(F_gt(ρ) − F_gt(ρ_i)): how much more the planned
/// path costs than the demonstration under the ground truth (features `gt_social`).
pub fn cost_difference(
    w_gt: &[f64; K],
    gt_social: Social,
    scene: &Scene,
    planned: &[crate::plan::Pose],
    demo: &[crate::plan::Pose],
) -> f64 {
    let (a, b) = (
        path_features(scene, gt_social, planned),
        path_features(scene, gt_social, demo),
    );
    features::dot(w_gt, &a) - features::dot(w_gt, &b)
}
