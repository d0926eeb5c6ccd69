"""The car models of models/: committed predictors sound on sampled faces and trajectories.

Two checks per model (``kinematic_bicycle``: Rajamani's kinematic single
track; ``multibody_car``: 29 states, four tires with saturating combined-slip
forces, suspension):

1. faces: on random boxes (hypothesis draws a batch per example), the rate
   f_i from the model's own lambdified rhs at random points of each face
   x_i = x_i_lo (x_i_hi) lies above (below) the committed predictor's lower
   (upper) bound, 0 violations;
2. trajectories: true solutions (scipy ``solve_ivp``, tight tolerances) from
   random points of a box, inputs and parameters drawn in their intervals
   and held, end inside the box ``propagate`` returns; from standstill too
   (speed boxes at 0).

The multibody car's bound system is stiff (tire slip against wheel spin)
and its numpy ``bounds_rhs`` costs about 0.2 s a box, so its trajectories
are short (2 ms) and propagate's tolerance looser (rtol 1e-6: its local
error estimates still widen the result, so soundness is unchanged).
Everything runs on the numpy path (``compile=False``): the C build of the
large model takes minutes.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import sympy as sp
from generated_helpers import IV, ROOT, load_module, split
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cdci_gen import load_predictor
from cdci_gen.emit import generate
from cdci_gen.model import load_model_file

MODELS = ("kinematic_bicycle", "multibody_car")


def ranges(name: str, model) -> np.ndarray:
    """(n_symbols, 3) rows of (centre low, centre high, largest half-width).

    From the model file's ``OPERATING_RANGES`` (by symbol name, or the
    name's prefix before "_").
    """
    table = setup(name)[3]
    return np.array([table.get(s.name, table.get(s.name.split("_")[0])) for s in model.symbols])


_MODELS = {}


def setup(name: str):
    """Model, lambdified rates, committed module and operating ranges of ``name`` (built once)."""
    if name not in _MODELS:
        namespace = load_model_file(ROOT / "models" / f"{name}.py")
        model = namespace["model"]
        rates = [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]
        module = load_module(ROOT / "generated" / f"{name}.py")
        _MODELS[name] = (model, rates, module, namespace["OPERATING_RANGES"])
    return _MODELS[name]


def boxes(name: str, model, rng: np.random.Generator, count: int, standstill: bool = False):
    """``count`` random boxes over model.symbols (rows), speeds at 0 when ``standstill``."""
    table = ranges(name, model)
    centre = rng.uniform(table[:, 0], table[:, 1], (count, len(table)))
    half = rng.uniform(0, 1, (count, len(table))) * table[:, 2]
    lo, hi = centre - half, centre + half
    if standstill:
        for i, symbol in enumerate(model.symbols):
            if symbol.name in ("v", "vx") or symbol.name.startswith("om_"):
                lo[:, i], hi[:, i] = 0.0, rng.uniform(0, 0.05, count)
    return lo, hi


def batched_bounds(module, model, lo, hi):
    """The module's (dlo, dhi), each (count, n_states), for a batch of boxes."""
    (xl, xh), (ul, uh), (tl, th) = split(model, lo.T, hi.T)
    dlo, dhi = module.bounds(IV, xl, xh, ul, uh, tl, th, {})
    count = lo.shape[0]
    return (
        np.column_stack([np.broadcast_to(np.asarray(d, float), count) for d in dlo]),
        np.column_stack([np.broadcast_to(np.asarray(d, float), count) for d in dhi]),
    )


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), standstill=st.booleans())
def test_committed_bounds_hold_on_sampled_faces(name, seed, standstill):
    model, rates, module, _ = setup(name)
    rng = np.random.default_rng(seed)
    count, samples = 8, 64
    lo, hi = boxes(name, model, rng, count, standstill)
    dlo, dhi = batched_bounds(module, model, lo, hi)
    n = len(model.states)
    for i in range(n):
        for side, bound in (("lo", dlo[:, i]), ("hi", dhi[:, i])):
            points = rng.uniform(lo[:, None, :], hi[:, None, :], (count, samples, lo.shape[1]))
            points[:, 0, :] = lo  # a corner
            points[:, :, i] = (lo if side == "lo" else hi)[:, i, None]
            values = np.broadcast_to(rates[i](*np.moveaxis(points, -1, 0)), (count, samples))
            scale = 1 + np.abs(values).max(axis=1)
            if side == "lo":
                violations = values.min(axis=1) < bound - 1e-12 * scale
            else:
                violations = values.max(axis=1) > bound + 1e-12 * scale
            assert not violations.any(), (model.states[i], side, lo[violations], hi[violations])


#: (model, horizon in s, boxes, trajectories per box, propagate's rtol)
TRAJECTORIES = [
    pytest.param("kinematic_bicycle", 0.2, 2, 8, 1e-8, id="kinematic_bicycle"),
    pytest.param("multibody_car", 0.002, 1, 6, 1e-6, id="multibody_car"),
]


@pytest.mark.parametrize(("name", "horizon", "count", "paths", "rtol"), TRAJECTORIES)
@pytest.mark.parametrize("standstill", [False, True], ids=["moving", "standstill"])
def test_propagate_encloses_sampled_true_trajectories(
    name, horizon, count, paths, rtol, standstill
):
    model, rates, _, _ = setup(name)
    predictor = load_predictor(ROOT / "generated" / f"{name}.py", compile=False)
    n, m = len(model.states), len(model.inputs)
    rng = np.random.default_rng(11 if standstill else 5)
    lo, hi = boxes(name, model, rng, count, standstill)
    for box_lo, box_hi in zip(lo, hi, strict=True):
        x_lo, x_hi = predictor.propagate(
            0.0,
            horizon,
            box_lo[:n],
            box_hi[:n],
            box_lo[n : n + m],
            box_hi[n : n + m],
            box_lo[n + m :],
            box_hi[n + m :],
            rtol=rtol,
            atol=rtol * 1e-3,
        )
        for _ in range(paths):
            start = rng.uniform(box_lo, box_hi)
            held = start[n:]

            def rhs(_t, state, held=held):
                return [rate(*state, *held) for rate in rates]

            solution = solve_ivp(rhs, (0.0, horizon), start[:n], rtol=1e-10, atol=1e-12)
            end = solution.y[:, -1]
            slack = 1e-7 * (1 + np.abs(end))
            assert np.all(end >= x_lo - slack) and np.all(end <= x_hi + slack), np.array(
                model.states
            )[(end < x_lo - slack) | (end > x_hi + slack)]


#: The large model's golden check costs about 20 s of CPU (generation): opt in with CDCI_GEN_SLOW=1.
GOLDEN = [
    pytest.param("kinematic_bicycle", id="kinematic_bicycle"),
    pytest.param(
        "multibody_car",
        marks=[
            pytest.mark.slow,
            pytest.mark.skipif(
                os.environ.get("CDCI_GEN_SLOW") != "1", reason="set CDCI_GEN_SLOW=1 (about 20 s)"
            ),
        ],
        id="multibody_car",
    ),
]


@pytest.mark.parametrize("name", GOLDEN)
def test_the_committed_car_predictors_are_up_to_date(name, tmp_path):
    model = load_model_file(ROOT / "models" / f"{name}.py")["model"]
    path = generate(model, tmp_path, model_path=ROOT / "models" / f"{name}.py")
    assert path.read_bytes() == (ROOT / "generated" / f"{name}.py").read_bytes()
