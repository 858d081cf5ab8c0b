"""Protocol v2 of the reference policy's training: chunk padding, held-out demos, early stopping, curves."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dsd_bench.baselines.vla import checkpoints as K  # noqa: E402
from dsd_bench.baselines.vla import config as C  # noqa: E402
from dsd_bench.baselines.vla import samples as S  # noqa: E402
from dsd_bench.baselines.vla import train as T  # noqa: E402
from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402

INSTR = "trace the triangle"
TINY = dict(chunk_len=4, horizon=2, obs="state", d_model=16, n_layers=1, n_heads=2, ff_mult=2, batch_size=8,
            steps=12, warmup_steps=2, val_every=2, save_every=4, val_samples=64, threads=1)


def _episodes(n_eps=10, steps=7, seed=0):
    rng = np.random.default_rng(seed)
    eps = []
    for e in range(n_eps):
        a = np.zeros((steps, 7))
        a[:, :3] = 0.004 * (1 + e % 3) * np.array([0.0, np.cos(e), -np.sin(e)]) + rng.normal(0, 1e-4, (steps, 3))
        a[:, 6] = -1.0
        st = np.zeros((steps + 1, 7), np.float32)
        st[:, :3] = np.cumsum(np.concatenate([np.zeros((1, 3)), a[:, :3]]), 0)
        eps.append((a, st, INSTR, None))
    return eps


# --- padding ---------------------------------------------------------------------------------------------------

def test_each_pad_mode_fills_past_the_demo_end_as_documented():
    a = np.arange(1.0, 3 * 7 + 1).reshape(3, 7)
    zero, last, mask = (S.chunk_targets(a, 4, pad=p) for p in ("zero", "last", "mask"))
    np.testing.assert_array_equal(zero[1, 2:, :6], 0.0)
    np.testing.assert_array_equal(zero[1, 2:, 6], a[-1, 6])
    np.testing.assert_array_equal(last[1, 2:], np.repeat(a[-1:], 2, 0))
    np.testing.assert_array_equal(mask, last)        # mask repeats the last action; the loss ignores it
    for chunks in (zero, last, mask):
        np.testing.assert_array_equal(chunks[0, :3], a)


def test_step_validity_counts_the_padded_steps_by_hand():
    v = S.step_validity(5, 3)
    # chunk t covers steps t..t+2 of a 5-step demo: t=3 has one padded step, t=4 two
    assert v.sum(1).tolist() == [3, 3, 3, 2, 1]
    assert (~v).sum() == 3


def test_bin_token_masks_zero_exactly_the_padded_steps():
    codec = make_codec("DSD-BIN", chunk_len=4)
    valid = S.step_validity(3, 4)                     # (3, 4)
    w = S.token_validity(codec, valid)
    assert w.shape == (3, 4 * 9)
    # 9 tokens per step, time-major: chunk t of a 3-step demo covers steps t..t+3, so 1 + t are padding
    assert (w == 0).sum(1).tolist() == [9, 18, 27]
    np.testing.assert_array_equal(w[2, :9], 1.0)
    np.testing.assert_array_equal(w[0, 27:], 0.0)


def test_beast_control_points_get_the_basis_weighted_validity():
    codec = make_codec("BEAST", chunk_len=20).fit({"d": np.random.default_rng(0).normal(0, 0.01, (8, 20, 7))})
    valid = np.zeros((1, 20), bool)
    valid[0, :10] = True
    w = S.token_validity(codec, valid).reshape(-1, codec.dim)
    expected = codec.tokenizer.control_point_weights()[:, :10].sum(1)
    np.testing.assert_allclose(w[:, 0], expected)
    assert w[0, 0] == pytest.approx(1.0) and w[-1, 0] == 0.0   # the first control point shapes only valid steps


def test_fast_tokens_all_keep_their_weight():
    codec = make_codec("FAST", chunk_len=4)
    codec.fit({"d": np.random.default_rng(0).normal(0, 0.01, (64, 4, 7))})
    assert np.all(S.token_validity(codec, S.step_validity(2, 4)) == 1.0)


def test_padding_errors():
    with pytest.raises(UnknownNameError, match="pad: expected one of \\['mask', 'last', 'zero'\\], received 'hold'"):
        S.chunk_targets(np.zeros((3, 7)), 4, pad="hold")
    with pytest.raises(UnknownNameError, match="pad: expected one of"):
        C.TrainConfig(pad="stop")
    with pytest.raises(ShapeError, match="valid: expected \\(..., 4\\) step flags, received shape \\(2, 3\\)"):
        S.token_validity(make_codec("BIN", chunk_len=4), np.ones((2, 3), bool))
    with pytest.raises(OutOfRangeError, match="patience: expected an integer >= 0, received -1"):
        C.TrainConfig(patience=-1)


def test_masked_training_weights_padded_tokens_zero_and_zero_padding_trains_them():
    eps = _episodes(n_eps=2, steps=3)
    cfg_mask, cfg_zero = C.TrainConfig(**TINY, pad="mask"), C.TrainConfig(**TINY, pad="zero")
    codec = make_codec("BIN", chunk_len=4)
    for cfg, zeros in ((cfg_mask, 2 * (7 + 14 + 21)), (cfg_zero, 0)):
        samples = S.samples_from_episodes(eps, 4, need_images=False, pad=cfg.pad)
        codec.fit({"lighttrack": samples.chunks})
        _, w = T._encode_by_dataset(codec, samples, cfg)
        assert (w == 0).sum() == zeros     # per demo: chunks with 1, 2, 3 padded steps of 7 tokens


# --- held-out demos, early stopping, curves ----------------------------------------------------------------------

def test_validation_holds_out_whole_demos_seeded(tmp_path):
    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    T.train(C.TrainConfig(**TINY, val_fraction=0.3), tmp_path / "a", demos=data, progress=False, log=lambda *a: 0)
    doc = json.loads((tmp_path / "a" / "config.json").read_text())
    val = doc["val_episodes"]
    assert len(val) == 3
    assert doc["n_val_samples"] == 3 * 7 and doc["n_train_samples"] == 7 * 7   # split by demo, not by sample
    T.train(C.TrainConfig(**TINY, val_fraction=0.3, seed=1), tmp_path / "b", demos=data, progress=False,
            log=lambda *a: 0)
    assert json.loads((tmp_path / "b" / "config.json").read_text())["val_episodes"] != val


def test_early_stopping_keeps_the_best_weights_and_writes_curves(tmp_path):
    from safetensors.numpy import load_file

    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    cfg = C.TrainConfig(**{**TINY, "steps": 400, "lr": 0.05, "warmup_steps": 1}, patience=2)
    msgs = []
    state = T.train(cfg, tmp_path, demos=data, progress=False, log=msgs.append)
    rows = K.read_metrics(tmp_path / K.METRICS_FILE)
    assert state["finished"] and state["stopped_early"] and state["step"] < 400
    assert any("early stop" in m for m in msgs)
    best = min(rows, key=lambda r: r["val_loss"])
    assert state["best"]["step"] == best["step"]
    assert [r["step"] for r in rows][-1] - best["step"] == 2 * cfg.val_every    # patience validations later
    # the checkpoint holds the best validation's weights, not the last step's
    current = {k[len("model."):]: v for k, v in load_file(str(tmp_path / K.STATE_FILE)).items()
               if k.startswith("model.")}
    saved = load_file(str(tmp_path / "model.safetensors"))
    assert any(not np.array_equal(saved[k], current[k]) for k in saved)
    csv = (tmp_path / "loss_curve.csv").read_text().splitlines()
    assert csv[0] == "step,lr,train_loss,val_loss,val_token_acc,acc_scale,acc_gripper,acc_direction" and len(csv) == len(rows) + 1
    assert (tmp_path / "loss_curve.png").read_bytes()[:4] == b"\x89PNG"


def test_token_accuracy_is_reported_per_channel_group(tmp_path):
    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    state = T.train(C.TrainConfig(**TINY, codec="DSD-BIN"), tmp_path, demos=data, progress=False,
                    log=lambda *a: 0)
    groups = state["metrics"]["val_token_acc_by_group"]
    assert sorted(groups) == ["direction", "gripper", "scale"]
    assert all(0 <= v <= 1 for v in groups.values())
    assert list(T.token_groups(make_codec("BIN", chunk_len=4))) == ["dx", "dy", "dz", "roll", "pitch", "yaw",
                                                                     "gripper"]
    assert T.token_groups(make_codec("FAST", chunk_len=4)) == {}


def test_resume_after_an_interruption_replays_no_validation_twice(tmp_path):
    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    cfg = C.TrainConfig(**TINY)
    T.train(cfg, tmp_path / "full", demos=data, progress=False, log=lambda *a: 0)
    T.train(cfg, tmp_path / "part", demos=data, progress=False, log=lambda *a: 0, stop_after=6)
    T.train(cfg, tmp_path / "part", demos=data, progress=False, log=lambda *a: 0)
    steps = [r["step"] for r in K.read_metrics(tmp_path / "part" / K.METRICS_FILE)]
    assert steps == [r["step"] for r in K.read_metrics(tmp_path / "full" / K.METRICS_FILE)] == list(range(2, 13, 2))


# --- the light MLP trunk -----------------------------------------------------------------------------------------

def test_mlp_trunk_gives_one_distribution_per_position_and_fits_a_tiny_dataset(tmp_path):
    from dsd_bench.baselines.vla.model import ModelConfig, build_model

    cfg = ModelConfig(obs="both", image_size=16, cnn_channels=(4, 8), d_model=16, n_heads=2, trunk="mlp")
    model = build_model(cfg, n_positions=5, vocab_size=9, state_dim=7, n_words=4)
    batch = {"image": np.zeros((3, 16, 16, 3), np.uint8), "state": np.zeros((3, 7), np.float32),
             "words": np.array([[2, 3, 0], [2, 0, 0], [3, 3, 3]])}
    assert tuple(model(model.prepare(batch)).shape) == (3, 5, 9)
    data = (S.samples_from_episodes(_episodes(n_eps=4), 4, need_images=False), None)
    state = T.train(C.TrainConfig(**{**TINY, "steps": 150, "lr": 3e-3, "val_every": 150, "save_every": 150},
                                  trunk="mlp", codec="BIN", val_fraction=0.0), tmp_path, demos=data, progress=False,
                    log=lambda *a: 0)
    assert state["metrics"]["val_token_acc"] > 0.5      # training-set accuracy: it fits
    with pytest.raises(UnknownNameError, match="trunk: expected one of \\('transformer', 'mlp'\\), received 'rnn'"):
        ModelConfig(trunk="rnn")


# --- the fused loss kernel ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("block_bytes", [64, 1 << 19])
def test_fused_loss_equals_the_reference_ops_with_their_gradients(block_bytes):
    from dsd_bench.baselines.vla.model import fused_linear_token_loss, weighted_token_loss

    g = torch.Generator().manual_seed(3)
    h = torch.randn(5, 7, 6, generator=g, dtype=torch.float64, requires_grad=True)
    head = torch.nn.Linear(6, 11).double()
    t = torch.randint(0, 11, (5, 7), generator=g)
    w = torch.rand(5, 7, generator=g, dtype=torch.float64) * (torch.rand(5, 7, generator=g) > 0.3)
    grads = []
    for fused in (False, True):
        h.grad = None
        head.zero_grad()
        loss = (fused_linear_token_loss(h, head.weight, head.bias, t, w, block_bytes=block_bytes) if fused
                else weighted_token_loss(head(h), t, w))
        (2.5 * loss).backward()      # a non-unit upstream gradient is passed through
        grads.append([loss.detach(), h.grad.clone(), head.weight.grad.clone(), head.bias.grad.clone()])
    for ref, got in zip(*grads):
        torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)
    assert torch.all(grads[1][1][w == 0] == 0)      # positions of zero weight get no gradient


def test_fused_loss_of_all_zero_weights_is_zero_with_zero_gradients():
    from dsd_bench.baselines.vla.model import fused_linear_token_loss

    h, head = torch.randn(2, 3, 4, requires_grad=True), torch.nn.Linear(4, 5)
    loss = fused_linear_token_loss(h, head.weight, head.bias, torch.zeros(2, 3, dtype=torch.long), torch.zeros(2, 3))
    loss.backward()
    assert float(loss.detach()) == 0.0 and not h.grad.any() and not head.weight.grad.any()


def test_fused_and_reference_loss_kernels_train_the_same_policy(tmp_path):
    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    states = [T.train(C.TrainConfig(**TINY, codec="DSD-BIN", loss_kernel=k), tmp_path / k, demos=data,
                      progress=False, log=lambda *a: 0) for k in ("reference", "fused")]
    ref, fused = (s["metrics"]["val_loss"] for s in states)
    assert abs(ref - fused) < 1e-4 * abs(ref)
    with pytest.raises(UnknownNameError, match="loss_kernel: expected one of \\['fused', 'reference'\\], "
                                               "received 'triton'"):
        C.TrainConfig(loss_kernel="triton")


def test_a_run_written_before_a_config_field_existed_resumes_when_it_used_the_default(tmp_path):
    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    cfg = C.TrainConfig(**TINY)
    T.train(cfg, tmp_path, demos=data, progress=False, log=lambda *a: 0, stop_after=4)
    state = json.loads((tmp_path / K.TRAINER_FILE).read_text())
    del state["config"]["loss_kernel"]
    (tmp_path / K.TRAINER_FILE).write_text(json.dumps(state))
    assert T.train(cfg, tmp_path, demos=data, progress=False, log=lambda *a: 0)["finished"]
    with pytest.raises(T.CheckpointError, match="holds a run with other settings \\(\\['loss_kernel'\\]\\)"):
        T.train(C.TrainConfig(**TINY, loss_kernel="reference"), tmp_path, demos=data, progress=False,
                log=lambda *a: 0)


def test_the_trainer_state_keeps_the_cpu_seconds_of_every_call_that_trained_it(tmp_path):
    import time

    data = (S.samples_from_episodes(_episodes(), 4, need_images=False), None)
    cfg = C.TrainConfig(**TINY)
    c0 = time.process_time()
    first = T.train(cfg, tmp_path / "a", demos=data, progress=False, log=lambda *a: 0, stop_after=4)
    c1 = time.process_time()
    done = T.train(cfg, tmp_path / "a", demos=data, progress=False, log=lambda *a: 0)
    c2 = time.process_time()
    assert 0 < first["train_cpu_seconds"] <= c1 - c0
    assert first["train_cpu_seconds"] < done["train_cpu_seconds"] <= c2 - c0
    assert T.train(cfg, tmp_path / "a", demos=data, progress=False, log=lambda *a: 0)["train_cpu_seconds"] == (
        done["train_cpu_seconds"])
    T.train(cfg, tmp_path / "b", demos=data, progress=False, log=lambda *a: 0, stop_after=4)
    state = json.loads((tmp_path / "b" / K.TRAINER_FILE).read_text())
    del state["train_cpu_seconds"]   # a checkpoint saved before the CPU seconds were recorded
    (tmp_path / "b" / K.TRAINER_FILE).write_text(json.dumps(state))
    assert T.train(cfg, tmp_path / "b", demos=data, progress=False, log=lambda *a: 0)["train_cpu_seconds"] is None
