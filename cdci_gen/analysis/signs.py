"""Generation-time interval enclosures in exact arithmetic, for sign proofs.

``enclose(expr, box)`` returns an :class:`Range` holding every value of
``expr`` over the box, or ``None`` when it cannot say (a function it does
not know, a division by an interval holding 0, a comparison sympy cannot
decide). Endpoints are exact sympy numbers (``pi/2``, ``oo``), so that
``cos`` over ``(-pi/2, pi/2)`` is proved nonnegative rather than lost to
rounding. Floats (a model's ``9.81``, a domain's ``83.3``) enter as the
exact rationals of their binary values, so no step rounds: sympy's Floats
would add and multiply to nearest at 53 bits, and "prove" ``0.1 x - 0.3`` (the
doubles) nonnegative over ``x in [3, 4]``, whose exact minimum is -2.8e-17.
Each end carries an *open* flag: a declared domain ``(lo, hi)`` is
an open interval, so 1/M over ``M in (0, oo)`` is finite and positive;
operations propagate openness only where it is simple and sound, and mark
an end closed (a superset) otherwise.

``prove_sign(expr, box)`` is +1 when ``expr >= 0`` on the whole box, -1 when
``expr <= 0``, 0 when it is identically 0, and ``None`` when neither is
proved.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from cdci_gen.profiling import timed

oo = sp.oo


@dataclass(frozen=True)
class Range:
    """An interval with exact sympy ends, each open or closed."""

    lo: sp.Expr
    hi: sp.Expr
    lo_open: bool = False
    hi_open: bool = False


class _Unknown(Exception):
    """The enclosure cannot be computed (raised internally, returned as None)."""


FULL = Range(-oo, oo, True, True)


def _true(relation: object) -> bool:
    """``bool(relation)``, an undecidable comparison being unknown."""
    try:
        return bool(relation)
    except TypeError as error:
        raise _Unknown from error


def _point(value: sp.Expr) -> Range:
    if value.is_extended_real is False or value.has(sp.nan, sp.zoo):
        raise _Unknown
    return Range(value, value)


def _exact_key(value: sp.Expr) -> Fraction | float | None:
    """``value`` as a Python number that compares exactly (a Fraction, +-inf), else None."""
    if value.is_Rational:
        return Fraction(int(value.p), int(value.q))
    if value is sp.oo:
        return math.inf
    if value is sp.S.NegativeInfinity:
        return -math.inf
    return None


def _extreme(candidates: list[tuple[sp.Expr, bool]], smaller: bool) -> tuple[sp.Expr, bool]:
    """The smallest (``smaller``) or largest candidate value; open only if every tie is open.

    Rationals and infinities are compared as Python numbers (exactly, and a
    hundred times faster than sympy's relations); any other value by sympy.
    """
    keys = [_exact_key(value) for value, _ in candidates]
    if None not in keys:
        best, best_open = candidates[0]
        best_key = keys[0]
        for (value, is_open), key in zip(candidates[1:], keys[1:], strict=True):
            if (key < best_key) if smaller else (key > best_key):
                best, best_open, best_key = value, is_open, key
            elif key == best_key:
                best_open = best_open and is_open
        return best, best_open
    best, best_open = candidates[0]
    for value, is_open in candidates[1:]:
        if _true(value < best if smaller else value > best):
            best, best_open = value, is_open
        elif _true(sp.Eq(value, best)):
            best_open = best_open and is_open
    return best, best_open


def _span(candidates: list[tuple[sp.Expr, bool]]) -> Range:
    lo, lo_open = _extreme(candidates, smaller=True)
    hi, hi_open = _extreme(candidates, smaller=False)
    return Range(lo, hi, lo_open, hi_open)


def _add(a: Range, b: Range) -> Range:
    lo, hi = a.lo + b.lo, a.hi + b.hi
    if lo.has(sp.nan) or hi.has(sp.nan):
        return FULL
    return Range(lo, hi, a.lo_open or b.lo_open, a.hi_open or b.hi_open)


def _times(x: sp.Expr, x_open: bool, y: sp.Expr, y_open: bool) -> tuple[sp.Expr, bool]:
    if x == 0 or y == 0:
        closed_zero = (x == 0 and not x_open) or (y == 0 and not y_open)
        return sp.Integer(0), not closed_zero
    return x * y, x_open or y_open


def _mul(a: Range, b: Range) -> Range:
    return _span(
        [
            _times(a.lo, a.lo_open, b.lo, b.lo_open),
            _times(a.lo, a.lo_open, b.hi, b.hi_open),
            _times(a.hi, a.hi_open, b.lo, b.lo_open),
            _times(a.hi, a.hi_open, b.hi, b.hi_open),
        ]
    )


def _reciprocal(a: Range) -> Range:
    positive = _true(a.lo > 0) or (a.lo == 0 and a.lo_open)
    negative = _true(a.hi < 0) or (a.hi == 0 and a.hi_open)
    if not (positive or negative):
        raise _Unknown
    lo = oo if a.hi == 0 else 1 / a.hi
    hi = oo if a.lo == 0 else 1 / a.lo
    if negative:
        lo, hi = (-oo if a.hi == 0 else 1 / a.hi), (0 if a.lo == -oo else 1 / a.lo)
        return Range(lo, hi, a.hi_open, a.lo_open)
    return Range(sp.Integer(0) if a.hi == oo else lo, hi, a.hi_open, a.lo_open)


def _monotone(fn: Callable[[sp.Expr], sp.Expr], a: Range, increasing: bool = True) -> Range:
    lo, hi = fn(a.lo), fn(a.hi)
    for value in (lo, hi):
        if value.has(sp.nan, sp.zoo, sp.I):
            raise _Unknown
    if increasing:
        return Range(lo, hi, a.lo_open, a.hi_open)
    return Range(hi, lo, a.hi_open, a.lo_open)


def _power(a: Range, n: sp.Expr) -> Range:
    if n.is_Integer:
        n = int(n)
        if n == 0:
            return Range(sp.Integer(1), sp.Integer(1))
        if n < 0:
            return _reciprocal(_power(a, sp.Integer(-n)))
        if n % 2 == 1:
            return _monotone(lambda x: x**n, a)
        if _true(a.lo >= 0):
            return _monotone(lambda x: x**n, a)
        if _true(a.hi <= 0):
            return _monotone(lambda x: x**n, a, increasing=False)
        return _span([(sp.Integer(0), False), (a.lo**n, a.lo_open), (a.hi**n, a.hi_open)])
    if n.is_number and _true(n < 0):
        return _reciprocal(_power(a, -n))
    if n.is_number:
        if not (_true(a.lo > 0) or (a.lo == 0 and (a.lo_open or _true(n > 0)))):
            raise _Unknown
        return _monotone(lambda x: x**n, a)
    raise _Unknown


def _periodic(a: Range, fn: Callable[[sp.Expr], sp.Expr], top: sp.Expr, bottom: sp.Expr) -> Range:
    """Range of sin or cos: ends, plus +-1 where a maximum (minimum) lies inside.

    ``top`` and ``bottom`` are the positions of a maximum and a minimum; both
    repeat with period 2 pi.
    """
    if a.lo.is_infinite or a.hi.is_infinite or _true(a.hi - a.lo >= 2 * sp.pi):
        return Range(sp.Integer(-1), sp.Integer(1))
    candidates = [(fn(a.lo), a.lo_open), (fn(a.hi), a.hi_open)]
    for where, value in ((top, 1), (bottom, -1)):
        k = sp.ceiling((a.lo - where) / (2 * sp.pi))
        position = where + 2 * sp.pi * k
        if _true(position <= a.hi):
            open_end = (position == a.lo and a.lo_open) or (position == a.hi and a.hi_open)
            candidates.append((sp.Integer(value), open_end))
    return _span(candidates)


def _unary(name: str, a: Range) -> Range:
    if name == "sin":
        return _periodic(a, sp.sin, sp.pi / 2, -sp.pi / 2)
    if name == "cos":
        return _periodic(a, sp.cos, sp.Integer(0), sp.pi)
    if name == "exp":
        return _monotone(sp.exp, a)
    if name == "log":
        if not (_true(a.lo > 0) or (a.lo == 0 and a.lo_open)):
            raise _Unknown
        return _monotone(sp.log, a)
    if name == "atan":
        return _monotone(sp.atan, a)
    if name in ("asin", "acos"):
        if not (_true(a.lo >= -1) and _true(a.hi <= 1)):
            raise _Unknown
        return _monotone(getattr(sp, name), a, increasing=name == "asin")
    if name == "tan":
        if a.lo.is_infinite or a.hi.is_infinite:
            raise _Unknown
        k = sp.ceiling((a.lo - sp.pi / 2) / sp.pi)
        pole = sp.pi / 2 + sp.pi * k
        if _true(pole <= a.hi):
            raise _Unknown
        return _monotone(sp.tan, a)
    if name == "Abs":
        if _true(a.lo >= 0):
            return a
        if _true(a.hi <= 0):
            return Range(-a.hi, -a.lo, a.hi_open, a.lo_open)
        return _span([(sp.Integer(0), False), (-a.lo, a.lo_open), (a.hi, a.hi_open)])
    raise _Unknown


def _hull(ranges: list[Range]) -> Range:
    candidates_lo = [(r.lo, r.lo_open) for r in ranges]
    candidates_hi = [(r.hi, r.hi_open) for r in ranges]
    lo, lo_open = _extreme(candidates_lo, smaller=True)
    hi, hi_open = _extreme(candidates_hi, smaller=False)
    return Range(lo, hi, lo_open, hi_open)


def _enclose(expr: sp.Expr, box: Mapping[sp.Symbol, Range], memo: dict) -> Range:
    """The enclosure of ``expr``; ``memo`` holds those of the subexpressions met (a DAG walk)."""
    found = memo.get(expr)
    if found is None:
        found = memo[expr] = _enclosed(expr, box, memo)
    return found


def _enclosed(expr: sp.Expr, box: Mapping[sp.Symbol, Range], memo: dict) -> Range:
    if expr.is_Symbol:
        return box.get(expr, FULL)
    if expr.is_number:
        return _point(expr)
    if expr.is_Add:
        result = _enclose(expr.args[0], box, memo)
        for arg in expr.args[1:]:
            result = _add(result, _enclose(arg, box, memo))
        return result
    if expr.is_Mul:
        result = _enclose(expr.args[0], box, memo)
        for arg in expr.args[1:]:
            result = _mul(result, _enclose(arg, box, memo))
        return result
    if expr.is_Pow:
        base, exponent = expr.args
        if exponent.is_number:
            return _power(_enclose(base, box, memo), exponent)
        logarithm = _unary("log", _enclose(base, box, memo))
        return _unary("exp", _mul(_enclose(exponent, box, memo), logarithm))
    if isinstance(expr, sp.Min | sp.Max):
        ranges = [_enclose(arg, box, memo) for arg in expr.args]
        smaller = isinstance(expr, sp.Min)
        lo, lo_open = _extreme([(r.lo, r.lo_open) for r in ranges], smaller)
        hi, hi_open = _extreme([(r.hi, r.hi_open) for r in ranges], smaller)
        return Range(lo, hi, lo_open, hi_open)
    if isinstance(expr, sp.Piecewise):
        return _hull([_enclose(branch, box, memo) for branch, _ in expr.args])
    if isinstance(expr, sp.Function) and len(expr.args) == 1:
        return _unary(type(expr).__name__, _enclose(expr.args[0], box, memo))
    raise _Unknown


def _exact(value: sp.Expr) -> sp.Expr:
    """``value`` with every Float replaced by the rational of its binary value (exact)."""
    floats = value.atoms(sp.Float)
    return value.xreplace({f: sp.Rational(f) for f in floats}) if floats else value


def _exact_range(r: Range) -> Range:
    return Range(_exact(r.lo), _exact(r.hi), r.lo_open, r.hi_open)


#: Results of :func:`enclose` by exact expression and the exact ranges of its
#: symbols (a pure function: the two sides of a bound prove the same signs).
_ENCLOSED: dict = {}
#: Entries kept at most; the memo is emptied when full.
_ENCLOSED_SIZE = 20_000


def enclose(expr: sp.Expr, box: Mapping[sp.Symbol, Range]) -> Range | None:
    """An enclosure of ``expr`` over ``box`` (symbols absent from it are free).

    Parameters
    ----------
    expr : sympy.Expr
        The expression.
    box : mapping
        Symbol -> :class:`Range`; a symbol not in it ranges over the reals.

    Returns
    -------
    Range or None
        Every value of ``expr`` over the box lies in the range, computed
        without rounding (Floats taken as exact rationals); ``None`` means
        no enclosure could be computed.
    """
    try:
        exact = _exact(sp.sympify(expr))
    except (TypeError, ValueError):
        return None
    symbols = sorted(exact.free_symbols, key=sp.default_sort_key)
    ranges = tuple((s, _exact_range(box[s]) if s in box else FULL) for s in symbols)
    key = (exact, ranges)
    if key in _ENCLOSED:
        return _ENCLOSED[key]
    try:
        found = _enclose(exact, dict(ranges), {})
    except (_Unknown, TypeError, ValueError):
        found = None
    if len(_ENCLOSED) >= _ENCLOSED_SIZE:
        _ENCLOSED.clear()
    _ENCLOSED[key] = found
    return found


def prove_sign(expr: sp.Expr, box: Mapping[sp.Symbol, Range]) -> int | None:
    """+1 if ``expr >= 0`` on the box, -1 if ``<= 0``, 0 if identically 0, else None."""
    with timed("sign proofs"):
        return _prove_sign(expr, box)


def _prove_sign(expr: sp.Expr, box: Mapping[sp.Symbol, Range]) -> int | None:
    if expr == 0:
        return 0
    found = enclose(expr, box)
    if found is None:
        return None
    try:
        if bool(found.lo >= 0):
            return 1
        if bool(found.hi <= 0):
            return -1
    except TypeError:
        return None
    return None


def domain_range(lo: sp.Expr, hi: sp.Expr) -> Range:
    """The open interval (lo, hi) of a declared domain."""
    return Range(sp.sympify(lo), sp.sympify(hi), True, True)
