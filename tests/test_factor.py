"""Specification of common factors taken out as written (cdci_gen.analysis.factor).

A sum whose terms share whole factors (CommonRoad's single-track yaw rate
writes mu m / (I_z (a + b)) into each of its three terms) is rewritten with
them taken out, nothing expanded, no power split, no number moved: the same
function (sampled points), each shared factor once, and a natural interval
extension that is never wider (subdistributivity; hypothesis, sampled
faces) and narrower where the factor's interval is wide. The ``enclosure``
strategy bounds that form.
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
    a,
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
from cdci_gen.analysis.factor import factored

x, y, z = sp.symbols("x y z")
#: The same with mu m / (I_z (a + b)) taken out by hand (bench/car_simplified.py).
YAW_BY_HAND = mu * m / (I_z * (a + b)) * (
    (b * C_Sr * F_R - a * C_Sf * F_F) * beta
    + a * C_Sf * F_F * delta
    - (a**2 * C_Sf * F_F + b**2 * C_Sr * F_R) * psi_dot / v
)


def test_the_published_yaw_rate_gets_its_hand_simplified_form():
    assert factored(YAW) == YAW_BY_HAND


@pytest.mark.parametrize(
    "expr",
    [
        pytest.param(YAW, id="yaw-rate"),
        pytest.param(x * y * sp.sin(z) + x * y / z + x * z - y, id="nested-groups"),
        pytest.param(sp.Piecewise((a * b + a * h, v < 1), (YAW, True)), id="piecewise"),
        pytest.param(sp.sin(a * x + a * y) + a / (x * z + x * y), id="inside-calls-and-powers"),
    ],
)
def test_the_form_is_thesame_function(expr):
    assert same_function(factored(expr), expr, np.random.default_rng(5))


def test_the_factor_shared_by_most_terms_is_taken_out_first_with_all_its_group_shares():
    # x is in three terms, y in two of them: x (y (sin z + 1/z) + z) - y
    form = factored(x * y * sp.sin(z) + x * y / z + x * z - y)
    assert form == x * (y * (sp.sin(z) + 1 / z) + z) - y


@pytest.mark.parametrize(
    "expr",
    [
        pytest.param(x**2 * a + x * b, id="a-power-is-not-split"),
        pytest.param(2 * x + 4 * y, id="a-number-is-not-taken-out"),
        pytest.param(x * y + z, id="nothing-shared"),
    ],
)
def test_only_whole_factors_are_taken_out(expr):
    assert factored(expr) == expr


def test_piecewise_conditions_are_kept_as_written():
    condition = a * x + a * y < 1
    form = factored(sp.Piecewise((a * x + a * y, condition), (0, True)))
    assert form.args[0] == (a * (x + y), condition)


def test_a_sum_over_the_cap_is_left_as_written_and_says_so():
    n = budget.FACTOR_SUM_TERMS + 1
    big = sp.Add(*(x * s for s in sp.symbols(f"s0:{n}")))
    ledger = budget.Budget()
    assert factored(big, ledger) == big
    assert ledger.notes == [
        f"budget: common factors not taken out of a sum of {n} terms "
        f"(> cap {budget.FACTOR_SUM_TERMS})"
    ]


#: The published yaw rate as a model.
CAR = yaw_model(YAW)
RATE = sp.lambdify(CAR.symbols, CAR.rhs[0], "numpy")


@pytest.fixture(scope="module")
def modules(tmp_path_factory):
    return bound_modules(CAR, tmp_path_factory.mktemp("factor"), {"factored": ("enclosure",)})


def test_the_report_says_the_factors_were_taken_out(modules):
    report = "\n".join(modules["factored"].REPORT)
    assert "natural extension, common factors taken out" in report
    assert "common factors taken out" not in "\n".join(modules["written"].REPORT)


@settings(max_examples=15, deadline=None)
@given(car_boxes(), st.integers(0, 2**32 - 1))
def test_the_bound_encloses_every_face_point_and_is_never_wider_than_as_written(
    modules, box, seed
):
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(modules["factored"], CAR, lo, hi)
    written_lo, written_hi = bounds_of(modules["written"], CAR, lo, hi)
    values = {side: face_values(CAR, RATE, 0, side, lo, hi, 300, rng) for side in ("lo", "hi")}
    rounding = 1e-12 * (1.0 + abs(written_lo[0]) + abs(written_hi[0]))
    assert written_lo[0] - rounding <= dlo[0] <= np.min(values["lo"])
    assert written_hi[0] + rounding >= dhi[0] >= np.max(values["hi"])


def test_with_the_parameters_known_to_10_percent_the_bound_is_narrower(modules):
    state = [0.05, 0.02, 0.11, 10.0, 0.95]
    lo = np.array([s - 0.005 * abs(s) for s in state] + list(NOMINAL * 0.9))
    hi = np.array([s + 0.005 * abs(s) for s in state] + list(NOMINAL * 1.1))
    dlo, dhi = bounds_of(modules["factored"], CAR, lo, hi)
    written_lo, written_hi = bounds_of(modules["written"], CAR, lo, hi)
    assert dhi[0] - dlo[0] < 0.9 * (written_hi[0] - written_lo[0])
