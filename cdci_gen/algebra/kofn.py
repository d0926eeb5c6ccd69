"""k-of-n fusion: relaxed intersections with their exact confidence.

The relaxed intersection of ``n`` intervals at level ``k`` is the convex hull
of the points covered by at least ``k`` of them (``k = n``: the intersection;
``k = 1``: the hull of the union). It holds the truth whenever at least ``k``
intervals do, so under independence its risk is the Poisson-binomial tail
``P(at least n - k + 1 of the n intervals miss)``, computed exactly.

The sweep over the sorted end points is Marzullo's algorithm; Marzullo picks
the level from the data (the largest agreement), which leaves the output
without an a-priori confidence, so here the level ``k`` is always fixed in
advance. One sweep yields every level at once, in O(n log n).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from cdci_gen.algebra.interval import CI, trusted_ci
from cdci_gen.errors import ConfidenceError

__all__ = ["at_least_risk", "relaxed_intersection", "relaxed_intersections"]

_TINY = math.ulp(0.0)


def at_least_risk(risks: Sequence[float], k: int) -> float:
    """Risk that fewer than ``k`` of independent intervals hold the truth.

    Parameters
    ----------
    risks : sequence of float
        Risks ``r_i`` of the ``n`` intervals, each in [0, 1].
    k : int
        Level, ``1 <= k <= n``.

    Returns
    -------
    float
        ``P(#misses >= n - k + 1)`` for independent misses of probability
        ``r_i``: a sum of non-negative Poisson-binomial terms, so tiny risks
        keep full precision; a positive tail that underflows is returned as
        the smallest positive float, never 0.
    """
    n = len(risks)
    _check_level(k, n)
    misses = [1.0]
    for r in risks:
        q = 1.0 - r
        nxt = [q * misses[0]]
        nxt.extend(q * misses[j] + r * misses[j - 1] for j in range(1, len(misses)))
        nxt.append(r * misses[-1])
        misses = nxt
    risk = math.fsum(misses[n - k + 1 :])
    if risk == 0.0 and sum(1 for r in risks if r > 0.0) >= n - k + 1:
        return _TINY
    return risk


def relaxed_levels(
    lowers: Sequence[float], uppers: Sequence[float]
) -> list[tuple[float, float] | None]:
    """Hull ``(lo, hi)`` of the points covered by at least ``k`` intervals, for k = 1..n.

    Entry ``k - 1`` is ``None`` when no point is covered ``k`` times. Bounds
    are closed: intervals touching at one point both cover it.
    """
    n = len(lowers)
    left: list[float] = []
    depth = 0
    for x, kind in sorted([(lo, 0) for lo in lowers] + [(hi, 1) for hi in uppers]):
        if kind == 0:
            depth += 1
            if depth > len(left):
                left.append(x)
        else:
            depth -= 1
    right: list[float] = []
    depth = 0
    for x, kind in sorted([(-hi, 0) for hi in uppers] + [(-lo, 1) for lo in lowers]):
        if kind == 0:
            depth += 1
            if depth > len(right):
                right.append(-x)
        else:
            depth -= 1
    return [(left[k], right[k]) if k < len(left) else None for k in range(n)]


def relaxed_intersections(intervals: Sequence[CI]) -> list[CI]:
    """Relaxed intersections of independent intervals at every level k = 1..n.

    Parameters
    ----------
    intervals : sequence of CI
        ``n >= 1`` non-empty, independent confidence intervals.

    Returns
    -------
    list of CI
        Entry ``k - 1`` is the level-``k`` relaxed intersection with risk
        :func:`at_least_risk` ``(risks, k)``; :meth:`CI.empty` where no point
        is covered ``k`` times.
    """
    _check_inputs(intervals)
    risks = [iv.risk for iv in intervals]
    levels = relaxed_levels([iv.lower for iv in intervals], [iv.upper for iv in intervals])
    out = []
    for k, hull in enumerate(levels, start=1):
        risk = at_least_risk(risks, k)
        out.append(CI.empty(risk) if hull is None else trusted_ci(hull[0], hull[1], risk))
    return out


def relaxed_intersection(intervals: Sequence[CI], k: int) -> CI:
    """Hull of the points covered by at least ``k`` of independent intervals.

    Parameters
    ----------
    intervals : sequence of CI
        ``n >= 1`` non-empty, independent confidence intervals.
    k : int
        Level, ``1 <= k <= n``, fixed before looking at the data.

    Returns
    -------
    CI
        Holds the truth whenever ``k`` inputs do; risk
        :func:`at_least_risk` ``(risks, k)``; :meth:`CI.empty` where no
        point is covered ``k`` times.
    """
    _check_level(k, len(intervals))
    return relaxed_intersections(intervals)[k - 1]


def _check_level(k: int, n: int) -> None:
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= n:
        raise ConfidenceError(f"k-of-n: level k={k!r} is outside 1..{n}")


def _check_inputs(intervals: Sequence[CI]) -> None:
    if len(intervals) == 0:
        raise ConfidenceError("k-of-n: no intervals given")
    for i, iv in enumerate(intervals, start=1):
        if not isinstance(iv, CI):
            raise ConfidenceError(f"k-of-n: x{i} is a {type(iv).__name__}, not a CI")
        if iv.is_empty:
            raise ConfidenceError(f"k-of-n: x{i} is the empty interval")
