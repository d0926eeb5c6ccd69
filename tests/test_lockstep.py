"""The lockstep observer equals the one-run observer bit for bit, run by run.

Many runs go through :class:`LockstepObserver` at once; every estimate
(bounds, risks, expressions, the derived acceleration) of every run that
stays in the lockstep must be the one-run :class:`Observer`'s on that run's
log, exactly, under every correction rule, with wrapped sensors and with
horizon fusion. Runs whose data change a decision leave the lockstep at the
instant they do, and the estimates before are still the one-run's.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_observer_angles import (
    TWO_PI,
    build_course_model,
    build_heading_model,
    course_log,
    course_scenario,
    heading_log,
    heading_scenario,
)

from cdci_gen.coverage.setup import build_setup
from cdci_gen.observer import Observer
from cdci_gen.observer.lockstep import LockstepLog, LockstepObserver


def _check_runs(setup, lower, upper, result):
    """Compare every run's lockstep estimates with the one-run observer's."""
    runs = lower.shape[2]
    _check_alone(
        [setup.observer().run(setup.readings(lower, upper, c)) for c in range(runs)], result
    )


def _check_alone(alone_runs, result):
    """Compare every run's lockstep estimates with its one-run result."""
    for column, alone in enumerate(alone_runs):
        n = len(alone.states)
        rows = []
        for instant in result.instants:
            hit = np.flatnonzero(instant.runs == column)
            if hit.size:
                rows.append((instant, int(hit[0])))
        since = result.detached.get(column, (np.inf, ""))[0]
        assert all(instant.time < since for instant, _ in rows)
        k = len(rows)
        if column not in result.detached:
            assert k == alone.times.size
        assert np.array_equal([i.time for i, _ in rows], alone.times[:k])
        for mine, theirs in (
            ([i.lower[j] for i, j in rows], alone.lower),
            ([i.upper[j] for i, j in rows], alone.upper),
            ([i.risk for i, _ in rows], alone.risk),
        ):
            assert np.array_equal(np.reshape(mine, (k, n)), theirs[:k])
        assert [i.expressions(j) for i, j in rows] == alone.expressions[:k]
        assert [tuple(i.objective_met) for i, _ in rows] == alone.objective_met[:k]
        for (instant, j), derived, names in zip(
            rows, alone.derived[:k], alone.derived_expressions[:k], strict=True
        ):
            assert set(instant.derived) == set(derived)
            for name, (lo, hi, risk, labels, codes) in instant.derived.items():
                ci = derived[name]
                assert (lo[j], hi[j], risk) == (ci.lower, ci.upper, ci.risk)
                assert labels[codes[j]] == names[name]


@pytest.mark.parametrize(
    ("law", "narrow", "correction"),
    [
        pytest.param("uniform", 1.0, "aware", id="uniform"),
        pytest.param("gaussian", 1.0, "aware", id="gaussian"),
        pytest.param("student", 1.0, "aware", id="student"),
        pytest.param("skew", 1.0, "aware", id="skew"),
        pytest.param("uniform", 0.5, "aware", id="overconfident-with-detached-runs"),
        pytest.param("gaussian", 1.0, "intersection", id="intersection-rule"),
        pytest.param("gaussian", 1.0, "paper", id="paper-rule"),
    ],
)
def test_lockstep_equals_the_one_run_observer_bit_for_bit(law, narrow, correction):
    setup = build_setup(
        "railway", law=law, risk=0.05, duration=120.0, narrow=narrow, correction=correction
    )
    lower, upper = setup.draw(seed=7, runs=range(6))
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    _check_runs(setup, lower, upper, result)


def test_runs_whose_data_change_a_decision_leave_the_lockstep():
    # Reported windows a fifth of the calibrated width at risk 0.2: readings
    # far from the truth, some wholly below v = 0 at the start (dropped).
    setup = build_setup("railway", law="gaussian", risk=0.2, duration=30.0, narrow=0.2)
    lower, upper = setup.draw(seed=3, runs=range(12))
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    assert result.detached, "no run left the lockstep: the test does not test it"
    assert len(result.detached) < 12
    _check_runs(setup, lower, upper, result)


def test_under_the_paper_rule_runs_reporting_another_risk_leave_the_lockstep():
    # the paper's rule reports the chosen member's own risk: runs part as their data do
    setup = build_setup("railway", law="gaussian", risk=0.05, duration=60.0, correction="paper")
    lower, upper = setup.draw(seed=7, runs=range(6))
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    assert any("another risk" in why for _, why in result.detached.values())
    _check_runs(setup, lower, upper, result)


def test_an_objective_no_member_reaches_gives_every_run_the_union_in_lockstep():
    # readings at risk 0.05 and an objective of 1 - 1e-12 on v: no member of the
    # search reaches it, so v is the union of its prediction and readings, as alone
    setup = build_setup("railway", law="gaussian", risk=0.05, duration=20.0,
                        objectives={"v": 1 - 1e-12})
    lower, upper = setup.draw(seed=7, runs=range(4))
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    v = list(setup.predictor.states).index("v")
    assert any(" | " in label for i in result.instants for label in i.labels[v])
    _check_runs(setup, lower, upper, result)


@pytest.mark.parametrize("narrow", [1.0, 0.3])
def test_horizon_fusion_in_lockstep_equals_one_run_at_a_time(narrow):
    setup = build_setup("railway", law="gaussian", risk=1e-4, duration=40.0, narrow=narrow)
    setup.scenario = setup.scenario.with_horizon((8, 12), (0, 1), 2)
    lower, upper = setup.draw(seed=5, runs=range(5))
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    labels = {label for i in result.instants for state in i.labels for label in state}
    assert any(label.startswith("horizon") for label in labels)
    _check_runs(setup, lower, upper, result)


def test_a_run_leaving_while_horizons_are_deferred_leaves_the_others_bit_for_bit():
    """Horizons are computed only once they may be chosen, their steps kept until then
    (docs/correction.md §6c): a run that leaves before (a radar reading wholly below
    v = 0 at t = 10 s, the first horizon a member from 17 instants on) takes its share of
    the kept steps with it, and every run still gets the one-run observer's estimates."""
    setup = build_setup("railway", law="gaussian", risk=1e-4, duration=40.0)
    setup.scenario = setup.scenario.with_horizon(20, 1, 4)
    lower, upper = setup.draw(seed=5, runs=range(4))
    lower[10, 1, 2], upper[10, 1, 2] = -3.0, -2.0
    result = setup.lockstep().run(setup.lockstep_log(lower, upper))
    assert result.detached == {2: (10.0, "a reading outside the state domain")}
    labels = {label for i in result.instants for state in i.labels for label in state}
    assert any(label.startswith("horizon") for label in labels)
    _check_runs(setup, lower, upper, result)


@pytest.fixture(scope="module")
def heading_model(tmp_path_factory):
    return build_heading_model(tmp_path_factory.mktemp("heading"))


def _heading_lockstep(logs):
    """The runs' logs (same times, channels and risks) as one LockstepLog."""
    first = logs[0]
    return LockstepLog(
        [r.time for r in first], [r.channel for r in first], [r.risk for r in first],
        np.array([[log[k].lower for log in logs] for k in range(len(first))]),
        np.array([[log[k].upper for log in logs] for k in range(len(first))]),
    )


def test_wrapped_readings_move_to_each_run_s_own_copy_in_lockstep(heading_model):
    predictor, model = heading_model
    scenario = heading_scenario(model, TWO_PI)
    logs = [heading_log(seed)[2] for seed in range(5)]
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    assert not result.detached
    _check_alone([Observer(predictor, scenario).run(log) for log in logs], result)


def test_wrapped_readings_and_horizons_in_lockstep(heading_model):
    """Each run's boxes pick their own compass copies; one run's outlier only changes its own."""
    predictor, model = heading_model
    scenario = heading_scenario(model, TWO_PI).with_horizon(8, 1, 2)
    logs = [heading_log(seed)[2] for seed in range(4)]
    logs[1][40] = logs[1][40]._replace(lower=logs[1][40].lower + 1.5,
                                       upper=logs[1][40].upper + 1.5)
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    _check_alone([Observer(predictor, scenario).run(log) for log in logs], result)


@pytest.fixture(scope="module")
def course_model(tmp_path_factory):
    return build_course_model(tmp_path_factory.mktemp("course"))


@pytest.mark.parametrize("kind", ["compass", "course"])
def test_a_wrapped_reading_no_run_can_use_is_dropped_by_every_run_in_lockstep(
    heading_model, course_model, kind
):
    """The initial heading box a little less than a period wide (one a period wide or more
    starts two periods wide), the first reading of the heading near +-pi in every run (a
    compass, or a course less the slip): two copies meet the box, none lies inside it, so
    each run alone drops the reading (a course reading noted "not invertible"), and the
    lockstep drops it for all of them, none leaving."""
    import math

    from test_observer_angles import SLIP, wrap

    from cdci_gen.observer import Scenario, Sensor

    initial = {"psi": (-math.pi + 0.01, math.pi, 1 - 1e-4)}
    objectives = {"psi": 1 - 1e-3}
    if kind == "compass":
        predictor, model = heading_model
        sensor, make_log, shift = Sensor("compass", state="psi", period=TWO_PI), heading_log, 0.0
    else:
        predictor, model = course_model
        sensor, make_log, shift = Sensor("gnss", derived="course"), course_log, SLIP
        initial["beta"] = (SLIP - 0.02, SLIP + 0.02, 1.0)
        objectives |= {"beta": 1 - 1e-3, "course": 1 - 1e-3}
    scenario = Scenario(model, sensors=[sensor], inputs=["w"], initial=initial,
                        objectives=objectives)
    logs = []
    for seed in range(3):
        log = make_log(seed, 5.0)[2]
        lower = wrap(math.pi + shift - 0.06 - 0.01 * seed)
        log[1] = log[1]._replace(lower=lower, upper=lower + 0.1)
        logs.append(log)
    alone = [Observer(predictor, scenario).run(log) for log in logs]
    first = [result.expressions[0][0] for result in alone]
    assert all(("course not invertible" in e) if kind == "course" else ("compass" not in e)
               for e in first), first
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    assert not result.detached
    _check_alone(alone, result)


@pytest.mark.parametrize("horizon", [None, 8])
def test_wrapped_derived_readings_in_lockstep(course_model, horizon):
    predictor, model = course_model
    scenario = course_scenario(model, horizon)
    logs = [course_log(seed, 30.0)[2] for seed in range(4)]
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    _check_alone([Observer(predictor, scenario).run(log) for log in logs], result)


@pytest.mark.parametrize("classes", ["quantity", "any"])
def test_finite_memory_horizons_in_lockstep(course_model, classes):
    from test_horizon import finite_memory

    predictor, model = course_model
    scenario = finite_memory(model, seconds=3.0, faults=2).with_horizon(
        3.0, 2, 1.0, unit="seconds", classes=classes)
    logs = [course_log(seed, 30.0)[2] for seed in range(3)]
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    labels = {label for i in result.instants for label in i.labels[0]}
    assert any(label.startswith("horizon") for label in labels)
    _check_alone([Observer(predictor, scenario).run(log) for log in logs], result)
    _check_alone([Observer(predictor, scenario).run(log) for log in logs], result)


@pytest.mark.parametrize("horizon", [None, 8])
def test_a_heading_read_directly_and_through_a_course_in_lockstep(course_model, horizon):
    """psi read by a compass and, as the course less the slip, by a GNSS: a derived
    reading's target a sensor also reads (horizon fusion intersects both constraints
    on each step's box); every run's truth held, each run as alone."""
    from test_observer_angles import SLIP, wrap

    from cdci_gen.observer import Scenario, Sensor

    predictor, model = course_model
    base = course_scenario(model, horizon)
    scenario = Scenario(
        model, sensors=[Sensor("compass", state="psi", period=TWO_PI), *base.sensors],
        inputs=["w"], initial=base.initial, objectives=base.objectives, horizon=horizon,
    )
    logs, truths = [], []
    for seed in range(4):
        times, truth, compass = heading_log(seed, 30.0)
        course = course_log(seed + 10, 30.0)[2][1:]
        rows = sorted(compass + course, key=lambda r: (r.time, r.channel))
        if seed == 1:  # one run's outlier: a compass reading half a radian off
            k = next(i for i, r in enumerate(rows) if r.channel == "compass" and r.time == 10.0)
            rows[k] = rows[k]._replace(lower=wrap(rows[k].lower + 0.5),
                                       upper=wrap(rows[k].lower + 0.5) + 2 * 0.05)
        logs.append(rows)
        truths.append(truth)
    alone = [Observer(predictor, scenario).run(log) for log in logs]
    for result, truth in zip(alone, truths, strict=True):
        assert result.condition is None
        psi = truth[: result.times.size]
        assert np.all((result.lower[:, 0] <= psi) & (psi <= result.upper[:, 0]))
        assert np.all((result.lower[:, 1] <= SLIP) & (SLIP <= result.upper[:, 1]))
    if horizon is not None:
        labels = {label for result in alone for row in result.expressions for label in row}
        assert any("horizon" in label for label in labels), sorted(labels)[:5]
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    _check_alone(alone, result)


def _three_courses(model):
    """The course model read by three course sensors k1, k2, k3."""
    from test_observer_angles import SLIP

    from cdci_gen.observer import Scenario, Sensor

    return Scenario(
        model, sensors=[Sensor(k, derived="course") for k in ("k1", "k2", "k3")], inputs=["w"],
        initial={"psi": (-0.1, 0.1, 1 - 1e-4), "beta": (SLIP - 0.02, SLIP + 0.02, 1.0)},
        objectives={"psi": 0.97, "beta": 0.97, "course": 0.97},
    )


def _three_course_log(k1_lower):
    from test_observer_angles import SLIP

    from cdci_gen.observer import Reading

    pi = np.pi  # the true course psi + beta = 0 + SLIP; k2 and k3 (a wide one) hold it
    return [Reading(0.0, "w", 0.0, 0.0, 0.0),
            Reading(1.0, "k1", k1_lower, k1_lower + 0.1, 0.01),
            Reading(1.0, "k2", SLIP - 0.02, SLIP + 0.08, 0.01),
            Reading(1.0, "k3", SLIP - pi - 0.01, SLIP + 0.01, 0.01)]


def test_three_wrapped_course_readings_hold_the_course_whatever_reads_first(course_model):
    """k1 failed, half a turn off: moved next to it alone, k2 stayed and k3 went a turn
    up, so the rule's interval ((k1 | k2) & k3), whose event held, was k1's copy with
    k3's and missed the course (0.1 not in [3.23, 3.29]). Each channel's first reading
    in turn the anchor: the hull holds it, in lockstep as alone."""
    from test_observer_angles import SLIP

    predictor, model = course_model
    scenario = _three_courses(model)
    logs = [_three_course_log(SLIP + np.pi - 0.05), _three_course_log(SLIP - 0.05),
            _three_course_log(SLIP - 0.04)]
    alone = [Observer(predictor, scenario).run(log) for log in logs]
    for result in alone:
        lo, hi, risk = (a[-1] for a in result.derived_interval("course"))
        assert np.floor((hi - SLIP) / TWO_PI) >= np.ceil((lo - SLIP) / TWO_PI), (lo, hi)
        assert risk < 0.03
    result = LockstepObserver(predictor, scenario).run(_heading_lockstep(logs))
    # run 0's hull, about a turn wide, has no usable copy next to psi's box: alone
    # it is noted "not invertible", in lockstep the run leaves
    assert list(result.detached) == [0]
    _check_alone(alone, result)
