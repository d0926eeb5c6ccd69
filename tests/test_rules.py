"""Specification of cdci_gen.algebra.rules: expression trees and their confidence."""

import itertools
import math
import re

import pytest

from cdci_gen import CI
from cdci_gen.algebra.rules import (
    AtLeast,
    Leaf,
    Op,
    evaluate,
    exact_risk,
    failure_patterns,
    miss_patterns,
    parse,
    pattern_probabilities,
    pattern_probabilities_python,
    rule_risk,
)
from cdci_gen.errors import ConfidenceError

EXAMPLE_RISK = 1e-3  # worked example of section 3.2: every input 1 - 1e-3


def brute_force_risk(expr, risks):
    """Reference: enumerate miss patterns with itertools, evaluate the event recursively."""

    def fails(e, miss):
        if isinstance(e, Leaf):
            return miss[e.index]
        if isinstance(e, Op):
            a, b = fails(e.left, miss), fails(e.right, miss)
            return (a or b) if e.kind == "&" else (a and b)
        return sum(not fails(o, miss) for o in e.operands) < e.k

    total = []
    for miss in itertools.product([False, True], repeat=len(risks)):
        p = math.prod(r if m else 1.0 - r for r, m in zip(risks, miss, strict=True))
        if fails(expr, miss):
            total.append(p)
    return math.fsum(total)


READ_ONCE = [
    "x1",
    "(x1 & x2)",
    "(x1 | x2)",
    "((x1 & x2) | x3)",
    "((x1 | x2) & x3)",
    "(((x1 | x2) & x3) | x4)",
    "((x1 & x2) | (x3 & x4))",
    "at_least(2, x1, x2, x3)",
]
OVERCLAIMED = ["(x1 | (x1 & x2))", "(at_least(2, x1, x2, x3) | x1)"]
UNDERCLAIMED = ["((x1 | x2) & (x1 | x3))"]
REPEATED = OVERCLAIMED + UNDERCLAIMED


@pytest.mark.parametrize("text", READ_ONCE + REPEATED)
def test_parse_and_print_round_trip(text):
    assert str(parse(text)) == text


def test_parse_accepts_top_level_binary_without_parentheses():
    assert parse("x1 | x2") == Op("|", Leaf(0), Leaf(1))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        pytest.param("x1 + x2", "column 4", id="bad-operator"),
        pytest.param("(x1 & x2", "expected ')'", id="unclosed"),
        pytest.param("x0", "column 1", id="x0"),
        pytest.param("at_least(3, x1, x2)", "level 3 is outside 1..2", id="level-too-high"),
        pytest.param("x1 x2", "the end", id="trailing"),
    ],
)
def test_parse_errors_name_the_place(text, message):
    with pytest.raises(ConfidenceError, match=re.escape(message)):
        parse(text)


@pytest.mark.parametrize("text", READ_ONCE + REPEATED)
def test_exact_risk_matches_brute_force_enumeration(text):
    risks = [0.1, 0.2, 0.05, 0.3]
    assert exact_risk(parse(text), risks) == pytest.approx(
        brute_force_risk(parse(text), risks), rel=1e-13
    )


@pytest.mark.parametrize("text", READ_ONCE)
def test_paper_rule_is_exact_for_read_once_expressions(text):
    risks = [0.1, 0.2, 0.05, 0.3]
    assert rule_risk(parse(text), risks) == pytest.approx(exact_risk(parse(text), risks), rel=1e-13)


@pytest.mark.parametrize("text", OVERCLAIMED)
def test_paper_rule_can_overclaim_when_an_input_is_used_twice(text):
    risks = [0.1, 0.2, 0.05]
    assert rule_risk(parse(text), risks) < exact_risk(parse(text), risks)


@pytest.mark.parametrize("text", UNDERCLAIMED)
def test_paper_rule_can_also_underclaim_when_an_input_is_used_twice(text):
    risks = [0.1, 0.2, 0.05]
    assert rule_risk(parse(text), risks) > exact_risk(parse(text), risks)


def test_input_used_twice_is_counted_once():
    # x1 | (x1 & x2) misses exactly when x1 does: risk r1, not r1 (r1 + r2 - r1 r2)
    expr = parse("(x1 | (x1 & x2))")
    assert exact_risk(expr, [EXAMPLE_RISK, EXAMPLE_RISK]) == pytest.approx(EXAMPLE_RISK, rel=1e-13)
    assert rule_risk(expr, [EXAMPLE_RISK, EXAMPLE_RISK]) == pytest.approx(2e-6, rel=1e-3)


def test_exact_risk_keeps_tiny_risks():
    assert exact_risk(parse("((x1 | x2) | x3)"), [1e-8, 1e-8, 1e-8]) == pytest.approx(
        1e-24, rel=1e-13
    )


def test_exact_risk_ignores_inputs_the_expression_does_not_read():
    assert exact_risk(parse("(x1 | x3)"), [0.1, 0.9, 0.2]) == pytest.approx(0.02, rel=1e-14)


def test_an_expression_needs_its_inputs():
    with pytest.raises(ConfidenceError, match="reads x3 but only 2 inputs"):
        exact_risk(parse("(x1 | x3)"), [0.1, 0.2])


def test_pattern_probabilities_sum_to_one():
    probs = pattern_probabilities([0.1, 0.2, 0.3])
    assert math.fsum(probs.tolist()) == pytest.approx(1.0, rel=1e-15)
    assert probs[0] == pytest.approx(0.9 * 0.8 * 0.7)  # pattern 0: nobody misses


def test_failure_patterns_of_a_union_need_both_misses():
    got = failure_patterns(parse("(x1 | x2)"), miss_patterns(2))
    assert got.tolist() == [False, False, False, True]


WORKED = [CI.from_risk(5.3, 14.1, EXAMPLE_RISK), CI.from_risk(4.4, 13.6, EXAMPLE_RISK)]


@pytest.mark.parametrize(
    ("text", "lower", "upper"),
    [
        pytest.param("(x1 & x2)", 5.3, 13.6, id="intersection"),
        pytest.param("(x1 | x2)", 4.4, 14.1, id="union"),
        pytest.param("at_least(2, x1, x2)", 5.3, 13.6, id="at-least-2"),
        pytest.param("at_least(1, x1, x2)", 4.4, 14.1, id="at-least-1"),
    ],
)
def test_evaluate_gives_bounds_and_exact_risk(text, lower, upper):
    got = evaluate(parse(text), WORKED)
    assert (got.lower, got.upper) == (lower, upper)
    assert got.risk == exact_risk(parse(text), [EXAMPLE_RISK, EXAMPLE_RISK])


def test_evaluate_with_the_paper_rule():
    got = evaluate(parse("(x1 | (x1 & x2))"), WORKED, risk="rule")
    assert got.risk == rule_risk(parse("(x1 | (x1 & x2))"), [EXAMPLE_RISK, EXAMPLE_RISK])


@pytest.mark.parametrize(
    ("text", "bounds"),
    [
        pytest.param("((x1 & x2) & x3)", None, id="intersection-stays-empty"),
        pytest.param("((x1 & x2) | x3)", (0.0, 5.0), id="union-ignores-empty"),
        pytest.param("(x1 | (x1 & x2))", (0.0, 1.0), id="repeated-input"),
        pytest.param("at_least(1, (x1 & x2), x3)", (0.0, 5.0), id="relaxed-ignores-empty"),
        pytest.param("at_least(2, (x1 & x2), x3)", None, id="relaxed-too-few"),
    ],
)
def test_evaluate_treats_an_empty_step_as_the_empty_set(text, bounds):
    got = evaluate(parse(text), [CI(0, 1, 0.9), CI(2, 3, 0.9), CI(0, 5, 0.9)])
    assert (None if got.is_empty else (got.lower, got.upper)) == bounds


def test_evaluate_rejects_an_unknown_risk_rule():
    with pytest.raises(ConfidenceError, match="risk='paper'"):
        evaluate(parse("x1"), WORKED, risk="paper")


def test_at_least_node_text():
    assert str(AtLeast(2, (Leaf(0), Leaf(1), Leaf(2)))) == "at_least(2, x1, x2, x3)"


UNDERFLOWING_RISK = 1e-200  # two of them: the product 1e-400 is below the smallest float


@pytest.mark.parametrize(
    "compute",
    [
        pytest.param(lambda: exact_risk(parse("x1 | x2"), [UNDERFLOWING_RISK] * 2), id="exact"),
        pytest.param(lambda: rule_risk(parse("x1 | x2"), [UNDERFLOWING_RISK] * 2), id="rule"),
        pytest.param(
            lambda: evaluate(parse("x1 | x2"), [CI.from_risk(0, 1, UNDERFLOWING_RISK)] * 2).risk,
            id="evaluate",
        ),
        pytest.param(
            lambda: evaluate(
                parse("at_least(1, x1, x2)"), [CI.from_risk(0, 1, UNDERFLOWING_RISK)] * 2
            ).risk,
            id="evaluate-at-least",
        ),
    ],
)
def test_a_positive_risk_that_underflows_is_never_rounded_to_zero(compute):
    assert compute() > 0.0


@pytest.mark.parametrize("compute", [pattern_probabilities, pattern_probabilities_python])
def test_a_pattern_of_positive_probability_never_rounds_to_zero(compute):
    probs = list(compute([UNDERFLOWING_RISK, UNDERFLOWING_RISK, 0.5]))
    assert all(p > 0.0 for p in probs)
    assert list(compute([0.0, 0.5]))[1] == 0.0  # a certain input never misses: exactly 0
