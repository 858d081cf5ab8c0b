"""The reference VLA over a batch: each observation's chunk is what ``act`` gives it, whatever shares the call.

The policy is the committed golden DSD-BIN checkpoint (LightTrack, state observations); the oracle is the policy
itself one observation at a time."""

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dsd_bench.baselines.vla.policy import INFERENCE_ROWS, load_checkpoint_policy  # noqa: E402
from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.errors import ShapeError  # noqa: E402
from dsd_bench.harness.policies import TaskInfo  # noqa: E402
from dsd_bench.suites import get_suite  # noqa: E402
from dsd_bench.tokenizers.decoding import DecodingError  # noqa: E402

CKPT = Path(__file__).resolve().parents[2] / "golden" / "checkpoints" / "dsd-bin"


@pytest.fixture(scope="module")
def observations():
    policy = load_checkpoint_policy(CKPT)
    env = get_suite("lighttrack").make_env(0, **policy.env_overrides)
    obs = []
    for seed in range(INFERENCE_ROWS + 5):
        o, _ = env.reset(seed=seed)
        for _ in range(seed % 3):
            o, *_ = env.step(0.01 * np.ones(env.action_space.shape))
        obs.append(o)
    env.close()
    return obs


@pytest.mark.parametrize("decode", ["argmax", "median"])
def test_each_row_of_a_batch_is_its_single_act(observations, decode):
    policy = load_checkpoint_policy(CKPT, decode=decode)
    batch = policy.act_batch(observations)
    assert len(batch) == len(observations) > INFERENCE_ROWS   # two blocks, the second padded
    for obs, chunk in zip(observations, batch):
        np.testing.assert_array_equal(chunk, policy.act(obs))


def test_a_row_does_not_depend_on_its_companions_or_its_place(observations):
    policy = load_checkpoint_policy(CKPT)
    alone = policy.predict_logits([observations[3]])[0]
    rng = np.random.default_rng(0)
    for _ in range(5):
        others = [observations[i] for i in rng.choice(len(observations), 6, replace=False)]
        at = int(rng.integers(0, 7))
        mixed = others[:at] + [observations[3]] + others[at:]
        assert np.array_equal(policy.predict_logits(mixed)[at], alone)


def test_sampling_takes_one_generator_per_row_as_reset_would_seed_it(observations):
    policy = load_checkpoint_policy(CKPT, decode="sample", temperature=2.0)
    seeds = [11, 12, 13]
    batch = policy.act_batch(observations[:3], [np.random.default_rng(s) for s in seeds])
    for obs, seed, chunk in zip(observations[:3], seeds, batch):
        policy.reset(TaskInfo("lighttrack", 0, "trace", seed=seed))
        np.testing.assert_array_equal(chunk, policy.act(obs))


def test_bad_generators_are_refused(observations):
    policy = load_checkpoint_policy(CKPT, decode="sample")
    with pytest.raises(ShapeError, match=r"rngs: expected one generator per observation \(2\), received 1"):
        policy.act_batch(observations[:2], [np.random.default_rng(0)])
    with pytest.raises(DecodingError, match="rngs: decode='sample' needs one numpy.random.Generator per observation"):
        policy.act_batch(observations[:2], [np.random.default_rng(0), 7])


@pytest.mark.parametrize("name", ["BIN", "DSD-BIN", "BEAST", "DSD-BEAST", "FAST"])
def test_a_decoded_row_does_not_depend_on_its_block(name):
    """decode_rows decodes blocks of INFERENCE_ROWS rows: a row gives the same bits beside any companions."""
    rng = np.random.default_rng(1)
    chunks = np.cumsum(rng.normal(0, 0.004, (64, 20, 7)), axis=1)
    chunks[..., 6] = np.sign(rng.normal(size=(64, 20)))
    codec = make_codec(name, chunk_len=20).fit({"demo": chunks})
    tokens = codec.encode(chunks[:INFERENCE_ROWS + 3])
    policy = load_checkpoint_policy(CKPT)
    policy.codec, policy.target = codec, None
    block = policy.decode_rows(tokens)
    for order in (np.arange(len(tokens))[::-1], rng.permutation(len(tokens))):
        np.testing.assert_array_equal(policy.decode_rows(tokens[order]), block[order])
    np.testing.assert_array_equal(policy.decode_rows(tokens[2:3])[0], block[2])
