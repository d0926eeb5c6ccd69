"""bench/commonroad_mb.py is CommonRoad's ``vehicle_dynamics_mb``, as the package computes it.

The generator's benchmark of issue 24 (bench/bench_generation.py
--commonroad) measures a transcription of the package's multi-body car: it
must be that car, rate for rate, wherever the package's code takes each of
its branches (kinematic below 0.1 m/s, wheels spinning backwards, inputs at
their limits), and of the size and shape the issue names. Its generated
predictor encloses the rates on sampled faces (slow: ~20 s of generation).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import sympy as sp
from generated_helpers import ROOT, bounds_of, build

from cdci_gen.analysis.budget import ops
from cdci_gen.model import load_model_file


@pytest.fixture(scope="module")
def transcription():
    return load_model_file(ROOT / "bench" / "commonroad_mb.py")


def _point(rng: np.random.Generator) -> tuple[list, list]:
    """A state and input of every regime of the package's branches."""
    x = rng.normal(0, 0.05, 29)
    # reversing (x[3] < -0.1) divides by the clamped wheel speeds, 0: undefined in the package
    x[3] = rng.choice([rng.uniform(-0.1, 0.1), rng.uniform(0.1, 30.0)])
    x[10] = rng.normal(0, 0.3)
    x[16] += 0.015
    x[21] += 0.015
    x[23:27] = rng.uniform(-5, 90, 4)
    u = [rng.choice([rng.normal(0, 0.2), 0.5, -0.5]), rng.choice([rng.normal(0, 5), 12.0, -12.0])]
    return list(x), u


def test_every_rate_is_the_packages_at_random_points_of_every_regime(transcription):
    model = transcription["model"]
    fn = sp.lambdify(model.symbols, model.rhs, "math", cse=True)
    rng = np.random.default_rng(7)
    compared = 0
    for _ in range(60):
        x, u = _point(rng)
        with np.errstate(all="ignore"):  # both compute the dead branches' slips, 1 / 0
            reference = transcription["package_rates"](x, u)
            ours = fn(*x, *u)
        for mine, theirs in zip(ours, reference, strict=True):
            assert mine == pytest.approx(theirs, rel=1e-12, abs=1e-9)
        compared += 1
    assert compared == 60


def test_it_has_the_size_and_shape_of_the_issue(transcription):
    model = transcription["model"]
    sizes = [ops(rate) for rate in model.rhs]
    assert len(model.states) == 29 and not model.parameters
    assert 16_000 <= sum(sizes) <= 20_000 and max(sizes) > 4000
    assert sum(rate.has(sp.Piecewise) for rate in model.rhs) >= 12


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CDCI_GEN_SLOW") != "1", reason="set CDCI_GEN_SLOW=1 (~1 min)")
def test_the_generated_bounds_enclose_the_rates_on_sampled_faces(transcription, tmp_path):
    from vehiclemodels.init_mb import init_mb
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    model = transcription["model"]
    module = build(model, tmp_path)
    report = "\n".join(module.REPORT)
    assert "abs: folding not attempted" in report  # the wheel rates' camber |gamma|
    fn = sp.lambdify(model.symbols, model.rhs, "math", cse=True)
    rng = np.random.default_rng(11)
    n = len(model.states)
    for speed in (8.0, 20.0):
        start = [0.0, 0.0, 0.05, speed, 0.2, 0.1, 0.02]
        centre = np.array([*init_mb(start, parameters_vehicle2()), 0.1, 2.0])
        half = 1e-3 * (np.abs(centre) + 0.1)
        lo, hi = centre - half, centre + half
        dlo, dhi = bounds_of(module, model, lo, hi)
        assert np.isfinite(dlo).all() and np.isfinite(dhi).all()
        for i in range(n):
            for side, bound in (("lo", dlo[i]), ("hi", dhi[i])):
                # random points of the face (its 2**30 corners are too many to visit)
                points = rng.uniform(lo, hi, size=(30, len(lo)))
                points[:, i] = lo[i] if side == "lo" else hi[i]
                values = np.array([fn(*point)[i] for point in points])
                scale = 1 + np.max(np.abs(values))
                if side == "lo":
                    assert bound <= np.min(values) + 1e-9 * scale, (model.states[i], side)
                else:
                    assert bound >= np.max(values) - 1e-9 * scale, (model.states[i], side)
