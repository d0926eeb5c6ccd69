"""Shared by the generator's tests: build, load and evaluate generated modules."""

from __future__ import annotations

import importlib.util
import itertools
from pathlib import Path

import numpy as np

from cdci_gen.analysis import analyze
from cdci_gen.emit import render
from cdci_gen.runtime.interval_ops import NumpyOps

ROOT = Path(__file__).resolve().parents[1]
IV = NumpyOps()
# Table 1 of the paper (Eurostar, 20 vehicles): t, kN, t/s, t/m, m/s^2.
M, A, B, C, G = 816.0, 4.82, 0.23508, 0.013608, 10.0


def load_module(path: Path):
    """Import a generated module from its file (no package needed)."""
    spec = importlib.util.spec_from_file_location(f"generated_{path.stem}_{id(path)}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def build(model, folder: Path):
    """Analyse and render ``model`` into ``folder`` and import the module."""
    filename, contents = render(analyze(model))
    path = folder / filename
    path.write_text(contents)
    return load_module(path)


def split(model, lo: np.ndarray, hi: np.ndarray):
    """A box over model.symbols -> the (x, u, theta) argument lists of ``bounds``."""
    n, m = len(model.states), len(model.inputs)
    parts = (slice(0, n), slice(n, n + m), slice(n + m, None))
    return [(list(lo[s]), list(hi[s])) for s in parts]


def face_values(model, rhs_fn, index: int, side: str, lo, hi, samples: int, rng):
    """f_index at random points and at every corner of the face x_index = lo (or hi)."""
    fixed = lo[index] if side == "lo" else hi[index]
    dim = len(lo)
    points = rng.uniform(lo, hi, size=(samples, dim))
    others = [i for i in range(dim) if i != index]
    corners = np.array(list(itertools.product((0, 1), repeat=len(others))), dtype=bool)
    corner_points = np.empty((len(corners), dim))
    corner_points[:, others] = np.where(corners, hi[others], lo[others])
    points = np.vstack([points, corner_points])
    points[:, index] = fixed
    return rhs_fn(*points.T)


def bounds_of(module, model, lo, hi, tab=None):
    (xl, xh), (ul, uh), (tl, th) = split(model, np.asarray(lo, float), np.asarray(hi, float))
    dlo, dhi = module.bounds(IV, xl, xh, ul, uh, tl, th, tab or {})
    return np.array(dlo, dtype=float), np.array(dhi, dtype=float)


TOY = '''
import sympy as sp
from cdci_gen import Derived, Model
from cdci_gen.observer import Scenario, Sensor

x, y, u, k, total = sp.symbols("x y u k total")
model = Model(name="toy", states=[x, y], rhs=[-k * x + u, x - y], inputs=[u],
              parameters=[k], domain={u: (-1, 1), k: (0, sp.oo)},
              derived=[Derived("total", reading=total, measures=x + y, target=x,
                               inverse=total - y)])
scenario = Scenario(model, sensors=[Sensor("meter", state="y"), Sensor("probe", state="x"),
                                    Sensor("adder", derived="total")],
                    inputs=["u"], initial={"x": (-0.1, 0.1), "y": (-0.1, 0.1)},
                    parameters={"k": (0.9, 1.1)},
                    objectives={"x": 0.99, "y": 0.99, "total": 0.99},
                    bounds=BOUNDS)
'''
"""x' = -k x + u, y' = x - y, |u| <= 1, k in [0.9, 1.1]: |x| <= 1 / 0.9 and
|y| <= |x|'s bound are invariant, anything tighter is left. Sensors: y,
x, and x + y (a derived reading of x)."""


def toy(folder: Path, bounds: dict) -> tuple:
    """The toy model file with these certain bounds in ``folder``: (path, its
    namespace, its predictor generated into ``folder``/generated)."""
    from cdci_gen import load_predictor
    from cdci_gen.model import load_model_file

    path = folder / "toy.py"
    path.write_text(TOY.replace("BOUNDS", repr(bounds)))
    namespace = load_model_file(path)
    predictor = load_predictor(_generated(folder, namespace["model"]))
    return path, namespace, predictor


def _generated(folder: Path, model) -> Path:
    filename, contents = render(analyze(model))
    out = folder / "generated" / filename
    out.parent.mkdir(exist_ok=True)
    out.write_text(contents)
    return out
