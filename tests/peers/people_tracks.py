"""A people tracker's output recorded as a robot would, and the numpy reference of the
`observation.people` column that `lfdpipe ingest --map` must make of it (tests/people_tracks.rs).

    people_tracks.py write DIR

writes, with rosbags' writers:

- DIR/rec/walk1.bag (ROS 1 noetic) and DIR/rec/walk2/ (ROS 2 humble, mcap): two recordings of
  a robot driving a unicycle among four walkers (different speeds, turns and walkers in each);
- DIR/rec/map_tracks.toml, map_velocity.toml, map_poses.toml: the three maps below;
- DIR/reference.json: per map, per recording (by file name), per tracker message of the
  map's topic its log time and people [rho, phi, rho_dot, phi_dot, primary] in message order.

Topics (10 s each; log time = header stamp):

- /odom nav_msgs/Odometry and /tf tf2_msgs/TFMessage (odom → base_link) every 20 ms from t0:
  the robot's pose, integrated at 1 ms;
- /cmd_vel geometry_msgs/Twist every 100 ms from t0 + 5 ms: the robot's (v, ω);
- /people people_msgs/People every 100 ms from t0 + 13 ms, header.frame_id "odom": the walkers'
  positions in the odometry frame, ids in `name` (people_msgs is not bundled with rosbags: its
  definition is registered below); `velocity` holds their own velocity in odom;
- /people_robot people_msgs/People at the same times, frame "base_link": the positions relative
  to the robot, and in `velocity` the rate of change of that relative position (the robot's
  own motion included: R(−θ)(v_person − v_robot) − ω × p);
- /people_poses geometry_msgs/PoseArray at the same times, frame "base_link": the same relative
  positions without ids, in a shuffled order.

Walkers: alice and bob walk the whole time; carol is tracked from 2.5 s to 6.5 s only; dave
appears at 4 s (and the tracker misses bob for one message at 5 s). Who is who in the PoseArray
is known here (the reference's tracks) but not to lfdpipe, which must associate them.

The reference, in numpy, of each map's semantics (README "[people]"):

- map_tracks.toml (tracker_frame = "odom"): each message's positions taken into base_link by
  the odom → base_link transform at its time, interpolated between the two /tf samples around
  it (translation linear, yaw along the shorter arc, as tf2); ρ = hypot(x, y), φ = atan2(y, x);
  ρ̇, φ̇ the backward difference to the same name in the previous message (φ's difference
  wrapped into (−π, π]), the forward difference at a track's first message, 0 for a track seen
  once; primary: the person nearest at the first frame's message;
- map_velocity.toml: positions as published, ρ̇ = (x ẋ + y ẏ)/ρ, φ̇ = (x ẏ − y ẋ)/ρ² from the
  published velocity; primary: bob;
- map_poses.toml: the PoseArray's positions, the rates from the true identities (which
  lfdpipe recovers by nearest-neighbour association within 1 m); primary: the nearest at the
  first frame's message.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SECOND = 1_000_000_000
MS = 1_000_000
T0 = 1_700_000_000 * SECOND
DURATION = 10 * SECOND
ODOM_PERIOD = 20 * MS
TRACKER_OFFSET = 13 * MS
TRACKER_PERIOD = 100 * MS

PERSON_MSG = """
string name
geometry_msgs/Point position
geometry_msgs/Point velocity
float64 reliability
string[] tagnames
string[] tags
"""
PEOPLE_MSG = """
std_msgs/Header header
people_msgs/Person[] people
"""

MAP_HEAD = """fps = 10
max_staleness = 0.25
[state]
"/odom" = ["twist.twist.linear.x", "twist.twist.angular.z"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
"""

MAPS = {
    "map_tracks.toml": MAP_HEAD + """[people]
topic = "/people"
ids = "people[].name"
position = "people[].position"
frame = "base_link"
tracker_frame = "odom"
primary = "nearest"
""",
    "map_velocity.toml": MAP_HEAD + """[people]
topic = "/people_robot"
ids = "people[].name"
position = "people[].position"
velocity = "people[].velocity"
frame = "base_link"
primary = { id = "bob" }
""",
    "map_poses.toml": MAP_HEAD + """[people]
topic = "/people_poses"
position = "poses[].position"
associate = "nearest"
gate = 1.0
primary = "nearest"
""",
}


def typestore(ros1):
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(PERSON_MSG, "people_msgs/msg/Person"))
    types.update(get_types_from_msg(PEOPLE_MSG, "people_msgs/msg/People"))
    if ros1:
        # rosbags' Noetic store lacks tf2_msgs: ROS 1 Noetic's tf2_msgs/TFMessage.msg.
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", "tf2_msgs/msg/TFMessage"))
    ts.register(types)
    return ts


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class Scene:
    """The robot and the walkers of one recording, as functions of t (s from t0)."""

    def __init__(self, k):
        self.k = k
        # The robot: v(t), ω(t) integrated at 1 ms from the origin.
        dt = 1e-3
        ts = np.arange(0, DURATION / SECOND + 0.05, dt)
        v = 0.4 + 0.1 * k + 0.1 * np.sin(0.5 * ts)
        w = (0.3 if k == 0 else -0.25) * np.cos(0.4 * ts)
        th = np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
        x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(th[:-1]) * dt)])
        y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(th[:-1]) * dt)])
        self.grid = ts
        self.robot = (x, y, th, v, w)

    def robot_at(self, t):
        """(x, y, θ, v, ω) at a time on the 1 ms grid."""
        i = int(round(t * 1000))
        return tuple(a[i] for a in self.robot)

    def walkers(self, t):
        """{name: (position, velocity)} of the walkers tracked at t, in odom."""
        s = 1.0 if self.k == 0 else -1.0
        out = {
            "alice": (np.array([3.0 + 0.3 * t, 1.5 * s]), np.array([0.3, 0.0])),
            "bob": (np.array([2.0 + 1.5 * np.cos(0.5 * t), -2.5 * s + 1.5 * np.sin(0.5 * t)]),
                    np.array([-0.75 * np.sin(0.5 * t), 0.75 * np.cos(0.5 * t)])),
        }
        if 2.5 <= t < 6.5:
            out["carol"] = (np.array([6.0 - 0.5 * (t - 2.5), 4.0 * s]), np.array([-0.5, 0.0]))
        if t >= 4.0:
            out["dave"] = (np.array([8.0, -1.0 * s + 0.2 * (t - 4.0)]), np.array([0.0, 0.2]))
        if abs(t - 5.013) < 1e-6:
            del out["bob"]
        return out


def relative(robot, p, v):
    """A walker's position and the rate of that position in the robot frame."""
    x, y, th, rv, rw = robot
    c, s = np.cos(th), np.sin(th)
    d = p - np.array([x, y])
    rel = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    dv = v - np.array([rv * c, rv * s])
    # R(−θ)(v_p − v_robot) − ω × p_rel
    rate = np.array([c * dv[0] + s * dv[1] + rw * rel[1], -s * dv[0] + c * dv[1] - rw * rel[0]])
    return rel, rate


def messages(scene, ts, ros1):
    """(topic, msgtype, log_time, message) of one recording, in time order; and the tracker
    messages' truth: [(t_ns, [(name, odom position, robot position, robot rate)])]."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    Point, Quat, Pose, Vec3 = (T[f"geometry_msgs/msg/{n}"] for n in ["Point", "Quaternion", "Pose", "Vector3"])
    Twist = T["geometry_msgs/msg/Twist"]

    def header(t, frame):
        extra = {"seq": 0} if ros1 else {}
        return Header(**extra, stamp=Time(sec=t // SECOND, nanosec=t % SECOND), frame_id=frame)

    def quat(th):
        return Quat(x=0.0, y=0.0, z=float(np.sin(th / 2)), w=float(np.cos(th / 2)))

    out = []
    tf_samples = []
    for t in range(T0, T0 + DURATION + 1, ODOM_PERIOD):
        x, y, th, v, w = scene.robot_at((t - T0) / SECOND)
        tf_samples.append((t, x, y, th))
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=quat(th)), covariance=np.zeros(36))
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=Twist(linear=Vec3(x=v, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=w)), covariance=np.zeros(36))
        out.append(("/odom", "nav_msgs/msg/Odometry", t,
                    T["nav_msgs/msg/Odometry"](header=header(t, "odom"), child_frame_id="base_link", pose=pose,
                                               twist=twist)))
        link = T["geometry_msgs/msg/TransformStamped"](
            header=header(t, "odom"), child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](translation=Vec3(x=x, y=y, z=0.0), rotation=quat(th)))
        out.append(("/tf", "tf2_msgs/msg/TFMessage", t, T["tf2_msgs/msg/TFMessage"](transforms=[link])))
    for t in range(T0 + 5 * MS, T0 + DURATION, TRACKER_PERIOD):
        _, _, _, v, w = scene.robot_at((t - T0) / SECOND)
        out.append(("/cmd_vel", "geometry_msgs/msg/Twist", t,
                    Twist(linear=Vec3(x=v, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=w))))
    Person, People = T["people_msgs/msg/Person"], T["people_msgs/msg/People"]
    rng = np.random.default_rng(7 + scene.k)
    truth = []
    for t in range(T0 + TRACKER_OFFSET, T0 + DURATION, TRACKER_PERIOD):
        ts_ = (t - T0) / SECOND
        robot = scene.robot_at(ts_)
        here = []
        for name, (p, v) in scene.walkers(ts_).items():
            rel, rate = relative(robot, p, v)
            here.append((name, p, rel, rate))
        truth.append((t, here))

        def person(name, p, v):
            return Person(name=name, position=Point(x=float(p[0]), y=float(p[1]), z=0.0),
                          velocity=Point(x=float(v[0]), y=float(v[1]), z=0.0), reliability=0.9,
                          tagnames=[], tags=[])

        walkers = scene.walkers(ts_)
        out.append(("/people", "people_msgs/msg/People", t,
                    People(header=header(t, "odom"), people=[person(n, p, walkers[n][1]) for n, p, _, _ in here])))
        out.append(("/people_robot", "people_msgs/msg/People", t,
                    People(header=header(t, "base_link"), people=[person(n, r, rr) for n, _, r, rr in here])))
        order = rng.permutation(len(here))
        poses = [Pose(position=Point(x=float(here[i][2][0]), y=float(here[i][2][1]), z=0.0), orientation=quat(0.0))
                 for i in order]
        truth[-1] = (t, here, order)
        out.append(("/people_poses", "geometry_msgs/msg/PoseArray", t,
                    T["geometry_msgs/msg/PoseArray"](header=header(t, "base_link"), poses=poses)))
    out.sort(key=lambda m: m[2])
    return out, truth, np.array(tf_samples)


def tf_at(samples, t):
    """odom → base_link at t from the published samples: translation linear, yaw on the shorter
    arc between the two samples around t (an exact sample as it is)."""
    times = samples[:, 0]
    i = int(np.searchsorted(times, t, side="right")) - 1
    if times[i] == t:
        return samples[i, 1], samples[i, 2], samples[i, 3]
    a, b = samples[i], samples[i + 1]
    w = (t - a[0]) / (b[0] - a[0])
    return a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * wrap(b[3] - a[3])


def track_rates(times, sightings):
    """Per message, per (name, rho, phi): (rho_dot, phi_dot) by the documented differences."""
    out = []
    for k, msg in enumerate(sightings):
        rates = []
        for name, rho, phi in msg:
            prev = {n: (r, f) for n, r, f in reversed(sightings[k - 1])} if k > 0 else {}
            nxt = {n: (r, f) for n, r, f in reversed(sightings[k + 1])} if k + 1 < len(sightings) else {}
            if name in prev:
                dt = (times[k] - times[k - 1]) / SECOND
                rates.append(((rho - prev[name][0]) / dt, float(wrap(phi - prev[name][1])) / dt))
            elif name in nxt:
                dt = (times[k + 1] - times[k]) / SECOND
                rates.append(((nxt[name][0] - rho) / dt, float(wrap(nxt[name][1] - phi)) / dt))
            else:
                rates.append((0.0, 0.0))
        out.append(rates)
    return out


def with_primary(times, sightings, rates, primary):
    """Messages as the reference lists them; `primary` a name, or None for the nearest at the
    first message."""
    if primary is None:
        first = next(m for m in sightings if m)
        primary = min(first, key=lambda s: s[1])[0]
    return [{"t": int(t), "people": [[rho, phi, rd, pd, 1.0 if name == primary else 0.0]
                                     for (name, rho, phi), (rd, pd) in zip(msg, r)]}
            for t, msg, r in zip(times, sightings, rates)]


def reference(truth, tf_samples):
    times = [t for t, _, _ in truth]
    polar = lambda p: (float(np.hypot(p[0], p[1])), float(np.arctan2(p[1], p[0])))
    # map_tracks: odom positions through the interpolated transform.
    tracks = []
    for t, here, _ in truth:
        x, y, th = tf_at(tf_samples, t)
        c, s = np.cos(th), np.sin(th)
        msg = []
        for name, p, _, _ in here:
            d = p - np.array([x, y])
            msg.append((name, *polar([c * d[0] + s * d[1], -s * d[0] + c * d[1]])))
        tracks.append(msg)
    out = {"map_tracks.toml": with_primary(times, tracks, track_rates(times, tracks), None)}
    # map_velocity: relative positions and their published rates.
    vel, vel_rates = [], []
    for t, here, _ in truth:
        vel.append([(name, *polar(r)) for name, _, r, _ in here])
        vel_rates.append([((r[0] * rr[0] + r[1] * rr[1]) / np.hypot(*r),
                           (r[0] * rr[1] - r[1] * rr[0]) / (r[0] ** 2 + r[1] ** 2)) for _, _, r, rr in here])
    out["map_velocity.toml"] = with_primary(times, vel, vel_rates, "bob")
    # map_poses: the shuffled order, the true identities.
    poses = [[(here[i][0], *polar(here[i][2])) for i in order] for _, here, order in truth]
    out["map_poses.toml"] = with_primary(times, poses, track_rates(times, poses), None)
    return out


def write(directory):
    directory = Path(directory)
    rec = directory / "rec"
    if rec.exists():
        shutil.rmtree(rec)
    rec.mkdir(parents=True)
    refs = {name: {} for name in MAPS}
    for k, (ros1, name) in enumerate([(True, "walk1.bag"), (False, "walk2")]):
        ts = typestore(ros1)
        msgs, truth, tf_samples = messages(Scene(k), ts, ros1)
        if ros1:
            w = Bag1Writer(rec / name)
        else:
            w = Bag2Writer(rec / name, version=8, storage_plugin=StoragePlugin.MCAP)
        w.open()
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            data = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
            w.write(conns[topic], t, data)
        w.close()
        for map_name, messages_ in reference(truth, tf_samples).items():
            refs[map_name][name] = messages_
    for map_name, text in MAPS.items():
        (rec / map_name).write_text(text)
    (directory / "reference.json").write_text(json.dumps(refs))
    print(json.dumps({"recordings": ["walk1.bag", "walk2"], "maps": sorted(MAPS)}))


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "write":
        sys.exit(__doc__)
    write(sys.argv[2])
