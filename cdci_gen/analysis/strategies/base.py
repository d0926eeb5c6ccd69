"""The base of the bound-derivation strategies: what a strategy gets and returns.

A strategy (a :class:`Strategy` subclass, one module per strategy in this
package, registered in :mod:`cdci_gen.analysis.strategies.registry`)
bounds an expression over a box of *varying* symbols, the others being
fixed :class:`~cdci_gen.analysis.ir.End` points. The contract for a
strategy (like scipy's ``OdeSolver``):

1. ``name`` is its registry key (whether a result is the exact range is
   said per bound, :attr:`Bound.exact_lo`, :attr:`Bound.exact_hi`);
2. ``bound(expr, ctx)`` returns ``None`` or a sound :class:`Bound`: for every
   value of the varying symbols in their intervals, ``expr`` lies between
   the lower end of ``Bound.lo`` and the upper end of ``Bound.hi``;
3. sub-expressions are bounded through ``ctx.derive`` (the whole registry
   again), never by calling another strategy directly.

Superlinear symbolic steps (rewrites, derivatives, sign proofs, solveset)
are capped deterministically (:mod:`cdci_gen.analysis.budget`): a step over
its cap is skipped, the strategy falls back, and ``ctx.budget`` records a
report line saying which cap fired.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import sympy as sp

from cdci_gen.analysis.budget import Budget
from cdci_gen.analysis.extension import Extension, point_exact
from cdci_gen.analysis.ir import Pair, Point, Var
from cdci_gen.errors import GenerationError
from cdci_gen.profiling import timed


@dataclass(frozen=True)
class Bound:
    """Bounds of an expression: the lower end of ``lo``, the upper end of ``hi``."""

    lo: object
    hi: object
    exact_lo: bool
    exact_hi: bool
    notes_lo: tuple = ()
    notes_hi: tuple = ()

    @property
    def node(self) -> object:
        """The bound as one interval node."""
        return self.lo if self.lo == self.hi else Pair(self.lo, self.hi)

    @property
    def exact(self) -> bool:
        return self.exact_lo and self.exact_hi


def point_bound(expr: sp.Expr) -> Bound:
    """The bound of an expression of fixed symbols only: itself, as a point."""
    # a point Piecewise is decided on its point (the hull of branches where undecided)
    exact = point_exact(expr)
    return Bound(Point(expr), Point(expr), exact, exact)


@dataclass
class Context:
    """What the strategies know: the varying symbols, their names and the proof box.

    ``varying`` maps each varying symbol to its name in generated code;
    ``ends`` maps it to its two :class:`End` symbols; ``box`` holds the
    declared domain of every symbol (varying or end) for sign proofs;
    ``budget`` the caps met and the work spent on this problem; ``growing``
    the varying symbols whose intervals grow along a trajectory (states and
    inputs, not parameters), which a rewrite should hold fewest times.
    """

    varying: dict
    ends: dict
    box: dict
    order: tuple = field(default=())
    methods: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)
    budget: Budget = field(default_factory=Budget)
    growing: frozenset = field(default=frozenset())
    symbols_memo: dict = field(default_factory=dict)
    """Sub-expression -> its varying symbols; shared by contexts varying the same symbols."""
    side: str | None = None
    """The end the caller of the current :meth:`derive` reads ("lo", "hi"), None for both."""

    def label(self, symbol: sp.Symbol) -> str:
        """How the report names a varying symbol (a table value as ``r(p)``)."""
        return self.labels.get(symbol, self.varying[symbol])

    def derive(self, expr: sp.Expr, skip: tuple = (), side: str | None = None) -> Bound:
        """Bound ``expr`` with the first strategy (in ``order``) that applies.

        ``side`` ("lo" or "hi"): the caller reads only that end of the result
        (a face problem's), so a strategy may spend no work on the other end,
        which is then the natural enclosure (still sound, never emitted);
        None (the default, every nested derivation): both ends.
        """
        outer, self.side = self.side, side
        try:
            for name in self.order:
                if name in skip:
                    continue
                with timed(f"strategy {name}"):
                    result = self.methods[name].bound(expr, self)
                if result is not None:
                    return result
        finally:
            self.side = outer
        tried = ", ".join(n for n in self.order if n not in skip)
        raise GenerationError(
            f"no strategy of ({tried}) bounds {expr}; 'enclosure' is the sound last resort"
        )

    def free(self, expr: sp.Expr) -> list:
        """The varying symbols of ``expr``, sorted by name (reproducible order)."""
        return sorted(self.varying_in(expr), key=lambda s: s.name)

    def varying_in(self, expr: sp.Basic) -> frozenset:
        """The varying symbols of ``expr``, each shared sub-expression walked once.

        ``expr.free_symbols`` walks the tree again at every call: asked of
        every node of a rate (the natural extension asks whether each is
        fixed), it was quadratic in the rate's size.
        """
        memo = self.symbols_memo
        found = memo.get(expr)
        if found is None:
            if expr.args and _unions_its_arguments(type(expr)):
                found = frozenset().union(*(self.varying_in(arg) for arg in expr.args))
            else:
                found = frozenset(s for s in expr.free_symbols if s in self.varying)
            memo[expr] = found
        return found


@functools.cache
def _unions_its_arguments(cls: type) -> bool:
    """Whether ``cls``'s free symbols are the union of its arguments' (``Basic``'s, not overridden).

    Read from the class dictionaries: a function class's own ``free_symbols``
    (its metaclass's) hides the one its instances use.
    """
    owner = next(c for c in cls.__mro__ if "free_symbols" in c.__dict__)
    return owner is sp.Basic


def occurrences(expr: sp.Expr, ctx: Context) -> dict:
    """How often each varying symbol occurs in ``expr`` (its tree, not its DAG)."""
    counts: dict = {}
    for node in sp.preorder_traversal(expr):
        if node in ctx.varying:
            counts[node] = counts.get(node, 0) + 1
    return counts


def nonsmooth(expr: sp.Expr, ctx: Context) -> set:
    """Varying symbols in a Piecewise condition: where ``expr`` may jump.

    Derivatives (sign proofs, affinity, critical points) say nothing across
    a jump, so these symbols are left to the interval extension.
    """
    found: set = set()
    for piecewise in expr.atoms(sp.Piecewise):
        for _, cond in piecewise.args:
            found |= {s for s in cond.free_symbols if s in ctx.varying}
    return found


class _RealCopy(sp.Symbol):
    """A real symbol standing for a model quantity while differentiating."""


@dataclass(frozen=True)
class Realized:
    """``expr`` over real copies of its symbols, for differentiation.

    Every model quantity is real; telling sympy so keeps derivatives of
    ``Abs`` as ``sign(u) u'`` instead of expressions in ``re`` and ``im``
    that grow with each differentiation (and cost seconds to build).
    ``copy`` maps a symbol to its real copy, ``back`` the other way.
    """

    expr: sp.Expr
    copy: dict
    back: dict

    @classmethod
    def of(cls, expr: sp.Expr) -> Realized:
        copy = {s: _RealCopy(f"{type(s).__name__}.{s.name}", real=True) for s in expr.free_symbols}
        return cls(expr.xreplace(copy), copy, {c: s for s, c in copy.items()})

    def diff(self, symbol: sp.Symbol, n: int = 1) -> sp.Expr:
        """The n-th partial derivative in ``symbol``, over the real copies."""
        with timed("derivatives"):
            return sp.diff(self.expr, self.copy[symbol], n)


def _sign_text(sign: int) -> str:
    return {1: ">= 0", -1: "<= 0"}[sign]


class Strategy:
    """Base class of the strategies; see the module docstring for the contract."""

    name = ""

    def bound(self, expr: sp.Expr, ctx: Context) -> Bound | None:
        raise NotImplementedError


def natural(expr: sp.Expr, ctx: Context) -> tuple[object, bool]:
    """The natural interval extension of ``expr`` over the context's varying symbols.

    Returns the IR and whether it is exact provided each varying symbol
    occurs once (False where a Piecewise region is not box-shaped, so that
    a branch is bounded over more than its region).

    Raises
    ------
    GenerationError
        For a function the runtime has no interval operation for.
    """
    return Extension(
        fixed=lambda e: not ctx.free(e),
        leaf=lambda s: Var(ctx.varying[s]),
        point=Point,
        narrow=True,
    )(expr)
