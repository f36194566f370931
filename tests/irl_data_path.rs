//! The IRL data path through the binary: world demonstrators → trajectory tables → an MDP
//! (from the world, and estimated from the frames) → feature expectations → IRL and IRLF.
//! numpy recomputes the expectations, initial distributions and rewards from the Parquet
//! tables alone (tests/peers/check_irl_tables.py).

use crate::common;
use lfdpipe_sim::gridworld;
use std::process::Command;

fn pipeline() -> String {
    let edges = "[0.5, 1.5, 2.5, 3.5]";
    let all = [edges; 5].join(", ");
    format!(
        r#"
[stages.demos]
kind = "demos"
outs = ["out/demos"]
[stages.demos.params]
world = "irlf-gridworld"
scenario = "contrasting"
success = 5
failure = 5
seed = 3

[stages.world-mdp]
kind = "mdp"
outs = ["out/world-mdp"]
[stages.world-mdp.params]
world = "irlf-gridworld"

[stages.data-mdp]
kind = "mdp"
deps = ["out/demos"]
outs = ["out/data-mdp"]
[stages.data-mdp.params]
state_edges = [{all}]
action_edges = [{edges}]

[stages.fe]
kind = "feature-expectations"
deps = ["out/demos", "out/world-mdp"]
outs = ["out/fe"]
[stages.fe.params]
discount = 0.9

[stages.irlf]
kind = "irl"
deps = ["out/world-mdp", "out/fe"]
outs = ["out/irlf"]
[stages.irlf.params]
method = "irlf-annealed"
discount = 0.9
iterations = 20
world = "irlf-gridworld"
scenario = "contrasting"

[stages.irl]
kind = "irl"
deps = ["out/world-mdp", "out/fe"]
outs = ["out/irl"]
[stages.irl.params]
method = "irl"
discount = 0.9
iterations = 20
"#
    )
}

#[test]
fn demonstrations_to_rewards_agree_with_numpy() {
    let ws = common::Workspace::new(&pipeline());
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    // The estimated MDP: every observed step of the deterministic world is recovered exactly.
    let (info, rows) = lfdpipe_table::read_transitions(&ws.path("out/data-mdp/transitions.parquet")).unwrap();
    assert_eq!((info.n_states, info.n_actions, info.n_features), (3125, 5, 25));
    let frames = lfdpipe_table::Frames::read(&ws.path("out/demos/frames.parquet")).unwrap();
    let mut checked = 0;
    for r in 1..frames.len() {
        if frames.episode_index[r] != frames.episode_index[r - 1] {
            continue;
        }
        let v = |row: usize| frames.state_of(row).iter().map(|&x| x as usize).collect::<Vec<_>>();
        let (s, n) = (v(r - 1), v(r));
        let s = gridworld::state_index(s[0], s[1], s[2], s[3], s[4]);
        let a = frames.action_of(r - 1)[0] as usize;
        let want = gridworld::state_index(n[0], n[1], n[2], n[3], n[4]);
        assert_eq!(gridworld::next_state(s, a), want, "the demonstrations follow the world");
        let p = rows.iter().find(|x| x.0 == s && x.1 == a && x.2 == want).map(|x| x.3);
        assert_eq!(p, Some(1.0));
        checked += 1;
    }
    assert!(checked >= 100, "{checked}");
    let (_, world_rows) = lfdpipe_table::read_transitions(&ws.path("out/world-mdp/transitions.parquet")).unwrap();
    assert_eq!(world_rows.len(), 3125 * 5);
    // Learning curves: IRLF's carries λ and the ground-truth values, IRL's has no λ.
    let curve = lfdpipe_table::MetricsTable::read(&ws.path("out/irlf/curve.parquet")).unwrap();
    assert_eq!(curve.rows, 20);
    assert!(curve.number("v_d_test").unwrap().iter().all(|v| v.is_some()));
    let last_lambda = curve.number("lambda").unwrap()[19].unwrap();
    assert!((last_lambda - 5.0 * 0.96f64.powi(19)).abs() < 1e-9, "{last_lambda}");
    let irl = lfdpipe_table::MetricsTable::read(&ws.path("out/irl/curve.parquet")).unwrap();
    assert!(irl.number("lambda").unwrap().iter().all(|v| v.is_none()));
    assert!(
        irl.number("v_d_test").unwrap().iter().all(|v| v.is_none()),
        "no ground truth given"
    );
    // The independent recomputation.
    let ok = Command::new("python3")
        .args(["-c", "import numpy, pandas, pyarrow"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(std::env::var_os("LFDPIPE_SKIP_PEERS").is_some(), "python3 with numpy, pandas and pyarrow is needed: pip install -r tests/peers/requirements.txt (or set LFDPIPE_SKIP_PEERS=1)");
        return;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_irl_tables.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(ws.path("out"))
        .args(["0.9", "15"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_data_path_explains_what_is_missing() {
    let cases = [
        (
            pipeline().replace(
                "deps = [\"out/world-mdp\", \"out/fe\"]\nouts = [\"out/irl\"]",
                "deps = [\"out/fe\"]\nouts = [\"out/irl\"]",
            ),
            1,
            "no `transitions` table among the deps",
        ),
        (
            pipeline().replace(
                "world = \"irlf-gridworld\"\n\n[stages.data-mdp]",
                "world = \"gridworld\"\n\n[stages.data-mdp]",
            ),
            2,
            "irlf-gridworld, factory",
        ),
        (
            pipeline().replace("action_edges = [[0.5, 1.5, 2.5, 3.5]]", "action_edges = [[1.5, 0.5]]"),
            2,
            "strictly increasing",
        ),
        (
            pipeline().replace(
                "scenario = \"contrasting\"\nsuccess",
                "scenario = \"sideways\"\nsuccess",
            ),
            2,
            "unknown gridworld scenario",
        ),
    ];
    for (p, code, needle) in cases {
        let ws = common::Workspace::new(&p);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{needle}: {err}");
        assert!(err.contains(needle), "`{needle}` not in: {err}");
    }
}

#[test]
fn synth_recordings_reach_irl_through_ingest() {
    let p = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "irlf-gridworld-contrasting"
episodes = 8
seed = 4
format = "mcap"

[stages.demos]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/demos"]
[stages.demos.params]
map = "out/rec/map.toml"

[stages.world-mdp]
kind = "mdp"
outs = ["out/world-mdp"]
[stages.world-mdp.params]
world = "irlf-gridworld"

[stages.fe]
kind = "feature-expectations"
deps = ["out/demos", "out/world-mdp"]
outs = ["out/fe"]
[stages.fe.params]
discount = 0.9

[stages.irlf]
kind = "irl"
deps = ["out/world-mdp", "out/fe"]
outs = ["out/irlf"]
[stages.irlf.params]
method = "irlf"
discount = 0.9
iterations = 5
"#;
    let ws = common::Workspace::new(p);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    // The frames are exactly the simulated demonstrations.
    let frames = lfdpipe_table::Frames::read(&ws.path("out/demos/frames.parquet")).unwrap();
    let episodes = lfdpipe_table::read_episodes(&ws.path("out/demos/episodes.parquet")).unwrap();
    assert_eq!(episodes.len(), 8);
    let mut row = 0;
    for k in 0..8u64 {
        let (steps, success) = lfdpipe_sim::synth::tabular::GRID_CONTRASTING
            .demonstration(4, k)
            .unwrap();
        let e = &episodes[k as usize];
        assert_eq!(e.label == lfdpipe_table::Label::Success, success);
        assert_eq!(e.length as usize, steps.len());
        for &(s, a) in &steps {
            let (rx, ry, ox, oy, dir) = gridworld::decode(s);
            assert_eq!(
                frames.state_of(row),
                &[rx as f32, ry as f32, ox as f32, oy as f32, dir as f32]
            );
            assert_eq!(frames.action_of(row), &[a as f32]);
            row += 1;
        }
    }
    let fe = lfdpipe_table::read_expectations(&ws.path("out/fe/expectations.parquet")).unwrap();
    assert_eq!(fe.len(), 2, "success and failure");
    assert!(ws.path("out/irlf/weights.parquet").exists());
}

#[test]
fn irlf_recordings_open_in_rosbags_and_mcap_with_the_simulated_steps() {
    let ok = Command::new("python3")
        .args(["-c", "import rosbags, mcap_ros2"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("LFDPIPE_SKIP_PEERS").is_some(),
            "python peers missing: pip install -r tests/peers/requirements.txt"
        );
        return;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/dump_recording.py");
    for format in ["mcap", "ros1", "ros2-db3", "ros2-mcap"] {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new(common::bin())
            .args([
                "synth",
                "irlf-gridworld-complementary",
                "--episodes",
                "2",
                "--seed",
                "9",
                "--format",
                format,
                "--json",
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let files: Vec<String> = v["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap().to_string())
            .collect();
        assert_eq!(files.len(), 2, "{v}");
        for (k, file) in files.iter().enumerate() {
            let dump = Command::new("python3").arg(&script).arg(file).output().unwrap();
            assert!(
                dump.status.success(),
                "{format}: {}",
                String::from_utf8_lossy(&dump.stderr)
            );
            let msgs: Vec<serde_json::Value> = String::from_utf8_lossy(&dump.stdout)
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect();
            let (steps, success) = lfdpipe_sim::synth::tabular::GRID_COMPLEMENTARY
                .demonstration(9, k as u64)
                .unwrap();
            let states: Vec<&serde_json::Value> = msgs.iter().filter(|m| m["topic"] == "/irlf/state").collect();
            let actions: Vec<&serde_json::Value> = msgs.iter().filter(|m| m["topic"] == "/irlf/action").collect();
            assert_eq!(states.len(), steps.len(), "{format} {file}");
            for (j, &(s, a)) in steps.iter().enumerate() {
                assert_eq!(states[j]["fields"]["index"], s as u64, "{format} step {j}");
                let (rx, ry, ox, oy, dir) = gridworld::decode(s);
                let vars: Vec<f64> = [rx, ry, ox, oy, dir].iter().map(|&x| x as f64).collect();
                assert_eq!(states[j]["fields"]["vars"], serde_json::json!(vars));
                assert_eq!(actions[j]["fields"]["index"], a as u64);
            }
            let outcome: Vec<&serde_json::Value> = msgs.iter().filter(|m| m["topic"] == "/irlf/outcome").collect();
            assert_eq!(outcome.len(), 1);
            assert_eq!(
                outcome[0]["fields"]["data"],
                if success { "success" } else { "failure" }
            );
        }
    }
}

#[test]
fn a_users_own_mdp_tables_written_by_pyarrow_are_learned_from() {
    let ok = Command::new("python3")
        .args(["-c", "import numpy, pyarrow"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("LFDPIPE_SKIP_PEERS").is_some(),
            "python peers missing: pip install -r tests/peers/requirements.txt"
        );
        return;
    }
    let ws = common::Workspace::new(
        r#"
[stages.learn]
kind = "irl"
deps = ["mdp", "fe"]
outs = ["out"]
[stages.learn.params]
method = "irl"
horizon = 6
discount = 1.0
iterations = 3000
learning_rate = 1.0
init_scale = 0.0
"#,
    );
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/user_mdp.py");
    let gen = Command::new("python3").arg(script).arg(ws.path("")).output().unwrap();
    assert!(gen.status.success(), "{}", String::from_utf8_lossy(&gen.stderr));
    let (code, _, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    let sets = lfdpipe_table::read_expectations(&ws.path("out/expectations.parquet")).unwrap();
    let get = |kind: &str| {
        sets.iter()
            .find(|e| e.dataset == "success" && e.kind == kind)
            .unwrap()
            .values
            .clone()
    };
    let (model, empirical) = (get("model"), get("empirical"));
    let numpy: Vec<f64> = String::from_utf8_lossy(&gen.stdout)
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(empirical, numpy, "the expectations numpy wrote are read back exactly");
    let gap: f64 = model
        .iter()
        .zip(&empirical)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        gap < 1e-3,
        "IRL matches numpy's soft-optimal expert: ‖μ^π − μ̃‖ = {gap}, {model:?} vs {empirical:?}"
    );
}

/// Recorded gridworld demonstrations → ingest → the world's MDP → feature expectations → irl,
/// every learning setting at its default (`label` overrides the map's labels when given).
fn default_chain(fe_params: &str, irl_params: &str, label: Option<&str>) -> common::Workspace {
    let map = match label {
        Some(l) => format!(
            "fps = 1\nclock = \"log_time\"\nalign = \"asof\"\nmax_staleness = 1.5\nstate_names = [\"rx\", \"ry\", \"ox\", \"oy\", \"dir\"]\naction_names = [\"action\"]\n[state]\n\"/irlf/state\" = [\"vars[0]\", \"vars[1]\", \"vars[2]\", \"vars[3]\", \"vars[4]\"]\n[action]\n\"/irlf/action\" = [\"index\"]\n[episode]\nsplit = \"recording\"\nlabel = \"{l}\"\n"
        ),
        None => String::new(),
    };
    let (map_path, demo_deps) = if label.is_some() {
        ("map.toml", r#"["out/rec", "map.toml"]"#)
    } else {
        ("out/rec/map.toml", r#"["out/rec"]"#)
    };
    let ws = common::Workspace::new(&format!(
        r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "irlf-gridworld-contrasting"
episodes = 30
seed = 4
format = "mcap"

[stages.demos]
kind = "ingest"
deps = {demo_deps}
outs = ["out/demos"]
[stages.demos.params]
map = "{map_path}"

[stages.world-mdp]
kind = "mdp"
outs = ["out/world-mdp"]
[stages.world-mdp.params]
world = "irlf-gridworld"

[stages.fe]
kind = "feature-expectations"
deps = ["out/demos", "out/world-mdp"]
outs = ["out/fe"]
[stages.fe.params]
{fe_params}

[stages.irl]
kind = "irl"
deps = ["out/world-mdp", "out/fe"]
outs = ["out/irl"]
[stages.irl.params]
{irl_params}
"#
    ));
    if label.is_some() {
        ws.write("map.toml", &map);
    }
    ws
}

/// Issue 24: with every setting at its default the chain converges on recorded demonstrations
/// (it used to stop at a gradient of 1 % of its start, or never converge when the feature
/// expectations summed whole demonstrations while irl planned over 15 steps).
#[test]
fn the_irl_chain_at_its_defaults_converges_on_ingested_recordings() {
    let ws = default_chain("", "", None);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    let curve = lfdpipe_table::MetricsTable::read(&ws.path("out/irl/curve.parquet")).unwrap();
    let g = curve.number("grad_norm").unwrap();
    let (first, last) = (g[0].unwrap(), g[g.len() - 1].unwrap());
    assert!(
        last < 0.01 * first,
        "gradient norm {first} → {last} in {} iterations",
        g.len()
    );
    assert!(g.len() < 1000, "stopped at the tolerance: {} iterations", g.len());
    let sets = lfdpipe_table::read_expectations(&ws.path("out/irl/expectations.parquet")).unwrap();
    let get = |kind: &str| {
        sets.iter()
            .find(|e| e.dataset == "success" && e.kind == kind)
            .unwrap()
            .values
            .clone()
    };
    let gap = get("model")
        .iter()
        .zip(get("empirical"))
        .map(|(m, e)| (m - e).abs())
        .fold(0.0, f64::max);
    assert!(gap < 1e-3, "the learned policy's feature expectations are off by {gap}");
    // The reward per state in the state's own units: each state's variables (the world's
    // integer values) and the mean over actions of reward.parquet's rows.
    let by_state = lfdpipe_table::MetricsTable::read(&ws.path("out/irl/reward_by_state.parquet")).unwrap();
    assert_eq!(by_state.rows, 3125);
    let (_, reward) = lfdpipe_table::read_parquet(&ws.path("out/irl/reward.parquet"))
        .map(|t| ((), t.concat().unwrap()))
        .unwrap();
    let r_sa = reward
        .column_by_name("r")
        .unwrap()
        .as_any()
        .downcast_ref::<arrow::array::Float64Array>()
        .unwrap()
        .clone();
    let r = by_state.number("r").unwrap();
    let rx = by_state.number("rx").unwrap();
    let dir = by_state.number("dir").unwrap();
    for s in [0usize, 1, 7, 624, 3124] {
        let (x, _, _, _, d) = gridworld::decode(s);
        assert_eq!((rx[s], dir[s]), (Some(x as f64), Some(d as f64)), "state {s}");
        let mean = (0..5).map(|a| r_sa.value(s * 5 + a)).sum::<f64>() / 5.0;
        assert!((r[s].unwrap() - mean).abs() < 1e-12, "state {s}: {:?} vs {mean}", r[s]);
    }
}

/// Issue 24: a horizon or discount that differs between feature-expectations and irl is
/// refused before learning, naming both values and where each was set; an irlf method without
/// failed demonstrations is refused naming the labels.
#[test]
fn the_irl_chain_refuses_settings_that_disagree() {
    let cases = [
        (
            "horizon = 0",
            "",
            "whole demonstrations (horizon = 0), set by param `horizon` of stage `fe`",
            "plans over horizon = 15, set by the default of stage `irl`",
        ),
        (
            "",
            "horizon = 10",
            "horizon = 15, set by the default of stage `fe`",
            "horizon = 10, set by param `horizon` of stage `irl`",
        ),
        (
            "discount = 0.9",
            "",
            "discount = 0.9, set by param `discount` of stage `fe`",
            "discount = 1, set by the default of stage `irl`",
        ),
    ];
    for (fe, irl, theirs, ours) in cases {
        let ws = default_chain(fe, irl, None);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "fe `{fe}`, irl `{irl}`: {err}");
        assert!(
            err.contains(theirs) && err.contains(ours),
            "fe `{fe}`, irl `{irl}`: {err}"
        );
        assert!(!ws.path("out/irl").exists(), "nothing written: {err}");
    }
    let ws = default_chain("", "method = \"irlf\"", Some("success"));
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("method `irlf` learns from failed demonstrations too") && err.contains("labelled `failure`"),
        "{err}"
    );
    // The same chain with the default method (irl) runs on successes alone.
    ws.set_pipeline(&ws.read("lfdpipe.toml").replace("method = \"irlf\"", ""));
    let (code, _, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
}

/// Issue 24: held-out evaluation. feature-expectations holds out a seeded share of the
/// episodes; irl scores its policy on the training and the held-out steps (mean ln π_t(a|s),
/// the feature-expectation gap), and pandas recomputes the log-likelihoods from policy.parquet
/// and steps.parquet alone.
#[test]
fn irl_scores_its_policy_on_held_out_demonstrations() {
    let ws = default_chain("test_fraction = 0.3\nsplit_seed = 2", "", None);
    let (code, _, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    let eval = lfdpipe_table::MetricsTable::read(&ws.path("out/irl/evaluation.parquet")).unwrap();
    let split = eval.text("split").unwrap();
    let dataset = eval.text("dataset").unwrap();
    let ll = eval.number("log_likelihood").unwrap();
    let uniform = eval.number("uniform_log_likelihood").unwrap();
    let gap = eval.number("fe_gap").unwrap();
    let row = |s: &str, d: &str| {
        (0..eval.rows)
            .find(|&i| split[i] == s && dataset[i] == d)
            .unwrap_or_else(|| panic!("no {s}/{d} row"))
    };
    let (train, test) = (row("train", "success"), row("test", "success"));
    assert!((uniform[test].unwrap() + 5f64.ln()).abs() < 1e-12);
    for i in [train, test] {
        assert!(ll[i].unwrap() > uniform[i].unwrap(), "better than chance: {:?}", ll[i]);
        assert!(gap[i].unwrap().is_finite());
    }
    assert!(gap[train].unwrap() < 1e-3, "trained to the tolerance: {:?}", gap[train]);
    // The held-out episodes are not in the training expectations.
    let fe = lfdpipe_table::read_expectations(&ws.path("out/fe/expectations.parquet")).unwrap();
    assert!(fe.iter().any(|e| e.dataset == "success-test"));
    if !common::peers_available("pandas, pyarrow, numpy") {
        return;
    }
    let script = r#"
import sys, json, numpy as np, pandas as pd
policy = pd.read_parquet(sys.argv[1] + "/out/irl/policy.parquet")
steps = pd.read_parquet(sys.argv[1] + "/out/fe/steps.parquet")
m = steps.merge(policy, on=["t", "s", "a"], how="left").fillna({"p": 0.0})
m["ll"] = np.log(np.maximum(m.p, np.finfo(np.float32).tiny))
print(json.dumps({f"{k[0]}/{k[1]}": v for k, v in m.groupby(["split", "dataset"]).ll.mean().items()}))
"#;
    let out = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(ws.path(""))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let want: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for i in 0..eval.rows {
        let w = want[format!("{}/{}", split[i], dataset[i])].as_f64().unwrap();
        assert!(
            (w - ll[i].unwrap()).abs() < 1e-9,
            "{}/{}: pandas {w}, lfdpipe {:?}",
            split[i],
            dataset[i],
            ll[i]
        );
    }
}

/// Recorded gridworld demonstrations whose state is (rx, ry, dir), with the object's x as an
/// extra column → an MDP estimated from the frames with the features `features` → the chain at
/// its defaults (irl drawing its heat map over `heatmap`).
fn user_features_chain(features: &str, heatmap: &str) -> common::Workspace {
    let ws = common::Workspace::new(&format!(
        r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "irlf-gridworld-contrasting"
episodes = 30
seed = 4
format = "mcap"

[stages.demos]
kind = "ingest"
deps = ["out/rec", "map.toml"]
outs = ["out/demos"]
[stages.demos.params]
map = "map.toml"

[stages.mdp]
kind = "mdp"
deps = ["out/demos/frames.parquet"]
outs = ["out/mdp"]
[stages.mdp.params]
state_edges = [[0.5, 1.5, 2.5, 3.5], [0.5, 1.5, 2.5, 3.5], [0.5, 1.5, 2.5, 3.5]]
action_edges = [[0.5, 1.5, 2.5, 3.5]]
features = {features}

[stages.fe]
kind = "feature-expectations"
deps = ["out/demos", "out/mdp"]
outs = ["out/fe"]

[stages.irl]
kind = "irl"
deps = ["out/mdp", "out/fe"]
outs = ["out/irl"]
[stages.irl.params]
{heatmap}
"#
    ));
    ws.write(
        "map.toml",
        "fps = 1\nclock = \"log_time\"\nalign = \"asof\"\nmax_staleness = 1.5\n\
         state_names = [\"rx\", \"ry\", \"dir\"]\naction_names = [\"action\"]\n\
         [state]\n\"/irlf/state\" = [\"vars[0]\", \"vars[1]\", \"vars[4]\"]\n\
         [action]\n\"/irlf/action\" = [\"index\"]\n\
         [columns]\n\"observation.object_x\" = { topic = \"/irlf/state\", field = \"vars[2]\" }\n\
         [episode]\nsplit = \"recording\"\nlabel = { topic = \"/irlf/outcome\", field = \"data\" }\n",
    );
    ws
}

/// Issue 24: features the user names — one-hot over one element's bins, a bin centre, and a
/// recorded column's mean per state — are what the estimated MDP carries (numpy recomputes
/// the last two from frames.parquet); the chain converges on them at its defaults, and irl
/// draws the learned reward over two chosen state variables.
#[test]
fn irl_learns_from_features_the_user_names() {
    let ws = user_features_chain(
        r#"["onehot:rx", "centre:ry", "column:observation.object_x"]"#,
        r#"heatmap = ["rx", "dir"]"#,
    );
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    let info = lfdpipe_table::read_transitions(&ws.path("out/mdp/transitions.parquet"))
        .unwrap()
        .0;
    assert_eq!(
        info.feature_names,
        [
            "rx=bin0",
            "rx=bin1",
            "rx=bin2",
            "rx=bin3",
            "rx=bin4",
            "centre(ry)",
            "mean(observation.object_x)"
        ]
    );
    let out = Command::new("python3")
        .arg(common::peer_script("check_mdp_features.py"))
        .arg(ws.path("out/demos/frames.parquet"))
        .arg(ws.path("out/mdp"))
        .args(["observation.object_x", "1"])
        .output()
        .expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let diffs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (name, d) in diffs.as_object().unwrap() {
        assert!(d.as_f64().unwrap() < 1e-9, "feature {name}: numpy differs by {d}");
    }
    let curve = lfdpipe_table::MetricsTable::read(&ws.path("out/irl/curve.parquet")).unwrap();
    let g = curve.number("grad_norm").unwrap();
    let (first, last) = (g[0].unwrap(), g[g.len() - 1].unwrap());
    assert!(
        last < 0.01 * first,
        "gradient norm {first} → {last} in {} iterations",
        g.len()
    );
    let sets = lfdpipe_table::read_expectations(&ws.path("out/irl/expectations.parquet")).unwrap();
    let get = |kind: &str| {
        sets.iter()
            .find(|e| e.dataset == "success" && e.kind == kind)
            .unwrap()
            .values
            .clone()
    };
    let gap = get("model")
        .iter()
        .zip(get("empirical"))
        .map(|(m, e)| (m - e).abs())
        .fold(0.0, f64::max);
    assert!(gap < 1e-3, "the learned policy's feature expectations are off by {gap}");
    assert!(std::fs::read(ws.path("out/irl/reward_heatmap.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    let svg = ws.read("out/irl/reward_heatmap.svg");
    assert!(
        svg.contains(">\nrx\n<") && svg.contains(">\ndir\n<"),
        "the axes are named"
    );
}

/// Issue 24: a feature or heat-map variable that names nothing is refused (exit 2) before
/// anything is learned, naming what there is.
#[test]
fn user_features_that_name_nothing_are_refused() {
    let cases = [
        (
            r#"["centre:speed"]"#,
            "",
            "names state element `speed`, but the state's elements are rx, ry, dir",
        ),
        (
            r#"["column:observation.nope"]"#,
            "",
            "feature column `observation.nope`: the frames have no such column",
        ),
        (r#"["onehot", "bins:rx"]"#, "", "\"bins:rx\" is not a feature"),
        (
            r#"["onehot"]"#,
            r#"heatmap = ["rx", "theta"]"#,
            "the MDP has no state variable `theta`; its variables are rx, ry, dir",
        ),
    ];
    for (features, heatmap, want) in cases {
        let ws = user_features_chain(features, heatmap);
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{features} {heatmap}: {err}");
        assert!(err.contains(want), "{features} {heatmap}: {err}");
        assert!(!ws.path("out/irl/weights.parquet").exists());
    }
}

/// Issue 23: `predict` with an IRL policy scores every frame of a dataset: its state and action
/// binned as the MDP bins them, the policy's probability of each action at its step (the last
/// step's beyond the horizon), checked here against policy.parquet and the gridworld's own
/// state index; a dataset the MDP cannot bin is refused (exit 2).
#[test]
fn predict_scores_a_dataset_with_an_irl_policy() {
    let ws = default_chain("", "", None);
    let (code, _, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    let out = ws.cmd(&["predict", "out/irl", "out/demos", "--out", "out/pred", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = lfdpipe_table::Frames::read(&ws.path("out/demos/frames.parquet")).unwrap();
    assert_eq!(summary["frames"].as_u64(), Some(frames.len() as u64), "{summary}");
    let (horizon, rows) = lfdpipe_table::read_policy(&ws.path("out/irl/policy.parquet")).unwrap();
    let policy: std::collections::HashMap<(usize, usize, usize), f64> =
        rows.iter().map(|&(t, s, a, p)| ((t, s, a), p)).collect();
    let pred = lfdpipe_table::MetricsTable::read(&ws.path("out/pred/predictions.parquet")).unwrap();
    let ints = |name: &str| {
        pred.number(name)
            .unwrap()
            .iter()
            .map(|x| x.unwrap() as usize)
            .collect::<Vec<_>>()
    };
    let (t, s, a) = (ints("t"), ints("s"), ints("a"));
    let p = pred.number("p_action").unwrap();
    let mut log_sum = 0.0;
    for r in 0..frames.len() {
        let st: Vec<usize> = frames.state_of(r).iter().map(|&x| x as usize).collect();
        let (rx, ry, ox, oy, dir) = gridworld::decode(s[r]);
        assert_eq!(st, [rx, ry, ox, oy, dir], "frame {r}: the MDP's state index");
        assert_eq!(a[r], frames.action_of(r)[0] as usize);
        let want = policy.get(&(t[r].min(horizon - 1), s[r], a[r])).copied().unwrap_or(0.0);
        assert_eq!(p[r], Some(want), "frame {r}");
        log_sum += want.ln();
    }
    let ll = summary["log_likelihood"].as_f64().unwrap();
    assert!((ll - log_sum / frames.len() as f64).abs() < 1e-12);
    // The policy learned from the successes explains them better than a uniform one, and the
    // failed demonstrations worse.
    let episodes = lfdpipe_table::read_episodes(&ws.path("out/demos/episodes.parquet")).unwrap();
    let mean_of = |label: lfdpipe_table::Label| {
        let eps: Vec<i64> = episodes
            .iter()
            .filter(|e| e.label == label)
            .map(|e| e.episode_index)
            .collect();
        let lp: Vec<f64> = (0..frames.len())
            .filter(|&r| eps.contains(&frames.episode_index[r]))
            .map(|r| p[r].unwrap().ln())
            .collect();
        lp.iter().sum::<f64>() / lp.len() as f64
    };
    let uniform = summary["uniform_log_likelihood"].as_f64().unwrap();
    let (success, failure) = (
        mean_of(lfdpipe_table::Label::Success),
        mean_of(lfdpipe_table::Label::Failure),
    );
    assert!(
        success > uniform && failure < uniform,
        "success {success}, failure {failure}, uniform {uniform}"
    );
    // A dataset of two state elements cannot be binned by the gridworld's five.
    let mut other = lfdpipe_table::Frames {
        fps: 1.0,
        state_names: vec!["x".into(), "y".into()],
        action_names: vec!["action".into()],
        ..Default::default()
    };
    other.push(0, 0, 0, &[1.0, 2.0], &[0.0]);
    std::fs::create_dir_all(ws.path("other")).unwrap();
    other.write(&ws.path("other/frames.parquet")).unwrap();
    let ep = lfdpipe_table::Episode {
        episode_index: 0,
        source: "x".into(),
        source_blake3: String::new(),
        label: lfdpipe_table::Label::Success,
        sketch: Vec::new(),
        length: 1,
        dataset_from_index: 0,
        dataset_to_index: 1,
        t_start_ns: 0,
        t_end_ns: 0,
    };
    lfdpipe_table::write_episodes(&ws.path("other/episodes.parquet"), &[ep]).unwrap();
    let out = ws.cmd(&["predict", "out/irl", "other", "--out", "out/pred2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("2 state and 1 action element(s), the MDP bins 5 and 1"),
        "{err}"
    );
}
