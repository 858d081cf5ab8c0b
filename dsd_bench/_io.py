"""Small file helpers shared across the package (internal)."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path

LOCK_FILE = ".lock"


def write_json_atomic(path, data, indent: int | None = 2) -> None:
    """Write JSON to ``path`` through a temporary file and ``os.replace`` (readers never see half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(data, f, indent=indent)
            f.flush()
            os.fsync(f.fileno())

    write_atomic(path, write)


def write_atomic(path, write) -> None:
    """Call ``write(tmp)`` on a temporary name beside ``path``, then move it onto ``path`` (``os.replace``):
    an interrupted write never leaves a half-written file under the real name."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def sha256_file(path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def exclusive_directory(directory, what: str):
    """Hold ``directory/.lock`` exclusively while writing into ``directory`` (created if missing); a second
    writer, in any process of this machine, gets :class:`~dsd_bench.errors.DirectoryBusyError` at once.
    Yields a callable that removes the lock file (for a writer that leaves nothing behind). Without
    ``fcntl`` (Windows) there is no lock.

    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> with exclusive_directory(d, "--out"):  # doctest: +ELLIPSIS
    ...     with exclusive_directory(d, "--out"):
    ...         pass
    Traceback (most recent call last):
    ...
    dsd_bench.errors.DirectoryBusyError: --out ...: another process is writing to it (it holds .../.lock); ...
    """
    from dsd_bench.errors import DirectoryBusyError

    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield lambda: None
        return
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_FILE
    f = open(path, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise DirectoryBusyError(f"{what} {str(directory)!r}: another process is writing to it (it holds {path}); "
                                 "expected one writer at a time: wait for it to finish or stop it") from None
    try:
        yield lambda: path.unlink(missing_ok=True)
    finally:
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()
