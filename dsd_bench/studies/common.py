"""Statistics and table pieces every representation study shares: matched trials, paired comparisons, power.

A study compares methods on **matched trials**: the same training seed, task and
start (episode), so that each pair differs only in the method. :func:`paired_rows`
turns ``records[method][train seed] = [harness records]`` into one comparison row
per pair of methods (paired bootstrap stratified as asked, exact McNemar when the
metric is a success flag, Holm over the family), and :func:`min_detectable_difference`
states what the study's own sample size can resolve.

>>> recs = {m: {0: [{"task_id": 0, "episode": e, "success": s} for e, s in enumerate(v)]}
...         for m, v in {"A": [0, 0, 1, 1], "B": [1, 1, 1, 1]}.items()}
>>> row = paired_rows(recs, [("B", "A")], metric="success", n_boot=200)[0]
>>> row["difference"], row["b_only"], row["a_only"], round(row["p"], 3)
(0.5, 2, 0, 0.5)
>>> row["interval"], row["seeds"], row["seed_sd"]
('trials', 1, None)
"""

from __future__ import annotations

from collections.abc import Mapping
from statistics import NormalDist

import numpy as np

__all__ = ["RAW_OF", "trial_key", "matched", "paired_rows", "difference_stats", "cluster_bootstrap",
           "min_detectable_difference", "seed_spread", "scaled", "design_cells", "DESIGN_NOTE", "parse_method",
           "baseline_of", "raw_counterpart", "raw_rivals", "seed_protocol_lines", "study_header", "fmt_ci", "pct",
           "check_study_codecs"]

#: Training options a method name may set (``CODEC/field=value``) and their types.
METHOD_OPTIONS = {"pad": str, "w_min": float, "tau": float, "degree": int, "n_ctrl": int}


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


def _matched(records: dict, a: str, b: str, metric: str, stratify):
    va, vb, strata, seeds = [], [], [], []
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
                seeds.append(s)
    return np.array(va, float), np.array(vb, float), np.array(strata), np.array(seeds)


def matched(records: dict, a: str, b: str, metric: str, stratify=lambda seed, key: key[0]):
    """``(values of a, values of b, strata)`` over every matched trial both methods have with ``metric`` defined."""
    return _matched(records, a, b, metric, stratify)[:3]


def min_detectable_difference(differences, alpha: float = 0.05, power: float = 0.8, clusters=None) -> float | None:
    """Smallest true mean paired difference detected with ``power`` at two-sided level ``alpha``, for the design
    as run: ``(z_{1-alpha/2} + z_power) * SE``, a normal approximation with the observed spread.

    * One training seed (``clusters`` None or all equal): ``SE = sd(d) / sqrt(N)`` over the ``N`` pairs. For
      success flags ``d`` is in {-1, 0, 1}, so ``sd(d)`` reflects the discordant-pair rate McNemar's test uses.
    * ``S > 1`` training seeds (``clusters[i]`` the seed of pair ``i``) with ``n = N / S`` pairs each on average:
      ``SE^2 = s_w^2 / N + s_b^2 / S``, where ``s_w^2`` is the pooled within-seed variance of ``d`` and
      ``s_b^2 = max(0, s_m^2 - s_w^2 / n)`` the between-seed variance (method of moments; ``s_m`` the SD of
      the per-seed means). With equal seeds this is ``max(s_m^2 / S, s_w^2 / N)``: more trials cannot push
      the MDE below what the seeds' disagreement allows.

    >>> round(min_detectable_difference(np.r_[np.ones(10), -np.ones(10), np.zeros(80)]), 3)
    0.126
    >>> d = np.r_[np.ones(5), np.zeros(5), np.zeros(10)]      # seed 0: mean 0.5, seed 1: mean 0
    >>> round(min_detectable_difference(d, clusters=np.repeat([0, 1], 10)), 3)   # 2.8016 * 0.3536 / sqrt(2)
    0.7
    """
    d = np.asarray(differences, float)
    if len(d) < 2:
        return None
    z = NormalDist().inv_cdf(1 - alpha / 2) + NormalDist().inv_cdf(power)
    codes = np.unique(np.asarray(clusters), return_inverse=True)[1] if clusters is not None else np.zeros(len(d), int)
    k = int(codes.max()) + 1
    if k == 1:
        var = float(d.var(ddof=1)) / len(d)
    else:
        size = np.bincount(codes)
        means = np.bincount(codes, d) / size
        within = float(((d - means[codes]) ** 2).sum()) / (len(d) - k) if len(d) > k else 0.0
        between = max(0.0, float(means.var(ddof=1)) - within / (len(d) / k))
        var = within / len(d) + between / k
    return z * float(np.sqrt(var)) if var > 0 else z * 1.0 / len(d)


def seed_spread(differences, seeds) -> dict:
    """``{"seeds", "by_seed", "seed_sd"}`` of paired differences: how many training seeds they come from, the mean
    difference within each (keys ``str(seed)``) and the standard deviation (``ddof=1``) of those means, the
    between-seed spread (None with one seed).

    >>> seed_spread([1, 0, 0, 0, 1, 1], [0, 0, 1, 1, 2, 2])
    {'seeds': 3, 'by_seed': {'0': 0.5, '1': 0.0, '2': 1.0}, 'seed_sd': 0.5}
    """
    d, seeds = np.asarray(differences, float), np.asarray(seeds)
    ids = np.unique(seeds)
    by_seed = {str(s.item()): float(d[seeds == s].mean()) for s in ids}
    sd = float(np.std(list(by_seed.values()), ddof=1)) if len(ids) > 1 else None
    return {"seeds": len(ids), "by_seed": by_seed, "seed_sd": sd}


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


def difference_stats(differences, seeds, strata=None, *, n_boot: int = 10000, seed: int = 0,
                     cluster: bool | None = None) -> dict:
    """The statistics of paired differences every study reports: ``difference`` (mean), its 95 % interval
    (``low``, ``high``) and which kind (``interval``), ``n_pairs``, the MDE at 80 % power for the design as run
    (``mde80``, :func:`min_detectable_difference`) and the between-seed spread (:func:`seed_spread`).

    ``cluster=None``: with more than one training seed in ``seeds``, the two-level bootstrap
    (:func:`cluster_bootstrap`: training seeds, then matched trials within them; ``interval="two-level"``),
    else the paired bootstrap over trials stratified by ``strata`` (``interval="trials"``).
    ``cluster=True`` clusters on ``strata`` whatever their number (two-level only with more than one);
    ``cluster=False`` keeps the trial-level interval."""
    from dsd_bench.metrics.stats import paired_bootstrap

    d, seeds = np.asarray(differences, float), np.asarray(seeds)
    strata = seeds if strata is None else np.asarray(strata)
    spread = seed_spread(d, seeds)
    groups = strata if cluster else seeds
    two_level = len(np.unique(groups)) > 1 and cluster is not False
    if two_level or cluster:
        mean, low, high = cluster_bootstrap(d, groups, n_boot=n_boot, seed=seed)
    else:
        res = paired_bootstrap(np.zeros(len(d)), d, strata, n_boot=n_boot, seed=seed)
        mean, low, high = res.difference, res.low, res.high
    return {"difference": mean, "low": low, "high": high, "n_pairs": len(d),
            "mde80": min_detectable_difference(d, clusters=groups if two_level else None),
            "interval": "two-level" if two_level else "trials", **spread}


def paired_rows(records: dict, pairs, metric: str = "success", *, n_boot: int = 10000, seed: int = 0,
                stratify=lambda seed, key: key[0], cluster: bool | None = None, by_stratum: bool = False) -> list[dict]:
    """One row per ``(b, a)`` in ``pairs``: ``b - a`` over matched trials with :func:`difference_stats` (interval,
    MDE for the design as run, the between-seed spread), and for ``metric="success"`` the exact McNemar p-value
    over the pooled trials, Holm-adjusted over the rows (``p_holm``), and the discordant counts.

    The interval (``cluster=None``, the default): the two-level bootstrap over training seeds, then matched trials
    within them, when the pairs come from more than one training seed; with one seed, the paired bootstrap
    stratified by ``stratify(train seed, (task, episode))`` (default the task). ``cluster=True`` clusters on the
    strata (pass ``stratify`` = the seed), ``cluster=False`` keeps the stratified trial-level interval.
    ``by_stratum=True`` adds ``row["by_stratum"]``, the mean difference within each stratum."""
    from dsd_bench.metrics.stats import holm, mcnemar_exact

    rows = []
    for b, a in pairs:
        if b not in records or a not in records:
            continue
        va, vb, strata, seeds = _matched(records, a, b, metric, stratify)
        if len(va) == 0:
            continue
        row = {"b": b, "a": a, "metric": metric,
               **difference_stats(vb - va, seeds, strata, n_boot=n_boot, seed=seed, cluster=cluster)}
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


#: The keys of a comparison row that are differences (scaled together by :func:`scaled`).
DIFFERENCE_KEYS = ("difference", "low", "high", "mde80", "seed_sd")


def scaled(row: dict, factor: float) -> dict:
    """A comparison row with every difference (:data:`DIFFERENCE_KEYS`, ``by_seed``) times ``factor`` (100: points).

    >>> scaled({"difference": 0.5, "mde80": None, "seed_sd": 0.25, "by_seed": {"0": 0.5}, "n_pairs": 4}, 100)
    {'difference': 50.0, 'mde80': None, 'seed_sd': 25.0, 'by_seed': {'0': 50.0}, 'n_pairs': 4}
    """
    out = {k: (None if v is None else factor * v) if k in DIFFERENCE_KEYS else v for k, v in row.items()}
    if "by_seed" in row:
        out["by_seed"] = {s: factor * v for s, v in row["by_seed"].items()}
    return out


#: What the design columns of a comparison table mean (every study's page prints it once).
DESIGN_NOTE = ("95 % interval: with more than one training seed, the two-level paired bootstrap (resample the training "
               "seeds, then the matched trials within each drawn seed; 10,000 replicates), a claim about the method "
               "rather than about one training run; with one training seed, the paired bootstrap over its trials "
               "(said in the table). Seed SD: the standard deviation between training seeds of the per-seed mean "
               "differences. MDE: the smallest true difference this design (seeds x trials) detects with 80 % power "
               "at the two-sided 5 % level, (z_0.975 + z_0.8) x SE, with SE^2 = s_w^2 / N + s_b^2 / S for N pairs "
               "over S seeds (s_w^2 the pooled within-seed variance of the paired differences, s_b^2 = max(0, "
               "seed SD^2 - s_w^2 / (N / S)) the between-seed variance) and SE = sd / sqrt(N) with one seed. "
               "With few seeds (3) the between-seed spread is itself poorly known, and the interval and the MDE "
               "(normal z, not Student's t with S - 1 degrees of freedom) are on the optimistic side. "
               "p: exact McNemar over the pooled matched trials (a trial-level test: it does not carry the "
               "between-seed spread, which the interval does).")


def design_cells(row: dict, digits: int = 1) -> tuple[str, str, str]:
    """``(design, seed SD, MDE)`` table cells of a comparison row: ``"3 x 500 (two-level)"`` (seeds x matched trials
    per seed; ``"3 seeds, 1499 pairs"`` when the seeds differ in trials) or ``"one training seed x 500"`` (a row
    without ``seeds``, written before them, has one), the between-seed SD and the MDE (``-`` where undefined).

    >>> design_cells({"seeds": 3, "n_pairs": 1500, "interval": "two-level", "seed_sd": 2.04, "mde80": 6.1})
    ('3 x 500 (two-level)', '2.0', '6.1')
    >>> design_cells({"seeds": 1, "n_pairs": 500, "interval": "trials", "seed_sd": None, "mde80": 5.0})
    ('one training seed x 500', '-', '5.0')
    """
    seeds, n = row.get("seeds", 1), row["n_pairs"]
    if seeds == 1:
        design = f"one training seed x {n}"
    else:
        design = f"{seeds} x {n // seeds}" if n % seeds == 0 else f"{seeds} seeds, {n} pairs"
        design += f" ({row.get('interval')})"
    fmt = lambda x: "-" if x is None else f"{x:.{digits}f}"  # noqa: E731
    return design, fmt(row.get("seed_sd")), fmt(row.get("mde80"))


def parse_method(method: str) -> tuple[str, dict]:
    """``(codec, training overrides)`` of a method name ``CODEC[/field=value ...]`` (fields :data:`METHOD_OPTIONS`).

    >>> parse_method("DSD-BIN/w_min=1/pad=zero")
    ('DSD-BIN', {'w_min': 1.0, 'pad': 'zero'})
    >>> parse_method("BEAST/degree=2")
    ('BEAST', {'degree': 2})
    """
    from dsd_bench.codecs import CODEC_NAMES, is_codec_name
    from dsd_bench.errors import UnknownNameError

    codec, *opts = str(method).split("/")
    if not is_codec_name(codec):
        raise UnknownNameError(f"method {method!r}: codec: expected one of {CODEC_NAMES} (raw ones optionally "
                               f"with bounds, e.g. BIN[minmax]), received {codec!r}")
    overrides = {}
    for opt in opts:
        key, sep, value = opt.partition("=")
        if not sep or key not in METHOD_OPTIONS:
            raise UnknownNameError(f"method {method!r}: expected options field=value with field in "
                                   f"{sorted(METHOD_OPTIONS)}, received {opt!r}")
        overrides[key] = METHOD_OPTIONS[key](value)
    return codec, overrides


def baseline_of(method: str) -> str | None:
    """The protocol-default method a variant is compared with (None for a default method).

    >>> baseline_of("BIN/pad=zero"), baseline_of("BIN[minmax]"), baseline_of("BIN")
    ('BIN', 'BIN', None)
    >>> baseline_of("DSD-BEAST[hold,fitdir]/degree=2")   # a training variant: the same codec, default training
    'DSD-BEAST[hold,fitdir]'
    """
    codec, overrides = parse_method(method)
    base = codec.split("[")[0]
    return codec if overrides else None if base == codec else base


def raw_counterpart(method: str) -> str | None:
    """The raw-codec method with the same options as a DSD method (None for a raw one).

    >>> raw_counterpart("DSD-BIN/pad=zero"), raw_counterpart("BIN"), raw_counterpart("DSD-BEAST[hold,fitdir]")
    ('BIN/pad=zero', None, 'BEAST')
    """
    codec, _ = parse_method(method)
    raw = RAW_OF.get(codec.split("[")[0])   # a DSD codec's options (DSD-BEAST[hold]) have the same raw rival
    return None if raw is None else "/".join([raw] + method.split("/")[1:])


def raw_rivals(method: str, methods) -> list[str]:
    """Every raw method a DSD method is compared with: its raw counterpart and, for a method with the protocol's
    default options, each raw-bounds variant of that counterpart in ``methods`` (e.g. ``BIN[minmax]``).

    >>> raw_rivals("DSD-BIN", ["BIN", "BIN[minmax]", "DSD-BIN"]), raw_rivals("DSD-BIN/w_min=1", ["BIN"])
    (['BIN', 'BIN[minmax]'], [])
    """
    raw = raw_counterpart(method)
    if raw is None:
        return []
    out = [raw] if raw in methods else []
    if "/" not in method:
        out += [m for m in methods if m.startswith(raw + "[")]
    return out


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


def seed_protocol_lines(protocol: dict | None) -> list[str]:
    """The study page's section on what a training seed varies (``{"training_seed", "demo_seed", "fixed", "why"}``,
    the ``seed_protocol`` of a study.json; none for a study written before it).

    >>> seed_protocol_lines({"training_seed": "a", "demo_seed": "b", "fixed": "c", "why": "d"})[2:]
    ['* Training seed: a.', '* Demo seed: b.', '* Fixed across seeds: c.', '* Why: d.', '']
    """
    if not protocol:
        return []
    return ["## What a training seed varies", "", f"* Training seed: {protocol['training_seed']}.",
            f"* Demo seed: {protocol['demo_seed']}.", f"* Fixed across seeds: {protocol['fixed']}.",
            f"* Why: {protocol['why']}.", ""]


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
