"""The railway vehicle of Goffaux, Remy & Vande Wouwer (2013), section 4.

States: position ``p`` (m), speed ``v`` (m/s), track slope ``alpha`` (rad).
Input: traction force ``Fj`` (kN). Parameters (Table 1 of the paper,
Eurostar with 20 vehicles): mass ``M`` (t), gravity ``g`` (m/s^2) and the
resistance coefficients ``A`` (kN), ``B`` (t/s), ``C`` (t/m), so that
kN / t = m/s^2. Table ``r`` is the track's slope rate d alpha / dp (rad/m).

Three accelerometers measure dv/dt; the model declares how such a reading
``a`` turns into a slope (paper eqs. 30-32).
"""

import sympy as sp

from cdci_gen import Derived, Model

p, v, alpha, Fj = sp.symbols("p v alpha Fj")
M, A, B, C, g = sp.symbols("M A B C g")
a = sp.Symbol("a")  # an accelerometer reading, m/s^2
r = sp.Function("r")

dv_dt = (Fj - A - B * v - C * v**2) / M - g * sp.sin(alpha)

model = Model(
    name="railway",
    states=[p, v, alpha],
    rhs=[v, dv_dt, r(p) * v],
    inputs=[Fj],
    parameters=[M, A, B, C, g],
    tables=[r],
    domain={
        v: (0, sp.oo),
        alpha: (-sp.pi / 2, sp.pi / 2),
        M: (0, sp.oo),
        g: (0, sp.oo),
        A: (0, sp.oo),
        B: (0, sp.oo),
        C: (0, sp.oo),
    },
    derived=[
        Derived(
            "acceleration",
            reading=a,
            measures=dv_dt,
            target=alpha,
            inverse=sp.asin((Fj - A - B * v - C * v**2 - M * a) / (g * M)),
        )
    ],
    units={p: "m", v: "m/s", alpha: "rad", Fj: "kN", M: "t", A: "kN", B: "t/s", C: "t/m",
           g: "m/s²", "acceleration": "m/s²"},
)

# --- scenario: the paper's numerical study (section 4.2.3; docs/railway-study.md). Sensor
# confidences (1 - 1e-4 in the study) come with each reading of the log. ---

from cdci_gen.observer import Scenario, Sensor  # noqa: E402

scenario = Scenario(
    model,
    sensors=[
        # every sensor reads at 1 Hz; half-windows: the paper's 5 m, 1 m/s and 0.1 m/s^2
        # windows (section 4.2.3), for simulating them (cdci-gen simulate, coverage)
        Sensor("gps", state="p", rate=1.0, half_width=2.5),
        Sensor("radar", state="v", rate=1.0, half_width=0.5),
        Sensor("acc1", derived="acceleration", rate=1.0, half_width=0.05),
        Sensor("acc2", derived="acceleration", rate=1.0, half_width=0.05),
        Sensor("acc3", derived="acceleration", rate=1.0, half_width=0.05),
    ],
    inputs=["Fj"],
    initial={"p": (-10.0, 10.0), "v": (0.0, 0.1), "alpha": (-0.05, 0.05)},
    initial_confidence=1 - 1e-4,
    parameters={"M": 816.0, "A": 4.82, "B": 0.23508, "C": 0.013608, "g": 10.0},
    # alpha at 1 - 2e-4, not the paper's 1 - 1e-4: the slope derived from the
    # accelerometers has risk 1e-4 + 2e-8 (section 4.2.3), which the paper accepts
    # at 1 - 1e-4 only by rounding. cdci-gen never rounds a risk down, so at
    # 1 - 1e-4 only the union with the prediction qualifies and the slope interval
    # never tightens. Every reported risk stays what the rules give.
    objectives={"p": 1 - 1e-4, "v": 1 - 1e-4, "alpha": 1 - 2e-4, "acceleration": 1 - 1e-6},
    correction="aware",
)


# --- truth inputs for simulating the railway (cdci-gen simulate; docs/simulation.md) ---

import numpy as np  # noqa: E402

CRUISE_SPEED = 40.0  # m/s, 144 km/h


def truth_inputs(t, x):
    """The railway study's speed controller (docs/railway-study.md): the traction force
    Fj (kN) asking for dv/dt = 0.1 (40 - v), clipped to [-0.5, 0.3] m/s^2, resistance
    and gravity compensated from the true speed and slope with Table 1's values; logged
    as the point it is (the truth knows it exactly)."""
    par = scenario.parameters
    mass, gravity = par["M"].lower, par["g"].lower
    v, alpha = x["v"], x["alpha"]
    wanted = np.clip(0.1 * (CRUISE_SPEED - v), -0.5, 0.3)
    force = (mass * wanted + par["A"].lower + par["B"].lower * v + par["C"].lower * v**2
             + mass * gravity * np.sin(alpha))
    return {"Fj": (force, force)}
