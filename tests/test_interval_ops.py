"""Specification of the interval kernels (cdci_gen.runtime.interval_ops).

For every operation and both backends: the result encloses f at random
points of random intervals (soundness), and its ends are the exact range up
to rounding (exactness, against a reference built from the candidate points
where a range's ends can be attained: the interval ends, critical points,
corners). Undefined cases raise in numpy and give NaN in CasADi.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.errors import BoundingError
from cdci_gen.runtime.interval_ops import CasadiOps, NumpyOps

EXACT_TOL = 1e-12
N_POINTS = 7

finite = st.floats(allow_nan=False, allow_infinity=False)


def interval(lo: float, hi: float):
    """Strategy: an interval [a, b] with lo <= a <= b <= hi."""
    return st.tuples(st.floats(lo, hi, allow_nan=False), st.floats(lo, hi, allow_nan=False)).map(
        sorted
    )


def nonzero_interval(mag_lo: float, mag_hi: float):
    """Strategy: an interval of one sign with mag_lo <= |x| <= mag_hi."""
    return st.tuples(interval(mag_lo, mag_hi), st.booleans()).map(
        lambda t: t[0] if t[1] else [-t[0][1], -t[0][0]]
    )


def tan_branch_interval():
    """Strategy: an interval inside one branch of tan, away from its poles."""
    return st.tuples(st.integers(-5, 5), interval(-1.5, 1.5)).map(
        lambda t: [t[0] * math.pi + t[1][0], t[0] * math.pi + t[1][1]]
    )


def crit(period: float, phase: float):
    """Critical points phase + k*period inside [lo, hi]."""

    def inside(lo: float, hi: float) -> list[float]:
        k = np.arange(math.ceil((lo - phase) / period) - 1, math.floor((hi - phase) / period) + 2)
        pts = phase + k * period
        return list(pts[(pts >= lo) & (pts <= hi)])

    return inside


def no_crit(lo: float, hi: float) -> list[float]:
    return []


def zero_crit(lo: float, hi: float) -> list[float]:
    return [0.0] if lo < 0 < hi else []


# name, point function, argument strategy, critical points of the range's ends
UNARY = [
    pytest.param("sqrt", np.sqrt, interval(0, 1e4), no_crit, id="sqrt"),
    pytest.param("exp", np.exp, interval(-50, 50), no_crit, id="exp"),
    pytest.param("log", np.log, interval(1e-6, 1e6), no_crit, id="log"),
    pytest.param("sin", np.sin, interval(-20, 20), crit(math.pi, math.pi / 2), id="sin"),
    pytest.param("cos", np.cos, interval(-20, 20), crit(math.pi, 0.0), id="cos"),
    pytest.param("tan", np.tan, tan_branch_interval(), no_crit, id="tan"),
    pytest.param("atan", np.arctan, interval(-1e3, 1e3), no_crit, id="atan"),
    pytest.param("asin", np.arcsin, interval(-1, 1), no_crit, id="asin"),
    pytest.param("acos", np.arccos, interval(-1, 1), no_crit, id="acos"),
    pytest.param("abs", np.abs, interval(-10, 10), zero_crit, id="abs"),
    pytest.param("neg", np.negative, interval(-10, 10), no_crit, id="neg"),
]

BINARY = [
    pytest.param("add", np.add, interval(-1e3, 1e3), interval(-1e3, 1e3), id="add"),
    pytest.param("sub", np.subtract, interval(-1e3, 1e3), interval(-1e3, 1e3), id="sub"),
    pytest.param("mul", np.multiply, interval(-1e3, 1e3), interval(-1e3, 1e3), id="mul"),
    pytest.param("div", np.divide, interval(-1e2, 1e2), nonzero_interval(1e-2, 1e2), id="div"),
    pytest.param("min2", np.minimum, interval(-10, 10), interval(-10, 10), id="min2"),
    pytest.param("max2", np.maximum, interval(-10, 10), interval(-10, 10), id="max2"),
]

POWERS = [
    pytest.param("pow_int", 2, interval(-10, 10), id="x^2"),
    pytest.param("pow_int", 3, interval(-10, 10), id="x^3"),
    pytest.param("pow_int", 4, interval(-10, 10), id="x^4"),
    pytest.param("pow_int", -1, nonzero_interval(1e-2, 10), id="x^-1"),
    pytest.param("pow_int", -2, nonzero_interval(1e-2, 10), id="x^-2"),
    pytest.param("pow_int", 0, interval(-10, 10), id="x^0"),
    pytest.param("pow_real", 0.5, interval(0, 100), id="x^0.5"),
    pytest.param("pow_real", 1.5, interval(0, 100), id="x^1.5"),
    pytest.param("pow_real", -0.7, interval(1e-3, 100), id="x^-0.7"),
]

fractions = st.lists(st.floats(0, 1), min_size=N_POINTS, max_size=N_POINTS)


@cache
def casadi_unary(name: str, extra: float | None = None) -> ca.Function:
    iv = CasadiOps()
    a, b = ca.SX.sym("al"), ca.SX.sym("ah")
    op = getattr(iv, name)
    lo, hi = op(a, b) if extra is None else op(a, b, extra)
    return ca.Function(name, [a, b], [lo, hi, iv.undefined_flag()])


@cache
def casadi_binary(name: str) -> ca.Function:
    iv = CasadiOps()
    al, ah, bl, bh = (ca.SX.sym(s) for s in ("al", "ah", "bl", "bh"))
    lo, hi = getattr(iv, name)(al, ah, bl, bh)
    return ca.Function(name, [al, ah, bl, bh], [lo, hi, iv.undefined_flag()])


def run_unary(backend: str, name: str, x: list[float], extra: float | None = None):
    if backend == "numpy":
        op = getattr(NumpyOps(), name)
        lo, hi = op(x[0], x[1]) if extra is None else op(x[0], x[1], extra)
        return float(lo), float(hi)
    lo, hi, _ = casadi_unary(name, extra)(x[0], x[1])
    return float(lo), float(hi)


def run_binary(backend: str, name: str, a: list[float], b: list[float]):
    if backend == "numpy":
        lo, hi = getattr(NumpyOps(), name)(a[0], a[1], b[0], b[1])
        return float(lo), float(hi)
    lo, hi, _ = casadi_binary(name)(a[0], a[1], b[0], b[1])
    return float(lo), float(hi)


def inside(x: list[float], t: np.ndarray) -> np.ndarray:
    """Points of the interval x at fractions t (clipped: x0 + t (x1 - x0) may round out)."""
    return np.clip(x[0] + t * (x[1] - x[0]), x[0], x[1])


def assert_encloses(lo: float, hi: float, values: np.ndarray) -> None:
    assert lo <= values.min() and values.max() <= hi, (lo, hi, values.min(), values.max())


def assert_exact(lo: float, hi: float, ref_lo: float, ref_hi: float) -> None:
    scale = 1.0 + max(abs(ref_lo), abs(ref_hi))
    assert abs(lo - ref_lo) <= EXACT_TOL * scale, (lo, ref_lo)
    assert abs(hi - ref_hi) <= EXACT_TOL * scale, (hi, ref_hi)


BACKENDS = [pytest.param("numpy", id="numpy"), pytest.param("casadi", id="casadi")]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("name", "fn", "arg", "critical"), UNARY)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_unary_encloses_points_and_is_exact(backend, name, fn, arg, critical, data):
    x = data.draw(arg)
    t = np.array(data.draw(fractions))
    lo, hi = run_unary(backend, name, x)
    assert_encloses(lo, hi, fn(inside(x, t)))
    candidates = np.array([x[0], x[1], *critical(x[0], x[1])])
    values = fn(candidates)
    assert_encloses(lo, hi, values)
    assert_exact(lo, hi, values.min(), values.max())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("name", "fn", "arg_a", "arg_b"), BINARY)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_binary_encloses_points_and_is_exact(backend, name, fn, arg_a, arg_b, data):
    a, b = data.draw(arg_a), data.draw(arg_b)
    s, t = np.array(data.draw(fractions)), np.array(data.draw(fractions))
    lo, hi = run_binary(backend, name, a, b)
    assert_encloses(lo, hi, fn(inside(a, s), inside(b, t)))
    corners = fn(np.array([a[0], a[0], a[1], a[1]]), np.array([b[0], b[1], b[0], b[1]]))
    assert_encloses(lo, hi, corners)
    assert_exact(lo, hi, corners.min(), corners.max())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("name", "exponent", "arg"), POWERS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_powers_enclose_points_and_are_exact(backend, name, exponent, arg, data):
    x = data.draw(arg)
    t = np.array(data.draw(fractions))
    lo, hi = run_unary(backend, name, x, exponent)
    assert_encloses(lo, hi, np.power(inside(x, t), float(exponent)))
    candidates = np.array([x[0], x[1], *zero_crit(x[0], x[1])])
    values = np.power(candidates, float(exponent))
    assert_exact(lo, hi, values.min(), values.max())


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=60, deadline=None)
@given(a=interval(-10, 10), b=interval(-10, 10))
def test_hull_is_the_smallest_interval_holding_both(backend, a, b):
    if backend == "numpy":
        lo, hi = NumpyOps().hull(a[0], a[1], b[0], b[1])
    else:
        lo, hi, _ = casadi_binary("hull")(a[0], a[1], b[0], b[1])
    assert (float(lo), float(hi)) == (min(a[0], b[0]), max(a[1], b[1]))


@pytest.mark.parametrize(
    ("name", "args"),
    [
        pytest.param("add", (0.1, 0.1, 0.2, 0.2), id="add"),
        pytest.param("mul", (0.1, 0.1, 3.0, 3.0), id="mul"),
        pytest.param("div", (1.0, 1.0, 3.0, 3.0), id="div"),
        pytest.param("sin", (1.0, 1.0), id="sin"),
        pytest.param("exp", (1.0, 1.0), id="exp"),
    ],
)
def test_rounded_results_are_widened_outward(name, args):
    lo, hi = getattr(NumpyOps(), name)(*args)
    assert lo < hi


def test_numpy_ops_are_vectorised_over_any_batch_shape():
    rng = np.random.default_rng(0)
    a = np.sort(rng.uniform(-5, 5, size=(2, 3, 4, 2)), axis=-1)
    lo, hi = NumpyOps().sin(a[..., 0], a[..., 1])
    assert lo.shape == hi.shape == (2, 3, 4)
    for k in np.ndindex(2, 3, 4):
        one = NumpyOps().sin(float(a[k][0]), float(a[k][1]))
        assert (lo[k], hi[k]) == (float(one[0]), float(one[1]))


def test_mul_of_zero_by_an_infinite_end_is_zero():
    lo, hi = NumpyOps().mul(0.0, 0.0, -np.inf, np.inf)
    assert lo <= 0.0 <= hi and np.isfinite(lo) and np.isfinite(hi)


def test_mul_keeps_an_undefined_end_undefined():
    # only 0 * inf counts as 0: a NaN end (an undefined value) must not become a bound
    lo, hi = NumpyOps().mul(np.nan, 1.0, 0.5, 2.0)
    assert np.isnan(lo) or np.isnan(hi)


UNDEFINED = [
    pytest.param("sqrt", (-1.0, 4.0), None, id="sqrt-below-0"),
    pytest.param("log", (-1.0, 4.0), None, id="log-below-0"),
    pytest.param("tan", (1.0, 2.0), None, id="tan-across-pi/2"),
    pytest.param("tan", (-4.0, 3.0), None, id="tan-wider-than-pi"),
    pytest.param("asin", (1.5, 2.0), None, id="asin-beyond-1"),
    pytest.param("acos", (-3.0, -2.0), None, id="acos-below-minus-1"),
    pytest.param("asin", (0.5, 2.0), None, id="asin-partly-beyond-1"),
    pytest.param("acos", (-3.0, 0.5), None, id="acos-partly-below-minus-1"),
    pytest.param("pow_real", (-1.0, 1.0), 0.5, id="pow_real-below-0"),
    pytest.param("pow_int", (-1.0, 1.0), -2, id="pow_int-negative-across-0"),
]


@pytest.mark.parametrize(("name", "x", "extra"), UNDEFINED)
def test_numpy_raises_naming_function_and_interval(name, x, extra):
    op = getattr(NumpyOps(), name)
    with pytest.raises(BoundingError) as err:
        op(*x) if extra is None else op(*x, extra)
    expected = "division" if name == "pow_int" else "pow" if name == "pow_real" else name
    assert expected in str(err.value)


@pytest.mark.parametrize(("name", "x", "extra"), UNDEFINED)
def test_casadi_yields_nan_and_raises_its_flag(name, x, extra):
    lo, hi, flag = casadi_unary(name, extra)(*x)
    assert np.isnan(float(lo)) and np.isnan(float(hi)) and float(flag) == 1.0


def test_division_by_an_interval_holding_zero_raises_in_numpy_nan_in_casadi():
    with pytest.raises(BoundingError, match="division"):
        NumpyOps().div(1.0, 2.0, -1.0, 1.0)
    lo, hi, flag = casadi_binary("div")(1.0, 2.0, 0.0, 1.0)
    assert np.isnan(float(lo)) and float(flag) == 1.0


def test_numpy_error_names_the_first_offending_interval_of_a_batch():
    with pytest.raises(BoundingError, match=r"\[-2\.0, 3\.0\]"):
        NumpyOps().sqrt(np.array([1.0, -2.0]), np.array([2.0, 3.0]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_clipped_asin_acos_of_derived_inverses_clip_to_minus_one_one(backend):
    lo, hi = run_unary(backend, "asin_clipped", [0.5, 2.0])
    assert_exact(lo, hi, math.asin(0.5), math.pi / 2)
    lo, hi = run_unary(backend, "acos_clipped", [-3.0, 0.5])
    assert_exact(lo, hi, math.acos(0.5), math.pi)


@pytest.mark.parametrize("name", ["asin_clipped", "acos_clipped"])
def test_the_clipped_asin_acos_still_reject_an_argument_disjoint_from_minus_one_one(name):
    with pytest.raises(BoundingError, match=name.split("_")[0]):
        getattr(NumpyOps(), name)(1.5, 2.0)
    lo, hi, flag = casadi_unary(name)(1.5, 2.0)
    assert np.isnan(float(lo)) and float(flag) == 1.0


HUGE = float(np.finfo(np.float64).max)

OVERFLOW = [
    pytest.param("exp", [729.0, 734.4], None, id="exp"),
    pytest.param("pow_int", [1e200, 2e200], 2, id="square"),
    pytest.param("pow_int", [-2e200, -1e200], 3, id="negative-cube"),
    pytest.param("pow_real", [1e200, 2e200], 2.5, id="real-power"),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("name", "x", "extra"), OVERFLOW)
def test_an_overflowed_end_of_a_finite_value_is_the_largest_float_not_infinity(
    backend, name, x, extra
):
    # The values are finite reals beyond the float range: a lower end of +inf
    # (an upper end of -inf for a negative result) would hold none of them.
    with np.errstate(over="ignore"):
        lo, hi = run_unary(backend, name, x, extra)
    if name == "pow_int" and extra % 2 == 1:
        assert lo == -np.inf and hi == -HUGE
    else:
        assert lo == HUGE and hi == np.inf


def test_log_of_an_interval_starting_at_zero_is_unbounded_below():
    lo, hi = NumpyOps().log(0.0, 1.0)
    assert lo == -np.inf and hi >= 0.0


def test_point_functions_and_constants():
    iv = NumpyOps()
    assert iv.f.atan2(1.0, 1.0) == pytest.approx(math.pi / 4)
    assert iv.pi == math.pi and iv.inf == math.inf
    assert iv.where(True, 1.0, 2.0) == 1.0 and iv.fmin(1.0, 2.0) == 1.0 and iv.fmax(1.0, 2.0) == 2.0
    c = CasadiOps()
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [c.where(x > 0, c.f.sin(x), c.fmax(x, -1.0))])
    assert float(f(1.0)) == pytest.approx(math.sin(1.0)) and float(f(-3.0)) == -1.0


def test_casadi_minimize_is_not_compilable():
    from cdci_gen.errors import GenerationError

    with pytest.raises(GenerationError, match="not compilable"):
        CasadiOps().minimize(None, [0.0], [1.0])


def _widenings(backend: str, kind: str, x: float) -> tuple[float, float]:
    if backend == "numpy":
        b = NumpyOps().backend
        return float(getattr(b, f"down_{kind}")(x)), float(getattr(b, f"up_{kind}")(x))
    b = CasadiOps().backend
    s = ca.SX.sym("x")
    f = ca.Function("f", [s], [getattr(b, f"down_{kind}")(s), getattr(b, f"up_{kind}")(s)])
    lo, hi = f(x)
    return float(lo), float(hi)


@pytest.mark.parametrize("backend", BACKENDS)
@given(x=st.one_of(st.floats(-4.0, 4.0), st.just(math.nan), st.just(5e-324), st.just(0.0)))
@settings(max_examples=40, deadline=None)
def test_the_uncapped_widening_of_a_bounded_function_is_the_capped_one(backend, x):
    # sin, cos, atan, asin, acos skip the overflow cap: on their ranges (and NaN)
    # the widened ends are the capped ones, bit for bit, and still move outward
    lo, hi = _widenings(backend, "bounded", x)
    lo_capped, hi_capped = _widenings(backend, "libm", x)
    assert np.array_equal([lo, hi], [lo_capped, hi_capped], equal_nan=True)
    if not math.isnan(x):
        assert lo < x < hi


NARROW = [
    pytest.param("sin_narrow", mp.sin, id="sin"),
    pytest.param("cos_narrow", mp.cos, id="cos"),
]


def narrow_interval():
    """Strategy: a point up to rounding (a few ulps wide), or a wider interval."""
    return st.tuples(
        st.floats(-1e4, 1e4, allow_nan=False), st.sampled_from([0, 1, 4, 1e3, 1e9, 1e15])
    ).map(lambda t: [t[0], t[0] + t[1] * math.ulp(t[0]) if t[0] else t[1] * 5e-324])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("name", "exact"), NARROW)
@settings(max_examples=150, deadline=None)
@given(x=narrow_interval(), t=fractions)
def test_the_narrow_sine_and_cosine_enclose_the_exact_values(backend, name, exact, x, t):
    # the exact values (mpmath, 40 digits) at the ends and inside: libm's own error counts too
    lo, hi = run_unary(backend, name, x)
    with mp.workdps(40):
        points = [mp.mpf(x[0]), mp.mpf(x[1])] + [mp.mpf(float(p)) for p in inside(x, np.array(t))]
        values = [exact(p) for p in points]
    assert all(mp.mpf(lo) <= v <= mp.mpf(hi) for v in values), (lo, hi)
    assert -1.0 <= lo <= hi <= 1.0


@pytest.mark.parametrize(("name", "wide"), [("sin_narrow", "sin"), ("cos_narrow", "cos")])
def test_the_narrow_kernels_are_as_tight_as_the_interval_ones_on_a_point(name, wide):
    ops = NumpyOps()
    for x in (0.3, -2.0, 1e3, 1e-300):
        narrow, interval_ = getattr(ops, name)(x, x), getattr(ops, wide)(x, x)
        assert narrow[1] - narrow[0] <= 8 * (interval_[1] - interval_[0]) + 1e-320
        casadi_lo, casadi_hi, _ = casadi_unary(name)(x, x)
        assert (float(casadi_lo), float(casadi_hi)) == (float(narrow[0]), float(narrow[1]))


def test_padded_is_the_value_widened_by_its_rounding_bound_or_the_whole_line():
    lo, hi = NumpyOps().padded(np.array([1.0, 2.0, 3.0]), np.array([0.25, np.inf, np.nan]))
    assert lo.tolist() == [0.75, -np.inf, -np.inf] and hi.tolist() == [1.25, np.inf, np.inf]
