//! `lfdpipe ingest` against Python `rosbags` on the same ROS 1 bag: MB/s, messages/s and peak
//! memory, in the same run. The bag (1 GiB by default; `LFDPIPE_BENCH_BYTES` to change) is
//! generated here with a realistic mix of topics: odometry at 200 Hz, IMU at 400 Hz, laser scans
//! at 40 Hz, TF at 100 Hz ("state": many small messages, where decoding speed shows), and the
//! same plus 640×480 mono camera images at 15 Hz ("camera": mostly bulk bytes, where both tools
//! are bound by memory copies). Bags of a quarter of the size show whether memory grows with the
//! file.
//!
//! Run: `cargo bench --bench ingest_vs_rosbags` (needs `pip install rosbags`).

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

mod common;

use common::{write_bag, Mix};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Run a command under GNU time; returns (wall seconds, peak RSS in MiB, stdout).
fn measure(cmd: &mut Command) -> (f64, f64, String) {
    let started = Instant::now();
    let out = cmd.output().expect("run benchmark command");
    let secs = started.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "benchmark command failed: {stderr}");
    let rss_kb: f64 = stderr
        .lines()
        .find_map(|l| l.trim().strip_prefix("Maximum resident set size (kbytes): "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(f64::NAN);
    (secs, rss_kb / 1024.0, String::from_utf8_lossy(&out.stdout).into_owned())
}

fn bench_dir() -> PathBuf {
    std::env::var_os("LFDPIPE_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("lfdpipe-bench-ingest"))
}

struct Row {
    what: String,
    seconds: f64,
    mb_s: f64,
    msgs_s: f64,
    rss_mib: f64,
}

fn main() {
    let target: u64 = std::env::var("LFDPIPE_BENCH_BYTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1 << 30);
    let dir = bench_dir();
    std::fs::create_dir_all(&dir).expect("bench dir");
    let lfdpipe = env!("CARGO_BIN_EXE_lfdpipe");
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/rosbags_decode.py");
    let have_rosbags = Command::new("python3")
        .args(["-c", "import rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    let mut rows = Vec::new();
    let scenarios = [
        ("state", false, target / 4),
        ("state", false, target),
        ("camera", true, target / 4),
        ("camera", true, target),
    ];
    for (scenario, camera, bytes) in scenarios {
        let label = format!("{scenario}, {}", if bytes == target { "full" } else { "quarter" });
        let bag = dir.join(format!("bench-{scenario}-{bytes}.bag"));
        let t = Instant::now();
        let messages = write_bag(
            &bag,
            bytes,
            Mix {
                camera,
                commands: false,
            },
        );
        let size = std::fs::metadata(&bag).expect("bag").len();
        eprintln!(
            "wrote {} ({:.0} MiB, {messages} messages) in {:.1}s",
            bag.display(),
            size as f64 / 1048576.0,
            t.elapsed().as_secs_f64()
        );
        // Warm the page cache so both tools start from the same place.
        let _ = std::fs::read(&bag);
        let out = dir.join(format!("out-{label}"));
        let _ = std::fs::remove_dir_all(&out);
        let (secs, rss, _) = measure(
            Command::new("/usr/bin/time")
                .arg("-v")
                .arg(lfdpipe)
                .arg("ingest")
                .arg(&bag)
                .arg("--out")
                .arg(&out)
                .arg("-q"),
        );
        let mb = size as f64 / 1e6;
        rows.push(Row {
            what: format!("lfdpipe ingest ({label}, {:.0} MB)", mb),
            seconds: secs,
            mb_s: mb / secs,
            msgs_s: messages as f64 / secs,
            rss_mib: rss,
        });
        let _ = std::fs::remove_dir_all(&out);
        if have_rosbags {
            let (secs, rss, stdout) = measure(
                Command::new("/usr/bin/time")
                    .arg("-v")
                    .arg("python3")
                    .arg(&peer)
                    .arg(&bag),
            );
            let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("peer prints JSON");
            assert_eq!(
                v["messages"].as_u64(),
                Some(messages),
                "rosbags read a different number of messages"
            );
            rows.push(Row {
                what: format!("rosbags read+deserialize ({label})"),
                seconds: secs,
                mb_s: mb / secs,
                msgs_s: messages as f64 / secs,
                rss_mib: rss,
            });
        }
        if std::env::var_os("LFDPIPE_BENCH_KEEP").is_none() {
            let _ = std::fs::remove_file(&bag);
        }
    }
    println!("\n| run | seconds | MB/s | messages/s | peak RSS (MiB) |\n|---|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {:.2} | {:.0} | {:.0} | {:.0} |",
            r.what, r.seconds, r.mb_s, r.msgs_s, r.rss_mib
        );
    }
    if have_rosbags {
        for label in ["state, quarter", "state, full", "camera, quarter", "camera, full"] {
            let ours = rows
                .iter()
                .find(|r| r.what.starts_with("lfdpipe") && r.what.contains(label));
            let theirs = rows
                .iter()
                .find(|r| r.what.starts_with("rosbags") && r.what.contains(label));
            if let (Some(a), Some(b)) = (ours, theirs) {
                println!(
                    "{label}: lfdpipe is {:.1}x rosbags (wall time), peak memory {:.0} vs {:.0} MiB",
                    b.seconds / a.seconds,
                    a.rss_mib,
                    b.rss_mib
                );
            }
        }
    } else {
        println!("rosbags is not installed (pip install rosbags): only lfdpipe was measured");
    }
}
