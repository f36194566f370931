//! Shared by the benches: a ROS 1 bag of a realistic topic mix, written with lfdpipe's own
//! `BagWriter` (whose output rosbags reads identically; tests/ros1bag_peers.rs).
#![allow(dead_code)]

use lfdpipe_formats::{BagWriter, Compression, DEFAULT_CHUNK_BYTES};
use std::path::Path;

/// Which topics besides odometry (200 Hz), IMU (400 Hz), TF (100 Hz) and scans (40 Hz).
#[derive(Debug, Clone, Copy)]
pub struct Mix {
    /// 640×480 mono images at 15 Hz.
    pub camera: bool,
    /// geometry_msgs/Twist commands on /cmd_vel at 50 Hz.
    pub commands: bool,
}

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

/// Write a bag of about `target` bytes; returns the message count.
pub fn write_bag(path: &Path, target: u64, mix: Mix) -> u64 {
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
    let twist_def = def(
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
        &[("geometry_msgs/Vector3", point)],
    );
    let cmd_vel = mix.commands.then(|| {
        bag.add_connection(
            "/cmd_vel",
            "geometry_msgs/Twist",
            "9f195f881246fdfa2798d1d3eebca84a",
            &twist_def,
        )
    });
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
        if mix.camera && tick % 27 == 0 {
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
        // Commands at 50 Hz, off the sensors' beat as a controller's would be.
        if let Some(cmd_vel) = cmd_vel.filter(|_| tick % 8 == 3) {
            let mut w = W(Vec::new());
            let phase = tick as f64 * 1e-3;
            w.f64(phase.sin()).f64(0.0).f64(0.0).f64(0.0).f64(0.0).f64(phase.cos());
            msgs.push((cmd_vel, w.0));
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
