"""The car study (cdci_gen/studies/car): CommonRoad's truth, the sensor logs, the demo."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from cdci_gen import builtin
from cdci_gen.cli import main
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading
from cdci_gen.studies.car.simulate import (
    COURSE_FROM_SPEED,
    STATES,
    Drive,
    Truth,
    draw_readings,
    log_rows,
    simulate_truth,
    wrap_angle,
)
from cdci_gen.studies.car.study import CarStudy, Run, score
from cdci_gen.studies.common import Estimate

NAMESPACE = load_model_file(builtin.model_file("car"))
VEHICLE2 = NAMESPACE["VEHICLE2"]

#: 5 m/s, then a full stop from t = 2 s, and the restart at 11 s.
STOP_AND_GO = Drive(
    "stop_and_go",
    speed=[(0.0, 5.0), (2.0, 5.0), (2.5, 0.0), (11.0, 0.0), (11.5, 3.0), (14.0, 3.0)],
    curvature=[(0.0, 0.02), (14.0, 0.02)],
    initial=(0.0, 0.0, 0.0, 5.0, 3.0, 0.0, 0.0),
)


@pytest.fixture(scope="module")
def stop_and_go():
    return simulate_truth(STOP_AND_GO, VEHICLE2, duration=13.0)


def test_the_braking_law_stops_the_car_without_reversing(stop_and_go):
    speed = stop_and_go.quantity("v")
    stopped = (stop_and_go.times > 9.0) & (stop_and_go.times <= 11.0)
    assert speed.min() >= 0.0
    assert speed[stopped].max() < 0.01  # stopped: the kinematic branch (v < 0.1)
    assert speed[-1] > 1.0  # and on its way again


def test_each_window_holds_the_truth_and_the_course_is_read_wrapped_while_moving(stop_and_go):
    readings = draw_readings(stop_and_go, NAMESPACE["SENSORS"], seed=3, risk=1e-4)
    for channel, (quantity, rate, half) in NAMESPACE["SENSORS"].items():
        times = readings.times[channel]
        value = stop_and_go.quantity(quantity)[np.rint(times / 0.01).astype(int)]
        lower, upper = readings.lower[channel], readings.upper[channel]
        assert np.allclose(upper - lower, 2 * half)
        if quantity == "course":
            centre = (lower + upper) / 2
            assert np.all((centre > -math.pi) & (centre <= math.pi))
            assert np.all(np.abs(wrap_angle(value - centre)) <= half + 1e-12)
            speed = stop_and_go.quantity("v")[np.rint(times / 0.01).astype(int)]
            assert speed.min() >= COURSE_FROM_SPEED
            assert times.size < 13.0 * rate  # silent at the stop
        else:
            assert np.all((lower <= value) & (value <= upper))
            assert times.size == 13.0 * rate + 1  # from t = 0


def test_the_log_holds_the_commanded_inputs_as_intervals(stop_and_go):
    readings = draw_readings(stop_and_go, NAMESPACE["SENSORS"], seed=3, risk=1e-4)
    rows = log_rows(stop_and_go, readings, NAMESPACE["INPUT_HALF_WIDTH"], 1e-6)
    accelerations = [row for row in rows if row[1] == "a_long"]
    assert len(accelerations) == stop_and_go.input_times.size
    lo, hi = np.array([row[2:4] for row in accelerations]).T
    assert np.allclose((lo + hi) / 2, stop_and_go.inputs[:, 1])
    assert [row[0] for row in rows] == sorted(row[0] for row in rows)


def test_the_cio_holds_the_truth_on_a_short_drive():
    study = CarStudy("country", duration=3.0)
    data = score(study, {"cio-aware": study.run("cio-aware")})
    cio = data["methods"]["cio-aware"]
    assert cio["failure"] is None and cio["estimated_share"] == 1.0
    assert set(cio["misses"].values()) == {0}
    assert cio["risk_at"]["1"]["v"] <= 1e-3


def test_finite_memory_runs_through_a_stop_and_says_the_heading_is_unknown_there(stop_and_go):
    """The built-in scenario (finite memory) on a full stop of 8.5 s and the restart.

    At standstill no course is read, so once the last course reading has
    left every horizon (3 s into the stop) nothing bounds the heading but
    its certain interval, two turns wide: reported as such, at no risk it
    does not have, and narrow again once moving.
    """
    readings = draw_readings(stop_and_go, NAMESPACE["SENSORS"], seed=3, risk=1e-4)
    rows = log_rows(stop_and_go, readings, NAMESPACE["INPUT_HALF_WIDTH"], 1e-6)
    result = Observer(load_builtin_predictor(), NAMESPACE["scenario"]).run(
        [Reading(*row) for row in rows]
    )
    assert result.condition is None and result.times.size == 1301
    truth = np.array([stop_and_go.quantity(s) for s in result.states]).T
    truth = truth[np.rint(result.times / 0.01).astype(int)]
    psi = result.states.index("psi")
    width = result.upper - result.lower
    inside = (result.lower <= truth) & (truth <= result.upper)
    inside[:, psi] = np.mod(truth[:, psi] - result.lower[:, psi], 2 * math.pi) <= width[:, psi]
    assert inside.all()
    assert (result.risk[result.times >= 3.0] <= 1e-3).all()
    stopped = (result.times >= 6.0) & (result.times <= 11.0)
    assert (width[stopped, psi] >= 4 * math.pi - 1e-9).all()
    assert np.median(width[result.times >= 2.0, result.states.index("v")]) < 0.1


def load_builtin_predictor():
    from cdci_gen import load_predictor
    from cdci_gen.emit.locate import find_predictor

    return load_predictor(find_predictor(builtin.model_file("car"), NAMESPACE["model"]))


def risk_at(result, t):
    return result.risk[int(np.searchsorted(result.times, t - 1e-9))]


def test_finite_memory_s_risk_is_that_of_its_window_only():
    """Risks at 5 s and 8 s are equal (same readings' pattern in the window), the rule's grow.

    The finite memory's risk is a function of the risks of the readings,
    input rows and parameters of its horizon alone, so a later instant
    whose horizon holds the same pattern reports the same risk, whatever
    the log's length (tests/test_horizon.py checks 60 s against 600 s on
    a model with a heading; the car's 600 s are behind CDCI_GEN_SLOW=1).
    """
    study = CarStudy("highway", duration=8.0)
    memory = Observer(study.predictor, study.scenario).run(study.log())
    rule = Observer(study.predictor, study.scenario.with_horizon(None)).run(study.log())
    assert np.array_equal(risk_at(memory, 5.0), risk_at(memory, 8.0))
    assert (risk_at(memory, 8.0) <= 1e-3).all()
    beta = memory.states.index("beta")
    assert risk_at(rule, 8.0)[beta] > risk_at(rule, 5.0)[beta] > 1e-2


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CDCI_GEN_SLOW") != "1", reason="set CDCI_GEN_SLOW=1 (~5 min)")
def test_finite_memory_s_risk_after_600_s_is_its_risk_after_60_s():
    study = CarStudy("country", duration=600.0)
    memory = Observer(study.predictor, study.scenario).run(study.log())
    assert memory.condition is None
    assert np.array_equal(risk_at(memory, 60.0), risk_at(memory, 600.0))
    assert (risk_at(memory, 600.0) <= 1e-3).all()


def test_the_score_compares_the_second_minute_s_risk_with_the_last_s():
    """On a 200-s drive: the largest risk in (60, 120] and in the last 60 s; all states at once."""
    times = np.arange(0.0, 200.5, 0.5)
    truth = Truth("flat", times, np.zeros((times.size, 7)), np.zeros(1), np.zeros((1, 2)), {})
    risk = {q: np.full(times.size, 1e-4) for q in STATES}
    risk["beta"][(times > 60) & (times <= 120)] = 2e-4
    risk["psi"][times == 190.0] = 2e-3  # one instant past the objective, late
    estimate = Estimate("cio-memory", times, {q: -np.ones(times.size) for q in STATES},
                        {q: np.ones(times.size) for q in STATES}, risk=risk)
    study = type("Study", (), {})()
    study.truth, study.drive = truth, "flat"
    study.readings = type("Readings", (), {"times": {"gyro": times}})()
    study.scenario = NAMESPACE["scenario"]
    cio = score(study, {"cio-memory": Run(estimate, 1.0)})["methods"]["cio-memory"]
    assert cio["risk_max"]["60-120"]["beta"] == 2e-4 and cio["risk_max"]["60-120"]["psi"] == 1e-4
    assert cio["risk_max"]["last 60"]["psi"] == 2e-3 and cio["risk_max"]["last 60"]["beta"] == 1e-4
    assert cio["all_met_after_10s"] == pytest.approx(1 - 1 / np.count_nonzero(times > 10))


def test_demo_car_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    status = main(["demo", "car", "--drive", "highway", "--duration", "2", "--out", str(out),
                   "--jobs", "1"])
    assert status == 0
    summary = json.loads((out / "car_summary.json").read_text())
    (drive,) = summary["drives"]
    assert drive["drive"] == "highway" and set(drive["methods"]) == {
        "cio-memory", "cio-aware", "ekf", "guaranteed"
    }
    for cio in ("cio-memory", "cio-aware"):
        assert set(drive["methods"][cio]["misses"].values()) == {0}
    for name in ("track", "heading_slip"):
        assert (out / f"car_highway_{name}.png").stat().st_size > 0
    assert (out / "car_highway_log.csv").exists() and (out / "car_highway_truth.csv").exists()
    printed = capsys.readouterr().out
    assert "highway, 2 s" in printed and "CIO (aware)" in printed
    assert "CIO + finite memory: reported risk" in printed


@pytest.mark.parametrize(("option", "value"), [("--drive", "moon"), ("--duration", "0.005")])
def test_bad_car_demo_options_exit_2(tmp_path, option, value):
    with pytest.raises(SystemExit) as raised:
        main(["demo", "car", option, value, "--out", str(tmp_path)])
    assert raised.value.code == 2
