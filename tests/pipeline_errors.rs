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
    assert_eq!(e.matches("cannot read the pipeline file").count(), 1, "once: {e}");
    assert_eq!(e.matches("No such file or directory").count(), 1, "once: {e}");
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
    assert!(
        e.contains("unknown kind `nosuch`; known kinds: bc, command, dbsoc"),
        "{e}"
    );
    assert!(e.contains("mdp") && e.contains("taco-eval"), "{e}");
}

#[test]
fn a_set_value_that_is_not_toml_is_refused_saying_how_to_quote_it() {
    let p =
        "[stages.a]\nkind = \"command\"\ncmd = \"echo ${factor} > o\"\nouts = [\"o\"]\n[stages.a.params]\nfactor = 1\n";
    let e = fails(p, &["--set", "a.factor=abc"]);
    assert!(e.contains("param `factor`") && e.contains("not a TOML value"), "{e}");
    assert!(e.contains(r#"--set 'a.factor="abc"'"#), "{e}");
    // TOML values go through: numbers, booleans, quoted strings, arrays.
    let w = Workspace::new(p);
    for (value, written) in [
        ("4", "4"),
        ("0.5", "0.5"),
        ("true", "true"),
        ("\"abc\"", "abc"),
        ("[1, 2]", "[1, 2]"),
    ] {
        let (code, st, _) = w.run(&["--set", &format!("a.factor={value}")]);
        assert_eq!(code, 0, "{value}");
        assert_eq!(st.get("a").map(String::as_str), Some("ran"), "{value}");
        assert_eq!(w.read("o").trim(), written, "{value}");
    }
}

#[test]
fn every_error_of_a_pipeline_file_is_reported() {
    let e = fails(
        "[stages.a]\nkind = \"comand\"\ncmd = \"true\"\nouts = [\"a.txt\"]\n\
         [stages.b]\nkind = \"command\"\ncmd = \"echo ${nope}\"\ndeps = [\"data/nowhere.txt\"]\nouts = [\"b.txt\"]\n\
         [stages.c]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"d.txt\"]\nouts = [\"c.txt\"]\n\
         [stages.d]\nkind = \"command\"\ncmd = \"true\"\ndeps = [\"c.txt\"]\nouts = [\"d.txt\"]\n\
         [stages.e]\nkind = \"nokind\"\nouts = [\"e.txt\"]\n",
        &["--set", "zz.p=1"],
    );
    let errors: Vec<&str> = e.lines().filter(|l| l.starts_with("error: ")).collect();
    let wanted = [
        "no stage `zz`",
        "lfdpipe.toml:2: stage `a`: unknown kind `comand`",
        "lfdpipe.toml:7: stage `b`: cmd uses `${nope}`",
        "lfdpipe.toml:8: stage `b`: dep `data/nowhere.txt` is not made by any stage",
        "lfdpipe.toml:21: stage `e`: unknown kind `nokind`",
        "the stages form a cycle",
    ];
    assert_eq!(errors.len(), wanted.len(), "{e}");
    for (got, want) in errors.iter().zip(wanted) {
        assert!(got.contains(want), "{want:?} in {e}");
    }
    assert!(e.contains("c → d") || e.contains("d → c"), "{e}");
    assert!(e.contains("6 errors; nothing was run"), "{e}");
}

#[test]
fn every_stage_whose_fields_are_wrong_is_reported() {
    let e = fails(
        "[stages.a]\nkind = \"command\"\ncommand = \"true\"\n\
         [stages.b]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"../escape\"]\n\
         [stages.c]\nkind = \"command\"\ncmd = \"true\"\nout = [\"c\"]\n\
         [stages.d]\nkind = \"nokind\"\nouts = [\"d\"]\n",
        &[],
    );
    assert!(
        e.contains("lfdpipe.toml:3:") && e.contains("unknown field `command`"),
        "{e}"
    );
    assert!(e.contains("lfdpipe.toml:7: stage `b`: out `../escape`"), "{e}");
    assert!(
        e.contains("lfdpipe.toml:11:") && e.contains("unknown field `out`"),
        "{e}"
    );
    assert!(e.contains("lfdpipe.toml:13: stage `d`: unknown kind `nokind`"), "{e}");
    assert!(e.contains("4 errors"), "{e}");
}

#[test]
fn verbose_and_cache_are_offered_only_where_they_mean_something() {
    let w = Workspace::new("");
    let help = |args: &[&str]| {
        let out = w.cmd(args);
        assert_eq!(out.status.code(), Some(0), "{args:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    for cmd in ["kinds", "schema", "inspect", "dag"] {
        let h = help(&[cmd, "--help"]);
        assert!(!h.contains("--cache") && !h.contains("--verbose"), "{cmd}: {h}");
        assert!(h.contains("--quiet"), "{cmd}: {h}");
    }
    let h = help(&["--help"]);
    assert!(!h.contains("--cache") && !h.contains("--verbose"), "{h}");
    for cmd in ["run", "train"] {
        let h = help(&[cmd, "--help"]);
        assert!(h.contains("--cache") && h.contains("--verbose"), "{cmd}: {h}");
    }
    let h = help(&["status", "--help"]);
    assert!(h.contains("--cache") && !h.contains("--verbose"), "{h}");
    let out = w.cmd(&["kinds", "--cache", "x"]);
    assert_eq!(out.status.code(), Some(2));
}
