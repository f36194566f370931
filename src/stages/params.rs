//! Reading a stage's params with messages that name the param, its expected type and an
//! example; unknown params are refused with the list of known ones.

pub struct Params<'a> {
    table: &'a toml::Table,
    kind: &'static str,
}

impl<'a> Params<'a> {
    /// Refuse params not in `known`.
    pub fn new(table: &'a toml::Table, kind: &'static str, known: &[&str]) -> Result<Params<'a>, String> {
        if let Some(k) = table.keys().find(|k| !known.contains(&k.as_str())) {
            return Err(format!(
                "unknown param `{k}`; the {kind} stage takes {}",
                known.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
            ));
        }
        Ok(Params { table, kind })
    }

    fn bad(&self, name: &str, what: &str) -> String {
        format!("param `{name}` of the {} stage must be {what}", self.kind)
    }

    pub fn has(&self, name: &str) -> bool {
        self.table.contains_key(name)
    }

    pub fn usize(&self, name: &str, default: usize) -> Result<usize, String> {
        match self.table.get(name) {
            None => Ok(default),
            Some(toml::Value::Integer(i)) if *i >= 0 => Ok(*i as usize),
            Some(_) => Err(self.bad(name, &format!("a non-negative integer, e.g. {name} = {default}"))),
        }
    }

    pub fn u64(&self, name: &str, default: u64) -> Result<u64, String> {
        self.usize(name, default as usize).map(|v| v as u64)
    }

    pub fn f64(&self, name: &str, default: f64) -> Result<f64, String> {
        match self.table.get(name) {
            None => Ok(default),
            Some(toml::Value::Integer(i)) => Ok(*i as f64),
            Some(toml::Value::Float(f)) if f.is_finite() => Ok(*f),
            Some(_) => Err(self.bad(name, &format!("a number, e.g. {name} = {default}"))),
        }
    }

    pub fn bool(&self, name: &str, default: bool) -> Result<bool, String> {
        match self.table.get(name) {
            None => Ok(default),
            Some(toml::Value::Boolean(b)) => Ok(*b),
            Some(_) => Err(self.bad(name, "true or false")),
        }
    }

    pub fn string(&self, name: &str, default: Option<&str>) -> Result<String, String> {
        match (self.table.get(name), default) {
            (None, Some(d)) => Ok(d.to_string()),
            (None, None) => Err(format!("missing param `{name}` of the {} stage", self.kind)),
            (Some(toml::Value::String(s)), _) => Ok(s.clone()),
            (Some(_), _) => Err(self.bad(name, "a string")),
        }
    }

    pub fn strings(&self, name: &str, default: &[&str]) -> Result<Vec<String>, String> {
        match self.table.get(name) {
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
    pub fn usizes(&self, name: &str, default: &[usize]) -> Result<Vec<usize>, String> {
        match self.table.get(name) {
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
}
