//! Motion planning over continuous configuration spaces (thesis §4.2): RRT* with straight-line
//! and POSQ steering, its sampling phase cached for reuse under changing costs (thesis Alg 2
//! and 3, the core of RLT*), and A* on an 8-connected grid (the planner of MMP).
//!
//! - [`pose`]: configurations, the holonomic and unicycle robots, the metric.
//! - [`obstacles`]: the obstacle map (room, discs, boxes, robot clearance; or a recorded grid).
//! - [`occupancy`]: an occupancy grid's exact distance transform.
//! - [`steer`], [`posq`]: steer functions and the POSQ controller.
//! - [`neighbours`]: k-d tree nearest and radius queries (kiddo).
//! - [`rrt_star`]: the sampling phase (`Grower`), the cost-dependent wiring (`Tree`), RRT*.
//! - [`astar`]: A* on a grid.

pub(crate) mod astar;
pub(crate) mod neighbours;
mod obstacles;
mod occupancy;
pub(crate) mod pose;
pub(crate) mod posq;
pub(crate) mod rrt_star;
mod steer;

#[cfg(test)]
mod tests;

pub use obstacles::{Disc, ObstacleMap, Rect};
pub use occupancy::{DistanceGrid, Unknown, OCCUPIED_AT};
pub use pose::{wrap_angle, Pose, Robot};
pub use posq::PosqParams;
pub use steer::Steer;
