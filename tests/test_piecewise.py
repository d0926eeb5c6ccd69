"""Piecewise by the box: conditions decided on the box in interval logic.

Only branches whose condition may hold contribute; a dead branch is never
evaluated where it is dead (no domain error from it, row by row in a
batch); one live branch gives that branch's bound; undecided conditions
give the hull of the live branches, each over the part of the box where it
may be taken. On both backends, through a generated predictor's
``bounds_rhs`` and on the compiled path.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from generated_helpers import IV, bounds_of, build
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cdci_gen
from cdci_gen.analysis import analyze
from cdci_gen.errors import BoundingError
from cdci_gen.model import Model
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import load_predictor
from cdci_gen.runtime.compiled import bounds_function
from cdci_gen.runtime.interval_ops import CasadiOps

w, v, y, z = sp.symbols("w v y z")
#: The issue's low-speed switch: 0 below |v| = 0.1, else 1/v (v in (0, 50)).
SWITCH = sp.Piecewise((0, sp.Abs(v) < sp.Rational(1, 10)), (1 / v, True))

needs_cc = pytest.mark.skipif(cpath.compiler() is None, reason="no C compiler")


def switch_model(domain=(0, 50)) -> Model:
    """w' = SWITCH(v), v' = 0: the switch bounded on the face of w, v varying."""
    return Model("switch", states=[w, v], rhs=[SWITCH, sp.Integer(0)], domain={v: domain})


#: (v box, the exact range of SWITCH over it): decided (one live branch) and undecided.
EXAMPLES = [
    pytest.param((2.0, 4.0), (0.25, 0.5), id="v-in-2-4:only-1/v"),
    pytest.param((0.01, 0.05), (0.0, 0.0), id="v-in-0.01-0.05:only-0"),
    pytest.param((0.0, 0.05), (0.0, 0.0), id="v-in-0-0.05:dead-1/v-raises-nothing"),
    pytest.param((0.05, 2.0), (0.0, 10.0), id="v-in-0.05-2:hull-over-v>=0.1"),
    pytest.param((0.0, 2.0), (0.0, 10.0), id="v-from-standstill:1/v-over-its-region"),
]


def assert_close(lo, hi, expected):
    assert lo == pytest.approx(expected[0], rel=1e-12, abs=1e-300)
    assert hi == pytest.approx(expected[1], rel=1e-12, abs=1e-300)
    assert lo <= expected[0] and hi >= expected[1]


@pytest.fixture(scope="module")
def switch(tmp_path_factory):
    folder = tmp_path_factory.mktemp("switch")
    return switch_model(), build(switch_model(), folder), cdci_gen.generate(switch_model(), folder)


@pytest.mark.parametrize(("box", "expected"), EXAMPLES)
def test_the_switch_is_bounded_by_its_live_branches_on_numpy(switch, box, expected):
    model, module, _ = switch
    dlo, dhi = bounds_of(module, model, [0.0, box[0]], [0.0, box[1]])
    assert_close(dlo[0], dhi[0], expected)


@pytest.mark.parametrize(("box", "expected"), EXAMPLES)
def test_the_switch_is_bounded_by_its_live_branches_on_casadi(switch, box, expected):
    _, module, _ = switch
    fn = bounds_function(module)
    dlo, dhi, undefined = fn([0.0, box[0]], [0.0, box[1]], [], [], [], [], [])
    assert float(undefined) == 0
    assert_close(float(dlo[0]), float(dhi[0]), expected)


def test_a_batch_whose_rows_decide_differently_gives_each_rows_bound(switch):
    # One call, five rows: rows where 1/v is dead (v in [0, 0.05]) raise nothing.
    _, _, path = switch
    boxes = np.array([p.values[0] for p in EXAMPLES])
    expected = np.array([p.values[1] for p in EXAMPLES])
    x_lo = np.column_stack([np.zeros(len(boxes)), boxes[:, 0]])
    x_hi = np.column_stack([np.zeros(len(boxes)), boxes[:, 1]])
    empty = np.zeros((len(boxes), 0))
    pred = load_predictor(path, compile=False)
    dlo, dhi = pred.bounds_rhs(x_lo, x_hi, empty, empty, empty, empty)
    np.testing.assert_allclose(dlo[:, 0], expected[:, 0], rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(dhi[:, 0], expected[:, 1], rtol=1e-12, atol=1e-300)
    assert np.all(dlo[:, 0] <= expected[:, 0]) and np.all(dhi[:, 0] >= expected[:, 1])


def test_the_report_says_the_switch_is_exact_by_the_box(switch):
    model, module, _ = switch
    report = "\n".join(module.REPORT)
    assert "piecewise by the box: 2 branches" in report
    assert analyze(model).states[0].lower.exact and analyze(model).states[0].upper.exact


@needs_cc
@pytest.mark.parametrize(
    ("box", "rate"),
    [
        pytest.param((0.0, 0.05), (0.0, 0.0), id="standstill"),
        pytest.param((2.0, 4.0), (0.25, 0.5), id="moving"),
    ],
)
def test_the_compiled_path_propagates_the_switch_like_numpy(switch, box, rate):
    # w(1) = w(0) + SWITCH(v) * 1 (v constant): from standstill too, no error.
    _, _, path = switch
    compiled = load_predictor(path)
    assert compiled.compiled
    numpy_path = load_predictor(path, compile=False)
    args = ([0.0, box[0]], [0.0, box[1]], [], [], [], [])
    lo_c, hi_c = compiled.propagate(0.0, 1.0, *args)
    lo_n, hi_n = numpy_path.propagate(0.0, 1.0, *args)
    np.testing.assert_allclose(lo_c, lo_n, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(hi_c, hi_n, rtol=1e-9, atol=1e-12)
    assert lo_c[0] <= rate[0] and hi_c[0] >= rate[1]
    assert lo_c[0] >= rate[0] - 1e-9 and hi_c[0] <= rate[1] + 1e-9


def test_a_live_branch_undefined_on_some_row_still_raises(tmp_path):
    # log(y) is live on both rows; on the second it reaches below 0.
    expr = sp.Piecewise((sp.log(y), y > -1), (0, True))
    model = Model("live", states=[w, y], rhs=[expr, sp.Integer(0)])
    module = build(model, tmp_path)
    lo = [np.zeros(2), np.array([1.0, -0.5])]
    hi = [np.zeros(2), np.array([2.0, 1.0])]
    with pytest.raises(BoundingError, match="log"):
        module.bounds(IV, lo, hi, [], [], [], [], {})
    fn = bounds_function(module)
    assert float(fn([0, 1.0], [0, 2.0], [], [], [], [], [])[2]) == 0
    assert float(fn([0, -0.5], [0, 1.0], [], [], [], [], [])[2]) != 0


def test_a_dead_branch_is_masked_row_by_row(tmp_path):
    # sqrt(y) is dead where y <= 0: rows decide differently in one batch.
    expr = sp.Piecewise((sp.sqrt(y), y > 0), (-y, True))
    model = Model("dead", states=[w, y], rhs=[expr, sp.Integer(0)])
    module = build(model, tmp_path)
    lo = [np.zeros(3), np.array([4.0, -1.0, -1.0])]
    hi = [np.zeros(3), np.array([9.0, -0.5, 4.0])]
    with np.errstate(all="raise"):  # nothing computed on dead rows warns either
        dlo, dhi = module.bounds(IV, lo, hi, [], [], [], [], {})
    np.testing.assert_allclose(dlo[0], [2.0, 0.5, 0.0], rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(dhi[0], [3.0, 1.0, 2.0], rtol=1e-12)


def test_a_piecewise_with_no_true_branch_is_an_error_where_no_condition_holds(tmp_path):
    expr = sp.Piecewise((y, y > 0), (-y, y < -1))
    model = Model("partial", states=[w, y], rhs=[expr, sp.Integer(0)])
    module = build(model, tmp_path)
    dlo, dhi = bounds_of(module, model, [0.0, 1.0], [0.0, 2.0])
    assert (dlo[0], dhi[0]) == pytest.approx((1.0, 2.0))
    with pytest.raises(BoundingError, match="Piecewise is undefined"):
        bounds_of(module, model, [0.0, -0.5], [0.0, 2.0])


@pytest.mark.parametrize(
    ("op", "a", "b", "expected"),
    [
        pytest.param("lt", (0, 1), (2, 3), (True, True), id="lt-certain"),
        pytest.param("lt", (0, 2), (1, 3), (False, True), id="lt-undecided"),
        pytest.param("lt", (2, 3), (0, 2), (False, False), id="lt-impossible-at-touch"),
        pytest.param("le", (2, 3), (0, 2), (False, True), id="le-possible-at-touch"),
        pytest.param("ge", (2, 3), (0, 2), (True, True), id="ge-certain-at-touch"),
        pytest.param("gt", (2, 3), (0, 2), (False, True), id="gt-undecided-at-touch"),
        pytest.param("eq", (1, 1), (1, 1), (True, True), id="eq-points"),
        pytest.param("eq", (0, 1), (2, 3), (False, False), id="eq-disjoint"),
        pytest.param("ne", (0, 1), (1, 2), (False, True), id="ne-touching"),
    ],
)
@pytest.mark.parametrize("backend", ["numpy", "casadi"])
def test_interval_comparisons_are_certain_or_possible(op, a, b, expected, backend):
    if backend == "numpy":
        certain, possible = getattr(IV, op)(*a, *b)
    else:
        certain, possible = (float(ca.evalf(ca.SX(x))) for x in getattr(CasadiOps(), op)(*a, *b))
    assert (bool(certain), bool(possible)) == expected


#: Piecewise rates over y and z (on the face of w), for the enclosure property.
RATES = [
    pytest.param(sp.Piecewise((y**2, y < z), (y - z, True)), id="condition-between-symbols"),
    pytest.param(
        sp.Piecewise((sp.sin(y) * z, (y > -1) & (y < 1)), (z**2, y >= 2), (y * z, True)),
        id="three-branches-and",
    ),
    pytest.param(sp.exp(sp.Piecewise((y, y < 0), (2 * y - 1, True))) + z, id="nested-in-exp"),
    pytest.param(sp.Piecewise((sp.sqrt(y), y >= 0), (-sp.sqrt(-y), True)), id="dead-sqrt"),
    pytest.param(sp.Piecewise((1 / y, sp.Abs(y) >= 1), (y, True)), id="abs-region-two-pieces"),
    pytest.param(sp.Piecewise((y * z, (y < -1) | (y > 1)), (0, True)), id="or-condition"),
    pytest.param(
        sp.Piecewise((sp.Piecewise((z, z > 0), (-z, True)), y > 0), (y, True)), id="nested"
    ),
]


@pytest.fixture(scope="module")
def rate_modules(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rates")
    modules = {}
    for k, param in enumerate(RATES):
        (expr,) = param.values
        model = Model(f"rate{k}", states=[w, y, z], rhs=[expr, sp.Integer(0), sp.Integer(0)])
        modules[param.id] = (model, build(model, folder), bounds_function(build(model, folder)))
    return modules


ends = st.floats(-3.0, 3.0, allow_nan=False)


def _box(pair: tuple) -> list:
    return sorted(end + 0.0 for end in pair)  # -0.0 as 0.0


@pytest.mark.parametrize("expr", RATES)
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(y_box=st.tuples(ends, ends).map(_box), z_box=st.tuples(ends, ends).map(_box))
def test_piecewise_bounds_enclose_sampled_rates_on_both_backends(rate_modules, expr, y_box, z_box):
    name = next(p.id for p in RATES if p.values[0] is expr)
    model, module, fn = rate_modules[name]
    rate = sp.lambdify((y, z), expr, "numpy")
    lo, hi = [0.0, y_box[0], z_box[0]], [0.0, y_box[1], z_box[1]]
    dlo, dhi = bounds_of(module, model, lo, hi)
    c_lo, c_hi, undefined = fn(lo, hi, [], [], [], [], [])
    assert float(undefined) == 0
    assert float(c_lo[0]) == pytest.approx(dlo[0], rel=1e-12, abs=1e-12)
    assert float(c_hi[0]) == pytest.approx(dhi[0], rel=1e-12, abs=1e-12)
    rng = np.random.default_rng(0)
    ys = np.concatenate([rng.uniform(*y_box, 200), list(y_box), [-1, 0, 1, 2]])
    ys = ys[(ys >= y_box[0]) & (ys <= y_box[1])]
    zs = np.concatenate([rng.uniform(*z_box, 200), list(z_box), [0.0]])
    zs = zs[(zs >= z_box[0]) & (zs <= z_box[1])]
    yy, zz = np.meshgrid(ys, zs)
    with np.errstate(all="ignore"):  # lambdify evaluates dead branches too
        values = np.broadcast_to(rate(yy, zz), yy.shape)
    values = values[np.isfinite(values)]
    scale = 1 + np.max(np.abs(values))
    assert dlo[0] <= values.min() + 1e-12 * scale
    assert dhi[0] >= values.max() - 1e-12 * scale


def test_a_sign_known_from_the_domain_narrows_abs_to_one_piece():
    analysis = analyze(switch_model())
    assert analysis.states[0].lower.exact
    two_sided = analyze(switch_model(domain=(-50, 50)))
    assert two_sided.states[0].lower.exact  # |v| >= 0.1 as two boxes: still exact


def test_the_switch_over_a_two_sided_domain_bounds_each_piece(tmp_path):
    model = switch_model(domain=(-50, 50))
    module = build(model, tmp_path)
    dlo, dhi = bounds_of(module, model, [0.0, -2.0], [0.0, 4.0])
    assert (dlo[0], dhi[0]) == pytest.approx((-10.0, 10.0), rel=1e-12)
    dlo, dhi = bounds_of(module, model, [0.0, -0.05], [0.0, 0.05])
    assert (dlo[0], dhi[0]) == (0.0, 0.0)
    assert math.isfinite(dlo[0])


@needs_cc
@pytest.mark.parametrize("how", ["units", "tape"])
@pytest.mark.parametrize("box", [(0.0, 0.05), (0.0, 2.0), (2.0, 4.0)], ids=str)
def test_the_recorded_tape_runs_the_switch_as_compiled_code(
    switch, box, how, monkeypatch, tmp_path
):
    # Large models run from a recorded tape (in units or interpreted): the
    # masks and selections are recorded too.
    _, _, path = switch
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    args = ([0.0, box[0]], [0.0, box[1]], [], [], [], [])
    expected = load_predictor(path, compile=True).propagate(0.0, 1.0, *args)
    monkeypatch.setattr(cpath, "UNITS_THRESHOLD", 0)
    if how == "tape":
        monkeypatch.setattr(cpath, "TAPE_THRESHOLD", 0)
    got = load_predictor(path, compile=True).propagate(0.0, 1.0, *args)
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)


#: (rate, y box): a branch taken from a number no float equals, whose rate is
#: monotone from that number on but not over the one-ulp sliver between the
#: number and the float end the run-time box is narrowed to; the true minimum,
#: 0, is at the number (y = sqrt(2) or 1/10), inside the branch's region.
SLIVERS = [
    pytest.param(
        sp.Piecewise((10, y < sp.sqrt(2)), (10**40 * (y**30 - 2**15) ** 2, True)),
        (1.0, 2.0),
        id="from-sqrt2-on",
    ),
    pytest.param(
        sp.Piecewise((10**40 * (y**30 - 2**15) ** 2, y <= sp.sqrt(2)), (10, True)),
        (1.0, 2.0),
        id="up-to-sqrt2",
    ),
    pytest.param(
        sp.Piecewise(
            (10, y < sp.Rational(1, 10)), (10**70 * (y**30 - sp.Rational(1, 10) ** 30) ** 2, True)
        ),
        (0.0, 1.0),
        id="from-a-tenth-on",
    ),
]


@pytest.mark.parametrize(("expr", "y_box"), SLIVERS)
def test_a_branch_region_from_an_inexact_number_is_proved_over_its_float_end(expr, y_box, tmp_path):
    # The proof range of a branch met with y >= c must hold the narrowed box
    # [fl_down(c), ...], not only [c, ...]: monotonicity proved from c on put
    # the lower bound at fl_down(c), 10 above the true minimum.
    model = Model("sliver", states=[w, y], rhs=[expr, sp.Integer(0)])
    module = build(model, tmp_path)
    dlo, _ = bounds_of(module, model, [0.0, y_box[0]], [0.0, y_box[1]])
    assert dlo[0] <= 0.0
    fn = bounds_function(module)
    c_lo, _, undefined = fn([0.0, y_box[0]], [0.0, y_box[1]], [], [], [], [], [])
    assert float(undefined) == 0 and float(c_lo[0]) <= 0.0
