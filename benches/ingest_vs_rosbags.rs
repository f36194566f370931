//! `lfdpipe ingest` against Python `rosbags` on the same ROS 1 bags, one per topic mix (see
//! `common::Mix`): state, scan-heavy, TF-heavy, many small topics and camera. For each: wall
//! time, MB/s, messages/s and peak memory of both tools in the same run, and the time `cat`
//! takes to read the bag and write its bytes into a file once (the floor for any tool that
//! stores them; the camera mix is reported against it). Each mix is written at a quarter of the
//! target and at the target (512 MiB by default, `LFDPIPE_BENCH_BYTES` to change; many small
//! topics at an eighth of those), which shows whether memory grows with the file.
//!
//! Run: `cargo bench --bench ingest_vs_rosbags` (needs `pip install rosbags`);
//! `LFDPIPE_BENCH_MIXES=scan-heavy,camera` runs only those mixes;
//! `LFDPIPE_BENCH_BASELINE=/path/to/an/older/lfdpipe` also times that binary on each bag.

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

/// The mixes, each at a quarter of the target and at the target (many small topics at an
/// eighth of those: its messages are tiny, and rosbags would take minutes per GiB).
fn scenarios(target: u64) -> Vec<(Mix, u64)> {
    let mut out = Vec::new();
    for mix in [Mix::State, Mix::ScanHeavy, Mix::TfHeavy, Mix::ManySmall, Mix::Camera] {
        let full = if mix == Mix::ManySmall { target / 8 } else { target };
        out.push((mix, full / 4));
        out.push((mix, full));
    }
    out
}

fn main() {
    let target: u64 = std::env::var("LFDPIPE_BENCH_BYTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(512 << 20);
    // LFDPIPE_BENCH_MIXES=scan-heavy,camera runs only those.
    let only: Option<Vec<String>> = std::env::var("LFDPIPE_BENCH_MIXES")
        .ok()
        .map(|v| v.split(',').map(str::to_string).collect());
    let dir = bench_dir();
    std::fs::create_dir_all(&dir).expect("bench dir");
    let lfdpipe = env!("CARGO_BIN_EXE_lfdpipe");
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/rosbags_decode.py");
    let have_rosbags = Command::new("python3")
        .args(["-c", "import rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    let mut rows = Vec::new();
    let mut ratios = Vec::new();
    for (mix, bytes) in scenarios(target) {
        if only.as_ref().is_some_and(|o| !o.iter().any(|m| m == mix.name())) {
            continue;
        }
        let label = format!("{}, {:.0} MiB", mix.name(), bytes as f64 / 1048576.0);
        let bag = dir.join(format!("bench-{}-{bytes}.bag", mix.name()));
        let t = Instant::now();
        let messages = write_bag(&bag, bytes, mix);
        let size = std::fs::metadata(&bag).expect("bag").len();
        eprintln!(
            "wrote {} ({:.0} MiB, {messages} messages) in {:.1}s",
            bag.display(),
            size as f64 / 1048576.0,
            t.elapsed().as_secs_f64()
        );
        // Warm the page cache so every tool starts from the same place.
        let _ = std::fs::read(&bag);
        let mb = size as f64 / 1e6;
        let out = dir.join(format!("out-{}-{bytes}", mix.name()));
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
        let stored: u64 = dir_bytes(&out);
        let ours = Row {
            what: format!(
                "lfdpipe ingest ({label}, {mb:.0} MB -> {:.0} MB Parquet)",
                stored as f64 / 1e6
            ),
            seconds: secs,
            mb_s: mb / secs,
            msgs_s: messages as f64 / secs,
            rss_mib: rss,
        };
        let _ = std::fs::remove_dir_all(&out);
        let baseline = std::env::var_os("LFDPIPE_BENCH_BASELINE").map(|old| {
            let (secs, rss, _) = measure(
                Command::new("/usr/bin/time")
                    .arg("-v")
                    .arg(old)
                    .arg("ingest")
                    .arg(&bag)
                    .arg("--out")
                    .arg(&out)
                    .arg("-q"),
            );
            let stored = dir_bytes(&out);
            let _ = std::fs::remove_dir_all(&out);
            Row {
                what: format!("baseline lfdpipe ({label}, -> {:.0} MB Parquet)", stored as f64 / 1e6),
                seconds: secs,
                mb_s: mb / secs,
                msgs_s: messages as f64 / secs,
                rss_mib: rss,
            }
        });
        // The floor for any tool that stores the bytes: read the file once and write it once.
        let copy = dir.join("cat-floor.bin");
        let (cat_secs, _, _) = measure(Command::new("/usr/bin/time").arg("-v").arg("sh").arg("-c").arg(format!(
            "cat '{}' > '{}'",
            bag.display(),
            copy.display()
        )));
        let _ = std::fs::remove_file(&copy);
        let cat_row = Row {
            what: format!("cat into a file ({label})"),
            seconds: cat_secs,
            mb_s: mb / cat_secs,
            msgs_s: messages as f64 / cat_secs,
            rss_mib: f64::NAN,
        };
        let mut peer_row = None;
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
            peer_row = Some(Row {
                what: format!("rosbags read+deserialize ({label})"),
                seconds: secs,
                mb_s: mb / secs,
                msgs_s: messages as f64 / secs,
                rss_mib: rss,
            });
        }
        ratios.push((
            label,
            peer_row.as_ref().map(|p| p.seconds / ours.seconds),
            ours.seconds / cat_row.seconds,
            ours.rss_mib,
            peer_row.as_ref().map_or(f64::NAN, |p| p.rss_mib),
        ));
        rows.push(ours);
        rows.extend(baseline);
        rows.extend(peer_row);
        rows.push(cat_row);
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
    println!("\n| mix | lfdpipe vs rosbags (wall) | lfdpipe / cat floor | peak RSS lfdpipe vs rosbags (MiB) |\n|---|---:|---:|---:|");
    for (label, vs_peer, vs_cat, ours, theirs) in &ratios {
        let vs_peer = vs_peer.map_or("rosbags not installed".to_string(), |r| format!("{r:.1}x faster"));
        println!("| {label} | {vs_peer} | {vs_cat:.2}x the floor's time | {ours:.0} vs {theirs:.0} |");
    }
}

/// Bytes of the files under `dir`.
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| {
                    let path = e.path();
                    if path.is_dir() {
                        dir_bytes(&path)
                    } else {
                        e.metadata().map_or(0, |m| m.len())
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}
