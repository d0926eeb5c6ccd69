"""Interval operations, written once over a tiny array backend.

Every operation takes intervals as ``(lo, hi)`` pairs of arrays (or scalars)
and returns a pair ``(lo, hi)`` that encloses the exact range of the
operation over the box: for every point ``a`` in ``[al, ah]`` (and ``b`` in
``[bl, bh]``) the exact real result ``f(a, b)`` lies in ``[lo, hi]``. Two
instances exist:

- :class:`NumpyOps`: numpy arrays of any common (broadcastable) batch shape,
  python floats too. Used by ``bounds_rhs`` and the fallback integrator.
- :class:`CasadiOps`: CasADi ``SX`` scalars, to build a CasADi Function of a
  generated module's ``bounds`` (the compiled path).

Exactness
    Up to the outward widening below, each result is the exact range:
    monotone functions at their endpoints; ``sin`` and ``cos`` take the
    endpoint values and add +-1 where an extremum lies inside, located by
    floor arithmetic on ``(x - pi/2) / (2 pi)`` (resp. ``x / (2 pi)``,
    ``(x - pi) / (2 pi)``); ``tan`` is monotone between its poles;
    ``pow_int`` treats even, odd and negative exponents; ``abs``, ``min2``,
    ``max2`` and ``hull`` are exact. A rounding error in the floor test can
    only misplace an extremum lying within ~2e-16 * |x| of an endpoint, where
    the endpoint value differs from +-1 by half the square of that distance:
    below the widening for |x| up to about 1e8 rad, which sin and cos
    arguments are promised (beyond, not).

Floating point (outward widening)
    Both backends widen with the same formulas, so that they give the same
    bits and the compiled and Python paths agree. The lower end ``x`` of a
    correctly rounded operation (``+ - * /``, ``sqrt``, squares; error at
    most half an ulp) becomes ``min(x (1 - 2**-50), x (1 + 2**-50)) - tiny``,
    at least 3.5 ulps further out after the rounding of the widening itself;
    that of a libm function (``exp log sin cos tan atan asin acos`` and
    ``pow``, whose errors are a few ulps: glibc documents at most 1-2, and
    numpy's SIMD kernels at most 4) uses ``2**-49`` (at least 7.5 ulps). The
    upper end symmetrically. ``tiny`` is the smallest subnormal, so results
    that underflow are widened too (``x (1 +- c)`` alone would not move
    them); the widening of infinite ends is a no-op, but a lower end that
    overflowed to +inf (an upper end to -inf) of a finite value becomes the
    largest finite float (its negative). The ends of ``sin cos atan asin
    acos``, of bounded range, cannot overflow and skip that cap (~5 of the
    ~9 instructions of a widening on the compiled path). Exact operations
    (``neg abs min2 max2 hull``) are not widened. Ranges are clamped to the
    function's true range where that is sound (``sin, cos`` to [-1, 1],
    ``exp`` and even powers to >= 0).

Where a function is undefined on part of a box
    Errors (numpy: :class:`cdci_gen.errors.BoundingError` naming the
    function and the first offending interval; CasADi: NaN results, and the
    condition is recorded in :meth:`CasadiOps.undefined_flag`):

    - ``sqrt`` of an interval reaching below 0; ``log`` of one reaching
      below 0 (``log`` of an interval starting at exactly 0 gives a lower
      bound of -inf, which is sound);
    - ``div`` by an interval holding 0 (endpoints included);
    - ``tan`` over an interval holding a pole (pi/2 + k pi);
    - ``pow_real`` of an interval reaching below 0, or holding 0 for a
      negative exponent; ``pow_int`` with a negative exponent of an interval
      holding 0;
    - ``asin``, ``acos`` of an interval reaching outside [-1, 1].

    Sound clipping, for derived inverses only: ``asin_clipped`` and
    ``acos_clipped`` of an interval overlapping [-1, 1] only partly are
    evaluated on the overlap. The true argument of an inverse measurement
    map lies in [-1, 1] (a real target state produced the reading), so the
    range over the overlap still encloses the true value; such arguments
    arise from overestimation (the railway's slope from an acceleration,
    paper eqs. 30-32). An interval disjoint from [-1, 1] is an error.

Point functions are under ``iv.f`` (``iv.f.sin(x)``, ``iv.f.atan2(y, x)``,
...), with ``iv.where(cond, a, b)``, ``iv.fmin``, ``iv.fmax`` and the
constants ``iv.pi`` and ``iv.inf``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from cdci_gen.errors import BoundingError
from cdci_gen.runtime import optimize

Interval = tuple[Any, Any]

_REL_EXACT = 2.0**-50
_REL_LIBM = 2.0**-49
_TINY = 5e-324  # the smallest subnormal: widens results that underflow
#: The largest finite float: a lower end that overflowed to +inf (an upper end
#: to -inf) of a finite value becomes it, a sound and finite bound.
_HUGE = float(np.finfo(np.float64).max)
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


def _quiet(fn: Any) -> Any:
    """``fn`` without numpy's warnings for inf arguments (sin(inf)) and log(0)."""

    def quiet(x: Any) -> Any:
        with np.errstate(invalid="ignore", divide="ignore"):
            return fn(x)

    return quiet


def _ends(lo: Any, hi: Any) -> tuple:
    """The distinct ends of an interval: one for a point passed as (x, x).

    An identity test on purpose, not a flag: the emitter writes a point
    operand as the same name or literal for both ends (``iv.mul(r_lo, r_lo,
    v_lo, v_hi)``), so the call's own arguments say it. Identity implies
    equal ends and a missed one costs two products, never a bound, so the
    test is sound whatever it decides (a CasADi SX or an array works alike).
    """
    return (lo,) if lo is hi else (lo, hi)


def _widen(x: Any, rel: float, pick: Any, tiny: float, capped: bool = True) -> Any:
    """pick(x (1 - rel), x (1 + rel)) + tiny, in place on arrays (the formula CasADi uses).

    Downward (``tiny < 0``) +inf becomes the largest finite float, upward
    -inf its negative (an overflowed end of a finite value); NaN stays NaN.
    Not ``capped``: the end of a function of bounded range, which cannot
    have overflowed (the same bits for every finite and NaN ``x``).
    """
    cap, huge = (np.minimum, _HUGE) if tiny < 0 else (np.maximum, -_HUGE)
    a = np.multiply(x, 1.0 - rel)
    b = np.multiply(x, 1.0 + rel)
    if a.ndim == 0:
        a = pick(a, b) + tiny
        return cap(a, huge) if capped else a
    pick(a, b, out=a)
    a += tiny
    if capped:
        cap(a, huge, out=a)
    return a


class _NumpyBackend:
    """Array primitives over numpy; undefined operations raise."""

    def __init__(self) -> None:
        self.masks: list[Any] = []
        self._quiet: list[Any] = []
        self.f = SimpleNamespace(
            sin=_quiet(np.sin),
            cos=_quiet(np.cos),
            tan=np.tan,
            atan=np.arctan,
            asin=np.arcsin,
            acos=np.arccos,
            atan2=np.arctan2,
            exp=np.exp,
            log=_quiet(np.log),
            sqrt=np.sqrt,
            abs=np.abs,
            floor=np.floor,
            power=np.power,
            logical_and=np.logical_and,
            logical_or=np.logical_or,
            logical_not=np.logical_not,
        )

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        return np.where(cond, a, b)

    def fmin(self, a: Any, b: Any) -> Any:
        return np.minimum(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return np.maximum(a, b)

    def products(self, a_ends: tuple, b_ends: tuple) -> Interval:
        """Min and max of the products of the ends (0 * inf counting as 0)."""
        with np.errstate(invalid="ignore"):
            ends = [a * b for a in a_ends for b in b_ends]
        lo, hi = self.hull_of(ends)
        if np.isnan(lo).any() or np.isnan(hi).any():
            # 0 * inf is 0 in interval arithmetic (the range of 0 * x is {0});
            # a NaN end (undefined) stays NaN
            lo, hi = self.hull_of(
                [
                    np.where(np.isnan(e) & ~(np.isnan(a) | np.isnan(b)), 0.0, e)
                    for e, (a, b) in zip(
                        ends, [(a, b) for a in a_ends for b in b_ends], strict=True
                    )
                ]
            )
        return lo, hi

    def hull_of(self, values: list) -> Interval:
        if len(values) == 1:
            return values[0], values[0]
        lo, hi = np.minimum(values[0], values[1]), np.maximum(values[0], values[1])
        for v in values[2:]:
            if lo.ndim and lo.shape == np.shape(v):
                # in place on the fresh arrays: a batch allocates two, not 2 k
                np.minimum(lo, v, out=lo)
                np.maximum(hi, v, out=hi)
            else:
                lo, hi = np.minimum(lo, v), np.maximum(hi, v)
        return lo, hi

    def padded(self, value: Any, error: Any) -> Interval:
        return (np.where(error < math.inf, value - error, -math.inf),
                np.where(error < math.inf, value + error, math.inf))

    def down_exact(self, x: Any) -> Any:
        return _widen(x, _REL_EXACT, np.minimum, -_TINY)

    def up_exact(self, x: Any) -> Any:
        return _widen(x, _REL_EXACT, np.maximum, _TINY)

    def down_libm(self, x: Any) -> Any:
        return _widen(x, _REL_LIBM, np.minimum, -_TINY)

    def up_libm(self, x: Any) -> Any:
        return _widen(x, _REL_LIBM, np.maximum, _TINY)

    def down_bounded(self, x: Any) -> Any:
        return _widen(x, _REL_LIBM, np.minimum, -_TINY, capped=False)

    def up_bounded(self, x: Any) -> Any:
        return _widen(x, _REL_LIBM, np.maximum, _TINY, capped=False)

    def push(self, live: Any) -> None:
        """Enter a masked region: errors count only where ``live`` (and every outer mask) holds."""
        live = np.asarray(live, dtype=bool)
        self.masks.append(np.logical_and(self.masks[-1], live) if self.masks else live)
        # rows outside the mask compute garbage (1/0, sqrt(-1)) that is discarded
        quiet = np.errstate(all="ignore")
        quiet.__enter__()
        self._quiet.append(quiet)

    def pop(self) -> None:
        self.masks.pop()
        self._quiet.pop().__exit__(None, None, None)

    def uncovered(self, bad: Any) -> None:
        bad = np.asarray(bad)
        if self.masks:
            bad = np.logical_and(bad, self.masks[-1])
        if bad.any():
            raise BoundingError("Piecewise is undefined on the box: no condition may hold")

    def guard(self, bad: Any, name: str, lo: Any, hi: Any, reason: str) -> Any:
        bad = np.asarray(bad)
        if self.masks:
            bad = np.logical_and(bad, self.masks[-1])
        if bad.any():
            shape = np.broadcast_shapes(bad.shape, np.shape(lo), np.shape(hi))
            k = int(np.flatnonzero(np.broadcast_to(bad, shape))[0])
            a = float(np.broadcast_to(lo, shape).flat[k])
            b = float(np.broadcast_to(hi, shape).flat[k])
            raise BoundingError(f"{name} is undefined on the interval [{a!r}, {b!r}]: {reason}")
        return None

    def poison(self, token: Any, lo: Any, hi: Any) -> Interval:
        return lo, hi

    def switch(self, ops: IntervalOps, index: Any, variants: tuple, args: tuple) -> tuple:
        """Each row the values of its variant; a variant no row takes is not evaluated."""
        taken = [np.asarray(index == k) for k in range(len(variants))]
        used = [k for k, rows in enumerate(taken) if rows.any()]
        if len(used) == 1:
            return tuple(variants[used[0]](ops, *args))
        return _select(ops, taken, variants, args, used)


def _select(ops: IntervalOps, taken: list, variants: tuple, args: tuple, used: list) -> tuple:
    """The variants in ``used`` each evaluated where it is taken (masked), selected by row."""
    values: tuple = ()
    for k in used:
        with ops.masked(taken[k]):
            own = variants[k](ops, *args)
        if not values:
            values = tuple(own)
        else:
            values = tuple(ops.where(taken[k], a, b) for a, b in zip(own, values, strict=True))
    return values


class _CasadiBackend:
    """Array primitives over CasADi SX; undefined operations yield NaN."""

    def __init__(self, short_circuit: bool = False, casadi: Any = None) -> None:
        if casadi is None:
            import casadi

        self._ca = casadi
        #: The recording's every value is the real result of its operation (the validated
        #: mode's C tape, ``exact_reals``): no widening for floating-point rounding then.
        self._exact = bool(getattr(casadi, "exact_reals", False))
        self.flags: list[Any] = []
        self.masks: list[Any] = []
        #: With ``short_circuit``: the recorded switches (see :meth:`switch`), else None.
        self.switches: list[Switch] | None = [] if short_circuit else None
        self.f = SimpleNamespace(
            sin=casadi.sin,
            cos=casadi.cos,
            tan=casadi.tan,
            atan=casadi.atan,
            asin=casadi.asin,
            acos=casadi.acos,
            atan2=casadi.atan2,
            exp=casadi.exp,
            log=casadi.log,
            sqrt=casadi.sqrt,
            abs=casadi.fabs,
            floor=casadi.floor,
            power=lambda x, p: x**p,
            logical_and=casadi.logic_and,
            logical_or=casadi.logic_or,
            logical_not=casadi.logic_not,
        )

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        return self._ca.if_else(self._ca.SX(cond), a, b)

    def fmin(self, a: Any, b: Any) -> Any:
        return self._ca.fmin(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        return self._ca.fmax(a, b)

    def products(self, a_ends: tuple, b_ends: tuple) -> Interval:
        """Min and max of the products of the ends."""
        return self.hull_of([a * b for a in a_ends for b in b_ends])

    def hull_of(self, values: list) -> Interval:
        lo, hi = values[0], values[0]
        for v in values[1:]:
            lo, hi = self._ca.fmin(lo, v), self._ca.fmax(hi, v)
        return lo, hi

    def _down(self, x: Any, rel: float, capped: bool = True) -> Any:
        if self._exact:
            return x
        a = self._ca.fmin(x * (1.0 - rel), x * (1.0 + rel)) - _TINY
        # not fmin(a, huge): CasADi's fmin drops NaN, an undefined value must stay NaN
        return self._ca.if_else(a > _HUGE, _HUGE, a) if capped else a

    def _up(self, x: Any, rel: float, capped: bool = True) -> Any:
        if self._exact:
            return x
        a = self._ca.fmax(x * (1.0 - rel), x * (1.0 + rel)) + _TINY
        return self._ca.if_else(a < -_HUGE, -_HUGE, a) if capped else a

    def padded(self, value: Any, error: Any) -> Interval:
        if self._exact:
            return value, value  # every value the real result (see IntervalOps.padded)
        finite = error < math.inf
        return (self.where(finite, value - error, -math.inf),
                self.where(finite, value + error, math.inf))

    def down_exact(self, x: Any) -> Any:
        return self._down(x, _REL_EXACT)

    def up_exact(self, x: Any) -> Any:
        return self._up(x, _REL_EXACT)

    def down_libm(self, x: Any) -> Any:
        return self._down(x, _REL_LIBM)

    def up_libm(self, x: Any) -> Any:
        return self._up(x, _REL_LIBM)

    def down_bounded(self, x: Any) -> Any:
        return self._down(x, _REL_LIBM, capped=False)

    def up_bounded(self, x: Any) -> Any:
        return self._up(x, _REL_LIBM, capped=False)

    def push(self, live: Any) -> None:
        live = self._ca.SX(live)
        self.masks.append(self._ca.logic_and(self.masks[-1], live) if self.masks else live)

    def pop(self) -> None:
        self.masks.pop()

    def _flag(self, token: Any) -> None:
        # outside the mask an undefined value is discarded: it does not count
        self.flags.append(self._ca.logic_and(token, self.masks[-1]) if self.masks else token)

    def uncovered(self, bad: Any) -> None:
        self._flag(self._ca.SX(bad))

    def guard(self, bad: Any, name: str, lo: Any, hi: Any, reason: str) -> Any:
        token = self._ca.SX(bad)
        self._flag(token)
        return token

    def poison(self, token: Any, lo: Any, hi: Any) -> Interval:
        nan = float("nan")
        return self._ca.if_else(token, nan, lo), self._ca.if_else(token, nan, hi)

    def switch(self, ops: IntervalOps, index: Any, variants: tuple, args: tuple) -> tuple:
        """Inline: every variant built, the value selected (CasADi's if_else, both sides run).

        With ``short_circuit``: each variant becomes a CasADi Function of the
        arguments and the switch a ``Function.conditional`` of them (only the
        taken one runs), recorded in :attr:`switches`; the value is a fresh
        vector (the values, then the undefined flag) that the caller of the
        bounds binds to the switch's result (:func:`cdci_gen.runtime.compiled.bounds_function`).
        """
        if self.switches is None:
            taken = [index == k for k in range(len(variants))]
            return _select(ops, taken, variants, args, list(range(len(variants))))
        ca = self._ca
        number = len(self.switches)
        symbols = ca.SX.sym(f"cdci_switch{number}_arg", len(args))
        functions = []
        for k, variant in enumerate(variants):
            inner = CasadiOps()
            values = variant(inner, *(symbols[i] for i in range(len(args))))
            outputs = ca.vertcat(*(ca.SX(v) for v in values), inner.undefined_flag())
            name = f"cdci_switch{number}_{k}"
            functions.append(ca.Function(name, [symbols], [outputs], {"cse": True}))
        conditional = ca.Function.conditional(
            f"cdci_switch{number}", functions[:-1], functions[-1]
        )
        size = functions[0].size1_out(0)
        result = ca.SX.sym(f"cdci_switch{number}_result", size)
        arguments = ca.vertcat(*(ca.SX(a) for a in args))
        self.switches.append(Switch(ca.SX(index), arguments, conditional, result))
        self._flag(result[size - 1])
        return tuple(result[i] for i in range(size - 1))


@dataclass(frozen=True)
class Switch:
    """A short-circuit switch recorded by :class:`CasadiOps` (``short_circuit=True``).

    ``conditional(index, arguments)`` gives the values (interval ends, then
    the undefined flag) of the taken variant; ``result`` is the SX vector
    standing for them in the graph.
    """

    index: Any
    arguments: Any
    conditional: Any
    result: Any


class IntervalOps:
    """Interval operations over a backend (see the module docstring).

    Parameters
    ----------
    backend : object
        The array primitives (``_NumpyBackend`` or ``_CasadiBackend``).
    """

    pi = math.pi
    inf = math.inf

    def __init__(self, backend: Any) -> None:
        self.backend = backend
        self.f = backend.f

    # -- point helpers -------------------------------------------------
    def where(self, cond: Any, a: Any, b: Any) -> Any:
        """Point-wise ``a`` where ``cond`` holds, else ``b``."""
        return self.backend.where(cond, a, b)

    def fmin(self, a: Any, b: Any) -> Any:
        """Point-wise minimum."""
        return self.backend.fmin(a, b)

    def fmax(self, a: Any, b: Any) -> Any:
        """Point-wise maximum."""
        return self.backend.fmax(a, b)

    # -- arithmetic ----------------------------------------------------
    def add(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``[al, ah] + [bl, bh]``."""
        return self.backend.down_exact(al + bl), self.backend.up_exact(ah + bh)

    def sub(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``[al, ah] - [bl, bh]``."""
        return self.backend.down_exact(al - bh), self.backend.up_exact(ah - bl)

    def neg(self, al: Any, ah: Any) -> Interval:
        """``-[al, ah]`` (exact)."""
        return -ah, -al

    def mul(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``[al, ah] * [bl, bh]`` (0 times an infinite end counts as 0)."""
        b = self.backend
        lo, hi = b.products(_ends(al, ah), _ends(bl, bh))
        return b.down_exact(lo), b.up_exact(hi)

    def div(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``[al, ah] / [bl, bh]``; an error where ``[bl, bh]`` holds 0."""
        b = self.backend
        holds_zero = b.f.logical_and(bl <= 0, bh >= 0)
        token = b.guard(holds_zero, "division", bl, bh, "the divisor holds 0")
        lo, hi = b.hull_of([a / d for a in _ends(al, ah) for d in _ends(bl, bh)])
        return b.poison(token, b.down_exact(lo), b.up_exact(hi))

    def pow_int(self, al: Any, ah: Any, n: int) -> Interval:
        """``[al, ah] ** n`` for an integer ``n`` (negative: an error where 0 is inside)."""
        n = int(n)
        b = self.backend
        if n == 0:
            return 1.0, 1.0
        if n < 0:
            lo, hi = self.pow_int(al, ah, -n)
            return self.div(1.0, 1.0, lo, hi)
        if n == 1:
            return al, ah
        down, up = (b.down_exact, b.up_exact) if n == 2 else (b.down_libm, b.up_libm)
        pl, ph = b.f.power(al, n), b.f.power(ah, n)
        if n % 2 == 1:
            return down(pl), up(ph)
        zero_inside = b.f.logical_and(al < 0, ah > 0)
        lo = b.where(zero_inside, 0.0, b.fmax(down(b.fmin(pl, ph)), 0.0))
        return lo, up(b.fmax(pl, ph))

    def pow_real(self, al: Any, ah: Any, p: float) -> Interval:
        """``[al, ah] ** p`` for a real constant ``p``, defined for x >= 0 (x > 0 if p < 0)."""
        p = float(p)
        if p.is_integer():
            return self.pow_int(al, ah, int(p))
        b = self.backend
        if p > 0:
            token = b.guard(al < 0, "pow", al, ah, f"a real power ({p!r}) of a negative number")
        else:
            token = b.guard(al <= 0, "pow", al, ah, f"a negative power ({p!r}) of 0 or below")
        xl, xh = b.fmax(al, 0.0), b.fmax(ah, 0.0)
        pl, ph = b.f.power(xl, p), b.f.power(xh, p)
        if p < 0:
            pl, ph = ph, pl
        return b.poison(token, b.fmax(b.down_libm(pl), 0.0), b.up_libm(ph))

    def sqrt(self, al: Any, ah: Any) -> Interval:
        """``sqrt([al, ah])``; an error where the interval reaches below 0."""
        b = self.backend
        token = b.guard(al < 0, "sqrt", al, ah, "the argument reaches below 0")
        lo = b.fmax(b.down_exact(b.f.sqrt(b.fmax(al, 0.0))), 0.0)
        hi = b.up_exact(b.f.sqrt(b.fmax(ah, 0.0)))
        return b.poison(token, lo, hi)

    def exp(self, al: Any, ah: Any) -> Interval:
        """``exp([al, ah])``."""
        b = self.backend
        return b.fmax(b.down_libm(b.f.exp(al)), 0.0), b.up_libm(b.f.exp(ah))

    def log(self, al: Any, ah: Any) -> Interval:
        """``log([al, ah])``; an error where the interval reaches below 0."""
        b = self.backend
        token = b.guard(al < 0, "log", al, ah, "the argument reaches below 0")
        lo = b.down_libm(b.f.log(b.fmax(al, 0.0)))
        hi = b.up_libm(b.f.log(b.fmax(ah, 0.0)))
        return b.poison(token, lo, hi)

    # -- trigonometry --------------------------------------------------
    def _periodic(self, al: Any, ah: Any, fl: Any, fh: Any, k_max: Any, k_min: Any) -> Interval:
        """Range of sin or cos from endpoint values and the period indices of extrema.

        ``k_max(x)`` (``k_min(x)``) is the real period index of x relative to
        the maxima (minima): an extremum lies in ``[al, ah]`` iff
        ``floor(k(ah)) > floor(k(al))`` or ``k(al)`` is an integer.
        """
        b = self.backend
        f = b.f
        wide = (ah - al) >= _TWO_PI
        kal, kah = k_max(al), k_max(ah)
        has_max = f.logical_or(f.floor(kah) > f.floor(kal), f.floor(kal) == kal)
        kal, kah = k_min(al), k_min(ah)
        has_min = f.logical_or(f.floor(kah) > f.floor(kal), f.floor(kal) == kal)
        lo = b.fmax(b.down_bounded(b.fmin(fl, fh)), -1.0)
        hi = b.fmin(b.up_bounded(b.fmax(fl, fh)), 1.0)
        lo = b.where(f.logical_or(wide, has_min), -1.0, lo)
        hi = b.where(f.logical_or(wide, has_max), 1.0, hi)
        return lo, hi

    def sin(self, al: Any, ah: Any) -> Interval:
        """``sin([al, ah])``, extrema at pi/2 + 2k pi (max) and -pi/2 + 2k pi (min)."""
        f = self.backend.f
        return self._periodic(
            al,
            ah,
            f.sin(al),
            f.sin(ah),
            lambda x: (x - _HALF_PI) / _TWO_PI,
            lambda x: (x + _HALF_PI) / _TWO_PI,
        )

    def cos(self, al: Any, ah: Any) -> Interval:
        """``cos([al, ah])``, extrema at 2k pi (max) and pi + 2k pi (min)."""
        f = self.backend.f
        return self._periodic(
            al,
            ah,
            f.cos(al),
            f.cos(ah),
            lambda x: x / _TWO_PI,
            lambda x: (x - math.pi) / _TWO_PI,
        )

    def _narrow(self, fn: Any, al: Any, ah: Any) -> Interval:
        """``fn`` (sin or cos: 1-Lipschitz, range [-1, 1]) over ``[al, ah]`` from one end.

        ``fn(al) -+ r``, ``r = ((ah - al) + 2**-48 |fn(al)|) (1 + 2**-49) + 4 tiny``:
        |fn(x) - fn(al)| <= x - al covers the interval, 2**-48 |fn(al)| (16
        ulps) libm's error and the final rounding of ``fn(al) -+ r``, the
        factor the roundings of ``r`` itself; clamped to [-1, 1]. Sound for
        any interval (an infinite or NaN end gives [-1, 1] or NaN), tight for
        a narrow one: one libm call and no extremum logic.
        """
        b = self.backend
        s = fn(al)
        r = ((ah - al) + b.f.abs(s) * 2.0**-48) * (1.0 + 2.0**-49) + 4 * _TINY
        return b.fmax(s - r, -1.0), b.fmin(s + r, 1.0)

    def sin_narrow(self, al: Any, ah: Any) -> Interval:
        """``sin([al, ah])`` for a narrow interval (a point up to rounding): see :meth:`_narrow`."""
        return self._narrow(self.backend.f.sin, al, ah)

    def cos_narrow(self, al: Any, ah: Any) -> Interval:
        """``cos([al, ah])`` for a narrow interval (a point up to rounding): see :meth:`_narrow`."""
        return self._narrow(self.backend.f.cos, al, ah)

    def tan(self, al: Any, ah: Any) -> Interval:
        """``tan([al, ah])``; an error where the interval holds a pole pi/2 + k pi."""
        b = self.backend
        f = b.f
        tl, th = f.tan(al), f.tan(ah)
        k_lo = f.floor((al - _HALF_PI) / math.pi)
        k_hi = f.floor((ah - _HALF_PI) / math.pi)
        # Either test alone can miss a pole through rounding; tan is increasing
        # between poles, so a decrease between the ends also reveals one.
        pole = f.logical_or(f.logical_or((ah - al) >= math.pi, k_hi != k_lo), tl > th)
        token = b.guard(pole, "tan", al, ah, "the interval holds a pole pi/2 + k pi")
        return b.poison(token, b.down_libm(tl), b.up_libm(th))

    def atan(self, al: Any, ah: Any) -> Interval:
        """``atan([al, ah])``."""
        b = self.backend
        return b.down_bounded(b.f.atan(al)), b.up_bounded(b.f.atan(ah))

    def _unit_clip(self, name: str, al: Any, ah: Any, clip: bool) -> tuple[Any, Any, Any]:
        b = self.backend
        if clip:
            bad = b.f.logical_or(al > 1.0, ah < -1.0)
            reason = "the interval lies outside [-1, 1]"
        else:
            bad = b.f.logical_or(al < -1.0, ah > 1.0)
            reason = "the interval reaches outside [-1, 1]"
        token = b.guard(bad, name, al, ah, reason)
        return token, b.fmin(b.fmax(al, -1.0), 1.0), b.fmin(b.fmax(ah, -1.0), 1.0)

    def _asin(self, al: Any, ah: Any, clip: bool) -> Interval:
        b = self.backend
        token, xl, xh = self._unit_clip("asin", al, ah, clip)
        return b.poison(token, b.down_bounded(b.f.asin(xl)), b.up_bounded(b.f.asin(xh)))

    def _acos(self, al: Any, ah: Any, clip: bool) -> Interval:
        b = self.backend
        token, xl, xh = self._unit_clip("acos", al, ah, clip)
        lo = b.fmax(b.down_bounded(b.f.acos(xh)), 0.0)
        return b.poison(token, lo, b.up_bounded(b.f.acos(xl)))

    def asin(self, al: Any, ah: Any) -> Interval:
        """``asin([al, ah])``; an error where the interval reaches outside [-1, 1]."""
        return self._asin(al, ah, clip=False)

    def acos(self, al: Any, ah: Any) -> Interval:
        """``acos([al, ah])``; an error where the interval reaches outside [-1, 1]."""
        return self._acos(al, ah, clip=False)

    def asin_clipped(self, al: Any, ah: Any) -> Interval:
        """``asin([al, ah] & [-1, 1])``, for derived inverses; an error where it misses [-1, 1]."""
        return self._asin(al, ah, clip=True)

    def acos_clipped(self, al: Any, ah: Any) -> Interval:
        """``acos([al, ah] & [-1, 1])``, for derived inverses; an error where it misses [-1, 1]."""
        return self._acos(al, ah, clip=True)

    # -- exact lattice operations --------------------------------------
    def abs(self, al: Any, ah: Any) -> Interval:
        """``|[al, ah]|`` (exact)."""
        b = self.backend
        lo = b.where(al >= 0, al, b.where(ah <= 0, -ah, 0.0))
        hi = b.fmax(b.f.abs(al), b.f.abs(ah))
        return lo, hi

    def min2(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``min([al, ah], [bl, bh])`` (exact)."""
        return self.backend.fmin(al, bl), self.backend.fmin(ah, bh)

    def max2(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``max([al, ah], [bl, bh])`` (exact)."""
        return self.backend.fmax(al, bl), self.backend.fmax(ah, bh)

    def hull(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """Convex hull of two intervals (exact)."""
        return self.backend.fmin(al, bl), self.backend.fmax(ah, bh)

    # -- interval logic: Piecewise by the box --------------------------
    # A condition over a box is a pair (certain, possible) of point booleans:
    # it holds at every point of the box / at some point of it (possibly a
    # superset: "possible" may be True where it holds nowhere, never the
    # reverse). Each operand is an enclosure of the true value, so every
    # test below is sound under outward rounding.
    def lt(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] < [bl, bh]`` as (certainly, possibly)."""
        return ah < bl, al < bh

    def le(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] <= [bl, bh]`` as (certainly, possibly)."""
        return ah <= bl, al <= bh

    def gt(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] > [bl, bh]`` as (certainly, possibly)."""
        return al > bh, ah > bl

    def ge(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] >= [bl, bh]`` as (certainly, possibly)."""
        return al >= bh, ah >= bl

    def eq(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] == [bl, bh]`` as (certainly, possibly)."""
        f = self.backend.f
        certain = f.logical_and(f.logical_and(al == ah, bl == bh), al == bl)
        return certain, f.logical_and(al <= bh, bl <= ah)

    def ne(self, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
        """``[al, ah] != [bl, bh]`` as (certainly, possibly)."""
        return self.logic_not(*self.eq(al, ah, bl, bh))

    def logic_and(self, ac: Any, ap: Any, bc: Any, bp: Any) -> tuple[Any, Any]:
        """Both conditions, as (certainly, possibly)."""
        f = self.backend.f
        return f.logical_and(ac, bc), f.logical_and(ap, bp)

    def logic_or(self, ac: Any, ap: Any, bc: Any, bp: Any) -> tuple[Any, Any]:
        """Either condition, as (certainly, possibly)."""
        f = self.backend.f
        return f.logical_or(ac, bc), f.logical_or(ap, bp)

    def logic_not(self, ac: Any, ap: Any) -> tuple[Any, Any]:
        """The negated condition, as (certainly, possibly)."""
        f = self.backend.f
        return f.logical_not(ap), f.logical_not(ac)

    def gate(self, cc: Any, cp: Any, vl: Any, vh: Any, fl: Any, fh: Any) -> Interval:
        """``[vl, vh]`` where a condition (certain ``cc``, possible ``cp``) holds, else
        ``[fl, fh]``; the hull of both where it is possible but not certain (exact)."""
        b = self.backend
        lo = b.where(cc, vl, b.where(cp, b.fmin(vl, fl), fl))
        hi = b.where(cc, vh, b.where(cp, b.fmax(vh, fh), fh))
        return lo, hi

    def padded(self, value: Any, error: Any) -> Interval:
        """``value -+ error`` (the whole line where ``error`` is not finite): the enclosure
        of a point expression computed in floating point as ``value``, ``error`` a bound
        on its rounding (the generator's :class:`~cdci_gen.analysis.ir.Rounded` and
        libm values). A backend whose every value is the real result of its operations
        (the validated mode's Taylor models) returns ``value`` itself: it encloses the
        real value already, and the padding would only widen it."""
        return self.backend.padded(value, error)

    def narrow_le(self, sl: Any, sh: Any, el: Any, eh: Any) -> Interval:
        """``[sl, sh]`` met with ``s <= [el, eh]`` (exact; empty, lo > hi, if disjoint)."""
        return sl, self.backend.fmin(sh, eh)

    def narrow_ge(self, sl: Any, sh: Any, el: Any, eh: Any) -> Interval:
        """``[sl, sh]`` met with ``s >= [el, eh]`` (exact; empty, lo > hi, if disjoint)."""
        return self.backend.fmax(sl, el), sh

    def live(self, reach: Any, possible: Any, *ends: Any) -> Any:
        """Where a branch's piece may be taken: reached, condition possible, boxes non-empty."""
        f = self.backend.f
        live = f.logical_and(reach, possible)
        for lo, hi in zip(ends[::2], ends[1::2], strict=True):
            live = f.logical_and(live, lo <= hi)
        return live

    def reach(self, reach: Any, certain: Any) -> Any:
        """Where the next branch's condition is reached: this one not certain."""
        f = self.backend.f
        return f.logical_and(reach, f.logical_not(certain))

    def uncovered(self, reach: Any) -> None:
        """An error where no condition of a Piecewise is certain (it may be undefined there)."""
        self.backend.uncovered(reach)

    @contextmanager
    def masked(self, live: Any) -> Iterator[None]:
        """Operations inside count as undefined only where ``live`` holds.

        Outside ``live`` (a dead branch of a Piecewise) their values are
        garbage that :meth:`select` discards: numpy raises no
        :class:`~cdci_gen.errors.BoundingError` there (and no warning), and
        CasADi's undefined flag ignores those points. Masks nest.
        """
        self.backend.push(live)
        try:
            yield
        finally:
            self.backend.pop()

    def select(self, *triples: Any) -> Interval:
        """The hull of the live branches: ``select(live1, lo1, hi1, live2, lo2, hi2, ...)``."""
        b = self.backend
        lo, hi = math.inf, -math.inf
        for live, blo, bhi in zip(triples[::3], triples[1::3], triples[2::3], strict=True):
            lo = b.fmin(lo, b.where(live, blo, math.inf))
            hi = b.fmax(hi, b.where(live, bhi, -math.inf))
        return lo, hi

    # -- centered forms over a subdivision (strategy "centered") -------
    def intersect(self, al: Any, ah: Any, bl: Any, bh: Any) -> Interval:
        """``[al, ah] & [bl, bh]`` of two enclosures of one range (exact).

        A NaN end of the second enclosure is ignored (the first is kept), so
        a centered form that overflows never spoils the natural extension.
        """
        b = self.backend
        return b.where(bl > al, bl, al), b.where(bh < ah, bh, ah)

    def cell(self, al: Any, ah: Any, k: int, m: int) -> Interval:
        """The ``k``-th of ``m`` cells of ``[al, ah]`` (k = 0 .. m-1), as an interval.

        The cut points ``al + (ah - al) j/m`` are computed in floating point,
        clipped to the interval, and shared by neighbouring cells: they are
        monotone in j (rounding is monotone), the first is ``al`` and the last
        ``ah``, so the m cells cover ``[al, ah]`` exactly whatever the rounding.
        An interval of infinite width is one cell (the others are its end).
        """
        k, m = int(k), int(m)
        return self._cut(al, ah, k, m), self._cut(al, ah, k + 1, m)

    def _cut(self, al: Any, ah: Any, j: int, m: int) -> Any:
        if j == 0:
            return al
        if j == m:
            return ah
        b = self.backend
        width = ah - al
        finite = width < math.inf
        point = al + b.where(finite, width, 0.0) * (j / m)
        return b.fmin(b.fmax(point, al), ah)

    def _centre(self, gl: Any, gh: Any, al: Any, ah: Any, upper: bool) -> Interval:
        b = self.backend
        f = b.f
        finite_g = f.logical_and(gl > -math.inf, gh < math.inf)
        gl_, gh_ = b.where(finite_g, gl, -1.0), b.where(finite_g, gh, 1.0)
        mixed = f.logical_and(gl_ < 0.0, gh_ > 0.0)
        share = (gh_ if upper else -gl_) / b.where(mixed, gh_ - gl_, 1.0)
        # increasing (gl >= 0): the lower bound at the lower end, the upper at the upper
        increasing, decreasing = (1.0, 0.0) if upper else (0.0, 1.0)
        share = b.where(gl >= 0.0, increasing, b.where(gh <= 0.0, decreasing, share))
        width = ah - al
        finite_w = width < math.inf
        point = al + b.where(finite_w, width, 0.0) * share
        end = b.where(al > -math.inf, al, b.where(ah < math.inf, ah, 0.0))
        point = b.where(finite_w, point, end)
        c = b.fmin(b.fmax(point, al), ah)
        return c, c

    def centre_lo(self, gl: Any, gh: Any, al: Any, ah: Any) -> Interval:
        """The point of ``[al, ah]`` that maximises a centered form's lower bound, as ``(c, c)``.

        For a partial derivative enclosed by ``[gl, gh]`` over the box, the
        mean-value term ``[gl, gh] ([al, ah] - c)`` has the largest lower end
        at ``c = (gh al - gl ah) / (gh - gl)`` (Baumann's optimal centre):
        the lower end ``al`` where ``gl >= 0`` (increasing: the form is then
        the value there, monotonicity decided on the box), ``ah`` where
        ``gh <= 0``. Any point of the interval gives a sound form; this one,
        computed in floating point and clipped to the interval, the tightest.
        """
        return self._centre(gl, gh, al, ah, upper=False)

    def centre_hi(self, gl: Any, gh: Any, al: Any, ah: Any) -> Interval:
        """The point minimising a centered form's upper bound: ``(gh ah - gl al) / (gh - gl)``.

        ``ah`` where ``gl >= 0``, ``al`` where ``gh <= 0`` (see :meth:`centre_lo`).
        """
        return self._centre(gl, gh, al, ah, upper=True)

    # -- a form chosen per box at run time (strategy "centered") --------
    def straddles(self, *ends: Any) -> Any:
        """Point boolean: some interval ``[gl, gh]`` of ``ends`` (gl, gh, gl, gh, ...) has no sign.

        An interval has a sign where ``gl >= 0`` or ``gh <= 0``; a NaN end
        has none (the comparisons are false).
        """
        f = self.backend.f
        pairs = zip(ends[::2], ends[1::2], strict=True)
        signs = [f.logical_or(gl >= 0.0, gh <= 0.0) for gl, gh in pairs]
        signed = signs[0]
        for sign in signs[1:]:
            signed = f.logical_and(signed, sign)
        return f.logical_not(signed)

    def switch(self, index: Any, variants: tuple, *args: Any) -> tuple:
        """The values of variant ``index`` (a point integer, per box) of ``variants``.

        Each variant is a function ``variant(iv, *args) -> (lo, hi, ...)``
        (the ends of one or more intervals, the same number for all); each
        box (row) gets the values of its own variant, bit for bit what that
        variant gives alone. An undefined operation of a variant counts only
        where it is taken. numpy evaluates only the variants some row takes;
        CasADi evaluates all of them and selects (``if_else``), or, built
        with ``short_circuit``, runs only the taken one (a CasADi
        conditional, on the compiled path).
        """
        return self.backend.switch(self, index, tuple(variants), args)


class NumpyOps(IntervalOps):
    """Interval operations on numpy arrays (any batch shape) and floats.

    Undefined operations raise :class:`cdci_gen.errors.BoundingError`.
    """

    def __init__(self) -> None:
        super().__init__(_NumpyBackend())

    def minimize(self, fn: Any, z_lo: Any, z_hi: Any, local: bool = True, **options: Any) -> Any:
        """Certified lower bound of the global minimum of ``fn`` over a box.

        ``local``: refine the incumbent on fn traced with :class:`CasadiOps`.
        See :func:`cdci_gen.runtime.optimize.branch_and_bound` for the options.
        """
        tracer = CasadiOps if local else None
        return optimize.minimize(fn, z_lo, z_hi, iv=self, tracer=tracer, **options)

    def maximize(self, fn: Any, z_lo: Any, z_hi: Any, local: bool = True, **options: Any) -> Any:
        """Certified upper bound of the global maximum of ``fn`` (as :meth:`minimize`)."""
        tracer = CasadiOps if local else None
        return optimize.maximize(fn, z_lo, z_hi, iv=self, tracer=tracer, **options)


class CasadiOps(IntervalOps):
    """Interval operations on CasADi SX scalars.

    Undefined operations yield NaN; the conditions under which they do are
    collected and returned, or-ed, by :meth:`undefined_flag`. ``casadi``:
    what the operations call, the ``casadi`` module by default (the tape's
    recorder, :mod:`cdci_gen.runtime.tape`, records them instead).
    """

    def __init__(self, short_circuit: bool = False, *, casadi: Any = None) -> None:
        super().__init__(_CasadiBackend(short_circuit, casadi))

    @property
    def switches(self) -> list[Switch] | None:
        """The switches recorded so far (``short_circuit``), else None."""
        return self.backend.switches

    def undefined_flag(self) -> Any:
        """SX scalar, nonzero where some operation built so far is undefined."""
        import casadi

        flag = casadi.SX(0)
        for token in self.backend.flags:
            flag = casadi.logic_or(flag, token)
        return flag

    def minimize(self, fn: Any, z_lo: Any, z_hi: Any, **options: Any) -> Any:
        """Not available: run-time branch-and-bound cannot be compiled."""
        from cdci_gen.errors import GenerationError

        raise GenerationError(
            "iv.minimize (run-time branch-and-bound) is not compilable; "
            "the generated module must set COMPILABLE = False"
        )

    maximize = minimize
