"""The observer loop: streaming = batch, input hold, ties, and the confidence bookkeeping.

Run on the generated railway predictor with the test folder's own track
(``railway_log_writer``). The bookkeeping rules checked here are those of
docs/observer.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import railway_log_writer as writer

from cdci_gen import load_predictor
from cdci_gen.errors import BoundingError, InputFileError, ScenarioError, TableError
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading, Scenario, Sensor
from cdci_gen.observer.bookkeeping import Event, independent_risk
from cdci_gen.observer.engine import Piece, ScalarBounds, dependent_pair
from cdci_gen.runtime import predictor as predictor_module
from cdci_gen.runtime.tables import Table

SENSOR_RISK = 1e-4  # models/railway.py: each sensor interval 1 - 1e-4
PARAMETER_RISK = 1e-5
FORCE = 210.0  # kN, about what holds a slow train on the test track


@pytest.fixture(scope="module")
def predictor():
    return load_predictor("generated/railway.py")


@pytest.fixture(scope="module")
def railway():
    return load_model_file("models/railway.py")["scenario"]


@pytest.fixture(scope="module")
def tables():
    x, r = writer.track()
    return {"r": Table(x, r, name="r")}


def variant(base: Scenario, **changes) -> Scenario:
    settings = dict(
        sensors=base.sensors, inputs=base.inputs, initial=base.initial,
        parameters=base.parameters, objectives=base.objectives, dependent=base.dependent,
        correction=base.correction,
    )
    settings.update(changes)
    return Scenario(base.names, **settings)


def reading(t, channel, lower, upper, risk=SENSOR_RISK):
    return Reading(float(t), channel, float(lower), float(upper), float(risk))


def start_rows(t=0.0, force=FORCE):
    """Readings of every sensor near the rest state (p = 0, v = 0.05, acceleration 0.25)."""
    return [
        reading(t, "Fj", force, force, 0.0),
        reading(t, "gps", -2.0, 3.0),
        reading(t, "radar", -0.4, 0.6),
        reading(t, "acc1", 0.20, 0.30),
        reading(t, "acc2", 0.21, 0.31),
        reading(t, "acc3", 0.19, 0.29),
    ]


@pytest.fixture(scope="module")
def short_log():
    run = writer.simulate(seed=3, duration=40)
    return [
        Reading(t, ch, lo, hi, 0.0 if c == "1" else SENSOR_RISK) for t, ch, lo, hi, c in run.rows
    ]


def test_streaming_and_batch_give_identical_results(predictor, railway, tables, short_log):
    batch = Observer(predictor, railway, tables=tables).run(short_log)
    streaming = Observer(predictor, railway, tables=tables)
    estimates = [e for e in map(streaming.push, short_log) if e is not None]
    estimates.append(streaming.flush())
    assert len(estimates) == len(batch.times) == 41
    for k, estimate in enumerate(estimates):
        assert estimate.time == batch.times[k]
        np.testing.assert_array_equal(estimate.lower, batch.lower[k])
        np.testing.assert_array_equal(estimate.upper, batch.upper[k])
        np.testing.assert_array_equal(estimate.risk, batch.risk[k])
        assert estimate.expression == batch.expressions[k]


def test_an_estimate_comes_only_once_its_instant_is_complete(predictor, railway, tables):
    observer = Observer(predictor, railway, tables=tables)
    assert all(observer.push(r) is None for r in start_rows())
    estimate = observer.push(reading(1.0, "gps", 0.0, 5.0))
    assert estimate is not None and estimate.time == 0.0
    assert observer.flush().time == 1.0
    assert observer.flush() is None


def test_ties_are_one_instant_and_every_tied_reading_is_combined(predictor, railway, tables):
    scenario = variant(railway, objectives={**railway.objectives, "p": 1 - 1e-11})
    rows = [*start_rows(), reading(1, "gps", -1.0, 4.0), reading(1, "radar", 0.0, 1.0)]
    result = Observer(predictor, scenario, tables=tables).run(rows)
    assert list(result.times) == [0.0, 1.0]
    assert "gps" in result.expressions[1][0]
    assert "radar" in result.expressions[1][1]


@pytest.mark.parametrize("copies", [2, 3], ids=["twice", "three-times"])
def test_a_duplicated_reading_is_no_more_evidence_than_one(predictor, railway, tables, copies):
    """One channel read several times at one instant: the copies may fail together."""
    def run(n):
        rows = [*start_rows(), *[reading(1, "gps", 0.0, 5.0)] * n, reading(1, "radar", -0.4, 0.6)]
        return Observer(predictor, railway, tables=tables).run(rows)

    once, repeated = run(1), run(copies)
    assert repeated.risk[1, 0] >= once.risk[1, 0]
    assert (repeated.lower[1, 0], repeated.upper[1, 0]) == (once.lower[1, 0], once.upper[1, 0])


@pytest.mark.parametrize(
    ("field", "row"),
    [
        pytest.param("time", Reading(math.nan, "radar", 0.0, 0.6, SENSOR_RISK), id="nan-time"),
        pytest.param("time", Reading(math.inf, "radar", 0.0, 0.6, SENSOR_RISK), id="inf-time"),
        pytest.param("lower", Reading(1.0, "radar", -math.inf, 0.6, SENSOR_RISK), id="inf-lower"),
        pytest.param("upper", Reading(1.0, "radar", 0.0, math.nan, SENSOR_RISK), id="nan-upper"),
        pytest.param("lower", Reading(1.0, "radar", 0.7, 0.6, SENSOR_RISK), id="inverted"),
        pytest.param("confidence", Reading(1.0, "radar", 0.0, 0.6, -1e-4), id="negative-risk"),
        pytest.param("confidence", Reading(1.0, "radar", 0.0, 0.6, 1.0), id="risk-one"),
        pytest.param("confidence", Reading(1.0, "radar", 0.0, 0.6, math.nan), id="nan-risk"),
    ],
)
def test_push_refuses_a_bad_reading_as_the_log_reader_does(predictor, railway, tables, field, row):
    observer = Observer(predictor, railway, tables=tables, source="stream")
    for good in start_rows():
        observer.push(good)
    with pytest.raises(InputFileError, match=f"stream, line 9, field '{field}'"):
        observer.push(row._replace(line=9))


def test_an_inverted_interval_is_a_bug_raised_never_swapped(predictor, railway, tables):
    observer = Observer(predictor, railway, tables=tables)
    with pytest.raises(BoundingError, match="'v'.*inverted"):
        observer.engine.ops.clip(1, 0.6, 0.5)


@pytest.mark.parametrize("narrower", ["first", "second"])
def test_dependent_pair_breaks_equal_risks_by_a_fixed_order_never_by_width(narrower):
    """Choosing the narrower of two equally risky intervals looks at the data (t11)."""
    a, b = frozenset({"a"}), frozenset({"b"})
    wide = Piece(-1.0, 1.0, 0.1, 0.1, a, "a", (Event("a", 0.1, a),))
    narrow = Piece(0.5, 0.6, 0.1, 0.1, b, "b", (Event("b", 0.1, b),))
    first, second = (narrow, wide) if narrower == "first" else (wide, narrow)
    assert dependent_pair(ScalarBounds(), first, second, 1 - 0.15) is first


def test_the_predicted_box_holds_with_the_product_of_independent_confidences(
    predictor, railway, tables
):
    """Corollary 3.1: p, v, alpha corrected from disjoint readings, a parameter interval."""
    parameters = dict(railway.parameters)
    parameters["M"] = (800.0, 830.0, 1 - PARAMETER_RISK)
    scenario = variant(railway, parameters=parameters)
    rows = [r for r in start_rows() if not r.channel.startswith("acc")]
    rows.append(reading(1, "gps", 0.0, 5.0))
    result = Observer(predictor, scenario, tables=tables).run(rows)
    corrected = result.risk[0]
    expected = independent_risk([*corrected, PARAMETER_RISK])
    assert result.expressions[1][1:] == ("pred", "pred")
    assert result.risk[1, 1] == pytest.approx(expected, rel=1e-12)
    assert result.risk[1, 2] == result.risk[1, 1]


@pytest.mark.parametrize(
    ("dependent", "parameters_risk"),
    [
        pytest.param((), independent_risk([PARAMETER_RISK, PARAMETER_RISK]), id="independent"),
        pytest.param((("M", "g"),), 2 * PARAMETER_RISK, id="declared-dependent"),
    ],
)
def test_declared_dependence_between_priors_uses_the_sum_of_their_risks(
    predictor, railway, tables, dependent, parameters_risk
):
    parameters = dict(railway.parameters)
    parameters["M"] = (800.0, 830.0, 1 - PARAMETER_RISK)
    parameters["g"] = (9.8, 10.0, 1 - PARAMETER_RISK)
    scenario = variant(railway, parameters=parameters, dependent=dependent)
    rows = [r for r in start_rows() if not r.channel.startswith("acc")]
    rows.append(reading(1, "gps", 0.0, 5.0))
    result = Observer(predictor, scenario, tables=tables).run(rows)
    expected = independent_risk([*result.risk[0], parameters_risk])
    assert result.risk[1, 1] == pytest.approx(expected, rel=1e-12)


def test_dependent_components_join_by_the_sum_of_their_risks(predictor, railway, tables):
    """Remark 4.2: the corrected slope leans on the corrected speed (eq. 11 between them).

    The paper's rule takes the derived slope alone at t = 1 (the aware rule
    may take its union with the prediction, whose failure needs the
    prediction's too).
    """
    rows = [*start_rows(0.0), *start_rows(1.0), reading(2, "gps", 0.0, 5.0)]
    result = Observer(predictor, variant(railway, correction="paper"), tables=tables).run(rows)
    risk_p, risk_v, risk_alpha = result.risk[1]
    assert result.expressions[1][2].startswith("acceleration[")  # the slope derived from v
    expected = independent_risk([risk_p, risk_v + risk_alpha])
    assert result.risk[2, 1] == pytest.approx(expected, rel=1e-12)
    assert result.risk[2, 1] > independent_risk([risk_p, risk_v, risk_alpha])


def test_prediction_and_a_fresh_reading_combine_as_independent(predictor, railway, tables):
    scenario = variant(railway, objectives={**railway.objectives, "p": 1 - 1e-9})
    rows = [r for r in start_rows() if not r.channel.startswith("acc")]
    rows.append(reading(1, "gps", 0.0, 5.0))
    result = Observer(predictor, scenario, tables=tables).run(rows)
    predicted = independent_risk(result.risk[0])  # as the Corollary 3.1 test shows
    assert result.expressions[1][0] == "(pred | gps)"
    assert result.risk[1, 0] == pytest.approx(predicted * SENSOR_RISK, rel=1e-12)


def test_a_tiny_risk_is_never_rounded_to_zero(predictor, railway, tables, tmp_path):
    from cdci_gen.logs import confidence_text

    tiny = 1e-12
    scenario = variant(railway, objectives={**railway.objectives, "p": 1 - 1e-15})
    rows = [*start_rows(), reading(1, "gps", 0.0, 5.0, tiny)]
    result = Observer(predictor, scenario, tables=tables).run(rows)
    risk = result.risk[1, 0]
    assert 0.0 < risk < 1e-15
    assert confidence_text(risk) != "1"


def test_an_input_row_between_readings_splits_the_propagation(predictor, railway, tables):
    rows = [*start_rows(), reading(0.4, "Fj", 260.0, 260.0, 0.0), reading(1, "gps", 0.0, 5.0)]
    result = Observer(predictor, railway, tables=tables).run(rows)
    theta = np.array([railway.parameters[q].lower for q in predictor.parameters])
    first = predictor.propagate(0.0, 0.4, result.lower[0], result.upper[0], [FORCE], [FORCE],
                                theta, theta, tables=tables)
    lo, hi = predictor.propagate(0.4, 1.0, *first, [260.0], [260.0], theta, theta, tables=tables)
    np.testing.assert_array_equal(result.lower[1, 1:], lo[1:])
    np.testing.assert_array_equal(result.upper[1, 1:], hi[1:])


def test_bounds_are_clipped_only_where_the_model_has_a_domain(predictor, railway, tables):
    rows = start_rows()
    result = Observer(predictor, railway, tables=tables).run(rows)
    assert result.lower[0, 1] == 0.0  # radar reading [-0.4, 0.6] meets v >= 0
    assert result.lower[0, 0] < 0.0  # p has no domain


def test_the_intersection_rule_reports_the_first_empty_intersection(predictor, railway, tables):
    scenario = railway.with_correction("intersection")
    rows = [*start_rows(), reading(1, "gps", 500.0, 505.0), reading(2, "gps", 0.0, 5.0)]
    result = Observer(predictor, scenario, tables=tables).run(rows)
    assert list(result.times) == [0.0]
    condition = result.condition
    assert (condition.kind, condition.time, condition.state) == ("empty_intersection", 1.0, "p")
    assert "gps" in condition.message


def test_intersections_count_the_shared_predicted_event_once(
    predictor, railway, tables, short_log
):
    """After k intersection steps the risk is the prior risk plus the readings' risks.

    Each component of a predicted box fails on the box's one failure event;
    intersecting it with readings fails when it or a reading does. Counting
    that event once per component made the risk grow geometrically (1.0 from
    t = 6 s on); counted once, every distinct event (three initial
    components, every reading so far) enters once: linear in k.
    """
    result = Observer(predictor, railway.with_correction("intersection"), tables=tables).run(
        short_log
    )
    assert result.condition is None
    sensors = [r for r in short_log if r.channel != "Fj"]
    own = {"p": ("gps",), "v": ("radar",), "alpha": ("acc1", "acc2", "acc3", "radar")}
    initial_at_0 = {"p": 1, "v": 1, "alpha": 2}  # the slope's inversion reads v
    for k, t in enumerate(result.times):
        before = sum(1 for r in sensors if r.time < t)
        for i, state in enumerate(result.states):
            initial = initial_at_0[state] if k == 0 else 3
            events = initial + before + len(own[state])
            expected = independent_risk([SENSOR_RISK] * events)
            assert result.risk[k, i] == pytest.approx(expected, rel=1e-12), (t, state)
            assert result.risk[k, i] <= events * SENSOR_RISK
    assert result.risk[-1, 0] < 0.03  # 40 s: about 200 readings of 1e-4


@pytest.mark.parametrize("channels", [20, 50], ids=["20-channels", "50-channels"])
def test_many_readings_of_one_state_at_one_instant_under_intersections(
    predictor, railway, tables, channels
):
    """Bookkeeping polynomial in the pieces (it once built 2**n truth tables)."""
    gps = [Sensor(f"gps{j}", state="p") for j in range(channels)]
    scenario = variant(
        railway, sensors=[*gps, *railway.sensors[1:]], correction="intersection"
    )
    rows = [r for r in start_rows() if r.channel != "gps"]
    for t in (0, 1):
        rows += [reading(t, f"gps{j}", -2.0 + 0.01 * j, 3.0 + 0.01 * j) for j in range(channels)]
    result = Observer(predictor, scenario, tables=tables).run(rows)
    assert result.condition is None and list(result.times) == [0.0, 1.0]
    assert result.lower[0, 0] == pytest.approx(-2.0 + 0.01 * (channels - 1))
    assert result.upper[0, 0] == 3.0
    # t = 0: the initial p and every gps reading, each once
    assert result.risk[0, 0] == pytest.approx(
        independent_risk([SENSOR_RISK] * (channels + 1)), rel=1e-12
    )


def test_a_state_without_a_reading_keeps_its_prediction(predictor, railway, tables):
    rows = [*start_rows(), reading(1, "radar", 0.0, 1.0)]
    result = Observer(predictor, railway, tables=tables).run(rows)
    assert (result.expressions[1][0], result.expressions[1][2]) == ("pred", "pred")
    assert "radar" in result.expressions[1][1]
    assert result.objective_met[1][0] is False


def test_an_unknown_channel_is_refused_by_name(predictor, railway, tables):
    observer = Observer(predictor, railway, tables=tables, source="log.csv")
    with pytest.raises(InputFileError, match="log.csv.*'lidar'"):
        observer.push(Reading(0.0, "lidar", 0.0, 1.0, 0.1, 7))


def test_time_going_backwards_is_refused(predictor, railway, tables):
    observer = Observer(predictor, railway, tables=tables)
    observer.push(reading(2, "gps", 0, 1))
    with pytest.raises(InputFileError, match="time"):
        observer.push(reading(1, "gps", 0, 1))


def test_an_input_needed_before_its_first_row_is_refused(predictor, railway, tables):
    rows = [r for r in start_rows() if r.channel != "Fj"]
    with pytest.raises(InputFileError, match="'Fj'"):
        Observer(predictor, railway, tables=tables).run(rows)


def test_a_scenario_for_another_model_is_refused(predictor):
    from cdci_gen.observer import ModelNames, Sensor

    other = Scenario(
        ModelNames(("x",), (), ()), sensors=[Sensor("s", state="x")], initial={"x": (0, 1)},
        objectives={"x": 0.9},
    )
    with pytest.raises(ScenarioError, match="states"):
        Observer(predictor, other)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        pytest.param({}, "table 'r' has no data", id="missing"),
        pytest.param({"r": None, "q": None}, "'q' is not a table", id="unknown"),
    ],
)
def test_tables_must_match_the_model(predictor, railway, tables, given, message):
    given = {name: tables["r"] for name in given}
    with pytest.raises(TableError, match=message):
        Observer(predictor, railway, tables=given)


def test_no_reported_risk_is_below_its_readings_share(predictor, railway, tables, short_log):
    """A corrected state is never more certain than its least risky input allows."""
    result = Observer(predictor, railway, tables=tables).run(short_log)
    assert np.all(result.risk > 0.0)
    assert np.all(result.risk[:, :2] >= SENSOR_RISK * SENSOR_RISK * (1 - 1e-12))
    assert not math.isnan(result.risk.sum())


NO_SYMPY = """
import sys
from cdci_gen import load_predictor
from cdci_gen.observer import ModelNames, Observer, Reading, Scenario, Sensor
from cdci_gen.runtime.tables import Table

names = ModelNames(("p", "v", "alpha"), ("Fj",), ("M", "A", "B", "C", "g"),
                   {"acceleration": "alpha"}, {"acceleration": ("v",)})
scenario = Scenario(
    names, sensors=[Sensor("gps", state="p"), Sensor("acc1", derived="acceleration")],
    inputs=["Fj"], initial={"p": (-10, 10, 0.9999), "v": (0, 0.1, 0.9999),
                            "alpha": (-0.05, 0.05, 0.9999)},
    parameters={"M": 816.0, "A": 4.82, "B": 0.23508, "C": 0.013608, "g": 10.0},
    objectives={"p": 0.9999, "alpha": 0.9999, "acceleration": 0.999999},
)
observer = Observer(load_predictor("generated/railway.py"), scenario,
                    tables={"r": Table([-100.0, 1000.0], [0.0, 0.0], name="r")})
result = observer.run([Reading(0.0, "Fj", 210.0, 210.0, 0.0), Reading(0.0, "gps", -2, 3, 1e-4),
                       Reading(0.0, "acc1", 0.2, 0.3, 1e-4), Reading(1.0, "gps", -1, 4, 1e-4)])
assert len(result.times) == 2, result
assert "sympy" not in sys.modules, "the observer imported sympy"
"""


def test_the_observer_runs_on_board_without_sympy():
    import subprocess
    import sys

    subprocess.run([sys.executable, "-c", NO_SYMPY], check=True)


SHARED_RISK = 1e-3  # risk of each reading of the two-derived-measurement model
MISS_SHIFT = 10.0  # a missing reading is this far off the truth


@pytest.fixture(scope="module")
def twoderiv(tmp_path_factory):
    """x read twice through y: d1 = x + y and d2 = x + 2 y both invert with the one y reading."""
    import sympy as sp

    from cdci_gen import Derived, Model
    from cdci_gen.analysis import analyze
    from cdci_gen.emit import render
    from cdci_gen.observer import Sensor

    x, y, a, b = sp.symbols("x y a b")
    model = Model(
        name="twoderiv",
        states=[x, y],
        rhs=[sp.Integer(0), sp.Integer(0)],
        derived=[
            Derived("d1", reading=a, measures=x + y, target=x, inverse=a - y),
            Derived("d2", reading=b, measures=x + 2 * y, target=x, inverse=b - 2 * y),
        ],
    )
    filename, contents = render(analyze(model))
    path = tmp_path_factory.mktemp("twoderiv") / filename
    path.write_text(contents)
    scenario = Scenario(
        model,
        sensors=[Sensor("ys", state="y"), Sensor("s1", derived="d1"), Sensor("s2", derived="d2")],
        initial={"x": (-50.0, 50.0, 0.5), "y": (-50.0, 50.0, 0.5)},
        objectives={"x": 1 - 1e-5, "y": 1 - 1e-3, "d1": 1 - 1e-3, "d2": 1 - 1e-3},
    )
    return load_predictor(path), scenario


def test_two_derived_intervals_sharing_a_reading_are_never_combined_as_independent(twoderiv):
    """Truth x = y = 0; each reading holds it or misses by MISS_SHIFT, with risk SHARED_RISK.

    Over the 8 miss patterns of (ys, s1, s2), the probability that x's
    estimate misses must not exceed the risk it reports. A failing ys makes
    both derived intervals of x fail together: combining them as
    independent claims about SHARED_RISK**2 for an event of SHARED_RISK.
    """
    predictor, scenario = twoderiv
    miss_probability, claimed = 0.0, 0.0
    for pattern in range(8):
        rows = []
        for bit, channel in enumerate(("ys", "s1", "s2")):
            centre = MISS_SHIFT if pattern >> bit & 1 else 0.0
            rows.append(Reading(0.0, channel, centre - 0.5, centre + 0.5, SHARED_RISK))
        result = Observer(predictor, scenario).run(rows)
        claimed = max(claimed, float(result.risk[0, 0]))
        if not result.lower[0, 0] <= 0.0 <= result.upper[0, 0]:
            misses = bin(pattern).count("1")
            miss_probability += SHARED_RISK**misses * (1 - SHARED_RISK) ** (3 - misses)
    assert miss_probability <= claimed


ACCELEROMETER_ROWS = {"acc1": (0.20, 0.30), "acc2": (0.21, 0.31), "acc3": (0.19, 0.29)}


@pytest.mark.parametrize("selection", ["aware", "paper"])
def test_the_derived_combination_is_reported_before_its_inversion(
    predictor, railway, tables, selection
):
    from cdci_gen.algebra import CI, best_combination

    scenario = railway.with_correction(selection)
    result = Observer(predictor, scenario, tables=tables).run(
        [*start_rows(0.0), *start_rows(1.0), reading(2.0, "gps", 0.0, 5.0)]
    )
    expected, expression = best_combination(
        [CI.from_risk(lo, hi, SENSOR_RISK) for lo, hi in ACCELEROMETER_ROWS.values()],
        scenario.objectives["acceleration"],
        selection=selection,
    )
    derived = result.derived[1]["acceleration"]
    assert (derived.lower, derived.upper, derived.risk) == (
        expected.lower, expected.upper, expected.risk
    )
    for j, channel in enumerate(ACCELEROMETER_ROWS, start=1):
        expression = expression.replace(f"x{j}", channel)
    assert result.derived_expressions[1]["acceleration"] == expression
    assert f"acceleration[{expression}]" in result.expressions[1][2]  # the slope inverts it


def test_an_instant_without_derived_readings_reports_no_derived_interval(
    predictor, railway, tables
):
    result = Observer(predictor, railway, tables=tables).run(
        [*start_rows(0.0), reading(1.0, "gps", 0.0, 5.0)]
    )
    lower, upper, risk = result.derived_interval("acceleration")
    assert result.derived[1] == {} and result.derived_expressions[1] == {}
    assert math.isnan(lower[1]) and math.isnan(upper[1]) and math.isnan(risk[1])
    assert (lower[0], upper[0]) == (
        result.derived[0]["acceleration"].lower, result.derived[0]["acceleration"].upper
    )


def test_a_validated_scenario_predicts_with_the_validated_mode(
    predictor, railway, tables, short_log, monkeypatch
):
    modes = []
    propagate = predictor.propagate

    def spy(*args, **kwargs):
        modes.append(kwargs.get("validated", False))
        return propagate(*args, **kwargs)

    flat = predictor_module.validated_flat

    def spy_flat(*args, **kwargs):  # the runner's validated C path (no propagate call)
        modes.append(True)
        return flat(*args, **kwargs)

    monkeypatch.setattr(predictor, "propagate", spy)
    monkeypatch.setattr(predictor_module, "validated_flat", spy_flat)
    default = Observer(predictor, railway, tables=tables).run(short_log[:60])
    assert not any(modes)  # the compiled default path (propagate is not called)
    validated = Observer(predictor, railway.with_validated(), tables=tables).run(short_log[:60])
    assert modes and all(modes)
    assert railway.with_validated().validated and not railway.validated
    # the validated predictions are no wider than the default's margins: same estimates
    # to far below the readings' windows
    np.testing.assert_allclose(validated.lower, default.lower, rtol=0, atol=1e-6)
    np.testing.assert_allclose(validated.upper, default.upper, rtol=0, atol=1e-6)


def test_validated_is_true_or_false(railway):
    with pytest.raises(ScenarioError, match="validated"):
        railway.with_validated("yes")
    with pytest.raises(ScenarioError, match="validated"):
        variant(railway, validated=1)
