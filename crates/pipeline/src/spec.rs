//! Pipeline files (`pipelines/*.toml`): parsing with file:line errors, `--set` overrides and
//! `${param}` substitution.

use super::PipelineError;
use serde::Deserialize;
use std::path::{Component, Path, PathBuf};
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    kind: Spanned<String>,
    #[serde(default)]
    desc: Option<String>,
    #[serde(default)]
    cmd: Option<Spanned<String>>,
    #[serde(default)]
    deps: Vec<Spanned<String>>,
    #[serde(default)]
    outs: Vec<Spanned<String>>,
    #[serde(default)]
    params: toml::Table,
}

/// A value with the line of the pipeline file it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Located<T> {
    pub value: T,
    pub line: usize,
}

/// One stage as declared.
#[derive(Debug, Clone)]
pub struct StageSpec {
    pub name: String,
    pub kind: String,
    pub desc: Option<String>,
    /// The `cmd` as written (before `${param}` substitution).
    pub cmd: Option<Located<String>>,
    /// Paths relative to the pipeline directory, normalised (`./a/../b` → `b`); may be globs.
    pub deps: Vec<Located<String>>,
    pub outs: Vec<Located<String>>,
    pub params: toml::Table,
    pub line: usize,
    pub kind_line: usize,
}

/// A parsed pipeline file.
#[derive(Debug, Clone)]
pub struct PipelineSpec {
    /// The file, as given.
    pub file: PathBuf,
    /// Its directory, absolute: paths in the file are relative to it and commands run in it.
    pub dir: PathBuf,
    pub description: Option<String>,
    /// In file order.
    pub stages: Vec<StageSpec>,
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map(|l| l.chars().count()).unwrap_or(0) + 1;
    (line, col)
}

/// Lexically normalise a relative path: drop `.`, resolve `..`, use `/`. Absolute paths stay absolute.
pub fn normalize(path: &str) -> String {
    let p = Path::new(path);
    let mut parts: Vec<String> = Vec::new();
    let absolute = p.is_absolute();
    for c in p.components() {
        match c {
            Component::CurDir | Component::RootDir | Component::Prefix(_) => {}
            Component::ParentDir => {
                if parts.last().is_some_and(|l| l != "..") {
                    parts.pop();
                } else if !absolute {
                    parts.push("..".into());
                }
            }
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
        }
    }
    let joined = parts.join("/");
    if absolute {
        format!("/{joined}")
    } else if joined.is_empty() {
        ".".into()
    } else {
        joined
    }
}

impl PipelineSpec {
    /// Read and parse a pipeline file.
    pub fn load(file: &Path) -> Result<Self, PipelineError> {
        Self::parse(file, &read_pipeline_file(file)?)
    }

    /// Parse a pipeline file, reporting every error it has: all syntax errors, or else each
    /// stage's first error in its fields and every bad out path.
    pub fn parse(file: &Path, text: &str) -> Result<Self, PipelineError> {
        let parsed = Self::parse_partial(file, text)?;
        PipelineError::collect(parsed.errors)?;
        Ok(parsed.spec)
    }

    /// Parse as far as the file allows: `Err` for syntax errors (all of them), else the stages
    /// that parsed and the errors of the others and of bad out paths.
    pub(crate) fn parse_partial(file: &Path, text: &str) -> Result<Partial, PipelineError> {
        let raw = parse_raw(file, text)?;
        let mut errors = raw.errors;
        let dir = file
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let dir = std::fs::canonicalize(dir).map_err(|e| PipelineError::io(dir, e))?;
        let mut stages: Vec<(usize, StageSpec)> = raw
            .stages
            .into_iter()
            .map(|(name, st)| {
                let start = st.span().start;
                let line = line_col(text, start).0;
                let st = st.into_inner();
                let loc = |s: Spanned<String>| Located {
                    line: line_col(text, s.span().start).0,
                    value: s.into_inner(),
                };
                let spec = StageSpec {
                    kind_line: line_col(text, st.kind.span().start).0,
                    kind: st.kind.into_inner(),
                    desc: st.desc,
                    cmd: st.cmd.map(loc),
                    deps: st
                        .deps
                        .into_iter()
                        .map(|d| {
                            let mut l = loc(d);
                            l.value = normalize(&l.value);
                            l
                        })
                        .collect(),
                    outs: st
                        .outs
                        .into_iter()
                        .map(|d| {
                            let mut l = loc(d);
                            l.value = normalize(&l.value);
                            l
                        })
                        .collect(),
                    params: st.params,
                    line,
                    name,
                };
                (start, spec)
            })
            .collect();
        stages.sort_by_key(|(start, _)| *start);
        let spec = PipelineSpec {
            file: file.to_path_buf(),
            dir,
            description: raw.description,
            stages: stages.into_iter().map(|(_, s)| s).collect(),
        };
        errors.extend(spec.path_errors());
        errors.sort_by_key(|e| e.line());
        Ok(Partial {
            spec,
            errors,
            dropped: raw.dropped,
        })
    }

    fn stage_error(&self, st: &StageSpec, line: usize, message: impl Into<String>) -> PipelineError {
        PipelineError::Stage {
            file: self.file.clone(),
            line,
            stage: st.name.clone(),
            message: message.into(),
        }
    }

    /// Every out that is outside the pipeline's directory or a glob.
    fn path_errors(&self) -> Vec<PipelineError> {
        let mut errors = Vec::new();
        for st in &self.stages {
            for o in &st.outs {
                if o.value.starts_with('/') || o.value.starts_with("..") || o.value == "." {
                    errors.push(self.stage_error(
                        st,
                        o.line,
                        format!(
                            "out `{}` must be a path inside the pipeline's directory ({}), so the cache can manage it",
                            o.value,
                            self.dir.display()
                        ),
                    ));
                } else if is_glob(&o.value) {
                    errors.push(self.stage_error(
                        st,
                        o.line,
                        format!(
                            "out `{}` is a glob; outs must be exact file or directory paths",
                            o.value
                        ),
                    ));
                }
            }
        }
        errors
    }

    pub fn stage(&self, name: &str) -> Option<&StageSpec> {
        self.stages.iter().find(|s| s.name == name)
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.stages.iter().position(|s| s.name == name)
    }

    /// Apply `STAGE.PARAM=VALUE` overrides. VALUE is read as TOML (`3`, `0.5`, `true`, `[1, 2]`,
    /// `"text"`); text that is not valid TOML is refused, saying how to quote it. Every bad
    /// override is reported.
    pub fn apply_overrides(&mut self, sets: &[String]) -> Result<(), PipelineError> {
        PipelineError::collect(self.apply_overrides_except(sets, &[]))
    }

    /// [`PipelineSpec::apply_overrides`], returning every error; overrides of the stages in
    /// `ignored` (stages whose declaration did not parse) are skipped.
    pub(crate) fn apply_overrides_except(&mut self, sets: &[String], ignored: &[String]) -> Vec<PipelineError> {
        let mut errors = Vec::new();
        for s in sets {
            if let Err(e) = self.apply_override(s, ignored) {
                errors.push(e);
            }
        }
        errors
    }

    fn apply_override(&mut self, s: &str, ignored: &[String]) -> Result<(), PipelineError> {
        let (lhs, value) = s.split_once('=').ok_or_else(|| {
            PipelineError::Invalid(format!(
                "--set `{s}`: expected STAGE.PARAM=VALUE, e.g. --set count.factor=4"
            ))
        })?;
        let (stage, param) = lhs.split_once('.').ok_or_else(|| {
            PipelineError::Invalid(format!(
                "--set `{s}`: expected STAGE.PARAM=VALUE (no `.` between stage and param)"
            ))
        })?;
        if ignored.iter().any(|n| n == stage) {
            return Ok(());
        }
        let names: Vec<&str> = self.stages.iter().map(|s| s.name.as_str()).collect();
        let known = names.join(", ");
        let st = self.stages.iter_mut().find(|st| st.name == stage).ok_or_else(|| {
            PipelineError::Invalid(format!(
                "--set `{s}`: no stage `{stage}` in the pipeline (stages: {known})"
            ))
        })?;
        let parsed = parse_value(value);
        // Refused, but set as text: the error is this one, not a `${param}` missing for want of it.
        st.params.insert(
            param.to_string(),
            parsed
                .clone()
                .unwrap_or_else(|()| toml::Value::String(value.to_string())),
        );
        parsed.map(drop).map_err(|()| {
            PipelineError::Invalid(format!(
                "--set `{s}`: the value of param `{param}` of stage `{stage}` is not a TOML value \
                 (a number, true or false, a quoted string, an array); for the text {value:?}, quote it: \
                 --set '{lhs}=\"{}\"'",
                value.replace('\\', "\\\\").replace('"', "\\\"")
            ))
        })
    }
}

/// The text of a pipeline file, or an error saying what to do.
pub(crate) fn read_pipeline_file(file: &Path) -> Result<String, PipelineError> {
    std::fs::read_to_string(file).map_err(|e| {
        PipelineError::io(
            file,
            std::io::Error::new(
                e.kind(),
                format!("cannot read the pipeline file ({e}); pass its path, or run where lfdpipe.toml is"),
            ),
        )
    })
}

/// The outcome of [`PipelineSpec::parse_partial`].
pub(crate) struct Partial {
    pub spec: PipelineSpec,
    /// Errors of stage declarations and out paths, by line.
    pub errors: Vec<PipelineError>,
    /// Stages whose declaration did not parse (left out of `spec`).
    pub dropped: Vec<String>,
}

/// A pipeline file's top level, read field by field so that every stage's errors are found.
struct Raw {
    description: Option<String>,
    stages: Vec<(String, Spanned<RawStage>)>,
    errors: Vec<PipelineError>,
    dropped: Vec<String>,
}

fn parse_raw(file: &Path, text: &str) -> Result<Raw, PipelineError> {
    use serde::de::IntoDeserializer;
    use toml::de::{DeTable, DeValue};
    let parse_error = |span: Option<std::ops::Range<usize>>, message: &str| {
        let (line, column) = span.map(|s| line_col(text, s.start)).unwrap_or((1, 1));
        PipelineError::Parse {
            file: file.to_path_buf(),
            line,
            column,
            message: message.trim().to_string(),
        }
    };
    let (root, mut syntax) = DeTable::parse_recoverable(text);
    if !syntax.is_empty() {
        syntax.sort_by_key(|e| e.span().map(|s| s.start));
        return Err(
            PipelineError::collect(syntax.iter().map(|e| parse_error(e.span(), e.message())).collect())
                .err()
                .unwrap_or_else(|| PipelineError::Invalid(format!("{}: not a TOML file", file.display()))),
        );
    }
    let mut raw = Raw {
        description: None,
        stages: Vec::new(),
        errors: Vec::new(),
        dropped: Vec::new(),
    };
    let mut saw_stages = false;
    for (key, value) in root.into_inner() {
        let key_span = key.span();
        match key.get_ref().as_ref() {
            "description" => match Option::<String>::deserialize(value.into_deserializer()) {
                Ok(d) => raw.description = d,
                Err(e) => raw.errors.push(parse_error(e.span(), e.message())),
            },
            "stages" => {
                saw_stages = true;
                let span = value.span();
                match value.into_inner() {
                    DeValue::Table(stages) => {
                        for (name, st) in stages {
                            let name = name.into_inner().into_owned();
                            match Spanned::<RawStage>::deserialize(st.into_deserializer()) {
                                Ok(st) => raw.stages.push((name, st)),
                                Err(e) => {
                                    raw.errors.push(parse_error(e.span(), e.message()));
                                    raw.dropped.push(name);
                                }
                            }
                        }
                    }
                    _ => raw.errors.push(parse_error(
                        Some(span),
                        "`stages` must be a table: write [stages.NAME] tables",
                    )),
                }
            }
            other => raw.errors.push(parse_error(
                Some(key_span),
                &format!("unknown field `{other}`, expected `description` or `stages`"),
            )),
        }
    }
    if !saw_stages {
        raw.errors.push(parse_error(
            None,
            "missing field `stages`: a pipeline has [stages.NAME] tables",
        ));
    }
    Ok(raw)
}

/// Parse a `--set` value as TOML; `Err` when it is not a TOML value.
pub fn parse_value(text: &str) -> Result<toml::Value, ()> {
    #[derive(Deserialize)]
    struct V {
        v: toml::Value,
    }
    toml::from_str::<V>(&format!("v = {text}")).map(|v| v.v).map_err(|_| ())
}

pub fn is_glob(path: &str) -> bool {
    path.contains(['*', '?', '['])
}

/// A param as it appears in a command: strings bare, everything else as TOML.
fn param_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Replace `${name}` in `cmd` by the stage's params; `$${` is a literal `${`.
pub fn substitute(cmd: &str, params: &toml::Table) -> Result<String, String> {
    let mut out = String::with_capacity(cmd.len());
    let mut rest = cmd;
    while let Some(pos) = rest.find('$') {
        out.push_str(&rest[..pos]);
        let after = &rest[pos + 1..];
        if let Some(tail) = after.strip_prefix("${") {
            out.push_str("${");
            rest = tail;
        } else if let Some(tail) = after.strip_prefix('{') {
            let end = tail.find('}').ok_or_else(|| format!("unclosed `${{` in cmd `{cmd}`"))?;
            let name = &tail[..end];
            let v = params.get(name).ok_or_else(|| {
                let known: Vec<&str> = params.keys().map(|k| k.as_str()).collect();
                format!(
                    "cmd uses `${{{name}}}` but the stage has no param `{name}` (params: {}); write `$${{` for a literal `${{`, or `$NAME` for a shell variable",
                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                )
            })?;
            out.push_str(&param_text(v));
            rest = &tail[end + 1..];
        } else {
            out.push('$');
            rest = after;
        }
    }
    out.push_str(rest);
    Ok(out)
}

/// Absolute path of a pipeline-relative path.
pub fn absolute(dir: &Path, rel: &str) -> PathBuf {
    if rel.starts_with('/') {
        PathBuf::from(rel)
    } else {
        dir.join(rel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalizes_paths() {
        assert_eq!(normalize("./a/b/../c"), "a/c");
        assert_eq!(normalize("a/"), "a");
        assert_eq!(normalize("../x"), "../x");
        assert_eq!(normalize("/abs/./p"), "/abs/p");
        assert_eq!(normalize("."), ".");
    }

    #[test]
    fn substitutes_params() {
        let mut p = toml::Table::new();
        p.insert("factor".into(), toml::Value::Integer(3));
        p.insert("name".into(), toml::Value::String("x y".into()));
        assert_eq!(
            substitute("a ${factor} ${name} $HOME $${lit}", &p).unwrap(),
            "a 3 x y $HOME ${lit}"
        );
        let e = substitute("echo ${nope}", &p).unwrap_err();
        assert!(e.contains("no param `nope`"), "{e}");
    }

    #[test]
    fn parse_errors_have_line_numbers() {
        let text = "[stages.a]\nkind = \"command\"\nbogus = 1\n";
        let e = PipelineSpec::parse(Path::new("p.toml"), text).unwrap_err().to_string();
        assert!(e.starts_with("p.toml:3:"), "{e}");
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn set_values_parse_as_toml() {
        assert_eq!(parse_value("4"), Ok(toml::Value::Integer(4)));
        assert_eq!(parse_value("0.5"), Ok(toml::Value::Float(0.5)));
        assert_eq!(parse_value("true"), Ok(toml::Value::Boolean(true)));
        assert_eq!(parse_value("\"3\""), Ok(toml::Value::String("3".into())));
        assert_eq!(
            parse_value("[1, 2]"),
            Ok(toml::Value::Array(vec![
                toml::Value::Integer(1),
                toml::Value::Integer(2)
            ]))
        );
        assert_eq!(parse_value("hello"), Err(()));
        assert_eq!(parse_value("1 2"), Err(()));
        assert_eq!(parse_value(""), Err(()));
    }

    #[test]
    fn a_set_value_that_is_not_toml_is_refused_saying_how_to_quote_it() {
        let text = "[stages.a]\nkind = \"command\"\ncmd = \"true\"\n";
        let mut spec = PipelineSpec::parse(Path::new("p.toml"), text).unwrap();
        let e = spec.apply_overrides(&["a.factor=abc".into()]).unwrap_err().to_string();
        assert!(e.contains("param `factor`"), "{e}");
        assert!(e.contains(r#"--set 'a.factor="abc"'"#), "{e}");
        spec.apply_overrides(&["a.factor=\"abc\"".into()]).unwrap();
        assert_eq!(spec.stages[0].params["factor"], toml::Value::String("abc".into()));
    }

    #[test]
    fn every_stage_error_of_a_file_is_reported() {
        let text = "[stages.a]\nkind = \"command\"\ncommand = \"true\"\n\
                    [stages.b]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"../x\"]\n\
                    [stages.c]\nkind = 3\n";
        let e = PipelineSpec::parse(Path::new("p.toml"), text).unwrap_err();
        let lines: Vec<Option<usize>> = e.errors().iter().map(|e| e.line()).collect();
        assert_eq!(lines, vec![Some(3), Some(7), Some(9)], "{e}");
    }

    #[test]
    fn every_syntax_error_is_reported() {
        let text = "[stages.a]\nkind = \"command\nx = = 1\n";
        let e = PipelineSpec::parse(Path::new("p.toml"), text).unwrap_err();
        assert!(e.errors().len() >= 2, "{e}");
        assert!(e.to_string().starts_with("p.toml:2:"), "{e}");
    }
}
