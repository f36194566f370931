//! `observation.people` from a people tracker's topic (the map's `[people]` section) on
//! recordings written by rosbags (a ROS 1 bag and a ROS 2 MCAP bag, tests/peers/people_tracks.py):
//! people_msgs/People with ids in the odometry frame (looked up into base_link through /tf,
//! rates from the tracks), in the robot frame with velocities, and a geometry_msgs/PoseArray
//! associated by nearest neighbour; each compared frame by frame with the script's numpy
//! reference (ρ, φ, ρ̇, φ̇ within 1e-5, the primary flag exactly). Then `gbr` trains on the
//! ingested people; and the mistakes a user meets exit 2 naming the key, topic or id.

use crate::common;
use arrow::array::{Array, AsArray};
use arrow::datatypes::Float32Type;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};
use std::sync::OnceLock;

const RECORDINGS: [&str; 2] = ["rec/walk1.bag", "rec/walk2"];
const TOLERANCE: f64 = 1e-5;

/// The recordings and the reference, written once for the module's tests (None: no peers).
fn fixture() -> Option<&'static Path> {
    static DIR: OnceLock<Option<tempfile::TempDir>> = OnceLock::new();
    DIR.get_or_init(|| {
        if !common::peers_available("rosbags, numpy") {
            return None;
        }
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new("python3")
            .arg(common::peer_script("people_tracks.py"))
            .arg("write")
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "people_tracks.py: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Some(dir)
    })
    .as_ref()
    .map(|d| d.path())
}

fn ingest(dir: &Path, map: &Path, out: &Path) -> Output {
    Command::new(common::bin())
        .arg("ingest")
        .args(RECORDINGS.iter().map(|r| dir.join(r)))
        .arg("--map")
        .arg(map)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// One frame's people as the table holds them: [ρ, φ, ρ̇, φ̇, primary (1 or 0)] each.
fn people_of(frames: &lfdpipe_table::Frames) -> Vec<Vec<[f64; 5]>> {
    let col = frames
        .column("observation.people")
        .expect("an observation.people column");
    let list = col.as_list::<i32>();
    let items = list.values().as_struct();
    let f = |n: &str| items.column_by_name(n).unwrap().as_primitive::<Float32Type>().clone();
    let (rho, phi, rd, pd) = (f("rho"), f("phi"), f("rho_dot"), f("phi_dot"));
    let primary = items.column_by_name("primary").unwrap().as_boolean().clone();
    (0..list.len())
        .map(|r| {
            let o = list.value_offsets();
            (o[r] as usize..o[r + 1] as usize)
                .map(|e| {
                    [
                        rho.value(e) as f64,
                        phi.value(e) as f64,
                        rd.value(e) as f64,
                        pd.value(e) as f64,
                        if primary.value(e) { 1.0 } else { 0.0 },
                    ]
                })
                .collect()
        })
        .collect()
}

/// Ingest both recordings with `map`, compare every frame's people with the reference's
/// tracker message at or before it, into `out`; returns the largest error of ρ, φ, ρ̇, φ̇.
fn check_against_numpy(dir: &Path, map: &str, out: &Path) -> f64 {
    let run = ingest(dir, &dir.join("rec").join(map), out);
    assert!(run.status.success(), "{map}: {}", String::from_utf8_lossy(&run.stderr));
    let reference: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap()).unwrap();
    let frames = lfdpipe_table::Frames::read(&out.join("frames.parquet")).unwrap();
    let episodes = lfdpipe_table::read_episodes(&out.join("episodes.parquet")).unwrap();
    assert_eq!(episodes.len(), 2, "{map}: one episode per recording");
    let people = people_of(&frames);
    let mut worst: f64 = 0.0;
    let (mut compared, mut persons) = (0, 0);
    for e in &episodes {
        let name = Path::new(&e.source).file_name().unwrap().to_str().unwrap();
        let messages = reference[map][name]
            .as_array()
            .unwrap_or_else(|| panic!("{map}: no reference for {name}"));
        let times: Vec<i64> = messages.iter().map(|m| m["t"].as_i64().unwrap()).collect();
        let rows = e.dataset_from_index as usize..e.dataset_to_index as usize;
        // The frames start at the first tracker message (the latest topic to start): the
        // reference's "nearest at the first frame" is the nearest in its first message.
        assert_eq!(frames.t_ns[rows.start], times[0], "{map} {name}: the first frame");
        assert!(rows.len() >= 95, "{map} {name}: {} frames", rows.len());
        for row in rows {
            let t = frames.t_ns[row];
            let k = times.partition_point(|&m| m <= t) - 1;
            let want: Vec<Vec<f64>> = messages[k]["people"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
                .collect();
            let got = &people[row];
            assert_eq!(got.len(), want.len(), "{map} {name} frame at {t}: people");
            for (g, w) in got.iter().zip(&want) {
                for i in 0..4 {
                    let err = (g[i] - w[i]).abs();
                    worst = worst.max(err);
                    assert!(err <= TOLERANCE, "{map} {name} frame at {t}: {g:?} vs {w:?}");
                }
                assert_eq!(g[4], w[4], "{map} {name} frame at {t}: primary, {g:?} vs {w:?}");
                persons += 1;
            }
            compared += 1;
        }
        assert!(
            people[e.dataset_from_index as usize..e.dataset_to_index as usize]
                .iter()
                .any(|p| p.iter().any(|x| x[4] == 1.0)),
            "{map} {name}: somebody is primary"
        );
    }
    eprintln!("{map}: {compared} frames, {persons} people, max |error| of rho, phi, rho_dot, phi_dot = {worst:.3e}");
    assert!(
        compared >= 190 && persons >= 500,
        "{map}: {compared} frames, {persons} people"
    );
    worst
}

#[test]
fn people_from_tracker_ids_velocities_and_pose_arrays_match_numpy_and_gbr_trains() {
    let Some(dir) = fixture() else { return };
    // gbr on the people looked up through TF: trains and writes its metrics.
    let ws = common::Workspace::new(
        "[stages.gbr]\nkind = \"gbr\"\ndeps = [\"data\"]\nouts = [\"out/gbr\"]\n[stages.gbr.params]\ntask = \"walk\"\nk = 3\nt = 2\niterations = 10\nmax_depth = 3\nmin_leaf_size = 5\ntest_fraction = 0.5\n",
    );
    let worst = check_against_numpy(dir, "map_tracks.toml", &ws.path("data"));
    assert!(
        worst > 0.0,
        "float32 storage rounds: an error of exactly 0 means nothing was compared"
    );
    check_against_numpy(dir, "map_velocity.toml", &dir.join("out_velocity"));
    check_against_numpy(dir, "map_poses.toml", &dir.join("out_poses"));
    let (code, st, v) = ws.run(&[]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(st.get("gbr").map(String::as_str), Some("ran"), "{v}");
    let metrics = lfdpipe_table::MetricsTable::read(&ws.path("out/gbr/metrics.parquet")).unwrap();
    let mse = metrics.number("mse").unwrap();
    assert!(
        metrics.rows >= 2 && mse.iter().all(|m| m.is_some_and(f64::is_finite)),
        "{mse:?}"
    );
}

/// A map for the fixture's recordings with this `[people]` body.
fn people_map(body: &str) -> String {
    format!(
        "fps = 10\nmax_staleness = 0.25\n[state]\n\"/odom\" = [\"twist.twist.linear.x\", \"twist.twist.angular.z\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\", \"angular.z\"]\n[people]\n{body}\n"
    )
}

#[test]
fn people_section_mistakes_exit_2_naming_what_to_fix() {
    let Some(dir) = fixture() else { return };
    let ids = "ids = \"people[].name\"\nposition = \"people[].position\"";
    let cases = [
        (
            format!("topic = \"/persons\"\n{ids}"),
            vec!["`/persons`", "no messages"],
        ),
        (
            "topic = \"/people\"\nids = \"people[].id\"\nposition = \"people[].position\"".to_string(),
            vec!["`people[].id`", "no field `id`", "name, position, velocity"],
        ),
        (
            "topic = \"/people\"\nids = \"people[].name\"\nposition = \"people[].pos\"".to_string(),
            vec!["`people[].pos`", "no field `pos`"],
        ),
        (
            "topic = \"/people_poses\"\nposition = \"poses[].position\"".to_string(),
            vec!["needs `ids`", "associate = \"nearest\"", "gate"],
        ),
        (
            format!("topic = \"/people\"\n{ids}\nprimary = {{ id = \"zoe\" }}"),
            vec!["id = \"zoe\"", "alice, bob, carol, dave"],
        ),
        (
            format!("topic = \"/people\"\n{ids}\nframe = \"base_link\""),
            vec!["frame `odom`", "people.tracker_frame = \"odom\""],
        ),
        (
            format!("topic = \"/people\"\n{ids}\nframe = \"base_link\"\ntracker_frame = \"map\""),
            vec!["frame `odom`", "people.tracker_frame = \"map\""],
        ),
    ];
    for (k, (body, says)) in cases.iter().enumerate() {
        let map = dir.join(format!("bad_{k}.toml"));
        std::fs::write(&map, people_map(body)).unwrap();
        let out = dir.join(format!("bad_out_{k}"));
        let run = ingest(dir, &map, &out);
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{body}\n{err}");
        for s in says {
            assert!(err.contains(s), "{body}: `{s}` not in\n{err}");
        }
        assert!(!out.join("frames.parquet").exists(), "{body}: no half-written outputs");
    }
}
