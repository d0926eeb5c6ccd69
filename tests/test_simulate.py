"""The truth of the railway study: trajectory, controller, sensors and log files."""

import csv

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cdci_gen.errors import ScenarioError
from cdci_gen.studies.railway.simulate import (
    CONTROL_OFFSET,
    CRUISE_SPEED,
    DURATION,
    SENSOR_QUANTITY,
    SENSOR_RISK,
    SENSOR_WINDOW,
    START_SPEED,
    TABLE_1,
    Outlier,
    draw_readings,
    model_rhs,
    simulate_truth,
    write_log,
    write_truth,
)

PAPER_INSTANTS = 601  # 600 s sampled every second
PAPER_INITIAL_V = (0.0, 0.1)  # m/s


@pytest.fixture(scope="module")
def truth():
    return simulate_truth()


def test_run_lasts_600_s_sampled_every_second(truth):
    assert truth.times.size == PAPER_INSTANTS
    assert np.array_equal(truth.times, np.arange(PAPER_INSTANTS, dtype=float))


def test_starts_at_the_origin_inside_the_paper_initial_speed(truth):
    assert truth.p[0] == 0.0
    assert PAPER_INITIAL_V[0] <= truth.v[0] == START_SPEED <= PAPER_INITIAL_V[1]
    assert truth.alpha[0] == truth.track.alpha(0.0)


def test_controller_reaches_and_holds_the_cruise_speed(truth):
    cruising = truth.times >= 200.0
    assert np.max(np.abs(truth.v[cruising] - CRUISE_SPEED)) < 0.01 * CRUISE_SPEED
    assert np.all(truth.v >= 0.0)


def test_slope_follows_the_track(truth):
    assert np.max(np.abs(truth.alpha - truth.track.alpha(truth.p))) < 1e-8


def test_train_meets_the_slopes(truth):
    assert np.max(np.abs(truth.alpha)) > 0.025


def test_force_changes_only_half_way_between_readings(truth):
    assert truth.force_times[0] == 0.0
    assert np.array_equal(truth.force_times[1:], np.arange(600) + CONTROL_OFFSET)
    assert not np.any(np.isin(truth.force_times[1:], truth.times))


def test_trajectory_matches_an_independent_integration(truth):
    """Re-integrate the first 20 s with another method at a tighter tolerance."""
    state = np.array([truth.p[0], truth.v[0], truth.alpha[0]])
    edges = [t for t in truth.force_times if t < 20.0] + [20.0]
    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        force = truth.force_at(t0)
        state = solve_ivp(
            lambda _t, y, f=force: model_rhs(y, f, truth.track),
            (t0, t1),
            state,
            method="Radau",
            rtol=1e-12,
            atol=1e-14,
        ).y[:, -1]
    expected = np.array([truth.p[20], truth.v[20], truth.alpha[20]])
    assert np.allclose(state, expected, rtol=0, atol=[1e-7, 1e-9, 1e-11])


def test_acceleration_is_the_model_rate_with_the_force_in_effect(truth):
    for k in (0, 1, 25, 300, 600):
        state = np.array([truth.p[k], truth.v[k], truth.alpha[k]])
        force = truth.force_at(truth.times[k])
        assert truth.acceleration[k] == pytest.approx(model_rhs(state, force, truth.track)[1])


def test_parameters_are_table_1():
    assert TABLE_1 == {"M": 816.0, "g": 10.0, "A": 4.82, "B": 0.23508, "C": 0.013608}


@pytest.mark.parametrize("channel", [pytest.param(c, id=c) for c in SENSOR_QUANTITY])
def test_undisturbed_readings_hold_the_truth_in_their_window(truth, channel):
    readings = draw_readings(truth, seed=3)
    value = truth.quantity(SENSOR_QUANTITY[channel])
    lower, upper = readings.lower[channel], readings.upper[channel]
    assert np.all((lower <= value) & (value <= upper))
    assert np.allclose(upper - lower, SENSOR_WINDOW[channel])
    error = readings.center(channel) - value
    half = SENSOR_WINDOW[channel] / 2
    assert np.max(np.abs(error)) > 0.9 * half  # uniform over the whole window
    assert abs(np.mean(error)) < 0.1 * half


def test_readings_are_deterministic_per_seed(truth):
    first, again, other = (draw_readings(truth, seed=s) for s in (7, 7, 8))
    assert np.array_equal(first.lower["gps"], again.lower["gps"])
    assert not np.array_equal(first.lower["gps"], other.lower["gps"])
    assert first.risk == SENSOR_RISK


@pytest.mark.parametrize("channel", [pytest.param(c, id=c) for c in ("gps", "radar", "acc1")])
def test_an_outlier_misses_the_truth_at_its_instant_only(truth, channel):
    readings = draw_readings(truth, seed=0, outliers=[Outlier(channel)])
    value = truth.quantity(SENSOR_QUANTITY[channel])
    holds = (readings.lower[channel] <= value) & (value <= readings.upper[channel])
    assert np.flatnonzero(~holds).tolist() == [25]


@pytest.mark.parametrize(
    "outlier",
    [
        pytest.param(Outlier("lidar", offset=1.0), id="unknown-channel"),
        pytest.param(Outlier("gps", time=25.5), id="not-a-reading-instant"),
        pytest.param(Outlier("acc2"), id="no-default-offset"),
    ],
)
def test_bad_outliers_are_refused(truth, outlier):
    with pytest.raises(ScenarioError):
        draw_readings(truth, seed=0, outliers=[outlier])


def test_log_is_in_the_contract_format(truth, tmp_path):
    readings = draw_readings(truth, seed=1)
    path = write_log(tmp_path / "log.csv", truth, readings)
    with path.open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "channel", "lower", "upper", "confidence"]
    body = rows[1:]
    times = [float(row[0]) for row in body]
    assert times == sorted(times)
    assert len(body) == PAPER_INSTANTS * len(SENSOR_QUANTITY) + truth.force.size
    forces = [row for row in body if row[1] == "Fj"]
    assert [float(row[2]) for row in forces] == truth.force.tolist()
    assert all(row[2] == row[3] and float(row[4]) == 1.0 for row in forces)
    gps = [row for row in body if row[1] == "gps"]
    assert [float(row[2]) for row in gps] == readings.lower["gps"].tolist()
    assert all(float(row[4]) == 1.0 - SENSOR_RISK for row in gps)
    assert body[0][1] == "Fj"  # the force is set before the first readings


def test_truth_file_lists_every_instant(truth, tmp_path):
    path = write_truth(tmp_path / "truth.csv", truth)
    with path.open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["time", "p", "v", "alpha", "acceleration"]
    assert len(rows) == PAPER_INSTANTS + 1
    assert [float(x) for x in rows[101]] == [
        truth.times[100],
        truth.p[100],
        truth.v[100],
        truth.alpha[100],
        truth.acceleration[100],
    ]


def test_duration_must_be_whole_periods():
    with pytest.raises(ScenarioError, match="duration"):
        simulate_truth(duration=DURATION + 0.3)
