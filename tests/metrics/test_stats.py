import math

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench.errors import NonFiniteError, ShapeError
from dsd_bench.metrics import stats
from dsd_bench.metrics.stats import StatsError, holm, mcnemar_exact, paired_bootstrap, wilson_interval

# ----------------------------------------------------------------------------- Wilson


def test_wilson_hand_computed():
    # 8/10 at z = 1.959964: centre (0.8 + z^2/20) / (1 + z^2/10) = 0.71674, half-width 0.22658
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4901625, abs=1e-6)
    assert high == pytest.approx(0.9433178, abs=1e-6)
    # 1/2 is symmetric about 1/2
    low, high = wilson_interval(1, 2)
    assert low + high == pytest.approx(1.0)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.99])
def test_wilson_matches_scipy(confidence):
    for n in (1, 2, 7, 30, 75, 500):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
            low, high = wilson_interval(k, n, confidence)
            assert (low, high) == pytest.approx((ci.low, ci.high), abs=1e-12), (k, n)


def test_wilson_is_vectorized():
    k, n = np.array([0, 3, 10]), np.array([10, 10, 10])
    low, high = wilson_interval(k, n)
    assert low.shape == high.shape == (3,)
    for i in range(3):
        assert (low[i], high[i]) == pytest.approx(wilson_interval(int(k[i]), int(n[i])))


@pytest.mark.parametrize("args, match", [
    ((3, 0), "n >= 1"),
    ((4, 3), "successes <= n"),
    ((-1, 3), "0 <= successes"),
    ((1.5, 3), "must be integers"),
    ((1, 3, 1.0), r"confidence must lie in \(0, 1\)"),
    ((1, 3, 0.0), r"confidence must lie in \(0, 1\)"),
])
def test_wilson_errors(args, match):
    with pytest.raises(StatsError, match=match):
        wilson_interval(*args)


# ----------------------------------------------------------------------------- McNemar


def test_mcnemar_hand_computed():
    # 3 pairs where only a succeeds, 1 where only b does, 2 concordant:
    # p = 2 * P[X <= 1], X ~ Bin(4, 1/2) = 2 * (1 + 4) / 16
    a = [1, 1, 1, 0, 1, 0]
    b = [0, 0, 0, 1, 1, 0]
    assert mcnemar_exact(a, b) == 0.625
    assert mcnemar_exact(b, a) == 0.625
    assert mcnemar_exact([1, 0], [0, 1]) == 1.0  # balanced discordance
    assert mcnemar_exact([True, False], [True, False]) == 1.0  # none discordant


def test_mcnemar_matches_scipy_binomtest():
    rng = np.random.default_rng(7)
    for n, p_a, p_b in [(10, 0.5, 0.5), (75, 0.3, 0.6), (300, 0.33, 0.43), (40, 0.9, 0.2)]:
        a = rng.random(n) < p_a
        b = rng.random(n) < p_b
        n01, n10 = int(np.sum(~a & b)), int(np.sum(a & ~b))
        want = binomtest(min(n01, n10), n01 + n10, 0.5).pvalue
        assert mcnemar_exact(a, b) == pytest.approx(want, rel=1e-10)


def test_mcnemar_errors():
    with pytest.raises(ShapeError, match="one length"):
        mcnemar_exact([1, 0], [1])
    with pytest.raises(ShapeError, match="non-empty"):
        mcnemar_exact([], [])
    with pytest.raises(StatsError, match=r"a_success must hold booleans or 0/1, received values \[0, 2\]"):
        mcnemar_exact([0, 2], [1, 1])


# ----------------------------------------------------------------------------- Holm


def test_holm_hand_computed():
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4*0.005, 3*0.01, 2*0.03, max(1*0.04, 0.06)
    adjusted = holm([0.01, 0.04, 0.03, 0.005])
    assert adjusted == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.6]).tolist() == [1.0, 1.0]  # capped at 1
    assert holm([]).tolist() == []


def test_holm_is_monotone_in_sorted_order():
    p = np.random.default_rng(1).random(20) ** 3
    adj = holm(p)
    order = np.argsort(p)
    assert np.all(np.diff(adj[order]) >= 0)
    assert np.all(adj >= p)


def test_holm_errors():
    with pytest.raises(StatsError, match=r"p-values must lie in \[0, 1\]"):
        holm([0.1, 1.2])
    with pytest.raises(ShapeError, match="1-D"):
        holm([[0.1]])


# ----------------------------------------------------------------------------- bootstrap


def _synthetic(seed=0, n_per_task=100, shift=0.5):
    rng = np.random.default_rng(seed)
    strata = np.repeat(["spoon", "carrot", "stack", "eggplant"], n_per_task)
    task_effect = np.repeat([0.0, 1.0, -1.0, 2.0], n_per_task)
    a = task_effect + rng.normal(0, 1, strata.size)
    b = a + shift + rng.normal(0, 0.5, strata.size)
    return a, b, strata


def test_bootstrap_contains_true_difference_and_excludes_zero():
    a, b, strata = _synthetic()
    res = paired_bootstrap(a, b, strata, n_boot=4000, seed=3)
    assert res.low < 0.5 < res.high
    assert res.low > 0  # the shift is ~20 standard errors from 0
    assert res.difference == pytest.approx(np.mean(b - a))
    assert res.n_pairs == 400 and res.n_boot == 4000 and res.confidence == 0.95
    assert set(res.as_dict()) == {"difference", "low", "high", "n_pairs", "n_boot", "confidence"}


def test_bootstrap_sign_is_b_minus_a():
    a, b, strata = _synthetic()
    forward = paired_bootstrap(a, b, strata, n_boot=500)
    backward = paired_bootstrap(b, a, strata, n_boot=500)
    assert backward.difference == pytest.approx(-forward.difference)
    assert (backward.low, backward.high) == pytest.approx((-forward.high, -forward.low))


def test_bootstrap_reproducible_with_seed():
    a, b, strata = _synthetic()
    r1 = paired_bootstrap(a, b, strata, n_boot=300, seed=11)
    r2 = paired_bootstrap(a, b, strata, n_boot=300, seed=11)
    r3 = paired_bootstrap(a, b, strata, n_boot=300, seed=12)
    assert r1 == r2
    assert (r1.low, r1.high) != (r3.low, r3.high)


def test_bootstrap_resamples_within_strata():
    # the difference is constant within each task: a stratified resample keeps every
    # task's share, so every replicate mean is exactly the overall mean
    a = np.zeros(12)
    b = np.array([0.0] * 4 + [1.0] * 8)
    strata = np.array(["x"] * 4 + ["y"] * 8)
    res = paired_bootstrap(a, b, strata, n_boot=200, seed=0)
    assert res.low == pytest.approx(2 / 3) and res.high == pytest.approx(2 / 3)


def _percentile(sorted_values, q):
    """Linear-interpolation percentile of a sorted list (numpy's default method)."""
    pos = q * (len(sorted_values) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (pos - lo) * (sorted_values[hi] - sorted_values[lo])


def test_bootstrap_equals_brute_force_loop():
    a = [0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0]
    b = [1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0]
    strata = ["t2", "t1", "t2", "t1", "t1", "t3", "t2", "t3", "t1"]
    n_boot, seed = 7, 5
    # the documented draw scheme: pairs sorted stably by stratum, one uniform per position
    order = sorted(range(len(a)), key=lambda i: strata[i])
    u = np.random.default_rng(seed).random((n_boot, len(a)))
    means = []
    for r in range(n_boot):
        total = 0.0
        for j, i in enumerate(order):
            members = [k for k in order if strata[k] == strata[i]]
            pick = members[int(u[r, j] * len(members))]
            total += b[pick] - a[pick]
        means.append(total / len(a))
    means.sort()
    res = paired_bootstrap(a, b, strata, n_boot=n_boot, seed=seed, confidence=0.9)
    assert res.low == pytest.approx(_percentile(means, 0.05), abs=1e-12)
    assert res.high == pytest.approx(_percentile(means, 0.95), abs=1e-12)


def test_bootstrap_block_size_does_not_change_result(monkeypatch):
    a, b, strata = _synthetic(n_per_task=10)
    whole = paired_bootstrap(a, b, strata, n_boot=250, seed=2)
    monkeypatch.setattr(stats, "_BLOCK", 97)  # 2 replicates per block
    assert paired_bootstrap(a, b, strata, n_boot=250, seed=2) == whole


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(a=[1.0, 2.0], b=[1.0], strata=["x", "x"]), ShapeError, "one length"),
    (dict(a=[], b=[], strata=[]), ShapeError, "non-empty"),
    (dict(a=[1.0, np.nan], b=[1.0, 1.0], strata=["x", "x"]), NonFiniteError, "must be finite"),
    (dict(a=[1.0, 2.0], b=[1.0, 1.0], strata=["x"]), ShapeError, "one label per pair"),
    (dict(a=[1.0], b=[1.0], strata=["x"], n_boot=0), StatsError, "n_boot must be a positive integer"),
    (dict(a=[1.0], b=[1.0], strata=["x"], n_boot=2.5), StatsError, "n_boot must be a positive integer"),
    (dict(a=[1.0], b=[1.0], strata=["x"], confidence=95), StatsError, "confidence"),
])
def test_bootstrap_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        paired_bootstrap(**kwargs)
