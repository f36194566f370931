"""Behaviour-cloning training in PyTorch (CPU): the peer of the mlp and lstm models in
benches/bc_vs_peers.rs (issue 23, "Speed": training frames per second, same model, same data).

Usage: python3 bc_torch.py BC_OUT_DIR [--model mlp|lstm] [--threads N] [--no-train]

Reads BC_OUT_DIR/features.parquet (split, x_0..x_{n-1} un-normalised inputs, y_0..y_{m-1}
targets, the stage's params as JSON under `bc.params`). The model kind is --model, else
bc.params' `model`. Settings from bc.params, with these defaults where a key is absent:
`hidden` (a list of layer widths, or one int; [64, 64]), `epochs` (20), `batch_size` (64),
`learning_rate` (1e-3), `history` (1), `seed` / `split_seed` (1).

What is trained (the network and optimiser are the bc stage's; the stage standardises the
inputs only, which does not change the work per step):
- inputs and targets standardised by the train rows' mean and standard deviation (an element
  of std 0 is divided by 1), as model.json's `normalisation` records for the stage;
- mlp: Linear(n, h1) -> ReLU -> ... -> Linear(h_k, m) on the whole row of n inputs;
- lstm: the row read as `history` steps of n / history inputs, oldest first (the layout of
  tests/peers/unicycle_bags.py `features`), through nn.LSTM layers of the hidden widths
  (batch_first), the last step's output -> Linear(h_k, m);
- MSE loss, Adam (lr `learning_rate`, PyTorch's betas 0.9/0.999, eps 1e-8), minibatches of
  `batch_size` train rows in a fresh random order every epoch, the last one possibly short;
  no weight decay, no early stopping; validation rows are not used.

Loading and standardising are not timed; the training loop is (wall seconds). Prints one JSON
line: model, torch, threads, epochs, batch_size, hidden, train_rows, seconds, frames_per_s
(train rows × epochs / seconds), loss_first, loss_last (mean standardised MSE of the first and
last epochs), test_mse (on the test rows, de-standardised, mean over frames and elements),
predict_frames_per_s (the test rows in one batch, no grad).

--no-train checks the data path only (reading, the layout, standardising) and prints the shapes;
it does not import torch, so it runs where torch is not installed.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.dont_write_bytecode = True

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "peers"))
import check_bc  # noqa: E402  (reads features.parquet the same way as the test's peer)


def settings(params, model):
    hidden = params.get("hidden", [64, 64])
    if isinstance(hidden, int):
        hidden = [hidden]
    return {
        "model": model,
        "hidden": [int(h) for h in hidden],
        "epochs": int(params.get("epochs", 20)),
        "batch_size": int(params.get("batch_size", 64)),
        "learning_rate": float(params.get("learning_rate", 1e-3)),
        "history": int(params.get("history", 1)),
        "seed": int(params.get("seed", params.get("split_seed", 1))),
    }


def standardise(train_rows, *arrays):
    mean = train_rows.mean(axis=0)
    std = train_rows.std(axis=0)
    std[std == 0] = 1.0
    return mean, std, [((a - mean) / std).astype(np.float32) for a in arrays]


def prepare(out_dir, model):
    params, x, y, split = check_bc.load_features(Path(out_dir) / "features.parquet")
    cfg = settings(params, model or params.get("model"))
    if cfg["model"] not in ("mlp", "lstm"):
        raise SystemExit(f"bc_torch.py: model `{cfg['model']}` is neither mlp nor lstm (use --model)")
    train, test = split == "train", split == "test"
    if not train.any() or not test.any():
        raise SystemExit("bc_torch.py: features.parquet needs train and test rows")
    if cfg["model"] == "lstm" and x.shape[1] % cfg["history"]:
        raise SystemExit(f"bc_torch.py: {x.shape[1]} inputs are not `history` = {cfg['history']} equal steps")
    _, _, (x_train, x_test) = standardise(x[train], x[train], x[test])
    y_mean, y_std, (y_train,) = standardise(y[train], y[train])
    if cfg["model"] == "lstm":
        t = cfg["history"]
        x_train = x_train.reshape(len(x_train), t, -1)
        x_test = x_test.reshape(len(x_test), t, -1)
    return cfg, x_train, y_train, x_test, y[test], y_mean, y_std


def build(cfg, n_in, n_out):
    import torch
    from torch import nn

    class Mlp(nn.Module):
        def __init__(self):
            super().__init__()
            layers, width = [], n_in
            for h in cfg["hidden"]:
                layers += [nn.Linear(width, h), nn.ReLU()]
                width = h
            layers.append(nn.Linear(width, n_out))
            self.net = nn.Sequential(*layers)

        def forward(self, x):
            return self.net(x)

    class Lstm(nn.Module):
        def __init__(self):
            super().__init__()
            sizes = [n_in] + cfg["hidden"]
            self.lstms = nn.ModuleList(nn.LSTM(a, b, batch_first=True) for a, b in zip(sizes, sizes[1:]))
            self.head = nn.Linear(sizes[-1], n_out)

        def forward(self, x):
            for lstm in self.lstms:
                x, _ = lstm(x)
            return self.head(x[:, -1])

    torch.manual_seed(cfg["seed"])
    return Mlp() if cfg["model"] == "mlp" else Lstm()


def train(cfg, x_train, y_train, threads):
    import torch

    torch.set_num_threads(threads)
    xt, yt = torch.from_numpy(x_train), torch.from_numpy(y_train)
    net = build(cfg, xt.shape[-1], yt.shape[1])
    opt = torch.optim.Adam(net.parameters(), lr=cfg["learning_rate"])
    rng = np.random.default_rng(cfg["seed"])
    n, b = len(xt), cfg["batch_size"]
    losses = []
    started = time.perf_counter()
    for _ in range(cfg["epochs"]):
        order = torch.from_numpy(rng.permutation(n))
        total = 0.0
        for i in range(0, n, b):
            idx = order[i:i + b]
            loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / n)
    return net, time.perf_counter() - started, losses


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out_dir")
    ap.add_argument("--model", choices=["mlp", "lstm"], default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-train", action="store_true")
    a = ap.parse_args()
    cfg, x_train, y_train, x_test, y_test, y_mean, y_std = prepare(a.out_dir, a.model)
    if a.no_train:
        print(json.dumps({**cfg, "x_train": list(x_train.shape), "y_train": list(y_train.shape),
                          "x_test": list(x_test.shape), "train_mean_abs": float(np.abs(x_train.mean(0)).max()),
                          "train_std": [float(s) for s in np.atleast_1d(x_train.reshape(len(x_train), -1).std(0))]}))
        return
    try:
        import torch
    except ImportError as e:
        print(f"bc_torch.py: torch is not importable ({e}): pip install -r benches/peers/requirements-torch.txt",
              file=sys.stderr)
        sys.exit(3)

    net, seconds, losses = train(cfg, x_train, y_train, a.threads)
    with torch.no_grad():
        xt = torch.from_numpy(x_test)
        t0 = time.perf_counter()
        pred = net(xt).numpy()
        predict_s = time.perf_counter() - t0
    pred = pred * y_std + y_mean
    print(json.dumps({
        "model": cfg["model"], "torch": torch.__version__, "threads": torch.get_num_threads(),
        "epochs": cfg["epochs"], "batch_size": cfg["batch_size"], "hidden": cfg["hidden"],
        "history": cfg["history"], "train_rows": len(x_train), "seconds": seconds,
        "frames_per_s": len(x_train) * cfg["epochs"] / seconds,
        "loss_first": losses[0], "loss_last": losses[-1],
        "test_mse": float(np.mean((pred - y_test) ** 2)),
        "predict_frames_per_s": len(x_test) / predict_s,
    }))


if __name__ == "__main__":
    main()
