"""The tokenizer registry: name -> a :class:`~dsd_bench.tokenizers.base.ChunkTokenizer` subclass or factory.

A tokenizer registered as ``NAME`` gives the codecs ``NAME`` (raw actions; ``NAME[minmax]`` ... with other raw
bounds) and ``DSD-NAME`` (see :mod:`dsd_bench.codecs`). The registry is a :class:`~dsd_bench.registry.Registry`
on the entry-point group ``dsd_bench.tokenizers``: a package declares its tokenizers in its ``pyproject.toml``,

.. code-block:: toml

    [project.entry-points."dsd_bench.tokenizers"]
    MULAW = "my_package.tokenizers:MuLawTokenizer"

and code registers one in process with :func:`register_tokenizer`. The built-ins (BIN, BEAST, FAST, FSQ, VQ) are
declared the same way in dsd-bench's own ``pyproject.toml``; a source checkout used without installing it (no
package metadata on ``sys.path``) registers them in process instead, so they are there either way.

The object is called as ``obj(chunk_len=T, dim=D, **options)`` (a class is its own factory) and must return a
``ChunkTokenizer`` whose ``type_name`` is set, so that codec JSON can rebuild it (:func:`tokenizer_from_dict`).

>>> "BIN" in tokenizer_names(), get_tokenizer("BIN").__name__
(True, 'UniformBinTokenizer')
>>> register_tokenizer("DSD-X", get_tokenizer("BIN"))
Traceback (most recent call last):
...
dsd_bench.errors.UnknownNameError: tokenizer name: expected a name without a 'DSD-' prefix, brackets or spaces (it becomes the codecs NAME and DSD-NAME), received 'DSD-X'
"""

from __future__ import annotations


from dsd_bench.errors import ArgumentTypeError, UnknownNameError
from dsd_bench.registry import Registry, RegistryError
from dsd_bench.tokenizers.base import ChunkTokenizer, registered_type

__all__ = ["GROUP", "BUILTIN_TOKENIZERS", "TOKENIZERS", "register_tokenizer", "get_tokenizer", "tokenizer_names",
           "tokenizer_origins", "check_tokenizer_name"]

GROUP = "dsd_bench.tokenizers"
#: The built-in tokenizers and their entry-point values (as declared in pyproject.toml).
BUILTIN_TOKENIZERS = {"BIN": "dsd_bench.tokenizers.uniform:UniformBinTokenizer",
                      "BEAST": "dsd_bench.tokenizers.bspline:BSplineTokenizer",
                      "FAST": "dsd_bench.tokenizers.fast:FASTTokenizer",
                      "FSQ": "dsd_bench.tokenizers.fsq:FSQTokenizer",
                      "VQ": "dsd_bench.tokenizers.rvq:ResidualVQTokenizer"}


def check_tokenizer_name(name) -> str:
    """``name`` if it can name a tokenizer (and so the codecs ``NAME`` and ``DSD-NAME``); raises otherwise.

    >>> check_tokenizer_name("MULAW")
    'MULAW'
    """
    if not isinstance(name, str) or not name or name.startswith("DSD-") or any(c in name for c in "[] \t\n"):
        raise UnknownNameError("tokenizer name: expected a name without a 'DSD-' prefix, brackets or spaces (it "
                               f"becomes the codecs NAME and DSD-NAME), received {name!r}")
    return name


def _check(name, obj) -> None:
    check_tokenizer_name(name)
    if isinstance(obj, type):
        if not issubclass(obj, ChunkTokenizer):
            raise ArgumentTypeError(f"tokenizer {name!r}: expected a ChunkTokenizer subclass or a factory "
                                    f"returning one, received the class {obj.__qualname__}")
        registered_type(obj, f"tokenizer {name!r}")
    elif isinstance(obj, ChunkTokenizer) or not callable(obj):
        raise ArgumentTypeError(f"tokenizer {name!r}: expected a ChunkTokenizer subclass or a factory returning "
                                f"one (called as obj(chunk_len=T, dim=D, **options)), received "
                                f"{type(obj).__name__} {obj!r}")


#: built-ins stand in for their entry points where no metadata declares them (a bare source checkout)
TOKENIZERS = Registry(GROUP, "tokenizer", check=_check, builtins=BUILTIN_TOKENIZERS)


def register_tokenizer(name: str, obj, *, replace: bool = False) -> None:
    """Register ``obj`` (a ``ChunkTokenizer`` subclass or factory) as ``name`` in this process.

    A name that is already known (a built-in, an installed plugin, an earlier registration) is refused unless
    ``replace=True``; :meth:`TOKENIZERS.unregister <dsd_bench.registry.Registry.unregister>` forgets it again.
    """
    check_tokenizer_name(name)
    if name in TOKENIZERS and not replace:
        raise RegistryError(f"tokenizer {name!r} is already registered ({TOKENIZERS.origins()[name]}); pass "
                            "replace=True to overwrite it")
    TOKENIZERS.register(name, obj, replace=True)


def get_tokenizer(name: str):
    """The class or factory registered as ``name`` (loading its entry point on first use)."""
    return TOKENIZERS.get(name)


def tokenizer_names() -> list[str]:
    """Every registered tokenizer name: the built-ins first, in their order, then the others sorted."""
    names = TOKENIZERS.names()
    return [n for n in BUILTIN_TOKENIZERS if n in names] + [n for n in names if n not in BUILTIN_TOKENIZERS]


def tokenizer_origins() -> dict[str, str]:
    """``{name: where it came from}`` in :func:`tokenizer_names` order (package and version, or in process)."""
    origins = TOKENIZERS.origins()
    return {n: origins[n] for n in tokenizer_names()}
