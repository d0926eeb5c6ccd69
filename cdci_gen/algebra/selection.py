"""Selection-aware confidence for the correction search, and its outlier policy.

The paper's search picks the narrowest candidate *using the data*, and narrow
candidates are those whose inputs agree, failing inputs included: the chosen
interval does not inherit its candidate's confidence (three 0.95 sensors,
objective 0.997: the selected pair union misses 0.35 % of the time, not the
0.25 % claimed; see ``docs/correction.md``).

Sound alternative. Fix, before looking at the bounds, a family ``E`` of
candidates. Whatever member the data make us choose, it misses the truth only
if some member's failure event occurs, so

    P(chosen misses) <= P(union of the failure events of E),

computed exactly under independence by summing the probabilities of the
``2^n`` miss patterns of the inputs under which some member fails. The family
is the largest one *by candidate risk* (every candidate whose risk is at most
a level, ties kept together) whose joint failure probability meets the
objective: it depends on the inputs' risks only, never on their bounds.

Within the family any member may be chosen by any data-dependent rule
without weakening the bound; :func:`consensus_choice` is the rule used to
survive outliers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "consensus_choice",
    "consensus_choice_arrays",
    "consensus_window",
    "eligible_family",
    "eligible_family_python",
    "outvoted",
]


def eligible_family(
    candidate_risks: np.ndarray, fails: np.ndarray, probabilities: np.ndarray, threshold: float
) -> tuple[np.ndarray, float]:
    """The largest family of candidates, by risk, whose joint failure meets a threshold.

    Parameters
    ----------
    candidate_risks : numpy.ndarray, shape (C,)
        Risk of each candidate on its own.
    fails : numpy.ndarray of bool, shape (C, P)
        ``fails[c, p]``: the failure event of candidate ``c`` occurs under
        miss pattern ``p``.
    probabilities : numpy.ndarray, shape (P,)
        Probability of each miss pattern.
    threshold : float
        Largest acceptable joint failure probability (the objective's risk,
        with its rounding allowance).

    Returns
    -------
    members : numpy.ndarray of bool, shape (C,)
        The family; all False when even the lowest-risk candidates miss the
        threshold together.
    joint_risk : float
        Probability that some member fails (for an empty family: that some
        lowest-risk candidate fails, the best reachable).
    """
    levels, level_of = np.unique(candidate_risks, return_inverse=True)
    never = len(levels)
    first_level = np.where(fails, level_of[:, None], never).min(axis=0)
    by_level = np.bincount(first_level, weights=probabilities, minlength=never + 1)[:never]
    reachable = np.flatnonzero(np.cumsum(by_level) <= threshold)
    top = int(reachable[-1]) if reachable.size else 0
    joint = math.fsum(probabilities[first_level <= top].tolist())
    if reachable.size == 0:
        return np.zeros(len(candidate_risks), dtype=bool), joint
    return level_of <= top, joint


def eligible_family_python(
    candidate_risks: Sequence[float],
    fail_masks: Sequence[int],
    probabilities: Sequence[float],
    threshold: float,
) -> tuple[list[bool], float]:
    """:func:`eligible_family` in plain Python, failure events as bit masks over patterns.

    Bit ``p`` of ``fail_masks[c]`` is set when candidate ``c`` fails under
    miss pattern ``p``. Faster than numpy for a few inputs.
    """
    by_level: dict[float, int] = {}
    for r, mask in zip(candidate_risks, fail_masks, strict=True):
        by_level[r] = by_level.get(r, 0) | mask
    covered, top, joint = 0, None, math.inf
    for level in sorted(by_level):
        covered |= by_level[level]
        total = math.fsum(p for k, p in enumerate(probabilities) if covered >> k & 1)
        if total > threshold:
            if top is None:
                joint = total
            break
        top, joint = level, total
    if top is None:
        return [False] * len(candidate_risks), joint
    return [r <= top for r in candidate_risks], joint


def outvoted(lowers: Sequence[float], uppers: Sequence[float]) -> list[bool]:
    """Which inputs are outvoted by a strict majority that agrees without them.

    Input ``i`` is outvoted when more than half of all the inputs share a
    common point and are all disjoint from ``i``. Two disjoint inputs
    outvote neither; three pairwise disjoint ones outvote none; two agreeing
    inputs outvote a third disjoint from both. Members of such a majority
    are never outvoted themselves, so some input always remains.
    """
    n = len(lowers)
    out = []
    for i in range(n):
        lo, hi = lowers[i], uppers[i]
        against = [j for j in range(n) if uppers[j] < lo or hi < lowers[j]]
        depth = 0
        if 2 * len(against) > n:
            for j in against:
                x = lowers[j]
                covered = sum(1 for m in against if lowers[m] <= x <= uppers[m])
                depth = max(depth, covered)
        out.append(2 * depth > n)
    return out


def consensus_window(lowers: Sequence[float], uppers: Sequence[float]) -> tuple[float, float]:
    """``(max l_i, min u_i)`` over the inputs not :func:`outvoted`.

    A candidate ``[lo, hi]`` meets every such input exactly when
    ``lo <= min u_i`` and ``max l_i <= hi``.
    """
    max_lower, min_upper = max(lowers), min(uppers)
    if max_lower <= min_upper:  # a common point: nobody is disjoint from anybody
        return max_lower, min_upper
    keep = [i for i, v in enumerate(outvoted(lowers, uppers)) if not v]
    return max([lowers[i] for i in keep]), min([uppers[i] for i in keep])


def consensus_choice(
    bounds: Sequence[tuple[float, float] | None],
    lowers: Sequence[float],
    uppers: Sequence[float],
) -> int:
    """Index of the member to report, among family members in preference order.

    The rule: the narrowest non-empty member that meets (intersects) every
    input not :func:`outvoted`; ties go to the earliest. When inputs
    contradict each other and none is outvoted (a prediction and a disjoint
    GPS reading: one of them is wrong, we cannot tell which) this covers
    them all; an outvoted input (one accelerometer against two that agree)
    no longer pulls the result towards itself. Should no member qualify, the
    first non-empty member (the lowest-risk one) is reported.

    Parameters
    ----------
    bounds : sequence of (lo, hi) or None
        The family members' intervals, in preference order (lowest risk
        first); None for an empty one.
    lowers, uppers : sequence of float
        The input intervals.

    Returns
    -------
    int
        Position in ``bounds``; -1 when every member is empty.
    """
    max_lower, min_upper = consensus_window(lowers, uppers)
    best, best_width, fallback = -1, math.inf, -1
    for pos, b in enumerate(bounds):
        if b is None:
            continue
        if fallback < 0:
            fallback = pos
        lo, hi = b
        width = hi - lo
        if width < best_width and lo <= min_upper and max_lower <= hi:
            best, best_width = pos, width
    return best if best >= 0 else fallback


def consensus_choice_arrays(
    lo: np.ndarray,
    hi: np.ndarray,
    empty: np.ndarray,
    lowers: Sequence[float] | np.ndarray,
    uppers: Sequence[float] | np.ndarray,
) -> Any:
    """:func:`consensus_choice` on arrays of member bounds (same result, vectorised).

    ``lo, hi, empty`` of shape (C,) and the n inputs give an int; of shape
    (C, N) with inputs of shape (n, N), N runs (the lockstep observer's),
    an int array (N,): each run's choice, 0 where every member is empty.
    """
    low = np.asarray(lowers, dtype=float).reshape(len(lowers), -1)  # (n, N)
    up = np.asarray(uppers, dtype=float).reshape(len(uppers), -1)
    max_lower, min_upper = low.max(axis=0), up.min(axis=0)
    for k in np.flatnonzero(max_lower > min_upper).tolist():  # the outvoted inputs, run by run
        max_lower[k], min_upper[k] = consensus_window(low[:, k].tolist(), up[:, k].tolist())
    nonempty = ~empty
    ok = nonempty & (lo <= min_upper) & (hi >= max_lower)
    pos = np.argmin(np.where(ok, hi - lo, np.inf), axis=0)
    some = ok.any(axis=0)
    if not some.all():  # no member meets them all: the first non-empty one
        pos = np.where(some, pos, np.argmax(nonempty, axis=0))
    if lo.ndim > 1:
        return pos
    return int(pos) if nonempty.any() else -1
