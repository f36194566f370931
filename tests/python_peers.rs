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
