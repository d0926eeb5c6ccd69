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
)
