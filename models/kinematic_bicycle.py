"""The kinematic single-track (bicycle) car of Rajamani (2012), sec. 2.2.

R. Rajamani, *Vehicle Dynamics and Control*, 2nd ed., Springer 2012,
eqs. (2.19)-(2.23), with front steering only (the kinematic model of
CommonRoad, "KS", takes the steering angle as a state instead). The tires
are assumed not to slip, so the velocity at the centre of gravity makes
the slip angle beta = atan(l_r tan(delta) / (l_f + l_r)) with the heading:

    dx/dt   = v cos(psi + beta)
    dy/dt   = v sin(psi + beta)
    dpsi/dt = v cos(beta) tan(delta) / (l_f + l_r)
    dv/dt   = a

States: position ``x``, ``y`` (m, earth-fixed) of the centre of gravity,
heading ``psi`` (rad) and speed ``v`` (m/s). Inputs: front steering angle
``delta`` (rad, within the steering limits of CommonRoad's vehicle 2,
+-1.066 rad) and acceleration ``a`` (m/s^2). Parameters: distances ``l_f``,
``l_r`` (m) from the centre of gravity to the front and rear axles
(vehicle 2: 1.156 m and 1.422 m).
"""

import sympy as sp

from cdci_gen import Model

x, y, psi, v = sp.symbols("x y psi v")
delta, a = sp.symbols("delta a")
l_f, l_r = sp.symbols("l_f l_r")

beta = sp.atan(l_r * sp.tan(delta) / (l_f + l_r))

#: The operating ranges the model is exercised on (bench/model_boxes.py, the tests):
#: per symbol, the range (SI units) random box centres are drawn from and the
#: largest half-width of a box (CommonRoad vehicle 2 lengths).
OPERATING_RANGES = {
    "x": (-50, 50, 2.0),
    "y": (-50, 50, 2.0),
    "psi": (-4, 4, 0.3),
    "v": (0, 30, 1.0),
    "delta": (-0.5, 0.5, 0.05),
    "a": (-3, 3, 0.5),
    "l_f": (1.1, 1.2, 0.02),
    "l_r": (1.4, 1.45, 0.02),
}

model = Model(
    name="kinematic_bicycle",
    states=[x, y, psi, v],
    rhs=[
        v * sp.cos(psi + beta),
        v * sp.sin(psi + beta),
        v * sp.cos(beta) * sp.tan(delta) / (l_f + l_r),
        a,
    ],
    inputs=[delta, a],
    parameters=[l_f, l_r],
    domain={
        delta: (-sp.Rational("1.066"), sp.Rational("1.066")),
        l_f: (0, sp.oo),
        l_r: (0, sp.oo),
    },
)
