"""Behaviour-cloning peer check (issue 23): LightGBM and scikit-learn's
HistGradientBoostingRegressor refit on the exact matrix a `bc` stage (model = "gbr") trained and
tested on, so that its test MSE has a second and a third opinion.

Usage: python3 check_bc.py BC_OUT_DIR [--model NAME] [--threads N]

Reads BC_OUT_DIR/features.parquet (split, episode_index, frame_index, x_0..x_{n-1} un-normalised
inputs, y_0..y_{m-1} targets; the stage's params as JSON under the file metadata key
`bc.params`) and BC_OUT_DIR/metrics.parquet (model, split, element, mse, mae, r2, frames).
Each peer fits one model per action element (as lfdpipe's gbr does: one ensemble per output)
on the `train` rows only (validation rows are left out, as no early stopping is used) and
predicts the `test` rows. Prints one JSON object:

    {"lightgbm_test_mse", "sklearn_test_mse", "ours_test_mse", "ours_model", "ours_test_frames",
     "test_rows", "train_rows", "per_element": {element: {lightgbm, sklearn, ours}},
     "params": {...}, "versions": {...}}

where a test MSE is the mean over frames and action elements (element "all" of the metrics
table), and "ours" is the metrics table's `test`/`all` row of the model (the only model in the
table, or --model). The script only reports; the comparison (ours within 5 % of the peers) is
asserted by the caller (tests/bc_peers.rs), in one place. It exits non-zero only when the files
are not what the contract says.

The settings that make the three comparable (both peers, from `bc.params`):
- `iterations` trees per element, `learning_rate`, `max_depth` (depth counted in edges from the
  root, as forust, LightGBM and scikit-learn all count it), `min_leaf_size` rows at least per
  leaf; L2 on leaf values `l2` (0 when the param is absent);
- no leaf-count limit beyond the depth (LightGBM num_leaves = 2^max_depth, scikit-learn
  max_leaf_nodes = None): LightGBM grows leaf-wise and scikit-learn depth-first, but with no cap
  on leaves both end at the same depth limit a level-wise learner reaches;
- no row or column sampling (LightGBM bagging_fraction = feature_fraction = 1, bagging off;
  forust's `subsample`, when the params have it below 1, is *not* copied: the peers are the
  deterministic reference), no minimum gain, min_child_weight = 0 (for squared error every row's
  hessian is 1, so the leaf-size limit is the row count alone), no early stopping;
- 255 histogram bins (both peers' default maximum; forust bins likewise), the first prediction
  the train mean (both peers' default for squared error);
- threads: --threads (default 1), which changes neither peer's result (deterministic=True for
  LightGBM).
"""

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq


def fail(message):
    print(f"check_bc.py: {message}", file=sys.stderr)
    sys.exit(2)


def numbered(names, prefix):
    """Columns `prefix_0`, `prefix_1`, … in index order; an error if one is missing."""
    found = {}
    for n in names:
        m = re.fullmatch(rf"{prefix}_(\d+)", n)
        if m:
            found[int(m.group(1))] = n
    if not found:
        fail(f"features.parquet has no {prefix}_0.. columns (columns: {names})")
    if sorted(found) != list(range(len(found))):
        fail(f"features.parquet's {prefix}_ columns are not numbered 0..{len(found) - 1}: {sorted(found)}")
    return [found[i] for i in range(len(found))]


def load_features(path):
    if not path.exists():
        fail(f"{path} does not exist")
    table = pq.read_table(path)
    meta = pq.read_metadata(path).metadata or {}
    if b"bc.params" not in meta:
        fail(f"{path} has no `bc.params` file metadata (keys: {sorted(k.decode() for k in meta)})")
    params = json.loads(meta[b"bc.params"])
    names = table.column_names
    for c in ["split", "episode_index", "frame_index"]:
        if c not in names:
            fail(f"{path} has no `{c}` column")
    x = np.column_stack([table.column(n).to_numpy().astype(np.float64) for n in numbered(names, "x")])
    y = np.column_stack([table.column(n).to_numpy().astype(np.float64) for n in numbered(names, "y")])
    split = np.array(table.column("split").to_pylist())
    return params, x, y, split


def load_ours(out_dir, model, elements):
    path = out_dir / "metrics.parquet"
    if not path.exists():
        fail(f"{path} does not exist")
    m = pq.read_table(path).to_pylist()
    models = sorted({r["model"] for r in m})
    if model is None:
        if len(models) != 1:
            fail(f"{path} holds models {models}: say which with --model")
        model = models[0]
    rows = {r["element"]: r for r in m if r["model"] == model and r["split"] == "test"}
    if "all" not in rows:
        fail(f"{path} has no row model = {model}, split = test, element = all")
    per = [rows.get(e) for e in elements]
    return model, rows["all"], per


def element_names(out_dir, m):
    """The action elements' names: model.json's action_names, else the metrics table's elements
    (its test rows other than "all", in row order), else y_0..y_{m-1}."""
    model_json = out_dir / "model.json"
    if model_json.exists():
        names = json.loads(model_json.read_text()).get("action_names")
        if names and len(names) == m:
            return names
    rows = pq.read_table(out_dir / "metrics.parquet").to_pylist()
    names = list(dict.fromkeys(r["element"] for r in rows if r["split"] == "test" and r["element"] != "all"))
    return names if len(names) == m else [f"y_{j}" for j in range(m)]


def peers(p, threads):
    from lightgbm import LGBMRegressor
    from sklearn.ensemble import HistGradientBoostingRegressor

    l2 = float(p.get("l2", 0.0))
    seed = int(p.get("seed", p.get("split_seed", 0)))
    return {
        "lightgbm": lambda: LGBMRegressor(
            n_estimators=p["iterations"],
            learning_rate=p["learning_rate"],
            max_depth=p["max_depth"],
            num_leaves=2 ** p["max_depth"],
            min_child_samples=p["min_leaf_size"],
            min_child_weight=0.0,
            min_split_gain=0.0,
            reg_lambda=l2,
            reg_alpha=0.0,
            subsample=1.0,
            subsample_freq=0,
            colsample_bytree=1.0,
            max_bin=255,
            random_state=seed,
            n_jobs=threads,
            deterministic=True,
            force_row_wise=True,
            verbose=-1,
        ),
        "sklearn": lambda: HistGradientBoostingRegressor(
            max_iter=p["iterations"],
            learning_rate=p["learning_rate"],
            max_depth=p["max_depth"],
            max_leaf_nodes=None,
            min_samples_leaf=p["min_leaf_size"],
            l2_regularization=l2,
            max_bins=255,
            early_stopping=False,
            random_state=seed,
        ),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out_dir")
    ap.add_argument("--model", default=None)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    out_dir = Path(a.out_dir)
    params, x, y, split = load_features(out_dir / "features.parquet")
    for k in ["iterations", "learning_rate", "max_depth", "min_leaf_size"]:
        if k not in params:
            fail(f"bc.params has no `{k}` (a gbr model's params; got {sorted(params)})")
    train, test = split == "train", split == "test"
    if not train.any() or not test.any():
        fail(f"features.parquet needs train and test rows (splits: {sorted(set(split.tolist()))})")
    action_names = element_names(out_dir, y.shape[1])
    model, ours_all, ours_per = load_ours(out_dir, a.model, action_names)

    from threadpoolctl import threadpool_limits

    out = {"per_element": {}}
    with threadpool_limits(limits=a.threads):
        for name, make in peers(params, a.threads).items():
            mses = []
            for j in range(y.shape[1]):
                pred = make().fit(x[train], y[train, j]).predict(x[test])
                mses.append(float(np.mean((pred - y[test, j]) ** 2)))
                out["per_element"].setdefault(action_names[j], {})[name] = mses[-1]
            out[f"{name}_test_mse"] = float(np.mean(mses))
    for e, r in zip(action_names, ours_per):
        out["per_element"][e]["ours"] = None if r is None else r["mse"]
    import lightgbm
    import sklearn

    out.update({
        "ours_test_mse": ours_all["mse"],
        "ours_model": model,
        "ours_test_frames": ours_all.get("frames"),
        "test_rows": int(test.sum()),
        "train_rows": int(train.sum()),
        "features": x.shape[1],
        "params": {**{k: params[k] for k in ["iterations", "learning_rate", "max_depth", "min_leaf_size"]},
                   "l2": float(params.get("l2", 0.0))},
        "versions": {"lightgbm": lightgbm.__version__, "sklearn": sklearn.__version__},
    })
    print(json.dumps(out))


if __name__ == "__main__":
    main()
