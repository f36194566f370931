//! DBSoC's ternary image (thesis §5.3.1, Fig 5.3): the tracked people painted onto a grid
//! around the robot — 0 empty, 1 a person, 2 the primary interaction target — each person's
//! velocity a line from the person, as long as the speed, with the person's value.
//!
//! # Geometry and the exact rules
//!
//! The grid covers x (forward) in (x_min, x_max] and y (left) in (−y_max, y_max] in the robot
//! frame, in square cells of side `cell`: `rows = (x_max − x_min)/cell`, `cols = 2 y_max/cell`
//! (both must be whole numbers). It is seen from above with the robot's heading up: row 0 is the
//! farthest forward, column 0 the farthest left. Output: a flat `Vec<f32>` of `rows × cols`,
//! row-major (index `row · cols + col`), i.e. shape `[rows, cols]`.
//!
//! - **A point** (x, y) falls in row `floor((x_max − x)/cell)` and column `floor((y_max −
//!   y)/cell)` (computed in f64), when both are within the grid: cell (r, k) holds x in
//!   (x_max − (r+1)·cell, x_max − r·cell] and y in (y_max − (k+1)·cell, y_max − k·cell]. A point
//!   on the line between two rows belongs to the row with the smaller x; between two columns, to
//!   the column with the smaller y (the right one).
//! - **A person** at (ρ, φ) is at x = ρ cos φ, y = ρ sin φ. People whose point is outside the
//!   grid, or with a non-finite field, are not drawn at all (neither body nor velocity line).
//! - **Body**: the person's own cell, and every cell whose centre is within `person_radius` of
//!   the person's point.
//! - **Velocity**: the relative velocity in the robot frame is ρ̇ along the bearing and ρ·φ̇
//!   across it: v = ρ̇ (cos φ, sin φ) + ρ φ̇ (−sin φ, cos φ). The line runs from the person's
//!   point p to p + `velocity_scale`·v (1 s of motion by default, so its length in m is the
//!   speed in m/s). It is sampled at N + 1 evenly spaced points p + (k/N)·scale·v, k = 0…N,
//!   N = ceil(4 · length / cell) (consecutive samples at most a quarter cell apart, so the line
//!   is 8-connected); each sample paints the cell it falls in by the point rule; samples outside
//!   the grid paint nothing. A line longer than twice the grid's diagonal is first cut to that
//!   length (the rest lies outside the grid).
//! - **Values**: a person paints 1, a primary 2; where marks overlap the larger value stays.

use super::Person;
use crate::{AlgoError, Result};

/// Where and how finely the image is drawn (m, m/s·s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageSpec {
    /// Near edge of the grid (negative: behind the robot), m.
    pub x_min: f32,
    /// Far edge, m.
    pub x_max: f32,
    /// Half width, m.
    pub y_max: f32,
    /// Cell side, m.
    pub cell: f32,
    /// Cells whose centre is this close to a person belong to the body, m.
    pub person_radius: f32,
    /// Seconds of motion a velocity line shows (its length = speed × this).
    pub velocity_scale: f32,
}

impl Default for ImageSpec {
    /// 1 m behind to 5 m ahead, 3 m to each side, 10 cm cells: 60 × 60.
    fn default() -> Self {
        ImageSpec {
            x_min: -1.0,
            x_max: 5.0,
            y_max: 3.0,
            cell: 0.1,
            person_radius: 0.15,
            velocity_scale: 1.0,
        }
    }
}

/// At most this many cells (a 2000 × 2000 image).
pub const MAX_CELLS: usize = 4_000_000;

/// A validated [`ImageSpec`], ready to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Renderer {
    spec: ImageSpec,
    rows: usize,
    cols: usize,
}

/// `span / cell` as a whole number, or an error naming the params.
fn whole(span: f32, cell: f32, what: &str) -> Result<usize> {
    let n = span as f64 / cell as f64;
    let r = n.round();
    if r < 1.0 || (n - r).abs() > 1e-3 {
        return Err(AlgoError::config(format!(
            "image: {what} / cell = {n} must be a whole number ≥ 1 (choose `cell` to divide the range)"
        )));
    }
    Ok(r as usize)
}

impl Renderer {
    /// Checks the spec; errors name the param.
    pub fn new(spec: ImageSpec) -> Result<Renderer> {
        for (name, x) in [
            ("x_min", spec.x_min),
            ("x_max", spec.x_max),
            ("y_max", spec.y_max),
            ("cell", spec.cell),
            ("person_radius", spec.person_radius),
            ("velocity_scale", spec.velocity_scale),
        ] {
            if !x.is_finite() {
                return Err(AlgoError::config(format!(
                    "image: `{name}` must be a finite number, got {x}"
                )));
            }
        }
        if spec.cell <= 0.0 {
            return Err(AlgoError::config(format!(
                "image: `cell` must be positive, got {}",
                spec.cell
            )));
        }
        if spec.x_max <= spec.x_min {
            return Err(AlgoError::config(format!(
                "image: `x_max` ({}) must be greater than `x_min` ({})",
                spec.x_max, spec.x_min
            )));
        }
        if spec.y_max <= 0.0 {
            return Err(AlgoError::config(format!(
                "image: `y_max` must be positive, got {}",
                spec.y_max
            )));
        }
        if spec.person_radius < 0.0 || spec.velocity_scale < 0.0 {
            return Err(AlgoError::config(
                "image: `person_radius` and `velocity_scale` must be ≥ 0",
            ));
        }
        let rows = whole(spec.x_max - spec.x_min, spec.cell, "(x_max − x_min)")?;
        let cols = whole(2.0 * spec.y_max, spec.cell, "2·y_max")?;
        if rows.saturating_mul(cols) > MAX_CELLS {
            return Err(AlgoError::too_large(format!(
                "image: {rows} × {cols} cells is more than {MAX_CELLS}; use a larger `cell` or a smaller range"
            )));
        }
        Ok(Renderer { spec, rows, cols })
    }

    pub fn spec(&self) -> &ImageSpec {
        &self.spec
    }

    /// (rows, cols) of the image.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// rows × cols.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The (row, col) a robot-frame point falls in, if inside the grid (the point rule).
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = self.spec.cell as f64;
        let r = ((self.spec.x_max as f64 - x) / c).floor();
        let k = ((self.spec.y_max as f64 - y) / c).floor();
        if r >= 0.0 && k >= 0.0 && r < self.rows as f64 && k < self.cols as f64 {
            Some((r as usize, k as usize))
        } else {
            None
        }
    }

    /// The centre of cell (row, col) in the robot frame.
    pub fn centre_of(&self, row: usize, col: usize) -> (f64, f64) {
        let c = self.spec.cell as f64;
        (
            self.spec.x_max as f64 - (row as f64 + 0.5) * c,
            self.spec.y_max as f64 - (col as f64 + 0.5) * c,
        )
    }

    /// The image of one perception step, as a new vector.
    pub fn render(&self, people: &[Person]) -> Vec<f32> {
        let mut out = vec![0.0; self.len()];
        self.render_into(people, &mut out);
        out
    }

    /// Draws into `out` (cleared first). `out` must be [`Renderer::len`] long; a shorter or
    /// longer slice is an error of the caller's and is filled only where it fits.
    pub fn render_into(&self, people: &[Person], out: &mut [f32]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for p in people {
            let fields = [p.rho, p.phi, p.rho_dot, p.phi_dot];
            if fields.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let (rho, phi) = (p.rho as f64, p.phi as f64);
            let (c, s) = (phi.cos(), phi.sin());
            let (x, y) = (rho * c, rho * s);
            if self.cell_of(x, y).is_none() {
                continue;
            }
            let value = if p.primary { 2.0 } else { 1.0 };
            self.body(x, y, value, out);
            let (vr, vt) = (p.rho_dot as f64, rho * p.phi_dot as f64);
            let scale = self.spec.velocity_scale as f64;
            let (dx, dy) = (scale * (vr * c - vt * s), scale * (vr * s + vt * c));
            self.line(x, y, dx, dy, value, out);
        }
    }

    fn paint(&self, cell: Option<(usize, usize)>, value: f32, out: &mut [f32]) {
        if let Some((r, k)) = cell {
            if let Some(v) = out.get_mut(r * self.cols + k) {
                if *v < value {
                    *v = value;
                }
            }
        }
    }

    fn body(&self, x: f64, y: f64, value: f32, out: &mut [f32]) {
        self.paint(self.cell_of(x, y), value, out);
        let radius = self.spec.person_radius as f64;
        if radius <= 0.0 {
            return;
        }
        let c = self.spec.cell as f64;
        // Rows and columns whose centres can be within the radius.
        let span = |centre_index: f64| {
            let lo = ((centre_index - radius / c) - 0.5).floor().max(0.0) as usize;
            let hi = ((centre_index + radius / c) - 0.5).ceil().max(0.0) as usize;
            (lo, hi)
        };
        let (r0, r1) = span((self.spec.x_max as f64 - x) / c);
        let (k0, k1) = span((self.spec.y_max as f64 - y) / c);
        for r in r0..=r1.min(self.rows.saturating_sub(1)) {
            for k in k0..=k1.min(self.cols.saturating_sub(1)) {
                let (cx, cy) = self.centre_of(r, k);
                if (cx - x) * (cx - x) + (cy - y) * (cy - y) <= radius * radius {
                    out[r * self.cols + k] = out[r * self.cols + k].max(value);
                }
            }
        }
    }

    fn line(&self, x: f64, y: f64, dx: f64, dy: f64, value: f32, out: &mut [f32]) {
        let mut length = (dx * dx + dy * dy).sqrt();
        let (mut dx, mut dy) = (dx, dy);
        // Lines far longer than the grid add nothing but samples outside it.
        let diagonal = ((self.rows * self.rows + self.cols * self.cols) as f64).sqrt() * self.spec.cell as f64;
        if length > 2.0 * diagonal {
            let cut = 2.0 * diagonal / length;
            (dx, dy, length) = (dx * cut, dy * cut, 2.0 * diagonal);
        }
        let n = (4.0 * length / self.spec.cell as f64).ceil() as usize;
        if n == 0 {
            return;
        }
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.paint(self.cell_of(x + t * dx, y + t * dy), value, out);
        }
    }
}

#[cfg(test)]
mod tests;
