"""Strategy "analytic": exact extrema from finitely many candidates (vertices, critical points)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.extension import constant, point_interval
from cdci_gen.analysis.ir import Candidates, End, Float, Op, Pair, Point, substitute
from cdci_gen.analysis.strategies.base import (
    Bound,
    Context,
    Realized,
    Strategy,
    natural,
    nonsmooth,
)

#: Largest number of multilinear symbols whose box vertices are enumerated.
MAX_VERTEX_SYMBOLS = 4

#: Relative widening of a critical point's location, computed in floating
#: point from exact ends by a few correctly rounded or libm operations
#: (roots of parameter-free derivatives).
LOCATION_WIDENING = 2.0**-40
#: The same for a root of a quadratic with computed coefficients, whose
#: location may suffer cancellation.
QUADRATIC_WIDENING = 2.0**-26


@dataclass(frozen=True)
class _Critical:
    """A critical point: its location, when it exists, the widening, the top of the window."""

    location: sp.Expr
    exists: object
    widening: float
    top: sp.Expr


#: Functions smooth on the whole real line (with +, *, and integer powers >= 0).
ENTIRE = frozenset({"sin", "cos", "exp", "atan"})


def entire_in(g: sp.Expr, t: sp.Symbol) -> bool:
    """Whether ``g`` is smooth in ``t`` on the whole real line, by construction.

    Only then are its extrema over an interval at the interval's ends or at
    roots of its derivative: a pole (1/t, tan t), a kink (Abs, Min, Max) or
    an infinite slope (t**(2/3)) would hide an extremum the roots miss.
    """
    if t not in g.free_symbols:
        return True
    if g == t:
        return True
    if g.is_Add or g.is_Mul:
        return all(entire_in(arg, t) for arg in g.args)
    if g.is_Pow:
        if t in g.exp.free_symbols:
            return bool(g.base.is_number and g.base.is_positive) and entire_in(g.exp, t)
        return bool(g.exp.is_Integer and g.exp >= 0) and entire_in(g.base, t)
    if type(g).__name__ in ENTIRE and len(g.args) == 1:
        return entire_in(g.args[0], t)
    return False


def _trig_family(g: sp.Expr, t: sp.Symbol) -> tuple | None:
    """``(a, b, rest)`` with ``g = a cos t + b sin t + rest``, none of them holding t; or None."""
    if not entire_in(g, t) or budget.expanded_terms(g) > budget.EXPAND_TERMS:
        return None
    expanded = sp.expand(g)
    a, b = expanded.coeff(sp.cos(t)), expanded.coeff(sp.sin(t))
    rest = sp.expand(expanded - a * sp.cos(t) - b * sp.sin(t))
    if (a != 0 or b != 0) and not ({t} & (a.free_symbols | b.free_symbols | rest.free_symbols)):
        return a, b, rest
    return None


def _at_least(x: sp.Expr, c: sp.Expr) -> Op:
    """The condition ``x >= c`` of a point expression, decided on rigorous enclosures."""
    return Op("ge", (point_interval(x), constant(c)))


def _trig_extrema(family: tuple, t_lo: End, t_hi: End, fallback: object) -> list:
    """The extreme values of ``a cos t + b sin t + rest`` over ``[t_lo, t_hi]`` (two entries).

    ``a cos t + b sin t = R cos(t - t+)`` with ``R = sqrt(a**2 + b**2)``: the
    maximum ``rest + R`` is taken at ``t+`` (direction ``(a, b) / R``), the
    minimum ``rest - R`` at ``t+ + pi``, wherever the box holds that angle
    (mod 2 pi). Each entry is that value where the box holds its angle, else
    ``fallback`` (a value of the box: an end), the hull of both where the
    test is undecided: ``iv.gate``. No angle is computed (no atan2, no floor:
    the value and the test are smooth in the ends, which Taylor models of
    the validated mode keep at full order). The test, for an angle ``s`` of
    direction ``(c, d)`` (``(a, b)`` or ``(-a, -b)``), with ``w = t_hi -
    t_lo``, ``p = R sin(s - t_lo) = d cos t_lo - c sin t_lo``, ``q = R
    sin(t_hi - s) = c sin t_hi - d cos t_hi`` and ``g = R (cos(s - t_lo) +
    cos(t_hi - s))``: the box holds ``s`` iff ``w >= 2 pi``, or ``w >= pi``
    and (``p >= 0`` or ``q >= 0``), or ``p >= 0``, ``q >= 0`` and ``g >=
    0``. (With ``x = s - t_lo`` and ``y = t_hi - s`` mod 2 pi, ``x + y = w``
    mod 2 pi; ``p, q >= 0`` puts both in [0, pi], so ``x + y = w`` -- the
    box holds ``s`` -- unless ``w = 0`` and ``x = y = pi``, which ``g = -2
    R`` excludes (R = 0 makes every value equal); for ``w < pi`` the box
    holding ``s`` gives ``g = 2 R cos(w / 2) cos((x - y) / 2) >= 0``; for
    ``pi <= w < 2 pi`` a point outside has ``x, y`` in ``(pi, 2 pi)``.) Each
    comparison is decided on rigorous enclosures of its operands (interval
    logic): possible wherever true, so no extremum is ever dropped.
    """
    a, b, rest = family
    cos_lo, sin_lo, cos_hi, sin_hi = sp.cos(t_lo), sp.sin(t_lo), sp.cos(t_hi), sp.sin(t_hi)
    width = t_hi - t_lo
    wide = _at_least(width, 2 * sp.pi)
    half = _at_least(width, sp.pi)
    # |R| = sqrt(|a^2 + b^2|): the enclosure of a^2 + b^2 may reach below 0 by rounding
    radius = Op("sqrt", (Op("abs", (point_interval(a**2 + b**2),)),))
    shift = None if rest == 0 else point_interval(rest)
    entries = []
    for sign in (1, -1):
        c, d = sign * a, sign * b
        p = _at_least(d * cos_lo - c * sin_lo, sp.S.Zero)
        q = _at_least(c * sin_hi - d * cos_hi, sp.S.Zero)
        g = _at_least(c * (cos_lo + cos_hi) + d * (sin_lo + sin_hi), sp.S.Zero)
        inside = Op("logic_or", (
            wide,
            Op("logic_or", (
                Op("logic_and", (half, Op("logic_or", (p, q)))),
                Op("logic_and", (Op("logic_and", (p, q)), g)),
            )),
        ))
        value = radius if sign > 0 else Op("neg", (radius,))
        if shift is not None:
            value = Op("add", (shift, value))
        entries.append(Op("gate", (inside, value, fallback)))
    return entries


def _critical_points(g: sp.Expr, t: sp.Symbol, t_lo: End, t_hi: End) -> list | None:
    """Critical points of ``g`` in t (not of a trigonometric family: :func:`_trig_extrema`),
    as run-time locations; None if unknown."""
    if not entire_in(g, t) or budget.expanded_terms(g) > budget.EXPAND_TERMS:
        return None
    expanded = sp.expand(g)
    derivative = sp.diff(g, t)
    if derivative.free_symbols == {t} and budget.ops(derivative) <= budget.SOLVE_OPS:
        return _numeric_critical_points(derivative, t, t_hi)
    try:
        poly = sp.Poly(expanded, t)
    except sp.PolynomialError:
        return None
    if any(t in c.free_symbols for c in poly.all_coeffs()):
        return None
    if poly.degree() <= 1:
        return []
    if poly.degree() == 2:
        a2, a1, _ = poly.all_coeffs()
        safe = sp.Piecewise((a2, sp.Ne(a2, 0)), (1, True))
        return [_Critical(-a1 / (2 * safe), sp.Ne(a2, 0), QUADRATIC_WIDENING, t_hi)]
    return None


def _numeric_critical_points(derivative: sp.Expr, t: sp.Symbol, t_hi: End) -> list | None:
    """The real roots of a parameter-free derivative (a finite set), or None."""
    try:
        roots = sp.solveset(derivative, t, sp.S.Reals)
    except (NotImplementedError, ValueError, TypeError):
        return None
    if roots is sp.S.EmptySet:
        return []
    if not isinstance(roots, sp.FiniteSet) or not all(r.is_real for r in roots):
        return None
    return [
        _Critical(root, sp.true, LOCATION_WIDENING, t_hi)
        for root in sorted(roots, key=sp.default_sort_key)
    ]


def _over(g: sp.Expr, t: sp.Symbol, interval: object) -> object:
    """The natural extension of ``g`` with ``t`` ranging over the IR ``interval``."""
    local = Context({t: "_t"}, {}, {})
    node, _ = natural(g, local)
    return substitute(node, "_t", interval)


def _around(point: _Critical, t_lo: End, t_hi: End) -> object:
    """[location -+ widening] clipped to the box, or [t_lo, t_lo] where there is none."""
    # unevaluated for a symbolic location: sympy's sign search in Abs costs ~30 ms a call
    location = point.location
    size = sp.Abs(location) if location.is_number else sp.Abs(location, evaluate=False)
    width = point.widening * (1 + size)
    inside = sp.And(
        point.exists, point.location - width <= point.top, point.location + width >= t_lo
    )
    # unevaluated: sympy's search for comparable arguments costs tens of ms a call
    low = sp.Max(point.location - width, t_lo, evaluate=False)
    high = sp.Min(point.location + width, t_hi, evaluate=False)
    low = sp.Piecewise((low, inside), (t_lo, True))
    high = sp.Piecewise((high, inside), (t_lo, True))
    return Pair(Float(low), Float(high))


def affine_in(expr: sp.Expr, symbol: sp.Symbol) -> bool:
    """Whether ``expr`` is affine in ``symbol`` by its form (sums, one factor holding it)."""
    if symbol not in expr.free_symbols or expr == symbol:
        return True
    if expr.is_Add:
        return all(affine_in(arg, symbol) for arg in expr.args)
    if expr.is_Mul:
        holding = [arg for arg in expr.args if symbol in arg.free_symbols]
        return len(holding) == 1 and affine_in(holding[0], symbol)
    return False


def _affine(expr: sp.Expr, real: Realized, symbol: sp.Symbol) -> bool:
    """Whether ``expr`` is affine in ``symbol``: by its form, or its second derivative is 0.

    The second derivative (superlinear) is taken only of an expression
    within ``REWRITE_OPS``.
    """
    if affine_in(expr, symbol):
        return True
    if budget.ops(expr) > budget.REWRITE_OPS:
        return False
    second = real.diff(symbol, 2)
    return budget.expanded_terms(second) <= budget.EXPAND_TERMS and sp.expand(second) == 0


class AnalyticCandidates(Strategy):
    """Exact extrema from finitely many candidates.

    Symbols in which the expression is affine (second derivative identically
    zero) take their extrema at the vertices of their box; if at most one
    other symbol remains and each vertex function is smooth in it on the
    whole line (:func:`entire_in`), its extrema over its interval are at the
    interval's ends or its critical points, found symbolically. Each
    candidate is evaluated in interval arithmetic: the ends exactly, a
    critical point over a tiny interval around its floating-point location,
    so that rounding never loses the optimum. A trigonometric family ``a cos
    t + b sin t + rest`` takes its extreme values ``rest -+ sqrt(a**2 +
    b**2)`` where the box holds their angles (:func:`_trig_extrema`: no
    angle computed, so nothing crosses atan2's branch cut).
    """

    name = "analytic"

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if nonsmooth(expr, ctx) or len(symbols) > MAX_VERTEX_SYMBOLS + 1:
            return None
        if not ctx.budget.within("analytic candidates", budget.ops(expr), budget.ANALYTIC_OPS):
            return None
        real = Realized.of(expr)
        affine = [s for s in symbols if _affine(expr, real, s)]
        rest = [s for s in symbols if s not in affine]
        if len(affine) > MAX_VERTEX_SYMBOLS or len(rest) > 1:
            return None
        entries = []
        for corner in itertools.product(*(ctx.ends[s] for s in affine)):
            vertex = expr.xreplace(dict(zip(affine, corner, strict=True)))
            if not rest:
                entries.append(Point(vertex))
                continue
            t = rest[0]
            t_lo, t_hi = ctx.ends[t]
            ends = [Point(vertex.xreplace({t: t_lo})), Point(vertex.xreplace({t: t_hi}))]
            family = _trig_family(vertex, t)
            if family is not None:
                entries += ends + _trig_extrema(family, t_lo, t_hi, ends[0])
                continue
            critical = _critical_points(vertex, t, t_lo, t_hi)
            if critical is None:
                return None
            entries += ends
            entries += [_over(vertex, t, _around(point, t_lo, t_hi)) for point in critical]
        node = Candidates(tuple(entries))
        names = ", ".join(ctx.label(s) for s in affine)
        note = f"analytic candidates: {len(entries)} ("
        note += f"vertices in {names}" if affine else "no vertices"
        note += f"; ends and critical points in {ctx.label(rest[0])})" if rest else ")"
        # a Piecewise over fixed symbols left in a vertex is decided on its point,
        # but is the hull of its branches where undecided: then not claimed exact
        exact = not expr.has(sp.Piecewise)
        return Bound(node, node, exact, exact, (note,), (note,))
