"""Wrapped intervals: an angle read modulo a period, and its copies.

A reading of an angle modulo ``period`` (``Sensor(period=...)``) says the
state lies in one of the copies ``[lower + period*k, upper + period*k]``;
the correction takes one interval (docs/observer.md, "Angles"). Horizon
fusion's relaxed intersections of wrapped intervals (:func:`relaxed_level`,
:func:`anchored_level`, :func:`wrapped_level_bounds`) are built on those
copies and on :mod:`cdci_gen.algebra.kofn` (docs/correction.md §6b).

Pure functions of intervals (floats, or arrays of one shape); the observer
(``cdci_gen.observer``) holds the state they are applied to.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cdci_gen.algebra.kofn import relaxed_level_arrays, relaxed_levels

__all__ = [
    "VOID",
    "anchored_level",
    "copies_or_free",
    "nearest_copies",
    "nearest_representative",
    "relaxed_level",
    "wrapped_level_bounds",
]

VOID = "void"
"""A constraint no hypothesis of its kind satisfies (the readings kept do not meet)."""


def nearest_representative(
    lower: float, upper: float, period: float, around_lower: float, around_upper: float
) -> tuple[float, float] | None:
    """The copy ``[lower, upper] + period*k`` of an angle reading to combine with ``around``.

    The copy chosen is the one meeting the interval ``[around_lower,
    around_upper]`` (the state's prediction) when exactly one does, else the
    one whose mid-point is nearest the prediction's (no copy meets it: its
    intersection with any copy is empty). Any copy holds the angle exactly
    when the reading does, so unions are sound with any choice; an
    intersection with the prediction is the intersection with the whole set
    of copies only when at most one copy meets it, hence:

    A prediction at least ``period`` wider than the reading holds every
    angle (any interval a period wide does, whatever its risk): with it the
    copy is the one lying wholly inside it nearest its mid-point, so that its
    intersection with the prediction is the whole copy, which holds the
    angle exactly when the reading does.

    Returns
    -------
    (lower, upper) or None
        The chosen copy, widened outwards by the rounding of the shift (a
        few ulps, the float ``period`` included) when it moved; None when
        the reading says nothing usable: it spans a whole period, or two
        copies meet the prediction and none lies wholly inside it (a
        prediction about a period wide).
    """
    if not upper - lower < period:
        return None
    if math.isinf(around_lower) or math.isinf(around_upper):
        return _inside(lower, upper, period, around_lower, around_upper)
    # the copies k meeting the prediction, counted with a margin for the
    # rounding of these quotients: a copy that touches the prediction within
    # rounding counts as meeting it (the reading is then dropped, not guessed)
    largest = max(abs(around_lower), abs(around_upper), abs(lower), abs(upper), period)
    margin = 4.0 * math.ulp(largest)
    first = math.ceil((around_lower - upper - margin) / period)
    last = math.floor((around_upper - lower + margin) / period)
    if last > first:
        return _inside(lower, upper, period, around_lower, around_upper)
    if last == first:
        k = first
    else:
        k = round((around_lower + around_upper - lower - upper) / (2.0 * period))
    return _shifted(lower, upper, period, k)


def nearest_copies(
    lower: np.ndarray, upper: np.ndarray, period: float, around_lower: np.ndarray,
    around_upper: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`nearest_representative` of each element (arrays of one shape).

    The same floats as :func:`nearest_representative` element by element:
    the common case (a finite prediction meeting at most one copy) in numpy
    with the same operations in the same order, the others element by
    element.

    Returns
    -------
    lo, hi : ndarray
        Each reading's copy; the reading's own ends where it has none.
    found : ndarray of bool
        False where no copy is usable, or the reading is not finite (no reading).
    """
    lo, hi = np.array(lower, dtype=float), np.array(upper, dtype=float)
    a_lo = np.broadcast_to(np.asarray(around_lower, dtype=float), lo.shape)
    a_hi = np.broadcast_to(np.asarray(around_upper, dtype=float), lo.shape)
    with np.errstate(invalid="ignore", over="ignore"):
        usual = (np.isfinite(lo) & (hi - lo < period) & np.isfinite(a_lo) & np.isfinite(a_hi))
        largest = np.maximum(np.maximum(np.maximum(np.abs(a_lo), np.abs(a_hi)),
                                        np.maximum(np.abs(lo), np.abs(hi))), period)
        margin = 4.0 * np.spacing(largest)
        first = np.ceil((a_lo - hi - margin) / period)
        last = np.floor((a_hi - lo + margin) / period)
        usual &= last <= first
        k = np.where(last == first, first,
                     np.rint((a_lo + a_hi - lo - hi) / (2.0 * period)))
    found = np.ones(lo.shape, dtype=bool)
    if usual.any():
        moved = usual & (k != 0)
        if moved.any():
            k, low, high = k[moved], lo[moved], hi[moved]
            low, high = low + k * period, high + k * period
            slack = np.abs(k) * math.ulp(period) \
                + 2.0 * np.spacing(np.maximum(np.abs(low), np.abs(high)))
            lo[moved], hi[moved] = low - slack, high + slack
    flat_lo, flat_hi, flat_found = lo.reshape(-1), hi.reshape(-1), found.reshape(-1)
    for k in np.flatnonzero(~usual.reshape(-1)).tolist():
        a = float(flat_lo[k])
        copy_ = nearest_representative(a, float(flat_hi[k]), period, float(a_lo.flat[k]),
                                       float(a_hi.flat[k])) if math.isfinite(a) else None
        if copy_ is None:
            flat_found[k] = False
        else:
            flat_lo[k], flat_hi[k] = copy_
    return lo, hi, found


def _shifted(lower: float, upper: float, period: float, k: int) -> tuple[float, float]:
    """Copy ``k``, widened by the rounding of its shift."""
    if k == 0:
        return lower, upper
    shift = k * period
    lo, hi = lower + shift, upper + shift
    slack = abs(k) * math.ulp(period) + 2.0 * math.ulp(max(abs(lo), abs(hi)))
    return lo - slack, hi + slack


def _inside(
    lower: float, upper: float, period: float, around_lower: float, around_upper: float
) -> tuple[float, float] | None:
    """The copy lying wholly inside ``around`` (checked on the widened floats) nearest its middle.

    None when ``around`` is not at least a period wider than the reading.
    """
    if not around_upper - around_lower >= period + (upper - lower):
        return None
    if math.isinf(around_lower) or math.isinf(around_upper):
        if around_lower == -math.inf and around_upper == math.inf:
            k = 0
        elif around_lower == -math.inf:
            k = min(0, math.floor((around_upper - upper) / period))
        else:
            k = max(0, math.ceil((around_lower - lower) / period))
    else:
        k = round((around_lower + around_upper - lower - upper) / (2.0 * period))
    for step in (0, 1, -1):  # the rounding of the quotients may miss by one
        lo, hi = _shifted(lower, upper, period, k + step)
        if around_lower <= lo and hi <= around_upper:
            return lo, hi
    return None


def copies_or_free(
    lower: np.ndarray, upper: np.ndarray, period: float, around_lo: np.ndarray,
    around_hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each wrapped interval's copy nearest ``around`` (:func:`nearest_copies`).

    ``(-inf, inf)`` where no copy is usable (no constraint).
    """
    lo, hi, found = nearest_copies(lower, upper, period, around_lo, around_hi)
    lo[~found], hi[~found] = -math.inf, math.inf
    return lo, hi


def anchored_level(plain: tuple, wrapped: tuple, anchors: tuple, a: int) -> Any:
    """A quantity's constraint with at most ``a`` units left out: (lo, hi), None or VOID.

    ``plain``: its units not wrapped, ``(lo, hi)``; ``wrapped``: ``(lo, hi,
    period)``; ``anchors``: each wrapped unit's copy around the box
    (:func:`nearest_representative`, None: no usable copy). With several
    wrapped units, choosing every one around the box alone can split correct
    units between two copies of the angle (a box at least a period wide
    whose mid-point is about half a period from it), and the relaxed
    intersection would then call a true hypothesis void. So each wrapped
    unit in turn is the *anchor*: its copy is chosen around the box and
    every other wrapped unit's around that copy (a correct anchor's copy
    holds a copy of the angle in the box, and every correct unit then has
    its copy holding the same one); the result is the hull over the
    anchors (any anchor without a usable copy: the wrapped units
    constrain nothing).
    """
    free = (-math.inf, math.inf)
    if len(wrapped) > 1 and None in anchors:  # an anchor without a copy: they say nothing
        anchors = (None,) * len(wrapped)
    if len(wrapped) == 1 or None in anchors:
        intervals = [*plain, *(free if copy_ is None else copy_ for copy_ in anchors)]
        return relaxed_level(intervals, a)
    out: Any = VOID
    for j, anchor in enumerate(anchors):
        intervals = list(plain)
        for i, (lo, hi, period) in enumerate(wrapped):
            copy_ = anchor if i == j else nearest_representative(lo, hi, period, *anchor)
            intervals.append(free if copy_ is None else copy_)
        bound = relaxed_level(intervals, a)
        if bound is None:
            return None
        if bound is not VOID:
            out = bound if out is VOID else (min(out[0], bound[0]), max(out[1], bound[1]))
    return out


def wrapped_level_bounds(plain: list, period: float, faults: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~cdci_gen.algebra.kofn.relaxed_level_arrays` of three or more wrapped readings.

    (Of a quantity read modulo a period: a wrapped derived quantity.)

    Moving every reading to its copy nearest the first one can split correct
    readings between two copies when the first failed about half a period
    away, and their relaxed intersection would then miss (or call void) a
    true hypothesis. So each reading in turn is the anchor, the others moved
    to their copies nearest it (a correct anchor: every correct reading on
    the same copy of the value), and the result is the hull over the
    anchors, each anchor's bounds moved to their copy nearest the first's
    (any copy holds the value when one does; no usable copy: no constraint).
    Two readings need none of this (a correct one is kept whole by the hull
    of one left out).
    """
    out_lo = out_hi = None
    for j, (a_lo, a_hi) in enumerate(plain):
        aligned = [(lo, hi) if i == j else copies_or_free(lo, hi, period, a_lo, a_hi)
                   for i, (lo, hi) in enumerate(plain)]
        lo, hi = relaxed_level_arrays(aligned, faults)
        if out_lo is None:
            out_lo, out_hi = lo, hi
            continue
        move = np.isfinite(lo) & np.isfinite(out_lo) & (lo <= hi) & (out_lo <= out_hi)
        if move.any():
            m_lo, m_hi = copies_or_free(lo[move], hi[move], period, out_lo[move], out_hi[move])
            lo, hi = lo.copy(), hi.copy()
            lo[move], hi[move] = m_lo, m_hi
        out_lo, out_hi = np.minimum(out_lo, lo), np.maximum(out_hi, hi)
    return out_lo, out_hi


def relaxed_level(intervals: list, a: int) -> Any:
    """The hull of the points at least ``len(intervals) - a`` intervals cover (``lo <= hi``
    ones); None (no constraint) when that is 0 or less, VOID when no point is."""
    k = len(intervals) - a
    if k <= 0:
        return None
    usable = [(lo, hi) for lo, hi in intervals if lo <= hi]
    if k > len(usable):
        return VOID
    hull = relaxed_levels([u[0] for u in usable], [u[1] for u in usable])[k - 1]
    return VOID if hull is None else hull
