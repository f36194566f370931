//! The obstacle map: a rectangular room with disc and box obstacles, inflated by the robot's
//! radius, or a recorded occupancy grid. The obstacle feature needs the distance to the nearest
//! obstacle at every integration step of every steered edge: for shapes (simulated scenes) that
//! is a handful of closed-form distances; for a grid it is a lookup in its distance transform,
//! computed once per scene (`occupancy`). A map without a grid runs exactly the closed forms it
//! always did.

use super::occupancy::DistanceGrid;
use super::pose::Pose;
use crate::{AlgoError, Result};
use std::sync::Arc;

/// An axis-aligned rectangle [x0, x1] × [y0, y1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }
    pub fn area(&self) -> f64 {
        self.width() * self.height()
    }
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
    /// Distance from (x, y) to the rectangle (0 inside).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        let dx = (self.x0 - x).max(0.0).max(x - self.x1);
        let dy = (self.y0 - y).max(0.0).max(y - self.y1);
        (dx * dx + dy * dy).sqrt()
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub x: f64,
    pub y: f64,
    pub r: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleMap {
    /// The room: the robot's centre must stay `clearance` inside it.
    pub bounds: Rect,
    pub discs: Vec<Disc>,
    pub boxes: Vec<Rect>,
    /// The robot's radius: a pose is free when its centre is at least this far from every
    /// obstacle and wall.
    pub clearance: f64,
    /// Occupied cells of a recorded map, as distances (shared: scenes are cloned per split).
    pub grid: Option<Arc<DistanceGrid>>,
}

impl ObstacleMap {
    pub fn new(bounds: Rect, discs: Vec<Disc>, boxes: Vec<Rect>, clearance: f64) -> Result<ObstacleMap> {
        let finite = [bounds.x0, bounds.y0, bounds.x1, bounds.y1, clearance]
            .iter()
            .all(|v| v.is_finite());
        if !finite || bounds.width() <= 2.0 * clearance || bounds.height() <= 2.0 * clearance || clearance < 0.0 {
            return Err(AlgoError::input(format!(
                "obstacle map: the room {bounds:?} must be finite and wider than twice the clearance {clearance} ≥ 0"
            )));
        }
        if discs.iter().any(|d| !(d.r > 0.0 && d.x.is_finite() && d.y.is_finite())) {
            return Err(AlgoError::input(
                "obstacle map: every disc needs a finite centre and a radius > 0",
            ));
        }
        if boxes.iter().any(|b| !(b.x1 >= b.x0 && b.y1 >= b.y0)) {
            return Err(AlgoError::input("obstacle map: every box needs x1 ≥ x0 and y1 ≥ y0"));
        }
        Ok(ObstacleMap {
            bounds,
            discs,
            boxes,
            clearance,
            grid: None,
        })
    }

    /// A recorded map: the grid's occupied cells are the obstacles, its extent the room.
    pub fn from_grid(grid: DistanceGrid, clearance: f64) -> Result<ObstacleMap> {
        let map = ObstacleMap::new(grid.extent(), Vec::new(), Vec::new(), clearance)?;
        Ok(ObstacleMap {
            grid: Some(Arc::new(grid)),
            ..map
        })
    }

    /// An empty room.
    pub fn empty(bounds: Rect) -> Result<ObstacleMap> {
        ObstacleMap::new(bounds, Vec::new(), Vec::new(), 0.0)
    }

    /// Distance from (x, y) to the nearest obstacle surface (walls excluded: they bound the
    /// room, they are not what the obstacle feature is about); 0 inside one, +∞ with none.
    pub fn obstacle_distance(&self, x: f64, y: f64) -> f64 {
        let mut nearest = match &self.grid {
            Some(g) => g.distance(x, y),
            None => f64::INFINITY,
        };
        for d in &self.discs {
            let (dx, dy) = (x - d.x, y - d.y);
            nearest = nearest.min(((dx * dx + dy * dy).sqrt() - d.r).max(0.0));
        }
        for b in &self.boxes {
            nearest = nearest.min(b.distance(x, y));
        }
        nearest
    }

    /// Whether the robot's centre may be at (x, y).
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        let c = self.clearance;
        let b = &self.bounds;
        x >= b.x0 + c && x <= b.x1 - c && y >= b.y0 + c && y <= b.y1 - c && self.obstacle_distance(x, y) > c
    }

    /// Whether every pose of a densely sampled path is free. Steered paths are sampled finer
    /// than any obstacle (see `Steer`), so checking the samples is checking the path.
    pub fn path_is_free(&self, path: &[Pose]) -> bool {
        path.iter().all(|p| self.is_free(p.x, p.y))
    }
}
