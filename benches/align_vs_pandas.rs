//! `lfdpipe ingest --map` against pandas `merge_asof` on the same recording, in the same run:
//! frames/s of aligning a 1 GiB ROS 1 bag (`LFDPIPE_BENCH_BYTES` to change) with five mapped
//! topics (odometry 200 Hz, IMU 400 Hz, TF 100 Hz, laser scans 40 Hz, commands 50 Hz) onto a
//! 30 fps grid (and a 400 fps one, where the alignment itself is most of the work).
//!
//! Three comparisons:
//! - alignment alone: lfdpipe's merge (its `seconds.align`) against pandas merge_asof over the
//!   same decoded columns (lfdpipe's own topic tables, loaded by pyarrow outside the timing);
//!   the frames of both are compared value for value;
//! - end to end, the tool a user would otherwise pick: `lfdpipe ingest --map` (decode, align,
//!   write Parquet) against rosbags decoding + pandas merge_asof.
//!
//! Run: `cargo bench --bench align_vs_pandas` (needs `pip install rosbags pandas pyarrow`).

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

mod common;

use common::{write_bag, Mix};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const MAP: &str = r#"
fps = FPS
align = "asof"
max_staleness = 0.1
[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y", "twist.twist.linear.x"]
"/imu" = ["angular_velocity.z", "linear_acceleration.x"]
"/tf" = ["transforms[1].transform.translation.x"]
"/scan" = ["ranges[540]"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
"#;

fn run_json(cmd: &mut Command) -> (f64, serde_json::Value) {
    let started = Instant::now();
    let out = cmd.output().expect("run benchmark command");
    let secs = started.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "benchmark command failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().last().unwrap_or("{}");
    (secs, serde_json::from_str(last).expect("JSON on the last line"))
}

fn bench_dir() -> PathBuf {
    std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("lfdpipe-bench-align"))
}

fn main() {
    let target: u64 = std::env::var("LFDPIPE_BENCH_BYTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1 << 30);
    let dir = bench_dir();
    std::fs::create_dir_all(&dir).expect("bench dir");
    let lfdpipe = env!("CARGO_BIN_EXE_lfdpipe");
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/pandas_align.py");
    let bag = dir.join(format!("align-{target}.bag"));
    if !bag.exists() {
        let t = Instant::now();
        let n = write_bag(&bag, target, Mix::StateWithCommands);
        eprintln!(
            "wrote {} ({n} messages) in {:.1}s",
            bag.display(),
            t.elapsed().as_secs_f64()
        );
    }
    let size = std::fs::metadata(&bag).expect("bag").len();
    let _ = std::fs::read(&bag); // page cache, for both tools alike
    let raw = dir.join("raw");
    let _ = std::fs::remove_dir_all(&raw);
    let topics = "/odom,/imu,/tf,/scan,/cmd_vel";
    let (raw_s, _) = run_json(
        Command::new(lfdpipe)
            .args(["ingest", "--json", "--topics", topics, "--out"])
            .arg(&raw)
            .arg(&bag),
    );
    eprintln!("decoded the five topics to Parquet in {raw_s:.1}s (for the pandas side)");
    println!(
        "recording: {:.0} MiB ROS 1 bag, 5 mapped topics; machine: {} cores",
        size as f64 / 1048576.0,
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
    );
    for fps in [30, 400] {
        let map = dir.join(format!("map-{fps}.toml"));
        std::fs::write(&map, MAP.replace("FPS", &fps.to_string())).expect("map");
        let out = dir.join(format!("frames-{fps}"));
        let (wall, ours) = run_json(
            Command::new(lfdpipe)
                .args(["ingest", "--json", "--map"])
                .arg(&map)
                .arg("--out")
                .arg(&out)
                .arg(&bag),
        );
        let frames = ours["frames"].as_f64().unwrap_or(0.0);
        let align = ours["seconds"]["align"].as_f64().unwrap_or(f64::NAN);
        let (_, pandas) = run_json(
            Command::new("python3")
                .arg(&peer)
                .arg("tables")
                .arg(&map)
                .arg(&raw)
                .arg(out.join("frames.parquet")),
        );
        let p_align = pandas["align_s"].as_f64().unwrap_or(f64::NAN);
        println!(
            "\n{fps} fps: {frames:.0} frames (pandas: {}), identical: {}",
            pandas["frames"], pandas["same_as_lfdpipe"]
        );
        println!(
            "  alignment alone   lfdpipe {:>8.4} s = {:>12.0} frames/s   pandas merge_asof {:>8.4} s = {:>12.0} frames/s   → {:.1}×",
            align,
            frames / align,
            p_align,
            frames / p_align,
            p_align / align
        );
        println!(
            "  lfdpipe end to end (decode + align + write): {wall:.2} s = {:.0} frames/s, {:.0} MB/s (read {:.2} s, align {:.4} s, write {:.3} s)",
            frames / wall,
            size as f64 / 1e6 / wall,
            ours["seconds"]["read"].as_f64().unwrap_or(f64::NAN),
            align,
            ours["seconds"]["write"].as_f64().unwrap_or(f64::NAN),
        );
        if fps == 30 {
            let (p_wall, rb) = run_json(Command::new("python3").arg(&peer).arg("rosbags").arg(&map).arg(&bag));
            println!(
                "  rosbags + pandas end to end: {p_wall:.2} s = {:.0} frames/s (decode {:.2} s, merge_asof {:.4} s, {} frames)   → lfdpipe {:.1}×",
                frames / p_wall,
                rb["decode_s"].as_f64().unwrap_or(f64::NAN),
                rb["align_s"].as_f64().unwrap_or(f64::NAN),
                rb["frames"],
                p_wall / wall
            );
        }
    }
    if std::env::var_os("LFDPIPE_BENCH_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
