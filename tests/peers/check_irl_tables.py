"""Recompute, with numpy/pandas from the Parquet tables alone, what lfdpipe's IRL data path
wrote for the IRLF gridworld: the empirical feature expectations and initial distributions of
the success and failure demonstrations (thesis eq 2.7), the reward table (wᵀφ), and that every
policy row is a distribution. Usage: check_irl_tables.py OUT_DIR DISCOUNT HORIZON (the steps
summed per demonstration; 0: all). Exit 0 when all agree.
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq


def gridworld_features(rx, ry, ox, oy):
    f = np.zeros(20)
    f[abs(rx - 4)] = 1
    f[5 + abs(ry - 4)] = 1
    f[10 + abs(rx - ox)] = 1
    f[15 + abs(ry - oy)] = 1
    return f


def main(out, discount, horizon):
    out = Path(out)
    frames = pq.read_table(out / "demos/frames.parquet").to_pandas()
    episodes = pq.read_table(out / "demos/episodes.parquet").to_pandas()
    problems = []
    want_mu, want_p0 = {}, {}
    for label in ["success", "failure"]:
        eps = episodes[episodes.label == label]
        total = np.zeros(20)
        firsts = []
        for _, e in eps.iterrows():
            rows = frames[frames.episode_index == e.episode_index].sort_values("frame_index")
            states = np.stack(rows["observation.state"].to_numpy()).astype(int)
            firsts.append(states[0] @ np.array([1, 5, 25, 125, 625]))
            for t, (rx, ry, ox, oy, _dir) in enumerate(states[:horizon] if horizon else states):
                total += discount**t * gridworld_features(rx, ry, ox, oy)
        want_mu[label] = total / len(eps)
        counts = pd.Series(firsts).value_counts()
        want_p0[label] = {int(s): c / len(firsts) for s, c in counts.items()}
    fe = pq.read_table(out / "fe/expectations.parquet").to_pandas()
    for label, mu in want_mu.items():
        got = fe[(fe.dataset == label) & (fe.kind == "empirical")].sort_values("k").value.to_numpy()
        if not np.allclose(got, mu, rtol=1e-12, atol=1e-12):
            problems.append(f"{label} expectations {got} != {mu}")
    init = pq.read_table(out / "fe/initial.parquet").to_pandas()
    for label, p0 in want_p0.items():
        got = {int(r.s): r.p for r in init[init.dataset == label].itertuples()}
        if got.keys() != p0.keys() or any(abs(got[s] - p0[s]) > 1e-12 for s in p0):
            problems.append(f"{label} initial distribution {got} != {p0}")
    for method in ["irl", "irlf"]:
        w = pq.read_table(out / f"{method}/weights.parquet").to_pandas().sort_values("k")
        if not np.allclose(w.w, w.w_d + w.w_f):
            problems.append(f"{method}: w != w_d + w_f")
        reward = pq.read_table(out / f"{method}/reward.parquet").to_pandas()
        s = reward.s.to_numpy()
        phi = np.stack([gridworld_features(v % 5, v // 5 % 5, v // 25 % 5, v // 125 % 5) for v in s])
        if not np.allclose(reward.r.to_numpy(), phi @ w.w.to_numpy(), rtol=1e-9, atol=1e-9):
            problems.append(f"{method}: reward is not wᵀφ")
        policy = pq.read_table(out / f"{method}/policy.parquet").to_pandas()
        sums = policy.groupby(["t", "s"]).p.sum()
        if len(sums) != 15 * 3125 or not np.allclose(sums, 1.0, atol=1e-5):
            problems.append(f"{method}: policy rows do not sum to 1 ({len(sums)} rows)")
    for p in problems:
        print("MISMATCH", p)
    print(f"checked expectations, initial distributions, rewards and policies: {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3])))
