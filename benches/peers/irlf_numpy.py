"""One IRLF iteration (thesis Algorithm 1, lines 8-13), vectorised with numpy and scipy.sparse.

The peer of benches/irlf_iteration.rs: loads the MDP that bench wrote (raw little-endian arrays
and meta.json in the directory given as the only argument; loading is not timed), runs the same
iteration `repeats` + 1 times (the first a warm-up) and prints one JSON line: median seconds, peak RSS, and the results
(mu_d, mu_f, w_d, w_f) for the bench to compare.

T is a CSR matrix of shape (S*A, S); the features a CSR matrix (S, K) of state features.
Soft value iteration: Q = R + gamma * (T @ V).reshape(S, A), stable log-sum-exp per row; the
policy pi_t is kept for all t in float64. The forward pass propagates D and F together as an
(S, 2) array: d_{t+1} = T^T @ (pi_t * d_t).
"""

import json
import os
import resource
import sys
import time

import numpy as np
import scipy.sparse as sp


def load(d, name, dtype):
    return np.fromfile(os.path.join(d, name), dtype=np.dtype(dtype).newbyteorder("<"))


def iteration(T, TT, Phi, PhiT, m, init, mu_tilde_d, mu_tilde_f, w_d, w_f):
    S, A, h, gamma = m["n_states"], m["n_actions"], m["horizon"], m["discount"]
    # Line 8: reward (state features, the same for every action).
    # Kept per state and broadcast over the actions (as lfdpipe's compact reward is).
    r = (Phi @ (w_d + w_f))[:, None]
    # Line 9: soft value iteration, V_h = 0.
    pi = np.empty((h, S, A))
    V = np.zeros(S)
    for t in range(h - 1, -1, -1):
        Q = np.broadcast_to(r, (S, A)) if t == h - 1 else r + gamma * (T @ V).reshape(S, A)
        mx = Q.max(axis=1)
        E = np.exp(Q - mx[:, None])
        Z = E.sum(axis=1)
        V = mx + np.log(Z)
        pi[t] = E / Z[:, None]
    # Lines 10-11: both forward passes at once.
    d = init.copy()
    acc = np.zeros_like(d)
    g = 1.0
    for t in range(h):
        acc += g * d
        if t + 1 < h:
            D = pi[t][:, :, None] * d[:, None, :]  # (S, A, 2)
            d = TT @ D.reshape(S * A, 2)
        g *= gamma
    mu = PhiT @ acc  # (K, 2)
    mu_d, mu_f = mu[:, 0], mu[:, 1]
    # Lines 12-13.
    new_w_d = w_d - m["learning_rate"] * (mu_d - mu_tilde_d)
    new_w_f = (mu_f - mu_tilde_f) / m["lambda"]
    return mu_d, mu_f, new_w_d, new_w_f


def main():
    d = sys.argv[1]
    with open(os.path.join(d, "meta.json")) as f:
        m = json.load(f)
    S, A, K = m["n_states"], m["n_actions"], m["n_features"]
    T = sp.csr_matrix(
        (load(d, "t_data.f64", "f8"), load(d, "t_indices.i32", "i4"), load(d, "t_indptr.i64", "i8")),
        shape=(S * A, S),
    )
    TT = T.T.tocsr()  # the transpose as CSR once (outside the timing): fastest for T^T @ x
    Phi = sp.csr_matrix(
        (load(d, "f_data.f64", "f8"), load(d, "f_indices.i32", "i4"), load(d, "f_indptr.i64", "i8")),
        shape=(S, K),
    )
    PhiT = Phi.T.tocsr()
    init = np.stack([load(d, "initial_d.f64", "f8"), load(d, "initial_f.f64", "f8")], axis=1)
    args = [load(d, n, "f8") for n in ("mu_tilde_d.f64", "mu_tilde_f.f64", "w_d.f64", "w_f.f64")]
    times = []
    out = None
    # Run 0 is a warm-up, left out of the median as the bench leaves out its own first run.
    for i in range(m["repeats"] + 1):
        t0 = time.perf_counter()
        out = iteration(T, TT, Phi, PhiT, m, init, *args)
        secs = time.perf_counter() - t0
        if i > 0:
            times.append(secs)
        first = " (first, warm-up)" if i == 0 else ""
        print(f"  numpy run {i}{first}: {secs:.3f}s", file=sys.stderr)
    mu_d, mu_f, w_d, w_f = out
    print(
        json.dumps(
            {
                "seconds_median": float(np.median(times)),
                "seconds": times,
                "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                "mu_d": mu_d.tolist(),
                "mu_f": mu_f.tolist(),
                "w_d": w_d.tolist(),
                "w_f": w_f.tolist(),
            }
        )
    )


if __name__ == "__main__":
    main()
