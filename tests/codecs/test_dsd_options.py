"""The DSD codec options (null_direction, direction_bounds): names, JSON, the hold fill against brute force,
and that the defaults change nothing."""

import json

import numpy as np
import pytest

from dsd_bench.actions import dsd_to_raw, raw_to_dsd
from dsd_bench.codecs import canonical_codec_name, codec_from_json, is_codec_name, make_codec, parse_codec_name
from dsd_bench.codecs.dsd_options import (check_dsd_options, dsd_options_label, hold_still_directions,
                                          nearest_moving, parse_dsd_options)
from dsd_bench.errors import ArgumentTypeError, UnknownNameError


def _nearest_brute(row):
    moving = np.flatnonzero(row)
    if moving.size == 0:
        return [-1] * len(row)
    return [int(moving[np.argmin(np.abs(moving - t))]) for t in range(len(row))]  # argmin: the earlier on a tie


def test_nearest_moving_matches_brute_force():
    rng = np.random.default_rng(0)
    m = rng.random((200, 13)) < rng.random((200, 1))
    m[:5] = False
    got = nearest_moving(m)
    assert got.tolist() == [_nearest_brute(r) for r in m]
    assert nearest_moving(m.reshape(20, 10, 13)).reshape(200, 13).tolist() == got.tolist()


def _hold_brute(y, groups, still):
    out = y.copy()
    for n in range(y.shape[0]):
        for j, (_, dirs) in enumerate(groups):
            src = _nearest_brute(~still[n, :, j])
            for t in range(y.shape[1]):
                if still[n, t, j] and src[t] >= 0:
                    out[n, t, dirs] = y[n, src[t], dirs]
    return out


def test_hold_still_directions_matches_brute_force():
    rng = np.random.default_rng(1)
    y = rng.normal(size=(50, 20, 9))
    groups = [(0, [3, 4, 5]), (1, [6, 7, 8])]
    still = rng.random((50, 20, 2)) < 0.4
    still[0] = True
    np.testing.assert_array_equal(hold_still_directions(y, groups, still), _hold_brute(y, groups, still))


def _chunks(seed=0, n=40):
    """Chunks with still steps (a pause inside a downward motion) and a direction turn."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, 20, 7))
    a[:, :, 2] = -0.01 + rng.normal(0, 1e-3, (n, 20))
    a[:, 8:12, :3] = 0.0                     # pause
    a[:, 14:, 0] = 0.01                      # turn
    a[:, 14:, 2] = 0.0
    a[:, :, 5] = rng.normal(0, 0.02, (n, 20))
    a[:, :, 6] = np.sign(rng.normal(size=(n, 20)))
    return a


def test_hold_keeps_every_represented_action():
    x = _chunks()
    codec = make_codec("DSD-BIN[hold]").fit({"d": x})
    e3 = make_codec("DSD-BIN").fit({"d": x})
    y = codec.normalize(x)
    norm, _ = codec._resolve("d")
    # The same actions as the e3 convention's (which clips magnitudes above the q99 like every DSD codec).
    np.testing.assert_allclose(dsd_to_raw(norm.denormalize(y, dataset="d")),
                               dsd_to_raw(norm.denormalize(e3.normalize(x), dataset="d")), rtol=0, atol=1e-15)
    # The pause takes the downward direction of the step before it; the e3 codec keeps (0, 0, 1).
    n_pos = codec.layout.dsd_names.index("n_pos.z")
    assert np.all(y[:, 8:10, n_pos] == y[:, 7:8, n_pos]) and np.all(y[:, 10:12, n_pos] == y[:, 12:13, n_pos])
    assert np.all(e3.normalize(x)[:, 8:12, n_pos] == 1.0)
    assert np.all(raw_to_dsd(x)[:, 8:12, n_pos] == 1.0)


@pytest.mark.parametrize("base", ["DSD-BIN", "DSD-BEAST", "DSD-FAST"])
def test_defaults_unchanged(base):
    x = _chunks(2)
    old = make_codec(base, vocab_size=300) if base == "DSD-FAST" else make_codec(base)
    old.fit({"d": x})
    text = old.to_json()
    assert "null_direction" not in text and "direction_bounds" not in text
    explicit = make_codec(base, null_direction="e3", **({"vocab_size": 300} if base == "DSD-FAST" else {}))
    assert explicit.fit({"d": x}).to_json() == text
    np.testing.assert_array_equal(codec_from_json(text).encode(x), old.encode(x))


def test_names_and_json_round_trip():
    assert canonical_codec_name("DSD-BEAST[fitdir,hold]") == "DSD-BEAST[hold,fitdir]"
    assert parse_codec_name("DSD-BEAST[fitdir]") == ("DSD-BEAST", {"direction_bounds": "fitted"})
    assert is_codec_name("DSD-FAST[hold]") and not is_codec_name("DSD-BIN[minmax]")
    x = _chunks(3)
    codec = make_codec("DSD-BEAST", null_direction="hold", direction_bounds="fitted").fit({"d": x})
    assert codec.name == "DSD-BEAST[hold,fitdir]"
    d = json.loads(codec.to_json())
    assert d["options"] == {"n_ctrl": 10, "degree": 4, "null_direction": "hold", "direction_bounds": "fitted"}
    back = codec_from_json(d)
    assert back.name == codec.name and back.dsd_options == codec.dsd_options
    np.testing.assert_array_equal(back.encode(x), codec.encode(x))
    np.testing.assert_array_equal(back.decode(back.encode(x)), codec.decode(codec.encode(x)))


def test_fitdir_fits_direction_bounds_and_reconstructs_better():
    x = _chunks(4, n=200)
    pinned = make_codec("DSD-BEAST").fit({"d": x})
    fitted = make_codec("DSD-BEAST[fitdir]").fit({"d": x})
    dirs = fitted.direction_index
    assert fitted.tokenizer.fixed_bounds == {} and set(pinned.tokenizer.fixed_bounds) == set(dirs.tolist())
    ctrl = fitted.tokenizer.control_points(fitted.normalize(x))[..., dirs]
    assert np.abs(ctrl).max() > 1.0                 # the spline overshoots [-1, 1] at the turn
    np.testing.assert_allclose(fitted.tokenizer.low[:, dirs], ctrl.min(0), atol=2e-8)  # zero widths widen by 1e-8
    err = [np.abs(c.decode(c.encode(x), strict=False)[..., :3] - x[..., :3]).mean() for c in (pinned, fitted)]
    assert err[1] < err[0]


def test_labels():
    assert dsd_options_label({}) == "" and dsd_options_label({"null_direction": "e3"}) == ""
    assert parse_dsd_options(" fitdir , hold") == {"null_direction": "hold", "direction_bounds": "fitted"}


@pytest.mark.parametrize("call, error, match", [
    (lambda: make_codec("BIN", null_direction="hold"), ArgumentTypeError, r"BIN: \['null_direction'\] are options "
     r"of the DSD codecs .*a raw codec takes none"),
    (lambda: make_codec("DSD-BIN[fitdir]"), ArgumentTypeError, r"direction_bounds: only DSD-BEAST quantizes direction "
     r"control points; DSD-BIN takes the default 'fixed', received 'fitted'"),
    (lambda: make_codec("DSD-BIN", null_direction="zero"), ArgumentTypeError,
     r"null_direction: expected one of \['e3', 'hold'\], received 'zero'"),
    (lambda: make_codec("DSD-BEAST", direction_bounds="free"), ArgumentTypeError,
     r"direction_bounds: expected one of \['fixed', 'fitted'\], received 'free'"),
    (lambda: make_codec("DSD-BIN[hold]", null_direction="e3"), UnknownNameError,
     r"codec name 'DSD-BIN\[hold\]' means null_direction='hold', but null_direction='e3' was passed"),
    (lambda: make_codec("DSD-BIN[hold,hold]"), UnknownNameError,
     r"DSD codecs take no bounds .*only the DSD options hold, fitdir such as 'DSD-BIN\[hold\]'"),
    (lambda: make_codec("DSD-BIN[minmax]"), UnknownNameError, r"expected 'DSD-BIN', received 'DSD-BIN\[minmax\]'"),
    (lambda: parse_dsd_options("hold,nope"), UnknownNameError, r"DSD options: expected distinct flags among "
     r"\['fitdir', 'hold'\] separated by commas, received 'hold,nope'"),
    (lambda: check_dsd_options({"null_direction": "hold"}, dsd=False, beast=False, base="FAST"), ArgumentTypeError,
     r"FAST: \['null_direction'\] are options of the DSD codecs"),
    (lambda: nearest_moving(np.array(True)), ArgumentTypeError, r"moving: expected a \(\.\.\., T\) boolean array, "
     r"received shape \(\)"),
    (lambda: hold_still_directions(np.zeros((2, 5, 9)), [(0, [3, 4, 5])], np.zeros((2, 5, 2), bool)),
     ArgumentTypeError, r"still: expected a boolean array of shape \(2, 5, 1\) .*received shape \(2, 5, 2\)"),
])
def test_errors(call, error, match):
    with pytest.raises(error, match=match):
        call()
