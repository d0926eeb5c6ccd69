"""A 3-DOF surface vessel (paper Remark 4.1; Fossen's manoeuvring model).

States: position ``x``, ``y`` (m, earth-fixed), heading ``psi`` (rad), surge
and sway speeds ``u``, ``v`` (m/s, body-fixed) and yaw rate ``r`` (rad/s).
Inputs: surge thrust ``tau_u`` (N) and yaw moment ``tau_r`` (N m).
Parameters: inertia including added mass ``m11``, ``m22`` (kg) and ``m33``
(kg m^2), linear damping ``d11``, ``d22`` (kg/s) and ``d33`` (kg m^2/s).

Kinematics rotate the body-fixed velocity into the earth frame; the
dynamics have a diagonal inertia, linear damping and Coriolis coupling:

    m11 du/dt = tau_u + m22 v r - d11 u
    m22 dv/dt = -m11 u r - d22 v
    m33 dr/dt = tau_r + (m11 - m22) u v - d33 r

The x and y rates, u cos(psi) - v sin(psi) and u sin(psi) + v cos(psi), are
not monotone (Remark 4.1): their exact bounds come from analytic candidates.
"""

import sympy as sp

from cdci_gen import Model

x, y, psi, u, v, r = sp.symbols("x y psi u v r")
tau_u, tau_r = sp.symbols("tau_u tau_r")
m11, m22, m33, d11, d22, d33 = sp.symbols("m11 m22 m33 d11 d22 d33")

model = Model(
    name="vessel",
    states=[x, y, psi, u, v, r],
    rhs=[
        u * sp.cos(psi) - v * sp.sin(psi),
        u * sp.sin(psi) + v * sp.cos(psi),
        r,
        (tau_u + m22 * v * r - d11 * u) / m11,
        (-m11 * u * r - d22 * v) / m22,
        (tau_r + (m11 - m22) * u * v - d33 * r) / m33,
    ],
    inputs=[tau_u, tau_r],
    parameters=[m11, m22, m33, d11, d22, d33],
    domain={
        m11: (0, sp.oo),
        m22: (0, sp.oo),
        m33: (0, sp.oo),
        d11: (0, sp.oo),
        d22: (0, sp.oo),
        d33: (0, sp.oo),
    },
    units={x: "m", y: "m", psi: "rad", u: "m/s", v: "m/s", r: "rad/s", tau_u: "N",
           tau_r: "N m", m11: "kg", m22: "kg", m33: "kg m²", d11: "kg/s", d22: "kg/s",
           d33: "kg m²/s"},
)

# --- scenario: the vessel study (docs/vessel-study.md). Cybership II, a 1:70 model
# supply ship (Skjetne, Fossen & Kokotovic 2004), parameters known to +-5 %; each
# sensor reading comes with its confidence in the log. ---

import math  # noqa: E402

from cdci_gen.observer import Scenario, Sensor  # noqa: E402

CYBERSHIP_II = {"m11": 25.8, "m22": 33.8, "m33": 2.76, "d11": 0.72, "d22": 0.86, "d33": 1.90}
"""Inertia (kg, kg m^2) and linear damping (kg/s, kg m^2/s) of Cybership II."""

PARAMETER_SPREAD = 0.05
"""Each parameter interval holds its Cybership II value +-5 %."""

PARAMETER_CONFIDENCE = 1 - 1e-6
"""Confidence of each parameter interval."""

scenario = Scenario(
    model,
    sensors=[
        # rates (Hz) and half-windows of the vessel study (docs/vessel-study.md)
        Sensor("gnss_x", state="x", rate=1.0, half_width=0.5),
        Sensor("gnss_y", state="y", rate=1.0, half_width=0.5),
        # readings in (-pi, pi]; the heading estimate stays unwrapped (docs/observer.md)
        Sensor("compass", state="psi", period=2 * math.pi, rate=10.0, half_width=0.025),
        Sensor("log_u", state="u", rate=2.0, half_width=0.02),
        Sensor("log_v", state="v", rate=2.0, half_width=0.02),
        Sensor("gyro", state="r", rate=10.0, half_width=0.01),
    ],
    inputs=["tau_u", "tau_r"],
    initial={
        "x": (-5.0, 5.0),
        "y": (-5.0, 5.0),
        "psi": (-0.2, 0.2),
        "u": (0.0, 0.3),
        "v": (-0.1, 0.1),
        "r": (-0.1, 0.1),
    },
    initial_confidence=1 - 1e-4,
    parameters={
        name: (value * (1 - PARAMETER_SPREAD), value * (1 + PARAMETER_SPREAD), PARAMETER_CONFIDENCE)
        for name, value in CYBERSHIP_II.items()
    },
    objectives={name: 1 - 1e-4 for name in ("x", "y", "psi", "u", "v", "r")},
    correction="aware",
)


# --- truth inputs for simulating the vessel (cdci-gen simulate; docs/simulation.md) ---

THRUST = 0.4
"""Surge thrust (N): about 0.55 m/s on a straight course."""

INPUT_SPREAD = 0.02
"""An input is logged as its true value +- 2 % (the actuators' accuracy)."""

INPUT_CONFIDENCE = 1 - 1e-6
"""Confidence of each logged input interval."""


def truth_inputs(t, x):
    """Constant thrust and a yaw moment 0.1 + 0.2 sin(2 pi t / 60) N m: the vessel turns
    on average 3 degrees a second, its heading crossing the compass's wrap at +-pi about
    a minute in; each input logged as its value +- 2 %."""
    yaw = 0.1 + 0.2 * math.sin(2 * math.pi * t / 60.0)
    return {
        name: (value - INPUT_SPREAD * abs(value), value + INPUT_SPREAD * abs(value),
               INPUT_CONFIDENCE)
        for name, value in (("tau_u", THRUST), ("tau_r", yaw))
    }
