"""``dsd-bench train --suite`` accepts every built-in suite with demos: at toy size (two steps, a tiny model, one
or two demos per task, generated into the session's cache) each gives a checkpoint ``dsd-bench run`` plays."""

import json

import pytest

pytest.importorskip("torch")

from dsd_bench.cli import main  # noqa: E402

TOY = ["--steps", "2", "--d-model", "16", "--n-layers", "1", "--batch-size", "8", "--val-every", "2",
       "--save-every", "2", "--quiet"]


@pytest.mark.parametrize("suite, codec, episodes, datasets", [
    ("libero-spatial", "BIN", 1, ["lighttrack"]),   # one dataset, named as LightTrack's and the LIBERO study's
    ("bridge", "BIN", 2, ["bridge"]),
    ("oxe5", "DSD-BIN", 2, ["bridge", "berkeley_autolab_ur5", "stanford_hydra", "taco_play", "viola"]),
])
def test_train_on_a_suite_gives_a_checkpoint_that_run_plays(suite, codec, episodes, datasets, tmp_path, capsys):
    ck = tmp_path / "ck"
    assert main(["train", "--suite", suite, "--codec", codec, "--demo-episodes", str(episodes), "--out", str(ck),
                 *TOY]) == 0
    assert f"evaluate: dsd-bench run --suite {suite} --policy {ck}" in capsys.readouterr().out
    config = json.loads((ck / "config.json").read_text())
    assert config["codec"] == codec and config["train"]["obs"] == "state" and config["datasets"] == datasets
    assert config["state_keys"] == ["state", "objects"]
    assert main(["run", "--suite", suite, "--policy", str(ck), "--episodes", "1", "--max-steps", "5", "--tasks", "0",
                 "--quiet", "--out", str(tmp_path / "run")]) == 0
    records = [json.loads(x) for x in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 1 and records[0]["suite"] == suite and records[0]["steps"] == 5


def test_train_refuses_a_suite_without_demos_and_images_where_demos_have_none(tmp_path, capsys):
    assert main(["train", "--suite", "libero-real-goal", "--out", str(tmp_path / "a")]) == 2
    assert "error: suite 'libero-real-goal' has no demo generator; expected one of the suites with demos: [" \
        in capsys.readouterr().err
    assert main(["train", "--suite", "libero-goal", "--obs", "both", "--out", str(tmp_path / "b")]) == 2
    assert ("error: obs='both': the demos of suite 'libero-goal' (libero-style) store no images; expected "
            "obs='state' (--obs state)") in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--suite", "nope", "--out", str(tmp_path / "c")])
    assert "unknown suite 'nope': expected one of [" in capsys.readouterr().err
