"""Field docstrings of a dataclass (CleanRL style): the string literal under each field is its ``--help``.

A base module: the run config (``eval``), the training config (``baselines``) and the
study configs (``studies``) all read their help text here.

>>> from dsd_bench.baselines.vla.config import TrainConfig
>>> field_docs(TrainConfig)["steps"]
'optimizer steps'
"""

from __future__ import annotations

import ast
import inspect
from dataclasses import is_dataclass

from dsd_bench.errors import ArgumentTypeError

__all__ = ["field_docs"]


def _own_docs(cls) -> dict[str, str]:
    """The docstrings of the fields ``cls`` itself declares (whitespace runs folded to one space)."""
    tree = ast.parse(inspect.getsource(cls).lstrip())
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def field_docs(cls) -> dict[str, str]:
    """``{field: docstring}`` of a dataclass whose fields are each followed by a string literal; a subclass sees
    the docs of the fields it inherits too (its own win).

    >>> field_docs(3)
    Traceback (most recent call last):
    ...
    dsd_bench.errors.ArgumentTypeError: field_docs: expected a dataclass (the class itself), received 3
    """
    if not (isinstance(cls, type) and is_dataclass(cls)):
        raise ArgumentTypeError(f"field_docs: expected a dataclass (the class itself), received {cls!r}")
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if is_dataclass(klass) and klass is not object:
            docs.update(_own_docs(klass))
    return docs
