import json

import numpy as np
import pytest

from dsd_bench.actions import ActionLayout, DatasetStatistics, load_statistics, raw_to_dsd, save_statistics
from dsd_bench.errors import NonFiniteError, ShapeError, StatisticsError, UnknownNameError


def actions(seed=0, n=500):
    rng = np.random.default_rng(seed)
    a = rng.normal(0, 0.01, (n, 7))
    a[:, 6] = rng.choice([0.0, 1.0], n)
    return a


def test_statistics_values_match_numpy():
    a = actions()
    s = DatasetStatistics.from_actions(a.reshape(50, 10, 7), name="bridge", num_trajectories=50)
    np.testing.assert_allclose(s.action["q01"], np.quantile(a, 0.01, axis=0))
    np.testing.assert_allclose(s.action["q99"], np.quantile(a, 0.99, axis=0))
    np.testing.assert_allclose(s.action["mean"], a.mean(0))
    np.testing.assert_allclose(s.action["std"], a.std(0))
    assert s.action["mask"] == [True] * 6 + [False]
    assert s.num_transitions == 500 and s.num_trajectories == 50
    np.testing.assert_allclose(s.dsd_scale["q99"], np.quantile(raw_to_dsd(a)[:, :2], 0.99, axis=0))
    assert s.dsd_scale["names"] == ["s_pos", "s_ori"]


def test_json_round_trip_in_openvla_schema(tmp_path):
    s = DatasetStatistics.from_actions(actions(), name="bridge", scale_factor=[0.5, 1.0])
    path = tmp_path / "dataset_statistics.json"
    s.to_json(path)
    data = json.loads(path.read_text())
    assert set(data) == {"bridge"}
    assert set(data["bridge"]["action"]) == {"mean", "std", "max", "min", "q01", "q99", "mask"}
    assert data["bridge"]["num_transitions"] == 500
    back = DatasetStatistics.from_json(path)
    assert back.action == s.action and back.dsd_scale == s.dsd_scale and back.layout == s.layout


def test_several_datasets_in_one_file(tmp_path):
    path = tmp_path / "stats.json"
    a = DatasetStatistics.from_actions(actions(0), name="a")
    b = DatasetStatistics.from_actions(actions(1)[:, [0, 1, 2, 6]], name="b", layout=ActionLayout(rotation="none"))
    save_statistics(path, [a, b])
    loaded = load_statistics(path)
    assert sorted(loaded) == ["a", "b"]
    assert loaded["b"].layout == ActionLayout(rotation="none")
    assert DatasetStatistics.from_json(path, name="b").dim == 4
    with pytest.raises(UnknownNameError, match=r"holds \['a', 'b'\]; pass name= to choose one"):
        DatasetStatistics.from_json(path)
    with pytest.raises(UnknownNameError, match=r"name: expected one of \['a', 'b'\] .*received 'c'"):
        DatasetStatistics.from_json(path, name="c")


def test_upstream_openvla_file_without_dsd_block_loads(tmp_path):
    block = {"action": {k: [0.0] * 7 for k in ["mean", "std", "max", "min", "q01", "q99"]}, "num_transitions": 3}
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"bridge_orig": block}))
    s = DatasetStatistics.from_json(path)
    assert s.dsd_scale is None and s.action["mask"] == [True] * 7 and s.layout == ActionLayout()


def test_check_dim():
    s = DatasetStatistics.from_actions(actions(), name="x")
    s.check_dim(7)
    with pytest.raises(StatisticsError, match=r"statistics 'x': are for 7-D actions, but actions are 4-D"):
        s.check_dim(4)


def test_bad_inputs(tmp_path):
    with pytest.raises(ShapeError, match=r"actions: expected an array shaped \(\.\.\., 7\)"):
        DatasetStatistics.from_actions(np.zeros((5, 6)), name="x")
    with pytest.raises(NonFiniteError, match="actions: expected finite values"):
        DatasetStatistics.from_actions(np.full((5, 7), np.nan), name="x")
    with pytest.raises(StatisticsError, match=r"actions: expected at least one action, received shape \(0, 7\)"):
        DatasetStatistics.from_actions(np.zeros((0, 7)), name="x")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(StatisticsError, match="not valid JSON"):
        DatasetStatistics.from_json(bad)
    bad.write_text(json.dumps({"x": {"action": {"q01": [0, 0]}}}))
    with pytest.raises(StatisticsError, match=r"statistics 'x': action block lacks \['mean', 'std', 'max', 'min', 'q99'\]"):
        DatasetStatistics.from_json(bad)
    bad.write_text(json.dumps({"x": {"action": {k: [0.0] * (2 if k == "q99" else 7) for k in ["mean", "std", "max", "min", "q01", "q99"]}}}))
    with pytest.raises(StatisticsError, match=r"action.q99 has 2 entries, expected 7"):
        DatasetStatistics.from_json(bad)
