"""The railway study's scoring: misses, widths, recovery, the slope objective, Monte Carlo."""

import json

import numpy as np
import pytest

from cdci_gen.model import load_model_file
from cdci_gen.studies.railway import study as study_module
from cdci_gen.studies.railway.report import format_tables
from cdci_gen.studies.railway.simulate import SENSOR_RISK, Outlier, draw_readings, simulate_truth
from cdci_gen.studies.railway.study import (
    MODEL_FILE,
    OUTLIER_TIME,
    QUANTITIES,
    Estimate,
    Failure,
    RailwayStudy,
    Runner,
    Task,
    monte_carlo,
    recovery_time,
    run_test1,
    summary,
    write_summary,
)

PAPER_SLOPE_RISK = 1e-4 + 2e-8  # section 4.2.3: (1 - 1e-4)(1 - 2e-8) >= 1 - 1e-4 - 2e-8


@pytest.fixture(scope="module")
def truth():
    return simulate_truth()


def estimate_around(truth, half_widths, shift=None, method="ekf"):
    """An estimate centred on the truth, optionally shifted at some instants."""
    lower, upper = {}, {}
    for q in QUANTITIES:
        centre = truth.quantity(q) + (0 if shift is None else shift.get(q, 0))
        lower[q] = centre - half_widths[q]
        upper[q] = centre + half_widths[q]
    return Estimate(method, truth.times.copy(), lower, upper)


def test_misses_and_widths_count_each_quantity(truth):
    halves = {q: np.full(truth.times.size, 1.0) for q in QUANTITIES}
    shift = {"p": np.where(truth.times < 3, 5.0, 0.0)}
    estimate = estimate_around(truth, halves, shift)
    assert estimate.misses(truth) == {"p": 3, "v": 0, "alpha": 0, "acceleration": 0}
    assert estimate.mean_width() == {q: pytest.approx(2.0) for q in QUANTITIES}


def test_recovery_waits_for_the_truth_inside_and_a_normal_width(truth):
    normal = {q: np.full(truth.times.size, 1.0) for q in QUANTITIES}
    reference = estimate_around(truth, normal)
    wide = {q: v.copy() for q, v in normal.items()}
    wide["p"][(truth.times >= 25) & (truth.times < 29)] = 3.0  # wider for 4 s
    shift = {"p": np.where((truth.times >= 25) & (truth.times < 27), 10.0, 0.0)}  # misses 2 s
    disturbed = estimate_around(truth, wide, shift)
    assert recovery_time(disturbed, reference, truth, "p") == 4.0
    assert recovery_time(disturbed, reference, truth, "v") == 0.0


def test_recovery_counts_a_disturbance_that_starts_after_the_outlier(truth):
    normal = {q: np.full(truth.times.size, 1.0) for q in QUANTITIES}
    reference = estimate_around(truth, normal)
    late = {q: v.copy() for q, v in normal.items()}
    late["p"][(truth.times >= 26) & (truth.times < 28)] = 2.0  # t = 25 itself is normal
    assert recovery_time(estimate_around(truth, late), reference, truth, "p") == 3.0


def test_misses_the_outlier_free_run_shares_are_not_the_outlier_s(truth):
    normal = {q: np.full(truth.times.size, 1.0) for q in QUANTITIES}
    ordinary = {"p": np.where(truth.times == 40, 5.0, 0.0)}  # a miss in both runs
    reference = estimate_around(truth, normal, ordinary)
    assert recovery_time(estimate_around(truth, normal, ordinary), reference, truth, "p") == 0.0


def test_recovery_is_none_when_the_run_stops_or_never_recovers(truth):
    normal = {q: np.full(truth.times.size, 1.0) for q in QUANTITIES}
    reference = estimate_around(truth, normal)
    stopped = reference.restricted(truth.times < OUTLIER_TIME)
    failed = Estimate("guaranteed", stopped.times, stopped.lower, stopped.upper, Failure(25.0, "p"))
    assert recovery_time(failed, reference, truth, "p") is None
    drifting = {q: v.copy() for q, v in normal.items()}
    drifting["p"][truth.times >= 25] = 2.0
    assert recovery_time(estimate_around(truth, drifting), reference, truth, "p") is None


def test_the_model_files_slope_objective_admits_the_papers_derived_slope():
    alpha = load_model_file(MODEL_FILE)["scenario"].objectives["alpha"]
    assert 1 - alpha > PAPER_SLOPE_RISK
    assert 1 - alpha < 2 * PAPER_SLOPE_RISK


@pytest.mark.parametrize("method", ["cio-aware", "cio-paper", "guaranteed"])
def test_the_acceleration_column_is_the_observers_own_combination(method):
    study = RailwayStudy(methods=(method,))
    readings = draw_readings(study.truth, seed=5, outliers=[Outlier("acc1")])
    estimate = study.run(method, readings)
    k = int(OUTLIER_TIME)
    accs = [f"acc{i}" for i in (1, 2, 3)]
    lower, upper = estimate.lower["acceleration"], estimate.upper["acceleration"]
    if method == "guaranteed":
        assert estimate.failure is not None and estimate.failure.time == OUTLIER_TIME
        assert np.array_equal(lower, np.max([readings.lower[a][:k] for a in accs], 0))
        assert np.array_equal(upper, np.min([readings.upper[a][:k] for a in accs], 0))
    else:
        assert estimate.times.size == study.truth.times.size
        assert np.all(estimate.holds(study.truth, "acceleration"))
    assert readings.risk == SENSOR_RISK


def test_monte_carlo_does_not_depend_on_the_number_of_processes():
    study = RailwayStudy(methods=("ekf",))
    alone = monte_carlo(study, {"ekf": [3, 1]})
    with Runner(study, jobs=2) as runner:
        pooled = monte_carlo(study, {"ekf": [3, 1]}, runner)
    assert alone == pooled
    single = monte_carlo(study, {"ekf": [1]})
    assert [alone["ekf"][q][1] for q in QUANTITIES] == [single["ekf"][q][0] for q in QUANTITIES]


def test_monte_carlo_batches_score_each_seed_as_its_own_run(monkeypatch):
    """EKF seeds filtered in batches (here of 2) score as each seed's own run does."""
    monkeypatch.setattr(study_module, "EKF_BATCH_SEEDS", 2)
    study = RailwayStudy(methods=("ekf",))
    seeds = [4, 0, 2]
    monte = monte_carlo(study, {"ekf": seeds})
    for k, seed in enumerate(seeds):
        own = study.estimate(Task("ekf", seed)).misses(study.truth)
        assert {q: monte["ekf"][q][k] for q in QUANTITIES} == own


def test_summary_table_puts_the_paper_beside_the_measured(truth):
    study = RailwayStudy(methods=("ekf",))
    first = run_test1(study)
    data = summary(first, {}, None, study.truth, wall_time=1.0)
    text = format_tables(data)
    measured = next(line for line in text.splitlines() if line.startswith("EKF"))
    paper = next(line for line in text.splitlines() if line.startswith("paper: EKF"))
    assert measured.split()[1] == str(data["test1"]["ekf"]["misses"]["p"])
    assert paper.split()[2:] == ["8", "10", "-", "32"]
    assert "wall time 1.0 s" in text


def test_a_run_that_fails_at_once_still_summarises(truth, tmp_path):
    empty = {q: np.empty(0) for q in QUANTITIES}
    failed = Estimate("guaranteed", np.empty(0), empty, empty, Failure(0.0, "p", "empty"))
    data = summary({"guaranteed": failed}, {}, None, truth)
    assert data["test1"]["guaranteed"]["mean_width"] == {q: None for q in QUANTITIES}
    assert data["test1"]["guaranteed"]["failure"]["state"] == "p"
    written = write_summary(tmp_path / "summary.json", data)
    assert json.loads(written.read_text()) == data
    row = next(line for line in format_tables(data).splitlines() if line.startswith("guaranteed"))
    assert row.split()[1:3] == ["0", "(-)"]


@pytest.fixture(scope="module")
def observer_setting(truth):
    from cdci_gen import load_predictor
    from cdci_gen.emit.locate import find_predictor
    from cdci_gen.runtime.tables import Table

    namespace = load_model_file(MODEL_FILE)
    predictor = load_predictor(find_predictor(MODEL_FILE, namespace["model"]))
    tables = {"r": Table(*truth.track.table(), name="r")}
    return predictor, namespace["scenario"], tables


@pytest.mark.parametrize(
    "channel, state",
    [pytest.param("gps", 0, id="gps-outlier"), pytest.param("radar", 1, id="radar-outlier")],
)
def test_aware_rule_holds_the_truth_at_an_outlier_at_the_same_reported_risk(
    truth, observer_setting, channel, state
):
    from cdci_gen.logs import Reading
    from cdci_gen.observer import Observer
    from cdci_gen.studies.railway.simulate import log_rows

    predictor, scenario, tables = observer_setting
    readings = draw_readings(truth, seed=0, outliers=[Outlier(channel)])
    rows = [Reading(*row) for row in log_rows(truth, readings)]
    value = truth.quantity(("p", "v")[state])
    k = int(OUTLIER_TIME)
    paper = Observer(predictor, scenario.with_correction("paper"), tables=tables).run(rows)
    aware = Observer(predictor, scenario.with_correction("aware"), tables=tables).run(rows)
    assert not paper.lower[k, state] <= value[k] <= paper.upper[k, state]
    assert aware.lower[k, state] <= value[k] <= aware.upper[k, state]
    assert aware.risk[k, state] == aware.risk[k - 1, state] == paper.risk[k, state]
