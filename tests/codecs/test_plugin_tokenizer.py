"""A tokenizer dsd-bench has never seen (mu-law companded bins), registered in process and through a real
``.dist-info`` entry point on ``sys.path``, gives the codecs NAME, NAME[minmax] and DSD-NAME everywhere a codec
name is accepted; the built-ins' codec JSON does not change."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dsd_bench  # noqa: F401  (registers the env ids)
from dsd_bench.cli import main
from dsd_bench.codecs import CODEC_NAMES, codec_from_json, codec_name_arg, codec_names, is_codec_name, make_codec
from dsd_bench.codecs.families import GenericFamily
from dsd_bench.errors import ArgumentTypeError, ShapeError, UnknownNameError
from dsd_bench.registry import IN_PROCESS, RegistryError
from dsd_bench.tokenizers import ChunkTokenizer, get_tokenizer, register_tokenizer, tokenizer_names
from dsd_bench.tokenizers.base import registered_type
from dsd_bench.tokenizers.decoding import check_decoding, is_ordinal
from dsd_bench.tokenizers.registry import BUILTIN_TOKENIZERS, TOKENIZERS
from dsd_bench.wrappers import TokenizedActionWrapper

ROOT = Path(__file__).resolve().parents[2]
T = 4

# The plugin, as a package outside dsd-bench would ship it: mu-law companding, then uniform bins (ordinal ids).
PLUGIN = textwrap.dedent('''
    import numpy as np
    from dsd_bench.tokenizers.base import ChunkTokenizer, check_chunk, check_tokens

    class MuLawTokenizer(ChunkTokenizer):
        type_name = "test_mulaw"
        ordinal = True

        def __init__(self, chunk_len=None, dim=None, mu=255.0, n_bins=64):
            self.chunk_len, self.dim, self.mu, self.n_bins = chunk_len, dim, float(mu), int(n_bins)
            self.fitted_on = 0

        @property
        def vocab_size(self):
            return self.n_bins

        def tokens_per_chunk(self, chunk_len=None, dim=None):
            t, d = self._shape(chunk_len, dim)
            return t * d

        def fit(self, chunks):
            self.fitted_on = len(check_chunk(chunks, self.chunk_len, self.dim))
            return self

        def encode(self, chunk):
            x = np.clip(check_chunk(chunk, self.chunk_len, self.dim), -1, 1)
            y = np.sign(x) * np.log1p(self.mu * np.abs(x)) / np.log1p(self.mu)
            ids = np.clip(np.floor((y + 1) / 2 * self.n_bins), 0, self.n_bins - 1).astype(np.int64)
            return ids.reshape(x.shape[:-2] + (-1,))

        def decode(self, tokens):
            ids = check_tokens(tokens, self.n_bins, self.tokens_per_chunk())
            y = (ids + 0.5) / self.n_bins * 2 - 1
            x = np.sign(y) * np.expm1(np.abs(y) * np.log1p(self.mu)) / self.mu
            return x.reshape(ids.shape[:-1] + (self.chunk_len, self.dim))

        def token_channels(self, chunk_len=None, dim=None):
            t, d = self._shape(chunk_len, dim)
            return np.tile(np.arange(d), t)

        def token_steps(self, chunk_len=None, dim=None):
            t, d = self._shape(chunk_len, dim)
            return np.repeat(np.arange(t), d)

        def to_dict(self):
            return {"type": self.type_name, "chunk_len": self.chunk_len, "dim": self.dim, "mu": self.mu,
                    "n_bins": self.n_bins}

        @classmethod
        def from_dict(cls, d):
            cls._check_type(d)
            return cls(d["chunk_len"], d["dim"], d["mu"], d["n_bins"])

    def make_plain(chunk_len, dim):
        return MuLawTokenizer(chunk_len, dim, mu=1.0)

    NOT_A_TOKENIZER = 3
''')


@pytest.fixture
def plugin_module(tmp_path, monkeypatch):
    """The plugin's module, importable as ``dsd_test_mulaw``, and an installed distribution
    'dsd-test-mulaw' 0.3.0 whose entry points declare it as MULAW-EP (plus a broken one)."""
    (tmp_path / "dsd_test_mulaw.py").write_text(PLUGIN)
    info = tmp_path / "dsd_test_mulaw-0.3.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dsd-test-mulaw\nVersion: 0.3.0\n")
    (info / "entry_points.txt").write_text("[dsd_bench.tokenizers]\nMULAW-EP = dsd_test_mulaw:MuLawTokenizer\n"
                                           "BAD-EP = dsd_test_mulaw:NOT_A_TOKENIZER\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("dsd_test_mulaw", None)
    for name in ("MULAW", "PLAIN"):
        TOKENIZERS.unregister(name)
    TOKENIZERS._loaded.clear()


@pytest.fixture
def mulaw(plugin_module):
    import dsd_test_mulaw

    register_tokenizer("MULAW", dsd_test_mulaw.MuLawTokenizer)
    return dsd_test_mulaw


def chunks(n=40, seed=0):
    rng = np.random.default_rng(seed)
    a = np.zeros((n, T, 7))
    a[..., :3] = rng.normal(0, 0.01, (n, T, 3))
    a[..., 3:6] = rng.normal(0, 0.05, (n, T, 3))
    a[..., 6] = rng.choice([-1.0, 1.0], (n, 1))
    return a


def test_the_builtins_come_from_dsd_benchs_entry_points():
    assert tokenizer_names()[:5] == list(BUILTIN_TOKENIZERS) and tuple(codec_names()[:10]) == CODEC_NAMES
    origins = TOKENIZERS.origins()
    for name, value in BUILTIN_TOKENIZERS.items():
        assert origins[name] == f"dsd-bench {dsd_bench.__version__} ({value})"
    declared = (ROOT / "pyproject.toml").read_text().split('[project.entry-points."dsd_bench.tokenizers"]')[1]
    for name, value in BUILTIN_TOKENIZERS.items():
        assert f'{name} = "{value}"' in declared


def test_a_source_checkout_without_metadata_registers_the_builtins_in_process(monkeypatch):
    # no dsd-bench .dist-info on sys.path: no entry point in any group
    import dsd_bench.registry
    import dsd_bench.tokenizers.registry as registry

    monkeypatch.setattr(dsd_bench.registry, "entry_points", lambda group: [])
    monkeypatch.setattr(registry, "TOKENIZERS", dsd_bench.registry.Registry(
        registry.GROUP, "tokenizer", builtins=registry.BUILTIN_TOKENIZERS))
    assert tokenizer_names() == list(BUILTIN_TOKENIZERS)
    assert registry.TOKENIZERS.origins() == {name: f"{dsd_bench.registry.SOURCE_CHECKOUT} ({value})"
                                             for name, value in BUILTIN_TOKENIZERS.items()}
    assert make_codec("DSD-FAST").tokenizer is not None and get_tokenizer("VQ").__name__ == "ResidualVQTokenizer"


@pytest.mark.parametrize("name", ["MULAW", "MULAW[minmax]", "DSD-MULAW"])
def test_a_plugin_gives_raw_bounded_and_dsd_codecs(mulaw, name):
    assert is_codec_name(name) and codec_name_arg(name) == name and "DSD-MULAW" in codec_names()
    codec = make_codec(name, chunk_len=T, mu=100.0)
    assert isinstance(codec.codec_family, GenericFamily) and codec.family == "MULAW"
    assert codec.bounds == ({"MULAW": (0.01, 0.99), "MULAW[minmax]": (0.0, 1.0)}.get(name))
    data = chunks()
    codec.fit({"demos": data})
    assert codec.tokenizer.fitted_on == len(data) and codec.tokenizer.mu == 100.0
    tokens = codec.encode(data[:5])
    dim = 9 if name.startswith("DSD") else 7
    assert tokens.shape == (5, T * dim) and codec.tokens_per_chunk == T * dim and codec.vocab_size == 64
    back = codec.decode(tokens)
    assert back.shape == data[:5].shape
    np.testing.assert_allclose(back[..., :3], data[:5, :, :3], atol=1e-2)
    np.testing.assert_array_equal(np.sign(back[..., 6]), data[:5, :, 6])   # the plugin's own gripper bins
    assert is_ordinal(codec) and check_decoding("median", codec) == "median"
    again = codec_from_json(codec.to_json())
    assert again.to_json() == codec.to_json() and json.loads(codec.to_json())["options"] == {"mu": 100.0}
    np.testing.assert_array_equal(again.encode(data[:5]), tokens)
    np.testing.assert_array_equal(again.decode(tokens), back)
    np.testing.assert_array_equal(codec.token_channels, np.tile(np.arange(dim), T))
    assert codec.direction_token_mask.sum() == T * 6


def test_a_dsd_plugin_down_weights_the_directions_of_small_motions(mulaw):
    codec = make_codec("DSD-MULAW", chunk_len=T).fit({"demos": chunks()})
    still = chunks(1)
    still[..., :6] = 0.0
    w = codec.loss_weights(still, w_min=0.1)
    assert w.shape == (1, T * 9)
    assert np.array_equal(w[0] == 0.1, codec.direction_token_mask)
    assert np.all(make_codec("MULAW", chunk_len=T).fit({"demos": chunks()}).loss_weights(still) == 1)


def test_a_factory_registers_like_a_class_and_a_plain_decode_gets_no_strict(mulaw):
    register_tokenizer("PLAIN", mulaw.make_plain)
    codec = make_codec("DSD-PLAIN", chunk_len=T).fit({"demos": chunks()})
    assert codec.tokenizer.mu == 1.0 and codec.decode(codec.encode(chunks(2)), strict=False).shape == (2, T, 7)


def test_an_entry_point_plugin_is_found_without_registering(plugin_module):
    assert "MULAW-EP" in tokenizer_names() and "dsd_test_mulaw" not in sys.modules
    assert TOKENIZERS.origins()["MULAW-EP"] == "dsd-test-mulaw 0.3.0 (dsd_test_mulaw:MuLawTokenizer)"
    codec = make_codec("DSD-MULAW-EP", chunk_len=T).fit({"demos": chunks()})
    assert type(codec.tokenizer).__module__ == "dsd_test_mulaw"
    codec.to_json(plugin_module / "codec.json")
    np.save(plugin_module / "x.npy", chunks(3))
    # a fresh process: the JSON names the codec, the entry point imports its tokenizer class
    code = ("import sys, numpy as np; from dsd_bench.codecs import codec_from_json; c = codec_from_json(sys.argv[1]); "
            "print(c.name, type(c.tokenizer).__module__, c.encode(np.load(sys.argv[2])).tolist())")
    out = subprocess.run([sys.executable, "-c", code, "codec.json", "x.npy"], cwd=plugin_module,
                         capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(plugin_module)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"DSD-MULAW-EP dsd_test_mulaw {codec.encode(chunks(3)).tolist()}"


def test_tokenized_action_wrapper_runs_lighttrack_with_a_plugin_codec(mulaw):
    env = gym.make("DSD/LightTrack-v0", obs_mode="state")
    codec = make_codec("DSD-MULAW", chunk_len=T, layout=None).fit({"demos": chunks()})
    wrapped = TokenizedActionWrapper(env, codec)
    wrapped.reset(seed=0)
    tokens = codec.encode(chunks(1, seed=4))[0]
    _, reward, _, _, info = wrapped.step(tokens)
    assert info["chunk_steps"] == T and np.isfinite(reward)
    np.testing.assert_allclose(info["chunk_raw_actions"], codec.decode(tokens[None])[0])
    wrapped.close()


def test_dsd_bench_codecs_lists_the_plugins_and_where_they_came_from(mulaw, capsys):
    assert main(["codecs"]) == 0
    out = capsys.readouterr().out
    assert "| MULAW " in out and "MULAW, MULAW[minmax], MULAW[q999], ..., DSD-MULAW" in out and IN_PROCESS in out
    assert "dsd-test-mulaw 0.3.0 (dsd_test_mulaw:MuLawTokenizer)" in out
    assert f"dsd-bench {dsd_bench.__version__} (dsd_bench.tokenizers.fast:FASTTokenizer)" in out
    assert main(["codecs", "--json"]) == 0
    rows = {r["tokenizer"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["MULAW"]["decodings"] == "argmax, median, expectation, sample"
    assert rows["FAST"]["decodings"] == "argmax, sample"
    assert rows["BAD-EP"]["decodings"].startswith("cannot be loaded: tokenizer 'BAD-EP': expected a ChunkTokenizer")


def test_the_committed_codec_json_loads_and_round_trips_unchanged():
    for path in sorted((ROOT / "tests" / "golden" / "checkpoints").glob("*/codec.json")):
        text = path.read_text()
        assert json.loads(codec_from_json(path).to_json()) == json.loads(text), path


def test_registration_errors_name_what_was_received_and_expected(mulaw):
    with pytest.raises(RegistryError, match=r"tokenizer 'MULAW' is already registered \(registered in process\); "
                                            r"pass replace=True"):
        register_tokenizer("MULAW", mulaw.MuLawTokenizer)
    with pytest.raises(RegistryError, match=r"tokenizer 'BIN' is already registered \(dsd-bench .*"):
        register_tokenizer("BIN", mulaw.MuLawTokenizer)
    for bad in ("DSD-X", "A[B]", "A B", "", 7):
        with pytest.raises(UnknownNameError, match=r"tokenizer name: expected a name without a 'DSD-' prefix"):
            register_tokenizer(bad, mulaw.MuLawTokenizer)
    with pytest.raises(ArgumentTypeError, match=r"tokenizer 'X': expected a ChunkTokenizer subclass or a factory "
                                                r"returning one, received the class int"):
        register_tokenizer("X", int)
    with pytest.raises(ArgumentTypeError, match=r"tokenizer 'X': expected .* received MuLawTokenizer <"):
        register_tokenizer("X", mulaw.MuLawTokenizer())

    class Nameless(ChunkTokenizer):
        pass

    with pytest.raises(ArgumentTypeError, match=r"tokenizer 'X': expected a ChunkTokenizer subclass with its own "
                                                r"type_name .*received .*Nameless with type_name ''"):
        register_tokenizer("X", Nameless)
    with pytest.raises(RegistryError, match=r"Thief: type_name 'uniform_bins' is taken by "
                                            r"dsd_bench.tokenizers.uniform.UniformBinTokenizer"):
        type("Thief", (ChunkTokenizer,), {"type_name": "uniform_bins"})
    assert registered_type(mulaw.MuLawTokenizer, "x") is mulaw.MuLawTokenizer


def test_codec_errors_of_a_plugin_name_the_tokenizer(mulaw):
    with pytest.raises(ArgumentTypeError, match=r"MULAW: the tokenizer 'MULAW' \(dsd_test_mulaw.MuLawTokenizer\) "
                                                r"does not take chunk_len=4, dim=7 and options \['nope'\]"):
        make_codec("MULAW", chunk_len=T, nope=1)
    register_tokenizer("PLAIN", lambda chunk_len, dim: "not a tokenizer")
    with pytest.raises(ArgumentTypeError, match=r"DSD-PLAIN: the tokenizer 'PLAIN' \(.*<lambda>\) returned str; "
                                                r"expected a ChunkTokenizer"):
        make_codec("DSD-PLAIN")
    register_tokenizer("PLAIN", lambda chunk_len, dim: mulaw.MuLawTokenizer(chunk_len, dim), replace=True)
    codec = make_codec("PLAIN", chunk_len=T)
    codec.tokenizer.token_channels = lambda t, d: np.zeros(3, int)
    with pytest.raises(ArgumentTypeError, match=r"PLAIN: MuLawTokenizer.token_channels\(\) returned int64 shape "
                                                r"\(3,\); expected integers in \[0, 7\) shaped \(28,\)"):
        codec.token_channels
    with pytest.raises(UnknownNameError, match=r"codec name: expected one of \('BIN', .*'MULAW', 'DSD-MULAW'.*\), "
                                               r"raw ones .*received 'MULAWX'"):
        make_codec("MULAWX")
    with pytest.raises(UnknownNameError, match=r"codec name: DSD codecs take no bounds .*expected 'DSD-MULAW', "
                                               r"received 'DSD-MULAW\[minmax\]'"):
        make_codec("DSD-MULAW[minmax]")
    assert get_tokenizer("MULAW") is mulaw.MuLawTokenizer


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_steps_to_tokens_is_what_training_masks_padded_steps_with(name):
    from dsd_bench.baselines.vla.samples import step_validity, token_validity

    codec = make_codec(name, chunk_len=T)
    valid = step_validity(6, T)
    np.testing.assert_array_equal(codec.steps_to_tokens(valid), token_validity(codec, valid))


def test_a_plugin_maps_steps_to_its_tokens(mulaw):
    codec = make_codec("DSD-MULAW", chunk_len=T)
    v = np.array([[1.0, 1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(codec.steps_to_tokens(v), np.repeat(v, 9, axis=-1))
    with pytest.raises(ShapeError, match=r"step_values: expected \(\.\.\., 4\) one value per chunk step, received "
                                         r"shape \(1, 3\)"):
        codec.steps_to_tokens(v[:, :3])
