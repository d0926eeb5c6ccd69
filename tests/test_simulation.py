"""The truth simulator: draws, schedule, integration, error laws, log and CLI."""

from __future__ import annotations

import csv
import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import binom

import cdci_gen
from cdci_gen.cli import main
from cdci_gen.errors import ScenarioError, SimulationError
from cdci_gen.model import load_model_file
from cdci_gen.observer import Scenario, Sensor, read_measurements
from cdci_gen.simulation.run import Plan, draw_readings, quantity_at, run_truths
from cdci_gen.studies.railway.track import default_track

UNICYCLE = '''
import numpy as np
import sympy as sp
from cdci_gen import Model
from cdci_gen.observer import Scenario, Sensor

x, y, theta, v, omega, a, b = sp.symbols("x y theta v omega a b")
model = Model(name="unicycle", states=[x, y, theta, v, omega],
              rhs=[v * sp.cos(theta), v * sp.sin(theta), omega, a, b], inputs=[a, b],
              domain={v: (0, sp.oo)})
scenario = Scenario(model, sensors=[
        Sensor("gnss_x", state="x", rate=1, half_width=2.5),
        Sensor("gnss_y", state="y", rate=1, half_width=2.5),
        Sensor("compass", state="theta", period=2 * np.pi, rate=5, half_width=0.05),
        Sensor("wheel", state="v", rate=10, half_width=0.05),
        Sensor("gyro", state="omega", rate=10, half_width=0.01)],
    inputs=["a", "b"],
    initial={"x": (-5, 5), "y": (-5, 5), "theta": (-0.1, 0.1), "v": (1, 2), "omega": (0.2, 0.3)},
    initial_confidence=1 - 1e-4,
    objectives={"x": 1 - 1e-4, "y": 1 - 1e-4, "theta": 1 - 1e-4, "v": 1 - 1e-4,
                "omega": 1 - 1e-4})

def truth_inputs(t, x):
    a = 0.3 * np.sin(0.1 * t)
    return {"a": (a - 0.2, a + 0.2), "b": (-0.1, 0.1, 0.999)}
'''


@pytest.fixture(scope="module")
def unicycle_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("unicycle") / "unicycle.py"
    path.write_text(UNICYCLE)
    return path


@pytest.fixture(scope="module")
def unicycle(unicycle_file):
    namespace = load_model_file(unicycle_file)
    return namespace["model"], namespace["scenario"], namespace["truth_inputs"]


def test_the_drawn_parameters_and_initial_state_lie_inside_their_intervals():
    scenario = load_model_file("vessel")["scenario"]
    for seed in range(20):
        run = cdci_gen.simulate("vessel", duration=1.0, seed=seed)
        for name, value in run.parameters.items():
            assert scenario.parameters[name].lower <= value <= scenario.parameters[name].upper
        for name, value in run.initial.items():
            assert scenario.initial[name].lower <= value <= scenario.initial[name].upper
            assert run.truth[name][0] == value


def test_each_sensor_reads_at_its_rate_and_the_inputs_come_first(unicycle_file):
    run = cdci_gen.simulate(unicycle_file, duration=10.0, seed=3)
    times: dict[str, list[float]] = {}
    for t, channel, _lo, _hi, _risk in run.rows:
        times.setdefault(channel, []).append(t)
    for channel, rate in (("gnss_x", 1), ("gnss_y", 1), ("compass", 5), ("wheel", 10),
                          ("gyro", 10)):
        assert times[channel] == [k / rate for k in range(1, 10 * rate + 1)]
    # inputs at 0, then every 0.1 s from half the fastest sensor's period (0.05 s) on
    assert times["a"] == [0.0] + [0.05 + j / 10 for j in range(100)]
    assert [row[0] for row in run.rows] == sorted(row[0] for row in run.rows)
    first = [row[1] for row in run.rows if row[0] == 1.0]
    assert first == ["gnss_x", "gnss_y", "compass", "wheel", "gyro"]
    assert run.times.tolist() == [k / 10 for k in range(101)]


def test_an_input_is_logged_as_its_interval_and_the_truth_is_its_midpoint(unicycle):
    model, scenario, inputs = unicycle
    plan = Plan(model, scenario, duration=5.0, truth_inputs=inputs)
    runs = run_truths(plan, [np.random.default_rng(0)])
    expected = 0.3 * np.sin(0.1 * plan.input_times)
    assert np.allclose(runs.input_true[:, 0, 0], expected, rtol=0, atol=1e-15)
    assert np.allclose(runs.input_upper[:, 0, 0] - runs.input_lower[:, 0, 0], 0.4)
    assert runs.input_risk[0].tolist() == [0.0, pytest.approx(1e-3, rel=1e-12)]
    # v integrates a exactly: the truth's v at t = 5 is v0 + the held inputs' integral
    steps = np.diff(np.append(plan.input_times, 5.0))
    v_end = runs.initial[3, 0] + np.sum(runs.input_true[:, 0, 0] * steps)
    assert runs.states[-1, 3, 0] == pytest.approx(v_end, abs=1e-12)


def _vessel_rhs(y, u, par):
    """The vessel's equations, written again by hand (models/vessel.py's docstring)."""
    _x, _y, psi, su, sv, r = y
    tau_u, tau_r = u
    m11, m22, m33, d11, d22, d33 = par
    return [su * math.cos(psi) - sv * math.sin(psi), su * math.sin(psi) + sv * math.cos(psi), r,
            (tau_u + m22 * sv * r - d11 * su) / m11, (-m11 * su * r - d22 * sv) / m22,
            (tau_r + (m11 - m22) * su * sv - d33 * r) / m33]


def _railway_rhs(y, u, par, track):
    p, v, alpha = y
    mass, a, b, c, g = par
    return [v, (u[0] - a - b * v - c * v * v) / mass - g * math.sin(alpha),
            track.r_scalar(p) * v]


def _reference(plan, runs, rhs):
    """The same truth by scipy's DOP853 at rtol = atol = 1e-12, input span by input span."""
    edges = np.append(plan.input_times, plan.duration)
    state = runs.initial[:, 0]
    times, values = [], []
    for j, (t0, t1) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        wanted = plan.truth_times[(plan.truth_times >= t0) & (plan.truth_times <= t1)]
        u = runs.input_true[j, :, 0]
        solution = solve_ivp(lambda _t, y, u=u: rhs(y, u, runs.parameters[:, 0]), (t0, t1),
                             state, method="DOP853", rtol=1e-12, atol=1e-12,
                             t_eval=np.union1d(wanted, [t1]))
        keep = np.isin(solution.t, wanted) & ~np.isin(solution.t, times)
        times.extend(solution.t[keep].tolist())
        values.extend(solution.y[:, keep].T.tolist())
        state = solution.y[:, -1]
    return np.array(times), np.array(values)


@functools.lru_cache(maxsize=1)
def _vehicle2():
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    return parameters_vehicle2()  # reads the package's YAML files: once


def _car_rhs(y, u, par):
    """CommonRoad's own ``vehicle_dynamics_st`` (the package models/car.py transcribes)."""
    from types import SimpleNamespace

    from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

    a, b, h_s, m, inertia, mu, c_sf, c_sr = par
    assert c_sf == c_sr  # the package has one cornering stiffness coefficient
    package = _vehicle2()
    p = SimpleNamespace(a=a, b=b, h_s=h_s, m=m, I_z=inertia,
                        tire=SimpleNamespace(p_dy1=mu, p_ky1=-c_sf * mu),
                        steering=package.steering, longitudinal=package.longitudinal)
    return vehicle_dynamics_st(list(y), list(u), p)


def _car_scenario():
    """The car's scenario with C_Sf = C_Sr (a point inside their interval), as CommonRoad has."""
    import copy

    from cdci_gen.scenario import Prior

    scenario = copy.copy(load_model_file("car")["scenario"])
    parameters = dict(scenario.parameters)
    prior = parameters["C_Sf"]
    middle = 0.5 * (prior.lower + prior.upper)
    point = Prior(middle, middle, risk=prior.risk)
    parameters.update(C_Sf=point, C_Sr=point)
    object.__setattr__(scenario, "parameters", parameters)
    return scenario


@pytest.mark.parametrize("name, duration", [("vessel", 60.0), ("railway", 60.0), ("car", 20.0)])
def test_the_truth_agrees_with_scipy_far_inside_the_sensor_windows(name, duration):
    namespace = load_model_file(name)
    track = default_track()
    tables = {"r": track.table()} if name == "railway" else None
    scenario = _car_scenario() if name == "car" else namespace["scenario"]
    plan = Plan(namespace["model"], scenario, duration=duration,
                truth_inputs=namespace["truth_inputs"], tables=tables)
    runs = run_truths(plan, [np.random.default_rng(5)])
    rhs = {"vessel": _vessel_rhs, "car": _car_rhs,
           "railway": lambda y, u, p: _railway_rhs(y, u, p, track)}[name]
    times, reference = _reference(plan, runs, rhs)
    assert times.tolist() == plan.truth_times.tolist()
    ours = runs.states[np.searchsorted(plan.events, times), :, 0]
    half = {s.state: s.half_width for s in namespace["scenario"].sensors if s.state}
    for i, state in enumerate(plan.truth.states):
        error = np.max(np.abs(ours[:, i] - reference[:, i]))
        scale = half.get(state, min(half.values()))
        assert error < 1e-5 * scale, (state, error)


@pytest.mark.parametrize("law", ["uniform", "gaussian", "student", "skew"])
def test_readings_miss_the_truth_at_exactly_their_stated_risk(unicycle, law):
    model, scenario, inputs = unicycle
    plan = Plan(model, scenario, duration=20.0, truth_inputs=inputs)
    rngs = [np.random.default_rng([1, run]) for run in range(100)]
    runs = run_truths(plan, rngs)
    risk = 0.05
    readings = draw_readings(plan, runs, rngs, law, risk)
    misses = total = 0
    for channel, (lower, upper) in zip(plan.channels, readings, strict=True):
        value = quantity_at(plan, runs, channel.quantity, channel.times)
        if channel.period is not None:  # a wrapped reading holds a copy of the angle
            assert np.all((-math.pi < (lower + upper) / 2) & ((lower + upper) / 2 <= math.pi))
            value = lower + np.mod(value - lower, channel.period)
        misses += int(np.sum((value < lower) | (value > upper)))
        total += value.size
    # two-sided binomial test at 1e-4: the rate is the stated risk, neither above nor below
    assert binom.cdf(misses, total, risk) > 5e-5
    assert binom.sf(misses - 1, total, risk) > 5e-5


def test_a_derived_reading_measures_its_expression_with_the_input_in_effect():
    track = default_track()
    run = cdci_gen.simulate("railway", duration=20.0, seed=2, tables={"r": track.table()},
                            law="uniform", risk=1e-12)
    force = {}
    for t, channel, lo, _hi, _risk in run.rows:
        if channel == "Fj":
            force[t] = lo
    par = run.parameters
    k = 10  # t = 10 s: the force set at 9.5 s holds
    v, alpha = run.truth["v"][k], run.truth["alpha"][k]
    dv_dt = (force[9.5] - par["A"] - par["B"] * v - par["C"] * v * v) / par["M"] \
        - par["g"] * math.sin(alpha)
    centres = [(lo + hi) / 2 for t, c, lo, hi, _r in run.rows if t == 10.0 and c[:3] == "acc"]
    assert len(centres) == 3
    for centre in centres:
        assert abs(centre - dv_dt) <= 0.05 * (1 + 1e-9)


def test_a_truth_leaving_the_domain_stops_with_a_one_line_error(unicycle):
    model, scenario, _ = unicycle
    with pytest.raises(SimulationError, match=r"true v = .* left its domain \[0, inf\]"):
        cdci_gen.simulate(model, scenario=scenario, duration=20.0,
                          inputs={"a": (-1.0, -1.0), "b": (0.0, 0.0)})


def test_a_sensor_without_rate_or_half_width_cannot_be_simulated(unicycle):
    model, scenario, inputs = unicycle
    bare = Scenario(model, sensors=[Sensor("gnss_x", state="x", rate=1.0)], inputs=["a", "b"],
                    initial=scenario.initial, objectives={"x": 0.9})
    with pytest.raises(ScenarioError, match="sensor 'gnss_x' has no half_width="):
        cdci_gen.simulate(model, scenario=bare, duration=5.0, inputs=inputs)


@pytest.mark.parametrize(
    ("returned", "message"),
    [
        pytest.param({"a": (0.0, 0.0)}, "no interval for input 'b'", id="missing"),
        pytest.param({"a": (1.0, 0.0), "b": (0, 0)}, "input 'a': lower bound above upper",
                     id="reversed"),
        pytest.param({"a": (0, 0), "b": (0, 0), "c": (0, 0)}, "'c' is not an input",
                     id="unknown"),
        pytest.param({"a": (0, math.inf), "b": (0, 0)}, "not finite", id="infinite"),
        pytest.param({"a": (0, 0), "b": (0, 0, 1.5)}, r"confidence 1.5 is not in \(0, 1\]",
                     id="confidence"),
    ],
)
def test_bad_truth_inputs_are_named(unicycle, returned, message):
    model, scenario, _ = unicycle
    with pytest.raises(SimulationError, match=message):
        cdci_gen.simulate(model, scenario=scenario, duration=2.0,
                          inputs=lambda t, x: returned)


def test_a_model_with_a_table_needs_its_data():
    with pytest.raises(ScenarioError, match="table 'r' has no data"):
        cdci_gen.simulate("railway", duration=5.0)


def test_the_cli_writes_a_log_the_observer_reads_and_the_truth(tmp_path, unicycle_file):
    log, truth = tmp_path / "log.csv", tmp_path / "truth.csv"
    status = main(["simulate", str(unicycle_file), "--duration", "5", "--seed", "4",
                   "--law", "gaussian", "--risk", "0.01", "--out", str(log),
                   "--truth", str(truth)])
    assert status == 0
    scenario = load_model_file(unicycle_file)["scenario"]
    readings = read_measurements(log, [s.name for s in scenario.sensors] + ["a", "b"])
    sensors = [r for r in readings if r.channel == "gyro"]
    assert len(sensors) == 50 and all(r.risk == 0.01 for r in sensors)
    with truth.open(newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "x", "y", "theta", "v", "omega"]
    assert [float(r[0]) for r in rows[1:]] == [k / 10 for k in range(51)]
    again = tmp_path / "again.csv"
    main(["simulate", str(unicycle_file), "--duration", "5", "--seed", "4", "--law",
          "gaussian", "--risk", "0.01", "--out", str(again), "--truth", str(truth)])
    assert again.read_text() == log.read_text()  # one seed, one log


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        pytest.param(["vessel", "--duration", "0"], "duration 0.0 is not a positive", id="dur"),
        pytest.param(["vessel", "--duration", "5", "--risk", "1.5"], "risk 1.5", id="risk"),
        pytest.param(["nowhere.py", "--duration", "5"], "nowhere.py", id="model"),
        pytest.param(["railway", "--duration", "5"], "table 'r' has no data", id="table"),
        pytest.param(["vessel", "--duration", "5", "--out", "missing/log.csv"],
                     "folder does not exist", id="folder"),
        pytest.param(["vessel", "--duration", "5", "--seed", "-1"], "seed -1", id="seed"),
    ],
)
def test_bad_input_is_one_line_and_exit_2_with_nothing_written(
    tmp_path, monkeypatch, capsys, arguments, message
):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *arguments]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_offers_the_librarys_laws():
    from cdci_gen.cli import simulate as cli
    from cdci_gen.coverage.laws import LAWS

    assert cli.LAWS == LAWS


def test_a_truth_inputs_written_for_floats_drives_many_runs_one_by_one(unicycle):
    model, scenario, _ = unicycle

    def floats_only(t, x):  # min() and math.sin() of a state: no arrays
        a = min(0.3 * math.sin(0.1 * t), 2.0 - x["v"])
        return {"a": (a - 0.1, a + 0.1), "b": (0.0, 0.0)}

    plan = Plan(model, scenario, duration=5.0, truth_inputs=floats_only)
    together = run_truths(plan, [np.random.default_rng([2, r]) for r in range(3)])
    for r in range(3):
        alone = run_truths(plan, [np.random.default_rng([2, r])])
        assert np.allclose(together.states[:, :, r], alone.states[:, :, 0], rtol=0, atol=1e-12)
        assert np.array_equal(together.input_lower[:, :, r], alone.input_lower[:, :, 0])


def test_a_wrapped_derived_reading_is_reported_in_its_principal_range():
    # the car's course over ground psi + beta, read modulo 2 pi (models/car.py)
    run = cdci_gen.simulate("car", duration=2.0, seed=1)
    centres = np.array([(lo + hi) / 2 for _t, c, lo, hi, _r in run.rows if c == "gnss_course"])
    assert centres.size == 20
    assert np.all((-math.pi < centres) & (centres <= math.pi))
    course = (run.truth["psi"] + run.truth["beta"])[10::10]  # the truth every 0.1 s
    gap = np.mod(centres - course + math.pi, 2 * math.pi) - math.pi
    assert np.all(np.abs(gap) <= 0.02 / (1 - 1e-4))  # within the uniform law's window



def test_the_cars_course_is_read_at_2_m_s_and_faster_only_as_in_the_study():
    from cdci_gen.studies.car.simulate import COURSE_FROM_SPEED

    sensors = {s.name: s for s in load_model_file("car")["scenario"].sensors}
    assert sensors["gnss_course"].reads_while == (("v", COURSE_FROM_SPEED, math.inf),)
    assert all(not s.reads_while for name, s in sensors.items() if name != "gnss_course")
    run = cdci_gen.simulate("car", duration=2.0, seed=0)  # from 0.11 m/s, at 2 m/s^2
    course = [t for t, c, *_ in run.rows if c == "gnss_course"]
    speed = dict(zip(run.times.tolist(), run.truth["v"].tolist(), strict=True))
    assert course == [k / 10 for k in range(1, 21) if speed[k / 10] >= 2.0]
    assert len(course) == 11


WHEEL = 'Sensor("wheel", state="v", rate=10, half_width=0.05)'


def test_a_sensor_reads_only_while_its_condition_holds(unicycle_file, tmp_path):
    # the wheel reads only while v >= 1.5 m/s (v starts in [1, 2] and grows)
    path = tmp_path / "unicycle.py"
    path.write_text(unicycle_file.read_text().replace(
        WHEEL, WHEEL[:-1] + ', reads_while={"v": (1.5, np.inf)})'))
    silent = read = 0
    for seed in range(4):
        run = cdci_gen.simulate(path, duration=10.0, seed=seed)
        every = cdci_gen.simulate(unicycle_file, duration=10.0, seed=seed)
        wheel = [t for t, c, *_ in run.rows if c == "wheel"]
        fast = run.times[run.truth["v"] >= 1.5]
        assert wheel == [t for t in fast.tolist() if t > 0]
        # the draws do not depend on the truth: every other row is the same
        assert [r for r in run.rows if r[1] != "wheel"] == [
            r for r in every.rows if r[1] != "wheel"]
        silent += len(wheel) < 100
        read += len(wheel) > 0
    assert silent and read


@pytest.mark.parametrize("reads_while, message", [
    ({"w": (0, 1)}, "'w' is not a state or derived"),
    ({"v": (2, 1)}, "is not an interval lower <= upper"),
    ({"v": ("a", 1)}, "'a' is not a number"),
    ("v", r"give \{quantity: \(lower, upper\)\}, not 'v'"),
])
def test_a_bad_sensor_condition_is_named(unicycle, reads_while, message):
    model = unicycle[0]
    with pytest.raises(ScenarioError, match=message):
        Scenario(model, sensors=[Sensor("wheel", state="v", reads_while=reads_while)],
                 inputs=["a", "b"], initial={s: (0, 1) for s in ("x", "y", "theta", "v", "omega")},
                 objectives={"v": 0.99})
