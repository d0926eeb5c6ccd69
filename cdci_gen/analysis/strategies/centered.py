"""Strategy "centered": certified centered forms over a fixed subdivision, compiled.

For an expression f of varying symbols z, some of which (the set S) occur
more than once, the bound is built from interval operations only, so that
it runs in the generated code and on the compiled C path alike:

1. the box is cut into a fixed grid of cells along some symbols of S
   (``iv.cell``; the cells cover the box exactly, whatever the rounding);
2. on every cell, the mean-value (centered) form

       f(z) in f(c_S, z_rest) + sum_{j in S} G_j ([z_j] - c_j),

   G_j the natural interval extension of df/dz_j over the cell and
   f(c_S, z_rest) the natural extension with the symbols of S at the point
   c (the others over their intervals), is intersected with the natural
   extension of f over the cell (``iv.intersect``);
3. the bound is the hull of the cells' enclosures (their union).

Where the grid affordable within the work budget cannot cut every centred
symbol (many symbols, as in tire forces), the box is not cut and the
*mixed* form (Hansen) is used instead: the slope in the j-th centred
symbol (by name) is taken with the earlier ones at their centres,

    f(z) in f(c_S, z_rest) + sum_j G_j(c_1, ..., c_{j-1}, [z_j], ..., [z_n]) ([z_j] - c_j),

which holds for any point c of the box (f(z) - f(c) telescopes along one
symbol at a time, each step a mean value of one partial derivative); every
slope but the first is narrower. The centres of the lower and the upper
form differ, so the later slopes are evaluated once per side: about the
work of two cells, tighter than any grid that leaves most slopes over the
whole box (single-track yaw rate: face-range looseness p95 0.59/0.74 with
two cells, 0.33/0.37 mixed, at the same instruction count).

The centre c is chosen per cell at run time, from the signs of G
(``iv.centre_lo`` / ``iv.centre_hi``: Baumann's optimal centres for the
lower and the upper end). Where G_j has a sign on a cell the centre sits at
the matching end of z_j and the form's term in z_j vanishes: monotonicity
decided per box, exact in that direction. Every step encloses, so the
global optimum is always enclosed, never a local one taken on trust; the
overestimation shrinks quadratically with the cell width (the natural
extension's only linearly).

Where every slope G_j has a sign on the whole box, one cell is exact in S
(every centre at an end) and as tight as the grid: the bound is then
chosen per box at run time (IR ``Choice``: ``iv.straddles`` of the slopes
over the box, ``iv.switch`` between the one-cell form and the grid), and
the compiled path runs only the chosen one (a CasADi conditional). Only
forms whose every operation is defined on every box (:data:`TOTAL_OPS`)
are chosen so, since a variant that is not run cannot flag the box
undefined; the others keep the grid. Trailer chain: the theta2 rate (slope
in theta1 ``cos(theta0 - 2 theta1 + theta2)``) takes one cell on nearly
every box, the theta3 rate (``sin(theta2 - theta3) sin(theta0 - 2 theta1 +
theta2)``) the grid on about 40 % of random boxes and on the benchmark's.

At the centre most sine and cosine arguments of f(c_S, z_rest) are points
up to rounding (a centre minus a face end): they are evaluated with
``iv.sin_narrow`` / ``iv.cos_narrow`` (the value at one end widened by the
interval's width: one libm call, no extremum logic; sound for any width).

The mean-value theorem needs f differentiable on each cell, with a
derivative whose interval extension is defined wherever f's is: the
strategy applies only to +, -, *, /, integer powers (real powers outside
(0, 1)), sin, cos, tan, exp and atan of the varying symbols, and to no
Piecewise whose condition varies (a jump). Other expressions go on to the
next strategy (the natural enclosure).
"""

from __future__ import annotations

import itertools
import math

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.extension import Extension, point_interval
from cdci_gen.analysis.ir import (
    Candidates,
    Choice,
    Const,
    Float,
    Libm,
    Op,
    Pair,
    Point,
    Rounded,
    Var,
)
from cdci_gen.analysis.strategies.base import Bound, Context, Strategy, nonsmooth, occurrences

#: Functions whose derivative is defined wherever they are (with + - * /).
DIFFERENTIABLE = frozenset({"sin", "cos", "tan", "exp", "atan"})


def differentiable(expr: sp.Expr, ctx: Context) -> bool:
    """Whether ``expr`` is differentiable in the varying symbols wherever it is defined.

    True for +, -, *, /, integer powers, real powers outside (0, 1), and
    sin, cos, tan, exp, atan of such expressions: their derivatives' interval
    extensions are then defined on every box where ``expr``'s is (no
    ``sqrt`` of 0, no ``|x|`` at 0).
    """
    if not ctx.free(expr) or expr.is_Symbol:
        return True
    if expr.is_Add or expr.is_Mul:
        return all(differentiable(arg, ctx) for arg in expr.args)
    if expr.is_Pow:
        base, exponent = expr.args
        if ctx.free(exponent):
            return bool(base.is_number and base.is_positive) and differentiable(exponent, ctx)
        if not exponent.is_number or not exponent.is_real:
            return False
        smooth_power = exponent.is_Integer or not (0 < exponent < 1)
        return bool(smooth_power) and differentiable(base, ctx)
    if type(expr).__name__ in DIFFERENTIABLE and len(expr.args) == 1:
        return differentiable(expr.args[0], ctx)
    return False


def natural(expr: sp.Expr, ctx: Context) -> object:
    """The natural interval extension of ``expr``, IR only (see ``base.natural``)."""
    extension = Extension(
        fixed=lambda e: not ctx.free(e),
        leaf=lambda s: Var(ctx.varying[s]),
        point=Point,
        narrow=True,
    )
    return extension(expr)[0]


class CenteredForm(Strategy):
    """Centered (mean-value) forms with per-cell monotonicity over a fixed subdivision.

    See the module docstring. Applies to expressions with at least one
    varying symbol occurring twice or more (the others are left to the
    exact strategies), at most ``max_centred`` of them, whose derivatives
    stay under ``max_derivative_ops`` sympy operations each. The grid cuts
    the most frequent centred symbols (at most ``max_split`` of them) into
    equally many pieces, at most ``max_cells`` cells in all and as many as
    keep the cells' total work (cells times the operations of f and its
    derivatives) within ``cell_ops``: deterministic, so output stays
    byte-reproducible.
    """

    name = "centered"
    max_centred = 12
    max_derivative_ops = 2000
    max_cells = 4
    max_split = 3
    cell_ops = 1200

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        symbols = ctx.free(expr)
        if not symbols or nonsmooth(expr, ctx) or not differentiable(expr, ctx):
            return None
        if budget.ops(expr) > budget.DIFF_OPS:
            return None
        counts = occurrences(expr, ctx)
        centred = [s for s in symbols if counts[s] > 1]
        if not centred or len(centred) > self.max_centred:
            return None
        # the derivatives, then the forms over them: work drawn on the model's allowance
        if not ctx.budget.draw("centered form", budget.ops(expr) * len(centred)):
            return None
        derivatives, sizes = {}, {}
        for s in centred:
            derivative = sp.diff(expr, s)
            sizes[s] = budget.ops(derivative)
            if sizes[s] > self.max_derivative_ops:
                return None
            derivatives[s] = derivative
        split, pieces = self._grid(expr, centred, counts, sizes)
        # a grid that cuts only some centred symbols leaves the others' slopes over
        # their whole intervals: the mixed form narrows every slope but the first instead
        mixed = len(split) < len(centred)
        if mixed:
            split, pieces = [], 1
        # per cell and side, f and every slope; the mixed form's slopes once per centre
        forms = 2 * len(centred) if mixed else 2 * pieces ** len(split)
        if not ctx.budget.draw("centered form", forms * sum(sizes.values())):
            return None
        lower, upper = self._forms(expr, ctx, centred, derivatives, split, pieces, mixed)
        labels = ", ".join(ctx.label(s) for s in centred)
        kind = "mixed centered form" if mixed else "centered form"
        note = f"{kind} over {labels} (mean value, monotonicity decided per cell)"
        if split:
            grid = " x ".join(f"{pieces} in {ctx.label(s)}" for s in split)
            note += f", {pieces ** len(split)} cells ({grid})"
            one = self._forms(expr, ctx, centred, derivatives, [], 1, False)
            slopes = tuple(natural(derivatives[s], ctx) for s in centred)
            if all(_total(n) for n in (*slopes, *one, lower, upper)):
                # where every slope has a sign on the box, one cell is exact in S
                choice = Choice(slopes, (Pair(*one), Pair(lower, upper)))
                note += " where a slope changes sign on the box, else one cell"
                note += ": sound enclosure, compiled"
                return Bound(choice, choice, False, False, (note,), (note,))
        note += ": sound enclosure, compiled"
        return Bound(lower, upper, False, False, (note,), (note,))

    def _grid(self, expr, centred: list, counts: dict, sizes: dict) -> tuple[list, int]:
        """The symbols to cut and the pieces per symbol: the most frequent first, within budget.

        ``sizes`` holds the operations of each centred symbol's derivative.
        """
        work = budget.ops(expr) + sum(sizes.values()) + 1
        cells = min(self.max_cells, int(self.cell_ops // work))
        ranked = sorted(centred, key=lambda s: (-counts[s], s.name))
        for k in range(min(len(ranked), self.max_split), 0, -1):
            pieces = int(math.floor(cells ** (1.0 / k) + 1e-9))
            if pieces >= 2:
                return ranked[:k], pieces
        return [], 1

    def _forms(
        self, expr, ctx, centred, derivatives, split, pieces, mixed
    ) -> tuple[object, object]:
        """Candidates nodes of the lower-optimal and upper-optimal forms over the cells.

        ``mixed``: Hansen's mixed form, the slope in the j-th centred symbol
        taken with the earlier ones at their centres (per side: the centres
        of the lower and the upper form differ).
        """
        body = natural(expr, ctx)
        slopes = [natural(derivatives[s], ctx) for s in centred]
        names = [ctx.varying[s] for s in centred]
        lows, highs = [], []
        narrowed: dict = {}
        for corner in itertools.product(range(pieces), repeat=len(split)):
            cells = {
                ctx.varying[s]: Op("cell", (Var(ctx.varying[s]),), (k, pieces))
                for s, k in zip(split, corner, strict=True)
            }
            whole = _within(body, cells)
            gradient = [_within(slope, cells) for slope in slopes]
            boxes = [cells.get(name, Var(name)) for name in names]
            for side, entries in (("centre_lo", lows), ("centre_hi", highs)):
                centre: dict = {}
                terms = []
                for name, slope, g, z in zip(names, slopes, gradient, boxes, strict=True):
                    if mixed and centre:
                        g = _narrowed(_within(slope, {**cells, **centre}), narrowed)
                    centre[name] = Op(side, (g, z))
                    terms.append(Op("mul", (g, Op("sub", (z, centre[name])))))
                form = _narrowed(_within(body, {**cells, **centre}), narrowed)
                for term in terms:
                    form = Op("add", (form, term))
                entries.append(Op("intersect", (whole, form)))
        return Candidates(tuple(lows)), Candidates(tuple(highs))


#: sin and cos of an interval that is a point up to rounding: one libm call.
NARROW = {"sin": "sin_narrow", "cos": "cos_narrow"}
#: Operations whose result is a point up to rounding where their operands are.
_POINTWISE = frozenset({"add", "sub", "mul", "neg"})


def _narrow(node: object, memo: dict) -> bool:
    """Whether ``node`` is a point up to rounding: centres, ends, and + - * of them."""
    if node not in memo:
        if isinstance(node, Float | Point | Rounded | Libm | Const):
            memo[node] = True
        elif isinstance(node, Op) and node.name in ("centre_lo", "centre_hi"):
            memo[node] = True
        elif isinstance(node, Op) and node.name in _POINTWISE:
            memo[node] = all(_narrow(arg, memo) for arg in node.args)
        else:
            memo[node] = False
    return memo[node]


def _narrowed(node: object, memo: dict) -> object:
    """``node`` with sin and cos of narrow arguments (a centre's values) as ``sin_narrow``/...

    Sound for any argument (the kernels bound sin and cos by their Lipschitz
    constant), and the mean-value form's f(c) has many: at the centre most of
    its sine and cosine arguments are points.
    """
    if node in memo:
        return memo[node]
    result = node
    if isinstance(node, Op):
        args = tuple(_narrowed(arg, memo) for arg in node.args)
        name = node.name
        if name in NARROW and _narrow(node.args[0], memo.setdefault("narrow", {})):
            name = NARROW[name]
        result = Op(name, args, node.consts)
    elif isinstance(node, Pair):
        result = Pair(_narrowed(node.lo, memo), _narrowed(node.hi, memo))
    memo[node] = result
    return result


#: Interval operations that are defined on every box: a form built of them
#: alone raises no error and flags nothing undefined (``pow_int`` with n >= 0).
TOTAL_OPS = frozenset(
    {"add", "sub", "mul", "neg", "sin", "cos", "exp", "atan", "abs", "min2", "max2", "hull"}
    | {"sin_narrow", "cos_narrow"}
    | {"cell", "centre_lo", "centre_hi", "intersect", "pow_int"}
)


def _total(node: object, seen: set | None = None) -> bool:
    """Whether every operation of ``node`` is defined on every box (:data:`TOTAL_OPS`)."""
    seen = set() if seen is None else seen
    if node in seen:
        return True
    seen.add(node)
    if isinstance(node, Op):
        if node.name not in TOTAL_OPS or (node.name == "pow_int" and node.consts[0] < 0):
            return False
        return all(_total(arg, seen) for arg in node.args)
    if isinstance(node, Pair):
        return _total(node.lo, seen) and _total(node.hi, seen)
    if isinstance(node, Candidates):
        return all(_total(entry, seen) for entry in node.entries)
    if isinstance(node, Point):  # rendered through the kernels where not a polynomial
        return _total(point_interval(node.expr), seen)
    return isinstance(node, Var | Float | Const | Rounded | Libm)


def _within(node: object, replacements: dict, memo: dict | None = None) -> object:
    """``node`` with the intervals of some varying symbols replaced, all at once (by name).

    Simultaneous: a replacement is never itself rewritten (a slope over the
    cell stays over the cell inside a centre). Each shared node is rebuilt
    once (the IR is a DAG).
    """
    memo = {} if memo is None else memo
    found = memo.get(node)
    if found is not None:
        return found
    result = node
    if isinstance(node, Var):
        result = replacements.get(node.name, node)
    elif isinstance(node, Op):
        args = tuple(_within(arg, replacements, memo) for arg in node.args)
        result = Op(node.name, args, node.consts)
    elif isinstance(node, Pair):
        result = Pair(_within(node.lo, replacements, memo), _within(node.hi, replacements, memo))
    memo[node] = result
    return result
