"""Independent check of a `taco` stage's outputs: read the model with the `safetensors`
library, run the sub-policies in numpy on the training frames, redo TACO's forward recursion
(per-step normalisation, end mask) and compare its filtered decoding with segments.parquet.

usage: check_taco_segments.py MODEL_DIR DATASET_DIR
Prints a JSON summary; exits 1 on a mismatch."""
import json
import math
import sys

import numpy as np
import pyarrow.parquet as pq
from safetensors.numpy import load_file

model_dir, data_dir = sys.argv[1], sys.argv[2]
manifest = json.load(open(f"{model_dir}/manifest.json"))
weights = load_file(f"{model_dir}/policies.safetensors")
act = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}[manifest["nonlinearity"]]


def mlp(prefix, x):
    i = 0
    while f"{prefix}.layers.{i}.weight" in weights:
        w = weights[f"{prefix}.layers.{i}.weight"].astype(np.float64)
        b = weights[f"{prefix}.layers.{i}.bias"].astype(np.float64)
        if w.shape[0] != x.shape[1]:  # stored as [out, in]
            w = w.T
        x = x @ w + b
        i += 1
        if f"{prefix}.layers.{i}.weight" in weights:
            x = act(x)
    return x


def log_softmax(z):
    m = z.max(axis=1, keepdims=True)
    return z - m - np.log(np.exp(z - m).sum(axis=1, keepdims=True))


frames = pq.read_table(f"{data_dir}/frames.parquet").to_pandas()
episodes = pq.read_table(f"{data_dir}/episodes.parquet").to_pandas()
segments = pq.read_table(f"{model_dir}/segments.parquet").to_pandas()
names = manifest["subtasks"]
sigma = manifest["action_scale"]
episodes = episodes.iloc[: manifest["episodes"]]

worst_p, mismatched, steps = 0.0, 0, 0
for _, ep in episodes.iterrows():
    rows = frames[frames.episode_index == ep.episode_index]
    s = np.stack(rows["observation.state"].to_numpy()).astype(np.float64)
    a = np.stack(rows["action"].to_numpy()).astype(np.float64)
    sketch = [names.index(n) for n in ep.sketch]
    T, L = len(s), len(sketch)
    log_pi = np.zeros((T, L))
    log_stop = np.zeros((T, L))
    log_go = np.zeros((T, L))
    for l, k in enumerate(sketch):
        mu = mlp(f"subtasks.{k}.action", s)
        z = (a - mu) / sigma
        log_pi[:, l] = -0.5 * (z * z).sum(1) - a.shape[1] * (math.log(sigma) + 0.5 * math.log(2 * math.pi))
        ls = log_softmax(mlp(f"subtasks.{k}.stop", s))
        log_go[:, l], log_stop[:, l] = np.minimum(ls[:, 0], 0), np.minimum(ls[:, 1], 0)
    allowed = np.array([[l <= t and l + (T - 1 - t) >= L - 1 for l in range(L)] for t in range(T)])
    alpha = np.zeros((T, L))
    alpha[0, 0] = 1.0  # π(a_0) normalised away by C_0
    for t in range(1, T):
        for l in range(L):
            if not allowed[t, l]:
                continue
            stay = alpha[t - 1, l] * math.exp(log_go[t, l])
            come = alpha[t - 1, l - 1] * math.exp(log_stop[t, l - 1]) if l > 0 else 0.0
            alpha[t, l] = (stay + come) * math.exp(log_pi[t, l])
        alpha[t] /= alpha[t].sum()
    decoded = alpha.argmax(1)
    seg = segments[segments.episode_index == ep.episode_index].sort_values("frame_index")
    got = seg.sketch_position.to_numpy()
    steps += T
    mismatched += int((got != decoded).sum())
    worst_p = max(worst_p, float(np.abs(seg.posterior.to_numpy() - alpha[np.arange(T), got]).max()))
    if list(seg.subtask) != [names[sketch[l]] for l in got]:
        print(f"episode {ep.episode_index}: subtask names do not match the positions")
        sys.exit(1)

print(json.dumps({"steps": steps, "mismatched": mismatched, "max_posterior_diff": worst_p}))
# f32 networks against float64: allow a rare tie to flip, never a systematic difference.
sys.exit(0 if mismatched <= max(1, steps // 1000) and worst_p < 1e-3 else 1)
