"""Specification of cdci_gen.algebra.interval: CI and the rules (9)-(12)."""

import math
import random
import re
from fractions import Fraction

import numpy as np
import pytest

from cdci_gen import CI, CdciError, intersect_dependent, union_dependent
from cdci_gen.algebra import joint_risk_dependent, joint_risk_independent
from cdci_gen.algebra.interval import and_risk, or_risk
from cdci_gen.errors import ConfidenceError

SENSOR_RISK = 1e-4  # railway sensors and initial box: 1 - 1e-4 (models/railway.py)
PREDICTOR_RISK = 3e-4  # railway prediction: (1 - 1e-4)^3 >= 1 - 3e-4


def test_stores_the_risk_of_a_confidence():
    ci = CI(1.0, 2.0, 0.75)
    assert (ci.lower, ci.upper, ci.risk, ci.confidence) == (1.0, 2.0, 0.25, 0.75)


def test_from_risk_keeps_risks_no_confidence_can_hold():
    ci = CI.from_risk(0.0, 1.0, 1e-20)
    assert ci.risk == 1e-20
    assert ci.confidence == 1.0  # the float confidence is lost; the risk is not


def test_confidence_one_is_a_guaranteed_interval():
    assert CI(0.0, 1.0, 1.0).risk == 0.0


def test_union_of_five_sensor_intervals_prints_its_risk_1e_20():
    ci = CI.from_risk(0.0, 1.0, SENSOR_RISK)
    union = ci | ci | ci | ci | ci
    assert union.risk == pytest.approx(1e-20, rel=1e-14)
    assert Fraction(union.risk) >= Fraction(SENSOR_RISK) ** 5  # rounded up, never below
    assert re.search(r"risk=1\.00000000000000\d*e-20\)", repr(union))


def test_width():
    assert CI(-1.5, 2.0, 0.9).width == 3.5


@pytest.mark.parametrize(
    ("lower", "upper", "confidence", "field"),
    [
        pytest.param(math.nan, 1.0, 0.9, "lower", id="nan-lower"),
        pytest.param(0.0, math.inf, 0.9, "upper", id="inf-upper"),
        pytest.param(2.0, 1.0, 0.9, "lower=2.0 is above upper=1.0", id="inverted"),
        pytest.param(0.0, 1.0, 0.0, "confidence=0.0", id="confidence-0"),
        pytest.param(0.0, 1.0, 1.5, "confidence=1.5", id="confidence-above-1"),
        pytest.param(0.0, 1.0, math.nan, "confidence=nan", id="confidence-nan"),
        pytest.param(0.0, 1.0, "high", "confidence='high'", id="confidence-not-a-number"),
    ],
)
def test_rejects_bad_construction_naming_the_value(lower, upper, confidence, field):
    with pytest.raises(ConfidenceError, match=field):
        CI(lower, upper, confidence)


@pytest.mark.parametrize("risk", [pytest.param(-1e-9, id="negative"), pytest.param(1.0, id="one")])
def test_from_risk_rejects_risk_outside_0_1(risk):
    with pytest.raises(CdciError, match="risk="):
        CI.from_risk(0.0, 1.0, risk)


@pytest.mark.parametrize(
    ("x", "inside"),
    [
        pytest.param(1.0, True, id="lower-end"),
        pytest.param(2.0, True, id="upper-end"),
        pytest.param(1.5, True, id="interior"),
        pytest.param(0.999, False, id="below"),
        pytest.param(2.001, False, id="above"),
    ],
)
def test_contains_closed_interval(x, inside):
    assert CI(1.0, 2.0, 0.9).contains(x) is inside


def test_contains_is_vectorised():
    got = CI(1.0, 2.0, 0.9).contains(np.array([[0.0, 1.0], [1.5, 3.0]]))
    np.testing.assert_array_equal(got, [[False, True], [True, False]])


def test_independent_intersection_eq9_risk_without_cancellation():
    a, b = CI.from_risk(0.0, 2.0, 1e-17), CI.from_risk(1.0, 3.0, 2e-17)
    got = a & b
    assert (got.lower, got.upper) == (1.0, 2.0)
    assert got.risk == pytest.approx(3e-17, rel=1e-15)  # 1 - (1-r1)(1-r2) would give 0


def test_independent_union_eq10_is_the_hull_of_disjoint_intervals():
    got = CI.from_risk(2.0, 3.0, 0.1) | CI.from_risk(4.0, 5.0, 0.2)
    assert (got.lower, got.upper) == (2.0, 5.0)
    assert got.risk == pytest.approx(0.02, rel=1e-15)


def test_union_of_tiny_risks_never_rounds_to_zero():
    got = CI.from_risk(0.0, 1.0, 1e-200) | CI.from_risk(0.0, 1.0, 1e-200)
    assert got.risk > 0.0


def test_dependent_intersection_eq11_sums_risks():
    got = intersect_dependent(CI.from_risk(0.0, 2.0, PREDICTOR_RISK), CI.from_risk(1.0, 3.0, 1e-4))
    assert (got.lower, got.upper) == (1.0, 2.0)
    assert got.risk == pytest.approx(4e-4, rel=1e-15)


def test_dependent_intersection_of_weak_intervals_is_vacuous_not_invalid():
    got = intersect_dependent(CI(0.0, 2.0, 0.4), CI(1.0, 3.0, 0.3))
    assert got.risk == 1.0


def test_dependent_union_eq12_keeps_the_smaller_risk():
    got = union_dependent(CI.from_risk(0.0, 1.0, 3e-4), CI.from_risk(2.0, 3.0, 1e-4))
    assert (got.lower, got.upper, got.risk) == (0.0, 3.0, 1e-4)


@pytest.mark.parametrize(
    "intersect",
    [
        pytest.param(lambda a, b: a & b, id="independent"),
        pytest.param(intersect_dependent, id="dependent"),
    ],
)
def test_empty_intersection_is_explicit_and_never_inverted(intersect):
    got = intersect(CI(0.0, 1.0, 0.9), CI(2.0, 3.0, 0.9))
    assert got.is_empty
    assert got.width == 0.0
    assert not got.contains(0.5)
    assert not got.contains(2.5)
    assert not np.any(got.contains(np.linspace(-5.0, 5.0, 11)))
    assert not got.lower <= got.upper  # NaN bounds: no comparison can mistake it for an interval
    assert repr(got).startswith("CI.empty(")


def test_touching_intervals_intersect_in_a_point():
    got = CI(0.0, 1.0, 0.9) & CI(1.0, 2.0, 0.9)
    assert (got.lower, got.upper, got.is_empty) == (1.0, 1.0, False)


def test_an_empty_set_intersects_to_empty():
    empty = CI(0.0, 1.0, 0.9) & CI(2.0, 3.0, 0.9)
    assert (empty & CI(0.0, 5.0, 0.9)).is_empty
    assert intersect_dependent(CI(0.0, 5.0, 0.9), empty).is_empty


@pytest.mark.parametrize(
    "union",
    [
        pytest.param(lambda a, b: a | b, id="independent"),
        pytest.param(union_dependent, id="dependent"),
    ],
)
def test_a_union_with_the_empty_set_is_the_other_operand_with_the_rule_risk(union):
    empty = CI.from_risk(0.0, 1.0, 0.1) & CI.from_risk(2.0, 3.0, 0.1)
    got = union(empty, CI.from_risk(4.0, 5.0, 0.2))
    assert (got.lower, got.upper) == (4.0, 5.0)
    assert got.risk == union(CI.from_risk(0.0, 1.0, empty.risk), CI.from_risk(4.0, 5.0, 0.2)).risk
    assert union(empty, empty).is_empty


def test_empty_records_the_rule_risk():
    got = CI.from_risk(0.0, 1.0, 0.1) & CI.from_risk(2.0, 3.0, 0.2)
    assert got.risk == pytest.approx(0.28, rel=1e-15)


def test_operands_must_be_intervals():
    with pytest.raises(ConfidenceError, match="expected a CI"):
        CI(0.0, 1.0, 0.9) & (0.0, 1.0)


def test_equal_and_hashable():
    assert CI.from_risk(0.0, 1.0, 0.5) == CI(0.0, 1.0, 0.5)
    assert len({CI(0.0, 1.0, 0.5), CI.from_risk(0.0, 1.0, 0.5)}) == 1


def test_joint_risk_independent_is_one_minus_product_of_confidences():
    risks = [SENSOR_RISK, SENSOR_RISK, SENSOR_RISK]
    expected = 1.0 - (1.0 - SENSOR_RISK) ** 3
    assert joint_risk_independent(risks) == pytest.approx(expected, rel=1e-11)
    assert joint_risk_independent(risks) <= PREDICTOR_RISK


def test_joint_risk_independent_keeps_tiny_risks():
    assert joint_risk_independent([1e-18, 2e-18]) == pytest.approx(3e-18, rel=1e-15)


def test_joint_risk_dependent_is_the_capped_sum():
    assert joint_risk_dependent([SENSOR_RISK] * 3) == pytest.approx(PREDICTOR_RISK, rel=1e-15)
    assert joint_risk_dependent([0.7, 0.6]) == 1.0


@pytest.mark.parametrize(
    "joint",
    [
        pytest.param(joint_risk_independent, id="independent"),
        pytest.param(joint_risk_dependent, id="dependent"),
    ],
)
def test_joint_risk_rejects_a_risk_outside_0_1(joint):
    with pytest.raises(ConfidenceError, match="risk 1.5"):
        joint([0.1, 1.5])


@pytest.mark.parametrize(
    ("rule", "exact"),
    [
        pytest.param(and_risk, lambda a, b: a + b - a * b, id="and-eq9"),
        pytest.param(or_risk, lambda a, b: a * b, id="or-eq10"),
        pytest.param(
            lambda a, b: intersect_dependent(CI.from_risk(0, 1, a), CI.from_risk(0, 1, b)).risk,
            lambda a, b: min(Fraction(1), a + b),
            id="dependent-eq11",
        ),
    ],
)
def test_a_rule_is_rounded_up_never_reported_below_its_exact_value(rule, exact):
    """Round to nearest three times can land 2.5e-16 (relative) below the rule (t8)."""
    rng = random.Random(0)
    for _ in range(20000):
        a, b = 10 ** rng.uniform(-8, -1), 10 ** rng.uniform(-8, -1)
        got = Fraction(rule(a, b))
        want = exact(Fraction(a), Fraction(b))
        assert want <= got <= want * (1 + Fraction(2) ** -48)


def test_a_subnormal_union_is_stepped_up_never_down():
    a, b = 3e-160, 7e-160  # product 2.1e-319, subnormal
    assert Fraction(or_risk(a, b)) >= Fraction(a) * Fraction(b)
