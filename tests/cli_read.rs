//! What a user reads from `stats`, `inspect`, `schema` and the figures, through the binary: no
//! silent `{}`, typed JSON, times in ISO 8601 UTC, help that teaches, columns that line up.

use crate::common;
use arrow::array::{
    ArrayRef, AsArray, BooleanArray, DurationNanosecondArray, Float64Array, Int32Builder, Int64Array, ListBuilder,
    RecordBatch, StringArray, StructArray, TimestampNanosecondArray,
};
use arrow::datatypes::{DataType, Field, Float64Type, Schema, TimeUnit};
use lfdpipe_table::{iso8601_utc, read_parquet, tables, write_parquet, Metrics};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

fn lfdpipe(args: &[&str]) -> Output {
    Command::new(common::bin()).args(args).output().unwrap()
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The fixture's odometry as a raw per-topic table: from a ROS 1 bag, every field of the message
/// is in a struct (MCAP tables also have a top-level `sequence`).
fn raw_odom(dir: &Path) -> PathBuf {
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/recordings/ros1_bz2.bag");
    let out = common::ingest(&fixture, &dir.join("raw"), &["--topics", "/odom"]);
    assert!(out.status.success(), "{:?}", text(&out));
    dir.join("raw/ros1_bz2/odom.parquet")
}

/// A workspace whose pipeline is one stats stage over `deps` with `params` (TOML lines).
fn stats_stage(deps: &[&str], params: &str) -> common::Workspace {
    let deps: Vec<String> = deps.iter().map(|d| format!("{d:?}")).collect();
    common::Workspace::new(&format!(
        "[stages.s]\nkind = \"stats\"\ndeps = [{}]\nouts = [\"out/s.json\", \"out/s.parquet\"]\n[stages.s.params]\n{params}\n",
        deps.join(", ")
    ))
}

/// Runs the workspace's pipeline: exit code, stderr.
fn run(w: &common::Workspace) -> (i32, String) {
    let out = w.cmd(&["run"]);
    (out.status.code().unwrap_or(-1), text(&out).1)
}

fn values_at(path: &Path, steps: &[&str]) -> Vec<f64> {
    let t = read_parquet(path).unwrap();
    let b = t.concat().unwrap();
    let mut a: ArrayRef = b.column_by_name(steps[0]).unwrap().clone();
    for s in &steps[1..] {
        a = a.as_struct().column_by_name(s).unwrap().clone();
    }
    a.as_primitive::<Float64Type>().iter().flatten().collect()
}

#[test]
fn stats_takes_field_paths_into_structs() {
    let dir = tempfile::tempdir().unwrap();
    let odom = raw_odom(dir.path());
    let w = stats_stage(
        &[odom.to_str().unwrap()],
        "columns = [\"pose.pose.position.x\", \"pose.covariance\", \"twist.twist.angular.z\"]",
    );
    let (code, err) = run(&w);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&w.read("out/s.json")).unwrap();
    for (column, steps) in [
        ("pose.pose.position.x", &["pose", "pose", "position", "x"][..]),
        ("twist.twist.angular.z", &["twist", "twist", "angular", "z"][..]),
    ] {
        let xs = values_at(&odom, steps);
        assert_eq!(xs.len(), 5);
        let s = &v[column];
        assert_eq!(s["count"][0], 5, "{column}: {s}");
        let min = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert_eq!(s["min"][0].as_f64(), Some(min), "{column}");
        assert_eq!(s["max"][0].as_f64(), Some(max), "{column}");
        assert!((s["mean"][0].as_f64().unwrap() - mean).abs() < 1e-12, "{column}");
    }
    // A fixed-size array in a struct: one statistic per element.
    assert_eq!(v["pose.covariance"]["count"].as_array().unwrap().len(), 36);
    let t = read_parquet(&w.path("out/s.parquet")).unwrap();
    let b = t.concat().unwrap();
    let names: Vec<&str> = b
        .column_by_name("column")
        .unwrap()
        .as_string::<i32>()
        .iter()
        .flatten()
        .collect();
    assert!(names.contains(&"pose.pose.position.x"), "{names:?}");
}

#[test]
fn stats_refuses_what_it_cannot_summarise_and_says_what_there_is() {
    let dir = tempfile::tempdir().unwrap();
    let odom = raw_odom(dir.path());
    let odom = odom.to_str().unwrap();
    let case = |params: &str| {
        let w = stats_stage(&[odom], params);
        let (code, err) = run(&w);
        assert_eq!(code, 1, "a failed stage: {err}");
        assert!(
            !w.path("out/s.json").exists() && !w.path("out/s.parquet").exists(),
            "nothing written"
        );
        assert!(
            err.contains("stage `s` failed") && err.contains("odom.parquet"),
            "{err}"
        );
        err
    };
    // An unknown column: named, with the columns there are.
    let err = case("columns = [\"velocity\"]");
    assert!(
        err.contains("no column `velocity`") && err.contains("its columns are log_time (timestamp[ns])"),
        "{err}"
    );
    assert!(err.contains("pose (struct (2 fields))"), "{err}");
    // A typo inside a field path: which step, and what is there.
    let err = case("columns = [\"pose.pose.positon.x\"]");
    assert!(
        err.contains("`pose.pose` has no field `positon`; it has position, orientation"),
        "{err}"
    );
    // A struct, a text column: not numbers, and what to name instead.
    let err = case("columns = [\"twist.twist.angular\"]");
    assert!(
        err.contains("column `twist.twist.angular` is struct (3 fields)") && err.contains("twist.twist.angular.x"),
        "{err}"
    );
    let err = case("columns = [\"child_frame_id\"]");
    assert!(err.contains("column `child_frame_id` is string"), "{err}");
    // A raw per-topic table, every field nested, and no columns named: the paths there are.
    let err = case("");
    assert!(err.contains("has no numeric column"), "{err}");
    assert!(
        err.contains("with param `columns`, e.g. columns = [\"header.seq\"]"),
        "{err}"
    );
    assert!(
        err.contains("pose.pose.position.x") && err.contains("twist.covariance"),
        "{err}"
    );
    // An empty list is refused before anything runs (a bad pipeline file: exit 2).
    let w = stats_stage(&[odom], "columns = []");
    let (code, err) = run(&w);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("param `columns` is empty"), "{err}");
}

#[test]
fn stats_over_several_tables_names_each() {
    let (frames, episodes) = common::demo::reaching(3, 5);
    let w = stats_stage(
        &["frames.parquet", "episodes.parquet"],
        "columns = [\"observation.state\", \"lenght\"]",
    );
    frames.write(&w.path("frames.parquet")).unwrap();
    lfdpipe_table::write_episodes(&w.path("episodes.parquet"), &episodes).unwrap();
    let (code, err) = run(&w);
    assert_eq!(code, 1);
    assert!(err.contains("column `lenght` is in none of the 2 tables"), "{err}");
    assert!(
        err.contains("frames.parquet: no column `lenght`") && err.contains("length (int64)"),
        "{err}"
    );
    // Each column in one of them is fine; a column name with dots is a column first.
    w.set_pipeline(
        "[stages.s]\nkind = \"stats\"\ndeps = [\"frames.parquet\", \"episodes.parquet\"]\nouts = [\"s.json\"]\n[stages.s.params]\ncolumns = [\"observation.state\", \"length\"]\n",
    );
    let (code, err) = run(&w);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&w.read("s.json")).unwrap();
    assert_eq!(v["observation.state"]["names"][0], "x");
    assert_eq!(v["length"]["count"][0], 3);
}

/// A table of every kind of value a head row can hold, nulls included.
fn typed_table(path: &Path) {
    let mut lists = ListBuilder::new(Int32Builder::new());
    lists.values().append_slice(&[1, 2]);
    lists.append(true);
    lists.append(false);
    let t0 = 1_714_564_800_250_000_000i64;
    let stamps = TimestampNanosecondArray::from(vec![Some(t0), None]);
    let inner = StructArray::from(vec![
        (
            Arc::new(Field::new("sec", DataType::Int64, true)),
            Arc::new(Int64Array::from(vec![Some(7), None])) as ArrayRef,
        ),
        (
            Arc::new(Field::new(
                "stamp",
                DataType::Timestamp(TimeUnit::Nanosecond, None),
                true,
            )),
            Arc::new(stamps.clone()) as ArrayRef,
        ),
    ]);
    let columns: Vec<(&str, ArrayRef)> = vec![
        ("count", Arc::new(Int64Array::from(vec![Some(522), None]))),
        ("ratio", Arc::new(Float64Array::from(vec![Some(0.5), Some(f64::NAN)]))),
        ("ok", Arc::new(BooleanArray::from(vec![Some(true), None]))),
        ("name", Arc::new(StringArray::from(vec![Some("null"), Some("522")]))),
        ("items", Arc::new(lists.finish())),
        ("header", Arc::new(inner)),
        ("at", Arc::new(stamps)),
        ("took", Arc::new(DurationNanosecondArray::from(vec![Some(1_500), None]))),
    ];
    let schema = Arc::new(Schema::new(
        columns
            .iter()
            .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
            .collect::<Vec<_>>(),
    ));
    let batch = RecordBatch::try_new(schema.clone(), columns.into_iter().map(|(_, a)| a).collect()).unwrap();
    write_parquet(path, schema, &[batch], &[]).unwrap();
}

#[test]
fn inspect_json_gives_typed_values_and_iso_times() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("typed.parquet");
    typed_table(&p);
    let out = lfdpipe(&["inspect", "--json", p.to_str().unwrap()]);
    assert!(out.status.success(), "{:?}", text(&out));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let head = v["head"].as_array().unwrap();
    let expected: Value = serde_json::json!([
        {"count": 522, "ratio": 0.5, "ok": true, "name": "null", "items": [1, 2],
         "header": {"sec": 7, "stamp": "2024-05-01T12:00:00.250Z"},
         "at": "2024-05-01T12:00:00.250Z", "took": 1500},
        {"count": null, "ratio": "NaN", "ok": null, "name": "522", "items": null,
         "header": {"sec": null, "stamp": null}, "at": null, "took": null},
    ]);
    assert_eq!(Value::Array(head.clone()), expected);
    // For people: times in ISO 8601 UTC too, and the columns in line.
    let out = lfdpipe(&["inspect", p.to_str().unwrap()]);
    let (stdout, _) = text(&out);
    assert!(stdout.contains("2024-05-01T12:00:00.250Z"), "{stdout}");
    let rows: Vec<&str> = stdout
        .lines()
        .skip_while(|l| !l.starts_with("first 2 rows"))
        .skip(1)
        .collect();
    assert_eq!(rows.len(), 3, "{stdout}");
    let bars = |l: &str| {
        l.char_indices()
            .filter(|(_, c)| *c == '|')
            .map(|(i, _)| l[..i].chars().count())
            .collect::<Vec<_>>()
    };
    assert_eq!(bars(rows[0]), bars(rows[1]), "{stdout}");
    assert_eq!(bars(rows[0]), bars(rows[2]), "{stdout}");
}

#[test]
fn inspect_lines_up_columns_of_any_width() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("wide.parquet");
    let long = "observation.a_very_long_column_name_for_a_sensor";
    let schema = Arc::new(Schema::new(vec![
        Field::new("x", DataType::Float64, false),
        Field::new(long, DataType::Float64, false),
    ]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Float64Array::from(vec![1.0, 2.0])),
            Arc::new(Float64Array::from(vec![3.0, 4.0])),
        ],
    )
    .unwrap();
    write_parquet(&p, schema, &[batch], &[]).unwrap();
    let (stdout, _) = text(&lfdpipe(&["inspect", p.to_str().unwrap()]));
    let section = |title: &str| -> Vec<&str> {
        let mut lines = stdout.lines().skip_while(|l| !l.starts_with(title)).skip(1);
        let mut out = Vec::new();
        for l in lines.by_ref() {
            if l.is_empty() {
                break;
            }
            out.push(l);
        }
        out
    };
    // columns: the types in one column.
    let columns = section("columns:");
    let type_at = |name: &str| {
        let l = columns.iter().find(|l| l.trim_start().starts_with(name)).unwrap();
        l.find("float64").unwrap()
    };
    assert_eq!(type_at("x "), type_at(long), "{stdout}");
    // statistics: every count right-aligned under `count`.
    let stats = section("statistics:");
    let count_end = stats[0].find("count").unwrap() + "count".len();
    assert_eq!(stats.len(), 3, "{stdout}");
    for row in &stats[1..] {
        assert_eq!(row[..count_end].chars().last(), Some('2'), "{stdout}");
        assert_eq!(row.as_bytes().get(count_end), Some(&b' '), "{stdout}");
    }
    // first rows: the separators in line.
    let head = section("first 2 rows:");
    let bar = |l: &str| l.find('|');
    assert_eq!(bar(head[0]), bar(head[1]), "{stdout}");
}

/// An MCAP file with a short and a long topic, of a short and a long type, at known times.
fn long_names_mcap(path: &Path) -> (i64, i64) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let short = w.add_schema("p/msg/X", "ros2msg", b"float64 x").unwrap();
    let long = w
        .add_schema(
            "some_long_package_name/msg/AVeryLongMessageTypeName",
            "ros2msg",
            b"float64 x",
        )
        .unwrap();
    let a = w.add_channel(short, "/x", "cdr", &Default::default()).unwrap();
    let b = w
        .add_channel(
            long,
            "/robot/sensors/front_left/imu/data_raw_filtered",
            "cdr",
            &Default::default(),
        )
        .unwrap();
    let t0 = 1_714_564_800_000_000_000u64;
    for (i, ch) in [a, b, a].into_iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: t0 + i as u64 * 500_000_000,
            publish_time: t0,
        };
        w.write_to_known_channel(&header, &[vec![0, 1, 0, 0], 1.5f64.to_le_bytes().to_vec()].concat())
            .unwrap();
    }
    w.finish().unwrap();
    (t0 as i64, t0 as i64 + 1_000_000_000)
}

#[test]
fn inspect_recording_gives_iso_times_and_lines_up_long_names() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("long.mcap");
    let (first, last) = long_names_mcap(&p);
    let out = lfdpipe(&["inspect", "--json", p.to_str().unwrap()]);
    assert!(out.status.success(), "{:?}", text(&out));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["first_log_time"], first);
    assert_eq!(v["first_log_time_iso"], "2024-05-01T12:00:00Z");
    assert_eq!(v["last_log_time_iso"], iso8601_utc(last));
    assert_eq!(v["last_log_time_iso"], "2024-05-01T12:00:01Z");
    for t in v["topics"].as_array().unwrap() {
        let iso = t["first_log_time"].as_i64().map(|ns| Value::String(iso8601_utc(ns)));
        assert_eq!(t["first_log_time_iso"], iso.unwrap_or(Value::Null), "{t}");
    }
    let (stdout, _) = text(&lfdpipe(&["inspect", p.to_str().unwrap()]));
    assert!(
        stdout
            .contains("from 2024-05-01T12:00:00Z to 2024-05-01T12:00:01Z (Unix time 1714564800.000 to 1714564801.000)"),
        "{stdout}"
    );
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with("  ")).collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    let col = |l: &str, word: &str| l.find(word).unwrap_or_else(|| panic!("{word} in {l}"));
    let (type_at, enc_at) = (col(lines[0], "type"), col(lines[0], "encoding"));
    let count_end = col(lines[0], "count") + "count".len();
    for ty in ["p/msg/X", "some_long_package_name"] {
        let l = lines.iter().find(|x| x.contains(ty)).unwrap();
        assert_eq!(col(l, ty), type_at, "{stdout}");
        assert_eq!(col(l, "cdr"), enc_at, "{stdout}");
        assert_eq!(l.len(), count_end, "counts end under `count`:\n{stdout}");
    }
}

#[test]
fn help_describes_inspect_and_lists_every_table() {
    let words = |args: &[&str]| text(&lfdpipe(args)).0.split_whitespace().collect::<Vec<_>>().join(" ");
    let help = words(&["inspect", "--help"]);
    assert!(help.contains("<FILE> The file to show: a Parquet table"), "{help}");
    assert!(help.contains("or a recording (a .mcap or .bag file"), "{help}");
    assert!(help.contains("--json Print one JSON object instead of text"), "{help}");
    assert!(help.contains("as ISO 8601 UTC"), "{help}");
    let (help, _) = text(&lfdpipe(&["schema", "--help"]));
    for t in tables::all() {
        assert!(
            help.contains(t.name),
            "`schema --help` does not list `{}`:\n{help}",
            t.name
        );
    }
    assert!(help.contains("inventory"), "{help}");
}

#[test]
fn a_figure_of_a_model_trained_a_few_epochs_says_it_is_a_smoke_test() {
    let w = common::Workspace::new(
        "[stages.fig]\nkind = \"scatter\"\ndeps = [\"gbr\", \"dbsoc\"]\nouts = [\"fig.svg\"]\n[stages.fig.params]\nmethods = [\"GBR\", \"DBSoC\"]\n",
    );
    for (dir, epochs) in [("gbr", None), ("dbsoc", Some(2))] {
        std::fs::create_dir_all(w.path(dir)).unwrap();
        let n = 20;
        let xs: Vec<Option<f64>> = (0..n).map(|i| Some(i as f64 / 10.0 - 1.0)).collect();
        Metrics::new()
            .text("method", vec![dir.into(); n])
            .text("split", vec!["test".into(); n])
            .float("v", xs.clone())
            .float("v_pred", xs.clone())
            .float("w", xs.clone())
            .float("w_pred", xs)
            .write(&w.path(&format!("{dir}/predictions.parquet")), "test")
            .unwrap();
        if let Some(e) = epochs {
            Metrics::new()
                .text("method", vec![dir.into(); e as usize])
                .int("epoch", (0..e).collect())
                .write(&w.path(&format!("{dir}/training.parquet")), "test")
                .unwrap();
        }
    }
    let (code, err) = run(&w);
    assert_eq!(code, 0, "{err}");
    let svg = w.read("fig.svg");
    assert!(
        svg.contains("DBSoC, 2 epochs (smoke test) · v"),
        "{}",
        &svg[..svg.len().min(3000)]
    );
    assert!(svg.contains("GBR · v") && !svg.contains("GBR, "), "GBR has no epochs");
    // Axis labels: one number of decimals, never `-0.0`.
    let labels: Vec<&str> = svg
        .split("</text>")
        .filter_map(|t| t.rsplit('>').next())
        .map(str::trim)
        .filter(|t| t.parse::<f64>().is_ok())
        .collect();
    assert!(!labels.is_empty(), "no axis labels in the SVG");
    assert!(labels.iter().all(|l| *l != "-0.0" && *l != "-0"), "{labels:?}");
    assert!(labels.contains(&"0.0") || labels.contains(&"0.00"), "{labels:?}");
    let decimals = |l: &str| l.split('.').nth(1).map_or(0, str::len);
    assert!(labels.iter().all(|l| decimals(l) == decimals(labels[0])), "{labels:?}");
}
