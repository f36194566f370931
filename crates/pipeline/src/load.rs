//! Reading a pipeline for a command: the file, its `--set` overrides and its DAG, with every
//! error found reported at once, as a compiler does.

use super::dag::{stage_errors, Dag};
use super::spec::{read_pipeline_file, PipelineSpec};
use super::{PipelineError, Registry};
use std::path::Path;

/// Read `file`, apply the `--set` overrides `sets` and build the DAG. Every error is reported:
/// the bad overrides first, then the file's errors by line (a cycle last). A syntax error stops
/// the reading there (with every syntax error); a stage whose fields do not parse is checked no
/// further, and then the graph (deps, cycles) is not checked either, since that stage's outs
/// are unknown.
pub fn load(file: &Path, sets: &[String], registry: &Registry) -> Result<(PipelineSpec, Dag), PipelineError> {
    let text = read_pipeline_file(file)?;
    let partial = PipelineSpec::parse_partial(file, &text)?;
    let mut spec = partial.spec;
    let mut errors = spec.apply_overrides_except(sets, &partial.dropped);
    let mut file_errors = partial.errors;
    let mut dag = None;
    if partial.dropped.is_empty() {
        match Dag::build(&spec, registry) {
            Ok(d) => dag = Some(d),
            Err(e) => file_errors.extend(e.into_errors()),
        }
    } else {
        file_errors.extend(stage_errors(&spec, registry));
    }
    file_errors.sort_by_key(|e| (e.line().is_none(), e.line()));
    errors.extend(file_errors);
    PipelineError::collect(errors)?;
    let dag = dag.ok_or_else(|| PipelineError::Invalid(format!("{}: the pipeline has errors", file.display())))?;
    Ok((spec, dag))
}
