"""Natural interval extensions: a sympy expression as a tree of ``iv`` operations.

One builder serves two uses: bounding an expression over varying symbols
(leaves are their intervals, sub-expressions free of them are points), and
evaluating a point expression rigorously (leaves are exact floating-point
values, constants are enclosed by their two neighbouring floats), so that
every rounding error in a bound is covered by the runtime's outward
rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import sympy as sp

from cdci_gen.analysis.cases import condition, pieces, region
from cdci_gen.analysis.ir import Branch, Cases, Const, Float, Libm, Op, Piece, Rounded, balanced
from cdci_gen.errors import GenerationError

#: sympy function name -> interval operation of the runtime (unary).
UNARY = {
    "sin": "sin",
    "cos": "cos",
    "tan": "tan",
    "exp": "exp",
    "log": "log",
    "atan": "atan",
    "asin": "asin",
    "acos": "acos",
    "Abs": "abs",
}


def power(node: object, exponent: sp.Expr, one: object) -> object | None:
    if exponent.is_Integer:
        n = int(exponent)
        if n < 0:
            inner = node if n == -1 else Op("pow_int", (node,), (-n,))
            return Op("div", (one, inner))
        return node if n == 1 else Op("pow_int", (node,), (n,))
    if exponent == sp.Rational(1, 2):
        return Op("sqrt", (node,))
    if exponent == -sp.Rational(1, 2):
        return Op("div", (one, Op("sqrt", (node,))))
    if exponent.is_Rational or exponent.is_Float:
        value = float(exponent)
        if sp.Rational(value) == sp.Rational(exponent):
            return Op("pow_real", (node,), (value,))
    return None


class Extension:
    """Builds the natural interval extension of an expression.

    Parameters
    ----------
    fixed : callable
        ``fixed(expr)`` is True when ``expr`` holds nothing that varies.
    leaf : callable
        The IR of a varying symbol.
    point : callable
        The IR of a fixed sub-expression.
    narrow : bool
        Whether a Piecewise branch reads its varying symbols over the box
        its region narrows them to (for interval leaves; points need not).
    """

    def __init__(
        self,
        fixed: Callable[[sp.Expr], bool],
        leaf: Callable[[sp.Symbol], object],
        point: Callable[[sp.Expr], object],
        narrow: bool = False,
    ) -> None:
        self.fixed, self.leaf, self.point, self.narrow = fixed, leaf, point, narrow
        self._memo: dict = {}

    def __call__(self, expr: sp.Expr) -> tuple[object, bool]:
        """The IR of ``expr`` and whether it is exact; a shared sub-expression is built once."""
        found = self._memo.get(expr)
        if found is None:
            found = self._memo[expr] = self._build(expr)
        return found

    def _build(self, expr: sp.Expr) -> tuple[object, bool]:
        if self.fixed(expr):
            return self.point(expr), point_exact(expr)
        if expr.is_Symbol:
            return self.leaf(expr), True
        if expr.is_Add:
            return self._sum(expr)
        if expr.is_Mul:
            numerator, denominator = [], []
            for factor in expr.args:
                if factor.is_Pow and factor.exp.is_number and factor.exp.is_negative:
                    denominator.append(factor.base ** (-factor.exp))
                else:
                    numerator.append(factor)
            return self._quotient(numerator, denominator)
        if expr.is_Pow:
            base, exact = self(expr.base)
            if self.fixed(expr.exp) and expr.exp.is_number:
                node = power(base, expr.exp, self.point(sp.Integer(1)))
                if node is not None:
                    return node, exact
            exponent, exact_exp = self(expr.exp)
            node = Op("exp", (Op("mul", (exponent, Op("log", (base,)))),))
            return node, exact and exact_exp
        name = type(expr).__name__
        if name in UNARY and len(expr.args) == 1:
            inner, exact = self(expr.args[0])
            return Op(UNARY[name], (inner,)), exact
        if isinstance(expr, sp.Min | sp.Max):
            return self._fold("min2" if isinstance(expr, sp.Min) else "max2", expr.args)
        if isinstance(expr, sp.Piecewise):
            return self._cases(expr)
        raise GenerationError(f"cannot bound function '{name}' in {expr}")

    def _cases(self, expr: sp.Piecewise) -> tuple[object, bool]:
        """A Piecewise decided by the box (:class:`~cdci_gen.analysis.ir.Cases`).

        Exact when every condition's operands and every branch are, and every
        branch region is box-shaped (points are not narrowed: their
        conditions decide).
        """
        conditions = [cond for _, cond in expr.args]
        branches, exact = [], True
        for index, (value, cond) in enumerate(expr.args):
            operands: list = []

            def operand(e: sp.Expr, operands: list = operands) -> object:
                node, node_exact = self(e)
                operands.append(node_exact)
                return node

            node = condition(cond, operand)
            boxes, shaped = [[]], True
            if self.narrow:
                boxes, shaped = pieces(
                    region(conditions, index), lambda e: not self.fixed(e), lambda s: None
                )
            exact = exact and shaped and all(operands)
            branch = []
            for narrowings in boxes:
                leaves: dict = {}
                for item in narrowings:
                    inner = leaves.get(item.symbol, self.leaf(item.symbol))
                    bound, bound_exact = self(item.bound)
                    leaves[item.symbol] = Op(f"narrow_{item.op}", (inner, bound))
                    exact = exact and bound_exact
                sub = self
                if leaves:
                    sub = Extension(
                        self.fixed,
                        lambda s, leaves=leaves: leaves.get(s) or self.leaf(s),
                        self.point,
                        self.narrow,
                    )
                value_node, value_exact = sub(value)
                exact = exact and value_exact
                branch.append(Piece(tuple((None, n) for n in leaves.values()), value_node))
            branches.append(Branch(node, tuple(branch)))
            if node is None:
                break
        return Cases(tuple(branches)), exact

    def _fold(self, op: str, args) -> tuple[object, bool]:
        parts = [self(arg) for arg in args]
        return balanced(op, [node for node, _ in parts]), all(e for _, e in parts)

    def _sum(self, expr: sp.Expr) -> tuple[object, bool]:
        positive = [t for t in expr.args if not t.could_extract_minus_sign()]
        negative = [-t for t in expr.args if t.could_extract_minus_sign()]
        parts = [self(t) for t in positive]
        subtracted = [self(t) for t in negative]
        exact = all(e for _, e in parts + subtracted)
        if not parts:
            parts = [(Op("neg", (subtracted.pop(0)[0],)), True)]
        node = balanced("add", [n for n, _ in parts])
        if subtracted:
            node = Op("sub", (node, balanced("add", [n for n, _ in subtracted])))
        return node, exact

    def _product(self, factors: list) -> tuple[object, bool]:
        fixed = [f for f in factors if self.fixed(f)]
        others = [self(f) for f in factors if not self.fixed(f)]
        nodes = ([self.point(sp.Mul(*fixed))] if fixed else []) + [n for n, _ in others]
        if not nodes:
            return self.point(sp.Integer(1)), True
        exact_fixed = all(point_exact(f) for f in fixed)
        return balanced("mul", nodes), exact_fixed and all(e for _, e in others)

    def _quotient(self, numerator: list, denominator: list) -> tuple[object, bool]:
        if sp.Integer(-1) in numerator and len(numerator) > 1:
            rest = list(numerator)
            rest.remove(sp.Integer(-1))
            node, exact = self._quotient(rest, denominator)
            return Op("neg", (node,)), exact
        top, exact_top = self._product(numerator)
        if not denominator:
            return top, exact_top
        bottom, exact_bottom = self._product(denominator)
        return Op("div", (top, bottom)), exact_top and exact_bottom


def constant(value: sp.Expr) -> object:
    """An exact float, or the two floats around a constant no float equals."""
    if value.is_Integer and abs(int(value)) < 2**53:
        return Float(value)
    if value.is_Float or (value.is_Rational and sp.Rational(float(value)) == value):
        return Float(sp.Float(float(value)))
    number = sp.N(value, 30)
    if not number.is_real:
        raise GenerationError(f"constant {value} is not a real number")
    nearest = float(number)
    return Const(math.nextafter(nearest, -math.inf), math.nextafter(nearest, math.inf))


def _point_leaf(symbol: sp.Symbol) -> object:
    return Float(symbol)


def _point_fixed(expr: sp.Expr) -> bool:
    return expr.is_number


def _points(expr: sp.Expr) -> tuple[object, bool]:
    """The rigorous point extension of ``expr`` (a fresh builder: its memo dies with the call)."""
    return Extension(fixed=_point_fixed, leaf=_point_leaf, point=constant)(expr)


def point_exact(expr: sp.Expr) -> bool:
    """Whether the interval of a point expression is its value up to rounding.

    Only a Piecewise may make it wider: its conditions are decided on the
    enclosures of their operands, and where one is undecided (an operand
    within rounding of the switch, or inexact) the hull of the branches is
    taken.
    """
    return not expr.has(sp.Piecewise) or _points(expr)[1]


#: Functions defined everywhere, whose value at an exact point is taken from
#: libm and widened by its accuracy (the others go through the kernels,
#: which also report a point outside their domain).
LIBM = {"sin": "sin", "cos": "cos", "exp": "exp", "atan": "atan"}


def _exact_number(value: sp.Expr) -> bool:
    if value.is_Integer:
        return abs(int(value)) < 2**53
    return bool(value.is_Float or (value.is_Rational and sp.Rational(float(value)) == value))


#: A libm value (relative error <= 2**-48 = 32 u) counts as this many roundings.
LIBM_OPS = 32


def _libm_leaf(expr: sp.Expr) -> bool:
    name = type(expr).__name__
    return name in LIBM and len(expr.args) == 1 and expr.args[0].is_Symbol


def _polynomial_ops(expr: sp.Expr) -> int | None:
    """Operations on the longest path of a +, -, * polynomial in exact leaves; None otherwise.

    Leaves are exact ends, exactly representable numbers and libm values of
    ends (sin, cos, exp, atan: counted as ``LIBM_OPS`` roundings). A power
    counts as two operations (libm's pow is within one ulp).
    """
    if expr.is_Symbol:
        return 0
    if _libm_leaf(expr):
        return LIBM_OPS
    if expr.is_number:
        return 0 if _exact_number(expr) else None
    if expr.is_Add or expr.is_Mul:
        parts = [_polynomial_ops(arg) for arg in expr.args]
        if any(p is None for p in parts):
            return None
        return len(expr.args) - 1 + max(parts)
    if expr.is_Pow and expr.exp.is_Integer and int(expr.exp) >= 2:
        inner = _polynomial_ops(expr.base)
        return None if inner is None else 2 + inner
    return None


def _magnitude(expr: sp.Expr) -> sp.Expr:
    """The polynomial over the absolute values of leaves and coefficients."""
    if expr.is_Symbol or _libm_leaf(expr):
        # unevaluated: the ends are not declared real, so sympy would turn
        # |exp(y_lo)| into exp(re(y_lo)), which has no point function
        return sp.Abs(expr, evaluate=False)
    if expr.is_number:
        return abs(expr)
    return expr.func(*(_magnitude(arg) for arg in expr.args))


def point_interval(expr: sp.Expr) -> object:
    """IR enclosing the value of a point expression over exact end values.

    A polynomial (+, -, * and integer powers of the ends and of libm values
    of the ends) is computed in floating point and widened by an a-priori
    bound of its rounding error
    (:class:`~cdci_gen.analysis.ir.Rounded`: cheap and readable); anything
    else goes through the interval kernels, which round outward.
    """
    if expr.is_Symbol:
        return Float(expr)
    name = type(expr).__name__
    if name in LIBM and len(expr.args) == 1 and expr.args[0].is_Symbol:
        return Libm(LIBM[name], expr.args[0])
    ops = _polynomial_ops(expr)
    if ops is not None and not expr.is_number:
        magnitude = _magnitude(expr)
        return Rounded(expr, magnitude, max(ops, _polynomial_ops(magnitude) or 0))
    return _points(expr)[0]


__all__ = ["UNARY", "Extension", "constant", "point_exact", "point_interval", "power"]
