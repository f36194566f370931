//! `kind = "rlt-costmap"`: the learned cost over one test scene as a heat map with the
//! demonstrated, learned and initial paths, the people and the obstacles (thesis Fig 4.4).
//! Deps, in order: the ingested dataset directory, the `rlt` stage's weights table and its
//! paths table. Params: `run` (the partition, default 0), `episode` (default: the first test
//! episode of that run), `cells` (heat-map cells across the room, default 120). Outs: .png
//! and/or .svg.

use super::params::Params;
use super::rlt_data;
use crate::report::costmap::{write_costmap, CostMap};
use lfdpipe_algo::rlt::features::cost_grid;
use lfdpipe_algo::rlt::{feature_names, Social, K};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::metrics::MetricsTable;

pub struct RltCostmap;

const KNOWN: &[&str] = &["run", "episode", "cells"];

struct Spec {
    run: i64,
    episode: Option<i64>,
    cells: usize,
}

fn spec(params: &toml::Table) -> Result<Spec, String> {
    let p = Params::new(params, "rlt-costmap", KNOWN)?;
    let cells = p.usize("cells", 120)?;
    if !(4..=1000).contains(&cells) {
        return Err(format!("param `cells` = {cells}: from 4 to 1000 cells across the room"));
    }
    Ok(Spec {
        run: p.u64("run", 0)? as i64,
        episode: p
            .has("episode")
            .then(|| p.u64("episode", 0).map(|e| e as i64))
            .transpose()?,
        cells,
    })
}

fn ints(t: &MetricsTable, name: &str) -> Result<Vec<i64>, String> {
    Ok(t.number(name)?.iter().map(|v| v.unwrap_or(f64::NAN) as i64).collect())
}

impl Stage for RltCostmap {
    fn kind(&self) -> &'static str {
        "rlt-costmap"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "the learned cost over a test scene with demonstrated, learned and initial paths (deps: dataset dir, rlt weights, rlt paths) → .png/.svg"
    }

    fn check(&self, s: &StageSpec) -> Result<(), String> {
        spec(&s.params)?;
        if s.deps.len() != 3 {
            return Err(
                "needs three deps: the dataset directory, the rlt weights table and the rlt paths table".into(),
            );
        }
        super::plot::check_figure_outs(&s.outs)?;
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = spec(ctx.params)?;
        let data = rlt_data::load(&ctx.deps[0])?;
        let (wpath, ppath) = (&ctx.deps[1], &ctx.deps[2]);
        let named = |p: &std::path::Path, e: String| format!("{}: {e}", p.display());
        let wt = MetricsTable::read(wpath).map_err(|e| e.to_string())?;
        let names = feature_names(Social::S1);
        let mut w = [f64::NAN; K];
        let (runs, features, weights) = (
            ints(&wt, "run").map_err(|e| named(wpath, e))?,
            wt.text("feature").map_err(|e| named(wpath, e))?,
            wt.number("weight").map_err(|e| named(wpath, e))?,
        );
        for i in (0..wt.rows).filter(|&i| runs[i] == s.run) {
            if let (Some(k), Some(v)) = (names.iter().position(|n| *n == features[i]), weights[i]) {
                w[k] = v;
            }
        }
        if w.iter().any(|v| !v.is_finite()) {
            return Err(named(wpath, format!("no full weight vector for run {} (param `run`)", s.run)).into());
        }
        let pt = MetricsTable::read(ppath).map_err(|e| e.to_string())?;
        let (prun, pep, kind, xs, ys) = (
            ints(&pt, "run").map_err(|e| named(ppath, e))?,
            ints(&pt, "episode_index").map_err(|e| named(ppath, e))?,
            pt.text("path").map_err(|e| named(ppath, e))?,
            pt.number("x").map_err(|e| named(ppath, e))?,
            pt.number("y").map_err(|e| named(ppath, e))?,
        );
        let episode = match s.episode {
            Some(e) => e,
            None => (0..pt.rows)
                .find(|&i| prun[i] == s.run)
                .map(|i| pep[i])
                .ok_or_else(|| named(ppath, format!("no test paths for run {} (param `run`)", s.run)))?,
        };
        let demo = data.episode_index.iter().position(|&e| e == episode).ok_or_else(|| {
            named(
                &ctx.deps[0],
                format!("no successful episode {episode} (param `episode`)"),
            )
        })?;
        let scene = &data.demos[demo].scene;
        let mut paths = Vec::new();
        for which in ["demonstrated", "learned", "initial"] {
            let points: Vec<(f64, f64)> = (0..pt.rows)
                .filter(|&i| prun[i] == s.run && pep[i] == episode && kind[i] == which)
                .filter_map(|i| Some((xs[i]?, ys[i]?)))
                .collect();
            if points.is_empty() {
                return Err(named(
                    ppath,
                    format!(
                        "no {which} path of episode {episode} in run {}: is it a test episode of that run?",
                        s.run
                    ),
                )
                .into());
            }
            paths.push((which.to_string(), points));
        }
        let b = scene.map.bounds;
        let nx = s.cells;
        let ny = ((nx as f64 * b.height() / b.width()).round() as usize).max(1);
        let map = CostMap {
            title: format!("learned cost, episode {episode} (run {})", s.run),
            bounds: [b.x0, b.y0, b.x1, b.y1],
            nx,
            ny,
            cost: cost_grid(scene, Social::S1, &w, nx, ny),
            discs: scene.map.discs.iter().map(|d| [d.x, d.y, d.r]).collect(),
            people: scene.people.iter().map(|p| [p.x, p.y, p.theta]).collect(),
            goal: [scene.goal.x, scene.goal.y],
            paths,
        };
        for out in ctx.outs {
            write_costmap(out, &map)?;
        }
        Ok(())
    }
}
