"""Faults of real logs: a silent sensor, diverging bounds, outliers.

Logs from this folder's own simulator (``railway_log_writer``).
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import railway_log_writer as writer

from cdci_gen import generate, load_predictor
from cdci_gen.cli import main
from cdci_gen.errors import ConfidenceError
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading, Scenario, Sensor
from cdci_gen.runtime.tables import Table

SENSOR_RISK = 1e-4
STATE_OBJECTIVE_RISK = 1e-4
GAP = (100.0, 160.0)  # the sensor is silent on (100, 160] s: 60 s
OUTLIER_TIME = 25.0  # the paper's outlier instant (docs/railway-study.md)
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

x, y = sp.symbols("x y")
# x(t) = 1 / (1/x0 - t): finite-time escape; y follows it and no sensor reads y
model = Model(name="blowup", states=[x, y], rhs=[x**2, x])
scenario = Scenario(model, sensors=[Sensor("s", state="x")],
                    initial={"x": (0.9, 1.1, 0.99), "y": (0, 1, 0.99)},
                    objectives={"x": 0.99, "y": 0.99})
"""

READ_BOTH = BLOWUP_MODEL.replace("rhs=[x**2, x]", "rhs=[x**2, -y]").replace(
    'sensors=[Sensor("s", state="x")]', 'sensors=[Sensor("s", state="x"), Sensor("t", state="y")]'
)  # y decays and a sensor t reads it: every state read, a restart can bound the box

BLOWUP_LOG = ("time,channel,lower,upper,confidence\n"
              "0,s,0.9,1.1,0.99\n0.5,s,1.5,2.5,0.99\n5,s,0,1,0.99\n6,s,0,1,0.99\n")


def test_diverging_bounds_are_a_clear_condition_never_nan_or_inf(tmp_path, capsys, monkeypatch):
    # y is read by no sensor and has no finite domain: no restart can bound it
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    model = tmp_path / "blowup.py"
    model.write_text(BLOWUP_MODEL)
    log = tmp_path / "log.csv"
    log.write_text(BLOWUP_LOG)
    out = tmp_path / "estimates.csv"
    status = main(["observe", str(model), "--measurements", str(log), "--out", str(out)])
    assert status == 1
    err = capsys.readouterr().err
    assert "diverged at t=5.0" in err.splitlines()[-1]
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["time"] for r in rows] == ["0.0", "0.0", "0.5", "0.5"]
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("lower", "upper", "risk"))


def test_a_run_restarts_from_the_readings_after_its_box_diverged(tmp_path, capsys, monkeypatch):
    """Every state read: the box restarts from the first instant's readings after the
    divergence, each state its reading at its risk, and the divergence is a warning."""
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    model = tmp_path / "blowup.py"
    model.write_text(READ_BOTH)
    log = tmp_path / "log.csv"
    # x escapes before t = 5; at 5 only s reads (y unread: still lost), at 6 both do
    log.write_text(BLOWUP_LOG.replace("6,s,0,1,0.99\n", "6,s,0,0.5,0.99\n6,t,2,3,0.99\n"
                                      "6.5,s,0,0.6,0.99\n"))
    out = tmp_path / "estimates.csv"
    args = ["observe", str(model), "--measurements", str(log), "--out", str(out)]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "warning: diverged at t=5.0" in err and "restarted from the readings at t=6.0" in err
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert sorted({r["time"] for r in rows}) == ["0.0", "0.5", "6.0", "6.5"]
    at_restart = {r["state"]: r for r in rows if r["time"] == "6.0"}
    assert (float(at_restart["x"]["lower"]), float(at_restart["x"]["upper"])) == (0.0, 0.5)
    assert (float(at_restart["y"]["lower"]), float(at_restart["y"]["upper"])) == (2.0, 3.0)
    for r in at_restart.values():
        assert float(r["risk"]) == pytest.approx(0.01, rel=1e-12)
        assert "restarted: the box diverged at t=5.0" in r["expression"]
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("lower", "upper", "risk"))
    # a recovered divergence is a warning: --strict makes it exit status 1
    assert main([*args, "--strict"]) == 1


WRAPPED_BLOWUP = """
import math
import sympy as sp
from cdci_gen import Model
from cdci_gen.observer import Scenario, Sensor

psi, w = sp.symbols("psi w")
# w escapes in finite time (dw/dt = w^2); psi turns with w, read by three compasses
model = Model(name="wrapblow", states=[psi, w], rhs=[w, w**2])
compasses = [Sensor(c, state="psi", period=2 * math.pi) for c in ("c1", "c2", "c3")]
scenario = Scenario(model, sensors=[*compasses, Sensor("g", state="w")],
                    initial={"psi": (-0.1, 0.1, 0.99), "w": (0.9, 1.1, 0.99)},
                    objectives={"psi": 0.97, "w": 0.99})
"""


def test_a_restart_moves_wrapped_readings_around_a_correct_one(tmp_path):
    """Three compasses read psi = 0 at the restart: c1 failed, half a turn off,
    c2 and c3 (a wide one, reaching c1's copy at -pi) hold the truth. Moved next
    to c1 alone, c2 stays at 0 and c3 goes a turn up: the two correct readings
    on different copies, the rule's interval (c1 | c2) & c3 is c1's copy with
    c3's, and missed the truth though only c1 failed. Each reading in turn is
    the anchor; the hull holds the truth whenever the rule's event does."""
    model = tmp_path / "wrapblow.py"
    model.write_text(WRAPPED_BLOWUP)
    namespace = load_model_file(model)
    predictor = load_predictor(generate(namespace["model"], out_dir=tmp_path / "generated"))
    pi = np.pi
    log = [Reading(0.0, "c1", -0.1, 0.1, 0.01), Reading(0.0, "c2", -0.1, 0.1, 0.01),
           Reading(0.0, "c3", -0.1, 0.1, 0.01), Reading(0.0, "g", 0.9, 1.1, 0.01),
           Reading(5.0, "c1", pi - 0.05, pi + 0.05, 0.01),
           Reading(5.0, "c2", -0.02, 0.08, 0.01), Reading(5.0, "c3", -pi - 0.01, 0.01, 0.01),
           Reading(5.0, "g", 0.0, 1.0, 0.01)]
    result = Observer(predictor, namespace["scenario"]).run(log)
    assert [time for _, time in result.restarts] == [5.0]
    lo, hi = result.lower[-1, 0], result.upper[-1, 0]
    # the truth psi = 0 on the circle: some copy 2 pi k inside the interval
    assert np.floor(hi / (2 * pi)) >= np.ceil(lo / (2 * pi)), (lo, hi)
    assert result.risk[-1, 0] < 0.03  # what the rule claims: (c1 | c2) & c3 at risk 1e-2 each


def test_a_log_ending_before_a_restart_ends_with_the_divergence(tmp_path):
    """Lost at t = 5 and no instant reads y after it: the run ends stopped there."""
    model = tmp_path / "blowup.py"
    model.write_text(READ_BOTH)
    namespace = load_model_file(model)
    predictor = load_predictor(generate(namespace["model"], out_dir=tmp_path / "generated"))
    log = [Reading(0.0, "s", 0.9, 1.1, 0.01), Reading(0.0, "t", 0.0, 1.0, 0.01),
           Reading(5.0, "s", 0.0, 1.0, 0.01), Reading(6.0, "s", 0.0, 1.0, 0.01)]
    observer = Observer(predictor, namespace["scenario"])
    result = observer.run(log)
    assert list(result.times) == [0.0]
    assert (result.condition.kind, result.condition.time) == ("diverged", 5.0)
    assert result.restarts == [] and observer.restarts == []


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


def test_the_vessel_at_a_reading_risk_above_its_objectives_restarts_and_holds_the_truth():
    """The review's log: readings at risk 1e-2 against the scenario's objectives 1e-4.
    No reading can narrow a box at that objective (an intersection with one is at
    least 1e-2 risky), so every correction keeps its prediction (the union), whose
    bound dynamics escape in finite time: the run used to stop at t = 4.45 s. Now
    it restarts from the readings at the next instant reading every state (the
    whole seconds, where the GNSS reads) and goes on to the end of the log."""
    import math

    from cdci_gen import simulate
    from cdci_gen.builtin import model_file

    run = simulate("vessel", duration=30, seed=4, risk=1e-2)
    scenario = load_model_file(model_file("vessel"))["scenario"]
    result = Observer(load_predictor("vessel"), scenario).run([Reading(*r) for r in run.rows])
    assert result.condition is None
    lost, restart = result.restarts[0]
    assert lost.kind == "diverged" and 4.0 < lost.time < 5.0 and restart == 5.0
    assert len(result.restarts) >= 2
    assert all(time == int(time) for _, time in result.restarts)
    at = int(np.flatnonzero(result.times == 5.0)[0])
    # no estimate between the divergence and the restart
    assert result.times[at - 1] == pytest.approx(lost.time - 0.1)
    assert np.all(result.risk[at] == 1e-2)
    windows = [1.0, 1.0, 0.05, 0.04, 0.04, 0.02]  # each state's reading alone
    assert np.allclose(result.upper[at] - result.lower[at], windows, rtol=1e-9)
    note = f"restarted: the box diverged at t={lost.time!r}"
    assert all(note in e for e in result.expressions[at])
    k = np.searchsorted(run.times, result.times - 1e-9)
    for i, state in enumerate(result.states):
        truth = run.truth[state][k]
        if state == "psi":  # on the circle: the copy nearest the interval
            mid = (result.lower[:, i] + result.upper[:, i]) / 2
            truth = truth + 2 * math.pi * np.round((mid - truth) / (2 * math.pi))
        assert np.all((result.lower[:, i] <= truth) & (truth <= result.upper[:, i])), state
