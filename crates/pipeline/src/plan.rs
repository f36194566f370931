//! The engine shared by `status`, `--dry-run` and `run`: resolving a stage's inputs into its
//! key, reading and writing workspace state, and checking or restoring outputs.

use super::digest::Digest;
use super::key::{explain, DepDigest, KeyInputs, StageState};
use super::resolve::{resolve, Known};
use super::spec::{absolute, substitute, PipelineSpec, StageSpec};
use super::statcache::StatCache;
use super::store::{ActionRecord, RestoreError, Store};
use super::{PipelineError, Registry};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

/// Where a pipeline keeps its cache and workspace state. It holds its own copy of the spec
/// and the registry (which shares the kinds), so that stage threads may outlive a run that
/// was interrupted.
pub struct Engine {
    pub spec: PipelineSpec,
    pub registry: Registry,
    pub store: Store,
    pub stat: StatCache,
    /// Outputs known so far (this run's, or upstream records' when planning).
    pub known: Mutex<Known>,
    state_dir: PathBuf,
    pub log_dir: PathBuf,
}

/// A stage's inputs, resolved.
pub struct Prepared {
    // What the key was computed from, kept beside it for `status --json` to come (read by none yet).
    #[allow(dead_code)]
    pub inputs: KeyInputs,
    pub key: String,
    pub state: StageState,
    pub cmd: Option<String>,
    /// Every input file, absolute.
    pub input_files: Vec<PathBuf>,
}

/// The workspace's outputs compared with a record.
pub enum OutsCheck {
    /// Every output is present with the recorded content.
    Present,
    /// These outputs (pipeline-relative) are missing or modified.
    Differ(Vec<String>),
}

/// The default cache directory of a pipeline: `.lfdpipe/cache` beside the pipeline file.
pub fn default_cache_dir(spec: &PipelineSpec) -> PathBuf {
    spec.dir.join(".lfdpipe").join("cache")
}

impl Engine {
    pub fn open(spec: &PipelineSpec, registry: &Registry, cache_dir: Option<&Path>) -> Result<Self, PipelineError> {
        let cache_dir = cache_dir
            .map(|c| c.to_path_buf())
            .unwrap_or_else(|| default_cache_dir(spec));
        let store = Store::open(&cache_dir).map_err(|e| PipelineError::io(&cache_dir, e))?;
        let stat = StatCache::load(Some(store.stat_cache_file()));
        let file_name = spec
            .file
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_else(|| "pipeline".into());
        let state_dir = spec.dir.join(".lfdpipe").join("state").join(&file_name);
        let log_dir = spec.dir.join(".lfdpipe").join("logs");
        Ok(Engine {
            spec: spec.clone(),
            registry: registry.clone(),
            store,
            stat,
            known: Mutex::default(),
            state_dir,
            log_dir,
        })
    }

    pub fn stage(&self, i: usize) -> &StageSpec {
        &self.spec.stages[i]
    }

    fn stage_err(&self, st: &StageSpec, message: String) -> PipelineError {
        PipelineError::Stage {
            file: self.spec.file.clone(),
            line: st.line,
            stage: st.name.clone(),
            message,
        }
    }

    /// Resolve a stage's deps and compute its key.
    pub fn prepare(&self, i: usize) -> Result<Prepared, PipelineError> {
        let st = self.stage(i);
        let kind = self
            .registry
            .get(&st.kind)
            .ok_or_else(|| self.stage_err(st, format!("unknown kind `{}`", st.kind)))?;
        let cmd = match &st.cmd {
            Some(c) => Some(substitute(&c.value, &st.params).map_err(|m| self.stage_err(st, m))?),
            None => None,
        };
        let known = self
            .known
            .lock()
            .map_err(|_| PipelineError::Invalid("internal: known-outputs lock poisoned".into()))?
            .clone();
        let mut deps = Vec::new();
        let mut files = BTreeMap::new();
        let mut input_files = Vec::new();
        for d in &st.deps {
            let r = resolve(&self.spec.dir, &d.value, &known, &self.stat)
                .map_err(|e| self.stage_err(st, format!("cannot read dep `{}`: {e}", d.value)))?;
            for (path, digest, _) in &r.files {
                files.insert(path.clone(), *digest);
                input_files.push(absolute(&self.spec.dir, path));
            }
            deps.push(DepDigest {
                dep: d.value.clone(),
                digest: r.digest,
            });
        }
        input_files.sort();
        input_files.dedup();
        let outs = st.outs.iter().map(|o| o.value.clone()).collect();
        let inputs = KeyInputs::new(&st.kind, kind.version(), &st.params, cmd.clone(), outs, deps);
        let key = inputs.key();
        let state = StageState {
            key: key.clone(),
            inputs: inputs.clone(),
            files,
        };
        Ok(Prepared {
            inputs,
            key,
            state,
            cmd,
            input_files,
        })
    }

    fn state_path(&self, stage: &str) -> PathBuf {
        self.state_dir.join(format!("{stage}.json"))
    }

    pub fn last_state(&self, stage: &str) -> Option<StageState> {
        fs::read(self.state_path(stage))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
    }

    /// Remember what the workspace now holds for `stage` (only to explain staleness later).
    /// The key is kept in a small file of its own beside the state, so that a no-op run
    /// compares keys without parsing every stage's list of input digests.
    pub fn save_state(&self, stage: &str, state: &StageState) {
        let key_path = self.state_path(stage).with_extension("key");
        if fs::read_to_string(&key_path).is_ok_and(|k| k == state.key) {
            return;
        }
        if let Ok(bytes) = serde_json::to_vec(state) {
            // Losing these files loses only the explanation of the next rerun, never data.
            if lfdpipe_fsx::write_atomic(self.state_path(stage), &bytes).is_ok() {
                let _ = lfdpipe_fsx::write_atomic(&key_path, state.key.as_bytes());
            }
        }
    }

    /// The log file of a stage.
    pub fn log_path(&self, stage: &str) -> PathBuf {
        self.log_dir.join(format!("{stage}.log"))
    }

    fn failure_path(&self, stage: &str) -> PathBuf {
        self.state_dir.join("failed").join(format!("{stage}.json"))
    }

    /// Remember that `stage` failed, for `status`.
    pub fn record_failure(&self, stage: &str, failure: &Failure) {
        if let Ok(bytes) = serde_json::to_vec_pretty(failure) {
            // Losing it loses only what `status` can say about the failure.
            let _ = lfdpipe_fsx::write_atomic(self.failure_path(stage), &bytes);
        }
    }

    /// Forget a failure of `stage` (it has since succeeded).
    pub fn clear_failure(&self, stage: &str) {
        let _ = fs::remove_file(self.failure_path(stage));
    }

    /// The last recorded failure of `stage`, if it has not succeeded since.
    pub fn last_failure(&self, stage: &str) -> Option<Failure> {
        fs::read(self.failure_path(stage))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
    }

    pub fn why_stale(&self, stage: &str, prepared: &Prepared) -> String {
        explain(self.last_state(stage).as_ref(), &prepared.state)
    }

    /// Make a record's outputs known to downstream stages.
    pub fn publish(&self, rec: &ActionRecord) {
        if let Ok(mut k) = self.known.lock() {
            for o in &rec.outs {
                for f in &o.files {
                    k.insert(join_rel(&o.path, &f.path), (f.digest, f.size));
                }
            }
        }
    }

    fn workspace_digest(&self, rel: &str) -> Option<Digest> {
        let abs = absolute(&self.spec.dir, rel);
        self.stat.digest(&abs).ok().map(|(d, _)| d)
    }

    /// Compare the workspace with a record's outputs.
    pub fn check_outs(&self, rec: &ActionRecord) -> OutsCheck {
        let mut differ = Vec::new();
        for o in &rec.outs {
            let abs = absolute(&self.spec.dir, &o.path);
            let ok = if o.is_dir {
                let mut present = Vec::new();
                let _ = collect_files(&abs, &abs, &mut present);
                present.sort();
                let mut expected: Vec<&str> = o.files.iter().map(|f| f.path.as_str()).collect();
                expected.sort();
                present.iter().map(|s| s.as_str()).eq(expected.iter().copied())
                    && o.files
                        .iter()
                        .all(|f| self.workspace_digest(&join_rel(&o.path, &f.path)) == Some(f.digest))
            } else {
                abs.is_file()
                    && o.files
                        .first()
                        .is_some_and(|f| self.workspace_digest(&o.path) == Some(f.digest))
            };
            if !ok {
                differ.push(o.path.clone());
            }
        }
        if differ.is_empty() {
            OutsCheck::Present
        } else {
            OutsCheck::Differ(differ)
        }
    }

    /// Put a record's outputs in the workspace, copying from the store what is missing or
    /// modified. Returns the outputs restored.
    pub fn restore_outs(&self, rec: &ActionRecord) -> Result<Vec<String>, RestoreError> {
        let OutsCheck::Differ(differ) = self.check_outs(rec) else {
            return Ok(vec![]);
        };
        for o in rec.outs.iter().filter(|o| differ.contains(&o.path)) {
            let abs = absolute(&self.spec.dir, &o.path);
            if o.is_dir {
                if abs.is_file() {
                    fs::remove_file(&abs).map_err(|e| RestoreError::Io(abs.clone(), e))?;
                }
                let mut present = Vec::new();
                let _ = collect_files(&abs, &abs, &mut present);
                for p in present.iter().filter(|p| !o.files.iter().any(|f| &f.path == *p)) {
                    let _ = fs::remove_file(abs.join(p));
                }
                fs::create_dir_all(&abs).map_err(|e| RestoreError::Io(abs.clone(), e))?;
                for f in &o.files {
                    let rel = join_rel(&o.path, &f.path);
                    if self.workspace_digest(&rel) != Some(f.digest) {
                        let dst = absolute(&self.spec.dir, &rel);
                        self.store.restore(&f.digest, &dst)?;
                        self.stat.record(&dst, f.digest);
                    }
                }
            } else if let Some(f) = o.files.first() {
                if abs.is_dir() {
                    fs::remove_dir_all(&abs).map_err(|e| RestoreError::Io(abs.clone(), e))?;
                }
                self.store.restore(&f.digest, &abs)?;
                self.stat.record(&abs, f.digest);
            }
        }
        Ok(differ)
    }
}

/// A stage's last failure, kept in `.lfdpipe/state/<pipeline>/failed/<stage>.json` until it
/// succeeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Failure {
    /// The stage's key when it failed (none when its inputs could not be read).
    pub key: Option<String>,
    /// When, in ISO 8601 UTC.
    pub at: String,
    /// Its log, relative to the pipeline's directory.
    pub log: String,
    /// Why, as the run reported it.
    pub reason: String,
}

/// A time as ISO 8601 UTC to the second: `2024-05-01T12:34:56Z`.
pub fn iso8601_utc(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    lfdpipe_fsx::iso8601_utc(i64::try_from(secs).unwrap_or(i64::MAX).saturating_mul(1_000_000_000))
}

/// `out` joined with a file path inside it ("" is the out itself).
pub fn join_rel(out: &str, inner: &str) -> String {
    if inner.is_empty() {
        out.to_string()
    } else {
        format!("{out}/{inner}")
    }
}

/// Files under `dir`, relative to `root`.
pub fn collect_files(root: &Path, dir: &Path, out: &mut Vec<String>) -> std::io::Result<()> {
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let path = entry.path();
        if entry.file_type()?.is_dir() {
            collect_files(root, &path, out)?;
        } else if let Ok(rel) = path.strip_prefix(root) {
            out.push(rel.to_string_lossy().into_owned());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn times_are_iso8601_utc() {
        let at = |secs| iso8601_utc(UNIX_EPOCH + Duration::from_secs(secs));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_714_566_896), "2024-05-01T12:34:56Z");
        assert_eq!(at(4_102_444_799), "2099-12-31T23:59:59Z");
    }
}
