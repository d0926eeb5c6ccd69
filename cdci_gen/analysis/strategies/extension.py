"""Strategy "extension": the natural interval extension where it is exact.

Exact when each varying symbol occurs once in the expression or in one of
its rewritten forms (expanded, factored, combined, partial fractions), or
when parts over disjoint symbols are combined.
"""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.budget import Budget
from cdci_gen.analysis.extension import UNARY, power
from cdci_gen.analysis.ir import Op, Point, balanced
from cdci_gen.analysis.strategies.base import (
    Bound,
    Context,
    Strategy,
    natural,
    occurrences,
    point_bound,
)
from cdci_gen.profiling import timed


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
            with timed("rewrites"):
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

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if not symbols:
            return point_bound(expr)
        for form in _forms(expr, symbols, ctx.budget):
            counts = occurrences(form, ctx)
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
            parts.insert(0, point_bound(expr.func(*points)))
        op = {sp.Add: "add", sp.Mul: "mul", sp.Min: "min2", sp.Max: "max2"}[expr.func]
        node = balanced(op, [part.node for part in parts])
        exact = all(p.exact for p in parts)
        note = f"{prefix}{op} of {len(parts)} parts over disjoint symbols"
        notes_lo = (note, *[n for p in parts for n in p.notes_lo])
        notes_hi = (note, *[n for p in parts for n in p.notes_hi])
        return Bound(node, node, exact, exact, notes_lo, notes_hi)
