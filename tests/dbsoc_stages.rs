//! The `dbsoc` stage through the binary at a quick size: synth social-group → ingest → dbsoc
//! (each variant, tiny networks, one epoch). Checks the outputs' shapes and contracts: a
//! prediction per frame in table order with its split, whole episodes per split, a metrics row
//! per split whose MSE is the predictions' own, a SafeTensors file naming the layers; and that
//! bad params are refused before anything runs.

use crate::common;

use lfdpipe_table::MetricsTable;

const PIPELINE: &str = r#"
[stages.rec]
kind = "synth"
outs = ["out/rec"]
[stages.rec.params]
world = "social-group"
episodes = 5
seed = 2
format = "mcap"

[stages.data]
kind = "ingest"
deps = ["out/rec"]
outs = ["out/data"]
[stages.data.params]
map = "out/rec/map.toml"
"#;

fn stage(name: &str, variant: &str) -> String {
    format!(
        "\n[stages.{name}]\nkind = \"dbsoc\"\ndeps = [\"out/data\"]\nouts = [\"out/{name}\"]\n[stages.{name}.params]\n\
         variant = \"{variant}\"\ntask = \"group\"\nepochs = 1\nbatch = 4\nhidden = [8, 4]\nfilters = 2\ncell = 0.5\nseed = 3\n"
    )
}

fn column_f32(table: &lfdpipe_table::ParquetTable, name: &str) -> Vec<f32> {
    use arrow::array::AsArray;
    let batch = table.concat().unwrap();
    batch
        .column_by_name(name)
        .unwrap()
        .as_primitive::<arrow::datatypes::Float32Type>()
        .values()
        .to_vec()
}

#[test]
fn social_frames_to_models_predictions_and_mse() {
    let pipeline = format!(
        "{PIPELINE}{}{}{}",
        stage("dbsoc", "dbsoc"),
        stage("lstm", "lstm"),
        stage("conv", "conv")
    );
    let ws = common::Workspace::new(&pipeline);
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert!(st.values().all(|s| s == "ran"), "{st:?}");
    let frames = lfdpipe_table::Frames::read(&ws.path("out/data/frames.parquet")).unwrap();
    for variant in ["dbsoc", "lstm", "conv"] {
        let dir = format!("out/{variant}");
        let pred = lfdpipe_table::read_parquet(&ws.path(&format!("{dir}/predictions.parquet"))).unwrap();
        assert_eq!(pred.num_rows(), frames.len(), "{variant}: a prediction per frame");
        let batch = pred.concat().unwrap();
        use arrow::array::AsArray;
        let split: Vec<String> = batch
            .column_by_name("split")
            .unwrap()
            .as_string::<i32>()
            .iter()
            .map(|s| s.unwrap().to_string())
            .collect();
        let episode: Vec<i64> = batch
            .column_by_name("episode_index")
            .unwrap()
            .as_primitive::<arrow::datatypes::Int64Type>()
            .values()
            .to_vec();
        assert_eq!(episode, frames.episode_index, "{variant}: table order");
        // 5 episodes: one held out, whole.
        let test_eps: std::collections::BTreeSet<i64> = episode
            .iter()
            .zip(&split)
            .filter(|(_, s)| *s == "test")
            .map(|(e, _)| *e)
            .collect();
        assert_eq!(test_eps.len(), 1, "{variant}");
        for (e, s) in episode.iter().zip(&split) {
            assert_eq!(test_eps.contains(e), s == "test");
        }
        let v = column_f32(&pred, "v");
        let w = column_f32(&pred, "w");
        let v_pred = column_f32(&pred, "v_pred");
        let w_pred = column_f32(&pred, "w_pred");
        for (i, (&a, &b)) in v.iter().zip(&w).enumerate() {
            let act = frames.action_of(i);
            assert_eq!((a, b), (act[0], act[1]), "{variant}: targets are the frames' actions");
        }
        let m = MetricsTable::read(&ws.path(&format!("{dir}/metrics.parquet"))).unwrap();
        assert_eq!(m.text("split").unwrap(), ["train", "test"]);
        assert!(m.text("method").unwrap().iter().all(|x| x == variant));
        assert!(m.text("task").unwrap().iter().all(|x| x == "group"));
        // The metrics are the predictions' MSE (an independent recomputation here, in f64).
        for (row, which) in ["train", "test"].iter().enumerate() {
            let rows: Vec<usize> = (0..v.len()).filter(|&i| split[i] == *which).collect();
            let sq = |p: &[f32], y: &[f32]| {
                rows.iter().map(|&i| f64::from(p[i] - y[i]).powi(2)).sum::<f64>() / rows.len() as f64
            };
            let (mv, mw) = (sq(&v_pred, &v), sq(&w_pred, &w));
            let got = |c: &str| m.number(c).unwrap()[row].unwrap();
            assert!((got("mse_v") - mv).abs() < 1e-6 * (1.0 + mv), "{variant} {which}");
            assert!((got("mse_w") - mw).abs() < 1e-6 * (1.0 + mw), "{variant} {which}");
            assert!(
                (got("mse") - (mv + mw) / 2.0).abs() < 1e-6 * (1.0 + mv + mw),
                "{variant} {which}"
            );
        }
        let training = MetricsTable::read(&ws.path(&format!("{dir}/training.parquet"))).unwrap();
        assert_eq!(training.rows, 1);
        // The held-out curve's last point is the final network on the test episodes: the
        // metrics' test row.
        let curve_test = training.number("test_mse").unwrap()[0].unwrap();
        let final_test = m.number("mse").unwrap()[1].unwrap();
        assert!(
            (curve_test - final_test).abs() < 1e-6 * (1.0 + final_test),
            "{variant}: {curve_test} vs {final_test}"
        );
        let bytes = std::fs::read(ws.path(&format!("{dir}/model.safetensors"))).unwrap();
        let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&bytes[8..8 + header_len]).unwrap();
        assert!(header.contains("head.weight"), "{header}");
        assert_eq!(header.contains("convs.0.weight"), variant != "lstm", "{variant}");
        assert_eq!(
            header.contains("lstms.1.recurrent.weight"),
            variant != "conv",
            "{variant}"
        );
    }
    // Same inputs, params and seed: the same predictions, byte for byte.
    let first = std::fs::read(ws.path("out/dbsoc/predictions.parquet")).unwrap();
    let (code, _, v) = ws.run(&["--stage", "dbsoc", "--force"]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(first, std::fs::read(ws.path("out/dbsoc/predictions.parquet")).unwrap());
}

#[test]
fn bad_params_are_refused_before_anything_runs() {
    let cases = [
        ("variant = \"cnn\"\ntask = \"group\"", "variant"),
        ("task = \"group\"\nepochs = 0", "epochs"),
        ("task = \"group\"\nweight_decay = -0.1", "weight_decay"),
        ("task = \"group\"\ncell = 0.7", "cell"),
        ("task = \"group\"\nhidden = [200, 0]", "hidden"),
        ("task = \"group\"\ntest_fraction = 1.5", "test_fraction"),
        ("variant = \"dbsoc\"", "task"),
        ("task = \"group\"\nlayers = 2", "unknown param `layers`"),
    ];
    for (params, expected) in cases {
        let ws = common::Workspace::new(&format!(
            "[stages.t]\nkind = \"dbsoc\"\ndeps = [\"data\"]\nouts = [\"out/t\"]\n[stages.t.params]\n{params}\n"
        ));
        std::fs::create_dir_all(ws.path("data")).unwrap();
        let out = ws.cmd(&["run"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{params}: {err}");
        assert!(err.contains(expected), "{params}: {err}");
    }
}

/// numpy's forward pass of the saved weights (tests/peers/dbsoc_forward.py) predicts what
/// lfdpipe predicts, for each variant, on a non-square image (rows and columns cannot swap
/// unnoticed) and two episodes (the state starts afresh at each).
#[test]
fn numpy_redoes_the_saved_networks_predictions() {
    use lfdpipe_algo::nn::dbsoc::predict;
    use lfdpipe_algo::nn::dbsoc::Episodes;
    use lfdpipe_algo::nn::dbsoc::{DbsocConfig, Variant};
    if !common::peers_available("numpy, safetensors") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let lengths = vec![23usize, 7];
    for variant in [Variant::Dbsoc, Variant::Lstm, Variant::Conv] {
        let cfg = DbsocConfig {
            variant,
            image: [16, 24],
            vector: 12,
            conv_layers: 3,
            filters: 3,
            hidden: vec![6, 5],
        };
        let device = lfdpipe_algo::nn::cpu();
        let model = lfdpipe_algo::nn::seeded(&device, 4, || cfg.init(&device).unwrap());
        let d = cfg.input_len();
        let steps: usize = lengths.iter().sum();
        let inputs: Vec<f32> = (0..steps * d).map(|k| ((k * 7919 % 13) % 3) as f32).collect();
        let data = Episodes {
            inputs: &inputs,
            input_len: d,
            targets: &[],
            lengths: &lengths,
        };
        let pred = predict(&model, &data).unwrap();
        let dir = tmp.path().join(variant.name());
        std::fs::create_dir_all(&dir).unwrap();
        let raw = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        std::fs::write(dir.join("inputs.f32"), raw(&inputs)).unwrap();
        std::fs::write(dir.join("predictions.f32"), raw(&pred)).unwrap();
        let image = if variant.uses_image() {
            serde_json::json!([16, 24])
        } else {
            serde_json::Value::Null
        };
        std::fs::write(
            dir.join("lengths.json"),
            serde_json::json!({ "lengths": lengths, "image": image }).to_string(),
        )
        .unwrap();
        std::fs::write(
            dir.join("model.safetensors"),
            lfdpipe_algo::nn::to_safetensors(&model, &[]).unwrap(),
        )
        .unwrap();
        let out = std::process::Command::new("python3")
            .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/peers/dbsoc_forward.py"))
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{variant:?}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
