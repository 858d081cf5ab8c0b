"""The codec ceiling: replay each demo open-loop through a codec, before any learning.

A policy can track the path no better than its codec lets the demos' own actions
through. :func:`replay_ceiling` measures that ceiling per codec: for each demo it
resets the suite's env with the demo's seed (the demo's own start) and, every
``horizon`` (10) steps, takes the demo's own next ``chunk_len`` (20)-step action chunk
from the step the replay has reached (past the demo's end padded with its last
action), encodes it with the codec, decodes it and executes the first ``horizon``
decoded actions - exactly the re-planning loop of the reference policy
(:class:`~dsd_bench.harness.runner.play_episode` plays the episode, clipping actions to
the action space as the harness does), with the demo standing in for the network.
``"none"`` (:data:`NO_CODEC`) replays the raw actions: the env is deterministic, so
it reproduces the demo.

**Fitting** (as ``dsd-bench train`` does): each codec is fitted on every step's
chunk of all the demos (step ``t`` gives ``a[t : t + chunk_len]``, padded with the
last action) under the dataset name :data:`DATASET` (``"lighttrack"``), and decodes
with that dataset's statistics. Decoding uses ``strict=False`` like the reference
policy (a zero-norm decoded DSD direction is zeroed with a warning);
``decode_repairs`` counts the chunks that needed it.

**Scoring**: the harness's scorer by default
(``get_suite("lighttrack").make_scorer(0)``, a
:class:`~dsd_bench.suites.suite.LightTrackScorer`: DTW and first-lap DTW of the
image-plane path against the reference of the 50 constant-speed demos, whatever
profile the replayed demos have) and the env's success.

>>> from dsd_bench.demos.lighttrack import generate_demos
>>> from dsd_bench.suites.suite import LightTrackScorer
>>> demos = generate_demos(n_speeds=2, reps=1, seed=0, progress=False)
>>> table = replay_ceiling(demos, ["BIN"], scorer=LightTrackScorer(n_speeds=2, reps=1), progress=False)
>>> [(r["codec"], r["n"], r["success_rate"]) for r in table["rows"]]
[('none', 2, 1.0), ('BIN', 2, 1.0)]
>>> print(format_ceiling(table).splitlines()[0])
| codec | DTW mean (x1e-2) | first-lap DTW mean (x1e-2) | score mean | success |
"""

from __future__ import annotations

import warnings

import numpy as np

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError
from dsd_bench.harness.policies import TaskInfo
from dsd_bench.harness.runner import _termination, play_episode
from dsd_bench.suites.suite import get_suite

__all__ = ["NO_CODEC", "DATASET", "ReplayPolicy", "demo_chunks", "fit_codecs", "replay_demo", "replay_ceiling",
           "format_ceiling"]

#: The name of the row that replays the raw actions without a codec.
NO_CODEC = "none"
#: The dataset name the codecs are fitted and decoded under (the training's).
DATASET = "lighttrack"


def demo_chunks(actions, chunk_len: int, starts=None) -> np.ndarray:
    """``(len(starts), chunk_len, D)`` chunks ``a[t : t + chunk_len]`` of ``actions`` ``(T, D)``, padded past the
    end with the last action; ``starts`` defaults to every step ``0 .. T - 1`` (the training chunks).

    >>> a = np.arange(3.0)[:, None]
    >>> demo_chunks(a, 2)[..., 0].tolist(), demo_chunks(a, 2, starts=[4])[..., 0].tolist()
    ([[0.0, 1.0], [1.0, 2.0], [2.0, 2.0]], [[2.0, 2.0]])
    """
    a = np.asarray(actions, np.float64)
    if a.ndim != 2 or len(a) == 0:
        raise ShapeError(f"actions: expected a non-empty (T, D) array, received shape {a.shape}")
    starts = np.arange(len(a)) if starts is None else np.asarray(starts, int)
    idx = np.minimum(starts[:, None] + np.arange(chunk_len)[None], len(a) - 1)
    return a[idx]


def fit_codecs(demos, names, chunk_len: int = 20) -> dict:
    """``{name: fitted codec}`` (``None`` for :data:`NO_CODEC`), each fitted on every step's chunk of ``demos``
    under :data:`DATASET`. ``names`` may carry raw bounds (``"BIN[minmax]"``)."""
    from dsd_bench.codecs import make_codec

    chunks = np.concatenate([demo_chunks(d.actions, chunk_len) for d in demos])
    return {name: None if name == NO_CODEC else make_codec(name, chunk_len=chunk_len).fit({DATASET: chunks})
            for name in names}


def _check_horizon(horizon: int, chunk_len: int) -> None:
    if not 1 <= int(horizon) <= int(chunk_len):
        raise OutOfRangeError(f"horizon: expected 1 <= horizon <= chunk_len ({chunk_len}), received {horizon}")


class ReplayPolicy:
    """Plays ``actions`` ``(T, 7)`` open-loop through ``codec`` (the policy protocol of :mod:`dsd_bench.experts`).

    Each :meth:`act` returns the first ``horizon`` actions of the encoded and decoded
    chunk that starts at the step the episode has reached (the raw chunk without a
    codec); the observation is ignored.
    """

    outputs = "actions"

    def __init__(self, actions, codec=None, *, chunk_len: int = 20, horizon: int = 10, dataset: str = DATASET):
        self.actions = np.asarray(actions, np.float64)
        if self.actions.ndim != 2 or len(self.actions) == 0:
            raise ShapeError(f"actions: expected a non-empty (T, D) array, received shape {self.actions.shape}")
        _check_horizon(horizon, chunk_len)
        if codec is not None and codec.chunk_len != int(chunk_len):
            raise ShapeError(f"codec: expected a codec of chunk_len {chunk_len}, received {codec.name} of "
                             f"chunk_len {codec.chunk_len}")
        self.codec, self.chunk_len, self.horizon, self.dataset = codec, int(chunk_len), int(horizon), dataset
        self.name = f"replay-{NO_CODEC if codec is None else codec.name}"
        self.reset(None)

    def reset(self, task) -> None:
        self.t = 0
        self.decode_repairs = 0

    def act(self, observation) -> np.ndarray:
        chunk = demo_chunks(self.actions, self.chunk_len, [self.t])
        if self.codec is not None:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                chunk = self.codec.decode(self.codec.encode(chunk, dataset=self.dataset), dataset=self.dataset,
                                          strict=False)
            self.decode_repairs += len(caught)
        self.t += self.horizon
        return np.asarray(chunk[0, : self.horizon], np.float64)


def replay_demo(env, demo, codec=None, *, chunk_len: int = 20, horizon: int = 10) -> dict:
    """One open-loop replay of ``demo`` in ``env`` (reset with ``demo.seed``); :func:`play_episode`'s result plus
    ``success``, ``termination`` and ``decode_repairs``."""
    policy = ReplayPolicy(demo.actions, codec, chunk_len=chunk_len, horizon=horizon)
    space = env.action_space
    task = TaskInfo(DATASET, 0, getattr(demo, "instruction", ""), seed=int(demo.seed),
                    action_dim=int(space.shape[0]), action_low=tuple(np.asarray(space.low, float).tolist()),
                    action_high=tuple(np.asarray(space.high, float).tolist()))
    res = play_episode(env, policy, task)
    success, why = _termination(res["terminated"], res["info"])
    return {**res, "success": success, "termination": why, "decode_repairs": policy.decode_repairs}


def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def replay_ceiling(demos, codecs, *, chunk_len: int = 20, horizon: int = 10, env_kwargs: dict | None = None,
                   scorer=None, suite: str = "lighttrack", include_none: bool = True, progress: bool = True) -> dict:
    """Replay every demo through every codec in ``codecs`` (names; :data:`NO_CODEC` first unless
    ``include_none=False`` or it is listed) and score each rollout.

    ``env_kwargs`` go to the suite's env on top of its own (``obs_mode="state"``);
    ``scorer`` maps a final step's ``info`` to ``{"dtw", "first_lap_dtw", "score", ...}`` (default: the suite's
    scorer of task 0). Demos that fail (``demo.success`` false) are replayed too.

    Returns ``{"settings": {...}, "rows": [row, ...]}``; a row holds ``codec``, ``n``, the per-rollout lists
    ``dtw``, ``first_lap_dtw``, ``score``, ``success``, ``termination``, ``steps``, ``decode_repairs``, and
    ``dtw_mean``, ``first_lap_dtw_mean``, ``score_mean``, ``success_rate`` (means over the rollouts with a
    defined DTW; ``None`` if none).
    """
    from tqdm.auto import tqdm

    demos = list(demos)
    if not demos:
        raise ShapeError("demos: expected at least one demo, received none")
    if isinstance(codecs, str):
        raise ArgumentTypeError(f"codecs: expected a list of codec names, received the string {codecs!r}")
    _check_horizon(horizon, chunk_len)
    names = list(dict.fromkeys(([NO_CODEC] if include_none else []) + list(codecs)))
    fitted = fit_codecs(demos, names, chunk_len)
    suite_obj = get_suite(suite)
    scorer = suite_obj.make_scorer(0) if scorer is None else scorer
    env = suite_obj.make_env(0, **(env_kwargs or {}))
    rows = []
    try:
        with tqdm(total=len(names) * len(demos), desc="replay", unit="ep", disable=not progress) as bar:
            for name in names:
                keys = ("dtw", "first_lap_dtw", "score", "success", "termination", "steps", "decode_repairs")
                row = {"codec": name if fitted[name] is None else fitted[name].name, **{k: [] for k in keys}}
                for demo in demos:
                    res = replay_demo(env, demo, fitted[name], chunk_len=chunk_len, horizon=horizon)
                    s = scorer(res["info"])
                    for k in ("dtw", "first_lap_dtw", "score"):
                        row[k].append(s.get(k))
                    for k in ("success", "termination", "steps", "decode_repairs"):
                        row[k].append(res[k])
                    bar.update(1)
                row.update(n=len(demos), dtw_mean=_mean(row["dtw"]), first_lap_dtw_mean=_mean(row["first_lap_dtw"]),
                           score_mean=_mean(row["score"]), success_rate=float(np.mean(row["success"])))
                rows.append(row)
    finally:
        env.close()
    profiles = sorted({str(getattr(d, "profile", "constant")) for d in demos})
    settings = {"suite": suite_obj.name, "chunk_len": int(chunk_len), "horizon": int(horizon), "dataset": DATASET,
                "n_demos": len(demos), "profiles": profiles, "env_kwargs": dict(env_kwargs or {}),
                "demo_success_rate": float(np.mean([bool(getattr(d, "success", True)) for d in demos]))}
    return {"settings": settings, "rows": rows}


def format_ceiling(table: dict) -> str:
    """A markdown table of :func:`replay_ceiling`'s result: codec, DTW and first-lap DTW means (x 1e-2), the
    mean score and the success rate.

    >>> print(format_ceiling({"rows": [{"codec": "none", "dtw_mean": 0.0052, "first_lap_dtw_mean": 0.0051,
    ...                                  "score_mean": 99.6, "success_rate": 1.0, "success": [True] * 50}]}))
    | codec | DTW mean (x1e-2) | first-lap DTW mean (x1e-2) | score mean | success |
    |---|---|---|---|---|
    | none | 0.520 | 0.510 | 99.6 | 100 % (50/50) |
    """
    def num(x, scale=1.0, fmt=".3f"):
        return "n/a" if x is None else format(x * scale, fmt)

    lines = ["| codec | DTW mean (x1e-2) | first-lap DTW mean (x1e-2) | score mean | success |",
             "|---|---|---|---|---|"]
    for r in table["rows"]:
        ok = r["success"]
        lines.append(f"| {r['codec']} | {num(r['dtw_mean'], 100)} | {num(r['first_lap_dtw_mean'], 100)} | "
                     f"{num(r['score_mean'], fmt='.1f')} | {100 * r['success_rate']:.0f} % ({sum(ok)}/{len(ok)}) |")
    return "\n".join(lines)
