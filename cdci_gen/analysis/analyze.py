"""``analyze(model)``: the bound IR and the derivation report of every state and side."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp
from sympy.core.function import AppliedUndef

from cdci_gen import profiling
from cdci_gen.analysis.budget import Allowance, ops
from cdci_gen.analysis.ir import End, TableValue, clip_unit_inverses, uses_optimize
from cdci_gen.analysis.signs import FULL, domain_range
from cdci_gen.analysis.strategies import ORDER, context, resolve_order
from cdci_gen.errors import GenerationError
from cdci_gen.model import Model


@dataclass(frozen=True)
class SideBound:
    """One side of one bound: ``node``'s lower (upper) end is the bound.

    ``exact`` is True when the bound equals the optimum of the face problem
    (up to floating-point rounding); ``notes`` say how it was derived.
    """

    node: object
    exact: bool
    notes: tuple


@dataclass(frozen=True)
class StateBounds:
    """The Müller bounds of one state: ``lower`` on the face x_i = x_i_lo, ``upper`` on x_i_hi."""

    state: str
    lower: SideBound
    upper: SideBound


@dataclass(frozen=True)
class DerivedBound:
    """The range of a derived measurement's inverse (the target state's interval)."""

    name: str
    reading: str
    target: str
    target_index: int
    node: object
    exact: bool
    notes: tuple
    period: float | None = None
    """The period the reading is read modulo (``Derived.period``), None if not wrapped."""


@dataclass(frozen=True)
class Analysis:
    """The bounds of a model: one :class:`StateBounds` per state, one per derived sensor."""

    model: Model
    states: tuple
    derived: tuple
    methods: tuple = ORDER

    @property
    def compilable(self) -> bool:
        """False when some bound needs the run-time branch-and-bound."""
        nodes = [b.lower.node for b in self.states] + [b.upper.node for b in self.states]
        nodes += [d.node for d in self.derived]
        return not any(uses_optimize(node) for node in nodes)

    def report(self) -> tuple[str, ...]:
        """The derivation report, one line per entry (state, side, method, proved signs)."""
        lines = [f"model {self.model.name}: Müller bounds, per state and side"]
        if self.methods != ORDER:
            lines.append(f"strategies, in order of preference: {', '.join(self.methods)}")
        for item in self.states:
            for side, bound, end in (("lower", item.lower, "lo"), ("upper", item.upper, "hi")):
                quality = "exact" if bound.exact else "sound enclosure"
                lines.append(
                    f"d{item.state}/dt {side} (face {item.state} = {item.state}_{end}): {quality}"
                )
                lines += [f"    {note}" for note in _unique(bound.notes)]
        for item in self.derived:
            quality = "exact" if item.exact else "sound enclosure"
            lines.append(
                f"derived {item.name}: {item.target} from reading {item.reading}: {quality}"
            )
            lines += [f"    {note}" for note in _unique(item.notes)]
        return tuple(lines)


def _unique(notes: tuple) -> list:
    seen: list = []
    for note in notes:
        if note not in seen:
            seen.append(note)
    return seen


def _problem(
    model: Model,
    expr: sp.Expr,
    face: sp.Symbol | None,
    end: str,
    order: tuple,
    extra=(),
    allowance: Allowance | None = None,
):
    """The expression with the face fixed and tables replaced, and its strategy context."""
    varying, ends, box = {}, {}, {}
    replacements = {}
    for symbol in (*model.symbols, *extra):
        domain = model.domain.get(symbol)
        proof_range = FULL if domain is None else domain_range(*domain)
        pair = (End(f"{symbol.name}_lo"), End(f"{symbol.name}_hi"))
        for point in pair:
            box[point] = proof_range
        if symbol == face:
            replacements[symbol] = pair[0] if end == "lo" else pair[1]
        else:
            varying[symbol] = symbol.name
            ends[symbol] = pair
            box[symbol] = proof_range
    mixed, labels = [], {}
    for call in sorted(expr.atoms(AppliedUndef), key=sp.default_sort_key):
        name, argument = call.func.__name__, call.args[0]
        if argument == face:
            # On its argument's face the table takes one value, known as an
            # enclosure (tab["<table>.at"]): a quantity varying in that tiny interval.
            key = f"{name}_at_{end}"
            value = TableValue(key)
            varying[value] = key
            labels[value] = f"{name}({argument}_{end})"
            ends[value] = (End(f"{key}_lo"), End(f"{key}_hi"))
            replacements[call] = value
            continue
        value = TableValue(name)
        varying[value] = name
        labels[value] = f"{name}({argument})"
        ends[value] = (End(f"{name}_lo"), End(f"{name}_hi"))
        replacements[call] = value
        if (expr.subs(call, value)).has(argument):
            mixed.append(f"table {name} bounded by its range while {argument} also appears")
    growing = frozenset(model.states) | frozenset(model.inputs)
    ctx = context(varying, ends, box, order, labels, growing, allowance)
    return _renamed(expr, replacements), ctx, mixed


def _renamed(expr: sp.Basic, mapping: dict) -> sp.Basic:
    """``expr.xreplace(mapping)`` for a mapping onto symbols, functions not re-evaluated.

    Renaming a symbol cannot make a function's automatic simplification
    apply where it did not (an end has no more assumptions than its
    symbol), and re-running it costs milliseconds per call (sin of a
    product): a 10 000-term rhs spent most of its generation there.
    Sums and products are rebuilt as usual (canonical order).
    """
    if expr in mapping:
        return mapping[expr]
    if not expr.args:
        return expr
    args = tuple(_renamed(arg, mapping) for arg in expr.args)
    if args == expr.args:
        return expr
    if isinstance(expr, sp.Function) and not isinstance(expr, AppliedUndef | sp.Piecewise):
        return expr.func(*args, evaluate=False)
    return expr.func(*args)


def _side(
    model: Model,
    expr: sp.Expr,
    face: sp.Symbol | None,
    end: str,
    order: tuple,
    allowance: Allowance,
) -> SideBound:
    problem, ctx, mixed = _problem(model, expr, face, end, order, allowance=allowance)
    bound = ctx.derive(problem, side=end)  # one face problem reads one end
    capped = tuple(ctx.budget.notes)
    if end == "lo":
        return SideBound(bound.lo, bound.exact_lo and not mixed, (*mixed, *bound.notes_lo, *capped))
    return SideBound(bound.hi, bound.exact_hi and not mixed, (*mixed, *bound.notes_hi, *capped))


#: Functions the runtime bounds (beside + - * /, powers and tables).
SUPPORTED = frozenset(
    {"sin", "cos", "tan", "exp", "log", "atan", "asin", "acos", "Abs", "Min", "Max", "Piecewise"}
)


def real(expr: sp.Expr) -> sp.Expr:
    """``expr`` read over the reals: every model quantity is real.

    sympy rewrites, e.g., Abs(exp(x)) as exp(re(x)) for symbols without
    assumptions; ``re``, ``im`` and ``conjugate`` of real values simplify away.
    """
    return (
        expr.replace(sp.re, lambda a: a)
        .replace(sp.im, lambda a: sp.Integer(0))
        .replace(sp.conjugate, lambda a: a)
    )


def _check_functions(expr: sp.Expr, where: str) -> None:
    for call in sorted(expr.atoms(sp.Function), key=sp.default_sort_key):
        if isinstance(call, AppliedUndef):
            continue
        name = type(call).__name__
        if name not in SUPPORTED:
            raise GenerationError(f"cannot bound function '{name}' in {where}: {call}")


def _check_constants(model: Model, expr: sp.Expr, where: str) -> None:
    """Refuse a constant that is not a real number (``zoo`` from a division by 0, ``I``)."""
    for atom in sorted(expr.atoms(), key=str):
        if atom.is_number and atom.is_real is not True:
            source = f"{model.source_file}: " if model.source_file else ""
            raise GenerationError(
                f"{source}{where}: constant {atom} is not a real number "
                f"(model '{model.name}')"
            )


def analyze(model: Model, methods: Sequence[str] | None = None) -> Analysis:
    """Derive the Müller bound dynamics of ``model``.

    Parameters
    ----------
    model : Model
        A validated model.
    methods : sequence of str, optional
        The strategies to use, by registry name (``METHODS``), in order of
        preference; None is the default order ``ORDER``. Excluding a strategy
        never costs soundness, only tightness or speed (e.g. without
        ``"analytic"`` the vessel's position rates go to the certified
        centered forms ``"centered"``, or with ``"optimize"`` named, to the
        run-time branch-and-bound).

    Returns
    -------
    Analysis
        Per state, the lower bound (min of f_i over the box with x_i = x_i_lo)
        and the upper bound (max with x_i = x_i_hi) as IR with their
        derivation notes; per derived sensor, the range of its inverse.

    Raises
    ------
    GenerationError
        If an expression holds a function no strategy can bound (named), or
        ``methods`` names no strategy, an unknown one (the valid names are
        listed) or one twice.
    """
    order = resolve_order(methods)
    rates = [real(rhs) for rhs in model.rhs]
    for state, rhs in zip(model.states, rates, strict=True):
        _check_functions(rhs, f"rhs of '{state}'")
        _check_constants(model, rhs, f"rhs of '{state}'")
    for item in model.derived:
        _check_functions(real(item.inverse), f"inverse of derived '{item.name}'")
        _check_constants(model, real(item.inverse), f"inverse of derived '{item.name}'")
    # one allowance of work for the whole model, linear in its size (docs/architecture.md)
    faces = 2 * len(rates) + len(model.derived)
    allowance = Allowance.of(sum(ops(rhs) for rhs in rates), faces)
    states = []
    for state, rhs in zip(model.states, rates, strict=True):
        with profiling.rate(f"d{state}/dt"):
            lower = _side(model, rhs, state, "lo", order, allowance)
            upper = _side(model, rhs, state, "hi", order, allowance)
        states.append(StateBounds(state.name, lower, upper))
    derived = []
    for item in model.derived:
        problem, ctx, mixed = _problem(
            model, real(item.inverse), None, "lo", order, (item.reading,), allowance
        )
        bound = ctx.derive(problem)
        capped = tuple(ctx.budget.notes)
        derived.append(
            DerivedBound(
                item.name,
                item.reading.name,
                item.target.name,
                model.states.index(item.target),
                clip_unit_inverses(bound.node),
                bound.exact and not mixed,
                (*mixed, *bound.notes_lo, *capped),
                None if item.period is None else float(item.period),
            )
        )
    return Analysis(model, tuple(states), tuple(derived), order)
