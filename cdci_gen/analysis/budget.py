"""Deterministic caps on the symbolic work of the analysis.

sympy's rewrites (``expand``, ``factor``, ``together``, ``cancel``,
``apart``), differentiation, exact-arithmetic sign proofs and ``solveset``
are superlinear in the size of their input, some exponential: on a
multi-body car model they never return. Every such step is therefore
guarded by a **size cap** on its input (in operations, ``sympy.count_ops``)
and, for expansions, on a prediction of its output; and every face problem
(one state, one side) gets an **allowance** of work units, spent by the
differentiations and sign proofs (one unit per operation of the expression
handled), and the whole model an allowance linear in its size
(:class:`Allowance`, ``MODEL_UNITS_PER_OP``) on which every face problem and
the centered forms draw. A step over a cap or beyond an allowance is not attempted: the
strategy skips it, or does not apply, and the next strategy in the order of
preference bounds the expression (the natural interval enclosure is always
there). Soundness is never at stake, only tightness.

The caps are counts, not a clock: what is attempted depends on the model
only, so generated output stays byte-reproducible and generation time
grows about linearly with the model's size. Each cap that fires leaves a
line in the derivation report (``budget: ...``), in the order in which it
fired.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp

#: Largest expression (operations) given to expand / factor / together / cancel / apart.
REWRITE_OPS = 60
#: Largest sum whose common factors are taken out (``factor_terms``, about linear).
FACTOR_TERMS_OPS = 2000
#: Largest sum (terms) whose shared factors are taken out as written
#: (:mod:`cdci_gen.analysis.factor`: quadratic in the terms of one sum).
FACTOR_SUM_TERMS = 64
#: Largest rewritten form kept (operations); a bigger one cannot be a cheaper bound.
REWRITE_RESULT_OPS = 240
#: Largest predicted number of terms of an expansion (see :func:`expanded_terms`).
EXPAND_TERMS = 256
#: Largest product of the branch counts of the Piecewise in an expression that
#: is folded (``piecewise_fold`` is exponential in it; a fold of more than
#: ``PiecewiseByBox.max_branches`` = 8 branches is not used anyway).
FOLD_COMBINATIONS = 32
#: Largest predicted expansion (terms) whose common factors are collected
#: (:mod:`cdci_gen.analysis.collect`, about linear in the terms).
COLLECT_TERMS = 4096
#: Smallest share of the occurrences of varying symbols that a collected form
#: must save to be used (it is met with the natural extension: a second enclosure).
COLLECT_GAIN = 0.25
#: Largest expression whose partial derivatives are taken for sign proofs.
DIFF_OPS = 800
#: Largest derivative whose sign is proved (exact arithmetic, :mod:`.signs`).
SIGN_OPS = 400
#: Largest expression given to analytic candidates (second derivatives, expansions).
ANALYTIC_OPS = 120
#: Largest derivative (operations) handed to ``solveset``.
SOLVE_OPS = 40
#: Work units per face problem: operations of expressions differentiated or sign-proved.
ALLOWANCE = 2000
#: Work units of the whole model per operation of its rates (tree count): every
#: face problem draws on it too, and so do the centered forms' derivatives, so
#: that the symbolic work of a model is at most linear in its size. Once it is
#: spent, the remaining steps are not attempted and the rates they serve go to
#: the next strategy (at worst the natural enclosure), each saying so.
MODEL_UNITS_PER_OP = 1000


#: Results of :func:`ops` by expression (a pure function, asked of the same
#: expressions by every strategy and cap); emptied when full.
_OPS: dict = {}
_OPS_SIZE = 50_000


def ops(expr: sp.Expr) -> int:
    """The size of ``expr`` in operations: ``sympy.count_ops(expr)``, counted over its DAG.

    :func:`counted` gives ``count_ops``'s number (its tree count) with each
    distinct subexpression visited once; results are kept by expression.
    """
    found = _OPS.get(expr)
    if found is None:
        if len(_OPS) >= _OPS_SIZE:
            _OPS.clear()
        expr = sp.sympify(expr)
        try:
            plain = isinstance(expr, sp.Expr) and not expr.is_Relational
            found = counted(expr, {}) if plain else int(sp.count_ops(expr))
        except RecursionError:
            found = int(sp.count_ops(expr))
        _OPS[expr] = found
    return found


def counted(a: sp.Basic, memo: dict) -> int:
    """``sympy.count_ops(a)`` (sympy 1.12's rules, ``visual=False``), each node counted once.

    count_ops pops items off a stack, each adding operations of its own and
    pushing others (its arguments, a negated term, a numerator and
    denominator): the total is the sum over items of their own operations,
    which this computes per item and memoizes in ``memo``, so a subexpression
    shared in the DAG is walked once (the tree walk was a sixth of a
    multi-wheel model's generation). Relational and Boolean expressions
    are counted by ``count_ops`` itself (:func:`ops`).
    """
    found = memo.get(a)
    if found is not None:
        return found
    own, pushed = _own_ops(a)
    found = memo[a] = own + sum(counted(p, memo) for p in pushed)
    return found


def _leads_negative(a: sp.Expr) -> bool:
    """Whether a term's leading number is negative (``-3*pi``, ``-oo``; a negative
    symbol's is 1): what ``count_ops`` asks of a product and of a sum's terms."""
    return bool(a.as_coeff_Mul()[0].is_extended_negative)


def _own_ops(a: sp.Basic) -> tuple[int, list]:
    """The operations ``count_ops`` charges to item ``a`` itself, and the items it pushes."""
    from sympy.core.operations import LatticeOp
    from sympy.simplify.radsimp import fraction

    own, pushed = 0, []
    if a.is_Rational:
        if a is not sp.S.One:
            own += (a.p < 0) + (a.q != 1)
            return own, pushed
    elif a.is_Mul:
        if _leads_negative(a):
            own += 1
            a = a.as_two_terms()[1] if a.args[0] is sp.S.NegativeOne else -a
        n, d = fraction(a)
        if n.is_Integer:
            own += 1 + bool(n < 0)
            return own, [d]
        if d is not sp.S.One:
            if not d.is_Integer:
                pushed.append(d)
            return own + 1, [*pushed, n]
    elif a.is_Add:
        terms = list(a.args)
        negs = 0
        for i, term in enumerate(terms):
            if _leads_negative(term):
                negs += 1
                pushed.append(-term)
            else:
                pushed.append(term)
            own += i > 0
        if negs == len(terms):
            own += 1
        return own, pushed
    if a.is_Pow and a.exp is sp.S.NegativeOne:
        return own + 1, [a.base]
    if a == sp.S.Exp1:
        return own + 1, pushed
    if a.is_Pow and a.base == sp.S.Exp1:
        return own + 1, [a.exp]
    if a.is_Mul or isinstance(a, LatticeOp):
        own += len(a.args) - 1
    elif a.args and (
        a.is_Pow or a.is_Function or isinstance(a, sp.Derivative | sp.Integral | sp.Sum)
    ):
        own += 1
    if not a.is_Symbol:
        pushed.extend(a.args)
    return own, pushed


def expanded_terms(expr: sp.Expr) -> int:
    """An upper bound on the terms ``sympy.expand`` produces, counted over the whole tree.

    Sums add, products multiply, a positive integer power (a + b + ...)**n of
    k terms gives at most C(n + k - 1, k - 1); arguments of functions and of
    other powers are expanded too (``deep``) and are added.
    """
    if expr.is_Add:
        return sum(expanded_terms(arg) for arg in expr.args)
    if expr.is_Mul:
        product = 1
        for arg in expr.args:
            product *= expanded_terms(arg)
        return product
    if expr.is_Pow:
        base = expanded_terms(expr.base)
        exponent = expr.exp
        if exponent.is_Integer and int(exponent) > 0:
            n = int(exponent)
            return math.comb(n + base - 1, base - 1) if base > 1 else 1
        return 1 + base + expanded_terms(exponent)
    if expr.args:
        return 1 + sum(expanded_terms(arg) for arg in expr.args)
    return 1


@dataclass
class Allowance:
    """The work units of a whole model: ``total``, of which ``spent`` are used."""

    total: int
    spent: int = 0

    @classmethod
    def of(cls, size: int, faces: int) -> Allowance:
        """The allowance of a model whose rates hold ``size`` operations, over ``faces`` problems.

        ``MODEL_UNITS_PER_OP`` per operation, and at least ``ALLOWANCE`` per face problem.
        """
        return cls(max(MODEL_UNITS_PER_OP * size, ALLOWANCE * faces))


@dataclass
class Budget:
    """The caps met and the work spent while bounding one face problem.

    ``notes`` are report lines, one per cap that fired (deduplicated, in
    order); ``spent`` counts work units against ``allowance``, and against
    ``model`` (the whole model's, shared by its face problems) when given.
    """

    allowance: int = ALLOWANCE
    spent: int = 0
    notes: list = field(default_factory=list)
    model: Allowance | None = None

    def note(self, text: str) -> None:
        line = f"budget: {text}"
        if line not in self.notes:
            self.notes.append(line)

    def within(self, what: str, size: int, cap: int) -> bool:
        """Whether a step on an input of ``size`` ops is under ``cap``; notes it if not."""
        if size <= cap:
            return True
        self.note(f"{what} not attempted ({size} ops > cap {cap})")
        return False

    def spend(self, what: str, units: int) -> bool:
        """Charge ``units`` of work; False (noted) once the allowance would be exceeded."""
        if self.spent + units > self.allowance:
            self.note(f"{what} not attempted (allowance of {self.allowance} units spent)")
            return False
        if not self.draw(what, units):
            return False
        self.spent += units
        return True

    def draw(self, what: str, units: int) -> bool:
        """Charge ``units`` to the model's allowance only; False (noted) once it is spent."""
        if self.model is None:
            return True
        if self.model.spent + units > self.model.total:
            self.note(
                f"{what} not attempted (the model's allowance of {self.model.total} units, "
                f"{MODEL_UNITS_PER_OP} per operation, spent)"
            )
            return False
        self.model.spent += units
        return True
