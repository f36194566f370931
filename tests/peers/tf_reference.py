"""Independent reference for `lfdpipe ingest --map` with TF lookups, Euler-angle functions,
selections by value and per-topic alignment: recordings written by rosbags, frames recomputed
from rosbags' own decoding with scipy's Rotation / RigidTransform / Slerp and pandas.merge_asof
(per-topic tolerance), compared with lfdpipe's tables.

    tf_reference.py write DIR                 DIR/robot.bag (ROS 1), DIR/robot2 (ROS 2, mcap),
                                              DIR/sim.bag (header stamps in simulation time)
    tf_reference.py check MAP OUT REC...      recompute REC... under MAP, compare with OUT
    tf_reference.py time MAP REC... [--repeat N]
                                              time the reference (decoding apart from the
                                              alignment and the TF lookups); prints JSON
    tf_reference.py write-big PATH SECONDS    a ROS 1 bag for the speed measurement: /tf at
                                              ~180 Hz (odom -> base_link with two wheel links at
                                              150 Hz, map -> odom at 30 Hz), a static camera,
                                              /odom at 100 Hz, /cmd_vel, and 320x240 images at
                                              15 Hz (about 3.5 MB/s: 290 s is 1 GB)
    tf_reference.py rss CMD...                run CMD; print {"rc", "max_rss_kib"} as JSON and
                                              CMD's stdout on the next line

The recordings hold a TF tree map -> odom -> base_link -> camera (map -> odom at ~30 Hz,
odom -> base_link at ~50 Hz with a 0.5 s hole, both jittered, several transforms per /tf
message in shuffled order, header stamps a few ms behind the log time; base_link -> camera
static), Nav2's layout on /nav2/tf and /nav2/tf_static (odom -> base_footprint with the wheel
links in the same messages, base_footprint -> base_link static), a JointState whose name order
is permuted between messages (wrist sometimes missing), a 1 Hz /amcl_pose next to 100 Hz /odom,
and /cmd_vel. The ROS 1 bag writes frame ids with a leading `/` now and then, as ROS 1 did.

Agreement: same rows (episode, frame index, time); values within f32 rounding of the reference
(relative 1e-6 of each column's magnitude; angles and quaternion components absolute 1e-6,
angles modulo 2 pi).
"""

import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import RigidTransform, Rotation

T0 = 1_700_000_000_000_000_000
SECOND = 1_000_000_000
END = 12 * SECOND
JOINTS = ["shoulder", "elbow", "wrist"]


# ---------------------------------------------------------------------------------------------
# The recordings
# ---------------------------------------------------------------------------------------------

def jittered(rng, start, end, hz, jitter=0.3):
    out, t = [], start
    period = SECOND / hz
    while t < end:
        out.append(int(t))
        t += period * (1 + rng.uniform(-jitter, jitter))
    return out


def base_pose(s):
    """odom -> base_link at s seconds: a curve, turning past +-pi several times."""
    return ((2.0 * math.sin(0.3 * s), 1.5 * math.cos(0.2 * s) - 1.5, 0.0),
            Rotation.from_euler("ZYX", [0.8 * s + 0.3, 0.01 * math.sin(s), 0.02 * math.cos(s)]))


def drift(s):
    """map -> odom: a slow drift."""
    return ((0.5 + 0.01 * s, -0.2 + 0.005 * s, 0.001 * s),
            Rotation.from_euler("ZYX", [0.1 + 0.002 * s, 0.001, -0.002 * s]))


CAMERA = ((0.12, 0.0, 0.31), Rotation.from_euler("ZYX", [0.05, 0.2, 0.01]))
FOOTPRINT = ((0.0, 0.0, 0.01), Rotation.identity())
SCAN = ((-0.03, 0.0, 0.17), Rotation.from_euler("ZYX", [math.pi, 0.0, 0.0]))


def typestores():
    ts1, ts2 = get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)
    # rosbags' Noetic store lacks tf2_msgs: ROS 1 Noetic's tf2_msgs/TFMessage.msg.
    ts1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", "tf2_msgs/msg/TFMessage"))
    return ts1, ts2


def messages(ts, rng, ros1):
    """(topic, msgtype, log_time, message) of one recording, in time order."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]

    def header(stamp, frame):
        extra = {"seq": 0} if ros1 else {}
        return T["std_msgs/msg/Header"](**extra, stamp=Time(sec=stamp // SECOND, nanosec=stamp % SECOND),
                                        frame_id=frame)

    def frame(name):
        return "/" + name if ros1 and rng.random() < 0.5 else name

    def transform(parent, child, stamp, value):
        (x, y, z), rot = value
        qx, qy, qz, qw = rot.as_quat()
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(stamp, frame(parent)), child_frame_id=frame(child),
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))

    def tf_message(items):
        return T["tf2_msgs/msg/TFMessage"](transforms=items)

    def s(t):
        return (t - T0) / SECOND

    def lag():
        return int(rng.uniform(0, 8e6))

    out = []
    # Main tree. odom -> base_link at ~50 Hz with a hole from 6.0 to 6.5 s; map -> odom at
    # ~30 Hz, mostly riding in the next base_link message, in a shuffled order.
    base = [t for t in jittered(rng, T0 + 10_000_000, T0 + END, 50)
            if not (T0 + 6 * SECOND <= t < T0 + int(6.5 * SECOND))]
    drifts = jittered(rng, T0 + 20_000_000, T0 + END, 30)
    pending = []
    di = 0
    for tb in base:
        items = []
        while di < len(drifts) and drifts[di] <= tb:
            td = drifts[di]
            if tb - td < 20_000_000 and rng.random() < 0.7:
                st = td - lag()
                pending.append(transform("map", "odom", st, drift(s(st))))
            else:
                st = td - lag()
                out.append(("/tf", "tf2_msgs/msg/TFMessage", td, tf_message([transform("map", "odom", st, drift(s(st)))])))
            di += 1
        st = tb - lag()
        items = pending + [transform("odom", "base_link", st, base_pose(s(st)))]
        pending = []
        order = rng.permutation(len(items))
        out.append(("/tf", "tf2_msgs/msg/TFMessage", tb, tf_message([items[i] for i in order])))
    out.append(("/tf_static", "tf2_msgs/msg/TFMessage", T0 + 1_000_000,
                tf_message([transform("base_link", "camera", T0, CAMERA)])))
    # Nav2's layout on its own TF topics: wheel links in the same messages as the odometry link.
    for tb in jittered(rng, T0 + 15_000_000, T0 + END, 50):
        st = tb - lag()
        wheel = 5.0 * s(st)
        items = [
            transform("odom", "base_footprint", st, base_pose(s(st))),
            transform("base_link", "wheel_left_link", st, ((0.0, 0.08, 0.03), Rotation.from_euler("ZYX", [0, wheel, 0]))),
            transform("base_link", "wheel_right_link", st, ((0.0, -0.08, 0.03), Rotation.from_euler("ZYX", [0, -wheel, 0]))),
        ]
        order = rng.permutation(len(items))
        out.append(("/nav2/tf", "tf2_msgs/msg/TFMessage", tb, tf_message([items[i] for i in order])))
    out.append(("/nav2/tf_static", "tf2_msgs/msg/TFMessage", T0 + 2_000_000,
                tf_message([transform("base_footprint", "base_link", T0, FOOTPRINT),
                            transform("base_link", "base_scan", T0, SCAN)])))
    # Odometry at ~100 Hz, header stamps lagging.
    cov = np.zeros(36)
    for t in jittered(rng, T0 + 5_000_000, T0 + END, 100):
        st = t - lag()
        (x, y, z), rot = base_pose(s(st))
        qx, qy, qz, qw = rot.as_quat()
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
            covariance=cov)
        v3 = T["geometry_msgs/msg/Vector3"]
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.5, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.8)),
            covariance=cov)
        out.append(("/odom", "nav_msgs/msg/Odometry", t,
                    T["nav_msgs/msg/Odometry"](header=header(st, "odom"), child_frame_id="base_footprint",
                                               pose=pose, twist=twist)))
    # A 1 Hz localisation.
    for t in jittered(rng, T0 + 30_000_000, T0 + END, 1, jitter=0.1):
        st = t - lag()
        (x, y, z), rot = base_pose(s(st))
        qx, qy, qz, qw = rot.as_quat()
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x + 0.5, y=y - 0.2, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
            covariance=cov)
        out.append(("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", t,
                    T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=header(st, "map"), pose=pose)))
    # Joints in a changing order; the wrist is sometimes missing.
    for t in jittered(rng, T0 + 8_000_000, T0 + END, 40):
        names = [n for n in JOINTS if n != "wrist" or rng.random() > 0.2]
        names = [names[i] for i in rng.permutation(len(names))]
        value = {"shoulder": 0.3 * math.sin(s(t)), "elbow": 1.0 + 0.5 * math.cos(2 * s(t)), "wrist": -0.2 * s(t)}
        pos = np.array([value[n] for n in names])
        out.append(("/joint_states", "sensor_msgs/msg/JointState", t,
                    T["sensor_msgs/msg/JointState"](header=header(t - lag(), ""), name=names, position=pos,
                                                    velocity=pos * 0.1, effort=np.zeros(0))))
    for t in jittered(rng, T0 + 41_000_000, T0 + END, 20):
        v3 = T["geometry_msgs/msg/Vector3"]
        out.append(("/cmd_vel", "geometry_msgs/msg/Twist", t,
                    T["geometry_msgs/msg/Twist"](linear=v3(x=rng.normal(), y=0.0, z=0.0),
                                                 angular=v3(x=0.0, y=0.0, z=rng.normal()))))
    out.sort(key=lambda m: m[2])
    return out


def sim_messages(ts):
    """A simulation: /odom's header stamps count from 100 s (1970), /cmd_vel has no header."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    out = []
    cov = np.zeros(36)
    for k in range(50):
        t = T0 + k * 100_000_000
        sim = 100 * SECOND + k * 100_000_000
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=cov)
        v3 = T["geometry_msgs/msg/Vector3"]
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0)),
            covariance=cov)
        header = T["std_msgs/msg/Header"](seq=k, stamp=Time(sec=sim // SECOND, nanosec=sim % SECOND), frame_id="odom")
        out.append(("/odom", "nav_msgs/msg/Odometry", t,
                    T["nav_msgs/msg/Odometry"](header=header, child_frame_id="base_link", pose=pose, twist=twist)))
        out.append(("/cmd_vel", "geometry_msgs/msg/Twist", t + 1000,
                    T["geometry_msgs/msg/Twist"](linear=v3(x=0.3, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0))))
    return out


def write_bag1(path, ts, msgs):
    path.unlink(missing_ok=True)
    w = Bag1Writer(path)
    w.set_compression(Bag1Writer.CompressionFormat.LZ4)
    w.open()
    conns = {}
    for topic, msgtype, t, msg in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
        w.write(conns[topic], t, ts.serialize_ros1(msg, msgtype))
    w.close()


def write(directory):
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    ts1, ts2 = typestores()
    write_bag1(directory / "robot.bag", ts1, messages(ts1, np.random.default_rng(1), ros1=True))
    bag2 = directory / "robot2"
    if bag2.exists():
        import shutil
        shutil.rmtree(bag2)
    w = Bag2Writer(bag2, version=8, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {}
    for topic, msgtype, t, msg in messages(ts2, np.random.default_rng(2), ros1=False):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts2)
        w.write(conns[topic], t, ts2.serialize_cdr(msg, msgtype))
    w.close()
    write_bag1(directory / "sim.bag", ts1, sim_messages(ts1))


def write_big(path, seconds):
    """A long bag, written as it goes (nothing held in memory)."""
    ts, _ = typestores()
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(7)
    end = T0 + int(seconds * SECOND)
    path = Path(path)
    path.unlink(missing_ok=True)
    w = Bag1Writer(path)
    w.open()
    conns = {}

    def put(topic, msgtype, t, msg):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
        w.write(conns[topic], t, ts.serialize_ros1(msg, msgtype))

    def header(t, frame):
        return T["std_msgs/msg/Header"](seq=0, stamp=Time(sec=t // SECOND, nanosec=t % SECOND), frame_id=frame)

    def transform(parent, child, t, value):
        (x, y, z), rot = value
        qx, qy, qz, qw = rot.as_quat()
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))

    tfm = "tf2_msgs/msg/TFMessage"
    put("/tf_static", tfm, T0, T["tf2_msgs/msg/TFMessage"](transforms=[transform("base_link", "camera", T0, CAMERA)]))
    pixels = rng.integers(0, 255, 320 * 240 * 3, dtype=np.uint8)
    cov = np.zeros(36)
    events = []
    for name, hz in [("base", 150), ("drift", 30), ("odom", 100), ("cmd", 20), ("image", 15)]:
        events += [(t, name) for t in jittered(rng, T0 + 1_000_000, end, hz)]
    events.sort()
    for t, name in events:
        s_ = (t - T0) / SECOND
        if name == "base":
            wheel = 5.0 * s_
            items = [transform("odom", "base_link", t, base_pose(s_)),
                     transform("base_link", "wheel_left_link", t, ((0, 0.08, 0.03), Rotation.from_euler("ZYX", [0, wheel, 0]))),
                     transform("base_link", "wheel_right_link", t, ((0, -0.08, 0.03), Rotation.from_euler("ZYX", [0, -wheel, 0])))]
            put("/tf", tfm, t, T["tf2_msgs/msg/TFMessage"](transforms=items))
        elif name == "drift":
            put("/tf", tfm, t, T["tf2_msgs/msg/TFMessage"](transforms=[transform("map", "odom", t, drift(s_))]))
        elif name == "odom":
            (x, y, z), rot = base_pose(s_)
            qx, qy, qz, qw = rot.as_quat()
            pose = T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                                 orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)),
                covariance=cov)
            v3 = T["geometry_msgs/msg/Vector3"]
            twist = T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=v3(x=0.5, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.8)),
                covariance=cov)
            put("/odom", "nav_msgs/msg/Odometry", t,
                T["nav_msgs/msg/Odometry"](header=header(t, "odom"), child_frame_id="base_link", pose=pose, twist=twist))
        elif name == "cmd":
            v3 = T["geometry_msgs/msg/Vector3"]
            put("/cmd_vel", "geometry_msgs/msg/Twist", t,
                T["geometry_msgs/msg/Twist"](linear=v3(x=0.5, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.8)))
        else:
            put("/camera/image_raw", "sensor_msgs/msg/Image", t,
                T["sensor_msgs/msg/Image"](header=header(t, "camera"), height=240, width=320, encoding="rgb8",
                                           is_bigendian=0, step=960, data=pixels))
    w.close()


def rss(cmd):
    import resource
    import subprocess
    p = subprocess.run(cmd, capture_output=True)
    sys.stderr.write(p.stderr.decode(errors="replace"))
    print(json.dumps({"rc": p.returncode, "max_rss_kib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))
    print(p.stdout.decode(errors="replace").strip())
    return p.returncode


# ---------------------------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------------------------

def norm(name):
    return name[1:] if name.startswith("/") else name


def parse_path(text):
    """`a.b[2].c[key="v"]` -> [("field", a), ("field", b), ("index", 2), ...]."""
    steps, i = [], 0
    while i < len(text):
        j = i
        while j < len(text) and (text[j].isalnum() or text[j] == "_"):
            j += 1
        steps.append(("field", text[i:j]))
        i = j
        while i < len(text) and text[i] == "[":
            close = text.index("]", i)
            inner = text[i + 1:close]
            if "=" in inner:
                key, _, value = inner.partition("=")
                value = value.strip()
                # The value is quoted and may hold `]`.
                q = value[0]
                end = text.index(q, text.index(q, i) + 1)
                close = text.index("]", end)
                value = text[text.index(q, i) + 1:end]
                steps.append(("select", key.strip().split("."), value))
            else:
                steps.append(("index", int(inner)))
            i = close + 1
        if i < len(text) and text[i] == ".":
            i += 1
    return steps


def parse_expr(text):
    """(func, path text, unwrap)."""
    text = text.strip()
    unwrap = text.startswith("unwrap(")
    if unwrap:
        text = text[len("unwrap("):-1].strip()
    for f in ("yaw", "pitch", "roll"):
        if text.startswith(f + "("):
            return f, text[len(f) + 1:-1].strip(), unwrap
    return "value", text, unwrap


def selection_of(path_text):
    """The path up to and including its last selection by value, as text (None: none)."""
    last = path_text.rfind("=")
    if last < 0:
        return None
    return path_text[:closing(path_text, last) + 1]


def closing(text, eq):
    """Index of the `]` closing the selection whose `=` is at `eq`."""
    q = text[eq + 1:].lstrip()[0]
    start = text.index(q, eq + 1)
    end = text.index(q, start + 1)
    return text.index("]", end)


def get(msg, steps):
    value, parent = msg, None
    for kind, *arg in steps:
        if value is None:
            return None
        if kind == "field":
            parent, value = value, getattr(value, arg[0])
        elif kind == "index":
            value = value[arg[0]] if arg[0] < len(value) else None
            parent = None
        else:
            key, want = arg
            want = norm(want)
            elements = value
            if len(elements) and hasattr(elements[0], key[0]):
                found = None
                for e in elements:
                    k = e
                    for n in key:
                        k = getattr(k, n)
                    if norm(str(k)) == want:
                        found = e
                        break
                value = found
            else:
                names = [norm(str(n)) for n in getattr(parent, key[0])]
                idx = names.index(want) if want in names else None
                value = elements[idx] if idx is not None and idx < len(elements) else None
            parent = None
    if hasattr(value, "sec") and hasattr(value, "nanosec"):
        return value.sec * SECOND + value.nanosec
    return value


def stamp(msg):
    return msg.header.stamp.sec * SECOND + msg.header.stamp.nanosec


class Stream:
    """A topic (or its messages holding a selected element) or a TF lookup."""

    def __init__(self, key, selection, align, tol):
        self.key, self.selection, self.align, self.tol = key, selection, align, tol
        self.numbers = []      # (func, path text, unwrap)
        self.fields = []       # plain column fields
        self.tf = key.startswith("tf(")


def map_streams(map_):
    """Streams and where state, action and columns take their values (as lfdpipe groups them)."""
    g_align = map_.get("align", "asof")
    g_tol = int(round(float(map_.get("max_staleness", 2.5 / float(map_["fps"]))) * 1e9))
    streams, state, action, columns = [], [], [], []

    def stream(key, path, align, tol):
        sel = None if key.startswith("tf(") else selection_of(path)
        for i, s in enumerate(streams):
            if s.key == key and s.selection == sel:
                return i
        streams.append(Stream(key, sel, align, tol))
        return len(streams) - 1

    def number(i, e):
        if e not in streams[i].numbers:
            streams[i].numbers.append(e)
        return streams[i].numbers.index(e)

    for section, out in (("state", state), ("action", action)):
        for key, v in map_[section].items():
            fields, align, tol = v, g_align, g_tol
            if isinstance(v, dict):
                fields = v["fields"]
                align = v.get("align", g_align)
                tol = int(round(float(v["max_staleness"]) * 1e9)) if "max_staleness" in v else g_tol
            for f in fields:
                e = parse_expr(f)
                i = stream(key, e[1], align, tol)
                out.append((i, number(i, e), e))
    for name, c in map_.get("columns", {}).items():
        align = c.get("align", g_align)
        tol = int(round(float(c["max_staleness"]) * 1e9)) if "max_staleness" in c else g_tol
        e = parse_expr(c["field"])
        i = stream(c["topic"], e[1], align, tol)
        if not streams[i].tf and e[0] == "value" and not e[2]:
            if e[1] not in streams[i].fields:
                streams[i].fields.append(e[1])
            columns.append((name, "field", i, e[1]))
        elif streams[i].tf and e[0] == "value" and e[1] in ("rotation", "translation"):
            columns.append((name, e[1], i, None))
        else:
            columns.append((name, "number", i, number(i, e)))
    return streams, state, action, columns


def tf_key(key):
    parent, child = key[3:-1].split(",")
    return norm(parent.strip()), norm(child.strip())


def read(recording, map_, streams):
    """Per topic stream: (times, numbers raw, fields raw); the TF links; decode seconds."""
    clock = map_.get("clock", "log_time")
    tf_topics = map_.get("tf", {}).get("topics", ["/tf", "/tf_static"])
    topics = {s.key for s in streams if not s.tf}
    has_tf = any(s.tf for s in streams)
    rows = {t: [] for t in topics}
    links = {}  # child -> dict(parent, static, samples [(t, translation, quat)])
    tf_messages = []
    started = time.perf_counter()
    with AnyReader([Path(recording)]) as reader:
        wanted = topics | (set(tf_topics) if has_tf else set())
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, log_time, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic in topics:
                t = stamp(msg) if clock == "header" and hasattr(msg, "header") else log_time
                rows[conn.topic].append((t, msg))
            if has_tf and conn.topic in tf_topics:
                tf_messages.append((log_time, conn.topic, msg))
    decode_s = time.perf_counter() - started
    # The links, from the decoded messages (timed apart: this is TF work, not decoding).
    started = time.perf_counter()
    for log_time, topic, msg in tf_messages:
        static = topic.endswith("tf_static")
        for tr in msg.transforms:
            parent, child = norm(tr.header.frame_id), norm(tr.child_frame_id)
            link = links.setdefault(child, {"parent": parent, "static": static, "samples": []})
            if link["parent"] != parent:
                continue
            link["static"] &= static
            t = stamp(tr) if clock == "header" else log_time
            v, q = tr.transform.translation, tr.transform.rotation
            sample = (t, (v.x, v.y, v.z), (q.x, q.y, q.z, q.w))
            if static:
                link["samples"] = [sample]
            else:
                link["samples"].append(sample)
    for link in links.values():
        link["samples"].sort(key=lambda x: x[0])
    links_s = time.perf_counter() - started
    for t in rows:
        rows[t].sort(key=lambda r: r[0])  # stable: equal times keep recording order
    return rows, links, decode_s, links_s


def topic_samples(s, rows):
    """A topic stream's samples: messages with every number present (and the selection held)."""
    out_t, nums, fields = [], [[] for _ in s.numbers], [[] for _ in s.fields]
    paths = [parse_path(p) for _, p, _ in s.numbers]
    fpaths = [parse_path(p) for p in s.fields]
    for t, msg in rows:
        vals = []
        ok = True
        for (func, _, _), p in zip(s.numbers, paths):
            v = get(msg, p)
            if v is None:
                ok = False
                break
            if func == "value":
                vals.append(float(v))
            else:
                q = np.array([v.x, v.y, v.z, v.w], float)
                if not np.isfinite(q).all() or np.linalg.norm(q) == 0:
                    ok = False
                    break
                vals.append(q)
        fv = [get(msg, p) for p in fpaths]
        if s.selection is not None and any(v is None for v in fv):
            ok = False
        if not ok:
            continue
        out_t.append(t)
        for k, v in enumerate(vals):
            nums[k].append(v)
        for k, v in enumerate(fv):
            fields[k].append(v)
    return np.array(out_t, dtype=np.int64), nums, fields


def path_links(links, parent, child):
    """[(child frame of the link, inverse?)] composing tf(parent, child)."""
    def chain(f):
        out = [f]
        while f in links:
            f = links[f]["parent"]
            out.append(f)
        return out
    cp, cc = chain(parent), chain(child)
    lca = next(f for f in cc if f in cp)
    up = [(f, True) for f in cp[:cp.index(lca)]]
    down = [(f, False) for f in reversed(cc[:cc.index(lca)])]
    return up + down


def picks(times, grid, align, tol):
    """(ok, i0, i1, w) per frame, by pandas.merge_asof with the stream's tolerance."""
    d = pd.DataFrame({"t": times, "i": np.arange(len(times))})
    g = pd.DataFrame({"t": grid})
    back = pd.merge_asof(g, d, on="t", direction="backward", tolerance=tol, allow_exact_matches=True)
    i0 = back.i.to_numpy()
    if align == "asof":
        ok = ~np.isnan(i0)
        i0 = np.where(ok, i0, 0).astype(int)
        return ok, i0, i0, np.zeros(len(grid))
    fwd = pd.merge_asof(g, d, on="t", direction="forward", tolerance=tol, allow_exact_matches=True)
    i1 = fwd.i.to_numpy()
    exact = ~np.isnan(i0) & (times[np.where(np.isnan(i0), 0, i0).astype(int)] == grid) if len(times) else np.zeros(len(grid), bool)
    ok = exact | (~np.isnan(i0) & ~np.isnan(i1))
    i0 = np.where(np.isnan(i0), 0, i0).astype(int)
    i1 = np.where(exact | np.isnan(i1), i0, i1).astype(int)
    w = np.where(i1 != i0, (grid - times[i0]) / np.maximum(times[i1] - times[i0], 1), 0.0)
    return ok, i0, i1, w


def slerp(quats, i0, i1, w):
    """scipy's slerp between samples i0 and i1 at fractions w (scipy's Slerp formula)."""
    r0, r1 = Rotation.from_quat(quats[i0]), Rotation.from_quat(quats[i1])
    return r0 * Rotation.from_rotvec((r0.inv() * r1).as_rotvec() * w[:, None])


def interp(values, times, i0, i1, grid, start):
    """np.interp over the series (times relative to the episode start: nanoseconds since 1970
    do not fit a float64 exactly); exact hits take their sample as-of (the last of equal times)."""
    out = np.interp((grid - start).astype(float), (times - start).astype(float), values.astype(float))
    exact = i1 == i0
    out[exact] = values[i0[exact]]
    return out


def angle(rot, func):
    e = rot.as_euler("ZYX")
    return e[:, {"yaw": 0, "pitch": 1, "roll": 2}[func]]


def reference(map_, recordings, timings=None):
    fps = float(map_["fps"])
    streams, state, action, columns = map_streams(map_)
    frames = []
    for rec in recordings:
        rows, links, decode_s, links_s = read(rec, map_, streams)
        tf_s = links_s
        started = time.perf_counter()
        prepared = []
        for s in streams:
            if s.tf:
                parent, child = tf_key(s.key)
                steps = path_links(links, parent, child)
                prepared.append(("tf", steps))
            else:
                prepared.append(("topic", topic_samples(s, rows[s.key])))
        # Units: the time series that must be fresh.
        units = []
        for k, (kind, p) in enumerate(prepared):
            if kind == "topic":
                units.append((k, None, p[0]))
            else:
                for f, _ in p:
                    if not links[f]["static"]:
                        units.append((k, f, np.array([x[0] for x in links[f]["samples"]], dtype=np.int64)))
        start = max(int(u[2][0]) for u in units)
        end = min(int(u[2][-1]) for u in units)
        grid, k = [], 0
        while True:
            t = start + int(np.floor(k * 1e9 / fps + 0.5))
            if t > end:
                break
            grid.append(t)
            k += 1
        grid = np.array(grid, dtype=np.int64)
        unit_picks = []
        for u in units:
            t_pick = time.perf_counter()
            unit_picks.append(picks(u[2], grid, streams[u[0]].align, streams[u[0]].tol))
            if u[1] is not None:
                tf_s += time.perf_counter() - t_pick
        ok = np.ones(len(grid), bool)
        for p in unit_picks:
            ok &= p[0]
        kept = np.flatnonzero(ok)
        g = grid[kept]
        values = {}
        for k, (s, (kind, p)) in enumerate(zip(streams, prepared)):
            mine = [(u, unit_picks[j]) for j, u in enumerate(units) if u[0] == k]
            if kind == "topic":
                times, nums, fields = p
                _, (_, i0, i1, w) = mine[0]
                i0, i1, w = i0[kept], i1[kept], w[kept]
                for n, (func, path, unwrap) in enumerate(s.numbers):
                    if func == "value":
                        v = np.array(nums[n], float)
                        v = interp(v, times, i0, i1, g, start) if s.align == "linear" else v[i0]
                    else:
                        q = np.array(nums[n])
                        rot = slerp(q, i0, i1, w) if s.align == "linear" else Rotation.from_quat(q[i0])
                        v = angle(rot, func)
                    values[(k, n)] = np.unwrap(v) if unwrap else v
                for n, path in enumerate(s.fields):
                    values[(k, "field", n)] = [fields[n][i] for i in i0]
            else:
                t_tf = time.perf_counter()
                by_link = {u[1]: pk for u, pk in mine}
                total = RigidTransform.identity(len(g))
                for f, inverse in p:
                    link = links[f]
                    smp = link["samples"]
                    if link["static"]:
                        tr = np.tile(smp[-1][1], (len(g), 1))
                        rot = Rotation.from_quat(np.tile(smp[-1][2], (len(g), 1)))
                    else:
                        _, i0, i1, w = by_link[f]
                        i0, i1, w = i0[kept], i1[kept], w[kept]
                        times = np.array([x[0] for x in smp], dtype=np.int64)
                        trs = np.array([x[1] for x in smp])
                        qs = np.array([x[2] for x in smp])
                        if s.align == "linear":
                            tr = np.stack([interp(trs[:, c], times, i0, i1, g, start) for c in range(3)], axis=1)
                            rot = slerp(qs, i0, i1, w)
                        else:
                            tr, rot = trs[i0], Rotation.from_quat(qs[i0])
                    link_tf = RigidTransform.from_components(tr, rot)
                    total = total * (link_tf.inv() if inverse else link_tf)
                tr, rot = total.as_components()
                quat = rot.as_quat(canonical=True)
                tf_s += time.perf_counter() - t_tf
                for n, (func, path, unwrap) in enumerate(s.numbers):
                    if func != "value":
                        v = angle(rot, func)
                    else:
                        part, _, comp = path.partition(".")
                        v = tr[:, "xyz".index(comp)] if part == "translation" else quat[:, "xyzw".index(comp)]
                    values[(k, n)] = np.unwrap(v) if unwrap else v
                values[(k, "translation")] = tr
                values[(k, "rotation")] = quat
        if timings is not None:
            timings["decode_s"] += decode_s
            # Everything after decoding: the links, the alignment, the lookups.
            timings["align_s"] += time.perf_counter() - started + links_s
            timings["tf_s"] += tf_s
            timings["frames"] += len(kept)
        index = len({f["episode_index"] for f in frames})
        for j, f in enumerate(kept):
            row = {"episode_index": index, "frame_index": int(f), "t_ns": int(grid[f]),
                   "state": [values[(s_, n)][j] for s_, n, _ in state],
                   "action": [values[(s_, n)][j] for s_, n, _ in action]}
            for name, kind, s_, n in columns:
                if kind == "field":
                    row[name] = values[(s_, "field", streams[s_].fields.index(n))][j]
                elif kind == "number":
                    row[name] = values[(s_, n)][j]
                else:
                    v = values[(s_, kind)][j]
                    row[name] = dict(zip("xyzw", v.tolist()))
            frames.append(row)
    return frames, (state, action, columns)


def close(a, b, is_angle, scale):
    if is_angle:
        d = (a - b + math.pi) % (2 * math.pi) - math.pi
        return abs(d) <= 1e-6
    return abs(a - b) <= 1e-6 * max(scale, 1e-12) + 1e-12


def check(map_path, out, recordings):
    map_ = tomllib.loads(Path(map_path).read_text())
    want, (state, action, columns) = reference(map_, recordings)
    got = pq.read_table(Path(out) / "frames.parquet").to_pylist()
    problems = []
    if len(got) != len(want):
        problems.append(f"{len(got)} frames, the reference has {len(want)}")
    angular = {"state": [e[0] != "value" or e[1].startswith("rotation") for _, _, e in state],
               "action": [e[0] != "value" or e[1].startswith("rotation") for _, _, e in action]}
    scale = {key: [max(abs(float(w[key][k])) for w in want) if want else 1.0 for k in range(len(angular[key]))]
             for key in ("state", "action")}
    for i, (g, w) in enumerate(zip(got, want)):
        for key in ["episode_index", "frame_index", "t_ns"]:
            if g[key] != w[key]:
                problems.append(f"frame {i}: {key} {g[key]} != {w[key]}")
        for key, ours in [("state", "observation.state"), ("action", "action")]:
            for k, (a, b) in enumerate(zip(g[ours], w[key])):
                if not close(float(a), float(b), angular[key][k], scale[key][k]):
                    problems.append(f"frame {i}: {key}[{k}] {a} != {b}")
        for name, kind, _, _ in columns:
            a, b = g[name], w[name]
            if isinstance(b, dict):
                if any(abs(a[c] - b[c]) > 1e-6 for c in b):
                    problems.append(f"frame {i}: {name} {a} != {b}")
            elif isinstance(b, (float, np.floating)):
                if not close(float(a), float(b), True, 1.0):
                    problems.append(f"frame {i}: {name} {a} != {b}")
            elif a != b:
                problems.append(f"frame {i}: {name} {a} != {b}")
        if len(problems) > 20:
            break
    print(f"{map_path}: {len(got)} frames; reference {len(want)}")
    for p in problems[:20]:
        print("MISMATCH", p)
    return 1 if problems else 0


def time_reference(map_path, recordings, repeat):
    map_ = tomllib.loads(Path(map_path).read_text())
    best = None
    for _ in range(repeat):
        t = {"decode_s": 0.0, "align_s": 0.0, "tf_s": 0.0, "frames": 0}
        started = time.perf_counter()
        reference(map_, recordings, t)
        t["total_s"] = time.perf_counter() - started
        if best is None or t["align_s"] < best["align_s"]:
            best = t
    print(json.dumps(best))


if __name__ == "__main__":
    if sys.argv[1] == "write":
        write(sys.argv[2])
    elif sys.argv[1] == "check":
        sys.exit(check(sys.argv[2], sys.argv[3], sys.argv[4:]))
    elif sys.argv[1] == "write-big":
        write_big(sys.argv[2], float(sys.argv[3]))
    elif sys.argv[1] == "rss":
        sys.exit(rss(sys.argv[2:]))
    elif sys.argv[1] == "time":
        args = sys.argv[3:]
        repeat = 1
        if "--repeat" in args:
            k = args.index("--repeat")
            repeat = int(args[k + 1])
            args = args[:k] + args[k + 2:]
        time_reference(sys.argv[2], args, repeat)
    else:
        sys.exit(__doc__)
