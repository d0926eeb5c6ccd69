"""Representative boxes of the built-in models, for the benchmarks.

Per model (:data:`CASES`): random boxes over the ranges it is used in
(``boxes(rng, n)``: the six arrays x_lo, x_hi, u_lo, u_hi, th_lo, th_hi,
each (n, k)), one representative box for ``propagate`` (its scenario's
initial box where the model file has a scenario, else a car driving at
10 m/s; the built-in car's at 15 m/s with the widths its sensors keep:
from its initial box, v in [0, 40] m/s, the slip angle's bounds reach
5e7 rad in 10 ms), the same from standstill for the car models (speeds and
wheel spins in [0, 0.05]), the tables it needs and the table functions to
lambdify its rates with (for sampling faces).

Run nothing: imported by bench/bench_predictor.py and bench/bench_certified.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

Box = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Case:
    """How a built-in model is exercised by the benchmarks.

    Attributes
    ----------
    boxes : callable
        ``boxes(rng, n)``: n random boxes (the six arrays, each (n, k)).
    box : Box
        The representative box of ``propagate`` (six (k,) arrays).
    standstill : Box or None
        ``box`` with the vehicle at rest (cars only).
    tables : callable or None
        ``tables()``: the ``tables`` argument of the predictor.
    functions : callable or None
        ``functions()``: name -> numpy function of each table, for lambdify.
    """

    boxes: Callable[[np.random.Generator, int], Box]
    box: Box
    standstill: Box | None = None
    tables: Callable[[], dict[str, Any]] | None = None
    functions: Callable[[], dict[str, Callable]] | None = None


def _arrays(*rows) -> Box:
    return tuple(np.array(r, dtype=float) for r in rows)


def _around(centre, half) -> tuple[np.ndarray, np.ndarray]:
    centre, half = np.asarray(centre, float), np.asarray(half, float)
    return centre - half, centre + half


def _ranged(table: dict[str, tuple[float, float, float]], names) -> np.ndarray:
    """(k, 3) rows (centre low, centre high, largest half-width) of ``names``."""
    return np.array([table.get(s, table.get(s.split("_")[0])) for s in names], dtype=float)


def _random(table: np.ndarray, rng: np.random.Generator, n: int) -> tuple:
    centre = rng.uniform(table[:, 0], table[:, 1], (n, len(table)))
    half = rng.uniform(0.0, 1.0, (n, len(table))) * table[:, 2]
    return centre - half, centre + half


def _split_random(ranges: dict, states, inputs, parameters):
    """``boxes(rng, n)`` drawing every symbol from ``ranges``."""
    table = _ranged(ranges, [*states, *inputs, *parameters])
    n_x, n_u = len(states), len(inputs)

    def boxes(rng: np.random.Generator, n: int) -> Box:
        lo, hi = _random(table, rng, n)
        cut = (0, n_x, n_x + n_u, len(table))
        return tuple(
            part[:, a:b] for a, b in zip(cut[:-1], cut[1:], strict=True) for part in (lo, hi)
        )

    return boxes


# -- railway: the paper's Table 1, the scenario's initial box ------------------
RAILWAY_THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])  # M, A, B, C, g


def _railway_track():
    from cdci_gen.studies.railway.track import default_track

    return default_track()


def railway_tables() -> dict[str, Any]:
    from cdci_gen.runtime.tables import Table

    return {"r": Table(*_railway_track().table(), name="r")}


def _railway_functions() -> dict[str, Callable]:
    xs, ys = _railway_track().table()
    return {"r": lambda p: np.interp(p, xs, ys)}


def railway_boxes(rng: np.random.Generator, n: int) -> Box:
    """Boxes along the track at speeds 0-60 m/s, traction 0-200 kN, Table 1 parameters."""
    end = _railway_track().end
    centre = np.column_stack(
        [rng.uniform(0.0, end - 2000.0, n), rng.uniform(0.0, 60.0, n), rng.uniform(-0.02, 0.02, n)]
    )
    half = rng.uniform(0.0, 1.0, (n, 3)) * [10.0, 1.0, 0.01]
    x_lo, x_hi = centre - half, centre + half
    x_lo[:, 1] = np.maximum(x_lo[:, 1], 0.0)
    fj_lo = rng.uniform(0.0, 200.0, (n, 1))
    th = np.broadcast_to(RAILWAY_THETA, (n, 5))
    return x_lo, x_hi, fj_lo, fj_lo + 10.0, th, th


# -- vessel: Cybership II (the scenario), the study's thrust and yaw moment -----
CYBERSHIP_II = np.array([25.8, 33.8, 2.76, 0.72, 0.86, 1.90])  # m11 m22 m33 d11 d22 d33


def vessel_boxes(rng: np.random.Generator, n: int) -> Box:
    """Headings all round, surge -1..2 m/s, sway and yaw rate about 0, parameters +-5 %."""
    centre = np.column_stack(
        [
            np.zeros(n),
            np.zeros(n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-1, 2, n),
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.1, 0.1, n),
        ]
    )
    half = rng.uniform(0.0, 1.0, (n, 6)) * [1.0, 1.0, 1.0, 1.0, 0.5, 0.05]
    tau = np.column_stack([rng.uniform(0.0, 1.0, n), rng.uniform(-0.3, 0.3, n)])
    return (
        centre - half,
        centre + half,
        tau - [0.01, 0.005],
        tau + [0.01, 0.005],
        np.broadcast_to(CYBERSHIP_II * 0.95, (n, 6)),
        np.broadcast_to(CYBERSHIP_II * 1.05, (n, 6)),
    )


# -- single-track car: CommonRoad vehicle 1 masses and lengths (bench_certified) --
CAR = {"m": 1225.9, "I_z": 1538.9, "lf": 0.883, "lr": 1.508, "mu": 1.0, "B": 10.0, "C": 1.3}
CAR_SPREAD = {"m": 0.02, "I_z": 0.02, "lf": 0.02, "lr": 0.02, "mu": 0.05, "B": 0.05, "C": 0.05}


def car_boxes(rng: np.random.Generator, n: int) -> Box:
    """Random boxes of the single-track car above its switching speed (vx 3-30 m/s)."""
    centre = np.column_stack(
        [
            np.zeros(n),
            np.zeros(n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(3.0, 30.0, n),
            rng.uniform(-1.0, 1.0, n),
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.1, 0.1, n),
        ]
    )
    half = rng.uniform(0.0, 1.0, (n, 7)) * [1.0, 1.0, 0.05, 0.5, 0.1, 0.05, 0.01]
    u_centre = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-2000, 3000, n)])
    u_half = np.array([0.01, 50.0])
    nominal = np.array(list(CAR.values()))
    spread = nominal * np.array(list(CAR_SPREAD.values()))
    return (
        centre - half,
        centre + half,
        u_centre - u_half,
        u_centre + u_half,
        np.broadcast_to(nominal - spread, (n, 7)),
        np.broadcast_to(nominal + spread, (n, 7)),
    )


_CAR_LO = np.array(list(CAR.values())) * (1 - np.array(list(CAR_SPREAD.values())))
_CAR_HI = np.array(list(CAR.values())) * (1 + np.array(list(CAR_SPREAD.values())))

# -- trailer chain (bench_certified) ---------------------------------------------
#: Headings (rad), speed (m/s) and steering (rad), L, d1-d3 (m).
CHAIN_BOX = (
    np.array([0.30, 0.20, 0.10, 0.00]) - 0.02,
    np.array([0.30, 0.20, 0.10, 0.00]) + 0.02,
    np.array([4.9, 0.09]),
    np.array([5.1, 0.11]),
    np.array([2.7, 3.9, 3.9, 3.9]),
    np.array([2.9, 4.1, 4.1, 4.1]),
)


def chain_boxes(rng: np.random.Generator, n: int) -> Box:
    """Headings within +-0.7 rad, speeds -5..10 m/s, lengths +-2 %."""
    centre = rng.uniform(-0.6, 0.6, (n, 4))
    half = rng.uniform(0.0, 0.1, (n, 4))
    u = np.column_stack([rng.uniform(-5.0, 10.0, n), rng.uniform(-0.5, 0.5, n)])
    u_half = np.array([0.1, 0.02])
    nominal = np.array([2.8, 4.0, 4.0, 4.0])
    return (
        centre - half,
        centre + half,
        u - u_half,
        u + u_half,
        np.broadcast_to(nominal * 0.98, (n, 4)),
        np.broadcast_to(nominal * 1.02, (n, 4)),
    )


# -- car models whose files hold their OPERATING_RANGES ---------------------------
def _namespace(name: str) -> dict[str, Any]:
    """The built-in model file's namespace (``model``, ``OPERATING_RANGES``, ...)."""
    from cdci_gen.builtin import model_file
    from cdci_gen.model.loading import load_model_file

    return load_model_file(model_file(name))


def _names(model) -> tuple[list[str], list[str], list[str]]:
    return tuple([s.name for s in part] for part in (model.states, model.inputs, model.parameters))


# -- multi-body car: vehicle 2 (a BMW 320i) ----------------------------------------
WHEEL_RADIUS = 0.344  # m, vehicle 2


def _multibody_box(states: list[str], speed: tuple[float, float]) -> Box:
    """Straight driving at ``speed`` (m/s), wheels rolling, body at rest on its springs."""
    centre = dict.fromkeys(states, 0.0)
    half = dict.fromkeys(states, 1e-3)
    half.update(x=0.5, y=0.5, psi=0.01, delta=0.005)
    lo, hi = _around(list(centre.values()), list(half.values()))
    names = list(centre)
    for c in ("fl", "fr", "rl", "rr"):
        k = names.index(f"om_{c}")
        lo[k], hi[k] = speed[0] / WHEEL_RADIUS, speed[1] / WHEEL_RADIUS
    k = names.index("vx")
    lo[k], hi[k] = speed
    return lo, hi, *_arrays([-0.01, 90.0, 90.0], [0.01, 110.0, 110.0], [0.9, 0.35], [1.0, 0.4])


# -- car: CommonRoad's single-track model, vehicle 2 (models/car.py) --------------
#: Per symbol: the range random box centres are drawn from and the largest
#: half-width (SI units); parameters at vehicle 2's values, spread as the scenario's.
CAR_RANGES = {
    "sx": (-50, 50, 2.0),
    "sy": (-50, 50, 2.0),
    "delta": (-0.5, 0.5, 0.01),
    "v": (0.2, 40, 0.2),
    "psi": (-4, 4, 0.1),
    "psi_dot": (-0.5, 0.5, 0.02),
    "beta": (-0.05, 0.05, 0.01),
    "v_delta": (-0.3, 0.3, 0.005),
    "a_long": (-3, 2, 0.05),
}


def _car_case() -> Case:
    """Random boxes over CAR_RANGES; the representative box at 15 m/s, and from rest."""
    namespace = _namespace("car")
    nominal = np.array(list(namespace["VEHICLE2"].values()))
    spread = np.array([namespace["PARAMETER_SPREAD"][q] for q in namespace["VEHICLE2"]])
    th_lo, th_hi = nominal * (1 - spread), nominal * (1 + spread)
    states, inputs, _ = _names(namespace["model"])
    table = _ranged(CAR_RANGES, [*states, *inputs])

    def boxes(rng: np.random.Generator, n: int) -> Box:
        lo, hi = _random(table, rng, n)
        k = len(states)
        return (lo[:, :k], hi[:, :k], lo[:, k:], hi[:, k:],
                np.broadcast_to(th_lo, (n, th_lo.size)), np.broadcast_to(th_hi, (n, th_hi.size)))

    centre = np.array([0, 0, 0.02, 15, 0.3, 0.1, 0.005])
    half = np.array([1.5, 1.5, 0.005, 0.1, 0.05, 0.01, 0.01])
    u = ([-0.005, 0.45], [0.005, 0.55])
    rest_lo, rest_hi = centre - half, centre + half
    rest_lo[3], rest_hi[3] = 0.0, 0.05
    return Case(
        boxes=boxes,
        box=_arrays(centre - half, centre + half, *u, th_lo, th_hi),
        standstill=_arrays(rest_lo, rest_hi, *u, th_lo, th_hi),
    )


def _cases() -> dict[str, Case]:
    bicycle = _namespace("kinematic_bicycle")
    multibody = _namespace("multibody_car")
    multibody_names = _names(multibody["model"])
    car_u = ([-0.01, 900.0], [0.01, 1000.0])
    car_box = _arrays(
        [-0.5, -0.5, 0.10, 10.0, -0.05, 0.04, 0.020],
        [0.5, 0.5, 0.12, 10.5, 0.05, 0.05, 0.025],
        *car_u,
        _CAR_LO,
        _CAR_HI,
    )
    car_rest = _arrays(
        [-0.5, -0.5, 0.10, 0.0, -0.01, -0.01, 0.020],
        [0.5, 0.5, 0.12, 0.05, 0.01, 0.01, 0.025],
        *car_u,
        _CAR_LO,
        _CAR_HI,
    )
    bicycle_u = ([0.05, 0.5], [0.06, 0.6])
    lengths = ([1.15, 1.42], [1.16, 1.43])
    return {
        "railway": Case(
            boxes=railway_boxes,
            box=_arrays(
                [-10.0, 0.0, -0.05],
                [10.0, 0.1, 0.05],
                [100.0],
                [110.0],
                RAILWAY_THETA,
                RAILWAY_THETA,
            ),
            tables=railway_tables,
            functions=_railway_functions,
        ),
        "vessel": Case(
            boxes=vessel_boxes,
            box=_arrays(
                [-5.0, -5.0, -0.2, 0.0, -0.1, -0.1],
                [5.0, 5.0, 0.2, 0.3, 0.1, 0.1],
                [0.392, 0.245],
                [0.408, 0.255],
                CYBERSHIP_II * 0.95,
                CYBERSHIP_II * 1.05,
            ),
        ),
        "kinematic_bicycle": Case(
            boxes=_split_random(bicycle["OPERATING_RANGES"], *_names(bicycle["model"])),
            box=_arrays([-1, -1, 0.10, 10.0], [1, 1, 0.15, 10.5], *bicycle_u, *lengths),
            standstill=_arrays([-1, -1, 0.10, 0.0], [1, 1, 0.15, 0.05], *bicycle_u, *lengths),
        ),
        "single_track": Case(boxes=car_boxes, box=car_box, standstill=car_rest),
        "trailer_chain": Case(
            boxes=chain_boxes,
            box=CHAIN_BOX,
            standstill=(
                *CHAIN_BOX[:2],
                np.array([0.0, 0.09]),
                np.array([0.05, 0.11]),
                *CHAIN_BOX[4:],
            ),
        ),
        "car": _car_case(),
        "multibody_car": Case(
            boxes=_split_random(multibody["OPERATING_RANGES"], *multibody_names),
            box=_multibody_box(multibody_names[0], (10.0, 10.1)),
            standstill=_multibody_box(multibody_names[0], (0.0, 0.05)),
        ),
    }


CASES = _cases()
