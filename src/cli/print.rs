//! Rendering results for people (text) and machines (`--json`).

use crate::pipeline::runner::{RunReport, StageReport, Status};
use crate::pipeline::Registry;
use crate::table::inspect::Inspection;
use crate::table::stats::QUANTILES;
use serde_json::json;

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

pub fn kinds(registry: &Registry) {
    for k in registry.kinds() {
        println!("{:<10} v{}  {}", k.kind(), k.version(), k.summary());
    }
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
    for c in &info.columns {
        let names = c
            .element_names
            .as_ref()
            .map(|n| format!("  names: [{}]", n.join(", ")))
            .unwrap_or_default();
        println!(
            "  {:<24} {}{}{}",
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
        println!(
            "  {:<28} {:>8} {:>12} {:>12} {:>12} {:>12} {:>12}",
            "column", "count", "min", "max", "mean", "std", q[2]
        );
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
            println!(
                "  {:<28} {:>8} {:>12} {:>12} {:>12} {:>12} {:>12}",
                name,
                s.count,
                fmt(s.min),
                fmt(s.max),
                fmt(s.mean),
                fmt(s.std),
                fmt(s.quantiles[2])
            );
        }
    }
    if !info.head.is_empty() {
        println!("\nfirst {} rows:", info.head.len());
        println!("  {}", info.head_columns.join(" | "));
        for row in &info.head {
            println!("  {}", row.join(" | "));
        }
    }
}
