"""Named action codecs: representation (raw | DSD) + normalizer + tokenizer, chunk <-> tokens.

=========  ==============  ==========================================  =====================
name       representation  normalizer                                  tokenizer
=========  ==============  ==========================================  =====================
BIN        raw             :class:`~dsd_bench.actions.PercentileNormalizer`  uniform bins
DSD-BIN    DSD             :class:`~dsd_bench.actions.ScaleNormalizer`       uniform bins
BEAST      raw             percentile                                  B-spline (BEAST)
DSD-BEAST  DSD             scale                                       B-spline (BEAST)
FAST       raw             percentile                                  DCT + BPE (FAST)
DSD-FAST   DSD             scale                                       DCT + BPE (FAST)
FSQ        raw             percentile                                  learned, FSQ latent
DSD-FSQ    DSD             scale                                       learned, FSQ latent
VQ         raw             percentile                                  learned, residual VQ
DSD-VQ     DSD             scale                                       learned, residual VQ
=========  ==============  ==========================================  =====================

**Plugin tokenizers.** Every tokenizer registered as ``NAME``
(:func:`~dsd_bench.tokenizers.register_tokenizer` or the ``dsd_bench.tokenizers``
entry-point group; :mod:`dsd_bench.tokenizers.registry`) gives the codecs ``NAME``
(raw, percentile bounds, ``NAME[minmax]`` ...) and ``DSD-NAME`` (DSD, scale
normalizer, fixed direction bounds), like the built-ins above, which are registered
the same way; :func:`codec_names` lists them all. The codec drives a plugin through
:class:`~dsd_bench.codecs.families.GenericFamily` (its extra keyword options go to
the tokenizer's factory and into the codec JSON); its ``ordinal`` flag decides
whether ``median``/``expectation`` decodings apply.

**Learned codecs** (FSQ, VQ; :mod:`dsd_bench.tokenizers.learned`): an MLP encoder
and decoder trained with torch by :meth:`Codec.fit` (per-dataset statistics as for
the others, the networks on every dataset's normalized chunks, deterministic for
``seed``); encode and decode run in numpy. Options (:data:`~dsd_bench.codecs.codec.LEARNED_DEFAULTS`):
``n_latent`` latent vectors (FSQ 8, VQ 2), ``levels`` (FSQ, ``[8, 5, 5, 5]``: 1000
ids), ``codebook_size`` / ``n_codebooks`` / ``code_dim`` (VQ, 256 / 4 / 16),
``hidden`` (256), ``steps`` (1500), ``batch_size`` (256), ``lr`` (3e-3), ``seed`` (0),
and for the DSD variants ``split`` (default True): the scale and gripper channels
and the direction channels get separate networks and half of the latent vectors
each (the directions the odd one), so direction tokens do not depend on the
speed; ``split=False`` encodes the whole DSD chunk at once. A DSD variant sees the
DSD chunk with normalized scales and directions as they are, and decodes like
the other DSD codecs (below).

**Modules.** :mod:`~dsd_bench.codecs.names` (the names, their bounds options and their parsing),
:mod:`~dsd_bench.codecs.codec` (the :class:`Codec` class), :mod:`~dsd_bench.codecs.families` (what depends
on the tokenizer family: one object per family, which the codec delegates to); this module builds and loads codecs
(:func:`make_codec`, :func:`codec_from_json`) and re-exports the rest.

**Normalization.** Raw codecs use OpenVLA's ``BOUNDS_Q99`` (by default; see
*Raw bounds*) per dataset (``shared=False``, the default; ``shared=True`` pools
all datasets into one set of statistics); the gripper is masked out and passes
unchanged. DSD codecs
normalize only the scale channels (``s_pos``, ``s_ori``) of physical magnitudes,
with one set of parameters shared by all datasets (``shared=True``, the default,
for co-training) or one per dataset (``shared=False``, target-specific); the
direction channels keep their fixed bounds ``[-1, 1]`` and are never normalized.
``decode(tokens, dataset=name)`` denormalizes with that dataset's statistics
(target-specific denormalization); ``dataset`` may also be a
:class:`~dsd_bench.actions.DatasetStatistics` of a new target.

**Raw bounds.** ``bounds=(q_lo, q_hi)`` (raw codecs only) picks the quantiles
each dataset's actions are normalized between, computed by :meth:`Codec.fit`
(``0 <= q_lo < q_hi <= 1``); values outside them clip. Named options
(:data:`NAMED_BOUNDS`): ``q99`` = ``(0.01, 0.99)``, the default; ``q999`` =
``(0.001, 0.999)``; ``minmax`` = ``(0, 1)``, which clips no fitted value. The
bounds are part of the name, ``BIN`` (default), ``BIN[minmax]``, ``BIN[q999]``,
``BIN[q0.05-0.95]``, and :func:`make_codec` accepts those names
(:func:`parse_codec_name`); they are saved in the codec JSON. DSD codecs take
no bounds: their scale normalizer has ``low = 0`` (a magnitude's floor, which
decoding reads as "no motion") and ``high`` = the largest ``q99`` of the
physical magnitude across datasets, shared for co-training, so a two-sided
per-dataset ``(q_lo, q_hi)`` has no meaning there; passing one is an error.

>>> import numpy as np
>>> from dsd_bench.codecs import make_codec
>>> x = np.random.default_rng(1).normal(0, 0.01, (30, 20, 7))
>>> codec = make_codec("BIN[minmax]", chunk_len=20).fit({"toy": x})
>>> codec.name, codec.bounds
('BIN[minmax]', (0.0, 1.0))
>>> y = codec.normalize(x)[..., :6]                   # min/max: the extremes map to -1 and just below +1
>>> float(y.min()), bool(y.max() < 1)
(-1.0, True)
>>> make_codec("BEAST", bounds=(0.05, 0.95)).name
'BEAST[q0.05-0.95]'

**DSD options** (:mod:`~dsd_bench.codecs.dsd_options`; recorded in the name and the codec
JSON, defaults unchanged): ``null_direction="hold"`` (``DSD-BIN[hold]``, any DSD codec) gives a
still step the direction of its chunk's nearest moving step instead of ``e3``;
``direction_bounds="fitted"`` (``DSD-BEAST[fitdir]``) fits the direction control points'
bounds instead of pinning them to ``[-1, 1]``, which the B-spline overshoots at a turn.

>>> make_codec("DSD-BEAST", null_direction="hold", direction_bounds="fitted").name
'DSD-BEAST[hold,fitdir]'

**Token order** (one flat ``(..., L)`` int64 array per chunk; ``D`` is 7 raw or 9
DSD channels per arm, in :attr:`ActionLayout.raw_names` / ``dsd_names`` order):

* BIN, DSD-BIN: time-major, token ``t * D + c`` is channel ``c`` at step ``t``
  (``L = T * D``: 140 / 180 at ``T = 20``); vocabulary ``n_bins`` (256).
* BEAST, DSD-BEAST: control-point-major, token ``k * D + c`` is control point ``k``
  of channel ``c`` (``L = n_ctrl * D``: 70 / 90); vocabulary 256.
* FAST, DSD-FAST: BPE ids of the frequency-major DCT coefficient bytes, then one
  ``<eos>`` (id 1), then ``<pad>`` (id 0) up to ``L = T * D + 1`` (141 / 181);
  vocabulary as trained (1024 by default). A policy head predicts ``L``
  positions over ``vocab_size`` ids and stops at ``<eos>``.
* FSQ, DSD-FSQ: one id per latent vector (``L = n_latent``: 8), vocabulary
  ``prod(levels)`` (1000); split DSD: the scale/gripper group's ids, then the
  direction group's.
* VQ, DSD-VQ: per latent vector its ``n_codebooks`` residual ids, coarse first
  (``L = n_latent * n_codebooks``: 8), vocabulary ``codebook_size`` (256).

**Gripper** (it keeps its original encoding, as in the paper: the raw gripper
value, never normalized, is tokenized the same way in a codec and its DSD
counterpart):

* BIN, DSD-BIN: ``n_bins`` equal-width bins whose first and last *centres* are the
  smallest and largest gripper value seen by :meth:`Codec.fit` over all datasets,
  i.e. the range ``[g_min - w/2, g_max + w/2]`` with ``w = (g_max - g_min) / (n_bins - 1)``:
  a binary gripper (``-1/+1`` or ``0/1``) decodes exactly; other values within
  ``w / 2``; values outside are clipped. (A constant gripper gets ``g +- 1``.)
* BEAST, DSD-BEAST: a degree-0 (piecewise-constant) spline over ``n_ctrl`` equal
  pieces; each control point (the mean of its piece's steps) in 256 bins within
  the bounds fitted once by :meth:`Codec.fit`.
* FAST, DSD-FAST: one more channel of the DCT, as in upstream FAST.
* FSQ, VQ: one more input channel of the encoder (split DSD: of the scale group).

**Decoding DSD.** Decoded scales are clipped to ``[-1, 1]`` (a magnitude is never
negative), then denormalized, then :func:`~dsd_bench.actions.dsd_to_raw`
renormalizes each decoded direction. BEAST, FAST, FSQ and VQ can decode a direction of
near-zero norm (``< 1e-6``): it becomes ``e3`` with zero motion when its decoded
scale lies in the lowest bin (normalized ``<= -1 + 2 / n_bins``, a negligible
motion); otherwise :class:`~dsd_bench.errors.DecodeError` names the positions
(``strict=False`` zeroes those motions and warns instead).

>>> import numpy as np
>>> from dsd_bench.codecs import make_codec
>>> rng = np.random.default_rng(0)
>>> def chunks(speed):
...     a = rng.normal(0, speed, (50, 20, 7)); a[..., 6] = np.sign(a[..., 6]); return a
>>> data = {"bridge": chunks(0.01), "viola": chunks(0.03)}
>>> codec = make_codec("DSD-BIN", chunk_len=20).fit(data)
>>> codec.vocab_size, codec.tokens_per_chunk
(256, 180)
>>> tokens = codec.encode(data["bridge"][:2], dataset="bridge")
>>> tokens.shape
(2, 180)
>>> back = codec.decode(tokens, dataset="viola")
>>> back.shape
(2, 20, 7)
>>> np.array_equal(back[..., 6], data["bridge"][:2, :, 6])      # the gripper decodes exactly
True
"""

from __future__ import annotations

import json
import os

from dsd_bench.actions import ActionLayout, PercentileNormalizer, ScaleNormalizer
from dsd_bench.codecs.codec import FORMAT, LEARNED_DEFAULTS, Codec
from dsd_bench.codecs.names import (CODEC_NAMES, NAMED_BOUNDS, canonical_codec_name, codec_name_arg, codec_names,
                                    is_codec_name, parse_codec_name)
from dsd_bench.errors import StatisticsError, UnknownNameError
from dsd_bench.tokenizers import tokenizer_from_dict

__all__ = ["CODEC_NAMES", "NAMED_BOUNDS", "LEARNED_DEFAULTS", "Codec", "make_codec", "codec_from_json",
           "codec_names", "parse_codec_name",
           "is_codec_name", "canonical_codec_name", "codec_name_arg"]


def make_codec(name: str, chunk_len: int = 20, layout: ActionLayout | None = None, **options) -> Codec:
    """Build an unfitted codec by name (one of :func:`codec_names`); 7-D single-arm actions by default.

    ``name`` may carry raw bounds, ``"BIN[minmax]"`` (see :func:`parse_codec_name`).
    ``options``: ``shared``, ``n_bins`` (all), ``bounds`` (raw: a pair
    ``(q_lo, q_hi)`` or a key of :data:`NAMED_BOUNDS`), ``n_ctrl``, ``degree``
    (BEAST), ``scale``, ``vocab_size`` (FAST), ``null_direction``, ``direction_bounds``
    (DSD; see *DSD options*), and the learned codecs' options
    (FSQ, VQ; see *Learned codecs*); a plugin tokenizer's codec passes the options
    other than ``shared``, ``bounds`` and ``n_bins`` to the tokenizer's factory.

    >>> from dsd_bench.actions import ActionLayout
    >>> make_codec("BIN", chunk_len=5, layout=ActionLayout(rotation="none")).tokens_per_chunk
    20
    >>> make_codec("BIN", bounds=(0.001, 0.999)).name, make_codec("BIN[q999]").bounds
    ('BIN[q999]', (0.001, 0.999))
    """
    return Codec(name, chunk_len, layout, **options)


def codec_from_json(source) -> Codec:
    """Rebuild a codec from :meth:`Codec.to_json` output (a JSON string, a dict, or a path).

    The rebuilt codec produces identical tokens and decodes identically.
    """
    if isinstance(source, os.PathLike) or (isinstance(source, str) and not source.lstrip().startswith("{")):
        with open(source) as f:
            source = f.read()
    try:
        d = json.loads(source) if isinstance(source, str) else dict(source)
    except (json.JSONDecodeError, TypeError, ValueError) as exc:
        raise StatisticsError(f"codec JSON: not valid JSON ({exc})") from exc
    if d.get("format") != FORMAT:
        raise UnknownNameError(f"codec JSON: expected format {FORMAT!r}, received {d.get('format')!r}")
    codec = Codec(d["name"], d["chunk_len"], ActionLayout.from_dict(d["layout"]), shared=d["shared"],
                  bounds=d.get("bounds"), n_bins=d["n_bins"], **d.get("options", {}))
    codec.tokenizer = tokenizer_from_dict(d["tokenizer"])
    norm_cls = ScaleNormalizer if codec.representation == "dsd" else PercentileNormalizer
    codec.normalizers = {k: norm_cls.from_dict(v) for k, v in d.get("normalizers", {}).items()}
    codec.datasets = list(d.get("datasets", []))
    codec.fitted = bool(d.get("fitted"))
    return codec
