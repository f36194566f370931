//! Running a pipeline: stages in dependency order, independent ones in parallel (`--jobs`),
//! each either answered from the cache, restored from the store, or run and recorded.

use super::dag::Dag;
use super::plan::{iso8601_utc, Engine, Failure, OutsCheck, Prepared};
use super::spec::{absolute, PipelineSpec};
use super::stage::StageError;
use super::stage::{Progress, StageContext};
use super::store::{ActionRecord, FileRecord, OutRecord, RECORD_VERSION};
use super::{PipelineError, Registry};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::collections::BTreeSet;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Name prefix of the threads that run stages.
pub const STAGE_THREAD_PREFIX: &str = "lfdpipe-stage-";

/// After an interrupt, how long running stages get to end by themselves (a command that got
/// the terminal's Ctrl-C too ends at once) before the run stops waiting for them.
const INTERRUPT_GRACE: Duration = Duration::from_secs(1);

/// How often the scheduler looks at the interrupt flag while stages run.
const INTERRUPT_POLL: Duration = Duration::from_millis(50);

/// How a stage ended in a run (`ran`, `cached`, `restored`, `failed`, `skipped`,
/// `interrupted`), or what a plan expects of it (`fresh`, `restorable`, `stale`, or `failed`:
/// its last run failed and its inputs are the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ran,
    Cached,
    Restored,
    Failed,
    Skipped,
    Interrupted,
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
            Status::Interrupted => "interrupted",
            Status::Fresh => "fresh",
            Status::Restorable => "restorable",
            Status::Stale => "stale",
        }
    }

    /// The stage's outputs are in place and vouched for by the cache.
    fn finished(self) -> bool {
        matches!(self, Status::Ran | Status::Cached | Status::Restored)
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
    /// When the stage failed (ISO 8601 UTC): in a run, now; in a plan, its last failed run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed_at: Option<String>,
    /// The log of the failed run, relative to the pipeline's directory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
    /// The stage failed because what it was given cannot work ([`StageError::refusal`]).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub refused: bool,
}

impl StageReport {
    fn new(name: &str, kind: &str, status: Status, key: Option<String>, reason: String) -> Self {
        StageReport {
            name: name.to_string(),
            kind: kind.to_string(),
            status,
            key,
            seconds: 0.0,
            reason,
            failed_at: None,
            log: None,
            refused: false,
        }
    }
}

/// Why a stage did not finish: the words shown, and whether it refused what it was given.
struct StageFailure {
    message: String,
    refused: bool,
}

impl From<String> for StageFailure {
    fn from(message: String) -> Self {
        StageFailure {
            message,
            refused: false,
        }
    }
}

impl From<StageError> for StageFailure {
    fn from(e: StageError) -> Self {
        StageFailure {
            message: e.to_string(),
            refused: e.is_refusal(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub stages: Vec<StageReport>,
    /// Files whose content was read and hashed (the rest came from the stat cache).
    pub files_hashed: u64,
    pub seconds: f64,
    /// The run was interrupted ([`RunOptions::interrupted`]): stages that were running are
    /// `interrupted` (their partial outputs removed), those not started `skipped`.
    pub interrupted: bool,
}

impl RunReport {
    pub fn failed(&self) -> bool {
        self.stages.iter().any(|s| s.status == Status::Failed)
    }

    /// Some stage failed, and every one that failed refused what it was given.
    pub fn only_refusals(&self) -> bool {
        self.failed()
            && self
                .stages
                .iter()
                .filter(|s| s.status == Status::Failed)
                .all(|s| s.refused)
    }

    /// For an interrupted run, one line: what was interrupted, what finished, and that a rerun
    /// continues from the cache.
    pub fn interruption(&self) -> Option<String> {
        if !self.interrupted {
            return None;
        }
        let names = |st: &dyn Fn(Status) -> bool| -> Vec<String> {
            self.stages
                .iter()
                .filter(|s| st(s.status))
                .map(|s| format!("`{}`", s.name))
                .collect()
        };
        let stopped = names(&|s| s == Status::Interrupted);
        let finished = names(&Status::finished);
        let failed = names(&|s| s == Status::Failed);
        let mut line = if stopped.is_empty() {
            "interrupted between stages".to_string()
        } else {
            format!(
                "interrupted: stopped stage {} (its partial outputs were removed)",
                list(&stopped, 3)
            )
        };
        if finished.is_empty() {
            line.push_str("; no stage finished");
        } else {
            line.push_str(&format!(
                "; {} of {} stages finished ({})",
                finished.len(),
                self.stages.len(),
                list(&finished, 5)
            ));
        }
        if !failed.is_empty() {
            line.push_str(&format!("; failed: {}", list(&failed, 3)));
        }
        line.push_str("; run the same command again to continue from the cache");
        Some(line)
    }
}

fn list(items: &[String], max: usize) -> String {
    let mut s: Vec<String> = items.iter().take(max).cloned().collect();
    if items.len() > max {
        s.push(format!("and {} more", items.len() - max));
    }
    s.join(", ")
}

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Stages to run (with everything upstream); empty: all.
    pub targets: Vec<String>,
    /// Run the selected stages even when the cache has their outputs: the targets and every
    /// stage upstream of them, or with `single` the targets only.
    pub force: bool,
    /// Run only the targets (DVC's `--single-item`): the stages upstream of them are not run,
    /// their outputs are taken as they are or restored from the cache, and a run refuses to
    /// start when one of them is stale.
    pub single: bool,
    pub jobs: usize,
    pub cache_dir: Option<PathBuf>,
    /// Draw progress bars (when stderr is a terminal).
    pub progress: bool,
    /// Print a line per finished stage on stderr.
    pub lines: bool,
    /// Print each stage's log after it ran.
    pub verbose: bool,
    /// Whether the user asked to stop (Ctrl-C): polled while stages run. Then no stage is
    /// started, running ones get a moment to end, and the run returns with
    /// [`RunReport::interrupted`] without waiting longer for them.
    pub interrupted: Option<fn() -> bool>,
}

fn selection(spec: &PipelineSpec, dag: &Dag, targets: &[String]) -> Result<(Vec<usize>, Vec<bool>), PipelineError> {
    if targets.is_empty() {
        return Ok((Vec::new(), vec![true; spec.stages.len()]));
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
    let keep = dag.closure(&idx);
    Ok((idx, keep))
}

/// What running the pipeline would do, without running anything. With `single`, only the
/// targets are reported, after the checks a `--single` run makes.
pub fn plan(
    spec: &PipelineSpec,
    dag: &Dag,
    registry: &Registry,
    targets: &[String],
    single: bool,
    cache_dir: Option<&Path>,
) -> Result<Vec<StageReport>, PipelineError> {
    let (idx, keep) = selection(spec, dag, targets)?;
    let engine = Engine::open(spec, registry, cache_dir)?;
    if single {
        check_single(&engine, dag, &idx)?;
    }
    let reports = plan_stages(&engine, dag, &keep)?;
    Ok(reports
        .into_iter()
        .filter(|(i, _)| !single || idx.contains(i))
        .map(|(_, r)| r)
        .collect())
}

/// The plan of the stages in `keep` (which holds everything upstream of each of them).
fn plan_stages(engine: &Engine, dag: &Dag, keep: &[bool]) -> Result<Vec<(usize, StageReport)>, PipelineError> {
    let mut stale: BTreeSet<usize> = BTreeSet::new();
    let mut failed: BTreeSet<usize> = BTreeSet::new();
    let mut reports = Vec::new();
    for &i in dag.order.iter().filter(|&&i| keep[i]) {
        let st = engine.stage(i);
        let report = |status, key, reason: String| StageReport::new(&st.name, &st.kind, status, key, reason);
        if let Some(&u) = dag.upstream[i].iter().find(|u| stale.contains(u)) {
            stale.insert(i);
            let what = if failed.contains(&u) { "failed" } else { "is stale" };
            reports.push((
                i,
                report(
                    Status::Stale,
                    None,
                    format!("upstream stage `{}` {what}", engine.stage(u).name),
                ),
            ));
            continue;
        }
        let prep = engine.prepare(i)?;
        match engine.store.read_record(&prep.key) {
            Some(rec) => {
                engine.publish(&rec);
                match engine.check_outs(&rec) {
                    OutsCheck::Present => reports.push((i, report(Status::Fresh, Some(prep.key), String::new()))),
                    OutsCheck::Differ(d) => reports.push((
                        i,
                        report(
                            Status::Restorable,
                            Some(prep.key),
                            format!(
                                "outputs missing or modified, will be restored from the cache: {}",
                                d.join(", ")
                            ),
                        ),
                    )),
                }
            }
            None => {
                stale.insert(i);
                let why = engine.why_stale(&st.name, &prep);
                let r = match engine.last_failure(&st.name) {
                    Some(f) if f.key.as_deref() == Some(prep.key.as_str()) => {
                        failed.insert(i);
                        let mut r = report(
                            Status::Failed,
                            Some(prep.key),
                            format!("failed at {}: {}; log: {}", f.at, first_line(&f.reason), f.log),
                        );
                        r.failed_at = Some(f.at);
                        r.log = Some(f.log);
                        r
                    }
                    Some(f) => report(
                        Status::Stale,
                        Some(prep.key),
                        format!(
                            "{why}; its last run, with other inputs, failed at {} (log: {})",
                            f.at, f.log
                        ),
                    ),
                    None => report(Status::Stale, Some(prep.key), why),
                };
                reports.push((i, r));
            }
        }
    }
    Ok(reports)
}

/// The first line of a failure's reason, without a trailing colon that led into the rest.
fn first_line(reason: &str) -> String {
    let line = reason.lines().next().unwrap_or("").trim_end();
    let line = line.strip_suffix(':').unwrap_or(line);
    // "…; its last output:" introduces lines that are not shown here.
    match line.rsplit_once("; its last output") {
        Some((head, "")) => head.to_string(),
        _ => line.to_string(),
    }
}

/// The checks of a `--single` run, before anything runs: targets are named, no stage between
/// two targets is left out, and every stage the targets need is fresh or can be restored.
fn check_single(engine: &Engine, dag: &Dag, targets: &[usize]) -> Result<(), PipelineError> {
    if targets.is_empty() {
        return Err(PipelineError::Invalid(
            "--single reruns only the stages named with --stage; name at least one: --single --stage NAME".into(),
        ));
    }
    let name = |i: usize| format!("`{}`", engine.stage(i).name);
    let keep = dag.closure(targets);
    let upstream: Vec<usize> = (0..keep.len()).filter(|&i| keep[i] && !targets.contains(&i)).collect();
    let mut errors = Vec::new();
    for &u in &upstream {
        let above = dag.closure(&[u]);
        let needs: Vec<String> = targets.iter().copied().filter(|&t| above[t]).map(name).collect();
        if !needs.is_empty() {
            let needed_by: Vec<String> = targets
                .iter()
                .copied()
                .filter(|&t| dag.closure(&[t])[u])
                .map(name)
                .collect();
            errors.push(PipelineError::Invalid(format!(
                "--single: stage {} needs {} and is needed by {}, all named with --stage; name it with --stage too, or leave --single out",
                name(u),
                needs.join(", "),
                needed_by.join(", ")
            )));
        }
    }
    PipelineError::collect(errors)?;
    let mut only_upstream = vec![false; keep.len()];
    for &u in &upstream {
        only_upstream[u] = true;
    }
    let mut errors = Vec::new();
    for (u, r) in plan_stages(engine, dag, &only_upstream)? {
        // A stage stale only because one above it is stale is covered by that one's error.
        if matches!(r.status, Status::Stale | Status::Failed) && r.key.is_some() {
            let needed_by: Vec<String> = targets
                .iter()
                .copied()
                .filter(|&t| dag.closure(&[t])[u])
                .map(name)
                .collect();
            let what = if r.status == Status::Failed {
                "whose last run failed"
            } else {
                "which is stale"
            };
            errors.push(PipelineError::Invalid(format!(
                "--single: {} needs stage {}, {what} ({}), and --single does not run it; \
                 leave --single out to run it too, or name it with --stage",
                needed_by.join(", "),
                name(u),
                r.reason
            )));
        }
    }
    PipelineError::collect(errors)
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

/// How the scheduler treats one stage.
#[derive(Clone, Copy)]
struct Mode {
    /// Run it even when the cache has its outputs.
    force: bool,
    /// Never run it: take its outputs from the cache or fail (`--single`'s upstream stages).
    cache_only: bool,
    verbose: bool,
}

/// Run the selected stages (and what they need).
// Long by design: the scheduler's loop (ready stages, workers, results, interrupts and the report) in one place, so its invariants are seen together.
#[allow(clippy::too_many_lines)]
pub fn run(spec: &PipelineSpec, dag: &Dag, registry: &Registry, opts: &RunOptions) -> Result<RunReport, PipelineError> {
    let started = Instant::now();
    let (targets, keep) = selection(spec, dag, &opts.targets)?;
    let engine = Arc::new(Engine::open(spec, registry, opts.cache_dir.as_deref())?);
    if opts.single {
        check_single(&engine, dag, &targets)?;
    }
    let modes: Vec<Mode> = (0..spec.stages.len())
        .map(|i| {
            let named = !opts.single || targets.contains(&i);
            Mode {
                force: opts.force && named,
                cache_only: !named,
                verbose: opts.verbose,
            }
        })
        .collect();
    let selected: Vec<usize> = dag.order.iter().copied().filter(|&i| keep[i]).collect();
    let bars = Arc::new(Bars::new(opts.progress, opts.lines, selected.len()));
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
    let asked_to_stop = || opts.interrupted.is_some_and(|f| f());
    // Stage threads are not scoped: after an interrupt the run returns without waiting for
    // them (an in-process stage cannot be stopped), and the process ends.
    let (tx, rx) = mpsc::channel::<(usize, StageReport)>();
    let mut running: BTreeSet<usize> = BTreeSet::new();
    // Which stages got their lock and so may have touched their outputs (a stage waiting for
    // another run's lock must leave that run's outputs alone when interrupted).
    let locked: Arc<Vec<AtomicBool>> = Arc::new((0..spec.stages.len()).map(|_| AtomicBool::new(false)).collect());
    let mut stop_waiting_at: Option<Instant> = None;
    loop {
        if stop_waiting_at.is_none() && asked_to_stop() {
            stop_waiting_at = Some(Instant::now() + INTERRUPT_GRACE);
        }
        while stop_waiting_at.is_none() && running.len() < jobs {
            let Some(&(p, i)) = ready.iter().next() else {
                break;
            };
            ready.remove(&(p, i));
            let stage_tx = tx.clone();
            let (stage_engine, bars, mode) = (Arc::clone(&engine), Arc::clone(&bars), modes[i]);
            let locked = Arc::clone(&locked);
            running.insert(i);
            // Stage threads are named so that the CLI's panic hook lets the runner catch a
            // stage's panic and report it as a failed stage.
            let spawned = std::thread::Builder::new()
                .name(format!("{STAGE_THREAD_PREFIX}{i}"))
                .spawn(move || {
                    let bar = bars.stage_bar(&stage_engine.stage(i).name);
                    let progress = BarProgress(bar.clone());
                    let report = execute(&stage_engine, i, mode, &progress, &bars, &locked[i]);
                    bar.finish_and_clear();
                    let _ = stage_tx.send((i, report));
                });
            if let Err(e) = spawned {
                let st = engine.stage(i);
                let report = StageReport::new(
                    &st.name,
                    &st.kind,
                    Status::Failed,
                    None,
                    format!("cannot start a thread for the stage: {e}"),
                );
                let _ = tx.send((i, report));
            }
        }
        if running.is_empty() {
            break;
        }
        let received = match stop_waiting_at {
            Some(deadline) => match deadline.checked_duration_since(Instant::now()) {
                Some(left) => rx.recv_timeout(left),
                None => break,
            },
            None if opts.interrupted.is_some() => rx.recv_timeout(INTERRUPT_POLL),
            None => rx.recv().map_err(|_| mpsc::RecvTimeoutError::Disconnected),
        };
        let (i, mut report) = match received {
            Ok(r) => r,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        running.remove(&i);
        if stop_waiting_at.is_none() && report.status == Status::Failed && asked_to_stop() {
            // The same Ctrl-C may have ended the stage and set the flag since it was looked at.
            stop_waiting_at = Some(Instant::now() + INTERRUPT_GRACE);
        }
        if stop_waiting_at.is_some() && report.status == Status::Failed {
            // Most likely ended by the same Ctrl-C (a command gets it from the terminal too).
            report.status = Status::Interrupted;
            report.reason = "interrupted".into();
            reports[i] = Some(report);
            continue;
        }
        bars.overall.inc(1);
        let failed = report.status == Status::Failed;
        if failed {
            note_failure(&engine, &mut report);
        } else {
            engine.clear_failure(&report.name);
        }
        bars.line(&format_line(&report));
        reports[i] = Some(report);
        if failed {
            // Everything downstream of a failure is skipped; independent stages go on.
            let mut stack: Vec<usize> = dag.downstream[i].iter().copied().filter(|d| keep[*d]).collect();
            while let Some(d) = stack.pop() {
                if reports[d].is_none() {
                    let st = engine.stage(d);
                    let r = StageReport::new(
                        &st.name,
                        &st.kind,
                        Status::Skipped,
                        None,
                        format!("upstream stage `{}` failed", engine.stage(i).name),
                    );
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
    let interrupted = stop_waiting_at.is_some();
    if interrupted {
        bars.multi.set_draw_target(ProgressDrawTarget::hidden());
        for &i in &running {
            let st = engine.stage(i);
            reports[i] = Some(StageReport::new(
                &st.name,
                &st.kind,
                Status::Interrupted,
                None,
                "interrupted while running".into(),
            ));
        }
        for &i in &selected {
            match &reports[i] {
                Some(r) if r.status == Status::Interrupted && locked[i].load(Ordering::SeqCst) => {
                    remove_partial_outputs(&engine, i)
                }
                Some(_) => {}
                None => {
                    let st = engine.stage(i);
                    reports[i] = Some(StageReport::new(
                        &st.name,
                        &st.kind,
                        Status::Skipped,
                        None,
                        "not started: the run was interrupted".into(),
                    ));
                }
            }
        }
        engine.store.remove_own_temps();
    }
    bars.overall.finish_and_clear();
    let _ = engine.stat.save();
    let stages = dag.order.iter().filter_map(|&i| reports[i].take()).collect();
    Ok(RunReport {
        stages,
        files_hashed: engine.stat.files_hashed(),
        seconds: started.elapsed().as_secs_f64(),
        interrupted,
    })
}

/// A failed stage: say when and where its log is, there and in the report, and remember it
/// for `status`.
fn note_failure(engine: &Engine, report: &mut StageReport) {
    let at = iso8601_utc(SystemTime::now());
    let log = engine.log_path(&report.name);
    let log_rel = log
        .strip_prefix(&engine.spec.dir)
        .unwrap_or(&log)
        .to_string_lossy()
        .into_owned();
    if fs::create_dir_all(&engine.log_dir).is_ok() {
        if let Ok(mut f) = fs::OpenOptions::new().create(true).append(true).open(&log) {
            let _ = writeln!(f, "[lfdpipe] {at}: stage `{}` failed: {}", report.name, report.reason);
        }
    }
    engine.record_failure(
        &report.name,
        &Failure {
            key: report.key.clone(),
            at: at.clone(),
            log: log_rel.clone(),
            reason: report.reason.clone(),
        },
    );
    report.failed_at = Some(at);
    report.log = Some(log_rel);
}

/// Remove what an interrupted stage may have left half-written: its declared outs, and the
/// temporary files this process made beside them (`.NAME.tmp-PID…`).
fn remove_partial_outputs(engine: &Engine, i: usize) {
    let st = engine.stage(i);
    let pid = std::process::id();
    for o in &st.outs {
        let abs = absolute(&engine.spec.dir, &o.value);
        let _ = remove_path(&abs);
        let (Some(parent), Some(name)) = (abs.parent(), abs.file_name()) else {
            continue;
        };
        let prefix = format!(".{}.tmp-{pid}", name.to_string_lossy());
        if let Ok(entries) = fs::read_dir(parent) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = remove_path(&e.path());
                }
            }
        }
    }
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

/// Run stage `i` as `mode` says; `locked` is set once it holds the stage's lock.
fn execute(
    engine: &Engine,
    i: usize,
    mode: Mode,
    progress: &dyn Progress,
    bars: &Bars,
    locked: &AtomicBool,
) -> StageReport {
    let st = engine.stage(i);
    let started = Instant::now();
    let mut report = StageReport::new(&st.name, &st.kind, Status::Failed, None, String::new());
    let outcome = (|| -> Result<(Status, String), StageFailure> {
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
        locked.store(true, Ordering::SeqCst);
        let prep = engine.prepare(i).map_err(|e| e.to_string())?;
        report.key = Some(prep.key.clone());
        let mut restore_failed = None;
        if !mode.force {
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
                    Err(e) => restore_failed = Some(e.to_string()),
                }
            }
        }
        if mode.cache_only {
            return Err(format!(
                "--single does not run this stage, and the cache cannot give its outputs ({})",
                restore_failed.unwrap_or_else(|| engine.why_stale(&st.name, &prep))
            )
            .into());
        }
        let reason = restore_failed
            .map(|e| format!("{e}; running it again"))
            .unwrap_or_else(|| {
                if mode.force {
                    "--force".into()
                } else {
                    engine.why_stale(&st.name, &prep)
                }
            });
        run_and_record(engine, i, &prep, progress, started)?;
        if mode.verbose {
            if let Ok(log) = fs::read_to_string(engine.log_path(&st.name)) {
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
        Err(f) => {
            report.status = Status::Failed;
            report.reason = f.message;
            report.refused = f.refused;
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
) -> Result<(), StageFailure> {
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
    let log = engine.log_path(&st.name);
    // The log holds this run's output only (a kind that writes none leaves it empty).
    fs::File::create(&log).map_err(|e| format!("cannot create the log {}: {e}", log.display()))?;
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
        Ok(Err(e)) => return Err(e.into()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            return Err(format!(
                "the stage crashed ({msg}); this is a bug in lfdpipe, please report it with the pipeline file"
            )
            .into());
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
