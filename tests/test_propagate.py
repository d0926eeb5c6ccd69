"""Specification of propagate: the integrated bound dynamics (runtime/predictor.py,
runtime/integrate.py, runtime/compiled.py).

- agreement with a tight reference solution (scipy solve_ivp, rtol 1e-12) of
  the same bound system to 1e-8 relative over 1 s, kinks included;
- the compiled and the Python paths agree;
- true trajectories started in the box stay inside the propagated bounds;
- divergence, undefined functions and tables left behind are clear errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cdci_gen.errors import BoundingError, DivergenceError, TableError
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import load_predictor

ROOT = Path(__file__).resolve().parents[1]
RAILWAY = ROOT / "generated" / "railway.py"
VESSEL = ROOT / "generated" / "vessel.py"
FIXTURES = Path(__file__).resolve().parent / "fixtures"

# Table 1 of the paper (Eurostar, 20 vehicles): M (t), A (kN), B (t/s), C (t/m), g (m/s^2)
M, A, B, C, G = 816.0, 4.82, 0.23508, 0.013608, 10.0
THETA = np.array([M, A, B, C, G])
# Initial box of section 4.2.3: p (m), v (m/s), alpha (rad)
PAPER_X_LO = np.array([-10.0, 0.0, -0.05])
PAPER_X_HI = np.array([10.0, 0.1, 0.05])
FJ = np.array([100.0]), np.array([110.0])
REFERENCE_RTOL = 1e-12
AGREEMENT_RTOL = 1e-8
PATHS_RTOL = 1e-10

rng = np.random.default_rng(7)
# A track with a breakpoint every 5 m: a moving p-box crosses several in
# 1 s, so the table's range, and the alpha rates, switch branch (kinks).
KINKY_X = np.arange(-200.0, 400.0, 5.0)
KINKY = {"r": (KINKY_X, rng.uniform(-2e-3, 2e-3, KINKY_X.size))}
SMOOTH_X = np.linspace(-1000.0, 5000.0, 601)
SMOOTH = {"r": (SMOOTH_X, 1e-4 * np.sin(SMOOTH_X / 300.0))}

VESSEL_THETA = np.array([200.0, 250.0, 80.0, 50.0, 100.0, 40.0])
VESSEL_BOX = (
    np.array([0.0, 0.0, 0.3, 1.0, -0.2, -0.05]),
    np.array([2.0, 1.0, 0.5, 1.2, 0.2, 0.05]),
)
VESSEL_U = np.array([50.0, -1.0]), np.array([60.0, 1.0])

needs_cc = pytest.mark.skipif(cpath.compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def railway_py():
    return load_predictor(RAILWAY, compile=False)


@pytest.fixture(scope="module")
def railway_c():
    return load_predictor(RAILWAY)


@pytest.fixture(scope="module")
def vessel_py():
    return load_predictor(VESSEL, compile=False)


@pytest.fixture(scope="module")
def vessel_c():
    return load_predictor(VESSEL)


_REFERENCES: dict = {}


def reference(pred, t1, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tables=None):
    """solve_ivp on the same bound system (rates on the box clipped to the domain), memoised."""
    key = (
        pred.path,
        t1,
        *(np.asarray(a).tobytes() for a in (x_lo, x_hi, u_lo, u_hi, th_lo)),
        np.asarray(th_hi).tobytes(),
        id(tables),
    )
    if key not in _REFERENCES:
        _REFERENCES[key] = _reference(pred, t1, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tables)
    return _REFERENCES[key]


def _reference(pred, t1, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tables):
    n = len(pred.states)
    dom_lo, dom_hi = pred.state_domain

    def rhs(_t, y):
        lo = np.clip(y[:n], dom_lo, dom_hi)
        hi = np.clip(y[n:], dom_lo, dom_hi)
        dlo, dhi = pred.bounds_rhs(lo, hi, u_lo, u_hi, th_lo, th_hi, tables)
        return np.concatenate([dlo, dhi])

    sol = solve_ivp(
        rhs,
        (0.0, t1),
        np.concatenate([x_lo, x_hi]),
        method="DOP853",
        rtol=REFERENCE_RTOL,
        atol=1e-14,
    )
    assert sol.success
    y = sol.y[:, -1]
    return np.clip(y[:n], dom_lo, dom_hi), np.clip(y[n:], dom_lo, dom_hi)


RAILWAY_CASES = [
    pytest.param(PAPER_X_LO, PAPER_X_HI, FJ, SMOOTH, id="paper-box-smooth-track"),
    pytest.param(
        np.array([-10.0, 30.0, -0.02]),
        np.array([10.0, 31.0, 0.02]),
        (np.array([250.0]), np.array([300.0])),
        KINKY,
        id="fast-box-crossing-breakpoints",
    ),
]


@pytest.mark.parametrize("path", ["python", pytest.param("compiled", marks=needs_cc)])
@pytest.mark.parametrize(("x_lo", "x_hi", "fj", "tables"), RAILWAY_CASES)
def test_railway_agrees_with_a_tight_reference_solution(
    request, path, x_lo, x_hi, fj, tables, railway_py
):
    pred = request.getfixturevalue("railway_c" if path == "compiled" else "railway_py")
    lo, hi = pred.propagate(0.0, 1.0, x_lo, x_hi, *fj, THETA, THETA, tables)
    ref_lo, ref_hi = reference(railway_py, 1.0, x_lo, x_hi, *fj, THETA, THETA, tables)
    np.testing.assert_allclose(lo, ref_lo, rtol=AGREEMENT_RTOL, atol=1e-12)
    np.testing.assert_allclose(hi, ref_hi, rtol=AGREEMENT_RTOL, atol=1e-12)


def test_the_kinky_case_does_cross_breakpoints(railway_py):
    x_lo, x_hi, _, _ = RAILWAY_CASES[1].values
    lo, hi = railway_py.propagate(
        0.0, 1.0, x_lo, x_hi, np.array([250.0]), np.array([300.0]), THETA, THETA, KINKY
    )
    crossed = ((KINKY_X > x_hi[0]) & (KINKY_X < hi[0])).sum()
    assert crossed >= 5


@pytest.mark.parametrize("path", ["python", pytest.param("compiled", marks=needs_cc)])
def test_vessel_agrees_with_a_tight_reference_solution(request, path, vessel_py):
    pred = request.getfixturevalue("vessel_c" if path == "compiled" else "vessel_py")
    lo, hi = pred.propagate(0.0, 1.0, *VESSEL_BOX, *VESSEL_U, VESSEL_THETA, VESSEL_THETA)
    ref_lo, ref_hi = reference(vessel_py, 1.0, *VESSEL_BOX, *VESSEL_U, VESSEL_THETA, VESSEL_THETA)
    np.testing.assert_allclose(lo, ref_lo, rtol=AGREEMENT_RTOL, atol=1e-12)
    np.testing.assert_allclose(hi, ref_hi, rtol=AGREEMENT_RTOL, atol=1e-12)


@needs_cc
@pytest.mark.parametrize(("x_lo", "x_hi", "fj", "tables"), RAILWAY_CASES)
def test_compiled_and_python_paths_agree(railway_c, railway_py, x_lo, x_hi, fj, tables):
    a = railway_c.propagate(0.0, 1.0, x_lo, x_hi, *fj, THETA, THETA, tables)
    b = railway_py.propagate(0.0, 1.0, x_lo, x_hi, *fj, THETA, THETA, tables)
    np.testing.assert_allclose(a, b, rtol=PATHS_RTOL, atol=1e-14)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_decay_matches_and_encloses_its_exact_solution(compile):
    decay = load_predictor(FIXTURES / "decay.py", compile=compile)
    lo, hi = decay.propagate(0.0, 2.0, [1.0], [3.0], (), (), (), ())
    exact = np.array([1.0, 3.0]) * np.exp(-2.0)
    np.testing.assert_allclose([lo[0], hi[0]], exact, rtol=AGREEMENT_RTOL)
    assert lo[0] <= exact[0] and exact[1] <= hi[0]  # the error margin widens outward


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_batched_propagation_equals_row_by_row(compile):
    pred = load_predictor(RAILWAY, compile=compile)
    x_lo = np.array([PAPER_X_LO, PAPER_X_LO + [100.0, 1.0, 0.0]])
    x_hi = np.array([PAPER_X_HI, PAPER_X_HI + [100.0, 1.0, 0.0]])
    lo, hi = pred.propagate(0.0, 0.5, x_lo, x_hi, *FJ, THETA, THETA, SMOOTH)
    assert lo.shape == hi.shape == (2, 3)
    for k in range(2):
        one = pred.propagate(0.0, 0.5, x_lo[k], x_hi[k], *FJ, THETA, THETA, SMOOTH)
        np.testing.assert_array_equal(one[0], lo[k])
        np.testing.assert_array_equal(one[1], hi[k])


def test_a_zero_length_interval_returns_the_box(railway_py):
    lo, hi = railway_py.propagate(3.0, 3.0, PAPER_X_LO, PAPER_X_HI, *FJ, THETA, THETA, SMOOTH)
    np.testing.assert_array_equal(lo, PAPER_X_LO)
    np.testing.assert_array_equal(hi, PAPER_X_HI)


def test_backwards_propagation_is_an_error(railway_py):
    with pytest.raises(BoundingError, match="t1 >= t0"):
        railway_py.propagate(1.0, 0.0, PAPER_X_LO, PAPER_X_HI, *FJ, THETA, THETA, SMOOTH)


QUADRATIC = FIXTURES / "quadratic_table.py"
Q_TABLE = {"q": (np.array([-1.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.5]))}


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_a_blow_up_is_a_divergence_error(compile):
    pred = load_predictor(QUADRATIC, compile=compile)
    with pytest.raises(DivergenceError):
        pred.propagate(0.0, 1.0, [1.0], [2.0], [0.0], [0.5], [1.0], [2.0], Q_TABLE, max_steps=500)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_an_undefined_function_on_the_box_names_it(compile):
    pred = load_predictor(QUADRATIC, compile=compile)
    with pytest.raises(BoundingError, match="sqrt"):
        pred.propagate(0.0, 0.1, [-1.0], [2.0], [0.0], [0.5], [1.0], [2.0], Q_TABLE)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_an_input_beyond_its_table_names_the_table(compile):
    pred = load_predictor(QUADRATIC, compile=compile)
    with pytest.raises(TableError, match=r"'q' queried on \[0\.0, 1\.5\]"):
        pred.propagate(0.0, 0.1, [1.0], [2.0], [0.0], [1.5], [1.0], [2.0], Q_TABLE)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
def test_a_state_box_driven_beyond_its_table_names_the_table(compile):
    pred = load_predictor(RAILWAY, compile=compile)
    x_lo, x_hi = PAPER_X_LO + [380.0, 30.0, 0.0], PAPER_X_HI + [380.0, 30.0, 0.0]
    with pytest.raises(TableError, match="'r'"):
        pred.propagate(0.0, 1.0, x_lo, x_hi, *FJ, THETA, THETA, KINKY)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
@pytest.mark.parametrize(
    ("x_lo", "message"),
    [
        pytest.param(np.array([-10.0, 0.2, -0.05]), "'v' is empty", id="lower-above-upper"),
        pytest.param(np.array([-10.0, 0.0, np.nan]), "'alpha' is empty or NaN", id="nan-end"),
    ],
)
def test_an_empty_or_nan_interval_of_the_box_is_named(compile, x_lo, message):
    pred = load_predictor(RAILWAY, compile=compile)
    with pytest.raises(BoundingError, match=message):
        pred.propagate(0.0, 1.0, x_lo, PAPER_X_HI, *FJ, THETA, THETA, SMOOTH)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
@pytest.mark.parametrize(
    ("box", "error", "message"),
    [
        pytest.param(([-1.0], [2.0], [0.0], [0.5]), BoundingError, "sqrt", id="undefined"),
        pytest.param(([1.0], [2.0], [0.0], [1.5]), TableError, "'q' queried", id="beyond-table"),
    ],
)
def test_errors_are_named_when_the_box_is_given_as_float_arrays(compile, box, error, message):
    pred = load_predictor(QUADRATIC, compile=compile)
    arrays = [np.array(v) for v in (*box, [1.0], [2.0])]
    with pytest.raises(error, match=message):
        pred.propagate(0.0, 0.1, *arrays, Q_TABLE)


def railway_truth(x0, fj, theta, track, t1):
    m, a, b, c, g = theta
    xs, rs = track["r"]

    def f(_t, s):
        p, v, alpha = s
        return [v, (fj - a - b * v - c * v**2) / m - g * np.sin(alpha), np.interp(p, xs, rs) * v]

    sol = solve_ivp(f, (0.0, t1), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    return sol


def box(centre, half):
    return centre - half, centre + half


@needs_cc
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    centre=st.tuples(st.floats(-50, 50), st.floats(1, 40), st.floats(-0.02, 0.02)),
    half=st.tuples(st.floats(0, 5), st.floats(0, 1), st.floats(0, 0.01)),
    fj_centre=st.floats(100, 400),
    fj_half=st.floats(0, 50),
    rel=st.floats(0, 0.05),
    fracs=st.lists(st.floats(0, 1), min_size=10, max_size=10),
)
def test_true_railway_trajectories_stay_inside_the_bounds(
    railway_c, centre, half, fj_centre, fj_half, rel, fracs
):
    x_lo, x_hi = box(np.array(centre), np.array(half))
    x_lo[1] = max(x_lo[1], 0.0)
    fj_lo, fj_hi = box(np.array([fj_centre]), np.array([fj_half]))
    th_lo, th_hi = THETA * (1 - rel), THETA * (1 + rel)
    t = np.array(fracs)
    x0 = x_lo + t[:3] * (x_hi - x_lo)
    fj = fj_lo[0] + t[3] * (fj_hi[0] - fj_lo[0])
    theta = th_lo + t[4:9] * (th_hi - th_lo)
    truth = railway_truth(x0, fj, theta, KINKY, 1.0)
    assume(truth.y[1].min() >= 0.0)  # soundness is promised inside the domain (v >= 0)
    for t1 in (0.5, 1.0):
        lo, hi = railway_c.propagate(0.0, t1, x_lo, x_hi, fj_lo, fj_hi, th_lo, th_hi, KINKY)
        x = truth.sol(t1)
        slack = 1e-9 * (1 + np.abs(x))
        assert np.all(lo - slack <= x) and np.all(x <= hi + slack), (t1, lo, x, hi)


def vessel_truth(x0, tau, theta, t1):
    m11, m22, m33, d11, d22, d33 = theta
    tau_u, tau_r = tau

    def f(_t, s):
        _, _, psi, u, v, r = s
        return [
            u * np.cos(psi) - v * np.sin(psi),
            u * np.sin(psi) + v * np.cos(psi),
            r,
            (tau_u + m22 * v * r - d11 * u) / m11,
            (-m11 * u * r - d22 * v) / m22,
            (tau_r + (m11 - m22) * u * v - d33 * r) / m33,
        ]

    sol = solve_ivp(f, (0.0, t1), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    return sol


@needs_cc
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    psi=st.floats(-4, 4),
    psi_half=st.floats(0, 2),
    speed=st.tuples(st.floats(-2, 2), st.floats(-1, 1), st.floats(-0.3, 0.3)),
    speed_half=st.tuples(st.floats(0, 1), st.floats(0, 0.5), st.floats(0, 0.2)),
    rel=st.floats(0, 0.1),
    fracs=st.lists(st.floats(0, 1), min_size=14, max_size=14),
)
def test_true_vessel_trajectories_stay_inside_the_bounds(
    vessel_c, psi, psi_half, speed, speed_half, rel, fracs
):
    centre = np.array([0.0, 0.0, psi, *speed])
    half = np.array([1.0, 1.0, psi_half, *speed_half])
    x_lo, x_hi = box(centre, half)
    tau_lo, tau_hi = VESSEL_U
    th_lo, th_hi = VESSEL_THETA * (1 - rel), VESSEL_THETA * (1 + rel)
    t = np.array(fracs)
    x0 = x_lo + t[:6] * (x_hi - x_lo)
    tau = tau_lo + t[6:8] * (tau_hi - tau_lo)
    theta = th_lo + t[8:14] * (th_hi - th_lo)
    truth = vessel_truth(x0, tau, theta, 1.0)
    for t1 in (0.5, 1.0):
        try:
            lo, hi = vessel_c.propagate(0.0, t1, x_lo, x_hi, tau_lo, tau_hi, th_lo, th_hi)
        except DivergenceError:
            # The bound dynamics of a wide box can escape in finite time (the
            # Coriolis terms are bilinear: u in [1, 3], half-widths 1 and 9 %
            # on the parameters reach |u| ~ 90 at t = 0.97). Refusing is
            # honest, not an enclosure claim; the box says nothing here.
            assume(False)
        x = truth.sol(t1)
        slack = 1e-9 * (1 + np.abs(x))
        assert np.all(lo - slack <= x) and np.all(x <= hi + slack), (t1, lo, x, hi)


# -- point boxes: the default mode's hedge holds the true trajectory itself --------
# A point box (every interval of zero width) comes back as a thin box around
# the one true trajectory from it, so nothing but the integration hedge
# (local tolerances plus rounding, rounded outward: runtime/integrate.py)
# stands between the result and a miss. The truth is solve_ivp's DOP853 at
# rtol 1e-13, atol 1e-15 (its own error far below the hedge); 0 slack.
TRUTH_RTOL, TRUTH_ATOL = 1e-13, 1e-15


def _model_rates(name):
    import sympy as sp

    from cdci_gen.model import load_model_file

    model = load_model_file(ROOT / "models" / f"{name}.py")["model"]
    return [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]


def _point_vessel(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(-1, 2), rng.uniform(-0.5, 0.5),
         rng.uniform(-0.1, 0.1)]
    u = [rng.uniform(0.0, 1.0), rng.uniform(-0.3, 0.3)]
    return x, u, [25.8, 33.8, 2.76, 0.72, 0.86, 1.90]


def _point_bicycle(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(1.0, 30.0)]
    return x, [rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0)], [1.156, 1.422]


def _point_chain(rng):
    return list(rng.uniform(-0.6, 0.6, 4)), [rng.uniform(-5, 10), rng.uniform(-0.5, 0.5)], [
        2.8, 4.0, 4.0, 4.0]


def _point_car(rng):
    x = [0.0, 0.0, rng.uniform(-np.pi, np.pi), rng.uniform(3.0, 30.0), rng.uniform(-1.0, 1.0),
         rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1)]
    u = [rng.uniform(-0.2, 0.2), rng.uniform(-2000.0, 3000.0)]
    return x, u, [1225.9, 1538.9, 0.883, 1.508, 1.0, 10.0, 1.3]


#: (model, point sampler, horizon (s), points, compiled path): short horizons and
#: few points on the numpy path (a single-track evaluation is about 0.2 s there).
POINT_CASES = [
    pytest.param("vessel", _point_vessel, 1.0, 12, None, id="vessel"),
    pytest.param("kinematic_bicycle", _point_bicycle, 0.5, 3, False, id="kinematic_bicycle"),
    pytest.param("trailer_chain", _point_chain, 0.3, 2, False, id="trailer_chain"),
    pytest.param("single_track", _point_car, 0.01, 1, False, id="single_track"),
]


@pytest.mark.parametrize(("name", "sample", "horizon", "count", "compile"), POINT_CASES)
def test_a_point_box_holds_its_true_trajectory(name, sample, horizon, count, compile):
    pred = load_predictor(ROOT / "generated" / f"{name}.py", compile=compile)
    rates = _model_rates(name)
    rng = np.random.default_rng(21)
    for _ in range(count):
        x0, u, theta = sample(rng)
        x = np.array(x0, dtype=float)
        point = [np.array(v, dtype=float) for v in (x0, x0, u, u, theta, theta)]
        lo, hi = pred.propagate(0.0, horizon, *point)

        def rhs(_t, s, held=(*u, *theta)):
            return [rate(*s, *held) for rate in rates]

        truth = solve_ivp(rhs, (0.0, horizon), x, method="DOP853", rtol=TRUTH_RTOL,
                          atol=TRUTH_ATOL).y[:, -1]
        assert np.all(lo <= truth) and np.all(truth <= hi), (x0, u, lo - truth, hi - truth)


def _kink_to_kink(rates, x0, t1: float, xs: np.ndarray, rs: np.ndarray):
    """solve_ivp of the railway from kink to kink: each segment of the track with its
    own linear r, ended by a terminal event where p leaves it. The segment's r is
    extended past its ends, so no stage of the reference's steps sees another
    segment's slope (with ``np.interp`` the step that finds the event straddles the
    kink: 6.6e-10 of error in alpha on the example below, 3.2e-10 in v)."""
    t, x, speeds = 0.0, np.array(x0, dtype=float), []
    k = int(np.searchsorted(xs, x[0], side="right")) - 1
    while t < t1:
        x_a, x_b = float(xs[k]), float(xs[k + 1])
        slope = (rs[k + 1] - rs[k]) / (x_b - x_a)

        def f(_t, s, r0=float(rs[k]), x_a=x_a, slope=slope):
            return rates(s, r0 + slope * (s[0] - x_a))

        def ahead(_t, s, x_b=x_b):
            return s[0] - x_b

        def behind(_t, s, x_a=x_a):
            return s[0] - x_a

        ahead.terminal, ahead.direction = True, 1
        behind.terminal, behind.direction = True, -1
        part = solve_ivp(f, (t, t1), x, method="DOP853", rtol=TRUTH_RTOL, atol=TRUTH_ATOL,
                         events=(ahead, behind))
        speeds.append(part.y[1].min())
        t, x = part.t[-1], part.y[:, -1]
        if part.status == 1:
            k += 1 if part.t_events[0].size else -1
    return x, min(speeds)


def _railway_rates(fj, theta):
    m, a, b, c, g = theta

    def rates(s, r):
        p, v, alpha = s
        return [v, (fj - a - b * v - c * v**2) / m - g * np.sin(alpha), r * v]

    return rates


#: A point box the reference with ``np.interp`` found 6.5e-10 outside in alpha; its
#: true end (fourth-order Runge-Kutta in 30-digit mpmath from kink to kink, the
#: breakpoints found by bisection, steps 1/200 and 1/400 s agreeing to 2e-17).
MISSED_BEFORE = ([17.5499266644955, 23.124658849619983, 0.009596163574223264],
                 225.8533207419697, -0.03917340738647604)
MISSED_BEFORE_TRUTH = [40.746621110116708743, 23.273606846205395254, 0.010530889801395508238]


def test_the_kink_to_kink_reference_is_the_true_trajectory():
    x0, fj, rel = MISSED_BEFORE
    theta = THETA * (1 + rel)
    xs, rs = KINKY["r"]
    end, _ = _kink_to_kink(_railway_rates(fj, theta), x0, 1.0, np.asarray(xs), rs)
    np.testing.assert_allclose(end, MISSED_BEFORE_TRUTH, rtol=1e-14, atol=1e-13)


# Derandomized: the examples are the same in every run. 2500 random point boxes
# of these ranges (seed 2) all held their true end, the closest 6.8e-13 inside.
@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    x0=st.tuples(st.floats(-50, 50), st.floats(1, 40), st.floats(-0.02, 0.02)),
    fj=st.floats(100, 400),
    rel=st.floats(-0.05, 0.05),
)
@example(x0=tuple(MISSED_BEFORE[0]), fj=MISSED_BEFORE[1], rel=MISSED_BEFORE[2])
# a step that started 2e-6 m before a breakpoint (the landing before it short by a
# sliver) with the kink left inside it: alpha 4.3e-12 above the truth (STARTED)
@example(x0=(0.0, 10.0, 0.0), fj=135.0, rel=0.0)
def test_a_railway_point_box_across_breakpoints_holds_its_true_trajectory(
    railway_c, x0, fj, rel
):
    # every 5 m a breakpoint of the track: at 1-40 m/s the point crosses 0-8 kinks
    theta = THETA * (1 + rel)
    x = np.array(x0)
    xs, rs = KINKY["r"]
    end, slowest = _kink_to_kink(_railway_rates(fj, theta), x, 1.0, np.asarray(xs), rs)
    assume(slowest >= 0.0)
    lo, hi = railway_c.propagate(0.0, 1.0, x, x, np.array([fj]), np.array([fj]), theta, theta,
                                 KINKY)
    assert np.all(lo <= end) and np.all(end <= hi), (x0, lo - end, hi - end)


@pytest.mark.parametrize("compile", [False, True], ids=["python", "compiled"])
def test_a_jump_of_the_bound_dynamics_is_crossed_and_the_box_holds_the_solution(compile):
    # tests/fixtures/switch.py: y's rate jumps from 0 to 1000 where x reaches 1/2.
    # No step straddling the jump passes the error control (before jump steps:
    # 'the step size fell below 1e-12 s at t = 0.3').
    pred = load_predictor(FIXTURES / "switch.py", compile=compile)
    x_lo, x_hi = pred.propagate(0.0, 1.0, [0.1, 0.0], [0.2, 0.0], [], [], [], [])
    exact_lo, exact_hi = (1.1, 1000 * (1.0 - 0.4)), (1.2, 1000 * (1.0 - 0.3))
    for i in range(2):
        assert x_lo[i] <= exact_lo[i] and x_hi[i] >= exact_hi[i]
        assert x_lo[i] == pytest.approx(exact_lo[i], abs=1e-5)
        assert x_hi[i] == pytest.approx(exact_hi[i], abs=1e-5)


@pytest.mark.parametrize("compile", [False, True], ids=["python", "compiled"])
def test_bounds_escaping_in_finite_time_are_a_divergence_error_in_plain_numbers(compile):
    from cdci_gen.errors import DivergenceError

    if compile and cpath.compiler() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(FIXTURES / "blowup.py", compile=compile)
    with pytest.raises(DivergenceError) as caught:
        pred.propagate(0.0, 2.0, [1.0], [1.0], [], [], [], [])
    message = str(caught.value)
    assert "np.float64" not in message and "t = 0." in message, message
