"""Strategy "piecewise": a Piecewise decided per box at run time, branch by branch."""

from __future__ import annotations

import hashlib
import math

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.budget import Budget
from cdci_gen.analysis.cases import Narrowing, condition, pieces, region
from cdci_gen.analysis.extension import constant
from cdci_gen.analysis.ir import Branch, Cases, Const, End, Op, Piece, Var
from cdci_gen.analysis.signs import Range, prove_sign
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, natural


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
    ``max_branches`` branches; not attempted where the product of the
    branch counts of the Piecewise in the expression exceeds
    ``budget.FOLD_COMBINATIONS``, noted in the report). Each condition is decided on the box in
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
    max_branches = 8

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        if not expr.has(sp.Piecewise) or not ctx.free(expr):
            return None
        combinations = math.prod(len(p.args) for p in expr.atoms(sp.Piecewise))
        if combinations > budget.FOLD_COMBINATIONS:
            # folding is exponential in them (a minute for four 3-branch tire forces)
            ctx.budget.note(
                f"piecewise: folding not attempted ({combinations} branch combinations "
                f"> cap {budget.FOLD_COMBINATIONS})"
            )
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
        # a piece is a face problem of its own (its own allowance), whose caps are
        # reported with its rate's and whose work is drawn on the model's allowance
        ledger = Budget(notes=ctx.budget.notes, model=ctx.budget.model)
        sub = Context(
            varying,
            ends,
            box,
            ctx.order,
            ctx.methods,
            labels,
            ledger,
            ctx.growing,
            ctx.symbols_memo,
        )
        return sub, tuple(bindings)
