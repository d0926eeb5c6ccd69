"""Soundness and exactness of the committed generated predictors (railway, vessel).

Soundness: on random boxes (wide and narrow angles, speeds straddling 0,
parameters at their extremes), f_i at random points and at every corner of
each face lies between the generated bounds. Exactness: the railway's
bounds are the paper's eqs. (26)-(29) written out here by hand; the vessel's
are the dense brute-force optimum.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import sympy as sp
from generated_helpers import (
    IV,
    ROOT,
    A,
    B,
    C,
    G,
    M,
    bounds_of,
    face_values,
    load_module,
    split,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from cdci_gen.emit import generate
from cdci_gen.errors import BoundingError
from cdci_gen.model import load_model_file
from cdci_gen.runtime.interval_ops import NumpyOps
from cdci_gen.runtime.optimize import branch_and_bound

TOLERANCE = 1e-12
RAILWAY = load_module(ROOT / "generated" / "railway.py")
VESSEL = load_module(ROOT / "generated" / "vessel.py")
RAILWAY_MODEL = load_model_file(ROOT / "models" / "railway.py")["model"]
VESSEL_MODEL = load_model_file(ROOT / "models" / "vessel.py")["model"]


def rhs_functions(model):
    return [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]


def interval(center, width):
    return st.tuples(center, width).map(lambda cw: (cw[0] - cw[1], cw[0] + cw[1]))


finite = st.floats(-50, 50)
narrow_or_wide = st.sampled_from([0.0, 1e-6, 1e-3, 0.1, 1.0, 3.0, 7.0, 20.0])


@st.composite
def railway_boxes(draw):
    p = draw(interval(finite, st.floats(0, 20)))
    v_lo = draw(st.floats(0, 80))
    v = (v_lo, v_lo + draw(st.floats(0, 5)))
    a_lo = draw(st.floats(-1.5, 1.5))
    alpha = (a_lo, min(a_lo + draw(st.floats(0, 1)), 1.5))
    fj = draw(interval(st.floats(-500, 500), st.floats(0, 100)))
    parameters = []
    for nominal in (M, A, B, C, G):
        low = draw(st.sampled_from([0.5, 0.9, 1.0])) * nominal
        parameters.append((low, low * draw(st.sampled_from([1.0, 1.1, 2.0]))))
    r_lo = draw(st.floats(-0.01, 0.01))
    table = (r_lo, r_lo + draw(st.floats(0, 0.01)))
    box = [p, v, alpha, fj, *parameters]
    return np.array([b[0] for b in box]), np.array([b[1] for b in box]), table


@st.composite
def vessel_boxes(draw):
    psi = draw(interval(st.floats(-10, 10), narrow_or_wide))
    u = draw(interval(st.floats(-3, 3), st.floats(0, 3)))
    v = draw(interval(st.floats(-2, 2), st.floats(0, 2)))
    r = draw(interval(st.floats(-1, 1), st.floats(0, 1)))
    x = draw(interval(finite, st.floats(0, 5)))
    y = draw(interval(finite, st.floats(0, 5)))
    taus = [draw(interval(st.floats(-1e3, 1e3), st.floats(0, 100))) for _ in range(2)]
    parameters = []
    for nominal in (2.0e3, 3.0e3, 4.0e3, 50.0, 80.0, 300.0):
        low = draw(st.sampled_from([0.0, 0.5, 1.0])) * nominal or nominal * 1e-3
        parameters.append((low, low * draw(st.sampled_from([1.0, 1.5, 3.0]))))
    box = [x, y, psi, u, v, r, *taus, *parameters]
    return np.array([b[0] for b in box]), np.array([b[1] for b in box])


def assert_encloses(values, lo, hi, what):
    scale = 1.0 + np.max(np.abs(values))
    assert lo <= np.min(values) + TOLERANCE * scale, f"{what}: lower bound {lo} > {np.min(values)}"
    assert hi >= np.max(values) - TOLERANCE * scale, f"{what}: upper bound {hi} < {np.max(values)}"


def check_faces(module, model, lo, hi, rng, tab=None, values_of=None):
    dlo, dhi = bounds_of(module, model, lo, hi, tab)
    functions = rhs_functions(model)
    for i, state in enumerate(model.states):
        for side in ("lo", "hi"):
            values = (values_of or face_values)(model, functions[i], i, side, lo, hi, 200, rng)
            values = np.broadcast_to(values, (1,) if np.ndim(values) == 0 else np.shape(values))
            bound = dlo[i] if side == "lo" else dhi[i]
            if side == "lo":
                assert_encloses(values, bound, np.inf, f"d{state}/dt {side}")
            else:
                assert_encloses(values, -np.inf, bound, f"d{state}/dt {side}")


@settings(max_examples=60, deadline=None)
@given(railway_boxes(), st.integers(0, 2**32 - 1))
def test_railway_bounds_enclose_every_face_point(box, seed):
    lo, hi, table = box
    rng = np.random.default_rng(seed)
    tab = {"r": (*table, 0.0, 0.0)}

    def railway_values(model, fn, index, side, lo, hi, samples, rng):
        if index != 2:
            return face_values(model, fn, index, side, lo, hi, samples, rng)
        # r(p) * v, r(p) any value of the table's range over [p_lo, p_hi].
        r = np.concatenate([rng.uniform(*table, samples), table, table])
        v = np.concatenate([rng.uniform(lo[1], hi[1], samples), [lo[1], hi[1], hi[1], lo[1]]])
        return r * v

    check_faces(RAILWAY, RAILWAY_MODEL, lo, hi, rng, tab, railway_values)


@settings(max_examples=60, deadline=None)
@given(railway_boxes())
def test_railway_bounds_are_the_papers_equations_26_to_29(box):
    lo, hi, (r_lo, r_hi) = box
    lo[4:], hi[4:] = (M, A, B, C, G), (M, A, B, C, G)
    p, v, alpha, fj = zip(lo[:4], hi[:4], strict=True)
    dlo, dhi = bounds_of(RAILWAY, RAILWAY_MODEL, lo, hi, {"r": (r_lo, r_hi, 0.0, 0.0)})
    products = [r * s for r in (r_lo, r_hi) for s in v]
    expected_lo = [
        v[0],
        (fj[0] - A - B * v[0] - C * v[0] ** 2) / M - G * math.sin(alpha[1]),
        min(products),
    ]
    expected_hi = [
        v[1],
        (fj[1] - A - B * v[1] - C * v[1] ** 2) / M - G * math.sin(alpha[0]),
        max(products),
    ]
    np.testing.assert_allclose(dlo, expected_lo, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dhi, expected_hi, rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(vessel_boxes(), st.integers(0, 2**32 - 1))
def test_vessel_bounds_enclose_every_face_point(box, seed):
    lo, hi = box
    check_faces(VESSEL, VESSEL_MODEL, lo, hi, np.random.default_rng(seed))


def optimum_over_heading(fn, psi_lo, psi_hi, sense):
    """Dense grid, then a bounded local refinement around the best grid point."""
    grid = np.linspace(psi_lo, psi_hi, 4001)
    values = sense * fn(grid)
    best = int(np.argmin(values))
    if psi_hi == psi_lo:
        return sense * values[best]
    left, right = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    refined = minimize_scalar(
        lambda t: sense * fn(t),
        bounds=(left, right),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return sense * min(values[best], refined.fun)


KINEMATICS = [
    pytest.param(0, lambda u, v: lambda t: u * np.cos(t) - v * np.sin(t), id="dx/dt"),
    pytest.param(1, lambda u, v: lambda t: u * np.sin(t) + v * np.cos(t), id="dy/dt"),
]


@pytest.mark.parametrize(("index", "rate"), KINEMATICS)
@settings(max_examples=40, deadline=None)
@given(box=vessel_boxes())
def test_vessel_position_rates_are_the_brute_force_optimum(index, rate, box):
    lo, hi = box
    dlo, dhi = bounds_of(VESSEL, VESSEL_MODEL, lo, hi)
    # Affine in (u, v): the optimum lies at one of their four vertices.
    vertices = list(itertools.product((lo[3], hi[3]), (lo[4], hi[4])))
    best_lo = min(optimum_over_heading(rate(u, v), lo[2], hi[2], +1) for u, v in vertices)
    best_hi = max(optimum_over_heading(rate(u, v), lo[2], hi[2], -1) for u, v in vertices)
    assert dlo[index] == pytest.approx(best_lo, abs=1e-9)
    assert dhi[index] == pytest.approx(best_hi, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(vessel_boxes())
def test_vessel_speed_rates_are_the_optimum_over_the_face_corners(box):
    # Multilinear in the numerator, monotone in the inertia: the optimum is a corner.
    lo, hi = box
    dlo, dhi = bounds_of(VESSEL, VESSEL_MODEL, lo, hi)
    functions = rhs_functions(VESSEL_MODEL)
    rng = np.random.default_rng(0)
    for i in (3, 4, 5):
        low = face_values(VESSEL_MODEL, functions[i], i, "lo", lo, hi, 0, rng)
        high = face_values(VESSEL_MODEL, functions[i], i, "hi", lo, hi, 0, rng)
        assert dlo[i] == pytest.approx(np.min(low), rel=1e-9, abs=1e-9)
        assert dhi[i] == pytest.approx(np.max(high), rel=1e-9, abs=1e-9)


def test_the_vessel_heading_wider_than_a_turn_gives_the_full_amplitude():
    # psi over more than 2 pi: dx/dt ranges over +-|(u, v)| at the best vertex.
    lo = np.array([0, 0, -4.0, 3.0, 4.0, 0, 0, 0, 1, 1, 1, 0, 0, 0])
    hi = np.array([0, 0, 4.0, 3.0, 4.0, 0, 0, 0, 1, 1, 1, 0, 0, 0])
    dlo, dhi = bounds_of(VESSEL, VESSEL_MODEL, lo, hi)
    assert -5.0 - 1e-9 <= dlo[0] <= -5.0
    assert 5.0 <= dhi[0] <= 5.0 + 1e-9


@settings(max_examples=40, deadline=None)
@given(railway_boxes(), st.floats(-2, 2), st.floats(0, 0.5), st.integers(0, 2**32 - 1))
def test_the_railway_slope_from_an_acceleration_encloses_every_consistent_slope(
    box, a_lo, a_width, seed
):
    lo, hi, _ = box
    acc = (a_lo, a_lo + a_width)
    (xl, xh), (ul, uh), (tl, th) = (
        (list(lo[:3]), list(hi[:3])),
        (list(lo[3:4]), list(hi[3:4])),
        (list(lo[4:]), list(hi[4:])),
    )
    tab = {"r": (0.0, 0.0, 0.0, 0.0)}
    rng = np.random.default_rng(seed)
    points = rng.uniform(np.append(lo, acc[0]), np.append(hi, acc[1]), size=(500, 10))
    v, fj, m, a_, b_, c_, g = (points[:, i] for i in (1, 3, 4, 5, 6, 7, 8))
    sine = (fj - a_ - b_ * v - c_ * v**2 - m * points[:, 9]) / (g * m)
    slopes = np.arcsin(sine[np.abs(sine) <= 1])
    try:
        s_lo, s_hi = RAILWAY.derived_acceleration(IV, xl, xh, ul, uh, tl, th, *acc, tab)
    except BoundingError:
        assert slopes.size == 0  # no slope is consistent with the reading: a clear error
        return
    if slopes.size:
        assert s_lo <= slopes.min() + 1e-12 and s_hi >= slopes.max() - 1e-12


def test_the_declared_slope_domain_is_rounded_outward():
    # float(pi/2) lies below pi/2: clipping to it would cut true slopes off.
    lo, hi = RAILWAY.STATE_DOMAIN[2]
    assert sp.Rational(hi) > sp.pi / 2 and sp.Rational(lo) < -sp.pi / 2


#: The strategies without analytic candidates: the vessel's x and y rates go to
#: the certified branch-and-bound (run time).
WITHOUT_ANALYTIC = ("monotone", "extension", "optimize", "enclosure")


class RecordingOps(NumpyOps):
    """NumpyOps whose branch-and-bound also records the gap each call states.

    The gap (incumbent minus certified bound) is what the optimiser vouches
    for: the true optimum lies between the bound and the incumbent.
    """

    def __init__(self) -> None:
        super().__init__()
        self.gaps: list = []

    def minimize(self, fn, z_lo, z_hi):
        result = branch_and_bound(fn, z_lo, z_hi, iv=self)
        self.gaps.append(result.upper - result.lower)
        return result.lower

    def maximize(self, fn, z_lo, z_hi):
        def negated(iv, lo, hi):
            f_lo, f_hi = fn(iv, lo, hi)
            return -f_hi, -f_lo

        result = branch_and_bound(negated, z_lo, z_hi, iv=self)
        self.gaps.append(result.upper - result.lower)
        return -result.lower


@pytest.fixture(scope="module")
def optimized_vessel(tmp_path_factory):
    folder = tmp_path_factory.mktemp("vessel-optimize")
    return load_module(generate(VESSEL_MODEL, folder, methods=WITHOUT_ANALYTIC))


@st.composite
def kinematic_boxes(draw):
    """Vessel boxes with wide and narrow headings and u, v straddling zero."""
    lo, hi = draw(vessel_boxes())
    for index, (centre, half) in ((2, (6.0, 4.0)), (3, (1.0, 2.0)), (4, (1.0, 1.5))):
        c = draw(st.floats(-centre, centre))
        w = draw(st.sampled_from([0.0, 1e-6, 1e-2, 0.3, half]))
        lo[index], hi[index] = c - w, c + w
    return lo, hi


@pytest.mark.parametrize(("index", "rate"), KINEMATICS)
@settings(max_examples=15, deadline=None)
@given(box=kinematic_boxes())
def test_the_certified_optimisation_encloses_the_position_rates_within_its_gap(
    optimized_vessel, index, rate, box
):
    lo, hi = box
    (xl, xh), (ul, uh), (tl, th) = split(VESSEL_MODEL, lo, hi)
    iv = RecordingOps()
    dlo, dhi = optimized_vessel.bounds(iv, xl, xh, ul, uh, tl, th, {})
    gap_lo, gap_hi = iv.gaps[2 * index], iv.gaps[2 * index + 1]
    # dense brute force: the four (u, v) vertices (the rate is affine in them)
    # and the interior of the (u, v) box, on a dense heading grid
    psi = np.linspace(lo[2], hi[2], 2001)
    speeds = itertools.product(np.linspace(lo[3], hi[3], 5), np.linspace(lo[4], hi[4], 5))
    values = np.concatenate([rate(u, v)(psi) for u, v in speeds])
    scale = 1.0 + np.max(np.abs(values))
    assert dlo[index] <= np.min(values) + TOLERANCE * scale
    assert dhi[index] >= np.max(values) - TOLERANCE * scale
    # the exact analytic bounds (the committed module) lie within the stated gap
    exact_lo, exact_hi = (b[index] for b in bounds_of(VESSEL, VESSEL_MODEL, lo, hi))
    assert exact_lo - gap_lo - TOLERANCE * scale <= dlo[index] <= exact_lo + TOLERANCE * scale
    assert exact_hi - TOLERANCE * scale <= dhi[index] <= exact_hi + gap_hi + TOLERANCE * scale
