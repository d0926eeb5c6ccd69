"""Faults of real logs: a silent sensor, diverging bounds, outliers.

Logs from this folder's own simulator (``railway_log_writer``).
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import railway_log_writer as writer

from cdci_gen import load_predictor
from cdci_gen.cli import main
from cdci_gen.errors import ConfidenceError
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading, Scenario, Sensor
from cdci_gen.runtime.tables import Table

SENSOR_RISK = 1e-4
STATE_OBJECTIVE_RISK = 1e-4
GAP = (100.0, 160.0)  # the sensor is silent on (100, 160] s: 60 s
OUTLIER_TIME = 25.0  # PAPER-NOTES §6
OUTLIER_OFFSET = {"gps": 25.0, "radar": 5.0, "acc1": 0.5}  # beyond each window: disjoint


@pytest.fixture(scope="module")
def setting():
    run = writer.simulate(seed=5, duration=200)
    predictor = load_predictor("generated/railway.py")
    scenario = load_model_file("models/railway.py")["scenario"]
    tables = {"r": Table(run.breakpoints, run.rates, name="r")}
    return run, predictor, scenario, tables


def readings(run, drop=lambda t, channel: False, shift=None):
    out = []
    for t, channel, lo, hi, confidence in run.rows:
        if drop(t, channel):
            continue
        if shift and shift[0] == channel and t == OUTLIER_TIME:
            lo, hi = lo + shift[1], hi + shift[1]
        out.append(Reading(t, channel, lo, hi, 0.0 if confidence == "1" else SENSOR_RISK))
    return out


def truth_inside(run, result):
    index = np.searchsorted(run.times, result.times)
    truth = run.truth[index]
    return (result.lower <= truth) & (truth <= result.upper)


@pytest.mark.parametrize(("channel", "state"), [("gps", 0), ("radar", 1)])
def test_a_sensor_silent_for_60_s(setting, channel, state):
    run, predictor, scenario, tables = setting
    silent = readings(run, drop=lambda t, c: c == channel and GAP[0] < t <= GAP[1])
    result = Observer(predictor, scenario, tables=tables).run(silent)
    assert truth_inside(run, result).all()
    times = result.times
    width = result.upper[:, state] - result.lower[:, state]
    risk = result.risk[:, state]
    during = (times > GAP[0]) & (times <= GAP[1])
    before = int(np.flatnonzero(times == GAP[0])[0])
    after = before + int(during.sum()) + 1
    # bounds grow with the predictor while the sensor is silent
    assert np.all(np.diff(width[before:after]) > 0)
    # confidences stay honest: the prediction's risk, above the objective's, flagged unmet
    assert np.all(risk[during] > STATE_OBJECTIVE_RISK)
    assert not any(result.objective_met[k][state] for k in np.flatnonzero(during))
    assert all(result.expressions[k][state] == "pred" for k in np.flatnonzero(during))
    # and each prediction is at least as risky as the box it came from
    assert np.all(risk[during] >= result.risk[np.flatnonzero(during) - 1].max(axis=1))
    # the estimate tightens again when the sensor returns
    window = writer.WINDOW[channel]
    assert width[after] <= window + 1e-9 < width[after - 1]
    assert result.objective_met[after][state]


BLOWUP_MODEL = """\
import sympy as sp
from cdci_gen import Model
from cdci_gen.observer import Scenario, Sensor

x = sp.Symbol("x")
model = Model(name="blowup", states=[x], rhs=[x**2])  # x(t) = 1 / (1/x0 - t): finite-time escape
scenario = Scenario(model, sensors=[Sensor("s", state="x")], initial={"x": (0.9, 1.1, 0.99)},
                    objectives={"x": 0.99})
"""


def test_diverging_bounds_are_a_clear_condition_never_nan_or_inf(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    model = tmp_path / "blowup.py"
    model.write_text(BLOWUP_MODEL)
    log = tmp_path / "log.csv"
    log.write_text("time,channel,lower,upper,confidence\n"
                   "0,s,0.9,1.1,0.99\n0.5,s,1.5,2.5,0.99\n5,s,0,1,0.99\n6,s,0,1,0.99\n")
    out = tmp_path / "estimates.csv"
    status = main(["observe", str(model), "--measurements", str(log), "--out", str(out)])
    assert status == 1
    err = capsys.readouterr().err
    assert "diverged at t=5.0" in err.splitlines()[-1]
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["time"] for r in rows] == ["0.0", "0.5"]
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("lower", "upper", "risk"))


@pytest.mark.parametrize("channel", ["gps", "radar", "acc1"])
def test_an_outlier_does_not_break_the_selection_aware_observer(setting, channel):
    run, predictor, scenario, tables = setting
    log = readings(run, shift=(channel, OUTLIER_OFFSET[channel]))
    result = Observer(predictor, scenario, tables=tables).run(log)
    assert result.condition is None and len(result.times) == len(run.times)
    assert truth_inside(run, result).all()
    at = int(np.flatnonzero(result.times == OUTLIER_TIME)[0])
    objective_risks = [scenario.objective_risk(state) for state in scenario.names.states]
    assert np.all(result.risk[at] <= np.array(objective_risks) * (1 + 1e-12))


@pytest.mark.parametrize(("channel", "state"), [("gps", 0), ("radar", 1)])
def test_the_papers_rule_takes_the_outlier_alone_and_recovers_next(setting, channel, state):
    run, predictor, scenario, tables = setting
    log = readings(run, shift=(channel, OUTLIER_OFFSET[channel]))
    result = Observer(predictor, scenario.with_correction("paper"), tables=tables).run(log)
    inside = truth_inside(run, result)
    at = int(np.flatnonzero(result.times == OUTLIER_TIME)[0])
    assert result.expressions[at][state] == channel
    assert not inside[at, state]
    assert inside[at + 1:].all()


def test_an_outlier_stops_the_guaranteed_observer_at_its_time(setting):
    run, predictor, scenario, tables = setting
    log = readings(run, shift=("gps", OUTLIER_OFFSET["gps"]))
    result = Observer(predictor, scenario.with_correction("intersection"), tables=tables).run(log)
    assert (result.condition.kind, result.condition.time) == ("empty_intersection", OUTLIER_TIME)
    assert result.condition.state == "p"
    assert result.times[-1] == OUTLIER_TIME - 1
    assert np.all(np.isfinite(result.lower)) and np.all(np.isfinite(result.upper))


def test_more_intervals_than_the_search_takes_is_an_error_naming_the_state(setting):
    """Eight position sensors and the prediction: nine intervals for p at one instant."""
    run, predictor, scenario, tables = setting
    extra = [f"gps{k}" for k in range(7)]
    crowded = Scenario(
        scenario.names,
        sensors=[*scenario.sensors, *(Sensor(name, state="p") for name in extra)],
        inputs=scenario.inputs,
        initial=scenario.initial,
        parameters=scenario.parameters,
        objectives=scenario.objectives,
        dependent=scenario.dependent,
    )
    log = readings(run)
    gps = [r for r in log if r.channel == "gps"]
    log += [Reading(r.time, name, r.lower, r.upper, r.risk) for r in gps for name in extra]
    log.sort(key=lambda r: r.time)
    message = r"'p' at t=0.0: 9 intervals to combine \(initial, gps"
    with pytest.raises(ConfidenceError, match=message):
        Observer(predictor, scenario=crowded, tables=tables).run(log)
