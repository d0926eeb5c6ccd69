"""Printing point expressions as Python over the runtime's ``iv`` object.

The printed code runs on numpy arrays and on CasADi SX alike: arithmetic
operators, ``iv.f.<function>`` for elementary functions, ``iv.where`` for
piecewise expressions, ``iv.fmin`` / ``iv.fmax`` for Min / Max and the
constants ``iv.pi`` and ``iv.inf``.
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.str import StrPrinter

from cdci_gen.analysis.extension import UNARY

#: sympy function name -> point function of ``iv.f``: the interval
#: operations' names, plus the point-only floor and atan2.
_FUNCTIONS = {**UNARY, "floor": "floor", "atan2": "atan2"}


class PointPrinter(StrPrinter):
    """sympy -> Python source over ``iv`` (deterministic: sympy's canonical order)."""

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Function(self, expr: sp.Function) -> str:
        name = type(expr).__name__
        if name not in _FUNCTIONS:
            raise ValueError(f"no point function for '{name}'")
        return f"iv.f.{_FUNCTIONS[name]}({', '.join(self._print(a) for a in expr.args)})"

    _print_Abs = _print_Function
    _print_floor = _print_Function
    _print_atan2 = _print_Function

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        if expr.exp == sp.Rational(1, 2):
            return f"iv.f.sqrt({self._print(expr.base)})"
        if expr.exp == -sp.Rational(1, 2):
            return f"(1/iv.f.sqrt({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)

    def _print_Rational(self, expr: sp.Rational) -> str:
        return f"({expr.p}/{expr.q})"

    def _print_Half(self, expr: sp.Rational) -> str:
        return "0.5"

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))

    def _print_Pi(self, expr: sp.Expr) -> str:
        return "iv.pi"

    def _print_Infinity(self, expr: sp.Expr) -> str:
        return "iv.inf"

    def _print_NegativeInfinity(self, expr: sp.Expr) -> str:
        return "(-iv.inf)"

    def _print_Exp1(self, expr: sp.Expr) -> str:
        return "iv.f.exp(1.0)"

    def _fold(self, name: str, args: tuple) -> str:
        printed = [self._print(a) for a in args]
        result = printed[0]
        for other in printed[1:]:
            result = f"{name}({result}, {other})"
        return result

    def _print_Min(self, expr: sp.Min) -> str:
        return self._fold("iv.fmin", expr.args)

    def _print_Max(self, expr: sp.Max) -> str:
        return self._fold("iv.fmax", expr.args)

    def _print_And(self, expr: sp.And) -> str:
        return self._fold("iv.f.logical_and", expr.args)

    def _print_Or(self, expr: sp.Or) -> str:
        return self._fold("iv.f.logical_or", expr.args)

    def _print_Relational(self, expr: sp.core.relational.Relational) -> str:
        return f"({self._print(expr.lhs)} {expr.rel_op} {self._print(expr.rhs)})"

    def _print_ITE(self, expr: sp.ITE) -> str:
        condition, then, otherwise = (self._print(a) for a in expr.args)
        return f"iv.where({condition}, {then}, {otherwise})"

    def _print_Not(self, expr: sp.Not) -> str:
        return f"iv.f.logical_not({self._print(expr.args[0])})"

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        *pieces, (last, condition) = expr.args
        if condition != sp.true:
            raise ValueError("a printed Piecewise must end with an otherwise branch")
        result = self._print(last)
        for value, cond in reversed(pieces):
            result = f"iv.where({self._print(cond)}, {self._print(value)}, {result})"
        return result


def pycode(expr: sp.Expr) -> str:
    """Python source of a point expression (``iv`` calls, operators)."""
    return PointPrinter({"order": "none"}).doprint(expr)
