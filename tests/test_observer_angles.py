"""Angles read modulo a period (``Sensor(period=...)``): the compass across ±pi.

A compass reads the heading in (-pi, pi]; the observer's heading is one
representative of the angle (docs/observer.md, "Angles"). Each reading is
moved to its copy nearest the prediction before the correction, or dropped
when no copy is usable; checked on the shift itself and on a heading turning
through several wraps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen import load_predictor
from cdci_gen.algebra.wrapped import nearest_copies
from cdci_gen.errors import ScenarioError
from cdci_gen.observer import Observer, Reading, Scenario, Sensor
from cdci_gen.observer.observer import nearest_representative

TWO_PI = 2.0 * math.pi


def wrap(angle: float) -> float:
    """The representative in (-pi, pi]."""
    value = math.remainder(angle, TWO_PI)
    return math.pi if value == -math.pi else value


@pytest.mark.parametrize(
    ("reading", "prediction", "expected"),
    [
        pytest.param((3.0, 3.1), (2.9, 3.2), (3.0, 3.1), id="same-representative"),
        pytest.param((-3.1, -3.0), (3.1, 3.3), (-3.1 + TWO_PI, -3.0 + TWO_PI), id="just-past-pi"),
        pytest.param((3.0, 3.1), (-3.4, -3.2), (3 - TWO_PI, 3.1 - TWO_PI), id="past-minus-pi"),
        pytest.param((0.1, 0.2), (12.5, 12.7), (0.1 + 2 * TWO_PI, 0.2 + 2 * TWO_PI), id="k2"),
        pytest.param((0.1, 0.2), (3.0, 3.1), (0.1, 0.2), id="no-copy-meets-nearest-midpoint"),
    ],
)
def test_a_reading_moves_to_the_copy_meeting_the_prediction(reading, prediction, expected):
    lo, hi = nearest_representative(*reading, TWO_PI, *prediction)
    assert lo == pytest.approx(expected[0], abs=1e-14) and lo <= expected[0]
    assert hi == pytest.approx(expected[1], abs=1e-14) and hi >= expected[1]


@pytest.mark.parametrize(
    ("reading", "prediction"),
    [
        pytest.param((-3.2, 3.2), (0.0, 0.1), id="reading-spans-a-period"),
        pytest.param((0.0, 0.5), (-0.2, 6.3), id="two-copies-meet-the-prediction"),
    ],
)
def test_a_reading_without_a_usable_copy_is_dropped(reading, prediction):
    assert nearest_representative(*reading, TWO_PI, *prediction) is None


@settings(max_examples=300, deadline=None)
@given(
    truth=st.floats(-40.0, 40.0),
    error=st.floats(-0.5, 0.5),
    half=st.floats(0.001, 1.0),
    below=st.floats(0.0, 2.0),
    above=st.floats(0.0, 2.0),
)
def test_the_copy_and_its_intersection_with_a_true_prediction_hold_the_truth(
    truth, error, half, below, above
):
    """A reading holding the angle, a prediction holding the truth: the kept part holds it."""
    centre = wrap(truth + error * half)
    reading = (centre - half, centre + half)
    prediction = (truth - below, truth + above)
    copy_ = nearest_representative(*reading, TWO_PI, *prediction)
    if copy_ is None:  # dropped only when it says nothing usable
        assert (below + above) + 2 * half >= TWO_PI - 1e-9
        return
    lo, hi = copy_
    assert max(lo, prediction[0]) <= truth <= min(hi, prediction[1])


def test_the_copies_of_many_readings_are_each_reading_s_own_to_the_bit():
    """nearest_copies (numpy, the lockstep's) = nearest_representative element by element:
    moved copies, touching ones, wide and unbounded predictions, wide readings, no reading."""
    rng = np.random.default_rng(7)
    n = 4000
    lower = rng.uniform(-4.0, 4.0, n) * rng.choice([1.0, 10.0, 1e3], n)
    upper = lower + rng.choice([0.01, 0.2, 3.0, 6.3, 7.0], n) * rng.uniform(0.0, 1.0, n)
    centre = rng.uniform(-30.0, 30.0, n)
    width = rng.choice([0.1, 1.0, 6.0, 6.28, 6.3, 6.5, 13.0], n) * rng.uniform(0.5, 1.5, n)
    around_lower, around_upper = centre - width / 2, centre + width / 2
    touch = rng.uniform(size=n) < 0.05  # a copy's end on the prediction's
    upper[touch] = around_lower[touch] - TWO_PI * rng.integers(-2, 3, touch.sum())
    around_lower[rng.uniform(size=n) < 0.02] = -math.inf
    around_upper[rng.uniform(size=n) < 0.02] = math.inf
    lower[rng.uniform(size=n) < 0.02] = math.nan
    lo, hi, found = nearest_copies(lower, upper, TWO_PI, around_lower, around_upper)
    for i in range(n):
        one = (nearest_representative(lower[i], upper[i], TWO_PI, around_lower[i],
                                      around_upper[i]) if math.isfinite(lower[i]) else None)
        assert (not found[i]) if one is None else (found[i] and (lo[i], hi[i]) == one), i


def test_a_period_must_be_positive_and_finite():
    with pytest.raises(ScenarioError, match="'c'.*not positive"):
        Sensor("c", state="psi", period=0.0)
    with pytest.raises(ScenarioError, match="'c' period.*not finite"):
        Sensor("c", state="psi", period=math.inf)


RATE = 0.35  # rad/s: turns through ±pi every 18 s
STEP = 0.5  # s between compass readings
HALF = 0.05  # rad, half-width of a compass window


@pytest.fixture(scope="module")
def heading_model(tmp_path_factory):
    """d psi / dt = w, w a known input: the heading of a vessel turning steadily."""
    return build_heading_model(tmp_path_factory.mktemp("heading"))


def build_heading_model(folder):
    """The heading model's predictor (generated into ``folder``) and model."""
    import sympy as sp

    from cdci_gen import Model
    from cdci_gen.analysis import analyze
    from cdci_gen.emit import render

    psi, w = sp.symbols("psi w")
    model = Model(name="heading", states=[psi], rhs=[w], inputs=[w])
    filename, contents = render(analyze(model))
    path = folder / filename
    path.write_text(contents)
    return load_predictor(path), model


def heading_scenario(model, period):
    return Scenario(
        model,
        sensors=[Sensor("compass", state="psi", period=period)],
        inputs=["w"],
        initial={"psi": (2.5, 2.9, 1 - 1e-4)},
        objectives={"psi": 1 - 1e-3},
    )


def heading_log(seed: int, duration: float = 60.0):
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, duration + STEP / 2, STEP)
    truth = 2.7 + RATE * times
    rows = [Reading(0.0, "w", RATE - 0.01, RATE + 0.01, 0.0)]
    for t, angle in zip(times, truth, strict=True):
        centre = wrap(angle + rng.uniform(-HALF, HALF))
        rows.append(Reading(float(t), "compass", centre - HALF, centre + HALF, 1e-4))
    return times, truth, rows


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_heading_holds_the_unwrapped_truth_through_every_wrap(heading_model, seed):
    predictor, model = heading_model
    times, truth, rows = heading_log(seed)
    result = Observer(predictor, heading_scenario(model, TWO_PI)).run(rows)
    assert result.condition is None
    assert np.array_equal(result.times, times)
    assert truth[-1] - truth[0] > 3 * TWO_PI  # more than three wraps of the compass
    lower, upper = result.lower[:, 0], result.upper[:, 0]
    assert np.all((lower <= truth) & (truth <= upper))
    assert np.max(upper - lower) < 0.5  # the compass keeps correcting it


def test_without_the_period_the_first_wrap_loses_the_heading(heading_model):
    """The same log, the compass declared unwrapped: its readings past pi are taken literally."""
    predictor, model = heading_model
    times, truth, rows = heading_log(0)
    result = Observer(predictor, heading_scenario(model, None)).run(rows)
    n = result.times.size
    holds = (result.lower[:, 0] <= truth[:n]) & (truth[:n] <= result.upper[:, 0])
    assert result.condition is None and not np.all(holds)


@pytest.mark.parametrize("k", [1, 2, 3, -1, -2])
def test_a_copy_touching_the_prediction_within_rounding_counts_as_meeting_it(k):
    # the prediction meets copy k - 1 and ends exactly (as floats) where copy
    # k starts: two copies meet it, whatever the rounding of the quotients
    rng = np.random.default_rng(k + 10)
    for _ in range(2000):
        lower = rng.uniform(-math.pi, math.pi - 0.2)
        upper = lower + rng.uniform(0.0, 0.2)
        around_upper = lower + k * TWO_PI
        around_lower = upper + (k - 1) * TWO_PI - rng.uniform(0.0, 0.05)
        copy_ = nearest_representative(lower, upper, TWO_PI, around_lower, around_upper)
        if around_upper - around_lower < TWO_PI + (upper - lower):
            assert copy_ is None
        else:  # a prediction holding every angle: the copy wholly inside it
            assert around_lower <= copy_[0] and copy_[1] <= around_upper


@given(
    lower=st.floats(-4.0, 4.0),
    width=st.floats(0.0, 3.0),
    around_lower=st.floats(-20.0, 20.0),
    extra=st.floats(1e-9, 10.0),  # beyond the rounding of the shift
    truth=st.floats(0.0, 1.0),
)
@settings(max_examples=300, deadline=None)
def test_a_prediction_a_period_wide_takes_the_reading_s_copy_holding_the_angle(
    lower, width, around_lower, extra, truth
):
    """Any interval a period wide holds every angle: the copy inside it holds the reading's."""
    upper = lower + width
    around_upper = around_lower + TWO_PI + width + extra
    copy_ = nearest_representative(lower, upper, TWO_PI, around_lower, around_upper)
    assert copy_ is not None
    assert around_lower <= copy_[0] <= copy_[1] <= around_upper
    angle = lower + truth * width  # an angle the reading holds
    k = math.floor((copy_[0] - angle) / TWO_PI)
    assert any(copy_[0] <= angle + j * TWO_PI <= copy_[1] for j in (k, k + 1, k + 2))


def test_an_unbounded_prediction_takes_the_reading_itself():
    assert nearest_representative(0.5, 0.7, TWO_PI, -math.inf, math.inf) == (0.5, 0.7)
    lo, hi = nearest_representative(0.5, 0.7, TWO_PI, 10.0, math.inf)
    assert 10.0 <= lo and hi - lo < 0.2 + 1e-12


@pytest.mark.parametrize("seed", [0, 1])
def test_horizon_fusion_holds_the_heading_through_every_wrap(heading_model, seed):
    """Each box picks the compass copy meeting it (horizon fusion, boxes corrected at once)."""
    predictor, model = heading_model
    times, truth, rows = heading_log(seed)
    outlier = 40  # one compass reading a quarter turn off: a failed reading
    rows[outlier] = rows[outlier]._replace(
        lower=rows[outlier].lower + 1.5, upper=rows[outlier].upper + 1.5
    )
    observer = Observer(predictor, heading_scenario(model, TWO_PI).with_horizon(8, 1, 2))
    result = observer.run(rows)
    assert result.condition is None
    assert not any(window.dead for window in observer.engine.horizon._windows)
    lower, upper = result.lower[:, 0], result.upper[:, 0]
    assert np.all((lower <= truth) & (truth <= upper))
    used = np.array([row[0].startswith("horizon") for row in result.expressions])
    assert used[10:].mean() > 0.5  # elsewhere the rule's result, narrower, joins the family


# -- a wrapped derived reading: the course over ground psi + beta ---------

SLIP = 0.1  # rad, the constant slip angle beta of the course model


@pytest.fixture(scope="module")
def course_model(tmp_path_factory):
    """d psi / dt = w, d beta / dt = 0; a course reading psi + beta in (-pi, pi]."""
    return build_course_model(tmp_path_factory.mktemp("course"))


def build_course_model(folder):
    """The course model's predictor (generated into ``folder``) and model."""
    import sympy as sp

    from cdci_gen import Derived, Model
    from cdci_gen.analysis import analyze
    from cdci_gen.emit import render

    psi, beta, w, course = sp.symbols("psi beta w course")
    model = Model(
        name="course", states=[psi, beta], rhs=[w, sp.Integer(0)], inputs=[w],
        derived=[Derived("course", reading=course, measures=psi + beta, target=psi,
                         inverse=course - beta, period=2 * sp.pi)],
    )
    filename, contents = render(analyze(model))
    path = folder / filename
    path.write_text(contents)
    return load_predictor(path), model


def course_scenario(model, horizon=None):
    return Scenario(
        model,
        sensors=[Sensor("gnss", derived="course")],
        inputs=["w"],
        initial={"psi": (2.5, 2.9, 1 - 1e-4), "beta": (SLIP - 0.02, SLIP + 0.02, 1.0)},
        objectives={"psi": 1 - 0.05, "beta": 1 - 0.05, "course": 1 - 0.05},  # 120 readings
        horizon=horizon,
    )


def course_log(seed: int, duration: float = 60.0):
    times, truth, rows = heading_log(seed, duration)
    return times, truth, [r._replace(channel="gnss", lower=wrap(r.lower + SLIP),
                                     upper=wrap(r.lower + SLIP) + (r.upper - r.lower))
                          if r.channel == "compass" else r for r in rows]


@pytest.mark.parametrize("horizon", [None, 8])
def test_a_wrapped_course_holds_the_unwrapped_heading_through_every_wrap(course_model, horizon):
    predictor, model = course_model
    assert predictor.derived_periods == {"course": TWO_PI}
    times, truth, rows = course_log(0)
    result = Observer(predictor, course_scenario(model, horizon)).run(rows)
    assert result.condition is None and np.array_equal(result.times, times)
    assert truth[-1] - truth[0] > 3 * TWO_PI
    lower, upper = result.lower[:, 0], result.upper[:, 0]
    assert np.all((lower <= truth) & (truth <= upper))
    assert np.max(upper - lower) < 0.5  # every course reading corrects it
    assert not any("not invertible" in row[0] for row in result.expressions)


def test_a_derived_sensor_s_period_must_be_its_quantity_s(course_model):
    predictor, model = course_model
    scenario = course_scenario(model)
    scenario = Scenario(
        model, sensors=[Sensor("gnss", derived="course", period=math.pi)], inputs=["w"],
        initial=scenario.initial, objectives=scenario.objectives,
    )
    with pytest.raises(ScenarioError, match="'gnss'.*derived 'course'.*period"):
        Observer(predictor, scenario)


def test_an_initial_heading_a_period_wide_takes_the_first_course_reading(course_model):
    """An initial interval a period wide holds every angle, so does one two periods wide.

    Predicted half a second, (-pi, pi) would be a period and 0.18 rad wide:
    the first reading's copies (0.14 rad wide) would both meet it and
    neither lie inside, and the reading would be dropped. The observer
    starts the heading two periods wide instead (docs/observer.md,
    "Angles"), and the reading's copy holding the truth corrects it.
    """
    predictor, model = course_model
    base = course_scenario(model)
    scenario = Scenario(
        model, sensors=base.sensors, inputs=base.inputs,
        initial={**base.initial, "psi": (-math.pi, math.pi, 1 - 1e-4)},
        objectives=base.objectives,
    )
    truth = -3.135 + RATE * 0.5  # psi at 0.5 s, -2.96 rad: course -2.86 rad
    course = truth + SLIP
    rows = [Reading(0.0, "w", RATE - 0.01, RATE + 0.01, 0.0),
            Reading(0.5, "gnss", course - HALF, course + HALF, 1e-4)]
    result = Observer(predictor, scenario).run(rows)
    assert result.condition is None and result.times.tolist() == [0.5]
    lower, upper = result.lower[0, 0], result.upper[0, 0]
    assert lower <= truth <= upper and upper - lower < 0.2


def test_a_course_reading_wider_than_a_period_says_nothing_and_is_noted(course_model):
    """A wrapped derived reading spanning a whole period has no usable copy: it is left
    out (the heading keeps its prediction, noted), not combined as an empty set."""
    predictor, model = course_model
    rows = [Reading(0.0, "w", RATE - 0.01, RATE + 0.01, 0.0),
            Reading(0.5, "gnss", -4.0, -4.0 + 1.5 * TWO_PI, 1e-4)]
    result = Observer(predictor, course_scenario(model)).run(rows)
    assert result.condition is None and result.times.tolist() == [0.5]
    assert result.expressions[0][0] == "pred [course not invertible]"
    assert result.derived == [{}]
