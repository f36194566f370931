"""GBR fit time peers for benches/gbr_fit.rs: scikit-learn's GradientBoostingRegressor and
HistGradientBoostingRegressor, and LightGBM, on the feature matrix lfdpipe's `gbr` stage exported
(gbr_features.parquet: split, x0..xN, y_v, y_w; hyperparameters as JSON under `gbr.params`).

Usage: python3 gbr_sklearn.py GBR_FEATURES.parquet [--skip-exact] [--threads N]
Each peer fits both outputs (v and w, one model each) on the train rows with lfdpipe's depth,
iterations, learning rate, minimum leaf size and L2; loading is not timed, fitting is (both
outputs, wall and process CPU seconds). Prints one JSON line per peer: peer, seconds,
cpu_seconds, test mse / mse_v / mse_w, version. --threads caps the histogram peers' threads
(default: all cores; GradientBoostingRegressor is single-threaded). --skip-exact leaves out
GradientBoostingRegressor (exact splits: minutes at full size).
"""

import argparse
import json
import os
import time

import numpy as np
import pyarrow.parquet as pq


def load(path):
    table = pq.read_table(path)
    params = json.loads(pq.read_metadata(path).metadata[b"gbr.params"])
    names = [n for n in table.column_names if n.startswith("x")]
    x = np.column_stack([table.column(n).to_numpy() for n in names]).astype(np.float64)
    split = np.array(table.column("split").to_pylist())
    ys = {o: table.column(f"y_{o}").to_numpy().astype(np.float64) for o in ("v", "w")}
    return params, x, split, ys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("features")
    ap.add_argument("--skip-exact", action="store_true")
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    a = ap.parse_args()
    p, x, split, ys = load(a.features)
    train, test = split == "train", split == "test"

    import lightgbm
    import sklearn
    from lightgbm import LGBMRegressor
    from sklearn.ensemble import GradientBoostingRegressor, HistGradientBoostingRegressor
    from threadpoolctl import threadpool_limits

    makers = {
        "lightgbm": (
            lightgbm.__version__,
            lambda: LGBMRegressor(
                n_estimators=p["iterations"],
                learning_rate=p["learning_rate"],
                max_depth=p["max_depth"],
                num_leaves=2 ** p["max_depth"],
                min_child_samples=p["min_leaf_size"],
                min_child_weight=0.0,
                reg_lambda=p["l2"],
                max_bin=255,
                random_state=p["seed"],
                n_jobs=a.threads,
                deterministic=True,
                verbose=-1,
            ),
        ),
        "sklearn-hist": (
            sklearn.__version__,
            lambda: HistGradientBoostingRegressor(
                max_iter=p["iterations"],
                learning_rate=p["learning_rate"],
                max_depth=p["max_depth"],
                max_leaf_nodes=None,
                min_samples_leaf=p["min_leaf_size"],
                l2_regularization=p["l2"],
                max_bins=255,
                early_stopping=False,
                random_state=p["seed"],
            ),
        ),
    }
    if not a.skip_exact:
        makers["sklearn-exact"] = (
            sklearn.__version__,
            lambda: GradientBoostingRegressor(
                n_estimators=p["iterations"],
                learning_rate=p["learning_rate"],
                max_depth=p["max_depth"],
                min_samples_leaf=p["min_leaf_size"],
                subsample=p["subsample"],
                random_state=p["seed"],
            ),
        )
    for name, (version, make) in makers.items():
        row = {"peer": name, "version": version, "threads": a.threads if name != "sklearn-exact" else 1}
        models = {}
        with threadpool_limits(limits=a.threads):
            t0, c0 = time.perf_counter(), time.process_time()
            for o, y in ys.items():
                models[o] = make().fit(x[train], y[train])
            row["seconds"] = time.perf_counter() - t0
            row["cpu_seconds"] = time.process_time() - c0
        for o, y in ys.items():
            row[f"mse_{o}"] = float(np.mean((models[o].predict(x[test]) - y[test]) ** 2))
        row["mse"] = (row["mse_v"] + row["mse_w"]) / 2
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
