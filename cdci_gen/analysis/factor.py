"""Common factors taken out of sums as written: a rewrite that never widens the natural extension.

The natural interval extension of ``K x + K y`` multiplies ``K``'s interval
into each term; that of ``K (x + y)`` once. For intervals multiplication
is associative and commutative and *subdistributive*, X (Y + Z) ⊆ XY + XZ
(Moore, Kearfott & Cloud, *Introduction to Interval Analysis*, SIAM 2009,
sec. 5.3), so taking a factor out of the terms that hold it never widens
the enclosure and saves one product per term: CommonRoad's single-track yaw
rate ``vehicle_dynamics_st`` writes mu m / (I_z (a + b)) into each of its
three terms (docs/architecture.md, "Common factors taken out").

:func:`factored` rewrites every sum of an expression, innermost first:
greedily, the factor (a base with its exponent, exactly as written) held
by the most terms is chosen, ties broken by size and then sympy's
canonical order; the terms holding it are grouped, every factor they all
hold is taken out, and the group becomes one term of the sum; repeated
until no factor is held by two terms. Only whole factors are taken out,
never a power split (x out of x**2: X X is wider than X**2 when X holds
0), nor a number (sympy distributes a number over a sum again), and
nothing is expanded: each step is an identity of expressions whose
natural extension is at most as wide (up to rounding), over the same
domain. Piecewise conditions are left as written (their decisions are
unchanged), their values are rewritten.

Deterministic (sympy's canonical order breaks every tie) and budgeted: a
sum of more than :data:`~cdci_gen.analysis.budget.FACTOR_SUM_TERMS` terms
is left as it is (noted), so the work is at most that many passes over
each sum's factors; a subexpression shared in the expression's DAG is
rewritten once.
"""

from __future__ import annotations

from collections import Counter

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.analysis.budget import Budget
from cdci_gen.profiling import timed


def factored(expr: sp.Expr, ledger: Budget | None = None) -> sp.Expr:
    """``expr`` with the common factors of its sums taken out (module docstring).

    The same function on the same domain; its natural interval extension is
    never wider than that of ``expr`` (up to rounding). ``ledger`` notes a
    sum left as written because it exceeds the cap.
    """
    with timed("common factors"):
        return _Factoring(ledger)(expr)


class _Factoring:
    """One rewrite of an expression, memoized by subexpression (each shared node once)."""

    def __init__(self, ledger: Budget | None) -> None:
        self.ledger = ledger
        self.memo: dict = {}

    def __call__(self, expr: sp.Basic) -> sp.Basic:
        found = self.memo.get(expr)
        if found is None:
            found = self.memo[expr] = self._rewrite(expr)
        return found

    def _rewrite(self, expr: sp.Basic) -> sp.Basic:
        if not expr.args or not isinstance(expr, sp.Expr):
            return expr
        if isinstance(expr, sp.Piecewise):
            pieces = [(self(value), cond) for value, cond in expr.args]
            return sp.Piecewise(*pieces, evaluate=False)
        args = [self(arg) for arg in expr.args]
        rebuilt = expr if args == list(expr.args) else expr.func(*args)
        if not rebuilt.is_Add:
            return rebuilt
        terms = list(sp.Add.make_args(rebuilt))
        if len(terms) > budget.FACTOR_SUM_TERMS:
            if self.ledger is not None:
                self.ledger.note(
                    f"common factors not taken out of a sum of {len(terms)} terms "
                    f"(> cap {budget.FACTOR_SUM_TERMS})"
                )
            return rebuilt
        grouped = self._grouped(terms)
        return rebuilt if grouped is None else grouped

    def _grouped(self, terms: list) -> sp.Expr | None:
        """The sum of ``terms`` with shared factors taken out; None if no factor is shared."""
        changed = False
        while True:
            held = [_factors(term) for term in terms]
            counts: Counter = Counter(f for factors in held for f in factors)
            shared = [f for f, n in counts.items() if n > 1]
            if not shared:
                break
            best = min(shared, key=lambda f: (-counts[f], -budget.ops(f), sp.default_sort_key(f)))
            group = [k for k, factors in enumerate(held) if best in factors]
            common = set.intersection(*(set(held[k]) for k in group))
            ordered = [f for f in held[group[0]] if f in common]
            inner = sp.Add(*(_without(terms[k], common) for k in group))
            term = sp.Mul(*ordered, self(inner))
            terms = [t for k, t in enumerate(terms) if k not in group] + [term]
            changed = True
        return sp.Add(*terms) if changed else None


def _factors(term: sp.Expr) -> list:
    """The factors of a term that may be taken out: all but its numbers."""
    return [f for f in sp.Mul.make_args(term) if not f.is_Number]


def _without(term: sp.Expr, common: set) -> sp.Expr:
    """``term`` without the factors in ``common`` (each held once: sympy merges powers)."""
    return sp.Mul(*(f for f in sp.Mul.make_args(term) if f not in common))


__all__ = ["factored"]
