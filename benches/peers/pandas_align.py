"""What a user would otherwise write: align a recording's topics onto a fixed-rate frame grid
with pandas.merge_asof. Two modes, each printing one JSON object:

    pandas_align.py tables MAP RAWDIR [FRAMES]   the decoded topic tables lfdpipe wrote (pyarrow
                                                 load timed apart from the alignment); with
                                                 FRAMES, also compare with lfdpipe's frames
    pandas_align.py rosbags MAP BAG              decode with rosbags, then align (end to end)

Semantics as lfdpipe's `align = "asof"`: the grid runs every 1/fps from the latest first sample
to the earliest last sample; a frame is dropped when some topic's latest sample is older than
max_staleness.
"""

import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd


def parse_path(path):
    steps = []
    for part in path.split("."):
        name, _, rest = part.partition("[")
        steps.append(name)
        while rest:
            index, _, rest = rest.partition("]")
            steps.append(int(index))
            rest = rest.lstrip("[")
    return steps


def wanted(map_):
    out = {}
    for section in ["state", "action"]:
        for topic, fields in map_[section].items():
            out.setdefault(topic, [])
            out[topic] += [f for f in fields if f not in out[topic]]
    return out


def align(map_, frames_by_topic):
    """frames_by_topic: {topic: DataFrame(t, field…)} sorted by t. Returns (t, state, action)."""
    fps = float(map_["fps"])
    tol = int(round(float(map_.get("max_staleness", 2.5 / fps)) * 1e9))
    start = max(int(d.t.iloc[0]) for d in frames_by_topic.values())
    end = min(int(d.t.iloc[-1]) for d in frames_by_topic.values())
    n = int(np.floor((end - start) * fps / 1e9)) + 2
    grid = start + np.floor(np.arange(n) * (1e9 / fps) + 0.5).astype(np.int64)
    grid = grid[grid <= end]
    g = pd.DataFrame({"t": grid})
    merged = g
    for topic, d in frames_by_topic.items():
        d = d.rename(columns={f: f"{topic}:{f}" for f in d.columns if f != "t"})
        merged = pd.merge_asof(merged, d, on="t", direction="backward", tolerance=tol)
    merged = merged.dropna()
    cols = lambda section: [f"{t}:{f}" for t, fs in map_[section].items() for f in fs]  # noqa: E731
    state = merged[cols("state")].to_numpy(np.float32)
    action = merged[cols("action")].to_numpy(np.float32)
    return merged.t.to_numpy(), state, action


def from_tables(map_, raw):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    started = time.perf_counter()
    inventory = pq.read_table(Path(raw) / "inventory.parquet").to_pylist()
    paths = {r["topic"]: Path(raw) / r["path"] for r in inventory}
    data = {}
    for topic, fields in wanted(map_).items():
        top = sorted({parse_path(f)[0] for f in fields})
        table = pq.read_table(paths[topic], columns=["log_time", *top])
        cols = {"t": table.column("log_time").cast("int64").to_numpy()}
        for f in fields:
            steps = parse_path(f)
            arr = table.column(steps[0]).combine_chunks()
            for s in steps[1:]:
                arr = pc.list_element(arr, s) if isinstance(s, int) else pc.struct_field(arr, s)
            cols[f] = arr.to_numpy(zero_copy_only=False)
        data[topic] = pd.DataFrame(cols)
    load = time.perf_counter() - started
    started = time.perf_counter()
    t, state, action = align(map_, data)
    return t, state, action, load, time.perf_counter() - started


def from_rosbags(map_, bag):
    from rosbags.highlevel import AnyReader

    want = wanted(map_)
    started = time.perf_counter()
    rows = {t: [] for t in want}
    steps = {t: [(f, parse_path(f)) for f in fs] for t, fs in want.items()}
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in want]
        for conn, log_time, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            row = [log_time]
            for _, path in steps[conn.topic]:
                v = msg
                for s in path:
                    v = v[s] if isinstance(s, int) else getattr(v, s)
                row.append(v)
            rows[conn.topic].append(row)
    data = {t: pd.DataFrame(r, columns=["t", *want[t]]) for t, r in rows.items()}
    decode = time.perf_counter() - started
    started = time.perf_counter()
    t, state, action = align(map_, data)
    return t, state, action, decode, time.perf_counter() - started


def main():
    mode, map_path, source = sys.argv[1:4]
    map_ = tomllib.loads(Path(map_path).read_text())
    if mode == "tables":
        t, state, action, load, secs = from_tables(map_, source)
        out = {"frames": len(t), "load_s": load, "align_s": secs}
        if len(sys.argv) > 4:
            import pyarrow.parquet as pq

            ours = pq.read_table(sys.argv[4], columns=["t_ns", "observation.state", "action"])
            same = (ours.num_rows == len(t)
                    and np.array_equal(ours.column("t_ns").to_numpy(), t)
                    and np.array_equal(np.stack(ours.column("observation.state").to_numpy(zero_copy_only=False)), state)
                    and np.array_equal(np.stack(ours.column("action").to_numpy(zero_copy_only=False)), action))
            out["same_as_lfdpipe"] = bool(same)
    else:
        t, state, action, decode, secs = from_rosbags(map_, source)
        out = {"frames": len(t), "decode_s": decode, "align_s": secs}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
