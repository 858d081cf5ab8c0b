"""Torch training of the learned tokenizers; imported only by their ``fit`` (torch stays optional).

One loop serves both (:func:`train`): the initial weights and every minibatch come
from ``numpy.random.default_rng(tok.seed)``, the networks mirror the numpy forward
of :class:`~dsd_bench.tokenizers.learned.LearnedTokenizer` (float32 here), and the
quantizer-specific parts are :class:`_FSQ` and :class:`_RVQ`.
"""

from __future__ import annotations

import math

import numpy as np

from dsd_bench.tokenizers.fsq import FSQ_EPS
from dsd_bench.tokenizers.rvq import COMMITMENT

_INIT_SAMPLES = 4096  # chunks whose encoder outputs seed the RVQ codebooks
_LOSS_WINDOW = 0.1    # fit_loss: the mean reconstruction loss over this last fraction of the steps


def _init_weights(shapes: dict, rng: np.random.Generator) -> dict:
    """PyTorch's default ``Linear`` initialization, ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``, from ``rng``."""
    out = {}
    for name in sorted(shapes):
        shape = shapes[name]
        if name.endswith(".weight"):
            fan_in = shape[0]
        elif name.endswith(".bias"):
            fan_in = shapes[name[:-len("bias")] + "weight"][0]
        else:
            out[name] = np.zeros(shape, np.float32)  # codebooks: set from data by _RVQ
            continue
        bound = 1 / math.sqrt(fan_in)
        out[name] = rng.uniform(-bound, bound, shape).astype(np.float32)
    return out


def _mlp(torch, params: dict, prefix: str, x):
    for i in range(3):
        x = x @ params[f"{prefix}.{i}.weight"] + params[f"{prefix}.{i}.bias"]
        if i < 2:
            x = torch.nn.functional.silu(x)
    return x


class _FSQ:
    def __init__(self, torch, tok):
        lv = torch.tensor(tok.levels, dtype=torch.float32)
        self.half = (lv - 1) * (1 + FSQ_EPS) / 2
        self.offset = torch.where(lv % 2 == 0, 0.5, 0.0)
        self.shift = torch.atanh(self.offset / self.half)
        self.half_width = torch.div(lv, 2, rounding_mode="floor")
        self.torch = torch

    def __call__(self, z, group: int):
        bounded = self.torch.tanh(z + self.shift) * self.half - self.offset
        rounded = bounded + (self.torch.round(bounded) - bounded).detach()  # straight-through
        return rounded / self.half_width, 0.0

    def after_step(self, step: int, rng) -> None:
        pass


class _RVQ:
    def __init__(self, torch, tok, params: dict, data: list, rng: np.random.Generator):
        self.torch, self.tok, self.params = torch, tok, params
        self.restart_every = max(1, tok.steps // 20)
        self.restart_until = int(0.8 * tok.steps)
        k = tok.codebook_size
        self.usage = [[torch.zeros(k, dtype=torch.int64) for _ in range(tok.n_codebooks)] for _ in data]
        self.residuals = [[None] * tok.n_codebooks for _ in data]
        n = data[0].shape[0]
        pick = torch.as_tensor(rng.choice(n, min(n, _INIT_SAMPLES), replace=False))
        with torch.no_grad():
            for g, x in enumerate(data):
                res = _mlp(torch, params, f"group{g}.encoder", x[pick]).reshape(-1, tok.code_dim)
                book = params[f"group{g}.codebooks"]
                for r in range(tok.n_codebooks):
                    rows = rng.choice(res.shape[0], k, replace=res.shape[0] < k)
                    book[r] = res[torch.as_tensor(rows)]
                    res = res - book[r][self._nearest(res, book[r])]

    def _nearest(self, res, book):
        return ((book * book).sum(-1) - 2 * res @ book.T).argmin(-1)

    def __call__(self, z, group: int):
        torch, tok = self.torch, self.tok
        book = self.params[f"group{group}.codebooks"]
        res = z.reshape(-1, tok.code_dim)
        total, aux = 0.0, 0.0
        for r in range(tok.n_codebooks):
            with torch.no_grad():
                idx = self._nearest(res, book[r])
                self.usage[group][r] += torch.bincount(idx, minlength=tok.codebook_size)
                self.residuals[group][r] = res.detach()
            entry = book[r][idx]
            aux = aux + ((entry - res.detach()) ** 2).mean() + COMMITMENT * ((res - entry.detach()) ** 2).mean()
            total = total + entry
            res = res - entry.detach()
        return z + (total.reshape(z.shape) - z).detach(), aux

    def after_step(self, step: int, rng: np.random.Generator) -> None:
        """Every ``restart_every`` steps (until 80 % of them): move unused entries onto current residuals."""
        if (step + 1) % self.restart_every or step >= self.restart_until:
            return
        torch = self.torch
        with torch.no_grad():
            for g, per_level in enumerate(self.usage):
                book = self.params[f"group{g}.codebooks"]
                for r, used in enumerate(per_level):
                    dead = torch.nonzero(used == 0).reshape(-1)
                    if dead.numel():
                        res = self.residuals[g][r]
                        rows = rng.choice(res.shape[0], dead.numel(), replace=res.shape[0] < dead.numel())
                        book[r][dead] = res[torch.as_tensor(rows)]
                    used.zero_()


def train(tok, x: np.ndarray) -> tuple[dict, float]:
    """Train ``tok``'s networks on normalized chunks ``x`` ``(N, T, D)``; returns ``(float32 weights, fit loss)``.

    Runs on one torch thread (restored afterwards): these networks are small enough that more threads
    cost more than they give, and one thread gives the same result on any number of cores.
    """
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _train(torch, tok, x)
    finally:
        torch.set_num_threads(threads)


def _train(torch, tok, x: np.ndarray) -> tuple[dict, float]:
    rng = np.random.default_rng(tok.seed)
    groups, _ = tok._group_layout(x.shape[-1])
    n, values = x.shape[0], x.shape[1] * x.shape[2]
    init = _init_weights(tok.weight_shapes(), rng)
    params = {k: torch.tensor(v, requires_grad=True) for k, v in init.items()}
    data = [torch.as_tensor(np.ascontiguousarray(x[:, :, list(ch)].reshape(n, -1), dtype=np.float32))
            for ch in groups]
    quant = _FSQ(torch, tok) if tok.type_name == "fsq" else _RVQ(torch, tok, params, data, rng)
    opt = torch.optim.Adam(list(params.values()), lr=tok.lr, foreach=True)
    batch = min(tok.batch_size, n)
    window = max(1, int(_LOSS_WINDOW * tok.steps))
    recent = []
    for step in range(tok.steps):
        for group in opt.param_groups:
            group["lr"] = tok.lr * (0.1 + 0.45 * (1 + math.cos(math.pi * step / tok.steps)))
        idx = torch.as_tensor(rng.integers(0, n, batch))
        sq, aux = 0.0, 0.0
        for g, xg in enumerate(data):
            xb = xg[idx]
            z = _mlp(torch, params, f"group{g}.encoder", xb).reshape(batch, -1, tok.latent_dim)
            q, extra = quant(z, g)
            y = _mlp(torch, params, f"group{g}.decoder", q.reshape(batch, -1))
            sq = sq + ((y - xb) ** 2).sum()
            aux = aux + extra
        recon = sq / (batch * values)
        opt.zero_grad(set_to_none=True)
        (recon + aux).backward()
        opt.step()
        quant.after_step(step, rng)
        if step >= tok.steps - window:
            recent.append(float(recon.detach()))
    return {k: v.detach().numpy().copy() for k, v in params.items()}, float(np.mean(recent))
