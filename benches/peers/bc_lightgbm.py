"""LightGBM (and scikit-learn's HistGradientBoostingRegressor) fit time on a `bc` stage's feature
matrix: the peers of the gbr model in benches/bc_vs_peers.rs (issue 23, "Speed").

Usage: python3 bc_lightgbm.py BC_OUT_DIR [--threads N] [--repeats R] [--skip-sklearn]

Reads BC_OUT_DIR/features.parquet (x_*, y_*, split; params under `bc.params`), and fits one
model per action element on the train rows with the settings of tests/peers/check_bc.py
(imported from it, so the test's comparison and this timing use the same models). Loading is
not timed; fitting all elements is (wall and process CPU seconds, the best of --repeats), then
the test rows are predicted (timed apart). Prints one JSON line per peer: peer, version,
threads, seconds, cpu_seconds, predict_seconds, test_mse (mean over frames and elements),
train_rows, test_rows.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.dont_write_bytecode = True
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "peers"))
import check_bc  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out_dir")
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--skip-sklearn", action="store_true")
    a = ap.parse_args()
    params, x, y, split = check_bc.load_features(Path(a.out_dir) / "features.parquet")
    train, test = split == "train", split == "test"
    x_train, x_test = np.ascontiguousarray(x[train]), np.ascontiguousarray(x[test])

    import lightgbm
    import sklearn
    from threadpoolctl import threadpool_limits

    versions = {"lightgbm": lightgbm.__version__, "sklearn": sklearn.__version__}
    for name, make in check_bc.peers(params, a.threads).items():
        if name == "sklearn" and a.skip_sklearn:
            continue
        best, cpu = float("inf"), None
        with threadpool_limits(limits=a.threads):
            for _ in range(a.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                models = [make().fit(x_train, y[train, j]) for j in range(y.shape[1])]
                wall = time.perf_counter() - t0
                if wall < best:
                    best, cpu = wall, time.process_time() - c0
            t0 = time.perf_counter()
            pred = np.column_stack([m.predict(x_test) for m in models])
            predict_s = time.perf_counter() - t0
        print(json.dumps({
            "peer": name, "version": versions[name], "threads": a.threads, "seconds": best,
            "cpu_seconds": cpu, "predict_seconds": predict_s,
            "test_mse": float(np.mean((pred - y[test]) ** 2)),
            "train_rows": int(train.sum()), "test_rows": int(test.sum()),
        }), flush=True)


if __name__ == "__main__":
    main()
