"""Wrapped readings: the copy of an angle reading to combine with a prediction.

A reading of an angle modulo ``period`` (``Sensor(period=...)``) says the
state lies in one of the copies ``[lower + period*k, upper + period*k]``;
the correction takes one interval (docs/observer.md, "Angles").
"""

from __future__ import annotations

import math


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

    Returns
    -------
    (lower, upper) or None
        The chosen copy, widened outwards by the rounding of the shift (a
        few ulps, the float ``period`` included) when it moved; None when
        the reading says nothing usable: it spans a whole period, or two
        copies meet the prediction (a prediction about a period wide).
    """
    if not upper - lower < period:
        return None
    # the copies k meeting the prediction, counted with a margin for the
    # rounding of these quotients: a copy that touches the prediction within
    # rounding counts as meeting it (the reading is then dropped, not guessed)
    largest = max(abs(around_lower), abs(around_upper), abs(lower), abs(upper), period)
    margin = 4.0 * math.ulp(largest)
    first = math.ceil((around_lower - upper - margin) / period)
    last = math.floor((around_upper - lower + margin) / period)
    if last > first:
        return None
    if last == first:
        k = first
    else:
        k = round((around_lower + around_upper - lower - upper) / (2.0 * period))
    if k == 0:
        return lower, upper
    shift = k * period
    lo, hi = lower + shift, upper + shift
    slack = abs(k) * math.ulp(period) + 2.0 * math.ulp(max(abs(lo), abs(hi)))
    return lo - slack, hi + slack
