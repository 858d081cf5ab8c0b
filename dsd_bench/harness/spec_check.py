"""Declared action conventions, checked before the first episode of a run.

A suite declares its :class:`~dsd_bench.actions.spec.ActionSpec` (:attr:`Suite.action_spec
<dsd_bench.suites.suite.Suite.action_spec>`); a policy may declare its own as an ``action_spec`` attribute (an
``ActionSpec`` or its dict), a served one in the ``action_spec`` of its server's metadata
(:mod:`dsd_bench.serving.serve`). :func:`check_action_spec` compares them while the run is planned:

* the policy declares nothing, or what it declares agrees with the suite: the run plays as it always has;
* a mismatch that :class:`~dsd_bench.actions.spec.ActionConversion` converts (rotation format, gripper range or
  sign, units) plays converted only with ``convert_actions`` (``dsd-bench run --convert-actions``);
* any other mismatch (frame, delta/absolute, control rate, chunk length, arms, a missing channel), and a
  convertible one without ``convert_actions``, is refused in one line naming each field, unless
  ``ignore_spec`` (``--ignore-spec``) plays it as it is.

Both flags are settings of the run (``run.json`` and its hash, when set), and each is refused where it has
nothing to do, so that two runs of the same actions never differ in their settings. The outcome goes to the
summary's ``action_spec`` block: the suite's spec, the policy's, the mismatches and ``outcome`` (``not
declared``, ``match``, ``converted``, ``ignored`` or ``converted, rest ignored``).

>>> from dsd_bench.actions.spec import ActionSpec
>>> from dsd_bench.suites.suite import get_suite
>>> class RotvecPolicy:
...     action_spec = ActionSpec(rotation="rotvec")
>>> check_action_spec(get_suite("lighttrack"), RotvecPolicy(), label="mine")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.harness.spec_check.ActionSpecError: action spec: policy 'mine' declares rotation='rotvec' (suite: 'rpy') for suite 'lighttrack'; convertible: pass --convert-actions ...
>>> check = check_action_spec(get_suite("lighttrack"), RotvecPolicy(), convert=True, label="mine")
>>> check.outcome, check.conversion is not None
('converted', True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsd_bench.actions.spec import ActionConversion, ActionSpec, compare_specs
from dsd_bench.errors import ArgumentTypeError, DSDBenchError

__all__ = ["ActionSpecError", "SpecCheck", "check_action_spec", "declared_spec", "ConvertedPolicy"]


class ActionSpecError(DSDBenchError, ValueError):
    """A policy's declared action conventions disagree with its suite's, and the run does not say what to do."""


def declared_spec(policy, label: str = "policy") -> ActionSpec | None:
    """The ``action_spec`` a policy declares (an :class:`ActionSpec` or its dict), or ``None``.

    >>> declared_spec(object()) is None, declared_spec(type("P", (), {"action_spec": {"mode": "delta"}})()).mode
    (True, 'delta')
    """
    spec = getattr(policy, "action_spec", None)
    if spec is None or isinstance(spec, ActionSpec):
        return spec
    if isinstance(spec, dict):
        return ActionSpec.from_dict(spec)
    raise ArgumentTypeError(f"policy {label!r}: action_spec: expected an ActionSpec, its dict or None, received "
                            f"{type(spec).__name__}")


@dataclass(frozen=True)
class SpecCheck:
    """What :func:`check_action_spec` found and decided."""

    suite: ActionSpec
    policy: ActionSpec | None
    mismatches: tuple
    outcome: str
    conversion: ActionConversion | None = None

    def to_dict(self) -> dict:
        """The summary's ``action_spec`` block."""
        return {"suite": self.suite.to_dict(), "policy": None if self.policy is None else self.policy.to_dict(),
                "mismatches": [{"field": m.field, "policy": _json(m.policy), "suite": _json(m.suite),
                                "convertible": m.convertible} for m in self.mismatches],
                "outcome": self.outcome}


def _json(value):
    return list(value) if isinstance(value, tuple) else value


def check_action_spec(suite, policy, *, convert: bool = False, ignore: bool = False,
                      label: str = "policy") -> SpecCheck:
    """Compare ``policy``'s declared spec with ``suite``'s and decide (see the module docstring); else raise
    :class:`ActionSpecError` in one line naming the fields and the flag that would let the run go on."""
    declared = declared_spec(policy, label)
    mismatches = tuple(() if declared is None else compare_specs(declared, suite.action_spec))
    where = f"policy {label!r}"
    if not mismatches:
        needless = [flag for flag, on in (("--convert-actions", convert), ("--ignore-spec", ignore)) if on]
        if needless:
            why = "declares no action spec" if declared is None else "declares the suite's action conventions"
            raise ActionSpecError(f"{' and '.join(needless)}: {where} {why}, so there is nothing to "
                                  f"{'convert' if convert else 'ignore'}; drop {' and '.join(needless)}")
        return SpecCheck(suite.action_spec, declared, (), "not declared" if declared is None else "match")
    fixed = [m for m in mismatches if not m.convertible]
    soft = [m for m in mismatches if m.convertible]
    text = ", ".join(m.describe() for m in mismatches)
    head = f"action spec: {where} declares {text} for suite {suite.name!r}"
    if convert and not soft:
        raise ActionSpecError(f"{head}; --convert-actions: none of these can be converted (only "
                              "rotation, gripper and units can): fix the declaration, or pass --ignore-spec instead")
    if fixed and not ignore:
        names = ", ".join(m.field for m in fixed)
        raise ActionSpecError(f"{head}; {names} cannot be converted: fix the policy or its declaration, or pass "
                              "--ignore-spec to play it as it is")
    if convert and ignore and not fixed:
        raise ActionSpecError(f"{head}; --ignore-spec: --convert-actions converts all of these, so there is nothing "
                              "left to ignore; drop --ignore-spec")
    if soft and not convert and not ignore:
        raise ActionSpecError(f"{head}; convertible: pass --convert-actions to convert them, or --ignore-spec to "
                              "play the actions unconverted")
    conversion = None
    if convert:
        convertible_only = ActionSpec(**{m.field: m.policy for m in soft})
        conversion = ActionConversion(convertible_only.filled(suite.action_spec), suite.action_spec)
    outcome = ("converted, rest ignored" if fixed else "converted") if convert else "ignored"
    return SpecCheck(suite.action_spec, declared, mismatches, outcome, conversion)


class ConvertedPolicy:
    """``policy`` with each chunk it returns (decoded first, if it emits tokens) mapped by ``conversion``.

    Every other attribute is the policy's own; ``act_batch`` exists when the policy has one.

    >>> from dsd_bench.suites.suite import get_suite
    >>> class Open:
    ...     def reset(self, task): pass
    ...     def act(self, observation): return np.array([[0.0] * 6 + [1.0]])   # Bridge V2: 1 opens
    >>> suite = get_suite("bridge")
    >>> wrapped = ConvertedPolicy(Open(), ActionConversion(ActionSpec(gripper=(1, 0)), suite.action_spec))
    >>> wrapped.act(None)[0, 6]
    -1.0
    """

    outputs = "actions"

    def __init__(self, policy, conversion: ActionConversion, codec=None, dataset=None):
        self._policy, self._conversion, self._codec, self._dataset = policy, conversion, codec, dataset

    def _decoded(self, out):
        if getattr(self._policy, "outputs", "actions") == "tokens":
            out = np.asarray(self._codec.decode(np.asarray(out)[None], dataset=self._dataset))[0]
        return out

    def reset(self, task) -> None:
        self._policy.reset(task)

    def act(self, observation) -> np.ndarray:
        return self._conversion(self._decoded(self._policy.act(observation)))

    def __getattr__(self, name):
        if name.startswith("__") or name in ("_policy", "_conversion", "_codec", "_dataset"):
            raise AttributeError(name)
        value = getattr(self._policy, name)
        if name == "act_batch" and callable(value):
            return lambda observations, rngs=None: [self._conversion(c) for c in value(observations, rngs)]
        return value
