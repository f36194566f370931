//! Predicted against demonstrated values (thesis Fig 5.5): a grid of scatter panels, each with
//! the y = x diagonal a perfect predictor would lie on, as PNG or SVG.

use super::figure::{write_figure, Figure};
use super::ticks::Axis;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One panel: (demonstrated, predicted) pairs of one output of one method.
#[derive(Debug, Clone, PartialEq)]
pub struct ScatterPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub points: Vec<(f64, f64)>,
}

impl ScatterPanel {
    /// Mean squared error of the points against the diagonal (predicted − demonstrated); `None`
    /// without points.
    pub fn mse(&self) -> Option<f64> {
        let n = self.points.len();
        (n > 0).then(|| self.points.iter().map(|(x, y)| (y - x).powi(2)).sum::<f64>() / n as f64)
    }
}

/// A network trained for fewer epochs than this is a smoke test of the chain, not a result: the
/// thesis' DBSoC runs train for 25 to 60 (pipelines/dbsoc-social.toml), and their test error is
/// still falling well past 10.
pub const SMOKE_EPOCHS: usize = 10;

/// A method's label with how long its model trained, when that is known: `DBSoC, 25 epochs`, and
/// under [`SMOKE_EPOCHS`] `DBSoC, 2 epochs (smoke test)`, so that a quick run's figure is not
/// taken for the method's result.
pub fn trained_label(label: &str, epochs: Option<usize>) -> String {
    match epochs {
        None => label.to_string(),
        Some(1) => format!("{label}, 1 epoch (smoke test)"),
        Some(n) if n < SMOKE_EPOCHS => format!("{label}, {n} epochs (smoke test)"),
        Some(n) => format!("{label}, {n} epochs"),
    }
}

/// Pixels of one panel; square, so the diagonal is at 45°.
const PANEL_PX: u32 = 380;

/// The pixel size of a grid of `panels` in `cols` columns.
pub fn scatter_size(panels: usize, cols: usize) -> (u32, u32) {
    let cols = cols.max(1);
    let rows = panels.div_ceil(cols).max(1);
    (PANEL_PX * cols as u32, PANEL_PX * rows as u32)
}

/// One range for both axes (so y = x is the diagonal of the square), padded by 5 %.
fn bounds(points: &[(f64, f64)]) -> (f64, f64) {
    let (mut lo, mut hi) = points
        .iter()
        .flat_map(|&(x, y)| [x, y])
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi <= lo {
        let half = (lo.abs() * 0.1).max(0.5);
        (lo, hi) = (lo - half, hi + half);
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &ScatterPanel) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (lo, hi) = bounds(&panel.points);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(48)
        .build_cartesian_2d(lo..hi, lo..hi)
        .map_err(err)?;
    let axis = Axis::new(lo, hi, false);
    let label = |v: &f64| axis.label(*v);
    chart
        .configure_mesh()
        .x_labels(axis.labels)
        .y_labels(axis.labels)
        .x_label_formatter(&label)
        .y_label_formatter(&label)
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .draw()
        .map_err(err)?;
    // Thousands of points: small, translucent markers, so density shows as darkness.
    let color = RGBColor(31, 119, 180).mix(0.25);
    let points = panel
        .points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|&p| Circle::new(p, 1, color.filled()));
    chart.draw_series(points).map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            [(lo, lo), (hi, hi)],
            RGBColor(214, 39, 40).stroke_width(1),
        ))
        .map_err(err)?;
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[ScatterPanel],
    cols: usize,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let rows = panels.len().div_ceil(cols.max(1));
    let areas = root.split_evenly((rows.max(1), cols.max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draw `panels` row by row in a grid of `cols` columns into `path` (`.png` or `.svg`),
/// written to a temporary name and renamed.
pub fn write_scatter(path: &Path, panels: &[ScatterPanel], cols: usize) -> Result<(), String> {
    write_figure(path, &Grid { panels, cols })
}

/// Scatter panels in a grid of `cols` columns.
struct Grid<'a> {
    panels: &'a [ScatterPanel],
    cols: usize,
}

impl Figure for Grid<'_> {
    const WHAT: &'static str = "scatter plots";
    fn size(&self) -> (u32, u32) {
        scatter_size(self.panels.len(), self.cols)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_all(root, self.panels, self.cols)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Width and height from a PNG's IHDR chunk (bytes 16..24), read independently of plotters.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
        (be(&bytes[16..20]), be(&bytes[20..24]))
    }

    #[test]
    fn draws_a_grid_of_the_right_size_as_png_and_svg() {
        let dir = tempfile::tempdir().unwrap();
        let points: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64 / 1e4, (i % 97) as f64 / 97.0)).collect();
        let panel = ScatterPanel {
            title: "dbsoc · v".into(),
            x_label: "demonstrated".into(),
            y_label: "predicted".into(),
            points,
        };
        let panels = vec![panel.clone(); 6];
        write_scatter(&dir.path().join("s.png"), &panels, 2).unwrap();
        write_scatter(&dir.path().join("s.svg"), &panels[..2], 2).unwrap();
        let png = std::fs::read(dir.path().join("s.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG"));
        assert_eq!(png_size(&png), (2 * PANEL_PX, 3 * PANEL_PX));
        let svg = std::fs::read_to_string(dir.path().join("s.svg")).unwrap();
        assert!(svg.contains(&format!("width=\"{}\"", 2 * PANEL_PX)), "{}", &svg[..200]);
        assert!(svg.matches("<circle").count() >= 20_000);
        assert!(write_scatter(&dir.path().join("s.gif"), &panels, 2).is_err());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            2,
            "no temporary file left"
        );
    }

    #[test]
    fn a_few_epochs_are_called_a_smoke_test() {
        assert_eq!(trained_label("GBR", None), "GBR");
        assert_eq!(trained_label("dbsoc", Some(2)), "dbsoc, 2 epochs (smoke test)");
        assert_eq!(trained_label("dbsoc", Some(1)), "dbsoc, 1 epoch (smoke test)");
        assert_eq!(trained_label("dbsoc", Some(25)), "dbsoc, 25 epochs");
    }

    #[test]
    fn mse_is_against_the_diagonal_and_bounds_are_shared() {
        let p = ScatterPanel {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            points: vec![(0.0, 1.0), (2.0, 2.0)],
        };
        assert_eq!(p.mse(), Some(0.5));
        assert_eq!(bounds(&p.points), (-0.1, 2.1));
        assert_eq!(bounds(&[]), (-0.05, 1.05));
    }
}
