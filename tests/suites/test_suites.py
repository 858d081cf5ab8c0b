"""Suites as objects: the built-ins come from the ``dsd_bench.suites`` entry points (or in process from a source
checkout), a suite defined here is registered in process and through a real ``.dist-info`` on ``sys.path``, then
``dsd-bench run --policy scripted`` plays it and ``dsd-bench suites`` lists it; every error path."""

import dataclasses
import importlib
import json
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

from dsd_bench.cli import main
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.suites import suite as suites
from dsd_bench.suites.suite import (BUILTIN_SUITES, SUITE_GROUP, SUITES, DemoSource, Suite, get_suite, register_suite,
                                   suite_name_arg, suite_names, suite_origins)
from dsd_bench.provenance import source_fingerprint
from dsd_bench.registry import IN_PROCESS, RegistryError

ROOT = Path(__file__).resolve().parents[2]

PLUGIN = textwrap.dedent('''
    """A point mass moved by the translation of a 7-D delta-EEF action; success within 1 cm of the goal."""
    import gymnasium as gym
    import numpy as np

    from dsd_bench.suites.suite import Suite


    class PointMassEnv(gym.Env):
        def __init__(self, goal=(0.1, 0.0, 0.0), max_steps=40):
            self.goal, self.max_steps = np.asarray(goal, float), max_steps
            high = np.array([0.05] * 6 + [1.0])
            self.action_space = gym.spaces.Box(-high, high, dtype=np.float64)
            self.observation_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float64)

        def _obs(self):
            return np.concatenate([self.pos, self.goal])

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.pos, self.t = self.np_random.uniform(-0.05, 0.05, 3), 0
            return self._obs(), {}

        def step(self, action):
            self.pos = self.pos + np.clip(np.asarray(action, float)[:3], -0.05, 0.05)
            self.t += 1
            success = bool(np.linalg.norm(self.pos - self.goal) < 0.01)
            return self._obs(), float(success), success, self.t >= self.max_steps, {"success": success}


    class PointMassExpert:
        def reset(self, task):
            pass

        def act(self, obs):
            return np.concatenate([np.clip(obs[3:] - obs[:3], -0.02, 0.02), np.zeros(3), [-1.0]])


    SUITE = Suite(name="pointmass", env_id="DSDTest/PointMass-v0", tasks=("reach the goal",), task_kwargs=({},),
                  default_episodes=2, scripted="dsd_test_pointmass:PointMassExpert",
                  env_entry_point="dsd_test_pointmass:PointMassEnv", rl=False)
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """The point-mass suite as an installed distribution 'dsd-test-suites' 0.1 (entry point ``pointmass``)."""
    (tmp_path / "dsd_test_pointmass.py").write_text(PLUGIN)
    info = tmp_path / "dsd_test_suites-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dsd-test-suites\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{SUITE_GROUP}]\npointmass = dsd_test_pointmass:SUITE\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("dsd_test_pointmass", None)
    suites._REGISTRY._loaded.pop("pointmass", None)


def _records(out):
    return [json.loads(line) for line in (Path(out) / "episodes.jsonl").read_text().splitlines()]


def test_the_builtins_are_the_pyproject_entry_points_and_load_as_suites():
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][SUITE_GROUP]
    assert table == BUILTIN_SUITES
    assert set(BUILTIN_SUITES) <= set(suite_names()) and set(suite_names()) == set(SUITES)
    for name in BUILTIN_SUITES:
        s = get_suite(name)
        assert s.name == name and SUITES[name] is s and s.n_tasks == len(s.tasks) == len(s.task_kwargs)
        assert s.env_ids == (s.env_id,) and s.layout.raw_dim == 7
    assert get_suite("LightTrack") is get_suite("lighttrack")
    assert get_suite("oxe5").tasks == get_suite("bridge").tasks and get_suite("oxe5").demos.datasets is None
    assert {n for n in BUILTIN_SUITES if get_suite(n).demos is None} == {n for n in BUILTIN_SUITES
                                                                         if n.startswith("libero-real-")}


def test_a_source_checkout_without_metadata_registers_the_builtins_in_process(monkeypatch):
    import dsd_bench.registry

    monkeypatch.setattr(dsd_bench.registry, "entry_points", lambda group: [])
    monkeypatch.setattr(suites, "_REGISTRY", suites.Registry(SUITE_GROUP, "suite", check=suites._check_suite,
                                                             builtins=BUILTIN_SUITES))
    assert set(suite_names()) == set(BUILTIN_SUITES)
    assert suite_origins() == {name: f"{dsd_bench.registry.SOURCE_CHECKOUT} ({ref})"
                               for name, ref in BUILTIN_SUITES.items()}
    assert get_suite("bridge").name == "bridge"


def test_a_suite_registered_in_process_is_played_and_listed(plugin, tmp_path, capsys):
    mod = importlib.import_module("dsd_test_pointmass")
    local = dataclasses.replace(mod.SUITE, name="pointmass-local")
    register_suite("pointmass-local", local)
    try:
        assert get_suite("pointmass-local") is local and SUITES["pointmass-local"] is local
        assert main(["run", "--suite", "pointmass-local", "--policy", "scripted", "--episodes", "2", "--quiet",
                     "--out", str(tmp_path / "run")]) == 0
        recs = _records(tmp_path / "run")
        assert [r["success"] for r in recs] == [True, True] and {r["suite"] for r in recs} == {"pointmass-local"}
        capsys.readouterr()
        assert main(["suites", "--json"]) == 0
        rows = {r["suite"]: r for r in json.loads(capsys.readouterr().out)}
        assert rows["pointmass-local"] == {"suite": "pointmass-local", "env ids": "DSDTest/PointMass-v0",
                                           "tasks": "1", "demos": "-", "from": IN_PROCESS}
        assert rows["pointmass"]["from"] == "dsd-test-suites 0.1 (dsd_test_pointmass:SUITE)"
        assert rows["lighttrack"]["from"].startswith("dsd-bench ")
    finally:
        suites._REGISTRY.unregister("pointmass-local")


def test_a_suite_from_an_entry_point_is_played_in_a_fresh_process_with_workers(plugin, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "dsd_bench.cli"]
    out = tmp_path / "run"
    done = subprocess.run(cmd + ["run", "--suite", "pointmass", "--policy", "scripted", "--episodes", "2",
                                 "--workers", "2", "--quiet", "--out", str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert [r["success"] for r in _records(out)] == [True, True]
    listed = subprocess.run(cmd + ["suites"], env=env, capture_output=True, text=True, timeout=120)
    line = next(x for x in listed.stdout.splitlines() if x.startswith("| pointmass "))
    assert "DSDTest/PointMass-v0" in line and "dsd-test-suites 0.1 (dsd_test_pointmass:SUITE)" in line


def test_a_broken_plugin_is_listed_with_its_reason(plugin):
    from dsd_bench.cli.listings import suite_rows

    (plugin / "dsd_test_suites-0.1.dist-info" / "entry_points.txt").write_text(
        f"[{SUITE_GROUP}]\npointmass = dsd_test_pointmass:NOT_THERE\n")
    row = next(r for r in suite_rows() if r[0] == "pointmass")
    assert row[1].startswith("cannot be loaded: suite 'pointmass': its entry point 'dsd_test_pointmass:NOT_THERE'")


def test_registry_errors_name_what_was_received_and_expected(plugin):
    with pytest.raises(UnknownNameError, match=r"suite: expected one of \[.*'lighttrack'.*\], received 'nope'"):
        get_suite("nope")
    with pytest.raises(ArgumentTypeError, match=r"suite: expected a suite name \(str\), received int 3"):
        get_suite(3)
    with pytest.raises(ArgumentTypeError, match=r"suite 'x': expected a dsd_bench.suites.suite.Suite, received dict"):
        register_suite("x", {})
    with pytest.raises(ArgumentTypeError, match=r"suite 'x': expected a Suite named 'x', received one named 'lighttr"):
        register_suite("x", get_suite("lighttrack"))
    dup = dataclasses.replace(get_suite("lighttrack"), name="dup")
    register_suite("dup", dup)
    try:
        with pytest.raises(RegistryError, match=r"suite 'dup' is already registered .*; pass replace=True"):
            register_suite("dup", dup)
    finally:
        suites._REGISTRY.unregister("dup")
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match=r"unknown suite 'nope': expected one of \[.*'bridge'"):
        suite_name_arg("nope")


def _suite(**kw):
    return Suite(**{"name": "s", "env_id": "E-v0", "tasks": ("t",), "task_kwargs": ({},), "default_episodes": 1,
                    "scripted": "m:P", **kw})


@pytest.mark.parametrize("kw, error, match", [
    (dict(name=" s"), ArgumentTypeError, r"name: expected a non-empty string without surrounding spaces, "
                                         r"received ' s'"),
    (dict(env_id=""), ArgumentTypeError, r"suite 's': env_id: expected a Gymnasium env id, received ''"),
    (dict(tasks=()), ArgumentTypeError, r"suite 's': tasks: expected a non-empty sequence of instructions"),
    (dict(task_kwargs=({}, {})), ArgumentTypeError, r"task_kwargs: expected one dict per task \(1\), received"),
    (dict(default_episodes=0), OutOfRangeError, r"default_episodes: expected an integer >= 1, received 0"),
    (dict(init_states=-1), OutOfRangeError, r"init_states: expected an integer >= 0, received -1"),
    (dict(scripted="nocolon"), ArgumentTypeError, r"scripted: expected a 'module:attr' import string or a "
                                                  r"callable, received 'nocolon'"),
    (dict(scorer=3), ArgumentTypeError, r"scorer: expected a 'module:attr' import string or a callable or None"),
    (dict(demos="x:y"), ArgumentTypeError, r"suite 's': demos: expected a DemoSource, received str"),
    (dict(layout={}), ArgumentTypeError, r"suite 's': layout: expected a ActionLayout, received dict"),
])
def test_a_malformed_suite_is_refused(kw, error, match):
    with pytest.raises(error, match=match):
        _suite(**kw)


def test_a_malformed_demo_source_is_refused():
    with pytest.raises(UnknownNameError, match=r"format: expected one of \['lighttrack', 'libero-style', "
                                               r"'mixture'\], received 'hdf5'"):
        DemoSource("m:f", "hdf5")
    with pytest.raises(OutOfRangeError, match=r"episodes: expected a positive integer, received 0"):
        DemoSource("m:f", "mixture", episodes=0)
    with pytest.raises(ArgumentTypeError, match=r"generate: expected a 'module:attr' import string or a callable"):
        DemoSource(None, "mixture")
    with pytest.raises(ArgumentTypeError, match=r"import string: expected 'module:attr', received ':x'"):
        suites.load_ref(":x")


def test_demos_of_a_suite_without_a_generator_or_images_are_refused(tmp_path):
    with pytest.raises(UsageError, match=r"suite 'libero-real-goal' has no demo generator; expected one of the "
                                         r"suites with demos: \[.*'lighttrack'.*\]"):
        get_suite("libero-real-goal").make_demos(tmp_path)
    with pytest.raises(UsageError, match=r"image_size 64: the demos of suite 'bridge' store no images; expected "
                                         r"None"):
        get_suite("bridge").make_demos(tmp_path, image_size=64)


def test_a_suite_with_callables_and_its_demos(tmp_path):
    calls = []

    def generate(out, **kw):
        calls.append(kw)
        return Path(out) / "d"

    s = _suite(scripted=dict, scorer=lambda **kw: ("scored", kw), task_kwargs=({"k": 1},),
               demos=DemoSource(generate, "lighttrack", episodes=3, options={"extra": 1}))
    assert s.make_scripted_policy() == {} and s.make_scorer(0) == ("scored", {"k": 1})
    assert s.make_demos(tmp_path) == tmp_path / "d"
    assert calls == [{"episodes": 3, "seed": 0, "image_size": None, "overwrite": False, "progress": True,
                      "extra": 1}]
    path = s.cached_demos(episodes=2, seed=1, progress=False)
    assert path.parent.name.startswith("s-state-n2-s1-") and calls[-1]["episodes"] == 2 and calls[-1]["overwrite"]
    assert s.cached_demos(progress=False).parent.name == f"s-state-{source_fingerprint(*suites.REFERENCE_SOURCES)}"
    with pytest.raises(UnknownNameError, match=r"task_id: expected 0..0 for suite 's', received 1"):
        s.make_env(1)


def test_a_render_camera_is_a_camera_name_or_none():
    assert get_suite("lighttrack").render_camera == "front" and get_suite("libero-real-10").render_camera is None
    with pytest.raises(ArgumentTypeError, match=r"suite 'lighttrack': render_camera: expected a camera name or None, "
                                                r"received ''"):
        dataclasses.replace(get_suite("lighttrack"), render_camera="")
