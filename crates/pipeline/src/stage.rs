//! The `Stage` trait that every stage kind implements, the registry of kinds, the error a stage
//! fails with, and the declaration of a kind's params.

use super::spec::StageSpec;
use std::collections::BTreeMap;
use std::error::Error;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A boxed cause: any error that can cross threads.
pub type BoxError = Box<dyn Error + Send + Sync + 'static>;

/// A stage's failure, in words a user can act on: the stage's own words and/or the error that
/// caused it, and what it concerns (a param, a file).
///
/// Display is `[FILE: ][param `NAME`: ]BODY`, where BODY is the stage's words, or the cause's
/// Display when there are none (a transparent wrapper: `caused_by(e)` displays exactly as `e`),
/// or `WORDS: CAUSE` when there are both. A context already in BODY is not printed again: a
/// file whose path BODY names (as a whole), a param whose name BODY gives in backticks.
///
/// Because the cause's text is part of Display, [`Error::source`] returns the cause's own source
/// (the next level down), so a printer of the chain shows each text once; the cause itself is
/// [`StageError::cause`], and [`StageError::downcast_ref`] finds it by type.
///
/// ```
/// use lfdpipe_pipeline::{StageError, StageResultExt};
/// let e = StageError::new("must be at least 1").with_param("runs");
/// assert_eq!(e.to_string(), "param `runs`: must be at least 1");
/// let e = StageError::new("param `runs` must be at least 1").with_param("runs");
/// assert_eq!(e.to_string(), "param `runs` must be at least 1");
/// let io: Result<(), _> = Err(std::io::Error::other("disk full"));
/// let e = io.in_file("out/a.parquet").unwrap_err();
/// assert_eq!(e.to_string(), "out/a.parquet: disk full");
/// assert!(e.downcast_ref::<std::io::Error>().is_some());
/// ```
#[derive(Debug)]
pub struct StageError {
    message: Option<String>,
    param: Option<String>,
    file: Option<PathBuf>,
    cause: Option<BoxError>,
    /// The stage's input or settings cannot work (see [`StageError::refusal`]).
    refused: bool,
}

impl StageError {
    /// A failure in the stage's own words.
    pub fn new(message: impl Into<String>) -> Self {
        StageError {
            message: Some(message.into()),
            param: None,
            file: None,
            cause: None,
            refused: false,
        }
    }

    /// A failure caused by `err`, displayed exactly as `err`. A `StageError` is taken as it is
    /// (not wrapped again).
    pub fn caused_by(err: impl Into<BoxError>) -> Self {
        match err.into().downcast::<StageError>() {
            Ok(e) => *e,
            Err(cause) => StageError {
                message: None,
                param: None,
                file: None,
                cause: Some(cause),
                refused: false,
            },
        }
    }

    /// Puts `words` in front of the body: `WORDS: BODY` (the context stays outside), e.g.
    /// `StageError::caused_by(io).context("cannot start `sh`")`.
    pub fn context(mut self, words: impl Into<String>) -> Self {
        let words = words.into();
        self.message = Some(match self.message.take() {
            Some(m) => format!("{words}: {m}"),
            None => words,
        });
        self
    }

    /// Says which param the failure concerns. A param already set (an inner context) is kept:
    /// the error is wrapped, `param `OUTER`: param `INNER`: …`.
    pub fn with_param(self, name: impl Into<String>) -> Self {
        let mut e = if self.param.is_some() { self.wrapped() } else { self };
        e.param = Some(name.into());
        e
    }

    /// Says which file the failure concerns. A file already set (an inner context) is kept: the
    /// error is wrapped, `OUTER: INNER: …`.
    pub fn with_file(self, path: impl AsRef<Path>) -> Self {
        let mut e = if self.file.is_some() { self.wrapped() } else { self };
        e.file = Some(path.as_ref().to_path_buf());
        e
    }

    /// Marks the failure as a refusal: what the stage was given cannot work (settings that
    /// disagree along a chain, data that lacks what a method needs), as opposed to the stage
    /// failing at its work. `lfdpipe run` exits 2 when every failed stage refused.
    pub fn refusal(mut self) -> Self {
        self.refused = true;
        self
    }

    /// Whether this failure, or one it wraps, is a refusal.
    pub fn is_refusal(&self) -> bool {
        self.refused
            || self
                .cause
                .as_deref()
                .and_then(|c| c.downcast_ref::<StageError>())
                .is_some_and(StageError::is_refusal)
    }

    /// The stage's own words, if any (without the context and the cause).
    pub fn message(&self) -> Option<&str> {
        self.message.as_deref()
    }

    /// The param the failure concerns (the outermost, if several).
    pub fn param(&self) -> Option<&str> {
        self.param.as_deref()
    }

    /// The file the failure concerns (the outermost, if several).
    pub fn file(&self) -> Option<&Path> {
        self.file.as_deref()
    }

    /// The error that caused this one.
    pub fn cause(&self) -> Option<&(dyn Error + Send + Sync + 'static)> {
        self.cause.as_deref()
    }

    /// The cause if it is an `E`, looking through wrapped `StageError`s.
    pub fn downcast_ref<E: Error + 'static>(&self) -> Option<&E> {
        let cause = self.cause.as_deref()?;
        if let Some(e) = cause.downcast_ref::<E>() {
            return Some(e);
        }
        cause
            .downcast_ref::<StageError>()
            .and_then(|inner| inner.downcast_ref::<E>())
    }

    /// `self` as the transparent cause of a new error without context.
    fn wrapped(self) -> Self {
        StageError {
            message: None,
            param: None,
            file: None,
            cause: Some(Box::new(self)),
            refused: false,
        }
    }

    /// The words and the cause, without the context.
    fn body(&self) -> String {
        match (&self.message, &self.cause) {
            (Some(m), Some(c)) => format!("{m}: {c}"),
            (Some(m), None) => m.clone(),
            (None, Some(c)) => c.to_string(),
            (None, None) => String::new(),
        }
    }
}

impl fmt::Display for StageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let body = self.body();
        if let Some(file) = &self.file {
            let path = file.display().to_string();
            if !mentions_path(&body, &path) {
                write!(f, "{path}: ")?;
            }
        }
        if let Some(name) = &self.param {
            if !body.contains(&format!("`{name}`")) {
                write!(f, "param `{name}`: ")?;
            }
        }
        f.write_str(&body)
    }
}

/// Whether `text` names `path` as a whole (not as part of a longer path or word).
fn mentions_path(text: &str, path: &str) -> bool {
    if path.is_empty() {
        return true;
    }
    let part_of_path = |c: char| c.is_alphanumeric() || matches!(c, '/' | '\\' | '_' | '-' | '.');
    text.match_indices(path).any(|(at, _)| {
        let before = text[..at].chars().next_back();
        let mut after = text[at + path.len()..].chars();
        let next = after.next();
        // A path may end a sentence: `… in out/a.parquet.`
        let next_is_dot_ending = next == Some('.') && !after.next().is_some_and(part_of_path);
        !before.is_some_and(part_of_path) && (!next.is_some_and(part_of_path) || next_is_dot_ending)
    })
}

impl Error for StageError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        // The cause's own text is in Display; its source is the next level down.
        self.cause.as_deref()?.source()
    }
}

impl From<String> for StageError {
    fn from(s: String) -> Self {
        StageError::new(s)
    }
}

impl From<&str> for StageError {
    fn from(s: &str) -> Self {
        StageError::new(s)
    }
}

/// `?` with a [`StageError`] that keeps the error as its cause, for any error type (a `String`
/// error becomes a cause displayed as the string).
pub trait StageResultExt<T> {
    /// The error as a [`StageError`] displayed exactly as it.
    fn stage_err(self) -> Result<T, StageError>;
    /// The error as a [`StageError`] about the file `path`: `PATH: ERROR` (the path once).
    fn in_file(self, path: impl AsRef<Path>) -> Result<T, StageError>;
    /// The error as a [`StageError`] about the param `name`: `param `NAME`: ERROR` (the name once).
    fn for_param(self, name: &str) -> Result<T, StageError>;
}

impl<T, E: Into<BoxError>> StageResultExt<T> for Result<T, E> {
    fn stage_err(self) -> Result<T, StageError> {
        self.map_err(StageError::caused_by)
    }
    fn in_file(self, path: impl AsRef<Path>) -> Result<T, StageError> {
        self.map_err(|e| StageError::caused_by(e).with_file(path))
    }
    fn for_param(self, name: &str) -> Result<T, StageError> {
        self.map_err(|e| StageError::caused_by(e).with_param(name))
    }
}

/// The TOML value a param takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    /// A non-negative integer.
    Int,
    /// A number (an integer is taken as one).
    Number,
    Bool,
    Text,
    /// A string or a list of strings.
    Texts,
    /// A list of strings.
    TextList,
    /// A non-negative integer or a list of them.
    Ints,
    /// A list of numbers.
    Numbers,
    /// A list of lists of numbers.
    NumberLists,
    /// A table.
    Table,
    /// Anything else, in words.
    Other(&'static str),
}

impl ParamType {
    /// How `lfdpipe kinds KIND` names the type.
    pub const fn name(self) -> &'static str {
        match self {
            ParamType::Int => "integer ≥ 0",
            ParamType::Number => "number",
            ParamType::Bool => "bool",
            ParamType::Text => "string",
            ParamType::Texts => "string or list of strings",
            ParamType::TextList => "list of strings",
            ParamType::Ints => "integer ≥ 0 or list of them",
            ParamType::Numbers => "list of numbers",
            ParamType::NumberLists => "list of number lists",
            ParamType::Table => "table",
            ParamType::Other(words) => words,
        }
    }
}

/// What a param is when the stage's params do not give it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamDefault {
    /// It must be given.
    Required,
    /// Unset: the meaning says what the stage does without it.
    Unset,
    /// This value, as TOML (`20`, `"filtered"`, `[100]`).
    Value(&'static str),
    /// A value in words: it depends on other params or on the data.
    Described(&'static str),
}

impl ParamDefault {
    /// A [`ParamDefault::Value`] as the TOML value it writes; `None` for the others.
    pub fn toml(&self) -> Option<toml::Value> {
        let ParamDefault::Value(text) = self else {
            return None;
        };
        let mut table: toml::Table = toml::from_str(&format!("v = {text}")).ok()?;
        table.remove("v")
    }
}

impl fmt::Display for ParamDefault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ParamDefault::Required => "required",
            ParamDefault::Unset => "none",
            ParamDefault::Value(v) | ParamDefault::Described(v) => v,
        })
    }
}

/// One param of a stage kind, declared once: the kind's params are checked against its
/// declarations (an unknown param is refused with the list of the declared ones) and
/// `lfdpipe kinds KIND` prints them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamDecl {
    pub name: &'static str,
    pub ty: ParamType,
    pub default: ParamDefault,
    /// One line: what it does, its unit or allowed values.
    pub meaning: &'static str,
}

impl ParamDecl {
    pub const fn new(name: &'static str, ty: ParamType, default: ParamDefault, meaning: &'static str) -> Self {
        ParamDecl {
            name,
            ty,
            default,
            meaning,
        }
    }
}

/// The error for a param that `decls` does not declare:
/// "unknown param `x`; the KIND stage takes `a`, `b`, …".
pub fn unknown_param(name: &str, kind: &str, decls: &[ParamDecl]) -> StageError {
    let known: Vec<String> = decls.iter().map(|d| format!("`{}`", d.name)).collect();
    StageError::new(format!(
        "unknown param `{name}`; the {kind} stage takes {}",
        known.join(", ")
    ))
    .with_param(name)
}

/// What a stage kind reads and writes, in words, for `lfdpipe kinds KIND`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KindDoc {
    /// What its deps must be.
    pub deps: &'static str,
    /// What its outs must be and what it writes there.
    pub outs: &'static str,
    /// Params besides the declared ones: `None` refuses them; `Some(words)` takes any, and says
    /// what they are for.
    pub other_params: Option<&'static str>,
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
    /// The params the kind takes, each declared once (name, type, default, meaning).
    fn params(&self) -> &'static [ParamDecl];
    /// What the kind's deps and outs are.
    fn doc(&self) -> KindDoc;
    /// Whether the stage takes a `cmd`.
    fn takes_cmd(&self) -> bool {
        false
    }
    /// Check the declaration (params, outs) before anything runs.
    fn check(&self, _spec: &StageSpec) -> Result<(), StageError> {
        Ok(())
    }
    fn run(&self, ctx: &StageContext) -> Result<(), StageError>;
}

/// The stage kinds a pipeline may use. Cloning shares the kinds.
#[derive(Default, Clone)]
pub struct Registry {
    kinds: BTreeMap<&'static str, Arc<dyn Stage>>,
}

impl Registry {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn register(&mut self, stage: Box<dyn Stage>) {
        self.kinds.insert(stage.kind(), Arc::from(stage));
    }

    pub fn get(&self, kind: &str) -> Option<&dyn Stage> {
        self.kinds.get(kind).map(|b| b.as_ref())
    }

    /// The kind, or an error naming the known ones: "unknown kind `x`; known kinds: a, b, …".
    pub fn lookup(&self, kind: &str) -> Result<&dyn Stage, String> {
        self.get(kind)
            .ok_or_else(|| format!("unknown kind `{kind}`; known kinds: {}", self.names().join(", ")))
    }

    pub fn kinds(&self) -> impl Iterator<Item = &dyn Stage> {
        self.kinds.values().map(|b| b.as_ref())
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.keys().copied().collect()
    }
}
