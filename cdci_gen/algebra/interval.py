"""Confidence intervals and the two-operand rules of the paper (eqs. 7-12).

A confidence interval ``[lower, upper]`` holds the true value with probability
at least ``confidence``. Near confidence 1 all the information is in the risk
``1 - confidence`` (a union of five 1e-4 intervals has risk 1e-20, which no
float confidence can represent), so :class:`CI` stores the *risk* and derives
the confidence from it. Every rule below is computed in risk space with no
subtraction of nearly equal numbers:

=========================  ==============================  =========================
operation                  risk of the result               paper
=========================  ==============================  =========================
``a & b`` (independent)    ``r1 + r2 * (1 - r1)``           (9)  ``b >= b1 b2``
``a | b`` (independent)    ``r1 * r2``                      (10) ``b >= b1 + b2 - b1 b2``
``intersect_dependent``    ``min(1, r1 + r2)``              (11) ``b >= b1 + b2 - 1``
``union_dependent``        ``min(r1, r2)``                  (12) ``b >= max(b1, b2)``
=========================  ==============================  =========================

Each rule's result is rounded to nearest then multiplied by :data:`ROUND_UP`
(``1 + 2**-50``), more than the combined error of its (at most three)
roundings, so a reported risk is never below the exact rule (``and_risk``,
``or_risk``, ``intersect_dependent``; a subnormal product is stepped up by
one ulp instead). A product of positive risks that underflows is kept at the
smallest positive float instead of 0, so a risk is never rounded to zero.

A union is the convex hull of its operands (paper section 2: ``[2, 3] | [4,
5]`` is ``[2, 5]``). An intersection of disjoint operands is the explicit
empty interval (:meth:`CI.empty`), never an inverted one. The empty interval
is the empty set: intersecting with it gives it back, a union with it is the
other operand's hull. The result's risk is still the rule's: the result holds
the truth whenever the rule's success event occurs (an empty operand has
failed, and a union needs only one operand to hold), so the claim stays
sound. (The correction search, following the paper, goes further and
discards any combination in which an intersection is empty; see
:mod:`cdci_gen.algebra.combination`.)
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable
from decimal import Decimal
from typing import Any

import numpy as np

from cdci_gen.errors import ConfidenceError
from cdci_gen.suggest import as_fraction

__all__ = [
    "CI",
    "and_risk",
    "intersect_dependent",
    "joint_risk_dependent",
    "joint_risk_independent",
    "or_risk",
    "risk_of_confidence",
    "union_dependent",
]

ROUND_UP = 1.0 + 4.0 * sys.float_info.epsilon
"""``1 + 2**-50``: a result of at most three round-to-nearest operations on
non-negative terms, times this (rounded to nearest), is at least the exact
value (their relative error is below ``3 * 2**-53``; this adds at least
``7 * 2**-53``)."""

_MIN_NORMAL = sys.float_info.min


def risk_of_confidence(confidence: float) -> float:
    """The risk ``1 - confidence`` of a confidence as the user wrote it.

    A float confidence stands for the shortest decimal that reads back as it
    (``repr``: ``0.9999`` and ``1 - 1e-4`` are one double, ``"0.9999"``);
    its risk is computed in decimal and rounded to the nearest float, so
    ``0.9999`` has risk ``1e-4`` (not ``9.999999999998899e-05``) and a
    sensor at 1 - 1e-4 and an objective of 1 - 1e-4 carry the same risk.
    """
    c = float(confidence)
    return float(Decimal(1) - Decimal(repr(c)))


def and_risk(r1: float, r2: float) -> float:
    """Risk of the intersection of two independent intervals (eq. 9), rounded up.

    ``1 - (1 - r1)(1 - r2)`` rewritten as ``r1 + r2 (1 - r1)``: a sum of two
    non-negative terms, so risks of 1e-15 and below keep full precision; the
    result times :data:`ROUND_UP` (at most 1) is never below the exact rule.
    (A subnormal result needs no step: both risks are then subnormal, and
    the sum is exact and above the rule.)
    """
    r = (r1 + r2 * (1.0 - r1)) * ROUND_UP
    return r if r < 1.0 else 1.0


def or_risk(r1: float, r2: float) -> float:
    """Risk of the union (hull) of two independent intervals (eq. 10): ``r1 r2``, rounded up.

    A product of positive risks below the normal range (0 included) is
    stepped up by one ulp (the smallest positive float for an underflow to
    0), an upper bound of the true product; a normal one is times
    :data:`ROUND_UP`.
    """
    r = r1 * r2
    if r >= _MIN_NORMAL:
        r *= ROUND_UP
        return r if r < 1.0 else 1.0
    if r1 > 0.0 and r2 > 0.0:
        return math.nextafter(r, 1.0)
    return r


def joint_risk_independent(risks: Iterable[float]) -> float:
    """Risk that at least one of several independent intervals misses its truth.

    The joint confidence of independent components is the product of their
    confidences (Corollary 3.1); its risk ``1 - prod(1 - r_i)`` is computed as
    ``-expm1(sum(log1p(-r_i)))``, without cancellation.

    Parameters
    ----------
    risks : iterable of float
        The risks ``1 - confidence`` of the components, each in [0, 1].

    Returns
    -------
    float
        The joint risk, in [0, 1]; 0 for no components.
    """
    checked = [_checked_risk(r, "risks") for r in risks]
    logs = [math.log1p(-r) if r < 1.0 else -math.inf for r in checked]
    return -math.expm1(math.fsum(logs)) if logs else 0.0


def joint_risk_dependent(risks: Iterable[float]) -> float:
    """Risk that at least one of several intervals, however correlated, misses.

    The Bonferroni bound of eq. (11) applied to the components (Remark 4.2:
    the railway's corrected slope depends on the corrected speed):
    ``min(1, sum(r_i))``, summed exactly with :func:`math.fsum`.

    Parameters
    ----------
    risks : iterable of float
        The risks of the components, each in [0, 1].

    Returns
    -------
    float
        The joint risk bound, in [0, 1].
    """
    return min(1.0, math.fsum(_checked_risk(r, "risks") for r in risks))


def _checked_risk(risk: Any, field: str) -> float:
    try:
        r = float(risk)
    except (TypeError, ValueError):
        raise ConfidenceError(f"{field}: {risk!r} is not a number") from None
    if not 0.0 <= r <= 1.0:
        raise ConfidenceError(f"{field}: risk {r!r} is outside [0, 1]")
    return r


class CI:
    """A confidence interval: ``P(lower <= truth <= upper) >= confidence``.

    Parameters
    ----------
    lower, upper : float
        Finite bounds, ``lower <= upper``, in the unit of the quantity.
    confidence : float
        In (0, 1]; 1 is a guaranteed interval. Stored as the risk
        ``1 - confidence`` computed from the decimal the float stands for
        (:func:`risk_of_confidence`: 0.9999 has risk 1e-4).

    Attributes
    ----------
    lower, upper : float
        The bounds; NaN for the empty interval.
    risk : float
        ``1 - confidence``, the probability bound of missing the truth, in
        [0, 1]. Results of operations may carry risk 1 (a vacuous claim,
        e.g. a dependent intersection of two 0.5 intervals); a user cannot
        construct one.
    confidence : float
        ``1 - risk``, rounded: read :attr:`risk` for anything close to 1.
    width : float
        ``upper - lower``; 0 for the empty interval.
    is_empty : bool
        True only for the explicit empty result of :meth:`empty`.

    Notes
    -----
    ``a & b`` and ``a | b`` are the independent rules (9), (10);
    :func:`intersect_dependent` and :func:`union_dependent` the dependent
    ones (11), (12). Instances are immutable and hashable.
    """

    __slots__ = ("_lower", "_upper", "_risk", "_empty")

    def __init__(self, lower: float, upper: float, confidence: float) -> None:
        c = _number(confidence, "confidence")
        if not 0.0 < c <= 1.0:
            raise ConfidenceError(f"CI: confidence={c!r} is outside (0, 1]{as_fraction(c)}")
        self._set(*_bounds(lower, upper), risk_of_confidence(c))

    @classmethod
    def from_risk(cls, lower: float, upper: float, risk: float) -> CI:
        """Build an interval from its risk ``1 - confidence``, in [0, 1).

        Use this for confidences closer to 1 than a float can hold
        (``CI.from_risk(0, 1, 1e-20)``).
        """
        if (
            type(risk) is float
            and type(lower) is float
            and type(upper) is float
            and 0.0 <= risk < 1.0
            and -math.inf < lower <= upper < math.inf
        ):
            return trusted_ci(lower, upper, risk)
        r = _number(risk, "risk")
        if not 0.0 <= r < 1.0:
            raise ConfidenceError(f"CI: risk={r!r} is outside [0, 1)")
        self = object.__new__(cls)
        self._set(*_bounds(lower, upper), r)
        return self

    @classmethod
    def empty(cls, risk: float) -> CI:
        """The explicit empty interval: disjoint operands were intersected.

        It holds no value. ``risk`` (in [0, 1]) is the a-priori bound of the
        rule that produced it, so the event it reveals (an operand missed
        its truth) is on record with its probability.
        """
        self = object.__new__(cls)
        self._lower = math.nan
        self._upper = math.nan
        self._risk = _checked_risk(risk, "CI.empty")
        self._empty = True
        return self

    def _set(self, lower: float, upper: float, risk: float) -> None:
        if not lower <= upper:
            raise ConfidenceError(f"CI: lower={lower!r} is above upper={upper!r}")
        self._lower = lower
        self._upper = upper
        self._risk = risk
        self._empty = False

    lower = property(lambda self: self._lower, doc="Lower bound (NaN when empty).")
    upper = property(lambda self: self._upper, doc="Upper bound (NaN when empty).")
    risk = property(lambda self: self._risk, doc="Risk ``1 - confidence``, in [0, 1].")
    is_empty = property(lambda self: self._empty, doc="True for the explicit empty interval.")

    @property
    def confidence(self) -> float:
        """Confidence ``1 - risk`` (rounded; read :attr:`risk` near 1)."""
        return 1.0 - self._risk

    @property
    def width(self) -> float:
        """``upper - lower``; 0 for the empty interval."""
        return 0.0 if self._empty else self._upper - self._lower

    def contains(self, x: Any) -> Any:
        """Whether ``x`` lies in the closed interval.

        Parameters
        ----------
        x : float or array_like
            A value, or an array of values (compared elementwise).

        Returns
        -------
        bool or numpy.ndarray of bool
            Of the shape of ``x``; always False for the empty interval.
        """
        if isinstance(x, (int, float)):
            return (not self._empty) and self._lower <= x <= self._upper
        values = np.asarray(x, dtype=float)
        if self._empty:
            return np.zeros(values.shape, dtype=bool)
        return (values >= self._lower) & (values <= self._upper)

    def __and__(self, other: CI) -> CI:
        """Intersection of independent intervals (eq. 9)."""
        return _intersect(self, _ci(other), and_risk(self._risk, other._risk))

    def __or__(self, other: CI) -> CI:
        """Union (convex hull) of independent intervals (eq. 10)."""
        return _hull(self, _ci(other), or_risk(self._risk, other._risk))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CI):
            return NotImplemented
        if self._empty or other._empty:
            return self._empty and other._empty and self._risk == other._risk
        return (self._lower, self._upper, self._risk) == (other._lower, other._upper, other._risk)

    def __hash__(self) -> int:
        if self._empty:
            return hash(("empty", self._risk))
        return hash((self._lower, self._upper, self._risk))

    def __repr__(self) -> str:
        if self._empty:
            return f"CI.empty(risk={self._risk!r})"
        return f"CI.from_risk({self._lower!r}, {self._upper!r}, risk={self._risk!r})"


def trusted_ci(lower: float, upper: float, risk: float) -> CI:
    """A :class:`CI` of values known valid, unchecked (the algebra's rules, on their hot paths).

    ``lower <= upper`` finite floats and ``risk`` a float in [0, 1), as
    :meth:`CI.from_risk` would check; nothing is checked here.
    """
    ci = object.__new__(CI)
    ci._lower = lower
    ci._upper = upper
    ci._risk = risk
    ci._empty = False
    return ci


def intersect_dependent(a: CI, b: CI) -> CI:
    """Intersection of two intervals whatever their dependence (eq. 11).

    Risk ``min(1, r1 + r2)`` (Bonferroni): sound for any correlation between
    the events "a holds the truth" and "b holds the truth".
    """
    a, b = _ci(a), _ci(b)
    return _intersect(a, b, min(1.0, (a._risk + b._risk) * ROUND_UP))


def union_dependent(a: CI, b: CI) -> CI:
    """Union (convex hull) of two intervals whatever their dependence (eq. 12).

    Risk ``min(r1, r2)``: the hull holds the truth whenever either operand does.
    """
    a, b = _ci(a), _ci(b)
    return _hull(a, b, min(a._risk, b._risk))


def _intersect(a: CI, b: CI, risk: float) -> CI:
    if a._empty or b._empty:
        return CI.empty(risk)
    lo = max(a._lower, b._lower)
    hi = min(a._upper, b._upper)
    if lo > hi:
        return CI.empty(risk)
    return trusted_ci(lo, hi, risk)


def _hull(a: CI, b: CI, risk: float) -> CI:
    if a._empty or b._empty:
        if a._empty and b._empty:
            return CI.empty(risk)
        keep = b if a._empty else a
        return trusted_ci(keep._lower, keep._upper, risk)
    return trusted_ci(min(a._lower, b._lower), max(a._upper, b._upper), risk)


def _ci(value: Any) -> CI:
    if not isinstance(value, CI):
        raise ConfidenceError(f"expected a CI operand, got {type(value).__name__} {value!r}")
    return value


def _number(value: Any, field: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfidenceError(f"CI: {field}={value!r} is not a number") from None


def _bounds(lower: Any, upper: Any) -> tuple[float, float]:
    try:
        lo, hi = float(lower), float(upper)
    except (TypeError, ValueError):
        lo, hi = _number(lower, "lower"), _number(upper, "upper")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        field, v = ("lower", lo) if not math.isfinite(lo) else ("upper", hi)
        raise ConfidenceError(f"CI: {field}={v!r} is not finite")
    return lo, hi
