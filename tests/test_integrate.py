"""Specification of the integrators (runtime/integrate.py): two embedded pairs.

- each tableau is consistent, its weights exact on polynomials up to its
  order's degree (the quadrature conditions), its error weights summing to 0;
- the local error per component is |e5|, or Hairer's combination (at most
  |e5|) for the 8(5,3) pair;
- at the default tolerances a smooth problem takes few evaluations and
  the reported margin encloses the exact solution;
- a model with tables integrates with the 5(4) pair, one without with 8(5,3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cdci_gen.runtime import integrate as rk

PAIRS = {"8(5,3)": (rk.DORMAND_PRINCE_853, 8), "5(4)": (rk.DORMAND_PRINCE_54, 5)}


@pytest.mark.parametrize("tableau", [t for t, _ in PAIRS.values()], ids=list(PAIRS))
def test_the_tableau_is_consistent(tableau):
    assert len(tableau.A) == tableau.stages == len(tableau.B)
    assert len(tableau.E) == tableau.stages + 1
    assert tableau.E3 is None or len(tableau.E3) == tableau.stages + 1
    assert all(len(row) == s for s, row in enumerate(tableau.A))
    assert math.fsum(tableau.B) == pytest.approx(1.0, abs=1e-15)
    # the embedded solutions are consistent too: the error weights sum to 0
    assert math.fsum(tableau.E) == pytest.approx(0.0, abs=1e-14)
    assert math.fsum(tableau.E3 or ()) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize(
    ("tableau", "degree"),
    [(t, d) for t, order in PAIRS.values() for d in range(order)],
    ids=[f"{name}-degree-{d}" for name, (_, order) in PAIRS.items() for d in range(order)],
)
def test_the_weights_integrate_polynomials_of_the_order_exactly(tableau, degree):
    # the quadrature conditions of order p: sum_s B_s c_s**j = 1 / (j + 1), j < p,
    # with the nodes c_s = sum_r A_sr
    nodes = [math.fsum(row) for row in tableau.A]
    total = math.fsum(b * c**degree for b, c in zip(tableau.B, nodes, strict=True))
    assert total == pytest.approx(1 / (degree + 1), rel=1e-14)


@given(
    st.lists(st.floats(-1e6, 1e6), min_size=13, max_size=13),
    st.floats(1e-6, 10.0),
)
def test_the_local_error_is_at_most_the_fifth_order_estimate(stages, h):
    k = np.array(stages, dtype=float).reshape(-1, 1)
    err = rk.local_error(rk.DORMAND_PRINCE_853, h, k)
    e5 = abs(h * rk._combine(rk.DORMAND_PRINCE_853.E, k))
    assert np.all(err >= 0.0)
    assert np.all(err <= e5 * (1 + 1e-15))


def test_the_plain_estimate_is_the_absolute_difference_of_the_pair():
    k = np.arange(7.0 * 2).reshape(7, 2)
    expected = np.abs(0.1 * rk._combine(rk.DORMAND_PRINCE_54.E, k))
    assert rk.local_error(rk.DORMAND_PRINCE_54, 0.1, k).tolist() == expected.tolist()


@pytest.mark.parametrize("tableau", [t for t, _ in PAIRS.values()], ids=list(PAIRS))
def test_equal_stages_have_no_local_error(tableau):
    k = np.zeros((tableau.stages + 1, 3))
    assert rk.local_error(tableau, 0.1, k).tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    ("tableau", "most_evaluations"),
    [(rk.DORMAND_PRINCE_853, 80), (rk.DORMAND_PRINCE_54, 280)],  # 74 and 266
    ids=list(PAIRS),
)
def test_a_smooth_problem_takes_few_evaluations_and_its_margin_encloses_the_truth(
    tableau, most_evaluations
):
    # y' = -y, y(0) = 1 over 1 s
    y, margin, stats = rk.integrate(lambda z: -z, 0.0, 1.0, np.array([1.0]), tableau=tableau)
    exact = math.exp(-1.0)
    assert abs(y[0] - exact) <= margin[0] + 4 * np.spacing(exact)
    assert y[0] == pytest.approx(exact, rel=1e-11)
    assert stats.rejected == 0
    assert stats.evaluations <= most_evaluations


@pytest.mark.parametrize(
    ("tables", "tableau"),
    [({"r": ((0.0, 1.0), (0.0, 1.0))}, rk.DORMAND_PRINCE_54), ({}, rk.DORMAND_PRINCE_853)],
    ids=["tables-kink-the-dynamics", "smooth"],
)
def test_a_model_with_tables_integrates_with_the_low_order_pair(tables, tableau):
    assert rk.tableau_for(tables) is tableau


def test_only_the_eighth_order_method_has_a_recovery_pair():
    assert rk.recovery_for(rk.DORMAND_PRINCE_853) is rk.DORMAND_PRINCE_54
    assert rk.recovery_for(rk.DORMAND_PRINCE_54) is None


def _kinks(y):
    # x' = 1, z' = |sin(20 x)|: a kink of z's rate wherever x crosses a multiple
    # of pi/20 (six in a second), the step cut at each
    return np.array([1.0, abs(math.sin(20.0 * y[0]))])


def test_after_a_rejected_step_the_recovery_pair_takes_the_steps_for_fewer_evaluations():
    # z(1) = integral of |sin(20 t)| over [0, 1]: 6 full arches of 2/20 each plus
    # the part of the seventh arch up to t = 1
    arches = math.floor(20.0 / math.pi)
    exact = (arches * 2.0 + (1.0 - math.cos(20.0 - arches * math.pi))) / 20.0
    runs = {
        label: rk.integrate(_kinks, 0.0, 1.0, np.zeros(2), recovery=recovery)
        for label, recovery in (("alone", None), ("recovery", rk.DORMAND_PRINCE_54))
    }
    for y, margin, _ in runs.values():
        assert abs(y[1] - exact) <= margin[1]
    alone, recovered = runs["alone"][2], runs["recovery"][2]
    assert alone.rejected > 0
    assert recovered.evaluations < 0.8 * alone.evaluations


def test_the_first_crossing_is_landed_on_from_the_start_sliver_to_the_end_sliver():
    x = np.array([0.0, 1.0, 2.0])
    # a breakpoint 1e-6 of the way in: not where the step starts, landed on
    assert rk.first_crossing(x, 1.0 - 1e-6, 2.0 - 1e-6) == pytest.approx(1e-6)
    assert 1e-6 < rk.LANDING
    # within STARTED of the start: where the step starts; the next one is first
    assert rk.first_crossing(x, 1.0 - 1e-12, 3.0) == pytest.approx(0.5, abs=1e-11)
    # in the last LANDING sliver: the step ends on it
    assert rk.first_crossing(x, 0.5, 1.0 + 1e-6) == 1.0
    # backwards, and none crossed
    assert rk.first_crossing(x, 1.5, 0.5) == pytest.approx(0.5)
    assert rk.first_crossing(x, 0.2, 0.8) == 1.0


def test_a_step_across_a_known_kink_that_passes_the_error_control_lands_on_it():
    # _kinks' z rate kinks where x crosses a multiple of pi/20; told where, the
    # integrator lands on each step that passed the error control across one
    # (a landed step's kink is then a sliver before its end), and the margin holds
    arches = math.floor(20.0 / math.pi)
    exact = (arches * 2.0 + (1.0 - math.cos(20.0 - arches * math.pi))) / 20.0
    kinks = np.arange(0, arches + 1) * math.pi / 20.0

    def crossing(y, y_new):
        return rk.first_crossing(kinks, float(y[0]), float(y_new[0]))

    blind = rk.integrate(_kinks, 0.0, 1.0, np.zeros(2), tableau=rk.DORMAND_PRINCE_54)
    landed = rk.integrate(_kinks, 0.0, 1.0, np.zeros(2), tableau=rk.DORMAND_PRINCE_54,
                          crossing=crossing)
    for y, margin, _ in (blind, landed):
        assert abs(y[1] - exact) <= margin[1]
    assert landed[2].rejected > blind[2].rejected  # the landings are retries


def test_landing_on_kinks_of_one_sign_keeps_the_error_inside_the_margin():
    # x' = 3, z' = r(x), r piecewise linear through 0.1 x^2 at every 0.01 (a convex
    # table: every breakpoint's kink of one sign, so the errors the kinks leave add up);
    # told the breakpoints, the integrator lands on each. A kink left a sliver s
    # before a 5(4) step's end errs by about s * b6 * (slope jump) * h^2 and the
    # pair's estimate sees 0.13 of it (0.014 of a kink s after its start): the
    # landing must leave the margin, a tolerance per step, above the error
    # (bench/bench_points.py measures the railway's truth against it)
    v, gap = 3.0, 0.01
    xs = np.arange(-gap, 0.5, gap)
    ys = 0.1 * xs**2

    def rhs(y):
        return np.array([v, float(np.interp(y[0], xs, ys))])

    def crossing(y, y_new):
        return rk.first_crossing(xs, float(y[0]), float(y_new[0]))

    for t1 in (0.05, 0.2):
        y, margin, _ = rk.integrate(rhs, 0.0, t1, np.zeros(2), tableau=rk.DORMAND_PRINCE_54,
                                    crossing=crossing)
        ends = np.concatenate([[0.0], xs[(xs > 0) & (xs < v * t1)], [v * t1]])
        values = np.interp(ends, xs, ys)
        exact = float(np.sum((values[1:] + values[:-1]) / 2 * np.diff(ends))) / v
        assert abs(y[1] - exact) <= margin[1]
