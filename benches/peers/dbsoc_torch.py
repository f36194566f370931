"""DBSoC training in PyTorch (CPU): the peer of benches/dbsoc_train.rs.

Usage: python3 dbsoc_torch.py DIR

DIR holds what the bench wrote: frames.f32 (episodes x steps x image x image, little-endian
float32), targets.f32 (episodes x steps x 2) and settings.json. Loading is not timed; training
is. Prints one JSON line: seconds, sequences_per_s, mse_first, mse_last (mean over the epoch's
steps and both outputs), stream_fps (one frame at a time through the trained net, no grad),
torch version, threads.

The network is lfdpipe's (crates/algo/src/nn/dbsoc): 3 x [Conv2d(., filters, 3, padding=1) -> ReLU ->
MaxPool2d(2)] -> flatten -> LSTM(200) -> LSTM(100) -> Linear(2). Training as
crates/algo/src/nn/dbsoc/train.rs: each epoch the episodes are shuffled and dealt onto `batch` lanes;
gradient step k trains on chunk k (T steps) of every lane, the whole batch of B*T images
through the CNN at once; the LSTM state is carried (detached) to the next chunk of the lane and
zeroed where a lane starts a new episode. All episodes have the same length here, a multiple
of T, so there is no padding. Adam with burn's defaults (eps 1e-5), MSE.
"""

import json
import os
import sys
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402


class Dbsoc(nn.Module):
    def __init__(self, side, filters, conv_layers, hidden):
        super().__init__()
        layers = []
        c = 1
        for _ in range(conv_layers):
            layers += [nn.Conv2d(c, filters, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2)]
            c = filters
        self.cnn = nn.Sequential(*layers)
        s = side
        for _ in range(conv_layers):
            s //= 2
        sizes = [filters * s * s] + list(hidden)
        self.lstms = nn.ModuleList(nn.LSTM(a, b, batch_first=True) for a, b in zip(sizes, sizes[1:]))
        self.head = nn.Linear(sizes[-1], 2)
        self.side = side

    def forward(self, x, state):
        """x [B, T, side*side], state: per layer (h, c) each [1, B, H] -> [B, T, 2], state."""
        b, t, _ = x.shape
        f = self.cnn(x.reshape(b * t, 1, self.side, self.side)).reshape(b, t, -1)
        out = []
        for lstm, s in zip(self.lstms, state):
            f, s = lstm(f, s)
            out.append(s)
        return self.head(f), out


def main():
    d = sys.argv[1]
    cfg = json.load(open(os.path.join(d, "settings.json")))
    torch.set_num_threads(cfg["threads"])
    torch.manual_seed(1)
    side, n, steps, bsz, t_len = cfg["image"], cfg["episodes"], cfg["steps"], cfg["batch"], cfg["chunk"]
    if steps % t_len or n % bsz:
        raise SystemExit("this peer expects steps a multiple of chunk and episodes of batch")
    frames = torch.from_numpy(np.fromfile(os.path.join(d, "frames.f32"), "<f4").reshape(n, steps, side * side))
    targets = torch.from_numpy(np.fromfile(os.path.join(d, "targets.f32"), "<f4").reshape(n, steps, 2))
    model = Dbsoc(side, cfg["filters"], cfg["conv_layers"], cfg["hidden"])
    opt = torch.optim.Adam(model.parameters(), lr=cfg["learning_rate"], betas=tuple(cfg["adam_betas"]),
                           eps=cfg["adam_eps"])
    chunks = steps // t_len
    per_lane = n // bsz
    rng = np.random.default_rng(1)
    losses = []
    started = time.perf_counter()
    for _ in range(cfg["epochs"]):
        order = rng.permutation(n).reshape(bsz, per_lane)  # lane b holds episodes order[b, :]
        state = [(torch.zeros(1, bsz, h), torch.zeros(1, bsz, h)) for h in cfg["hidden"]]
        total = 0.0
        for e in range(per_lane):
            eps = torch.as_tensor(order[:, e])
            for k in range(chunks):
                if k == 0:  # every lane starts a new episode here
                    state = [(torch.zeros_like(h), torch.zeros_like(c)) for h, c in state]
                x = frames[eps, k * t_len:(k + 1) * t_len]
                y = targets[eps, k * t_len:(k + 1) * t_len]
                pred, state = model(x, state)
                loss = ((pred - y) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                state = [(h.detach(), c.detach()) for h, c in state]
                total += loss.item() * bsz * t_len
        losses.append(total / (n * steps))
    seconds = time.perf_counter() - started
    # The robot's loop: one frame at a time, carrying the state.
    with torch.no_grad():
        state = [(torch.zeros(1, 1, h), torch.zeros(1, 1, h)) for h in cfg["hidden"]]
        m = min(2000, n * steps)
        flat = frames.reshape(n * steps, 1, 1, side * side)
        t0 = time.perf_counter()
        for i in range(m):
            _, state = model(flat[i], state)
        stream_fps = m / (time.perf_counter() - t0)
    print(json.dumps({
        "seconds": seconds,
        "sequences_per_s": n * chunks * cfg["epochs"] / seconds,
        "mse_first": losses[0],
        "mse_last": losses[-1],
        "stream_fps": stream_fps,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }))


if __name__ == "__main__":
    main()
