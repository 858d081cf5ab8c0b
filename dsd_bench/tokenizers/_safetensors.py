"""The safetensors format in numpy: named arrays <-> bytes, without the ``safetensors`` package (or torch).

Layout (https://github.com/huggingface/safetensors): an unsigned little-endian
64-bit header length ``N``, ``N`` bytes of JSON (padded with spaces to a multiple
of 8) mapping each name to ``{"dtype", "shape", "data_offsets": [begin, end]}``
(offsets into the byte buffer that follows) plus an optional ``"__metadata__"``
of strings, then the little-endian, C-ordered data. Nothing is executed on read:
the header is JSON and the data are raw numbers, checked against it.

>>> import numpy as np
>>> blob = to_bytes({"w": np.arange(6, dtype=np.float32).reshape(2, 3)}, {"kind": "demo"})
>>> from_bytes(blob)["w"]
array([[0., 1., 2.],
       [3., 4., 5.]], dtype=float32)
>>> metadata(blob)
{'kind': 'demo'}
"""

from __future__ import annotations

import json
import struct

import numpy as np

from dsd_bench.errors import WeightsError

__all__ = ["to_bytes", "from_bytes", "metadata", "DTYPES"]

DTYPES = {"F64": "<f8", "F32": "<f4", "F16": "<f2", "I64": "<i8", "I32": "<i4", "I16": "<i2", "I8": "i1",
          "U8": "u1", "BOOL": "?"}
_CODES = {np.dtype(v): k for k, v in DTYPES.items()}
_MAX_HEADER = 100_000_000


def to_bytes(tensors: dict, meta: dict | None = None) -> bytes:
    """``{name: array}`` (and string metadata) -> one safetensors buffer; names in sorted order."""
    header, chunks, offset = {}, [], 0
    if meta:
        header["__metadata__"] = {str(k): str(v) for k, v in meta.items()}
    for name in sorted(tensors):
        arr = np.asarray(tensors[name])
        code = _CODES.get(arr.dtype.newbyteorder("<"))
        if code is None or name == "__metadata__":
            raise WeightsError(f"tensor {name!r}: expected a name other than '__metadata__' and a dtype among "
                               f"{sorted(DTYPES)}, received dtype {arr.dtype}")
        data = np.ascontiguousarray(arr, dtype=DTYPES[code]).tobytes()
        header[name] = {"dtype": code, "shape": list(arr.shape), "data_offsets": [offset, offset + len(data)]}
        chunks.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + b"".join(chunks)


def _header(blob) -> tuple[dict, int]:
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise WeightsError(f"safetensors: expected bytes, received {type(blob).__name__}")
    if len(blob) < 8:
        raise WeightsError(f"safetensors: expected at least 8 bytes (the header length), received {len(blob)}")
    (n,) = struct.unpack("<Q", bytes(blob[:8]))
    if n > min(_MAX_HEADER, len(blob) - 8):
        raise WeightsError(f"safetensors: the header claims {n} bytes, but only {len(blob) - 8} follow the length")
    try:
        header = json.loads(bytes(blob[8:8 + n]).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WeightsError(f"safetensors: the header is not valid UTF-8 JSON ({exc})") from None
    if not isinstance(header, dict):
        raise WeightsError(f"safetensors: expected a JSON object as header, received {type(header).__name__}")
    return header, 8 + n


def metadata(blob) -> dict:
    """The ``__metadata__`` strings of a safetensors buffer (``{}`` when it has none)."""
    return dict(_header(blob)[0].get("__metadata__") or {})


def from_bytes(blob) -> dict[str, np.ndarray]:
    """A safetensors buffer -> ``{name: array}`` (copies); raises :class:`WeightsError` on a malformed one."""
    header, start = _header(blob)
    body = memoryview(blob)[start:]
    out, spans = {}, []
    for name, info in header.items():
        if name == "__metadata__":
            continue
        try:
            dtype = np.dtype(DTYPES[info["dtype"]])
            shape = tuple(int(s) for s in info["shape"])
            begin, end = (int(o) for o in info["data_offsets"])
        except (KeyError, TypeError, ValueError):
            raise WeightsError(f"safetensors: tensor {name!r} has a malformed entry {info!r}; expected dtype (one "
                               f"of {sorted(DTYPES)}), shape and data_offsets") from None
        size = dtype.itemsize * int(np.prod(shape, dtype=np.int64))
        if min(shape, default=0) < 0 or not 0 <= begin <= end <= len(body) or end - begin != size:
            raise WeightsError(f"safetensors: tensor {name!r} of dtype {info['dtype']} and shape {list(shape)} needs "
                               f"{size} bytes, received offsets [{begin}, {end}] in a {len(body)}-byte buffer")
        out[name] = np.frombuffer(body[begin:end], dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))
        spans.append((begin, end))
    spans.sort()
    covered = 0
    for begin, end in spans:
        if begin != covered:
            raise WeightsError(f"safetensors: tensor data must be contiguous and not overlap; a tensor starts at "
                               f"byte {begin}, expected {covered}")
        covered = end
    if covered != len(body):
        raise WeightsError(f"safetensors: {len(body) - covered} bytes after the last tensor; expected none")
    return out
