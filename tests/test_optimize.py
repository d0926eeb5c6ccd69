"""Specification of the certified branch-and-bound (cdci_gen.runtime.optimize)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.errors import BoundingError, GenerationError
from cdci_gen.runtime.interval_ops import CasadiOps, NumpyOps
from cdci_gen.runtime.optimize import (
    GRADIENT_STEPS,
    _casadi_refine,
    branch_and_bound,
    maximize,
    minimize,
)

GRID = 1201
#: The numpy kernels, and the CasADi tracer for the incumbent, as NumpyOps passes them.
IV = NumpyOps()
LOCAL = {"iv": IV, "tracer": CasadiOps}


def rastrigin_1d(iv, lo, hi):
    """x^2 - 2 cos(2 pi x): many local minima."""
    x2 = iv.pow_int(lo[0], hi[0], 2)
    c = iv.cos(*iv.mul(2 * np.pi, 2 * np.pi, lo[0], hi[0]))
    return iv.sub(*x2, *iv.mul(2.0, 2.0, *c))


def rastrigin_1d_points(x):
    return x**2 - 2 * np.cos(2 * np.pi * x)


def wave_2d(iv, lo, hi):
    """sin(3x) cos(2y) + 0.1 x^2: a grid of local minima."""
    s = iv.sin(*iv.mul(3.0, 3.0, lo[0], hi[0]))
    c = iv.cos(*iv.mul(2.0, 2.0, lo[1], hi[1]))
    return iv.add(*iv.mul(*s, *c), *iv.mul(0.1, 0.1, *iv.pow_int(lo[0], hi[0], 2)))


def wave_2d_points(x, y):
    return np.sin(3 * x) * np.cos(2 * y) + 0.1 * x**2


def vessel_rate(iv, lo, hi):
    """u cos(psi) - v sin(psi), the vessel's x rate (paper Remark 4.1)."""
    a = iv.mul(lo[0], hi[0], *iv.cos(lo[2], hi[2]))
    b = iv.mul(lo[1], hi[1], *iv.sin(lo[2], hi[2]))
    return iv.sub(*a, *b)


def vessel_rate_points(u, v, psi):
    return u * np.cos(psi) - v * np.sin(psi)


def grid_min(points, lo, hi, n=GRID):
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi, strict=True)]
    return float(points(*np.meshgrid(*axes, indexing="ij")).min())


CASES = [
    pytest.param(rastrigin_1d, rastrigin_1d_points, 1, 5.0, id="rastrigin-1d"),
    pytest.param(wave_2d, wave_2d_points, 2, 3.0, id="sin(3x)cos(2y)+0.1x^2"),
]


@pytest.mark.parametrize(("fn", "points", "d", "reach"), CASES)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_the_bound_is_never_above_the_minimum_and_is_close_to_it(fn, points, d, reach, data):
    ends = [
        sorted(data.draw(st.tuples(st.floats(-reach, reach), st.floats(-reach, reach))))
        for _ in range(d)
    ]
    lo, hi = [e[0] for e in ends], [e[1] for e in ends]
    result = branch_and_bound(fn, lo, hi, **LOCAL, max_leaves=256)
    n = GRID if d == 1 else 301
    brute = grid_min(points, lo, hi, n)
    assert result.lower <= brute
    assert result.lower <= result.upper
    # the incumbent is a value attained: not below the true minimum, which the
    # grid approaches from above to within its resolution
    assert result.upper >= brute - 1e-2
    assert brute - result.lower <= 5e-2


def test_the_gap_closes_on_a_one_dimensional_multimodal_function():
    result = branch_and_bound(rastrigin_1d, [-4.3], [3.7], **LOCAL, atol=1e-8, rtol=0.0)
    x = np.linspace(-4.3, 3.7, 400_001)
    brute = rastrigin_1d_points(x).min()
    assert result.lower <= brute
    assert result.upper - result.lower <= 1e-6
    assert abs(result.lower - brute) <= 1e-6


def test_minimize_and_maximize_are_batched():
    rng = np.random.default_rng(8)
    n = 20
    centre = rng.uniform(-3, 3, (n, 3))
    half = rng.uniform(0, 1.5, (n, 3))
    lo, hi = centre - half, centre + half
    z_lo, z_hi = [lo[:, j] for j in range(3)], [hi[:, j] for j in range(3)]
    low = IV.minimize(vessel_rate, z_lo, z_hi)
    high = IV.maximize(vessel_rate, z_lo, z_hi)
    assert low.shape == high.shape == (n,)
    for k in range(n):
        vals = vessel_rate_points(
            *np.meshgrid(*[np.linspace(lo[k, j], hi[k, j], 41) for j in range(3)], indexing="ij")
        )
        assert low[k] <= vals.min() and vals.max() <= high[k]
        spread = vals.max() - vals.min()
        assert vals.min() - low[k] <= 0.05 * spread and high[k] - vals.max() <= 0.05 * spread


def test_closures_over_batch_arrays_broadcast_against_leaves():
    shift = np.array([0.0, 1.0, -2.0])

    def shifted(iv, lo, hi):
        return iv.pow_int(lo[0] - shift, hi[0] - shift, 2)

    low = IV.minimize(shifted, [np.full(3, -5.0)], [np.full(3, 5.0)])
    np.testing.assert_allclose(low, 0.0, atol=1e-8)
    assert np.all(low <= 0.0)


def test_a_scalar_box_takes_the_batch_shape_of_the_closure():
    shift = np.array([0.0, 1.0, -2.0])

    def shifted(iv, lo, hi):
        return iv.pow_int(lo[0] - shift, hi[0] - shift, 2)

    low = IV.minimize(shifted, [0.5], [3.0])
    assert low.shape == (3,)
    np.testing.assert_allclose(low, [0.25, 0.0, 6.25], atol=1e-8)
    assert np.all(low <= [0.25, 0.0, 6.25])


def test_numpy_ops_expose_minimize_and_maximize():
    iv = NumpyOps()
    assert iv.minimize(rastrigin_1d, [-1.0], [1.0]) <= -2.0
    assert iv.maximize(rastrigin_1d, [-1.0], [1.0]) >= rastrigin_1d_points(0.5)


def test_casadi_ops_cannot_branch_and_bound():
    with pytest.raises(GenerationError, match="not compilable"):
        CasadiOps().minimize(rastrigin_1d, [-1.0], [1.0])


def test_the_casadi_local_search_supplies_a_good_incumbent():
    def shifted(iv, lo, hi):
        return iv.pow_int(lo[0] - 1.0, hi[0] - 1.0, 2)

    with_local = branch_and_bound(shifted, [-5.0], [5.0], iv=IV, tracer=CasadiOps, max_leaves=2)
    without = branch_and_bound(shifted, [-5.0], [5.0], iv=IV, max_leaves=2)
    assert with_local.upper <= 1e-6 < 1.0 <= without.upper
    assert with_local.lower <= 0.0 and without.lower <= 0.0


def test_the_casadi_incumbent_is_a_box_constrained_optimisation():
    # u cos(psi) - v sin(psi) on u in [1, 2], v in [1, 2], psi in [0, 0.1]: the
    # gradient points out of the box at every point, so an unconstrained descent
    # would leave it; the projected steps stop on its corner (1, 2, 0.1).
    lo, hi = np.array([[1.0, 1.0, 0.0]]), np.array([[2.0, 2.0, 0.1]])
    reached = _casadi_refine(vessel_rate, CasadiOps, 0.5 * (lo + hi), lo, hi, GRADIENT_STEPS)
    assert np.all((lo <= reached) & (reached <= hi))
    np.testing.assert_allclose(reached, [[1.0, 2.0, 0.1]], atol=1e-5)


def test_the_bound_returned_is_the_certified_one_not_the_incumbent():
    # a leaf budget too small to close the gap: the incumbent (a value attained,
    # found by the local search at the minimiser) is above the true minimum,
    # and the interval lower bound returned is below it.
    lo, hi = [-1.0, -1.0, -3.0], [2.0, 0.5, 3.0]
    result = branch_and_bound(vessel_rate, lo, hi, **LOCAL, max_leaves=8)
    axes = [np.linspace(a, b, 121) for a, b in zip(lo, hi, strict=True)]
    brute = float(vessel_rate_points(*np.meshgrid(*axes, indexing="ij")).min())
    assert result.lower < brute - 1e-3 and result.upper >= brute - 1e-3
    assert IV.minimize(vessel_rate, lo, hi, max_leaves=8) == result.lower
    assert (
        IV.maximize(vessel_rate, lo, hi, max_leaves=8)
        == -branch_and_bound(
            lambda iv, a, b: tuple(-e for e in reversed(vessel_rate(iv, a, b))),
            lo,
            hi,
            **LOCAL,
            max_leaves=8,
        ).lower
    )


def kinked_min(iv, lo, hi):
    """min(sqrt|x| + x^2 k, |k| + x): sqrt at 0 gives CasADi a NaN gradient (0 * inf)."""
    k, x = (lo[0], hi[0]), (lo[1], hi[1])
    first = iv.add(*iv.sqrt(*iv.abs(*x)), *iv.mul(*iv.pow_int(*x, 2), *k))
    return iv.min2(*first, *iv.add(*iv.abs(*k), *x))


def kinked_min_points(k, x):
    return np.minimum(np.sqrt(np.abs(x)) + x**2 * k, np.abs(k) + x)


@pytest.mark.parametrize("local", [True, False], ids=["casadi-incumbent", "no-incumbent"])
def test_a_nan_gradient_at_a_kink_never_loses_the_optimum(local):
    top = IV.maximize(kinked_min, [-1.0, -1.0], [1.0, 1.0], local=local)
    bottom = IV.minimize(kinked_min, [-1.0, -1.0], [1.0, 1.0], local=local)
    assert np.isfinite(top) and np.isfinite(bottom)
    assert top >= -grid_min(lambda k, x: -kinked_min_points(k, x), [-1, -1], [1, 1], 401)
    assert bottom <= grid_min(kinked_min_points, [-1, -1], [1, 1], 401)


def test_a_zero_width_dimension_keeps_a_finite_certified_bound():
    box_lo, box_hi = [-1.0, 0.0], [1.0, 0.0]
    bottom = IV.minimize(kinked_min, box_lo, box_hi)
    assert np.isfinite(bottom)
    assert bottom <= kinked_min_points(np.linspace(-1, 1, 201), 0.0).min()


def where(condition, a, b):
    """``np.where``, or CasADi's ``if_else`` on the symbols the optimiser traces with."""
    if isinstance(condition, ca.SX):
        return ca.if_else(condition, a, b)
    return np.where(condition, a, b)


def nan_where_negative(iv, lo, hi):
    """x, but its interval extension is NaN on every leaf reaching below 0."""
    bad = lo[0] < 0
    return where(bad, np.nan, lo[0]), where(bad, np.nan, hi[0])


def test_a_leaf_with_a_nan_lower_bound_is_never_pruned():
    assert IV.minimize(nan_where_negative, [-1.0], [1.0]) == -np.inf


def everywhere_infinite(iv, lo, hi):
    return np.full(lo[0].shape, np.inf), np.full(lo[0].shape, np.inf)


def everywhere_minus_infinite(iv, lo, hi):
    return np.full(lo[0].shape, -np.inf), np.full(lo[0].shape, -np.inf)


@pytest.mark.parametrize(
    ("optimum", "fn"),
    [
        pytest.param(minimize, everywhere_infinite, id="minimize"),
        pytest.param(maximize, everywhere_minus_infinite, id="maximize"),
    ],
)
def test_no_certified_bound_is_a_bounding_error_naming_the_objective(optimum, fn):
    with pytest.raises(BoundingError, match=fn.__name__):
        optimum(fn, [0.0], [1.0], **LOCAL, max_leaves=8)


def test_a_nan_extension_everywhere_gives_the_sound_infinite_bound():
    assert IV.minimize(nan_where_negative, [-2.0], [-1.0], max_leaves=8) == -np.inf
    assert IV.maximize(nan_where_negative, [-2.0], [-1.0], max_leaves=8) == np.inf
