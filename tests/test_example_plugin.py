"""The example plugin (``examples/dsd-bench-example-plugin``), installed as a user installs it: its tokenizer and
suite reach dsd-bench through entry points only, and behave as their docstrings say (numpy's own Legendre fit
as the oracle). CI installs it (``.ci/run``); elsewhere these tests are skipped with the command that installs it."""

import json

from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest
from numpy.polynomial import legendre

pytest.importorskip("dsd_bench_example", reason="pip install -e examples/dsd-bench-example-plugin")

from dsd_bench.cli import main  # noqa: E402
from dsd_bench.codecs import codec_from_json, make_codec  # noqa: E402
from dsd_bench.errors import OutOfRangeError  # noqa: E402
from dsd_bench.suites.suite import get_suite, suite_origins  # noqa: E402
from dsd_bench.tokenizers import tokenizer_origins  # noqa: E402
from dsd_bench_example.tokenizer import LegendreTokenizer  # noqa: E402

T, K = 20, 5


def test_both_come_from_the_plugin_distribution_by_entry_point():
    assert tokenizer_origins()["LEGENDRE"] == ("dsd-bench-example-plugin 0.1.0 "
                                               "(dsd_bench_example.tokenizer:LegendreTokenizer)")
    assert suite_origins()["example-waypoints"] == "dsd-bench-example-plugin 0.1.0 (dsd_bench_example.suite:SUITE)"


def test_tokens_decode_to_numpys_least_squares_fit_within_half_a_bin():
    rng = np.random.default_rng(0)
    x = np.clip(rng.normal(0, 0.4, (50, T, 3)).cumsum(axis=1) / 4, -1, 1)
    tok = LegendreTokenizer(chunk_len=T, dim=3, degree=K).fit(x)
    times = np.linspace(-1, 1, T)
    fit = np.stack([legendre.legval(times, legendre.legfit(times, x[n], K)).T for n in range(50)])
    radius = np.abs(np.linalg.pinv(legendre.legvander(times, K))).sum(axis=1)     # max |c_j| over [-1, 1] chunks
    half_bin = radius / 256                                                        # half of 2 r_j / 256
    bound = np.abs(legendre.legvander(times, K)) @ half_bin                        # per step, over the K + 1 terms
    err = np.abs(tok.decode(tok.encode(x)) - fit)
    assert np.all(err <= bound[None, :, None] + 1e-12) and err.max() > 0
    assert tok.encode(x).shape == (50, (K + 1) * 3) and tok.tokens_per_chunk() == 18
    np.testing.assert_array_equal(tok.token_channels(), np.tile(np.arange(3), K + 1))


def test_the_codecs_legendre_and_dsd_legendre_round_trip_and_save():
    rng = np.random.default_rng(1)
    raw = np.concatenate([rng.normal(0, 0.01, (64, T, 6)), np.where(rng.random((64, T, 1)) < 0.5, -1.0, 1.0)], -1)
    for name in ("LEGENDRE", "LEGENDRE[minmax]", "DSD-LEGENDRE"):
        codec = make_codec(name, chunk_len=T)
        codec.fit({"demos": raw})
        tokens = codec.encode(raw[:4])
        assert tokens.shape == (4, codec.tokens_per_chunk) and codec.decode(tokens).shape == (4, T, 7)
        again = codec_from_json(codec.to_json())
        np.testing.assert_array_equal(again.encode(raw[:4]), tokens)
        assert json.loads(codec.to_json())["name"] == name


def test_bad_options_name_what_was_received():
    with pytest.raises(OutOfRangeError, match=r"degree: expected < chunk_len \(4\) so that the fit is determined, "
                                              r"received 4"):
        LegendreTokenizer(chunk_len=4, dim=1, degree=4)
    with pytest.raises(OutOfRangeError, match=r"n_bins: expected an integer >= 2, received 1"):
        LegendreTokenizer(n_bins=1)


def test_the_suite_is_played_by_the_harness_and_its_expert_solves_every_task(tmp_path, capsys):
    suite = get_suite("example-waypoints")
    check_env(suite.make_env(0).unwrapped, skip_render_check=True)
    assert main(["run", "--suite", "example-waypoints", "--policy", "scripted", "--episodes", "10", "--quiet",
                 "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["overall"]["n"] == 30 and summary["overall"]["successes"] == 30
