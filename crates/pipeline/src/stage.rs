//! The `Stage` trait that every stage kind implements, and the registry of kinds.

use super::spec::StageSpec;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A stage's failure, in words a user can act on.
#[derive(Debug, Clone)]
pub struct StageError(pub String);

impl std::fmt::Display for StageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for StageError {}

impl From<String> for StageError {
    fn from(s: String) -> Self {
        StageError(s)
    }
}

impl From<&str> for StageError {
    fn from(s: &str) -> Self {
        StageError(s.to_string())
    }
}

/// Progress of long work inside a stage; shown as a bar when the output is a terminal.
pub trait Progress: Sync {
    fn set_total(&self, total: u64);
    fn advance(&self, by: u64);
    fn message(&self, msg: &str);
}

/// A progress sink that shows nothing.
pub struct NoProgress;

impl Progress for NoProgress {
    fn set_total(&self, _: u64) {}
    fn advance(&self, _: u64) {}
    fn message(&self, _: &str) {}
}

/// What a stage gets to do its work. Paths are absolute.
pub struct StageContext<'a> {
    pub name: &'a str,
    /// The pipeline's directory: commands run here.
    pub dir: &'a Path,
    pub params: &'a toml::Table,
    /// The command with `${param}`s substituted (stages that take one).
    pub cmd: Option<&'a str>,
    /// Every input file, expanded from the declared deps, sorted.
    pub inputs: &'a [PathBuf],
    /// The declared deps, as absolute paths (globs unexpanded).
    pub deps: &'a [PathBuf],
    /// The declared outs; their parent directories exist and the outs themselves do not.
    pub outs: &'a [PathBuf],
    /// A file for the stage's log (command output and the like).
    pub log: &'a Path,
    pub progress: &'a dyn Progress,
}

/// A stage kind. Adding one = a file in `stages/` and a line in its registry.
pub trait Stage: Send + Sync {
    /// The name used as `kind = "…"`.
    fn kind(&self) -> &'static str;
    /// Bump when the outputs for the same inputs change: it is part of the cache key.
    fn version(&self) -> u32;
    /// One line for `lfdpipe kinds` and error messages.
    fn summary(&self) -> &'static str;
    /// Whether the stage takes a `cmd`.
    fn takes_cmd(&self) -> bool {
        false
    }
    /// Check the declaration (params, outs) before anything runs.
    fn check(&self, _spec: &StageSpec) -> Result<(), String> {
        Ok(())
    }
    fn run(&self, ctx: &StageContext) -> Result<(), StageError>;
}

/// The stage kinds a pipeline may use.
#[derive(Default)]
pub struct Registry {
    kinds: BTreeMap<&'static str, Box<dyn Stage>>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn register(&mut self, stage: Box<dyn Stage>) {
        self.kinds.insert(stage.kind(), stage);
    }

    pub fn get(&self, kind: &str) -> Option<&dyn Stage> {
        self.kinds.get(kind).map(|b| b.as_ref())
    }

    pub fn kinds(&self) -> impl Iterator<Item = &dyn Stage> {
        self.kinds.values().map(|b| b.as_ref())
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.keys().copied().collect()
    }
}
