"""Writes a small LeRobot v3.0 dataset with lerobot's own writer (LeRobotDataset.create,
add_frame, save_episode), and dumps what lerobot's loader returns for every frame, so that
lfdpipe's reader can be compared with lerobot's.

    lerobot_write.py ROOT DUMP_JSON
"""

import json
import os
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def main(root, dump):
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "theta"]},
        "observation.goal": {"dtype": "float32", "shape": (2,), "names": ["gx", "gy"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["v", "w"]},
    }
    ds = LeRobotDataset.create("lab/written", fps=15, root=root, robot_type="unicycle", features=features, use_videos=False)
    rng = np.random.default_rng(7)
    for length, task in [(9, "reach the goal"), (14, "reach the goal"), (5, "park")]:
        for _ in range(length):
            ds.add_frame({
                "observation.state": rng.standard_normal(3).astype(np.float32),
                "observation.goal": rng.standard_normal(2).astype(np.float32),
                "action": rng.standard_normal(2).astype(np.float32),
                "task": task,
            })
        ds.save_episode()
    ds.finalize()
    loaded = LeRobotDataset("lab/written", root=root)
    frames = []
    for i in range(len(loaded)):
        it = loaded[i]
        frames.append({
            "episode_index": int(it["episode_index"]),
            "frame_index": int(it["frame_index"]),
            "timestamp": float(it["timestamp"]),
            "state": it["observation.state"].tolist(),
            "goal": it["observation.goal"].tolist(),
            "action": it["action"].tolist(),
            "task": it["task"],
        })
    json.dump({"fps": loaded.meta.fps, "frames": frames}, open(dump, "w"))


if __name__ == "__main__":
    main(*sys.argv[1:])
