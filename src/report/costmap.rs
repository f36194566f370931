//! A learned cost over a scene as a heat map, with the scene (round obstacles, people and
//! where they face, the goal) and paths drawn on it (thesis Fig 4.4), as PNG or SVG.

use super::figure::{write_figure, Figure};
use super::ticks::Axis;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// What to draw. `cost` is row-major over an `nx × ny` grid of cells covering `bounds`
/// (row 0 at y0).
#[derive(Debug, Clone, PartialEq)]
pub struct CostMap {
    pub title: String,
    /// x0, y0, x1, y1 (m).
    pub bounds: [f64; 4],
    pub nx: usize,
    pub ny: usize,
    pub cost: Vec<f64>,
    /// (x, y, radius).
    pub discs: Vec<[f64; 3]>,
    /// (x, y, heading).
    pub people: Vec<[f64; 3]>,
    pub goal: [f64; 2],
    /// (label, points); drawn in order, in [`PATH_COLORS`].
    pub paths: Vec<(String, Vec<(f64, f64)>)>,
}

/// Demonstrated, learned, initial.
pub const PATH_COLORS: [RGBColor; 3] = [RGBColor(0, 0, 0), RGBColor(31, 119, 180), RGBColor(214, 39, 40)];

/// White (cheapest) through yellow to dark red (dearest), for t in [0, 1].
pub(super) fn heat(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64, u: f64| (a + (b - a) * u).round() as u8;
    if t < 0.5 {
        let u = t * 2.0;
        RGBColor(255, 255, lerp(255.0, 60.0, u))
    } else {
        let u = (t - 0.5) * 2.0;
        RGBColor(lerp(255.0, 150.0, u), lerp(255.0, 20.0, u), lerp(60.0, 20.0, u))
    }
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, m: &CostMap) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let [x0, y0, x1, y1] = m.bounds;
    let mut chart = ChartBuilder::on(&root)
        .caption(&m.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(34)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let (x_axis, y_axis) = (Axis::new(x0, x1, false), Axis::new(y0, y1, false));
    let (x_label, y_label) = (|v: &f64| x_axis.label(*v), |v: &f64| y_axis.label(*v));
    chart
        .configure_mesh()
        .x_labels(x_axis.labels)
        .y_labels(y_axis.labels)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(err)?;
    let finite = m.cost.iter().copied().filter(|c| c.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c), b.max(c)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (dx, dy) = ((x1 - x0) / m.nx.max(1) as f64, (y1 - y0) / m.ny.max(1) as f64);
    let cells = (0..m.ny).flat_map(|j| (0..m.nx).map(move |i| (i, j))).map(|(i, j)| {
        let c = m.cost.get(j * m.nx + i).copied().unwrap_or(f64::NAN);
        // A square root spreads the cheap end, where the paths run.
        let t = if c.is_finite() { ((c - lo) / span).sqrt() } else { 1.0 };
        let (cx, cy) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
        Rectangle::new([(cx, cy), (cx + dx, cy + dy)], heat(t).filled())
    });
    chart.draw_series(cells).map_err(err)?;
    for d in &m.discs {
        // A polygon, not a pixel-radius circle: the disc keeps its size in metres.
        let ring: Vec<(f64, f64)> = (0..48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                (d[0] + d[2] * a.cos(), d[1] + d[2] * a.sin())
            })
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(ring, RGBColor(80, 80, 80).filled())))
            .map_err(err)?;
    }
    for p in &m.people {
        let head = (p[0] + 0.4 * p[2].cos(), p[1] + 0.4 * p[2].sin());
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(p[0], p[1]), head],
                RGBColor(120, 0, 160).stroke_width(3),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Circle::new(
                (p[0], p[1]),
                6,
                RGBColor(120, 0, 160).filled(),
            )))
            .map_err(err)?;
    }
    chart
        .draw_series(std::iter::once(Cross::new(
            (m.goal[0], m.goal[1]),
            8,
            BLACK.stroke_width(3),
        )))
        .map_err(err)?;
    for (k, (label, points)) in m.paths.iter().enumerate() {
        let color = PATH_COLORS[k % PATH_COLORS.len()];
        chart
            .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(3)))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

impl Figure for CostMap {
    const WHAT: &'static str = "cost maps";
    fn size(&self) -> (u32, u32) {
        (640, 600)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self)
    }
}

/// Draws `m` into `path` (`.png` or `.svg`), written to a temporary name and renamed.
pub fn write_costmap(path: &Path, m: &CostMap) -> Result<(), String> {
    write_figure(path, m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let m = CostMap {
            title: "cost".into(),
            bounds: [0.0, 0.0, 4.0, 3.0],
            nx: 4,
            ny: 3,
            cost: (0..12).map(f64::from).collect(),
            discs: vec![[2.0, 1.5, 0.4]],
            people: vec![[1.0, 1.0, 0.5]],
            goal: [3.5, 1.5],
            paths: vec![("demonstrated".into(), vec![(0.5, 0.5), (3.5, 1.5)])],
        };
        for name in ["m.png", "m.svg"] {
            write_costmap(&dir.path().join(name), &m).unwrap();
        }
        assert!(std::fs::read(dir.path().join("m.png")).unwrap().starts_with(b"\x89PNG"));
        assert!(write_costmap(&dir.path().join("m.gif"), &m).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
        assert_eq!(heat(0.0), RGBColor(255, 255, 255));
    }
}
