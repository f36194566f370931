"""Recomputes an estimated MDP's column and bin-centre features from frames.parquet alone
(pyarrow + numpy) and compares them with the mdp stage's features.parquet.

    check_mdp_features.py FRAMES MDP_DIR COLUMN CENTRE_ELEMENT
      FRAMES          frames.parquet of the ingested demonstrations
      MDP_DIR         the mdp stage's out (features.parquet, transitions.parquet)
      COLUMN          the frames column of the `column:` feature (a scalar column)
      CENTRE_ELEMENT  index of the state element of the `centre:` feature

Prints one JSON line: the largest differences found.
"""

import json
import sys

import numpy as np
import pyarrow.parquet as pq


def main(frames_path, mdp_dir, column, centre_element):
    centre_element = int(centre_element)
    frames = pq.read_table(frames_path)
    state = np.array(frames.column("observation.state").to_pylist(), dtype=np.float64)
    values = np.asarray(frames.column(column).to_numpy(), dtype=np.float32).astype(np.float64)
    meta = pq.read_schema(f"{mdp_dir}/transitions.parquet").metadata
    info = json.loads(meta[b"mdp"])
    edges = info["state_edges"]
    # Mixed radix, first element fastest; bin b holds [edges[b-1], edges[b]).
    index = np.zeros(len(state), dtype=np.int64)
    for i in reversed(range(len(edges))):
        b = np.searchsorted(np.asarray(edges[i]), state[:, i], side="right")
        index = index * (len(edges[i]) + 1) + b
    n = int(np.prod([len(e) + 1 for e in edges]))
    visits = np.bincount(index, minlength=n).astype(np.float64)
    sums = np.bincount(index, weights=values, minlength=n)
    means = np.where(visits > 0, sums / np.maximum(visits, 1), values.mean())

    def z(v):
        m = (v * visits).sum() / visits.sum()
        sd = np.sqrt((visits * (v - m) ** 2).sum() / visits.sum())
        return (v - m) / sd

    e = np.asarray(edges[centre_element])
    w = np.diff(e) if len(e) >= 2 else np.array([1.0])
    lo = np.concatenate([[e[0] - w[0]], e])
    hi = np.concatenate([e, [e[-1] + w[-1]]])
    centres = 0.5 * (lo + hi)
    bins = np.zeros(n, dtype=np.int64)
    rest = np.arange(n)
    for i, ei in enumerate(edges):
        k = len(ei) + 1
        if i == centre_element:
            bins = rest % k
        rest = rest // k
    want = {f"mean({column})": z(means), f"centre({info['state_vars'][centre_element][0]})": z(centres[bins])}

    feats = pq.read_table(f"{mdp_dir}/features.parquet").to_pandas()
    names = info["feature_names"]
    out = {}
    for name, expected in want.items():
        k = names.index(name)
        got = np.zeros(n)
        rows = feats[feats["k"] == k]
        got[rows["s"].to_numpy()] = rows["value"].to_numpy()
        out[name] = float(np.abs(got - expected).max())
    print(json.dumps(out))


if __name__ == "__main__":
    main(*sys.argv[1:])
