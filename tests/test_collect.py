"""Specification of common-factor collection (cdci_gen.analysis.collect) and strategy "collect".

A sum written term by term (CommonRoad's single-track yaw rate) is
rewritten with its common factors taken out and its repeated
subexpressions held whole: an identity (sampled points), each varying
symbol fewer times, within a deterministic cap on the expansion. The
strategy meets the rewritten form's bound with the natural extension of the
expression as given: sound on every box (hypothesis, sampled faces) and
never looser than the ``enclosure`` it precedes.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from generated_helpers import bounds_of, face_values
from hypothesis import given, settings
from hypothesis import strategies as st
from yaw_rate import (
    F_F,
    F_R,
    NOMINAL,
    YAW,
    C_Sf,
    C_Sr,
    I_z,
    U,
    a,
    a_long,
    b,
    beta,
    bound_modules,
    car_boxes,
    delta,
    h,
    m,
    mu,
    psi_dot,
    same_function,
    v,
    yaw_model,
)

from cdci_gen.analysis import budget
from cdci_gen.analysis.collect import collected, held, occurrences

#: The same written out term by term: each state in two terms.
K = mu * m / (I_z * (a + b))
YAW_TERMS = (
    -K * a**2 * C_Sf * F_F * psi_dot / v
    - K * b**2 * C_Sr * F_R * psi_dot / v
    + K * b * C_Sr * F_R * beta
    - K * a * C_Sf * F_F * beta
    + K * a * C_Sf * F_F * delta
)
FRONT = a * C_Sf * F_F * (delta - beta - a * psi_dot / v)
REAR = b * C_Sr * F_R * (beta - b * psi_dot / v)
#: The same, collected by hand: one term per axle.
YAW_BY_AXLE = mu * m / (I_z * (a + b)) * (FRONT + REAR)
VARYING = {v, beta, delta, a_long, a, b, h, m, I_z, mu, C_Sf, C_Sr}
#: The states and the input: their intervals grow along a trajectory.
GROWING = frozenset({v, beta, delta, psi_dot, a_long})


def test_with_every_symbol_alike_the_yaw_rate_collects_to_its_form_by_axle():
    form = collected(YAW, VARYING, budget.Budget())
    assert form == YAW_BY_AXLE
    assert occurrences(form, VARYING) < occurrences(YAW, VARYING) / 2


def test_the_states_are_collected_first_so_the_published_yaw_rate_is_kept():
    # by axle, beta occurs in both terms with opposite, nearly equal coefficients:
    # the natural extension over a growing beta interval then blows up
    assert collected(YAW, VARYING, budget.Budget(), GROWING) is None


def test_a_rate_written_term_by_term_collects_to_one_term_per_state():
    form = collected(YAW_TERMS, VARYING, budget.Budget(), GROWING)
    assert form is not None
    for state in (beta, delta):
        assert occurrences(form, {state}) == 1
    assert occurrences(form, {v}) == occurrences(YAW, {v})
    assert same_function(form, YAW_TERMS, np.random.default_rng(6))


@pytest.mark.parametrize(
    "expr",
    [
        pytest.param(YAW, id="yaw-rate"),
        pytest.param(YAW_TERMS, id="yaw-rate-term-by-term"),
        pytest.param(sp.Piecewise((a * b + a * h, v < 1), (YAW, True)), id="piecewise-by-branch"),
        pytest.param(a * b / v**2 + a * b / v + sp.sin(b + h) * a - sp.sin(b + h) * v, id="powers"),
    ],
)
def test_the_collected_form_is_thesame_function(expr):
    form = collected(expr, VARYING, budget.Budget())
    assert form is not None
    assert same_function(form, expr, np.random.default_rng(5))


def test_a_repeated_sum_is_held_once_and_the_largest_first():
    reduced, pairs = held(YAW)
    nodes = [node for _, node in pairs]
    assert F_F in nodes and F_R in nodes
    assert U not in nodes  # it occurs inside the loads, held whole
    sizes = [budget.ops(node) for node in nodes]
    assert sizes == sorted(sizes, reverse=True)
    assert not reduced.has(sp.Piecewise)


def test_a_form_holding_the_symbols_as_often_is_not_offered():
    assert collected(a * b + h * v, VARYING, budget.Budget()) is None


def test_an_expansion_over_the_cap_is_not_attempted_and_says_so():
    huge = sp.Mul(*(sp.Add(*sp.symbols(f"s{k}_0:5")) for k in range(6))) + a * b + a * h
    ledger = budget.Budget()
    assert collected(huge, VARYING, ledger) is None
    assert ledger.notes == [
        f"budget: collect not attempted (15627 predicted terms > cap {budget.COLLECT_TERMS})"
    ]


#: The yaw rate written term by term as a model.
CAR = yaw_model(YAW_TERMS)


@pytest.fixture(scope="module")
def modules(tmp_path_factory):
    folder = tmp_path_factory.mktemp("collect")
    methods = {"collect": ("collect", "enclosure"), "plain": ("enclosure",)}
    return bound_modules(CAR, folder, methods)


def test_the_report_says_the_factors_were_collected(modules):
    report = "\n".join(modules["collect"].REPORT)
    assert "common factors collected, repeated subexpressions held" in report


@settings(max_examples=60, deadline=None)
@given(car_boxes(), st.integers(0, 2**32 - 1))
def test_the_bound_encloses_every_face_point_and_is_never_looser(modules, box, seed):
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(modules["collect"], CAR, lo, hi)
    plain_lo, plain_hi = bounds_of(modules["plain"], CAR, lo, hi)
    rate = sp.lambdify(CAR.symbols, CAR.rhs[0], "numpy")
    for side, bound in (("lo", dlo[0]), ("hi", dhi[0])):
        values = face_values(CAR, rate, 0, side, lo, hi, 300, rng)
        scale = 1e-12 * (1.0 + np.max(np.abs(values)))
        if side == "lo":
            assert plain_lo[0] <= bound <= np.min(values) + scale
        else:
            assert plain_hi[0] >= bound >= np.max(values) - scale


def test_on_a_car_driving_straight_the_bound_is_narrower_than_the_natural_one_as_written(modules):
    # the enclosure's common factors taken out (cdci_gen.analysis.factor) narrow it as much
    state = [0.05, 0.02, 0.11, 10.0, 0.95]
    lo = np.array([s - 0.005 * abs(s) for s in state] + list(NOMINAL * 0.98))
    hi = np.array([s + 0.005 * abs(s) for s in state] + list(NOMINAL * 1.02))
    dlo, dhi = bounds_of(modules["collect"], CAR, lo, hi)
    plain_lo, plain_hi = bounds_of(modules["written"], CAR, lo, hi)
    assert dlo[0] - plain_lo[0] > 0.2 * (plain_hi[0] - plain_lo[0]) / 2
    assert plain_hi[0] - dhi[0] > 0.2 * (plain_hi[0] - plain_lo[0]) / 2
