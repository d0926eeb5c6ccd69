"""CommonRoad's single-track yaw rate as published, shared by the simplification specifications.

vehicle_dynamics_st's yaw rate above 0.1 m/s (models/car.py), its symbols,
a one-rate model around a form of it and what the specifications of
cdci_gen.analysis.factor and cdci_gen.analysis.collect draw from: boxes of a
car on the road and a check that two forms are the same function.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import sympy as sp
from generated_helpers import load_module
from hypothesis import strategies as st

from cdci_gen import Model
from cdci_gen.analysis import analyze
from cdci_gen.analysis.strategies import enclosure
from cdci_gen.emit import render

v, beta, delta, psi_dot, a_long = sp.symbols("v beta delta psi_dot a_long")
a, b, h, m, I_z, mu, C_Sf, C_Sr = sp.symbols("a b h m I_z mu C_Sf C_Sr")
G = sp.Rational("9.81")
#: An acceleration limit of CommonRoad's shape: a Piecewise in the speed and the input.
U = sp.Piecewise((0, sp.And(v >= 50, a_long >= 0)), (-11, a_long <= -11), (a_long, True))
F_F, F_R = G * b - U * h, G * a + U * h
#: vehicle_dynamics_st's yaw rate above 0.1 m/s, as published (models/car.py).
YAW = (
    -mu * m / (v * I_z * (b + a)) * (a**2 * C_Sf * F_F + b**2 * C_Sr * F_R) * psi_dot
    + mu * m / (I_z * (b + a)) * (b * C_Sr * F_R - a * C_Sf * F_F) * beta
    + mu * m / (I_z * (b + a)) * a * C_Sf * F_F * delta
)
PARAMETERS = (a, b, h, m, I_z, mu, C_Sf, C_Sr)
#: The parameters' values (models/car.py), in the order of PARAMETERS.
NOMINAL = np.array([1.16, 1.42, 0.61, 1093.0, 1792.0, 1.05, 20.9, 20.9])


def yaw_model(rate: sp.Expr) -> Model:
    """A model whose only moving state is psi_dot, at ``rate`` (the face is psi_dot's own)."""
    return Model(
        name="yaw",
        states=[psi_dot, beta, delta, v],
        rhs=[rate, 0, 0, 0],
        inputs=[a_long],
        parameters=list(PARAMETERS),
        domain={v: (sp.Rational(1, 10), 60), **dict.fromkeys(PARAMETERS, (0, sp.oo))},
    )


def bound_modules(
    model: Model, folder: Path, methods: dict[str, tuple[str, ...]]
) -> dict[str, ModuleType]:
    """The model's generated module for each label's strategies, written into ``folder``,
    and ``"written"``: the natural extension of the rate as written, no common factor
    taken out (cdci_gen.analysis.factor bypassed)."""
    found = {}
    for label, strategies in methods.items():
        _, contents = render(analyze(model, methods=strategies))
        (folder / f"{label}.py").write_text(contents)
        found[label] = load_module(folder / f"{label}.py")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(enclosure, "factored", lambda expr, ledger=None: expr)
        _, contents = render(analyze(model, methods=("enclosure",)))
    (folder / "written.py").write_text(contents)
    found["written"] = load_module(folder / "written.py")
    return found


def same_function(one: sp.Expr, other: sp.Expr, rng: np.random.Generator) -> bool:
    """Whether the two agree (to 1e-10 relative) at 200 random points of either sign."""
    symbols = sorted(one.free_symbols | other.free_symbols, key=lambda s: s.name)
    points = rng.uniform(0.2, 3.0, (200, len(symbols))) * rng.choice([-1.0, 1.0], (200, 1))
    f, g = (sp.lambdify(symbols, e, "numpy") for e in (one, other))
    return bool(np.allclose(f(*points.T), g(*points.T), rtol=1e-10, atol=1e-12))


@st.composite
def car_boxes(draw) -> tuple[np.ndarray, np.ndarray]:
    """A box of (psi_dot, beta, delta, v, a_long) on the road, the parameters within 0-10 %."""
    centre = [
        draw(st.floats(-0.5, 0.5)),
        draw(st.floats(-0.1, 0.1)),
        draw(st.floats(-0.3, 0.3)),
        draw(st.floats(1.0, 55.0)),
        draw(st.floats(-12.0, 4.0)),
    ]
    half = [draw(st.sampled_from([0.0, 0.01, 0.1])) * abs(c) + 1e-3 for c in centre]
    spread = draw(st.sampled_from([0.0, 0.02, 0.1]))
    lo = np.array([c - w for c, w in zip(centre, half, strict=True)] + list(NOMINAL * (1 - spread)))
    hi = np.array([c + w for c, w in zip(centre, half, strict=True)] + list(NOMINAL * (1 + spread)))
    return lo, hi
