"""Coverage properties: every rule holds the truth at least as often as it claims.

Hypothesis draws a setting (risks, which rule, how the inputs' misses are
coupled); numpy then draws ``DRAWS`` sets of intervals around a fixed truth 0,
each input missing it with exactly its stated probability. The empirical miss
rate of the rule's result must not be significantly above the risk it
claims: a one-sided binomial test at ``SIGNIFICANCE`` per setting. An empty
result counts as a miss. Examples are derandomised, so the suite is
deterministic; the last test shows the check has the power to catch an
overclaim.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

from cdci_gen import (
    CI,
    ObjectiveUnreachable,
    best_combination,
    intersect_dependent,
    union_dependent,
)
from cdci_gen.algebra import evaluate, relaxed_intersection
from cdci_gen.algebra.rules import AtLeast, Leaf, Op

TRUTH = 0.0
DRAWS = 3000
SIGNIFICANCE = 1e-4
SETTINGS = settings(
    derandomize=True,
    deadline=None,
    max_examples=25,
    suppress_health_check=[HealthCheck.too_slow],
)

risk_values = st.floats(min_value=0.02, max_value=0.3)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


def draw_intervals(seed, risks, coupling="independent", same_side=False):
    """``DRAWS`` rows of input intervals; input i misses TRUTH with probability risks[i]."""
    rng = np.random.default_rng(seed)
    r = np.asarray(risks)
    n = len(r)
    if coupling == "independent":
        miss = rng.random((DRAWS, n)) < r
    elif coupling == "comonotone":  # misses nested: they come together
        miss = rng.random((DRAWS, 1)) < r
    else:  # "exclusive": misses never together, the worst case for intersections
        u = rng.random((DRAWS, 1))
        start = np.concatenate([[0.0], np.cumsum(r)[:-1]])
        miss = (u >= start) & (u < start + r)
    width = rng.uniform(0.5, 2.0, (DRAWS, n))
    holding_lo = TRUTH - width * rng.random((DRAWS, n))
    gap = rng.uniform(1e-3, 1.0, (DRAWS, n))
    side = np.ones((DRAWS, n)) if same_side else rng.choice([-1.0, 1.0], (DRAWS, n))
    missing_lo = np.where(side > 0, TRUTH + gap, TRUTH - gap - width)
    lo = np.where(miss, missing_lo, holding_lo)
    return [
        [CI.from_risk(a, a + w, risk) for a, w, risk in zip(lr, wr, risks, strict=True)]
        for lr, wr in zip(lo.tolist(), width.tolist(), strict=True)
    ]


def assert_coverage(results, label):
    claimed = {ci.risk for ci in results}
    assert len(claimed) == 1, f"{label}: the claim must not depend on the data"
    (risk,) = claimed
    misses = sum(not ci.contains(TRUTH) for ci in results)
    if risk >= 1.0:
        return
    p = binomtest(misses, len(results), risk, alternative="greater").pvalue
    assert p >= SIGNIFICANCE, f"{label}: {misses}/{len(results)} misses, claimed risk {risk:.3g}"


OPERATIONS = {
    "independent-intersection": lambda a, b: a & b,
    "independent-union": lambda a, b: a | b,
    "dependent-intersection": intersect_dependent,
    "dependent-union": union_dependent,
}


@SETTINGS
@given(
    seed=seeds,
    r1=risk_values,
    r2=risk_values,
    name=st.sampled_from(sorted(OPERATIONS)),
    same_side=st.booleans(),
)
def test_two_operand_rules_under_independence(seed, r1, r2, name, same_side):
    rows = draw_intervals(seed, [r1, r2], same_side=same_side)
    assert_coverage([OPERATIONS[name](a, b) for a, b in rows], name)


@SETTINGS
@given(
    seed=seeds,
    r1=risk_values,
    r2=risk_values,
    name=st.sampled_from(["dependent-intersection", "dependent-union"]),
    coupling=st.sampled_from(["comonotone", "exclusive"]),
    same_side=st.booleans(),
)
def test_dependent_rules_under_any_coupling(seed, r1, r2, name, coupling, same_side):
    rows = draw_intervals(seed, [r1, r2], coupling=coupling, same_side=same_side)
    assert_coverage([OPERATIONS[name](a, b) for a, b in rows], f"{name}/{coupling}")


def expressions(n_inputs):
    leaves = st.integers(min_value=0, max_value=n_inputs - 1).map(Leaf)

    def extend(children):
        binary = st.builds(Op, st.sampled_from(["&", "|"]), children, children)
        relaxed = st.lists(children, min_size=2, max_size=3).flatmap(
            lambda ops: st.integers(min_value=1, max_value=len(ops)).map(
                lambda k: AtLeast(k, tuple(ops))
            )
        )
        return binary | relaxed

    return st.recursive(leaves, extend, max_leaves=5)


@SETTINGS
@given(seed=seeds, risks=st.lists(risk_values, min_size=3, max_size=3), expr=expressions(3))
def test_exact_confidence_of_any_expression_tree(seed, risks, expr):
    rows = draw_intervals(seed, risks, same_side=True)
    assert_coverage([evaluate(expr, row) for row in rows], str(expr))


@SETTINGS
@given(seed=seeds, risks=st.lists(risk_values, min_size=2, max_size=5), data=st.data())
def test_relaxed_intersection_at_fixed_k(seed, risks, data):
    k = data.draw(st.integers(min_value=1, max_value=len(risks)))
    rows = draw_intervals(seed, risks, same_side=True)
    assert_coverage([relaxed_intersection(row, k) for row in rows], f"k={k}")


@SETTINGS
@given(
    seed=seeds,
    risks=st.lists(st.floats(min_value=0.03, max_value=0.2), min_size=2, max_size=4),
    objective=st.sampled_from([0.99, 0.995, 0.999]),
    search=st.sampled_from(["paper", "extended"]),
    same_side=st.booleans(),
)
def test_best_combination_aware_holds_its_claim(seed, risks, objective, search, same_side):
    rows = draw_intervals(seed, risks, same_side=same_side)
    try:
        results = [
            best_combination(row, objective, selection="aware", search=search)[0] for row in rows
        ]
    except ObjectiveUnreachable:  # decided by the risks alone: nothing is claimed
        return
    assert_coverage(results, f"aware/{search}")


def test_the_check_catches_an_overclaim():
    # the independent union rule applied to misses that always come together, on one side
    rows = draw_intervals(1, [0.2, 0.25], coupling="comonotone", same_side=True)
    with pytest.raises(AssertionError, match="misses"):
        assert_coverage([a | b for a, b in rows], "independent-union/comonotone")
