"""Rendering an :class:`~cdci_gen.analysis.Analysis` as the source of a generated module.

Pure: :func:`render` returns ``(filename, contents)`` and writes nothing.
The output depends only on the model and the tool versions: names are
sorted or in declaration order, temporaries are numbered in emission order,
common subexpressions found by ``sympy.cse(order="canonical")``.
"""

from __future__ import annotations

import ast
import hashlib
import itertools
import math
from collections import ChainMap
from importlib import metadata
from pathlib import Path

import sympy as sp

from cdci_gen._version import __version__
from cdci_gen.analysis import ORDER, Analysis
from cdci_gen.analysis.extension import point_interval
from cdci_gen.analysis.ir import (
    CONDITIONS,
    Candidates,
    Cases,
    Choice,
    Const,
    Float,
    Libm,
    Op,
    Optimize,
    Pair,
    Point,
    Rounded,
    Var,
)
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
    """Statements of one generated function, with numbered temporaries.

    ``memo`` maps an IR node to the code of its interval, so that a node
    shared by several bounds (or several candidates) is computed once.
    """

    def __init__(self, counter: list, memo: dict | None = None, frame: int = 1) -> None:
        self.lines: list = []
        self.counter = counter
        self.memo: dict = {} if memo is None else memo
        self.frame = frame  # the maps of ``memo`` (from the first) of this function's body

    def child(self) -> _Block:
        """The body of a local function: it reads this block's values, keeps its own."""
        return _Block(self.counter, ChainMap({}, *self._maps()), 1)

    def _maps(self) -> list:
        return self.memo.maps if isinstance(self.memo, ChainMap) else [self.memo]

    def under(self, mask: str) -> _Block:
        """A block of statements run under ``mask``: it reads this block's values.

        What it computes stays its own: a value computed where only some rows
        count (a branch of a Piecewise) must not be reused where all do. It
        is reused by every later block under the same mask (the same
        decision of the same condition, in another bound): those run
        within this block's masks, so on rows where it was computed, and
        its domain errors were flagged there.
        """
        key = ("under", mask)
        maps = self._maps()
        # only within this function's body: a local function's names are its own
        local = next((m[key] for m in maps[: self.frame] if key in m), None)
        if local is None:
            local = self.memo[key] = {}
        return _Block(self.counter, ChainMap(local, *maps), self.frame + 1)

    def decision(self, prefix: str, call: str) -> str:
        """The name of a mask ``call`` (``iv.live``, ``iv.reach``), computed once where seen."""
        key = ("decision", call)
        if key not in self.memo:
            name = self.fresh(prefix)
            self.lines.append(f"{name} = {call}")
            self.memo[key] = name
        return self.memo[key]

    def fresh(self, prefix: str) -> str:
        self.counter[0] += 1
        return f"_{prefix}{self.counter[0]}"

    def scalar(self, expr: sp.Expr) -> str:
        """A name or literal for a floating-point expression (assigned if composite)."""
        if expr.is_Atom:
            return pycode(expr)
        key = ("float", expr)
        if key not in self.memo:
            name = self.fresh("c")
            self.lines.append(f"{name} = {pycode(expr)}")
            self.memo[key] = name
        return self.memo[key]

    def locations(self, node: object) -> None:
        """Name the common subexpressions of a node's floating-point locations."""
        exprs = [e for e in dict.fromkeys(_floats(node)) if ("float", e) not in self.memo]
        if not exprs:
            return
        symbols = (sp.Symbol(self.fresh("s")) for _ in iter(int, 1))
        replacements, reduced = sp.cse(exprs, symbols=symbols, order="canonical")
        for symbol, value in replacements:
            self.lines.append(f"{symbol.name} = {pycode(value)}")
        for original, short in zip(exprs, reduced, strict=True):
            self.memo[("float", original)] = self.scalar(short)

    def interval(self, node: object) -> tuple[str, str]:
        """Code of the (lo, hi) ends of an IR node, emitting statements as needed."""
        if node in self.memo:
            return self.memo[node]
        if isinstance(node, Point):
            result = self.interval(point_interval(node.expr))
        elif isinstance(node, Float):
            code = self.scalar(node.expr)
            result = (code, code)
        elif isinstance(node, Const):
            result = (repr(node.lo), repr(node.hi))
        elif isinstance(node, Rounded):
            result = self._rounded(node)
        elif isinstance(node, Libm):
            result = self._libm(node)
        elif isinstance(node, Var):
            result = (f"{node.name}_lo", f"{node.name}_hi")
        elif isinstance(node, Pair):
            result = (self.interval(node.lo)[0], self.interval(node.hi)[1])
        elif isinstance(node, Op):
            args = [code for arg in node.args for code in self.interval(arg)]
            args += [repr(c) for c in node.consts]
            if node.name in CONDITIONS:
                name = self.fresh("q")
                result = (f"{name}_c", f"{name}_p")  # (certain, possible)
            else:
                name = self.fresh("t")
                result = (f"{name}_lo", f"{name}_hi")
            self.lines.append(f"{result[0]}, {result[1]} = iv.{node.name}({', '.join(args)})")
        elif isinstance(node, Cases):
            result = self._cases(node)
        elif isinstance(node, Candidates):
            result = self._candidates(node)
        elif isinstance(node, Choice):
            result = self._choice(node)
        elif isinstance(node, Optimize):
            result = self._optimize(node)
        else:
            raise TypeError(f"unknown IR node {node!r}")
        self.memo[node] = result
        return result

    def _masked(self, mask: str, block: _Block) -> None:
        if block.lines:
            self.lines.append(f"with iv.masked({mask}):")
            self.lines += [f"    {line}" for line in block.lines]

    def _cases(self, node: Cases) -> tuple[str, str]:
        """A Piecewise by the box: each branch evaluated where it is reached, or live, only."""
        reach, scope, selected = "True", self, []
        for branch in node.branches:
            # the condition and the boxes, where the branch is reached (no earlier
            # condition certain): that block's values serve the later branches too
            if branch.condition is None:
                certain, possible = "True", "True"
            else:
                certain, possible = scope.interval(branch.condition)
            lives = []
            for piece in branch.pieces:
                ends = []
                for name, region in piece.narrowed:
                    lo, hi = scope.interval(region)
                    if name is not None:
                        scope.lines.append(f"{name}_lo, {name}_hi = {lo}, {hi}")
                        lo, hi = f"{name}_lo", f"{name}_hi"
                    ends += [lo, hi]
                lives.append(scope.decision("l", f"iv.live({', '.join([reach, possible, *ends])})"))
            if scope is not self:
                self._masked(reach, scope)
            for piece, live in zip(branch.pieces, lives, strict=True):
                inner = scope.under(live)
                inner.locations(piece.value)
                lo, hi = inner.interval(piece.value)
                self._masked(live, inner)
                selected += [live, lo, hi]
            if branch.condition is None:
                reach = None
                break
            following = self.decision("r", f"iv.reach({reach}, {certain})")
            reach, scope = following, scope.under(following)
        if reach is not None:
            self.lines.append(f"iv.uncovered({reach})")
        name = self.fresh("t")
        self.lines.append(f"{name}_lo, {name}_hi = iv.select({', '.join(selected)})")
        return f"{name}_lo", f"{name}_hi"

    def _rounded(self, node: Rounded) -> tuple[str, str]:
        # |fl(e) - e| <= gamma_k * |e|_abs; (2k + 4) u also covers the rounding of the
        # magnitude, of the product and of the final +-; 2**-1074 per operation covers
        # underflow. An infinite or NaN value widens to the whole line.
        symbols = (sp.Symbol(self.fresh("s")) for _ in iter(int, 1))
        shared, (expr, magnitude) = sp.cse(
            [node.expr, node.magnitude], symbols=symbols, order="canonical"
        )
        for symbol, value in shared:
            self.lines.append(f"{symbol.name} = {pycode(value)}")
        value = self.scalar(expr)
        error = self.fresh("e")
        factor = (2 * node.ops + 4) * 2.0**-53
        tiny = (node.ops + 2) * 2.0**-1074
        self.lines.append(f"{error} = {factor!r}*({pycode(magnitude)}) + {tiny!r}")
        return self._widened(value, error)

    def _widened(self, value: str, error: str) -> tuple[str, str]:
        name = self.fresh("t")
        self.lines.append(f"{name}_lo, {name}_hi = iv.padded({value}, {error})")
        return f"{name}_lo", f"{name}_hi"

    def _libm(self, node: Libm) -> tuple[str, str]:
        # libm's sin, cos, exp, atan are within a few ulps (glibc: 1-2, numpy SIMD: 4);
        # 2**-48 relative is sixteen ulps, and covers the final +- too.
        value = self.scalar(sp.Function(node.name)(node.arg))
        error = self.fresh("e")
        self.lines.append(f"{error} = {2.0**-48!r}*iv.f.abs({value}) + {4 * 2.0**-1074!r}")
        return self._widened(value, error)

    def _candidates(self, node: Candidates) -> tuple[str, str]:
        ends = [self.interval(entry) for entry in node.entries]
        lo, hi = self.fresh("m"), self.fresh("m")
        self.lines.append(f"{lo}, {hi} = {ends[0][0]}, {ends[0][1]}")
        for entry_lo, entry_hi in ends[1:]:
            self.lines.append(f"{lo}, {hi} = iv.fmin({lo}, {entry_lo}), iv.fmax({hi}, {entry_hi})")
        return lo, hi

    def _choice(self, node: Choice) -> tuple[str, str]:
        return self.choices([node])[0]

    def choices(self, nodes: list) -> list:
        """Forms chosen per box, together: one ``iv.switch`` of local functions.

        All of ``nodes`` take their first variant where every slope of every
        one of them has a sign, else their second (both enclose: the choice
        only saves work). Each variant of the group is rendered in one child
        block (it reads what is computed already, keeps what it computes,
        and shares what the nodes have in common) and becomes ``def
        _v<k>(iv, ...)`` of the names it reads, both taking the same ones in
        the order of first use: on the compiled path each is a function of
        its own, and only the chosen one runs. Returns the (lo, hi) codes of
        ``nodes``, in order (also memoized).
        """
        ends = [code for node in nodes for slope in node.slopes for code in self.interval(slope)]
        index = self.fresh("k")
        self.lines.append(f"{index} = iv.straddles({', '.join(ends)})")
        bodies = []
        for k in range(2):
            inner = self.child()
            returned = []
            for node in nodes:
                inner.locations(node.variants[k])
                returned += inner.interval(node.variants[k])
            bodies.append((self.fresh("v"), inner.lines, ", ".join(returned)))
        params: list = []
        for _, lines, returned in bodies:
            for name in _free_names([*lines, f"return {returned}"]):
                if name not in params:
                    params.append(name)
        signature = ", ".join(["iv", *params])
        for name, lines, returned in bodies:
            self.lines.append(f"def {name}({signature}):")
            self.lines += [f"    {line}" for line in lines]
            self.lines.append(f"    return {returned}")
        functions = ", ".join(name for name, *_ in bodies)
        results = []
        for node in nodes:
            result = self.fresh("t")
            self.memo[node] = (f"{result}_lo", f"{result}_hi")
            results.append(self.memo[node])
        targets = ", ".join(code for pair in results for code in pair)
        call = ", ".join([index, f"({functions})", *params])
        self.lines.append(f"{targets} = iv.switch({call})")
        return results

    def _optimize(self, node: Optimize) -> tuple[str, str]:
        fn = self.fresh("f")
        inner = _Block(self.counter)
        lo, hi = inner.interval(node.body)
        self.lines.append(f"def {fn}(iv, _z_lo, _z_hi):")
        for end in ("lo", "hi"):
            names = ", ".join(f"{n}_{end}" for n in node.names)
            self.lines.append(f"    ({names},) = _z_{end}")
        self.lines += [f"    {line}" for line in inner.lines]
        self.lines.append(f"    return {lo}, {hi}")
        z_lo = ", ".join(f"{n}_lo" for n in node.names)
        z_hi = ", ".join(f"{n}_hi" for n in node.names)
        name = self.fresh("t")
        if node.sense == "min":
            self.lines.append(f"{name}_lo = iv.minimize({fn}, [{z_lo}], [{z_hi}])")
            return f"{name}_lo", "iv.inf"
        self.lines.append(f"{name}_hi = iv.maximize({fn}, [{z_lo}], [{z_hi}])")
        return "(-iv.inf)", f"{name}_hi"


def _choices_of(node: object, seen: set | None = None) -> list:
    """The :class:`Choice` nodes of a bound, in traversal order (not inside one another)."""
    seen = set() if seen is None else seen
    if node in seen:
        return []
    seen.add(node)
    if isinstance(node, Choice):
        return [node]
    if isinstance(node, Op):
        return [c for arg in node.args for c in _choices_of(arg, seen)]
    if isinstance(node, Pair):
        return _choices_of(node.lo, seen) + _choices_of(node.hi, seen)
    if isinstance(node, Candidates):
        return [c for entry in node.entries for c in _choices_of(entry, seen)]
    return []


def _free_names(lines: list) -> list:
    """The names a block of statements reads before (or without) assigning them, in order.

    ``iv`` and the module's ``inf`` are not counted.
    """
    tree = ast.parse("def _block():\n" + "\n".join(f"    {line}" for line in lines))
    names = [n for n in ast.walk(tree) if isinstance(n, ast.Name)]
    stored = {n.id for n in names if isinstance(n.ctx, ast.Store)}
    loaded = sorted(
        (n for n in names if isinstance(n.ctx, ast.Load)), key=lambda n: (n.lineno, n.col_offset)
    )
    free = [n.id for n in loaded if n.id not in stored and n.id not in ("iv", "inf")]
    return list(dict.fromkeys(free))


def _floats(node: object, seen: set | None = None) -> list:
    """The composite floating-point expressions of a node, in traversal order.

    A node met again is not walked again (the IR is a DAG: a centered form's
    centres share their slopes), which leaves the order of first occurrences
    unchanged.
    """
    seen = set() if seen is None else seen
    if node in seen:
        return []
    seen.add(node)
    if isinstance(node, Float):
        return [] if node.expr.is_Atom else [node.expr]
    if isinstance(node, Op):
        return [e for arg in node.args for e in _floats(arg, seen)]
    if isinstance(node, Pair):
        return _floats(node.lo, seen) + _floats(node.hi, seen)
    if isinstance(node, Candidates):
        return [e for entry in node.entries for e in _floats(entry, seen)]
    if isinstance(node, Choice):  # each variant names its own, in its function
        return [e for slope in node.slopes for e in _floats(slope, seen)]
    return []


_INFIX = {
    "add": "+",
    "sub": "-",
    "mul": "*",
    "div": "/",
    "lt": "<",
    "le": "<=",
    "gt": ">",
    "ge": ">=",
    "eq": "==",
    "ne": "!=",
    "logic_and": "and",
    "logic_or": "or",
}


#: A point expression of more nodes is named by its shape in reports, not printed.
FORMULA_NODES = 400


def _point_formula(expr: sp.Expr) -> str | None:
    """A short description of a large point expression; None for a small one."""
    if sum(1 for _ in itertools.islice(sp.preorder_traversal(expr), FORMULA_NODES + 1)) <= (
        FORMULA_NODES
    ):
        return None
    names = ", ".join(sorted(s.name for s in expr.free_symbols))
    return f"({type(expr).__name__} of {len(expr.args)} terms in {names})"


def formula(node: object, end: str) -> str:
    """A reader's formula of one end of a bound: [s] is the interval of s."""
    if isinstance(node, Point | Float):
        large = _point_formula(node.expr)
        if large is not None:
            return large
        text = sp.sstr(node.expr)
        return text if node.expr.is_Atom or node.expr.is_Function else f"({text})"
    if isinstance(node, Const):
        return repr(node.lo)
    if isinstance(node, Var):
        return f"[{node.name}]"
    if isinstance(node, Pair):
        return f"({formula(node.lo, 'lo')} .. {formula(node.hi, 'hi')})"
    if isinstance(node, Op):
        args = [formula(arg, end) for arg in node.args]
        if node.name in _INFIX:
            return f"({args[0]} {_INFIX[node.name]} {args[1]})"
        if node.name == "neg":
            return f"-{args[0]}"
        if node.name == "logic_not":
            return f"not {args[0]}"
        if node.name == "pow_int":
            return f"{args[0]}**{node.consts[0]}"
        return f"{node.name}({', '.join(args + [repr(c) for c in node.consts])})"
    if isinstance(node, Candidates):
        return f"{'min' if end == 'lo' else 'max'} of {len(node.entries)} candidates"
    if isinstance(node, Choice):  # in the strategy "centered": one cell, or the grid
        grid = _strip(formula(node.variants[1], end))
        return f"({grid}, or one cell where every slope has a sign)"
    if isinstance(node, Optimize):
        return f"certified {'min' if end == 'lo' else 'max'} over {', '.join(node.names)}"
    if isinstance(node, Cases):
        cases = []
        for b in node.branches:
            values = " | ".join(_strip(formula(p.value, end)) for p in b.pieces)
            condition = "otherwise" if b.condition is None else f"if {formula(b.condition, end)}"
            cases.append(f"{values} {condition}")
        return f"(hull of the live cases: {'; '.join(cases)})"
    raise TypeError(f"unknown IR node {node!r}")


def _strip(text: str) -> str:
    """Drop the outer parentheses of a formula."""
    return text[1:-1] if text.startswith("(") and text.endswith(")") else text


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
        argument = model.table_arguments[t]
        if argument in model.states and model.rhs[model.states.index(argument)].has(table):
            # Used on its argument's face: the enclosures of its two end values.
            lines.append(
                f'    {t}_at_lo_lo, {t}_at_lo_hi, {t}_at_hi_lo, {t}_at_hi_hi = _tab["{t}.at"]'
            )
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
            _comment(
                lines, f"d{item.state}_{end} = {end} end of {_strip(formula(bound.node, end))}"
            )
            block = _Block(counter, memo)
            if end == "lo":
                # the forms chosen per box of both faces: one switch (they share work)
                group = [c for c in _choices_of(item.lower.node) + _choices_of(item.upper.node)]
                group = [c for c in dict.fromkeys(group) if c not in memo]
                if group:
                    block.choices(group)
            block.locations(bound.node)
            lo, hi = block.interval(bound.node)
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
    _comment(lines, f"{item.target} in {_strip(formula(item.node, 'lo'))}")
    block = _Block(counter)
    block.locations(item.node)
    lo, hi = block.interval(item.node)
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

    The regenerate command in the header names the strategies
    (``--methods``) when ``analysis.methods`` is not the default order.

    Returns
    -------
    (str, str)
        ``"<model name>.py"`` and the module source.
    """
    model = analysis.model
    shown, digest = _display_path(model_path)
    if model_path:
        command = f"cdci-gen generate {shown} --out generated"
        if analysis.methods != ORDER:
            command += f" --methods {','.join(analysis.methods)}"
    elif analysis.methods != ORDER:
        command = f"cdci_gen.generate(model, methods={analysis.methods!r})"
    else:
        command = "cdci_gen.generate()"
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
    derived = {}
    for d in analysis.derived:
        entry = {"reading": d.reading, "target": d.target, "target_index": d.target_index}
        if d.period is not None:
            entry["period"] = d.period
        derived[d.name] = entry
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
