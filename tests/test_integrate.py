"""Specification of the integrator (runtime/integrate.py): Dormand-Prince 8(5,3).

- the tableau is DOP853's: consistent, its weights exact on polynomials of
  degree 7 (the quadrature conditions of order 8);
- the local error per component is Hairer's combination, at most |e5|;
- at the default tolerances a smooth problem takes few evaluations and
  the reported margin encloses the exact solution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cdci_gen.runtime import integrate as rk


def _weights_sum(weights: tuple[float, ...]) -> float:
    return math.fsum(weights)


def test_the_tableau_is_consistent():
    assert len(rk.A) == rk.STAGES == len(rk.B)
    assert len(rk.E5) == len(rk.E3) == rk.STAGES + 1
    assert all(len(row) == s for s, row in enumerate(rk.A))
    assert _weights_sum(rk.B) == pytest.approx(1.0, abs=1e-15)
    # the embedded solutions are consistent too: the error weights sum to 0
    assert _weights_sum(rk.E5) == pytest.approx(0.0, abs=1e-14)
    assert _weights_sum(rk.E3) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("degree", range(8))
def test_the_weights_integrate_polynomials_of_degree_7_exactly(degree):
    # the quadrature conditions of order 8: sum_s B_s c_s**j = 1 / (j + 1), j <= 7,
    # with the nodes c_s = sum_r A_sr
    nodes = [math.fsum(row) for row in rk.A]
    total = math.fsum(b * c**degree for b, c in zip(rk.B, nodes, strict=True))
    assert total == pytest.approx(1 / (degree + 1), rel=1e-14)


@given(
    st.lists(st.floats(-1e6, 1e6), min_size=rk.STAGES + 1, max_size=rk.STAGES + 1),
    st.floats(1e-6, 10.0),
)
def test_the_local_error_is_at_most_the_fifth_order_estimate(stages, h):
    k = np.array(stages, dtype=float).reshape(-1, 1)
    err = rk.local_error(h, k)
    e5 = abs(h * rk._combine(rk.E5, k))
    assert np.all(err >= 0.0)
    assert np.all(err <= e5 * (1 + 1e-15))


def test_equal_stages_have_no_local_error():
    k = np.zeros((rk.STAGES + 1, 3))
    assert rk.local_error(0.1, k).tolist() == [0.0, 0.0, 0.0]


def test_a_smooth_problem_takes_few_evaluations_and_its_margin_encloses_the_truth():
    # y' = -y, y(0) = 1 over 1 s
    y, margin, stats = rk.dop853(lambda z: -z, 0.0, 1.0, np.array([1.0]))
    exact = math.exp(-1.0)
    assert abs(y[0] - exact) <= margin[0] + 4 * np.spacing(exact)
    assert y[0] == pytest.approx(exact, rel=1e-11)  # off by 2e-13, the margin 1.3e-11
    assert stats.rejected == 0
    assert stats.evaluations <= 80  # 74; Dormand-Prince 5(4) took 266
