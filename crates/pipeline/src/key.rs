//! A stage's cache key: BLAKE3 over (kind, kind version, canonical params, cmd, outs, and the
//! digests of every input), and the per-stage state kept to explain why a stage is stale.

use super::digest::Digest;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Bump when the key's composition changes, so old records are never matched.
const KEY_FORMAT: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepDigest {
    pub dep: String,
    pub digest: Digest,
}

/// Everything that decides a stage's outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyInputs {
    pub format: u32,
    pub kind: String,
    pub kind_version: u32,
    /// Canonical JSON (sorted keys) of the params.
    pub params: String,
    pub cmd: Option<String>,
    pub outs: Vec<String>,
    pub deps: Vec<DepDigest>,
}

impl KeyInputs {
    pub fn new(
        kind: &str,
        kind_version: u32,
        params: &toml::Table,
        cmd: Option<String>,
        outs: Vec<String>,
        deps: Vec<DepDigest>,
    ) -> Self {
        KeyInputs {
            format: KEY_FORMAT,
            kind: kind.to_string(),
            kind_version,
            params: canonical_json(&toml::Value::Table(params.clone())),
            cmd,
            outs,
            deps,
        }
    }

    pub fn key(&self) -> String {
        let mut h = blake3::Hasher::new();
        let mut field = |name: &str, value: &[u8]| {
            h.update(name.as_bytes());
            h.update(&(value.len() as u64).to_le_bytes());
            h.update(value);
        };
        field("format", &self.format.to_le_bytes());
        field("kind", self.kind.as_bytes());
        field("kind_version", &self.kind_version.to_le_bytes());
        field("params", self.params.as_bytes());
        field("cmd", self.cmd.as_deref().unwrap_or("\u{0}none").as_bytes());
        for o in &self.outs {
            field("out", o.as_bytes());
        }
        for d in &self.deps {
            field("dep", d.dep.as_bytes());
            field("dep_digest", &d.digest.0);
        }
        h.finalize().to_hex().to_string()
    }
}

/// Canonical JSON of a TOML value: keys sorted, no whitespace, so equal params hash equally
/// whatever their order in the file.
pub fn canonical_json(v: &toml::Value) -> String {
    use toml::Value::*;
    match v {
        String(s) => serde_json::Value::String(s.clone()).to_string(),
        Integer(i) => i.to_string(),
        Float(f) => serde_json::Number::from_f64(*f)
            .map(|n| n.to_string())
            .unwrap_or_else(|| format!("\"{f}\"")),
        Boolean(b) => b.to_string(),
        Datetime(d) => serde_json::Value::String(d.to_string()).to_string(),
        Array(a) => format!("[{}]", a.iter().map(canonical_json).collect::<Vec<_>>().join(",")),
        Table(t) => {
            let sorted: BTreeMap<&std::string::String, &toml::Value> = t.iter().collect();
            let parts: Vec<std::string::String> = sorted
                .into_iter()
                .map(|(k, v)| format!("{}:{}", serde_json::Value::String(k.clone()), canonical_json(v)))
                .collect();
            format!("{{{}}}", parts.join(","))
        }
    }
}

/// What the workspace last ran (or restored) for a stage: used only to explain staleness.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageState {
    pub key: String,
    pub inputs: KeyInputs,
    /// Digest of every input file, by pipeline-relative path.
    pub files: BTreeMap<String, Digest>,
}

fn list(items: &[String], max: usize) -> String {
    let mut s: Vec<String> = items.iter().take(max).map(|i| format!("`{i}`")).collect();
    if items.len() > max {
        s.push(format!("and {} more", items.len() - max));
    }
    s.join(", ")
}

/// Why `new` differs from what last ran. `None` old state: the stage never ran here.
pub fn explain(old: Option<&StageState>, new: &StageState) -> String {
    let Some(old) = old else {
        return "never ran in this workspace".into();
    };
    let (o, n) = (&old.inputs, &new.inputs);
    let mut why = Vec::new();
    if o.kind != n.kind || o.kind_version != n.kind_version {
        why.push(format!(
            "stage kind changed ({} v{} → {} v{})",
            o.kind, o.kind_version, n.kind, n.kind_version
        ));
    }
    if o.params != n.params {
        let parse = |s: &str| serde_json::from_str::<BTreeMap<String, serde_json::Value>>(s).unwrap_or_default();
        let (po, pn) = (parse(&o.params), parse(&n.params));
        let mut changed = Vec::new();
        for k in po.keys().chain(pn.keys().filter(|k| !po.contains_key(*k))) {
            match (po.get(k), pn.get(k)) {
                (Some(a), Some(b)) if a != b => changed.push(format!("param `{k}` changed ({a} → {b})")),
                (Some(_), None) => changed.push(format!("param `{k}` removed")),
                (None, Some(b)) => changed.push(format!("param `{k}` added ({b})")),
                _ => {}
            }
        }
        why.extend(changed);
    }
    // A param change also changes a cmd that uses it; name the cause once.
    if o.cmd != n.cmd && o.params == n.params {
        why.push("cmd changed".into());
    }
    if o.outs != n.outs {
        why.push("outs changed".into());
    }
    let changed: Vec<String> = new
        .files
        .iter()
        .filter(|(p, d)| old.files.get(*p) != Some(d))
        .map(|(p, _)| p.clone())
        .collect();
    let removed: Vec<String> = old
        .files
        .keys()
        .filter(|p| !new.files.contains_key(*p))
        .cloned()
        .collect();
    if !changed.is_empty() {
        why.push(format!("input changed: {}", list(&changed, 3)));
    }
    if !removed.is_empty() {
        why.push(format!("input removed: {}", list(&removed, 3)));
    }
    let deps_o: Vec<&String> = o.deps.iter().map(|d| &d.dep).collect();
    let deps_n: Vec<&String> = n.deps.iter().map(|d| &d.dep).collect();
    if deps_o != deps_n {
        why.push("deps changed".into());
    }
    if why.is_empty() {
        "no cache record for these inputs".into()
    } else {
        why.join("; ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_params_ignore_order() {
        let a: toml::Table = toml::from_str("x = 1\ny = { b = 2, a = [1.5, \"s\"] }").unwrap();
        let b: toml::Table = toml::from_str("y = { a = [1.5, \"s\"], b = 2 }\nx = 1").unwrap();
        let ca = canonical_json(&toml::Value::Table(a));
        assert_eq!(ca, canonical_json(&toml::Value::Table(b)));
        assert_eq!(ca, r#"{"x":1,"y":{"a":[1.5,"s"],"b":2}}"#);
    }

    #[test]
    fn key_changes_with_every_input() {
        let d = Digest::of_bytes(b"x");
        let base = KeyInputs::new(
            "command",
            1,
            &toml::Table::new(),
            Some("a".into()),
            vec!["o".into()],
            vec![DepDigest {
                dep: "d".into(),
                digest: d,
            }],
        );
        let mut keys = vec![base.key()];
        let mut v = base.clone();
        v.kind_version = 2;
        keys.push(v.key());
        let mut v = base.clone();
        v.cmd = Some("b".into());
        keys.push(v.key());
        let mut v = base.clone();
        v.outs = vec!["p".into()];
        keys.push(v.key());
        let mut v = base.clone();
        v.deps[0].digest = Digest::of_bytes(b"y");
        keys.push(v.key());
        let mut v = base.clone();
        v.params = "{\"a\":1}".into();
        keys.push(v.key());
        let unique: std::collections::HashSet<_> = keys.iter().collect();
        assert_eq!(unique.len(), keys.len());
        assert_eq!(base.key(), base.clone().key());
    }
}
