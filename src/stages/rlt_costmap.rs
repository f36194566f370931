//! `kind = "rlt-costmap"`: the learned cost over one test scene as a heat map with the
//! demonstrated, learned and initial paths, the people and the obstacles (thesis Fig 4.4).
//! Deps, in order: the ingested dataset directory, the `rlt` stage's weights table and its
//! paths table. Params: `run` (the partition, default 0), `episode` (default: the first test
//! episode of that run), `cells` (heat-map cells across the room, default 120). Outs: .png
//! and/or .svg.

use super::params::Params;
use crate::data::rlt as rlt_data;
use crate::report::costmap::{write_costmap, CostMap};
use lfdpipe_algo::rlt::cost_grid;
use lfdpipe_algo::rlt::{feature_names, Social, K};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::MetricsTable;

pub struct RltCostmap;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("run", T::Int, D::Value("0"), "the rlt stage's partition (`run`) whose weights and test paths are drawn"),
    ParamDecl::new("episode", T::Int, D::Described("the run's first test episode"), "the test episode whose scene is drawn"),
    ParamDecl::new("cells", T::Int, D::Value("120"), "heat-map cells across the room, 4 to 1000"),
];

#[derive(Debug)]
pub(super) struct RltCostmapConfig {
    run: i64,
    episode: Option<i64>,
    cells: usize,
}

impl RltCostmapConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "rlt-costmap", PARAMS)?;
        let cells = p.usize("cells", 120)?;
        if !(4..=1000).contains(&cells) {
            return Err(format!("param `cells` = {cells}: from 4 to 1000 cells across the room").into());
        }
        Ok(RltCostmapConfig {
            run: p.u64("run", 0)? as i64,
            episode: p
                .has("episode")
                .then(|| p.u64("episode", 0).map(|e| e as i64))
                .transpose()?,
            cells,
        })
    }
}

fn ints(t: &MetricsTable, name: &str) -> Result<Vec<i64>, String> {
    Ok(t.number(name)?.iter().map(|v| v.unwrap_or(f64::NAN) as i64).collect())
}

impl Stage for RltCostmap {
    fn kind(&self) -> &'static str {
        "rlt-costmap"
    }
    fn version(&self) -> u32 {
        // 2: axis labels: integer steps as integers, one number of decimals per axis, no -0.
        2
    }
    fn summary(&self) -> &'static str {
        "the learned cost over a test scene with demonstrated, learned and initial paths (deps: dataset dir, rlt weights, rlt paths) → .png/.svg"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "three, in order: the ingested dataset directory, the rlt stage's weights table and its paths table",
            outs: ".png and/or .svg files: the same figure in each",
            other_params: None,
        }
    }

    fn check(&self, s: &StageSpec) -> Result<(), StageError> {
        RltCostmapConfig::from_params(&s.params)?;
        if s.deps.len() != 3 {
            return Err(
                "needs three deps: the dataset directory, the rlt weights table and the rlt paths table".into(),
            );
        }
        super::plot::check_figure_outs(&s.outs)?;
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = RltCostmapConfig::from_params(ctx.params)?;
        let data = rlt_data::load(&ctx.deps[0], &rlt_data::SceneColumns::default())?;
        let (wpath, ppath) = (&ctx.deps[1], &ctx.deps[2]);
        let named = |p: &std::path::Path, e: String| format!("{}: {e}", p.display());
        let wt = MetricsTable::read(wpath).stage_err()?;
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
        let pt = MetricsTable::read(ppath).stage_err()?;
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
