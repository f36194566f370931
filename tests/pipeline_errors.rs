//! Errors in pipeline files are found before anything runs, and say where and what to do.

use crate::common;
use common::Workspace;

fn fails(pipeline: &str, args: &[&str]) -> String {
    let w = Workspace::new(pipeline);
    let mut all = vec!["run"];
    all.extend_from_slice(args);
    let out = w.cmd(&all);
    assert_eq!(
        out.status.code(),
        Some(2),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!w.path(".lfdpipe/logs").exists(), "nothing may run");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_cycle_names_its_stages() {
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"c.txt\"]\nouts = [\"a.txt\"]\n\
         [stages.b]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"a.txt\"]\nouts = [\"b.txt\"]\n\
         [stages.c]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"b.txt\"]\nouts = [\"c.txt\"]\n\
         [stages.ok]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"ok.txt\"]\n",
        &[],
    );
    assert!(e.contains("cycle"), "{e}");
    for s in ["a", "b", "c"] {
        assert!(e.contains(&format!("{s} →")) || e.contains(&format!("→ {s}")), "{e}");
    }
    assert!(!e.contains("ok"), "{e}");
}

#[test]
fn an_unknown_kind_lists_the_known_ones() {
    let e = fails("[stages.x]\nkind = \"comand\"\ncmd = \"true\"\nouts = [\"x\"]\n", &[]);
    assert!(e.contains("lfdpipe.toml:2: stage `x`: unknown kind `comand`"), "{e}");
    assert!(e.contains("command") && e.contains("stats"), "{e}");
}

#[test]
fn a_missing_dep_is_named() {
    let e = fails(
        "[stages.x]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"data/nowhere.txt\"]\nouts = [\"x\"]\n",
        &[],
    );
    assert!(
        e.contains("lfdpipe.toml:4: stage `x`: dep `data/nowhere.txt` is not made by any stage and no file matches it"),
        "{e}"
    );
    let e = fails(
        "[stages.x]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"data/*.bag\"]\nouts = [\"x\"]\n",
        &[],
    );
    assert!(e.contains("dep `data/*.bag`"), "{e}");
}

#[test]
fn parse_errors_give_file_line_and_what_was_expected() {
    let e = fails("[stages.x]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"x\"\n", &[]);
    assert!(e.contains("lfdpipe.toml:4:"), "{e}");
    let e = fails("[stages.x]\nkind = \"command\"\ncommand = \"true\"\n", &[]);
    assert!(e.contains("lfdpipe.toml:3:") && e.contains("command"), "{e}");
}

#[test]
fn clashing_outs_and_bad_params_are_errors() {
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"out\"]\n[stages.b]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"out/x\"]\n",
        &[],
    );
    assert!(e.contains("clashes"), "{e}");
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncmd = \"echo ${nope}\"\nouts = [\"o\"]\n",
        &[],
    );
    assert!(e.contains("no param `nope`"), "{e}");
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"../escape\"]\n",
        &[],
    );
    assert!(e.contains("inside the pipeline's directory"), "{e}");
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"o\"]\n",
        &["--set", "zz.p=1"],
    );
    assert!(e.contains("no stage `zz`"), "{e}");
    let e = fails(
        "[stages.s]\nkind = \"stats\"\ndeps = [\"lfdpipe.toml\"]\nouts = [\"s.csv\"]\n",
        &[],
    );
    assert!(e.contains("must end in .json or .parquet"), "{e}");
}

#[test]
fn a_missing_pipeline_file_says_what_to_do() {
    let w = Workspace::new("");
    let out = w.cmd(&["run", "nope.toml"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("nope.toml") && e.contains("cannot read the pipeline file"),
        "{e}"
    );
}

#[test]
fn dag_renders_text_dot_and_mermaid() {
    let w = Workspace::new(
        "[stages.a]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"a.txt\"]\n[stages.b]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"a.txt\"]\nouts = [\"b.txt\"]\n",
    );
    let dot = String::from_utf8(w.cmd(&["dag", "--format", "dot"]).stdout).unwrap();
    assert!(dot.contains("\"a\" -> \"b\""), "{dot}");
    let mm = String::from_utf8(w.cmd(&["dag", "--format", "mermaid"]).stdout).unwrap();
    assert!(mm.contains("s0 --> s1"), "{mm}");
    let text = String::from_utf8(w.cmd(&["dag"]).stdout).unwrap();
    assert!(text.contains("b (command)\n  ← a"), "{text}");
}

#[test]
fn kinds_shows_a_kinds_params_and_refuses_an_unknown_kind() {
    let w = Workspace::new("");
    let out = w.cmd(&["kinds", "mdp"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("state_edges: list of number lists, optional"), "{text}");
    assert!(text.contains("bin edges per element of observation.state"), "{text}");
    assert!(text.contains("deps: ") && text.contains("outs: "), "{text}");
    let out = w.cmd(&["kinds", "mdp", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let prior = v["params"]
        .as_array()
        .and_then(|a| a.iter().find(|p| p["name"] == "prior"));
    assert_eq!(prior.map(|p| p["default"].clone()), Some(serde_json::json!(0)), "{v}");
    let out = w.cmd(&["kinds", "nosuch"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("unknown kind `nosuch`; known kinds: command, dbsoc"), "{e}");
    assert!(e.contains("mdp") && e.contains("taco-eval"), "{e}");
}
