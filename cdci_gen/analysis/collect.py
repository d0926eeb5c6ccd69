"""Common factors collected out of a large sum, its repeated subexpressions held whole.

A rate written term by term (a multi-body model's force sums, a transcription
that multiplies every bracket out) holds each symbol many times, and its
natural interval extension treats every occurrence as independent.
:func:`collected` rewrites it with its common factors taken out:

1. every sum, function call or Piecewise that occurs more than once (the
   axle loads, the limited input) is held as one opaque symbol, the largest
   first (:func:`held`);
2. the rest is expanded, products distributed over sums only: every call,
   Piecewise and power of a sum with a negative or fractional exponent is
   held whole too (as the same subtree, it is defined on a box where the
   expression as given is);
3. common factors are taken out: first those of every term, then,
   greedily, a factor (a base with its exponent's sign) shared by several
   terms, taken out of the terms holding it (with the smallest power among
   them), and both groups collected in turn. A state or input symbol goes
   first (``growing``: their intervals grow along a trajectory, so each
   should occur as few times as possible), then a factor holding a varying
   symbol, then the one shared by the most terms; ties are broken by
   sympy's canonical order;
4. the held subexpressions are put back.

Every step is an identity of expressions (no cancellation: a factor taken
out of a sum multiplies it again), so the result is the same function on
the same domain. The work is bounded by the number of terms of the
expansion (:data:`~cdci_gen.analysis.budget.COLLECT_TERMS`, predicted
before expanding) and is about linear in it; the order of every choice is
fixed, so the result is reproducible.

Why the states first. CommonRoad's single-track yaw rate
(``vehicle_dynamics_st``) is published collected in its states, each of
psi_dot, beta and delta once, with the axle loads F_f = g lr - u h and
F_r = g lf + u h written out in every coefficient. Collected by axle
instead (each varying symbol alike), mu m / (I (lf + lr)) (lf C_Sf F_f
(delta - beta - lf psi_dot / v) + lr C_Sr F_r (beta - lr psi_dot / v)), it
holds half as many occurrences and its face ranges are narrower on random
boxes (p95 looseness 0.81 against 1.13), but beta then occurs in two terms
with nearly opposite coefficients (lr F_r ~ lf F_f): as beta's interval
grows along a trajectory the two terms' widths add up, and ``propagate``
from a car at 10 m/s widens psi_dot to 84 rad/s in 1 s (0.58 with the
published form). States and inputs are therefore taken out first, and the
published form is kept as it is (collecting it saves less than
:data:`~cdci_gen.analysis.budget.COLLECT_GAIN`). The strategy that uses
the form (``collect``) meets its bound with the natural extension of the
expression as given, so it is never wider than that enclosure.
"""

from __future__ import annotations

from collections import Counter

import sympy as sp

from cdci_gen.analysis import budget
from cdci_gen.profiling import timed


class Held(sp.Symbol):
    """A repeated subexpression held as one symbol while the rest is collected."""


def _holdable(node: sp.Basic) -> bool:
    return bool(node.free_symbols) and (
        node.is_Add or isinstance(node, sp.Piecewise) or isinstance(node, sp.Function)
    )


def held(expr: sp.Expr) -> tuple[sp.Expr, list]:
    """``expr`` with every repeated sum, call or Piecewise held, the largest first.

    Returns the reduced expression and the (held symbol, subexpression)
    pairs in the order they were taken (a later one may occur inside an
    earlier one's subexpression, never the reverse).
    """
    counts = Counter(node for node in sp.preorder_traversal(expr) if _holdable(node))
    repeated = [node for node, count in counts.items() if count > 1]
    repeated.sort(key=lambda node: (-budget.ops(node), sp.default_sort_key(node)))
    pairs: list = []
    for node in repeated:
        if sum(1 for n in sp.preorder_traversal(expr) if n == node) < 2:
            continue  # inside a larger one held already
        symbol = Held(f"_held{len(pairs)}")
        expr = expr.xreplace({node: symbol})
        pairs.append((symbol, node))
    return expr, pairs


def _polynomial(node: sp.Basic) -> bool:
    """Whether ``node`` is a sum, product, symbol, number or integer power of a symbol."""
    if node.is_Add or node.is_Mul or node.is_Symbol or node.is_Number:
        return True
    if node.is_Pow and node.exp.is_Integer:
        return node.base.is_Symbol or (node.exp > 0 and _polynomial(node.base))
    return False


def _atoms(expr: sp.Expr, first: int) -> tuple[sp.Expr, list]:
    """``expr`` with every outermost non-polynomial part held (numbered from ``first``).

    A call, a Piecewise or a power of a sum with a negative or fractional
    exponent is held whole, so that expanding distributes products over
    sums only: each held part is evaluated on a box as the same subtree as
    in ``expr``, defined where it was.
    """
    found: dict = {}

    def visit(node: sp.Basic) -> sp.Basic:
        if not node.free_symbols or node.is_Symbol:
            return node
        if _polynomial(node):
            return node.func(*(visit(arg) for arg in node.args))
        if node not in found:
            found[node] = Held(f"_held{first + len(found)}")
        return found[node]

    return visit(expr), [(symbol, node) for node, symbol in found.items()]


def _monomials(expr: sp.Expr) -> list:
    """The terms of an expanded sum as (coefficient, {base: exponent})."""
    terms = []
    for term in sp.Add.make_args(expr):
        coefficient, factors = term.as_coeff_mul()
        powers: dict = {}
        for factor in factors:
            base, exponent = factor.as_base_exp()
            powers[base] = powers.get(base, 0) + exponent
        terms.append((coefficient, powers))
    return terms


def _product(coefficient: sp.Expr, powers: dict) -> sp.Expr:
    return sp.Mul(coefficient, *(base**exponent for base, exponent in powers.items()))


def _sign(exponent: sp.Expr) -> int:
    """1 or -1 for a positive or negative number, 0 for anything else."""
    if not exponent.is_number:
        return 0
    return 1 if exponent.is_positive else -1 if exponent.is_negative else 0


def _common(terms: list) -> tuple[sp.Expr, list]:
    """The factors every term holds (the smallest power of each), and the terms without them."""
    bases = None
    for _, powers in terms:
        signed = {(base, _sign(e)) for base, e in powers.items() if _sign(e)}
        bases = signed if bases is None else bases & signed
    common = sp.Integer(1)
    for base, _ in sorted(bases or (), key=lambda item: (sp.default_sort_key(item[0]), item[1])):
        exponent = min((powers[base] for _, powers in terms), key=abs)
        common *= base**exponent
        terms = [(c, _without(p, base, exponent)) for c, p in terms]
    return common, terms


def _without(powers: dict, base: sp.Expr, exponent: sp.Expr) -> dict:
    remaining = dict(powers)
    remaining[base] -= exponent
    if remaining[base] == 0:
        del remaining[base]
    return remaining


def _greedy(terms: list, varying: set, growing: set) -> sp.Expr:
    """The sum of ``terms`` with common factors taken out (module docstring, step 3)."""
    if len(terms) < 2:
        return sp.Add(*(_product(c, p) for c, p in terms))
    common, terms = _common(terms)
    shared: Counter = Counter()
    for _, powers in terms:
        for base, exponent in powers.items():
            if _sign(exponent):
                shared[(base, _sign(exponent))] += 1
    best = None
    for (base, sign), count in shared.items():
        if count < 2:
            continue
        key = (
            base not in growing,
            not base.free_symbols & varying,
            -count,
            sp.default_sort_key(base),
            sign,
        )
        if best is None or key < best[0]:
            best = (key, base, sign)
    if best is None:
        return common * sp.Add(*(_product(c, p) for c, p in terms))
    _, base, sign = best
    holding = [t for t in terms if _sign(sp.sympify(t[1].get(base, 0))) == sign]
    rest = [t for t in terms if t not in holding]
    exponent = min((t[1][base] for t in holding), key=abs)
    inner = [(c, _without(p, base, exponent)) for c, p in holding]
    grouped = base**exponent * _greedy(inner, varying, growing) + _greedy(rest, varying, growing)
    return common * grouped


def occurrences(expr: sp.Expr, varying: set) -> int:
    """How many times symbols of ``varying`` occur in ``expr`` (its tree)."""
    return sum(1 for node in sp.preorder_traversal(expr) if node in varying)


def collected(
    expr: sp.Expr, varying: set, ledger: budget.Budget, growing: frozenset = frozenset()
) -> sp.Expr | None:
    """``expr`` with its common factors collected (module docstring), or None.

    A Piecewise is collected branch by branch (its conditions unchanged).
    None when the result does not save a share of at least
    :data:`~cdci_gen.analysis.budget.COLLECT_GAIN` of the occurrences of
    the symbols of ``varying`` (the strategy using it pays for a second
    enclosure), or when the expansion would exceed
    :data:`~cdci_gen.analysis.budget.COLLECT_TERMS` terms (noted in
    ``ledger``).
    """
    with timed("collect"):
        result = _collected(expr, varying, ledger, growing)
    if result is None:
        return None
    if occurrences(result, varying) > (1 - budget.COLLECT_GAIN) * occurrences(expr, varying):
        return None
    return result


def _collected(
    expr: sp.Expr, varying: set, ledger: budget.Budget, growing: frozenset
) -> sp.Expr | None:
    if isinstance(expr, sp.Piecewise):
        branches = [
            (_collected(value, varying, ledger, growing), cond) for value, cond in expr.args
        ]
        if all(value is None for value, _ in branches):
            return None
        return sp.Piecewise(
            *((old if new is None else new, cond) for (new, cond), (old, _) in
              zip(branches, expr.args, strict=True)),
            evaluate=False,
        )
    reduced, pairs = held(expr)
    if not reduced.is_Add and not reduced.is_Mul:
        return None
    reduced, atoms = _atoms(reduced, len(pairs))
    terms = budget.expanded_terms(reduced)
    if terms > budget.COLLECT_TERMS:
        ledger.note(f"collect not attempted ({terms} predicted terms > cap {budget.COLLECT_TERMS})")
        return None
    expanded = sp.expand(reduced)
    pairs += atoms
    marked = set(varying)
    for symbol, node in pairs:
        if node.free_symbols & marked:
            marked.add(symbol)
    result = _greedy(_monomials(expanded), marked, set(growing) & set(varying))
    for symbol, node in reversed(pairs):
        result = result.xreplace({symbol: node})
    return result
