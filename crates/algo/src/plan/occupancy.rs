//! An occupancy grid (nav_msgs/OccupancyGrid's cells) as an obstacle source: the exact
//! Euclidean distance transform of its occupied cells, computed once, so that the obstacle
//! feature and the collision checks of every steered edge are a bilinear lookup rather than a
//! search over cells.
//!
//! The distance transform is Felzenszwalb and Huttenlocher's (2012, "Distance Transforms of
//! Sampled Functions"): the squared distance is separable, so a 1-D lower envelope of parabolas
//! along every row and then along every column gives it exactly in O(cells).

use super::obstacles::Rect;
use crate::{AlgoError, Result};

/// How cells of unknown occupancy (−1 in an OccupancyGrid) count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unknown {
    /// Never plan through what was not seen (the safe choice, and the default of the stage).
    Occupied,
    Free,
}

/// Cells at or above this occupancy (of 0–100) are obstacles: map_server's convention of
/// "more likely occupied than not".
pub const OCCUPIED_AT: i64 = 50;

/// Distances to the nearest occupied cell over a grid of square cells.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceGrid {
    /// The outer corner of cell (0, 0) (an OccupancyGrid's origin, unrotated).
    pub x0: f64,
    pub y0: f64,
    /// Cell side (m).
    pub resolution: f64,
    pub width: usize,
    pub height: usize,
    /// Per cell, row-major from row 0 (lowest y): the distance (m) from its centre to the
    /// nearest occupied cell's centre; 0 on an occupied cell, +∞ when no cell is occupied.
    centre_distance: Vec<f64>,
}

impl DistanceGrid {
    /// From OccupancyGrid cells (row-major from the origin; −1 unknown, 0–100 occupancy).
    pub fn from_occupancy(
        x0: f64,
        y0: f64,
        resolution: f64,
        width: usize,
        height: usize,
        cells: &[i64],
        unknown: Unknown,
    ) -> Result<DistanceGrid> {
        if !(resolution > 0.0 && resolution.is_finite() && x0.is_finite() && y0.is_finite()) {
            return Err(AlgoError::input(format!(
                "occupancy grid: needs a finite origin and a resolution > 0 (got origin ({x0}, {y0}), resolution {resolution})"
            )));
        }
        if width < 2 || height < 2 || cells.len() != width * height {
            return Err(AlgoError::input(format!(
                "occupancy grid: {} cells for {width} × {height} (needs width × height cells, at least 2 × 2)",
                cells.len()
            )));
        }
        let occupied: Vec<bool> = cells
            .iter()
            .map(|&c| {
                if c < 0 {
                    unknown == Unknown::Occupied
                } else {
                    c >= OCCUPIED_AT
                }
            })
            .collect();
        let centre_distance = squared_distance_transform(&occupied, width, height)
            .into_iter()
            .map(|d2| d2.sqrt() * resolution)
            .collect();
        Ok(DistanceGrid {
            x0,
            y0,
            resolution,
            width,
            height,
            centre_distance,
        })
    }

    /// The area the grid covers.
    pub fn extent(&self) -> Rect {
        Rect {
            x0: self.x0,
            y0: self.y0,
            x1: self.x0 + self.width as f64 * self.resolution,
            y1: self.y0 + self.height as f64 * self.resolution,
        }
    }

    /// The distance (m) from (x, y) to the nearest occupied cell: the centre distances
    /// interpolated bilinearly between the four nearest cell centres (clamped at the grid's
    /// edge), less half a cell, so that it is 0 on an occupied cell's boundary and inside it.
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        // Continuous cell coordinates with cell centres at whole numbers.
        let u = ((x - self.x0) / self.resolution - 0.5).clamp(0.0, (self.width - 1) as f64);
        let v = ((y - self.y0) / self.resolution - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (i, j) = ((u as usize).min(self.width - 2), (v as usize).min(self.height - 2));
        let (fu, fv) = (u - i as f64, v - j as f64);
        let at = |i: usize, j: usize| self.centre_distance[j * self.width + i];
        let (d00, d10, d01, d11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        if !(d00.is_finite() && d10.is_finite() && d01.is_finite() && d11.is_finite()) {
            return f64::INFINITY;
        }
        let d = (d00 * (1.0 - fu) + d10 * fu) * (1.0 - fv) + (d01 * (1.0 - fu) + d11 * fu) * fv;
        (d - 0.5 * self.resolution).max(0.0)
    }
}

/// Per cell of a `width × height` row-major grid, the squared Euclidean distance in cells from
/// its centre to the nearest `occupied` cell's centre (+∞ when none is occupied).
pub fn squared_distance_transform(occupied: &[bool], width: usize, height: usize) -> Vec<f64> {
    assert_eq!(occupied.len(), width * height, "a value per cell");
    let mut d: Vec<f64> = occupied.iter().map(|&o| if o { 0.0 } else { f64::INFINITY }).collect();
    let mut envelope = Envelope::default();
    let mut line = Vec::new();
    let mut out = Vec::new();
    // Along each row, then along each column of the row results.
    for j in 0..height {
        line.clear();
        line.extend_from_slice(&d[j * width..(j + 1) * width]);
        envelope.transform(&line, &mut out);
        d[j * width..(j + 1) * width].copy_from_slice(&out);
    }
    for i in 0..width {
        line.clear();
        line.extend((0..height).map(|j| d[j * width + i]));
        envelope.transform(&line, &mut out);
        for (j, v) in out.iter().enumerate() {
            d[j * width + i] = *v;
        }
    }
    d
}

/// The 1-D transform min_p (q − p)² + f(p): the lower envelope of the parabolas rooted at the
/// sites with a finite f (buffers kept between lines).
#[derive(Default)]
struct Envelope {
    /// Sites of the parabolas on the envelope, left to right.
    sites: Vec<usize>,
    /// Where each one's stretch of the envelope begins.
    starts: Vec<f64>,
}

impl Envelope {
    fn transform(&mut self, f: &[f64], out: &mut Vec<f64>) {
        self.sites.clear();
        self.starts.clear();
        for (q, &fq) in f.iter().enumerate().filter(|(_, v)| v.is_finite()) {
            let qf = q as f64;
            loop {
                let Some(&p) = self.sites.last() else {
                    self.sites.push(q);
                    self.starts.push(f64::NEG_INFINITY);
                    break;
                };
                let pf = p as f64;
                // Where the parabolas of p and q cross.
                let s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
                if s <= *self.starts.last().expect("one start per site") {
                    self.sites.pop();
                    self.starts.pop();
                    continue;
                }
                self.sites.push(q);
                self.starts.push(s);
                break;
            }
        }
        out.clear();
        if self.sites.is_empty() {
            out.resize(f.len(), f64::INFINITY);
            return;
        }
        let mut k = 0;
        for q in 0..f.len() {
            let qf = q as f64;
            while k + 1 < self.sites.len() && self.starts[k + 1] < qf {
                k += 1;
            }
            let p = self.sites[k];
            let dq = qf - p as f64;
            out.push(dq * dq + f[p]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(occupied: &[bool], width: usize, height: usize) -> Vec<f64> {
        (0..width * height)
            .map(|c| {
                let (i, j) = ((c % width) as f64, (c / width) as f64);
                (0..width * height)
                    .filter(|&o| occupied[o])
                    .map(|o| {
                        let (a, b) = ((o % width) as f64 - i, (o / width) as f64 - j);
                        a * a + b * b
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn the_distance_transform_is_brute_force_exact_on_random_grids() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..300 {
            let (w, h) = (1 + (next() % 13) as usize, 1 + (next() % 11) as usize);
            // From empty to nearly full, so the envelope sees every shape.
            let density = next() % 100;
            let occupied: Vec<bool> = (0..w * h).map(|_| next() % 100 < density).collect();
            let got = squared_distance_transform(&occupied, w, h);
            let want = brute(&occupied, w, h);
            assert_eq!(got, want, "case {case}: {w} × {h}, {occupied:?}");
        }
    }

    #[test]
    fn lookups_are_zero_on_obstacles_and_grow_away_from_them() {
        // 10 × 6 cells of 0.5 m from (−1, −2), one occupied cell at (4, 2), unknown at (9, 5).
        let (w, h) = (10, 6);
        let mut cells = vec![0i64; w * h];
        cells[2 * w + 4] = 100;
        cells[5 * w + 9] = -1;
        let g = DistanceGrid::from_occupancy(-1.0, -2.0, 0.5, w, h, &cells, Unknown::Free).unwrap();
        assert_eq!(
            g.extent(),
            Rect {
                x0: -1.0,
                y0: -2.0,
                x1: 4.0,
                y1: 1.0
            }
        );
        // Cell (4, 2) has its centre at (1.25, −0.75).
        assert_eq!(g.distance(1.25, -0.75), 0.0);
        assert_eq!(g.distance(1.0, -0.75), 0.0, "on its boundary");
        // Three cells to its right, on its row: 1.5 m between centres, 1.25 m from its edge.
        assert!((g.distance(2.75, -0.75) - 1.25).abs() < 1e-12);
        // Farther is farther, and unknown-as-free leaves the corner far.
        assert!(g.distance(3.75, 0.75) > g.distance(2.75, -0.75));
        let occupied = DistanceGrid::from_occupancy(-1.0, -2.0, 0.5, w, h, &cells, Unknown::Occupied).unwrap();
        assert_eq!(occupied.distance(3.75, 0.75), 0.0, "unknown as occupied");
        // No obstacle at all: nothing is near.
        let empty = DistanceGrid::from_occupancy(0.0, 0.0, 1.0, 3, 3, &[0; 9], Unknown::Occupied).unwrap();
        assert_eq!(empty.distance(1.5, 1.5), f64::INFINITY);
        assert!(DistanceGrid::from_occupancy(0.0, 0.0, 1.0, 3, 3, &[0; 8], Unknown::Free).is_err());
        assert!(DistanceGrid::from_occupancy(0.0, 0.0, 0.0, 3, 3, &[0; 9], Unknown::Free).is_err());
    }
}
