"""Recorded social-navigation demonstrations for RLT* (tests/rlt_recorded.rs): what a robot's
own recordings hold, with a demonstrator whose cost is known.

    rlt_scene_bags.py DIR [--episodes N] [--seed S]

writes DIR/episode_NNN.bag (ROS 1 Noetic, one bag per demonstration, as `rosbag record` per
run) and DIR/map.toml (`lfdpipe ingest DIR --map DIR/map.toml`), and prints one JSON line:
{episodes, frames, messages: {topic: count}}.

Topics: /map nav_msgs/OccupancyGrid (once, at the start, as a latched map is recorded: an
8 × 6 m room at 0.1 m with 1-cell walls, a 0.2 m band of unknown cells (−1) outside them, and
one 0.6 m box per episode; origin (−0.2, −0.2)), /goal geometry_msgs/PoseStamped (once, at the
start), /people geometry_msgs/PoseArray (10 Hz; two standing people, facing random ways, near
the straight line from the start to the goal), /odom nav_msgs/Odometry (10 Hz), /cmd_vel
geometry_msgs/Twist (10 Hz), /outcome std_msgs/String (`success`, at the end).

The demonstrator plans A* on the map's 8-connected 0.1 m cells under the cost per metre
1 + PEOPLE_WEIGHT · Σ_people exp(−d² / 2σ²) (σ = PEOPLE_SIGMA), over the cells at least
CLEARANCE + 0.1 m from every occupied or unknown cell, then drives the path at 0.5 m/s: so it
keeps its distance from people, and the shortest path (RLT*'s initial cost) does not.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

SECOND = 1_000_000_000
T0 = 1_700_000_000 * SECOND
FPS = 10
SPEED = 0.5  # m/s
RES = 0.1  # m per cell
ROOM = (8.0, 6.0)  # m, inside the walls
BAND = 0.2  # m of unknown cells around the walls
ORIGIN = (-BAND, -BAND)
CLEARANCE = 0.2  # the robot's radius (the rlt stage's `clearance` param)
PEOPLE_WEIGHT = 4.0
PEOPLE_SIGMA = 0.4

MAP_TOML = """\
# Recorded social navigation for RLT*: lfdpipe ingest DIR --map DIR/map.toml (rlt_scene_bags.py)
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
state_names = ["x", "y", "theta"]
action_names = ["v", "omega"]
[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y", "yaw(pose.pose.orientation)"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
[columns]
"observation.humans" = { topic = "/people", field = "poses" }
"observation.nav_goal" = { topic = "/goal", field = "pose", once = true }
"observation.map_info" = { topic = "/map", field = "info", once = true }
"observation.map_data" = { topic = "/map", field = "data", once = true }
[episode]
split = "recording"
label = { topic = "/outcome", field = "data" }
"""


def occupancy(rng):
    """The map's cells (row-major from the origin) and the box's centre."""
    w, h = round((ROOM[0] + 2 * BAND) / RES), round((ROOM[1] + 2 * BAND) / RES)
    cells = np.full((h, w), -1, dtype=np.int8)
    b = round(BAND / RES)
    cells[b - 1 : h - b + 1, b - 1 : w - b + 1] = 100  # walls
    cells[b : h - b, b : w - b] = 0
    bx, by = rng.uniform(3.0, 5.0), rng.uniform(1.0, 5.0)
    i0, j0 = round((bx - 0.3 - ORIGIN[0]) / RES), round((by - 0.3 - ORIGIN[1]) / RES)
    cells[j0 : j0 + 6, i0 : i0 + 6] = 100
    return cells


def centre(i, j):
    return ORIGIN[0] + (i + 0.5) * RES, ORIGIN[1] + (j + 0.5) * RES


def cell_of(x, y):
    return int((x - ORIGIN[0]) / RES), int((y - ORIGIN[1]) / RES)


def demonstrate(cells, people, start, goal):
    """A* under the demonstrator's cost; the path as cell centres, start to goal."""
    h, w = cells.shape
    free = distance_transform_edt(cells == 0) * RES >= CLEARANCE + 0.1
    xs, ys = np.meshgrid(ORIGIN[0] + (np.arange(w) + 0.5) * RES, ORIGIN[1] + (np.arange(h) + 0.5) * RES)
    social = sum(np.exp(-((xs - px) ** 2 + (ys - py) ** 2) / (2 * PEOPLE_SIGMA**2)) for px, py, _ in people)
    density = 1.0 + PEOPLE_WEIGHT * social
    s, g = cell_of(*start), cell_of(*goal)
    assert free[s[1], s[0]] and free[g[1], g[0]], "start and goal are free"
    best = {s: 0.0}
    parent = {s: None}
    queue = [(0.0, s)]
    steps = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]
    while queue:
        c, (i, j) = heapq.heappop(queue)
        if (i, j) == g:
            break
        if c > best[(i, j)]:
            continue
        for di, dj in steps:
            n = (i + di, j + dj)
            if not (0 <= n[0] < w and 0 <= n[1] < h and free[n[1], n[0]]):
                continue
            nc = c + math.hypot(di, dj) * RES * density[n[1], n[0]]
            if nc < best.get(n, math.inf):
                best[n], parent[n] = nc, (i, j)
                heapq.heappush(queue, (nc, n))
    path, c = [], g
    while c is not None:
        path.append(centre(*c))
        c = parent[c]
    path.reverse()
    return [start] + path[1:-1] + [goal]


def resample(points, step):
    """Poses every `step` metres along the polyline (heading along it), ending at its end."""
    p = np.asarray(points)
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.append(np.arange(0.0, s[-1], step), s[-1])
    x, y = np.interp(at, s, p[:, 0]), np.interp(at, s, p[:, 1])
    # Smooth the 8-connected corners a little (a moving average of 5, ends kept).
    k = np.ones(5) / 5
    for v in (x, y):
        v[2:-2] = np.convolve(v, k, mode="valid")
    theta = np.arctan2(np.gradient(y), np.gradient(x))
    return list(zip(x, y, theta))


def episode(rng):
    cells = occupancy(rng)
    while True:
        start = (rng.uniform(0.7, 1.2), rng.uniform(1.0, 5.0))
        goal = (rng.uniform(6.8, 7.3), rng.uniform(1.0, 5.0))
        # People near the straight line, where the shortest path would pass through them.
        people = []
        for f in (0.35, 0.65):
            px = start[0] + f * (goal[0] - start[0])
            py = start[1] + f * (goal[1] - start[1]) + rng.uniform(-0.15, 0.15)
            people.append((px, py, rng.uniform(-math.pi, math.pi)))
        dist = distance_transform_edt(cells == 0) * RES
        clear = lambda x, y: dist[cell_of(x, y)[1], cell_of(x, y)[0]]
        if min(clear(*start), clear(*goal), *(clear(px, py) for px, py, _ in people)) > 0.5:
            break
        cells = occupancy(rng)
    path = resample(demonstrate(cells, people, start, goal), SPEED / FPS)
    msgs = [("/map", T0, "map", cells), ("/goal", T0, "goal", goal)]
    for k, (x, y, th) in enumerate(path):
        t = T0 + k * SECOND // FPS
        nxt = path[min(k + 1, len(path) - 1)]
        v = math.hypot(nxt[0] - x, nxt[1] - y) * FPS
        w = math.remainder(nxt[2] - th, 2 * math.pi) * FPS
        msgs += [("/odom", t, "odom", (x, y, th)), ("/cmd_vel", t, "twist", (v, w)), ("/people", t, "people", people)]
    msgs.append(("/outcome", T0 + len(path) * SECOND // FPS, "string", "success"))
    return msgs, len(path)


TYPES = {
    "map": "nav_msgs/msg/OccupancyGrid",
    "goal": "geometry_msgs/msg/PoseStamped",
    "people": "geometry_msgs/msg/PoseArray",
    "odom": "nav_msgs/msg/Odometry",
    "twist": "geometry_msgs/msg/Twist",
    "string": "std_msgs/msg/String",
}


def build(ts, kind, t, payload, seq):
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    V3, Pt, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    header = T["std_msgs/msg/Header"](seq=seq, stamp=Time(sec=t // SECOND, nanosec=t % SECOND), frame_id="map")

    def pose(x, y, th):
        return T["geometry_msgs/msg/Pose"](
            position=Pt(x=x, y=y, z=0.0), orientation=Q(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
        )

    if kind == "map":
        h, w = payload.shape
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=header.stamp, resolution=RES, width=w, height=h, origin=pose(ORIGIN[0], ORIGIN[1], 0.0)
        )
        return T["nav_msgs/msg/OccupancyGrid"](header=header, info=info, data=payload.reshape(-1))
    if kind == "goal":
        return T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose(payload[0], payload[1], 0.0))
    if kind == "people":
        return T["geometry_msgs/msg/PoseArray"](header=header, poses=[pose(*p) for p in payload])
    if kind == "odom":
        cov = np.zeros(36)
        return T["nav_msgs/msg/Odometry"](
            header=header,
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(*payload), covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
                covariance=cov,
            ),
        )
    if kind == "twist":
        v, w = payload
        return T["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
    return T["std_msgs/msg/String"](data=payload)


def write_bag(path, msgs):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    path.unlink(missing_ok=True)
    w = Writer(path)
    w.open()
    conns, seqs = {}, {}
    for topic, t, kind, payload in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, TYPES[kind], typestore=ts)
        seqs[topic] = seqs.get(topic, -1) + 1
        w.write(conns[topic], t, ts.serialize_ros1(build(ts, kind, t, payload, seqs[topic]), TYPES[kind]))
    w.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    out = Path(a.dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(a.seed)
    frames, counts = 0, {}
    for k in range(a.episodes):
        msgs, n = episode(rng)
        write_bag(out / f"episode_{k:03}.bag", msgs)
        frames += n
        for topic, *_ in msgs:
            counts[topic] = counts.get(topic, 0) + 1
    (out / "map.toml").write_text(MAP_TOML)
    print(json.dumps({"episodes": a.episodes, "frames": frames, "messages": counts}))


if __name__ == "__main__":
    main()
