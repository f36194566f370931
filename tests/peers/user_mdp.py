"""A user's own MDP, written with pyarrow (no lfdpipe metadata): a 4-state, 2-action stochastic
chain with state-action features, and the feature expectations of the soft-optimal policy for a
known reward computed here with numpy (finite-horizon soft value iteration, thesis eq 3.12).
lfdpipe's irl stage must learn a reward whose policy matches them.

    user_mdp.py DIR      writes DIR/mdp/{transitions,features}.parquet, DIR/fe/{expectations,initial}.parquet
"""

import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

S, A, K, H = 4, 2, 3, 6
rng = np.random.default_rng(5)
T = rng.dirichlet(np.ones(S), size=(S, A))          # T[s, a, s']
phi = rng.uniform(0, 1, size=(S, A, K))             # φ(s, a)
w_true = np.array([1.0, -2.0, 0.5])
p0 = np.array([0.4, 0.3, 0.2, 0.1])


def soft_policy(w):
    r = phi @ w
    V = np.zeros(S)
    pis = []
    for _ in range(H):
        Q = r + T @ V
        m = Q.max(axis=1, keepdims=True)
        V = (m + np.log(np.exp(Q - m).sum(axis=1, keepdims=True)))[:, 0]
        pis.append(np.exp(Q - V[:, None]))
    return pis[::-1]


def feature_expectations(pis):
    d, mu = p0.copy(), np.zeros(K)
    for pi in pis:
        D = d[:, None] * pi
        mu += np.einsum("sa,sak->k", D, phi)
        d = np.einsum("sa,sap->p", D, T)
    return mu


def main(out):
    out = Path(out)
    (out / "mdp").mkdir(parents=True, exist_ok=True)
    (out / "fe").mkdir(parents=True, exist_ok=True)
    s, a, n = np.meshgrid(np.arange(S), np.arange(A), np.arange(S), indexing="ij")
    table = pa.table({"s": s.ravel(), "a": a.ravel(), "s_next": n.ravel(), "p": T.ravel()})
    pq.write_table(table.replace_schema_metadata({"lfdpipe.table": '"transitions"'}), out / "mdp/transitions.parquet")
    s, a, k = np.meshgrid(np.arange(S), np.arange(A), np.arange(K), indexing="ij")
    table = pa.table({"s": s.ravel(), "a": pa.array(a.ravel(), pa.int64()), "k": k.ravel(), "value": phi.ravel()})
    pq.write_table(table.replace_schema_metadata({"lfdpipe.table": '"features"'}), out / "mdp/features.parquet")
    mu = feature_expectations(soft_policy(w_true))
    table = pa.table({"dataset": ["success"] * K, "kind": ["empirical"] * K, "k": np.arange(K),
                      "feature": [f"f{i}" for i in range(K)], "value": mu})
    pq.write_table(table.replace_schema_metadata({"lfdpipe.table": '"expectations"'}), out / "fe/expectations.parquet")
    table = pa.table({"s": np.arange(S), "p": p0, "dataset": ["success"] * S})
    pq.write_table(table.replace_schema_metadata({"lfdpipe.table": '"initial"'}), out / "fe/initial.parquet")
    print(" ".join(repr(float(v)) for v in mu))


if __name__ == "__main__":
    main(sys.argv[1])
