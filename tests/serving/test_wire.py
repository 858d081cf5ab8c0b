"""The msgpack-numpy wire format: openpi-compatible both ways, and strict about what it rebuilds."""

import msgpack
import numpy as np
import pytest

from dsd_bench.serving.wire import WireError, packb, unpackb

openpi_msgpack = pytest.importorskip("openpi_client.msgpack_numpy")

DTYPES = [np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64, np.float16,
          np.float32, np.float64]


def _arrays():
    rng = np.random.default_rng(0)
    out = {np.dtype(d).name: (rng.normal(0, 100, (3, 2)) > 0 if d is np.bool_ else
                              rng.normal(0, 50, (3, 2)).astype(d) if np.dtype(d).kind == "f" else
                              rng.integers(np.iinfo(d).min, np.iinfo(d).max, (3, 2), dtype=d, endpoint=True))
           for d in DTYPES}
    out.update({"image": rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), "empty": np.zeros((0, 7)),
                "scalar0d": np.array(2.5), "bigendian": np.arange(4, dtype=">f8"),
                "strided": np.arange(12.0).reshape(3, 4)[:, ::2], "text": np.array(["ab", "c"]),
                "bytes": np.array([b"x", b"yz"])})
    return out


def _same(a, b):
    assert type(a) is type(b) and a.dtype == b.dtype and a.shape == b.shape
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("direction", ["ours->openpi", "openpi->ours", "ours->ours"])
def test_every_dtype_round_trips_with_openpi_msgpack_numpy(direction):
    message = {**_arrays(), "instruction": "trace the triangle", "options": {"init_state": 3, "flag": None},
               "n": np.int64(7), "x": np.float32(0.5), "ok": np.bool_(True), "nested": [1, 2.5, "s"]}
    pack = openpi_msgpack.packb if direction.startswith("openpi") else packb
    unpack = openpi_msgpack.unpackb if direction.endswith("openpi") else unpackb
    got = unpack(pack(message))
    assert set(got) == set(message)
    for key, value in message.items():
        if isinstance(value, (np.ndarray, np.generic)):
            if isinstance(value, np.ndarray):
                _same(np.asarray(got[key]), value)
            else:
                assert type(got[key]) is type(value) and got[key] == value
        else:
            assert got[key] == value
    if direction.endswith("ours"):
        assert all(got[k].flags.writeable for k in _arrays())   # copies, not views of the message


def _crafted(**fields):
    base = {b"__ndarray__": True, b"data": b"\x00" * 8, b"dtype": "<f8", b"shape": [1]}
    return msgpack.packb({"x": {**base, **{k.encode(): v for k, v in fields.items()}}}, use_bin_type=True)


@pytest.mark.parametrize("fields, match", [
    (dict(dtype="|O"), r"array dtype 'object': expected a boolean, integer, unsigned, float or string dtype .*"
                       r"object, void and complex arrays are refused"),
    (dict(dtype="|V8"), r"array dtype '\|V8': expected a boolean"),
    (dict(dtype="<c16", data=b"\x00" * 16), r"array dtype 'complex128': expected"),
    (dict(dtype="[('a', '<f8')]"), r"array dtype: .* is not a numpy dtype|array dtype '.*': expected"),
    (dict(dtype="f8,f8", data=b"\x00" * 16), r"array dtype .*: expected a boolean"),
    (dict(dtype="nonsense"), r"array dtype: 'nonsense' is not a numpy dtype"),
    (dict(dtype=5), r"array dtype: expected a numpy dtype string such as '<f4', received 5"),
    (dict(dtype="<f8" * 20), r"array dtype: expected a numpy dtype string"),
    (dict(shape=[2]), r"array of shape \(2,\) and dtype <f8: expected 16 bytes of data, received 8"),
    (dict(shape=[-1]), r"array shape: expected a list of at most 32 integers >= 0, received \[-1\]"),
    (dict(shape=[1] * 33), r"array shape: expected a list of at most 32 integers"),
    (dict(shape="1"), r"array shape: expected a list"),
    (dict(shape=[True]), r"array shape: expected a list"),
    (dict(data="text"), r"array data: expected bytes, received str"),
])
def test_malformed_or_unsafe_arrays_are_refused(fields, match):
    with pytest.raises(WireError, match=match):
        unpackb(_crafted(**fields))


def test_scalars_strings_and_messages_that_are_not_msgpack():
    scalar = {b"__npgeneric__": True, b"data": [1], b"dtype": "<f8"}
    with pytest.raises(WireError, match=r"numpy scalar data: expected a number or string, received list"):
        unpackb(msgpack.packb(scalar, use_bin_type=True))
    with pytest.raises(WireError, match=r"numpy scalar: 300 is not a \|u1"):
        unpackb(msgpack.packb({**scalar, b"data": 300, b"dtype": "|u1"}, use_bin_type=True))
    with pytest.raises(WireError, match=r"array dtype 'object'"):
        unpackb(msgpack.packb({**scalar, b"data": 1, b"dtype": "|O"}, use_bin_type=True))
    with pytest.raises(WireError, match=r"message: expected a binary msgpack frame, received str"):
        unpackb("a text frame")
    with pytest.raises(WireError, match=r"message: not a valid msgpack message \(ExtraData"):
        unpackb(b"\x01\x02garbage")
    with pytest.raises(WireError, match=r"message: not a valid msgpack message"):
        unpackb(b"\x91" * 100_000 + b"\x01")   # nested deeper than msgpack's stack
    with pytest.raises(WireError, match=r"msgpack extension type 5: not accepted"):
        unpackb(msgpack.packb(msgpack.ExtType(5, b"x")))
    with pytest.raises(WireError, match=r"message: not a valid msgpack message"):
        unpackb(msgpack.packb({1: 2}))   # map keys are strings or bytes


def test_packing_refuses_what_it_cannot_send():
    with pytest.raises(WireError, match=r"array dtype 'complex128': expected"):
        packb({"x": np.zeros(2, complex)})
    with pytest.raises(WireError, match=r"array dtype 'object'"):
        packb([np.array([{}], dtype=object)])
    with pytest.raises(WireError, match=r"cannot send a set to a served policy; expected numpy arrays"):
        packb({"x": {1, 2}})
