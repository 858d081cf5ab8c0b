"""Learned tokenizers (FSQ, residual VQ): quantizers against brute force, the numpy forward against torch,
held-out round trips, determinism, save/load, the numpy-only path, the safetensors format, errors."""

import base64
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from dsd_bench.errors import NotFittedError, OutOfRangeError, ShapeError, TokenError, UnknownNameError, WeightsError
from dsd_bench.tokenizers import FSQTokenizer, ResidualVQTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers import _safetensors as st
from dsd_bench.tokenizers.fsq import digits_to_codes, digits_to_ids, fsq_bound, fsq_digits, ids_to_digits
from dsd_bench.tokenizers.rvq import residual_dequantize, residual_quantize

T, D = 8, 3
TINY = dict(hidden=64, steps=300, batch_size=128, lr=1e-2)


def smooth_chunks(n, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)[None, :, None]
    return 0.8 * np.sin(2 * np.pi * rng.uniform(0.2, 1, (n, 1, D)) * t + rng.uniform(0, 6.3, (n, 1, D)))


def random_weights(tok, seed=0, scale=0.5):
    rng = np.random.default_rng(seed)
    return {k: rng.normal(0, scale, s).astype(np.float32) for k, s in tok.weight_shapes().items()}


@pytest.fixture(scope="module")
def train():
    return smooth_chunks(400, 0)


@pytest.fixture(scope="module")
def fitted(train):
    pytest.importorskip("torch")
    return {"fsq": FSQTokenizer(T, n_latent=4, levels=(5, 5, 5), **TINY).fit(train),
            "rvq": ResidualVQTokenizer(T, n_latent=2, codebook_size=32, n_codebooks=3, code_dim=4, **TINY).fit(train)}


# --- quantizers ------------------------------------------------------------------------------------

@pytest.mark.parametrize("levels", [(8, 5, 5, 5), (2, 3), (4,), (7, 2, 6)])
def test_fsq_id_is_the_nearest_grid_point_of_the_bounded_latent(levels):
    z = np.random.default_rng(1).normal(0, 2, (500, len(levels)))
    bounded = fsq_bound(z, levels)
    grid = np.array(list(itertools.product(*[np.arange(L) - L // 2 for L in levels])))   # every code, brute force
    nearest = grid[((bounded[:, None, :] - grid[None]) ** 2).sum(-1).argmin(1)]
    digits = fsq_digits(z, levels)
    assert np.array_equal(digits, nearest + np.array(levels) // 2)
    assert (digits >= 0).all() and (digits < np.array(levels)).all()


def test_fsq_ids_are_a_bijection_onto_the_vocabulary():
    levels = (3, 4, 2)
    digits = np.array(list(itertools.product(*[range(L) for L in levels])))
    ids = digits_to_ids(digits, levels)
    assert sorted(ids.tolist()) == list(range(24))
    assert np.array_equal(ids_to_digits(ids, levels), digits)
    assert ids[np.all(digits == [1, 0, 0], axis=1)][0] == 1 and ids[np.all(digits == [0, 1, 0], axis=1)][0] == 3
    codes = digits_to_codes(digits, levels)
    assert codes.min() == -1 and codes.max() == 1 and set(codes[:, 1].tolist()) == {-1, -0.5, 0, 0.5}


def test_fsq_saturates_into_the_extreme_digits():
    z = np.array([[-50.0, -50.0], [50.0, 50.0], [0.0, 0.0]])
    assert fsq_digits(z, (8, 5)).tolist() == [[0, 0], [7, 4], [4, 2]]


def test_residual_quantization_matches_a_greedy_brute_force_loop():
    rng = np.random.default_rng(2)
    books = rng.normal(0, 1, (3, 10, 4)) * np.array([1.0, 0.3, 0.1])[:, None, None]
    z = rng.normal(0, 1, (200, 4))
    ids = residual_quantize(z, books)
    for i, v in enumerate(z):   # oracle: one vector at a time, every entry's distance written out
        res = v.copy()
        for r in range(3):
            dists = [float(np.sum((res - books[r, k]) ** 2)) for k in range(10)]
            assert ids[i, r] == int(np.argmin(dists))
            res = res - books[r, ids[i, r]]
        assert np.allclose(residual_dequantize(ids[i], books), v - res)


# --- numpy forward against torch ----------------------------------------------------------------

def test_numpy_forward_equals_a_torch_mlp_with_the_same_weights():
    torch = pytest.importorskip("torch")
    tok = FSQTokenizer(T, D, groups=[[0, 2], [1]], n_latent=(2, 3), levels=(5, 4), hidden=16)
    tok.set_weights(random_weights(tok))
    x = smooth_chunks(50, 3)
    w = {k: torch.tensor(v, dtype=torch.float64) for k, v in tok.weights.items()}

    def mlp(prefix, h):
        for i in range(3):
            h = torch.nn.functional.linear(h, w[f"{prefix}.{i}.weight"].T, w[f"{prefix}.{i}.bias"])
            h = torch.nn.functional.silu(h) if i < 2 else h
        return h

    latents = tok.latents(x)
    for g, ch in enumerate([[0, 2], [1]]):
        xg = torch.tensor(x[:, :, ch].reshape(50, -1))
        assert np.allclose(latents[g].reshape(50, -1), mlp(f"group{g}.encoder", xg).numpy(), atol=1e-10)
    tokens = tok.encode(x)
    assert tokens.shape == (50, 5) and [s.start for s in tok.group_token_slices()] == [0, 2]
    back = tok.decode(tokens)
    q = digits_to_codes(ids_to_digits(tokens[:, 2:], (5, 4)), (5, 4)).reshape(50, -1)
    assert np.allclose(back[:, :, 1], mlp("group1.decoder", torch.tensor(q)).numpy(), atol=1e-10)


# --- fitting -------------------------------------------------------------------------------------

def test_round_trip_error_on_held_out_chunks(fitted, train):
    held_out = smooth_chunks(100, 9)
    trivial = ((held_out - train.mean(0)) ** 2).mean()       # predicting the mean chunk
    for name, bound in (("fsq", 0.15), ("rvq", 0.2)):
        tok = fitted[name]
        back = tok.decode(tok.encode(held_out))
        assert back.shape == held_out.shape
        assert ((back - held_out) ** 2).mean() < bound * trivial, name
        assert 0 < tok.fit_loss < bound * trivial


def test_fit_is_deterministic_for_a_seed(fitted, train):
    again = FSQTokenizer(T, n_latent=4, levels=(5, 5, 5), **TINY).fit(train)
    assert all(np.array_equal(again.weights[k], v) for k, v in fitted["fsq"].weights.items())
    other = FSQTokenizer(T, n_latent=4, levels=(5, 5, 5), **{**TINY, "seed": 1}).fit(train)
    first = "group0.encoder.0.weight"
    assert not np.array_equal(other.weights[first], fitted["fsq"].weights[first])
    rvq = ResidualVQTokenizer(T, n_latent=2, codebook_size=32, n_codebooks=3, code_dim=4, **TINY).fit(train)
    assert all(np.array_equal(rvq.weights[k], v) for k, v in fitted["rvq"].weights.items())


def test_rvq_uses_its_codebooks(fitted, train):
    tokens = fitted["rvq"].encode(train).reshape(-1, 2, 3)
    for r in range(3):   # dead entries were moved onto residuals: most of every level's entries are in use
        assert len(np.unique(tokens[:, :, r])) > 16, r


def test_save_load_reproduces_tokens_and_decodes(fitted, tmp_path):
    pytest.importorskip("safetensors")
    from safetensors.numpy import load

    x = smooth_chunks(20, 5)
    for tok in fitted.values():
        again = tokenizer_from_dict(json.loads(json.dumps(tok.to_dict())))
        assert type(again) is type(tok) and again.fit_loss == tok.fit_loss
        tokens = tok.encode(x)
        assert np.array_equal(again.encode(x), tokens) and np.array_equal(again.decode(tokens), tok.decode(tokens))
        path = tmp_path / f"{tok.type_name}.safetensors"
        path.write_bytes(tok.weights_bytes())
        assert {k: v.tolist() for k, v in load(path.read_bytes()).items()} == {
            k: v.tolist() for k, v in tok.weights.items()}


def test_encode_and_decode_need_neither_torch_nor_safetensors(fitted, tmp_path):
    path = tmp_path / "tok.json"
    path.write_text(json.dumps(fitted["rvq"].to_dict()))
    x = smooth_chunks(4, 6)
    np.save(tmp_path / "x.npy", x)
    code = ("import sys, json, numpy as np\n"
            "sys.modules['torch'] = None; sys.modules['safetensors'] = None\n"
            "from dsd_bench.tokenizers import tokenizer_from_dict\n"
            f"tok = tokenizer_from_dict(json.load(open({str(path)!r})))\n"
            f"x = np.load({str(tmp_path / 'x.npy')!r})\n"
            "print(json.dumps([tok.encode(x).tolist(), tok.decode(tok.encode(x)).tolist()]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    tokens, back = json.loads(out)
    assert tokens == fitted["rvq"].encode(x).tolist()
    assert np.array_equal(np.array(back), fitted["rvq"].decode(fitted["rvq"].encode(x)))


def test_fit_without_torch_names_the_extra(monkeypatch, train):
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(ImportError, match=r"FSQTokenizer.fit needs torch: pip install 'dsd-bench\[torch\]'"):
        FSQTokenizer(T, steps=1).fit(train)


# --- the safetensors format -------------------------------------------------------------------------

def test_safetensors_round_trip_with_the_reference_library():
    pytest.importorskip("safetensors")
    from safetensors.numpy import load, save

    tensors = {"w": np.arange(12, dtype=np.float32).reshape(3, 4), "i": np.array([-1, 2], np.int64),
               "s": np.array(2.5), "empty": np.zeros((0, 3), np.float32), "b": np.array([True, False])}
    for blob in (st.to_bytes(tensors, {"k": "v"}), save(tensors, {"k": "v"})):
        for got in (st.from_bytes(blob), load(blob)):
            assert set(got) == set(tensors)
            assert all(got[k].dtype == v.dtype and np.array_equal(got[k], v) for k, v in tensors.items())
        assert st.metadata(blob) == {"k": "v"}
    assert st.metadata(st.to_bytes({"a": np.zeros(1)})) == {}


def _blob(header: dict, body: bytes = b"") -> bytes:
    text = json.dumps(header).encode()
    return len(text).to_bytes(8, "little") + text + body


@pytest.mark.parametrize("blob, match", [
    ("text", r"expected bytes, received str"),
    (b"\x01\x00", r"expected at least 8 bytes \(the header length\), received 2"),
    ((500).to_bytes(8, "little") + b"{}", r"the header claims 500 bytes, but only 2 follow"),
    ((2).to_bytes(8, "little") + b"{x", r"not valid UTF-8 JSON"),
    (_blob([1, 2]), r"expected a JSON object as header, received list"),
    (_blob({"a": {"dtype": "F99", "shape": [1], "data_offsets": [0, 4]}}, b"\0" * 4),
     r"tensor 'a' has a malformed entry .*expected dtype"),
    (_blob({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 4]}}, b"\0" * 4),
     r"tensor 'a' of dtype F32 and shape \[2\] needs 8 bytes, received offsets \[0, 4\] in a 4-byte buffer"),
    (_blob({"a": {"dtype": "F32", "shape": [1], "data_offsets": [4, 8]}}, b"\0" * 8),
     r"contiguous and not overlap; a tensor starts at byte 4, expected 0"),
    (_blob({"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, b"\0" * 6),
     r"2 bytes after the last tensor; expected none"),
])
def test_safetensors_errors(blob, match):
    with pytest.raises(WeightsError, match=match):
        st.from_bytes(blob)


def test_safetensors_write_errors():
    with pytest.raises(WeightsError, match=r"tensor 'c': expected .* dtype among \['BOOL', .*received dtype "
                                           r"complex128"):
        st.to_bytes({"c": np.zeros(2, complex)})
    with pytest.raises(WeightsError, match=r"tensor '__metadata__': expected a name other than '__metadata__'"):
        st.to_bytes({"__metadata__": np.zeros(2)})


# --- errors --------------------------------------------------------------------------------------

@pytest.mark.parametrize("make, err, match", [
    (lambda: FSQTokenizer(levels=(8, 1)), ShapeError,
     r"levels: expected a non-empty list of integers >= 2, received \(8, 1\)"),
    (lambda: FSQTokenizer(levels=()), ShapeError, r"levels: .*received \(\)"),
    (lambda: FSQTokenizer(levels=5), ShapeError, r"levels: .*received 5"),
    (lambda: FSQTokenizer(n_latent=0), ShapeError, r"n_latent: expected an integer >= 1, received 0"),
    (lambda: FSQTokenizer(n_latent=(2, 2)), ShapeError, r"n_latent: expected one count per group \(1 groups\), "
                                                        r"received \[2, 2\]"),
    (lambda: FSQTokenizer(dim=3, groups=[[0], [1]]), ShapeError,
     r"groups: expected a partition of the 3 channels 0..2 \(each exactly once\), received \[\[0\], \[1\]\]"),
    (lambda: FSQTokenizer(dim=2, groups=[[0, 1], [1]]), ShapeError, r"partition of the 2 channels"),
    (lambda: FSQTokenizer(groups=[[0], []]), ShapeError, r"groups: expected non-empty channel groups"),
    (lambda: FSQTokenizer(lr=0.0), OutOfRangeError, r"lr: expected a positive finite learning rate, received 0.0"),
    (lambda: FSQTokenizer(lr=True), OutOfRangeError, r"lr: expected a positive finite learning rate, received True"),
    (lambda: FSQTokenizer(hidden=True), ShapeError, r"hidden: expected an integer >= 1, received True"),
    (lambda: ResidualVQTokenizer(codebook_size=1), ShapeError, r"codebook_size: expected an integer >= 2, received 1"),
    (lambda: ResidualVQTokenizer(n_codebooks=0), ShapeError, r"n_codebooks: expected an integer >= 1, received 0"),
])
def test_config_errors(make, err, match):
    with pytest.raises(err, match=match):
        make()


def test_use_before_fit_and_shape_errors(train):
    tok = FSQTokenizer(T, D, n_latent=2, levels=(5, 3))
    with pytest.raises(NotFittedError, match=r"FSQTokenizer: the encoder and decoder are not trained; call fit"):
        tok.encode(train)
    with pytest.raises(NotFittedError, match="call fit"):
        tok.decode(np.zeros((1, 2), int))
    with pytest.raises(NotFittedError, match="chunk length and dimension are unknown"):
        FSQTokenizer(T).tokens_per_chunk()
    with pytest.raises(ShapeError, match=r"chunk_len: this tokenizer's networks are for 8 steps, received 9"):
        tok.tokens_per_chunk(9, D)
    with pytest.raises(ShapeError, match=r"chunks: expected at least one chunk to train on, received shape "
                                         r"\(0, 8, 3\)"):
        tok.fit(np.zeros((0, T, D)))
    with pytest.raises(ShapeError, match=r"chunks: expected an array shaped \(\.\.\., 8, 3\).*\(5, 8, 2\)"):
        tok.fit(np.zeros((5, T, 2)))
    tok.set_weights(random_weights(tok))
    with pytest.raises(TokenError, match=r"expected ids in \[0, 15\), received 1 outside it at \(0, 1\)=15"):
        tok.decode(np.array([[0, 15]]))
    with pytest.raises(TokenError, match=r"expected an array shaped \(\.\.\., 2\).*received shape \(1, 3\)"):
        tok.decode(np.zeros((1, 3), int))
    rvq = ResidualVQTokenizer(T, D, n_latent=1, codebook_size=4, n_codebooks=2, code_dim=2, hidden=4)
    rvq.set_weights(random_weights(rvq))
    with pytest.raises(ShapeError, match=r"group: expected one of 0..0, received 1"):
        rvq.codebooks(1)


def test_weights_errors():
    tok = FSQTokenizer(T, D, n_latent=2, levels=(5, 3), hidden=4)
    good = random_weights(tok)
    missing = {k: v for k, v in good.items() if k != "group0.decoder.2.bias"}
    with pytest.raises(WeightsError, match=r"missing \['group0.decoder.2.bias'\], unexpected \[\]"):
        tok.set_weights(missing)
    with pytest.raises(WeightsError, match=r"unexpected \['extra'\]"):
        tok.set_weights({**good, "extra": np.zeros(1)})
    with pytest.raises(WeightsError, match=r"tensor 'group0.encoder.0.weight' expected finite floats of shape "
                                           r"\(24, 4\), received dtype float32 and shape \(4, 24\)"):
        tok.set_weights({**good, "group0.encoder.0.weight": good["group0.encoder.0.weight"].T})
    bad = good["group0.encoder.0.bias"].copy()
    bad[1] = np.nan
    with pytest.raises(WeightsError, match=r"tensor 'group0.encoder.0.bias' expected finite floats"):
        tok.set_weights({**good, "group0.encoder.0.bias": bad})
    d = tok.set_weights(good).to_dict()
    tampered = base64.b64decode(d["weights"]["data"])
    tampered = tampered[:-1] + bytes([tampered[-1] ^ 1])
    with pytest.raises(WeightsError, match=r"SHA-256 [0-9a-f]{64} does not match the recorded '[0-9a-f]{64}'"):
        FSQTokenizer.from_dict({**d, "weights": {**d["weights"], "data": base64.b64encode(tampered).decode()}})
    with pytest.raises(WeightsError, match="weights: expected base64 safetensors data"):
        FSQTokenizer.from_dict({**d, "weights": {**d["weights"], "data": "not base64!"}})
    with pytest.raises(UnknownNameError, match=r"FSQTokenizer.from_dict: expected type 'fsq', received 'rvq'"):
        FSQTokenizer.from_dict({**d, "type": "rvq"})
    assert tokenizer_from_dict({**d, "weights": None}).fitted is False
