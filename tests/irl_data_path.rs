//! The IRL data path through the binary: world demonstrators → trajectory tables → an MDP
//! (from the world, and estimated from the frames) → feature expectations → IRL and IRLF.
//! numpy recomputes the expectations, initial distributions and rewards from the Parquet
//! tables alone (tests/peers/check_irl_tables.py).

mod common;
use lfdpipe::sim::gridworld;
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
    let (info, rows) = lfdpipe::table::mdp::read_transitions(&ws.path("out/data-mdp/transitions.parquet")).unwrap();
    assert_eq!((info.n_states, info.n_actions, info.n_features), (3125, 5, 25));
    let frames = lfdpipe::table::Frames::read(&ws.path("out/demos/frames.parquet")).unwrap();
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
    let (_, world_rows) = lfdpipe::table::mdp::read_transitions(&ws.path("out/world-mdp/transitions.parquet")).unwrap();
    assert_eq!(world_rows.len(), 3125 * 5);
    // Learning curves: IRLF's carries λ and the ground-truth values, IRL's has no λ.
    let curve = lfdpipe::table::metrics::MetricsTable::read(&ws.path("out/irlf/curve.parquet")).unwrap();
    assert_eq!(curve.rows, 20);
    assert!(curve.number("v_d_test").unwrap().iter().all(|v| v.is_some()));
    let last_lambda = curve.number("lambda").unwrap()[19].unwrap();
    assert!((last_lambda - 5.0 * 0.96f64.powi(19)).abs() < 1e-9, "{last_lambda}");
    let irl = lfdpipe::table::metrics::MetricsTable::read(&ws.path("out/irl/curve.parquet")).unwrap();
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
        .arg("0.9")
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
