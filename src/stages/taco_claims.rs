//! `kind = "taco-claims"`: whether the thesis' Nav-World claims (Table 6.2, Fig 6.4) hold on
//! `taco-eval` metrics tables (the deps; seed means per method, size and split) → claims.json.

use super::params::Params;
use crate::experiments::taco::{claims, EvalRow};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::metrics::MetricsTable;

pub struct TacoClaims;

const KNOWN: &[&str] = &["close"];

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

    fn check(&self, spec: &StageSpec) -> Result<(), String> {
        Params::new(&spec.params, "taco-claims", KNOWN)?.f64("close", 0.1)?;
        if spec.outs.len() != 1 || spec.deps.is_empty() {
            return Err("needs deps (taco-eval metrics tables) and one out (claims.json)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let close = Params::new(ctx.params, "taco-claims", KNOWN)?.f64("close", 0.1)?;
        let mut rows: Vec<EvalRow> = Vec::new();
        for input in ctx.inputs {
            let t = MetricsTable::read(input).map_err(|e| e.to_string())?;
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
        let text = serde_json::to_string_pretty(&claims(&rows, close)).map_err(|e| e.to_string())?;
        lfdpipe_fsx::write_atomic(&ctx.outs[0], text.as_bytes())
            .map_err(|e| format!("{}: {e}", ctx.outs[0].display()))?;
        Ok(())
    }
}
