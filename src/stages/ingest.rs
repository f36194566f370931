//! `kind = "ingest"`: recordings (the deps) → per-topic Parquet tables and an inventory in the
//! one out directory, as `lfdpipe ingest`.

use crate::ingest::export::IngestOptions;
use crate::ingest::run::{expand_inputs, ingest_all};
use crate::pipeline::{Stage, StageContext, StageError, StageSpec};

pub struct Ingest;

fn options(params: &toml::Table) -> Result<IngestOptions, String> {
    let mut opts = IngestOptions::default();
    for (k, v) in params {
        match (k.as_str(), v) {
            ("topics", toml::Value::Array(a)) => {
                opts.topics = a
                    .iter()
                    .map(|t| {
                        t.as_str()
                            .map(str::to_string)
                            .ok_or("param `topics` must be a list of topic names")
                    })
                    .collect::<Result<_, _>>()?;
            }
            ("recover", toml::Value::Boolean(b)) => opts.recover = *b,
            ("topics", _) => return Err("param `topics` must be a list of topic names, e.g. [\"/odom\"]".into()),
            ("recover", _) => return Err("param `recover` must be true or false".into()),
            (other, _) => {
                return Err(format!(
                    "unknown param `{other}`; the ingest stage takes `topics` and `recover`"
                ))
            }
        }
    }
    Ok(opts)
}

impl Stage for Ingest {
    fn kind(&self) -> &'static str {
        "ingest"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "recordings in deps (MCAP, ROS 1 bags, ROS 2 bag folders) → one Parquet table per topic + inventory.parquet in the out directory"
    }

    fn check(&self, spec: &StageSpec) -> Result<(), String> {
        options(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory the tables are written to".into());
        }
        if spec.deps.is_empty() {
            return Err("needs deps: the recordings to ingest (files, bag folders, directories or globs)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let opts = options(ctx.params)?;
        let given: Vec<String> = ctx.deps.iter().map(|d| d.display().to_string()).collect();
        let inputs = expand_inputs(&given).map_err(|e| e.to_string())?;
        // Recordings are named in the inventory relative to the pipeline, so the table is the
        // same wherever the workspace lives.
        let inputs: Vec<_> = inputs
            .into_iter()
            .map(|mut i| {
                if let Ok(rel) = i.path.strip_prefix(ctx.dir) {
                    i.display = rel.display().to_string();
                }
                i
            })
            .collect();
        let total: u64 = inputs.iter().map(|i| crate::ingest::recording::size_of(&i.path)).sum();
        ctx.progress.set_total(total);
        let out = &ctx.outs[0];
        let jobs = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        ingest_all(&inputs, out, &opts, jobs, &|bytes, msgs| {
            ctx.progress
                .message(&format!("{:.1} MB, {msgs} messages", bytes as f64 / 1e6));
        })
        .map_err(|e| e.to_string())?;
        Ok(())
    }
}
