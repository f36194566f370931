//! Reading a stage's params against its declarations ([`ParamDecl`]), with messages that name
//! the param, its expected type and an example; unknown params are refused with the list of the
//! declared ones.

use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::{unknown_param, ParamDecl, ParamType};

pub struct Params<'a> {
    table: &'a toml::Table,
    kind: &'static str,
    decls: &'static [ParamDecl],
}

impl<'a> Params<'a> {
    /// Refuse params that `decls` does not declare.
    pub fn new(
        table: &'a toml::Table,
        kind: &'static str,
        decls: &'static [ParamDecl],
    ) -> Result<Params<'a>, StageError> {
        if let Some(k) = table.keys().find(|k| !decls.iter().any(|d| d.name == k.as_str())) {
            return Err(unknown_param(k, kind, decls));
        }
        Ok(Params { table, kind, decls })
    }

    /// The value of a declared param; reading one that is not declared, or as another type than
    /// declared, is a bug of the stage (the declarations are what `lfdpipe kinds` shows).
    fn get(&self, name: &str, ty: Option<ParamType>) -> Option<&'a toml::Value> {
        debug_assert!(
            self.decls
                .iter()
                .any(|d| d.name == name && ty.is_none_or(|t| t == d.ty)),
            "the {} stage reads param `{name}` as {ty:?}, which its declarations do not say",
            self.kind
        );
        self.table.get(name)
    }

    fn bad(&self, name: &str, what: &str) -> StageError {
        StageError::new(format!("param `{name}` of the {} stage must be {what}", self.kind)).with_param(name)
    }

    pub fn has(&self, name: &str) -> bool {
        self.get(name, None).is_some()
    }

    pub fn usize(&self, name: &str, default: usize) -> Result<usize, StageError> {
        match self.get(name, Some(ParamType::Int)) {
            None => Ok(default),
            Some(toml::Value::Integer(i)) if *i >= 0 => Ok(*i as usize),
            Some(_) => Err(self.bad(name, &format!("a non-negative integer, e.g. {name} = {default}"))),
        }
    }

    pub fn u64(&self, name: &str, default: u64) -> Result<u64, StageError> {
        self.usize(name, default as usize).map(|v| v as u64)
    }

    pub fn f64(&self, name: &str, default: f64) -> Result<f64, StageError> {
        match self.get(name, Some(ParamType::Number)) {
            None => Ok(default),
            Some(toml::Value::Integer(i)) => Ok(*i as f64),
            Some(toml::Value::Float(f)) if f.is_finite() => Ok(*f),
            Some(_) => Err(self.bad(name, &format!("a number, e.g. {name} = {default}"))),
        }
    }

    pub fn bool(&self, name: &str, default: bool) -> Result<bool, StageError> {
        match self.get(name, Some(ParamType::Bool)) {
            None => Ok(default),
            Some(toml::Value::Boolean(b)) => Ok(*b),
            Some(_) => Err(self.bad(name, "true or false")),
        }
    }

    pub fn string(&self, name: &str, default: Option<&str>) -> Result<String, StageError> {
        match (self.get(name, Some(ParamType::Text)), default) {
            (None, Some(d)) => Ok(d.to_string()),
            (None, None) => {
                Err(StageError::new(format!("missing param `{name}` of the {} stage", self.kind)).with_param(name))
            }
            (Some(toml::Value::String(s)), _) => Ok(s.clone()),
            (Some(_), _) => Err(self.bad(name, "a string")),
        }
    }

    /// A string or a list of them.
    pub fn strings(&self, name: &str, default: &[&str]) -> Result<Vec<String>, StageError> {
        match self.get(name, Some(ParamType::Texts)) {
            None => Ok(default.iter().map(|s| s.to_string()).collect()),
            Some(toml::Value::String(s)) => Ok(vec![s.clone()]),
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| v.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| self.bad(name, "a list of strings")),
            Some(_) => Err(self.bad(name, "a list of strings")),
        }
    }

    /// An integer or a list of them.
    pub fn usizes(&self, name: &str, default: &[usize]) -> Result<Vec<usize>, StageError> {
        match self.get(name, Some(ParamType::Ints)) {
            None => Ok(default.to_vec()),
            Some(toml::Value::Integer(i)) if *i >= 0 => Ok(vec![*i as usize]),
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| v.as_integer().filter(|i| *i >= 0).map(|i| i as usize))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| self.bad(name, "a non-negative integer or a list of them")),
            Some(_) => Err(self.bad(name, "a non-negative integer or a list of them")),
        }
    }

    /// The raw value of a declared param of a type the readers above do not cover (the stage
    /// checks it with its own message).
    pub fn raw(&self, name: &str) -> Option<&'a toml::Value> {
        self.get(name, None)
    }
}

/// Whether a param was set in the pipeline file (else its default was taken), kept to say where
/// a value came from. Its `Debug` shows nothing: where a value came from is not part of the
/// value, and stage configs compare by their `Debug` (a default given explicitly is the same
/// config as the default left out).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SetByParam(pub bool);

impl std::fmt::Debug for SetByParam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("_")
    }
}
