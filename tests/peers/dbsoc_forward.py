"""Independent forward pass of a DBSoC network (crates/algo/src/nn/dbsoc) in numpy, from its
SafeTensors file: the second opinion of tests/dbsoc_stages.rs.

Usage: python3 dbsoc_forward.py DIR

DIR holds model.safetensors, inputs.f32 (steps x input_len, little-endian float32),
lengths.json ({"lengths": [...], "image": [H, W] or null}) and predictions.f32 (what lfdpipe
predicted, steps x 2). Each episode runs from a zero state through every step. Exits non-zero
if the largest difference exceeds 1e-4; prints it either way.

The layout, written down independently of the Rust code:
- convs.K.weight [out, in, 3, 3], convs.K.bias [out]: cross-correlation with zero padding 1
  ("same"), then 2x2 max-pool with stride 2 (floor), then ReLU;
- flatten channel-major (c, h, w);
- lstms.K.input.weight [in, 4H], lstms.K.input.bias [4H], lstms.K.recurrent.weight [H, 4H]:
  gates [i f g o] = x W + h R + b; c = s(f) c + s(i) tanh(g); h = s(o) tanh(c);
- head.weight [in, 2], head.bias [2].
"""

import json
import sys

import numpy as np
from safetensors.numpy import load_file


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def conv_same(x, w, b):
    """x [N, C, H, W], w [O, C, 3, 3] -> [N, O, H, W]."""
    n, c, h, wd = x.shape
    p = np.zeros((n, c, h + 2, wd + 2), np.float64)
    p[:, :, 1:-1, 1:-1] = x
    out = np.zeros((n, w.shape[0], h, wd), np.float64)
    for di in range(3):
        for dj in range(3):
            patch = p[:, :, di:di + h, dj:dj + wd]  # [N, C, H, W]
            out += np.einsum("nchw,oc->nohw", patch, w[:, :, di, dj])
    return out + b.reshape(1, -1, 1, 1)


def pool2(x):
    n, c, h, w = x.shape
    h2, w2 = h // 2, w // 2
    x = x[:, :, :2 * h2, :2 * w2].reshape(n, c, h2, 2, w2, 2)
    return x.max(axis=(3, 5))


def main():
    d = sys.argv[1]
    weights = {k: v.astype(np.float64) for k, v in load_file(f"{d}/model.safetensors").items()}
    meta = json.load(open(f"{d}/lengths.json"))
    lengths, image = meta["lengths"], meta["image"]
    steps = sum(lengths)
    x = np.fromfile(f"{d}/inputs.f32", "<f4").astype(np.float64).reshape(steps, -1)
    theirs = np.fromfile(f"{d}/predictions.f32", "<f4").astype(np.float64).reshape(steps, 2)

    features = x
    k = 0
    if image is not None:
        f = x.reshape(steps, 1, image[0], image[1])
        while f"convs.{k}.weight" in weights:
            f = np.maximum(pool2(conv_same(f, weights[f"convs.{k}.weight"], weights[f"convs.{k}.bias"])), 0.0)
            k += 1
        features = f.reshape(steps, -1)
    layers = []
    while f"lstms.{len(layers)}.input.weight" in weights:
        j = len(layers)
        layers.append((weights[f"lstms.{j}.input.weight"], weights[f"lstms.{j}.input.bias"],
                       weights[f"lstms.{j}.recurrent.weight"]))
    seq = features
    if layers:
        outs = []
        start = 0
        for length in lengths:
            s = seq[start:start + length]
            for w_in, b_in, r in layers:
                hsz = r.shape[0]
                h = np.zeros(hsz)
                c = np.zeros(hsz)
                hs = []
                for t in range(length):
                    g = s[t] @ w_in + b_in + h @ r
                    i, f_, gg, o = g[:hsz], g[hsz:2 * hsz], g[2 * hsz:3 * hsz], g[3 * hsz:]
                    c = sigmoid(f_) * c + sigmoid(i) * np.tanh(gg)
                    h = sigmoid(o) * np.tanh(c)
                    hs.append(h)
                s = np.stack(hs)
            outs.append(s)
            start += length
        seq = np.concatenate(outs)
    ours = seq @ weights["head.weight"] + weights["head.bias"]
    diff = float(np.abs(ours - theirs).max())
    print(json.dumps({"max_abs_diff": diff, "conv_layers": k, "lstm_layers": len(layers), "steps": steps}))
    sys.exit(0 if diff < 1e-4 else 1)


if __name__ == "__main__":
    main()
