"""Wrapped readings: the copy of an angle reading to combine with a prediction.

A reading of an angle modulo ``period`` (``Sensor(period=...)``) says the
state lies in one of the copies ``[lower + period*k, upper + period*k]``;
the correction takes one interval (docs/observer.md, "Angles").
"""

from __future__ import annotations

import math

import numpy as np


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
