"""The one rule of the verdicts page (:mod:`dsd_bench.studies.verdicts`): a measured interval against zero and
against the paper's value.

A claim of the paper is a signed difference ``B - A`` (DSD minus raw, mixture minus bridge-only, ...) with the
paper's value ``P``; the paper's side is the sign of ``P`` (or, for a claim the paper makes without a number,
the direction it states). The study measured the same difference with a 95 % interval ``[L, H]``. Then

* **replicated**: the interval excludes 0 on the paper's side (``L > 0`` when the paper's side is +,
  ``H < 0`` when it is -);
* **reversed**: the interval excludes 0 on the other side;
* **not replicated**: the interval contains 0 (``L <= 0 <= H``) and excludes the paper's value (``P < L`` or
  ``P > H``): the data rule out the paper's effect without showing one of their own;
* **inconclusive**: the interval contains 0 and the paper's value (or contains 0 and the paper gives no
  number): the study cannot tell the paper's effect from none.

An endpoint equal to 0 counts as containing 0. The size of the effect does not enter the word: the benchmark's
absolute levels are not the paper's (another policy, simulated suites), so the sign and its resolution are what
can carry over; :func:`paper_position` says separately whether ``P`` lies inside, above or below the interval.

>>> verdict(2.05, 6.3, paper=3.8), verdict(-9.9, -5.8, paper=3.9)
('replicated', 'reversed')
>>> verdict(-5.0, 5.0, paper=10.3), verdict(-15.0, 15.0, paper=10.3), verdict(-1.0, 1.0, side=+1)
('not replicated', 'inconclusive', 'inconclusive')
>>> paper_position(2.05, 6.3, 3.8), paper_position(-12.97, -2.85, -0.409), paper_position(1.0, 2.0, None)
('inside', 'above', '-')
"""

from __future__ import annotations

import math

__all__ = ["VERDICTS", "NOT_MEASURED", "verdict", "paper_position", "paper_side"]

VERDICTS = ("replicated", "not replicated", "reversed", "inconclusive")
#: What a row says instead of a verdict word when no committed study measured it.
NOT_MEASURED = "not measured"


def paper_side(paper: float | None = None, side: int | None = None) -> int:
    """The sign of the paper's claim: ``side`` when given (+1 or -1), else the sign of ``paper``.

    >>> paper_side(-0.409), paper_side(None, side=+1)
    (-1, 1)
    """
    from dsd_bench.errors import OutOfRangeError

    if side is not None:
        if side not in (-1, 1):
            raise OutOfRangeError(f"side: expected +1 or -1, received {side!r}")
        if paper is not None and paper != 0 and (paper > 0) != (side > 0):
            raise OutOfRangeError(f"side: {side:+d} contradicts the paper's value {paper!r}")
        return int(side)
    if paper is None or not math.isfinite(paper) or paper == 0:
        raise OutOfRangeError(f"paper: expected a nonzero finite value, or side=+1/-1 for a claim without a "
                              f"number, received paper={paper!r}")
    return 1 if paper > 0 else -1


def _check_interval(low: float, high: float) -> None:
    from dsd_bench.errors import OutOfRangeError

    if not (isinstance(low, (int, float)) and isinstance(high, (int, float))) or not (
            math.isfinite(low) and math.isfinite(high)) or low > high:
        raise OutOfRangeError(f"interval: expected finite low <= high, received [{low!r}, {high!r}]")


def verdict(low: float, high: float, paper: float | None = None, side: int | None = None) -> str:
    """The verdict word of a measured 95 % interval ``[low, high]`` against the paper's value ``paper`` (or, for a
    claim without a number, its direction ``side``): one of :data:`VERDICTS`, by the module's rule."""
    _check_interval(low, high)
    s = paper_side(paper, side)
    if low > 0 or high < 0:
        return "replicated" if (low > 0) == (s > 0) else "reversed"
    if paper is not None and (paper < low or paper > high):
        return "not replicated"
    return "inconclusive"


def paper_position(low: float, high: float, paper: float | None) -> str:
    """Where the paper's value lies against the interval: ``inside``, ``above`` (greater than ``high``),
    ``below`` (less than ``low``), or ``-`` when the paper gives no number."""
    _check_interval(low, high)
    if paper is None:
        return "-"
    return "above" if paper > high else "below" if paper < low else "inside"
