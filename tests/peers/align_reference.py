"""Independent reference for `lfdpipe ingest --map`: recordings written by rosbags, frames
recomputed with pandas.merge_asof from rosbags' own decoding, compared with lfdpipe's tables.

    align_reference.py write DIR           write DIR/demo.bag (ROS 1) and DIR/demo2 (ROS 2, mcap)
    align_reference.py check MAP OUT REC…  recompute the frames of REC… under MAP, compare with OUT

The recordings have jittered topic rates, header stamps that arrive out of order, a gap in
/odom, variable-length scans, episode markers and outcomes. Exit status 0 when every row and
value agrees; otherwise the differences are printed.
"""

import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_typestore

T0 = 1_700_000_000_000_000_000
SECOND = 1_000_000_000


def jittered(rng, start, end, hz, jitter=0.3):
    """Times from start to end at about `hz`, each period off by up to ±jitter of itself."""
    out, t = [], start
    period = SECOND / hz
    while t < end:
        out.append(int(t))
        t += period * (1 + rng.uniform(-jitter, jitter))
    return out


def messages(ts, rng, ros1=False):
    """(topic, msgtype, log_time, message) of one recording, in time order."""
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    geo = {n: ts.types[f"geometry_msgs/msg/{n}"] for n in
           ["Point", "Quaternion", "Pose", "PoseWithCovariance", "Vector3", "Twist", "TwistWithCovariance"]}
    Odometry = ts.types["nav_msgs/msg/Odometry"]
    LaserScan = ts.types["sensor_msgs/msg/LaserScan"]
    Int32 = ts.types["std_msgs/msg/Int32"]
    String = ts.types["std_msgs/msg/String"]
    Float32 = ts.types["std_msgs/msg/Float32"]

    def header(t):
        extra = {"seq": 0} if ros1 else {}
        return Header(**extra, stamp=Time(sec=t // SECOND, nanosec=t % SECOND), frame_id="odom")

    end = T0 + 12 * SECOND
    out = []
    # Odometry at ~30 Hz with a 0.8 s gap; header stamps lag by 0-40 ms, so they reorder.
    x = y = 0.0
    for t in jittered(rng, T0 + 13_000_000, end, 30):
        if T0 + 3 * SECOND <= t < T0 + int(3.8 * SECOND):
            continue
        x += rng.normal(0, 0.05)
        y += rng.normal(0, 0.05)
        stamp = t - int(rng.uniform(0, 40e6))
        cov = np.zeros(36)
        cov[0] = rng.uniform(0, 1)
        pose = geo["PoseWithCovariance"](
            pose=geo["Pose"](position=geo["Point"](x=x, y=y, z=0.0),
                             orientation=geo["Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=cov)
        twist = geo["TwistWithCovariance"](
            twist=geo["Twist"](linear=geo["Vector3"](x=0.0, y=0.0, z=0.0),
                               angular=geo["Vector3"](x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36))
        out.append(("/odom", "nav_msgs/msg/Odometry", t,
                    Odometry(header=header(stamp), child_frame_id="base_link", pose=pose, twist=twist)))
    for t in jittered(rng, T0 + 41_000_000, end, 12):
        v = geo["Vector3"]
        out.append(("/cmd_vel", "geometry_msgs/msg/Twist", t,
                    geo["Twist"](linear=v(x=rng.normal(), y=0.0, z=0.0), angular=v(x=0.0, y=0.0, z=rng.normal()))))
    for t in jittered(rng, T0 + 77_000_000, end, 8):
        n = int(rng.integers(0, 6))
        out.append(("/scan", "sensor_msgs/msg/LaserScan", t,
                    LaserScan(header=header(t), angle_min=0.0, angle_max=1.0, angle_increment=0.1,
                              time_increment=0.0, scan_time=0.1, range_min=0.0, range_max=10.0,
                              ranges=rng.uniform(0, 10, n).astype(np.float32),
                              intensities=np.zeros(0, np.float32))))
    for t in jittered(rng, T0 + 5_000_000, end, 6):
        out.append(("/battery", "std_msgs/msg/Float32", t, Float32(data=np.float32(rng.uniform(11, 13)))))
    # Episode markers: 0 at the start, 1 at 6.5 s, 1 again at 9 s (no new episode), 2 at 10 s.
    for t, k in [(T0, 0), (T0 + int(6.5 * SECOND), 1), (T0 + 9 * SECOND, 1), (T0 + 10 * SECOND, 2)]:
        out.append(("/episode", "std_msgs/msg/Int32", t, Int32(data=k)))
    for t, s in [(T0 + 6 * SECOND, "success"), (T0 + int(9.5 * SECOND), "failure")]:
        out.append(("/outcome", "std_msgs/msg/String", t, String(data=s)))
    out.sort(key=lambda m: m[2])
    return out


def write(directory):
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    ts1, ts2 = get_typestore(Stores.ROS1_NOETIC), get_typestore(Stores.ROS2_HUMBLE)
    # ROS 1: messages typed in the ROS 1 store (Header has a seq).
    bag = directory / "demo.bag"
    bag.unlink(missing_ok=True)
    w = Bag1Writer(bag)
    w.set_compression(Bag1Writer.CompressionFormat.LZ4)
    w.open()
    conns = {}
    for topic, msgtype, t, msg in messages(ts1, np.random.default_rng(1), ros1=True):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts1)
        w.write(conns[topic], t, ts1.serialize_ros1(msg, msgtype))
    w.close()
    # ROS 2 bag with mcap storage.
    bag2 = directory / "demo2"
    if bag2.exists():
        import shutil
        shutil.rmtree(bag2)
    w = Bag2Writer(bag2, version=8, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {}
    for topic, msgtype, t, msg in messages(ts2, np.random.default_rng(2)):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts2)
        w.write(conns[topic], t, ts2.serialize_cdr(msg, msgtype))
    w.close()


# ---------------------------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------------------------

def get_path(msg, path):
    """Follow `a.b[2].c` through a rosbags message."""
    value = msg
    for part in path.split("."):
        name, _, rest = part.partition("[")
        value = getattr(value, name)
        while rest:
            index, _, rest = rest.partition("]")
            rest = rest.lstrip("[")
            value = value[int(index)] if int(index) < len(value) else None
    if hasattr(value, "sec") and hasattr(value, "nanosec"):
        return value.sec * SECOND + value.nanosec
    return value


def read_topics(recording, wanted, clock):
    """{topic: DataFrame(t, one column per field)} by rosbags' own decoding."""
    rows = {t: [] for t in wanted}
    with AnyReader([Path(recording)]) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, log_time, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            # clock = "header": header-less messages (Twist, Float32) stay at their log time.
            t = get_path(msg, "header.stamp") if clock == "header" and hasattr(msg, "header") else log_time
            rows[conn.topic].append({"t": t, **{f: get_path(msg, f) for f in wanted[conn.topic]}})
    # A stable sort: equal times keep recording order, and the last of them wins the as-of.
    return {t: pd.DataFrame(r, columns=["t", *wanted[t]]).sort_values("t", kind="stable").reset_index(drop=True)
            for t, r in rows.items()}


def reference(map_, recordings):
    fps = float(map_["fps"])
    clock = map_.get("clock", "log_time")
    align = map_.get("align", "asof")
    tol = int(round(float(map_.get("max_staleness", 2.5 / fps)) * 1e9))
    parts = [("state", t, f) for t, fs in map_["state"].items() for f in fs]
    parts += [("action", t, f) for t, fs in map_["action"].items() for f in fs]
    columns = [(name, c["topic"], c["field"]) for name, c in map_.get("columns", {}).items()]
    episode = map_.get("episode", {})
    wanted = {}
    for _, t, f in parts + [(None, c[1], c[2]) for c in columns]:
        wanted.setdefault(t, [])
        if f not in wanted[t]:
            wanted[t].append(f)
    frame_topics = list(wanted)
    extras = {}
    for key in ["split", "label", "sketch"]:
        v = episode.get(key)
        if isinstance(v, dict) and "topic" in v:
            extras.setdefault(v["topic"], []).append(v["field"])
    frames, episodes = [], []
    for rec in recordings:
        topics = list(wanted) + [t for t in extras if t not in wanted]
        data = read_topics(rec, {t: list(dict.fromkeys(wanted.get(t, []) + extras.get(t, []))) for t in topics},
                           clock)
        split = episode.get("split", "recording")
        if split == "recording":
            spans = [(-(2**63), 2**63 - 1)]
        else:
            m = data[split["topic"]]
            values = m[split["field"]].tolist()
            starts = [m.t[i] for i in range(len(values)) if i == 0 or values[i] != values[i - 1]]
            spans = list(zip(starts, starts[1:] + [2**63 - 1]))
        for a, b in spans:
            inside = {t: data[t][(data[t].t >= a) & (data[t].t < b)].reset_index(drop=True) for t in frame_topics}
            if any(len(d) == 0 for d in inside.values()):
                continue
            start = max(int(d.t.iloc[0]) for d in inside.values())
            end = min(int(d.t.iloc[-1]) for d in inside.values())
            grid, k = [], 0
            while True:
                t = start + int(np.floor(k * 1e9 / fps + 0.5))
                if t > end:
                    break
                grid.append(t)
                k += 1
            g = pd.DataFrame({"t": np.array(grid, dtype=np.int64), "frame_index": np.arange(len(grid))})
            ok = np.ones(len(g), bool)
            values = {}
            for topic in frame_topics:
                d = inside[topic].copy()
                d["t"] = d["t"].astype(np.int64)
                back = pd.merge_asof(g, d.assign(t_prev=d.t), on="t", direction="backward",
                                     tolerance=tol, allow_exact_matches=True)
                if align == "asof":
                    ok &= back.t_prev.notna().to_numpy()
                    for f in wanted[topic]:
                        values[(topic, f)] = back[f].to_numpy()
                else:
                    fwd = pd.merge_asof(g, d.assign(t_next=d.t), on="t", direction="forward",
                                        tolerance=tol, allow_exact_matches=True)
                    exact = back.t_prev.to_numpy() == g.t.to_numpy()
                    ok &= (exact | (back.t_prev.notna() & fwd.t_next.notna()).to_numpy())
                    for f in wanted[topic]:
                        col = d[f]
                        if col.map(lambda v: isinstance(v, (int, float, np.floating, np.integer))).all():
                            # Times relative to the episode start: nanoseconds since 1970 do
                            # not fit a float64 exactly.
                            values[(topic, f)] = np.interp((g.t.to_numpy() - start).astype(np.float64),
                                                           (d.t.to_numpy() - start).astype(np.float64),
                                                           col.to_numpy(np.float64))
                        else:
                            values[(topic, f)] = back[f].to_numpy()
            label = "unknown"
            if isinstance(episode.get("label"), str):
                label = episode["label"]
            elif isinstance(episode.get("label"), dict) and "topic" in episode["label"]:
                lt = data[episode["label"]["topic"]]
                lt = lt[(lt.t >= a) & (lt.t < b)]
                if len(lt):
                    label = str(lt[episode["label"]["field"]].iloc[-1])
            elif isinstance(episode.get("label"), dict) and "file" in episode["label"]:
                table = pd.read_csv(Path(map_["_dir"]) / episode["label"]["file"])
                row = table[table.recording == Path(rec).name]
                if len(row):
                    label = row.label.iloc[-1]
            index = len(episodes)
            kept = np.flatnonzero(ok)
            for i in kept:
                frames.append({
                    "episode_index": index,
                    "frame_index": int(g.frame_index[i]),
                    "t_ns": int(g.t[i]),
                    "state": [np.float32(values[(t, f)][i]) for kind, t, f in parts if kind == "state"],
                    "action": [np.float32(values[(t, f)][i]) for kind, t, f in parts if kind == "action"],
                    **{name: values[(t, f)][i] for name, t, f in columns},
                })
            sketch = episode.get("sketch", [])
            episodes.append({"source": rec, "label": label, "length": len(kept), "sketch": sketch})
    return frames, episodes


def check(map_path, out, recordings):
    map_ = tomllib.loads(Path(map_path).read_text())
    map_["_dir"] = str(Path(map_path).parent)
    exact = map_.get("align", "asof") == "asof"
    want, want_eps = reference(map_, recordings)
    got = pq.read_table(Path(out) / "frames.parquet").to_pylist()
    got_eps = pq.read_table(Path(out) / "episodes.parquet").to_pylist()
    problems = []
    if len(got) != len(want):
        problems.append(f"{len(got)} frames, the reference has {len(want)}")
    for i, (g, w) in enumerate(zip(got, want)):
        for key in ["episode_index", "frame_index", "t_ns"]:
            if g[key] != w[key]:
                problems.append(f"frame {i}: {key} {g[key]} != {w[key]}")
        for key, ours in [("state", "observation.state"), ("action", "action")]:
            a, b = np.array(g[ours], np.float32), np.array(w[key], np.float32)
            same = np.array_equal(a, b) if exact else np.allclose(a, b, rtol=2e-7, atol=1e-7)
            if not same:
                problems.append(f"frame {i}: {key} {a.tolist()} != {b.tolist()}")
        for name in map_.get("columns", {}):
            a, b = g[name], w[name]
            if hasattr(b, "tolist"):
                b = b.tolist()
            a = [np.float32(v) for v in a] if isinstance(a, list) else a
            b = [np.float32(v) for v in b] if isinstance(b, list) else b
            if a != b and not (not exact and np.allclose(a, b, rtol=2e-7)):
                problems.append(f"frame {i}: {name} {a} != {b}")
        if len(problems) > 20:
            break
    def summary(eps):
        return [(Path(e["source"]).name, e["label"], e["length"], list(e["sketch"])) for e in eps]
    if summary(got_eps) != summary(want_eps):
        problems.append(f"episodes {summary(got_eps)} != {summary(want_eps)}")
    print(f"{map_path}: {len(got)} frames / {len(got_eps)} episodes; reference {len(want)} / {len(want_eps)}")
    for p in problems[:20]:
        print("MISMATCH", p)
    return 1 if problems else 0


if __name__ == "__main__":
    if sys.argv[1] == "write":
        write(sys.argv[2])
    elif sys.argv[1] == "check":
        sys.exit(check(sys.argv[2], sys.argv[3], sys.argv[4:]))
    else:
        sys.exit(__doc__)
