"""Confidence bookkeeping: joint risks, failure families, supports and fresh risks."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from cdci_gen import CI, ObjectiveUnreachable, best_combination
from cdci_gen.algebra import candidate_table, eligible_candidates
from cdci_gen.observer.bookkeeping import (
    LEANS_ON_PAST,
    MAX_EXACT_INPUTS,
    Event,
    essential_inputs,
    family_failure,
    footprint,
    fresh_risk,
    independent_risk,
    joint_risk,
    merge_events,
    union_risk,
)

# The paper's railway (section 4.2.3; models/railway.py): predictor 1 - 3e-4,
# sensor 1 - 1e-4, objectives 1 - 1e-4 and 1 - 1e-5.
PREDICTED_RISK = 3e-4
SENSOR_RISK = 1e-4
OBJECTIVE = 1 - 1e-4
TIGHT_OBJECTIVE = 1 - 1e-5

A, B, C = frozenset({"a"}), frozenset({"b"}), frozenset({"c"})


def all_fail(n: int) -> np.ndarray:
    """The failure truth table of the union of n inputs (fails only if all do)."""
    table = np.zeros(2**n, dtype=bool)
    table[-1] = True
    return table


def any_fails(n: int) -> np.ndarray:
    """The failure truth table of the intersection of n inputs (fails if any does)."""
    table = np.ones(2**n, dtype=bool)
    table[0] = False
    return table


@pytest.mark.parametrize(
    ("risks", "supports", "expected"),
    [
        pytest.param([1e-4] * 3, [A, B, C], 1 - (1 - 1e-4) ** 3, id="disjoint-product"),
        pytest.param([1e-4] * 3, [A, A | B, C], 1 - (1 - 2e-4) * (1 - 1e-4), id="overlap-sum"),
        pytest.param([1e-4] * 3, [A, C, A | C], 3e-4, id="bridge-merges-groups"),
        pytest.param([0.0, 1e-4], [A, A], 1e-4, id="certain-ignored"),
        pytest.param([0.7, 0.6], [A, A], 1.0, id="capped-at-one"),
    ],
)
def test_joint_risk_groups_by_support(risks, supports, expected):
    assert joint_risk(risks, supports) == pytest.approx(expected, rel=1e-12)


def test_joint_risk_keeps_tiny_risks():
    assert independent_risk([1e-20, 1e-20]) == pytest.approx(2e-20, rel=1e-12)
    assert joint_risk([1e-300], [A]) == 1e-300


BOX = Event("box", 3e-4, A | B)
GPS = Event("gps@1", SENSOR_RISK, C)
MASS = Event("M", 1e-5, B)


@pytest.mark.parametrize(
    ("events", "expected"),
    [
        pytest.param([BOX, BOX, BOX], 3e-4, id="one-event-thrice-counts-once"),
        pytest.param([BOX, GPS], 1 - (1 - 3e-4) * (1 - SENSOR_RISK), id="disjoint-independent"),
        pytest.param([BOX, MASS], 3e-4 + 1e-5, id="overlapping-support-adds"),
        pytest.param([BOX._replace(covers=frozenset({"M"})), MASS], 3e-4, id="covered-left-out"),
        pytest.param([Event("a", 0.6, A), Event("b", 0.7, A)], 1.0, id="capped-at-one"),
        pytest.param([], 0.0, id="nothing-certain"),
    ],
)
def test_union_risk_counts_each_distinct_event_once(events, expected):
    assert union_risk(events) == pytest.approx(expected, rel=1e-12)


def test_merged_events_are_the_union_of_the_lists_in_first_seen_order():
    assert merge_events([(BOX, GPS), (GPS, MASS), (BOX,)]) == (BOX, GPS, MASS)


@pytest.mark.parametrize("kind", ["union", "intersection"])
def test_fixed_kinds_take_any_number_of_inputs(kind):
    """Closed forms, no 2**n table: 60 inputs are immediate."""
    n = 60
    essential, fresh = footprint(kind, (SENSOR_RISK,) * n, OBJECTIVE, (SENSOR_RISK,) * n)
    assert essential == tuple(range(n))
    expected = SENSOR_RISK**n if kind == "union" else n * SENSOR_RISK
    assert fresh == pytest.approx(expected, rel=1e-9)
    assert 0.0 < fresh


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("kind", ["union", "intersection"])
def test_fixed_kinds_bound_their_truth_tables(kind, n):
    own = tuple(0.01 * (k + 1) for k in range(n))
    for fresh in (own, (LEANS_ON_PAST, *own[1:])):  # the first leaning on the past, or not
        table = all_fail(n) if kind == "union" else any_fails(n)
        exact = fresh_risk(table, fresh)
        assert footprint(kind, own, OBJECTIVE, fresh)[1] >= exact * (1 - 1e-12)


def test_the_railway_speed_correction_fails_only_with_its_radar():
    """Objective 1 - 1e-4: the sensor alone or its union with the prediction (§5)."""
    for selection in ("aware", "paper"):
        failure = family_failure([PREDICTED_RISK, SENSOR_RISK], OBJECTIVE, selection)
        assert essential_inputs(failure, 2) == [1]
        assert fresh_risk(failure, [LEANS_ON_PAST, SENSOR_RISK]) == SENSOR_RISK


def test_a_union_needs_both_inputs_and_fails_only_when_both_do():
    """Objective 1 - 1e-5: only the union reaches it (risk 3e-8)."""
    failure = family_failure([PREDICTED_RISK, SENSOR_RISK], TIGHT_OBJECTIVE, "aware")
    assert list(failure) == list(all_fail(2))
    assert essential_inputs(failure, 2) == [0, 1]
    assert fresh_risk(failure, [LEANS_ON_PAST, SENSOR_RISK]) == SENSOR_RISK


def test_an_intersection_with_the_past_leaves_no_fresh_guarantee():
    assert fresh_risk(any_fails(2), [LEANS_ON_PAST, SENSOR_RISK]) == 1.0


def test_three_accelerometers_fail_together_only_when_two_do():
    """1 - 1e-6 from three 1 - 1e-4 sensors: about 3e-8, at least two must miss."""
    failure = family_failure([SENSOR_RISK] * 3, 1 - 1e-6, "aware")
    risk = fresh_risk(failure, [SENSOR_RISK] * 3)
    assert 2e-8 < risk < 4e-8
    assert not failure[0b001] and failure[0b011]


def test_footprint_is_unknown_beyond_the_enumerated_sizes():
    n = MAX_EXACT_INPUTS + 1
    essential, fresh = footprint("aware", (SENSOR_RISK,) * n, OBJECTIVE, (LEANS_ON_PAST,) * n)
    assert essential == tuple(range(n)) and fresh == 1.0


def test_a_certain_fresh_input_makes_a_union_certain():
    assert fresh_risk(all_fail(2), [LEANS_ON_PAST, 0.0]) == 0.0
    assert math.isclose(fresh_risk(all_fail(3), [LEANS_ON_PAST, 0.1, 0.2]), 0.02)


@pytest.mark.parametrize("selection", ["aware", "paper"])
def test_the_family_bookkept_is_the_one_best_combination_chose_from(selection):
    """One computation of the family for both (numpy and Python sums may differ by an ulp)."""
    rng = random.Random(9)
    for _ in range(300):
        n = rng.randint(2, 5)
        risks = tuple(10 ** rng.uniform(-6, -1) for _ in range(n))
        objective = rng.choice([0.99, 0.999, 1 - 1e-4, 1 - 1e-6, 1 - 1e-8])
        table = candidate_table(n, "paper")
        members = eligible_candidates(risks, objective, selection=selection)
        expected = table.fails[list(members)].any(axis=0)
        assert (family_failure(risks, objective, selection) == expected).all()
        intervals = [CI.from_risk(-1.0 - k, 1.0 + k, r) for k, r in enumerate(risks)]
        try:
            _, expression = best_combination(intervals, objective, selection=selection)
        except ObjectiveUnreachable:
            assert members == ()
            continue
        assert table.texts.index(expression) in members
