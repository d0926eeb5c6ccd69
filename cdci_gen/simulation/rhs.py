"""The model's own right-hand side as plain numerical functions, for the truth.

:class:`TruthModel` lambdifies a :class:`cdci_gen.Model`'s ``rhs`` and the
``measures`` of its ``Derived`` quantities with sympy (once), in two
flavours of the same expressions: ``math`` for one run (Python floats, the
fastest for scalars) and ``numpy`` for many runs at once (every argument an
array of shape (N,)). Tables are evaluated by linear interpolation between
their breakpoints (the piecewise-linear table of docs/observer.md); the
truth is independent of the generated predictor the observer runs on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from cdci_gen.errors import ScenarioError


@dataclass(frozen=True)
class TableData:
    """A table's breakpoints and values (ascending breakpoints, piecewise linear)."""

    name: str
    x: np.ndarray
    y: np.ndarray

    @classmethod
    def of(cls, name: str, value: Any) -> TableData:
        """From a ``(breakpoints, values)`` pair or a runtime ``Table`` (``x``/``y`` or
        ``breakpoints``/``values`` attributes)."""
        for xs, ys in (("x", "y"), ("breakpoints", "values")):
            if hasattr(value, xs) and hasattr(value, ys):
                value = (getattr(value, xs), getattr(value, ys))
                break
        try:
            x, y = (np.asarray(part, dtype=float) for part in value)
        except (TypeError, ValueError):
            raise ScenarioError(
                f"table '{name}': give (breakpoints, values), not {type(value).__name__}"
            ) from None
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise ScenarioError(f"table '{name}': breakpoints and values must be 1-D of one "
                                "length >= 2")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.diff(x) > 0)):
            raise ScenarioError(f"table '{name}': breakpoints must be finite and ascending, "
                                "values finite")
        return cls(name, x, y)


class TruthModel:
    """Numerical right-hand side and derived measurements of a model.

    Parameters
    ----------
    model : cdci_gen.Model
    tables : mapping of str to TableData
        Every table of the model.

    Attributes
    ----------
    states, inputs, parameters : tuple of str
        Names, in declaration order; every function below takes
        ``*states, *inputs, *parameters`` in that order.
    rhs_math, rhs_numpy : callable
        ``f(*x, *u, *theta) -> list`` of the n rates (floats, or arrays of
        shape (N,)).
    derived_math, derived_numpy : dict of str to callable
        Each ``Derived`` quantity's ``measures``, same arguments.
    derived_period : dict of str to float
        Derived quantities read modulo a period (``Derived(..., period=P)``).
    domain : dict of int to (float, float)
        State index -> its domain's finite-or-infinite ends.
    table_arguments : dict of str to (str, int)
        Table -> ("state" or "input", index of its argument).
    """

    def __init__(self, model: Any, tables: Mapping[str, TableData]) -> None:
        self.name = model.name
        self.states = tuple(str(s) for s in model.states)
        self.inputs = tuple(str(u) for u in model.inputs)
        self.parameters = tuple(str(q) for q in model.parameters)
        names = {t.__name__ for t in model.tables}
        missing = sorted(names - set(tables))
        if missing:
            raise ScenarioError(
                f"model '{model.name}': table '{missing[0]}' has no data "
                f"(give it: --table {missing[0]}=FILE.csv, or tables={{'{missing[0]}': ...}})"
            )
        unknown = sorted(set(tables) - names)
        if unknown:
            raise ScenarioError(f"model '{model.name}' has no table '{unknown[0]}'")
        self.tables = {name: tables[name] for name in sorted(names)}
        arguments = list(model.states) + list(model.inputs) + list(model.parameters)
        self.rhs_math = _lambdify(arguments, list(model.rhs), self.tables, "math")
        self.rhs_numpy = _lambdify(arguments, list(model.rhs), self.tables, "numpy")
        self.derived_math = {
            str(d.name): _lambdify(arguments, [d.measures], self.tables, "math", single=True)
            for d in model.derived
        }
        self.derived_numpy = {
            str(d.name): _lambdify(arguments, [d.measures], self.tables, "numpy", single=True)
            for d in model.derived
        }
        self.derived_period = {
            str(d.name): float(d.period)
            for d in model.derived if getattr(d, "period", None) is not None
        }
        self.domain = {}
        for index, state in enumerate(model.states):
            if state in model.domain:
                lo, hi = model.domain[state]
                self.domain[index] = (float(lo), float(hi))
        self.table_arguments = {}
        for name, argument in model.table_arguments.items():
            text = str(argument)
            kind = "state" if text in self.states else "input"
            index = (self.states if kind == "state" else self.inputs).index(text)
            self.table_arguments[name] = (kind, index)


def _lambdify(
    arguments: Sequence[sp.Symbol], expressions: list[sp.Expr], tables: Mapping[str, TableData],
    flavour: str, *, single: bool = False,
) -> Callable[..., Any]:
    functions: dict[str, Callable[[Any], Any]] = {}
    for name, table in tables.items():
        functions[name] = _interpolator(table, flavour)
    modules: list[Any] = [functions, "math" if flavour == "math" else "numpy"]
    printer = _WherePrinter({"fully_qualified_modules": False, "inline": True,
                             "allow_unknown_functions": True}) if flavour == "numpy" else None
    function = sp.lambdify(arguments, expressions[0] if single else expressions,
                           modules=modules, cse=True, printer=printer)
    return function


class _WherePrinter(NumPyPrinter):
    """numpy code with ``Piecewise`` as nested ``where`` (numpy's ``select`` costs ~30x more
    on short arrays: it broadcasts every branch and condition first)."""

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        where = self._module_format(self._module + ".where")
        text = "nan"
        for value, condition in reversed(expr.args):
            if condition == sp.true:
                text = self._print(value)
            else:
                text = f"{where}({self._print(condition)}, {self._print(value)}, {text})"
        return text


def _interpolator(table: TableData, flavour: str) -> Callable[[Any], Any]:
    xs, ys = table.x, table.y
    if flavour == "numpy":
        return lambda value: np.interp(value, xs, ys)
    x_list, y_list = xs.tolist(), ys.tolist()
    last = len(x_list) - 2

    def interpolate(value: float) -> float:
        import bisect

        k = min(max(bisect.bisect_right(x_list, value) - 1, 0), last)
        x0, x1 = x_list[k], x_list[k + 1]
        w = (value - x0) / (x1 - x0)
        w = 0.0 if w < 0.0 else 1.0 if w > 1.0 else w
        return y_list[k] + w * (y_list[k + 1] - y_list[k])

    return interpolate


def wrap(value: Any, period: float) -> Any:
    """The representative of ``value`` in ``(-period/2, period/2]`` (floats or arrays)."""
    if isinstance(value, float):
        return value - period * math.ceil((value - period / 2) / period)
    return value - period * np.ceil((value - period / 2) / period)
