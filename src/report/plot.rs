//! Figures a person would rather look at than read: panels of learning curves (mean and
//! spread over runs), as PNG (with an embedded font, so no system fonts are needed) or SVG.

use super::figure::{write_figure, Figure};
use super::ticks::{all_whole, shortest, Axis, LABELS};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// One curve: a method's mean over runs at each x, with a band from `lo` to `hi`.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub label: String,
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl Curve {
    /// Mean ± one standard deviation of the samples at each x (runs, seeds…), x ascending.
    pub fn from_samples(label: &str, samples: Vec<(f64, Vec<f64>)>) -> Curve {
        let mut c = Curve {
            label: label.to_string(),
            x: Vec::new(),
            mean: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
        };
        for (x, v) in samples.into_iter().filter(|(_, v)| !v.is_empty()) {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|y| (y - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            c.x.push(x);
            c.mean.push(m);
            c.lo.push(m - sd);
            c.hi.push(m + sd);
        }
        c
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub curves: Vec<Curve>,
    /// Draw x on a log scale (data-size studies).
    pub log_x: bool,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

static FONT: Once = Once::new();

pub(crate) fn register_font() {
    FONT.call_once(|| {
        // The one font the bitmap backend draws with; registering can only fail on a bad
        // font file, and this one is compiled in.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let xs = panel.curves.iter().flat_map(|c| c.x.iter().copied());
    let ys = panel
        .curves
        .iter()
        .flat_map(|c| c.lo.iter().chain(&c.hi).chain(&c.mean).copied());
    let finite = |it: &mut dyn Iterator<Item = f64>| {
        it.filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let (mut x0, mut x1) = finite(&mut xs.into_iter());
    let (mut y0, mut y1) = finite(&mut ys.into_iter());
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        // One x value: centre it.
        let half = (x0.abs() * 0.1).max(0.5);
        (x0, x1) = (x0 - half, x1 + half);
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Bands, mean lines and the legend of a panel's curves on a built chart (linear x labelled as
/// `x_axis` says, or log x), its y labelled as `y_axis` says.
fn draw_curves<'a, DB: DrawingBackend + 'a, X: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, plotters::coord::types::RangedCoordf64>>,
    panel: &Panel,
    x_axis: Option<Axis>,
    y_axis: Axis,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let x_label = |v: &f64| x_axis.map_or_else(|| shortest(*v), |a| a.label(*v));
    let y_label = |v: &f64| y_axis.label(*v);
    chart
        .configure_mesh()
        .x_labels(x_axis.map_or(LABELS, |a| a.labels))
        .y_labels(y_axis.labels)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .draw()
        .map_err(err)?;
    for (i, c) in panel.curves.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let upper = c.x.iter().zip(&c.hi).map(|(&x, &y)| (x, y));
        let lower = c.x.iter().zip(&c.lo).rev().map(|(&x, &y)| (x, y));
        let band: Vec<(f64, f64)> = upper.chain(lower).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, color.mix(0.15))))
            .map_err(err)?;
        let line = c.x.iter().copied().zip(c.mean.iter().copied());
        chart
            .draw_series(LineSeries::new(line, color.stroke_width(2)))
            .map_err(err)?
            .label(c.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        // Sparse curves (a few sizes, a log axis) get markers, so a lone point still shows.
        if panel.log_x || c.x.len() <= 12 {
            let points =
                c.x.iter()
                    .zip(&c.mean)
                    .map(|(&x, &y)| Circle::new((x, y), 3, color.filled()));
            chart.draw_series(points).map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let ((x0, x1), (y0, y1)) = bounds(panel);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(56);
    let y_axis = Axis::new(y0, y1, false);
    if panel.log_x {
        let mut chart = builder
            .build_cartesian_2d((x0.max(1e-9)..x1).log_scale(), y0..y1)
            .map_err(err)?;
        draw_curves(&mut chart, panel, None, y_axis)
    } else {
        // Iterations, epochs, sizes: whole numbers on the axis, not 2.5 iterations.
        let whole = all_whole(panel.curves.iter().flat_map(|c| c.x.iter().copied()));
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
        draw_curves(&mut chart, panel, Some(Axis::new(x0, x1, whole)), y_axis)
    }
}

fn draw_all<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel], cols: usize) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let rows = panels.len().div_ceil(cols.max(1));
    let areas = root.split_evenly((rows.max(1), cols.max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draw `panels` in a grid of `cols` columns into `path` (`.png` or `.svg`), written to a
/// temporary name and renamed.
pub fn write_panels(path: &Path, panels: &[Panel], cols: usize) -> Result<(), String> {
    write_figure(path, &Grid { panels, cols })
}

/// Panels in a grid of `cols` columns.
struct Grid<'a> {
    panels: &'a [Panel],
    cols: usize,
}

impl Figure for Grid<'_> {
    const WHAT: &'static str = "plots";
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(self.cols.max(1)).max(1);
        (460 * self.cols.max(1) as u32, 340 * rows as u32)
    }
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_all(root, self.panels, self.cols)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The numbers written on an SVG figure's axes.
    fn axis_labels(svg: &str) -> Vec<String> {
        svg.split("</text>")
            .filter_map(|t| t.rsplit('>').next())
            .map(str::trim)
            .filter(|t| t.parse::<f64>().is_ok())
            .map(String::from)
            .collect()
    }

    #[test]
    fn iterations_are_labelled_as_whole_numbers_and_no_zero_has_a_sign() {
        let dir = tempfile::tempdir().unwrap();
        // 60 iterations; values around zero, so the padded y axis starts just below it.
        let samples = (0..=60)
            .map(|i| (i as f64, vec![(i as f64 / 60.0) * 10.0, (i as f64 / 60.0) * 10.0 + 0.1]))
            .collect();
        let panel = Panel {
            title: "V_D,test".into(),
            x_label: "iteration".into(),
            y_label: "value".into(),
            curves: vec![Curve::from_samples("irl", samples)],
            log_x: false,
        };
        let p = dir.path().join("f.svg");
        write_panels(&p, &[panel], 1).unwrap();
        let labels = axis_labels(&std::fs::read_to_string(&p).unwrap());
        for l in ["0", "10", "20", "60", "2", "8"] {
            assert!(labels.iter().any(|x| x == l), "no `{l}` in {labels:?}");
        }
        assert!(
            labels.iter().all(|l| !l.contains('.') && !l.starts_with("-0")),
            "{labels:?}"
        );
    }

    #[test]
    fn writes_png_and_svg_panels() {
        let dir = tempfile::tempdir().unwrap();
        let x: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let samples = x.iter().map(|&v| (v, vec![v * 2.0, v * 2.0 + 1.0])).collect();
        let c = Curve::from_samples("irl", samples);
        assert_eq!(c.mean[3], 6.5);
        assert_eq!((c.lo[3], c.hi[3]), (6.0, 7.0));
        let panel = Panel {
            title: "V_D,test".into(),
            x_label: "iteration".into(),
            y_label: "value".into(),
            curves: vec![c],
            log_x: false,
        };
        let log = Panel {
            log_x: true,
            ..panel.clone()
        };
        for name in ["f.png", "f.svg"] {
            let p = dir.path().join(name);
            write_panels(&p, &[panel.clone(), log.clone()], 2).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.len() > 1000, "{name}");
        }
        assert!(std::fs::read(dir.path().join("f.png")).unwrap().starts_with(b"\x89PNG"));
        assert!(write_panels(&dir.path().join("f.gif"), &[panel], 1).is_err());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            2,
            "no temporary file left"
        );
    }
}
