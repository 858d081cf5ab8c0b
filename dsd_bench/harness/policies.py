"""The policies the harness runs: the protocol, the built-in policies and checkpoint formats.

The protocol (``reset(task)``, ``act(observation)``) is documented in
:mod:`dsd_bench.experts.protocol`; :class:`TaskInfo` is re-exported here.

``dsd-bench run --policy`` accepts ``scripted`` (the suite's scripted expert),
``random``, a checkpoint directory, ``module:factory`` (``factory(suite=...,
codec=...)`` builds a user's policy), or ``ws://HOST:PORT``, a policy served by
``dsd-bench serve`` (:class:`~dsd_bench.serving.remote.RemotePolicy`). A policy whose
call cannot be made at all (a lost connection) raises :class:`PolicyCallError`: the
harness then records the episode as failed to run, not as a failure of the policy.

A checkpoint directory names its format in ``config.json`` (``{"format": NAME, ...}``);
the harness finds the loader for that format in :data:`CHECKPOINT_FORMATS` (a
:class:`~dsd_bench.registry.Registry`) that the packages providing it fill, through
:func:`register_checkpoint_format` or the ``dsd_bench.checkpoint_formats`` entry-point
group, so the harness never imports the learned baselines itself:

>>> register_checkpoint_format("my-format", lambda path, **kw: RandomPolicy())
>>> sorted(checkpoint_formats())
['dsd-bench-sb3', 'dsd-bench-vla', 'my-format']
>>> CHECKPOINT_FORMATS.unregister("my-format")   # leave the registry as it was
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np

from dsd_bench.errors import ArgumentTypeError, DSDBenchError, UnknownNameError
from dsd_bench.experts.protocol import TaskInfo
from dsd_bench.registry import Registry

__all__ = ["TaskInfo", "RandomPolicy", "load_policy", "STATE_CLIPS", "check_state_clip", "BUILTIN_POLICIES",
           "register_checkpoint_format", "checkpoint_formats", "load_checkpoint", "CheckpointFormatError",
           "CHECKPOINT_FORMATS_GROUP", "PolicyCallError", "is_remote", "CHECKPOINT_FORMATS", "REMOTE_CLIENTS", "REMOTE_CLIENTS_GROUP"]

BUILTIN_POLICIES = ("scripted", "random")
REMOTE_SCHEMES = ("ws://", "wss://")
CHECKPOINT_FORMATS_GROUP = "dsd_bench.checkpoint_formats"


def _check_loader(name: str, loader) -> None:
    if not callable(loader):
        raise ArgumentTypeError(f"checkpoint format {name!r}: expected a callable loader, received "
                                f"{type(loader).__name__}")


CHECKPOINT_FORMATS = Registry(CHECKPOINT_FORMATS_GROUP, "checkpoint format", check=_check_loader)
"""format name -> ``loader(DIR, **kw)``: registered in process, or an entry point loaded on first use"""

REMOTE_CLIENTS_GROUP = "dsd_bench.remote_clients"
REMOTE_CLIENTS = Registry(REMOTE_CLIENTS_GROUP, "remote policy client", check=_check_loader,
                          builtins={"ws": "dsd_bench.serving.remote:RemotePolicy",
                                    "wss": "dsd_bench.serving.remote:RemotePolicy"})
"""URL scheme -> ``client(URL, suite=..., codec=..., **kw)`` of ``--policy SCHEME://...``: the built-in ``ws``/``wss``
client is :class:`dsd_bench.serving.remote.RemotePolicy`, found by name like any checkpoint format's loader, so
that the harness never imports the serving room that sits above it"""


class CheckpointFormatError(DSDBenchError, ValueError):
    """A checkpoint directory whose ``config.json`` is missing, unreadable or names no known format."""


class PolicyCallError(DSDBenchError, ConnectionError):
    """The policy could not be called (its server is unreachable, the connection was lost): the episode failed
    to run; it says nothing about the policy."""


def is_remote(spec) -> bool:
    """Whether ``--policy spec`` names a served policy (``ws://HOST:PORT`` or ``wss://...``)."""
    return isinstance(spec, str) and spec.startswith(REMOTE_SCHEMES)


def register_checkpoint_format(name: str, loader) -> None:
    """Make ``--policy DIR`` load checkpoints whose ``config.json`` says ``"format": name`` with ``loader(DIR, **kw)``."""
    if not isinstance(name, str) or not name:
        raise UnknownNameError(f"checkpoint format: expected a non-empty name, received {name!r}")
    CHECKPOINT_FORMATS.register(name, loader, replace=True)   # a later registration wins, as it always has


def checkpoint_formats() -> dict:
    """Every known format, ``{name: where it came from}``: registered loaders and ``dsd_bench.checkpoint_formats``
    entry points (not loaded: :meth:`Registry.origins <dsd_bench.registry.Registry.origins>`)."""
    return CHECKPOINT_FORMATS.origins()


STATE_CLIPS = ("none", "range")
"""how a state policy's state input is bounded before the network sees it: ``none`` (as it arrives) or ``range``
(each channel clipped to the training demos' [min, max], ``dataset_statistics.json``'s ``proprio``)"""


def check_state_clip(value) -> str:
    """``value`` if it is one of :data:`STATE_CLIPS`, else a one-line error naming it.

    >>> check_state_clip("range")
    'range'
    >>> check_state_clip("minmax")
    Traceback (most recent call last):
    ...
    dsd_bench.errors.UnknownNameError: state_clip: expected one of ['none', 'range'], received 'minmax'
    """
    if not isinstance(value, str) or value not in STATE_CLIPS:
        raise UnknownNameError(f"state_clip: expected one of {list(STATE_CLIPS)}, received {value!r}")
    return value


def load_checkpoint(path, **kwargs):
    """The policy of a checkpoint directory, by the format its ``config.json`` names."""
    path = Path(path)
    config_file = path / "config.json"
    try:
        fmt = json.loads(config_file.read_text()).get("format")
    except FileNotFoundError:
        raise CheckpointFormatError(f"checkpoint {str(path)!r}: expected a config.json naming its format, "
                                    "found none (train one with `dsd-bench train`)") from None
    except (json.JSONDecodeError, AttributeError, UnicodeDecodeError) as exc:
        raise CheckpointFormatError(f"checkpoint {str(path)!r}: config.json is not a JSON object ({exc})") from exc
    if fmt not in CHECKPOINT_FORMATS:
        raise CheckpointFormatError(f"checkpoint {str(path)!r}: format {fmt!r} is unknown; expected one of "
                                    f"{CHECKPOINT_FORMATS.names()} (is the package that writes it installed?)")
    return CHECKPOINT_FORMATS.get(fmt)(path, **kwargs)


class RandomPolicy:
    """Uniform random raw actions inside the env's action box, one chunk of ``chunk_len`` at a time."""

    name = "random"

    def __init__(self, chunk_len: int = 1):
        self.chunk_len = chunk_len
        self._rng = None

    def reset(self, task: TaskInfo) -> None:
        self._rng = np.random.default_rng(task.seed)
        self._low = np.asarray(task.action_low if task.action_low is not None else [-1.0] * task.action_dim)
        self._high = np.asarray(task.action_high if task.action_high is not None else [1.0] * task.action_dim)

    def act(self, observation) -> np.ndarray:
        return self._rng.uniform(self._low, self._high, (self.chunk_len, self._low.shape[0]))


def load_policy(spec: str, suite, codec=None, *, decode: str | None = None, temperature: float | None = None,
                state_clip: str | None = None):
    """Build a policy from ``--policy``: ``scripted``, ``random``, a checkpoint directory, ``module:factory`` or
    ``ws://HOST:PORT``.

    ``decode``/``temperature``: how a token policy reads its tokens from the
    distributions it predicts (:mod:`dsd_bench.tokenizers.decoding`); ``None`` means
    not chosen (the policy's own default: ``"argmax"`` and 1 for the reference VLA).
    An unknown name raises :class:`~dsd_bench.errors.UnknownNameError` before
    anything loads.

    * a checkpoint directory: its format's loader receives ``decode=`` and
      ``temperature=`` (the ones given) as keyword arguments (loaders take
      ``**kwargs``);
    * ``module:factory``: ``factory(suite=..., codec=..., decode=..., temperature=...)``,
      the two only for a non-default choice (``decode`` other than ``"argmax"``,
      ``temperature`` other than 1), so factories without those parameters keep
      working; a factory that cannot take a non-default one raises
      :class:`~dsd_bench.tokenizers.decoding.DecodingError`;
    * ``ws://HOST:PORT``: a :class:`~dsd_bench.serving.remote.RemotePolicy`; the codec and the
      decoding are the server's, and a ``codec`` or a non-default ``decode``/``temperature``
      other than the server's is refused;
    * ``state_clip``: ``"range"`` clips a checkpoint policy's state input to its training demos' range
      (:class:`~dsd_bench.baselines.vla.policy.VLAPolicy`); passed to the checkpoint's loader only when
      ``"range"``, and refused with one line for every other kind of policy (it cannot be applied to them);
    * ``scripted`` and ``random`` emit actions, not tokens: a non-default ``decode``
      or ``temperature`` raises :class:`~dsd_bench.tokenizers.decoding.DecodingError`
      (the harness records their decoding as ``"n/a"``).

    >>> load_policy("random", None, decode="sample")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    dsd_bench.tokenizers.decoding.DecodingError: decode: policy 'random' emits actions, not tokens, so
    decode='sample' (temperature=1.0) does not apply; expected the default decode='argmax', ...
    """
    import inspect

    from dsd_bench.tokenizers.decoding import DECODINGS, DecodingError, check_decoding, check_temperature

    def _accepts_keywords(fn, kwargs: dict) -> bool:   # True when the signature cannot be read
        try:
            params = inspect.signature(fn).parameters.values()
        except (TypeError, ValueError):
            return True
        names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        return any(p.kind == p.VAR_KEYWORD for p in params) or set(kwargs) <= names

    t = None if temperature is None else check_temperature(temperature)
    if state_clip is not None and check_state_clip(state_clip) != "none" and not Path(spec).is_dir():
        raise ArgumentTypeError(f"state_clip: {state_clip!r} clips a checkpoint's state input to its training demos' "
                                f"range, and policy {spec!r} is not a checkpoint directory; expected "
                                "state_clip='none' (or --policy CHECKPOINT_DIR)")
    if decode is not None:
        check_decoding(decode, temperature=1.0 if t is None else t)
    given = {k: v for k, v in (("decode", decode), ("temperature", t)) if v is not None}
    non_default = {k: v for k, v in given.items() if v != {"decode": DECODINGS[0], "temperature": 1.0}[k]}
    if spec in BUILTIN_POLICIES and non_default:
        raise DecodingError(f"decode: policy {spec!r} emits actions, not tokens, so decode={decode or DECODINGS[0]!r} "
                            f"(temperature={1.0 if t is None else t}) does not apply; expected the default "
                            f"decode={DECODINGS[0]!r}, temperature=1.0 (recorded as 'n/a')")
    if is_remote(spec):
        client = REMOTE_CLIENTS.get(spec.partition("://")[0])
        return client(spec, suite=suite, codec=codec, **given)
    if spec == "random":
        return RandomPolicy()
    if spec == "scripted":
        return suite.make_scripted_policy()
    if Path(spec).is_dir():
        return load_checkpoint(spec, **given, **({"state_clip": state_clip} if state_clip not in (None, "none")
                                                 else {}))
    if ":" in spec:
        module, _, attr = spec.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise UnknownNameError(f"policy {spec!r}: cannot import {attr!r} from module {module!r} ({exc})") from exc
        if not callable(factory):
            raise ArgumentTypeError(f"policy {spec!r}: {attr} is a {type(factory).__name__}, not callable; expected "
                                    "a factory(suite=..., codec=...) that returns a policy")
        if non_default and not _accepts_keywords(factory, non_default):
            raise DecodingError(f"decode: policy {spec!r}: {attr}() takes no {'/'.join(f'{k}=' for k in non_default)} "
                                f"parameter, so {non_default} cannot be applied; expected a factory(suite=, codec=, "
                                "decode=, temperature=) (or run with the default decoding)")
        kwargs = {"suite": suite.name, "codec": codec, **non_default}
        try:   # the signature is checked, not the call: a TypeError from inside the factory keeps its traceback
            signature = inspect.signature(factory)
        except (TypeError, ValueError):   # no signature to read (some builtins): called as it is
            signature = None
        if signature is not None:
            try:
                signature.bind(**kwargs)
            except TypeError as exc:
                raise ArgumentTypeError(f"policy {spec!r}: {attr}{signature} cannot be called as {attr}("
                                        f"{', '.join(f'{k}=...' for k in kwargs)}) ({exc}); expected a "
                                        "factory(suite=..., codec=...) that returns a policy") from None
        return factory(**kwargs)
    raise UnknownNameError(f"policy: expected one of {list(BUILTIN_POLICIES)}, a checkpoint directory, or "
                           f"'module:factory', or 'ws://HOST:PORT' (a policy served by `dsd-bench serve`), "
                           f"received {spec!r}")
