"""Rendering an :class:`~cdci_gen.analysis.Analysis` as the source of a generated module.

Pure: :func:`render` returns ``(filename, contents)`` and writes nothing.
The output depends only on the model and the tool versions: names are
sorted or in declaration order, temporaries are numbered in emission order,
common subexpressions found by ``sympy.cse(order="canonical")``.
"""

from __future__ import annotations

import hashlib
import math
from importlib import metadata
from pathlib import Path

import sympy as sp

from cdci_gen._version import __version__
from cdci_gen.analysis import Analysis
from cdci_gen.analysis.ir import Candidates, Op, Optimize, Pair, Point, Var
from cdci_gen.emit.printer import pycode

_ARGS = "iv, _x_lo, _x_hi, _u_lo, _u_hi, _th_lo, _th_hi"


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def _float_end(end: sp.Expr, down: bool) -> float:
    """A float at or beyond ``end`` (outward), so clipping to it loses no true value."""
    if end.is_infinite:
        return -math.inf if end.is_extended_negative else math.inf
    value = float(end)
    if end.is_Rational and sp.Rational(value) == end:
        return value
    return math.nextafter(value, -math.inf if down else math.inf)


class _Block:
    """Statements of one bound function, with numbered temporaries."""

    def __init__(self, counter: list, memo: dict | None = None) -> None:
        self.lines: list = []
        self.counter = counter
        self.memo: dict = {} if memo is None else memo

    def fresh(self, prefix: str) -> str:
        self.counter[0] += 1
        return f"_{prefix}{self.counter[0]}"

    def scalar(self, expr: sp.Expr, names: dict) -> str:
        """A name or atom for a point expression, assigning composite ones."""
        if expr.is_Atom:
            return pycode(expr)
        if expr in names:
            return names[expr]
        name = self.fresh("c")
        self.lines.append(f"{name} = {pycode(expr)}")
        names[expr] = name
        return name

    def interval(self, node: object, names: dict) -> tuple[str, str]:
        if node in self.memo:
            return self.memo[node]
        if isinstance(node, Point):
            code = self.scalar(node.expr, names)
            result = (code, code)
        elif isinstance(node, Var):
            result = (f"{node.name}_lo", f"{node.name}_hi")
        elif isinstance(node, Pair):
            result = (self.interval(node.lo, names)[0], self.interval(node.hi, names)[1])
        elif isinstance(node, Op):
            args = [code for arg in node.args for code in self.interval(arg, names)]
            args += [repr(c) for c in node.consts]
            name = self.fresh("t")
            self.lines.append(f"{name}_lo, {name}_hi = iv.{node.name}({', '.join(args)})")
            result = (f"{name}_lo", f"{name}_hi")
        elif isinstance(node, Candidates):
            result = (self._fold("fmin", node.lo, names), self._fold("fmax", node.hi, names))
        elif isinstance(node, Optimize):
            result = self._optimize(node, names)
        else:
            raise TypeError(f"unknown IR node {node!r}")
        self.memo[node] = result
        return result

    def _fold(self, op: str, expr: sp.Expr, names: dict) -> str:
        values = [self.scalar(arg, names) for arg in expr.args]
        name = self.fresh("m")
        self.lines.append(f"{name} = {values[0]}")
        for value in values[1:]:
            self.lines.append(f"{name} = iv.{op}({name}, {value})")
        return name

    def _optimize(self, node: Optimize, names: dict) -> tuple[str, str]:
        fn = self.fresh("f")
        inner = _Block(self.counter)
        lo, hi = inner.interval(node.body, {})
        unpack = ", ".join(f"{n}_lo" for n in node.names)
        unpack_hi = ", ".join(f"{n}_hi" for n in node.names)
        self.lines.append(f"def {fn}(iv, _z_lo, _z_hi):")
        self.lines.append(f"    ({unpack},) = _z_lo")
        self.lines.append(f"    ({unpack_hi},) = _z_hi")
        self.lines += [f"    {line}" for line in inner.lines]
        self.lines.append(f"    return {lo}, {hi}")
        z_lo = ", ".join(f"{n}_lo" for n in node.names)
        z_hi = ", ".join(f"{n}_hi" for n in node.names)
        name = self.fresh("t")
        self.lines.append(f"{name}_lo = iv.minimize({fn}, [{z_lo}], [{z_hi}])")
        self.lines.append(f"{name}_hi = iv.maximize({fn}, [{z_lo}], [{z_hi}])")
        return f"{name}_lo", f"{name}_hi"


def _points(node: object) -> list:
    """Point expressions of a node, in a fixed traversal order."""
    if isinstance(node, Point):
        return [] if node.expr.is_Atom else [node.expr]
    if isinstance(node, Op):
        return [p for arg in node.args for p in _points(arg)]
    if isinstance(node, Pair):
        return _points(node.lo) + _points(node.hi)
    if isinstance(node, Candidates):
        return list(node.lo.args) + list(node.hi.args)
    return []


def _cse(block: _Block, nodes: list) -> dict:
    """Common subexpressions of a block's point expressions, as numbered temporaries."""
    exprs = []
    for node in nodes:
        for expr in _points(node):
            if expr not in exprs:
                exprs.append(expr)
    if not exprs:
        return {}
    symbols = (sp.Symbol(block.fresh("s")) for _ in iter(int, 1))
    replacements, reduced = sp.cse(exprs, symbols=symbols, order="canonical")
    for symbol, value in replacements:
        block.lines.append(f"{symbol.name} = {pycode(value)}")
    names = {}
    for original, short in zip(exprs, reduced, strict=True):
        names[original] = block.scalar(short, names) if not short.is_Atom else pycode(short)
    return names


def _comment(lines: list, text: str, indent: str = "    ") -> None:
    lines.append(f"{indent}# {text}")


def _unpack(prefix: str, symbols: tuple) -> list:
    lines = []
    for end in ("lo", "hi"):
        names = [f"{s.name}_{end}" for s in symbols]
        if len(names) == 1:
            lines.append(f"    ({names[0]},) = _{prefix}_{end}")
        elif names:
            lines.append(f"    {', '.join(names)} = _{prefix}_{end}")
    return lines


def _preamble(model) -> list:
    lines = []
    lines += _unpack("x", model.states)
    lines += _unpack("u", model.inputs)
    lines += _unpack("th", model.parameters)
    for table in model.tables:
        t = table.__name__
        lines.append(f'    {t}_lo, {t}_hi, {t}_at_lo, {t}_at_hi = _tab["{t}"]')
    return lines


def _bounds_function(analysis: Analysis, counter: list) -> list:
    model = analysis.model
    lines = [
        f"def bounds({_ARGS}, _tab):",
        '    """Müller bound dynamics (dlo, dhi), one entry per state (module docstring)."""',
    ]
    lines += _preamble(model)
    memo: dict = {}
    for item in analysis.states:
        for side, bound, end in (("lower", item.lower, "lo"), ("upper", item.upper, "hi")):
            lines.append("")
            quality = "exact" if bound.exact else "sound enclosure"
            _comment(
                lines,
                f"d{item.state}/dt, {side} bound, face {item.state} = "
                f"{item.state}_{end}: {quality}",
            )
            for note in dict.fromkeys(bound.notes):
                _comment(lines, f"    {note}")
            block = _Block(counter, memo)
            names = {} if bound.node in memo else _cse(block, [bound.node])
            lo, hi = block.interval(bound.node, names)
            lines += [f"    {line}" for line in block.lines]
            lines.append(f"    d{item.state}_{end} = {lo if end == 'lo' else hi}")
    lows = ", ".join(f"d{s.name}_lo" for s in model.states)
    highs = ", ".join(f"d{s.name}_hi" for s in model.states)
    comma = "," if len(model.states) == 1 else ""
    lines += ["", f"    return ({lows}{comma}), ({highs}{comma})"]
    return lines


def _derived_function(analysis: Analysis, item, counter: list) -> list:
    model = analysis.model
    lines = [
        f"def derived_{item.name}({_ARGS}, _y_lo, _y_hi, _tab):",
        f'    """Range of {item.target} implied by a reading {item.reading} in [_y_lo, _y_hi]."""',
    ]
    lines += _preamble(model)
    lines.append(f"    {item.reading}_lo, {item.reading}_hi = _y_lo, _y_hi")
    quality = "exact" if item.exact else "sound enclosure"
    _comment(lines, f"{item.target} from {item.reading}: {quality}")
    for note in dict.fromkeys(item.notes):
        _comment(lines, f"    {note}")
    block = _Block(counter)
    names = _cse(block, [item.node])
    lo, hi = block.interval(item.node, names)
    lines += [f"    {line}" for line in block.lines]
    lines.append(f"    return {lo}, {hi}")
    return lines


def _display_path(model_path: str | Path | None) -> tuple[str, str]:
    if model_path is None:
        return "a model built in Python (no model file)", "none"
    path = Path(model_path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return f"{path.parent.name}/{path.name}", digest


def render(analysis: Analysis, model_path: str | Path | None = None) -> tuple[str, str]:
    """The generated module of an analysis: ``(filename, contents)``.

    Parameters
    ----------
    analysis : Analysis
        The derived bounds of a model.
    model_path : str or pathlib.Path, optional
        The model file, named in the header (as ``<folder>/<file>``) with
        its sha256.

    Returns
    -------
    (str, str)
        ``"<model name>.py"`` and the module source.
    """
    model = analysis.model
    shown, digest = _display_path(model_path)
    command = f"cdci-gen generate {shown} --out generated" if model_path else "cdci_gen.generate()"
    header = [
        f"# Generated by cdci-gen {__version__} (sympy {_version('sympy')}, "
        f"casadi {_version('casadi')})",
        f"# from {shown}",
        f"# (sha256 {digest}).",
        "# Do not edit: regenerate with",
        f"#     {command}",
        f'"""Müller bound dynamics of the model {model.name!r} (generated by cdci-gen).',
        "",
        "``bounds(iv, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tab)`` returns (dlo, dhi):",
        "for every state i, dlo[i] <= min f_i over the box with x_i = x_lo[i] and",
        "dhi[i] >= max f_i over the box with x_i = x_hi[i] (equality where the",
        "derivation below says exact, up to floating-point rounding). Each argument is",
        "a sequence of components (numpy arrays or CasADi SX); ``iv`` is an interval-",
        "operations object of cdci_gen.runtime.interval_ops; ``tab`` maps a table",
        "name to (range_lo, range_hi, at_lo, at_hi). See docs/architecture.md.",
        '"""',
        "",
        'inf = float("inf")',
        "",
        f"MODEL = {model.name!r}",
        f"STATES = {tuple(s.name for s in model.states)!r}",
        f"INPUTS = {tuple(s.name for s in model.inputs)!r}",
        f"PARAMETERS = {tuple(s.name for s in model.parameters)!r}",
    ]
    tables = {}
    for table in model.tables:
        argument = model.table_arguments[table.__name__]
        if argument in model.states:
            tables[table.__name__] = ("state", model.states.index(argument))
        else:
            tables[table.__name__] = ("input", model.inputs.index(argument))
    header.append(f"TABLES = {tables!r}")
    domain = []
    for state in model.states:
        lo, hi = model.domain.get(state, (-sp.oo, sp.oo))
        domain.append(f"({_float_end(lo, True)!r}, {_float_end(hi, False)!r})")
    header.append(f"STATE_DOMAIN = ({', '.join(domain)}{',' if len(domain) == 1 else ''})")
    derived = {
        d.name: {"reading": d.reading, "target": d.target, "target_index": d.target_index}
        for d in analysis.derived
    }
    header.append(f"DERIVED = {derived!r}")
    header.append("REPORT = (")
    header += [f"    {line!r}," for line in analysis.report()]
    header.append(")")
    header.append(f"COMPILABLE = {analysis.compilable!r}")
    counter = [0]
    body = ["", ""] + _bounds_function(analysis, counter)
    for item in analysis.derived:
        body += ["", ""] + _derived_function(analysis, item, counter)
    contents = "\n".join(header + body) + "\n"
    return f"{model.name}.py", contents
