"""Bound-derivation strategies, tried in order of preference (a registry).

Each strategy bounds an expression over a box of *varying* symbols (the
others being fixed :class:`~cdci_gen.analysis.ir.End` points) and returns a
:class:`Bound`, or ``None`` when it does not apply. The contract for a
strategy (like scipy's ``OdeSolver``):

1. ``name`` is its registry key, ``exact`` whether its results are the exact
   range when every sub-bound it combines is exact;
2. ``bound(expr, ctx)`` returns ``None`` or a sound ``Bound``: for every
   value of the varying symbols in their intervals, ``expr`` lies between
   the lower end of ``Bound.lo`` and the upper end of ``Bound.hi``;
3. sub-expressions are bounded through ``ctx.derive`` (the whole registry
   again), never by calling another strategy directly.

``ORDER`` is the order of preference of the issue: monotone elimination,
exact interval extension, Piecewise by the box, analytic candidates,
certified centered forms (compiled; module :mod:`cdci_gen.analysis.centered`),
absolute values decided by the box and met with the natural extension
(module :mod:`cdci_gen.analysis.absolute`), then the natural interval
enclosure as the sound last resort. The run-time branch-and-bound
``optimize`` stays available by name.

Superlinear symbolic steps (rewrites, derivatives, sign proofs, solveset)
are capped deterministically (:mod:`cdci_gen.analysis.budget`): a step over
its cap is skipped, the strategy falls back, and ``ctx.budget`` records a
report line saying which cap fired.
"""

from __future__ import annotations

import hashlib
import itertools
from dataclasses import dataclass, field

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.budget import Budget
from cdci_gen.analysis.cases import Narrowing, condition, pieces, region
from cdci_gen.analysis.extension import UNARY, Extension, constant, point_exact, power
from cdci_gen.analysis.ir import (
    Branch,
    Candidates,
    Cases,
    Const,
    End,
    Float,
    Op,
    Optimize,
    Pair,
    Piece,
    Point,
    Var,
    balanced,
    substitute,
)
from cdci_gen.analysis.signs import Range, enclose, prove_sign
from cdci_gen.errors import GenerationError

#: Largest number of multilinear symbols whose box vertices are enumerated.
MAX_VERTEX_SYMBOLS = 4


@dataclass(frozen=True)
class Bound:
    """Bounds of an expression: the lower end of ``lo``, the upper end of ``hi``."""

    lo: object
    hi: object
    exact_lo: bool
    exact_hi: bool
    notes_lo: tuple = ()
    notes_hi: tuple = ()

    @property
    def node(self) -> object:
        """The bound as one interval node."""
        return self.lo if self.lo == self.hi else Pair(self.lo, self.hi)

    @property
    def exact(self) -> bool:
        return self.exact_lo and self.exact_hi


def _point(expr: sp.Expr) -> Bound:
    # a point Piecewise is decided on its point (the hull of branches where undecided)
    exact = point_exact(expr)
    return Bound(Point(expr), Point(expr), exact, exact)


@dataclass
class Context:
    """What the strategies know: the varying symbols, their names and the proof box.

    ``varying`` maps each varying symbol to its name in generated code;
    ``ends`` maps it to its two :class:`End` symbols; ``box`` holds the
    declared domain of every symbol (varying or end) for sign proofs;
    ``budget`` the caps met and the work spent on this problem.
    """

    varying: dict
    ends: dict
    box: dict
    order: tuple = field(default=())
    methods: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)
    budget: Budget = field(default_factory=Budget)

    def label(self, symbol: sp.Symbol) -> str:
        """How the report names a varying symbol (a table value as ``r(p)``)."""
        return self.labels.get(symbol, self.varying[symbol])

    def derive(self, expr: sp.Expr, skip: tuple = ()) -> Bound:
        """Bound ``expr`` with the first strategy (in ``order``) that applies."""
        for name in self.order:
            if name in skip:
                continue
            result = self.methods[name].bound(expr, self)
            if result is not None:
                return result
        tried = ", ".join(n for n in self.order if n not in skip)
        raise GenerationError(
            f"no strategy of ({tried}) bounds {expr}; 'enclosure' is the sound last resort"
        )

    def free(self, expr: sp.Expr) -> list:
        """The varying symbols of ``expr``, sorted by name (reproducible order)."""
        return sorted((s for s in expr.free_symbols if s in self.varying), key=lambda s: s.name)


def _occurrences(expr: sp.Expr, ctx: Context) -> dict:
    counts: dict = {}
    for node in sp.preorder_traversal(expr):
        if node in ctx.varying:
            counts[node] = counts.get(node, 0) + 1
    return counts


def nonsmooth(expr: sp.Expr, ctx: Context) -> set:
    """Varying symbols in a Piecewise condition: where ``expr`` may jump.

    Derivatives (sign proofs, affinity, critical points) say nothing across
    a jump, so these symbols are left to the interval extension.
    """
    found: set = set()
    for piecewise in expr.atoms(sp.Piecewise):
        for _, cond in piecewise.args:
            found |= {s for s in cond.free_symbols if s in ctx.varying}
    return found


class _RealCopy(sp.Symbol):
    """A real symbol standing for a model quantity while differentiating."""


@dataclass(frozen=True)
class Realized:
    """``expr`` over real copies of its symbols, for differentiation.

    Every model quantity is real; telling sympy so keeps derivatives of
    ``Abs`` as ``sign(u) u'`` instead of expressions in ``re`` and ``im``
    that grow with each differentiation (and cost seconds to build).
    ``copy`` maps a symbol to its real copy, ``back`` the other way.
    """

    expr: sp.Expr
    copy: dict
    back: dict

    @classmethod
    def of(cls, expr: sp.Expr) -> Realized:
        copy = {s: _RealCopy(f"{type(s).__name__}.{s.name}", real=True) for s in expr.free_symbols}
        return cls(expr.xreplace(copy), copy, {c: s for s, c in copy.items()})

    def diff(self, symbol: sp.Symbol, n: int = 1) -> sp.Expr:
        """The n-th partial derivative in ``symbol``, over the real copies."""
        return sp.diff(self.expr, self.copy[symbol], n)


def _sign_text(sign: int) -> str:
    return {1: ">= 0", -1: "<= 0"}[sign]


class Strategy:
    """Base class of the strategies; see the module docstring for the contract."""

    name = ""
    exact = False

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        raise NotImplementedError


class MonotoneElimination(Strategy):
    """Substitute the matching end for every symbol whose partial derivative has a proved sign.

    A sign proved over the declared domain holds for every value of the
    other symbols, so the substitutions are sound one by one and together;
    the remaining symbols go to the other strategies. A derivative's sign
    says nothing across a pole sympy simplified away (d/dy atan(tan(y)) is
    1), so the strategy applies only where ``expr`` itself has an enclosure
    over the proof box (no pole, no undefined point there).
    """

    name = "monotone"
    exact = True

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        if not ctx.free(expr):
            return None
        size = budget.ops(expr)
        if not ctx.budget.within("monotone: sign proofs", size, budget.DIFF_OPS):
            return None
        if not ctx.budget.spend("monotone: sign proofs", size) or enclose(expr, ctx.box) is None:
            return None
        low, high, proved = {}, {}, []
        jumps = nonsmooth(expr, ctx)
        real = Realized.of(expr)
        box = {real.copy.get(s, s): r for s, r in ctx.box.items()}
        # the fewest occurrences first: the likeliest proofs, before the allowance runs out
        counts = _occurrences(expr, ctx)
        for symbol in sorted(ctx.free(expr), key=lambda s: (counts.get(s, 0), s.name)):
            if symbol in jumps:
                continue
            if not ctx.budget.spend("monotone: sign proofs", size):
                break
            derivative = real.diff(symbol)
            derivative_size = budget.ops(derivative)
            what = f"monotone: sign of d/d{ctx.label(symbol)}"
            if not ctx.budget.within(what, derivative_size, budget.SIGN_OPS):
                continue
            if not ctx.budget.spend("monotone: sign proofs", derivative_size):
                break
            sign = prove_sign(derivative, box)
            if sign is None or sign == 0:
                continue
            derivative = derivative.xreplace(real.back)
            lo_end, hi_end = ctx.ends[symbol]
            low[symbol], high[symbol] = (lo_end, hi_end) if sign > 0 else (hi_end, lo_end)
            text = f"d/d{ctx.label(symbol)} = {sp.sstr(derivative)} {_sign_text(sign)}"
            proved.append((symbol.name, text))
        if not proved:
            return None
        note = "monotone: " + "; ".join(text for _, text in sorted(proved))
        lower = ctx.derive(expr.xreplace(low), skip=(self.name,))
        upper = ctx.derive(expr.xreplace(high), skip=(self.name,))
        return Bound(
            lower.lo,
            upper.hi,
            lower.exact_lo,
            upper.exact_hi,
            (note, *lower.notes_lo),
            (note, *upper.notes_hi),
        )


def rational_in(expr: sp.Expr, symbol: sp.Symbol) -> bool:
    """Whether ``expr`` is a rational function of ``symbol`` (+, *, integer powers)."""
    if symbol not in expr.free_symbols or expr == symbol:
        return True
    if expr.is_Add or expr.is_Mul:
        return all(rational_in(arg, symbol) for arg in expr.args)
    if expr.is_Pow:
        return bool(expr.exp.is_Integer) and rational_in(expr.base, symbol)
    return False


def _divides_by(expr: sp.Expr, symbol: sp.Symbol) -> bool:
    """Whether ``symbol`` occurs in a denominator of ``expr`` (where partial fractions help)."""
    return any(
        power.exp.is_negative and symbol in power.base.free_symbols for power in expr.atoms(sp.Pow)
    )


def _forms(expr: sp.Expr, symbols: list, ledger: Budget):
    """Algebraically equivalent forms of ``expr``, the given one first (lazily).

    Rewrites are attempted only when a form is asked for beyond the given
    one, on inputs within the caps of :mod:`cdci_gen.analysis.budget`
    (size, predicted expansion); partial fractions only in a symbol of a
    denominator in which ``expr`` is rational; a form over
    ``REWRITE_RESULT_OPS`` is dropped.
    """
    yield expr
    what = "rewrites (expand, factor, together, cancel, apart)"
    if not ledger.within(what, budget.ops(expr), budget.REWRITE_OPS):
        return
    terms = budget.expanded_terms(expr)
    if terms > budget.EXPAND_TERMS:
        ledger.note(f"{what} not attempted ({terms} predicted terms > cap {budget.EXPAND_TERMS})")
        return
    rewrites = [sp.expand, sp.factor, sp.together, sp.cancel]
    rewrites += [
        lambda e, s=s: _apart(e, s)
        for s in symbols
        if _divides_by(expr, s) and rational_in(expr, s)
    ]
    forms = [expr]
    for rewrite in rewrites:
        try:
            form = rewrite(expr)
        except (sp.PolynomialError, NotImplementedError, ValueError, TypeError):
            continue
        if form not in forms and budget.ops(form) <= budget.REWRITE_RESULT_OPS:
            forms.append(form)
            yield form


class _Opaque(sp.Symbol):
    """A function call held as one symbol while a rational function is decomposed."""


def _apart(expr: sp.Expr, symbol: sp.Symbol) -> sp.Expr:
    """``sympy.apart(expr, symbol)`` with every function call held as an opaque symbol.

    ``expr`` is rational in ``symbol``, so no call holds it; as symbols the
    calls make the coefficients polynomials (fast gcds) instead of elements
    of sympy's expression domain (seconds per call on tire forces). Named in
    a fixed order, so output stays byte-reproducible.
    """
    calls = sorted(expr.atoms(sp.Function), key=sp.default_sort_key)
    opaque = {call: _Opaque(f"_call{k}") for k, call in enumerate(calls)}
    back = {held: call for call, held in opaque.items()}
    return sp.apart(expr.xreplace(opaque), symbol).xreplace(back)


def _components(terms: tuple, ctx: Context) -> list:
    """Group ``terms`` into classes sharing no varying symbol (term order kept)."""
    groups: list = []
    for term in terms:
        symbols = set(ctx.free(term))
        merged = [g for g in groups if g[0] & symbols]
        for g in merged:
            groups.remove(g)
        joined = (
            symbols.union(*(g[0] for g in merged)),
            [t for g in merged for t in g[1]] + [term],
        )
        groups.append(joined)
    return groups


class ExactExtension(Strategy):
    """The natural interval extension where it is exact.

    Exact when every varying symbol occurs once (in the given form or in an
    expanded, factored, combined or partial-fraction form), and exact by
    construction when a sum, product, min, max or continuous function
    combines sub-expressions over disjoint sets of symbols, each bounded
    exactly (the range of such a combination is the operation applied to
    the independent ranges).
    """

    name = "extension"
    exact = True

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if not symbols:
            return _point(expr)
        for form in _forms(expr, symbols, ctx.budget):
            counts = _occurrences(form, ctx)
            if all(n == 1 for n in counts.values()):
                node, exact = natural(form, ctx)
                names = ", ".join(ctx.label(s) for s in symbols)
                note = f"interval extension, each of {names} once: " + (
                    "exact" if exact else "enclosure"
                )
                return Bound(node, node, exact, exact, (note,), (note,))
        return self._split(expr, ctx)

    def _split(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        if expr.is_Add and budget.ops(expr) <= budget.FACTOR_TERMS_OPS:
            # a factor common to every term (mu m / I_z of both tire forces) taken out:
            # its symbols then occur once, and the sum's cancellation is bounded once
            factored = sp.factor_terms(expr)
            if factored.is_Mul:
                found = self._disjoint(factored, ctx, "common factor taken out: ")
                if found is not None:
                    return found
        if expr.is_Add or expr.is_Mul or isinstance(expr, sp.Min | sp.Max):
            return self._disjoint(expr, ctx)
        if expr.is_Pow and expr.exp.is_number:
            inner = ctx.derive(expr.base)
            node = power(inner.node, expr.exp, Point(sp.Integer(1)))
            if node is None:
                return None
            return Bound(node, node, inner.exact, inner.exact, inner.notes_lo, inner.notes_hi)
        if type(expr).__name__ in UNARY and len(expr.args) == 1:
            inner = ctx.derive(expr.args[0])
            node = Op(UNARY[type(expr).__name__], (inner.node,))
            note = f"{type(expr).__name__} of the range of its argument"
            return Bound(
                node,
                node,
                inner.exact,
                inner.exact,
                (note, *inner.notes_lo),
                (note, *inner.notes_hi),
            )
        return None

    @staticmethod
    def _disjoint(expr: sp.Expr, ctx: Context, prefix: str = "") -> Bound | None:
        """A sum, product, min or max of parts over disjoint symbols, each bounded alone."""
        groups = _components(expr.args, ctx)
        points = [t for t in expr.args if not ctx.free(t)]
        if len([g for g in groups if g[0]]) < 2:
            return None
        parts = [ctx.derive(expr.func(*terms)) for symbols, terms in groups if symbols]
        if points:
            parts.insert(0, _point(expr.func(*points)))
        op = {sp.Add: "add", sp.Mul: "mul", sp.Min: "min2", sp.Max: "max2"}[expr.func]
        node = balanced(op, [part.node for part in parts])
        exact = all(p.exact for p in parts)
        note = f"{prefix}{op} of {len(parts)} parts over disjoint symbols"
        notes_lo = (note, *[n for p in parts for n in p.notes_lo])
        notes_hi = (note, *[n for p in parts for n in p.notes_hi])
        return Bound(node, node, exact, exact, notes_lo, notes_hi)


#: Relative widening of a critical point's location, computed in floating
#: point from exact ends by a few correctly rounded or libm operations
#: (trigonometric families, roots of parameter-free derivatives).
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


def _critical_points(g: sp.Expr, t: sp.Symbol, t_lo: End, t_hi: End) -> list | None:
    """Critical points of ``g`` in t, as run-time locations; None if unknown."""
    if not entire_in(g, t) or budget.expanded_terms(g) > budget.EXPAND_TERMS:
        return None
    expanded = sp.expand(g)
    a, b = expanded.coeff(sp.cos(t)), expanded.coeff(sp.sin(t))
    rest = sp.expand(expanded - a * sp.cos(t) - b * sp.sin(t))
    if (a != 0 or b != 0) and not ({t} & (a.free_symbols | b.free_symbols | rest.free_symbols)):
        # g = a cos t + b sin t + rest: critical points atan2(b, a) + k pi, period 2 pi.
        # Over a box wider than 2 pi the range is the range over [t_lo, t_lo + 2 pi];
        # there each family holds at most two points (t_lo + 2 pi repeats t_lo).
        top = sp.Min(t_hi, t_lo + 2 * sp.pi)
        first = sp.atan2(b, a) - sp.pi * sp.floor((sp.atan2(b, a) - t_lo) / sp.pi)
        return [_Critical(first + k * sp.pi, sp.true, LOCATION_WIDENING, top) for k in range(2)]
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
    interval's ends or its critical points, found symbolically (periodic
    families ``c + k T`` resolved at run time). Each candidate is
    evaluated in interval arithmetic: the ends exactly, a critical point over
    a tiny interval around its floating-point location, so that rounding
    never loses the optimum.
    """

    name = "analytic"
    exact = True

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
            critical = _critical_points(vertex, t, t_lo, t_hi)
            if critical is None:
                return None
            entries += [Point(vertex.xreplace({t: t_lo})), Point(vertex.xreplace({t: t_hi}))]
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


def _tightened(proof: Range, item: Narrowing) -> Range:
    """A proof range met with a narrowing against a number (unchanged otherwise).

    The run-time box is met with the float enclosure of the number
    (:func:`~cdci_gen.analysis.extension.constant`), whose outer end lies
    beyond the number when no float equals it: the proof range is met with
    that end, so that it holds the narrowed box (a sign proved from the
    number on would not cover the sliver between the float and the number).
    """
    bound = item.bound
    if not (bound.is_number and bound.is_real):
        return proof
    end = constant(bound)
    if isinstance(end, Const):
        bound = sp.Rational(end.lo if item.op == "ge" else end.hi)
    lo, hi, lo_open, hi_open = proof.lo, proof.hi, proof.lo_open, proof.hi_open
    if item.op == "ge" and bool(bound > lo):
        lo, lo_open = bound, False
    if item.op == "le" and bool(bound < hi):
        hi, hi_open = bound, False
    if bool(lo > hi):
        return proof  # empty over the domain: the piece is never live, prove nothing new
    return Range(lo, hi, lo_open, hi_open)


class PiecewiseByBox(Strategy):
    """A Piecewise decided per box at run time, each branch bounded by the registry.

    ``sympy.piecewise_fold`` lifts the Piecewise to the top (at most
    ``max_branches`` branches). Each condition is decided on the box in
    interval logic (certain / possible); only branches that may be taken
    contribute, each evaluated only where it may be (a dead branch raises
    nothing), over the boxes covering its region
    (:mod:`cdci_gen.analysis.cases`: the box met with the region's
    relations; renamed in generated code so that the branch's own strategies
    read the narrowed ends), with the proof box narrowed where a region's
    bound is a number. The bound is the hull of the live pieces' bounds:
    exactly one live branch gives that branch's bound. Exact when every
    branch bound is, every condition's operands are exact and every region
    is box-shaped.
    """

    name = "piecewise"
    exact = True
    max_branches = 8

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        if not expr.has(sp.Piecewise) or not ctx.free(expr):
            return None
        folded = sp.piecewise_fold(expr)
        if not isinstance(folded, sp.Piecewise) or len(folded.args) > self.max_branches:
            return None
        conditions = [cond for _, cond in folded.args]
        lows, highs, shapes = [], [], []
        exact_lo = exact_hi = True
        notes_lo, notes_hi = [], []
        for index, (value, cond) in enumerate(folded.args):
            operands: list = []

            def operand(e: sp.Expr, operands: list = operands) -> object:
                node, node_exact = natural(e, ctx)
                operands.append(node_exact)
                return node

            node = condition(cond, operand)
            boxes, shaped = pieces(
                region(conditions, index),
                lambda e: bool(ctx.free(e)),
                lambda s: prove_sign(s, ctx.box),
            )
            shapes.append(shaped)
            decided = shaped and all(operands)
            where = "otherwise" if node is None else f"where {cond}"
            low, high = [], []
            for narrowings in boxes:
                sub, bindings = self._narrowed(ctx, narrowings)
                part = sub.derive(value, skip=(self.name,) if value.has(sp.Piecewise) else ())
                low.append(Piece(bindings, part.lo))
                high.append(Piece(bindings, part.hi))
                bounds_exact = all(natural(i.bound, ctx)[1] for i in narrowings)
                exact_lo = exact_lo and part.exact_lo and decided and bounds_exact
                exact_hi = exact_hi and part.exact_hi and decided and bounds_exact
                notes_lo += [f"branch {index + 1} ({where}): {n}" for n in part.notes_lo]
                notes_hi += [f"branch {index + 1} ({where}): {n}" for n in part.notes_hi]
            lows.append(Branch(node, tuple(low)))
            highs.append(Branch(node, tuple(high)))
            if node is None:
                break
        note = f"piecewise by the box: {len(lows)} branches, conditions decided per box"
        if not all(shapes):
            note += "; a branch region that is not a union of boxes is bounded over a hull"
        return Bound(
            Cases(tuple(lows)),
            Cases(tuple(highs)),
            exact_lo,
            exact_hi,
            (note, *notes_lo),
            (note, *notes_hi),
        )

    @staticmethod
    def _narrowed(ctx: Context, narrowings: list) -> tuple[Context, tuple]:
        """The context of a piece: each narrowed symbol renamed, its proof box met."""
        nodes: dict = {}
        box = dict(ctx.box)
        for item in narrowings:
            inner = nodes.get(item.symbol, Var(ctx.varying[item.symbol]))
            nodes[item.symbol] = Op(f"narrow_{item.op}", (inner, natural(item.bound, ctx)[0]))
            box[item.symbol] = _tightened(box[item.symbol], item)
        if not nodes:
            return ctx, ()
        varying, ends, labels = dict(ctx.varying), dict(ctx.ends), dict(ctx.labels)
        bindings = []
        for symbol, node in nodes.items():
            # named by content: one narrowing, one name, wherever it occurs
            digest = hashlib.sha256(repr(node).encode()).hexdigest()[:8]
            name = f"_{ctx.varying[symbol]}_{digest}"
            labels[symbol] = ctx.label(symbol)
            varying[symbol] = name
            ends[symbol] = (End(f"{name}_lo"), End(f"{name}_hi"))
            box[ends[symbol][0]] = box[ends[symbol][1]] = box[symbol]
            bindings.append((name, node))
        return Context(varying, ends, box, ctx.order, ctx.methods, labels), tuple(bindings)


class CertifiedOptimization(Strategy):
    """Run-time branch-and-bound: a certified bound of the global optimum.

    Emits ``iv.minimize`` / ``iv.maximize`` over the box of the varying
    symbols of a natural interval extension; the runtime's branch-and-bound
    returns a lower (upper) bound of the global min (max), never a local
    optimum taken on trust. The module is then not compilable. Used only for
    expressions of at most ``max_symbols`` varying symbols.
    """

    name = "optimize"
    exact = False
    max_symbols = 3

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if not symbols or len(symbols) > self.max_symbols:
            return None
        body, _ = natural(expr, ctx)
        names = tuple(ctx.varying[s] for s in symbols)
        labels = ", ".join(ctx.label(s) for s in symbols)
        note = f"certified branch-and-bound over {labels} (run time, not compilable)"
        return Bound(
            Optimize(names, body, "min"),
            Optimize(names, body, "max"),
            False,
            False,
            (note,),
            (note,),
        )


class Enclosure(Strategy):
    """The natural interval extension: always sound, exact only by luck."""

    name = "enclosure"
    exact = False

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        node, _ = natural(expr, ctx)
        names = ", ".join(ctx.label(s) for s in ctx.free(expr))
        note = f"interval enclosure (natural extension) over {names}: not exact"
        return Bound(node, node, False, False, (note,), (note,))


# The compiled certified strategy and the absolute value by the box live in their
# own modules (they build on the above).
from cdci_gen.analysis.absolute import AbsByBox  # noqa: E402
from cdci_gen.analysis.centered import CenteredForm  # noqa: E402

#: Registry of strategies by name (pass a name or a Strategy subclass).
METHODS = {
    cls.name: cls
    for cls in (
        MonotoneElimination,
        ExactExtension,
        PiecewiseByBox,
        AnalyticCandidates,
        CenteredForm,
        AbsByBox,
        CertifiedOptimization,
        Enclosure,
    )
}
#: Default order of preference. The run-time branch-and-bound ``optimize``
#: (not compilable) is left out: ``centered`` is certified too, and compiles.
ORDER = ("monotone", "extension", "piecewise", "analytic", "centered", "abs", "enclosure")


def resolve_order(methods: object = None) -> tuple[str, ...]:
    """The strategy names to try, in order: ``ORDER`` when ``methods`` is None.

    Parameters
    ----------
    methods : sequence of str, optional
        Registry names (keys of ``METHODS``), in order of preference; each at
        most once.

    Returns
    -------
    tuple of str
        The validated names.

    Raises
    ------
    GenerationError
        For an empty selection, a repeated name, a name not in the registry
        (the valid names are listed) or a value that is not a sequence of names.
    """
    if methods is None:
        return ORDER
    valid = ", ".join(ORDER)
    try:
        names = None if isinstance(methods, str) else tuple(methods)
    except TypeError:
        names = None
    if names is None or not all(isinstance(m, str) for m in names):
        raise GenerationError(
            f"methods must be a sequence of strategy names ({valid}), not {methods!r}"
        )
    if not names:
        raise GenerationError(f"methods: no strategy given (valid names: {valid})")
    for name in names:
        if name not in METHODS:
            raise GenerationError(f"methods: unknown strategy {name!r} (valid names: {valid})")
        if names.count(name) > 1:
            raise GenerationError(f"methods: strategy {name!r} given twice")
    return names


def natural(expr: sp.Expr, ctx: Context) -> tuple[object, bool]:
    """The natural interval extension of ``expr`` over the context's varying symbols.

    Returns the IR and whether it is exact provided each varying symbol
    occurs once (False where a Piecewise region is not box-shaped, so that
    a branch is bounded over more than its region).

    Raises
    ------
    GenerationError
        For a function the runtime has no interval operation for.
    """
    return Extension(
        fixed=lambda e: not ctx.free(e),
        leaf=lambda s: Var(ctx.varying[s]),
        point=Point,
        narrow=True,
    )(expr)


def context(
    varying: dict, ends: dict, box: dict, order: tuple = ORDER, labels: dict | None = None
) -> Context:
    """A strategy context over the registry, in the given order of preference.

    ``order`` holds registry names or :class:`Strategy` subclasses.
    """
    methods = {}
    for item in order:
        cls = METHODS[item] if isinstance(item, str) else item
        methods[cls.name] = cls()
    return Context(varying, ends, box, tuple(methods), methods, labels or {})
