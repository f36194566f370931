"""Independent check of TACO's offline metrics (`taco-offline-eval`, `lfdpipe predict` on a TACO
model): from segments.parquet and the dataset's frames (with their `subtask_index` ground truth)
recompute the alignment accuracy and the STOP boundary counts, precision, recall and F1, and with
the model's files (read with `safetensors`, the sub-policies run in numpy) the held-out
log-likelihood per frame (TACO's forward recursion, here in log space) and each sub-policy's
action MSE on the frames decoded to it. Compares with the metrics table's rows.

Definitions (as the Rust side documents them): a boundary is a frame t of an episode whose
sketch position differs from frame t+1's; a decoded boundary matches a true one of the same
episode at most TOLERANCE frames away, one-to-one, the largest such matching (found here by
augmenting paths, not by the Rust side's greedy sweep); counts are pooled over episodes.

usage: check_taco_offline.py MODEL_DIR DATASET_DIR SEGMENTS METRICS [TOLERANCE]
Prints a JSON summary; exits 1 on a mismatch: counts must be equal, ratios within 1e-9; the
network-based metrics (f32 in Rust, float64 here) within 1e-4 relative."""
import json
import math
import sys

import numpy as np
import pyarrow.parquet as pq
from safetensors.numpy import load_file

model_dir, data_dir, segments_path, metrics_path = sys.argv[1:5]
tolerance = int(sys.argv[5]) if len(sys.argv) > 5 else 1

manifest = json.load(open(f"{model_dir}/manifest.json"))
weights = load_file(f"{model_dir}/policies.safetensors")
act = {"relu": lambda x: np.maximum(x, 0.0), "tanh": np.tanh}[manifest["nonlinearity"]]
names = manifest["subtasks"]
sigma = manifest["action_scale"]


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


def logsumexp(v):
    m = max(v)
    return m if m == -math.inf else m + math.log(sum(math.exp(x - m) for x in v))


def log_likelihood(s, a, sketch):
    """log p(τ, a | s): every path from sketch position 0 at the first frame to the last at the
    last frame, staying or advancing by one per frame (advancing at t costs the previous
    sub-task's STOP at s_t, staying its continue), times the action densities."""
    T, L = len(s), len(sketch)
    log_pi = np.zeros((T, L))
    log_stop = np.zeros((T, L))
    log_go = np.zeros((T, L))
    for l, k in enumerate(sketch):
        z = (a - mlp(f"subtasks.{k}.action", s)) / sigma
        log_pi[:, l] = -0.5 * (z * z).sum(1) - a.shape[1] * (math.log(sigma) + 0.5 * math.log(2 * math.pi))
        ls = log_softmax(mlp(f"subtasks.{k}.stop", s))
        log_go[:, l], log_stop[:, l] = np.minimum(ls[:, 0], 0), np.minimum(ls[:, 1], 0)
    la = [log_pi[0, 0]] + [-math.inf] * (L - 1)
    for t in range(1, T):
        la = [
            log_pi[t, l]
            + logsumexp([la[l] + log_go[t, l]] + ([la[l - 1] + log_stop[t, l - 1]] if l > 0 else []))
            for l in range(L)
        ]
    return la[L - 1]


def boundaries(labels):
    return [t for t in range(len(labels) - 1) if labels[t] != labels[t + 1]]


def max_matching(pred, true, tol):
    """Kuhn's augmenting paths on the graph |p - t| <= tol."""
    owner = {}

    def augment(i, seen):
        for j, t in enumerate(true):
            if abs(pred[i] - t) <= tol and j not in seen:
                seen.add(j)
                if j not in owner or augment(owner[j], seen):
                    owner[j] = i
                    return True
        return False

    return sum(augment(i, set()) for i in range(len(pred)))


frames = pq.read_table(f"{data_dir}/frames.parquet").to_pandas()
episodes = pq.read_table(f"{data_dir}/episodes.parquet").to_pandas()
segments = pq.read_table(segments_path).to_pandas()
metrics = pq.read_table(metrics_path).to_pandas()
has_truth = "subtask_index" in frames.columns

n_frames = hits = predicted = true_count = matched = 0
total_ll = 0.0
sse = np.zeros(len(names))
decoded_frames = np.zeros(len(names), dtype=int)
for _, ep in episodes.iterrows():
    rows = frames[frames.episode_index == ep.episode_index].sort_values("frame_index")
    seg = segments[segments.episode_index == ep.episode_index].sort_values("frame_index")
    if list(seg.frame_index) != list(rows.frame_index):
        print(f"episode {ep.episode_index}: segments.parquet does not cover its frames one for one")
        sys.exit(1)
    s = np.stack(rows["observation.state"].to_numpy()).astype(np.float64)
    a = np.stack(rows["action"].to_numpy()).astype(np.float64)
    sketch = [names.index(n) for n in ep.sketch]
    got = seg.sketch_position.to_numpy()
    n_frames += len(got)
    total_ll += log_likelihood(s, a, sketch)
    for k in set(sketch):
        at = np.array([sketch[l] == k for l in got])
        if at.any():
            mu = mlp(f"subtasks.{k}.action", s[at])
            sse[k] += ((a[at] - mu) ** 2).sum()
            decoded_frames[k] += int(at.sum())
    if has_truth:
        truth = rows.subtask_index.to_numpy()
        hits += int((got == truth).sum())
        p, t = boundaries(list(got)), boundaries(list(truth))
        predicted += len(p)
        true_count += len(t)
        matched += max_matching(p, t, tolerance)
    else:
        predicted += len(boundaries(list(got)))

problems = []
by_subtask = {r.subtask: r for r in metrics.itertuples()}
row = by_subtask["all"]


def null(v):
    return v is None or (isinstance(v, float) and math.isnan(v))


def ratio(name, want):
    got = getattr(row, name)
    if want is None:
        if not null(got):
            problems.append(f"{name}: {got}, expected null")
    elif null(got) or abs(got - want) > 1e-9:
        problems.append(f"{name}: {got}, recomputed {want}")


def close(name, got, want, rel=1e-4):
    if null(got) or abs(got - want) > rel * max(abs(want), 1e-6):
        problems.append(f"{name}: {got}, recomputed {want}")


if int(row.frames) != n_frames or int(row.boundaries_predicted) != predicted:
    problems.append(f"frames/predicted boundaries: {row.frames}/{row.boundaries_predicted}, recomputed {n_frames}/{predicted}")
if has_truth:
    if row.ground_truth != "subtask_index":
        problems.append(f"ground_truth: {row.ground_truth}")
    if (int(row.boundaries_true), int(row.boundaries_matched)) != (true_count, matched):
        problems.append(
            f"true/matched boundaries: {row.boundaries_true}/{row.boundaries_matched}, recomputed {true_count}/{matched}"
        )
    precision = matched / predicted if predicted else None
    recall = matched / true_count if true_count else None
    f1 = None
    if precision is not None and recall is not None:
        f1 = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    ratio("alignment_acc", hits / n_frames)
    ratio("stop_precision", precision)
    ratio("stop_recall", recall)
    ratio("stop_f1", f1)
else:
    if row.ground_truth != "none":
        problems.append(f"ground_truth: {row.ground_truth}, the frames have no subtask_index")
    for name in ["alignment_acc", "stop_precision", "stop_recall", "stop_f1", "boundaries_true", "boundaries_matched"]:
        if not null(getattr(row, name)):
            problems.append(f"{name}: {getattr(row, name)} without a ground truth, expected null")
close("log_likelihood_per_frame", row.log_likelihood_per_frame, total_ll / n_frames)
close("action_mse", row.action_mse, sse.sum() / (n_frames * a.shape[1]))
for k, name in enumerate(names):
    r = by_subtask[name]
    if int(r.frames) != decoded_frames[k]:
        problems.append(f"{name}: {r.frames} decoded frames, recomputed {decoded_frames[k]}")
    if decoded_frames[k]:
        close(f"{name} action_mse", r.action_mse, sse[k] / (decoded_frames[k] * a.shape[1]))
    elif not null(r.action_mse):
        problems.append(f"{name}: action_mse {r.action_mse} with no frame decoded to it")

summary = {
    "frames": n_frames,
    "ground_truth": has_truth,
    "alignment_acc": hits / n_frames if has_truth else None,
    "boundaries": {"predicted": predicted, "true": true_count, "matched": matched},
    "log_likelihood_per_frame": total_ll / n_frames,
    "problems": problems,
}
print(json.dumps(summary))
sys.exit(1 if problems else 0)
