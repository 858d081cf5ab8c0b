"""Served reference VLA (``small``): requests/s and latency for 1, 4 and 16 clients, with and without batching.

Run: ``python benchmarks/bench_serve.py [--requests 50] [--clients 1 4 16] [--max-wait-ms 2] [--repeats 5]``

A ``small``-preset checkpoint (64x64 images + state, DSD-BIN) is trained for two
steps on synthetic samples (the speed does not depend on the weights) and served by
``dsd-bench serve`` in its own process, once with ``--max-batch 1`` (no batching)
and once with ``--max-batch 16``. Each client is a thread of this process holding a
:class:`~dsd_bench.serving.remote.RemotePolicy`; it sends ``--requests`` observations
one after another (as a harness worker does) and every round trip is timed. The
ratios are against one client without batching, measured in the same run (the
line "the network alone" gives, in process, the forward pass per observation at
batch 1, 4 and 16: what batching can gain at most on this hardware); every
measurement is repeated ``--repeats`` times, interleaved with the others, and the
best repetition is shown (a shared machine slows some of them down).

The overhead of one remote call is the median round trip of one client against the
median in-process ``act`` of the same checkpoint, the two called in turn (and of the ``random`` policy, whose
``act`` costs nothing: the bare transport), measured in this process. The server
and the in-process policy both run torch on one thread (:data:`THREADS`: the small
preset's setting; on a shared 2-core machine two threads oversubscribe it).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_policy import INSTR, synthetic_samples  # noqa: E402

THREADS = 1   # torch threads of the server and of the in-process policy (the small preset's; two oversubscribe 2 cores)


def train_small(out: Path) -> None:
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.train import train

    cfg = TrainConfig.preset("small", codec="DSD-BIN", steps=2, warmup_steps=1, val_every=10 ** 6,
                             save_every=10 ** 6, val_samples=16)
    train(cfg, out, demos=(synthetic_samples(n_eps=6), None), progress=False, log=lambda *a: None)


class Server:
    """``dsd-bench serve`` in a child process, on a free port."""

    def __init__(self, policy: str, max_batch: int, max_wait_ms: float):
        self.proc = subprocess.Popen([sys.executable, "-m", "dsd_bench.cli", "serve", "--policy", policy, "--port", "0",
                                      "--max-batch", str(max_batch), "--max-wait-ms", str(max_wait_ms)],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                     env={**os.environ, "OMP_NUM_THREADS": str(THREADS)})
        line = self.proc.stdout.readline()
        port = re.search(r"at ws://[^:]+:(\d+)", line)
        if port is None:
            self.proc.kill()
            raise RuntimeError(f"dsd-bench serve did not start: {line!r}")
        self.url = f"ws://127.0.0.1:{port.group(1)}"

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=60)


def observations(n: int) -> list[dict]:
    s = synthetic_samples(n_eps=2)
    return [{"image": s.images[i % len(s)], "state": s.states[i % len(s)], "instruction": INSTR} for i in range(n)]


def load(url: str, clients: int, requests: int, obs: list[dict]):
    """``(requests/s, p50 ms, p99 ms)`` of ``clients`` threads each making ``requests`` calls."""
    from dsd_bench.harness.policies import TaskInfo
    from dsd_bench.serving.remote import RemotePolicy

    policies = [RemotePolicy(url) for _ in range(clients)]
    for i, p in enumerate(policies):
        p.reset(TaskInfo("lighttrack", 0, INSTR, seed=i))
        for _ in range(10):
            p.act(obs[i])   # warm-up
    start, latencies = threading.Barrier(clients + 1), [[] for _ in range(clients)]

    def client(i):
        start.wait()
        for r in range(requests):
            t0 = time.perf_counter()
            policies[i].act(obs[(i + r) % len(obs)])
            latencies[i].append(time.perf_counter() - t0)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    for p in policies:
        p.close()
    lat = 1000 * np.concatenate(latencies)
    return clients * requests / wall, float(np.percentile(lat, 50)), float(np.percentile(lat, 99))


def call_overhead(policy, url: str, obs: list[dict], n: int) -> tuple[float, float]:
    """Median ms of ``policy.act`` in process and of the same call served at ``url``, one of each in turn."""
    from dsd_bench.harness.policies import TaskInfo
    from dsd_bench.serving.remote import RemotePolicy

    remote = RemotePolicy(url)
    task = TaskInfo("lighttrack", 0, INSTR, seed=0)
    times = {"local": [], "served": []}
    for p in (policy, remote):
        p.reset(task)
        for i in range(10):
            p.act(obs[i % len(obs)])
    for i in range(n):   # interleaved call by call: a slow spell of a shared machine hits both alike
        for name, p in (("local", policy), ("served", remote)):
            t0 = time.perf_counter()
            p.act(obs[i % len(obs)])
            times[name].append(time.perf_counter() - t0)
    remote.close()
    return tuple(1000 * float(np.median(times[k])) for k in ("local", "served"))


def forward_ms(policy, obs: list[dict], batch: int, n: int = 64) -> float:
    """ms per observation of the forward pass and token read-out (``predict_tokens``) at batch size ``batch``."""
    t0 = time.perf_counter()
    for i in range(n // batch):
        policy.predict_tokens(obs[:batch])
    return 1000 * (time.perf_counter() - t0) / (n // batch * batch)


def main(argv=None) -> None:
    import torch

    from dsd_bench.baselines import load_checkpoint_policy
    from dsd_bench.harness.policies import RandomPolicy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=50, help="calls per client (default 50)")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--max-wait-ms", type=float, default=2.0, help="the batching server's --max-wait-ms")
    parser.add_argument("--repeats", type=int, default=5,
                        help="interleaved repetitions of every measurement; the best one is shown (default 5)")
    parser.add_argument("--checkpoint", default=None, help=argparse.SUPPRESS)   # the measuring child process
    args = parser.parse_args(argv)
    if args.checkpoint is None:   # train, then measure in a fresh process set up as the server's (one torch thread)
        with tempfile.TemporaryDirectory() as tmp:
            train_small(Path(tmp) / "small")
            child = [sys.executable, __file__, *(argv if argv is not None else sys.argv[1:]), "--checkpoint",
                     str(Path(tmp) / "small")]
            subprocess.run(child, check=True, env={**os.environ, "OMP_NUM_THREADS": str(THREADS)})
        return
    obs = observations(max(args.clients) * 2)
    batching = f"batching (max 16, {args.max_wait_ms:g} ms)"
    best: dict = {}
    ck = args.checkpoint
    torch.set_num_threads(THREADS)
    servers = {"no batching": Server(ck, 1, 0), batching: Server(ck, 16, args.max_wait_ms),
               "random": Server("random", 1, 0)}
    try:
        local = load_checkpoint_policy(ck)
        for _ in range(args.repeats):   # interleaved, so that a slow spell of a shared machine hits every row
            for clients in args.clients:
                for label in ("no batching", batching):
                    row = load(servers[label].url, clients, args.requests, obs)
                    if row[0] > best.get((label, clients), (0,))[0]:
                        best[label, clients] = row
        for _ in range(args.repeats):
            for b in (1, 4, 16):
                best["forward", b] = min(best.get(("forward", b), float("inf")), forward_ms(local, obs, b))
        best["vla"] = call_overhead(local, servers["no batching"].url, obs, 4 * args.requests)
        best["random"] = call_overhead(RandomPolicy(), servers["random"].url, obs, 4 * args.requests)
    finally:
        for server in servers.values():
            server.close()
    base = best["no batching", args.clients[0]][0]
    print(f"served VLA 'small' (64x64 image + state, DSD-BIN), torch {torch.__version__}, {THREADS} torch thread "
          f"(server and in-process), {args.requests} requests per client, clients are threads of one process, best of "
          f"{args.repeats} interleaved repeats")
    print(f"{'server':34s} {'clients':>7s} {'req/s':>8s} {'vs ' + str(args.clients[0]) + ' client, no batching':>25s} "
          f"{'p50 ms':>8s} {'p99 ms':>8s}")
    for label in ("no batching", batching):
        for clients in args.clients:
            rps, p50, p99 = best[label, clients]
            print(f"{label:34s} {clients:7d} {rps:8.1f} {rps / base:24.2f}x {p50:8.2f} {p99:8.2f}")
    f1 = best["forward", 1]
    print("in process, the network alone: " + ", ".join(
        f"batch {b}: {best['forward', b]:.2f} ms per observation ({f1 / best['forward', b]:.2f}x)" for b in (1, 4, 16)))
    (lv, sv), (lr, sr) = best["vla"], best["random"]
    print(f"one call (median of {4 * args.requests}, interleaved), VLA 'small': in process {lv:.2f} ms, served "
          f"{sv:.2f} ms: overhead {sv - lv:+.2f} ms ({sv / lv:.2f}x)")
    print(f"one call, random (transport only): in process {lr:.3f} ms, served {sr:.2f} ms: overhead {sr - lr:+.2f} ms")
    print(f"load average of this machine (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
