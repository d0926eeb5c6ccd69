"""Specification of the strategy "abs" (cdci_gen.analysis.strategies.absolute).

An absolute value whose argument shares symbols with the rest of the rate
(a relaxation-length slip rate ``w - u - |u| k``) is decided by the sign of
its argument on the box and met with the natural extension: sound on every
box (hypothesis, sampled faces), never looser than the natural extension
(the ``enclosure`` it precedes), exact where the sign is decided and the
branch is.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from generated_helpers import ROOT, bounds_of, build, face_values, load_module
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen import Model
from cdci_gen.analysis import ORDER, analyze
from cdci_gen.emit import render

k, u, r, w = sp.symbols("k u r w")
SPEED = u - r / 2
#: The longitudinal slip rate of a rear wheel (spin speed w), sigma = 1.
SLIP = Model(
    name="slip",
    states=[k, u, r],
    rhs=[w - SPEED - sp.Abs(SPEED) * k, -u, -r],
    parameters=[w],
)
WITHOUT = tuple(name for name in ORDER if name != "abs")


@pytest.fixture(scope="module")
def modules(tmp_path_factory):
    folder = tmp_path_factory.mktemp("abs")
    filename, contents = render(analyze(SLIP, methods=WITHOUT))
    (folder / "plain.py").write_text(contents)
    return build(SLIP, folder), load_module(folder / "plain.py")


def test_the_slip_rate_says_abs_by_the_box_in_its_report():
    report = "\n".join(analyze(SLIP).report())
    assert "abs by the box: |r/2 - u| by the sign of the argument" in report
    assert "abs by the box" not in "\n".join(analyze(SLIP, methods=WITHOUT).report())


def test_a_decided_sign_gives_the_exact_face_range(modules):
    new, plain = modules
    # u - r/2 in [9, 10.5] > 0: the rate is w - (1 + k)(u - r/2); k = -0.1 on its face
    lo, hi = np.array([-0.1, 9.5, -1.0, 5.0]), np.array([0.1, 10.0, 1.0, 5.0])
    dlo, _ = bounds_of(new, SLIP, lo, hi)
    exact = 5.0 - 0.9 * 10.5
    assert dlo[0] == pytest.approx(exact, rel=1e-14)
    plain_lo, _ = bounds_of(plain, SLIP, lo, hi)
    # the natural extension bounds u - r/2 and |u - r/2| k apart: short by |k| (u_hi - u_lo)
    assert plain_lo[0] == pytest.approx(exact - 0.1 * 1.5, rel=1e-12)


@st.composite
def slip_boxes(draw):
    centre = [draw(st.floats(-1, 1)), draw(st.floats(-3, 12)), draw(st.floats(-4, 4))]
    half = [draw(st.sampled_from([0.0, 0.01, 0.2, 1.0, 5.0])) for _ in range(3)]
    spin = draw(st.floats(-10, 10))
    lo = [c - h for c, h in zip(centre, half, strict=True)] + [spin]
    hi = [c + h for c, h in zip(centre, half, strict=True)] + [spin + draw(st.floats(0, 2))]
    return np.array(lo), np.array(hi)


@settings(max_examples=80, deadline=None)
@given(slip_boxes(), st.integers(0, 2**32 - 1))
def test_the_bound_encloses_every_face_point_and_is_never_looser(modules, box, seed):
    new, plain = modules
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(new, SLIP, lo, hi)
    plain_lo, plain_hi = bounds_of(plain, SLIP, lo, hi)
    rate = sp.lambdify(SLIP.symbols, SLIP.rhs[0], "numpy")
    for side, bound in (("lo", dlo[0]), ("hi", dhi[0])):
        values = face_values(SLIP, rate, 0, side, lo, hi, 300, rng)
        scale = 1e-12 * (1.0 + np.max(np.abs(values)))
        if side == "lo":
            assert plain_lo[0] <= bound <= np.min(values) + scale
        else:
            assert plain_hi[0] >= bound >= np.max(values) - scale


def test_an_absolute_value_of_symbols_found_nowhere_else_is_left_to_the_extension():
    x, y = sp.symbols("x y")
    model = Model(name="lone", states=[x], rhs=[sp.Abs(y - 1) + x**2], parameters=[y])
    assert "abs by the box" not in "\n".join(analyze(model).report())


def test_the_multibody_rear_slip_rates_are_decided_by_the_box():
    report = "\n".join(load_module(ROOT / "generated" / "multibody_car.py").REPORT)
    assert report.count("abs by the box: |341*r/500 - vx|") >= 4
    assert "interval enclosure (natural extension) over r, vx" not in report
