//! `kind = "plot"`: learning curves (or any x/y series) from metrics tables (several deps are
//! stacked: same columns), as PNG or SVG:
//! one panel per (y column × value of the `panel` column), one curve per value of `group`,
//! mean ± one standard deviation over runs. With `by` (a numeric column, e.g. a planning
//! budget), the rows with the same `by` value make one point — x and y both averaged over
//! them — and the points of a curve are joined in x order: cost against time over budgets,
//! a Pareto plot.

use super::params::Params;
use crate::report::plot::{write_panels, Curve, Panel};
use lfdpipe_pipeline::Located;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::MetricsTable;
use std::collections::BTreeMap;

pub struct Plot;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("x", T::Text, D::Value("\"iteration\""), "the numeric column on the x axis"),
    ParamDecl::new("y", T::Texts, D::Required, "the numeric column(s) to plot, e.g. [\"v_d_test\"]: a panel each"),
    ParamDecl::new("panel", T::Text, D::Unset, "a text column: one panel per value (per y)"),
    ParamDecl::new("group", T::Text, D::Value("\"method\""), "a text column: one curve per value"),
    ParamDecl::new("by", T::Text, D::Unset, "a numeric column: rows with the same value make one point, x and y averaged (e.g. a budget)"),
    ParamDecl::new("last", T::Text, D::Unset, "a numeric column: keep only the rows where it is at its maximum (e.g. the last iteration)"),
    ParamDecl::new("log_x", T::Bool, D::Value("false"), "a logarithmic x axis"),
    ParamDecl::new("exclude", T::Texts, D::Value("[]"), "`group` values to leave out"),
    ParamDecl::new("title", T::Text, D::Value("\"\""), "the figure's title, in front of each panel's"),
    ParamDecl::new("labels", T::Table, D::Value("{}"), "axis titles by column name, e.g. { v_d_test = \"V_D,test\" }"),
];

#[derive(Debug)]
pub(super) struct PlotConfig {
    x: String,
    y: Vec<String>,
    panel: Option<String>,
    group: String,
    by: Option<String>,
    last: Option<String>,
    log_x: bool,
    exclude: Vec<String>,
    title: String,
    labels: BTreeMap<String, String>,
}

impl PlotConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "plot", PARAMS)?;
        let labels = match p.raw("labels") {
            None => BTreeMap::new(),
            Some(toml::Value::Table(t)) => t
                .iter()
                .map(|(k, v)| v.as_str().map(|s| (k.clone(), s.to_string())))
                .collect::<Option<_>>()
                .ok_or("param `labels` maps column names to axis titles: { v_d_test = \"V_D,test\" }")?,
            Some(_) => {
                return Err("param `labels` maps column names to axis titles: { v_d_test = \"V_D,test\" }".into())
            }
        };
        let y = p.strings("y", &[])?;
        if y.is_empty() {
            return Err("param `y` is missing: the numeric column(s) to plot, e.g. y = [\"v_d_test\"]".into());
        }
        Ok(PlotConfig {
            x: p.string("x", Some("iteration"))?,
            y,
            panel: p.has("panel").then(|| p.string("panel", None)).transpose()?,
            group: p.string("group", Some("method"))?,
            by: p.has("by").then(|| p.string("by", None)).transpose()?,
            last: p.has("last").then(|| p.string("last", None)).transpose()?,
            log_x: p.bool("log_x", false)?,
            exclude: p.strings("exclude", &[])?,
            title: p.string("title", Some(""))?,
            labels,
        })
    }
}

/// The x and y values of the runs that make one point.
type Point = (Vec<f64>, Vec<f64>);

/// The panels of the figure, from the table.
fn panels(t: &MetricsTable, s: &PlotConfig) -> Result<Vec<Panel>, String> {
    let x = t.number(&s.x)?;
    let group = t.text(&s.group)?;
    let by = s.by.as_ref().map(|b| t.number(b)).transpose()?;
    let panel_col = s.panel.as_ref().map(|p| t.text(p)).transpose()?;
    let keep: Vec<bool> = match &s.last {
        None => vec![true; t.rows],
        Some(c) => {
            let v = t.number(c)?;
            let max = v.iter().flatten().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
            v.iter().map(|x| *x == Some(max)).collect()
        }
    };
    let mut panel_values: Vec<String> = Vec::new();
    for (i, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
        let v = panel_col.map(|c| c[i].clone()).unwrap_or_default();
        if !panel_values.contains(&v) {
            panel_values.push(v);
        }
    }
    let mut out = Vec::new();
    for y_name in &s.y {
        let y = t.number(y_name)?;
        for pv in &panel_values {
            // group → point key (x, or the `by` value) → the (x, y) of each run
            let mut series: Vec<(String, BTreeMap<i64, Point>)> = Vec::new();
            for i in 0..t.rows {
                let in_panel = panel_col.is_none_or(|c| &c[i] == pv);
                if !keep[i] || !in_panel || s.exclude.contains(&group[i]) {
                    continue;
                }
                let (Some(xv), Some(yv)) = (x[i], y[i]) else { continue };
                let key = match by {
                    Some(b) => match b[i] {
                        Some(v) => v,
                        None => continue,
                    },
                    None => xv,
                };
                let g = &group[i];
                let idx = match series.iter().position(|(n, _)| n == g) {
                    Some(k) => k,
                    None => {
                        series.push((g.clone(), BTreeMap::new()));
                        series.len() - 1
                    }
                };
                // An ordered key (exact for the integer x of iterations and sizes).
                let point = series[idx].1.entry((key * 1e6).round() as i64).or_default();
                point.0.push(xv);
                point.1.push(yv);
            }
            let curves = series
                .into_iter()
                .map(|(g, points)| {
                    let mut samples: Vec<(f64, Vec<f64>)> = points
                        .into_iter()
                        .map(|(k, (xs, ys))| match by {
                            Some(_) => (xs.iter().sum::<f64>() / xs.len() as f64, ys),
                            None => (k as f64 / 1e6, ys),
                        })
                        .collect();
                    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
                    Curve::from_samples(&g, samples)
                })
                .collect();
            let label = |c: &str| s.labels.get(c).cloned().unwrap_or_else(|| c.to_string());
            let title = [s.title.as_str(), pv.as_str(), &label(y_name)]
                .iter()
                .filter(|t| !t.is_empty())
                .cloned()
                .collect::<Vec<_>>()
                .join(" · ");
            out.push(Panel {
                title,
                x_label: label(&s.x),
                y_label: label(y_name),
                curves,
                log_x: s.log_x,
            });
        }
    }
    Ok(out)
}

impl Stage for Plot {
    fn kind(&self) -> &'static str {
        "plot"
    }
    fn version(&self) -> u32 {
        // 2: axis labels: integer steps as integers, one number of decimals per axis, no -0.
        2
    }
    fn summary(&self) -> &'static str {
        "curves from a metrics table (mean ± std over runs; one panel per y and per `panel` value, one curve per `group` value) → .png and/or .svg"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "metrics tables (.parquet with the same columns; several are stacked)",
            outs: ".png and/or .svg files: the same figure in each",
            other_params: None,
        }
    }

    fn check(&self, spec_: &StageSpec) -> Result<(), StageError> {
        PlotConfig::from_params(&spec_.params)?;
        if spec_.deps.is_empty() {
            return Err("needs deps: the metrics table(s), which are stacked (same columns)".into());
        }
        super::plot::check_figure_outs(&spec_.outs)?;
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = PlotConfig::from_params(ctx.params)?;
        let mut table = MetricsTable::default();
        for input in ctx.inputs {
            let part = MetricsTable::read(input).stage_err()?;
            table.append(part).in_file(input)?;
        }
        let panels = panels(&table, &s).in_file(&ctx.inputs[0])?;
        let cols = (panels.len() / s.y.len()).max(1);
        for out in ctx.outs {
            write_panels(out, &panels, cols)?;
        }
        Ok(())
    }
}

/// A figure stage's outs: at least one, each a .png or .svg (the same figure in each format).
pub(super) fn check_figure_outs(outs: &[Located<String>]) -> Result<(), StageError> {
    if outs.is_empty()
        || !outs
            .iter()
            .all(|o| o.value.ends_with(".png") || o.value.ends_with(".svg"))
    {
        return Err("needs outs ending in .png or .svg (the same figure in each)".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_table::Metrics;

    #[test]
    fn by_makes_a_point_per_value_with_x_and_y_averaged_in_x_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.parquet");
        let f = |v: &[f64]| v.iter().map(|x| Some(*x)).collect();
        Metrics::new()
            .text("method", vec!["rlt".into(); 4])
            .float("budget", f(&[2.0, 1.0, 2.0, 1.0]))
            .float("learn_seconds", f(&[10.0, 1.0, 20.0, 3.0]))
            .float("cost_diff", f(&[1.0, 4.0, 1.0, 2.0]))
            .write(&path, "test")
            .unwrap();
        let t = MetricsTable::read(&path).unwrap();
        let params = |extra: &str| -> toml::Table {
            toml::from_str(&format!("x = \"learn_seconds\"\ny = [\"cost_diff\"]\n{extra}")).unwrap()
        };
        let by = panels(&t, &PlotConfig::from_params(&params("by = \"budget\"")).unwrap()).unwrap();
        let c = &by[0].curves[0];
        assert_eq!((c.x.clone(), c.mean.clone()), (vec![2.0, 15.0], vec![3.0, 1.0]));
        assert_eq!((c.lo[0], c.hi[0]), (2.0, 4.0));
        let plain = panels(&t, &PlotConfig::from_params(&params("")).unwrap()).unwrap();
        assert_eq!(plain[0].curves[0].x, vec![1.0, 3.0, 10.0, 20.0]);
    }
}
