"""TACO on Nav-World in PyTorch (CPU): the peer of benches/taco_navworld.rs.

Usage: python3 taco_torch.py DIR [--grad autograd|posteriors] [--threads N] [--epochs E]
(--threads defaults to the number of cores; OMP_WAIT_POLICY defaults to PASSIVE, see below).

DIR holds what the bench wrote: train.parquet / test.parquet (one row per step: demo, t,
state0..7, action0..1; test also truth = the ground-truth sketch position), their
*_sketch.parquet (demo, position, subtask) and settings.json. Loading is not timed; training
is. Prints one JSON line: seconds (wall), cpu_seconds (all threads), epochs_per_s, alignment_acc (filtered argmax on the test
demonstrations), nll_first, nll_last (mean -log p per demonstration in the first and last
epoch), and the torch version, threads and gradient mode.

The model is lfdpipe's (crates/algo/src/nn/policy.rs): per sub-task one action MLP
8 -> 100 (ReLU or tanh, as settings.json says) -> 2, the mean of a Gaussian with fixed sigma per dimension, and one STOP
MLP 8 -> 100 (same, dropout) -> 2, a 2-way log-softmax over (continue, STOP). The nets are
float32; their per-step log-probabilities go to float64 for the alignment. Dropout decays
linearly to 0 over the epochs (bc.rs dropout_at). Per batch of demonstrations (shuffled each
epoch), each sub-policy scores every step of the batch in one pass and takes one Adam step
(burn's defaults: betas 0.9/0.999, eps 1e-5), skipped for a sub-task no demonstration of the
batch names, on -sum_demos log p(tau, a | s) / batch.

The alignment (thesis eqs 6.9-6.10, as crates/algo/src/taco/align.rs): a path starts at sketch
position 0, ends at L-1, advances by 0 or 1 per step; moving l-1 -> l at step t costs
P_{b_{l-1}}(STOP | s_t), staying costs P_{b_l}(continue | s_t); every step multiplies by
pi_{b_l}(a_t | s_t). The forward variables are normalised by their sum C_t at each step, and
positions from which L-1 can no longer be reached by the end are masked, so
log p = sum_t log C_t. Here each step's action log-densities are also shifted by their maximum
before exponentiating (the constant comes back in log p; the same math, less underflow). The
demonstrations of a batch run in one padded, batched recursion (steps past a demonstration's
end are frozen).

Gradient modes (both give the exact gradient of the objective):
  posteriors (default): forward-backward in float64 without autograd; the posteriors
      (occupancy, stay and switch per step and position) summed per sub-task become fixed
      per-step weights of the nets' log-probabilities, whose weighted sum is backpropagated:
      what lfdpipe does.
  autograd: backpropagate -log p through the batched float64 forward recursion.
"""

import argparse
import json
import math
import os
import sys
import time

# With libgomp's default (active) spin-waiting, 2 threads ran 10-20x slower than 1 on the
# shared 2-core VM while other jobs wanted the cores; passive waiting removes most of that.
# Must be set before torch loads libgomp; an explicit setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def load(d, name, state_dim, action_dim):
    """Padded arrays of one split: states [D, T, S], actions [D, T, A], lengths [D],
    sketches [D, L] (every demonstration's sketch has the same length here) and, if present,
    truth [D, T] (-1 past the end)."""
    tab = pq.read_table(os.path.join(d, f"{name}.parquet")).to_pandas()
    sk = pq.read_table(os.path.join(d, f"{name}_sketch.parquet")).to_pandas()
    tab = tab.sort_values(["demo", "t"])
    n = int(tab["demo"].max()) + 1
    lengths = np.bincount(tab["demo"].to_numpy(), minlength=n)
    t_max = int(lengths.max())
    states = np.zeros((n, t_max, state_dim), np.float32)
    actions = np.zeros((n, t_max, action_dim), np.float32)
    di, ti = tab["demo"].to_numpy(), tab["t"].to_numpy()
    states[di, ti] = tab[[f"state{j}" for j in range(state_dim)]].to_numpy(np.float32)
    actions[di, ti] = tab[[f"action{j}" for j in range(action_dim)]].to_numpy(np.float32)
    sk = sk.sort_values(["demo", "position"])
    l_counts = np.bincount(sk["demo"].to_numpy(), minlength=n)
    if l_counts.min() != l_counts.max():
        raise SystemExit("this peer expects sketches of one length")
    sketches = sk["subtask"].to_numpy().astype(np.int64).reshape(n, int(l_counts[0]))
    truth = None
    if "truth" in tab.columns:
        truth = np.full((n, t_max), -1, np.int64)
        truth[di, ti] = tab["truth"].to_numpy()
    return states, actions, lengths, sketches, truth


def allowed_mask(lengths, t_max, l_max):
    """[D, T, L] bool: position l allowed at step t (l <= t, and L-1 still reachable by the
    demonstration's last step), False past the end."""
    t = torch.arange(t_max).view(1, t_max, 1)
    l = torch.arange(l_max).view(1, 1, l_max)
    last = torch.as_tensor(lengths).view(-1, 1, 1) - 1
    return (l <= t) & (l + (last - t) >= l_max - 1) & (t <= last)


# The hidden layers' nonlinearity, from settings.json ("relu", lfdpipe's default, or "tanh").
ACTIVATION = {"relu": torch.relu, "tanh": torch.tanh}


class Mlp(nn.Module):
    def __init__(self, inp, hidden, out, dropout, activation="relu"):
        super().__init__()
        self.activation = ACTIVATION[activation]
        # nn.Linear's default init: U(+-1/sqrt(fan_in)) for weights and biases, as burn's.
        self.l1 = nn.Linear(inp, hidden)
        self.l2 = nn.Linear(hidden, out)
        self.drop = nn.Dropout(dropout)

    def forward(self, x):
        return self.l2(self.drop(self.activation(self.l1(x))))


class SubPolicy(nn.Module):
    def __init__(self, s, a, hidden, sigma, dropout, activation="relu"):
        super().__init__()
        self.action = Mlp(s, hidden, a, 0.0, activation)
        self.stop = Mlp(s, hidden, 2, dropout, activation)
        self.sigma = sigma
        self.const = a * (math.log(sigma) + LOG_SQRT_2PI)

    def log_probs(self, states, actions):
        """[N] each: log pi(a|s), log P(STOP|s), log P(continue|s)."""
        z = (actions - self.action(states)) / self.sigma
        lp = -0.5 * (z * z).sum(-1) - self.const
        ls = torch.log_softmax(self.stop(states), -1)
        return lp, ls[:, 1], ls[:, 0]


def scores(policies, states, actions, sketches, track=True):
    """Every sub-policy on every step of the batch (states [B, T, S]), gathered per sketch
    position: float64 log_pi, log_stop, log_go, each [B, T, L] (outside autograd unless
    `track`), and the per-sub-policy float32 rows [K, B, T] they came from."""
    b, t, s = states.shape
    x = states.reshape(b * t, s)
    a = actions.reshape(b * t, -1)
    per = [p.log_probs(x, a) for p in policies]
    rows = [torch.stack([q[i] for q in per]).view(len(policies), b, t) for i in range(3)]
    # rows[i][k, b, t] -> [b, t, l] with k = sketch[b, l].
    bi = torch.arange(b).view(b, 1, 1)
    ti = torch.arange(t).view(1, t, 1)
    ki = sketches.view(b, 1, -1)
    gathered = [(r if track else r.detach()).double()[ki, bi, ti] for r in rows]
    return gathered, rows


def forward(lpi, lst, lgo, mask, valid):
    """Batched normalised forward recursion. lpi/lst/lgo [B, T, L] float64, mask [B, T, L],
    valid [B, T]. Returns log p [B], alpha-hat [B, T, L], normalisers C' [B, T] (1 past the
    end) and the shifted, masked densities p [B, T, L]."""
    B, T, L = lpi.shape
    m = lpi.detach().masked_fill(~mask, -math.inf).amax(-1, keepdim=True)
    m = torch.where(torch.isfinite(m), m, torch.zeros_like(m))
    p = torch.exp(lpi.masked_fill(~mask, -math.inf) - m)
    stop = torch.exp(lst)
    go = torch.exp(lgo)
    zero = torch.zeros(B, 1, dtype=lpi.dtype)
    alphas, norms = [], []
    ll = torch.zeros(B, dtype=lpi.dtype)
    prev = None
    for t in range(T):
        if t == 0:
            a = p[:, 0]
        else:
            came = torch.cat([zero, (prev * stop[:, t])[:, :-1]], -1)
            a = p[:, t] * (prev * go[:, t] + came)
        c = a.sum(-1)
        v = valid[:, t]
        c = torch.where(v, c, torch.ones_like(c))
        a = a / c.unsqueeze(-1)
        if prev is not None:
            a = torch.where(v.unsqueeze(-1), a, prev)
        ll = ll + torch.where(v, torch.log(c) + m[:, t, 0], torch.zeros_like(c))
        alphas.append(a)
        norms.append(c)
        prev = a
    return ll, torch.stack(alphas, 1), torch.stack(norms, 1), p, stop, go


@torch.no_grad()
def posteriors(lpi, lst, lgo, mask, valid, lengths):
    """Forward-backward: log p [B] and d log p / d (log_pi, log_stop, log_go), each [B, T, L].
    stop[t, l] weighs the switch l -> l+1 at step t (log P_{b_l}(STOP | s_t)), go[t, l] the
    stay at l."""
    ll, alpha, c, p, stop, go = forward(lpi, lst, lgo, mask, valid)
    B, T, L = lpi.shape
    last = (lengths - 1).view(B, 1)
    init = torch.zeros(B, L, dtype=lpi.dtype)
    init[:, L - 1] = 1.0
    zero = torch.zeros(B, 1, dtype=lpi.dtype)
    betas = [None] * T
    nxt = None
    for t in range(T - 1, -1, -1):
        if t == T - 1:
            rec = torch.zeros(B, L, dtype=lpi.dtype)
        else:
            pb = p[:, t + 1] * nxt
            stay = go[:, t + 1] * pb
            switch = stop[:, t + 1] * torch.cat([pb[:, 1:], zero], -1)
            rec = (stay + switch) / c[:, t + 1].unsqueeze(-1) * mask[:, t]
        tt = torch.full((B, 1), t)
        beta = torch.where(tt == last, init, torch.where(tt < last, rec, torch.zeros_like(rec)))
        betas[t] = beta
        nxt = beta
    beta = torch.stack(betas, 1)
    w_pi = alpha * beta
    # Transitions into step t (t >= 1): from alpha-hat_{t-1}.
    a_prev = alpha[:, :-1]
    pb = p[:, 1:] * beta[:, 1:] / c[:, 1:].unsqueeze(-1)
    w_go = torch.zeros_like(w_pi)
    w_stop = torch.zeros_like(w_pi)
    w_go[:, 1:] = a_prev * go[:, 1:] * pb
    w_stop[:, 1:, :-1] = a_prev[:, :, :-1] * stop[:, 1:, :-1] * pb[:, :, 1:]
    return ll, w_pi, w_stop, w_go


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--grad", choices=["posteriors", "autograd"], default="posteriors")
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--epochs", type=int, default=None, help="override settings.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with open(os.path.join(args.dir, "settings.json")) as f:
        cfg = json.load(f)
    S, A, K = cfg["state_dim"], cfg["action_dim"], cfg["n_subtasks"]
    epochs = args.epochs or cfg["epochs"]
    batch = cfg["batch"]
    torch.manual_seed(cfg["seed"])
    gen = torch.Generator().manual_seed(cfg["seed"])

    st, ac, lengths, sk, _ = load(args.dir, "train", S, A)
    st, ac = torch.from_numpy(st), torch.from_numpy(ac)
    lengths = torch.from_numpy(lengths).long()
    sk = torch.from_numpy(sk)
    n, t_all, L = st.shape[0], st.shape[1], sk.shape[1]
    mask_all = allowed_mask(lengths, t_all, L)
    if (lengths < L).any():
        raise SystemExit("a demonstration is shorter than its sketch")

    policies = [
        SubPolicy(S, A, cfg["hidden"], cfg["sigma"], cfg["stop_dropout"], cfg.get("nonlinearity", "tanh"))
        for _ in range(K)
    ]
    opts = [
        torch.optim.Adam(
            p.parameters(), lr=cfg["learning_rate"], betas=tuple(cfg["adam_betas"]), eps=cfg["adam_eps"]
        )
        for p in policies
    ]
    for p in policies:
        p.train()

    nll_epochs = []
    started, cpu_started = time.perf_counter(), time.process_time()
    for epoch in range(epochs):
        rate = 0.0 if epochs <= 1 else cfg["stop_dropout"] * max(0.0, 1.0 - epoch / (epochs - 1))
        for p in policies:
            p.stop.drop.p = rate
        order = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch):
            idx = order[i : i + batch]
            lens = lengths[idx]
            T = int(lens.max())
            x, a = st[idx, :T], ac[idx, :T]
            mask = mask_all[idx, :T]
            valid = torch.arange(T).view(1, T) < lens.view(-1, 1)
            sketch = sk[idx]
            (lpi, lst, lgo), rows = scores(policies, x, a, sketch, track=args.grad == "autograd")
            if args.grad == "autograd":
                ll = forward(lpi, lst, lgo, mask, valid)[0]
                loss = -ll.sum() / len(idx)
            else:
                ll, w_pi, w_stop, w_go = posteriors(lpi, lst, lgo, mask, valid, lens)
                # Per sub-policy weights [K, B, T]: sums over the positions that name it.
                onehot = torch.nn.functional.one_hot(sketch, K).double()  # [B, L, K]
                w = [torch.einsum("btl,blk->kbt", q, onehot).float() for q in (w_pi, w_stop, w_go)]
                loss = -sum((r * q).sum() for r, q in zip(rows, w)) / len(idx)
            for o in opts:
                o.zero_grad(set_to_none=True)
            loss.backward()
            used = torch.zeros(K, dtype=torch.bool)
            used[sketch.flatten()] = True
            for k in range(K):
                if used[k]:
                    opts[k].step()
            total -= float(ll.detach().sum())
        nll_epochs.append(total / n)
    seconds = time.perf_counter() - started
    cpu_seconds = time.process_time() - cpu_started

    # Held-out alignment: no dropout, filtered argmax of alpha-hat per step.
    tst, tac, tlen, tsk, truth = load(args.dir, "test", S, A)
    tlen = torch.from_numpy(tlen).long()
    tsk = torch.from_numpy(tsk)
    for p in policies:
        p.eval()
    with torch.no_grad():
        x, a = torch.from_numpy(tst), torch.from_numpy(tac)
        T = x.shape[1]
        (lpi, lst, lgo), _ = scores(policies, x, a, tsk)
        mask = allowed_mask(tlen, T, tsk.shape[1])
        valid = torch.arange(T).view(1, T) < tlen.view(-1, 1)
        _, alpha, _, _, _, _ = forward(lpi, lst, lgo, mask, valid)
        decoded = alpha.argmax(-1).numpy()
    keep = truth >= 0
    acc = float((decoded[keep] == truth[keep]).mean())
    print(
        json.dumps(
            {
                "seconds": seconds,
                "cpu_seconds": cpu_seconds,
                "epochs_per_s": epochs / seconds,
                "alignment_acc": acc,
                "nll_first": nll_epochs[0],
                "nll_last": nll_epochs[-1],
                "epochs": epochs,
                "demos": n,
                "grad": args.grad,
                "threads": torch.get_num_threads(),
                "torch": torch.__version__,
                "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
            }
        )
    )


if __name__ == "__main__":
    sys.exit(main())
