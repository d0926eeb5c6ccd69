"""The bound IR: small trees of interval operations, printed by ``emit``.

Every node denotes an interval ``(lo, hi)`` computed from the box:

- :class:`Point` -- a point expression (sympy, over :class:`End` symbols such
  as ``v_lo``), as the degenerate interval ``(e, e)``;
- :class:`Var` -- the interval of a varying quantity, ``(name_lo, name_hi)``
  (a state, input, parameter, reading, or a table's range);
- :class:`Op` -- ``iv.<name>(a_lo, a_hi, b_lo, b_hi, *consts)``;
- :class:`Pair` -- the lower end of one node and the upper end of another
  (the two sides of a monotone elimination);
- :class:`Float` / :class:`Const` -- an exact float (an end, a location)
  and a constant enclosed by two floats;
- :class:`Candidates` -- the min of the lower ends and the max of the upper
  ends of finitely many intervals (analytic candidates: vertices, ends,
  small intervals around critical points);
- :class:`Optimize` -- a certified bound by run-time branch-and-bound of a
  natural interval extension over the box of some varying symbols;
- :class:`Choice` -- one of two forms chosen per box at run time: the first
  where every one of some intervals (slopes) has a sign, else the second;
  only the chosen one runs on the compiled path;
- :class:`Cases` -- a Piecewise decided by the box: the hull of the
  values of the :class:`Branch` es whose condition may hold (interval
  logic), each evaluated where it is live only, over the boxes
  (:class:`Piece`) covering its region.

A *condition* node is an :class:`Op` of :data:`CONDITIONS`; it denotes the
pair ``(certain, possible)`` of point booleans instead of an interval.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import sympy as sp


class End(sp.Symbol):
    """A point symbol of the generated code: an interval end, ``v_lo`` or ``r_at_hi``.

    A subclass, so that it never equals a user's symbol of the same name.
    """


class TableValue(sp.Symbol):
    """The value of a table as a varying quantity, its interval being the table's range."""


class _Interned(type):
    """Hash-consing of the IR: building a node equal to a live one returns that one.

    Children are built (and interned) before their parents, so a node's
    fields compare by identity and hashing never walks a tree (a sum of
    10 000 terms); equal nodes being one object, every walk that memoizes
    by node visits a shared subexpression once (the IR is a DAG, not a
    tree). The table holds nodes weakly: it never keeps one alive.
    """

    def __call__(cls, *args, **kwargs):
        node = super().__call__(*args, **kwargs)
        key = (cls, _key(tuple(getattr(node, name) for name in cls.__dataclass_fields__)))
        found = _TABLE.get(key)
        if found is not None:
            return found
        _TABLE[key] = node
        return node


def _key(value: object) -> object:
    """A field as an interning key: floats by their repr (-0.0 is not 0.0), tuples deeply."""
    if isinstance(value, float):
        return (float, repr(value))
    if isinstance(value, tuple):
        return tuple(_key(item) for item in value)
    return value


_TABLE: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


class _Node(metaclass=_Interned):
    """Base of the IR nodes: each hashes once, at construction, from its fields' hashes."""

    def __post_init__(self) -> None:
        _cached_hash(self)


@dataclass(frozen=True)
class Point(_Node):
    expr: sp.Expr


@dataclass(frozen=True)
class Float(_Node):
    """A point expression evaluated in plain floating point, as ``(e, e)``.

    Used for exact end values (``v_lo``) and for *locations* (a point of the
    box where a candidate is evaluated), never for a value that must be
    enclosed.
    """

    expr: sp.Expr


@dataclass(frozen=True)
class Const(_Node):
    """A constant enclosed by two floats (``pi`` as the floats around it)."""

    lo: float
    hi: float


@dataclass(frozen=True)
class Rounded(_Node):
    """A polynomial point expression computed in floating point, widened rigorously.

    The interval is ``expr -+ (factor * magnitude + tiny)``, where
    ``magnitude`` is the same polynomial over the absolute values of its
    leaves and coefficients: the standard a-priori bound on the rounding
    error of an expression of at most ``ops`` operations on any path
    (Higham, Accuracy and Stability of Numerical Algorithms, sec. 3.1).
    """

    expr: sp.Expr
    magnitude: sp.Expr
    ops: int


@dataclass(frozen=True)
class Libm(_Node):
    """A total elementary function of an exact end, from libm, widened by its accuracy."""

    name: str
    arg: sp.Expr


@dataclass(frozen=True)
class Var(_Node):
    name: str


@dataclass(frozen=True)
class Op(_Node):
    name: str
    args: tuple
    consts: tuple = ()


@dataclass(frozen=True)
class Pair(_Node):
    lo: object
    hi: object


@dataclass(frozen=True)
class Candidates(_Node):
    """The min of the lower ends and the max of the upper ends of ``entries``."""

    entries: tuple


@dataclass(frozen=True)
class Optimize(_Node):
    """``iv.minimize`` (sense "min") or ``iv.maximize`` ("max") of ``body`` over ``names``.

    As an interval it is ``(certified min, +inf)`` or ``(-inf, certified max)``:
    only its own end is meant to be used.
    """

    names: tuple
    body: object
    sense: str


@dataclass(frozen=True)
class Choice(_Node):
    """``variants[0]`` where every interval of ``slopes`` has a sign on the box, else the other.

    Rendered as ``iv.switch(iv.straddles(<slopes' ends>), (v0, v1), ...)``:
    each variant a local function of the values it reads, so that the
    compiled path runs only the chosen one (a CasADi conditional). Every
    variant must be an enclosure on every box; the choice only saves work.
    """

    slopes: tuple
    variants: tuple


#: Interval comparisons and their logic: Ops denoting (certain, possible).
CONDITIONS = frozenset({"lt", "le", "gt", "ge", "eq", "ne", "logic_and", "logic_or", "logic_not"})


@dataclass(frozen=True)
class Piece(_Node):
    """A branch's value over one box of its region.

    ``narrowed`` holds ``(name, node)`` pairs: the box of a varying
    quantity met with the relations of the region (possibly empty, lo >
    hi), named ``name`` in generated code when ``name`` is not None
    (``value`` then reads it as ``Var(name)`` and ``name_lo``/``name_hi``
    ends), else used in ``value`` as a node. The piece is live where its
    branch may be taken and every narrowed box is non-empty.
    """

    narrowed: tuple
    value: object


@dataclass(frozen=True)
class Branch(_Node):
    """One branch of a :class:`Cases`: a condition node (None for True) and its pieces."""

    condition: object
    pieces: tuple


@dataclass(frozen=True)
class Cases(_Node):
    """A Piecewise over the box: the hull of its live branches (first-match semantics).

    Branch ``i`` is reached where no earlier condition is certain; every
    node of a branch (condition, narrowed boxes) is evaluated where it is
    reached only, a piece's value where the piece is live only. Where the last condition is
    not ``None`` and no condition is certain, the Piecewise may be
    undefined: an error.
    """

    branches: tuple


Node = (
    Point | Float | Const | Rounded | Libm | Var | Op | Pair | Candidates | Optimize | Cases
    | Choice
)


def _cached_hash(node: object) -> int:
    found = node.__dict__.get("_hash")
    if found is None:
        fields = tuple(getattr(node, name) for name in node.__dataclass_fields__)
        found = hash((type(node).__name__, fields))
        object.__setattr__(node, "_hash", found)
    return found


def _equal(node: object, other: object) -> bool:
    if node is other:
        return True
    if type(other) is not type(node) or hash(node) != hash(other):
        return False
    return all(
        getattr(node, name) == getattr(other, name) for name in node.__dataclass_fields__
    )


for _cls in _Node.__subclasses__():
    _cls.__hash__ = _cached_hash
    _cls.__eq__ = _equal


def balanced(op: str, nodes: list) -> object:
    """``nodes`` combined by the binary operation ``op`` as a balanced tree.

    A depth of log2(n), not n: every walk of the IR (hashing, rendering,
    reports) stays far below Python's recursion limit for a sum of any
    length, and the rounding errors of a long sum grow with log n.
    """
    level = list(nodes)
    while len(level) > 1:
        pairs = [Op(op, (level[k], level[k + 1])) for k in range(0, len(level) - 1, 2)]
        level = pairs + ([level[-1]] if len(level) % 2 else [])
    return level[0]


def uses_optimize(node: object, seen: set | None = None) -> bool:
    """Whether a node needs the run-time branch-and-bound (not compilable).

    Each shared node is walked once (the IR is a DAG).
    """
    seen = set() if seen is None else seen
    if node in seen:
        return False
    seen.add(node)
    if isinstance(node, Optimize):
        return True
    if isinstance(node, Op):
        return any(uses_optimize(arg, seen) for arg in node.args)
    if isinstance(node, Pair):
        return uses_optimize(node.lo, seen) or uses_optimize(node.hi, seen)
    if isinstance(node, Candidates):
        return any(uses_optimize(entry, seen) for entry in node.entries)
    if isinstance(node, Cases):
        return any(uses_optimize(part, seen) for part in _parts(node))
    if isinstance(node, Choice):
        return any(uses_optimize(part, seen) for part in node.slopes + node.variants)
    return False


def _parts(node: Cases) -> list:
    """Every node of a Cases: conditions, narrowed boxes, values."""
    parts = []
    for branch in node.branches:
        parts.append(branch.condition)
        for piece in branch.pieces:
            parts += [n for _, n in piece.narrowed] + [piece.value]
    return parts


def map_cases(node: Cases, fn) -> Cases:
    """``node`` with ``fn`` applied to each of its nodes (conditions, boxes, values)."""
    return Cases(
        tuple(
            Branch(
                fn(b.condition),
                tuple(
                    Piece(tuple((name, fn(n)) for name, n in p.narrowed), fn(p.value))
                    for p in b.pieces
                ),
            )
            for b in node.branches
        )
    )


#: asin and acos evaluated on their argument's overlap with [-1, 1] (runtime ops).
CLIPPED = {"asin": "asin_clipped", "acos": "acos_clipped"}


def clip_unit_inverses(node: object) -> object:
    """``node`` with every ``asin``/``acos`` operation made its clipped form.

    Sound for a derived inverse only: there the true argument lies in
    [-1, 1] (a real target state produced the reading), so the range over
    the argument's overlap with [-1, 1] encloses the true value. A model's
    rhs keeps the plain operations, which raise where the argument leaves
    [-1, 1].
    """
    if isinstance(node, Op):
        args = tuple(clip_unit_inverses(arg) for arg in node.args)
        return Op(CLIPPED.get(node.name, node.name), args, node.consts)
    if isinstance(node, Pair):
        return Pair(clip_unit_inverses(node.lo), clip_unit_inverses(node.hi))
    if isinstance(node, Candidates):
        return Candidates(tuple(clip_unit_inverses(entry) for entry in node.entries))
    if isinstance(node, Optimize):
        return Optimize(node.names, clip_unit_inverses(node.body), node.sense)
    if isinstance(node, Cases):
        return map_cases(node, clip_unit_inverses)
    if isinstance(node, Choice):
        return _map_choice(node, clip_unit_inverses)
    return node


def _map_choice(node: Choice, fn) -> Choice:
    slopes = tuple(fn(s) for s in node.slopes)
    return Choice(slopes, tuple(fn(v) for v in node.variants))


def substitute(node: object, name: str, replacement: object) -> object:
    """``node`` with every ``Var(name)`` replaced."""
    if isinstance(node, Var):
        return replacement if node.name == name else node
    if isinstance(node, Op):
        args = tuple(substitute(arg, name, replacement) for arg in node.args)
        return Op(node.name, args, node.consts)
    if isinstance(node, Pair):
        return Pair(substitute(node.lo, name, replacement), substitute(node.hi, name, replacement))
    if isinstance(node, Cases):
        return map_cases(node, lambda part: substitute(part, name, replacement))
    if isinstance(node, Choice):
        return _map_choice(node, lambda part: substitute(part, name, replacement))
    return node
