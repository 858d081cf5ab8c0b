"""Statistics and table pieces every representation study shares: matched trials, paired comparisons, power.

A study compares methods on **matched trials**: the same training seed, task and
start (episode), so that each pair differs only in the method. :func:`paired_rows`
turns ``records[method][train seed] = [harness records]`` into one comparison row
per pair of methods (paired bootstrap stratified as asked, exact McNemar when the
metric is a success flag, Holm over the family), and :func:`min_detectable_difference`
states what the study's own sample size can resolve.

>>> from collections.abc import Mapping

import numpy as np
>>> recs = {m: {0: [{"task_id": 0, "episode": e, "success": s} for e, s in enumerate(v)]}
...         for m, v in {"A": [0, 0, 1, 1], "B": [1, 1, 1, 1]}.items()}
>>> row = paired_rows(recs, [("B", "A")], metric="success", n_boot=200)[0]
>>> row["difference"], row["b_only"], row["a_only"], round(row["p"], 3)
(0.5, 2, 0, 0.5)
"""

from __future__ import annotations

from collections.abc import Mapping
from statistics import NormalDist

import numpy as np

__all__ = ["RAW_OF", "trial_key", "matched", "paired_rows", "cluster_bootstrap", "min_detectable_difference",
           "study_header", "fmt_ci", "pct", "check_study_codecs"]



class _RawOf(Mapping):
    """``DSD-NAME -> NAME`` for every registered tokenizer (a plugin's too): the raw rival of each DSD codec.

    >>> RAW_OF["DSD-BIN"], RAW_OF.get("BIN"), "DSD-VQ" in RAW_OF
    ('BIN', None, True)
    """

    def _names(self) -> list[str]:
        from dsd_bench.codecs.names import DSD_PREFIX
        from dsd_bench.tokenizers import tokenizer_names

        return [DSD_PREFIX + t for t in tokenizer_names()]

    def __getitem__(self, codec: str) -> str:
        from dsd_bench.codecs.names import tokenizer_of

        if codec not in self._names():
            raise KeyError(codec)
        return tokenizer_of(codec)

    def __iter__(self):
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())


RAW_OF = _RawOf()


def trial_key(record) -> tuple:
    """What makes two trials matched within a training seed: task and episode (hence the start)."""
    return (record["task_id"], record["episode"])


def _value(record, metric: str):
    v = record.get(metric)
    if metric == "success":
        return float(bool(v))
    return None if v is None else float(v)


def matched(records: dict, a: str, b: str, metric: str, stratify=lambda seed, key: key[0]):
    """``(values of a, values of b, strata)`` over every matched trial both methods have with ``metric`` defined."""
    va, vb, strata = [], [], []
    for s in sorted(set(records[a]) & set(records[b])):
        by_key = {trial_key(r): r for r in records[a][s]}
        for r in records[b][s]:
            q = by_key.get(trial_key(r))
            if q is None:
                continue
            x, y = _value(q, metric), _value(r, metric)
            if x is not None and y is not None:
                va.append(x)
                vb.append(y)
                strata.append(stratify(s, trial_key(r)))
    return np.array(va, float), np.array(vb, float), np.array(strata)


def min_detectable_difference(differences, alpha: float = 0.05, power: float = 0.8) -> float | None:
    """Smallest true mean paired difference detected with ``power`` at two-sided level ``alpha``.

    Normal approximation with the observed spread of the paired differences:
    ``(z_{1-alpha/2} + z_power) * sd(d) / sqrt(n)``. For success flags ``d`` is in
    {-1, 0, 1}, so ``sd(d)`` reflects the discordant-pair rate McNemar's test uses.

    >>> round(min_detectable_difference(np.r_[np.ones(10), -np.ones(10), np.zeros(80)]), 3)
    0.126
    """
    d = np.asarray(differences, float)
    if len(d) < 2:
        return None
    z = NormalDist().inv_cdf(1 - alpha / 2) + NormalDist().inv_cdf(power)
    sd = float(d.std(ddof=1))
    return z * sd / np.sqrt(len(d)) if sd > 0 else z * 1.0 / len(d)


def cluster_bootstrap(differences, clusters, n_boot: int = 10000, seed: int = 0, confidence: float = 0.95):
    """``(mean, low, high)`` of paired differences with a two-level percentile bootstrap: each replicate draws
    the clusters (training seeds) with replacement, then the trials within each drawn cluster with
    replacement, so the interval carries the spread between training seeds as well as between starts.

    >>> d = np.r_[np.full(10, 1.0), np.full(10, 0.0)]
    >>> m, lo, hi = cluster_bootstrap(d, np.repeat([0, 1], 10), n_boot=2000)
    >>> m, lo, hi
    (0.5, 0.0, 1.0)
    """
    d = np.asarray(differences, float)
    _, codes = np.unique(np.asarray(clusters), return_inverse=True)
    order = np.argsort(codes, kind="stable")
    d, codes = d[order], codes[order]
    size = np.bincount(codes)
    start = np.r_[0, np.cumsum(size)[:-1]]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(size), (n_boot, len(size)))            # clusters drawn per replicate
    u = rng.random((n_boot, len(size), int(size.max())))               # trials drawn within each
    n = size[picks][..., None]
    idx = start[picks][..., None] + np.minimum((u * n).astype(int), n - 1)
    used = np.arange(u.shape[-1]) < n
    means = (d[idx] * used).sum((1, 2)) / used.sum((1, 2))
    q = (1 - confidence) / 2
    return float(d.mean()), float(np.quantile(means, q)), float(np.quantile(means, 1 - q))


def paired_rows(records: dict, pairs, metric: str = "success", *, n_boot: int = 10000, seed: int = 0,
                stratify=lambda seed, key: key[0], cluster: bool = False, by_stratum: bool = False) -> list[dict]:
    """One row per ``(b, a)`` in ``pairs``: mean of ``b - a`` over matched trials with a 95 % paired bootstrap
    interval (stratified by ``stratify(train seed, (task, episode))``, default the task), the minimum
    detectable difference at 80 % power, and for ``metric="success"`` the exact McNemar p-value,
    Holm-adjusted over the rows (``p_holm``), and the discordant counts. ``cluster=True`` replaces the
    stratified interval by :func:`cluster_bootstrap` over the strata (use it when the strata are training
    seeds: seeds and starts are then both resampled). ``by_stratum=True`` adds ``row["by_stratum"]``, the mean
    difference within each stratum."""
    from dsd_bench.metrics.stats import holm, mcnemar_exact, paired_bootstrap

    rows = []
    for b, a in pairs:
        if b not in records or a not in records:
            continue
        va, vb, strata = matched(records, a, b, metric, stratify)
        if len(va) == 0:
            continue
        if cluster:
            mean, low, high = cluster_bootstrap(vb - va, strata, n_boot=n_boot, seed=seed)
        else:
            res = paired_bootstrap(va, vb, strata, n_boot=n_boot, seed=seed)
            mean, low, high = res.difference, res.low, res.high
        row = {"b": b, "a": a, "metric": metric, "difference": mean, "low": low, "high": high,
               "n_pairs": len(va), "mde80": min_detectable_difference(vb - va)}
        if by_stratum:
            row["by_stratum"] = {s.item(): float((vb - va)[strata == s].mean()) for s in np.unique(strata)}
        if metric == "success":
            row.update(p=mcnemar_exact(va, vb), b_only=int(((vb == 1) & (va == 0)).sum()),
                       a_only=int(((va == 1) & (vb == 0)).sum()))
        rows.append(row)
    if rows and metric == "success":
        for row, p in zip(rows, holm([r["p"] for r in rows])):
            row["p_holm"] = float(p)
    return rows


def check_study_codecs(codecs, decodings) -> list[str]:
    """The checked decodings, once every codec name is known and every decoding applies to every codec: a
    study refuses a bad combination before any work (the errors name what was received).

    >>> check_study_codecs(["BIN[minmax]", "DSD-BIN"], ["argmax", "median"])
    ['argmax', 'median']
    >>> check_study_codecs(["BIM"], ["argmax"])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    dsd_bench.errors.UnknownNameError: codecs: expected names among [...] (raw ones optionally with bounds, e.g. BIN[minmax]), received 'BIM'
    """
    from dsd_bench.codecs import codec_names, is_codec_name, make_codec
    from dsd_bench.errors import OutOfRangeError, UnknownNameError
    from dsd_bench.tokenizers.decoding import check_decoding

    decodings = [check_decoding(d) for d in decodings]
    if not decodings or len(set(decodings)) != len(decodings):
        raise OutOfRangeError(f"decodings: expected distinct decoding names, received {list(decodings)}")
    for c in codecs:
        if not is_codec_name(c):
            raise UnknownNameError(f"codecs: expected names among {codec_names()} (raw ones optionally with "
                                   f"bounds, e.g. BIN[minmax]), received {c!r}")
        codec = make_codec(c)
        for d in decodings:
            check_decoding(d, codec)
    return decodings


def study_header(title: str, doc: dict) -> list[str]:
    """The first lines of a study page: title, command, setup and, for a reduced run, what was reduced."""
    lines = [f"# {title}", "", f"Command: `{doc['command']}`", "", doc["setup"], ""]
    return lines + ([f"**Reduced run:** {doc['reduction']}", ""] if doc.get("reduction") else [])


def fmt_ci(ci, scale: float = 1.0, signed: bool = False, digits: int = 3) -> str:
    """``value [low, high]`` of a ``{"value"|"difference", "low", "high"}`` dict (``-`` for None)."""
    if ci is None:
        return "-"
    v = ci["value"] if "value" in ci else ci["difference"]
    s = (f"{{:+.{digits}f}}" if signed else f"{{:.{digits}f}}").format(v * scale)
    if ci.get("low") is not None:
        s += f" [{ci['low'] * scale:.{digits}f}, {ci['high'] * scale:.{digits}f}]"
    return s


def pct(x) -> str:
    """A percentage with one decimal (``-`` for None)."""
    return "-" if x is None else f"{x:.1f}"
