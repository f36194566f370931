"""Checks a LeRobot dataset exported by `lfdpipe export lerobot` with lerobot itself (0.4.4,
the venv tests/peers/install_lerobot.sh makes): LeRobotDataset loads it at its default
tolerance, every frame is iterated, and state, action, timestamp, indices and task equal the
source frames.parquet; stats.json and each episode's stats equal lerobot's own computation
(compute_episode_stats on the episode buffers its writer would hold, aggregate_stats in episode
order).

    check_lerobot.py LEROBOT_DIR SOURCE_DATASET_DIR

Prints one JSON object: frames and episodes checked, the largest relative stats differences.
"""

import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats
from lerobot.datasets.lerobot_dataset import LeRobotDataset

STATS = ["min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"]


def rel(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    scale = np.maximum(np.abs(b), 1e-12)
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


def main(root, source):
    ds = LeRobotDataset("lfdpipe/check", root=root)
    frames = pq.read_table(os.path.join(source, "frames.parquet")).to_pydict()
    episodes = pq.read_table(os.path.join(source, "episodes.parquet")).to_pydict()
    fps = ds.meta.fps
    row_of = {(e, f): i for i, (e, f) in enumerate(zip(frames["episode_index"], frames["frame_index"]))}
    sketch_of = {e: s for e, s in zip(episodes["episode_index"], episodes["sketch"])}
    label_of = {e: s for e, s in zip(episodes["episode_index"], episodes["label"])}
    features = ds.meta.features
    n = len(ds)
    assert n == len(frames["episode_index"]) or "source_episode_index" in features, (n, len(frames["episode_index"]))
    buffers = {}
    prev = None
    for i in range(n):
        item = ds[i]
        ep = int(item["episode_index"])
        src_ep = int(item["source_episode_index"])
        src_frame = int(item["source_frame_index"])
        r = row_of[(src_ep, src_frame)]
        state = np.asarray(frames["observation.state"][r], dtype=np.float32)
        action = np.asarray(frames["action"][r], dtype=np.float32)
        # A shape-(1,) feature comes back a scalar (lerobot stores it as a plain column).
        assert np.array_equal(item["observation.state"].numpy().reshape(-1), state), (i, item["observation.state"], state)
        assert np.array_equal(item["action"].numpy().reshape(-1), action), (i, item["action"], action)
        k = int(item["frame_index"])
        assert int(item["index"]) == i
        assert float(item["timestamp"]) == np.float32(k / fps), (i, item["timestamp"], k)
        if prev is not None and prev[0] == ep:
            assert k == prev[1] + 1 and src_frame == prev[2] + 1, (i, k, prev)
        else:
            assert k == 0, (i, k)
        prev = (ep, k, src_frame)
        sketch = sketch_of[src_ep]
        want_task = ", ".join(sketch) if sketch else label_of[src_ep]
        assert item["task"] == want_task, (i, item["task"], want_task)
        assert item["label"] == label_of[src_ep], (i, item["label"])
        if "subtask_index" in features:
            pos = frames["subtask_index"][r]
            assert int(item["sketch_position"]) == pos
            assert item["subtask"] == sketch[pos], (i, item["subtask"], sketch[pos])
        # The episode buffer lerobot's writer would hold for this frame.
        b = buffers.setdefault(ep, {key: [] for key in features})
        for key, ft in features.items():
            if ft["dtype"] == "string":
                continue
            if key == "timestamp":
                b[key].append(k / fps)
            elif key in ("frame_index", "episode_index", "index", "task_index"):
                b[key].append(int(item[key]))
            else:
                b[key].append(np.asarray(item[key].numpy(), dtype=ft["dtype"]).reshape(ft["shape"]))
    # Stats: lerobot's per episode, aggregated in order, against ours.
    worst = {s: 0.0 for s in STATS}
    numeric = {k: v for k, v in features.items() if v["dtype"] != "string"}
    ep_meta = pq.read_table(os.path.join(root, "meta/episodes/chunk-000/file-000.parquet")).to_pydict()
    total = None
    for ep in sorted(buffers):
        buf = {k: np.stack(v) if k not in ("timestamp",) else np.array(v) for k, v in buffers[ep].items() if k in numeric}
        for key in ("frame_index", "episode_index", "index", "task_index"):
            buf[key] = np.array(buffers[ep][key], dtype=np.int64)
        s = compute_episode_stats(buf, numeric)
        for key, st in s.items():
            for stat in STATS:
                got = ep_meta[f"stats/{key}/{stat}"][ep]
                worst[stat] = max(worst[stat], rel(got, st[stat]))
            assert ep_meta[f"stats/{key}/count"][ep] == [int(st["count"][0])]
        total = s if total is None else aggregate_stats([total, s])
    ours = json.load(open(os.path.join(root, "meta/stats.json")))
    assert set(ours) == set(total), (sorted(ours), sorted(total))
    for key, st in total.items():
        for stat in STATS:
            worst[stat] = max(worst[stat], rel(ours[key][stat], st[stat]))
        assert ours[key]["count"] == [int(st["count"][0])], (key, ours[key]["count"], st["count"])
    print(json.dumps({"frames": n, "episodes": len(buffers), "worst_relative": worst}))


if __name__ == "__main__":
    main(*sys.argv[1:])
