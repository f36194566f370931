"""GBR peer check: scikit-learn's HistGradientBoostingRegressor and LightGBM on the exact feature
matrix lfdpipe's `gbr` stage trained and tested on (gbr_features.parquet: split, x0..xN, y_v, y_w;
the hyperparameters as JSON under the file metadata key `gbr.params`).

Usage: python3 check_gbr.py GBR_FEATURES.parquet
Prints one JSON object: {peer: {mse, mse_v, mse_w}} on the test rows, each fitted on the train rows
with the same depth, iterations, learning rate, minimum leaf size and L2 penalty as lfdpipe (one
model per output; no early stopping; no subsampling: neither peer draws rows as forust does).
`mse` is the mean of mse_v and mse_w, as in lfdpipe's metrics table.
"""

import json
import sys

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


def peers(p):
    from lightgbm import LGBMRegressor
    from sklearn.ensemble import HistGradientBoostingRegressor

    return {
        "sklearn-hist": lambda: HistGradientBoostingRegressor(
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
        "lightgbm": lambda: LGBMRegressor(
            n_estimators=p["iterations"],
            learning_rate=p["learning_rate"],
            max_depth=p["max_depth"],
            num_leaves=2 ** p["max_depth"],
            min_child_samples=p["min_leaf_size"],
            min_child_weight=0.0,
            reg_lambda=p["l2"],
            max_bin=255,
            random_state=p["seed"],
            deterministic=True,
            verbose=-1,
        ),
    }


def main():
    params, x, split, ys = load(sys.argv[1])
    train, test = split == "train", split == "test"
    out = {}
    for name, make in peers(params).items():
        row = {}
        for o, y in ys.items():
            pred = make().fit(x[train], y[train]).predict(x[test])
            row[f"mse_{o}"] = float(np.mean((pred - y[test]) ** 2))
        row["mse"] = (row["mse_v"] + row["mse_w"]) / 2
        out[name] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
