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
from collections.abc import Mapping, Sequence

import numpy as np

from cdci_gen.algebra.interval import CI, trusted_ci
from cdci_gen.errors import ConfidenceError

__all__ = [
    "add_misses",
    "at_least_risk",
    "exceed_risk",
    "relaxed_intersection",
    "relaxed_level_arrays",
    "relaxed_intersections",
]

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


def exceed_risk(instants: Sequence[Sequence[float]], limits: Mapping[int, int]) -> float:
    """Probability that some horizon holds more missing intervals than it allows.

    Over nested horizons, :func:`at_least_risk`'s tail: the risk of horizon
    fusion's family (docs/correction.md §6b).

    Parameters
    ----------
    instants : sequence of sequence of float
        The intervals' (readings') risks at each instant, newest instant
        first; they miss independently.
    limits : mapping int -> int
        Horizon length L (the newest L instants) -> the number of missing
        intervals allowed in it.

    Returns
    -------
    float
        ``P(exists L: #failed in the newest L instants > limits[L])``,
        exact (a dynamic programme over the miss count, in risk space: the
        result is a sum of non-negative products, tiny risks keep their
        digits; a positive result that underflows is the smallest float).
    """
    if not limits:
        return 0.0
    cap = max(limits.values()) + 1
    counts = [1.0] + [0.0] * cap  # P(count = c so far, no horizon exceeded); c = cap: c >= cap
    exceeded = 0.0
    possible = False
    seen = 0
    longest = max(limits)
    for length, risks in enumerate(instants, start=1):
        if length > longest:
            break
        seen += add_misses(counts, risks)
        allowed = limits.get(length)
        if allowed is not None:
            if seen > allowed:
                possible = True
            exceeded += math.fsum(counts[allowed + 1 :])
            for c in range(allowed + 1, cap + 1):
                counts[c] = 0.0
    if exceeded == 0.0 and possible:
        return _TINY
    return min(1.0, exceeded)


def add_misses(counts: list[float], risks: Sequence[float]) -> int:
    """Add independent intervals of these risks to a miss-count distribution, in place.

    ``counts[c]``: P(c misses), the last entry P(at least that many). Returns
    how many intervals of positive risk were added.
    """
    cap = len(counts) - 1
    added = 0
    for r in risks:
        if r <= 0.0:
            continue
        added += 1
        keep = 1.0 - r
        counts[cap] += counts[cap - 1] * r
        for c in range(cap - 1, 0, -1):
            counts[c] = counts[c] * keep + counts[c - 1] * r
        counts[0] *= keep
    return added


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


def relaxed_level_arrays(
    intervals: Sequence[tuple[np.ndarray, np.ndarray]], most: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`relaxed_levels` of many runs at once, at the levels ``n - a``, a = 0..most.

    Parameters
    ----------
    intervals : sequence of (lower, upper)
        The ``n`` intervals, each end an array over the runs; one with
        ``lower > upper`` covers no point.
    most : int
        How many of them may be left out.

    Returns
    -------
    lo, hi : ndarray, shape (most + 1, runs)
        Row ``a``, per run: the hull of the points at least ``n - a`` of the
        intervals cover (the sweeps of :func:`relaxed_levels`, an interval
        covering no point moved past every end); ``(inf, -inf)`` where no
        point is covered that often, ``(-inf, inf)`` where ``n - a <= 0``.
    """
    units, faults, plain = len(intervals), most, intervals
    if units == 1:
        # one interval: itself with none left out (void if empty), no constraint after
        lo, hi = (np.asarray(end, dtype=float) for end in plain[0])
        usable = lo <= hi
        out_lo = np.full((faults + 1, *lo.shape), -math.inf)
        out_hi = np.full_like(out_lo, math.inf)
        out_lo[0] = np.where(usable, lo, math.inf)
        out_hi[0] = np.where(usable, hi, -math.inf)
        return out_lo, out_hi
    lo = np.array([u[0] for u in plain])  # (units, runs)
    hi = np.array([u[1] for u in plain])
    usable = lo <= hi
    count = usable.sum(axis=0)
    kinds = np.broadcast_to(np.repeat([0, 1], lo.shape[0])[:, None], (2 * lo.shape[0], lo.shape[1]))
    ends = []
    for start, stop in ((lo, hi), (-hi, -lo)):
        values = np.concatenate([np.where(usable, start, math.inf),
                                 np.where(usable, stop, math.inf)])
        order = np.lexsort((kinds, values), axis=0)
        ordered = np.take_along_axis(values, order, axis=0)
        depth = np.cumsum(np.where(np.take_along_axis(kinds, order, axis=0) == 0, 1, -1), axis=0)
        ends.append((ordered, depth))
    (left, depth), (right, _) = ends
    deepest = np.where(left < math.inf, depth, 0).max(axis=0)  # placeholders: +inf
    out_lo = np.empty((faults + 1, lo.shape[1]))
    out_hi = np.empty_like(out_lo)
    for a in range(faults + 1):
        k = units - a
        if k <= 0:
            out_lo[a], out_hi[a] = -math.inf, math.inf
            continue
        at = np.argmax(depth >= k, axis=0)[None]
        void = (k > count) | (deepest < k)
        out_lo[a] = np.where(void, math.inf, np.take_along_axis(left, at, axis=0)[0])
        reach = np.argmax(ends[1][1] >= k, axis=0)[None]
        out_hi[a] = np.where(void, -math.inf, -np.take_along_axis(right, reach, axis=0)[0])
    return out_lo, out_hi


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
