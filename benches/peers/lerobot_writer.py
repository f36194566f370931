"""The route users take to a LeRobot dataset today: lerobot's own writer (LeRobotDataset.create,
add_frame per frame, save_episode per episode), fed with the frames of a trajectory dataset
(read with pyarrow beforehand, not timed). Prints the writer's wall time in seconds as JSON.

    lerobot_writer.py DATASET_DIR OUT_ROOT
"""

import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def main(dataset, root):
    frames = pq.read_table(os.path.join(dataset, "frames.parquet"))
    episodes = pq.read_table(os.path.join(dataset, "episodes.parquet")).to_pydict()
    fps = int(float(frames.schema.metadata[b"fps"]))
    state = np.asarray(frames.column("observation.state").combine_chunks().flatten(), dtype=np.float32)
    action = np.asarray(frames.column("action").combine_chunks().flatten(), dtype=np.float32)
    n = frames.num_rows
    state, action = state.reshape(n, -1), action.reshape(n, -1)
    features = {
        "observation.state": {"dtype": "float32", "shape": (state.shape[1],), "names": None},
        "action": {"dtype": "float32", "shape": (action.shape[1],), "names": None},
    }
    start = time.perf_counter()
    ds = LeRobotDataset.create("bench/writer", fps=fps, root=root, features=features, use_videos=False)
    for f, t, sketch in zip(episodes["dataset_from_index"], episodes["dataset_to_index"], episodes["sketch"]):
        task = ", ".join(sketch)
        for r in range(f, t):
            ds.add_frame({"observation.state": state[r], "action": action[r], "task": task})
        ds.save_episode()
    ds.finalize()
    print(json.dumps({"seconds": time.perf_counter() - start, "frames": n, "episodes": len(episodes["dataset_from_index"])}))


if __name__ == "__main__":
    main(*sys.argv[1:])
