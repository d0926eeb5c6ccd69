"""Horizon fusion: the hypothesis tail, soundness, outliers, honesty under failing readings.

Run on the generated railway predictor with the test folder's own simulator
(``railway_log_writer``), as tests/test_observer.py does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import railway_log_writer as writer
from scipy.stats import norm

from cdci_gen import load_predictor
from cdci_gen.errors import ScenarioError
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading, Scenario
from cdci_gen.runtime.tables import Table

SENSOR_RISK = 1e-4
HORIZON = (20, 1, 4)  # horizons of 17-20 instants, at most one failed reading in 85-100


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


@pytest.fixture(scope="module")
def run40():
    return writer.simulate(seed=5, duration=40)


def as_readings(rows):
    return [Reading(t, ch, lo, hi, 0.0 if c == "1" else SENSOR_RISK) for t, ch, lo, hi, c in rows]


def misses(result, run):
    truth = run.truth[np.searchsorted(run.times, result.times)]
    return (truth < result.lower) | (truth > result.upper)


# -- the start box -------------------------------------------------------


def test_a_start_box_s_tiny_risk_is_not_rounded_to_zero(predictor, railway, tables):
    """r_pred * q_fresh below the smallest float still counts (the smallest float)."""
    from types import SimpleNamespace

    observer = Observer(predictor, railway.with_horizon(*HORIZON), tables=tables)
    piece = SimpleNamespace(lower=0.0, upper=1.0, risk=1e-200, fresh=1e-200)
    window = observer.engine.horizon._new_window([piece] * 3, [piece] * 3)
    assert window.start_risk > 0.0


# -- settings ------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        pytest.param((0, 1, None), "horizon: 0", id="zero-length"),
        pytest.param((10, -1, None), "faults: -1", id="negative-faults"),
        pytest.param((10, 1.5, None), "faults: 1.5", id="fractional-faults"),
        pytest.param((10, 1, 11), "stride 11", id="stride-beyond-horizon"),
        pytest.param(((), 1, None), "horizon: give", id="no-length"),
        pytest.param((10, 1, None, "instants", "every"), "horizon classes 'every'",
                     id="unknown-classes"),
    ],
)
def test_bad_horizon_settings_are_refused_by_name(railway, args, message):
    with pytest.raises(ScenarioError, match=message):
        railway.with_horizon(*args)


# -- the observer --------------------------------------------------------


def test_horizon_estimates_hold_the_truth_and_are_narrower(predictor, railway, tables, run40):
    readings = as_readings(run40.rows)
    cio = Observer(predictor, railway, tables=tables).run(readings)
    fused = Observer(predictor, railway.with_horizon(*HORIZON), tables=tables).run(readings)
    assert fused.condition is None
    assert not misses(fused, run40).any()
    used = np.array([row[0].startswith("horizon") for row in fused.expressions])
    assert used[20:].all() and not used[:16].any()
    width, base = fused.upper - fused.lower, cio.upper - cio.lower
    # the family is fixed from risks: where the rule's result cannot join it,
    # a horizon estimate is reported even when wider (the first horizons)
    # this log's errors (Beta(2, 2)) sit near the windows' centres, so the
    # windows overlap much and cut little: narrower, by 10 % (p) to 75 % (alpha)
    ratio = np.median(width[25:], axis=0) / np.median(base[25:], axis=0)
    assert (ratio < [0.95, 0.75, 0.3]).all(), ratio
    assert all(all(row) for row in fused.objective_met)
    objective = np.array([1 - railway.objectives[s] for s in fused.states])
    assert (fused.risk <= objective * (1 + 1e-9)).all()


def test_one_class_for_every_reading_changes_the_boxes_never_the_risk(
    predictor, railway, tables, run40
):
    """``classes="any"``: q + 1 boxes a horizon instead of C(c + q, q); the same risks, sound."""
    readings = as_readings(run40.rows)
    per_quantity = Observer(predictor, railway.with_horizon(20, 2, 4), tables=tables)
    fused = per_quantity.run(readings)
    one = Observer(predictor, railway.with_horizon(20, 2, 4, classes="any"), tables=tables)
    pooled = one.run(readings)
    assert len(per_quantity.engine.horizon._multisets) == 10  # 3 quantities, q = 2
    assert len(one.engine.horizon._multisets) == 3
    assert pooled.condition is None and not misses(pooled, run40).any()
    # the family and its risk are decided from risks alone
    assert np.array_equal(pooled.risk, fused.risk)
    assert [row[0].startswith("horizon") for row in pooled.expressions] == [
        row[0].startswith("horizon") for row in fused.expressions
    ]
    # one class: hulls over the classes at every step, so wider, not by much
    ratio = np.median((pooled.upper - pooled.lower)[25:], axis=0) / np.median(
        (fused.upper - fused.lower)[25:], axis=0
    )
    assert (ratio >= 1.0 - 1e-12).all() and (ratio < 1.5).all(), ratio


def test_streaming_and_batch_agree_with_a_horizon(predictor, railway, tables, run40):
    readings = as_readings(run40.rows)[:150]
    scenario = railway.with_horizon(*HORIZON)
    batch = Observer(predictor, scenario, tables=tables).run(readings)
    streaming = Observer(predictor, scenario, tables=tables)
    estimates = [e for e in map(streaming.push, readings) if e is not None]
    estimates.append(streaming.flush())
    np.testing.assert_array_equal(np.array([e.lower for e in estimates]), batch.lower)
    np.testing.assert_array_equal(np.array([e.risk for e in estimates]), batch.risk)


def test_the_reported_risk_looks_at_risks_never_at_bounds(predictor, railway, tables, run40):
    """Moving every reading (same risks) moves the intervals, never the risks."""
    readings = as_readings(run40.rows)
    moved = [r._replace(lower=r.lower + 0.3, upper=r.upper + 0.3) if r.channel == "gps" else r
             for r in readings]
    scenario = railway.with_horizon(*HORIZON)
    one = Observer(predictor, scenario, tables=tables).run(readings)
    two = Observer(predictor, scenario, tables=tables).run(moved)
    assert not np.array_equal(one.lower, two.lower)
    np.testing.assert_array_equal(one.risk, two.risk)


@pytest.mark.parametrize(
    ("channel", "offset"),
    [("gps", 25.0), ("radar", 5.0), ("acc1", 0.5)],
    ids=["gps", "radar", "acc1"],
)
def test_an_outlier_loses_nothing_and_misses_nothing(
    predictor, railway, tables, run40, channel, offset
):
    rows = [
        (t, ch, lo + offset, hi + offset, c) if (t, ch) == (25.0, channel) else (t, ch, lo, hi, c)
        for t, ch, lo, hi, c in run40.rows
    ]
    result = Observer(predictor, railway.with_horizon(*HORIZON), tables=tables).run(
        as_readings(rows)
    )
    assert result.condition is None and len(result.times) == 41
    assert not misses(result, run40).any()


def test_a_false_hypothesis_is_not_an_error(predictor, railway, tables, run40):
    """Two gps outliers inside one horizon allowing one fault: every hypothesis is false."""
    outliers = {(25.0, "gps"), (27.0, "gps")}
    rows = [
        (t, ch, lo + 25.0, hi + 25.0, c) if (t, ch) in outliers else (t, ch, lo, hi, c)
        for t, ch, lo, hi, c in run40.rows
    ]
    observer = Observer(predictor, railway.with_horizon(*HORIZON), tables=tables)
    result = observer.run(as_readings(rows))
    assert result.condition is None and len(result.times) == 41
    # a false hypothesis is left out of the hull: no horizon stops for it
    assert not any(window.dead for window in observer.engine.horizon._windows)
    fallback = [k for k, row in enumerate(result.expressions) if "no horizon hypothesis" in row[0]]
    assert fallback  # the rule's interval, reported with the family's risk
    assert (result.risk <= 1.0).all()


# -- honesty under failing readings --------------------------------------

GAUSSIAN_RISK = 1e-2
SEEDS = range(16)
DURATION = 30


def gaussian_rows(run, seed):
    """Readings centred on truth + N(0, sigma), windows at claimed risk 1e-2 (they fail)."""
    rng = np.random.default_rng(seed)
    z = norm.isf(GAUSSIAN_RISK / 2)
    rows = []
    for t, channel, lo, hi, _ in run.rows:
        if channel == "Fj":
            rows.append(Reading(t, channel, lo, hi, 0.0))
            continue
        k = int(np.searchsorted(run.times, t))
        value = {"gps": run.truth[k, 0], "radar": run.truth[k, 1]}.get(
            channel, run.true_acceleration[k]
        )
        half = (hi - lo) / 2
        centre = value + half / z * rng.standard_normal()
        rows.append(Reading(t, channel, centre - half, centre + half, GAUSSIAN_RISK))
    return rows


def test_misses_stay_within_the_claimed_risk_when_readings_fail(predictor, railway, tables):
    """Gaussian errors, every reading at risk 1e-2: delivered miss rate <= claimed, per state.

    The claim is per instant and state; over the runs the misses must stay
    below the sum of the claimed risks plus three of its Poisson standard
    deviations (fixed seeds: deterministic).
    """
    loose = {**railway.objectives, "p": 0.99, "v": 0.99, "alpha": 0.99, "acceleration": 0.999}
    scenario = Scenario(
        railway.names, sensors=railway.sensors, inputs=railway.inputs, initial=railway.initial,
        parameters=railway.parameters, objectives=loose, horizon=6, faults=2, horizon_stride=3,
    )
    run = writer.simulate(seed=11, duration=DURATION)
    missed = np.zeros(3)
    claimed = np.zeros(3)
    used = 0
    for seed in SEEDS:
        observer = Observer(predictor, scenario, tables=tables)
        result = observer.run(gaussian_rows(run, seed))
        assert result.condition is None
        missed += misses(result, run).sum(axis=0)
        claimed += result.risk.sum(axis=0)
        used += sum(1 for row in result.expressions if row[0].startswith("horizon"))
    assert used > 0.5 * len(SEEDS) * DURATION
    assert (missed <= claimed + 3 * np.sqrt(claimed)).all(), (missed, claimed)


# -- finite memory: horizons in seconds from certain bounds ----------------


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    from test_observer_angles import build_course_model

    return build_course_model(tmp_path_factory.mktemp("course"))


def finite_memory(model, seconds=5.0, faults=1, objective=1 - 1e-3):
    from test_observer_angles import course_scenario

    scenario = course_scenario(model).with_objectives(
        {"psi": objective, "beta": objective, "course": objective}
    )
    return scenario.with_horizon(seconds, faults, 1.0, unit="seconds").with_bounds(
        {"beta": (-0.5, 0.5)}
    )


def test_a_finite_memory_s_risk_does_not_grow_with_the_log(course):
    """Risk after 60 s equals risk after 600 s on a steady log; the rule's alone keeps growing."""
    from test_observer_angles import course_log

    predictor, model = course
    times, truth, rows = course_log(0, 600.0)
    result = Observer(predictor, finite_memory(model)).run(rows)
    assert result.condition is None
    at60, at600 = np.searchsorted(times, [60.0, 600.0])
    assert result.expressions[at60][0].startswith("horizon(")
    assert result.expressions[at600][0].startswith("horizon(")
    assert result.risk[at60, 0] == result.risk[at600, 0] < 1e-3
    lower, upper = result.lower[:, 0], result.upper[:, 0]
    assert np.all((lower <= truth) & (truth <= upper))
    # beta is never measured: psi = course - beta within the certain beta bound
    assert np.median(upper[at60:] - lower[at60:]) < 1.1


def test_a_finite_memory_holds_the_heading_with_readings_that_really_fail(course):
    """Readings failing at their stated risk (a quarter turn off): misses within the claims."""
    from test_observer_angles import course_log

    predictor, model = course
    scenario = finite_memory(model, seconds=3.0, faults=2, objective=1 - 1e-2)
    misses = estimates = 0
    claimed = 0.0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        times, truth, rows = course_log(seed, 60.0)
        failed = 0
        for k, row in enumerate(rows):
            if row.channel == "gnss":
                rows[k] = row = row._replace(risk=1e-2)
                if rng.random() < 1e-2:
                    rows[k] = row._replace(lower=row.lower + 1.5, upper=row.upper + 1.5)
                    failed += 1
        result = Observer(predictor, scenario).run(rows)
        assert result.condition is None
        lower, upper = result.lower[:, 0], result.upper[:, 0]
        around = np.mod(truth - lower, 2 * np.pi) <= upper - lower  # on the circle
        misses += int(np.sum(~around))
        estimates += around.size
        claimed += float(np.sum(result.risk[:, 0]))
    assert claimed < 0.01 * estimates  # the claims: risk at most the objective
    assert misses <= claimed + 4 * np.sqrt(claimed) + 3, (misses, claimed)


def test_finite_memory_needs_a_certain_bound_for_every_state(course):
    predictor, model = course
    scenario = finite_memory(model).with_bounds({"psi": (-4.0, 4.0)})
    with pytest.raises(ScenarioError, match="'beta' has no certain bound"):
        Observer(predictor, scenario)
    with pytest.raises(ScenarioError, match="stride"):
        scenario.with_horizon(2.0, 1, 3.0, unit="seconds")
    with pytest.raises(ScenarioError, match="bounds: 'gamma' is not a state"):
        scenario.with_bounds({"gamma": (0.0, 1.0)})


# -- wrapped readings of one angle at one instant ------------------------------------
def _holds_a_copy(bound, box, angle, period):
    """``bound`` (None: no constraint) and the box share a copy angle + period k."""
    lo, hi = (-math.inf, math.inf) if bound is None else bound
    lo, hi = max(lo, box[0]), min(hi, box[1])
    if not lo <= hi:
        return False
    k = math.ceil((lo - angle) / period - 1e-9)
    return angle + k * period <= hi + 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_several_compasses_keep_a_copy_of_the_angle_whatever_the_box(seed):
    """Two or three compasses on one angle at one instant, at most ``a`` of them failed:
    the relaxed intersection with ``a`` left out keeps a copy of the true angle inside
    the box (it is never void), boxes two periods wide (a finite-memory start) included.
    Choosing each reading's copy around the box alone splits correct readings between
    two copies when the box's mid-point is about half a period from the angle."""
    from cdci_gen.algebra.wrapped import VOID
    from cdci_gen.observer.horizon import _Quantity

    period = 2 * math.pi
    rng = np.random.default_rng(seed)
    for _ in range(400):
        angle = rng.uniform(-math.pi, math.pi)
        units = int(rng.integers(2, 4))
        failed = int(rng.integers(0, units))
        off = rng.uniform(-0.02, 0.02, units)
        off[:failed] = rng.uniform(-math.pi, math.pi, failed)  # failed: anywhere
        half = rng.uniform(0.021, 0.05, units)
        centre = np.angle(np.exp(1j * (angle + off)))  # read in (-pi, pi]
        wrapped = [(np.array([c - h]), np.array([c + h]), period)
                   for c, h in zip(centre, half, strict=True)]
        mid = angle + rng.choice([rng.uniform(-4, 4), math.pi + rng.uniform(-0.03, 0.03)])
        width = rng.choice([2 * period, rng.uniform(0.1, 8.0)])
        box = (mid - width / 2, mid + width / 2)
        if not _holds_a_copy(None, box, angle, period):
            continue  # the box holds no copy of the angle: nothing to keep
        quantity = _Quantity([], wrapped, units)
        for a in range(failed, units + 1):
            bound = quantity.level(0, a, *box)
            assert bound is not VOID, (angle, centre, half, box, a)
            assert _holds_a_copy(bound, box, angle, period), (angle, centre, half, box, a, bound)


@pytest.mark.parametrize("seed", range(2))
def test_several_course_readings_keep_a_copy_of_the_course(seed):
    """Three or four readings of a wrapped derived quantity at one instant (read in
    (-pi, pi]), at most ``a`` failed: their relaxed intersection with ``a`` left out
    holds a copy of the true value for every run. Moving them all to the copies nearest
    the first reading splits correct ones between two copies when the first failed
    about half a period away."""
    from cdci_gen.algebra.wrapped import wrapped_level_bounds

    period = 2 * math.pi
    rng = np.random.default_rng(seed)
    runs = 300
    for units in (3, 4):
        value = rng.uniform(-math.pi, math.pi, runs)
        failed = rng.integers(0, units, runs)
        off = rng.uniform(-0.02, 0.02, (units, runs))
        wild = np.arange(units)[:, None] < failed
        off[wild] = rng.uniform(-math.pi, math.pi, wild.sum())
        half = rng.uniform(0.021, 0.05, (units, runs))
        centre = np.angle(np.exp(1j * (value + off)))
        plain = [(centre[u] - half[u], centre[u] + half[u]) for u in range(units)]
        lo, hi = wrapped_level_bounds(plain, period, units)
        for r in range(runs):
            for a in range(int(failed[r]), units + 1):
                if lo[a, r] == -math.inf and hi[a, r] == math.inf:
                    continue  # no constraint
                assert _holds_a_copy((lo[a, r], hi[a, r]), (-math.inf, math.inf), value[r],
                                     period), (value[r], centre[:, r], a, lo[a, r], hi[a, r])


@pytest.mark.parametrize("risk", [1e-2, 3e-3])
def test_a_horizon_that_can_never_be_chosen_is_dropped_and_no_estimate_changes(
    predictor, railway, tables, run40, monkeypatch, risk
):
    """Readings too risky for any horizon to meet an objective: the horizons stop at once."""
    readings = [r._replace(risk=risk) if r.risk > 0 else r for r in as_readings(run40.rows)[:400]]
    scenario = railway.with_horizon(*HORIZON)
    pruned = Observer(predictor, scenario, tables=tables)
    result = pruned.run(readings)
    assert len(pruned.engine.horizon._windows) <= 1
    from cdci_gen.observer import horizon

    monkeypatch.setattr(horizon._Window, "hopeless", lambda window, threshold: False)
    kept = Observer(predictor, scenario, tables=tables)
    reference = kept.run(readings)
    assert len(kept.engine.horizon._windows) > 1
    np.testing.assert_array_equal(result.lower, reference.lower)
    np.testing.assert_array_equal(result.upper, reference.upper)
    np.testing.assert_array_equal(result.risk, reference.risk)
    assert result.expressions == reference.expressions


def test_a_deferred_horizon_is_computed_as_it_would_have_been_at_once(
    predictor, railway, tables, run40, monkeypatch
):
    """A horizon's boxes wait until it may be chosen, then its kept steps are replayed
    (docs/correction.md §6c): the estimates, risks and expressions bit for bit those of
    horizons computed from their start, a horizon stopping in the replay included (every
    horizon box fails to propagate at the 7th instant: the first horizon stops there)."""
    from cdci_gen.observer import horizon

    readings = as_readings(run40.rows)[:150]
    times = sorted({r.time for r in readings})
    scenario = railway.with_horizon(*HORIZON)

    def run():
        observer = Observer(predictor, scenario, tables=tables)
        runner = observer.engine.layout.runner
        propagate_rows = runner.propagate_rows
        starts = []

        def failing(t0, t1, boxes, **options):
            starts.append((t0, observer.engine.time))  # the clock: t0 but in a replay
            out = propagate_rows(t0, t1, boxes, **options)
            if t0 == times[6]:
                out[:] = np.nan
            return out

        monkeypatch.setattr(runner, "propagate_rows", failing)
        return observer.run(readings), starts

    materialize = horizon.HorizonFusion._materialize
    stopped = []

    def spy(self):
        deferred = [window for window in self._windows if window.joins is not None]
        materialize(self)
        stopped.extend(window for window in deferred if window.dead)

    monkeypatch.setattr(horizon.HorizonFusion, "_materialize", spy)
    deferred, replayed = run()
    assert stopped, "no horizon stopped in a replay: the test does not test it"
    start = horizon.HorizonFusion._start

    def at_once(self, window):
        self._defer = False
        start(self, window)

    monkeypatch.setattr(horizon.HorizonFusion, "_start", at_once)
    reference, in_order = run()
    assert any(t0 < now for t0, now in replayed)
    assert all(t0 == now for t0, now in in_order)
    np.testing.assert_array_equal(deferred.lower, reference.lower)
    np.testing.assert_array_equal(deferred.upper, reference.upper)
    np.testing.assert_array_equal(deferred.risk, reference.risk)
    assert deferred.expressions == reference.expressions
