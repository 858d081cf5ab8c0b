"""The reference VLA policy, its training loop and checkpoints (tiny configs: seconds on a CPU)."""

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from dsd_bench.baselines import load_checkpoint_policy  # noqa: E402
from dsd_bench.baselines.vla import checkpoints as K  # noqa: E402
from dsd_bench.baselines.vla import config as C  # noqa: E402
from dsd_bench.baselines.vla import samples as S  # noqa: E402
from dsd_bench.baselines.vla import train as T  # noqa: E402
from dsd_bench.baselines.vla import policy as V  # noqa: E402
from dsd_bench.codecs import CODEC_NAMES, make_codec  # noqa: E402
from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402

INSTR = "trace the triangle with the light and return to the start"
CHUNK = 4
TINY = dict(chunk_len=CHUNK, horizon=2, image_size=16, cnn_channels=(4, 8), d_model=16, n_layers=1, n_heads=2,
            ff_mult=2, batch_size=8, steps=6, warmup_steps=2, val_every=3, save_every=3, val_samples=16, threads=1)


def _episodes(n_eps=3, steps=10, seed=0, images=True):
    """Speed-varied straight-line motions along a few directions (actions, states, instruction, images)."""
    rng = np.random.default_rng(seed)
    eps = []
    for e in range(n_eps):
        speed = 0.005 * (1 + e)
        direction = np.array([0.0, np.cos(e), -np.sin(e)])
        a = np.zeros((steps, 7))
        a[:, :3] = speed * direction + rng.normal(0, 1e-4, (steps, 3))
        a[:, 3:6] = rng.normal(0, 1e-3, (steps, 3))
        a[:, 6] = -1.0
        st = np.zeros((steps + 1, 7), np.float32)
        st[:, :3] = np.concatenate([np.zeros((1, 3)), np.cumsum(a[:, :3], 0)]) + [0.45, 0.0, 0.45]
        st[:, 6] = 0.08
        img = rng.integers(0, 255, (steps + 1, 16, 16, 3), dtype=np.uint8) if images else None
        eps.append((a, st, INSTR, img))
    return eps


def _samples(obs="both", **kw):
    return S.samples_from_episodes(_episodes(**kw), CHUNK, need_images=obs != "state"), None


def _cfg(**kw):
    return C.TrainConfig(**{**TINY, **kw})


def _weights(path):
    from safetensors.numpy import load_file

    return load_file(str(Path(path) / V.MODEL_FILE))


def _obs(samples, i=0):
    o = {"state": samples.states[i], "instruction": samples.instructions[i]}
    if samples.images is not None:
        o["image"] = samples.images[i]
    return o


# --- samples ------------------------------------------------------------------------------------------------

def test_chunk_targets_pad_with_zero_motion_and_last_gripper():
    a = np.ones((3, 7))
    a[:, 6] = [1.0, -1.0, 0.5]
    c = S.chunk_targets(a, 5, pad="zero")
    assert c.shape == (3, 5, 7)
    np.testing.assert_array_equal(c[0, :3], a)
    np.testing.assert_array_equal(c[1, 2:, :6], 0.0)
    np.testing.assert_array_equal(c[2, 1:, 6], 0.5)


def test_samples_cover_every_timestep():
    s, _ = _samples(n_eps=2, steps=7)
    assert len(s) == 14 and s.images.shape == (14, 16, 16, 3) and s.chunks.shape == (14, CHUNK, 7)
    assert s.episode.tolist() == [0] * 7 + [1] * 7


# --- model --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", CODEC_NAMES)
def test_output_shapes_for_every_codec(name):
    samples, _ = _samples(n_eps=3, steps=12)
    opts = ({"vocab_size": 300} if name.endswith("FAST") else
            {"steps": 20, "hidden": 16} if name.endswith(("FSQ", "VQ")) else {})
    codec = make_codec(name, chunk_len=CHUNK, **opts).fit({"lighttrack": samples.chunks})
    cfg = V.ModelConfig(obs="both", image_size=16, cnn_channels=(4, 8), d_model=16, n_layers=1, n_heads=2)
    vocab = V.WordVocab.build([INSTR])
    model = V.build_model(cfg, codec.tokens_per_chunk, codec.vocab_size, 7, len(vocab))
    batch = {"image": samples.images[:3], "state": samples.states[:3], "words": vocab.encode([INSTR] * 3, 16)}
    logits = model(model.prepare(batch))
    assert tuple(logits.shape) == (3, codec.tokens_per_chunk, codec.vocab_size)
    w = torch.as_tensor(codec.loss_weights(samples.chunks[:3], 0.005, 0.1), dtype=torch.float32)
    assert w.shape == (3, codec.tokens_per_chunk)
    loss = V.weighted_token_loss(logits, torch.as_tensor(codec.encode(samples.chunks[:3])), w)
    assert loss.ndim == 0 and torch.isfinite(loss)
    doc = {"instruction_vocab": vocab.words, "horizon": 3}
    policy = V.VLAPolicy(model.eval(), codec, doc)
    chunk = policy.act(_obs(samples))
    assert chunk.shape == (3, 7) and np.isfinite(chunk).all()


def test_parallel_decoding_is_bidirectional():
    """Changing a late query changes the logits of an early position: no causal mask."""
    cfg = V.ModelConfig(obs="state", d_model=16, n_layers=1, n_heads=2)
    model = V.build_model(cfg, 5, 7, 7, 4).eval()
    inp = model.prepare({"state": np.zeros((1, 7), np.float32), "words": np.array([[2, 3]])})
    before = model(inp)[0, 0].detach().clone()
    with torch.no_grad():
        model.queries[0, 4] += torch.linspace(-1, 1, 16)  # (a constant shift would vanish in LayerNorm)
    assert not torch.allclose(before, model(inp)[0, 0])


def test_word_vocab_unknown_and_padding():
    v = V.WordVocab.build(["Trace the triangle."])
    assert v.words == ["<pad>", "<unk>", "the", "trace", "triangle"]
    ids = v.encode(["trace a square now please"], max_words=3)
    assert ids.shape == (1, 3) and ids[0, 1] == 1


# --- training -----------------------------------------------------------------------------------------------

def test_overfits_a_tiny_dataset(tmp_path):
    """200 steps on 20 samples bring the weighted token loss from ~ln(256) = 5.5 to below 1.0 (token accuracy > 60 %)."""
    data = _samples(obs="state", n_eps=2, steps=10)
    cfg = _cfg(obs="state", codec="DSD-BIN", steps=200, batch_size=20, lr=5e-3, warmup_steps=5, val_every=200,
               save_every=200, d_model=32, n_heads=4, min_lr_ratio=0.2, weight_decay=0.0)
    state = T.train(cfg, tmp_path / "ck", demos=data, progress=False, log=lambda *a: None)
    assert state["finished"] and state["step"] == 200
    assert state["metrics"]["val_loss"] < 1.0 and state["metrics"]["val_token_acc"] > 0.6, state["metrics"]


def test_same_seed_same_weights_other_seed_other_weights(tmp_path):
    data = _samples()
    log = lambda *a: None  # noqa: E731
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        T.train(_cfg(seed=seed), tmp_path / name, demos=data, progress=False, log=log)
    wa, wb, wc = (_weights(tmp_path / n) for n in "abc")
    assert wa.keys() == wb.keys()
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    assert not all(np.array_equal(wa[k], wc[k]) for k in wa)


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    data = _samples()
    log = lambda *a: None  # noqa: E731
    T.train(_cfg(), tmp_path / "full", demos=data, progress=False, log=log)
    part = T.train(_cfg(), tmp_path / "part", demos=data, progress=False, log=log, stop_after=3)
    assert part["step"] == 3 and not part["finished"]
    messages = []
    done = T.train(_cfg(), tmp_path / "part", demos=data, progress=False, log=messages.append)
    assert done["finished"] and done["step"] == 6
    assert any("resuming at step 3/6" in m for m in messages)
    wf, wp = _weights(tmp_path / "full"), _weights(tmp_path / "part")
    assert all(np.array_equal(wf[k], wp[k]) for k in wf)
    again = []
    T.train(_cfg(), tmp_path / "part", demos=data, progress=False, log=again.append)
    assert "already trained" in again[0]


def test_resume_with_other_settings_is_refused(tmp_path):
    data = _samples()
    T.train(_cfg(), tmp_path / "ck", demos=data, progress=False, log=lambda *a: None, stop_after=3)
    with pytest.raises(V.CheckpointError, match=r"other settings \(\['lr'\]\)"):
        T.train(_cfg(lr=0.5), tmp_path / "ck", demos=data, progress=False, log=lambda *a: None)


# --- checkpoints --------------------------------------------------------------------------------------------

def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    samples, _ = _samples(n_eps=3, steps=12)
    codec = make_codec("DSD-BEAST", chunk_len=CHUNK).fit({"lighttrack": samples.chunks})
    cfg = _cfg(codec="DSD-BEAST")
    mcfg = cfg.model_config()
    vocab = V.WordVocab.build([INSTR])
    torch.manual_seed(3)
    model = V.build_model(mcfg, codec.tokens_per_chunk, codec.vocab_size, 7, len(vocab),
                          samples.states.mean(0), samples.states.std(0)).eval()
    doc = {"format": V.CHECKPOINT_FORMAT, "version": 1, "train": cfg.to_dict(), "model": mcfg.to_dict(),
           "codec": codec.name, "n_positions": codec.tokens_per_chunk, "vocab_size": codec.vocab_size,
           "state_dim": 7, "instruction_vocab": vocab.words, "horizon": 2}
    K.write_checkpoint(tmp_path, model, codec, doc, {"lighttrack": {}})
    direct = V.VLAPolicy(model, codec, doc)
    loaded = load_checkpoint_policy(tmp_path)
    assert loaded.env_overrides == {"obs_mode": "image", "width": 16, "height": 16}
    assert loaded.horizon == 2 and load_checkpoint_policy(tmp_path, horizon=4).horizon == 4
    for i in range(0, len(samples), 5):
        np.testing.assert_array_equal(direct.act(_obs(samples, i)), loaded.act(_obs(samples, i)))


def test_trained_checkpoint_runs_in_the_harness_protocol(tmp_path):
    data = _samples(obs="state")
    T.train(_cfg(obs="state"), tmp_path, demos=data, progress=False, log=lambda *a: None)
    policy = load_checkpoint_policy(tmp_path)
    assert policy.env_overrides == {"obs_mode": "state"}
    from dsd_bench.experts.protocol import TaskInfo

    policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=0))
    assert policy.act(_obs(data[0])).shape == (2, 7)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*V.CHECKPOINT_FILES, K.STATE_FILE, K.TRAINER_FILE, K.METRICS_FILE, "loss_curve.csv", "loss_curve.png"])


class _Boom:
    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_loading_a_checkpoint_executes_no_code(tmp_path, monkeypatch):
    data = _samples(obs="state")
    T.train(_cfg(obs="state"), tmp_path, demos=data, progress=False, log=lambda *a: None)
    marker = tmp_path / "pwned"
    boom = _Boom()
    boom.marker = marker
    payload = pickle.dumps(boom)
    for name in ("pytorch_model.bin", "model.pt", "training_args.bin", "optimizer.pt", "rng_state.pth"):
        (tmp_path / name).write_bytes(payload)

    def refuse(*a, **k):
        raise AssertionError("a checkpoint load unpickled something")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    policy = load_checkpoint_policy(tmp_path)
    assert policy.act(_obs(data[0])).shape == (2, 7)
    assert not marker.exists()
    # a pickle posing as the safetensors file is rejected by the safetensors parser, never unpickled
    (tmp_path / V.MODEL_FILE).write_bytes(payload)
    with pytest.raises(Exception, match="(?i)header|safetensor|deserializ|invalid"):
        load_checkpoint_policy(tmp_path)
    assert not marker.exists()


# --- import hygiene and error paths -------------------------------------------------------------------------

def test_importing_the_package_and_cli_imports_no_torch():
    code = ("import sys, dsd_bench, dsd_bench.baselines, dsd_bench.baselines.vla.train, dsd_bench.studies.lighttrack; "
            "from dsd_bench.cli import build_parser; build_parser(); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_missing_torch_names_the_extra(monkeypatch):
    import importlib

    real = importlib.import_module

    def fake(name, *a, **k):
        if name == "torch":
            raise ImportError("No module named 'torch'")
        return real(name, *a, **k)

    from dsd_bench.baselines.vla import model as M

    monkeypatch.setattr(M.importlib, "import_module", fake)
    with pytest.raises(M.MissingDependencyError, match=r"pip install 'dsd-bench\[torch\]'"):
        M.require_torch()


def test_config_errors():
    with pytest.raises(UnknownNameError, match="codec: expected one of"):
        _cfg(codec="NOPE")
    with pytest.raises(UnknownNameError, match="obs: expected one of"):
        _cfg(obs="pixels")
    with pytest.raises(OutOfRangeError, match="horizon: expected 1..chunk_len=4, received 5"):
        _cfg(horizon=5)
    with pytest.raises(OutOfRangeError, match="steps: expected an integer >= 1, received 0"):
        _cfg(steps=0)
    with pytest.raises(OutOfRangeError, match=r"val_fraction: expected a fraction in \[0, 1\)"):
        _cfg(val_fraction=1.0)
    with pytest.raises(OutOfRangeError, match="lr: expected > 0"):
        _cfg(lr=0.0)
    with pytest.raises(ShapeError, match="d_model: expected a multiple of n_heads=3"):
        _cfg(n_heads=3)
    with pytest.raises(ShapeError, match="image_size: expected a multiple of 2"):
        _cfg(image_size=18)
    with pytest.raises(UnknownNameError, match="instruction_encoder: expected one of"):
        _cfg(instruction_encoder="bert")
    with pytest.raises(UnknownNameError, match="config: expected one of"):
        C.TrainConfig.preset("huge")
    with pytest.raises(UnknownNameError, match=r"train config: unknown fields \['colour'\]"):
        C.TrainConfig.from_dict({"colour": 1})
    with pytest.raises(ShapeError, match="actions: expected a non-empty"):
        S.chunk_targets(np.zeros((0, 7)), 4)
    with pytest.raises(ShapeError, match="n_positions, vocab_size"):
        V.build_model(V.ModelConfig(obs="state", d_model=16, n_heads=2), 0, 10)


def test_model_and_policy_input_errors(tmp_path):
    cfg = V.ModelConfig(obs="both", image_size=16, cnn_channels=(4, 8), d_model=16, n_layers=1, n_heads=2)
    model = V.build_model(cfg, 4, 8, 7, 4)
    with pytest.raises(ShapeError, match=r"image: expected \(B, 16, 16, 3\) uint8, received shape \(1, 8, 8, 3\)"):
        model.prepare({"image": np.zeros((1, 8, 8, 3), np.uint8), "state": np.zeros((1, 7)), "words": [[1]]})
    data = _samples()
    T.train(_cfg(), tmp_path, demos=data, progress=False, log=lambda *a: None)
    policy = load_checkpoint_policy(tmp_path)
    with pytest.raises(ShapeError, match="this policy needs 'image'"):
        policy.act({"state": np.zeros(7, np.float32), "instruction": INSTR})
    with pytest.raises(ShapeError, match=r"horizon: expected 1..4 \(the chunk length\), received 9"):
        load_checkpoint_policy(tmp_path, horizon=9)


def test_checkpoint_errors(tmp_path):
    with pytest.raises(V.CheckpointError, match="expected a directory"):
        load_checkpoint_policy(tmp_path / "nowhere")
    with pytest.raises(V.CheckpointError, match=r"missing \['model.safetensors', 'config.json'"):
        load_checkpoint_policy(tmp_path)
    data = _samples(obs="state")
    T.train(_cfg(obs="state"), tmp_path, demos=data, progress=False, log=lambda *a: None)
    cfg = json.loads((tmp_path / V.CONFIG_FILE).read_text())
    (tmp_path / V.CONFIG_FILE).write_text("{not json")
    with pytest.raises(V.CheckpointError, match="config.json is not valid JSON"):
        load_checkpoint_policy(tmp_path)
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps({**cfg, "format": "other"}))
    with pytest.raises(V.CheckpointError, match="format: expected 'dsd-bench-vla', received 'other'"):
        load_checkpoint_policy(tmp_path)
    edited = {**cfg, "model": {**cfg["model"], "d_model": 32, "n_heads": 2}}
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps(edited))
    with pytest.raises(V.CheckpointError, match="config.json has SHA-256 .* the file was edited or damaged"):
        load_checkpoint_policy(tmp_path)
    # a checkpoint from before the hashes is not verified: the mismatch shows when the weights load
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps({k: v for k, v in edited.items() if k != V.CHECKSUMS_KEY}))
    with pytest.raises(V.CheckpointError, match="weights do not match config.json: .*size mismatch"):
        load_checkpoint_policy(tmp_path)


def _flip(path, at=-5):
    data = bytearray(path.read_bytes())
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def test_checkpoints_carry_and_verify_the_sha256_of_each_file(tmp_path):
    import hashlib

    T.train(_cfg(obs="state"), tmp_path, demos=_samples(obs="state"), progress=False, log=lambda *a: None)
    cfg = json.loads((tmp_path / V.CONFIG_FILE).read_text())
    sums = cfg[V.CHECKSUMS_KEY]
    assert sorted(sums) == sorted(V.CHECKPOINT_FILES)
    for name in (V.MODEL_FILE, V.CODEC_FILE, V.STATS_FILE):
        assert sums[name] == hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()
    assert sums[V.CONFIG_FILE] == V.config_sha256(cfg)
    originals = {name: (tmp_path / name).read_bytes() for name in V.CHECKPOINT_FILES}
    # flipped bytes in the tensor data used to load silently (and score 0)
    _flip(tmp_path / V.MODEL_FILE)
    with pytest.raises(V.CheckpointError, match=r"model.safetensors has SHA-256 [0-9a-f]{16}\.\.\., not "
                                                r"[0-9a-f]{16}\.\.\. as recorded in config.json: the file was "
                                                r"damaged, truncated or replaced"):
        load_checkpoint_policy(tmp_path)
    (tmp_path / V.MODEL_FILE).write_bytes(originals[V.MODEL_FILE])
    for name in (V.CODEC_FILE, V.STATS_FILE):
        _flip(tmp_path / name, at=len(originals[name]) // 2)
        with pytest.raises(V.CheckpointError, match=rf"{name} has SHA-256"):
            load_checkpoint_policy(tmp_path)
        (tmp_path / name).write_bytes(originals[name])
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps({**cfg, "horizon": 3}))
    with pytest.raises(V.CheckpointError, match="config.json has SHA-256 .* the file was edited or damaged"):
        load_checkpoint_policy(tmp_path)
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps(cfg, indent=4))   # re-indented: the same content
    assert load_checkpoint_policy(tmp_path).horizon == 2


@pytest.mark.parametrize("damage", ["truncated", "random bytes", "header"])
def test_a_damaged_safetensors_file_is_named_even_without_hashes(tmp_path, damage):
    T.train(_cfg(obs="state"), tmp_path, demos=_samples(obs="state"), progress=False, log=lambda *a: None)
    cfg = json.loads((tmp_path / V.CONFIG_FILE).read_text())
    (tmp_path / V.CONFIG_FILE).write_text(json.dumps({k: v for k, v in cfg.items() if k != V.CHECKSUMS_KEY}))
    assert load_checkpoint_policy(tmp_path).horizon == 2   # an old checkpoint without hashes still loads
    model = tmp_path / V.MODEL_FILE
    data = model.read_bytes()
    model.write_bytes({"truncated": data[: len(data) // 2], "random bytes": np.random.default_rng(0).bytes(300),
                       "header": data[:8] + b"[" + data[9:]}[damage])
    with pytest.raises(V.CheckpointError, match=r"model.safetensors: not a readable safetensors file \("
                                                r".*the file is damaged or truncated"):
        load_checkpoint_policy(tmp_path)


def test_resume_from_a_damaged_training_state_names_the_file(tmp_path):
    T.train(_cfg(obs="state"), tmp_path, demos=_samples(obs="state"), progress=False, log=lambda *a: None,
            stop_after=3)
    state = tmp_path / K.STATE_FILE
    state.write_bytes(state.read_bytes()[:100])
    with pytest.raises(V.CheckpointError, match=r"training_state.safetensors: not a readable safetensors file"):
        T.train(_cfg(obs="state"), tmp_path, demos=_samples(obs="state"), progress=False, log=lambda *a: None)


def test_demos_without_images_say_how_to_generate_them(tmp_path):
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    path = generate_lighttrack_dataset(tmp_path, n_speeds=1, reps=1, max_steps=5, progress=False)
    samples, stats = S.load_samples(path, _cfg(obs="state"))
    assert len(samples) == 5 and stats is not None
    with pytest.raises(S.DemosError, match=r"store no images.*--image-size 16"):
        S.load_samples(path, _cfg(obs="both"))
    with pytest.raises(S.DemosError, match="expected a dataset directory"):
        S.load_samples(tmp_path / "missing", _cfg())


def test_cli_train_flags_carry_the_field_docstrings(capsys):
    from dsd_bench.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    assert "peak learning rate (AdamW)" in text and "--cnn-channels" in text and "--horizon" in text
    assert C.field_docs(C.TrainConfig)["w_min"].startswith("loss weight of direction tokens")


# --- decoding -----------------------------------------------------------------------------------------------

def _tiny_policy(name="BIN", **kw):
    """A VLAPolicy over a tiny state model whose head predicts one bimodal distribution at every position."""
    samples, _ = _samples(obs="state", n_eps=3, steps=12)
    opts = ({"vocab_size": 300} if name.endswith("FAST") else
            {"steps": 20, "hidden": 16} if name.endswith(("FSQ", "VQ")) else {})
    codec = make_codec(name, chunk_len=CHUNK, **opts).fit({"lighttrack": samples.chunks})
    cfg = V.ModelConfig(obs="state", d_model=16, n_layers=1, n_heads=2)
    vocab = V.WordVocab.build([INSTR])
    torch.manual_seed(0)
    model = V.build_model(cfg, codec.tokens_per_chunk, codec.vocab_size, 7, len(vocab)).eval()
    p = np.full(codec.vocab_size, 1e-9)
    ids = [10, 100, 200] if codec.vocab_size > 200 else [2, 20, 40]
    p[ids] = 0.4, 0.15, 0.45                  # bimodal: (BIN) argmax 200, median 100, expectation ~109
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.copy_(torch.as_tensor(np.log(p / p.sum()), dtype=torch.float32))
    return V.VLAPolicy(model, codec, {"instruction_vocab": vocab.words, "horizon": 2}, **kw), samples


@pytest.mark.parametrize("name", ["BIN", "DSD-BEAST"])
def test_vla_policy_decodes_by_each_method(name):
    from dsd_bench.experts.protocol import TaskInfo
    from dsd_bench.tokenizers.decoding import DECODINGS, decode_tokens

    ref, samples = _tiny_policy(name)
    obs = [_obs(samples, i) for i in range(3)]
    logits = ref.predict_logits(obs)
    assert logits.shape == (3, ref.codec.tokens_per_chunk, ref.codec.vocab_size)
    np.testing.assert_array_equal(ref.predict_tokens(obs), logits.argmax(-1))   # the default is argmax, as before
    tokens = {}
    for method in DECODINGS:
        policy = V.VLAPolicy(ref.model, ref.codec, ref.config, decode=method, temperature=1.0)
        policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=5))
        assert policy.decode == method and policy.name == f"vla-{name}"
        tokens[method] = policy.predict_tokens(obs)
        assert ((0 <= tokens[method]) & (tokens[method] < ref.codec.vocab_size)).all()
        if method != "sample":
            np.testing.assert_array_equal(tokens[method], decode_tokens(logits, method))
        policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=5))
        chunk = policy.act(obs[0])
        assert chunk.shape == (2, 7) and np.isfinite(chunk).all()
    assert (tokens["argmax"] == 200).all() and (tokens["median"] == 100).all()
    assert (np.abs(tokens["expectation"] - 109) <= 1).all()
    assert set(np.unique(tokens["sample"])) == {10, 100, 200}


def test_vla_sampling_is_seeded_by_the_episode():
    from dsd_bench.experts.protocol import TaskInfo

    policy, samples = _tiny_policy(decode="sample", temperature=0.8)
    obs = _obs(samples)
    runs = {}
    for seed in (1, 1, 2):
        policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=seed))
        runs.setdefault(seed, []).append(np.concatenate([policy.predict_tokens([obs]) for _ in range(3)]))
    np.testing.assert_array_equal(runs[1][0], runs[1][1])          # same episode seed, same tokens
    assert (runs[1][0] != runs[2][0]).any()
    assert (runs[1][0][0] != runs[1][0][1]).any()                   # fresh draws within an episode
    fresh, _ = _tiny_policy(decode="sample")
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match=r"decode='sample'.*call reset\(task\) before"):
        fresh.act(obs)


def test_vla_fast_refuses_ordinal_decodings():
    from dsd_bench.tokenizers.decoding import DecodingError

    for method in ("median", "expectation"):
        with pytest.raises(DecodingError, match=rf"codec 'FAST' has non-ordinal tokens .* '{method}' does not apply"):
            _tiny_policy("FAST", decode=method)
    policy, samples = _tiny_policy("FAST", decode="sample")
    from dsd_bench.experts.protocol import TaskInfo

    policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=0))
    assert policy.act(_obs(samples)).shape == (2, 7)   # malformed sampled sequences are repaired and counted
    assert policy.decode_repairs >= 0


def test_load_checkpoint_policy_takes_decode_options(tmp_path):
    from dsd_bench.harness.policies import load_policy
    from dsd_bench.suites.suite import get_suite
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(UnknownNameError, match=r"decode: expected one of \('argmax', 'median', 'expectation', "
                                               r"'sample'\), received 'beam'"):
        load_checkpoint_policy(tmp_path / "not-read-yet", decode="beam")
    with pytest.raises(DecodingError, match="argmax does not depend on it"):
        load_checkpoint_policy(tmp_path / "not-read-yet", temperature=0.5)
    data = _samples(obs="state")
    T.train(_cfg(obs="state"), tmp_path, demos=data, progress=False, log=lambda *a: None)
    policy = load_checkpoint_policy(tmp_path, decode="sample", temperature=0.7)
    assert (policy.decode, policy.temperature) == ("sample", 0.7)
    assert load_checkpoint_policy(tmp_path).decode == "argmax"
    # the harness path: the registered checkpoint format receives the options
    via = load_policy(str(tmp_path), get_suite("lighttrack"), decode="median")
    assert (via.decode, via.temperature) == ("median", 1.0)


def test_checkpoint_run_records_its_decoding(tmp_path):
    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import run

    T.train(_cfg(obs="state"), tmp_path / "ck", demos=_samples(obs="state"), progress=False, log=lambda *a: None)
    summary = run(RunConfig("lighttrack", str(tmp_path / "ck"), episodes=2, decode="sample", temperature=0.5,
                            env_options={"max_steps": 6}), tmp_path / "run", execution=Execution(progress=False))
    assert (summary["decode"], summary["temperature"]) == ("sample", 0.5)
    assert {(r["decode"], r["temperature"]) for r in read_records(tmp_path / "run/episodes.jsonl")} == {("sample", 0.5)}


def test_checkpoint_run_records_the_checkpoints_codec(tmp_path):
    from dsd_bench import leaderboard as lb
    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import run

    T.train(_cfg(obs="state", codec="BIN"), tmp_path / "ck", demos=_samples(obs="state"), progress=False,
            log=lambda *a: None)
    config = RunConfig("lighttrack", str(tmp_path / "ck"), episodes=1, env_options={"max_steps": 6})
    summary = run(config, tmp_path / "run", execution=Execution(
        progress=False, command="dsd-bench run --suite lighttrack --policy ck --episodes 1"))
    assert summary["codec"] == "BIN"
    assert {r["codec"] for r in read_records(tmp_path / "run/episodes.jsonl")} == {"BIN"}
    # run.json keeps the requested codec (none), so a run from before this still resumes
    assert json.loads((tmp_path / "run/run.json").read_text())["codec"] is None
    assert run(config, tmp_path / "run", resume=True, execution=Execution(progress=False))["codec"] == "BIN"
    assert lb.make_submission(tmp_path / "run", "vla", "dsd-bench run ...", leaderboard_dir=lb.DEFAULT_DIR)["codec"] \
        == "BIN"
