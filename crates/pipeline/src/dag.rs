//! The stage graph: edges from deps to the stages whose outs they cover, checks that run
//! before anything does (unknown kinds, missing deps, clashing outs, cycles), selection, and
//! text/dot/mermaid renderings.

use super::spec::{absolute, is_glob, PipelineSpec};
use super::{PipelineError, Registry};
use std::collections::BTreeSet;

#[derive(Debug, Clone)]
pub struct Dag {
    /// For each stage (by index in the spec), the stages it depends on.
    pub upstream: Vec<BTreeSet<usize>>,
    pub downstream: Vec<BTreeSet<usize>>,
    /// A topological order; ties keep file order.
    pub order: Vec<usize>,
}

/// `a` and `b` are the same path or one lies inside the other.
pub fn overlaps(a: &str, b: &str) -> bool {
    a == b || a == "." || b == "." || b.starts_with(&format!("{a}/")) || a.starts_with(&format!("{b}/"))
}

/// Whether a dep (path or glob) reads something the out produces.
pub fn dep_covers_out(dep: &str, out: &str) -> bool {
    if is_glob(dep) {
        let Ok(p) = glob::Pattern::new(dep) else {
            return false;
        };
        // The glob matches the out itself or a directory holding it…
        let mut prefix = String::new();
        for part in out.split('/') {
            if !prefix.is_empty() {
                prefix.push('/');
            }
            prefix.push_str(part);
            if p.matches(&prefix) {
                return true;
            }
        }
        // …or its leading components match the out, so it reaches inside an out directory.
        let n = out.split('/').count();
        let parts: Vec<&str> = dep.split('/').collect();
        parts.len() > n && glob::Pattern::new(&parts[..n].join("/")).is_ok_and(|lead| lead.matches(out))
    } else {
        overlaps(dep, out)
    }
}

/// The errors of each stage's own declaration: an unknown kind, a `cmd` where none is taken
/// or missing where one is needed, a `${param}` the stage lacks, and what the kind's check
/// refuses (bad params, outs). Every stage is checked.
pub(crate) fn stage_errors(p: &PipelineSpec, registry: &Registry) -> Vec<PipelineError> {
    let err = |line: usize, stage: &str, message: String| PipelineError::Stage {
        file: p.file.clone(),
        line,
        stage: stage.to_string(),
        message,
    };
    let mut errors = Vec::new();
    for st in &p.stages {
        let Some(kind) = registry.get(&st.kind) else {
            errors.push(err(
                st.kind_line,
                &st.name,
                format!(
                    "unknown kind `{}`; known kinds: {}",
                    st.kind,
                    registry.names().join(", ")
                ),
            ));
            continue;
        };
        match (&st.cmd, kind.takes_cmd()) {
            (None, true) => errors.push(err(st.line, &st.name, format!("kind `{}` needs a `cmd`", st.kind))),
            (Some(c), false) => errors.push(err(c.line, &st.name, format!("kind `{}` takes no `cmd`", st.kind))),
            _ => {}
        }
        if let Some(c) = &st.cmd {
            if let Err(m) = super::spec::substitute(&c.value, &st.params) {
                errors.push(err(c.line, &st.name, m));
            }
        }
        if let Err(m) = kind.check(st) {
            errors.push(err(st.line, &st.name, m.to_string()));
        }
    }
    errors
}

impl Dag {
    /// The graph of a pipeline, after checking it: every error is reported (by line, a cycle
    /// last), not only the first.
    pub fn build(p: &PipelineSpec, registry: &Registry) -> Result<Dag, PipelineError> {
        let n = p.stages.len();
        let err = |line: usize, stage: &str, message: String| PipelineError::Stage {
            file: p.file.clone(),
            line,
            stage: stage.to_string(),
            message,
        };
        if n == 0 {
            return Err(PipelineError::Invalid(format!(
                "{}: the pipeline has no stages; add a [stages.NAME] table",
                p.file.display()
            )));
        }
        let mut errors = stage_errors(p, registry);
        // Outs may not clash, within a stage or across stages.
        let all_outs: Vec<(usize, &super::spec::Located<String>)> = p
            .stages
            .iter()
            .enumerate()
            .flat_map(|(i, st)| st.outs.iter().map(move |o| (i, o)))
            .collect();
        for (a, (i, oa)) in all_outs.iter().enumerate() {
            for (j, ob) in all_outs.iter().skip(a + 1) {
                if overlaps(&oa.value, &ob.value) {
                    let (si, sj) = (&p.stages[*i].name, &p.stages[*j].name);
                    errors.push(err(ob.line, sj, format!(
                        "out `{}` clashes with out `{}` of stage `{si}`: two outputs may not be the same path or lie inside each other",
                        ob.value, oa.value
                    )));
                }
            }
        }
        let mut upstream = vec![BTreeSet::new(); n];
        let mut downstream = vec![BTreeSet::new(); n];
        let mut cycles = Vec::new();
        for (i, st) in p.stages.iter().enumerate() {
            for dep in &st.deps {
                let mut made_by_stage = false;
                for (j, other) in p.stages.iter().enumerate() {
                    if other.outs.iter().any(|o| dep_covers_out(&dep.value, &o.value)) {
                        made_by_stage = true;
                        if i == j {
                            cycles.push(PipelineError::Cycle {
                                file: p.file.clone(),
                                cycle: format!("{0} → {0} (dep `{1}` is its own out)", st.name, dep.value),
                            });
                            continue;
                        }
                        upstream[i].insert(j);
                        downstream[j].insert(i);
                    }
                }
                if !made_by_stage && !dep_exists(p, &dep.value) {
                    errors.push(err(
                        dep.line,
                        &st.name,
                        format!(
                            "dep `{}` is not made by any stage and no file matches it (looked in {})",
                            dep.value,
                            p.dir.display()
                        ),
                    ));
                }
            }
        }
        let order = topo_order(&upstream, &downstream).map_err(|cycle| PipelineError::Cycle {
            file: p.file.clone(),
            cycle: cycle
                .iter()
                .map(|&i| p.stages[i].name.as_str())
                .collect::<Vec<_>>()
                .join(" → "),
        });
        errors.sort_by_key(|e| e.line());
        errors.extend(cycles);
        let order = match order {
            Ok(order) => order,
            Err(cycle) => {
                errors.push(cycle);
                Vec::new()
            }
        };
        PipelineError::collect(errors)?;
        Ok(Dag {
            upstream,
            downstream,
            order,
        })
    }

    /// The stages to run for `targets`: the targets and everything upstream of them.
    pub fn closure(&self, targets: &[usize]) -> Vec<bool> {
        let mut keep = vec![false; self.order.len()];
        let mut stack: Vec<usize> = targets.to_vec();
        while let Some(i) = stack.pop() {
            if !keep[i] {
                keep[i] = true;
                stack.extend(self.upstream[i].iter().copied());
            }
        }
        keep
    }

    /// Render as indented text, Graphviz dot, or Mermaid.
    pub fn render(&self, p: &PipelineSpec, format: &str) -> Result<String, PipelineError> {
        let name = |i: usize| p.stages[i].name.as_str();
        let quote = |s: &str| s.replace('"', "\\\"");
        let mut out = String::new();
        match format {
            "text" => {
                for &i in &self.order {
                    let st = &p.stages[i];
                    out.push_str(&format!("{} ({})\n", st.name, st.kind));
                    for &u in &self.upstream[i] {
                        out.push_str(&format!("  ← {}\n", name(u)));
                    }
                }
            }
            "dot" => {
                out.push_str("digraph pipeline {\n  rankdir=LR;\n  node [shape=box];\n");
                for &i in &self.order {
                    out.push_str(&format!(
                        "  \"{}\" [label=\"{}\\n({})\"];\n",
                        quote(name(i)),
                        quote(name(i)),
                        quote(&p.stages[i].kind)
                    ));
                }
                for &i in &self.order {
                    for &u in &self.upstream[i] {
                        out.push_str(&format!("  \"{}\" -> \"{}\";\n", quote(name(u)), quote(name(i))));
                    }
                }
                out.push_str("}\n");
            }
            "mermaid" => {
                out.push_str("flowchart LR\n");
                let id = |i: usize| format!("s{i}");
                for &i in &self.order {
                    out.push_str(&format!(
                        "  {}[\"{} ({})\"]\n",
                        id(i),
                        name(i).replace('"', "'"),
                        p.stages[i].kind
                    ));
                }
                for &i in &self.order {
                    for &u in &self.upstream[i] {
                        out.push_str(&format!("  {} --> {}\n", id(u), id(i)));
                    }
                }
            }
            other => {
                return Err(PipelineError::Invalid(format!(
                    "unknown DAG format `{other}`; use text, dot or mermaid"
                )));
            }
        }
        Ok(out)
    }
}

fn dep_exists(p: &PipelineSpec, dep: &str) -> bool {
    if is_glob(dep) {
        let pattern = absolute(&p.dir, dep);
        glob::glob(&pattern.to_string_lossy())
            .map(|mut g| g.any(|e| e.is_ok()))
            .unwrap_or(false)
    } else {
        absolute(&p.dir, dep).exists()
    }
}

/// Kahn's algorithm, taking the lowest index first so the order follows the file. On a
/// cycle, returns the stages of one cycle.
fn topo_order(up: &[BTreeSet<usize>], down: &[BTreeSet<usize>]) -> Result<Vec<usize>, Vec<usize>> {
    let n = up.len();
    let mut indeg: Vec<usize> = up.iter().map(|u| u.len()).collect();
    let mut ready: BTreeSet<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(i) = ready.pop_first() {
        order.push(i);
        for &d in &down[i] {
            indeg[d] -= 1;
            if indeg[d] == 0 {
                ready.insert(d);
            }
        }
    }
    if order.len() == n {
        return Ok(order);
    }
    // Walk upstream edges among the stages left until a stage repeats.
    let left: BTreeSet<usize> = (0..n).filter(|i| indeg[*i] > 0).collect();
    let start = *left.iter().next().expect("a cycle leaves stages");
    let mut path = vec![start];
    let mut seen = vec![usize::MAX; n];
    seen[start] = 0;
    let mut cur = start;
    loop {
        let next = *up[cur]
            .iter()
            .find(|u| left.contains(u))
            .expect("a stage in a cycle has an upstream in it");
        if seen[next] != usize::MAX {
            let mut cycle: Vec<usize> = path[seen[next]..].to_vec();
            cycle.reverse();
            cycle.push(cycle[0]);
            return Err(cycle);
        }
        seen[next] = path.len();
        path.push(next);
        cur = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glob_deps_cover_outs() {
        assert!(dep_covers_out("out/*.txt", "out/a.txt"));
        assert!(dep_covers_out("out/*/x.parquet", "out/a"));
        assert!(dep_covers_out("out/*", "out/a/b.txt"));
        assert!(!dep_covers_out("data/*.txt", "out/a.txt"));
        assert!(dep_covers_out("out", "out/a.txt"));
        assert!(dep_covers_out("out/a.txt", "out"));
        assert!(!dep_covers_out("outer", "out"));
    }

    #[test]
    fn cycles_are_named() {
        // 0 ← 1 ← 2 ← 0
        let up = vec![BTreeSet::from([2]), BTreeSet::from([0]), BTreeSet::from([1])];
        let down = vec![BTreeSet::from([1]), BTreeSet::from([2]), BTreeSet::from([0])];
        let c = topo_order(&up, &down).unwrap_err();
        assert_eq!(c.first(), c.last());
        assert_eq!(c.len(), 4);
    }
}
