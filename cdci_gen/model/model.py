"""``Model`` and ``Derived``: a symbolic continuous-time model, validated.

Validation happens once, at construction, so that the generator can rely on
a well-formed model: every symbol of every expression is declared, every
state has exactly one right-hand side, names are unique and usable as
Python identifiers in generated code, each table is a function of one
argument that is a declared state or input, each domain belongs to a
declared symbol and is a well-ordered pair. Anything else is a
:class:`~cdci_gen.errors.ModelError` whose message names the symbol.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import sympy as sp
from sympy.core.function import AppliedUndef, UndefinedFunction

from cdci_gen.errors import ModelError

#: Suffixes the generated code appends to a symbol's name (its interval ends).
_SYMBOL_SUFFIXES = ("_lo", "_hi")
#: Names the generated code derives from a table's name (range and face values).
_TABLE_SUFFIXES = (
    "_lo",
    "_hi",
    "_at_lo",
    "_at_hi",
    "_at_lo_lo",
    "_at_lo_hi",
    "_at_hi_lo",
    "_at_hi_hi",
)


@dataclass(frozen=True)
class Derived:
    """A sensor whose reading is turned into an interval of a state.

    Parameters
    ----------
    name : str
        The measurement's name (a Python identifier), e.g. ``"acceleration"``.
    reading : sympy.Symbol
        The symbol standing for the sensor's reading in ``inverse``.
    measures : sympy.Expr
        What the sensor measures, as an expression of states, inputs and
        parameters (e.g. dv/dt).
    target : sympy.Symbol
        The state the reading is turned into.
    inverse : sympy.Expr
        The target state as an expression of ``reading`` and the other
        states, inputs and parameters (it must not contain ``target``).
        The predictor evaluates its range over the box and the reading
        interval.
    period : sympy.Expr, optional
        For a reading of an angle modulo a period (a course over ground:
        ``2*pi``): a reading ``[lo, hi]`` says the measured quantity lies in
        ``[lo, hi] + period*k`` for some whole k. The model must satisfy
        ``measures(x + period e_target) = measures(x) + period`` (a turn of
        the target turns the reading once), which is checked symbolically:
        then a reading's copy ``k`` periods away holds the target's interval
        from ``inverse`` moved by ``k`` periods. None (default): not wrapped.
    """

    name: str
    reading: sp.Symbol
    measures: sp.Expr
    target: sp.Symbol
    inverse: sp.Expr
    period: sp.Expr | None = None

    def __init__(
        self,
        name: str,
        *,
        reading: sp.Symbol,
        measures: sp.Expr,
        target: sp.Symbol,
        inverse: sp.Expr,
        period: object = None,
    ) -> None:
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "reading", reading)
        object.__setattr__(self, "measures", _sympify(measures, f"measures of derived '{name}'"))
        object.__setattr__(self, "target", target)
        object.__setattr__(self, "inverse", _sympify(inverse, f"inverse of derived '{name}'"))
        if period is not None:
            period = _sympify(period, f"period of derived '{name}'")
        object.__setattr__(self, "period", period)


class Model:
    """A continuous-time model dx/dt = f(x, u, theta), validated at construction.

    Parameters
    ----------
    name : str
        The model's name, a Python identifier; the generated predictor is
        ``generated/<name>.py``.
    states : sequence of sympy.Symbol
        The state variables x, in order.
    rhs : sequence of sympy.Expr
        One right-hand side f_i per state, an expression of the declared
        states, inputs, parameters and tables.
    inputs : sequence of sympy.Symbol, optional
        The inputs u (known up to an interval at run time).
    parameters : sequence of sympy.Symbol, optional
        The parameters theta (known up to an interval at run time).
    tables : sequence of sympy.Function, optional
        Undefined functions of one argument, a declared state or input,
        tabulated at run time (piecewise linear).
    domain : mapping, optional
        Symbol -> (lower, upper): the prior admissible range of a state,
        input or parameter (``sp.oo`` for an open end). The generator uses it
        to prove monotonicity; soundness is promised inside it only.
    derived : sequence of Derived, optional
        Sensors whose readings map to a state through an inverse model.
    units : mapping, optional
        Symbol (or its name) or derived measurement name -> its unit as text
        (``{p: "m", v: "m/s"}``), for figures and reports; nothing computes
        with it. Names without a unit are shown bare.

    Raises
    ------
    ModelError
        If the model is ill-formed; the message names the symbol at fault.
    """

    def __init__(
        self,
        name: str,
        states: Sequence[sp.Symbol],
        rhs: Sequence[sp.Expr],
        inputs: Sequence[sp.Symbol] = (),
        parameters: Sequence[sp.Symbol] = (),
        tables: Sequence[UndefinedFunction] = (),
        domain: Mapping[sp.Symbol, tuple[object, object]] | None = None,
        derived: Sequence[Derived] = (),
        units: Mapping[object, str] | None = None,
    ) -> None:
        if not isinstance(name, str) or not name.isidentifier() or name.startswith("_"):
            raise ModelError(f"model name {name!r} is not a Python identifier")
        self.name = name
        self.states = _symbols(states, "state")
        self.inputs = _symbols(inputs, "input")
        self.parameters = _symbols(parameters, "parameter")
        self.tables = _tables(tables)
        self.derived = tuple(derived)
        if not self.states:
            raise ModelError(f"model '{name}' declares no state")
        _check_names(self)
        self.rhs = _rhs(self, rhs)
        self.domain = _domain(self, domain or {})
        found = [
            _check_expression(self, expr, f"rhs of '{state}'")
            for state, expr in zip(self.states, self.rhs, strict=True)
        ] + [_check_derived(self, item) for item in self.derived]
        self.table_arguments = _table_arguments(self, found)
        self.units = _units(self, units or {})
        self.source_file = _caller_file()

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        """States, inputs and parameters, in declaration order."""
        return self.states + self.inputs + self.parameters

    def __repr__(self) -> str:
        return (
            f"Model(name={self.name!r}, states={[s.name for s in self.states]}, "
            f"inputs={[s.name for s in self.inputs]}, "
            f"parameters={[s.name for s in self.parameters]}, "
            f"tables={[t.__name__ for t in self.tables]})"
        )


def _units(model: Model, units: Mapping[object, str]) -> dict[str, str]:
    """Name -> unit, each key a declared symbol or derived measurement."""
    from cdci_gen.suggest import valid_names

    known = [s.name for s in model.symbols] + [d.name for d in model.derived]
    out = {}
    for key, unit in units.items():
        name = key.name if isinstance(key, sp.Symbol) else str(key)
        if name not in known:
            raise ModelError(f"units: '{name}' is not a symbol or derived measurement of the "
                             f"model ({valid_names(name, known, 'names')})")
        if not isinstance(unit, str):
            raise ModelError(f"units: the unit of '{name}' is {unit!r}, not text")
        out[name] = unit
    return out


def _caller_file() -> str | None:
    """The file of the code that built the model (two frames up), if any."""
    frame = sys._getframe(2)
    return frame.f_globals.get("__file__")


def _sympify(expr: object, where: str) -> sp.Expr:
    try:
        return sp.sympify(expr, strict=True)
    except (sp.SympifyError, TypeError) as error:
        raise ModelError(f"{where} is not a sympy expression: {expr!r}") from error


def _symbols(items: Iterable[object], kind: str) -> tuple[sp.Symbol, ...]:
    result = []
    for item in items:
        if not isinstance(item, sp.Symbol):
            raise ModelError(f"{kind} {item!r} is not a sympy Symbol")
        result.append(item)
    return tuple(result)


def _tables(items: Iterable[object]) -> tuple[UndefinedFunction, ...]:
    result = []
    for item in items:
        if not isinstance(item, UndefinedFunction):
            raise ModelError(f"table {item!r} is not an undefined sympy Function")
        result.append(item)
    return tuple(result)


def _check_names(model: Model) -> None:
    """Unique identifiers, whose generated names do not collide either."""
    declared: dict[str, str] = {}
    kinds = (
        [(s.name, "state") for s in model.states]
        + [(s.name, "input") for s in model.inputs]
        + [(s.name, "parameter") for s in model.parameters]
        + [(t.__name__, "table") for t in model.tables]
        + [(d.reading.name, f"reading of derived '{d.name}'") for d in model.derived]
    )
    for name, kind in kinds:
        if not name.isidentifier() or name.startswith("_"):
            raise ModelError(
                f"{kind} name '{name}' must be a Python identifier not starting with '_'"
            )
        if name in declared:
            raise ModelError(f"duplicate name '{name}': declared as {declared[name]} and {kind}")
        declared[name] = kind
    generated: dict[str, str] = {}
    for name, kind in kinds:
        suffixes = _TABLE_SUFFIXES if kind == "table" else _SYMBOL_SUFFIXES
        for suffix in suffixes:
            _claim(generated, name + suffix, f"{kind} '{name}'")
    for state in model.states:
        for suffix in _SYMBOL_SUFFIXES:
            _claim(generated, f"d{state.name}{suffix}", f"the rate of state '{state.name}'")
    names = set()
    for item in model.derived:
        if not isinstance(item, Derived):
            raise ModelError(f"derived measurement {item!r} is not a Derived")
        if not item.name.isidentifier() or item.name.startswith("_") or item.name in names:
            raise ModelError(f"derived measurement name '{item.name}' is invalid or duplicate")
        names.add(item.name)


def _claim(generated: dict[str, str], name: str, owner: str) -> None:
    if name in generated:
        raise ModelError(
            f"name clash in generated code: '{name}' would stand for both "
            f"{generated[name]} and {owner}; rename one of them"
        )
    generated[name] = owner


def _rhs(model: Model, rhs: Sequence[object]) -> tuple[sp.Expr, ...]:
    rhs = list(rhs)
    for index, state in enumerate(model.states):
        if index >= len(rhs):
            raise ModelError(f"state '{state}' has no rhs")
    if len(rhs) > len(model.states):
        raise ModelError(
            f"{len(rhs)} right-hand sides for {len(model.states)} states: "
            f"rhs {rhs[len(model.states)]} has no state"
        )
    return tuple(
        _sympify(expr, f"rhs of '{state}'") for state, expr in zip(model.states, rhs, strict=True)
    )


def _domain(model: Model, domain: Mapping[object, object]) -> dict[sp.Symbol, tuple]:
    declared = set(model.symbols)
    result = {}
    for symbol, bounds in domain.items():
        if symbol not in declared:
            raise ModelError(f"domain given for unknown symbol '{symbol}'")
        try:
            lo, hi = (sp.sympify(b, strict=True) for b in bounds)
        except (TypeError, ValueError, sp.SympifyError) as error:
            raise ModelError(f"domain of '{symbol}' must be a (lower, upper) pair") from error
        for end in (lo, hi):
            if not (end.is_extended_real and end.is_number):
                raise ModelError(f"domain of '{symbol}' has a non-numeric end {end}")
        if not bool(lo <= hi) or lo == sp.oo or hi == -sp.oo:
            raise ModelError(f"domain of '{symbol}' is empty: ({lo}, {hi})")
        result[symbol] = (lo, hi)
    return result


def _check_expression(model: Model, expr: sp.Expr, where: str) -> dict[str, sp.Symbol]:
    """Every symbol declared, every undefined function a table of a state or input."""
    declared = set(model.symbols)
    for symbol in sorted(expr.free_symbols, key=sp.default_sort_key):
        if symbol not in declared:
            raise ModelError(f"undeclared symbol '{symbol}' in {where}")
    return _check_tables(model, expr, where)


def _check_tables(model: Model, expr: sp.Expr, where: str) -> dict[str, sp.Symbol]:
    tables = {t.__name__: t for t in model.tables}
    arguments = set(model.states) | set(model.inputs)
    found = {}
    for call in sorted(expr.atoms(AppliedUndef), key=sp.default_sort_key):
        name = call.func.__name__
        if name not in tables:
            raise ModelError(f"undeclared function '{name}' in {where} (declare it in tables)")
        if len(call.args) != 1 or call.args[0] not in arguments:
            raise ModelError(
                f"table '{name}' applied to {', '.join(map(str, call.args))} in {where}: "
                "a table takes one argument, a declared state or input"
            )
        found[name] = call.args[0]
    return found


def _table_arguments(
    model: Model, found: Sequence[Mapping[str, sp.Symbol]]
) -> dict[str, sp.Symbol]:
    """Table name -> the one state or input it is applied to."""
    result: dict[str, sp.Symbol] = {}
    for uses in found:
        for name, argument in uses.items():
            if result.setdefault(name, argument) != argument:
                raise ModelError(
                    f"table '{name}' is applied to both '{result[name]}' and '{argument}'"
                )
    for table in model.tables:
        if table.__name__ not in result:
            raise ModelError(f"table '{table.__name__}' is declared but never used")
    return result


def _check_derived(model: Model, item: Derived) -> dict[str, sp.Symbol]:
    where = f"derived '{item.name}'"
    if not isinstance(item.reading, sp.Symbol):
        raise ModelError(f"reading of {where} is not a sympy Symbol")
    if item.target not in model.states:
        raise ModelError(f"target '{item.target}' of {where} is not a declared state")
    found = _check_expression(model, item.measures, f"measures of {where}")
    declared = set(model.symbols) | {item.reading}
    for symbol in sorted(item.inverse.free_symbols, key=sp.default_sort_key):
        if symbol not in declared:
            raise ModelError(f"undeclared symbol '{symbol}' in inverse of {where}")
    if item.target in item.inverse.free_symbols:
        raise ModelError(f"inverse of {where} contains its target '{item.target}'")
    found.update(_check_tables(model, item.inverse, f"inverse of {where}"))
    if item.period is not None:
        _check_period(item, where)
    return found


def _check_period(item: Derived, where: str) -> None:
    """A positive finite number P with measures(x + P e_target) = measures(x) + P."""
    period = item.period
    if not (period.is_number and period.is_extended_real and period.is_finite and period > 0):
        raise ModelError(f"period {period} of {where} is not a positive finite number")
    shifted = item.measures.subs(item.target, item.target + period)
    if sp.simplify(shifted - item.measures - period) != 0:
        raise ModelError(
            f"period {period} of {where}: its measures {item.measures} does not turn by "
            f"{period} when its target '{item.target}' does"
        )
