//! `lfdpipe ingest` against Python `rosbags` on the same ROS 1 bag: MB/s, messages/s and peak
//! memory, in the same run. The bag (1 GiB by default; `LFDPIPE_BENCH_BYTES` to change) is
//! generated here with a realistic mix of topics: odometry at 200 Hz, IMU at 400 Hz, laser scans
//! at 40 Hz, TF at 100 Hz ("state": many small messages, where decoding speed shows), and the
//! same plus 640×480 mono camera images at 15 Hz ("camera": mostly bulk bytes, where both tools
//! are bound by memory copies). Bags of a quarter of the size show whether memory grows with the
//! file.
//!
//! Run: `cargo bench --bench ingest_vs_rosbags` (needs `pip install rosbags`).

use lfdpipe::ingest::source::ros1bag::{BagWriter, Compression, DEFAULT_CHUNK_BYTES};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const HEADER: &str = "uint32 seq\ntime stamp\nstring frame_id";
const SEP: &str = "\n================================================================================\n";

fn def(root: &str, deps: &[(&str, &str)]) -> String {
    let mut s = root.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str(&format!("MSG: {name}\n{text}"));
    }
    s
}

struct W(Vec<u8>);

impl W {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn str(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend(s.as_bytes());
        self
    }
    fn header(&mut self, seq: u32, t: i64, frame: &str) -> &mut Self {
        self.u32(seq)
            .u32((t / 1_000_000_000) as u32)
            .u32((t % 1_000_000_000) as u32)
            .str(frame)
    }
    fn f64s(&mut self, n: usize, x: f64) -> &mut Self {
        for i in 0..n {
            self.f64(x + i as f64 * 1e-3);
        }
        self
    }
}

/// Write a bag of about `target` bytes; returns the message count. Without `camera`, only the
/// state topics (many small messages: where decoding speed shows).
fn write_bag(path: &Path, target: u64, camera: bool) -> u64 {
    let mut bag = BagWriter::create(path, Compression::None, DEFAULT_CHUNK_BYTES).expect("create bench bag");
    let point = "float64 x\nfloat64 y\nfloat64 z";
    let quat = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w";
    let odom_def = def(
        "Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
        &[
            ("std_msgs/Header", HEADER),
            ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance"),
            ("geometry_msgs/Pose", "Point position\nQuaternion orientation"),
            ("geometry_msgs/Point", point),
            ("geometry_msgs/Quaternion", quat),
            ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance"),
            ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular"),
            ("geometry_msgs/Vector3", point),
        ],
    );
    let imu_def = def(
        "Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        &[("std_msgs/Header", HEADER), ("geometry_msgs/Quaternion", quat), ("geometry_msgs/Vector3", point)],
    );
    let scan_def = def(
        "Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities",
        &[("std_msgs/Header", HEADER)],
    );
    let image_def = def(
        "Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
        &[("std_msgs/Header", HEADER)],
    );
    let tf_def = def(
        "geometry_msgs/TransformStamped[] transforms",
        &[
            (
                "geometry_msgs/TransformStamped",
                "Header header\nstring child_frame_id\nTransform transform",
            ),
            ("std_msgs/Header", HEADER),
            ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation"),
            ("geometry_msgs/Vector3", point),
            ("geometry_msgs/Quaternion", quat),
        ],
    );
    let odom = bag.add_connection(
        "/odom",
        "nav_msgs/Odometry",
        "cd5e73d190d741a2f92e81eda573aca7",
        &odom_def,
    );
    let imu = bag.add_connection("/imu", "sensor_msgs/Imu", "6a62c6daae103f4ff57a132d6f95cec2", &imu_def);
    let scan = bag.add_connection(
        "/scan",
        "sensor_msgs/LaserScan",
        "90c7ef2dc6895d81024acba2ac42f369",
        &scan_def,
    );
    let image = bag.add_connection(
        "/camera/image",
        "sensor_msgs/Image",
        "060021388200f6f0f447d0fcd9c64743",
        &image_def,
    );
    let tf = bag.add_connection("/tf", "tf2_msgs/TFMessage", "94810edda583a504dfda3829e70d7eec", &tf_def);
    let pixels: Vec<u8> = (0..640 * 480).map(|i| (i % 251) as u8).collect();
    let (mut written, mut count, mut tick) = (0u64, 0u64, 0i64);
    let t0 = 1_700_000_000_000_000_000i64;
    // 400 Hz base tick: IMU every tick, odometry every 2nd, TF every 4th, scans every 10th, images every 27th.
    while written < target {
        let t = t0 + tick * 2_500_000;
        let seq = tick as u32;
        let mut msgs: Vec<(u32, Vec<u8>)> = Vec::new();
        let mut w = W(Vec::new());
        w.header(seq, t, "imu")
            .f64s(4, 0.1)
            .f64s(9, 0.01)
            .f64s(3, 0.2)
            .f64s(9, 0.01)
            .f64s(3, 9.8)
            .f64s(9, 0.01);
        msgs.push((imu, w.0));
        if tick % 2 == 0 {
            let mut w = W(Vec::new());
            w.header(seq, t, "odom")
                .str("base_link")
                .f64s(7, 1.0)
                .f64s(36, 0.0)
                .f64s(6, 0.5)
                .f64s(36, 0.0);
            msgs.push((odom, w.0));
        }
        if tick % 4 == 0 {
            let mut w = W(Vec::new());
            w.u32(2);
            for child in ["base_link", "laser"] {
                w.header(seq, t, "odom").str(child).f64s(3, 0.3).f64s(4, 0.25);
            }
            msgs.push((tf, w.0));
        }
        if tick % 10 == 0 {
            let mut w = W(Vec::new());
            w.header(seq, t, "laser")
                .f32(-2.35)
                .f32(2.35)
                .f32(0.004)
                .f32(0.0)
                .f32(0.025)
                .f32(0.1)
                .f32(30.0);
            w.u32(1081);
            for i in 0..1081 {
                w.f32(1.0 + (i % 97) as f32 * 0.01);
            }
            w.u32(1081);
            for i in 0..1081 {
                w.f32((i % 13) as f32);
            }
            msgs.push((scan, w.0));
        }
        if camera && tick % 27 == 0 {
            let mut w = W(Vec::new());
            w.header(seq, t, "camera")
                .u32(480)
                .u32(640)
                .str("mono8")
                .u8(0)
                .u32(640)
                .u32(pixels.len() as u32);
            w.0.extend_from_slice(&pixels);
            msgs.push((image, w.0));
        }
        for (conn, data) in msgs {
            written += data.len() as u64;
            count += 1;
            bag.write(conn, t, &data).expect("write bench message");
        }
        tick += 1;
    }
    bag.finish().expect("finish bench bag");
    count
}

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
        let messages = write_bag(&bag, bytes, camera);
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
