"""Expression trees over confidence intervals and their confidence.

An expression combines inputs ``x1, x2, ...`` with ``&`` (intersection),
``|`` (union, as convex hull) and ``at_least(k, ...)`` (relaxed intersection,
see :mod:`cdci_gen.algebra.kofn`), e.g. ``"((x1 & x2) | x3)"``.

Two confidences for an expression over independent inputs:

* :func:`rule_risk`, the paper's compositional rule: eqs. (9), (10) applied
  operation by operation as if the operands were independent. Exact for
  read-once expressions (every input at most once, as in the paper's search)
  but it counts an input used twice twice: ``x1 | (x1 & x2)`` gets risk
  ``r1 (r1 + r2 - r1 r2)`` although it misses whenever ``x1`` misses.
* :func:`exact_risk`, the probability of the expression's *failure event*
  summed over the ``2^m`` miss patterns of its ``m`` distinct inputs: a leaf
  fails when its input misses the truth, ``a & b`` when either operand fails,
  ``a | b`` when both do, ``at_least(k, ...)`` when fewer than ``k`` operands
  hold. The result holds the truth whenever its failure event does not
  occur, so ``exact_risk`` is a sound risk for any expression.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from cdci_gen.algebra.interval import CI, and_risk, or_risk, trusted_ci
from cdci_gen.algebra.kofn import at_least_risk, relaxed_levels
from cdci_gen.errors import ConfidenceError

_TINY = math.ulp(0.0)

__all__ = [
    "AtLeast",
    "Expr",
    "Leaf",
    "Op",
    "evaluate",
    "exact_risk",
    "failure_patterns",
    "miss_patterns",
    "parse",
    "pattern_probabilities",
    "pattern_probabilities_python",
    "rule_risk",
]


class Expr:
    """Base class of expression nodes; ``str(expr)`` is its canonical text."""

    def inputs(self) -> tuple[int, ...]:
        """Sorted distinct 0-based input indices the expression reads."""
        return tuple(sorted(set(self._leaves())))

    def _leaves(self) -> list[int]:
        raise NotImplementedError


@dataclass(frozen=True)
class Leaf(Expr):
    """Input ``x{index + 1}`` (``index`` is 0-based)."""

    index: int

    def __str__(self) -> str:
        return f"x{self.index + 1}"

    def _leaves(self) -> list[int]:
        return [self.index]


@dataclass(frozen=True)
class Op(Expr):
    """``(left & right)`` (``kind="&"``) or ``(left | right)`` (``kind="|"``)."""

    kind: str
    left: Expr
    right: Expr

    def __str__(self) -> str:
        return f"({self.left} {self.kind} {self.right})"

    def _leaves(self) -> list[int]:
        return self.left._leaves() + self.right._leaves()


@dataclass(frozen=True)
class AtLeast(Expr):
    """``at_least(k, a, b, ...)``: hull of the points covered by ``k`` operands."""

    k: int
    operands: tuple[Expr, ...]

    def __str__(self) -> str:
        return f"at_least({self.k}, {', '.join(map(str, self.operands))})"

    def _leaves(self) -> list[int]:
        return [i for e in self.operands for i in e._leaves()]


_TOKEN = re.compile(r"\s*(?:(x[1-9][0-9]*)|(at_least)|([0-9]+)|([()&|,]))")


def parse(text: str) -> Expr:
    """Parse the text of an expression, as printed by ``str(expr)``.

    Grammar: ``expr := "x"N | "(" expr ("&" | "|") expr ")" |
    "at_least(" K "," expr ("," expr)* ")"``; a top-level binary operation
    may omit its parentheses (``"x1 | x2"``).

    Raises
    ------
    ConfidenceError
        Naming the position of the first character that does not fit.
    """
    tokens: list[tuple[str, str, int]] = []
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            col = len(text) - len(text[pos:].lstrip()) + 1
            raise ConfidenceError(f"expression {text!r}: unexpected text at column {col}")
        kind = ("leaf", "at_least", "int", "punct")[m.lastindex - 1]
        tokens.append((kind, m.group(m.lastindex), m.start(m.lastindex)))
        pos = m.end()
    parser = _Parser(text, tokens)
    expr = parser.binary()
    parser.expect_end()
    return expr


class _Parser:
    def __init__(self, text: str, tokens: list[tuple[str, str, int]]) -> None:
        self.text, self.tokens, self.i = text, tokens, 0

    def fail(self, what: str) -> ConfidenceError:
        col = self.tokens[self.i][2] + 1 if self.i < len(self.tokens) else len(self.text) + 1
        return ConfidenceError(f"expression {self.text!r}: expected {what} at column {col}")

    def peek(self) -> str | None:
        return self.tokens[self.i][1] if self.i < len(self.tokens) else None

    def take(self, value: str) -> None:
        if self.peek() != value:
            raise self.fail(repr(value))
        self.i += 1

    def expect_end(self) -> None:
        if self.i != len(self.tokens):
            raise self.fail("the end")

    def binary(self) -> Expr:
        left = self.atom()
        if self.peek() in ("&", "|"):
            kind = self.tokens[self.i][1]
            self.i += 1
            return Op(kind, left, self.atom())
        return left

    def atom(self) -> Expr:
        if self.i >= len(self.tokens):
            raise self.fail("an operand")
        kind, value, _ = self.tokens[self.i]
        if kind == "leaf":
            self.i += 1
            return Leaf(int(value[1:]) - 1)
        if value == "(":
            self.i += 1
            inner = self.binary()
            self.take(")")
            return inner
        if kind == "at_least":
            self.i += 1
            self.take("(")
            if self.peek() is None or self.tokens[self.i][0] != "int":
                raise self.fail("a level k")
            k = int(self.tokens[self.i][1])
            self.i += 1
            operands = []
            while self.peek() == ",":
                self.i += 1
                operands.append(self.binary())
            self.take(")")
            if not 1 <= k <= len(operands):
                raise ConfidenceError(
                    f"expression {self.text!r}: at_least level {k} is outside 1..{len(operands)}"
                )
            return AtLeast(k, tuple(operands))
        raise self.fail("an operand")


def miss_patterns(m: int) -> np.ndarray:
    """All ``2^m`` miss patterns of ``m`` inputs, shape ``(2^m, m)``, bool.

    Row ``p`` has ``True`` in column ``i`` when bit ``i`` of ``p`` is set,
    meaning input ``i`` misses the truth.
    """
    return ((np.arange(2**m)[:, None] >> np.arange(m)) & 1).astype(bool)


def pattern_probabilities(risks: Sequence[float]) -> np.ndarray:
    """Probability of each miss pattern of independent inputs, shape ``(2^m,)``.

    Row order as in :func:`miss_patterns`; each entry is a product of
    ``r_i`` and ``1 - r_i``, so tiny risks keep their precision. A product
    of positive factors that underflows is kept at the smallest positive
    float (an upper bound of it), never 0.
    """
    r = np.asarray(risks, dtype=float)
    factors = np.where(miss_patterns(len(r)), r, 1.0 - r)
    probs = np.prod(factors, axis=1)
    lost = probs == 0.0
    if lost.any():
        probs[lost & (factors > 0.0).all(axis=1)] = _TINY
    return probs


def pattern_probabilities_python(risks: Sequence[float]) -> list[float]:
    """:func:`pattern_probabilities` in plain Python (faster for a few inputs)."""
    probs = [1.0]
    for r in risks:
        q = 1.0 - r
        probs = [p * q for p in probs] + [p * r for p in probs]
    if 0.0 in probs:
        return pattern_probabilities(risks).tolist()
    return probs


def failure_patterns(expr: Expr, misses: np.ndarray) -> np.ndarray:
    """Whether the failure event of ``expr`` occurs, for each row of ``misses``.

    Parameters
    ----------
    expr : Expr
        The expression; its input ``i`` is column ``i`` of ``misses``.
    misses : numpy.ndarray of bool, shape (P, n)
        Miss patterns of the inputs (e.g. :func:`miss_patterns`).

    Returns
    -------
    numpy.ndarray of bool, shape (P,)
    """
    if isinstance(expr, Leaf):
        return misses[:, expr.index]
    if isinstance(expr, Op):
        a, b = failure_patterns(expr.left, misses), failure_patterns(expr.right, misses)
        return (a | b) if expr.kind == "&" else (a & b)
    if isinstance(expr, AtLeast):
        holding = sum((~failure_patterns(e, misses)).astype(int) for e in expr.operands)
        return holding < expr.k
    raise TypeError(f"not an expression node: {expr!r}")


def exact_risk(expr: Expr, risks: Sequence[float]) -> float:
    """Probability of the failure event of ``expr`` over independent inputs.

    Parameters
    ----------
    expr : Expr
        The expression; an input used several times is counted once.
    risks : sequence of float
        Risk of each input ``x1, x2, ...`` (at least as many as it reads).

    Returns
    -------
    float
        ``sum`` over the ``2^m`` miss patterns of its ``m`` distinct inputs
        of the pattern's probability where the failure event occurs.
    """
    used = expr.inputs()
    _check_risks(used, risks)
    return _exact_risk(expr, tuple(float(risks[i]) for i in used))


@lru_cache(maxsize=1024)
def _exact_risk(expr: Expr, used_risks: tuple[float, ...]) -> float:
    local = _reindex(expr, {i: c for c, i in enumerate(expr.inputs())})
    probs = pattern_probabilities(used_risks)
    return math.fsum(probs[failure_patterns(local, miss_patterns(len(used_risks)))].tolist())


def rule_risk(expr: Expr, risks: Sequence[float]) -> float:
    """The paper's compositional risk: eqs. (9), (10) node by node.

    ``at_least`` nodes use the Poisson-binomial tail of their operands'
    risks. Equal to :func:`exact_risk` for read-once expressions; lower
    (an overclaim) when an input is used twice.
    """
    _check_risks(expr.inputs(), risks)
    return _rule(expr, risks)


def _rule(expr: Expr, risks: Sequence[float]) -> float:
    if isinstance(expr, Leaf):
        return float(risks[expr.index])
    if isinstance(expr, Op):
        a, b = _rule(expr.left, risks), _rule(expr.right, risks)
        return and_risk(a, b) if expr.kind == "&" else or_risk(a, b)
    return at_least_risk([_rule(e, risks) for e in expr.operands], expr.k)


def evaluate(expr: Expr, intervals: Sequence[CI], *, risk: str = "exact") -> CI:
    """The interval an expression denotes, with its risk.

    Parameters
    ----------
    expr : Expr
        The expression over ``x1 = intervals[0]``, ...
    intervals : sequence of CI
        Independent, non-empty input intervals.
    risk : {"exact", "rule"}
        :func:`exact_risk` (sound for any expression) or :func:`rule_risk`
        (the paper's, sound for read-once expressions only).

    Returns
    -------
    CI
        ``&`` intersects, ``|`` takes the hull, ``at_least`` the relaxed
        intersection, with set semantics for an empty step (an empty set
        intersects to empty, a union or relaxed intersection ignores it);
        :meth:`CI.empty` when the result is empty. It holds the truth
        whenever the failure event does not occur.
    """
    if risk not in ("exact", "rule"):
        raise ConfidenceError(f"evaluate: risk={risk!r} is neither 'exact' nor 'rule'")
    risks = [iv.risk for iv in intervals]
    r = exact_risk(expr, risks) if risk == "exact" else rule_risk(expr, risks)
    hull = _bounds(expr, intervals)
    return CI.empty(r) if hull is None else trusted_ci(hull[0], hull[1], r)


def _bounds(expr: Expr, intervals: Sequence[CI]) -> tuple[float, float] | None:
    if isinstance(expr, Leaf):
        iv = intervals[expr.index]
        return None if iv.is_empty else (iv.lower, iv.upper)
    if isinstance(expr, Op):
        a, b = _bounds(expr.left, intervals), _bounds(expr.right, intervals)
        if expr.kind == "|":
            if a is None or b is None:
                return b if a is None else a
            return (min(a[0], b[0]), max(a[1], b[1]))
        if a is None or b is None:
            return None
        lo, hi = max(a[0], b[0]), min(a[1], b[1])
        return None if lo > hi else (lo, hi)
    parts = [p for p in (_bounds(e, intervals) for e in expr.operands) if p is not None]
    if len(parts) < expr.k:
        return None
    return relaxed_levels([p[0] for p in parts], [p[1] for p in parts])[expr.k - 1]


def _reindex(expr: Expr, column: dict[int, int]) -> Expr:
    if isinstance(expr, Leaf):
        return Leaf(column[expr.index])
    if isinstance(expr, Op):
        return Op(expr.kind, _reindex(expr.left, column), _reindex(expr.right, column))
    return AtLeast(expr.k, tuple(_reindex(e, column) for e in expr.operands))


def _check_risks(used: tuple[int, ...], risks: Sequence[float]) -> None:
    if used and used[-1] >= len(risks):
        raise ConfidenceError(
            f"expression reads x{used[-1] + 1} but only {len(risks)} inputs are given"
        )
