//! Shared by the benches: ROS 1 bags of realistic topic mixes, written with lfdpipe's own
//! `BagWriter` (whose output rosbags reads identically; tests/ros1bag_peers.rs).
//!
//! Sensor values are smooth signals plus noise from a fixed-seed generator, so their float
//! bytes compress as a real robot's do (the low mantissa bits are noise), not as a repeating
//! pattern would.
#![allow(dead_code)]

use lfdpipe_formats::{BagWriter, Compression, DEFAULT_CHUNK_BYTES};
use std::path::Path;

/// The topic mixes of the ingest benchmark. Rates are in messages per second of recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mix {
    /// IMU 400 Hz, odometry 200 Hz, TF 100 Hz (2 transforms), 1081-point scans 40 Hz.
    State,
    /// `State` plus geometry_msgs/Twist commands on /cmd_vel at 50 Hz, off the sensors' beat.
    StateWithCommands,
    /// Odometry and IMU 1:1 (100 Hz each) with 1000-point scans at a quarter of their rate.
    ScanHeavy,
    /// /tf at 200 Hz with 12 transforms per message in varying order (two robots' trees),
    /// /tf_static once with 10 links, odometry 50 Hz: strings and small structs in lists.
    TfHeavy,
    /// 64 small topics (std_msgs Float64/Int32/Bool, Twist, PoseStamped) at 10–200 Hz: where
    /// the cost per message and per table shows.
    ManySmall,
    /// `State` plus 640×480 mono images at 15 Hz: mostly bulk bytes.
    Camera,
}

impl Mix {
    pub fn name(self) -> &'static str {
        match self {
            Mix::State => "state",
            Mix::StateWithCommands => "state+commands",
            Mix::ScanHeavy => "scan-heavy",
            Mix::TfHeavy => "tf-heavy",
            Mix::ManySmall => "many-small-topics",
            Mix::Camera => "camera",
        }
    }
}

const HEADER: &str = "uint32 seq\ntime stamp\nstring frame_id";
const SEP: &str = "\n================================================================================\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z";
const QUAT: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w";

fn def(root: &str, deps: &[(&str, &str)]) -> String {
    let mut s = root.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str(&format!("MSG: {name}\n{text}"));
    }
    s
}

/// SplitMix64: a fixed-seed source of sensor noise.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// A message body under construction (ROS 1 serialization: little-endian, u32-prefixed).
struct W<'a>(Vec<u8>, &'a mut Noise);

impl W<'_> {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend(v.to_le_bytes());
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
    /// `n` readings of a signal near `x`, each with noise of size `noise`.
    fn f64s(&mut self, n: usize, x: f64, noise: f64) -> &mut Self {
        for _ in 0..n {
            let v = x + noise * self.1.unit();
            self.f64(v);
        }
        self
    }
    /// A unit quaternion for a heading `yaw` (with a little roll/pitch noise).
    fn quat(&mut self, yaw: f64) -> &mut Self {
        let (x, y) = (1e-3 * self.1.unit(), 1e-3 * self.1.unit());
        let (z, w) = ((yaw / 2.0).sin(), (yaw / 2.0).cos());
        let n = (x * x + y * y + z * z + w * w).sqrt();
        self.f64(x / n).f64(y / n).f64(z / n).f64(w / n)
    }
    fn covariance(&mut self, n: usize) -> &mut Self {
        // Mostly zeros with a noisy diagonal, as estimators publish them.
        let side = (n as f64).sqrt() as usize;
        for i in 0..n {
            let v = if i % (side + 1) == 0 {
                1e-3 * (1.5 + self.1.unit())
            } else {
                0.0
            };
            self.f64(v);
        }
        self
    }
}

/// What a stream writes at time `t` (ns), message number `seq`, phase `s` (seconds).
type Build = Box<dyn Fn(&mut W, u32, i64, f64)>;

/// One topic: its connection, how often it publishes (every `every` ticks of 2.5 ms, starting
/// at tick `phase`) and how its message is built.
struct Stream {
    conn: u32,
    every: i64,
    phase: i64,
    build: Build,
}

/// Write a bag of about `target` bytes of messages in the given mix; returns the message count.
pub fn write_bag(path: &Path, target: u64, mix: Mix) -> u64 {
    let mut bag = BagWriter::create(path, Compression::None, DEFAULT_CHUNK_BYTES).expect("create bench bag");
    let mut streams = Vec::new();
    let mut noise = Noise(0x5EED);
    match mix {
        Mix::State | Mix::StateWithCommands | Mix::Camera => {
            streams.push(imu(&mut bag, 1, 0));
            streams.push(odometry(&mut bag, 2, 0));
            streams.push(tf_pair(&mut bag, 4));
            streams.push(scan(&mut bag, 10, 1081));
            if mix == Mix::StateWithCommands {
                streams.push(commands(&mut bag, "/cmd_vel", 8, 3));
            }
            if mix == Mix::Camera {
                streams.push(camera(&mut bag, 27));
            }
        }
        Mix::ScanHeavy => {
            streams.push(odometry(&mut bag, 4, 0));
            streams.push(imu(&mut bag, 4, 1));
            streams.push(scan(&mut bag, 16, 1000));
        }
        Mix::TfHeavy => {
            write_tf_static(&mut bag, &mut noise);
            streams.push(tf_trees(&mut bag, 2));
            streams.push(odometry(&mut bag, 8, 1));
        }
        Mix::ManySmall => streams.extend(small_topics(&mut bag)),
    }
    let (mut written, mut count, mut tick) = (0u64, 0u64, 0i64);
    let t0 = 1_700_000_000_000_000_000i64;
    while written < target {
        let t = t0 + tick * 2_500_000;
        let seconds = tick as f64 * 2.5e-3;
        for s in &streams {
            if tick % s.every != s.phase {
                continue;
            }
            let mut w = W(Vec::new(), &mut noise);
            (s.build)(&mut w, (tick / s.every) as u32, t, seconds);
            written += w.0.len() as u64;
            count += 1;
            bag.write(s.conn, t, &w.0).expect("write bench message");
        }
        tick += 1;
    }
    bag.finish().expect("finish bench bag");
    count + u64::from(mix == Mix::TfHeavy)
}

fn imu(bag: &mut BagWriter, every: i64, phase: i64) -> Stream {
    let imu_def = def(
        "Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        &[("std_msgs/Header", HEADER), ("geometry_msgs/Quaternion", QUAT), ("geometry_msgs/Vector3", POINT)],
    );
    let conn = bag.add_connection("/imu", "sensor_msgs/Imu", "6a62c6daae103f4ff57a132d6f95cec2", &imu_def);
    Stream {
        conn,
        every,
        phase,
        build: Box::new(|w, seq, t, s| {
            w.header(seq, t, "imu")
                .quat(0.1 * s)
                .covariance(9)
                .f64s(3, 0.0, 0.02)
                .covariance(9)
                .f64s(2, 0.0, 0.3)
                .f64s(1, 9.81, 0.3)
                .covariance(9);
        }),
    }
}

fn odometry(bag: &mut BagWriter, every: i64, phase: i64) -> Stream {
    let odom_def = def(
        "Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
        &[
            ("std_msgs/Header", HEADER),
            ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance"),
            ("geometry_msgs/Pose", "Point position\nQuaternion orientation"),
            ("geometry_msgs/Point", POINT),
            ("geometry_msgs/Quaternion", QUAT),
            ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance"),
            ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular"),
            ("geometry_msgs/Vector3", POINT),
        ],
    );
    let conn = bag.add_connection(
        "/odom",
        "nav_msgs/Odometry",
        "cd5e73d190d741a2f92e81eda573aca7",
        &odom_def,
    );
    Stream {
        conn,
        every,
        phase,
        build: Box::new(|w, seq, t, s| {
            w.header(seq, t, "odom")
                .str("base_link")
                .f64(3.0 * (0.05 * s).cos())
                .f64(3.0 * (0.05 * s).sin())
                .f64(0.0)
                .quat(0.05 * s)
                .covariance(36)
                .f64s(1, 0.15, 0.01)
                .f64s(4, 0.0, 0.001)
                .f64s(1, 0.05, 0.01)
                .covariance(36);
        }),
    }
}

const TF_DEF_ROOT: &str = "geometry_msgs/TransformStamped[] transforms";

fn tf_def() -> String {
    def(
        TF_DEF_ROOT,
        &[
            (
                "geometry_msgs/TransformStamped",
                "Header header\nstring child_frame_id\nTransform transform",
            ),
            ("std_msgs/Header", HEADER),
            ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation"),
            ("geometry_msgs/Vector3", POINT),
            ("geometry_msgs/Quaternion", QUAT),
        ],
    )
}

const TF_MD5: &str = "94810edda583a504dfda3829e70d7eec";

fn transform(w: &mut W, seq: u32, t: i64, parent: &str, child: &str, yaw: f64) {
    w.header(seq, t, parent)
        .str(child)
        .f64s(2, 0.3, 0.01)
        .f64(0.0)
        .quat(yaw);
}

fn tf_pair(bag: &mut BagWriter, every: i64) -> Stream {
    let conn = bag.add_connection("/tf", "tf2_msgs/TFMessage", TF_MD5, &tf_def());
    Stream {
        conn,
        every,
        phase: 0,
        build: Box::new(|w, seq, t, s| {
            w.u32(2);
            transform(w, seq, t, "odom", "base_link", 0.05 * s);
            transform(w, seq, t, "base_link", "laser", 0.0);
        }),
    }
}

/// Two robots' dynamic links, in a message order that rotates (as tf broadcasters batch them).
const TF_LINKS: [(&str, &str); 12] = [
    ("map", "robot1/odom"),
    ("robot1/odom", "robot1/base_footprint"),
    ("robot1/base_link", "robot1/wheel_left_link"),
    ("robot1/base_link", "robot1/wheel_right_link"),
    ("robot1/base_link", "robot1/arm_shoulder_link"),
    ("robot1/arm_shoulder_link", "robot1/arm_elbow_link"),
    ("map", "robot2/odom"),
    ("robot2/odom", "robot2/base_footprint"),
    ("robot2/base_link", "robot2/wheel_left_link"),
    ("robot2/base_link", "robot2/wheel_right_link"),
    ("robot2/base_link", "robot2/arm_shoulder_link"),
    ("robot2/arm_shoulder_link", "robot2/arm_elbow_link"),
];

fn tf_trees(bag: &mut BagWriter, every: i64) -> Stream {
    let conn = bag.add_connection("/tf", "tf2_msgs/TFMessage", TF_MD5, &tf_def());
    Stream {
        conn,
        every,
        phase: 0,
        build: Box::new(|w, seq, t, s| {
            w.u32(TF_LINKS.len() as u32);
            for i in 0..TF_LINKS.len() {
                let (parent, child) = TF_LINKS[(i + seq as usize) % TF_LINKS.len()];
                transform(w, seq, t, parent, child, 0.3 * s + i as f64);
            }
        }),
    }
}

/// /tf_static: one latched message with the fixed links (sensors on both robots).
fn write_tf_static(bag: &mut BagWriter, noise: &mut Noise) {
    let conn = bag.add_connection("/tf_static", "tf2_msgs/TFMessage", TF_MD5, &tf_def());
    let mut w = W(Vec::new(), noise);
    w.u32(10);
    for robot in ["robot1", "robot2"] {
        for (parent, child) in [
            ("base_footprint", "base_link"),
            ("base_link", "base_scan"),
            ("base_link", "imu_link"),
            ("base_link", "camera_link"),
            ("camera_link", "camera_optical_frame"),
        ] {
            transform(
                &mut w,
                0,
                1_700_000_000_000_000_000,
                &format!("{robot}/{parent}"),
                &format!("{robot}/{child}"),
                0.0,
            );
        }
    }
    bag.write(conn, 1_700_000_000_000_000_000, &w.0)
        .expect("write bench message");
}

fn scan(bag: &mut BagWriter, every: i64, points: u32) -> Stream {
    let scan_def = def(
        "Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities",
        &[("std_msgs/Header", HEADER)],
    );
    let conn = bag.add_connection(
        "/scan",
        "sensor_msgs/LaserScan",
        "90c7ef2dc6895d81024acba2ac42f369",
        &scan_def,
    );
    Stream {
        conn,
        every,
        phase: 0,
        build: Box::new(move |w, seq, t, s| {
            let increment = 4.7 / points as f32;
            w.header(seq, t, "laser")
                .f32(-2.35)
                .f32(2.35)
                .f32(increment)
                .f32(0.0)
                .f32(0.025)
                .f32(0.1)
                .f32(30.0);
            // A room seen from a moving robot: a smooth wall distance, sensor noise of 1 cm.
            w.u32(points);
            for i in 0..points {
                let angle = -2.35 + increment * i as f32;
                let wall = 2.0 + (angle * 1.7 + 0.1 * s as f32).cos().abs() * 3.0;
                let v = wall + 0.01 * w.1.unit() as f32;
                w.f32(v);
            }
            w.u32(points);
            for _ in 0..points {
                let v = (1000.0 + 200.0 * w.1.unit()).round() as f32;
                w.f32(v);
            }
        }),
    }
}

fn twist_def() -> String {
    def(
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
        &[("geometry_msgs/Vector3", POINT)],
    )
}

fn commands(bag: &mut BagWriter, topic: &str, every: i64, phase: i64) -> Stream {
    let conn = bag.add_connection(
        topic,
        "geometry_msgs/Twist",
        "9f195f881246fdfa2798d1d3eebca84a",
        &twist_def(),
    );
    Stream {
        conn,
        every,
        phase,
        build: Box::new(|w, _seq, _t, s| {
            w.f64((0.2 * s).sin())
                .f64(0.0)
                .f64(0.0)
                .f64(0.0)
                .f64(0.0)
                .f64((0.2 * s).cos());
        }),
    }
}

fn camera(bag: &mut BagWriter, every: i64) -> Stream {
    let image_def = def(
        "Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
        &[("std_msgs/Header", HEADER)],
    );
    let conn = bag.add_connection(
        "/camera/image",
        "sensor_msgs/Image",
        "060021388200f6f0f447d0fcd9c64743",
        &image_def,
    );
    Stream {
        conn,
        every,
        phase: 0,
        build: Box::new(|w, seq, t, _s| {
            w.header(seq, t, "camera")
                .u32(480)
                .u32(640)
                .str("mono8")
                .u8(0)
                .u32(640)
                .u32(640 * 480);
            // A gradient with pixel noise: compressible as camera frames are, not as zeros are.
            for y in 0..480u32 {
                for x in 0..640u32 {
                    let v = ((x + y + seq) / 3) as f64 + 6.0 * w.1.unit();
                    w.u8(v.clamp(0.0, 255.0) as u8);
                }
            }
        }),
    }
}

/// 64 topics of small messages at 10–200 Hz (a robot's diagnostics, joints, flags).
fn small_topics(bag: &mut BagWriter) -> Vec<Stream> {
    let mut streams = Vec::new();
    // Every 2, 4, 8, 20 or 40 ticks of 2.5 ms: 200, 100, 50, 20 and 10 Hz.
    let periods = [2i64, 4, 8, 20, 40];
    for i in 0..64usize {
        let every = periods[i % periods.len()];
        let phase = (i as i64 * 7) % every;
        let stream = match i % 5 {
            0 => {
                let conn = bag.add_connection(
                    &format!("/sensors/temperature_{i}"),
                    "std_msgs/Float64",
                    "fdb28210bfa9d7c91146260178d9a584",
                    "float64 data",
                );
                Stream {
                    conn,
                    every,
                    phase,
                    build: Box::new(|w, _seq, _t, s| {
                        w.f64s(1, 40.0 + (0.01 * s).sin(), 0.05);
                    }),
                }
            }
            1 => {
                let conn = bag.add_connection(
                    &format!("/status/mode_{i}"),
                    "std_msgs/Int32",
                    "da5909fbe378aeaf85e547e830cc1bb7",
                    "int32 data",
                );
                Stream {
                    conn,
                    every,
                    phase,
                    build: Box::new(|w, seq, _t, _s| {
                        w.i32((seq / 500) as i32 % 4);
                    }),
                }
            }
            2 => {
                let conn = bag.add_connection(
                    &format!("/status/flag_{i}"),
                    "std_msgs/Bool",
                    "8b94c1b53db61fb6aed406028ad6332a",
                    "bool data",
                );
                Stream {
                    conn,
                    every,
                    phase,
                    build: Box::new(|w, seq, _t, _s| {
                        w.u8(u8::from(seq % 97 < 90));
                    }),
                }
            }
            3 => commands(bag, &format!("/controllers/cmd_{i}"), every, phase),
            _ => {
                let pose_def = def(
                    "Header header\ngeometry_msgs/Pose pose",
                    &[
                        ("std_msgs/Header", HEADER),
                        ("geometry_msgs/Pose", "Point position\nQuaternion orientation"),
                        ("geometry_msgs/Point", POINT),
                        ("geometry_msgs/Quaternion", QUAT),
                    ],
                );
                let conn = bag.add_connection(
                    &format!("/tracking/pose_{i}"),
                    "geometry_msgs/PoseStamped",
                    "d3812c3cbc69362b77dc0b19b345f8f5",
                    &pose_def,
                );
                Stream {
                    conn,
                    every,
                    phase,
                    build: Box::new(|w, seq, t, s| {
                        w.header(seq, t, "map").f64s(3, (0.1 * s).sin(), 0.002).quat(0.1 * s);
                    }),
                }
            }
        };
        streams.push(stream);
    }
    streams
}
