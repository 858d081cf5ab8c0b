"""dsd_bench.demos.mixture: the oxe5 heterogeneous mixture (conventions, statistics, determinism, CLI, errors)."""

from __future__ import annotations

import json
from pathlib import Path
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dsd_bench.actions import DatasetStatistics  # noqa: E402
from dsd_bench.demos.lighttrack import DatasetExistsError  # noqa: E402
from dsd_bench.demos.mixture import (OXE5, dataset_id, generate_mixture, get_dataset, load_mixture_actions,  # noqa: E402
                                     mixture_chunks, rollout_mixture)
from dsd_bench.errors import UnknownNameError  # noqa: E402


@pytest.fixture(scope="module")
def mixture(tmp_path_factory):
    out = tmp_path_factory.mktemp("mix")
    return out, generate_mixture(out, episodes=3, seed=0)


def test_design_differs_as_in_the_paper():
    arms = {d.arm for d in OXE5}
    assert arms == {"widowx", "ur5", "franka"} and len(OXE5) == 5
    assert len({d.control_hz for d in OXE5}) >= 4
    assert {d.translation_unit for d in OXE5} >= {1.0, 100.0, 20.0}
    assert len({tuple(d.speed_range) for d in OXE5}) == 5
    tasks = [set(d.tasks) for d in OXE5]
    assert all(tasks[0] & t for t in tasks[1:4]) and any(t - tasks[0] for t in tasks)  # overlap, not identity


@pytest.mark.parametrize("spec", OXE5, ids=lambda d: d.name)
def test_stored_round_trip(spec):
    raw = np.array([[0.01, -0.02, 0.005, 0.1, 0.0, -0.2, -1.0], [0, 0, 0, 0, 0, 0, 1.0]])
    np.testing.assert_allclose(spec.to_physical(spec.to_stored(raw)), raw, atol=1e-12)
    assert spec.to_stored(raw)[0, 0] == pytest.approx(0.01 * spec.translation_unit)
    assert spec.scale_factor == pytest.approx((1 / spec.translation_unit, 1 / spec.rotation_unit))


def test_bridge_v2_gripper_convention():
    b = get_dataset("bridge")
    assert b.to_stored(np.array([0, 0, 0, 0, 0, 0, -1.0]))[6] == 1.0  # open = 1


def test_generated_datasets_and_statistics(mixture):
    out, result = mixture
    assert set(result) == {d.name for d in OXE5}
    assert json.loads((out / "mixture.json").read_text())["datasets"] == [d.name for d in OXE5]
    q99 = {}
    for spec in OXE5:
        path, kept, tried = result[spec.name]
        assert path.name == dataset_id(spec) and 1 <= kept <= tried == 3
        stats = DatasetStatistics.from_json(path / "dataset_statistics.json", name=spec.name)
        assert stats.dsd_scale["factor"] == pytest.approx(list(spec.scale_factor))
        q99[spec.name] = np.asarray(stats.action["q99"])
        # the DSD translation scale statistics are in metres whatever the stored unit
        assert 0.001 < stats.dsd_scale["q99"][0] < 0.06
    # stored percentiles differ by the stored units: taco stores cm, viola 1/0.05 units
    assert q99["taco_play"][1] > 10 * q99["stanford_hydra"][1]
    assert q99["viola"][1] > 2 * q99["stanford_hydra"][1]
    phys = {n: np.percentile(np.abs(np.concatenate(a)[:, :3]), 99) for n, a in load_mixture_actions(out).items()}
    # physical per-step motion differs by control rate and operator speed: bridge (5 Hz, fast) >> viola (20 Hz)
    assert phys["bridge"] > 3 * phys["viola"]
    assert len({round(float(v), 4) for v in phys.values()}) == 5


def test_rollout_deterministic():
    spec = get_dataset("stanford_hydra")
    a = rollout_mixture(spec, "push_block", np.random.default_rng([0, 2, 0]))
    b = rollout_mixture(spec, "push_block", np.random.default_rng([0, 2, 0]))
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] and a[3] == b[3]


def test_chunks_and_cli(mixture, tmp_path):
    from dsd_bench.cli import main

    out, _ = mixture
    chunks = mixture_chunks(load_mixture_actions(out), chunk_len=10)
    assert all(c.shape[1:] == (10, 7) for c in chunks.values())
    assert main(["analyze", "--mixture", str(out), "--chunk-len", "10", "--codecs", "BIN", "DSD-BIN",
                 "--out", str(tmp_path / "an")]) == 0
    report = json.loads((tmp_path / "an" / "analysis.json").read_text())
    assert len(report["pairs"]) == 10 and "bridge|viola" in report["pairs"]
    row = {r["codec"]: r for r in report["pairs"]["bridge|viola"]}
    assert row["DSD-BIN"]["cross_dataset_agreement"] > row["BIN"]["cross_dataset_agreement"]


def test_cli_demos_mixture(tmp_path, capsys):
    from dsd_bench.cli import main

    assert main(["demos", "--mixture", "oxe5", "--episodes", "1", "--out", str(tmp_path)]) == 0
    assert "taco_play" in capsys.readouterr().out
    assert main(["demos", "--mixture", "oxe5", "--episodes", "1", "--out", str(tmp_path)]) == 2  # exists


def test_errors(tmp_path):
    with pytest.raises(UnknownNameError, match="mixture"):
        generate_mixture(tmp_path, "oxe99")
    with pytest.raises(UnknownNameError, match="datasets"):
        generate_mixture(tmp_path, datasets=["bridge", "rt1"])
    with pytest.raises(UnknownNameError, match="dataset"):
        get_dataset("rt1")
    with pytest.raises(UnknownNameError, match="mixture.json"):
        load_mixture_actions(tmp_path)
    with pytest.raises(UnknownNameError, match="chunk length"):
        mixture_chunks({"a": [np.zeros((3, 7))]}, chunk_len=10)
    generate_mixture(tmp_path, episodes=1, datasets=["stanford_hydra"])
    with pytest.raises(DatasetExistsError, match="exists"):
        generate_mixture(tmp_path, episodes=1, datasets=["stanford_hydra"])


def test_relative_output_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = generate_mixture("rel/mix", episodes=1, datasets=["bridge"])
    assert result["bridge"][0] == Path("rel/mix/bridge-v0") and (tmp_path / "rel/mix/bridge-v0/data").is_dir()
    assert len(load_mixture_actions("rel/mix")["bridge"]) == result["bridge"][1]
