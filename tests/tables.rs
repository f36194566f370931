//! The data model: tables round-trip, reading validates, schemas files match the code.

use crate::common;
use arrow::array::{ArrayRef, Float64Builder, Int64Array, ListBuilder, RecordBatch};
use arrow::datatypes::{Field, Schema};
use lfdpipe_table::{read_episodes, write_episodes, Frames};
use lfdpipe_table::{read_validated, tables, write_parquet};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

#[test]
fn demo_fixture_is_reproducible() {
    // The demo pipeline's input. Regenerate with LFDPIPE_BLESS=1 after a deliberate change.
    let (frames, episodes) = common::demo::reaching(12, 7);
    let dir = tempfile::tempdir().unwrap();
    frames.write(&dir.path().join("frames.parquet")).unwrap();
    write_episodes(&dir.path().join("episodes.parquet"), &episodes).unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/demo");
    for name in ["frames.parquet", "episodes.parquet"] {
        let fresh = std::fs::read(dir.path().join(name)).unwrap();
        if std::env::var_os("LFDPIPE_BLESS").is_some() {
            std::fs::create_dir_all(&fixture).unwrap();
            std::fs::write(fixture.join(name), &fresh).unwrap();
        }
        let committed =
            std::fs::read(fixture.join(name)).expect("fixtures/demo is committed (LFDPIPE_BLESS=1 writes it)");
        assert!(
            committed == fresh,
            "fixtures/demo/{name} differs from a fresh write: writes are not deterministic, or the generator changed"
        );
    }
}

#[test]
fn frames_and_episodes_round_trip() {
    let (frames, episodes) = common::demo::reaching(5, 1);
    let dir = tempfile::tempdir().unwrap();
    let fp = dir.path().join("frames.parquet");
    frames.write(&fp).unwrap();
    let back = Frames::read(&fp).unwrap();
    assert_eq!(back, frames);
    let ep = dir.path().join("episodes.parquet");
    write_episodes(&ep, &episodes).unwrap();
    assert_eq!(read_episodes(&ep).unwrap(), episodes);
    // Element names travel in the field metadata.
    let t = read_validated(&fp, &tables::frames()).unwrap();
    let f = t.schema.field_with_name("action").unwrap();
    assert_eq!(tables::element_names(f).unwrap(), vec!["vx", "vy"]);
    assert_eq!(t.metadata.get("fps").map(String::as_str), Some("10"));
    // No temp files beside the outputs.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

fn write_raw(path: &Path, fields: Vec<(Field, ArrayRef)>) {
    let schema = Arc::new(Schema::new(fields.iter().map(|(f, _)| f.clone()).collect::<Vec<_>>()));
    let batch = RecordBatch::try_new(schema.clone(), fields.into_iter().map(|(_, a)| a).collect()).unwrap();
    write_parquet(path, schema, &[batch], &[]).unwrap();
}

#[test]
fn reading_validates_and_names_column_expected_and_found() {
    let (frames, _) = common::demo::reaching(1, 1);
    let good = frames.to_batch().unwrap();
    let dir = tempfile::tempdir().unwrap();
    // `action` as list<float64> instead of fixed_size_list<float32, N>.
    let mut lb = ListBuilder::new(Float64Builder::new());
    for _ in 0..good.num_rows() {
        lb.values().append_value(1.0);
        lb.append(true);
    }
    let action: ArrayRef = Arc::new(lb.finish());
    let mut fields: Vec<(Field, ArrayRef)> = Vec::new();
    for (f, a) in good.schema().fields().iter().zip(good.columns()) {
        if f.name() == "action" {
            fields.push((Field::new("action", action.data_type().clone(), true), action.clone()));
        } else {
            fields.push((f.as_ref().clone(), a.clone()));
        }
    }
    let bad = dir.path().join("bad.parquet");
    write_raw(&bad, fields);
    let e = read_validated(&bad, &tables::frames()).unwrap_err().to_string();
    assert!(
        e.contains("bad.parquet")
            && e.contains("column `action`: expected fixed_size_list<float32, N>, found list<float64>"),
        "{e}"
    );
    // A missing required column.
    let only = dir.path().join("only.parquet");
    write_raw(
        &only,
        vec![(
            Field::new("episode_index", arrow::datatypes::DataType::Int64, false),
            Arc::new(Int64Array::from(vec![0])) as ArrayRef,
        )],
    );
    let e = read_validated(&only, &tables::frames()).unwrap_err().to_string();
    assert!(
        e.contains("missing required column `frame_index` (expected int64)"),
        "{e}"
    );
    // An extra column outside `observation.*`.
    let mut fields: Vec<(Field, ArrayRef)> = good
        .schema()
        .fields()
        .iter()
        .zip(good.columns())
        .map(|(f, a)| (f.as_ref().clone(), a.clone()))
        .collect();
    fields.push((
        Field::new("junk", arrow::datatypes::DataType::Int64, false),
        Arc::new(Int64Array::from(vec![0; good.num_rows()])),
    ));
    let extra = dir.path().join("extra.parquet");
    write_raw(&extra, fields);
    let e = read_validated(&extra, &tables::frames()).unwrap_err().to_string();
    assert!(
        e.contains("unexpected column `junk`") && e.contains("observation.*"),
        "{e}"
    );
    // Not Parquet at all.
    let text = dir.path().join("text.parquet");
    std::fs::write(&text, "hello").unwrap();
    let e = read_validated(&text, &tables::frames()).unwrap_err().to_string();
    assert!(e.contains("text.parquet: not a readable Parquet file"), "{e}");
}

#[test]
fn schema_files_match_the_code() {
    let out = Command::new(common::bin())
        .args(["schema", "--check", "schemas"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}\nrun `lfdpipe schema --write schemas` and commit",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // And the check really compares: a changed file fails it.
    let dir = tempfile::tempdir().unwrap();
    let w = Command::new(common::bin())
        .args(["schema", "--write"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(w.status.success());
    let p = dir.path().join("frames.json");
    let text = std::fs::read_to_string(&p).unwrap().replace("int64", "int32");
    std::fs::write(&p, text).unwrap();
    let out = Command::new(common::bin())
        .args(["schema", "--check"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("frames.json"));
}

#[test]
fn inspect_shows_schema_rows_and_stats() {
    let (frames, _) = common::demo::reaching(3, 2);
    let dir = tempfile::tempdir().unwrap();
    let fp = dir.path().join("frames.parquet");
    frames.write(&fp).unwrap();
    let out = Command::new(common::bin())
        .args(["inspect", "--json"])
        .arg(&fp)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["rows"].as_u64().unwrap() as usize, frames.len());
    assert_eq!(v["table"], "frames");
    assert_eq!(v["valid"], true);
    let xs: Vec<f32> = (0..frames.len()).map(|r| frames.state_of(r)[0]).collect();
    let stat = v["stats"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["column"] == "observation.state" && s["element"] == 0)
        .unwrap();
    let max = xs.iter().cloned().fold(f32::MIN, f32::max) as f64;
    assert_eq!(stat["max"].as_f64().unwrap(), max);
    assert_eq!(stat["element_name"], "x");
    let text = Command::new(common::bin()).arg("inspect").arg(&fp).output().unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("observation.state[x]") && text.contains("table: frames (valid)"),
        "{text}"
    );
}
