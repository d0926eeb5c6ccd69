"""The built-in car (models/car.py) against CommonRoad's own ``vehicle_dynamics_st``.

The truth here is the package the model was transcribed from
(``commonroad-vehicle-models`` 3.0.2, a dependency of cdci-gen), not the model:

- the transcription: the model's rates equal ``vehicle_dynamics_st`` at
  random points, on both sides of the kinematic switch and of every input
  limit;
- soundness on faces: on random boxes (hypothesis), CommonRoad's rate at
  random points and vertices of each face lies between the generated
  bounds, standstill included (boxes of v touching 0, straddling 0.1);
- soundness on trajectories: CommonRoad's right-hand side integrated with
  scipy from points of a box stays inside ``propagate``'s box.

CommonRoad's parameter structure has one cornering stiffness coefficient
(C_Sf = C_Sr = -p_ky1 / p_dy1), so the points it is evaluated at have
C_Sf = C_Sr, inside boxes where both span the same interval.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp
from generated_helpers import ROOT, bounds_of, load_module
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

from cdci_gen import load_predictor
from cdci_gen.emit import generate
from cdci_gen.model import load_model_file

NAMESPACE = load_model_file(ROOT / "models" / "car.py")
MODEL = NAMESPACE["model"]
MODULE = load_module(ROOT / "generated" / "car.py")
RATES = sp.lambdify(MODEL.symbols, list(MODEL.rhs), "math")
VEHICLE2 = NAMESPACE["VEHICLE2"]
SPREAD = NAMESPACE["PARAMETER_SPREAD"]
NOMINAL = np.array(list(VEHICLE2.values()))
N_STATES, N_INPUTS = len(MODEL.states), len(MODEL.inputs)
PACKAGE = parameters_vehicle2()
#: Relative slack of a comparison between a bound and a rate (float rounding).
TOLERANCE = 1e-9


def commonroad_parameters(theta: np.ndarray) -> SimpleNamespace:
    """Vehicle 2's parameter structure with a, b, h_s, m, I_z, mu, C_S of ``theta``."""
    a, b, h_s, m, I_z, mu, c_sf, _ = theta
    return SimpleNamespace(
        a=a, b=b, h_s=h_s, m=m, I_z=I_z,
        tire=SimpleNamespace(p_dy1=mu, p_ky1=-c_sf * mu),
        steering=PACKAGE.steering,
        longitudinal=PACKAGE.longitudinal,
    )


def commonroad_rate(point: np.ndarray) -> list[float]:
    """``vehicle_dynamics_st`` at a point (states, inputs, parameters with C_Sf = C_Sr)."""
    x, u, theta = point[:N_STATES], point[N_STATES : N_STATES + N_INPUTS], point[-8:]
    return vehicle_dynamics_st(list(x), list(u), commonroad_parameters(theta))


def test_the_committed_file_is_up_to_date(tmp_path):
    path = generate(MODEL, tmp_path, model_path=ROOT / "models" / "car.py")
    assert path.read_bytes() == (ROOT / "generated" / "car.py").read_bytes()


def test_the_names_are_commonroads_in_its_order():
    assert MODULE.STATES == ("sx", "sy", "delta", "v", "psi", "psi_dot", "beta")
    assert MODULE.INPUTS == ("v_delta", "a_long")
    assert MODULE.PARAMETERS == ("a", "b", "h_s", "m", "I_z", "mu", "C_Sf", "C_Sr")
    assert MODULE.STATE_DOMAIN[3] == (0.0, float("inf"))
    assert MODULE.COMPILABLE is True


def test_the_course_over_ground_is_a_derived_reading_of_the_heading_modulo_2_pi():
    assert MODULE.DERIVED["course"]["target"] == "psi"
    assert MODULE.DERIVED["course"]["period"] == 2 * math.pi
    railway = load_module(ROOT / "generated" / "railway.py")
    assert "period" not in railway.DERIVED["acceleration"]


def test_the_parameters_are_commonroads_vehicle_2():
    assert VEHICLE2["a"] == PACKAGE.a and VEHICLE2["b"] == PACKAGE.b
    assert VEHICLE2["h_s"] == PACKAGE.h_s and VEHICLE2["m"] == PACKAGE.m
    assert VEHICLE2["I_z"] == PACKAGE.I_z and VEHICLE2["mu"] == PACKAGE.tire.p_dy1
    assert VEHICLE2["C_Sf"] == VEHICLE2["C_Sr"] == -PACKAGE.tire.p_ky1 / PACKAGE.tire.p_dy1


#: Speeds (m/s) the transcription is checked at: standstill, both sides of the
#: kinematic switch (0.1) and of v_switch (7.319), past v_max (50.8).
SPEEDS = [0.0, 0.03, 0.0999, 0.1, 0.1001, 2.0, 7.0, 7.319, 7.4, 30.0, 50.8, 52.0]


@pytest.mark.parametrize("speed", SPEEDS, ids=[f"v={s:g}" for s in SPEEDS])
def test_the_model_is_commonroads_vehicle_dynamics_st(speed):
    rng = np.random.default_rng(int(speed * 1e4))
    for _ in range(40):
        x = [*rng.uniform(-50, 50, 2), rng.uniform(-1.1, 1.1), speed, rng.uniform(-7, 7),
             rng.uniform(-1, 1), rng.uniform(-0.3, 0.3)]
        x[2] = rng.choice([x[2], 1.066, -1.066])  # the steering limits themselves too
        u = [rng.choice([rng.uniform(-0.6, 0.6), 0.4, -0.4, 0.0]), rng.uniform(-14, 14)]
        theta = NOMINAL * rng.uniform(0.95, 1.05, 8)
        theta[7] = theta[6]
        point = np.array([*x, *u, *theta])
        ours = RATES(*point)
        theirs = commonroad_rate(point)
        assert np.allclose(ours, theirs, rtol=1e-12, atol=1e-12), (point, ours, theirs)


def span(draw, low, high, widths):
    start = draw(st.floats(low, high))
    return start, start + draw(st.sampled_from(widths))


@st.composite
def car_boxes(draw):
    """Boxes of the car's domain: any speed to 50 m/s (standstill and the switch
    drawn often), steering to its limits, inputs across their limits."""
    kind = draw(st.sampled_from(["standstill", "switch", "moving"]))
    if kind == "standstill":  # v touching 0
        v = (0.0, draw(st.sampled_from([0.0, 0.02, 0.05, 0.1, 0.15])))
    elif kind == "switch":  # v straddling (or touching) 0.1
        v = span(draw, 0.05, 0.1, [0.0, 0.002, 0.02, 0.1])
    else:
        v = span(draw, 0.1, 50.0, [0.0, 0.01, 0.1, 1.0])
    d_lo = draw(st.floats(-1.066, 1.06))
    delta = (d_lo, min(d_lo + draw(st.sampled_from([0.0, 0.005, 0.05])), 1.066))
    box = [
        span(draw, -100.0, 100.0, [0.0, 3.0]),
        span(draw, -100.0, 100.0, [0.0, 3.0]),
        delta,
        v,
        span(draw, -7.0, 7.0, [0.0, 0.05, 1.0, 6.3]),
        span(draw, -1.0, 1.0, [0.0, 0.01, 0.2]),
        span(draw, -0.3, 0.3, [0.0, 0.01, 0.1]),
        span(draw, -0.6, 0.6, [0.0, 0.01, 0.2]),
        span(draw, -13.0, 13.0, [0.0, 0.1, 2.0]),
    ]
    for name, nominal in VEHICLE2.items():
        spread = SPREAD[name] * draw(st.sampled_from([0.0, 0.5, 1.0]))
        box.append((nominal * (1 - spread), nominal * (1 + spread)))
    box[-1] = box[-2]  # C_Sr spans C_Sf's interval (CommonRoad has one C_S)
    return np.array([b[0] for b in box]), np.array([b[1] for b in box])


def face_points(index: int, side: str, lo: np.ndarray, hi: np.ndarray, rng, samples: int):
    """Random points and random vertices of the face x_index = lo (or hi), C_Sf = C_Sr."""
    points = rng.uniform(lo, hi, (samples, lo.size))
    vertices = np.where(rng.random((samples, lo.size)) < 0.5, lo, hi)
    points = np.vstack([points, vertices])
    points[:, index] = lo[index] if side == "lo" else hi[index]
    points[:, -1] = points[:, -2]
    return points


@settings(max_examples=60, deadline=None)
@given(car_boxes(), st.integers(0, 2**32 - 1))
def test_commonroads_rates_lie_between_the_bounds_on_every_face(box, seed):
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(MODULE, MODEL, lo, hi)
    for i, state in enumerate(MODEL.states):
        for side in ("lo", "hi"):
            points = face_points(i, side, lo, hi, rng, 20)
            values = np.array([commonroad_rate(point)[i] for point in points])
            scale = TOLERANCE * (1.0 + np.max(np.abs(values)))
            if side == "lo":
                assert dlo[i] <= np.min(values) + scale, f"d{state}/dt lower on {lo}, {hi}"
            else:
                assert dhi[i] >= np.max(values) - scale, f"d{state}/dt upper on {lo}, {hi}"


def vehicle_box(x_centre, x_half, inputs):
    """(x_lo, x_hi, u_lo, u_hi, th_lo, th_hi): a state box, inputs, parameters +-3/5 %."""
    spread = np.array([SPREAD[name] for name in VEHICLE2])
    centre, half = np.array(x_centre, float), np.array(x_half, float)
    u_lo, u_hi = (np.array(side, float) for side in zip(*inputs, strict=True))
    x_lo, x_hi = centre - half, centre + half
    x_lo[3] = max(x_lo[3], 0.0)
    return x_lo, x_hi, u_lo, u_hi, NOMINAL * (1 - spread), NOMINAL * (1 + spread)


#: (id, state box centre and half-widths, inputs (lo, hi), horizon in s): driving,
#: cornering, braking, and standstill starts whose speed crosses the switch.
TRAJECTORIES = [
    pytest.param(
        [0, 0, 0.02, 15, 0.3, 0.1, 0.005], [1.5, 1.5, 0.005, 0.1, 0.05, 0.01, 0.01],
        [(-0.005, 0.005), (0.45, 0.55)], 1.0, id="15 m/s",
    ),
    pytest.param(
        [0, 0, -0.1, 8, -2.0, -0.3, -0.02], [1, 1, 0.002, 0.05, 0.02, 0.01, 0.005],
        [(0.02, 0.03), (-1.05, -0.95)], 1.0, id="8 m/s braking in a bend",
    ),
    pytest.param(
        [0, 0, 0.05, 0.025, 1.0, 0.0, 0.0], [0.5, 0.5, 0.005, 0.025, 0.05, 0.005, 0.005],
        [(0.01, 0.02), (0.45, 0.55)], 0.5, id="standstill start",
    ),
    pytest.param(
        [0, 0, 0.0, 0.1, 0.0, 0.0, 0.0], [0.5, 0.5, 0.005, 0.02, 0.05, 0.005, 0.005],
        [(-0.005, 0.005), (0.0, 0.1)], 0.5, id="straddling the switch",
    ),
]


@pytest.mark.parametrize(("centre", "half", "inputs", "horizon"), TRAJECTORIES)
def test_commonroads_trajectories_stay_inside_propagate(centre, half, inputs, horizon):
    predictor = load_predictor(ROOT / "generated" / "car.py")
    box = vehicle_box(centre, half, inputs)
    x_lo, x_hi = predictor.propagate(0.0, horizon, *box)
    rng = np.random.default_rng(3)
    lo = np.concatenate([box[0], box[2], box[4]])
    hi = np.concatenate([box[1], box[3], box[5]])
    for _ in range(6):
        point = rng.uniform(lo, hi)
        point[-1] = point[-2]
        u, theta = list(point[N_STATES : N_STATES + N_INPUTS]), point[-8:]
        p = commonroad_parameters(theta)
        solution = solve_ivp(
            lambda _t, x, u=u, p=p: vehicle_dynamics_st(list(x), u, p),
            (0.0, horizon), point[:N_STATES], method="LSODA", rtol=1e-10, atol=1e-12,
        )
        assert solution.success, solution.message
        end = solution.y[:, -1]
        assert np.all(solution.y[3] >= 0.0)  # forward driving: the model's domain
        slack = 1e-6 * (1 + np.abs(end))
        outside = (end < x_lo - slack) | (end > x_hi + slack)
        assert not outside.any(), (np.array(MODULE.STATES)[outside], end, x_lo, x_hi)


def test_the_sensors_declare_the_scenarios_rates_and_windows():
    scenario = NAMESPACE["scenario"]
    declared = {s.name: (s.quantity, s.rate, s.half_width) for s in scenario.sensors}
    assert declared == NAMESPACE["SENSORS"]
    assert declared["gnss_course"][0] == "course"


def test_truth_inputs_log_intervals_around_a_cruise_controller():
    inputs = NAMESPACE["truth_inputs"]
    half = NAMESPACE["INPUT_HALF_WIDTH"]
    slow = inputs(0.0, {"v": 0.0, "delta": 0.0})
    cruising = inputs(0.0, {"v": NAMESPACE["CRUISE_SPEED"], "delta": 0.0})
    for logged in (slow, cruising):
        for name, (lo, hi, confidence) in logged.items():
            assert hi - lo == pytest.approx(2 * half[name])
            assert confidence == NAMESPACE["INPUT_CONFIDENCE"]
    assert sum(slow["a_long"][:2]) / 2 == pytest.approx(2.0)  # accelerating, at its limit
    assert sum(cruising["a_long"][:2]) / 2 == pytest.approx(0.0)


def test_the_scenario_declares_its_certain_bounds():
    scenario = NAMESPACE["scenario"]
    assert scenario.bounds == NAMESPACE["CERTAIN_BOUNDS"]
    # an angle needs none; the steering angle's domain is finite (and proved
    # invariant: tests/test_invariance.py)
    assert set(scenario.bounds) == set(MODULE.STATES) - {"psi", "delta"}
