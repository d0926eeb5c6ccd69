"""Specification of cdci_gen.algebra.combination: the paper's correction search."""

import itertools
import math
import random

import numpy as np
import pytest

import cdci_gen.algebra.combination as combination
from cdci_gen import CI, CdciError, ObjectiveUnreachable, best_combination
from cdci_gen.algebra import (
    candidate_table,
    evaluate,
    exact_risk,
    meets_objective,
    objective_threshold,
    parse,
)
from cdci_gen.errors import ConfidenceError

# The paper's worked example of section 3.2 (docs/correction.md §3): three intervals, each 1 - 1e-3.
EXAMPLE_RISK = 1e-3
X1 = (5.3, 14.1)
X2 = (4.4, 13.6)
X3 = (3.9, 15.4)
EXAMPLE_OBJECTIVE = 1 - 1e-6
EXAMPLE_ANSWER = ("(x1 | x2)", (4.4, 14.1))

r = EXAMPLE_RISK
INTERSECTION_RISK = 1 - (1 - r) ** 2  # "1 - 2e-3"
UNION_RISK = r**2  # "1 - 1e-6"
WORKED_TABLE = {
    "x1": (X1, r),
    "x2": (X2, r),
    "x3": (X3, r),
    "(x1 & x2)": ((5.3, 13.6), INTERSECTION_RISK),
    "(x1 & x3)": ((5.3, 14.1), INTERSECTION_RISK),
    "(x2 & x3)": ((4.4, 13.6), INTERSECTION_RISK),
    "(x1 | x2)": ((4.4, 14.1), UNION_RISK),
    "(x1 | x3)": ((3.9, 15.4), UNION_RISK),
    "(x2 | x3)": ((3.9, 15.4), UNION_RISK),
    "((x1 & x2) & x3)": ((5.3, 13.6), 1 - (1 - r) ** 3),  # "1 - 3e-3"
    "((x1 | x2) | x3)": ((3.9, 15.4), r**3),  # "1 - 1e-9"
    "((x1 & x2) | x3)": ((3.9, 15.4), INTERSECTION_RISK * r),  # "1 - 2e-6 (+1e-9)"
    "((x1 & x3) | x2)": ((4.4, 14.1), INTERSECTION_RISK * r),
    "((x2 & x3) | x1)": ((4.4, 14.1), INTERSECTION_RISK * r),
    "((x1 | x2) & x3)": ((4.4, 14.1), 1 - (1 - UNION_RISK) * (1 - r)),  # "(1-1e-6)(1-1e-3)"
    "((x1 | x3) & x2)": ((4.4, 13.6), 1 - (1 - UNION_RISK) * (1 - r)),
    "((x2 | x3) & x1)": ((5.3, 14.1), 1 - (1 - UNION_RISK) * (1 - r)),
}

# Railway correction (the paper's section 4.2.3; docs/railway-study.md).
PREDICTOR_RISK = 3e-4
SENSOR_RISK = 1e-4
OBJECTIVE_PV = 1 - 1e-4
OBJECTIVE_HIGH = 1 - 1e-5
UNION_BOUND_HIGH = 3e-8  # "the union, >= 1 - 3e-8"
ACCELEROMETER_RISK = 1e-4
OBJECTIVE_ACCELERATION = 1 - 1e-6
ACCELERATION_BOUND = 2e-8  # ">= 1 - 2e-8 via an intersection then a union"


def worked_inputs():
    return [CI.from_risk(*X1, r), CI.from_risk(*X2, r), CI.from_risk(*X3, r)]


def test_worked_example_has_the_papers_seventeen_combinations():
    table = candidate_table(3)
    assert sorted(map(str, table.exprs)) == sorted(WORKED_TABLE)


@pytest.mark.parametrize("expression", list(WORKED_TABLE))
def test_worked_example_row(expression):
    (lower, upper), risk = WORKED_TABLE[expression]
    table = candidate_table(3)
    c = [str(e) for e in table.exprs].index(expression)
    lo, hi, empty = table.bounds_numpy([X1[0], X2[0], X3[0]], [X1[1], X2[1], X3[1]])
    assert (lo[c], hi[c], empty[c]) == (lower, upper, False)
    assert table.risks([r, r, r])[c] == pytest.approx(risk, rel=1e-12)


def test_worked_example_answer():
    ci, expression = best_combination(worked_inputs(), EXAMPLE_OBJECTIVE)
    assert (expression, (ci.lower, ci.upper)) == EXAMPLE_ANSWER
    assert ci.risk == pytest.approx(UNION_RISK, rel=1e-12)


def railway_p(predicted, sensor):
    return [CI.from_risk(*predicted, PREDICTOR_RISK), CI.from_risk(*sensor, SENSOR_RISK)]


def test_railway_sensor_alone_at_objective_1e_4():
    ci, expression = best_combination(railway_p((-10.0, 10.0), (1.5, 6.5)), OBJECTIVE_PV)
    assert expression == "x2"
    assert (ci.lower, ci.upper, ci.risk) == (1.5, 6.5, SENSOR_RISK)


def test_railway_union_at_objective_1e_5():
    ci, expression = best_combination(railway_p((-10.0, 10.0), (1.5, 6.5)), OBJECTIVE_HIGH)
    assert expression == "(x1 | x2)"
    assert (ci.lower, ci.upper) == (-10.0, 10.0)
    assert ci.risk == pytest.approx(UNION_BOUND_HIGH, rel=1e-12)


def test_railway_three_accelerometers_intersection_then_union():
    accelerometers = [
        CI.from_risk(0.0, 0.1, ACCELEROMETER_RISK),
        CI.from_risk(0.02, 0.12, ACCELEROMETER_RISK),
        CI.from_risk(0.01, 0.11, ACCELEROMETER_RISK),
    ]
    ci, expression = best_combination(accelerometers, OBJECTIVE_ACCELERATION)
    assert expression == "((x1 & x2) | x3)"
    assert (ci.lower, ci.upper) == (0.01, 0.11)
    assert ci.risk <= ACCELERATION_BOUND


@pytest.mark.parametrize(
    "objective",
    [
        pytest.param(0.9999, id="literal-0.9999"),
        pytest.param(1 - 1e-4, id="1-1e-4"),
        pytest.param(1 - SENSOR_RISK, id="1-sensor-risk"),
    ],
)
def test_sensor_of_risk_1e_4_meets_objective_1e_4_despite_rounding(objective):
    assert SENSOR_RISK > 1 - objective  # 0.9999 is 1 - 1e-4 only up to rounding
    ci, _ = best_combination([CI.from_risk(0.0, 1.0, SENSOR_RISK)], objective)
    assert ci.risk == SENSOR_RISK


def test_a_risk_one_confidence_ulp_above_the_objective_does_not_meet_it():
    risk = (1 - OBJECTIVE_PV) + math.ulp(OBJECTIVE_PV)
    assert not meets_objective(risk, OBJECTIVE_PV)
    with pytest.raises(ObjectiveUnreachable):
        best_combination([CI.from_risk(0.0, 1.0, risk)], OBJECTIVE_PV)


@pytest.mark.parametrize(
    ("objective", "written_risk"),
    [
        pytest.param(0.75, 0.25, id="0.75"),
        pytest.param(0.9999, 1e-4, id="0.9999"),
        pytest.param(1 - 1e-6, 1e-6, id="1-1e-6"),
        pytest.param(1 - 1e-16, 1e-16, id="1-1e-16"),
    ],
)
def test_objective_threshold_is_one_part_in_1e13_above_the_written_objectives_risk(
    objective, written_risk
):
    """The objective's risk is 1 - repr(b) in decimal; the tolerance is relative to it."""
    threshold = objective_threshold(objective)
    assert written_risk <= threshold <= written_risk * (1 + 1.01e-13)


def test_the_papers_worked_example_written_with_confidences_gives_its_answer():
    """CI(..., 1 - 1e-3) reads its confidence as the decimal 0.999: (x1 | x2) meets 1 - 1e-6.

    With the float risk 1 - 0.999 = 1.0000000000000009e-3 and a tolerance of a
    few ulps, the union's risk landed above the objective's and the search
    returned the wider ((x1 | x2) | x3).
    """
    inputs = [CI(lo, hi, 1 - 1e-3) for lo, hi in ((5.3, 14.1), (4.4, 13.6), (3.9, 15.4))]
    ci, expression = best_combination(inputs, 1 - 1e-6)
    assert expression == "(x1 | x2)"
    assert (ci.lower, ci.upper) == (4.4, 14.1)


@pytest.mark.parametrize(
    "confidence",
    [0.9, 0.999, 0.9999, 1 - 1e-8, 1 - 3e-4, 0.99999999999],
)
def test_an_interval_meets_an_objective_equal_to_its_own_confidence(confidence):
    ci, expression = best_combination([CI(0.0, 1.0, confidence)], confidence)
    assert expression == "x1"


@pytest.mark.parametrize(
    ("objective", "risk"),
    [
        pytest.param(1 - 1e-16, 1.6e-16, id="1-1e-16"),
        pytest.param(1 - 2e-16, 2.7e-16, id="1-2e-16"),
        pytest.param(1 - 3e-16, 3.5e-16, id="1-3e-16"),
    ],
)
def test_near_one_a_risk_well_above_the_objectives_is_refused(objective, risk):
    """Half an ulp of b near 1 would admit risks up to 1.5 times the objective's (t2)."""
    assert not meets_objective(risk, objective)
    with pytest.raises(ObjectiveUnreachable):
        best_combination([CI.from_risk(0.0, 1.0, risk)], objective)


def test_unreachable_objective_says_what_is_reachable():
    with pytest.raises(ObjectiveUnreachable, match=r"0\.99999.*best reachable is risk 3e-08"):
        best_combination(railway_p((-10.0, 10.0), (1.5, 6.5)), 1 - 1e-8)


def test_unreachable_is_a_cdci_error():
    assert issubclass(ObjectiveUnreachable, CdciError)


@pytest.mark.parametrize(
    "objective",
    [
        pytest.param(0.0, id="zero"),
        pytest.param(1.0, id="one"),
        pytest.param(1.5, id="above-one"),
        pytest.param(math.nan, id="nan"),
        pytest.param("high", id="not-a-number"),
    ],
)
def test_bad_objective_is_a_cdci_error_naming_it(objective):
    with pytest.raises(ConfidenceError, match="objective="):
        best_combination(worked_inputs(), objective)


@pytest.mark.parametrize(
    ("intervals", "message"),
    [
        pytest.param([], "no intervals", id="none"),
        pytest.param([CI(0, 1, 0.9), (0, 1)], "x2 is a tuple", id="not-a-ci"),
        pytest.param([CI(0, 1, 0.9) & CI(2, 3, 0.9)], "x1 is the empty", id="empty"),
    ],
)
def test_bad_inputs_are_named(intervals, message):
    with pytest.raises(ConfidenceError, match=message):
        best_combination(intervals, 0.5)


@pytest.mark.parametrize(
    "options",
    [
        pytest.param({"selection": "greedy"}, id="selection"),
        pytest.param({"search": "all"}, id="search"),
    ],
)
def test_unknown_option_is_an_error(options):
    with pytest.raises(ConfidenceError, match="is neither"):
        best_combination(worked_inputs(), 0.5, **options)


def test_paper_search_is_limited_to_seven_inputs_extended_is_not():
    eight = [CI.from_risk(i, i + 2.0, 1e-3) for i in range(8)]
    with pytest.raises(ConfidenceError, match="search='extended'"):
        best_combination(eight, EXAMPLE_OBJECTIVE)
    ci, _ = best_combination(eight, EXAMPLE_OBJECTIVE, search="extended")
    assert ci.risk <= objective_threshold(EXAMPLE_OBJECTIVE)


def test_single_input_is_returned_when_it_suffices():
    ci, expression = best_combination([CI(1.0, 2.0, 0.99)], 0.9)
    assert (expression, ci.lower, ci.upper) == ("x1", 1.0, 2.0)


def test_equal_widths_go_to_the_lower_risk():
    # prediction inside the sensor: the union is the sensor interval with risk 3e-8
    ci, expression = best_combination(railway_p((2.0, 4.0), (1.5, 6.5)), OBJECTIVE_PV)
    assert expression == "(x1 | x2)"
    assert ci.risk == pytest.approx(PREDICTOR_RISK * SENSOR_RISK, rel=1e-12)


def test_empty_intersection_discards_the_combination():
    ci, expression = best_combination([CI(0.0, 1.0, 0.9), CI(2.0, 3.0, 0.9)], 0.5)
    assert expression in ("x1", "x2")


def naive_paper_enumeration(intervals):
    """Every subset, operation sequence and ordering, left to right (section 3.2).

    A combination with an empty intersection at any step is discarded.
    """
    out = []
    n = len(intervals)
    for size in range(1, n + 1):
        for perm in itertools.permutations(range(n), size):
            for ops in itertools.product("&|", repeat=size - 1):
                acc, text, discarded = intervals[perm[0]], f"x{perm[0] + 1}", False
                for op, j in zip(ops, perm[1:], strict=True):
                    acc = (acc & intervals[j]) if op == "&" else (acc | intervals[j])
                    discarded = discarded or acc.is_empty
                    text = f"({text} {op} x{j + 1})"
                if not discarded:
                    out.append((acc, text))
    return out


def random_inputs(rng, n, risks=None):
    out = []
    for i in range(n):
        lo = rng.uniform(-1.0, 1.0)
        risk = risks[i] if risks else rng.choice([1e-4, 3e-4, 1e-3, 0.01, 0.05])
        out.append(CI.from_risk(lo, lo + rng.uniform(0.2, 2.0), risk))
    return out


@pytest.mark.parametrize("n", [2, 3, 4])
def test_the_table_s_bounds_over_many_runs_are_each_run_s_own(n):
    rng = random.Random(10 + n)
    runs = [random_inputs(rng, n) for _ in range(25)]
    lowers = [[iv.lower for iv in run] for run in runs]
    uppers = [[iv.upper for iv in run] for run in runs]
    table = candidate_table(n)
    lo, hi, empty = table.bounds_numpy(np.transpose(lowers), np.transpose(uppers))
    for k in range(len(runs)):
        own = table.bounds_numpy(lowers[k], uppers[k])
        assert all(bool((mine[:, k] == theirs).all()) for mine, theirs in zip(
            (lo, hi, empty), own, strict=True))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_table_denotes_exactly_the_papers_enumeration(n):
    rng = random.Random(n)
    intervals = random_inputs(rng, n, risks=[0.011, 0.023, 0.037, 0.041][:n])
    table = candidate_table(n)
    lo, hi, empty = table.bounds_numpy(
        [iv.lower for iv in intervals], [iv.upper for iv in intervals]
    )
    risks = table.risks([iv.risk for iv in intervals])
    ours = {(lo[c], hi[c], f"{risks[c]:.12e}") for c in range(len(table.exprs)) if not empty[c]}
    naive = {
        (iv.lower, iv.upper, f"{iv.risk:.12e}") for iv, _ in naive_paper_enumeration(intervals)
    }
    assert ours == naive


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_best_combination_is_the_narrowest_of_the_naive_enumeration(n):
    rng = random.Random(100 + n)
    for _ in range(40):
        intervals = random_inputs(rng, n)
        objective = rng.choice([0.99, 0.999, 1 - 1e-4, 1 - 1e-6])
        threshold = objective_threshold(objective)
        qualified = [iv for iv, _ in naive_paper_enumeration(intervals) if iv.risk <= threshold]
        if not qualified:
            with pytest.raises(ObjectiveUnreachable):
                best_combination(intervals, objective)
            continue
        ci, expression = best_combination(intervals, objective)
        assert ci.width == min(iv.width for iv in qualified)
        assert ci.risk == pytest.approx(
            min(iv.risk for iv in qualified if iv.width == ci.width), rel=1e-12
        )
        again = evaluate(parse(expression), intervals)
        assert (again.lower, again.upper) == (ci.lower, ci.upper)


@pytest.mark.parametrize("selection", ["paper", "aware"])
@pytest.mark.parametrize("search", ["paper", "extended"])
@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_python_and_numpy_paths_agree(monkeypatch, n, search, selection):
    rng = random.Random(7 * n)
    cases = [(random_inputs(rng, n), rng.choice([0.99, 0.999, 1 - 1e-6])) for _ in range(15)]

    def run(python_max_n):
        monkeypatch.setattr(combination, "PYTHON_MAX_N", python_max_n)
        combination.search_plan.cache_clear()
        out = []
        for intervals, objective in cases:
            try:
                out.append(
                    best_combination(intervals, objective, selection=selection, search=search)
                )
            except ObjectiveUnreachable:
                out.append(None)
        return out

    python, numpy = run(99), run(0)
    for a, b in zip(python, numpy, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            assert (a[0].lower, a[0].upper, a[1]) == (b[0].lower, b[0].upper, b[1])
            assert a[0].risk == pytest.approx(b[0].risk, rel=1e-13)


def test_candidate_tables_are_built_once_per_n():
    assert candidate_table(4) is candidate_table(4)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_every_candidate_reads_each_input_at_most_once(n):
    for expr in candidate_table(n).exprs:
        leaves = expr._leaves()
        assert len(leaves) == len(set(leaves))


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_table_risks_match_the_exact_risk_of_each_expression(n):
    risks = [0.01 * (i + 1) for i in range(n)]
    table = candidate_table(n, "extended")
    got = table.risks(risks)
    for c, expr in enumerate(table.exprs):
        assert got[c] == pytest.approx(exact_risk(expr, risks), rel=1e-12), str(expr)


def test_extended_search_finds_a_relaxed_intersection_the_paper_cannot_express():
    # five staggered readings, objective 1 - 1e-7: "3 of 5 hold" is no chain of & and |
    readings = [CI.from_risk(0.1 * i, 0.1 * i + 1.0, EXAMPLE_RISK) for i in range(5)]
    paper, _ = best_combination(readings, 1 - 1e-7)
    ci, expression = best_combination(readings, 1 - 1e-7, search="extended")
    assert expression == "at_least(3, x1, x2, x3, x4, x5)"
    assert (ci.lower, ci.upper) == (0.2, 1.2)
    assert ci.width < paper.width
    assert ci.risk <= objective_threshold(1 - 1e-7)


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_extended_search_is_never_wider_than_the_papers_up_to_six_inputs(n):
    rng = random.Random(300 + n)
    for _ in range(30):
        intervals = random_inputs(rng, n)
        objective = rng.choice([0.99, 0.999, 1 - 1e-6])
        try:
            paper, _ = best_combination(intervals, objective)
        except ObjectiveUnreachable:
            continue
        extended, _ = best_combination(intervals, objective, search="extended")
        assert extended.width <= paper.width
        assert extended.risk <= objective_threshold(objective)


@pytest.mark.parametrize(
    ("n", "risk", "search"),
    [
        pytest.param(7, 1e-50, "extended", id="extended-7"),
        pytest.param(6, 1e-60, "extended", id="extended-6"),
        pytest.param(6, 1e-60, "paper", id="paper-6"),
    ],
)
def test_a_combination_whose_risk_underflows_is_never_reported_at_zero(n, risk, search):
    intervals = [CI.from_risk(0.0, 1.0, risk) for _ in range(n)]
    for selection in ("paper", "aware"):
        ci, _ = best_combination(intervals, 0.9, search=search, selection=selection)
        assert ci.risk > 0.0


@pytest.mark.parametrize("selection", ["paper", "aware"])
@pytest.mark.parametrize("search", ["paper", "extended"])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_search_checked_is_best_combination_on_the_intervals_floats(n, search, selection):
    rng = random.Random(500 + n)
    unreachable = 0
    for _ in range(25):
        intervals = random_inputs(rng, n)
        objective = rng.choice([0.99, 0.999, 1 - 1e-6, 1 - 1e-12])
        found = combination.search_checked(
            [iv.lower for iv in intervals],
            [iv.upper for iv in intervals],
            tuple(iv.risk for iv in intervals),
            objective_threshold(objective),
            selection,
            search,
        )
        try:
            ci, expression = best_combination(
                intervals, objective, selection=selection, search=search
            )
        except ObjectiveUnreachable:
            assert found is None
            unreachable += 1
            continue
        assert found == (ci.lower, ci.upper, ci.risk, expression)
    assert unreachable < 25
