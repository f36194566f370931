//! Standard ROS 2 interface definitions (Humble layouts), for old `.db3` bags that carry no
//! definitions. Each entry is one type's field list; dependencies are resolved here and
//! returned as a bundle in the usual `====` / `MSG:` layout.

use super::parse::normalize_name;
use std::collections::BTreeSet;

const DEFS: &[(&str, &str)] = &[
    // std_msgs
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id"),
    ("std_msgs/String", "string data"),
    ("std_msgs/Bool", "bool data"),
    ("std_msgs/Byte", "byte data"),
    ("std_msgs/Char", "char data"),
    ("std_msgs/Int8", "int8 data"),
    ("std_msgs/Int16", "int16 data"),
    ("std_msgs/Int32", "int32 data"),
    ("std_msgs/Int64", "int64 data"),
    ("std_msgs/UInt8", "uint8 data"),
    ("std_msgs/UInt16", "uint16 data"),
    ("std_msgs/UInt32", "uint32 data"),
    ("std_msgs/UInt64", "uint64 data"),
    ("std_msgs/Float32", "float32 data"),
    ("std_msgs/Float64", "float64 data"),
    ("std_msgs/Empty", ""),
    ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a"),
    ("std_msgs/MultiArrayDimension", "string label\nuint32 size\nuint32 stride"),
    ("std_msgs/MultiArrayLayout", "MultiArrayDimension[] dim\nuint32 data_offset"),
    ("std_msgs/Float32MultiArray", "MultiArrayLayout layout\nfloat32[] data"),
    ("std_msgs/Float64MultiArray", "MultiArrayLayout layout\nfloat64[] data"),
    ("std_msgs/Int32MultiArray", "MultiArrayLayout layout\nint32[] data"),
    ("std_msgs/Int64MultiArray", "MultiArrayLayout layout\nint64[] data"),
    ("std_msgs/UInt8MultiArray", "MultiArrayLayout layout\nuint8[] data"),
    // geometry_msgs
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Point32", "float32 x\nfloat32 y\nfloat32 z"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w"),
    ("geometry_msgs/Pose", "Point position\nQuaternion orientation"),
    ("geometry_msgs/Pose2D", "float64 x\nfloat64 y\nfloat64 theta"),
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\nPose pose"),
    ("geometry_msgs/PoseArray", "std_msgs/Header header\nPose[] poses"),
    ("geometry_msgs/PoseWithCovariance", "Pose pose\nfloat64[36] covariance"),
    ("geometry_msgs/PoseWithCovarianceStamped", "std_msgs/Header header\nPoseWithCovariance pose"),
    ("geometry_msgs/PointStamped", "std_msgs/Header header\nPoint point"),
    ("geometry_msgs/Vector3Stamped", "std_msgs/Header header\nVector3 vector"),
    ("geometry_msgs/QuaternionStamped", "std_msgs/Header header\nQuaternion quaternion"),
    ("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation"),
    ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\nTransform transform"),
    ("geometry_msgs/Twist", "Vector3 linear\nVector3 angular"),
    ("geometry_msgs/TwistStamped", "std_msgs/Header header\nTwist twist"),
    ("geometry_msgs/TwistWithCovariance", "Twist twist\nfloat64[36] covariance"),
    ("geometry_msgs/TwistWithCovarianceStamped", "std_msgs/Header header\nTwistWithCovariance twist"),
    ("geometry_msgs/Accel", "Vector3 linear\nVector3 angular"),
    ("geometry_msgs/AccelStamped", "std_msgs/Header header\nAccel accel"),
    ("geometry_msgs/Wrench", "Vector3 force\nVector3 torque"),
    ("geometry_msgs/WrenchStamped", "std_msgs/Header header\nWrench wrench"),
    ("geometry_msgs/Polygon", "Point32[] points"),
    ("geometry_msgs/PolygonStamped", "std_msgs/Header header\nPolygon polygon"),
    ("geometry_msgs/Inertia", "float64 m\nVector3 com\nfloat64 ixx\nfloat64 ixy\nfloat64 ixz\nfloat64 iyy\nfloat64 iyz\nfloat64 izz"),
    // sensor_msgs
    (
        "sensor_msgs/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\n\
         float32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities",
    ),
    ("sensor_msgs/PointField", "string name\nuint32 offset\nuint8 datatype\nuint32 count"),
    (
        "sensor_msgs/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\n\
         uint32 row_step\nuint8[] data\nbool is_dense",
    ),
    ("sensor_msgs/ChannelFloat32", "string name\nfloat32[] values"),
    ("sensor_msgs/PointCloud", "std_msgs/Header header\ngeometry_msgs/Point32[] points\nChannelFloat32[] channels"),
    (
        "sensor_msgs/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
    ),
    ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data"),
    ("sensor_msgs/RegionOfInterest", "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify"),
    (
        "sensor_msgs/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\n\
         float64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi",
    ),
    (
        "sensor_msgs/Imu",
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n\
         geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n\
         geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
    ),
    ("sensor_msgs/JointState", "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"),
    ("sensor_msgs/NavSatStatus", "int8 status\nuint16 service"),
    (
        "sensor_msgs/NavSatFix",
        "std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\nfloat64 altitude\n\
         float64[9] position_covariance\nuint8 position_covariance_type",
    ),
    ("sensor_msgs/Joy", "std_msgs/Header header\nfloat32[] axes\nint32[] buttons"),
    ("sensor_msgs/Range", "std_msgs/Header header\nuint8 radiation_type\nfloat32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range"),
    ("sensor_msgs/MagneticField", "std_msgs/Header header\ngeometry_msgs/Vector3 magnetic_field\nfloat64[9] magnetic_field_covariance"),
    ("sensor_msgs/Temperature", "std_msgs/Header header\nfloat64 temperature\nfloat64 variance"),
    ("sensor_msgs/FluidPressure", "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance"),
    // nav_msgs
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
    ),
    ("nav_msgs/Path", "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses"),
    (
        "nav_msgs/MapMetaData",
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin",
    ),
    ("nav_msgs/OccupancyGrid", "std_msgs/Header header\nMapMetaData info\nint8[] data"),
    ("nav_msgs/GridCells", "std_msgs/Header header\nfloat32 cell_width\nfloat32 cell_height\ngeometry_msgs/Point[] cells"),
    // tf2_msgs
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms"),
    // diagnostic_msgs
    ("diagnostic_msgs/KeyValue", "string key\nstring value"),
    ("diagnostic_msgs/DiagnosticStatus", "byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values"),
    ("diagnostic_msgs/DiagnosticArray", "std_msgs/Header header\nDiagnosticStatus[] status"),
    // visualization_msgs
    ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v"),
    ("visualization_msgs/MeshFile", "string filename\nuint8[] data"),
    (
        "visualization_msgs/Marker",
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n\
         geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
         geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
         UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials",
    ),
    ("visualization_msgs/MarkerArray", "Marker[] markers"),
    // rcl_interfaces: what every node publishes (/rosout, /parameter_events), in almost every
    // .db3 bag before Iron, which stored no definitions. Log, ParameterEvent, Parameter and
    // ParameterValue are alike from Foxy to Jazzy; ParameterDescriptor as from Galactic on.
    // Constants are left out (they are no fields): ParameterType holds nothing else.
    (
        "rcl_interfaces/Log",
        "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line",
    ),
    (
        "rcl_interfaces/ParameterEvent",
        "builtin_interfaces/Time stamp\nstring node\nParameter[] new_parameters\nParameter[] changed_parameters\n\
         Parameter[] deleted_parameters",
    ),
    ("rcl_interfaces/Parameter", "string name\nParameterValue value"),
    (
        "rcl_interfaces/ParameterValue",
        "uint8 type\nbool bool_value\nint64 integer_value\nfloat64 double_value\nstring string_value\n\
         byte[] byte_array_value\nbool[] bool_array_value\nint64[] integer_array_value\nfloat64[] double_array_value\n\
         string[] string_array_value",
    ),
    ("rcl_interfaces/ParameterType", ""),
    (
        "rcl_interfaces/ParameterDescriptor",
        "string name\nuint8 type\nstring description\nstring additional_constraints\nbool read_only\n\
         bool dynamic_typing\nFloatingPointRange[<=1] floating_point_range\nIntegerRange[<=1] integer_range",
    ),
    ("rcl_interfaces/FloatingPointRange", "float64 from_value\nfloat64 to_value\nfloat64 step"),
    ("rcl_interfaces/IntegerRange", "int64 from_value\nint64 to_value\nuint64 step"),
    (
        "rcl_interfaces/ParameterEventDescriptors",
        "ParameterDescriptor[] new_parameters\nParameterDescriptor[] changed_parameters\n\
         ParameterDescriptor[] deleted_parameters",
    ),
    ("rcl_interfaces/SetParametersResult", "bool successful\nstring reason"),
    ("rcl_interfaces/ListParametersResult", "string[] names\nstring[] prefixes"),
    // rosgraph_msgs
    ("rosgraph_msgs/Clock", "builtin_interfaces/Time clock"),
];

fn lookup(name: &str) -> Option<&'static str> {
    DEFS.iter().find(|(n, _)| *n == name).map(|(_, d)| *d)
}

/// Type names a definition refers to, qualified with `pkg` where they are bare.
fn dependencies(pkg: &str, text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(|t| t.split('[').next().unwrap_or(t))
        .filter(|t| t.chars().next().is_some_and(|c| c.is_ascii_uppercase()) || t.contains('/'))
        .filter(|t| !t.starts_with("builtin_interfaces/"))
        .map(|t| {
            if t.contains('/') {
                normalize_name(t)
            } else {
                format!("{pkg}/{t}")
            }
        })
        .collect()
}

/// The standard ROS 2 definition bundle of `type_name` (any of `pkg/Type`, `pkg/msg/Type`).
pub fn standard_definition(type_name: &str) -> Option<String> {
    let root = normalize_name(type_name);
    let text = lookup(&root)?;
    let mut out = text.to_string();
    let mut seen = BTreeSet::from([root.clone()]);
    let mut todo = dependencies(root.split('/').next().unwrap_or(""), text);
    while let Some(dep) = todo.pop() {
        if !seen.insert(dep.clone()) {
            continue;
        }
        let Some(t) = lookup(&dep) else { continue };
        out.push_str(&format!(
            "\n================================================================================\nMSG: {dep}\n{t}"
        ));
        todo.extend(dependencies(dep.split('/').next().unwrap_or(""), t));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::super::parse::{parse_bundle, Dialect, TypeRef};
    use super::*;

    #[test]
    fn every_bundled_type_resolves_completely() {
        for (name, _) in DEFS {
            let text = standard_definition(name).unwrap();
            let reg = parse_bundle(Dialect::Ros2, name, &text).unwrap_or_else(|e| panic!("{name}: {e}"));
            for def in reg.types.values() {
                for f in &def.fields {
                    if let TypeRef::Msg(m) = &f.ty {
                        assert!(reg.get(m).is_some(), "{name}: `{m}` unresolved");
                    }
                }
            }
        }
    }

    #[test]
    fn the_rcl_interfaces_of_rosout_and_parameter_events_are_bundled() {
        let text = standard_definition("rcl_interfaces/msg/ParameterEvent").unwrap();
        let reg = parse_bundle(Dialect::Ros2, "rcl_interfaces/msg/ParameterEvent", &text).unwrap();
        let value = reg.get("rcl_interfaces/ParameterValue").unwrap();
        let names: Vec<&str> = value.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names[..3], ["type", "bool_value", "integer_value"]);
        assert!(value.fields.iter().any(|f| f.name == "byte_array_value" && f.bytes));
        let log = parse_bundle(
            Dialect::Ros2,
            "rcl_interfaces/msg/Log",
            &standard_definition("rcl_interfaces/msg/Log").unwrap(),
        )
        .unwrap();
        assert_eq!(log.get("rcl_interfaces/Log").unwrap().fields.len(), 7);
    }

    #[test]
    fn odometry_bundle_has_its_dependencies() {
        let text = standard_definition("nav_msgs/msg/Odometry").unwrap();
        for dep in [
            "std_msgs/Header",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
        ] {
            assert!(text.contains(&format!("MSG: {dep}")), "{dep}");
        }
    }
}
