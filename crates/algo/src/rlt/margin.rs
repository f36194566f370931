//! The margin L_i of loss-augmented planning (eqs 4.8, 4.12): it lowers the cost of paths that
//! stray from demonstration i, so the learner must beat the demonstration by a margin. The
//! thesis' example (−1 per demonstrated configuration not visited) is for grids; in continuous
//! space we integrate a loss density ℓ(s) = min(dist(s, ρ_i)/r, 1) along the path: 0 on the
//! demonstration, 1 per metre of path farther than r from it. The augmented edge cost is
//! wᵀF − μ·L (floored, see `augmented_cost`).
//!
//! The distance to the demonstration is read from a grid precomputed once per demonstration
//! (every cached edge of RLT* samples it dozens of times), at a resolution fine enough that
//! the read-off error (≤ half a cell diagonal) is small against r.

use crate::plan::{Pose, Rect};
use crate::{AlgoError, Result};

#[derive(Debug, Clone, PartialEq)]
pub struct Margin {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// ℓ at each cell centre.
    loss: Vec<f64>,
}

fn segment_distance(px: f64, py: f64, a: &Pose, b: &Pose) -> f64 {
    let (vx, vy) = (b.x - a.x, b.y - a.y);
    let len2 = vx * vx + vy * vy;
    let t = if len2 > 0.0 {
        (((px - a.x) * vx + (py - a.y) * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (px - a.x - t * vx).hypot(py - a.y - t * vy)
}

impl Margin {
    /// The margin of a demonstration over a room; `radius` = r, `cell` = the grid's cell size.
    pub fn new(demo: &[Pose], room: &Rect, radius: f64, cell: f64) -> Result<Margin> {
        if demo.is_empty() || !(radius > 0.0 && cell > 0.0) {
            return Err(AlgoError::config(
                "margin: needs a non-empty demonstration, radius > 0 and cell > 0",
            ));
        }
        // Thin the demonstration to segments of ~cell: the distance to the thinned polyline
        // differs by at most the chord error, far below a cell.
        let mut nodes = vec![demo[0]];
        for p in &demo[1..] {
            if nodes.last().is_some_and(|q| q.planar_distance(p) >= cell) {
                nodes.push(*p);
            }
        }
        if let Some(last) = demo.last() {
            nodes.push(*last);
        }
        let nx = (room.width() / cell).ceil() as usize + 1;
        let ny = (room.height() / cell).ceil() as usize + 1;
        let mut loss = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (room.x0 + i as f64 * cell, room.y0 + j as f64 * cell);
                let d = nodes
                    .windows(2)
                    .map(|w| segment_distance(x, y, &w[0], &w[1]))
                    .fold((x - nodes[0].x).hypot(y - nodes[0].y), f64::min);
                loss.push((d / radius).min(1.0));
            }
        }
        Ok(Margin {
            x0: room.x0,
            y0: room.y0,
            cell,
            nx,
            ny,
            loss,
        })
    }

    /// ℓ at (x, y) (nearest grid node; outside the room, the nearest edge node).
    pub fn density(&self, x: f64, y: f64) -> f64 {
        let i = ((x - self.x0) / self.cell).round().clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = ((y - self.y0) / self.cell).round().clamp(0.0, (self.ny - 1) as f64) as usize;
        self.loss[j * self.nx + i]
    }

    /// L of a densely sampled path (right Riemann sum, like the features).
    pub fn path_loss(&self, path: &[Pose]) -> f64 {
        path.windows(2)
            .map(|w| w[0].planar_distance(&w[1]) * self.density(w[1].x, w[1].y))
            .sum()
    }
}
