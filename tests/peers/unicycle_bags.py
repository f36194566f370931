"""Demonstrations of a known controller, recorded as a robot would: the behaviour-cloning test
case of issue 23 (tests/bc_peers.rs, benches/bc_vs_peers.rs).

    unicycle_bags.py write DIR [--episodes N] [--seed S] [--storage sqlite3|mcap] [--no-ros1]
    unicycle_bags.py features DATASET OUT_DIR [--model gbr|mlp|lstm] [--history T]
                              [--test-fraction F] [--validation-fraction F] [--seed S] [...]

`write` simulates N episodes of a unicycle driven to a goal and writes them with rosbags'
writers, twice, with the same messages at the same log times:

- DIR/ros1/episode_NNN.bag: one ROS 1 bag per episode (as `rosbag record` per demonstration;
  not with --no-ros1);
- DIR/ros2/: one ROS 2 bag folder (rosbag2 version 8, sqlite3 or mcap storage) holding every
  episode, each one started by a marker on /episode;
- DIR/map.toml, behaviour cloning's map (`lfdpipe ingest DIR/ros1 --map DIR/map.toml`, and
  DIR/ros2): observation.state = [goal_forward, goal_left], the goal in the robot's frame by
  the TF lookup tf(base_link, goal), and action = [v, omega];
- DIR/map_world.toml, the poses as recorded in the odometry frame: observation.state =
  [x, y, yaw, goal_x, goal_y] from /odom and /goal, the same action. Not the one to learn
  from: LightGBM at 200 episodes gets a test MSE of 0.12 (48 σ²) from these five numbers (the
  heading error is an atan2 of their differences), 1.10 σ² from map.toml's two;
- DIR/truth.json: what the frames must hold (below).

It prints one JSON line: {episodes, frames, messages: {topic: count}, sigma, files}.

Topics (ROS 1 noetic / ROS 2 humble types): /odom nav_msgs/Odometry at ~50 Hz (period 20 ms,
each message up to ±4 ms off; the pose and the twist being executed), /goal
geometry_msgs/PoseStamped at 2 Hz (a goal republisher), /cmd_vel geometry_msgs/Twist at 10 Hz
(the controller), /episode std_msgs/Int32 (the episode number, once at its start), /outcome
std_msgs/String (success when the robot ended within 0.2 m of the goal, else failure; once at
the end), /tf tf2_msgs/TFMessage (odom → base_link with every odometry message, as a
diff-drive controller broadcasts it; odom → goal with every goal message). Log times equal
header stamps.

The controller (the expert being cloned): every 100 ms, 5 ms after the odometry sample it reads
(the latest one at or before its tick), it commands

    v = K_V · tanh(d) + n_v,    ω = K_W · wrap(atan2(g_y − y, g_x − x) − yaw) + n_ω

with d the distance to the goal, wrap into [−π, π), and n_v, n_ω ~ N(0, SIGMA²) independent
(SIGMA = 0.05, actions of range about 1). The robot executes each command exactly (circular
arcs) until the next. Starts: position uniform in [−2, 2]², goal 1–3 m away in a uniform
direction, heading within ±2π/3 of the goal's bearing (|heading error| then only shrinks:
K_V·|sin e| < K_W·|e|, so the wrap's jump at ±π is never met). An episode's recording stops at
the first half second after the robot is within 0.15 m of the goal (or at 20 s).

Frames at 10 fps (as-of, log time) start at the first command and land on every command, so
frame k holds the odometry sample the controller read at tick k, the goal, and its command.
truth.json holds, per episode, the frames' t_ns, state (map.toml's), state_world
(map_world.toml's), action (noisy, as recorded) and clean_action (the controller without
noise), and the label, all float64 before the frames' float32 rounding. The best any
learner can do on the recorded actions is the noise: MSE ≈ SIGMA² per element.

`features` makes, by hand from an ingested dataset (frames.parquet + episodes.parquet), a bc
out dir's features.parquet (split, episode_index, frame_index, x_0.., y_0.., metadata
`bc.params` and `bc.inputs`; the model and its params from the flags) and metrics.parquet, so that tests/peers/check_bc.py and
benches/peers/bc_torch.py can be run before the `bc` stage exists. Layout chosen here (the
stage's own may differ; the peers do not depend on it): x is `history` blocks of the state,
oldest first, the episode's first state repeated before its start; y is the action; episodes
are split at random (seeded) into test, validation and train. Its metrics.parquet holds the
rows of model "oracle": the known controller's MSE on the recorded actions (the noise floor),
per split and element, which is what "ours" is compared with in the peer's report.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

SECOND = 1_000_000_000
MS = 1_000_000
T0 = 1_700_000_000 * SECOND
EPISODE_SPACING = 60 * SECOND  # episode k starts at T0 + k·60 s (20 s at most, then a reset)
FPS = 10
CONTROL_PERIOD = SECOND // FPS
CONTROL_LAG = 5 * MS  # a command follows the odometry it was computed from by 5 ms
ODOM_PERIOD = 20 * MS
ODOM_JITTER = 4 * MS
GOAL_PERIOD = 500 * MS
K_V = 0.8
K_W = 1.0
SIGMA = 0.05
MAX_STEPS = 200
REACHED = 0.15
SUCCESS = 0.2

MAP_WORLD_TOML = """\
# The poses as recorded, in the odometry frame: observation.state = [x, y, yaw, goal_x, goal_y].
# lfdpipe ingest ros1/ --map map_world.toml --out world/   (or ros2/): written by unicycle_bags.py
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.1
state_names = ["x", "y", "yaw", "goal_x", "goal_y"]
action_names = ["v", "omega"]

[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y", "yaw(pose.pose.orientation)"]
"/goal" = { fields = ["pose.position.x", "pose.position.y"], max_staleness = 0.75 }

[action]
"/cmd_vel" = ["linear.x", "angular.z"]

[episode]
split = { topic = "/episode", field = "data" }
label = { topic = "/outcome", field = "data" }
"""

MAP_TOML = """\
# Behaviour cloning's view: the goal in the robot's frame, observation.state = [goal_forward,
# goal_left] (TF: odom -> base_link from the odometry, odom -> goal from the goal broadcaster).
# lfdpipe ingest ros1/ --map map.toml --out dataset/   (or ros2/): written by unicycle_bags.py
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.1
state_names = ["goal_forward", "goal_left"]
action_names = ["v", "omega"]

[state]
"tf(base_link, goal)" = { fields = ["translation.x", "translation.y"], max_staleness = 0.75 }

[action]
"/cmd_vel" = ["linear.x", "angular.z"]

[episode]
split = { topic = "/episode", field = "data" }
label = { topic = "/outcome", field = "data" }
"""


def wrap(a):
    """Into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def controller(state):
    """The expert's command (without its noise) from the world-frame state."""
    x, y, yaw, gx, gy = state
    d = math.hypot(gx - x, gy - y)
    return [K_V * math.tanh(d), K_W * wrap(math.atan2(gy - y, gx - x) - yaw)]


def controller_relative(forward, left):
    """The same command from the goal in the robot's frame."""
    return [K_V * math.tanh(math.hypot(forward, left)), K_W * math.atan2(left, forward)]


def in_robot_frame(state):
    """The goal in the robot's frame (x forward, y left) of a world-frame state."""
    x, y, yaw, gx, gy = state
    c, s = math.cos(yaw), math.sin(yaw)
    return [c * (gx - x) + s * (gy - y), -s * (gx - x) + c * (gy - y)]


def advance(pose, u, dt):
    """The unicycle's pose after `dt` seconds at constant (v, w): an exact circular arc."""
    x, y, th = pose
    v, w = u
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt)
    return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)),
            th + w * dt)


def episode(rng, k):
    """One demonstration: its messages as (topic, log_time, kind, payload) and its truth."""
    t_e = T0 + k * EPISODE_SPACING
    x0, y0 = rng.uniform(-2, 2, 2)
    dist, bearing = rng.uniform(1, 3), rng.uniform(-math.pi, math.pi)
    gx, gy = x0 + dist * math.cos(bearing), y0 + dist * math.sin(bearing)
    pose = (x0, y0, bearing + rng.uniform(-2 * math.pi / 3, 2 * math.pi / 3))
    # The controller's ticks, its commands, and the pose at each tick; odometry in between.
    ticks = []  # (tick time, pose at the tick, odometry sample read, command, clean command)
    odom = []  # (time, pose, executed command)
    t_pose, u = t_e, (0.0, 0.0)  # the pose `pose` holds at time t_pose, executing u
    jitter = rng.integers(-ODOM_JITTER, ODOM_JITTER, MAX_STEPS * 5 + 10)
    jitter[0] = 0  # the first odometry sample opens the episode

    def odom_time(j):
        return t_e + j * ODOM_PERIOD + int(jitter[j])

    j = 0
    steps = MAX_STEPS
    for n in range(MAX_STEPS):
        tick = t_e + CONTROL_LAG + n * CONTROL_PERIOD
        # Odometry samples up to the tick (the robot still executes the previous command).
        while True:
            t_j = odom_time(j)
            if t_j > tick:
                break
            odom.append((t_j, advance(pose, u, (t_j - t_pose) / SECOND), u))
            j += 1
        read = odom[-1]
        pose = advance(pose, u, (tick - t_pose) / SECOND)
        t_pose = tick
        x, y, th = read[1]
        state = [x, y, wrap(th), gx, gy]
        clean = controller(state)
        u = (clean[0] + rng.normal(0, SIGMA), clean[1] + rng.normal(0, SIGMA))
        ticks.append((tick, state, [float(u[0]), float(u[1])], clean))
        if n % 5 == 4 and math.hypot(gx - pose[0], gy - pose[1]) < REACHED:
            steps = n + 1
            break
    # Odometry until the recording stops, steps·100 ms after the episode's start.
    t_end = t_e + steps * CONTROL_PERIOD
    while True:
        t_j = odom_time(j)
        if t_j > t_end + ODOM_JITTER:
            break
        odom.append((t_j, advance(pose, u, (t_j - t_pose) / SECOND), u))
        j += 1
    final = odom[-1][1]
    label = "success" if math.hypot(gx - final[0], gy - final[1]) < SUCCESS else "failure"
    msgs = [("/episode", t_e - 10 * MS, "int", k)]
    msgs += [("/odom", t, "odom", (p, v)) for t, p, v in odom]
    msgs += [("/tf", t, "tf", ("odom", "base_link", p)) for t, p, _ in odom]
    goals = [t_e + m * GOAL_PERIOD for m in range(steps // 5 + 1)]
    msgs += [("/goal", t, "goal", (gx, gy)) for t in goals]
    msgs += [("/tf", t, "tf", ("odom", "goal", (gx, gy, 0.0))) for t in goals]
    msgs += [("/cmd_vel", t, "twist", u) for t, _, u, _ in ticks]
    msgs.append(("/outcome", t_end + 10 * MS, "string", label))
    msgs.sort(key=lambda m: m[1])
    truth = {
        "episode_index": k,
        "label": label,
        "t_ns": [t for t, _, _, _ in ticks],
        "state": [in_robot_frame(s) for _, s, _, _ in ticks],
        "state_world": [s for _, s, _, _ in ticks],
        "action": [u for _, _, u, _ in ticks],
        "clean_action": [c for _, _, _, c in ticks],
    }
    return msgs, truth


TYPES = {
    "odom": "nav_msgs/msg/Odometry",
    "goal": "geometry_msgs/msg/PoseStamped",
    "twist": "geometry_msgs/msg/Twist",
    "tf": "tf2_msgs/msg/TFMessage",
    "int": "std_msgs/msg/Int32",
    "string": "std_msgs/msg/String",
}


def build(ts, kind, t, payload, seq, ros1):
    """A rosbags message object of the store `ts`."""
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    V3, Pt, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]

    def header(frame):
        extra = {"seq": seq} if ros1 else {}
        return T["std_msgs/msg/Header"](**extra, stamp=Time(sec=t // SECOND, nanosec=t % SECOND), frame_id=frame)

    if kind == "odom":
        (x, y, th), (v, w) = payload
        pose = T["geometry_msgs/msg/Pose"](position=Pt(x=x, y=y, z=0.0),
                                           orientation=Q(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)))
        twist = T["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
        cov = np.zeros(36)
        return T["nav_msgs/msg/Odometry"](
            header=header("odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov))
    if kind == "tf":
        parent, child, (x, y, th) = payload
        h = header(parent)
        return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=h, child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=V3(x=x, y=y, z=0.0),
                rotation=Q(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))))])
    if kind == "goal":
        gx, gy = payload
        return T["geometry_msgs/msg/PoseStamped"](
            header=header("odom"),
            pose=T["geometry_msgs/msg/Pose"](position=Pt(x=gx, y=gy, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))
    if kind == "twist":
        v, w = payload
        return T["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
    if kind == "int":
        return T["std_msgs/msg/Int32"](data=payload)
    return T["std_msgs/msg/String"](data=payload)


def write_ros1(path, msgs):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    # rosbags' Noetic store lacks tf2_msgs: ROS 1 Noetic's tf2_msgs/TFMessage.msg.
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n", "tf2_msgs/msg/TFMessage"))
    path.unlink(missing_ok=True)
    w = Writer(path)
    w.set_compression(Writer.CompressionFormat.LZ4)
    w.open()
    conns, seqs = {}, {}
    for topic, t, kind, payload in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, TYPES[kind], typestore=ts)
        seqs[topic] = seqs.get(topic, -1) + 1
        w.write(conns[topic], t, ts.serialize_ros1(build(ts, kind, t, payload, seqs[topic], True), TYPES[kind]))
    w.close()


def write_ros2(path, msgs, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    if path.exists():
        shutil.rmtree(path)
    w = Writer(path, version=8, storage_plugin=getattr(StoragePlugin, storage.upper()))
    w.open()
    conns = {}
    for topic, t, kind, payload in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, TYPES[kind], typestore=ts)
        w.write(conns[topic], t, ts.serialize_cdr(build(ts, kind, t, payload, 0, False), TYPES[kind]))
    w.close()


def cmd_write(a):
    out = Path(a.dir)
    if a.ros1:
        (out / "ros1").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(a.seed)
    every, truths, counts = [], [], {}
    for k in range(a.episodes):
        msgs, truth = episode(rng, k)
        if a.ros1:
            write_ros1(out / "ros1" / f"episode_{k:03}.bag", msgs)
        every += msgs
        truths.append(truth)
        for m in msgs:
            counts[m[0]] = counts.get(m[0], 0) + 1
    write_ros2(out / "ros2", every, a.storage)
    (out / "map.toml").write_text(MAP_TOML)
    (out / "map_world.toml").write_text(MAP_WORLD_TOML)
    frames = sum(len(t["t_ns"]) for t in truths)
    (out / "truth.json").write_text(json.dumps({
        "sigma": SIGMA, "fps": FPS, "k_v": K_V, "k_w": K_W, "seed": a.seed, "frames": frames,
        "state_names": ["goal_forward", "goal_left"], "action_names": ["v", "omega"],
        "state_world_names": ["x", "y", "yaw", "goal_x", "goal_y"],
        "episodes": truths,
    }))
    print(json.dumps({"episodes": a.episodes, "frames": frames, "messages": counts, "sigma": SIGMA,
                      "storage": a.storage,
                      "files": {"ros1": str(out / "ros1") if a.ros1 else None, "ros2": str(out / "ros2"),
                                "map": str(out / "map.toml"), "map_world": str(out / "map_world.toml"),
                                "truth": str(out / "truth.json")}}))


# ---------------------------------------------------------------------------------------------
# A features.parquet made by hand (the bc stage's out-dir contract, issue 23)
# ---------------------------------------------------------------------------------------------

def split_episodes(n, test_fraction, validation_fraction, seed):
    order = np.random.default_rng(seed).permutation(n)
    n_test = max(1, round(n * test_fraction)) if test_fraction > 0 else 0
    n_val = max(1, round(n * validation_fraction)) if validation_fraction > 0 else 0
    split = np.array(["train"] * n, dtype=object)
    split[order[:n_test]] = "test"
    split[order[n_test:n_test + n_val]] = "validation"
    return split


def cmd_features(a):
    import pyarrow as pa
    import pyarrow.parquet as pq

    frames = pq.read_table(Path(a.dataset) / "frames.parquet")
    ep = frames.column("episode_index").to_numpy()
    fi = frames.column("frame_index").to_numpy()
    state = np.array(frames.column("observation.state").to_pylist(), dtype=np.float64)
    action = np.array(frames.column("action").to_pylist(), dtype=np.float64)
    episodes = np.unique(ep)
    split_of = dict(zip(episodes.tolist(), split_episodes(len(episodes), a.test_fraction,
                                                          a.validation_fraction, a.seed)))
    rows_x = []
    for i in range(len(ep)):
        first = i
        while first > 0 and ep[first - 1] == ep[i]:
            first -= 1
        blocks = [state[max(first, i - a.history + 1 + h)] for h in range(a.history)]
        rows_x.append(np.concatenate(blocks))
    x = np.array(rows_x)
    split = np.array([split_of[e] for e in ep.tolist()])
    learning_rate = a.learning_rate if a.learning_rate is not None else (0.1 if a.model == "gbr" else 1e-3)
    params = {"model": a.model, "history": a.history, "inputs": [], "test_fraction": a.test_fraction,
              "validation_fraction": a.validation_fraction, "split_seed": a.seed,
              "iterations": a.iterations, "learning_rate": learning_rate, "max_depth": a.max_depth,
              "min_leaf_size": a.min_leaf_size, "epochs": a.epochs, "hidden": a.hidden,
              "batch_size": a.batch_size}
    cols = {"split": pa.array(split.tolist(), pa.string()),
            "episode_index": pa.array(ep, pa.int64()), "frame_index": pa.array(fi, pa.int64())}
    cols.update({f"x_{j}": pa.array(x[:, j], pa.float32()) for j in range(x.shape[1])})
    cols.update({f"y_{j}": pa.array(action[:, j], pa.float32()) for j in range(action.shape[1])})
    table = pa.table(cols).replace_schema_metadata({
        "bc.params": json.dumps(params), "bc.inputs": json.dumps(["observation.state"]),
        "lfdpipe.note": "made by hand by tests/peers/unicycle_bags.py features"})
    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out / "features.parquet")
    # The oracle: the known controller on the frames' own (float32) states.
    if state.shape[1] == 2:
        clean = np.array([controller_relative(*s) for s in state])
    elif state.shape[1] == 5:
        clean = np.array([controller(s) for s in state])
    else:
        raise SystemExit(f"{a.dataset}: a state of {state.shape[1]} elements is neither map's")
    names = json.loads(pq.read_metadata(Path(a.dataset) / "frames.parquet").metadata.get(
        b"action_names", b'["v", "omega"]'))
    rows = []
    for s in ["train", "validation", "test"]:
        m = split == s
        if not m.any():
            continue
        for e, cols_ in [("all", slice(None))] + [(n, j) for j, n in enumerate(names)]:
            err = action[m][:, cols_] - clean[m][:, cols_]
            target = action[m][:, cols_]
            r2 = 1 - np.sum(err ** 2) / np.sum((target - target.mean(axis=0)) ** 2)
            rows.append({"model": "oracle", "split": s, "element": e, "mse": float(np.mean(err ** 2)),
                         "mae": float(np.mean(np.abs(err))), "r2": float(r2), "frames": int(m.sum())})
    pq.write_table(pa.Table.from_pylist(rows), out / "metrics.parquet")
    print(json.dumps({"rows": len(ep), "features": x.shape[1], "targets": action.shape[1],
                      "splits": {s: int((split == s).sum()) for s in ["train", "validation", "test"]},
                      "oracle_test_mse": next((r["mse"] for r in rows if r["split"] == "test"
                                               and r["element"] == "all"), None)}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("dir")
    w.add_argument("--episodes", type=int, default=8)
    w.add_argument("--seed", type=int, default=23)
    w.add_argument("--storage", choices=["sqlite3", "mcap"], default="sqlite3")
    w.add_argument("--no-ros1", dest="ros1", action="store_false", help="write the ROS 2 bag only")
    f = sub.add_parser("features")
    f.add_argument("dataset")
    f.add_argument("out_dir")
    f.add_argument("--history", type=int, default=1)
    f.add_argument("--test-fraction", type=float, default=0.2)
    f.add_argument("--validation-fraction", type=float, default=0.1)
    f.add_argument("--seed", type=int, default=1)
    f.add_argument("--iterations", type=int, default=200)
    f.add_argument("--model", choices=["gbr", "mlp", "lstm"], default="gbr")
    f.add_argument("--learning-rate", type=float, default=None, help="default: 0.1 for gbr, 1e-3 for mlp and lstm")
    f.add_argument("--max-depth", type=int, default=6)
    f.add_argument("--min-leaf-size", type=int, default=20)
    f.add_argument("--epochs", type=int, default=30)
    f.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    f.add_argument("--batch-size", type=int, default=64)
    a = ap.parse_args()
    sys.dont_write_bytecode = True
    {"write": cmd_write, "features": cmd_features}[a.cmd](a)


if __name__ == "__main__":
    main()
