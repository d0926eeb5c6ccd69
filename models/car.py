"""CommonRoad's single-track car (vehicle 2, a BMW 320i), forward driving.

The single-track model of Althoff, Koschi, Manzinger, "CommonRoad: Vehicle
Models" (version 2020a, 2020), section 5, as its authors publish it in
``vehiclemodels`` 3.0.2 (``pip install commonroad-vehicle-models==3.0.2``).
Transcribed from that package's source, term by term:

- the dynamic branch from ``vehicle_dynamics_st.py`` (reference point at the
  centre of gravity; linear tire forces with the axle loads shifted by the
  longitudinal acceleration through the centre of gravity's height ``h_s``);
- the switch below |v| < 0.1 m/s to the kinematic single-track model with
  reference point at the centre of gravity (``utils/vehicle_dynamics_ks_cog.py``)
  and the rates of psi_dot and beta that ``vehicle_dynamics_st.py`` appends
  to it there, the slip angle of the position rates then being the kinematic
  one, atan(tan(delta) b / (a + b)), and the heading rate v cos(that)
  tan(delta) / (a + b). The expression of d beta / dt is the package's as
  written, including its factor (tan(delta)**2 b / (a + b))**2;
- the input limits of ``utils/steering_constraints.py`` (steering angle in
  [-1.066, 1.066] rad, steering rate in [-0.4, 0.4] rad/s) and
  ``utils/acceleration_constraints.py`` (|a_long| <= 11.5 m/s^2, above
  v_switch = 7.319 m/s at most 11.5 v_switch / v, no acceleration past
  v_max = 50.8 m/s nor deceleration below v_min = -13.9 m/s), each a
  Piecewise with the package's branch order and comparisons;
- the equivalent parameters of ``vehicle_dynamics_st.py``: mu = p_dy1,
  C_Sf = C_Sr = -p_ky1 / p_dy1 (``parameters/parameters_tire.yaml``), the
  lengths, height, mass and inertia of ``parameters/parameters_vehicle2.yaml``
  (:data:`VEHICLE2`), g = 9.81 m/s^2.

States, in CommonRoad's order: position ``sx``, ``sy`` (m, of the centre of
gravity, earth-fixed), steering angle ``delta`` (rad), speed ``v`` (m/s, at
the centre of gravity), heading ``psi`` (rad; unwrapped), yaw rate
``psi_dot`` (rad/s), slip angle ``beta`` (rad, at the centre of gravity).
Inputs: steering rate ``v_delta`` (rad/s), longitudinal acceleration
``a_long`` (m/s^2), both before the input limits. Parameters: distances of
the centre of gravity to the front and rear axles ``a``, ``b`` (m), its
height ``h_s`` (m), mass ``m`` (kg), yaw inertia ``I_z`` (kg m^2), friction
coefficient ``mu`` and cornering stiffness coefficients ``C_Sf``, ``C_Sr``
(1/rad).

Forward driving: the domain is v >= 0 (the dynamic branch's 1/v terms are
those of a car moving forward; a reversing car is outside the model). The
steering angle's domain [-1.066, 1.066] rad is the steering limit, which the
steering constraint keeps invariant.

The derived reading ``course``: the course over ground psi + beta of a GNSS
receiver, read modulo 2 pi (``period``), turned into the heading psi =
course - beta.

Two spellings differ from the package's text, not in value. The switch
|v| < 0.1 is written v < 0.1, its value on the domain v >= 0: with the
absolute value the generator (whose strategy for absolute values does not
read the domain) emitted bounds of 83 216 instructions against 11 983,
77 ms of CPU per simulated second of ``propagate`` against 5.5 ms, for the
same widths, and refused boxes holding v = 0. The positive acceleration
limit a_max v_switch / v, taken where v > v_switch, is written
a_max v_switch / max(v, v_switch), the same value wherever it is taken: the
generator folds the nested Piecewise into the comparison
a_long >= a_max v_switch / v and evaluates it on boxes where v <= v_switch
too, so that with the division as published every box holding v = 0 was
refused (a division by an interval holding 0).
tests/test_car.py checks the generated bounds against the package's own
``vehicle_dynamics_st``.
"""

import sympy as sp

from cdci_gen import Derived, Model

sx, sy, delta, v, psi, psi_dot, beta = sp.symbols("sx sy delta v psi psi_dot beta")
v_delta, a_long = sp.symbols("v_delta a_long")
a, b, h_s, m, I_z, mu, C_Sf, C_Sr = sp.symbols("a b h_s m I_z mu C_Sf C_Sr")
course = sp.Symbol("course")  # a course-over-ground reading, rad

G = sp.Rational("9.81")
"""Gravity in ``vehicle_dynamics_st.py`` (m/s^2)."""

V_KINEMATIC = sp.Rational("0.1")
"""Below this |v| (m/s) ``vehicle_dynamics_st`` uses the kinematic model."""

STEERING = {"min": "-1.066", "max": "1.066", "v_min": "-0.4", "v_max": "0.4"}
"""``parameters_vehicle2.yaml`` steering: angle limits (rad), rate limits (rad/s)."""

LONGITUDINAL = {"v_min": "-13.9", "v_max": "50.8", "v_switch": "7.319", "a_max": "11.5"}
"""``parameters_vehicle2.yaml`` longitudinal: speeds (m/s), acceleration limit (m/s^2)."""

VEHICLE2 = {
    "a": 1.1561957064,
    "b": 1.4227170936,
    "h_s": 0.61373004,
    "m": 1093.2952334674046,
    "I_z": 1791.5995300122856,
    "mu": 1.0489,
    "C_Sf": 21.92 / 1.0489,
    "C_Sr": 21.92 / 1.0489,
}
"""Vehicle 2's values (m, m, m, kg, kg m^2, -, 1/rad, 1/rad): mu = p_dy1,
C_S = -p_ky1 / p_dy1 with p_dy1 = 1.0489, p_ky1 = -21.92."""


def _limits(table: dict[str, str]) -> dict[str, sp.Rational]:
    return {key: sp.Rational(value) for key, value in table.items()}


def steering_constraints(steering_angle: sp.Expr, steering_velocity: sp.Expr) -> sp.Expr:
    """``utils/steering_constraints.py``: the steering rate after the limits (rad/s)."""
    p = _limits(STEERING)
    limit_reached = sp.Or(
        sp.And(steering_angle <= p["min"], steering_velocity <= 0),
        sp.And(steering_angle >= p["max"], steering_velocity >= 0),
    )
    return sp.Piecewise(
        (0, limit_reached),
        (p["v_min"], steering_velocity <= p["v_min"]),
        (p["v_max"], steering_velocity >= p["v_max"]),
        (steering_velocity, True),
    )


def acceleration_constraints(velocity: sp.Expr, acceleration: sp.Expr) -> sp.Expr:
    """``utils/acceleration_constraints.py``: the acceleration after the limits (m/s^2)."""
    p = _limits(LONGITUDINAL)
    # posLimit = a_max v_switch / v if v > v_switch else a_max, written as one
    # expression (the same function; see the module docstring)
    pos_limit = sp.Piecewise(
        (p["a_max"] * p["v_switch"] / sp.Max(velocity, p["v_switch"]), velocity > p["v_switch"]),
        (p["a_max"], True),
    )
    limit_reached = sp.Or(
        sp.And(velocity <= p["v_min"], acceleration <= 0),
        sp.And(velocity >= p["v_max"], acceleration >= 0),
    )
    return sp.Piecewise(
        (0, limit_reached),
        (-p["a_max"], acceleration <= -p["a_max"]),
        (pos_limit, acceleration >= pos_limit),
        (acceleration, True),
    )


u0 = steering_constraints(delta, v_delta)
u1 = acceleration_constraints(v, a_long)
lwb = a + b

# vehicle_dynamics_st, |v| >= 0.1: the dynamic single-track model
dynamic = [
    v * sp.cos(beta + psi),
    v * sp.sin(beta + psi),
    u0,
    u1,
    psi_dot,
    -mu * m / (v * I_z * (b + a))
    * (a**2 * C_Sf * (G * b - u1 * h_s) + b**2 * C_Sr * (G * a + u1 * h_s))
    * psi_dot
    + mu * m / (I_z * (b + a))
    * (b * C_Sr * (G * a + u1 * h_s) - a * C_Sf * (G * b - u1 * h_s))
    * beta
    + mu * m / (I_z * (b + a)) * a * C_Sf * (G * b - u1 * h_s) * delta,
    (mu / (v**2 * (b + a)) * (C_Sr * (G * a + u1 * h_s) * b - C_Sf * (G * b - u1 * h_s) * a) - 1)
    * psi_dot
    - mu / (v * (b + a)) * (C_Sr * (G * a + u1 * h_s) + C_Sf * (G * b - u1 * h_s)) * beta
    + mu / (v * (b + a)) * (C_Sf * (G * b - u1 * h_s)) * delta,
]

# |v| < 0.1: vehicle_dynamics_ks_cog, then the rates vehicle_dynamics_st appends
beta_ks = sp.atan(sp.tan(delta) * b / lwb)
d_beta = (b * u0) / (lwb * sp.cos(delta) ** 2 * (1 + (sp.tan(delta) ** 2 * b / lwb) ** 2))
dd_psi = (
    1
    / lwb
    * (
        u1 * sp.cos(beta) * sp.tan(delta)
        - v * sp.sin(beta) * d_beta * sp.tan(delta)
        + v * sp.cos(beta) * u0 / sp.cos(delta) ** 2
    )
)
kinematic = [
    v * sp.cos(beta_ks + psi),
    v * sp.sin(beta_ks + psi),
    u0,
    u1,
    v * sp.cos(beta_ks) * sp.tan(delta) / lwb,
    dd_psi,
    d_beta,
]


def switched(kinematic_rate: sp.Expr, dynamic_rate: sp.Expr) -> sp.Expr:
    """``vehicle_dynamics_st``'s switch: kinematic below |v| < 0.1 m/s, dynamic above."""
    if kinematic_rate == dynamic_rate:
        return dynamic_rate
    return sp.Piecewise((kinematic_rate, v < V_KINEMATIC), (dynamic_rate, True))


STEERING_LIMIT = sp.Rational(STEERING["max"])

model = Model(
    name="car",
    states=[sx, sy, delta, v, psi, psi_dot, beta],
    rhs=[switched(k, d) for k, d in zip(kinematic, dynamic, strict=True)],
    inputs=[v_delta, a_long],
    parameters=[a, b, h_s, m, I_z, mu, C_Sf, C_Sr],
    domain={
        v: (0, sp.oo),
        delta: (-STEERING_LIMIT, STEERING_LIMIT),
        **{q: (0, sp.oo) for q in (a, b, h_s, m, I_z, mu, C_Sf, C_Sr)},
    },
    derived=[
        Derived(
            "course",
            reading=course,
            measures=psi + beta,
            target=psi,
            inverse=course - beta,
            period=2 * sp.pi,
        )
    ],
)

# --- scenario: the car study (docs/car-study.md). GNSS position and course over
# ground, wheel speed, gyro and steering angle; each reading's confidence comes
# with it in the log (1 - 1e-4 in the study), each input row at 1 - 1e-6. ---

import math  # noqa: E402

import numpy as np  # noqa: E402

from cdci_gen.observer import Scenario, Sensor  # noqa: E402

SENSORS = {
    "gnss_x": ("sx", 10.0, 1.5),
    "gnss_y": ("sy", 10.0, 1.5),
    "gnss_course": ("course", 10.0, 0.02),
    "wheel_speed": ("v", 50.0, 0.1),
    "gyro": ("psi_dot", 100.0, 0.01),
    "steering": ("delta", 100.0, 0.005),
}
"""Channel -> (what it reads: a state or the derived ``course``, readings per
second, half-width of its window in the quantity's unit). The course is read
only while v >= COURSE_FROM_SPEED (below, a GNSS receiver's course is noise)."""

COURSE_FROM_SPEED = 2.0
"""The course over ground is read only at or above this speed (m/s), as in the
study (``cdci_gen.studies.car.simulate``): the scenario's ``reads_while``."""

SENSOR_CONFIDENCE = 1 - 1e-4
"""Confidence of every sensor reading in the study's logs."""

INPUT_CONFIDENCE = 1 - 1e-6
"""Confidence of every input row in the study's logs."""

PARAMETER_SPREAD = {"a": 0.03, "b": 0.03, "h_s": 0.03, "m": 0.03, "I_z": 0.03,
                    "mu": 0.05, "C_Sf": 0.05, "C_Sr": 0.05}
"""Each parameter interval holds vehicle 2's value times 1 -+ this (the tire
coefficients mu, C_Sf, C_Sr +-5 %, the rest +-3 %)."""

PARAMETER_CONFIDENCE = 1 - 1e-6
"""Confidence of each parameter interval."""

CERTAIN_BOUNDS = {
    "sx": (-2e7, 2e7),
    "sy": (-2e7, 2e7),
    "v": (0.0, 70.0),
    "psi_dot": (-3.0, 3.0),
    "beta": (-0.5, 0.5),
}
"""Bounds that hold with certainty (risk 0): finite-memory horizons start
from them instead of the whole past (``Scenario(bounds=)``,
docs/correction.md "Finite memory"; with horizons off they change nothing).
Positions: within the Earth's size (m). v: forward
driving, the acceleration limit stops at 50.8 m/s (m/s). psi_dot: the kinematic
limit v tan(1.066) / (a + b) and the friction limit mu g / v meet at 2.7 rad/s.
beta: a slip angle past 0.5 rad is a spin, outside the model's linear tires.
psi: none needed, an angle is certain on any interval of width 2 pi."""

MEMORY = {"horizon": 3.0, "faults": 2, "horizon_stride": 1.0, "horizon_unit": "seconds",
          "horizon_classes": "any"}
"""Finite memory (docs/correction.md 6c): estimates from the readings of the
last 2 to 3 seconds only (horizons of 3 s, one starting every second),
started from CERTAIN_BOUNDS, at most two of the window's readings assumed
failed, one failure class for every reading (3 boxes a horizon). At about
280 readings a second at 1e-4 the window's risk is about P(more than 2 of
840 fail) = 9e-5 plus the input rows' and parameters' 7e-5, whatever the
log's length; with the rule alone the heading's and the slip angle's risk
is 0.8 after a minute. Why these (bench/bench_car.py, docs/car-study.md):
beta and psi are never read alone, they contract from their certain bounds
at the slip dynamics' rate (about 215 / v per second: 6.5 /s at 120 km/h),
so at highway speed a 1-s window leaves them wide (beta 0.016, psi 0.067
rad median); q = 2 lets the window be 3 s at a third of the risk of q = 1
over 1 s, and one class for every reading costs 3 boxes a horizon instead
of 28 (per quantity) for widths 4-10 % wider at equal T."""

scenario = Scenario(
    model,
    # the derived course is read modulo its period: readings in (-pi, pi]
    sensors=[
        Sensor(name, **{"derived" if quantity == "course" else "state": quantity},
               rate=rate, half_width=half_width,
               reads_while={"v": (COURSE_FROM_SPEED, math.inf)} if quantity == "course" else None)
        for name, (quantity, rate, half_width) in SENSORS.items()
    ],
    inputs=["v_delta", "a_long"],
    initial={
        "sx": (-5.0, 5.0),
        "sy": (-5.0, 5.0),
        "delta": (-0.05, 0.05),
        "v": (0.0, 40.0),
        "psi": (-math.pi, math.pi),
        "psi_dot": (-0.5, 0.5),
        "beta": (-0.1, 0.1),
    },
    initial_confidence=1 - 1e-4,
    parameters={
        name: (value * (1 - PARAMETER_SPREAD[name]), value * (1 + PARAMETER_SPREAD[name]),
               PARAMETER_CONFIDENCE)
        for name, value in VEHICLE2.items()
    },
    objectives={
        **{name: 1 - 1e-3 for name in ("sx", "sy", "delta", "v", "psi", "psi_dot", "beta")},
        "course": 1 - 1e-3,
    },
    correction="aware",
    bounds=CERTAIN_BOUNDS,
    **MEMORY,
)

INPUT_HALF_WIDTH = {"v_delta": 0.005, "a_long": 0.05}
"""Half-width of each logged input interval (rad/s, m/s^2): the actuators' accuracy."""

CRUISE_SPEED = 15.0
"""The speed ``truth_inputs`` holds (m/s)."""


def truth_inputs(t: float, x: dict[str, float]) -> dict[str, tuple[float, float, float]]:
    """A drive for ``cdci-gen simulate car``: 15 m/s, steering weaving +-0.05 rad.

    A proportional speed controller (gain 0.5 /s, acceleration in [-3, 2]
    m/s^2) and a steering controller tracking 0.05 sin(0.2 t) rad (gain
    2 /s, within the steering rate limit); the true input is the middle of
    each logged interval (INPUT_HALF_WIDTH, confidence INPUT_CONFIDENCE).
    Written with numpy: ``x`` holds floats for one run, arrays over the runs
    of a coverage campaign (docs/simulation.md). The study's drives (urban,
    country road, highway) are in ``cdci_gen.studies.car``.
    """
    accel = np.clip(0.5 * (CRUISE_SPEED - x["v"]), -3.0, 2.0)
    steer = np.clip(2.0 * (0.05 * np.sin(0.2 * t) - x["delta"]), -0.3, 0.3)
    return {
        name: (value - INPUT_HALF_WIDTH[name], value + INPUT_HALF_WIDTH[name], INPUT_CONFIDENCE)
        for name, value in (("v_delta", steer), ("a_long", accel))
    }
