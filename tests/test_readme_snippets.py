"""The README's RL snippets run as written (the marker comment names each block)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def snippet(name: str) -> str:
    m = re.search(rf"<!-- readme-snippet: {name} -->\n```python\n(.*?)```", README.read_text(), re.S)
    assert m, f"README.md has no block marked {name!r}"
    return m.group(1)


def test_ppo_on_lighttrack_snippet():
    pytest.importorskip("stable_baselines3")
    scope = {}
    exec(snippet("rl-ppo"), scope)
    assert scope["model"].num_timesteps == 1024
    assert scope["env"].action_space.shape == (9,)


def test_fetch_sac_her_snippet():
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("gymnasium_robotics")
    scope = {}
    exec(snippet("rl-fetch"), scope)
    assert scope["model"].num_timesteps == 200 and scope["env"].action_space.shape == (5,)


def test_run_config_snippet(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(snippet("run-config"), scope)
    assert scope["summary"]["overall"]["n"] == 2 and (tmp_path / "runs/scripted-py/summary.json").exists()
    assert capsys.readouterr().out.strip().startswith("dsd-bench run --suite lighttrack --policy scripted")
