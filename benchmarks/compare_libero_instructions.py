"""The LIBERO-style suites' task instructions beside the real LIBERO's, task by task, with the differences.

Run: ``python benchmarks/compare_libero_instructions.py [--all]`` (any environment;
in the LIBERO one it also reads the installed ``libero`` package's tasks).

For each of Spatial, Object, Goal and LIBERO-10 it prints, per task index, the
instruction of dsd-bench's LIBERO-style suite (``DSD/LIBERO-{Spatial,Object,Goal}-v0``,
``DSD/LIBERO-Long-v1``), the real suite's (``libero-real-*``: the benchmark's task
map copied in :mod:`dsd_bench.envs.libero_reference`) and, where LIBERO is
installed, the installed package's, marking each row ``same`` or ``DIFFERS``; then
the step limits of both. ``--all`` adds the deprecated ``DSD/LIBERO-Long-v0`` against
LIBERO-10 (it differs: the reason it was replaced). Exits 1 when a current suite
differs, so CI can run it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import sys

from dsd_bench.envs.libero_real_tasks import real_instructions
from dsd_bench.envs.libero_tasks import suite_tasks

PAIRS = (("spatial", "spatial"), ("object", "object"), ("goal", "goal"), ("long", "10"))
"""(LIBERO-style suite, real suite)"""


def installed_instructions() -> dict[str, tuple[str, ...]] | None:
    """The installed LIBERO's instructions per real suite, or ``None`` where LIBERO is not installed."""
    if importlib.util.find_spec("libero") is None:
        return None
    from dsd_bench.wrappers.libero_config import import_libero
    from dsd_bench.wrappers.libero_real import REAL_SUITES

    bench = import_libero().benchmark
    with contextlib.redirect_stdout(io.StringIO()):   # "[info] using task orders ..."
        return {name: tuple(t.language for t in bench.get_benchmark(s.libero_name)(task_order_index=0).tasks)
                for name, s in REAL_SUITES.items()}


def compare(style: str, real: str, installed: dict | None) -> int:
    """Print one suite's table; return its number of differing rows."""
    from dsd_bench.wrappers.libero_real import REAL_SUITES

    specs = suite_tasks(style)
    ref = real_instructions(real)
    pkg = None if installed is None else installed[real]
    print(f"\n## LIBERO-style {style!r} vs libero-real-{real} ({REAL_SUITES[real].libero_name})\n")
    head = "| task | LIBERO-style | real LIBERO (dsd-bench's copy) |" + (" installed libero |" if pkg else "") + " |"
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    differ = 0
    for i in range(max(len(specs), len(ref))):
        mine = specs[i].instruction if i < len(specs) else "-"
        theirs = ref[i] if i < len(ref) else "-"
        same = mine == theirs and (pkg is None or pkg[i] == theirs)
        differ += not same
        cells = [str(i), mine, theirs] + ([pkg[i] if i < len(pkg) else "-"] if pkg else [])
        print("| " + " | ".join(cells) + f" | {'same' if same else 'DIFFERS'} |")
    steps = sorted({t.max_steps for t in specs})
    print(f"\nstep limit: LIBERO-style {steps}, real {REAL_SUITES[real].max_steps}; "
          f"{max(len(specs), len(ref)) - differ} of {len(ref)} instructions the same")
    return differ


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="also the deprecated DSD/LIBERO-Long-v0")
    args = parser.parse_args(argv)
    installed = installed_instructions()
    print("installed libero package: " + ("read" if installed else "not installed here (the data copy only)"))
    differ = {style: compare(style, real, installed) for style, real in PAIRS}
    if args.all:
        compare("long-v0", "10", installed)
    print("\n" + ("every current LIBERO-style instruction equals the real LIBERO's, in its order" if not any(
        differ.values()) else f"DIFFERENCES: {differ}"))
    return 1 if any(differ.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
