"""Strategy "enclosure": the natural interval extension, the sound last resort."""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, natural


class Enclosure(Strategy):
    """The natural interval extension: always sound, exact only by luck."""

    name = "enclosure"

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        node, _ = natural(expr, ctx)
        names = ", ".join(ctx.label(s) for s in ctx.free(expr))
        note = f"interval enclosure (natural extension) over {names}: not exact"
        return Bound(node, node, False, False, (note,), (note,))
