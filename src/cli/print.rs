//! Rendering results for people (text) and machines (`--json`).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lfdpipe_formats::RecordingInfo;
use lfdpipe_ingest::RecordingSummary;
use lfdpipe_pipeline::ParamDefault;
use lfdpipe_pipeline::{Registry, Stage};
use lfdpipe_pipeline::{RunReport, StageReport, Status};
use lfdpipe_table::Inspection;
use lfdpipe_table::QUANTILES;
use serde_json::json;
use std::path::Path;

pub fn run(report: &RunReport, as_json: bool, quiet: bool) {
    if as_json {
        let v = json!({ "stages": report.stages, "files_hashed": report.files_hashed, "seconds": report.seconds });
        println!("{v}");
        return;
    }
    for s in report.stages.iter().filter(|s| s.status == Status::Failed) {
        eprintln!("\nstage `{}` failed: {}", s.name, s.reason);
    }
    if quiet {
        return;
    }
    let count = |st: Status| report.stages.iter().filter(|s| s.status == st).count();
    let mut parts = Vec::new();
    for st in [
        Status::Ran,
        Status::Cached,
        Status::Restored,
        Status::Failed,
        Status::Skipped,
    ] {
        let n = count(st);
        if n > 0 {
            parts.push(format!("{n} {}", st.as_str()));
        }
    }
    println!(
        "{} stage(s): {} in {:.2}s",
        report.stages.len(),
        parts.join(", "),
        report.seconds
    );
}

pub fn plan(reports: &[StageReport], as_json: bool) {
    if as_json {
        println!("{}", json!({ "stages": reports }));
        return;
    }
    for r in reports {
        let mut line = format!("{:>10}  {} ({})", r.status.as_str(), r.name, r.kind);
        if !r.reason.is_empty() {
            line.push_str(&format!(" — {}", r.reason));
        }
        println!("{line}");
    }
}

pub fn kinds(registry: &Registry, as_json: bool) {
    if as_json {
        let kinds: Vec<serde_json::Value> = registry.kinds().map(kind_json).collect();
        println!("{}", json!({ "kinds": kinds }));
        return;
    }
    let width = registry.kinds().map(|k| k.kind().len()).max().unwrap_or(0);
    for k in registry.kinds() {
        println!("{:<width$}  v{}  {}", k.kind(), k.version(), k.summary());
    }
}

/// `lfdpipe kinds KIND`: the kind's summary, params, deps and outs.
pub fn kind(stage: &dyn Stage, as_json: bool) {
    if as_json {
        println!("{}", kind_json(stage));
    } else {
        print!("{}", kind_text(stage));
    }
}

/// How a param's default reads after its type.
fn default_text(d: ParamDefault) -> String {
    match d {
        ParamDefault::Required => "required".into(),
        ParamDefault::Unset => "optional".into(),
        ParamDefault::Value(v) => format!("default {v}"),
        ParamDefault::Described(words) => format!("default: {words}"),
    }
}

fn kind_text(stage: &dyn Stage) -> String {
    let doc = stage.doc();
    let mut out = format!(
        "{} (version {}): {}\n\n",
        stage.kind(),
        stage.version(),
        stage.summary()
    );
    if stage.takes_cmd() {
        out.push_str("cmd:  required: a shell command, run with `sh -c` in the pipeline's directory\n");
    }
    out.push_str(&format!("deps: {}\nouts: {}\n", doc.deps, doc.outs));
    let params = stage.params();
    if params.is_empty() && doc.other_params.is_none() {
        out.push_str("\nparams: none\n");
    }
    if !params.is_empty() {
        out.push_str("\nparams:\n");
    }
    for p in params {
        out.push_str(&format!(
            "  {}: {}, {}\n      {}\n",
            p.name,
            p.ty.name(),
            default_text(p.default),
            p.meaning
        ));
    }
    if let Some(other) = doc.other_params {
        out.push_str(&format!("\nother params: {other}\n"));
    }
    out
}

fn kind_json(stage: &dyn Stage) -> serde_json::Value {
    let doc = stage.doc();
    let params: Vec<serde_json::Value> = stage
        .params()
        .iter()
        .map(|p| {
            json!({
                "name": p.name,
                "type": p.ty.name(),
                "required": p.default == ParamDefault::Required,
                "default": p.default.toml().and_then(|v| serde_json::to_value(v).ok()),
                "default_text": p.default.to_string(),
                "meaning": p.meaning,
            })
        })
        .collect();
    json!({
        "kind": stage.kind(),
        "version": stage.version(),
        "summary": stage.summary(),
        "takes_cmd": stage.takes_cmd(),
        "deps": doc.deps,
        "outs": doc.outs,
        "params": params,
        "other_params": doc.other_params,
    })
}

/// Numbers for a table: integers whole, very large or small values in scientific notation.
fn fmt(x: Option<f64>) -> String {
    match x {
        None => "-".into(),
        Some(v) if v.fract() == 0.0 && v.abs() < 1e12 => format!("{v:.0}"),
        Some(v) if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e7) => format!("{v:.4e}"),
        Some(v) => format!("{v:.6}"),
    }
}

pub fn inspection(info: &Inspection, as_json: bool) {
    if as_json {
        println!("{}", info.to_json());
        return;
    }
    println!("{}: {} rows", info.path, info.rows);
    match (&info.table, &info.validation) {
        (Some(t), Some(Ok(()))) => println!("table: {t} (valid)"),
        (Some(t), Some(Err(e))) => println!("table: {t} — INVALID: {e}"),
        (Some(t), None) => println!("table: {t} (unknown kind)"),
        _ => {}
    }
    println!("\ncolumns:");
    let width = info.columns.iter().map(|c| c.name.chars().count()).max().unwrap_or(0);
    for c in &info.columns {
        let names = c
            .element_names
            .as_ref()
            .map(|n| format!("  names: [{}]", n.join(", ")))
            .unwrap_or_default();
        println!(
            "  {:<width$} {}{}{}",
            c.name,
            c.ty,
            if c.nullable { "" } else { " not null" },
            names
        );
    }
    if !info.metadata.is_empty() {
        println!("\nmetadata:");
        for (k, v) in &info.metadata {
            let v = if v.len() > 100 {
                format!(
                    "{}…",
                    &v[..v.char_indices().nth(100).map(|(i, _)| i).unwrap_or(v.len())]
                )
            } else {
                v.clone()
            };
            println!("  {k} = {v}");
        }
    }
    if !info.stats.is_empty() {
        println!("\nstatistics:");
        let q: Vec<&str> = QUANTILES.iter().map(|q| q.0).collect();
        let mut rows = vec![["column", "count", "min", "max", "mean", "std", q[2]]
            .map(String::from)
            .to_vec()];
        for s in &info.stats {
            let name = match &s.element_name {
                Some(n) => format!("{}[{}]", s.column, n),
                None if s.element > 0
                    || info
                        .columns
                        .iter()
                        .any(|c| c.name == s.column && c.ty.starts_with("fixed")) =>
                {
                    format!("{}[{}]", s.column, s.element)
                }
                None => s.column.clone(),
            };
            rows.push(vec![
                name,
                s.count.to_string(),
                fmt(s.min),
                fmt(s.max),
                fmt(s.mean),
                fmt(s.std),
                fmt(s.quantiles[2]),
            ]);
        }
        // The first column left-aligned, the numbers right-aligned.
        for line in aligned(&rows, &[false, true, true, true, true, true, true], "  ") {
            println!("  {line}");
        }
    }
    if !info.head.is_empty() {
        println!("\nfirst {} rows:", info.head.len());
        // Cells are cut for the terminal; --json has them whole.
        let cut = |v: &String| {
            if v.chars().count() > 48 {
                format!("{}…", v.chars().take(47).collect::<String>())
            } else {
                v.clone()
            }
        };
        let mut rows = vec![info.head_columns.clone()];
        rows.extend(info.head.iter().map(|row| row.iter().map(cut).collect()));
        for line in aligned(&rows, &[], " | ") {
            println!("  {line}");
        }
    }
}

/// Rows of cells as lines whose columns line up, each as wide as its widest cell (counted in
/// characters), joined by `sep` (`right[k]`: column k right-aligned). Trailing spaces are
/// trimmed.
fn aligned(rows: &[Vec<String>], right: &[bool], sep: &str) -> Vec<String> {
    let columns = rows.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..columns)
        .map(|k| {
            rows.iter()
                .filter_map(|r| r.get(k))
                .map(|c| c.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    rows.iter()
        .map(|r| {
            let cells: Vec<String> = r
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let pad = " ".repeat(widths[k].saturating_sub(c.chars().count()));
                    if right.get(k).copied().unwrap_or(false) {
                        format!("{pad}{c}")
                    } else {
                        format!("{c}{pad}")
                    }
                })
                .collect();
            cells.join(sep).trim_end().to_string()
        })
        .collect()
}

/// A progress bar over bytes, drawn only when `show` (stderr is a terminal and output is for people).
/// A bar counting items (`unit`: "episodes").
pub fn count_bar(total: u64, unit: &str, show: bool) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(total),
        if show {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    let template = format!("{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{eta}} left)");
    bar.set_style(
        ProgressStyle::with_template(&template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

pub fn worlds(worlds: &[&dyn lfdpipe_sim::synth::World]) {
    let width = worlds.iter().map(|w| w.name().len()).max().unwrap_or(0);
    for w in worlds {
        println!("{:<width$}  {}", w.name(), w.summary());
    }
}

pub fn synth(s: &lfdpipe_sim::synth::SynthSummary, as_json: bool, quiet: bool) {
    if as_json {
        println!(
            "{}",
            json!({
                "world": s.world, "format": s.format.name(), "episodes": s.episodes,
                "files": s.recordings.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
                "map": s.map.display().to_string(), "messages": s.messages, "bytes": s.bytes, "seconds": s.seconds,
            })
        );
        return;
    }
    if quiet {
        return;
    }
    let dir = s.map.parent().unwrap_or(Path::new("."));
    println!(
        "wrote {} {} recording(s) of {} ({} messages, {:.1} MB) and {} in {:.2} s",
        s.episodes,
        s.format.name(),
        s.world,
        s.messages,
        s.bytes as f64 / 1e6,
        s.map.display(),
        s.seconds
    );
    let pattern = match s.format {
        lfdpipe_formats::WriteFormat::Mcap => "*.mcap",
        lfdpipe_formats::WriteFormat::Ros1 => "*.bag",
        _ => "*/",
    };
    println!(
        "next: lfdpipe ingest {}/{pattern} --map {} --out frames/",
        dir.display(),
        s.map.display()
    );
}

pub fn byte_bar(total: u64, show: bool) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(total),
        if show {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {bytes}/{total_bytes} ({bytes_per_sec}) {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

fn time_json(t: Option<i64>) -> serde_json::Value {
    t.map(|v| json!(v)).unwrap_or(serde_json::Value::Null)
}

/// Nanoseconds since the epoch as seconds with 3 decimals (UTC), for people.
fn time_text(t: Option<i64>) -> String {
    t.map(|v| format!("{:.3}", v as f64 / 1e9))
        .unwrap_or_else(|| "-".into())
}

pub fn ingest(summaries: &[RecordingSummary], out: &Path, as_json: bool, quiet: bool) {
    if as_json {
        let recs: Vec<serde_json::Value> = summaries
            .iter()
            .map(|s| {
                json!({
                    "recording": s.recording, "blake3": s.blake3, "format": s.format,
                    "messages": s.report.messages, "skipped": s.skipped.iter().chain(&s.report.skipped).collect::<Vec<_>>(),
                    "topics": s.topics.iter().map(|t| json!({
                        "topic": t.topic, "type": t.type_name, "encoding": t.encoding, "count": t.count,
                        "first_log_time": time_json(t.first_log_time), "last_log_time": time_json(t.last_log_time),
                        "path": t.path, "definition": t.definition, "decode_errors": t.decode_errors,
                        "kept": t.kept.name(), "reason": t.reason,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        println!(
            "{}",
            json!({ "out": out.display().to_string(), "inventory": out.join("inventory.parquet").display().to_string(), "recordings": recs })
        );
        return;
    }
    for s in summaries {
        for w in s.report.skipped.iter().chain(&s.skipped) {
            eprintln!("warning: {w}");
        }
    }
    if quiet {
        return;
    }
    for s in summaries {
        println!("{} ({}): {} messages", s.recording, s.format, s.report.messages);
        for t in &s.topics {
            let note = match (t.kept, t.definition) {
                (lfdpipe_ingest::Kept::Raw, _) => " (raw: payload bytes)",
                (_, "bundled") => " (bundled definition)",
                _ => "",
            };
            match &t.path {
                Some(path) => println!("  {:<28} {:<36} {:>8}  → {path}{note}", t.topic, t.type_name, t.count),
                None => println!(
                    "  {:<28} {:<36} {:>8}  skipped ({} message(s) not written)",
                    t.topic, t.type_name, t.count, t.decode_errors
                ),
            }
        }
    }
    println!("inventory: {}", out.join("inventory.parquet").display());
}

pub fn trajectories(s: &lfdpipe_ingest::TrajectorySummary, as_json: bool, quiet: bool) {
    if as_json {
        println!(
            "{}",
            serde_json::to_string(s).unwrap_or_else(|e| json!({"error": e.to_string()}).to_string())
        );
        return;
    }
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    if quiet {
        return;
    }
    println!(
        "{} episode(s), {} frame(s) at {} fps from {} recording(s) ({} alignment on {}, max staleness {} s)",
        s.episodes, s.frames, s.fps, s.recordings, s.align, s.clock, s.max_staleness_s
    );
    println!(
        "labels: {} success, {} failure, {} unknown",
        s.labels.success, s.labels.failure, s.labels.unknown
    );
    if s.dropped_frames > 0 {
        println!("dropped {} frame(s) with a stale topic:", s.dropped_frames);
    }
    for t in &s.topics {
        let gaps = if t.gaps > 0 {
            format!(", {} gap(s), longest {:.3} s", t.gaps, t.longest_gap_s)
        } else {
            String::new()
        };
        println!(
            "  {:<28} {:>9} samples, {:>7} frame(s) stale{}",
            t.topic, t.samples, t.dropped_frames, gaps
        );
    }
    println!("frames:   {}", s.frames_path.display());
    println!("episodes: {}", s.episodes_path.display());
}

/// A time as ISO 8601 UTC for `--json` (null when there is none), beside its integer.
fn iso_json(t: Option<i64>) -> serde_json::Value {
    t.map(|v| json!(lfdpipe_table::iso8601_utc(v)))
        .unwrap_or(serde_json::Value::Null)
}

pub fn recording(info: &RecordingInfo, as_json: bool) {
    if as_json {
        println!(
            "{}",
            json!({
                "path": info.path, "format": info.format, "bytes": info.bytes, "messages": info.messages,
                "first_log_time": time_json(info.first_log_time), "last_log_time": time_json(info.last_log_time),
                "first_log_time_iso": iso_json(info.first_log_time), "last_log_time_iso": iso_json(info.last_log_time),
                "from_index": info.from_index, "problems": info.problems,
                "topics": info.topics.iter().map(|t| json!({
                    "topic": t.topic, "type": t.type_name, "encoding": t.encoding, "count": t.count,
                    "first_log_time": time_json(t.first_log_time), "last_log_time": time_json(t.last_log_time),
                    "first_log_time_iso": iso_json(t.first_log_time), "last_log_time_iso": iso_json(t.last_log_time),
                })).collect::<Vec<_>>(),
            })
        );
        return;
    }
    let span = match (info.first_log_time, info.last_log_time) {
        (Some(a), Some(b)) => format!(
            ", {:.3} s from {} to {} (Unix time {} to {})",
            (b - a) as f64 / 1e9,
            lfdpipe_table::iso8601_utc(a),
            lfdpipe_table::iso8601_utc(b),
            time_text(Some(a)),
            time_text(Some(b))
        ),
        _ => String::new(),
    };
    println!(
        "{} ({}, {} bytes): {} messages{span}",
        info.path, info.format, info.bytes, info.messages
    );
    if info.from_index {
        println!("(from the MCAP summary index)");
    }
    let mut rows = vec![["topic", "type", "encoding", "count"].map(String::from).to_vec()];
    for t in &info.topics {
        rows.push(vec![
            t.topic.clone(),
            t.type_name.clone(),
            t.encoding.clone(),
            t.count.to_string(),
        ]);
    }
    for line in aligned(&rows, &[false, false, false, true], "  ") {
        println!("  {line}");
    }
    for p in &info.problems {
        println!("warning: {p}");
    }
}

/// `lfdpipe predict`: what was predicted, and the scores against the dataset's actions.
pub fn predict(p: &crate::stages::predict::Predicted, model_dir: &Path, dataset: &Path, as_json: bool, quiet: bool) {
    use crate::stages::predict::Predicted;
    match p {
        Predicted::Bc(s) => predict_bc(s, model_dir, dataset, as_json, quiet),
        Predicted::Taco(s) => predict_taco(s, model_dir, dataset, as_json, quiet),
        Predicted::Irl(s) => predict_irl(s, model_dir, dataset, as_json, quiet),
    }
}

fn predict_irl(
    s: &crate::stages::predict_irl::IrlSummary,
    model_dir: &Path,
    dataset: &Path,
    as_json: bool,
    quiet: bool,
) {
    if as_json {
        println!(
            "{}",
            json!({
                "model": "irl", "model_dir": model_dir.display().to_string(), "dataset": dataset.display().to_string(),
                "out": s.out.display().to_string(), "episodes": s.episodes, "frames": s.frames, "horizon": s.horizon,
                "log_likelihood": s.mean_log_likelihood, "uniform_log_likelihood": s.uniform_log_likelihood,
                "accuracy": s.accuracy, "impossible_frames": s.impossible,
                "predictions": s.out.join("predictions.parquet").display().to_string(),
            })
        );
        return;
    }
    if quiet {
        return;
    }
    let ll = s.mean_log_likelihood.map_or("none".to_string(), |v| format!("{v:.4}"));
    println!(
        "{}: IRL policy (horizon {}) on {} episodes, {} frames: mean ln π(a|s) {ll} per frame (uniform {:.4}), most probable action taken in {:.1}% of frames{}",
        s.out.display(),
        s.horizon,
        s.episodes,
        s.frames,
        s.uniform_log_likelihood,
        100.0 * s.accuracy,
        if s.impossible > 0 { format!(", {} frame(s) with an action the policy never takes", s.impossible) } else { String::new() }
    );
}

fn predict_taco(s: &crate::stages::predict::TacoSummary, model_dir: &Path, dataset: &Path, as_json: bool, quiet: bool) {
    let o = &s.offline;
    let b = o.truth.map(|t| t.boundaries);
    if as_json {
        let subtasks: Vec<serde_json::Value> = s
            .subtasks
            .iter()
            .enumerate()
            .map(|(k, name)| json!({"subtask": name, "frames": o.subtasks[k].frames, "action_mse": o.action_mse(k)}))
            .collect();
        println!(
            "{}",
            json!({
                "model": "taco", "method": s.method, "decode": s.decode,
                "model_dir": model_dir.display().to_string(), "dataset": dataset.display().to_string(),
                "out": s.out.display().to_string(), "episodes": o.episodes, "frames": o.frames,
                "segments": s.out.join("segments.parquet").display().to_string(),
                "ground_truth": o.truth.is_some(),
                "metrics": {
                    "log_likelihood_per_frame": o.log_likelihood_per_frame(),
                    "action_mse": o.overall_action_mse(),
                    "alignment_acc": o.alignment_accuracy(),
                    "stop_precision": b.and_then(|b| b.precision()),
                    "stop_recall": b.and_then(|b| b.recall()),
                    "stop_f1": b.and_then(|b| b.f1()),
                    "boundaries_predicted": o.predicted_boundaries,
                    "boundaries_true": b.map(|b| b.truth),
                    "boundaries_matched": b.map(|b| b.matched),
                },
                "subtasks": subtasks,
            })
        );
        return;
    }
    if quiet {
        return;
    }
    println!(
        "segmented {} frame(s) of {} episode(s) with the {} model ({} decoding) → {}",
        o.frames,
        o.episodes,
        s.method,
        s.decode,
        s.out.join("segments.parquet").display()
    );
    println!(
        "  log-likelihood {:.4} per frame, action MSE {:.6}",
        o.log_likelihood_per_frame(),
        o.overall_action_mse()
    );
    let ratio = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    match (o.alignment_accuracy(), b) {
        (Some(acc), Some(b)) => println!(
            "  alignment accuracy {acc:.4}; STOP precision {} recall {} F1 {} ({} of {} decoded boundaries within ±1 frame of the {} true)",
            ratio(b.precision()),
            ratio(b.recall()),
            ratio(b.f1()),
            b.matched,
            b.predicted,
            b.truth
        ),
        _ => println!("  no ground truth (the frames have no subtask_index): alignment accuracy and STOP precision/recall not measured"),
    }
    for (k, name) in s.subtasks.iter().enumerate() {
        println!(
            "  {name:<12} {:>6} frame(s)  action MSE {}",
            o.subtasks[k].frames,
            o.action_mse(k).map_or("-".to_string(), |v| format!("{v:.6}"))
        );
    }
}

fn predict_bc(
    s: &crate::stages::predict::PredictSummary,
    model_dir: &Path,
    dataset: &Path,
    as_json: bool,
    quiet: bool,
) {
    let element = |e: &str| -> String {
        e.parse::<usize>()
            .ok()
            .and_then(|j| s.action_names.get(j).cloned())
            .unwrap_or_else(|| e.to_string())
    };
    if as_json {
        let metrics: Vec<serde_json::Value> = s
            .scores
            .iter()
            .map(|r| {
                json!({"split": r.split, "element": element(&r.element), "mse": r.score.mse, "mae": r.score.mae,
                       "r2": r.score.r2, "frames": r.score.rows})
            })
            .collect();
        println!(
            "{}",
            json!({
                "model": s.model, "model_dir": model_dir.display().to_string(),
                "dataset": dataset.display().to_string(), "out": s.out.display().to_string(),
                "episodes": s.episodes, "frames": s.frames,
                "predictions": s.out.join("predictions.parquet").display().to_string(),
                "metrics": metrics,
            })
        );
        return;
    }
    if quiet {
        return;
    }
    println!(
        "predicted {} frame(s) of {} episode(s) with the {} model → {}",
        s.frames,
        s.episodes,
        s.model,
        s.out.join("predictions.parquet").display()
    );
    for r in &s.scores {
        let r2 = r.score.r2.map_or("-".to_string(), |v| format!("{v:.4}"));
        println!(
            "  {:<12} MSE {:.6}  MAE {:.6}  R² {r2}",
            element(&r.element),
            r.score.mse,
            r.score.mae
        );
    }
}

/// What `lfdpipe export lerobot` wrote.
pub fn lerobot_export(r: &lfdpipe_table::lerobot::export::ExportReport, out: &Path, as_json: bool, quiet: bool) {
    if as_json {
        println!(
            "{}",
            json!({
                "out": out.display().to_string(), "episodes": r.episodes, "frames": r.frames, "tasks": r.tasks,
                "split": r.split.iter().map(|(e, n)| json!({"source_episode": e, "episodes": n})).collect::<Vec<_>>(),
                "skipped": r.skipped.iter().map(|(c, why)| json!({"column": c, "why": why})).collect::<Vec<_>>(),
                "data_files": r.data_files, "features": r.features,
            })
        );
        return;
    }
    if quiet {
        return;
    }
    println!(
        "{}: LeRobot v3.0 dataset, {} episodes, {} frames, {} task(s), {} data file(s)",
        out.display(),
        r.episodes,
        r.frames,
        r.tasks.len(),
        r.data_files
    );
    println!("  features: {}", r.features.join(", "));
    for (e, n) in &r.split {
        println!("  episode {e} had holes in its frames: exported as {n} episodes");
    }
    for (c, why) in &r.skipped {
        eprintln!("  note: column `{c}` not exported: {why}");
    }
}

/// A LeRobot dataset, as `lfdpipe inspect DIR` shows it.
pub fn lerobot_dataset(s: &lfdpipe_table::lerobot::Summary, dir: &Path, as_json: bool) {
    if as_json {
        let features: Vec<serde_json::Value> = s
            .features
            .iter()
            .map(|(n, d, sh)| json!({"name": n, "dtype": d, "shape": sh}))
            .collect();
        println!(
            "{}",
            json!({"path": dir.display().to_string(), "format": "lerobot", "codebase_version": s.codebase_version,
                   "robot_type": s.robot_type, "fps": s.fps, "episodes": s.episodes, "frames": s.frames,
                   "tasks": s.tasks, "features": features})
        );
        return;
    }
    println!(
        "{}: LeRobot {} dataset ({}), {} fps, {} episodes, {} frames",
        dir.display(),
        s.codebase_version,
        s.robot_type.as_deref().unwrap_or("robot type not given"),
        s.fps,
        s.episodes,
        s.frames
    );
    println!("  tasks: {}", s.tasks.join(" | "));
    for (name, dtype, shape) in &s.features {
        println!("  {name:<24} {dtype:<8} {shape:?}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `lfdpipe kinds KIND` shows every declared param with its type, default and meaning, and
    /// the kind's deps and outs; `--json` has the same params, defaults as values.
    #[test]
    fn a_kind_shows_each_param_its_deps_and_outs() {
        let registry = crate::stages::registry();
        for stage in registry.kinds() {
            let text = kind_text(stage);
            let doc = stage.doc();
            assert!(text.contains(doc.deps) && text.contains(doc.outs), "{text}");
            for p in stage.params() {
                let line = format!(
                    "  {}: {}, {}\n      {}\n",
                    p.name,
                    p.ty.name(),
                    default_text(p.default),
                    p.meaning
                );
                assert!(text.contains(&line), "{}: no {line:?} in\n{text}", stage.kind());
            }
            let v = kind_json(stage);
            let names: Vec<&str> = v["params"]
                .as_array()
                .map(|a| a.iter().filter_map(|p| p["name"].as_str()).collect())
                .unwrap_or_default();
            assert_eq!(names, stage.params().iter().map(|p| p.name).collect::<Vec<_>>());
            for (p, j) in stage.params().iter().zip(v["params"].as_array().into_iter().flatten()) {
                let is_value = matches!(p.default, ParamDefault::Value(_));
                assert_eq!(!j["default"].is_null(), is_value, "{}.{}: {j}", stage.kind(), p.name);
            }
        }
        let mdp = kind_text(registry.get("mdp").expect("mdp"));
        assert!(mdp.starts_with("mdp (version 1): a tabular MDP"), "{mdp}");
        assert!(mdp.contains("  prior: number, default 0\n"), "{mdp}");
        assert!(mdp.contains("  world: string, optional\n"), "{mdp}");
        let command = kind_text(registry.get("command").expect("command"));
        assert!(
            command.contains("cmd:  required") && command.contains("other params: any"),
            "{command}"
        );
    }
}
