//! The main job (pipelines/thesis.toml) runs end to end on the built-in data, in a copy of
//! the repository's pipelines/ and fixtures/, and a second run is fully cached.

use crate::common;
use std::path::Path;
use std::process::Command;

#[test]
fn thesis_pipeline_runs_then_is_cached() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    for d in ["pipelines", "fixtures"] {
        let st = Command::new("cp")
            .arg("-r")
            .arg(root.join(d))
            .arg(tmp.path())
            .status()
            .unwrap();
        assert!(st.success());
    }
    // A stale out/ or cache copied from a developer's checkout must not leak in.
    let _ = std::fs::remove_dir_all(tmp.path().join("pipelines/out"));
    let _ = std::fs::remove_dir_all(tmp.path().join("pipelines/.lfdpipe"));
    let run = || {
        let out = Command::new(common::bin())
            .args(["run", "--json", "pipelines/thesis.toml"])
            .current_dir(tmp.path())
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        common::statuses(&v)
    };
    let first = run();
    assert!(!first.is_empty() && first.values().all(|s| s == "ran"), "{first:?}");
    let second = run();
    assert!(second.values().all(|s| s == "cached"), "{second:?}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("pipelines/out/thesis/demo/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["table"], "stats");
    assert_eq!(summary["valid"], true);
    // synth → ingest --map → stats: 200 Nav-World episodes of frames, the sketches carried over.
    let out = tmp.path().join("pipelines/out/thesis/navworld");
    let episodes = lfdpipe_table::read_episodes(&out.join("dataset/episodes.parquet")).unwrap();
    assert_eq!(episodes.len(), 200);
    assert!(episodes.iter().all(|e| e.sketch.len() == 3 && e.length > 0));
    let frames = lfdpipe_table::Frames::read(&out.join("dataset/frames.parquet")).unwrap();
    assert_eq!(frames.state_names.len(), 8);
    assert_eq!(frames.len() as i64, episodes.iter().map(|e| e.length).sum::<i64>());
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("frame_stats.json")).unwrap()).unwrap();
    assert_eq!(
        stats["action"]["count"][0].as_f64(),
        Some(frames.len() as f64),
        "{stats}"
    );
    // synth social-group → ingest → gbr + dbsoc → scatter: Fig 5.5 as a 2 × 2 grid (GBR and
    // DBSoC rows, v and ω columns) of 380-pixel panels, size read from the PNG header.
    let png = std::fs::read(tmp.path().join("pipelines/out/thesis/social-group/fig5_5.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    assert_eq!((be(&png[16..20]), be(&png[20..24])), (760, 760));
}
