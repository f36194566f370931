//! `kind = "taco-claims"`: whether the thesis' Nav-World claims (Table 6.2, Fig 6.4) hold on
//! `taco-eval` metrics tables (the deps; seed means per method, size and split) → claims.json.

use super::params::Params;
use crate::experiments::taco::{claims, EvalRow};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::MetricsTable;

pub struct TacoClaims;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("close", T::Number, D::Value("0.1"), "how close TACO's zero-shot task accuracy must come to GT-BC's at the largest size"),
];

#[derive(Debug)]
pub(super) struct TacoClaimsConfig {
    close: f64,
}

impl TacoClaimsConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "taco-claims", PARAMS)?;
        Ok(TacoClaimsConfig {
            close: p.f64("close", 0.1)?,
        })
    }
}

impl Stage for TacoClaims {
    fn kind(&self) -> &'static str {
        "taco-claims"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "the thesis' TACO claims checked on taco-eval metrics → claims.json"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "taco-eval metrics tables (with held-out alignment accuracy)",
            outs: "one file: claims.json",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        TacoClaimsConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 || spec.deps.is_empty() {
            return Err("needs deps (taco-eval metrics tables) and one out (claims.json)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let close = TacoClaimsConfig::from_params(ctx.params)?.close;
        let mut rows: Vec<EvalRow> = Vec::new();
        for input in ctx.inputs {
            let t = MetricsTable::read(input).stage_err()?;
            let named = |e: String| format!("{}: {e}", input.display());
            let (method, split) = (t.text("method").map_err(named)?, t.text("split").map_err(named)?);
            let n = t.number("n_demos").map_err(named)?;
            let align = t.number("alignment_acc").map_err(named)?;
            let task = t.number("task_acc").map_err(named)?;
            for i in 0..t.rows {
                let (Some(n), Some(a), Some(k)) = (n[i], align[i], task[i]) else {
                    return Err(named(
                        "rows without n_demos, alignment_acc or task_acc (give taco-eval a held-out dataset)".into(),
                    )
                    .into());
                };
                rows.push((method[i].clone(), n as i64, split[i].clone(), a, k));
            }
        }
        let text = serde_json::to_string_pretty(&claims(&rows, close)).stage_err()?;
        lfdpipe_fsx::write_atomic(&ctx.outs[0], text.as_bytes()).in_file(&ctx.outs[0])?;
        Ok(())
    }
}
