//! A value over two variables as a heat map of cells with their own edges (bins need not be
//! equally wide), with a colour bar, as PNG or SVG. The IRL stage draws its learned reward over
//! two state variables with it.

use super::costmap::heat;
use super::figure::{write_figure, Figure};
use super::ticks::Axis;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// What to draw: `values[j * nx + i]` is the cell between `x_edges[i..i + 2]` and
/// `y_edges[j..j + 2]` (nx = x_edges.len() − 1); `None` is a cell with no value, drawn grey.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub value_label: String,
    pub x_edges: Vec<f64>,
    pub y_edges: Vec<f64>,
    pub values: Vec<Option<f64>>,
}

impl HeatMap {
    fn check(&self) -> Result<(), String> {
        let increasing =
            |e: &[f64]| e.len() >= 2 && e.iter().all(|v| v.is_finite()) && e.windows(2).all(|w| w[0] < w[1]);
        if !increasing(&self.x_edges) || !increasing(&self.y_edges) {
            return Err("a heat map needs at least two finite, increasing edges per axis".into());
        }
        let cells = (self.x_edges.len() - 1) * (self.y_edges.len() - 1);
        if self.values.len() != cells {
            return Err(format!("a heat map of {cells} cells got {} values", self.values.len()));
        }
        Ok(())
    }

    /// The smallest and largest finite value (0 and 1 when there is none).
    fn range(&self) -> (f64, f64) {
        let finite = self.values.iter().flatten().copied().filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if lo > hi {
            (0.0, 1.0)
        } else if lo == hi {
            (lo - 0.5, hi + 0.5)
        } else {
            (lo, hi)
        }
    }
}

const NO_VALUE: RGBColor = RGBColor(200, 200, 200);

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, m: &HeatMap) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (w, _) = root.dim_in_pixel();
    let (main, bar) = root.split_horizontally(w.saturating_sub(110));
    let (x0, x1) = (m.x_edges[0], *m.x_edges.last().expect("checked"));
    let (y0, y1) = (m.y_edges[0], *m.y_edges.last().expect("checked"));
    let mut chart = ChartBuilder::on(&main)
        .caption(&m.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let (x_axis, y_axis) = (Axis::new(x0, x1, false), Axis::new(y0, y1, false));
    let (x_fmt, y_fmt) = (|v: &f64| x_axis.label(*v), |v: &f64| y_axis.label(*v));
    chart
        .configure_mesh()
        .x_labels(x_axis.labels)
        .y_labels(y_axis.labels)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .disable_mesh()
        .x_desc(m.x_label.as_str())
        .y_desc(m.y_label.as_str())
        .draw()
        .map_err(err)?;
    let (lo, hi) = m.range();
    let colour = |v: Option<f64>| match v {
        Some(v) if v.is_finite() => heat((v - lo) / (hi - lo)),
        _ => NO_VALUE,
    };
    let nx = m.x_edges.len() - 1;
    let cells = m.values.iter().enumerate().map(|(c, &v)| {
        let (i, j) = (c % nx, c / nx);
        Rectangle::new(
            [(m.x_edges[i], m.y_edges[j]), (m.x_edges[i + 1], m.y_edges[j + 1])],
            colour(v).filled(),
        )
    });
    chart.draw_series(cells).map_err(err)?;
    // The colour bar: the value axis with the colours beside it.
    let mut scale = ChartBuilder::on(&bar)
        .margin_top(38)
        .margin_bottom(50)
        .margin_right(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(err)?;
    let v_axis = Axis::new(lo, hi, false);
    let v_fmt = |v: &f64| v_axis.label(*v);
    scale
        .configure_mesh()
        .disable_x_axis()
        .y_labels(v_axis.labels)
        .y_label_formatter(&v_fmt)
        .y_label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .disable_mesh()
        .y_desc(m.value_label.as_str())
        .draw()
        .map_err(err)?;
    let steps = 100;
    let strip = (0..steps).map(|k| {
        let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
        let (va, vb) = (lo + a * (hi - lo), lo + b * (hi - lo));
        Rectangle::new([(0.0, va), (1.0, vb)], heat(0.5 * (a + b)).filled())
    });
    scale.draw_series(strip).map_err(err)?;
    root.present().map_err(err)
}

impl Figure for HeatMap {
    const WHAT: &'static str = "heat maps";
    fn size(&self) -> (u32, u32) {
        (720, 600)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw(root, self)
    }
}

/// Draws `m` into `path` (`.png` or `.svg`), written to a temporary name and renamed.
pub fn write_heatmap(path: &Path, m: &HeatMap) -> Result<(), String> {
    m.check().map_err(|e| format!("{}: {e}", path.display()))?;
    write_figure(path, m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> HeatMap {
        HeatMap {
            title: "reward".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            value_label: "r".into(),
            x_edges: vec![-1.0, 0.0, 2.0, 5.0],
            y_edges: vec![0.0, 1.0, 3.0],
            values: vec![Some(0.0), Some(1.0), None, Some(-2.0), Some(3.0), Some(0.5)],
        }
    }

    #[test]
    fn writes_png_and_svg_with_uneven_cells_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["h.png", "h.svg"] {
            write_heatmap(&dir.path().join(name), &map()).unwrap();
        }
        assert!(std::fs::read(dir.path().join("h.png")).unwrap().starts_with(b"\x89PNG"));
        let svg = std::fs::read_to_string(dir.path().join("h.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.contains("reward"));
        assert!(write_heatmap(&dir.path().join("h.gif"), &map()).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_map_whose_values_do_not_fill_its_cells_is_refused() {
        let mut m = map();
        m.values.pop();
        assert!(write_heatmap(Path::new("never.png"), &m)
            .unwrap_err()
            .contains("6 cells got 5"));
        m = map();
        m.x_edges = vec![0.0, 0.0, 1.0, 2.0];
        assert!(m.check().is_err());
        assert_eq!(map().range(), (-2.0, 3.0));
    }
}
