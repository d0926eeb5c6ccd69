"""Specification of piecewise-linear tables (cdci_gen.runtime.tables)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.errors import TableError
from cdci_gen.runtime.tables import BLOCK, Table

EXACT_TOL = 1e-12
LONG_TRACK = 10**6


def brute_range(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """The exact range by brute force: ends and every breakpoint inside."""
    inside = y[(x > lo) & (x < hi)]
    ends = np.interp([lo, hi], x, y)
    values = np.concatenate([inside, ends])
    return float(values.min()), float(values.max())


@st.composite
def table_and_intervals(draw):
    n = draw(st.integers(2, 4 * BLOCK + 7))
    if draw(st.booleans()):  # a uniform grid (the fast search path)
        x = np.linspace(draw(st.floats(-100, 100)), draw(st.floats(101, 1000)), n)
    else:
        steps = draw(st.lists(st.floats(1e-3, 10.0), min_size=n - 1, max_size=n - 1))
        x = np.concatenate([[draw(st.floats(-100, 100))], np.zeros(n - 1)])
        x[1:] = x[0] + np.cumsum(steps)
        x = np.unique(x)
    y = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=x.size, max_size=x.size)))
    fracs = draw(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=20))
    ends = np.sort(np.array(fracs), axis=1)
    lo = np.clip(x[0] + ends[:, 0] * (x[-1] - x[0]), x[0], x[-1])
    hi = np.clip(x[0] + ends[:, 1] * (x[-1] - x[0]), lo, x[-1])
    on_breakpoints = draw(st.lists(st.integers(0, x.size - 1), min_size=2, max_size=2))
    a, b = sorted(on_breakpoints)
    return x, y, np.append(lo, x[a]), np.append(hi, x[b])


@settings(max_examples=200, deadline=None)
@given(case=table_and_intervals())
def test_range_encloses_and_equals_brute_force(case):
    x, y, lo, hi = case
    rlo, rhi = Table(x, y).range(lo, hi)
    assert rlo.shape == lo.shape
    for k in range(lo.size):
        b_lo, b_hi = brute_range(x, y, lo[k], hi[k])
        scale = 1.0 + np.abs(y).max()
        assert rlo[k] <= b_lo and b_hi <= rhi[k]
        assert b_lo - rlo[k] <= EXACT_TOL * scale and rhi[k] - b_hi <= EXACT_TOL * scale


@settings(max_examples=100, deadline=None)
@given(case=table_and_intervals())
def test_value_is_the_linear_interpolation(case):
    x, y, lo, _ = case
    np.testing.assert_allclose(Table(x, y).value(lo), np.interp(lo, x, y), rtol=0, atol=1e-9)


def test_range_over_runs_of_every_length_matches_a_sliding_window():
    rng = np.random.default_rng(1)
    n = 5 * BLOCK + 3
    x = np.arange(n, dtype=float)
    y = rng.normal(size=n)
    table = Table(x, y)
    i, j = np.triu_indices(n)
    rlo, rhi = table.range(x[i], x[j])
    expected_lo = np.array([y[a : b + 1].min() for a, b in zip(i, j, strict=True)])
    expected_hi = np.array([y[a : b + 1].max() for a, b in zip(i, j, strict=True)])
    np.testing.assert_allclose(rlo, expected_lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rhi, expected_hi, rtol=0, atol=1e-12)
    assert np.all(rlo <= expected_lo) and np.all(rhi >= expected_hi)


def test_query_gives_range_and_end_values():
    table = Table([0.0, 1.0, 2.0], [0.0, 2.0, -2.0])
    rlo, rhi, at_lo, at_hi = table.query(0.5, 1.75)
    assert (at_lo, at_hi) == pytest.approx((1.0, -1.0))
    assert (rlo, rhi) == pytest.approx((-1.0, 2.0), abs=1e-12)


def test_a_long_track_of_a_million_breakpoints():
    rng = np.random.default_rng(2)
    x = np.cumsum(rng.uniform(0.5, 1.5, size=LONG_TRACK))
    y = rng.normal(size=LONG_TRACK)
    table = Table(x, y, name="track")
    lo = rng.uniform(x[0], x[-1], size=2000)
    hi = np.minimum(lo + rng.exponential(5e4, size=lo.size), x[-1])
    rlo, rhi = table.range(lo, hi)
    for k in range(0, lo.size, 100):
        b_lo, b_hi = brute_range(x, y, lo[k], hi[k])
        assert rlo[k] == pytest.approx(b_lo, abs=1e-12) and rlo[k] <= b_lo
        assert rhi[k] == pytest.approx(b_hi, abs=1e-12) and rhi[k] >= b_hi


@pytest.mark.parametrize(
    ("breakpoints", "values", "message"),
    [
        pytest.param([0.0, 1.0], [1.0], "2 breakpoints but 1 values", id="length-mismatch"),
        pytest.param([0.0], [1.0], "at least 2", id="too-short"),
        pytest.param([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], "strictly ascending", id="descending"),
        pytest.param([0.0, 1.0, 1.0], [1.0, 2.0, 3.0], "strictly ascending", id="repeated"),
        pytest.param([0.0, np.inf], [1.0, 2.0], "breakpoint 1", id="infinite-breakpoint"),
        pytest.param([0.0, 1.0], [np.nan, 2.0], "value 0", id="nan-value"),
        pytest.param([[0.0, 1.0]], [[1.0, 2.0]], "1-D", id="not-1d"),
    ],
)
def test_malformed_tables_are_rejected_naming_the_table(breakpoints, values, message):
    with pytest.raises(TableError, match=message) as err:
        Table(breakpoints, values, name="slope")
    assert "'slope'" in str(err.value)


@pytest.mark.parametrize(
    ("lo", "hi"),
    [
        pytest.param(-1.0, 0.5, id="below-first"),
        pytest.param(0.5, 2.5, id="beyond-last"),
        pytest.param(np.nan, 0.5, id="nan"),
    ],
)
def test_a_query_beyond_the_breakpoints_names_table_and_interval(lo, hi):
    table = Table([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], name="slope")
    with pytest.raises(TableError, match=r"'slope' queried on \[") as err:
        table.range(np.array([0.1, lo]), np.array([0.2, hi]))
    assert repr(float(hi)) in str(err.value)
    with pytest.raises(TableError, match="'slope'"):
        table.value(hi if hi > 2 else lo)


def test_an_empty_interval_is_an_error():
    with pytest.raises(TableError, match="empty"):
        Table([0.0, 1.0], [0.0, 1.0]).range(0.8, 0.2)


@settings(max_examples=100, deadline=None)
@given(case=table_and_intervals())
def test_end_value_enclosures_hold_the_exact_interpolant(case):
    x, y, lo, hi = case
    values = Table(x, y).query_enclosed(lo, hi)
    for k in range(lo.size):
        for at, (encl_lo, encl_hi) in (
            (lo[k], (values[4], values[5])),
            (hi[k], (values[6], values[7])),
        ):
            seg = min(max(int(np.searchsorted(x, at, side="right")) - 1, 0), x.size - 2)
            x0, x1, y0, y1 = (Fraction(float(v)) for v in (x[seg], x[seg + 1], y[seg], y[seg + 1]))
            exact = y0 + (y1 - y0) * (Fraction(float(at)) - x0) / (x1 - x0)
            assert Fraction(float(encl_lo[k])) <= exact <= Fraction(float(encl_hi[k]))
