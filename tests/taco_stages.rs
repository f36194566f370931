//! TACO's stages through the binary, on simulated recordings: synth → ingest → taco (each
//! method) → taco-eval. The model files are checked by an independent reader (Python's
//! `safetensors` + numpy redo the sub-policies and the alignment and must agree with
//! segments.parquet), the metrics have their rows, and bad params are refused up front.

use crate::common;

const PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "navworld"
episodes = 24
seed = 3
format = "mcap"

[stages.held-rec]
kind = "synth"
outs = ["out/held-rec"]
[stages.held-rec.params]
world = "navworld"
episodes = 6
seed = 4
format = "mcap"

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"

[stages.held]
kind = "ingest"
deps = ["out/held-rec"]
outs = ["out/held"]
[stages.held.params]
map = "out/held-rec/map.toml"

[stages.taco]
kind = "taco"
deps = ["out/data"]
outs = ["out/taco"]
[stages.taco.params]
method = "taco"
episodes = 20
epochs = 6
hidden = [16]

[stages.gt]
kind = "taco"
deps = ["out/data"]
outs = ["out/gt"]
[stages.gt.params]
method = "gt-bc"
epochs = 6
hidden = [16]

[stages.gru]
kind = "taco"
deps = ["out/data"]
outs = ["out/gru"]
[stages.gru.params]
method = "ctc-bc-gru"
episodes = 20
epochs = 3
hidden = [16]
ctc_hidden = 8
decode = "viterbi"

[stages.eval]
kind = "taco-eval"
deps = ["out/taco", "out/held"]
outs = ["out/eval.parquet"]
[stages.eval.params]
rollouts = 12

[stages.eval-gru]
kind = "taco-eval"
deps = ["out/gru", "out/held"]
outs = ["out/eval-gru.parquet"]
[stages.eval-gru.params]
rollouts = 12

[stages.claims]
kind = "taco-claims"
deps = ["out/eval.parquet", "out/eval-gru.parquet"]
outs = ["out/claims.json"]
"#;

#[test]
fn recordings_to_models_to_rollouts() {
    let ws = common::Workspace::new(PIPELINE);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");

    let manifest: serde_json::Value = serde_json::from_str(&ws.read("out/taco/manifest.json")).unwrap();
    assert_eq!(manifest["method"], "taco");
    assert_eq!(manifest["episodes"], 20);
    let names: Vec<&str> = manifest["subtasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ["landmark_0", "landmark_1", "landmark_2", "landmark_3"]);
    assert!(ws.path("out/gru/aligner.safetensors").is_file());
    assert!(!ws.path("out/taco/aligner.safetensors").exists());

    // Segments: one row per training frame, a probability each.
    let seg = lfdpipe_table::read_parquet(&ws.path("out/taco/segments.parquet")).unwrap();
    let frames = lfdpipe_table::Frames::read(&ws.path("out/data/frames.parquet")).unwrap();
    let first20 = frames.episode_index.iter().filter(|&&e| e < 20).count();
    assert_eq!(seg.num_rows(), first20);
    let training = lfdpipe_table::MetricsTable::read(&ws.path("out/taco/training.parquet")).unwrap();
    assert_eq!(training.rows, 6);

    // The independent reader agrees with the segmentation, for TACO and for GT-BC's policies.
    if common::peers_available("numpy, pyarrow, pandas, safetensors") {
        for model in ["out/taco", "out/gt"] {
            let out = std::process::Command::new("python3")
                .arg(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/tests/peers/check_taco_segments.py"
                ))
                .arg(ws.path(model))
                .arg(ws.path("out/data"))
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{model}: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }

    let claims: serde_json::Value = serde_json::from_str(&ws.read("out/claims.json")).unwrap();
    let checks = claims["checks"].as_array().unwrap();
    let names: Vec<&str> = checks.iter().map(|c| c["claim"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "taco alignment accuracy > ctc-bc-gru",
            "taco zero-shot task accuracy > ctc-bc-gru"
        ],
        "{claims}"
    );
    assert!(claims["all_hold"].is_boolean());

    for (file, method) in [("out/eval.parquet", "taco"), ("out/eval-gru.parquet", "ctc-bc-gru")] {
        let m = lfdpipe_table::MetricsTable::read(&ws.path(file)).unwrap();
        assert_eq!(m.rows, 2);
        assert_eq!(m.text("split").unwrap(), ["normal-shot", "zero-shot"]);
        assert!(m.text("method").unwrap().iter().all(|x| x == method));
        let rollouts = m.number("rollouts").unwrap();
        assert_eq!(
            rollouts,
            [Some(12.0), Some(108.0)],
            "12 training sketches once; every length-4 sketch once"
        );
        for col in ["alignment_acc", "task_acc", "subtask_acc"] {
            for v in m.number(col).unwrap() {
                let v = v.unwrap();
                assert!((0.0..=1.0).contains(&v), "{col} {v}");
            }
        }
    }
}

#[test]
fn bad_params_are_refused_before_anything_runs() {
    let cases = [
        ("method = \"ctc\"", "unknown method `ctc`"),
        ("method = \"taco\"\nepochs = 0", "at least 1"),
        ("method = \"taco\"\nnonlinearity = \"sigmoid\"", "relu"),
        ("method = \"taco\"\ndecode = \"best\"", "viterbi"),
        ("method = \"taco\"\nlayers = 2", "unknown param `layers`"),
    ];
    for (params, expected) in cases {
        let ws = common::Workspace::new(&format!(
            "[stages.t]\nkind = \"taco\"\ndeps = [\"data\"]\nouts = [\"out/t\"]\n[stages.t.params]\n{params}\n"
        ));
        std::fs::create_dir_all(ws.path("data")).unwrap();
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{params}: {err}");
        assert!(err.contains(expected), "{params}: {err}");
    }
    // Any dataset with sketches trains (here the 4-dim demo fixture, one sub-task `reach`);
    // what it cannot do is named: GT-BC without ground truth, Nav-World rollouts of a model of
    // another world.
    let ws = common::Workspace::new(
        "[stages.t]\nkind = \"taco\"\ndeps = [\"data\"]\nouts = [\"out/t\"]\n[stages.t.params]\nmethod = \"taco\"\nepochs = 2\n\
         [stages.e]\nkind = \"taco-eval\"\ndeps = [\"out/t\"]\nouts = [\"out/e.parquet\"]\n\
         [stages.g]\nkind = \"taco\"\ndeps = [\"data\"]\nouts = [\"out/g\"]\n[stages.g.params]\nmethod = \"gt-bc\"\n",
    );
    std::fs::create_dir_all(ws.path("data")).unwrap();
    for table in ["frames", "episodes"] {
        std::fs::copy(
            format!("{}/fixtures/demo/{table}.parquet", env!("CARGO_MANIFEST_DIR")),
            ws.path(&format!("data/{table}.parquet")),
        )
        .unwrap();
    }
    let (code, st, v) = ws.run(&[]);
    assert_ne!(code, 0, "{v}");
    assert_eq!(st.get("t").map(String::as_str), Some("ran"), "{v}");
    assert_eq!(st.get("e").map(String::as_str), Some("failed"), "{v}");
    assert_eq!(st.get("g").map(String::as_str), Some("failed"), "{v}");
    let out = ws.cmd(&["run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("landmark_0"), "{err}");
    assert!(err.contains("subtask_index"), "{err}");
    assert!(
        !ws.path("out/g").exists() && !ws.path("out/e.parquet").exists(),
        "nothing half-written"
    );
}
