"""Specification of cdci_gen.algebra.selection: selection-aware confidence and outliers."""

import numpy as np
import pytest
from scipy.stats import binomtest, norm

from cdci_gen import CI, ObjectiveUnreachable, best_combination
from cdci_gen.algebra import candidate_table, evaluate, objective_threshold, parse
from cdci_gen.algebra.rules import pattern_probabilities
from cdci_gen.algebra.selection import (
    consensus_choice,
    consensus_choice_arrays,
    eligible_family,
    outvoted,
)

# Issue 2's Monte Carlo: three Gaussian sensors, each interval 1 - 0.05, objective 1 - 0.003
# (the three pair unions qualify at 1 - 0.0025). Measured over 400 000 draws: the interval
# the paper's rule selects misses 0.35 % of the time, against the 0.25 % it claims.
MC_SENSOR_RISK = 0.05
MC_OBJECTIVE = 1 - 0.003
MC_PAIR_UNION_RISK = 0.0025
MC_DRAWS = 50_000
MC_SEED = 2013
SIGNIFICANCE = 1e-3

# Railway (models/railway.py)
PREDICTOR_RISK = 3e-4
SENSOR_RISK = 1e-4
OBJECTIVE_PV = 1 - 1e-4
ACCELEROMETER_RISK = 1e-4
OBJECTIVE_ACCELERATION = 1 - 1e-6


def family(n, risks, objective, search="paper"):
    table = candidate_table(n, search)
    members, joint = eligible_family(
        table.risks(risks),
        table.fails,
        pattern_probabilities(risks),
        objective_threshold(objective),
    )
    return sorted(str(e) for e, m in zip(table.exprs, members, strict=True) if m), joint


def test_monte_carlo_family_is_the_triple_union_alone():
    members, joint = family(3, [MC_SENSOR_RISK] * 3, MC_OBJECTIVE)
    # adding the pair unions would fail when any two sensors miss: 7.25e-3 > 3e-3
    assert members == ["((x1 | x2) | x3)"]
    assert joint == pytest.approx(MC_SENSOR_RISK**3, rel=1e-12)


def test_railway_family_is_the_sensor_and_the_union():
    members, joint = family(2, [PREDICTOR_RISK, SENSOR_RISK], OBJECTIVE_PV)
    assert members == ["(x1 | x2)", "x2"]
    assert joint == pytest.approx(SENSOR_RISK, rel=1e-12)  # the union fails only if x2 does


def test_accelerometer_family_joint_risk_is_two_of_three_missing():
    members, joint = family(3, [ACCELEROMETER_RISK] * 3, OBJECTIVE_ACCELERATION)
    assert len(members) == 7  # triple union, 3 pair unions, 3 intersect-then-union
    r = ACCELEROMETER_RISK
    assert joint == pytest.approx(3 * r**2 - 2 * r**3, rel=1e-12)


def test_family_is_empty_when_the_objective_is_unreachable():
    members, joint = family(2, [PREDICTOR_RISK, SENSOR_RISK], 1 - 1e-9)
    assert members == []
    assert joint == pytest.approx(PREDICTOR_RISK * SENSOR_RISK, rel=1e-12)


def test_family_joint_risk_matches_a_brute_force_union_of_failures():
    risks = [0.02, 0.05, 0.01, 0.03]
    table = candidate_table(4, "extended")
    members, joint = eligible_family(
        table.risks(risks), table.fails, pattern_probabilities(risks), objective_threshold(0.999)
    )
    any_fails = table.fails[members].any(axis=0)
    assert joint == pytest.approx(pattern_probabilities(risks)[any_fails].sum(), rel=1e-12)
    # the family is closed downwards in risk: every cheaper candidate is a member
    own = table.risks(risks)
    assert own[~members].min() > own[members].max()


def test_aware_reports_the_family_risk():
    ci, _ = best_combination([CI(0.0, 1.0, 0.95)] * 3, MC_OBJECTIVE, selection="aware")
    assert ci.risk == pytest.approx(MC_SENSOR_RISK**3, rel=1e-12)


def test_aware_unreachable_raises():
    with pytest.raises(ObjectiveUnreachable, match="selection='aware'"):
        best_combination([CI(0.0, 1.0, 0.95)] * 2, 1 - 1e-4, selection="aware")


def monte_carlo_misses(selection):
    rng = np.random.default_rng(MC_SEED)
    half = norm.ppf(1 - MC_SENSOR_RISK / 2)  # each interval holds 0 with probability 0.95 exactly
    misses, claimed = 0, set()
    for row in rng.normal(size=(MC_DRAWS, 3)).tolist():
        ci, _ = best_combination(
            [CI.from_risk(y - half, y + half, MC_SENSOR_RISK) for y in row],
            MC_OBJECTIVE,
            selection=selection,
        )
        misses += not ci.contains(0.0)
        claimed.add(ci.risk)
    return misses, claimed


def test_monte_carlo_paper_rule_overclaims():
    misses, claimed = monte_carlo_misses("paper")
    (risk,) = claimed
    assert risk == pytest.approx(MC_PAIR_UNION_RISK, rel=1e-12)
    test = binomtest(misses, MC_DRAWS, MC_PAIR_UNION_RISK, alternative="greater")
    assert test.pvalue < SIGNIFICANCE  # observed about 0.35 %, claimed 0.25 %


def test_monte_carlo_aware_rule_holds_its_claim():
    misses, claimed = monte_carlo_misses("aware")
    (risk,) = claimed
    assert risk <= objective_threshold(MC_OBJECTIVE)
    assert binomtest(misses, MC_DRAWS, risk, alternative="greater").pvalue > SIGNIFICANCE


@pytest.mark.parametrize(
    ("lowers", "uppers", "expected"),
    [
        pytest.param([0.0, 5.0], [1.0, 6.0], [False, False], id="two-disjoint-neither"),
        pytest.param([0.0, 0.2, 5.0], [1.0, 1.2, 6.0], [False, False, True], id="two-outvote-one"),
        pytest.param([0.0, 0.5, 1.0], [1.0, 1.5, 2.0], [False] * 3, id="all-agree"),
        pytest.param([0.0, 2.0, 4.0], [1.0, 3.0, 5.0], [False] * 3, id="three-pairwise-disjoint"),
        pytest.param(
            [0.0, 2.0, 4.0, 10.0], [5.0, 4.5, 5.0, 11.0], [False, False, False, True], id="majority"
        ),
        pytest.param([0.0, 0.1, 5.0, 5.1], [1.0, 1.1, 6.0, 6.1], [False] * 4, id="two-against-two"),
    ],
)
def test_outvoted(lowers, uppers, expected):
    assert outvoted(lowers, uppers) == expected


def test_consensus_choice_skips_empty_members_and_prefers_the_narrowest_meeting_all():
    bounds = [(0.0, 10.0), None, (2.0, 3.0), (0.5, 6.0)]
    assert consensus_choice(bounds, [0.0, 5.0], [1.0, 6.0]) == 3


# Outlier policy: prediction and one GPS reading, disjoint (one of them must be wrong).
PREDICTED_P = (100.0, 120.0)
GPS_OUTLIER = (140.0, 145.0)
GPS_AGREEING = (108.0, 113.0)


@pytest.mark.parametrize(
    "truth",
    [pytest.param(110.0, id="gps-is-the-outlier"), pytest.param(142.0, id="prediction-is-wrong")],
)
def test_disjoint_prediction_and_gps_give_a_candidate_covering_both(truth):
    inputs = [CI.from_risk(*PREDICTED_P, PREDICTOR_RISK), CI.from_risk(*GPS_OUTLIER, SENSOR_RISK)]
    ci, expression = best_combination(inputs, OBJECTIVE_PV, selection="aware")
    assert expression == "(x1 | x2)"
    assert ci.contains(truth)
    normal, _ = best_combination(
        [inputs[0], CI.from_risk(*GPS_AGREEING, SENSOR_RISK)], OBJECTIVE_PV, selection="aware"
    )
    assert ci.risk == normal.risk  # the reported risk does not change
    assert ci.risk <= objective_threshold(OBJECTIVE_PV)


def test_paper_rule_trusts_the_gps_outlier():
    inputs = [CI.from_risk(*PREDICTED_P, PREDICTOR_RISK), CI.from_risk(*GPS_OUTLIER, SENSOR_RISK)]
    ci, expression = best_combination(inputs, OBJECTIVE_PV)
    assert expression == "x2"
    assert not ci.contains(110.0)


def test_normal_case_aware_keeps_the_sensor_alone():
    inputs = [CI.from_risk(*PREDICTED_P, PREDICTOR_RISK), CI.from_risk(*GPS_AGREEING, SENSOR_RISK)]
    ci, expression = best_combination(inputs, OBJECTIVE_PV, selection="aware")
    assert (expression, ci.lower, ci.upper) == ("x2", *GPS_AGREEING)


# Three accelerometers, one disjoint from the two that agree.
ACC_TRUTH = 0.05
ACC_AGREEING = [(0.0, 0.1), (0.02, 0.12)]
ACC_OUTLIER = (0.5, 0.6)
ACC_NORMAL_THIRD = (0.01, 0.11)


def test_two_agreeing_accelerometers_outvote_the_third():
    inputs = [CI.from_risk(*b, ACCELEROMETER_RISK) for b in [*ACC_AGREEING, ACC_OUTLIER]]
    ci, expression = best_combination(inputs, OBJECTIVE_ACCELERATION, selection="aware")
    assert ci.contains(ACC_TRUTH)
    assert ci.upper < ACC_OUTLIER[0]  # the outlier no longer pulls the result towards itself
    assert expression == "(x1 | x2)"
    normal_inputs = [
        CI.from_risk(*b, ACCELEROMETER_RISK) for b in [*ACC_AGREEING, ACC_NORMAL_THIRD]
    ]
    normal, _ = best_combination(normal_inputs, OBJECTIVE_ACCELERATION, selection="aware")
    assert ci.risk == normal.risk
    assert ci.risk <= objective_threshold(OBJECTIVE_ACCELERATION)


def test_aware_reports_one_family_risk_whatever_the_data():
    rng = np.random.default_rng(5)
    table = candidate_table(3)
    for _ in range(200):
        lo = rng.uniform(0.0, 1.0, 3)
        inputs = [CI.from_risk(a, a + 0.5, 1e-3) for a in lo]
        ci, expression = best_combination(inputs, 1 - 1e-5, selection="aware")
        assert expression in {str(e) for e in table.exprs}
        assert ci.risk == pytest.approx(3e-6 - 2e-9, rel=1e-9)


def test_consensus_choice_on_arrays_agrees_with_the_python_rule():
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(2, 6))
        lowers = rng.uniform(0.0, 3.0, n).tolist()
        uppers = [a + w for a, w in zip(lowers, rng.uniform(0.1, 1.0, n).tolist(), strict=True)]
        m = int(rng.integers(1, 8))
        lo = rng.uniform(-1.0, 3.0, m)
        hi = lo + rng.uniform(0.0, 3.0, m)
        empty = rng.random(m) < 0.3
        bounds = [None if e else (a, b) for a, b, e in zip(lo, hi, empty, strict=True)]
        assert consensus_choice_arrays(lo, hi, empty, lowers, uppers) == consensus_choice(
            bounds, lowers, uppers
        )


def test_consensus_choice_over_many_runs_is_each_run_s_own():
    rng = np.random.default_rng(12)
    n, m, runs = 3, 6, 200
    lowers = rng.uniform(0.0, 3.0, (n, runs))
    uppers = lowers + rng.uniform(0.1, 1.0, (n, runs))
    lo = rng.uniform(-1.0, 3.0, (m, runs))
    hi = lo + rng.uniform(0.0, 3.0, (m, runs))
    empty = rng.random((m, runs)) < 0.3
    pos = consensus_choice_arrays(lo, hi, empty, lowers, uppers)
    for k in range(runs):
        own = consensus_choice_arrays(lo[:, k], hi[:, k], empty[:, k], lowers[:, k], uppers[:, k])
        assert pos[k] == max(own, 0)  # 0 where every member is empty (the caller detaches it)


def test_aware_extended_search_scales_past_the_papers_enumeration():
    eight = [CI.from_risk(0.05 * i, 0.05 * i + 1.0, 1e-3) for i in range(8)]
    ci, expression = best_combination(eight, 1 - 1e-9, selection="aware", search="extended")
    assert ci.risk <= objective_threshold(1 - 1e-9)
    again = evaluate(parse(expression), eight)
    assert (again.lower, again.upper) == (ci.lower, ci.upper)
