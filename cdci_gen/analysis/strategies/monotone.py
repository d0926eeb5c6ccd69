"""Strategy "monotone": the matching end substituted for every symbol of proved sign."""

from __future__ import annotations

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.signs import enclose, prove_sign
from cdci_gen.analysis.strategies.base import (
    Bound,
    Context,
    Realized,
    Strategy,
    natural,
    nonsmooth,
    occurrences,
)


def _sign_text(sign: int) -> str:
    return {1: ">= 0", -1: "<= 0"}[sign]


class MonotoneElimination(Strategy):
    """Substitute the matching end for every symbol whose partial derivative has a proved sign.

    A sign proved over the declared domain holds for every value of the
    other symbols, so the substitutions are sound one by one and together;
    the remaining symbols go to the other strategies (of the end a face
    problem reads only: its lower face derives the expression with the
    minimizing ends substituted, its upper face the maximizing). A derivative's sign
    says nothing across a pole sympy simplified away (d/dy atan(tan(y)) is
    1), so the strategy applies only where ``expr`` itself has an enclosure
    over the proof box (no pole, no undefined point there).
    """

    name = "monotone"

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
        counts = occurrences(expr, ctx)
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
        # a face problem reads one end (ctx.side): the other end's substitution is not
        # derived, that end being the natural enclosure of expr (sound; never emitted)
        side = ctx.side
        lower = upper = None
        if side != "hi":
            lower = ctx.derive(expr.xreplace(low), skip=(self.name,))
        if side != "lo":
            upper = ctx.derive(expr.xreplace(high), skip=(self.name,))
        if lower is None or upper is None:
            node, _ = natural(expr, ctx)
            either = Bound(node, node, False, False)
            lower, upper = lower or either, upper or either
        return Bound(
            lower.lo,
            upper.hi,
            lower.exact_lo,
            upper.exact_hi,
            (note, *lower.notes_lo),
            (note, *upper.notes_hi),
        )
