//! TF lookups in `lfdpipe ingest --map` against the Python reference (issue 22): a lookup
//! through three links (map → odom → base_link dynamic, base_link → camera static) at 30 fps
//! over a ~1 GB ROS 1 bag with /tf at ~180 Hz, against tests/peers/tf_reference.py (rosbags,
//! scipy's RigidTransform and Slerp, pandas.merge_asof) on the same decoded messages, and peak
//! RSS against the same map without the lookup. Prints one JSON line with both tools' times
//! (best of three for lfdpipe) and the ratios.
//!
//! Run: `cargo bench --bench tf_lookup_vs_scipy` (needs `pip install -r tests/peers/requirements.txt`);
//! `LFDPIPE_BENCH_SECONDS` sets the bag's length (290 s ≈ 1 GB); `LFDPIPE_BENCH_DIR` where it
//! is written (default: a temporary folder, removed after); `LFDPIPE_BENCH_BIN` another binary.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use std::path::Path;
use std::process::Command;

fn script() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/tf_reference.py")
}

fn main() {
    let peers = "rosbags, pandas, pyarrow; from scipy.spatial.transform import RigidTransform";
    let have_peers = Command::new("python3")
        .args(["-c", &format!("import {peers}")])
        .status()
        .is_ok_and(|s| s.success());
    if !have_peers {
        eprintln!("skipped: needs python3 with {peers} (pip install -r tests/peers/requirements.txt)");
        return;
    }
    let bin = std::env::var("LFDPIPE_BENCH_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_lfdpipe").to_string());
    let seconds = std::env::var("LFDPIPE_BENCH_SECONDS").unwrap_or_else(|_| "290".into());
    let tmp = tempfile::tempdir().unwrap();
    let d = std::env::var("LFDPIPE_BENCH_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| tmp.path().to_path_buf());
    std::fs::create_dir_all(&d).unwrap();
    let bag = d.join(format!("big_{seconds}.bag"));
    if !bag.exists() {
        let w = Command::new("python3")
            .arg(script())
            .arg("write-big")
            .arg(&bag)
            .arg(&seconds)
            .output()
            .unwrap();
        assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    }
    let bytes = std::fs::metadata(&bag).unwrap().len();
    let tf_map = "fps = 30\nmax_staleness = 0.1\n[state]\n\"tf(map, camera)\" = [\"translation.x\", \"translation.y\", \"translation.z\", \"yaw(rotation)\", \"pitch(rotation)\", \"roll(rotation)\"]\n\"/odom\" = [\"pose.pose.position.x\", \"pose.pose.position.y\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\", \"angular.z\"]\n";
    let plain_map = tf_map.replace(
        "\"tf(map, camera)\" = [\"translation.x\", \"translation.y\", \"translation.z\", \"yaw(rotation)\", \"pitch(rotation)\", \"roll(rotation)\"]\n",
        "",
    );
    std::fs::write(d.join("tf_map.toml"), tf_map).unwrap();
    std::fs::write(d.join("plain_map.toml"), plain_map).unwrap();
    // lfdpipe under the rss helper, best of three (the first also warms the page cache).
    let ours = |map: &str| -> (serde_json::Value, u64) {
        let mut best: Option<(serde_json::Value, u64)> = None;
        for k in 0..3 {
            let out = d.join(format!("out_{map}_{k}"));
            let _ = std::fs::remove_dir_all(&out);
            let run = Command::new("python3")
                .arg(script())
                .arg("rss")
                .arg(&bin)
                .args(["ingest"])
                .arg(&bag)
                .arg("--map")
                .arg(d.join(format!("{map}.toml")))
                .arg("--out")
                .arg(&out)
                .args(["--json", "--jobs", "1"])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&run.stdout).to_string();
            assert!(run.status.success(), "{text}{}", String::from_utf8_lossy(&run.stderr));
            let mut lines = text.lines();
            let rss: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
            let v: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
            let kib = rss["max_rss_kib"].as_u64().unwrap();
            let better = best
                .as_ref()
                .is_none_or(|(b, _)| v["seconds"]["total"].as_f64() < b["seconds"]["total"].as_f64());
            if better {
                best = Some((v, kib));
            }
            if let Some(b) = best.as_mut() {
                b.1 = b.1.min(kib);
            }
        }
        best.unwrap()
    };
    let (with_tf, rss_tf) = ours("tf_map");
    let (plain, rss_plain) = ours("plain_map");
    let py = Command::new("python3")
        .arg(script())
        .args(["time"])
        .arg(d.join("tf_map.toml"))
        .arg(&bag)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let py: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let frames = with_tf["frames"].as_u64().unwrap();
    assert_eq!(
        py["frames"].as_u64(),
        Some(frames),
        "the reference makes the same frames"
    );
    let s = &with_tf["seconds"];
    let report = serde_json::json!({
        "bag_bytes": bytes,
        "bag_seconds": seconds,
        "frames": frames,
        "lfdpipe_total_s": f(&s["total"]),
        "lfdpipe_frames_per_s": frames as f64 / f(&s["total"]),
        "lfdpipe_read_s": f(&s["read"]),
        "lfdpipe_align_s": f(&s["align"]),
        "lfdpipe_tf_s": f(&s["tf"]),
        "lfdpipe_plain_total_s": f(&plain["seconds"]["total"]),
        "rss_with_tf_mib": rss_tf as f64 / 1024.0,
        "rss_without_tf_mib": rss_plain as f64 / 1024.0,
        "rss_ratio": rss_tf as f64 / rss_plain as f64,
        "python_decode_s": f(&py["decode_s"]),
        "python_align_s": f(&py["align_s"]),
        "python_tf_s": f(&py["tf_s"]),
        "python_frames_per_s_after_decoding": frames as f64 / f(&py["align_s"]),
        "python_total_s": f(&py["total_s"]),
        "python_frames_per_s": frames as f64 / f(&py["total_s"]),
        "tf_speedup": f(&py["tf_s"]) / f(&s["tf"]),
    });
    println!("tf lookup measurement: {report}");
}
