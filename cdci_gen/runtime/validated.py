"""The validated mode of ``propagate``: a rigorous enclosure of the bound ODE's solution.

Why it is a proof
    Müller's theorem needs only a sub- and a super-solution: functions
    ``l(t) <= u(t)`` starting at the box's ends with ``l_i' <= min f_i`` over
    the face ``x_i = l_i`` of ``[l, u]`` (``u_i' >=`` the max over the other
    face); then every true trajectory stays in ``[l(t), u(t)]``. The generated
    bounds ``(dlo, dhi)`` of a box are, in exact arithmetic, such a lower
    (upper) bound of the face's rates (docs/architecture.md). Each step below
    starts from a point, the outer corner ``(lo, hi)`` of the last
    enclosure, and finds a *Taylor model* ``Y`` over the step: per component,
    a polynomial in the time ``tau`` in ``[0, h]`` with interval coefficients
    (the set of functions whose value at each ``tau`` lies in the interval
    polynomial), with ``P(Y) within Y`` for the Picard operator ``P(Y) = y0 +
    integral of F(Y)``, ``F`` the bounds evaluated on Taylor models (below).
    The lower edge ``l`` of ``P(Y)``'s lower components then has ``l' =`` the
    lower edge of ``F``'s, which is at most the exact bounds at ``(l, u)`` (a
    point of ``Y``), hence at most the face's minimum: ``l`` is a
    sub-solution (``u`` likewise a super-solution) on the step, with no
    existence or smoothness of the bound ODE needed. The step's result is
    ``l(h)``, ``u(h)``, rounded outward; the next step restarts from it (no
    wrapping).

Taylor models as the ``iv`` backend
    The generated ``bounds(iv, ...)`` is written only against the ``iv``
    interface, ``+ - * /``, comparisons and ``iv.f.*`` point functions of its
    end values, so :class:`TaylorOps` (``IntervalOps`` over the backend
    ``_TaylorBackend``) runs it with every end value a :class:`TM`: each
    interval kernel then encloses the range over every box the Taylor models
    hold, and every point expression of the ends (the generator's paddings
    included) is evaluated in Taylor-model arithmetic. The held inputs and
    parameters enter as constant models, so an expression of them only
    (which plain floats would round to nearest) is rounded outward too: the
    result encloses the bounds' real-arithmetic values, with no appeal to
    the generator's paddings. Rules:

    - every coefficient operation rounds outward (``np.nextafter`` on
      products and quotients; sums of several terms by the recursive
      summation bound ``n u sum |x|``, then one float further out); libm
      values come from :class:`NumpyOps` kernels (documented errors widened);
      the kernels' own widenings (``down_exact`` ...) and the generator's
      paddings (``iv.padded``), which cover the rounding of float
      arithmetic, are the model itself: a model holds the real result of
      each operation already (the C tape records neither: its recorder's
      ``exact_reals``);
    - ``sin cos tan atan asin acos exp log sqrt`` and powers of a model ``g``:
      the Taylor expansion of order ``ORDER`` about a point ``a`` of its
      constant term, ``sum_{j<K} f^(j)(a)/j! (g - a)^j`` plus the Lagrange
      remainder ``f^(K)(R)/K! (g - a)^K`` over the range ``R`` of ``g`` on
      the step (derivatives by interval Taylor recurrences); where a
      derivative is undefined on ``R`` the model is the constant range
      (order 0, still an enclosure);
    - a model's range over the step is the intersection of two enclosures:
      the constant term plus each other term's extreme over ``[0, h]``, and
      Horner's scheme ``c_0 + [0, h] (c_1 + [0, h] (...))``, in which terms
      of opposite signs cancel;
    - a comparison is decided on the range of the difference over the step:
      ``TriBool(certain, possible)``; where it cannot be decided (a kink:
      min/max, a Piecewise test, a form switch, a table segment) both sides
      are kept: ``where`` gives the coefficient-wise hull, a switch or a
      Piecewise the hull of every variant possibly taken; ``min``/``max``
      the narrower of their edges (``tm_min``) and a smooth relaxation,
      ``min(a, b) = a - max(0, a - b)`` in ``a - [0, max(a - b)]`` (or the
      same about ``b``), which at a tie (the ends of a point box, equal at
      the start of the step) keeps the order of the models where the edges
      would drop it to one. Where the order drops, the step controller
      shortens the step, or ends it on the kink (below);
    - ``atan2(y, x)`` by the branch the operands' signs decide over the step
      (``atan(y / x)``, ``+-pi/2 - atan(x / y)``, ``atan(y / x) + pi``), the
      constant ``[-pi, pi]`` only where ``y`` crosses 0 with ``x < 0``;
    - a function undefined where the condition is possible (and its mask
      possibly live) raises, which shortens the step; at a negligible step
      the error is raised (``BoundingError``, ``TableError``);
    - NaN coefficients never become finite bounds (comparisons with NaN are
      undecided, sums keep NaN, a NaN result fails the step).

    Tables of a state: a table end whose argument stays in one segment over
    the step is its linear interpolant (interval slope) of the argument's
    model; one that crosses one breakpoint is the max (a convex kink: the
    next slope certainly above) or the min (concave) of the two segments'
    lines, which is the interpolant on both; one that crosses more (or a
    kink whose convexity the rounded slopes leave open) is the constant
    range over what it sweeps; the range over the box is
    ``tm_min``/``tm_max`` of the two ends and the breakpoints possibly
    inside.

Step control
    ``ORDER + 1`` Picard iterations from the constant model give the
    polynomial part; a step after a verified one starts instead from that
    step's polynomial (its midpoints, re-expanded about the new start, or
    as they are when the same start is retried shorter) and takes
    ``WARM_ITERATIONS`` (each iteration makes one more coefficient the
    Picard operator's; the start is only a guess, the inclusion below is
    the proof). The C step first iterates the Picard operator ``GUESS_ITERATIONS``
    times on plain float polynomials (each decision as the exact polynomials
    take it just after ``tau = 0``; runtime/c/cdci_taylor.c, "the guess") and
    checks that polynomial, with remainders of twice its next term's estimate
    and ``2**-50 (1 + |y0|)``, by one inclusion check (below); only where it
    fails (a tie or a crossing the float iterations decided one way, a
    remainder estimated short) does it take the Taylor-model iterations
    above. Usually one evaluation on Taylor models a step instead of
    ``ORDER + 3`` or ``WARM_ITERATIONS + 1``, the same proof; the numpy step
    takes no guess (the C step with ``GUESS_ITERATIONS = (0, 0)`` is the numpy
    step, step for step). The model is inflated and iterated until ``P(Y) within Y``
    (coefficient-wise, which implies it at every ``tau``), at most
    ``VERIFY_TRIES`` times, else the step is quartered. The width of each
    component's enclosure at ``h`` (all of it is loss: the step starts from a
    point) must stay below ``atol + rtol |y|``, else the step is retried
    shorter (at most ``WIDTH_RETRIES`` times, then accepted as it is: wider,
    still rigorous).

    Landing on kinks: a decision a step could not take (a min/max whose
    relaxation costs width, a comparison, ``abs`` through 0, a table's
    argument reaching a breakpoint) notes the time up to which its
    difference provably keeps the sign it starts with (bisection of
    Horner's range over ``[0, tau]``); a step rejected for its width is
    retaken to end at the earliest such time, so that it is smooth and the
    next starts at a tie (which the smooth min/max take at full order), and
    the step after resumes the rest of the step that found it (not a third
    landing in a row: a kink that slides ahead would take them all). Only
    differences that swing beyond ``2**-44 (1 + scale)`` either side of 0
    and start off 0 by that, by ``2**-20`` of their swing and by their own
    width are kinks (else it is rounding about a tie, or the enclosure's
    edges that cross, and landings would creep). Where a step ends decides
    nothing about its enclosure: the landing is a heuristic, the Picard
    inclusion the proof.

Not covered: bounds that call ``iv.minimize`` (the ``optimize`` strategy):
:class:`BoundingError`. Cost: numpy, unbatched; see bench/bench_validated.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from types import SimpleNamespace
from typing import Any

import numpy as np

from cdci_gen.errors import BoundingError, CdciError, DivergenceError, TableError
from cdci_gen.runtime.interval_ops import IntervalOps, NumpyOps

#: Degree of the Taylor models in time (and of the expansions of functions).
ORDER = 4
VERIFY_TRIES = 6
WIDTH_RETRIES = 3
#: Picard iterations of a step started from the last step's polynomial (0: none).
WARM_ITERATIONS = 2
#: The C step's guess (cold, warm): Picard iterations in plain floating point, from
#: the constant model and from the last step's polynomial, whose polynomial one
#: inclusion check tries first (runtime/c/cdci_taylor.c, "the guess"; (0, 0): none,
#: the numpy step's iterations).
GUESS_ITERATIONS = (ORDER, 3)
MIN_STEP_FRACTION = 1e-12

_NUM = NumpyOps()
_INF = math.inf
_HUGE = float(np.finfo(np.float64).max)
_U = 2.0**-53
_TINY = 5e-324


def _down(x: Any) -> Any:
    return np.nextafter(x, -np.inf)


def _up(x: Any) -> Any:
    return np.nextafter(x, np.inf)


def _mul_down(x: float, y: float) -> float:
    """``x y`` rounded down (exact where a factor is 0, as the C library's)."""
    p = x * y
    return p if x == 0 or y == 0 else math.nextafter(p, -_INF)


def _mul_up(x: float, y: float) -> float:
    """``x y`` rounded up (see :func:`_mul_down`)."""
    p = x * y
    return p if x == 0 or y == 0 else math.nextafter(p, _INF)


def _add_down(x: Any, y: Any) -> Any:
    """``x + y`` rounded down: the float sum where TwoSum shows it at most the exact
    one (an exact sum is not widened), else the float below."""
    with np.errstate(invalid="ignore", over="ignore"):
        s = np.add(x, y)
        bb = s - x
        e = (x - (s - bb)) + (y - bb)
        return np.where(np.isfinite(s) & (e >= 0), s, _down(s))


def _add_up(x: Any, y: Any) -> Any:
    """``x + y`` rounded up (see :func:`_add_down`)."""
    with np.errstate(invalid="ignore", over="ignore"):
        s = np.add(x, y)
        bb = s - x
        e = (x - (s - bb)) + (y - bb)
        return np.where(np.isfinite(s) & (e <= 0), s, _up(s))


def _sum_down(terms: Any) -> float:
    """A float at most the exact sum of ``terms`` (NaN if one is NaN)."""
    values = terms.tolist() if isinstance(terms, np.ndarray) else terms
    s = sum(values)
    if not math.isfinite(s):
        return s if s != _INF else _HUGE
    if len(values) == 1:
        return s  # one term: no rounding
    err = len(values) * 2 * _U * sum(map(abs, values))
    return math.nextafter(s - err, -_INF)


def _sum_up(terms: Any) -> float:
    """A float at least the exact sum of ``terms`` (NaN if one is NaN)."""
    values = terms.tolist() if isinstance(terms, np.ndarray) else terms
    s = sum(values)
    if not math.isfinite(s):
        return s if s != -_INF else -_HUGE
    if len(values) == 1:
        return s  # one term: no rounding
    err = len(values) * 2 * _U * sum(map(abs, values))
    return math.nextafter(s + err, _INF)


class TriBool:
    """A condition over a step: ``certain`` (holds everywhere), ``possible`` (somewhere)."""

    __slots__ = ("certain", "possible")

    def __init__(self, certain: bool, possible: bool) -> None:
        self.certain = bool(certain)
        self.possible = bool(possible)

    def __bool__(self) -> bool:
        raise BoundingError("a condition on a Taylor model used as a Python bool")

    def __repr__(self) -> str:
        return f"TriBool({self.certain}, {self.possible})"


def _tri(x: Any) -> TriBool:
    if isinstance(x, TriBool):
        return x
    b = bool(np.all(x))
    return TriBool(b, b)


class _Context:
    """The step a Taylor model lives on: degree K, length h and its powers."""

    def __init__(self, order: int, h: float) -> None:
        self.order = order
        self.h = h
        k = np.arange(2 * order + 2, dtype=float)
        powers = np.array([h**j for j in k])
        # h**j carries at most j roundings: widen by a relative (j + 1) 2**-52
        self.h_up = _up(powers * (1.0 + (k + 1) * 2 * _U))
        self.h_down = _down(powers * (1.0 - (k + 1) * 2 * _U))
        self.h_up_list = self.h_up.tolist()
        size = order + 1
        i, j = np.indices((size, size))
        self.degree = (i + j).ravel()
        self.zeros = np.zeros(size)
        #: point functions' values on models of this step, by the model's identity
        self.memo: dict[tuple[int, int], tuple[Any, Any]] = {}
        #: the earliest time up to which a decision not taken over the step holds
        #: (a kink: the step controller's landing point; see :func:`_note_kink`)
        self.kink = _INF


class TM:
    """A Taylor model over a step: ``sum_k [lo_k, hi_k] tau**k``, tau in [0, h].

    It stands for every function whose value at each tau lies in that
    interval polynomial (``tau >= 0``: the lower edge is ``sum lo_k tau**k``).
    """

    __slots__ = ("lo", "hi", "ctx")
    __array_ufunc__ = None  # numpy scalars defer to the reflected operators
    __hash__ = None

    def __init__(self, lo: np.ndarray, hi: np.ndarray, ctx: _Context) -> None:
        self.lo = lo
        self.hi = hi
        self.ctx = ctx

    # -- construction ---------------------------------------------------
    @staticmethod
    def const(lo: float, hi: float, ctx: _Context) -> TM:
        a, b = ctx.zeros.copy(), ctx.zeros.copy()
        a[0], b[0] = lo, hi
        return TM(a, b, ctx)

    def lift(self, x: Any) -> TM:
        if isinstance(x, TM):
            return x
        x = float(x)
        return TM.const(x, x, self.ctx)

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.lo).all() and np.isfinite(self.hi).all())

    def is_constant(self) -> bool:
        """Whether every term above the constant one is exactly zero."""
        return not (self.lo[1:].any() or self.hi[1:].any())

    # -- evaluation ------------------------------------------------------
    def range(self) -> tuple[float, float]:
        """An interval holding every value of the model over the step."""
        h = self.ctx.h_up_list
        lo, hi = self.lo.tolist(), self.hi.tolist()
        low, high = [lo[0]], [hi[0]]
        for k in range(1, len(lo)):
            a, b = lo[k] * h[k], hi[k] * h[k]
            # by the coefficient's sign: a product underflowing to -0 still counts
            if lo[k] < 0 or a != a:
                low.append(math.nextafter(a, -_INF))
            if hi[k] > 0 or b != b:
                high.append(math.nextafter(b, _INF))
        s_lo, s_hi = _sum_down(low), _sum_up(high)
        if not any(lo[1:]) and not any(hi[1:]):  # a constant: its ends
            return s_lo, s_hi
        # and Horner's scheme over tau in [0, h], where terms of both signs cancel:
        # the intersection of the two (a NaN keeps the sum's NaN)
        a_lo, a_hi = lo[-1], hi[-1]
        for k in range(len(lo) - 2, -1, -1):
            a_lo = float(_add_down(lo[k], float(_mul_down(a_lo, h[1])) if a_lo < 0 else 0.0))
            a_hi = float(_add_up(hi[k], float(_mul_up(a_hi, h[1])) if a_hi > 0 else 0.0))
        return (a_lo if a_lo > s_lo else s_lo), (a_hi if a_hi < s_hi else s_hi)

    def at_end(self) -> tuple[float, float]:
        """An interval holding every value of the model at tau = h."""
        ctx = self.ctx
        n = self.lo.size
        with np.errstate(invalid="ignore"):
            low = _down(self.lo * np.where(self.lo >= 0, ctx.h_down[:n], ctx.h_up[:n]))
            high = _up(self.hi * np.where(self.hi >= 0, ctx.h_up[:n], ctx.h_down[:n]))
        return _sum_down(low), _sum_up(high)

    # -- arithmetic ------------------------------------------------------
    def __neg__(self) -> TM:
        return TM(-self.hi, -self.lo, self.ctx)

    def __add__(self, other: Any) -> TM:
        if isinstance(other, TM):
            # an exact sum (0 + 0: a constant model's zero terms) is not widened
            return TM(_add_down(self.lo, other.lo), _add_up(self.hi, other.hi), self.ctx)
        c = float(other)
        lo, hi = self.lo.copy(), self.hi.copy()
        lo[0] = _add_down(lo[0], c)
        hi[0] = _add_up(hi[0], c)
        return TM(lo, hi, self.ctx)

    __radd__ = __add__

    def __sub__(self, other: Any) -> TM:
        if other is self and self.is_finite():
            return TM(self.ctx.zeros.copy(), self.ctx.zeros.copy(), self.ctx)  # x - x = 0
        return self + (-other if isinstance(other, TM) else -float(other))

    def __rsub__(self, other: Any) -> TM:
        return (-self) + other

    def scale(self, cl: float, ch: float) -> TM:
        """The model times the interval ``[cl, ch]`` (0 times inf counts as 0)."""
        with np.errstate(invalid="ignore"):
            p = [self.lo * cl, self.lo * ch, self.hi * cl, self.hi * ch]
        pairs = _pairs(self.lo, self.hi, cl, ch)
        p = [_zero_inf(v, a, b) for v, (a, b) in zip(p, pairs, strict=True)]
        lo = _down(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3])))
        hi = _up(np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3])))
        if not (math.isnan(cl) or math.isnan(ch)):
            # a zero term times a number (inf included) is exactly zero
            zero = (self.lo == 0) & (self.hi == 0)
            lo[zero] = 0.0
            hi[zero] = 0.0
        return TM(lo, hi, self.ctx)

    def __mul__(self, other: Any) -> TM:
        if not isinstance(other, TM):
            c = float(other)
            return self.scale(c, c)
        if other.is_constant():
            return self.scale(float(other.lo[0]), float(other.hi[0]))
        if self.is_constant():
            return other.scale(float(self.lo[0]), float(self.hi[0]))
        ctx = self.ctx
        outer = np.multiply.outer
        with np.errstate(invalid="ignore", over="ignore"):
            p = [outer(self.lo, other.lo), outer(self.lo, other.hi),
                 outer(self.hi, other.lo), outer(self.hi, other.hi)]
        if any(np.isnan(v).any() for v in p):
            p = [
                _zero_inf(v, outer(a, np.ones_like(b)), outer(np.ones_like(a), b))
                for v, (a, b) in zip(p, _pairs(self.lo, self.hi, other.lo, other.hi), strict=True)
            ]
        with np.errstate(invalid="ignore"):
            lo = _down(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))).ravel()
            hi = _up(np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))).ravel()
        size = 2 * ctx.order + 1
        count = np.bincount(ctx.degree, minlength=size).astype(float)
        with np.errstate(invalid="ignore", over="ignore"):
            s_lo = np.bincount(ctx.degree, weights=lo, minlength=size)
            s_hi = np.bincount(ctx.degree, weights=hi, minlength=size)
            e_lo = np.bincount(ctx.degree, weights=np.abs(lo), minlength=size)
            e_hi = np.bincount(ctx.degree, weights=np.abs(hi), minlength=size)
            s_lo = _down(s_lo - count * 2 * _U * e_lo)
            s_hi = _up(s_hi + count * 2 * _U * e_hi)
        return _fold(s_lo, s_hi, ctx)

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> TM:
        if isinstance(other, TM):
            if self.is_constant() and other.is_constant():
                return _constant(lambda a, b: _NUM.div(float(self.lo[0]), float(self.hi[0]), a, b),
                                 (float(other.lo[0]), float(other.hi[0])), self)
            return self * _reciprocal(other)
        c = float(other)
        if c == 0.0 or not math.isfinite(c):
            return _nan_like(self)
        q = _NUM.div(1.0, 1.0, c, c)
        return self.scale(float(q[0]), float(q[1]))

    def __rtruediv__(self, other: Any) -> TM:
        return _reciprocal(self) * float(other)

    def __pow__(self, n: Any) -> TM:
        return _power(self, n)

    # -- comparisons: decided on the range of the difference --------------
    def _diff(self, other: Any) -> tuple[float, float]:
        d = self - other
        lo, hi = d.range()
        if lo < 0 < hi:
            o = float(other.lo[0]) if isinstance(other, TM) else float(other)
            _note_kink(d, max(abs(float(self.lo[0])), abs(o)))  # a switch inside the step
        return lo, hi

    def __lt__(self, other: Any) -> TriBool:
        lo, hi = self._diff(other)
        return TriBool(hi < 0, lo < 0)

    def __le__(self, other: Any) -> TriBool:
        lo, hi = self._diff(other)
        return TriBool(hi <= 0, lo <= 0)

    def __gt__(self, other: Any) -> TriBool:
        lo, hi = self._diff(other)
        return TriBool(lo > 0, hi > 0)

    def __ge__(self, other: Any) -> TriBool:
        lo, hi = self._diff(other)
        return TriBool(lo >= 0, hi >= 0)

    def __eq__(self, other: Any) -> TriBool:  # type: ignore[override]
        lo, hi = self._diff(other)
        return TriBool(lo == 0 and hi == 0, lo <= 0 <= hi)

    def __ne__(self, other: Any) -> TriBool:  # type: ignore[override]
        eq = self == other
        return TriBool(not eq.possible, not eq.certain)

    def __repr__(self) -> str:
        return f"TM(lo={self.lo.tolist()}, hi={self.hi.tolist()})"


def _pairs(alo, ahi, blo, bhi):
    return [(alo, blo), (alo, bhi), (ahi, blo), (ahi, bhi)]


def _zero_inf(product: np.ndarray, a: Any, b: Any) -> np.ndarray:
    """0 * inf counts as 0; a NaN operand stays NaN."""
    bad = np.isnan(product)
    if not bad.any():
        return product
    return np.where(bad & ~(np.isnan(a) | np.isnan(b)), 0.0, product)


def _nan_like(x: TM) -> TM:
    nan = np.full_like(x.lo, np.nan)
    return TM(nan, nan.copy(), x.ctx)


def _fold(s_lo: np.ndarray, s_hi: np.ndarray, ctx: _Context) -> TM:
    """Degrees above K folded into degree K: c tau**d in (c [0, h**(d-K)]) tau**K."""
    k = ctx.order
    if s_lo.size <= k + 1:
        return TM(s_lo, s_hi, ctx)
    h = ctx.h_up[1 : s_lo.size - k]
    with np.errstate(invalid="ignore"):
        extra_lo = np.minimum(0.0, _down(s_lo[k + 1 :] * h))
        extra_hi = np.maximum(0.0, _up(s_hi[k + 1 :] * h))
    lo, hi = s_lo[: k + 1].copy(), s_hi[: k + 1].copy()
    lo[k] = _sum_down(np.concatenate(([lo[k]], extra_lo)))
    hi[k] = _sum_up(np.concatenate(([hi[k]], extra_hi)))
    return TM(lo, hi, ctx)


def hull(a: TM, b: TM) -> TM:
    """Coefficient-wise hull: holds every value either model holds."""
    return TM(np.fmin(a.lo, b.lo) if not _nan(a, b) else a.lo + b.lo,
              np.fmax(a.hi, b.hi) if not _nan(a, b) else a.hi + b.hi, a.ctx)


def _nan(a: TM, b: TM) -> bool:
    return bool(np.isnan(a.lo).any() or np.isnan(a.hi).any() or np.isnan(b.lo).any()
                or np.isnan(b.hi).any())


def _keeps_sign(x: TM, t: float, positive: bool) -> bool:
    """Whether ``x`` keeps the sign of its constant term over ``[0, t]`` (Horner)."""
    tu = math.nextafter(t, _INF)
    lo, hi = x.lo.tolist(), x.hi.tolist()
    a = lo[-1] if positive else hi[-1]
    for k in range(len(lo) - 2, -1, -1):
        if positive:
            a = float(_add_down(lo[k], _mul_down(a, tu) if a < 0 else 0.0))
        else:
            a = float(_add_up(hi[k], _mul_up(a, tu) if a > 0 else 0.0))
    return a > 0 if positive else a < 0


def _note_kink(d: TM, scale: float) -> None:
    """``d`` changes sign somewhere over the step: where it reaches beyond ``2**-44 (1 +
    |scale|)`` on either side of 0 (a kink that costs width, not rounding noise about a
    tie) and starts off 0 (by that, by 2**-20 of its swing and by its width), the time up
    to which it provably keeps its sign (bisection over [0, h], to 2**-40 of it) becomes
    the step's landing point if earlier. A heuristic of the step controller only: where
    a step ends decides nothing about its enclosure."""
    floor = 2.0**-44 * (1.0 + abs(float(scale)))
    r_lo, r_hi = d.range()
    if not (-r_lo > floor and r_hi > floor):
        return
    # a start within 2**-20 of the swing, or within its own width, is a tie too: there
    # the enclosure's edges, not d, cross first, and landings would not reach d's
    # switch (steps of ever less)
    start = max(max(floor, 2.0**-20 * max(-r_lo, r_hi)), float(d.hi[0] - d.lo[0]))
    if d.lo[0] > start:
        positive = True
    elif d.hi[0] < -start:
        positive = False
    else:
        return  # a tie at the start: no landing point
    ctx = d.ctx
    lo, hi = 0.0, ctx.h
    if not (hi > 0 and ctx.kink > 0) or _keeps_sign(d, min(ctx.kink, hi), positive):
        return
    for _ in range(40):
        mid = 0.5 * lo + 0.5 * hi
        if not lo < mid < hi:
            break
        if _keeps_sign(d, mid, positive):
            lo = mid
        else:
            hi = mid
    if 0 < lo < ctx.kink:
        ctx.kink = lo


def _spread(x: TM) -> float:
    """A measure of the model's width over the step (to choose between enclosures),
    summed in the C library's order."""
    w = 0.0
    for lo, hi, h in zip(x.lo.tolist(), x.hi.tolist(), x.ctx.h_up_list, strict=False):
        w += (hi - lo) * h
    return w


def tm_min(a: TM, b: TM) -> TM:
    """A model of ``min(a, b)``: the one below where decided, else the narrower of two
    enclosures, with ``d = a - b`` in ``[lo, hi]`` over the step (``lo < 0 < hi``):
    their lower edges' minimum with the upper edge of the one whose constant term is
    lower; or smooth, ``min(a, b) = a - max(0, d)`` in ``a - [0, hi]`` (``= b - max(0,
    -d)`` in ``b - [0, -lo]``), which at a tie (a and b equal at the start of the
    step) keeps the order of the model where the edges would drop it to one."""
    d = a - b
    lo, hi = d.range()
    if hi <= 0:
        return a
    if lo >= 0:
        return b
    if _nan(a, b):
        return _nan_like(a)
    upper = a.hi if a.hi[0] <= b.hi[0] else b.hi
    edges = TM(np.minimum(a.lo, b.lo), upper.copy(), a.ctx)
    base, by = (a, -hi) if hi <= -lo else (b, lo)
    smooth = TM(base.lo.copy(), base.hi.copy(), a.ctx)
    smooth.lo[0] = _add_down(smooth.lo[0], by)
    # either way a kink where d starts off 0: the step controller's landing point
    _note_kink(d, max(abs(float(a.lo[0])), abs(float(b.lo[0]))))
    return smooth if math.isfinite(smooth.lo[0]) and _spread(smooth) < _spread(edges) else edges


def tm_max(a: TM, b: TM) -> TM:
    """A model of ``max(a, b)`` (see :func:`tm_min`; smooth: ``a + [0, -lo]`` or ``b +
    [0, hi]``)."""
    d = a - b
    lo, hi = d.range()
    if lo >= 0:
        return a
    if hi <= 0:
        return b
    if _nan(a, b):
        return _nan_like(a)
    lower = a.lo if a.lo[0] >= b.lo[0] else b.lo
    edges = TM(lower.copy(), np.maximum(a.hi, b.hi), a.ctx)
    base, by = (a, -lo) if -lo <= hi else (b, hi)
    smooth = TM(base.lo.copy(), base.hi.copy(), a.ctx)
    smooth.hi[0] = _add_up(smooth.hi[0], by)
    # either way a kink where d starts off 0: the step controller's landing point
    _note_kink(d, max(abs(float(a.lo[0])), abs(float(b.lo[0]))))
    return smooth if math.isfinite(smooth.hi[0]) and _spread(smooth) < _spread(edges) else edges


# -- functions of a model: Taylor expansion with a Lagrange remainder -----------
Interval = tuple[float, float]


def _iv(x: Any) -> Interval:
    return float(x[0]), float(x[1])


def _i_add(a: Interval, b: Interval) -> Interval:
    return _iv(_NUM.add(*a, *b))


def _i_mul(a: Interval, b: Interval) -> Interval:
    return _iv(_NUM.mul(*a, *b))


def _i_div(a: Interval, b: Interval) -> Interval:
    return _iv(_NUM.div(*a, *b))


def _i_const(q: Fraction) -> Interval:
    f = float(q)
    return (float(_down(f)), float(_up(f))) if Fraction(f) != q else (f, f)


def _series_exp(x: Interval, k: int) -> list[Interval]:
    e = _iv(_NUM.exp(*x))
    return [_i_div(e, (float(math.factorial(j)),) * 2) for j in range(k + 1)]


def _series_sin_cos(x: Interval, k: int, cosine: bool) -> list[Interval]:
    s, c = _iv(_NUM.sin(*x)), _iv(_NUM.cos(*x))
    cycle = [c, (-s[1], -s[0]), (-c[1], -c[0]), s] if cosine else [s, c, (-s[1], -s[0]),
                                                                     (-c[1], -c[0])]
    return [_i_div(cycle[j % 4], (float(math.factorial(j)),) * 2) for j in range(k + 1)]


def _series_power(x: Interval, k: int, p: Fraction, value: Interval) -> list[Interval]:
    """Coefficients binom(p, j) x**(p - j) of (x + s)**p (x > 0), from x**p = value."""
    out, binom = [value], Fraction(1)
    power = value
    for j in range(1, k + 1):
        binom *= (p - (j - 1)) / j
        power = _i_div(power, x)
        out.append(_i_mul(_i_const(binom), power))
    return out


def _series_log(x: Interval, k: int) -> list[Interval]:
    out = [_iv(_NUM.log(*x))]
    for j in range(1, k + 1):
        sign = 1.0 if j % 2 == 1 else -1.0
        out.append(_i_div((sign, sign), _i_mul((float(j), float(j)), _iv(_NUM.pow_int(*x, j)))))
    return out


def _rate_series(q: list[Interval], k: int, alpha: Fraction) -> list[Interval]:
    """Coefficients of q(s)**alpha for a series q (q_0 > 0).

    ``q_0 k w_k = sum_{i=1..k} ((alpha + 1) i - k) q_i w_{k-i}`` (from q w' = alpha q' w).
    """
    w = [_iv(_NUM.pow_real(*q[0], float(alpha))) if alpha != -1 else _i_div((1.0, 1.0), q[0])]
    for n in range(1, k + 1):
        acc = (0.0, 0.0)
        for i in range(1, min(n, len(q) - 1) + 1):
            factor = _i_const((alpha + 1) * i - n)
            acc = _i_add(acc, _i_mul(factor, _i_mul(q[i], w[n - i])))
        w.append(_i_div(acc, _i_mul((float(n), float(n)), q[0])))
    return w


def _series_atan(x: Interval, k: int) -> list[Interval]:
    q = [_i_add((1.0, 1.0), _iv(_NUM.pow_int(*x, 2))), _i_mul((2.0, 2.0), x), (1.0, 1.0)]
    w = _rate_series(q, k - 1, Fraction(-1))
    return [_iv(_NUM.atan(*x))] + [_i_div(w[j - 1], (float(j), float(j))) for j in range(1, k + 1)]


def _series_asin(x: Interval, k: int, sign: float) -> list[Interval]:
    sq = _iv(_NUM.pow_int(*x, 2))
    q = [_i_add((1.0, 1.0), (-sq[1], -sq[0])), _i_mul((-2.0, -2.0), x), (-1.0, -1.0)]
    w = _rate_series(q, k - 1, Fraction(-1, 2))
    base = _iv(_NUM.asin(*x)) if sign > 0 else _iv(_NUM.acos(*x))
    return [base] + [_i_mul((sign, sign), _i_div(w[j - 1], (float(j), float(j))))
                     for j in range(1, k + 1)]


def _series_tan(x: Interval, k: int) -> list[Interval]:
    t = [_iv(_NUM.tan(*x))]
    for n in range(k):
        acc = (1.0, 1.0) if n == 0 else (0.0, 0.0)
        for i in range(n + 1):
            acc = _i_add(acc, _iv(_NUM.pow_int(*t[i], 2)) if i == n - i else _i_mul(t[i], t[n - i]))
        t.append(_i_div(acc, (float(n + 1), float(n + 1))))
    return t


def _compose(g: TM, series: Callable[[Interval, int], list[Interval]],
             fallback: Callable[[float, float], Any]) -> TM:
    """``f(g)`` for ``series(x, k)`` the coefficients ``f^(j)(x)/j!``, j <= k, over ``x``."""
    ctx = g.ctx
    r = g.range()
    if not (math.isfinite(r[0]) and math.isfinite(r[1])) or g.is_constant():
        return _constant(fallback, r, g)
    a = float(0.5 * g.lo[0] + 0.5 * g.hi[0])
    a = min(max(a, float(g.lo[0])), float(g.hi[0]))
    k = ctx.order
    try:
        at_a = series((a, a), k - 1)
        over = series(r, k)[k]
    except (CdciError, ZeroDivisionError, ValueError, OverflowError):
        return _constant(fallback, r, g)
    if not all(math.isfinite(v) for pair in (*at_a, over) for v in pair):
        return _constant(fallback, r, g)
    delta = g - a
    acc = TM.const(*over, ctx)
    for j in range(k - 1, -1, -1):
        acc = delta * acc + TM.const(*at_a[j], ctx)
    return acc


def _constant(kernel: Callable[[float, float], Any], r: Interval, g: TM) -> TM:
    """The constant model of ``kernel``'s interval range over ``r`` (order 0)."""
    if any(math.isnan(v) for v in r):
        return _nan_like(g)
    try:
        lo, hi = _iv(kernel(*r))
    except CdciError:
        return _nan_like(g)
    return TM.const(lo, hi, g.ctx)


def _reciprocal(g: TM) -> TM:
    lo, hi = g.range()
    if not (lo > 0 or hi < 0):
        return _nan_like(g)  # a division the kernels guard, or garbage of a dead branch

    def series(x: Interval, k: int) -> list[Interval]:
        return _rate_series([x, (1.0, 1.0)], k, Fraction(-1))

    return _compose(g, series, lambda a, b: _NUM.div(1.0, 1.0, a, b))


def _power(g: TM, n: Any) -> TM:
    if isinstance(n, TM):
        if not (n.is_constant() and n.lo[0] == n.hi[0]):
            raise BoundingError("a power with a Taylor-model exponent")
        n = n.lo[0]  # an exact float (a parameter's value)
    p = float(n)
    if p.is_integer() and abs(p) <= 64:
        m = int(abs(p))
        result, base = None, g
        while m:
            if m & 1:
                result = base if result is None else result * base
            m >>= 1
            if m:
                base = base * base
        result = g.lift(1.0) if result is None else result
        return _reciprocal(result) if p < 0 else result
    lo, _ = g.range()
    if not lo > 0:
        return _constant(lambda a, b: _NUM.pow_real(a, b, p), g.range(), g)
    q = Fraction(p)

    def series(x: Interval, k: int) -> list[Interval]:
        return _series_power(x, k, q, _iv(_NUM.pow_real(*x, p)))

    return _compose(g, series, lambda a, b: _NUM.pow_real(a, b, p))


def _positive_only(series: Callable, domain_lo: float) -> Callable:
    def checked(x: Interval, k: int) -> list[Interval]:
        if not x[0] > domain_lo:
            raise ValueError("outside the domain")
        return series(x, k)

    return checked


def _inside_unit(series: Callable) -> Callable:
    def checked(x: Interval, k: int) -> list[Interval]:
        if not (x[0] > -1.0 and x[1] < 1.0):
            raise ValueError("outside (-1, 1)")
        return series(x, k)

    return checked


def _point(fn: Callable[[TM], TM], numpy_fn: Callable) -> Callable:
    """A point function of ``iv.f``: on models ``fn``, on plain numbers numpy's.

    On one model object, or on two points of one value (a point box's u_lo and
    u_hi), twice in a step it returns one model object: ``f(x)`` against
    ``f(x)`` is then decided exactly (``x - x = 0``, :meth:`TM.__sub__`), as a
    kernel given ``(x, x)`` expects (``tan``'s pole test ``tan(lo) > tan(hi)``)."""

    def apply(x: Any, *rest: Any) -> Any:
        if isinstance(x, TM):
            if rest:
                return fn(x, *rest)
            memo = x.ctx.memo
            point = x.is_constant() and x.lo[0] == x.hi[0]
            key = (id(apply), True, float(x.lo[0])) if point else (id(apply), False, id(x))
            hit = memo.get(key)
            if hit is None or (not point and hit[0] is not x):
                hit = (x, fn(x))
                memo[key] = hit
            return hit[1]
        with np.errstate(all="ignore"):
            return numpy_fn(x, *rest)

    return apply


def _abs(g: TM) -> TM:
    lo, hi = g.range()
    if lo >= 0:
        return g
    if hi <= 0:
        return -g
    _note_kink(g, 0.0)
    return TM(g.ctx.zeros.copy(), np.maximum(g.hi, -g.lo), g.ctx)


def _floor(g: TM) -> TM:
    lo, hi = g.range()
    return TM.const(math.floor(lo) if math.isfinite(lo) else lo,
                    math.floor(hi) if math.isfinite(hi) else hi, g.ctx)


def _atan2(y: Any, x: Any) -> Any:
    if not isinstance(y, TM) and not isinstance(x, TM):
        return np.arctan2(y, x)
    ref = y if isinstance(y, TM) else x
    x = ref.lift(x)
    y = ref.lift(y)
    if _nan(x, y):
        return _nan_like(ref)
    x_lo, x_hi = x.range()
    y_lo, y_hi = y.range()
    pi = float(_up(math.pi))  # pi in [math.pi, pi], pi / 2 in [math.pi / 2, pi / 2]
    if x_lo > 0:
        return _f_atan(y / x)
    if y_lo > 0 or y_hi < 0:  # +-pi/2 - atan(x / y)
        m = -_f_atan(x / y)
        c = (math.pi / 2, pi / 2) if y_lo > 0 else (-(pi / 2), -(math.pi / 2))
        return _shifted(m, *c)
    if x_hi < 0 and y_lo >= 0:  # atan(y / x) + pi
        return _shifted(_f_atan(y / x), math.pi, pi)
    return TM.const(-pi, pi, ref.ctx)


def _shifted(m: TM, c_lo: float, c_hi: float) -> TM:
    """The model plus the interval ``[c_lo, c_hi]``."""
    lo, hi = m.lo.copy(), m.hi.copy()
    lo[0] = _add_down(lo[0], c_lo)
    hi[0] = _add_up(hi[0], c_hi)
    return TM(lo, hi, m.ctx)


def _f_sqrt(g: TM) -> TM:
    if not g.range()[0] > 0:
        return _constant(_NUM.sqrt, g.range(), g)
    half = Fraction(1, 2)

    def series(x: Interval, k: int) -> list[Interval]:
        return _series_power(x, k, half, _iv(_NUM.sqrt(*x)))

    return _compose(g, _positive_only(series, 0.0), _NUM.sqrt)


def _f_atan(g: TM) -> TM:
    return _compose(g, _series_atan, _NUM.atan)


def _logical(fn: Callable) -> Callable:
    def apply(*args: Any) -> Any:
        if not any(isinstance(a, TriBool) for a in args):
            return fn(*args)
        return _tri_logic(fn, [_tri(a) for a in args])

    return apply


def _tri_logic(fn: Callable, args: list[TriBool]) -> TriBool:
    if fn is np.logical_not:
        (a,) = args
        return TriBool(not a.possible, not a.certain)
    a, b = args
    if fn is np.logical_and:
        return TriBool(a.certain and b.certain, a.possible and b.possible)
    return TriBool(a.certain or b.certain, a.possible or b.possible)


_F = SimpleNamespace(
    sin=_point(lambda g: _compose(g, lambda x, k: _series_sin_cos(x, k, False), _NUM.sin),
               np.sin),
    cos=_point(lambda g: _compose(g, lambda x, k: _series_sin_cos(x, k, True), _NUM.cos),
               np.cos),
    tan=_point(lambda g: _compose(g, _series_tan, _NUM.tan), np.tan),
    atan=_point(_f_atan, np.arctan),
    asin=_point(lambda g: _compose(g, _inside_unit(lambda x, k: _series_asin(x, k, 1.0)),
                                   _NUM.asin), np.arcsin),
    acos=_point(lambda g: _compose(g, _inside_unit(lambda x, k: _series_asin(x, k, -1.0)),
                                   _NUM.acos), np.arccos),
    atan2=_atan2,
    exp=_point(lambda g: _compose(g, _series_exp, _NUM.exp), np.exp),
    log=_point(lambda g: _compose(g, _positive_only(_series_log, 0.0), _NUM.log), np.log),
    sqrt=_point(_f_sqrt, np.sqrt),
    abs=_point(_abs, np.abs),
    floor=_point(_floor, np.floor),
    power=lambda x, n: _power(x, n) if isinstance(x, TM) else np.power(x, n),
    logical_and=_logical(np.logical_and),
    logical_or=_logical(np.logical_or),
    logical_not=_logical(np.logical_not),
)


def _model_of(values: Sequence[Any]) -> TM | None:
    for v in values:
        if isinstance(v, TM):
            return v
    return None


def _pick_min(a: Any, b: Any) -> Any:
    ref = _model_of((a, b))
    if ref is None:
        return np.minimum(a, b)
    return tm_min(ref.lift(a), ref.lift(b))


def _pick_max(a: Any, b: Any) -> Any:
    ref = _model_of((a, b))
    if ref is None:
        return np.maximum(a, b)
    return tm_max(ref.lift(a), ref.lift(b))


class _TaylorBackend:
    """The array primitives of :class:`IntervalOps` over Taylor models of one step."""

    def __init__(self, ctx: _Context) -> None:
        self.ctx = ctx
        self.masks: list[TriBool] = []
        self.f = _F

    def _hull(self, a: Any, b: Any) -> Any:
        """A value holding both ``a`` and ``b`` (models, numbers or conditions)."""
        if isinstance(a, (TriBool, bool, np.bool_)) or isinstance(b, (TriBool, bool, np.bool_)):
            a, b = _tri(a), _tri(b)
            return TriBool(a.certain and b.certain, a.possible or b.possible)
        ref = _model_of((a, b))
        if ref is None:
            lo, hi = float(a), float(b)
            if math.isnan(lo) or math.isnan(hi):
                return TM.const(math.nan, math.nan, self.ctx)
            return lo if lo == hi else TM.const(min(lo, hi), max(lo, hi), self.ctx)
        return hull(ref.lift(a), ref.lift(b))

    def padded(self, value: Any, error: Any) -> tuple[Any, Any]:
        # a model holds the real value of its expression already (every operation on
        # models rounds outward); a float (no model among its operands) is padded
        if isinstance(value, TM):
            return value, value
        return _NUM.backend.padded(np.float64(value), np.float64(error))

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        c = _tri(cond)
        if c.certain:
            return a
        if not c.possible:
            return b
        return self._hull(a, b)

    def fmin(self, a: Any, b: Any) -> Any:
        return _pick_min(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return _pick_max(a, b)

    def products(self, a_ends: tuple, b_ends: tuple) -> tuple[Any, Any]:
        values = []
        for a in a_ends:
            for b in b_ends:
                a_, b_ = a, b
                if isinstance(a_, TM) or isinstance(b_, TM):
                    values.append(a_ * b_ if isinstance(a_, TM) else b_ * a_)
                else:
                    values.append(_NUM.backend.products((np.float64(a_),), (np.float64(b_),))[0])
        return self.hull_of(values)

    def hull_of(self, values: list) -> tuple[Any, Any]:
        lo = hi = values[0]
        for v in values[1:]:
            lo, hi = _pick_min(lo, v), _pick_max(hi, v)
        return lo, hi

    def _widen(self, x: Any, rel: float, downward: bool) -> Any:
        if not isinstance(x, TM):
            b = _NUM.backend
            x = np.float64(x)
            return (b.down_libm(x) if rel > 2.0**-50 else b.down_exact(x)) if downward else (
                b.up_libm(x) if rel > 2.0**-50 else b.up_exact(x))
        return x  # a model holds the real result of the operation: nothing to cover

    def down_exact(self, x: Any) -> Any:
        return self._widen(x, 2.0**-50, True)

    def up_exact(self, x: Any) -> Any:
        return self._widen(x, 2.0**-50, False)

    def down_libm(self, x: Any) -> Any:
        return self._widen(x, 2.0**-49, True)

    def up_libm(self, x: Any) -> Any:
        return self._widen(x, 2.0**-49, False)

    down_bounded = down_libm
    up_bounded = up_libm

    def live(self) -> bool:
        """Whether the current masked region may be live somewhere on the step."""
        return all(m.possible for m in self.masks)

    def push(self, live: Any) -> None:
        self.masks.append(_tri(live))

    def pop(self) -> None:
        self.masks.pop()

    def uncovered(self, bad: Any) -> None:
        if _tri(bad).possible and self.live():
            raise BoundingError("Piecewise may be undefined on the step: no condition may hold")

    def guard(self, bad: Any, name: str, lo: Any, hi: Any, reason: str) -> Any:
        if _tri(bad).possible and self.live():
            raise BoundingError(f"{name} may be undefined over the step: {reason}")
        return None

    def poison(self, token: Any, lo: Any, hi: Any) -> tuple[Any, Any]:
        return lo, hi

    def switch(self, ops: IntervalOps, index: Any, variants: tuple, args: tuple) -> tuple:
        if isinstance(index, TriBool):
            if index.certain or not index.possible:
                return tuple(variants[1 if index.certain else 0](ops, *args))
            values = [tuple(v(ops, *args)) for v in variants]
            return tuple(self.where(TriBool(False, True), *pair) for pair in zip(*values,
                                                                                   strict=True))
        return tuple(variants[int(np.asarray(index))](ops, *args))


class TaylorOps(IntervalOps):
    """Interval operations whose end values are Taylor models over one step.

    Parameters
    ----------
    ctx : _Context
        The step (degree, length).
    """

    def __init__(self, ctx: _Context) -> None:
        super().__init__(_TaylorBackend(ctx))

    def select(self, *triples: Any) -> tuple[Any, Any]:
        """The hull of the branches possibly live (one undecided counts as live)."""
        b = self.backend
        lo = hi = None
        for live, blo, bhi in zip(triples[::3], triples[1::3], triples[2::3], strict=True):
            if not _tri(live).possible:
                continue
            lo = blo if lo is None else b.fmin(lo, blo)
            hi = bhi if hi is None else b.fmax(hi, bhi)
        return (math.inf, -math.inf) if lo is None else (lo, hi)

    def intersect(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] & [bl, bh]``; a NaN end of the second is ignored."""
        b = self.backend
        return (al if _is_nan(bl) else b.fmax(al, bl)), (ah if _is_nan(bh) else b.fmin(ah, bh))

    def minimize(self, *args: Any, **kwargs: Any) -> Any:
        raise BoundingError("the validated mode does not take iv.minimize (strategy optimize)")

    maximize = minimize


def _is_nan(x: Any) -> bool:
    if isinstance(x, TM):
        return bool(np.isnan(x.lo).any() or np.isnan(x.hi).any())
    return bool(np.isnan(x))


# -- tables of a state ------------------------------------------------------------
def _table_end(table: Any, p: TM) -> TM:
    """The table's value at the argument ``p``: linear in ``p`` on one segment, else
    the constant range over what ``p`` sweeps."""
    a, b = p.range()
    x = table.x
    if not (a >= x[0] and b <= x[-1]):
        raise TableError(f"table '{table.name}' queried on [{a!r}, {b!r}] over a step")
    k = _segment(x, a)
    if b <= x[k + 1]:
        return _line(table, p, k, _slope(table, k))
    if k + 2 <= x.size - 1 and b <= x[k + 2]:
        s0, s1 = _slope(table, k), _slope(table, k + 1)
        if s1[0] >= s0[1] or s1[1] <= s0[0]:
            # across one breakpoint: the max (convex) or min (concave) of the lines
            l0, l1 = _line(table, p, k, s0), _line(table, p, k + 1, s1)
            return tm_max(l0, l1) if s1[0] >= s0[1] else tm_min(l0, l1)
    # the argument reaches a breakpoint: where its start is off them, when
    k0 = _segment(x, float(p.lo[0]))
    _note_kink(p - float(x[k0]), x[k0])
    _note_kink(p - float(x[k0 + 1]), x[k0 + 1])
    lo, hi = table.range(a, b)
    return TM.const(float(lo), float(hi), p.ctx)


def _segment(x: np.ndarray, v: float) -> int:
    return min(max(int(np.searchsorted(x, v, side="right")) - 1, 0), x.size - 2)


def _slope(table: Any, k: int) -> Interval:
    x, y = table.x, table.y
    return _i_div(_i_add((float(y[k + 1]),) * 2, (-float(y[k]),) * 2),
                  _i_add((float(x[k + 1]),) * 2, (-float(x[k]),) * 2))


def _line(table: Any, p: TM, k: int, slope: Interval) -> TM:
    """Segment k's line ``y_k + s_k (p - x_k)`` on the model ``p``."""
    return (p - float(table.x[k])).scale(*slope) + float(table.y[k])


def _table_query(table: Any, p_lo: TM, p_hi: TM) -> tuple[tuple, tuple]:
    """The range over ``[p_lo, p_hi]``: the ends' values and those at the breakpoints
    inside; one possibly but not certainly inside over the step (an end crossing it)
    enters as the value at the box's point nearest it, ``table(max(p_lo, min(x_i,
    p_hi)))``, which is y_i where x_i is inside and an end's value where not (a
    breakpoint's value held over the whole step would loosen the rates where it is
    outside)."""
    at_lo, at_hi = _table_end(table, p_lo), _table_end(table, p_hi)
    r_lo, r_hi = tm_min(at_lo, at_hi), tm_max(at_lo, at_hi)
    a, a2 = p_lo.range()
    b2, b = p_hi.range()
    certain = []
    for i in np.flatnonzero((table.x > a) & (table.x < b)).tolist():
        xi = float(table.x[i])
        if a2 < xi < b2:
            certain.append(float(table.y[i]))
            continue
        g = _table_end(table, tm_max(p_lo, tm_min(p_lo.lift(xi), p_hi)))
        r_lo, r_hi = tm_min(r_lo, g), tm_max(r_hi, g)
    if certain:
        r_lo = tm_min(r_lo, r_lo.lift(min(certain)))
        r_hi = tm_max(r_hi, r_hi.lift(max(certain)))
    return (r_lo, r_hi, at_lo, at_hi), (at_lo, at_lo, at_hi, at_hi)


# -- the integrator ---------------------------------------------------------------
class ValidatedStats:
    """Counters of one validated integration: accepted and rejected steps, evaluations
    of the bounds on Taylor models."""

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected = 0
        self.evaluations = 0


def validated_propagate(
    module: Any,
    t0: float,
    t1: float,
    box: Sequence[np.ndarray],
    tables: Sequence[Any],
    table_args: Sequence[tuple[str, int]],
    domain: tuple[np.ndarray, np.ndarray],
    *,
    rtol: float = 1e-11,
    atol: float = 1e-13,
    max_steps: int = 100_000,
    order: int = ORDER,
    compiled: bool = False,
) -> tuple[np.ndarray, np.ndarray, ValidatedStats]:
    """A rigorous enclosure at t1 of the bound ODE of ``module`` from the box at t0.

    Parameters
    ----------
    module : module
        The generated predictor module (its ``bounds``).
    t0, t1 : float
        Start and end time (s), ``t1 >= t0``.
    box : sequence of six (k,) arrays
        x_lo, x_hi, u_lo, u_hi, th_lo, th_hi (inputs and parameters held).
    tables, table_args : sequences
        Prepared :class:`~cdci_gen.runtime.tables.Table` objects and their
        ``(kind, index)`` arguments, in ``module.TABLES`` order.
    domain : (ndarray, ndarray)
        The declared state domain (each evaluation clips to it).
    rtol, atol : float
        The width each step may add per component: ``atol + rtol |y|``.
    max_steps : int
        Budget of accepted plus rejected steps.
    order : int
        Degree of the Taylor models.
    compiled : bool
        Each step in C (:mod:`cdci_gen.runtime.validated_tape`; the same
        step, the same guarantee), where a compiler is found and ``order`` is
        its degree; an error the C step meets is raised from this module's
        step (the same error as without).

    Returns
    -------
    x_lo, x_hi : ndarray, shape (n,)
        Every true trajectory from the box lies in ``[x_lo, x_hi]`` at t1.
    stats : ValidatedStats

    Raises
    ------
    DivergenceError
        Non-finite bounds, the step budget spent, or no step above
        ``MIN_STEP_FRACTION`` of the interval could be verified.
    BoundingError, TableError
        The bounds undefined (a table left behind) at a negligible step.
    """
    n = len(module.STATES)
    dom_lo, dom_hi = (np.asarray(d, dtype=float) for d in domain)
    y = np.concatenate([np.asarray(box[0], float), np.asarray(box[1], float)])
    held = [list(np.asarray(part, dtype=np.float64)) for part in box[2:]]
    stats = ValidatedStats()
    span = t1 - t0
    if span <= 0:
        return y[:n].copy(), y[n:].copy(), stats
    if not np.all(np.isfinite(y)):
        raise DivergenceError(f"the bounds are not finite at t = {t0!r}: {y.tolist()}")
    inputs = _input_tables(tables, table_args, held)
    c_step = None
    if compiled and order == ORDER:
        from cdci_gen.runtime.validated_tape import stepper

        c_step = stepper(module, held, list(tables), list(table_args), inputs,
                         (dom_lo, dom_hi))
        whole = None if c_step is None else c_step.propagate(
            y, t0, t1, rtol, atol, max_steps, MIN_STEP_FRACTION, WIDTH_RETRIES,
            WARM_ITERATIONS, GUESS_ITERATIONS)
        if whole is not None:
            # the loop below, run in C (no Python between steps)
            y, stats.accepted, stats.rejected = whole
            stats.evaluations = c_step.evaluations
            return y[:n].copy(), y[n:].copy(), stats
    t, h = t0, min(span, 0.05)
    min_step = MIN_STEP_FRACTION * span
    error: CdciError | None = None
    widths = 0
    pending = None  # a verified step rejected for its width: (h, ratio, ratio / h, lo, hi,
    # poly)
    guess = None  # the warm start of the next step (2n, order + 1), or None: cold
    resume = 0.0  # after a landing on a kink: the rest of the step that found it
    landing, landed = False, 0  # the step is a landing; landings in a row
    while t < t1:
        if stats.accepted + stats.rejected >= max_steps:
            raise DivergenceError(
                f"the validated integrator used its {max_steps} steps before t1 = {t1!r} "
                f"(at t = {t!r})"
            )
        last = t + h >= t1 or t1 - (t + h) < min_step
        if last:
            h = t1 - t
        if guess is not None:
            hk = _predict_crossing(tables, table_args, n, y, guess, h)
            # (not within 2**-10 of the start: an end a hair behind a breakpoint, which
            # the verified steps' landings take)
            if min_step < hk < h and hk >= 2.0**-10 * h and t1 - (t + hk) >= min_step:
                resume, h, last = h - hk, hk, False  # past the breakpoint, the step goes on
        if c_step is not None:
            status, ends, poly, kink = c_step.step(y, h, guess, WARM_ITERATIONS,
                                                   GUESS_ITERATIONS)
            stats.evaluations = c_step.evaluations
            if status != 0 and h <= min_step:
                c_step = None  # the numpy step raises the error it meets
        if c_step is None:
            ctx = _Context(order, h)
            try:
                z = _step(module, y, ctx, n, held, tables, table_args, inputs, dom_lo, dom_hi,
                          stats, guess)
            except CdciError as err:
                z, error = None, err
            kink = ctx.kink
            status = 0 if z is not None else 1
            if z is not None:
                ends = [zc.at_end() for zc in z]
                poly = np.array([0.5 * m.lo + 0.5 * m.hi for m in z])
        if status != 0:
            guess = None
            stats.rejected += 1
            if h <= min_step:
                raise error if error is not None else DivergenceError(
                    f"no validated step could be taken at t = {t!r} (the bounds blow up)"
                )
            h = max(0.25 * h, min_step)
            resume = 0.0
            error = None
            continue
        lo = np.array([ends[i][0] for i in range(n)])
        hi = np.array([ends[n + i][1] for i in range(n)])
        width = np.array([e[1] - e[0] for e in ends])
        tol = atol + rtol * np.abs(y)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = float(np.max(width / tol))
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            stats.rejected += 1
            if h <= min_step:
                raise DivergenceError(f"the validated bounds became non-finite near t = {t!r}")
            guess = None
            h *= 0.25
            resume = 0.0
            continue
        if ratio > 1.0 and pending is not None and ratio / h >= 0.5 * pending[2]:
            # shortening did not narrow the result per second (a width of the first
            # order, from a decision left open): the longer step, as wide, is taken
            h, ratio, lo, hi, poly = pending[0], pending[1], pending[3], pending[4], pending[5]
            last = t + h >= t1 or t1 - (t + h) < min_step
            ratio = 0.9 ** (order + 1)  # hold the step
            resume = 0.0
        elif ratio > 1.0 and widths < WIDTH_RETRIES and h > min_step:
            stats.rejected += 1
            widths += 1
            pending = (h, ratio, ratio / h, lo, hi, poly)
            # the first kink of the step, where one is found, is the next end (the step
            # then smooth, the next starting at a tie); else shorter by the width
            shrink = max(0.1, 0.9 * ratio ** (-1.0 / (order + 1)))
            # (not a third time in a row: a kink that slides ahead)
            landing = min_step < kink < h and landed < 2
            resume, h = (h - kink, kink) if landing else (0.0, h * shrink)
            landed += landing
            guess = poly if WARM_ITERATIONS > 0 else None  # the same start, the same tau
            continue
        widths = 0
        pending = None
        stats.accepted += 1
        t = t1 if last else t + h
        guess = None if WARM_ITERATIONS == 0 else _shift(poly, h)
        y = np.concatenate([np.minimum(np.maximum(lo, dom_lo), dom_hi),
                            np.minimum(np.maximum(hi, dom_lo), dom_hi)])
        if not np.all(y[:n] <= y[n:]):
            raise DivergenceError(f"the validated bounds crossed near t = {t!r}")
        grow = 4.0 if ratio == 0.0 else min(4.0, max(0.2, 0.9 * ratio ** (-1.0 / (order + 1))))
        h *= grow
        if resume > h:
            h = resume  # past the kink, the step that found it goes on
        resume = 0.0
        if not landing:
            landed = 0
        landing = False
    return y[:n].copy(), y[n:].copy(), stats


def validated_flat(
    module: Any,
    t0: float,
    t1: float,
    box: list[float],
    tables: Sequence[Any],
    table_args: Sequence[tuple[str, int]],
    domain: tuple[np.ndarray, np.ndarray],
    *,
    rtol: float,
    atol: float,
    max_steps: int,
) -> list[float] | None:
    """:func:`validated_propagate` (``compiled=True``) of one flat box where its C
    controller takes the whole span: ``x_lo + x_hi`` at t1, bit for bit its result.

    ``box`` is ``x_lo + x_hi + u_lo + u_hi + th_lo + th_hi`` (floats), the
    other arguments as there. None wherever that call would do anything else
    (``t1 <= t0``, a state not finite, an interval not ordered or NaN, no C
    step, an error or a step the C hands to numpy): the caller then runs
    :func:`validated_propagate`, which gives the result or raises. The
    observer's per-box path (``BoxRunner.propagate``): no arrays built per box.
    """
    n, m, q = len(module.STATES), len(module.INPUTS), len(module.PARAMETERS)
    if not t1 > t0 or len(box) != 2 * (n + m + q):
        return None
    cuts = (0, n, 2 * n, 2 * n + m, 2 * (n + m), 2 * (n + m) + q, 2 * (n + m + q))
    for k in (0, 2, 4):
        a, b, c = cuts[k], cuts[k + 1], cuts[k + 2]
        if not all(lo <= hi for lo, hi in zip(box[a:b], box[b:c], strict=True)):
            return None
    y = box[: 2 * n]
    if not all(map(math.isfinite, y)):
        return None
    from cdci_gen.runtime.validated_tape import stepper

    held = [box[cuts[k] : cuts[k + 1]] for k in range(2, 6)]
    c_step = stepper(module, held, tables, table_args, _input_tables(tables, table_args, held),
                     domain)
    if c_step is None:
        return None
    whole = c_step.propagate(y, t0, t1, rtol, atol, max_steps, MIN_STEP_FRACTION,
                             WIDTH_RETRIES, WARM_ITERATIONS, GUESS_ITERATIONS)
    return None if whole is None else whole[0].tolist()


def _poly_at(p0: float, q: list[float], tau: float) -> float:
    v = q[-1]
    for k in range(len(q) - 2, 0, -1):
        v = v * tau + q[k]
    return p0 + v * tau


def _predict_crossing(tables, table_args, n, y, guess, h) -> float:
    """The first time in (0, h) just past which an end of a state table's argument,
    as the warm start's polynomials predict it from y, reaches a breakpoint other than
    the one it starts on (bisection of the polynomial; the C controller's, operation
    for operation); h where none. A step ending there crosses the breakpoint by a
    hair (a tie the two lines' max or min takes at full order) rather than being
    rejected for the width of the crossing."""
    first = h
    for table, (kind, index) in zip(tables, table_args, strict=True):
        if kind != "state":
            continue
        x = table.x
        for c in (index, n + index):
            q = guess[c].tolist()
            p0 = float(y[c])
            seg = _segment(x, p0)
            ph = _poly_at(p0, q, first)
            if ph > x[seg + 1]:
                b = float(x[seg + 1])
            elif ph < x[seg] and p0 > x[seg]:
                b = float(x[seg])
            else:
                continue
            a, e = 0.0, first
            for _ in range(60):
                m = 0.5 * a + 0.5 * e
                if not a < m < e:
                    break
                if (_poly_at(p0, q, m) - b) * (p0 - b) > 0:
                    a = m
                else:
                    e = m
            first = min(first, e)
    return first


def _input_tables(tables, table_args, held) -> dict[int, tuple[tuple, tuple]]:
    """The constant entries of tables of an input (queried once)."""
    out = {}
    u_lo, u_hi = held[0], held[1]
    for k, (table, (kind, index)) in enumerate(zip(tables, table_args, strict=True)):
        if kind == "input":
            v = [float(np.asarray(e)) for e in table.query_enclosed(u_lo[index], u_hi[index])]
            out[k] = tuple(v)
    return out


def _rates(module, ops, y_tm, n, held, tables, table_args, inputs, dom_lo, dom_hi, stats):
    """The bounds on the Taylor models ``y_tm`` (2n), clipped to the domain: 2n models."""
    stats.evaluations += 1
    e = []
    for i, comp in enumerate(y_tm):
        d = i % n
        v = comp
        if math.isfinite(dom_lo[d]):
            v = tm_max(v, v.lift(float(dom_lo[d])))
        if math.isfinite(dom_hi[d]):
            v = tm_min(v, v.lift(float(dom_hi[d])))
        e.append(v)
    e_lo, e_hi = e[:n], e[n:]
    tab = {}
    for k, (name, table, (kind, index)) in enumerate(
        zip(module.TABLES, tables, table_args, strict=True)
    ):
        if kind == "state":
            values, at = _table_query(table, e_lo[index], e_hi[index])
        else:
            v = inputs[k]
            ctx = ops.backend.ctx
            point = [TM.const(x, x, ctx) for x in v]
            values = (point[0], point[1], TM.const(v[4], v[5], ctx), TM.const(v[6], v[7], ctx))
            at = tuple(point[4:8])
        tab[name], tab[f"{name}.at"] = values, at
    with np.errstate(all="ignore"):
        dlo, dhi = module.bounds(ops, e_lo, e_hi, *held, tab)
    ref = y_tm[0]
    return [ref.lift(d) for d in (*dlo, *dhi)]


def _picard(y0: np.ndarray, rates: list[TM], ctx: _Context) -> list[TM]:
    """``y0 + integral_0^tau`` of each rate model (degree K+1 folded into K)."""
    k = ctx.order
    div = np.arange(1, k + 1, dtype=float)
    out = []
    for y, r in zip(y0, rates, strict=True):
        lo = np.empty(k + 1)
        hi = np.empty(k + 1)
        lo[0] = hi[0] = y
        with np.errstate(invalid="ignore", over="ignore"):
            lo[1:] = _down(r.lo[:k] / div)
            hi[1:] = _up(r.hi[:k] / div)
            # the top rate coefficient: c tau**(K+1)/(K+1) in (c [0, h]/(K+1)) tau**K
            top_lo = min(0.0, float(_down(_down(r.lo[k] * ctx.h_up[1]) / (k + 1))))
            top_hi = max(0.0, float(_up(_up(r.hi[k] * ctx.h_up[1]) / (k + 1))))
        lo[k] = _sum_down(np.array([lo[k], top_lo]))
        hi[k] = _sum_up(np.array([hi[k], top_hi]))
        out.append(TM(lo, hi, ctx))
    return out


def _with_remainder(models: list[TM], r: np.ndarray) -> list[TM]:
    """The models with their constant terms widened to ``y0 -+ r`` (a remainder)."""
    out = []
    for m, w in zip(models, r, strict=True):
        lo, hi = m.lo.copy(), m.hi.copy()
        lo[0], hi[0] = _down(lo[0] - w), _up(hi[0] + w)
        out.append(TM(lo, hi, m.ctx))
    return out


def _needed(image: list[TM], candidate: list[TM]) -> np.ndarray:
    """Per component, the remainder the candidate needs to hold the image at every tau.

    The image's lower edge minus the candidate's is ``r + sum_{k>=1} d_k tau**k``
    (its constant term exactly y0): it is >= 0 on [0, h] when ``r >= -sum_k
    min(0, d_k) h**k``; the upper edges likewise. NaN where a value is NaN.
    """
    out = np.empty(len(image))
    for i, (a, b) in enumerate(zip(image, candidate, strict=True)):
        h = a.ctx.h_up[1 : a.lo.size]
        with np.errstate(invalid="ignore"):
            below = np.minimum(0.0, _down(_down(a.lo[1:] - b.lo[1:]) * h))
            above = np.maximum(0.0, _up(_up(a.hi[1:] - b.hi[1:]) * h))
        out[i] = max(-_sum_down(below), _sum_up(above)) if not (
            np.isnan(below).any() or np.isnan(above).any()) else math.nan
    return out


def _shift(poly: np.ndarray, h: float) -> np.ndarray | None:
    """The polynomials ``poly`` (2n, K + 1) in tau re-expanded about tau = h (the next
    step's warm start), in the C step's order of operations; None if not finite."""
    rows = poly.tolist()
    size = poly.shape[1]
    out = np.empty_like(poly)
    for i, p in enumerate(rows):
        for j in range(size):
            total, power = 0.0, 1.0
            for k in range(j, size):
                total += p[k] * float(math.comb(k, j)) * power
                power *= h
            if not math.isfinite(total):
                return None
            out[i, j] = total
    return out


def _step(module, y0, ctx, n, held, tables, table_args, inputs, dom_lo, dom_hi, stats,
          guess=None):
    """The verified Taylor models of one step (``ctx``: its length and degree) from the
    point y0, or None; ``ctx.kink`` then holds the step's first kink (or inf).

    ``guess`` (2n, order + 1): the polynomial parts to start the Picard iterations
    from (``WARM_ITERATIONS`` of them), else the constant y0 (``order + 2``); any
    start is sound, the inclusion check decides."""
    order = ctx.order
    ops = TaylorOps(ctx)
    # the held values as constant models: every operation on them rounds outward
    held = [[TM.const(x, x, ctx) for x in part] for part in held]

    def picard(models):
        return _picard(y0, _rates(module, ops, models, n, held, tables, table_args, inputs,
                                  dom_lo, dom_hi, stats), ctx)

    if guess is None:
        models = [TM.const(v, v, ctx) for v in y0]
        iterations = order + 2
    else:
        models = []
        for v, g in zip(y0, guess, strict=True):
            c = np.array(g, dtype=float)
            c[0] = v
            models.append(TM(c, c.copy(), ctx))
        iterations = WARM_ITERATIONS
    for _ in range(iterations - 1):
        models = picard(models)
    image = picard(models)
    r = 2.0 * _needed(image, models) + 2.0**-50 * np.abs(y0) + 1e-300
    for _ in range(VERIFY_TRIES):
        if not np.all(np.isfinite(r)):
            return None
        candidate = _with_remainder(image, r)
        image = picard(candidate)
        if any(np.isnan(m.lo).any() or np.isnan(m.hi).any() for m in image):
            return None
        need = _needed(image, candidate)
        if np.all(need <= r):
            return image
        r = np.maximum(2.0 * need, r)
    return None
