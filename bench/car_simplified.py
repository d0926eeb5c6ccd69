"""CommonRoad's single-track car (models/car.py) with its two long rates simplified by hand.

The same model (states, inputs, parameters, domain, the same functions):
only the dynamic branches of d psi_dot / dt and d beta / dt are rewritten,
as an engineer would before handing them to an interval generator. Common
factors taken out, the states kept collected (docs/architecture.md: collected
by axle, beta occurs twice with nearly opposite coefficients and the bounds
blow up along a trajectory):

    psi_dot' = mu m / (I_z (a + b)) * ((b C_Sr F_R - a C_Sf F_F) beta + a C_Sf F_F delta
                                       - (a^2 C_Sf F_F + b^2 C_Sr F_R) psi_dot / v)
    beta'    = (mu (b C_Sr F_R - a C_Sf F_F) / (v^2 (a + b)) - 1) psi_dot
               + mu / (v (a + b)) * (C_Sf F_F delta - (C_Sr F_R + C_Sf F_F) beta)

with the axle loads F_F = g b - u1 h_s, F_R = g a + u1 h_s (u1 the limited
acceleration). The kinematic branches (below 0.1 m/s) and the other rates
are models/car.py's. The baseline of bench/bench_simplify.py: the generator
on models/car.py should give a predictor as fast and as tight as this one.
"""

import sympy as sp

from cdci_gen import Model
from cdci_gen.builtin import model_file
from cdci_gen.model.loading import load_model_file

car = load_model_file(model_file("car"))
g = car["G"]
a, b, h_s, m, I_z, mu, C_Sf, C_Sr = car["model"].parameters
delta, v, psi_dot, beta = (sp.Symbol(name) for name in ("delta", "v", "psi_dot", "beta"))
u1 = car["u1"]
F_F, F_R = g * b - u1 * h_s, g * a + u1 * h_s

yaw = mu * m / (I_z * (a + b)) * (
    (b * C_Sr * F_R - a * C_Sf * F_F) * beta
    + a * C_Sf * F_F * delta
    - (a**2 * C_Sf * F_F + b**2 * C_Sr * F_R) * psi_dot / v
)
slip = (mu * (b * C_Sr * F_R - a * C_Sf * F_F) / (v**2 * (a + b)) - 1) * psi_dot + mu / (
    v * (a + b)
) * (C_Sf * F_F * delta - (C_Sr * F_R + C_Sf * F_F) * beta)

dynamic = [*car["dynamic"][:5], yaw, slip]
model = Model(
    name="car_simplified",
    states=car["model"].states,
    rhs=[car["switched"](k, d) for k, d in zip(car["kinematic"], dynamic, strict=True)],
    inputs=car["model"].inputs,
    parameters=car["model"].parameters,
    domain=car["model"].domain,
)
