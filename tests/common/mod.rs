//! Helpers for integration tests that run the `lfdpipe` binary in a scratch workspace.
#![allow(dead_code)]

pub mod demo;

use serde_json::Value;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_lfdpipe")
}

/// `lfdpipe ARGS` run in `dir`, to the end.
pub fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run lfdpipe")
}

/// A Python peer script of `tests/peers/`.
pub fn peer_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers").join(name)
}

pub struct Workspace {
    pub dir: tempfile::TempDir,
}

impl Workspace {
    pub fn new(pipeline: &str) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        fs::write(dir.path().join("lfdpipe.toml"), pipeline).expect("write pipeline");
        Workspace { dir }
    }

    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    pub fn write(&self, rel: &str, content: &str) {
        let p = self.path(rel);
        if let Some(parent) = p.parent() {
            fs::create_dir_all(parent).unwrap();
        }
        fs::write(p, content).unwrap();
    }

    pub fn read(&self, rel: &str) -> String {
        fs::read_to_string(self.path(rel)).unwrap_or_else(|e| panic!("read {rel}: {e}"))
    }

    pub fn set_pipeline(&self, pipeline: &str) {
        self.write("lfdpipe.toml", pipeline);
    }

    pub fn cmd(&self, args: &[&str]) -> Output {
        Command::new(bin())
            .args(args)
            .current_dir(self.dir.path())
            .env_remove("LFDPIPE_CACHE")
            .output()
            .expect("run lfdpipe")
    }

    /// `lfdpipe run --json ARGS`; returns (exit code, stage name → status, full JSON).
    pub fn run(&self, args: &[&str]) -> (i32, BTreeMap<String, String>, Value) {
        let mut all = vec!["run", "--json"];
        all.extend_from_slice(args);
        let out = self.cmd(&all);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let v: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
            panic!(
                "run output is not JSON ({e}):\nstdout: {stdout}\nstderr: {}",
                String::from_utf8_lossy(&out.stderr)
            )
        });
        (out.status.code().unwrap_or(-1), statuses(&v), v)
    }

    /// Lines of a file that commands append to each time they really run.
    pub fn count_lines(&self, rel: &str) -> usize {
        fs::read_to_string(self.path(rel))
            .map(|s| s.lines().count())
            .unwrap_or(0)
    }
}

pub fn statuses(v: &Value) -> BTreeMap<String, String> {
    v["stages"]
        .as_array()
        .expect("stages array")
        .iter()
        .map(|s| {
            (
                s["name"].as_str().unwrap().to_string(),
                s["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

pub fn expect(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
    pairs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
}

/// Set a file's modification time into the past, so the stat cache may trust it at once.
pub fn age(path: &Path) {
    let status = Command::new("touch")
        .arg("-d")
        .arg("2020-01-01 00:00:00")
        .arg(path)
        .status()
        .expect("touch");
    assert!(status.success());
}

/// Whether python3 can import `modules` (comma-separated). Missing peers fail the test unless
/// LFDPIPE_SKIP_PEERS is set.
#[allow(dead_code)]
pub fn peers_available(modules: &str) -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok || std::env::var_os("LFDPIPE_SKIP_PEERS").is_some(),
        "python3 with {modules} is needed: pip install -r tests/peers/requirements.txt (or set LFDPIPE_SKIP_PEERS=1)"
    );
    ok
}

/// `lfdpipe ingest INPUT --out OUT EXTRA…`, run to the end.
pub fn ingest(input: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(bin())
        .arg("ingest")
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}
