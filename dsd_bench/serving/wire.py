"""The wire format of served policies: msgpack with numpy arrays, as openpi's ``msgpack_numpy`` writes them.

An array travels as the map ``{b"__ndarray__": True, b"data": <bytes, C order>,
b"dtype": <dtype.str, e.g. "<f4">, b"shape": [...]}`` and a numpy scalar as
``{b"__npgeneric__": True, b"data": <Python value>, b"dtype": ...}``, so that
``openpi_client.msgpack_numpy`` reads what :func:`packb` writes and :func:`unpackb`
reads what openpi-client sends. Nothing is ever unpickled, and :func:`unpackb`
checks everything it rebuilds, unlike openpi's decoder (which hands any dtype
string to ``np.ndarray(buffer=...)``):

* only boolean, integer, unsigned, floating-point and string dtypes (kinds
  ``b i u f U S``); object, void (structured) and complex arrays are refused, since an
  object array rebuilt from bytes would hold arbitrary pointers;
* the shape is a list of at most 32 integers >= 0 whose product times the item size
  is exactly the length of ``data``;
* msgpack extension types are refused; nesting is bounded by msgpack's own stack.

A malformed message raises :class:`WireError` naming what was wrong. Arrays come
back writable (a copy of the message's bytes). Tuples come back as lists
(msgpack has one array type).

>>> import numpy as np
>>> msg = packb({"state": np.arange(3, dtype=np.float32), "instruction": "go", "n": np.int64(2)})
>>> obs = unpackb(msg)
>>> obs["state"].dtype, obs["state"].tolist(), obs["instruction"], type(obs["n"]).__name__
(dtype('float32'), [0.0, 1.0, 2.0], 'go', 'int64')
>>> unpackb(packb({"x": np.array([None], dtype=object)}))  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.serving.wire.WireError: array dtype 'object': expected a boolean, integer, ...; object, void and complex arrays are refused
"""

from __future__ import annotations

import math

import numpy as np

from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.extras import require

__all__ = ["WireError", "packb", "unpackb", "SAFE_KINDS"]

SAFE_KINDS = "biufUS"
_MAX_DIMS = 32
_ARRAY, _SCALAR = b"__ndarray__", b"__npgeneric__"


class WireError(DSDBenchError, ValueError):
    """A message that is not valid msgpack-numpy, or holds an array this format refuses."""


def _msgpack():
    return require("msgpack", "serve", "a served policy (dsd-bench serve, --policy ws://...)")


def _refuse_dtype(dtype) -> WireError:
    return WireError(f"array dtype {str(dtype)!r}: expected a boolean, integer, unsigned, float or string dtype "
                     f"(kinds {SAFE_KINDS!r}); object, void and complex arrays are refused")


def _default(obj):
    if isinstance(obj, (np.ndarray, np.generic)):
        if obj.dtype.kind not in SAFE_KINDS:
            raise _refuse_dtype(obj.dtype)
        if isinstance(obj, np.ndarray):
            return {_ARRAY: True, b"data": np.ascontiguousarray(obj).tobytes(), b"dtype": obj.dtype.str,
                    b"shape": list(obj.shape)}
        return {_SCALAR: True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot send a {type(obj).__name__} to a served policy; expected numpy arrays, numbers, "
                    "strings, bytes, lists and dicts")


def packb(obj) -> bytes:
    """``obj`` (dicts, lists, strings, numbers, numpy arrays and scalars) as one msgpack message."""
    try:
        return _msgpack().packb(obj, default=_default, use_bin_type=True)
    except WireError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise WireError(f"cannot pack the message: {exc}") from None


def _dtype(text) -> np.dtype:
    if not isinstance(text, (str, bytes)) or len(text) > 32:
        raise WireError(f"array dtype: expected a numpy dtype string such as '<f4', received {text!r:.40}")
    try:
        dtype = np.dtype(text.decode() if isinstance(text, bytes) else text)
    except (TypeError, ValueError, UnicodeDecodeError) as exc:
        raise WireError(f"array dtype: {text!r:.40} is not a numpy dtype ({exc})") from None
    if dtype.kind not in SAFE_KINDS or dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        raise _refuse_dtype(dtype)
    return dtype


def _hook(obj: dict):
    if _ARRAY in obj:
        dtype, data, shape = _dtype(obj.get(b"dtype")), obj.get(b"data"), obj.get(b"shape")
        if not isinstance(data, bytes):
            raise WireError(f"array data: expected bytes, received {type(data).__name__}")
        if (not isinstance(shape, list) or len(shape) > _MAX_DIMS
                or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)):
            raise WireError(f"array shape: expected a list of at most {_MAX_DIMS} integers >= 0, received "
                            f"{shape!r:.60}")
        if math.prod(shape) * dtype.itemsize != len(data):
            raise WireError(f"array of shape {tuple(shape)} and dtype {dtype.str}: expected "
                            f"{math.prod(shape) * dtype.itemsize} bytes of data, received {len(data)}")
        return np.frombuffer(data, dtype=dtype).reshape(shape).copy()
    if _SCALAR in obj:
        dtype, value = _dtype(obj.get(b"dtype")), obj.get(b"data")
        if not isinstance(value, (bool, int, float, str, bytes)):
            raise WireError(f"numpy scalar data: expected a number or string, received {type(value).__name__}")
        if dtype.kind in "iu" and not (isinstance(value, int)
                                       and np.iinfo(dtype).min <= value <= np.iinfo(dtype).max):
            raise WireError(f"numpy scalar: {value!r:.40} is not a {dtype.str} (an integer in "
                            f"[{np.iinfo(dtype).min}, {np.iinfo(dtype).max}])")
        try:
            return dtype.type(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise WireError(f"numpy scalar: {value!r:.40} is not a {dtype.str} ({exc})") from None
    return obj


def _refuse_ext(code, data):
    raise WireError(f"msgpack extension type {code}: not accepted (expected plain msgpack with numpy arrays)")


def unpackb(data: bytes):
    """The object of one msgpack message, its numpy arrays rebuilt and checked; else :class:`WireError`."""
    msgpack = _msgpack()
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"message: expected a binary msgpack frame, received {type(data).__name__}")
    try:
        return msgpack.unpackb(data, object_hook=_hook, ext_hook=_refuse_ext, raw=False)
    except WireError:
        raise
    except (ValueError, TypeError) as exc:   # msgpack's ExtraData, FormatError and StackError are ValueErrors
        raise WireError(f"message: not a valid msgpack message ({type(exc).__name__}: {str(exc)[:80]})") from None
