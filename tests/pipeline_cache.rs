//! The runner and its cache, end to end through the binary.

use crate::common;
use common::{age, expect, Workspace};
use std::fs;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// a → b → c, and d → e independent of them. Each command appends to runs.log when it really runs.
const CHAIN: &str = r#"
[stages.a]
kind = "command"
cmd = "echo a >> runs.log; mkdir -p out; echo 'value ${value}' > out/a.txt"
deps = ["data/in.txt"]
outs = ["out/a.txt"]
[stages.a.params]
value = 1

[stages.b]
kind = "command"
cmd = "echo b >> runs.log; cat out/a.txt data/in.txt > out/b.txt"
deps = ["out/a.txt", "data/in.txt"]
outs = ["out/b.txt"]

[stages.c]
kind = "command"
cmd = "echo c >> runs.log; wc -c out/b.txt > out/c.txt"
deps = ["out/b.txt"]
outs = ["out/c.txt"]

[stages.d]
kind = "command"
cmd = "echo d >> runs.log; mkdir -p other; echo ${word} > other/d.txt"
outs = ["other/d.txt"]
[stages.d.params]
word = "hello"

[stages.e]
kind = "command"
cmd = "echo e >> runs.log; cat other/d.txt other/d.txt > other/e.txt"
deps = ["other/d.txt"]
outs = ["other/e.txt"]
"#;

fn chain() -> Workspace {
    let w = Workspace::new(CHAIN);
    w.write("data/in.txt", "input\n");
    w
}

#[test]
fn second_run_of_unchanged_pipeline_runs_nothing() {
    let w = chain();
    let (code, st, _) = w.run(&[]);
    assert_eq!(code, 0);
    assert_eq!(
        st,
        expect(&[("a", "ran"), ("b", "ran"), ("c", "ran"), ("d", "ran"), ("e", "ran")])
    );
    assert_eq!(w.count_lines("runs.log"), 5);
    let (code, st, _) = w.run(&[]);
    assert_eq!(code, 0);
    assert!(st.values().all(|s| s == "cached"), "{st:?}");
    assert_eq!(w.count_lines("runs.log"), 5, "nothing may run again");
}

#[test]
fn param_change_reruns_exactly_the_downstream_closure() {
    let w = chain();
    w.run(&[]);
    let (code, st, _) = w.run(&["--set", "a.value=2"]);
    assert_eq!(code, 0);
    assert_eq!(
        st,
        expect(&[
            ("a", "ran"),
            ("b", "ran"),
            ("c", "ran"),
            ("d", "cached"),
            ("e", "cached")
        ])
    );
    assert_eq!(w.read("out/a.txt"), "value 2\n");
    // And the same through the file.
    w.set_pipeline(&CHAIN.replace("word = \"hello\"", "word = \"bye\""));
    let (_, st, _) = w.run(&[]);
    // a's value is back to 1 from the file: a and b come back from the cache of the first run,
    // c's input bytes (a size) did not change at all, and only d's closure runs.
    assert_eq!(
        st,
        expect(&[
            ("a", "restored"),
            ("b", "restored"),
            ("c", "cached"),
            ("d", "ran"),
            ("e", "ran")
        ])
    );
    assert_eq!(w.read("out/a.txt"), "value 1\n");
    assert_eq!(w.read("other/d.txt"), "bye\n");
}

#[test]
fn identical_upstream_bytes_stop_the_rerun() {
    let w = chain();
    w.run(&[]);
    // A new param that the command ignores: a reruns, writes the same bytes, b and c stay cached.
    w.set_pipeline(&CHAIN.replace("value = 1", "value = 1\nunused = 7"));
    let (_, st, _) = w.run(&[]);
    assert_eq!(st["a"], "ran");
    assert_eq!(st["b"], "cached");
    assert_eq!(st["c"], "cached");
    assert_eq!(w.count_lines("runs.log"), 6);
}

#[test]
fn input_content_not_timestamps_decides() {
    let w = chain();
    w.run(&[]);
    // Rewrite with the same bytes (new mtime): nothing reruns.
    w.write("data/in.txt", "input\n");
    let (_, st, _) = w.run(&[]);
    assert!(st.values().all(|s| s == "cached"), "{st:?}");
    // New bytes: a (dep) and b reruns.
    w.write("data/in.txt", "changed\n");
    let (_, st, v) = w.run(&[]);
    assert_eq!(st["a"], "ran");
    assert_eq!(st["b"], "ran");
    let reason = v["stages"][0]["reason"].as_str().unwrap();
    assert!(reason.contains("data/in.txt"), "{reason}");
}

#[test]
fn deleted_or_modified_output_is_restored_without_running() {
    let w = chain();
    w.run(&[]);
    fs::remove_file(w.path("out/b.txt")).unwrap();
    w.write("other/e.txt", "tampered\n");
    let (code, st, _) = w.run(&[]);
    assert_eq!(code, 0);
    assert_eq!(st["b"], "restored");
    assert_eq!(st["e"], "restored");
    assert_eq!(st["a"], "cached");
    assert_eq!(w.count_lines("runs.log"), 5, "restoring must not run the command");
    assert_eq!(w.read("out/b.txt"), "value 1\ninput\n");
    assert_eq!(w.read("other/e.txt"), "hello\nhello\n");
}

#[test]
fn corrupted_store_object_is_detected_and_recomputed() {
    let w = chain();
    w.run(&[]);
    let content = w.read("out/c.txt");
    // Corrupt every object in the store whose content is out/c.txt's.
    let mut corrupted = 0;
    for entry in walk(&w.path(".lfdpipe/cache/objects")) {
        if fs::read_to_string(&entry).ok().as_deref() == Some(content.as_str()) {
            let mut perms = fs::metadata(&entry).unwrap().permissions();
            #[allow(clippy::permissions_set_readonly_false)]
            perms.set_readonly(false);
            fs::set_permissions(&entry, perms).unwrap();
            fs::write(&entry, "garbage of the same kind\n").unwrap();
            corrupted += 1;
        }
    }
    assert_eq!(corrupted, 1);
    fs::remove_file(w.path("out/c.txt")).unwrap();
    let (code, st, v) = w.run(&[]);
    assert_eq!(code, 0);
    assert_eq!(st["c"], "ran", "{v}");
    let reason = v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "c")
        .unwrap()["reason"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(reason.contains("corrupt"), "{reason}");
    assert_eq!(w.read("out/c.txt"), content);
    // The object was replaced by a good one: a further deletion is restored.
    fs::remove_file(w.path("out/c.txt")).unwrap();
    let (_, st, _) = w.run(&[]);
    assert_eq!(st["c"], "restored");
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn kill_9_mid_stage_then_rerun_completes_the_work() {
    let w = Workspace::new(
        r#"
[stages.slow]
kind = "command"
cmd = "mkdir -p out; echo partial > out/x.txt; if [ -f slow.flag ]; then sleep 30; fi; echo complete > out/x.txt"
outs = ["out/x.txt"]

[stages.after]
kind = "command"
cmd = "cat out/x.txt > out/y.txt"
deps = ["out/x.txt"]
outs = ["out/y.txt"]
"#,
    );
    w.write("slow.flag", "");
    let mut child = Command::new(common::bin())
        .args(["run", "--json"])
        .current_dir(w.dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !w.path("out/x.txt").exists() {
        assert!(Instant::now() < deadline, "the stage never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert_eq!(w.read("out/x.txt"), "partial\n");
    fs::remove_file(w.path("slow.flag")).unwrap();
    // Nothing of the killed run is trusted: the stage is stale and runs again.
    let status = w.cmd(&["status", "--json"]);
    let sv: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(common::statuses(&sv)["slow"], "stale");
    let (code, st, _) = w.run(&[]);
    assert_eq!(code, 0);
    assert_eq!(st, expect(&[("slow", "ran"), ("after", "ran")]));
    assert_eq!(w.read("out/x.txt"), "complete\n");
    assert_eq!(w.read("out/y.txt"), "complete\n");
    // No temp files left in the store.
    let tmp: Vec<_> = fs::read_dir(w.path(".lfdpipe/cache/tmp")).unwrap().collect();
    assert!(tmp.is_empty(), "{tmp:?}");
}

#[test]
fn concurrent_runs_on_one_cache_stay_consistent() {
    let mut pipeline = String::new();
    for i in 0..6 {
        pipeline.push_str(&format!(
            "[stages.s{i}]\nkind = \"command\"\ncmd = \"echo s{i} >> runs.log; sleep 0.2; mkdir -p out; seq {i} 2000 > out/s{i}.txt\"\nouts = [\"out/s{i}.txt\"]\n\n"
        ));
    }
    pipeline.push_str("[stages.all]\nkind = \"command\"\ncmd = \"cat out/*.txt > total.txt\"\ndeps = [\"out\"]\nouts = [\"total.txt\"]\n");
    let w = Workspace::new(&pipeline);
    let spawn = || {
        Command::new(common::bin())
            .args(["run", "--json", "--jobs", "3"])
            .current_dir(w.dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(oa.status.success() && ob.status.success());
    // Each stage ran exactly once between the two runs; the other found its record.
    assert_eq!(w.count_lines("runs.log"), 6, "{}", w.read("runs.log"));
    let expected: String = (0..6)
        .map(|i| (i..=2000).map(|k| format!("{k}\n")).collect::<String>())
        .collect();
    assert_eq!(w.read("total.txt"), expected);
    let (_, st, _) = w.run(&[]);
    assert!(st.values().all(|s| s == "cached"), "{st:?}");
}

#[test]
fn independent_stages_run_in_parallel() {
    // Each stage waits (up to 10 s) until the other has started: only parallel runs succeed.
    let w = Workspace::new(
        r#"
[stages.left]
kind = "command"
cmd = "touch left.started; for i in $(seq 200); do [ -f right.started ] && break; sleep 0.05; done; [ -f right.started ] && echo l > left.txt"
outs = ["left.txt"]

[stages.right]
kind = "command"
cmd = "touch right.started; for i in $(seq 200); do [ -f left.started ] && break; sleep 0.05; done; [ -f left.started ] && echo r > right.txt"
outs = ["right.txt"]
"#,
    );
    let (code, st, _) = w.run(&["--jobs", "2"]);
    assert_eq!(code, 0, "{st:?}");
    assert_eq!(st, expect(&[("left", "ran"), ("right", "ran")]));
}

#[test]
fn a_failed_stage_skips_its_downstream_and_exits_1() {
    let w = chain();
    w.set_pipeline(
        &CHAIN
            .replace("wc -c out/b.txt > out/c.txt", "exit 3")
            .replace("echo b >> runs.log;", "echo b >> runs.log; echo 'boom on stderr' >&2;"),
    );
    let mut p = fs::read_to_string(w.path("lfdpipe.toml")).unwrap();
    p.push_str("\n[stages.f]\nkind = \"command\"\ncmd = \"cat out/c.txt > f.txt\"\ndeps = [\"out/c.txt\"]\nouts = [\"f.txt\"]\n");
    w.set_pipeline(&p);
    let (code, st, v) = w.run(&[]);
    assert_eq!(code, 1);
    assert_eq!(
        st,
        expect(&[
            ("a", "ran"),
            ("b", "ran"),
            ("c", "failed"),
            ("d", "ran"),
            ("e", "ran"),
            ("f", "skipped")
        ])
    );
    let c = v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "c")
        .unwrap();
    assert!(c["reason"].as_str().unwrap().contains("exit status 3"), "{c}");
    // Human output names the stage and the log.
    let out = w.cmd(&["run"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("stage `c` failed") && err.contains(".lfdpipe/logs/c.log"),
        "{err}"
    );
}

#[test]
fn a_stage_that_does_not_write_its_out_fails() {
    let w = Workspace::new("[stages.lazy]\nkind = \"command\"\ncmd = \"true\"\nouts = [\"never.txt\"]\n");
    let (code, _, v) = w.run(&[]);
    assert_eq!(code, 1);
    assert!(
        v["stages"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("did not write its declared out `never.txt`"),
        "{v}"
    );
}

#[test]
fn unchanged_inputs_are_not_rehashed() {
    let mut p = String::from("[stages.sum]\nkind = \"command\"\ncmd = \"cat data/* | wc -l > n.txt\"\ndeps = [\"data\"]\nouts = [\"n.txt\"]\n");
    p.push_str("[stages.glob]\nkind = \"command\"\ncmd = \"ls data/*.txt | wc -l > g.txt\"\ndeps = [\"data/*.txt\"]\nouts = [\"g.txt\"]\n");
    let w = Workspace::new(&p);
    for i in 0..300 {
        w.write(&format!("data/f{i}.txt"), &format!("{i}\n"));
        age(&w.path(&format!("data/f{i}.txt")));
    }
    // Files changed less than 2 s before they were hashed are not trusted (racy-clean rule):
    // `touch -d` moves the ctime to now, so wait that out.
    std::thread::sleep(std::time::Duration::from_millis(2100));
    let (_, _, v) = w.run(&[]);
    assert!(v["files_hashed"].as_u64().unwrap() >= 300);
    let (_, st, v) = w.run(&[]);
    assert!(st.values().all(|s| s == "cached"));
    // Outputs were written moments ago, so only they may be rehashed (racy-clean rule).
    assert!(v["files_hashed"].as_u64().unwrap() <= 2, "{v}");
    // A changed file with the same size and an old mtime is still noticed: its ctime moved.
    w.write("data/f7.txt", "8\n");
    age(&w.path("data/f7.txt"));
    std::thread::sleep(std::time::Duration::from_millis(2100));
    let (_, st, _) = w.run(&[]);
    assert_eq!(st["sum"], "ran");
    assert_eq!(st["glob"], "ran");
}

#[test]
fn directory_outputs_are_cached_and_restored_whole() {
    let w = Workspace::new(
        "[stages.gen]\nkind = \"command\"\ncmd = \"echo gen >> runs.log; mkdir -p tables/sub; echo 1 > tables/a.txt; echo 2 > tables/sub/b.txt\"\nouts = [\"tables\"]\n\
         [stages.use]\nkind = \"command\"\ncmd = \"cat tables/sub/b.txt tables/a.txt > use.txt\"\ndeps = [\"tables/sub/b.txt\", \"tables/a.txt\"]\nouts = [\"use.txt\"]\n",
    );
    let (_, st, _) = w.run(&[]);
    assert_eq!(st, expect(&[("gen", "ran"), ("use", "ran")]));
    fs::remove_file(w.path("tables/sub/b.txt")).unwrap();
    w.write("tables/extra.txt", "stray\n");
    let (_, st, _) = w.run(&[]);
    assert_eq!(st, expect(&[("gen", "restored"), ("use", "cached")]));
    assert_eq!(w.read("tables/sub/b.txt"), "2\n");
    assert!(
        !w.path("tables/extra.txt").exists(),
        "a restored directory holds exactly the recorded files"
    );
    assert_eq!(w.count_lines("runs.log"), 1);
}

#[test]
fn dry_run_and_status_run_nothing_and_explain() {
    let w = chain();
    let out = w.cmd(&["run", "--dry-run"]);
    assert!(out.status.success());
    assert!(!w.path("runs.log").exists());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("never ran in this workspace"), "{text}");
    w.run(&[]);
    fs::remove_file(w.path("out/a.txt")).unwrap();
    let out = w.cmd(&["status", "--json", "--set", "d.word=\"other\""]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let st = common::statuses(&v);
    assert_eq!(
        st,
        expect(&[
            ("a", "restorable"),
            ("b", "fresh"),
            ("c", "fresh"),
            ("d", "stale"),
            ("e", "stale")
        ])
    );
    let reasons: Vec<&str> = v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["reason"].as_str().unwrap())
        .collect();
    assert!(
        reasons[3].contains("param `word` changed (\"hello\" → \"other\")"),
        "{reasons:?}"
    );
    assert!(reasons[4].contains("upstream stage `d` is stale"), "{reasons:?}");
    assert_eq!(w.count_lines("runs.log"), 5);
}

#[test]
fn train_runs_a_stage_and_what_it_needs_only() {
    let w = chain();
    let out = w.cmd(&["train", "--stage", "b", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(common::statuses(&v), expect(&[("a", "ran"), ("b", "ran")]));
    let (_, st, _) = w.run(&["--stage", "e", "--force"]);
    assert_eq!(st, expect(&[("d", "ran"), ("e", "ran")]));
}

#[test]
fn moving_the_workspace_keeps_the_cache_valid() {
    let w = chain();
    w.run(&[]);
    let moved = tempfile::tempdir().unwrap();
    let status = Command::new("cp")
        .arg("-a")
        .arg(format!("{}/.", w.dir.path().display()))
        .arg(moved.path())
        .status()
        .unwrap();
    assert!(status.success());
    let out = Command::new(common::bin())
        .args(["run", "--json"])
        .current_dir(moved.path())
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(common::statuses(&v).values().all(|s| s == "cached"), "{v}");
}

#[test]
fn a_shared_cache_dir_restores_into_a_fresh_workspace() {
    let cache = tempfile::tempdir().unwrap();
    let w1 = chain();
    let c = cache.path().to_str().unwrap();
    // LFDPIPE_CACHE names it as --cache does.
    let out = Command::new(common::bin())
        .args(["run", "--json"])
        .current_dir(w1.dir.path())
        .env("LFDPIPE_CACHE", c)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        !w1.path(".lfdpipe/cache").exists(),
        "the cache is where LFDPIPE_CACHE says"
    );
    let w2 = chain();
    let out = w2.cmd(&["run", "--json", "--cache", c]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(common::statuses(&v).values().all(|s| s == "restored"), "{v}");
    assert!(!w2.path("runs.log").exists());
    assert_eq!(w2.read("out/c.txt"), w1.read("out/c.txt"));
}

#[test]
fn force_reruns_upstream_stages_and_single_only_the_named_ones() {
    let w = chain();
    w.run(&[]);
    assert_eq!(w.count_lines("runs.log"), 5);
    // --force reruns the stage and every stage upstream of it, as `dvc repro -f`.
    let (code, st, _) = w.run(&["--stage", "c", "--force"]);
    assert_eq!(code, 0);
    assert_eq!(st, expect(&[("a", "ran"), ("b", "ran"), ("c", "ran")]));
    assert_eq!(w.count_lines("runs.log"), 8);
    // --single: the named stage alone; what it needs is taken from the cache.
    let (code, st, _) = w.run(&["--stage", "c", "--force", "--single"]);
    assert_eq!(code, 0);
    assert_eq!(st, expect(&[("a", "cached"), ("b", "cached"), ("c", "ran")]));
    assert_eq!(w.read("runs.log").lines().last(), Some("c"));
    assert_eq!(w.count_lines("runs.log"), 9);
    // Without --force, --single runs the named stage only if it is stale.
    let (code, st, _) = w.run(&["--stage", "c", "--single"]);
    assert_eq!(code, 0);
    assert_eq!(st.get("c").map(String::as_str), Some("cached"));
    assert_eq!(w.count_lines("runs.log"), 9);
    // A missing output of a needed stage comes back from the cache.
    fs::remove_file(w.path("out/b.txt")).unwrap();
    let (code, st, _) = w.run(&["--stage", "c", "--force", "--single"]);
    assert_eq!(code, 0);
    assert_eq!(st, expect(&[("a", "cached"), ("b", "restored"), ("c", "ran")]));
    assert_eq!(w.count_lines("runs.log"), 10);
    // --help says what --force does.
    let help = String::from_utf8_lossy(&w.cmd(&["run", "--help"]).stdout).into_owned();
    assert!(help.contains("upstream") && help.contains("dvc repro -f"), "{help}");
    assert!(help.contains("--single"), "{help}");
}

#[test]
fn single_refuses_a_stale_needed_stage_before_anything_runs() {
    let w = chain();
    w.run(&[]);
    w.write("data/in.txt", "changed\n");
    let out = w.cmd(&["run", "--stage", "c", "--force", "--single"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--single") && e.contains("stage `a`") && e.contains("stale"),
        "{e}"
    );
    assert!(e.contains("data/in.txt"), "says why: {e}");
    assert_eq!(w.count_lines("runs.log"), 5, "nothing may run");
    // A dry run says the same.
    let out = w.cmd(&["run", "--dry-run", "--stage", "c", "--single"]);
    assert_eq!(out.status.code(), Some(2));
    // A stage between two named ones would be used as it is while the first reruns.
    let out = w.cmd(&["run", "--stage", "a", "--stage", "c", "--single"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("stage `b` needs `a`"), "{e}");
    // --single without --stage is a bad invocation.
    let out = w.cmd(&["run", "--single"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(w.count_lines("runs.log"), 5, "nothing may run");
}

#[test]
fn status_says_a_failed_stage_failed_when_and_where_its_log_is() {
    let w = Workspace::new(
        "[stages.ok]\nkind = \"command\"\ncmd = \"echo ok > ok.txt\"\nouts = [\"ok.txt\"]\n\
         [stages.bad]\nkind = \"command\"\ncmd = \"echo boom; exit 3\"\ndeps = [\"ok.txt\"]\nouts = [\"bad.txt\"]\n\
         [stages.after]\nkind = \"command\"\ncmd = \"cp bad.txt after.txt\"\ndeps = [\"bad.txt\"]\nouts = [\"after.txt\"]\n",
    );
    let (code, st, v) = w.run(&[]);
    assert_eq!(code, 1);
    assert_eq!(st, expect(&[("ok", "ran"), ("bad", "failed"), ("after", "skipped")]));
    let bad = &v["stages"][1];
    assert_eq!(bad["log"], ".lfdpipe/logs/bad.log", "{v}");
    let iso = |s: &str| {
        let b = s.as_bytes();
        s.len() == 20 && b[4] == b'-' && b[7] == b'-' && b[10] == b'T' && b[13] == b':' && s.ends_with('Z')
    };
    assert!(iso(bad["failed_at"].as_str().unwrap()), "{v}");

    let out = w.cmd(&["status"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find(|l| l.contains("bad (command)")).unwrap();
    assert!(line.trim_start().starts_with("failed"), "{text}");
    assert!(
        line.contains("exit status 3") && line.contains("log: .lfdpipe/logs/bad.log"),
        "{text}"
    );
    assert!(!text.contains("never ran"), "{text}");
    assert!(text.contains("upstream stage `bad` failed"), "{text}");

    let out = w.cmd(&["status", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let bad = &v["stages"][1];
    assert_eq!(bad["status"], "failed", "{v}");
    assert!(iso(bad["failed_at"].as_str().unwrap()), "{v}");
    let log = w.read(bad["log"].as_str().unwrap());
    assert!(log.contains("boom") && log.contains("failed"), "{log}");

    // Fixed, it runs and the failure is forgotten.
    w.set_pipeline(
        &w.read("lfdpipe.toml")
            .replace("echo boom; exit 3", "echo fine > bad.txt"),
    );
    let (code, _, _) = w.run(&[]);
    assert_eq!(code, 0);
    let out = w.cmd(&["status", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(common::statuses(&v).values().all(|s| s == "fresh"), "{v}");
    assert!(v["stages"][1].get("failed_at").is_none(), "{v}");
}

/// `fast`, then `slow`, which writes part of its out and sleeps unless `quick` exists.
const SLOW: &str = r#"
[stages.fast]
kind = "command"
cmd = "echo fast > fast.txt"
outs = ["fast.txt"]

[stages.slow]
kind = "command"
cmd = "echo partial > slow.txt; echo started > started; [ -f quick ] || sleep 20; echo done >> slow.txt"
deps = ["fast.txt"]
outs = ["slow.txt"]

[stages.last]
kind = "command"
cmd = "cat slow.txt > last.txt"
deps = ["slow.txt"]
outs = ["last.txt"]
"#;

/// Start `lfdpipe run` in `w`, wait until `slow` is running, send SIGINT (to lfdpipe alone, or
/// to its whole process group as a terminal's Ctrl-C does), and return how it ended.
fn interrupt_slow(w: &Workspace, whole_group: bool) -> std::process::Output {
    use std::os::unix::process::CommandExt;
    let _ = fs::remove_file(w.path("started"));
    let child = Command::new(common::bin())
        .arg("run")
        .current_dir(w.dir.path())
        .env_remove("LFDPIPE_CACHE")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !w.path("started").exists() {
        assert!(t.elapsed() < Duration::from_secs(30), "slow never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = child.id() as i32;
    // SAFETY: kill(2) with a pid (or process group) that this test spawned.
    let sent = unsafe { libc::kill(if whole_group { -pid } else { pid }, libc::SIGINT) };
    assert_eq!(sent, 0);
    let t = Instant::now();
    let out = child.wait_with_output().unwrap();
    assert!(t.elapsed() < Duration::from_secs(10), "it must not wait for the stage");
    out
}

#[test]
fn ctrl_c_stops_the_run_says_what_it_stopped_and_leaves_nothing_half_written() {
    for whole_group in [false, true] {
        let w = Workspace::new(SLOW);
        let out = interrupt_slow(&w, whole_group);
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(130), "{e}");
        let line = e.lines().last().unwrap();
        assert!(line.contains("interrupted") && line.contains("stage `slow`"), "{e}");
        assert!(line.contains("1 of 3 stages finished (`fast`)"), "{e}");
        assert!(line.contains("continue from the cache"), "{e}");
        assert_eq!(e.matches("interrupted").count(), 1, "one line: {e}");
        // Nothing of the interrupted stage is left, and its command is gone with lfdpipe.
        std::thread::sleep(Duration::from_millis(300));
        let left: Vec<String> = fs::read_dir(w.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("slow") || n.contains("last"))
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        let tmp: Vec<_> = fs::read_dir(w.path(".lfdpipe/cache/tmp")).unwrap().collect();
        assert!(tmp.is_empty(), "{tmp:?}");
        // Status does not call it failed; a rerun continues from the cache.
        let status = String::from_utf8_lossy(&w.cmd(&["status"]).stdout).into_owned();
        assert!(!status.contains("failed"), "{status}");
        w.write("quick", "");
        let (code, st, _) = w.run(&[]);
        assert_eq!(code, 0);
        assert_eq!(st, expect(&[("fast", "cached"), ("slow", "ran"), ("last", "ran")]));
        assert_eq!(w.read("slow.txt"), "partial\ndone\n");
    }
}

#[test]
fn verbose_prints_each_stages_log_and_is_a_flag_of_run() {
    let w =
        Workspace::new("[stages.say]\nkind = \"command\"\ncmd = \"echo hello from say; touch s\"\nouts = [\"s\"]\n");
    let out = w.cmd(&["run", "-v"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("hello from say"));
    let out = w.cmd(&["-v", "run"]);
    assert_eq!(out.status.code(), Some(2), "-v belongs to run, not to lfdpipe");
}
