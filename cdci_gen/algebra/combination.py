"""The correction search of the paper (section 3.2), precomputed per n.

For ``n`` independent intervals the paper considers every subset, every
sequence of ``i - 1`` operations in {&, |} applied left to right and every
ordering of the chosen intervals, and keeps the narrowest non-empty result
whose confidence reaches the objective.

Many of those chains denote the same interval with the same confidence: in a
left-to-right chain the operands of a run of equal operations commute (the
first run includes the first operand). So a chain is canonically an ordered
partition of its subset into blocks ``B0, B1, ...`` (``|B0| >= 2``) with
alternating operations, each block's inputs sorted; ``((x1 & x2) | x3)`` and
``((x2 & x1) | x3)`` are one candidate. The canonical set denotes exactly the
(interval, confidence) pairs of the paper's enumeration, without repeats
(n = 3: the 17 rows of the worked example).

:class:`CandidateTable` holds those candidates for one ``n`` (built once,
cached at module level) as index arrays for a vectorised numpy evaluation
and as plain tuples for a pure-Python one (faster for n <= 4, see
``bench/bench_combination.py``). ``search="extended"`` adds the relaxed
intersections ``at_least(k, x1..xn)`` (:mod:`cdci_gen.algebra.kofn`); from
n = 7 on it keeps the paper's chains over subsets of at most 3 inputs only,
so it stays fast where the full enumeration explodes.

Reaching the objective. The objective is a float confidence ``b``; the
objective it stands for is the decimal the user wrote, which is the shortest
decimal that reads back as ``b`` (``repr(b)``: ``0.9999`` and ``1 - 1e-4``
are the one double whose ``repr`` is ``"0.9999"``). Its risk ``rho`` is
``1 - repr(b)`` computed in decimal (``1e-4``, not the double ``1 - b``,
which is ``1.1e-17`` below it), rounded to the nearest float; a risk ``r``
reaches ``b`` when

    r <= rho * (1 + 4 eps),

a tolerance relative to the objective's own risk (``eps = 2**-52``) that
absorbs the rounding of ``rho`` and of the risk rules. The 1 - 1e-4 railway
sensor thus meets 0.9999, while near 1 no risk above the objective's by more
than a few ulps is accepted (``1 - 1e-16`` admits ``1e-16 (1 + 9e-16)``, not
``1.5e-16`` as half an ulp of ``b`` would). Reported risks are never
altered by this allowance.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache, cached_property, lru_cache
from itertools import combinations

import numpy as np

from cdci_gen.algebra.interval import (
    CI,
    ROUND_UP,
    and_risk,
    or_risk,
    risk_of_confidence,
    trusted_ci,
)
from cdci_gen.algebra.kofn import at_least_risk, relaxed_levels
from cdci_gen.algebra.rules import (
    AtLeast,
    Expr,
    Leaf,
    Op,
    miss_patterns,
    pattern_probabilities,
    pattern_probabilities_python,
)
from cdci_gen.algebra.selection import (
    consensus_choice,
    consensus_choice_arrays,
    eligible_family,
    eligible_family_python,
)
from cdci_gen.errors import ConfidenceError, ObjectiveUnreachable

__all__ = [
    "CandidateTable",
    "best_combination",
    "candidate_table",
    "eligible_candidates",
    "meets_objective",
    "objective_threshold",
    "search_checked",
]

PAPER_MAX_N = 7
"""Largest n for ``search="paper"`` (n = 7: 58 053 candidates)."""

AWARE_MAX_N = 12
"""Largest n for ``selection="aware"``, which sums over 2^n miss patterns."""

EXTENDED_FULL_MAX_N = 6
"""Up to this n, ``search="extended"`` keeps the paper's full enumeration."""

EXTENDED_CHAIN_SIZE = 3
"""Beyond ``EXTENDED_FULL_MAX_N``, ``search="extended"`` chains at most this many inputs."""

PYTHON_MAX_N = 4
"""Up to this n a call is evaluated in pure Python (faster than numpy there)."""

_MIN_NORMAL = sys.float_info.min


def objective_threshold(objective: float) -> float:
    """Largest risk that reaches a confidence objective, allowing for its rounding.

    Parameters
    ----------
    objective : float
        Confidence objective, ``0 < objective < 1``.

    Returns
    -------
    float
        ``rho (1 + 1e-13)``, ``rho`` the risk ``1 - repr(objective)``
        computed in decimal: a risk reaches the objective when it is at most
        this (see the module notes).

    Raises
    ------
    ConfidenceError
        If ``objective`` is not a number in (0, 1).
    """
    try:
        b = float(objective)
    except (TypeError, ValueError):
        raise ConfidenceError(f"objective={objective!r} is not a number") from None
    if not 0.0 < b < 1.0:
        raise ConfidenceError(f"objective={b!r} is outside (0, 1)")
    return _threshold(b)


# Relative allowance for the rounding of a combination's risk: each input's
# risk is within half an ulp of its decimal, each rule adds at most
# 2**-50 + 3.4e-16 (ROUND_UP): under 1e-14 for 7 inputs. 1e-13 absorbs that
# and admits no risk more than one part in 10**13 above the objective's.
_OBJECTIVE_TOLERANCE = 1.0 + 1e-13


@lru_cache(maxsize=1024)
def _threshold(objective: float) -> float:
    return risk_of_confidence(objective) * _OBJECTIVE_TOLERANCE


def meets_objective(risk: float, objective: float) -> bool:
    """Whether a risk reaches a confidence objective up to the objective's rounding."""
    return risk <= objective_threshold(objective)


def _ordered_partitions(items: tuple[int, ...]) -> list[list[tuple[int, ...]]]:
    if not items:
        return [[]]
    out = []
    for size in range(1, len(items) + 1):
        for block in combinations(items, size):
            rest = tuple(i for i in items if i not in block)
            out.extend([block, *tail] for tail in _ordered_partitions(rest))
    return out


def _chains(n: int, max_size: int) -> list[tuple[tuple[int, ...], tuple[str, ...]]]:
    """Canonical left-to-right chains: (operand order, operation before each later operand)."""
    out: list[tuple[tuple[int, ...], tuple[str, ...]]] = []
    for size in range(1, max_size + 1):
        for subset in combinations(range(n), size):
            if size == 1:
                out.append((subset, ()))
                continue
            for blocks in _ordered_partitions(subset):
                if len(blocks[0]) < 2:
                    continue
                for first_op in ("&", "|"):
                    ops: list[str] = []
                    kind = first_op
                    for b, block in enumerate(blocks):
                        ops.extend([kind] * (len(block) - (b == 0)))
                        kind = "|" if kind == "&" else "&"
                    out.append((tuple(i for block in blocks for i in block), tuple(ops)))
    return out


@dataclass(frozen=True, eq=False)
class CandidateTable:
    """The candidates of the correction search for ``n`` inputs, precomputed.

    Candidates ``0 .. n_chains - 1`` are left-to-right chains (the paper's);
    the others are ``at_least(k, x1..xn)`` for ``k`` in :attr:`levels`.

    Attributes
    ----------
    n : int
        Number of inputs.
    search : str
        ``"paper"`` or ``"extended"``.
    exprs : tuple of Expr
        Every candidate's expression.
    texts : tuple of str
        ``str`` of each expression.
    sizes : numpy.ndarray of int, shape (C,)
        Number of inputs each candidate reads.
    rows : tuple
        Chains for the pure-Python path: ``(first, ((is_and, j), ...))``.
    first : numpy.ndarray of int, shape (n_chains,)
        First operand of each chain.
    steps : tuple
        Per chain position ``s >= 1``: ``(and_rows, and_inputs, or_rows,
        or_inputs)`` index arrays of the chains applying & or | there.
    levels : tuple of int
        Levels ``k`` of the relaxed-intersection candidates.
    """

    n: int
    search: str
    exprs: tuple[Expr, ...]
    texts: tuple[str, ...]
    sizes: np.ndarray
    rows: tuple[tuple[int, tuple[tuple[bool, int], ...]], ...]
    first: np.ndarray
    steps: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], ...]
    levels: tuple[int, ...]

    @property
    def n_chains(self) -> int:
        """Number of chain candidates."""
        return len(self.rows)

    def risks(self, risks: Sequence[float]) -> np.ndarray:
        """Each candidate's own risk for independent inputs of risks ``risks``, shape (C,)."""
        r_in = np.asarray(risks, dtype=float)
        r = r_in[self.first]
        for and_rows, and_inputs, or_rows, or_inputs in self.steps:
            acc = r[and_rows]
            r[and_rows] = np.minimum((acc + r_in[and_inputs] * (1.0 - acc)) * ROUND_UP, 1.0)
            acc = r[or_rows]
            x = r_in[or_inputs]
            prod = acc * x
            small = prod < _MIN_NORMAL
            up = np.minimum(prod * ROUND_UP, 1.0)
            if small.any():
                step = small & (acc > 0.0) & (x > 0.0)
                up[step] = np.nextafter(prod[step], 1.0)
            r[or_rows] = up
        tail = [at_least_risk(list(risks), k) for k in self.levels]
        return np.concatenate([r, np.asarray(tail, dtype=float)])

    def risks_python(self, risks: Sequence[float]) -> list[float]:
        """:meth:`risks` in plain Python (same formulas, same order of operations)."""
        out = []
        for first, steps in self.rows:
            r = risks[first]
            for is_and, j in steps:
                r = and_risk(r, risks[j]) if is_and else or_risk(r, risks[j])
            out.append(r)
        out.extend(at_least_risk(list(risks), k) for k in self.levels)
        return out

    @cached_property
    def size_list(self) -> tuple[int, ...]:
        """:attr:`sizes` as a tuple of int."""
        return tuple(self.sizes.tolist())

    @cached_property
    def fail_masks(self) -> tuple[int, ...]:
        """:attr:`fails` as integers: bit ``p`` of entry ``c`` is ``fails[c, p]``."""
        return tuple(sum(1 << p for p in np.flatnonzero(row).tolist()) for row in self.fails)

    @cached_property
    def fails(self) -> np.ndarray:
        """``fails[c, p]``: candidate ``c``'s failure event under miss pattern ``p``, (C, 2^n)."""
        misses = miss_patterns(self.n).T
        f = misses[self.first].copy()
        for and_rows, and_inputs, or_rows, or_inputs in self.steps:
            f[and_rows] |= misses[and_inputs]
            f[or_rows] &= misses[or_inputs]
        count = misses.sum(axis=0)
        tail = [count >= self.n - k + 1 for k in self.levels]
        return np.vstack([f, *tail]) if tail else f

    def bounds_numpy(
        self, lowers: Sequence[float] | np.ndarray, uppers: Sequence[float] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every candidate's bounds, vectorised: ``(lo, hi, empty)``, each shape (C,).

        Ends of shape (n, N), the inputs of N runs (a table without
        :attr:`levels`), give each of shape (C, N): the lockstep observer's
        search. ``max``/``min`` only, so every run's floats are those of
        its own call.
        """
        low = np.asarray(lowers, dtype=float)
        up = np.asarray(uppers, dtype=float)
        if self.levels and low.ndim > 1:
            raise ValueError("bounds_numpy: the at_least candidates take one run's ends")
        lo = low[self.first]
        hi = up[self.first]
        empty = np.zeros(lo.shape, dtype=bool)
        for and_rows, and_inputs, or_rows, or_inputs in self.steps:
            a = np.maximum(lo[and_rows], low[and_inputs])
            b = np.minimum(hi[and_rows], up[and_inputs])
            lo[and_rows] = a
            hi[and_rows] = b
            empty[and_rows] |= a > b
            lo[or_rows] = np.minimum(lo[or_rows], low[or_inputs])
            hi[or_rows] = np.maximum(hi[or_rows], up[or_inputs])
        if self.levels:
            hulls = relaxed_levels(lowers, uppers)
            extra = [hulls[k - 1] for k in self.levels]
            lo = np.concatenate([lo, [math.nan if h is None else h[0] for h in extra]])
            hi = np.concatenate([hi, [math.nan if h is None else h[1] for h in extra]])
            empty = np.concatenate([empty, [h is None for h in extra]])
        return lo, hi, empty

    def bounds_python(
        self, candidates: Sequence[int], lowers: Sequence[float], uppers: Sequence[float]
    ) -> list[tuple[float, float] | None]:
        """Bounds of the given candidates in plain Python; None for an empty one."""
        out: list[tuple[float, float] | None] = []
        hulls = None
        rows = self.rows
        for c in candidates:
            if c >= len(rows):
                if hulls is None:
                    hulls = relaxed_levels(lowers, uppers)
                out.append(hulls[self.levels[c - len(rows)] - 1])
                continue
            first, steps = rows[c]
            lo, hi = lowers[first], uppers[first]
            for is_and, j in steps:
                if is_and:
                    lo = lo if lo > lowers[j] else lowers[j]
                    hi = hi if hi < uppers[j] else uppers[j]
                    if lo > hi:
                        break
                else:
                    lo = lo if lo < lowers[j] else lowers[j]
                    hi = hi if hi > uppers[j] else uppers[j]
            out.append(None if lo > hi else (lo, hi))
        return out


@cache
def candidate_table(n: int, search: str = "paper") -> CandidateTable:
    """The (cached) candidate table of the correction search for ``n`` inputs.

    Parameters
    ----------
    n : int
        Number of inputs, ``1 <= n`` (``<= PAPER_MAX_N`` for ``"paper"``).
    search : {"paper", "extended"}
        The paper's canonical chains, or those plus relaxed intersections.
    """
    if search == "paper":
        if not 1 <= n <= PAPER_MAX_N:
            raise ConfidenceError(
                f"search='paper': {n} intervals, supported 1..{PAPER_MAX_N}"
                " (use search='extended' for more)"
            )
        chains, levels = _chains(n, n), ()
    elif search == "extended":
        if n < 1:
            raise ConfidenceError("search='extended': no intervals given")
        if n <= EXTENDED_FULL_MAX_N:
            chains, levels = _chains(n, n), tuple(range(2, n))
        else:
            chains, levels = _chains(n, EXTENDED_CHAIN_SIZE), tuple(range(1, n + 1))
    else:
        raise ConfidenceError(f"search={search!r} is neither 'paper' nor 'extended'")
    exprs: list[Expr] = []
    for order, ops in chains:
        e: Expr = Leaf(order[0])
        for op, j in zip(ops, order[1:], strict=True):
            e = Op(op, e, Leaf(j))
        exprs.append(e)
    leaves = tuple(Leaf(i) for i in range(n))
    exprs.extend(AtLeast(k, leaves) for k in levels)
    steps = []
    for s in range(1, max(len(o) for o, _ in chains)):
        at = [(c, o[s], ops[s - 1]) for c, (o, ops) in enumerate(chains) if len(o) > s]
        parts = []
        for kind in ("&", "|"):
            parts.append(np.array([c for c, _, op in at if op == kind], dtype=np.intp))
            parts.append(np.array([j for _, j, op in at if op == kind], dtype=np.intp))
        steps.append(tuple(parts))
    return CandidateTable(
        n=n,
        search=search,
        exprs=tuple(exprs),
        texts=tuple(map(str, exprs)),
        sizes=np.array([len(o) for o, _ in chains] + [n] * len(levels), dtype=np.intp),
        rows=tuple(
            (o[0], tuple((op == "&", j) for op, j in zip(ops, o[1:], strict=True)))
            for o, ops in chains
        ),
        first=np.array([o[0] for o, _ in chains], dtype=np.intp),
        steps=tuple(steps),
        levels=levels,
    )


@dataclass(frozen=True)
class SearchPlan:
    """What one (n, search, selection, risks, objective) asks for, data aside."""

    table: CandidateTable
    order: tuple[int, ...]
    """The members (candidates of ``table``), in preference order."""
    order_array: np.ndarray
    reported: tuple[float, ...]
    """The risk each member reports."""
    texts: tuple[str, ...]
    """Each member's expression (``x1``, ``x2``, ... the inputs)."""

    def choose(
        self, selection: str, lowers: list, uppers: list
    ) -> tuple[int, tuple[float, float] | None]:
        """The member (its position in :attr:`order`) the selection rule picks on these
        bounds, and its interval; ``(-1, None)`` when every member is empty. Pure
        Python for n <= PYTHON_MAX_N, numpy beyond (the same choice)."""
        if len(lowers) <= PYTHON_MAX_N:
            return _choose_python(self.table, self, selection, lowers, uppers)
        return _choose_numpy(self.table, self, selection, lowers, uppers)


def _search_plan(
    table: CandidateTable, order: Sequence[int], reported: Sequence[float]
) -> SearchPlan:
    order = tuple(order)
    return SearchPlan(table, order, np.array(order, dtype=np.intp), tuple(reported),
                      tuple(table.texts[c] for c in order))


@lru_cache(maxsize=4096)
def search_plan(
    n: int, search: str, selection: str, risks: tuple[float, ...], threshold: float
) -> SearchPlan | tuple[float, int]:
    """The candidates to evaluate, in preference order, with the risk each reports.

    Returns ``(best reachable risk, its candidate)`` when nothing reaches
    the threshold. Pure Python for n <= PYTHON_MAX_N (numpy's per-call
    overhead dominates there), numpy beyond.
    """
    if selection == "aware" and n > AWARE_MAX_N:
        raise ConfidenceError(f"selection='aware': {n} intervals, supported 1..{AWARE_MAX_N}")
    table = candidate_table(n, search)
    if n <= PYTHON_MAX_N:
        return _plan_python(table, selection, risks, threshold)
    own = table.risks(risks)
    if selection == "paper":
        members = own <= threshold
        joint = None
    else:
        members, joint = eligible_family(own, table.fails, pattern_probabilities(risks), threshold)
    chosen = np.flatnonzero(members)
    if chosen.size == 0:
        best = int(np.lexsort((table.sizes, own))[0])
        return (float(own[best]) if joint is None else joint, best)
    order = chosen[np.lexsort((chosen, table.sizes[chosen], own[chosen]))]
    reported = own[order] if joint is None else np.full(len(order), joint)
    return _search_plan(table, order.tolist(), reported.tolist())


def _plan_python(
    table: CandidateTable, selection: str, risks: tuple[float, ...], threshold: float
) -> SearchPlan | tuple[float, int]:
    own = table.risks_python(risks)
    sizes = table.size_list
    if selection == "paper":
        members = [r <= threshold for r in own]
        joint = None
    else:
        members, joint = eligible_family_python(
            own, table.fail_masks, pattern_probabilities_python(risks), threshold
        )
    chosen = [c for c, m in enumerate(members) if m]
    if not chosen:
        best = min(range(len(own)), key=lambda c: (own[c], sizes[c], c))
        return (own[best] if joint is None else joint, best)
    chosen.sort(key=lambda c: (own[c], sizes[c], c))
    reported = [own[c] for c in chosen] if joint is None else [joint] * len(chosen)
    return _search_plan(table, chosen, reported)


def eligible_candidates(
    risks: Sequence[float],
    objective: float,
    *,
    selection: str = "paper",
    search: str = "paper",
) -> tuple[int, ...]:
    """The candidates :func:`best_combination` may report, for inputs of these risks.

    The one computation of the rule's family (the confidence bookkeeping of
    the observer uses it, so it describes exactly the family the search
    chose from).

    Parameters
    ----------
    risks : sequence of float
        The independent inputs' risks, ``x1, x2, ...``.
    objective, selection, search
        As for :func:`best_combination`.

    Returns
    -------
    tuple of int
        Indices into ``candidate_table(len(risks), search)``, in the order
        of preference; empty when the objective is unreachable.
    """
    if selection not in ("paper", "aware"):
        raise ConfidenceError(f"selection={selection!r} is neither 'paper' nor 'aware'")
    threshold = objective_threshold(objective)
    plan = search_plan(len(risks), search, selection, tuple(float(r) for r in risks), threshold)
    return plan.order if isinstance(plan, SearchPlan) else ()


def best_combination(
    intervals: Sequence[CI],
    objective: float,
    *,
    selection: str = "paper",
    search: str = "paper",
) -> tuple[CI, str]:
    """The narrowest combination of independent intervals that reaches an objective.

    Parameters
    ----------
    intervals : sequence of CI
        ``n >= 1`` non-empty intervals of one quantity, independent of each
        other (a prediction and fresh sensor readings, say); named ``x1``,
        ``x2``, ... in this order.
    objective : float
        Integrity objective, a confidence in (0, 1). Reached up to its own
        rounding (see :func:`objective_threshold`).
    selection : {"paper", "aware"}
        ``"paper"`` (the paper's rule): the narrowest non-empty candidate
        whose own confidence reaches the objective, reported with that
        confidence (which overstates the chosen interval's, since the choice
        looks at the data). ``"aware"``: the eligible family is fixed from
        the risks alone (:func:`cdci_gen.algebra.selection.eligible_family`)
        and the reported risk bounds the probability that *any* member
        fails, which holds whatever member is chosen; the member is chosen
        by :func:`cdci_gen.algebra.selection.consensus_choice` (the
        narrowest that meets every input not outvoted by the others).
    search : {"paper", "extended"}
        The paper's enumeration (n <= 7), or that plus relaxed
        intersections ``at_least(k, ...)`` (any n; from n = 7 on, chains
        of at most 3 inputs).

    Returns
    -------
    ci : CI
        The chosen interval with the risk the selection rule guarantees.
    expression : str
        The chosen candidate, e.g. ``"x1"``, ``"(x1 | x2)"``,
        ``"((x1 & x2) | x3)"``, ``"at_least(2, x1, x2, x3)"``.

    Raises
    ------
    ObjectiveUnreachable
        When no candidate (``"paper"``) or no family (``"aware"``) reaches the
        objective; the message gives the best confidence reachable.
    ConfidenceError
        For a bad objective, an empty or non-CI input, or an unknown
        ``selection`` / ``search``.

    Notes
    -----
    Ties in width go to the lower risk, then to fewer inputs. The candidate
    structure is built once per ``(n, search)``; the family per distinct
    ``(risks, objective)`` is cached, so repeated calls with the same risks
    only evaluate bounds.
    """
    n = len(intervals)
    if n == 0:
        raise ConfidenceError("best_combination: no intervals given")
    lowers, uppers, risks = [], [], []
    for i, iv in enumerate(intervals, start=1):
        if not isinstance(iv, CI):
            raise ConfidenceError(f"best_combination: x{i} is a {type(iv).__name__}, not a CI")
        if iv.is_empty:
            raise ConfidenceError(f"best_combination: x{i} is the empty interval")
        lowers.append(iv.lower)
        uppers.append(iv.upper)
        risks.append(iv.risk)
    if selection not in ("paper", "aware"):
        raise ConfidenceError(f"selection={selection!r} is neither 'paper' nor 'aware'")
    threshold = objective_threshold(objective)
    found = search_checked(lowers, uppers, tuple(risks), threshold, selection, search)
    if found is not None:
        return trusted_ci(found[0], found[1], found[2]), found[3]
    plan = search_plan(n, search, selection, tuple(risks), threshold)
    if not isinstance(plan, SearchPlan):
        risk, best = plan
        table = candidate_table(n, search)
        raise ObjectiveUnreachable(
            f"objective confidence {float(objective)!r} (risk {1.0 - float(objective):.3g})"
            f" is unreachable from {n} interval(s) with selection={selection!r}: the best"
            f" reachable is risk {risk:.3g} (confidence {1.0 - risk!r}), with {table.exprs[best]}"
        )
    raise ObjectiveUnreachable(
        f"objective confidence {float(objective)!r}: every combination of the {n}"
        " interval(s) that reaches it is empty"
    )


def search_checked(
    lowers: list[float],
    uppers: list[float],
    risks: tuple[float, ...],
    threshold: float,
    selection: str,
    search: str = "paper",
) -> tuple[float, float, float, str] | None:
    """:func:`best_combination` on inputs its caller has already checked, as plain floats.

    For a caller that runs the search many times on intervals it knows to
    be valid (the observer): no ``CI`` objects in or out, no checks.

    Parameters
    ----------
    lowers, uppers : list of float
        The bounds of ``n >= 1`` non-empty intervals, ``lowers[i] <=
        uppers[i]``, finite, as Python floats (what ``CI.lower`` holds).
    risks : tuple of float
        Their risks, each in [0, 1), Python floats.
    threshold : float
        ``objective_threshold(objective)``.
    selection : {"paper", "aware"}
        Checked by the caller.
    search : {"paper", "extended"}
        As for :func:`best_combination`.

    Returns
    -------
    (lower, upper, risk, expression) or None
        What :func:`best_combination` returns (its interval's bounds and
        risk, its expression); None where it raises ``ObjectiveUnreachable``.
    """
    n = len(risks)
    plan = search_plan(n, search, selection, risks, threshold)
    if not isinstance(plan, SearchPlan):
        return None
    pos, chosen = plan.choose(selection, lowers, uppers)
    if chosen is None:
        return None
    return chosen[0], chosen[1], plan.reported[pos], plan.texts[pos]


def _choose_python(
    table: CandidateTable, plan: SearchPlan, selection: str, lowers: list, uppers: list
) -> tuple[int, tuple[float, float] | None]:
    bounds = table.bounds_python(plan.order, lowers, uppers)
    if selection == "paper":
        pos, best_width = -1, math.inf
        for p, b in enumerate(bounds):
            if b is not None and b[1] - b[0] < best_width:
                pos, best_width = p, b[1] - b[0]
    else:
        pos = consensus_choice(bounds, lowers, uppers)
    return pos, (None if pos < 0 else bounds[pos])


def _choose_numpy(
    table: CandidateTable, plan: SearchPlan, selection: str, lowers: list, uppers: list
) -> tuple[int, tuple[float, float] | None]:
    lo, hi, empty = table.bounds_numpy(lowers, uppers)
    idx = plan.order_array
    lo, hi, empty = lo[idx], hi[idx], empty[idx]
    if selection == "paper":
        pos = -1 if empty.all() else int(np.argmin(np.where(empty, np.inf, hi - lo)))
    else:
        pos = consensus_choice_arrays(lo, hi, empty, lowers, uppers)
    return pos, (None if pos < 0 else (float(lo[pos]), float(hi[pos])))
