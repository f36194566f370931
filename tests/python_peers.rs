//! Independent readers (pyarrow, DuckDB, pandas, polars) open what we write, and numpy
//! recomputes the stats stage's numbers. `.ci/run` installs tests/peers/requirements.txt.

use crate::common;
use lfdpipe_table::{write_episodes, Frames};
use std::path::Path;
use std::process::Command;

fn python_with_peers() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import pyarrow, duckdb, pandas, polars, numpy"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("LFDPIPE_SKIP_PEERS").is_none() {
        panic!("python3 with pyarrow, duckdb, pandas, polars and numpy is needed: pip install -r tests/peers/requirements.txt (or set LFDPIPE_SKIP_PEERS=1 to skip, knowing that nothing is then checked)");
    }
    ok
}

#[test]
fn python_tools_read_our_tables_and_agree_on_stats() {
    if !python_with_peers() {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let (frames, episodes) = common::demo::reaching(40, 11);
    let w = common::Workspace::new(
        "[stages.stats]\nkind = \"stats\"\ndeps = [\"frames.parquet\"]\nouts = [\"stats.json\", \"stats.parquet\"]\n",
    );
    frames.write(&w.path("frames.parquet")).unwrap();
    write_episodes(&w.path("episodes.parquet"), &episodes).unwrap();
    let (code, st, _) = w.run(&[]);
    assert_eq!(code, 0);
    assert_eq!(st["stats"], "ran");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_tables.py");
    let out = Command::new("python3").arg(script).arg(w.dir.path()).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "peer checks failed:\n{text}");
    assert!(text.contains("all peer checks passed"), "{text}");
    // And we read what pyarrow wrote: nullable fields and `element` list items are fine.
    let back = Frames::read(&w.path("from_pyarrow.parquet")).unwrap();
    assert_eq!(back.len(), 3);
    assert_eq!(back.state_of(1), &[3.0, 4.0]);
    assert_eq!(back.state_names, vec!["observation.state[0]", "observation.state[1]"]);
}

/// Table metadata (fps, sources, `lfdpipe.alignment`, `gbr.params`, a topic's type and
/// definition) is in the Arrow schema the files embed as well as in their key-value metadata, so
/// `pyarrow.parquet.read_table(f).schema.metadata` and polars see it; and our own reads still
/// validate. Tables of each writer: the table layer's (frames, episodes, GBR features, the
/// inventory), `ingest --map`'s, and ingest's own per-topic writer.
#[test]
fn pyarrow_and_polars_see_table_metadata() {
    if !python_with_peers() {
        eprintln!("SKIPPED: python peers not installed and LFDPIPE_SKIP_PEERS is set");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (frames, episodes) = common::demo::reaching(3, 4);
    frames.write(&d.join("frames.parquet")).unwrap();
    write_episodes(&d.join("episodes.parquet"), &episodes).unwrap();
    lfdpipe_table::GbrFeatures {
        split: vec!["train".into(), "test".into()],
        x: vec![vec![0.5, 1.0], vec![1.5, 2.0]],
        y_v: vec![0.1, 0.2],
        y_w: vec![0.0, -0.1],
        params_json: "{\"iterations\":20}".into(),
    }
    .write(&d.join("gbr_features.parquet"))
    .unwrap();
    let lfdpipe = |args: &[&str]| {
        let out = Command::new(common::bin()).args(args).current_dir(d).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    lfdpipe(&["synth", "navworld", "--episodes", "2", "--out", "rec"]);
    lfdpipe(&["ingest", "rec", "--map", "rec/map.toml", "--out", "traj"]);
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings/ros2_zstd.mcap");
    lfdpipe(&["ingest", fixture.to_str().unwrap(), "--out", "raw", "--topics", "/odom"]);

    let files = [
        ("frames.parquet", "lfdpipe.table,fps,sources"),
        ("episodes.parquet", "lfdpipe.table"),
        ("gbr_features.parquet", lfdpipe_table::GBR_PARAMS_KEY),
        ("traj/frames.parquet", "lfdpipe.table,fps,sources,lfdpipe.alignment"),
        ("traj/episodes.parquet", "lfdpipe.table"),
        ("raw/inventory.parquet", "lfdpipe.table"),
        (
            "raw/ros2_zstd/odom.parquet",
            "lfdpipe.table,topic,type,encoding,definition",
        ),
    ];
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/check_metadata.py");
    let args: Vec<String> = files
        .iter()
        .map(|(f, keys)| format!("{}={keys}", d.join(f).display()))
        .collect();
    let out = Command::new("python3").arg(script).args(&args).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "metadata checks failed:\n{text}");
    assert!(text.contains("all metadata checks passed"), "{text}");

    // Our own reads validate as before, and see each pair once, with its value.
    let back = Frames::read(&d.join("traj/frames.parquet")).unwrap();
    assert_eq!(back.fps, 10.0);
    let t = lfdpipe_table::read_validated(&d.join("traj/frames.parquet"), &lfdpipe_table::tables::frames()).unwrap();
    assert!(t.metadata.contains_key("lfdpipe.alignment"), "{:?}", t.metadata.keys());
    assert!(!t.metadata.contains_key("ARROW:schema"));
    assert_eq!(
        t.schema.metadata().get("fps").map(String::as_str),
        t.metadata.get("fps").map(String::as_str)
    );
    lfdpipe_table::read_validated(
        &d.join("raw/ros2_zstd/odom.parquet"),
        &lfdpipe_table::tables::messages(),
    )
    .unwrap();
    lfdpipe_table::read_episodes(&d.join("traj/episodes.parquet")).unwrap();
}
