"""The statistics every study shares (dsd_bench.studies.common): the two-level bootstrap against an exact
enumeration, the between-seed SD and the design MDE against hand computation, the one-seed fallback."""

import itertools
from collections import Counter
from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import norm

from dsd_bench.metrics.stats import paired_bootstrap
from dsd_bench.studies.common import (cluster_bootstrap, design_cells, min_detectable_difference, paired_rows,
                                      scaled, seed_spread)

Z80 = norm.ppf(0.975) + norm.ppf(0.8)     # scipy's normal quantiles, independent of statistics.NormalDist


def _exact_two_level(groups) -> Counter:
    """The exact distribution of the two-level bootstrap mean: every ordered draw of the clusters with replacement,
    then every draw of each drawn cluster's trials with replacement (all equally likely), written out."""
    dist = Counter()
    s = len(groups)
    for picks in itertools.product(range(s), repeat=s):
        sums = Counter({0: Fraction(1)})
        for c in picks:
            for _ in groups[c]:                       # one draw per trial of the cluster
                step = Counter()
                for total, p in sums.items():
                    for x in groups[c]:
                        step[total + x] += p / len(groups[c])
                sums = step
        n = sum(len(groups[c]) for c in picks)
        for total, p in sums.items():
            dist[Fraction(total, n)] += p / s ** s
    return dist


def _quantile(dist: Counter, q: float) -> float:
    values = sorted(dist)
    cdf = np.cumsum([float(dist[v]) for v in values])
    return float(values[int(np.searchsorted(cdf, q))])


@pytest.mark.parametrize("confidence", [0.95, 0.5])
def test_two_level_bootstrap_quantiles_equal_the_exact_enumeration(confidence):
    groups = [[0, 0], [0, 1], [1, 1, 1]]     # unequal seeds; every quantile asked lies >= 0.012 inside a mass
    dist = _exact_two_level(groups)
    assert sum(dist.values()) == 1
    d = np.concatenate(groups).astype(float)
    mean, low, high = cluster_bootstrap(d, np.repeat([5, 7, 9], [2, 2, 3]), n_boot=100_000, seed=3,
                                        confidence=confidence)
    q = (1 - confidence) / 2
    assert mean == pytest.approx(d.mean())
    assert (low, high) == (_quantile(dist, q), _quantile(dist, 1 - q))


def _records(flags):
    return [{"task_id": e % 2, "episode": e, "success": bool(s)} for e, s in enumerate(flags)]


def test_several_seeds_give_the_two_level_interval_the_seed_sd_and_the_design_mde():
    # B always succeeds; A succeeds on 5, 10 and 0 of 10 trials: per-seed differences 0.5, 0 and 1
    recs = {"B": {s: _records([1] * 10) for s in (0, 1, 2)},
            "A": {0: _records([1, 0] * 5), 1: _records([1] * 10), 2: _records([0] * 10)}}
    (row,) = paired_rows(recs, [("B", "A")], n_boot=4000, seed=1)
    assert (row["interval"], row["seeds"], row["n_pairs"]) == ("two-level", 3, 30)
    assert row["by_seed"] == {"0": 0.5, "1": 0.0, "2": 1.0}
    assert row["seed_sd"] == pytest.approx(0.5)                  # sqrt(((0.5-0.5)^2 + 0.5^2 + 0.5^2) / 2)
    d = np.r_[[0, 1] * 5, [0] * 10, [1] * 10].astype(float)
    assert (row["low"], row["high"]) == cluster_bootstrap(d, np.repeat([0, 1, 2], 10), n_boot=4000, seed=1)[1:]
    # s_w^2 = 2.5 / 27, s_b^2 = 0.25 - s_w^2 / 10 > 0: SE^2 = s_w^2 / 30 + s_b^2 / 3 = 0.25 / 3
    assert row["mde80"] == pytest.approx(Z80 * np.sqrt(0.25 / 3))
    assert design_cells(scaled(row, 100)) == ("3 x 10 (two-level)", "50.0", f"{100 * Z80 * np.sqrt(0.25 / 3):.1f}")


def test_seeds_that_agree_leave_the_mde_to_the_trials():
    # every seed: differences 1, -1, 0, 0 (mean 0): no between-seed variance, SE^2 = s_w^2 / N
    d = np.tile([1.0, -1.0, 0.0, 0.0], 3)
    seeds = np.repeat([0, 1, 2], 4)
    s_w2 = sum(((d[seeds == s] - d[seeds == s].mean()) ** 2).sum() for s in range(3)) / (12 - 3)
    assert s_w2 == pytest.approx(6 / 9)
    assert min_detectable_difference(d, clusters=seeds) == pytest.approx(Z80 * np.sqrt(s_w2 / 12))
    assert seed_spread(d, seeds)["seed_sd"] == 0.0
    # a seed of one trial has no within-seed spread: the seeds' spread alone
    assert min_detectable_difference([0.0, 1.0], clusters=[0, 1]) == pytest.approx(Z80 * np.sqrt(0.5 / 2))
    assert min_detectable_difference([1.0]) is None
    assert min_detectable_difference(np.zeros(8), clusters=np.repeat([0, 1], 4)) == pytest.approx(Z80 / 8)


def test_one_seed_keeps_the_trial_level_interval_stratified_by_task():
    rng = np.random.default_rng(4)
    a, b = rng.random(40) < 0.4, rng.random(40) < 0.7
    recs = {"A": {3: _records(a)}, "B": {3: _records(b)}}
    (row,) = paired_rows(recs, [("B", "A")], n_boot=3000, seed=2)
    assert (row["interval"], row["seeds"], row["seed_sd"], row["by_seed"]) == ("trials", 1, None,
                                                                            {"3": float((b * 1.0 - a).mean())})
    res = paired_bootstrap(a * 1.0, b * 1.0, np.arange(40) % 2, n_boot=3000, seed=2)
    assert (row["low"], row["high"]) == (res.low, res.high)
    assert row["mde80"] == pytest.approx(Z80 * np.std(b * 1.0 - a, ddof=1) / np.sqrt(40))
    assert design_cells(row)[:2] == ("one training seed x 40", "-")
    # several seeds, cluster=False: the trial-level interval over the pooled trials, asked for
    recs = {"A": {0: _records(a[:20]), 1: _records(a[20:])}, "B": {0: _records(b[:20]), 1: _records(b[20:])}}
    (row,) = paired_rows(recs, [("B", "A")], n_boot=3000, seed=2, cluster=False)
    res = paired_bootstrap(a * 1.0, b * 1.0, np.arange(40) % 2, n_boot=3000, seed=2)
    assert (row["interval"], row["seeds"], row["low"], row["high"]) == ("trials", 2, res.low, res.high)


def test_clustering_on_the_seed_strata_with_one_seed_is_the_plain_trial_bootstrap():
    # the LightTrack and RL studies' call (stratify = the seed, cluster=True) with one seed: today's interval
    d = np.random.default_rng(5).normal(0.2, 1.0, 30)
    recs = {"A": {0: [{"task_id": 0, "episode": e, "dtw": 0.0} for e in range(30)]},
            "B": {0: [{"task_id": 0, "episode": e, "dtw": x} for e, x in enumerate(d)]}}
    (row,) = paired_rows(recs, [("B", "A")], "dtw", n_boot=2000, stratify=lambda s, k: s, cluster=True)
    assert row["interval"] == "trials" and (row["low"], row["high"]) == cluster_bootstrap(d, np.zeros(30),
                                                                                        n_boot=2000)[1:]


def test_design_cells_of_rows_written_before_seeds_and_of_unequal_seeds():
    assert design_cells({"n_pairs": 500, "mde80": 5.04}) == ("one training seed x 500", "-", "5.0")
    assert design_cells({"n_pairs": 1499, "seeds": 3, "interval": "two-level", "seed_sd": 1.0, "mde80": None},
                        digits=2) == ("3 seeds, 1499 pairs (two-level)", "1.00", "-")
