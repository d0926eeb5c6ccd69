"""Strategy "abs": an absolute value decided per box, intersected with the natural extension.

The natural interval extension of an expression such as ``-u - |u| k``
(a relaxation-length slip rate: ``u`` the wheel's speed, ``k`` the slip
fixed on its face) bounds ``u`` and ``|u|`` independently: with ``k < 0``
its lower end is short of the true one by ``|k| (u_hi - u_lo)``. Over a box
where ``u`` keeps a sign (a car driving forward) the absolute value is
``u`` or ``-u`` and the expression is smooth, which the exact strategies
(expansion, monotonicity) or the centered forms bound tightly.

So every ``|g|`` whose varying symbols also occur outside it is written as
``Piecewise((g, g >= 0), (-g, True))``, and the result is bounded by the
registry (the ``piecewise`` strategy decides ``g >= 0`` on the box at run
time: exactly one live branch gives that branch's bound, an undecided sign
the hull of both). That bound and the natural extension of the original
expression are both sound enclosures of the same range, so their
intersection is sound and at least as tight as either: the strategy never
gives a wider bound than the ``enclosure`` it precedes.
"""

from __future__ import annotations

import math

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.ir import Op, Point
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy
from cdci_gen.analysis.strategies.enclosure import enclosure


def _tied(absolute: sp.Abs, expr: sp.Expr, ctx: Context) -> bool:
    """Whether a varying symbol of ``absolute``'s argument occurs in ``expr`` outside it."""
    inside = set(ctx.free(absolute.args[0]))
    if not inside:
        return False
    rest = expr.xreplace({absolute: sp.Dummy()})
    return bool(inside & rest.free_symbols)


class AbsByBox(Strategy):
    """``|g|`` as a Piecewise on the sign of ``g``, decided per box; met with the natural bound.

    Applies to expressions with at most ``max_abs`` absolute values whose
    argument shares a varying symbol with the rest of the expression (each
    doubles the branches of the folded Piecewise), and not where that fold
    has more than ``budget.FOLD_COMBINATIONS`` branch combinations (the
    Piecewise already in the expression multiply them; noted in the report).
    See the module docstring.
    """

    name = "abs"
    max_abs = 3

    def __init__(self) -> None:
        # one instance per face problem: the two sides of a monotone elimination
        # often differ by a point term only (the end substituted), bounded once
        self._memo: dict = {}

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        if not ctx.free(expr):
            return None
        found = sorted(expr.atoms(sp.Abs), key=sp.default_sort_key)
        tied = [a for a in found if _tied(a, expr, ctx)]
        if not tied or len(tied) > self.max_abs:
            return None
        # each |g| doubles the branches of the fold: capped as the piecewise strategy's
        combinations = 2 ** len(tied) * math.prod(len(p.args) for p in expr.atoms(sp.Piecewise))
        if combinations > budget.FOLD_COMBINATIONS:
            ctx.budget.note(
                f"abs: folding not attempted ({combinations} branch combinations "
                f"> cap {budget.FOLD_COMBINATIONS})"
            )
            return None
        points = [t for t in expr.args if not ctx.free(t)] if expr.is_Add else []
        rest = sp.Add(*[t for t in expr.args if ctx.free(t)]) if points else expr
        key = (rest, tuple(ctx.varying.items()), tuple(ctx.box.items()), ctx.order)
        if key not in self._memo:
            self._memo[key] = self._signed(rest, tied, ctx)
        lower, upper = self._memo[key].lo, self._memo[key].hi
        if points:
            point = Point(sp.Add(*points))
            lower, upper = Op("add", (point, lower)), Op("add", (point, upper))
        # met with the enclosure of ``expr`` itself (strategy enclosure's node): never
        # wider than the enclosure this strategy precedes, to the last bit
        whole, _ = enclosure(expr, ctx)
        labels = ", ".join(f"|{sp.sstr(a.args[0])}|" for a in tied)
        note = f"abs by the box: {labels} by the sign of the argument"
        note += ", met with the natural extension"
        return Bound(
            Op("intersect", (whole, lower)),
            Op("intersect", (whole, upper)),
            False,
            False,
            (note, *self._memo[key].notes_lo),
            (note, *self._memo[key].notes_hi),
        )

    @staticmethod
    def _signed(expr: sp.Expr, tied: list, ctx: Context) -> Bound:
        """``expr`` with the ``tied`` absolute values as Piecewise, bounded by the registry.

        Each branch's value is collected in its varying symbols where it is
        small (a linear branch then has each symbol once: exact); the
        branches go to the strategies of ``ctx.order`` but analytic
        candidates and centered forms, whose vertex enumeration and slopes
        over trigonometric branches (the front wheels of the multi-body car)
        cost about a second of generation and 1600 instructions a face.
        """
        signed = {}
        for absolute in tied:
            g = absolute.args[0]
            signed[absolute] = sp.Piecewise((g, g >= 0), (-g, True))
        folded = sp.piecewise_fold(expr.xreplace(signed))
        if isinstance(folded, sp.Piecewise):
            branches = [(_collected(value, ctx), cond) for value, cond in folded.args]
            folded = sp.Piecewise(*branches, evaluate=False)
        order = tuple(name for name in ctx.order if name not in ("analytic", "centered"))
        sub = Context(
            ctx.varying,
            ctx.ends,
            ctx.box,
            order,
            ctx.methods,
            ctx.labels,
            ctx.budget,
            ctx.growing,
            ctx.symbols_memo,
        )
        return sub.derive(folded)


def _collected(expr: sp.Expr, ctx: Context) -> sp.Expr:
    """``expr`` expanded and collected in its varying symbols, where that is within budget."""
    if budget.ops(expr) > budget.REWRITE_OPS or budget.expanded_terms(expr) > budget.EXPAND_TERMS:
        return expr
    return sp.collect(sp.expand(expr), ctx.free(expr))
