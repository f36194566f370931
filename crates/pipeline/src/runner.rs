//! Running a pipeline: stages in dependency order, independent ones in parallel (`--jobs`),
//! each either answered from the cache, restored from the store, or run and recorded.

use super::dag::Dag;
use super::plan::{Engine, OutsCheck, Prepared};
use super::spec::{absolute, PipelineSpec};
use super::stage::{Progress, StageContext};
use super::store::{ActionRecord, FileRecord, OutRecord, RECORD_VERSION};
use super::{PipelineError, Registry};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How a stage ended in a run (`ran`, `cached`, `restored`, `failed`, `skipped`), or what a
/// plan expects of it (`fresh`, `restorable`, `stale`).
/// Name prefix of the threads that run stages.
pub const STAGE_THREAD_PREFIX: &str = "lfdpipe-stage-";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ran,
    Cached,
    Restored,
    Failed,
    Skipped,
    Fresh,
    Restorable,
    Stale,
}

impl Status {
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Ran => "ran",
            Status::Cached => "cached",
            Status::Restored => "restored",
            Status::Failed => "failed",
            Status::Skipped => "skipped",
            Status::Fresh => "fresh",
            Status::Restorable => "restorable",
            Status::Stale => "stale",
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    pub name: String,
    pub kind: String,
    pub status: Status,
    pub key: Option<String>,
    pub seconds: f64,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub stages: Vec<StageReport>,
    /// Files whose content was read and hashed (the rest came from the stat cache).
    pub files_hashed: u64,
    pub seconds: f64,
}

impl RunReport {
    pub fn failed(&self) -> bool {
        self.stages.iter().any(|s| s.status == Status::Failed)
    }
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Stages to run (with everything upstream); empty: all.
    pub targets: Vec<String>,
    pub force: bool,
    pub jobs: usize,
    pub cache_dir: Option<PathBuf>,
    /// Draw progress bars (when stderr is a terminal).
    pub progress: bool,
    /// Print a line per finished stage on stderr.
    pub lines: bool,
    /// Print each stage's log after it ran.
    pub verbose: bool,
}

fn selection(spec: &PipelineSpec, dag: &Dag, targets: &[String]) -> Result<Vec<bool>, PipelineError> {
    if targets.is_empty() {
        return Ok(vec![true; spec.stages.len()]);
    }
    let mut idx = Vec::new();
    for t in targets {
        let i = spec.index_of(t).ok_or_else(|| {
            let names: Vec<&str> = spec.stages.iter().map(|s| s.name.as_str()).collect();
            PipelineError::Invalid(format!(
                "{}: no stage `{t}` (stages: {})",
                spec.file.display(),
                names.join(", ")
            ))
        })?;
        idx.push(i);
    }
    Ok(dag.closure(&idx))
}

/// What running the pipeline would do, without running anything.
pub fn plan(
    spec: &PipelineSpec,
    dag: &Dag,
    registry: &Registry,
    targets: &[String],
    cache_dir: Option<&Path>,
) -> Result<Vec<StageReport>, PipelineError> {
    let keep = selection(spec, dag, targets)?;
    let engine = Engine::open(spec, registry, cache_dir)?;
    let mut stale: BTreeSet<usize> = BTreeSet::new();
    let mut reports = Vec::new();
    for &i in dag.order.iter().filter(|&&i| keep[i]) {
        let st = engine.stage(i);
        let report = |status, key, reason: String| StageReport {
            name: st.name.clone(),
            kind: st.kind.clone(),
            status,
            key,
            seconds: 0.0,
            reason,
        };
        if let Some(&u) = dag.upstream[i].iter().find(|u| stale.contains(u)) {
            stale.insert(i);
            reports.push(report(
                Status::Stale,
                None,
                format!("upstream stage `{}` is stale", engine.stage(u).name),
            ));
            continue;
        }
        let prep = engine.prepare(i)?;
        match engine.store.read_record(&prep.key) {
            Some(rec) => {
                engine.publish(&rec);
                match engine.check_outs(&rec) {
                    OutsCheck::Present => reports.push(report(Status::Fresh, Some(prep.key), String::new())),
                    OutsCheck::Differ(d) => reports.push(report(
                        Status::Restorable,
                        Some(prep.key),
                        format!(
                            "outputs missing or modified, will be restored from the cache: {}",
                            d.join(", ")
                        ),
                    )),
                }
            }
            None => {
                stale.insert(i);
                let why = engine.why_stale(&st.name, &prep);
                reports.push(report(Status::Stale, Some(prep.key), why));
            }
        }
    }
    Ok(reports)
}

struct Bars {
    multi: MultiProgress,
    overall: ProgressBar,
    visible: bool,
    lines: bool,
}

impl Bars {
    fn new(show: bool, lines: bool, total: usize) -> Self {
        let target = if show {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        let multi = MultiProgress::with_draw_target(target);
        let overall = multi.add(ProgressBar::new(total as u64));
        overall.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} stages")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        let visible = !multi.is_hidden();
        Bars {
            multi,
            overall,
            visible,
            lines,
        }
    }

    fn line(&self, s: &str) {
        if !self.lines {
            return;
        }
        if self.visible {
            let _ = self.multi.println(s);
        } else {
            eprintln!("{s}");
        }
    }

    fn stage_bar(&self, name: &str) -> ProgressBar {
        if !self.visible {
            return ProgressBar::hidden();
        }
        let pb = self.multi.add(ProgressBar::new_spinner());
        pb.set_style(
            ProgressStyle::with_template("  {spinner} {prefix}: {msg} {pos}/{len} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        pb.set_prefix(name.to_string());
        pb.set_message("running");
        pb.enable_steady_tick(Duration::from_millis(120));
        pb
    }
}

struct BarProgress(ProgressBar);

impl Progress for BarProgress {
    fn set_total(&self, total: u64) {
        self.0.set_length(total);
    }
    fn advance(&self, by: u64) {
        self.0.inc(by);
    }
    fn message(&self, msg: &str) {
        self.0.set_message(msg.to_string());
    }
}

/// Run the selected stages (and what they need).
// Long by design: the scheduler's loop (ready stages, workers, results, the lock and the report) in one place, so its invariants are seen together.
#[allow(clippy::too_many_lines)]
pub fn run(spec: &PipelineSpec, dag: &Dag, registry: &Registry, opts: &RunOptions) -> Result<RunReport, PipelineError> {
    let started = Instant::now();
    let keep = selection(spec, dag, &opts.targets)?;
    let engine = Engine::open(spec, registry, opts.cache_dir.as_deref())?;
    let selected: Vec<usize> = dag.order.iter().copied().filter(|&i| keep[i]).collect();
    let bars = Bars::new(opts.progress, opts.lines, selected.len());
    let mut indeg: Vec<usize> = (0..spec.stages.len())
        .map(|i| dag.upstream[i].iter().filter(|u| keep[**u]).count())
        .collect();
    let mut ready: BTreeSet<(usize, usize)> = BTreeSet::new(); // (position in topo order, stage)
    let pos_of: Vec<usize> = {
        let mut p = vec![0; spec.stages.len()];
        for (k, &i) in dag.order.iter().enumerate() {
            p[i] = k;
        }
        p
    };
    for &i in &selected {
        if indeg[i] == 0 {
            ready.insert((pos_of[i], i));
        }
    }
    let mut reports: Vec<Option<StageReport>> = vec![None; spec.stages.len()];
    let jobs = opts.jobs.max(1);
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, StageReport)>();
        let mut running = 0usize;
        loop {
            while running < jobs {
                let Some(&(p, i)) = ready.iter().next() else {
                    break;
                };
                ready.remove(&(p, i));
                let stage_tx = tx.clone();
                let engine = &engine;
                let bars = &bars;
                running += 1;
                // Stage threads are named so that the CLI's panic hook lets the runner catch a
                // stage's panic and report it as a failed stage.
                let spawned = std::thread::Builder::new()
                    .name(format!("{STAGE_THREAD_PREFIX}{i}"))
                    .spawn_scoped(scope, move || {
                        let bar = bars.stage_bar(&engine.stage(i).name);
                        let progress = BarProgress(bar.clone());
                        let report = execute(engine, i, opts, &progress, bars);
                        bar.finish_and_clear();
                        let _ = stage_tx.send((i, report));
                    });
                if let Err(e) = spawned {
                    let st = engine.stage(i);
                    let report = StageReport {
                        name: st.name.clone(),
                        kind: st.kind.clone(),
                        status: Status::Failed,
                        key: None,
                        seconds: 0.0,
                        reason: format!("cannot start a thread for the stage: {e}"),
                    };
                    let _ = tx.send((i, report));
                }
            }
            if running == 0 {
                break;
            }
            let Ok((i, report)) = rx.recv() else { break };
            running -= 1;
            bars.overall.inc(1);
            bars.line(&format_line(&report));
            let failed = report.status == Status::Failed;
            reports[i] = Some(report);
            if failed {
                // Everything downstream of a failure is skipped; independent stages go on.
                let mut stack: Vec<usize> = dag.downstream[i].iter().copied().filter(|d| keep[*d]).collect();
                while let Some(d) = stack.pop() {
                    if reports[d].is_none() {
                        let st = engine.stage(d);
                        let r = StageReport {
                            name: st.name.clone(),
                            kind: st.kind.clone(),
                            status: Status::Skipped,
                            key: None,
                            seconds: 0.0,
                            reason: format!("upstream stage `{}` failed", engine.stage(i).name),
                        };
                        bars.line(&format_line(&r));
                        bars.overall.inc(1);
                        reports[d] = Some(r);
                        stack.extend(dag.downstream[d].iter().copied().filter(|x| keep[*x]));
                    }
                }
            } else {
                for &d in dag.downstream[i].iter().filter(|d| keep[**d]) {
                    indeg[d] -= 1;
                    if indeg[d] == 0 && reports[d].is_none() {
                        ready.insert((pos_of[d], d));
                    }
                }
            }
        }
    });
    bars.overall.finish_and_clear();
    let _ = engine.stat.save();
    let stages = dag.order.iter().filter_map(|&i| reports[i].take()).collect();
    Ok(RunReport {
        stages,
        files_hashed: engine.stat.files_hashed(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn format_line(r: &StageReport) -> String {
    let mut s = format!("{:>9}  {}", r.status.as_str(), r.name);
    if r.status == Status::Ran {
        s.push_str(&format!(" ({:.2}s)", r.seconds));
    }
    if !r.reason.is_empty() {
        s.push_str(&format!(" — {}", r.reason));
    }
    s
}

/// A lock name for a stage of this workspace: two runs may not execute it at once.
fn lock_name(dir: &Path, stage: &str) -> String {
    let mut h = blake3::Hasher::new();
    h.update(dir.to_string_lossy().as_bytes());
    h.update(&[0]);
    h.update(stage.as_bytes());
    format!("stage-{}", &h.finalize().to_hex()[..32])
}

fn execute(engine: &Engine, i: usize, opts: &RunOptions, progress: &dyn Progress, bars: &Bars) -> StageReport {
    let st = engine.stage(i);
    let started = Instant::now();
    let mut report = StageReport {
        name: st.name.clone(),
        kind: st.kind.clone(),
        status: Status::Failed,
        key: None,
        seconds: 0.0,
        reason: String::new(),
    };
    let outcome = (|| -> Result<(Status, String), String> {
        let lock_id = lock_name(&engine.spec.dir, &st.name);
        let _lock = match engine
            .store
            .try_lock(&lock_id)
            .map_err(|e| format!("cannot lock the cache: {e}"))?
        {
            Some(l) => l,
            None => {
                bars.line(&format!(
                    "  waiting  {} — another lfdpipe run is working on this stage",
                    st.name
                ));
                engine
                    .store
                    .lock(&lock_id)
                    .map_err(|e| format!("cannot lock the cache: {e}"))?
            }
        };
        let prep = engine.prepare(i).map_err(|e| e.to_string())?;
        report.key = Some(prep.key.clone());
        let mut reason = None;
        if !opts.force {
            if let Some(rec) = engine.store.read_record(&prep.key) {
                match engine.restore_outs(&rec) {
                    Ok(restored) => {
                        engine.publish(&rec);
                        engine.save_state(&st.name, &prep.state);
                        return Ok(if restored.is_empty() {
                            (Status::Cached, String::new())
                        } else {
                            (
                                Status::Restored,
                                format!("restored from the cache: {}", restored.join(", ")),
                            )
                        });
                    }
                    Err(e) => reason = Some(format!("{e}; running it again")),
                }
            }
        }
        let reason = reason.unwrap_or_else(|| {
            if opts.force {
                "--force".into()
            } else {
                engine.why_stale(&st.name, &prep)
            }
        });
        run_and_record(engine, i, &prep, progress, started)?;
        if opts.verbose {
            if let Ok(log) = fs::read_to_string(engine.log_dir.join(format!("{}.log", st.name))) {
                if !log.trim().is_empty() {
                    bars.line(&format!("── {} log ──\n{}", st.name, log.trim_end()));
                }
            }
        }
        Ok((Status::Ran, reason))
    })();
    match outcome {
        Ok((status, reason)) => {
            report.status = status;
            report.reason = reason;
        }
        Err(msg) => {
            report.status = Status::Failed;
            report.reason = msg;
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    report
}

fn remove_path(p: &Path) -> std::io::Result<()> {
    match fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => fs::remove_dir_all(p),
        Ok(_) => fs::remove_file(p),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

fn run_and_record(
    engine: &Engine,
    i: usize,
    prep: &Prepared,
    progress: &dyn Progress,
    started: Instant,
) -> Result<(), String> {
    let st = engine.stage(i);
    let kind = engine
        .registry
        .get(&st.kind)
        .ok_or_else(|| format!("unknown kind `{}`", st.kind))?;
    let dir = &engine.spec.dir;
    let outs: Vec<PathBuf> = st.outs.iter().map(|o| absolute(dir, &o.value)).collect();
    // Outputs are made afresh: a stale file from an earlier or interrupted run must not survive.
    for o in &outs {
        remove_path(o).map_err(|e| format!("cannot remove old output {}: {e}", o.display()))?;
        if let Some(parent) = o.parent() {
            fs::create_dir_all(parent).map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
        }
    }
    fs::create_dir_all(&engine.log_dir).map_err(|e| format!("cannot create {}: {e}", engine.log_dir.display()))?;
    let log = engine.log_dir.join(format!("{}.log", st.name));
    let deps: Vec<PathBuf> = st.deps.iter().map(|d| absolute(dir, &d.value)).collect();
    let ctx = StageContext {
        name: &st.name,
        dir,
        params: &st.params,
        cmd: prep.cmd.as_deref(),
        inputs: &prep.input_files,
        deps: &deps,
        outs: &outs,
        log: &log,
        progress,
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| kind.run(&ctx)));
    match result {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(e.to_string()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            return Err(format!(
                "the stage crashed ({msg}); this is a bug in lfdpipe, please report it with the pipeline file"
            ));
        }
    }
    let mut out_records = Vec::new();
    for (o, abs) in st.outs.iter().zip(&outs) {
        let meta = fs::metadata(abs)
            .map_err(|_| format!("the stage finished but did not write its declared out `{}`", o.value))?;
        let mut files = Vec::new();
        if meta.is_dir() {
            let mut names = Vec::new();
            super::plan::collect_files(abs, abs, &mut names).map_err(|e| format!("{}: {e}", abs.display()))?;
            names.sort();
            for n in names {
                let p = abs.join(&n);
                let (digest, size) = engine
                    .store
                    .insert_file(&p)
                    .map_err(|e| format!("cannot store {}: {e}", p.display()))?;
                engine.stat.record(&p, digest);
                files.push(FileRecord { path: n, digest, size });
            }
        } else {
            let (digest, size) = engine
                .store
                .insert_file(abs)
                .map_err(|e| format!("cannot store {}: {e}", abs.display()))?;
            engine.stat.record(abs, digest);
            files.push(FileRecord {
                path: String::new(),
                digest,
                size,
            });
        }
        out_records.push(OutRecord {
            path: o.value.clone(),
            is_dir: meta.is_dir(),
            files,
        });
    }
    let rec = ActionRecord {
        version: RECORD_VERSION,
        key: prep.key.clone(),
        stage: st.name.clone(),
        kind: st.kind.clone(),
        outs: out_records,
        seconds: started.elapsed().as_secs_f64(),
        created_unix: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
    };
    engine
        .store
        .write_record(&rec)
        .map_err(|e| format!("cannot write the cache record: {e}"))?;
    engine.publish(&rec);
    engine.save_state(&st.name, &prep.state);
    Ok(())
}
