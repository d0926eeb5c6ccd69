"""Strategy "enclosure": the natural interval extension, the sound last resort.

The extension is taken of the expression with the common factors of its
sums taken out (:mod:`cdci_gen.analysis.factor`): by subdistributivity
never wider than that of the expression as written, and cheaper.
:func:`enclosure` is that node; the strategies that meet their bound with
it (``abs``, ``collect``) are so never wider than this one.
"""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis.factor import factored
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, natural


def enclosure(expr: sp.Expr, ctx: Context) -> tuple[object, bool]:
    """The natural extension of ``expr`` with common factors taken out, and whether any were."""
    form = factored(expr, ctx.budget)
    node, _ = natural(form, ctx)
    return node, form != expr


class Enclosure(Strategy):
    """The natural interval extension: always sound, exact only by luck."""

    name = "enclosure"

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        node, taken_out = enclosure(expr, ctx)
        names = ", ".join(ctx.label(s) for s in ctx.free(expr))
        how = "natural extension, common factors taken out" if taken_out else "natural extension"
        note = f"interval enclosure ({how}) over {names}: not exact"
        return Bound(node, node, False, False, (note,), (note,))
