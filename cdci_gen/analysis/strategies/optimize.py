"""Strategy "optimize": run-time certified branch-and-bound (not compilable)."""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis.ir import Optimize
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, natural


class CertifiedOptimization(Strategy):
    """Run-time branch-and-bound: a certified bound of the global optimum.

    Emits ``iv.minimize`` / ``iv.maximize`` over the box of the varying
    symbols of a natural interval extension; the runtime's branch-and-bound
    returns a lower (upper) bound of the global min (max), never a local
    optimum taken on trust. The module is then not compilable. Used only for
    expressions of at most ``max_symbols`` varying symbols.
    """

    name = "optimize"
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
