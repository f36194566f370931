//! `lfdpipe ingest`: many recordings, in parallel, into one output directory with an
//! inventory of every table written.

use super::export::{stage_recording, IngestOptions, RecordingSummary, Staged};
use super::IngestError;
use arrow::array::{ArrayRef, Int64Array, RecordBatch, StringArray, TimestampNanosecondArray};
use arrow::datatypes::Schema;
use lfdpipe_table::{tables, write_parquet};
use rayon::prelude::*;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One recording to ingest: its path and how the user wrote it.
#[derive(Debug, Clone)]
pub struct Input {
    pub path: PathBuf,
    pub display: String,
}

/// Expand inputs: globs, and directories that hold recordings (a ROS 2 bag folder is one
/// recording). Returns them in a stable order.
pub fn expand_inputs(given: &[String]) -> Result<Vec<Input>, IngestError> {
    let mut out = Vec::new();
    for g in given {
        let paths: Vec<PathBuf> = if g.contains(['*', '?', '[']) {
            let mut v: Vec<PathBuf> = glob::glob(g)
                .map_err(|e| IngestError::Input(format!("bad glob `{g}`: {e}")))?
                .flatten()
                .collect();
            v.sort();
            if v.is_empty() {
                return Err(IngestError::Input(format!("`{g}` matches no file")));
            }
            v
        } else {
            vec![PathBuf::from(g)]
        };
        for p in paths {
            if !p.exists() {
                return Err(IngestError::Io {
                    path: p,
                    source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
                });
            }
            if p.is_dir() && !lfdpipe_formats::is_bag_dir(&p) {
                let found = recordings_in(&p)?;
                if found.is_empty() {
                    return Err(IngestError::Input(format!(
                        "{}: no recordings in this folder or below it (lfdpipe reads .mcap and .bag \
                         files, ROS 2 bag folders with a metadata.yaml, and bare .db3 files)",
                        p.display()
                    )));
                }
                out.extend(found.into_iter().map(|r| Input {
                    display: r.display().to_string(),
                    path: r,
                }));
            } else {
                out.push(Input {
                    display: p.display().to_string(),
                    path: p,
                });
            }
        }
    }
    Ok(out)
}

/// Recordings under a directory: `.mcap`, `.bag` and bare `.db3` files and ROS 2 bag folders
/// (whose storage files are read through the folder, not again on their own).
fn recordings_in(dir: &Path) -> Result<Vec<PathBuf>, IngestError> {
    let mut found = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| IngestError::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if lfdpipe_formats::is_bag_dir(&p) {
                found.push(p);
            } else {
                found.extend(recordings_in(&p)?);
            }
        } else if p.extension().is_some_and(|x| x == "mcap" || x == "bag" || x == "db3")
            && !p.parent().is_some_and(lfdpipe_formats::is_bag_dir)
        {
            found.push(p);
        }
    }
    found.sort();
    Ok(found)
}

/// Names for each recording's folder in the output: the file stem (`run1.bag` → `run1`, which
/// pipelines rely on). Where two inputs share a stem (`tf_example.bag` and the bag folder
/// `tf_example/`), each is named by its whole file or folder name instead, so neither name
/// depends on the order the inputs came in; names still equal after that get `-2`, `-3`, ….
fn folder_names(inputs: &[Input]) -> Vec<String> {
    let name_of = |i: &Input, whole: bool| {
        let part = if whole {
            i.path.file_name()
        } else {
            i.path.file_stem().or_else(|| i.path.file_name())
        };
        let name = part
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "recording".into());
        super::export::topic_file_stem(&name)
    };
    let mut stems: HashMap<String, usize> = HashMap::new();
    for i in inputs {
        *stems.entry(name_of(i, false)).or_insert(0) += 1;
    }
    let mut seen: HashMap<String, usize> = HashMap::new();
    inputs
        .iter()
        .map(|i| {
            let stem = name_of(i, false);
            let stem = if stems[&stem] > 1 { name_of(i, true) } else { stem };
            let n = seen.entry(stem.clone()).or_insert(0);
            *n += 1;
            if *n == 1 {
                stem
            } else {
                format!("{stem}-{n}")
            }
        })
        .collect()
}

/// Ingest every input into `out`; then write `out/inventory.parquet`. Every recording is
/// written into a temporary folder first and moved into place only when all have succeeded
/// and every topic asked for (`opts.topics`) is in at least one of them; otherwise nothing of
/// the run is left in `out`.
pub fn ingest_all(
    inputs: &[Input],
    out: &Path,
    opts: &IngestOptions,
    jobs: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<RecordingSummary>, IngestError> {
    let existed = out.exists();
    std::fs::create_dir_all(out).map_err(|e| IngestError::Io {
        path: out.to_path_buf(),
        source: e,
    })?;
    let result = ingest_into(inputs, out, opts, jobs, progress);
    if result.is_err() && !existed {
        // The folder this run made, now empty again: gone too (remove_dir keeps a non-empty one).
        let _ = std::fs::remove_dir(out);
    }
    result
}

fn ingest_into(
    inputs: &[Input],
    out: &Path,
    opts: &IngestOptions,
    jobs: usize,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<RecordingSummary>, IngestError> {
    let names = folder_names(inputs);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
    // Progress from all recordings at once: sum of bytes and messages.
    let done: Vec<std::sync::Mutex<(u64, u64)>> = inputs.iter().map(|_| std::sync::Mutex::new((0, 0))).collect();
    let report = |k: usize, bytes: u64, msgs: u64| {
        if let Ok(mut d) = done[k].lock() {
            *d = (bytes, msgs);
        }
        let (b, m) = done
            .iter()
            .filter_map(|d| d.lock().ok().map(|d| *d))
            .fold((0, 0), |a, d| (a.0 + d.0, a.1 + d.1));
        progress(b, m);
    };
    let results: Vec<Result<(RecordingSummary, Staged), IngestError>> = pool.install(|| {
        inputs
            .par_iter()
            .enumerate()
            .map(|(k, i)| {
                if opts.interrupted.is_some_and(|stop| stop()) {
                    return Err(IngestError::Interrupted {
                        recording: i.path.clone(),
                    });
                }
                stage_recording(&i.path, &i.display, &names[k], out, opts, &|b, m| report(k, b, m))
            })
            .collect()
    });
    // On any error the staged folders are dropped, which removes them.
    let (summaries, staged): (Vec<_>, Vec<_>) = results.into_iter().collect::<Result<Vec<_>, _>>()?.into_iter().unzip();
    check_topics_found(&opts.topics, &summaries)?;
    for s in staged {
        s.commit()?;
    }
    write_inventory(&out.join("inventory.parquet"), &summaries)?;
    Ok(summaries)
}

/// A topic asked for that no recording has is a typo until shown otherwise: refuse, listing
/// the topics there are.
fn check_topics_found(asked: &[String], summaries: &[RecordingSummary]) -> Result<(), IngestError> {
    let there: BTreeSet<&str> = summaries
        .iter()
        .flat_map(|s| s.recording_topics.iter().map(String::as_str))
        .collect();
    let missing: Vec<&str> = asked
        .iter()
        .map(String::as_str)
        .filter(|t| !there.contains(t))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let listed: Vec<&str> = there.iter().copied().collect();
    Err(IngestError::Input(format!(
        "--topics: no recording has {}; the recordings' topics are: {}",
        missing.iter().map(|t| format!("`{t}`")).collect::<Vec<_>>().join(", "),
        if listed.is_empty() {
            "(none)".to_string()
        } else {
            listed.join(", ")
        }
    )))
}

pub fn write_inventory(path: &Path, summaries: &[RecordingSummary]) -> Result<(), IngestError> {
    let spec = tables::inventory();
    let schema = Arc::new(Schema::new(
        spec.columns
            .iter()
            .map(|c| spec.field(c.name, None).expect("declared"))
            .collect::<Vec<_>>(),
    ));
    let rows: Vec<(&RecordingSummary, &super::export::TopicSummary)> = summaries
        .iter()
        .flat_map(|s| s.topics.iter().map(move |t| (s, t)))
        .collect();
    let strs = |f: &dyn Fn(&(&RecordingSummary, &super::export::TopicSummary)) -> String| -> ArrayRef {
        Arc::new(rows.iter().map(|r| Some(f(r))).collect::<StringArray>())
    };
    let columns: Vec<ArrayRef> = vec![
        strs(&|(s, _)| s.recording.clone()),
        strs(&|(s, _)| s.blake3.clone()),
        strs(&|(_, t)| t.topic.clone()),
        strs(&|(_, t)| t.type_name.clone()),
        strs(&|(_, t)| t.encoding.clone()),
        Arc::new(rows.iter().map(|(_, t)| t.count as i64).collect::<Int64Array>()),
        Arc::new(
            rows.iter()
                .map(|(_, t)| t.first_log_time)
                .collect::<TimestampNanosecondArray>(),
        ),
        Arc::new(
            rows.iter()
                .map(|(_, t)| t.last_log_time)
                .collect::<TimestampNanosecondArray>(),
        ),
        Arc::new(rows.iter().map(|(_, t)| t.path.clone()).collect::<StringArray>()),
        strs(&|(_, t)| t.definition.to_string()),
        Arc::new(rows.iter().map(|(_, t)| t.decode_errors as i64).collect::<Int64Array>()),
        strs(&|(_, t)| t.kept.name().to_string()),
        Arc::new(rows.iter().map(|(_, t)| t.reason.clone()).collect::<StringArray>()),
    ];
    let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|source| IngestError::Arrow {
        what: format!("{}: the inventory's columns", path.display()),
        source,
    })?;
    write_parquet(
        path,
        schema,
        &[batch],
        &[("lfdpipe.table".into(), "\"inventory\"".into())],
    )
    .map_err(IngestError::from)
}

#[cfg(test)]
mod tests {
    use super::recordings_in;
    use std::fs;

    #[test]
    fn a_directory_gives_its_recordings_and_bag_folders_but_not_their_storage_files() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for f in ["a.mcap", "b.bag", "c.db3", "c.db3-wal", "notes.txt"] {
            fs::write(d.join(f), b"").unwrap();
        }
        fs::create_dir_all(d.join("bag")).unwrap();
        fs::write(d.join("bag/metadata.yaml"), b"").unwrap();
        fs::write(d.join("bag/bag_0.db3"), b"").unwrap();
        fs::create_dir_all(d.join("day2")).unwrap();
        fs::write(d.join("day2/run.mcap"), b"").unwrap();
        let found: Vec<String> = recordings_in(d)
            .unwrap()
            .iter()
            .map(|p| p.strip_prefix(d).unwrap().display().to_string())
            .collect();
        assert_eq!(found, ["a.mcap", "b.bag", "bag", "c.db3", "day2/run.mcap"]);
    }
}
