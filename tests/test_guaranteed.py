"""The guaranteed observer: intersections only, and a reported failure on an outlier."""

from pathlib import Path

import numpy as np
import pytest

from cdci_gen import load_predictor
from cdci_gen.baselines.guaranteed import GuaranteedObserver
from cdci_gen.emit.locate import find_predictor
from cdci_gen.logs import Reading
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer
from cdci_gen.runtime.tables import Table
from cdci_gen.studies.railway.simulate import (
    OUTLIER_TIME,
    SENSOR_WINDOW,
    Outlier,
    draw_readings,
    log_rows,
    simulate_truth,
)

ROOT = Path(__file__).resolve().parents[1]
SEED = 0
STATES = ("p", "v", "alpha")


@pytest.fixture(scope="module")
def setting():
    model_file = ROOT / "models" / "railway.py"
    namespace = load_model_file(model_file)
    predictor = load_predictor(find_predictor(model_file, namespace["model"]))
    truth = simulate_truth()
    tables = {"r": Table(*truth.track.table(), name="r")}
    return predictor, namespace["scenario"], tables, truth


def log(truth, outliers=()):
    readings = draw_readings(truth, SEED, outliers=outliers)
    return [Reading(*row) for row in log_rows(truth, readings)]


def holds(result, truth):
    index = np.searchsorted(truth.times, result.times)
    values = np.stack([truth.quantity(q)[index] for q in STATES], axis=1)
    return (result.lower <= values) & (values <= result.upper)


def test_it_corrects_by_intersection_whatever_the_scenario_says(setting):
    predictor, scenario, tables, _ = setting
    assert scenario.correction != "intersection"
    assert GuaranteedObserver(predictor, scenario, tables=tables).scenario.correction == (
        "intersection"
    )


def test_uniform_noise_never_empties_an_intersection(setting):
    predictor, scenario, tables, truth = setting
    outcome = GuaranteedObserver(predictor, scenario, tables=tables).run(log(truth))
    assert not outcome.failed and outcome.condition is None
    assert outcome.result.times.size == truth.times.size
    assert np.all(holds(outcome.result, truth))


def test_intersections_are_never_wider_than_the_readings(setting):
    predictor, scenario, tables, truth = setting
    result = GuaranteedObserver(predictor, scenario, tables=tables).run(log(truth)).result
    width = result.upper - result.lower
    assert np.all(width[:, 0] <= SENSOR_WINDOW["gps"] * (1 + 1e-12))
    assert np.all(width[:, 1] <= SENSOR_WINDOW["radar"] * (1 + 1e-12))


@pytest.mark.parametrize(
    "channel, quantity",
    [
        pytest.param("gps", "p", id="position-outlier"),
        pytest.param("radar", "v", id="velocity-outlier"),
        pytest.param("acc1", "acceleration", id="accelerometer-outlier"),
    ],
)
def test_an_outlier_is_reported_as_the_first_empty_intersection(setting, channel, quantity):
    predictor, scenario, tables, truth = setting
    outcome = GuaranteedObserver(predictor, scenario, tables=tables).run(
        log(truth, [Outlier(channel)])
    )
    assert outcome.failed
    assert outcome.failure.time == OUTLIER_TIME
    assert outcome.failure.state == quantity
    assert outcome.result.times[-1] < OUTLIER_TIME
    assert np.all(holds(outcome.result, truth))


def test_the_confidence_interval_observer_survives_the_same_outlier(setting):
    predictor, scenario, tables, truth = setting
    result = Observer(predictor, scenario, tables=tables).run(log(truth, [Outlier("gps")]))
    assert result.condition is None
    assert result.times.size == truth.times.size
    assert np.all(holds(result, truth))


def test_every_prior_is_taken_as_certain(setting):
    predictor, scenario, tables, _ = setting
    certain = GuaranteedObserver(predictor, scenario, tables=tables).scenario
    assert any(prior.risk > 0 for prior in scenario.initial.values())
    assert all(prior.risk == 0 for prior in certain.initial.values())
    assert all(prior.risk == 0 for prior in certain.parameters.values())
    for state, prior in scenario.initial.items():
        assert (certain.initial[state].lower, certain.initial[state].upper) == (
            prior.lower,
            prior.upper,
        )


def test_guaranteed_intervals_claim_no_risk(setting):
    predictor, scenario, tables, truth = setting
    result = GuaranteedObserver(predictor, scenario, tables=tables).run(log(truth)).result
    assert np.all(result.risk == 0.0)
