"""Strategy "collect": common factors collected, met with the natural extension.

Where no strategy before it applies (a sum too large for the rewrites and
the sign proofs, a Piecewise of too many branches once folded), the
expression is rewritten with its common factors collected and its repeated
subexpressions held whole (:mod:`cdci_gen.analysis.collect`: an identity,
the states and inputs collected first, used where it saves at least a
quarter of the occurrences of varying symbols), and the rewritten form is
bounded by the registry (but this strategy). Both that bound and the
natural extension of the expression as given (the ``enclosure``
strategy's node: common factors taken out) enclose the same range, so
their intersection is sound and never wider than the ``enclosure`` this
strategy precedes (docs/architecture.md: the multi-body car's yaw rate).
"""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis.collect import collected
from cdci_gen.analysis.ir import Op
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy
from cdci_gen.analysis.strategies.enclosure import enclosure


class CollectedForm(Strategy):
    """The expression with common factors collected, bounded, met with the natural bound."""

    name = "collect"

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if not symbols:
            return None
        form = collected(expr, set(symbols), ctx.budget, ctx.growing)
        if form is None:
            return None
        inner = ctx.derive(form, skip=(self.name,))
        whole, _ = enclosure(expr, ctx)
        note = "common factors collected, repeated subexpressions held"
        note += ", met with the natural extension"
        return Bound(
            Op("intersect", (whole, inner.lo)),
            Op("intersect", (whole, inner.hi)),
            False,
            False,
            (note, *inner.notes_lo),
            (note, *inner.notes_hi),
        )
