"""Normalizers against OpenVLA's BOUNDS_Q99 formula written out by hand, and their inverses."""

import numpy as np
import pytest

from dsd_bench.actions import ActionLayout, DatasetStatistics, PercentileNormalizer, ScaleNormalizer, raw_to_dsd
from dsd_bench.actions.normalizers import check_bounds
from dsd_bench.errors import (ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError, StatisticsError,
                              UnknownNameError)


def openvla_bounds_q99(x, q01, q99, mask, vmin, vmax):
    """OpenVLA's normalize_action_and_proprio (BOUNDS_Q99), transcribed from its documented formula."""
    y = np.where(mask, np.clip(2 * (x - q01) / (q99 - q01 + 1e-8) - 1, -1, 1), x)
    return np.where(vmin == vmax, 0.0, y)


def test_percentile_matches_openvla_formula():
    rng = np.random.default_rng(0)
    actions = rng.normal(0, [0.01, 0.02, 0.03, 0.1, 0.1, 0.1, 0.5], (2000, 7))
    actions[:, 5] = 0.25  # a constant channel (min == max)
    stats = DatasetStatistics.from_actions(actions, name="toy")
    norm = PercentileNormalizer.from_statistics(stats)
    a = stats.action
    expected = openvla_bounds_q99(actions, np.array(a["q01"]), np.array(a["q99"]), np.array(a["mask"]),
                                  np.array(a["min"]), np.array(a["max"]))
    np.testing.assert_allclose(norm.normalize(actions), expected, atol=1e-15)
    assert np.all(norm.normalize(actions)[:, 5] == 0)
    np.testing.assert_array_equal(norm.normalize(actions)[:, 6], actions[:, 6])  # gripper masked out


def test_percentile_inverse_is_exact_inside_bounds():
    norm = PercentileNormalizer(low=[-0.02, 0.0, 5.0], high=[0.02, 1.0, 5.0], constant=[False, False, True])
    x = np.array([[-0.02, 0.0, 5.0], [0.013, 0.25, 5.0], [0.02, 1.0, 5.0]])
    np.testing.assert_allclose(norm.denormalize(norm.normalize(x)), x, atol=1e-17, rtol=1e-15)
    # outside the bounds it clips; +1 maps back to q99 + 1e-8 (the same epsilon as the forward map)
    np.testing.assert_allclose(norm.denormalize(norm.normalize([[0.5, -3.0, 5.0]])), [[0.02 + 1e-8, 0.0, 5.0]], atol=1e-15)


def test_percentile_keeps_float32():
    norm = PercentileNormalizer(low=[0, 0], high=[1, 2])
    assert norm.normalize(np.ones((3, 2), np.float32)).dtype == np.float32


def test_scale_normalizer_touches_only_scales_and_uses_factors():
    n = ScaleNormalizer(high=[0.04, 0.4], factors={"cm": 0.01, "m": 1.0})
    stored_cm = raw_to_dsd(np.array([3.0, 0.0, 4.0, 0.1, 0.0, 0.0, 1.0]))  # 5 cm stored in cm; rotation unscaled below
    phys = raw_to_dsd(np.array([0.03, 0.0, 0.04, 0.1, 0.0, 0.0, 1.0]))
    y_cm = n.normalize(stored_cm, dataset="cm")
    assert y_cm[0] == 1.0  # 0.05 m clips at the 0.04 m bound
    np.testing.assert_array_equal(y_cm[2:], stored_cm[2:])  # gripper and directions untouched
    y = n.normalize(phys, dataset="m")
    np.testing.assert_allclose(y[:2], [2 * 0.05 / 0.04 - 1 if 0.05 < 0.04 else 1.0, 2 * 0.1 / 0.4 - 1])
    inside = raw_to_dsd(np.array([0.01, 0.0, 0.0, 0.0, 0.2, 0.0, -1.0]))
    for ds in ["m", None]:
        np.testing.assert_allclose(n.denormalize(n.normalize(inside, ds), ds), inside, atol=1e-16)
    inside_cm = inside.copy()
    inside_cm[0] *= 100
    back = n.denormalize(n.normalize(inside_cm, "cm"), "cm")
    np.testing.assert_allclose(back, inside_cm, rtol=1e-14)


def test_scale_normalizer_shared_bounds_from_statistics():
    rng = np.random.default_rng(1)
    a = rng.normal(0, 0.01, (1000, 7))
    b = rng.normal(0, 0.5, (1000, 7))  # stored in cm-like units
    sa = DatasetStatistics.from_actions(a, name="a")
    sb = DatasetStatistics.from_actions(b, name="b", scale_factor=[0.01, 1.0])
    n = ScaleNormalizer.from_statistics([sa, sb])
    q_a = np.quantile(raw_to_dsd(a)[:, :2], 0.99, axis=0)
    q_b = np.quantile(raw_to_dsd(b)[:, :2] * [0.01, 1.0], 0.99, axis=0)
    np.testing.assert_allclose(n.high, np.maximum(q_a, q_b))
    np.testing.assert_allclose(n.factors["b"], [0.01, 1.0])


def test_two_arm_scale_normalizer_round_trip():
    layout = ActionLayout(arms=2)
    n = ScaleNormalizer(high=[0.05, 0.5, 0.05, 0.5], layout=layout)
    dsd = raw_to_dsd(np.random.default_rng(2).normal(0, 0.01, (10, 14)), layout)
    np.testing.assert_allclose(n.denormalize(n.normalize(dsd)), dsd, atol=1e-16)
    assert ScaleNormalizer.from_dict(n.to_dict()).to_dict() == n.to_dict()


def test_percentile_dict_round_trip():
    n = PercentileNormalizer(low=[0, 1], high=[2, 3], mask=[True, False])
    assert PercentileNormalizer.from_dict(n.to_dict()).to_dict() == n.to_dict()


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: PercentileNormalizer(low=[0, 0], high=[1]), r"high: expected shape \(2,\), received shape \(1,\)"),
        (lambda: PercentileNormalizer(low=[0, 2], high=[1, 1]), r"high: expected high >= low in every channel, received high < low at \[1\]"),
        (lambda: PercentileNormalizer(low=[0, np.nan], high=[1, 1]), r"low: expected finite values"),
        (lambda: PercentileNormalizer(low=[0, 0], high=[1, 1], mask=[True]), r"mask: expected shape \(2,\)"),
        (lambda: ScaleNormalizer(high=[0.1]), r"high: expected shape \(2,\), received shape \(1,\)"),
        (lambda: ScaleNormalizer(high=[0.1, 0.0]), r"high: expected high > low for every scale channel, received high <= low at \[1\]"),
        (lambda: ScaleNormalizer(high=[0.1, 0.2], factors={"x": -1}), r"factors\['x'\]: expected positive finite factors"),
    ],
)
def test_bad_parameters_raise(make, match):
    with pytest.raises(StatisticsError, match=match):
        make()


def test_bad_inputs_raise():
    n = PercentileNormalizer(low=np.zeros(7), high=np.ones(7))
    with pytest.raises(ShapeError, match=r"actions: expected an array shaped \(\.\.\., 7\) \(the dimension of these statistics\), received shape \(4\,\)"):
        n.normalize(np.zeros(4))
    with pytest.raises(NonFiniteError, match="normalized: expected finite values"):
        n.denormalize([np.nan] * 7)
    s = ScaleNormalizer(high=[0.1, 0.2], factors={"bridge": 1.0})
    with pytest.raises(UnknownNameError, match=r"dataset: expected one of \['bridge'\], received 'viola'"):
        s.normalize(np.zeros(9) + [0, 0, 0, 0, 0, 1, 0, 0, 1], dataset="viola")
    with pytest.raises(ShapeError, match=r"dsd: expected an array shaped \(\.\.\., 9\)"):
        s.normalize(np.zeros(7))


def test_percentile_bounds_from_statistics():
    rng = np.random.default_rng(3)
    actions = rng.standard_t(2, (5000, 7))   # heavy tails: every choice of bounds differs
    stats = DatasetStatistics.from_actions(actions, name="toy", quantiles=(0.001, 0.999, 0.05))
    default = PercentileNormalizer.from_statistics(stats)
    np.testing.assert_array_equal(default.low, np.quantile(actions, 0.01, axis=0))
    np.testing.assert_array_equal(default.to_dict()["high"],
                                  PercentileNormalizer.from_statistics(stats, (0.01, 0.99)).to_dict()["high"])
    minmax = PercentileNormalizer.from_statistics(stats, (0, 1))
    np.testing.assert_array_equal(minmax.low, actions.min(0))
    np.testing.assert_array_equal(minmax.high, actions.max(0))
    y = minmax.normalize(actions)[:, :6]
    assert y.min() == -1 and y.max() < 1    # min/max clips nothing
    q = PercentileNormalizer.from_statistics(stats, (0.001, 0.999))
    np.testing.assert_array_equal(q.high, np.quantile(actions, 0.999, axis=0))
    assert stats.action["q0.05"] == np.quantile(actions, 0.05, axis=0).tolist()


def test_bad_bounds_raise():
    stats = DatasetStatistics.from_actions(np.random.default_rng(4).normal(size=(100, 7)), name="toy")
    with pytest.raises(StatisticsError, match=r"statistics 'toy': expected action quantiles \['q0.05', 'q0.95'\] "
                                              r"for bounds=\(0.05, 0.95\), missing \['q0.05', 'q0.95'\]"):
        PercentileNormalizer.from_statistics(stats, (0.05, 0.95))
    with pytest.raises(OutOfRangeError, match=r"bounds: expected quantile fractions 0 <= q_lo < q_hi <= 1, "
                                              r"received \(0.99, 0.01\)"):
        PercentileNormalizer.from_statistics(stats, (0.99, 0.01))
    with pytest.raises(ArgumentTypeError, match=r"bounds: expected a pair \(q_lo, q_hi\).*received 'minmax'"):
        check_bounds("minmax")
    with pytest.raises(OutOfRangeError, match=r"quantiles: expected fractions in \[0, 1\], received \(0.5, 2\)"):
        DatasetStatistics.from_actions(np.zeros((3, 7)), name="toy", quantiles=(0.5, 2))
