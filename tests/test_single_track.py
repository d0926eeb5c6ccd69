"""The dynamic single-track car (models/single_track.py) and its committed predictor.

Soundness: on random boxes inside the declared domain (speeds from a
crawl to 60 m/s, steering to its limits, parameters spread around a
compact car's), the model's own lambdified rates at random points and
random vertices of each face lie between the generated bounds.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from generated_helpers import ROOT, bounds_of, load_module
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.emit import generate
from cdci_gen.model import load_model_file

NAMESPACE = load_model_file(ROOT / "models" / "single_track.py")
MODEL = NAMESPACE["model"]
MODULE = load_module(ROOT / "generated" / "single_track.py")
RATES = [sp.lambdify(MODEL.symbols, f, "numpy") for f in MODEL.rhs]
TOLERANCE = 1e-12
#: m, I_z, lf, lr, mu, B, C of a compact car (CommonRoad's vehicle 1; B, C typical).
CAR = (1225.9, 1538.9, 0.883, 1.508, 1.0, 10.0, 1.3)


def test_the_committed_file_is_up_to_date(tmp_path):
    path = generate(MODEL, tmp_path, model_path=ROOT / "models" / "single_track.py")
    assert path.read_bytes() == (ROOT / "generated" / "single_track.py").read_bytes()


def test_the_model_has_the_low_speed_switch_and_saturating_tire_forces():
    rates = MODEL.rhs[3:6]
    assert all(isinstance(rate, sp.Piecewise) for rate in rates)
    dynamic = NAMESPACE["dynamic_model"].rhs[3:6]
    assert all(rate.has(sp.atan) and rate.has(sp.sin) for rate in dynamic)
    assert MODULE.COMPILABLE is True
    assert MODULE.STATES == ("x", "y", "psi", "vx", "vy", "r", "delta")
    assert MODULE.INPUTS == ("v_delta", "F_x")


def test_the_tire_forces_common_factor_is_taken_out_of_the_yaw_rate():
    # mu m g lf lr / (I_z (lf + lr)) multiplies both axles' forces: bounded once, the
    # cancellation between the axles no longer scaled by the spread of mu and m
    report = "\n".join(MODULE.REPORT)
    yaw = report.split("dr/dt lower")[1].split("dr/dt upper")[0]
    assert "common factor taken out: mul of" in yaw
    assert "mixed centered form over B, C, delta, lf, lr, vx, vy " in yaw


def span(draw, centre, widths):
    low = draw(centre)
    return low, low + draw(st.sampled_from(widths))


@st.composite
def car_boxes(draw):
    psi = span(draw, st.floats(-4.0, 4.0), [0.0, 0.01, 0.3, 2.0])
    vx_lo = draw(st.floats(1e-3, 55.0))
    vx = (vx_lo, min(vx_lo + draw(st.sampled_from([0.0, 0.05, 0.5, 3.0])), 60.0))
    vy = span(draw, st.floats(-3.0, 3.0), [0.0, 0.01, 0.2, 1.0])
    r = span(draw, st.floats(-1.0, 1.0), [0.0, 0.01, 0.1, 0.5])
    d_lo = draw(st.floats(-0.6, 0.55))
    delta = (d_lo, min(d_lo + draw(st.sampled_from([0.0, 0.01, 0.05])), 0.6))
    v_delta = span(draw, st.floats(-0.5, 0.5), [0.0, 0.05])
    force = span(draw, st.floats(-5000.0, 5000.0), [0.0, 100.0])
    parameters = []
    for nominal in CAR:
        low = nominal * draw(st.sampled_from([0.9, 1.0]))
        parameters.append((low, low * draw(st.sampled_from([1.0, 1.02, 1.1]))))
    box = [(-1.0, 1.0), (-1.0, 1.0), psi, vx, vy, r, delta, v_delta, force, *parameters]
    return np.array([b[0] for b in box]), np.array([b[1] for b in box])


def face_points(index, side, lo, hi, rng, samples=300):
    """The rate at random points and random vertices of the face x_index = lo (or hi)."""
    points = rng.uniform(lo, hi, (samples, lo.size))
    vertices = np.where(rng.random((samples, lo.size)) < 0.5, lo, hi)
    points = np.vstack([points, vertices])
    points[:, index] = lo[index] if side == "lo" else hi[index]
    return np.broadcast_to(RATES[index](*points.T), (points.shape[0],))


@settings(max_examples=25, deadline=None)
@given(car_boxes(), st.integers(0, 2**32 - 1))
def test_the_bounds_enclose_every_face_point(box, seed):
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(MODULE, MODEL, lo, hi)
    for i, state in enumerate(MODEL.states):
        for side, bound in (("lo", dlo[i]), ("hi", dhi[i])):
            values = face_points(i, side, lo, hi, rng)
            scale = TOLERANCE * (1.0 + np.max(np.abs(values)))
            if side == "lo":
                assert bound <= np.min(values) + scale, f"d{state}/dt lower"
            else:
                assert bound >= np.max(values) - scale, f"d{state}/dt upper"
