"""CommonRoad's multi-body car as a new user transcribes it: issue 24's model.

``vehicle_dynamics_mb`` of ``vehiclemodels`` 3.0.2 (``pip install
commonroad-vehicle-models==3.0.2``; M. Althoff et al., "CommonRoad: Vehicle
Models", 2020, section 7), transcribed from that package's source line by
line, as a user who has it installed writes it: its 29 states in its
order (:data:`STATES`), its two inputs, the package's own parameter object
``parameters_vehicle2()`` read by the same attributes (``p.R_w``), so that
its floats are in the rates, and its tire formulas (``utils/tire_model.py``,
PAC2002) with vehicle 2's coefficients (:data:`TIRE`), g = 9.81. Every
``if`` of the package is a Piecewise with its comparison as written: the
kinematic switch ``abs(x[3]) < 0.1`` (of the slip angle, the slips, the
slip angles and the first six rates), the camber's ``sign``, the input
limits (``utils/steering_constraints.py``, ``utils/acceleration_constraints.py``),
the brake/engine split on the limited acceleration and the wheel rates'
``x < 0`` stop; the wheel speeds' ``u_w < 0`` clamps are ``Max(u_w, 0)``,
the same value (as a Piecewise, sympy folds the slips' ``1 / u_w`` into a
branch ``1 / 0 = zoo``). Nothing is simplified: the tire, suspension and
joint forces and the sums of forces are long subexpressions shared by many
rates. :data:`model`: 17 917 operations (tree count, ``budget.ops``), 923
distinct, the yaw rate's 4 601 the largest, 15 rates holding Piecewise
switches, some nested in others, no parameter, no state domain (a new
user's first try). :func:`symbolic_model`: the same with the 35 vehicle
parameters as symbols (30 581 operations, 937 distinct, 16 Piecewise
rates), the "many parameters" variant.

Not a committed model (its predictor is 1.5 MB): the model of
``bench/bench_generation.py --commonroad``, which measures its generation,
compilation and the soundness of its faces. :func:`package_rates` evaluates
the package's own ``vehicle_dynamics_mb`` at a point, the reference the
transcription is checked against (``tests/test_commonroad_mb.py``).
"""

import sympy as sp

from cdci_gen import Model

G = sp.Rational("9.81")
"""Gravity in ``vehicle_dynamics_mb.py`` (m/s^2)."""

V_KINEMATIC = sp.Rational("0.1")
"""Below this |x[3]| (m/s) the package uses the kinematic model."""

STATES = (
    "sx sy delta vx psi psi_dot phi phi_dot theta theta_dot vy z vz "
    "phi_f phi_dot_f vy_f z_f vz_f phi_r phi_dot_r vy_r z_r vz_r "
    "om_lf om_rf om_lr om_rr dy_f dy_r"
).split()
"""x1 ... x29 of ``vehicle_dynamics_mb.py``, in its order (its comments name them)."""

VEHICLE = (
    "m m_s m_uf m_ur a b I_Phi_s I_y_s I_z I_xz_s K_sf K_sdf K_sr K_sdr T_f T_r K_ras "
    "K_tsf K_tsr K_rad K_zt h_raf h_rar h_s I_uf I_ur I_y_w K_lt R_w T_sb T_se D_f D_r E_f E_r"
).split()
"""The vehicle parameters the rates read, named as in ``parameters_vehicle2``."""

POSITIVE = set("m m_s m_uf m_ur a b I_Phi_s I_y_s I_z K_sf K_sdf K_sr K_sdr T_f T_r".split())
POSITIVE |= set("K_ras K_rad K_zt h_s I_uf I_ur I_y_w K_lt R_w".split())

TIRE = {
    "p_cx1": "1.6411", "p_dx1": "1.1739", "p_dx3": "0", "p_ex1": "0.46403",
    "p_kx1": "22.303", "p_hx1": "0.0012297", "p_vx1": "-8.8098e-6", "r_bx1": "13.276",
    "r_bx2": "-13.778", "r_cx1": "1.2568", "r_ex1": "0.65225", "r_hx1": "0.0050722",
    "p_cy1": "1.3507", "p_dy1": "1.0489", "p_dy3": "-2.8821", "p_ey1": "-0.0074722",
    "p_ky1": "-21.92", "p_hy1": "0.0026747", "p_hy3": "0.031415", "p_vy1": "0.037318",
    "p_vy3": "-0.32931", "r_by1": "7.1433", "r_by2": "9.1916", "r_by3": "-0.027856",
    "r_cy1": "1.0719", "r_ey1": "-0.27572", "r_hy1": "5.7448e-6", "r_vy1": "-0.027825",
    "r_vy3": "-0.27568", "r_vy4": "12.12", "r_vy5": "1.9", "r_vy6": "-10.704",
}
"""``parameters_vehicle2().tire`` (PAC2002 coefficients of vehicle 2)."""

STEERING = {"min": "-1.066", "max": "1.066", "v_min": "-0.4", "v_max": "0.4"}
LONGITUDINAL = {"v_min": "-13.9", "v_max": "50.8", "v_switch": "7.319", "a_max": "11.5"}


def _tire(name: str) -> sp.Rational:
    return sp.Rational(TIRE[name])


def _sign(value: sp.Expr) -> sp.Expr:
    """``tire_model.sign``."""
    return sp.Piecewise((1, value > 0), (-1, value < 0), (0, True))


def formula_longitudinal(kappa, gamma, f_z):
    """``tire_model.formula_longitudinal`` (its S_vx inside the sine, as published)."""
    kappa = -kappa
    s_hx, s_vx = _tire("p_hx1"), f_z * _tire("p_vx1")
    kappa_x = kappa + s_hx
    mu_x = _tire("p_dx1") * (1 - _tire("p_dx3") * gamma**2)
    c_x, d_x, e_x = _tire("p_cx1"), mu_x * f_z, _tire("p_ex1")
    b_x = f_z * _tire("p_kx1") / (c_x * d_x)
    return d_x * sp.sin(
        c_x * sp.atan(b_x * kappa_x - e_x * (b_x * kappa_x - sp.atan(b_x * kappa_x))) + s_vx
    )


def formula_lateral(alpha, gamma, f_z):
    """``tire_model.formula_lateral``: (F_y, mu_y)."""
    s_hy = _sign(gamma) * (_tire("p_hy1") + _tire("p_hy3") * sp.Abs(gamma))
    s_vy = _sign(gamma) * f_z * (_tire("p_vy1") + _tire("p_vy3") * sp.Abs(gamma))
    alpha_y = alpha + s_hy
    mu_y = _tire("p_dy1") * (1 - _tire("p_dy3") * gamma**2)
    c_y, d_y, e_y = _tire("p_cy1"), mu_y * f_z, _tire("p_ey1")
    b_y = f_z * _tire("p_ky1") / (c_y * d_y)
    f_y = d_y * sp.sin(
        c_y * sp.atan(b_y * alpha_y - e_y * (b_y * alpha_y - sp.atan(b_y * alpha_y)))
    ) + s_vy
    return f_y, mu_y


def formula_longitudinal_comb(kappa, alpha, f0_x):
    """``tire_model.formula_longitudinal_comb``."""
    s_h = _tire("r_hx1")
    alpha_s = alpha + s_h
    b_a = _tire("r_bx1") * sp.cos(sp.atan(_tire("r_bx2") * kappa))
    c_a, e_a = _tire("r_cx1"), _tire("r_ex1")
    d_a = f0_x / sp.cos(c_a * sp.atan(b_a * s_h - e_a * (b_a * s_h - sp.atan(b_a * s_h))))
    return d_a * sp.cos(
        c_a * sp.atan(b_a * alpha_s - e_a * (b_a * alpha_s - sp.atan(b_a * alpha_s)))
    )


def formula_lateral_comb(kappa, alpha, gamma, mu_y, f_z, f0_y):
    """``tire_model.formula_lateral_comb``."""
    s_h = _tire("r_hy1")
    kappa_s = kappa + s_h
    b_k = _tire("r_by1") * sp.cos(sp.atan(_tire("r_by2") * (alpha - _tire("r_by3"))))
    c_k, e_k = _tire("r_cy1"), _tire("r_ey1")
    d_k = f0_y / sp.cos(c_k * sp.atan(b_k * s_h - e_k * (b_k * s_h - sp.atan(b_k * s_h))))
    d_v = mu_y * f_z * (_tire("r_vy1") + _tire("r_vy3") * gamma) * sp.cos(
        sp.atan(_tire("r_vy4") * alpha)
    )
    s_v = d_v * sp.sin(_tire("r_vy5") * sp.atan(_tire("r_vy6") * kappa))
    return d_k * sp.cos(
        c_k * sp.atan(b_k * kappa_s - e_k * (b_k * kappa_s - sp.atan(b_k * kappa_s)))
    ) + s_v


def steering_constraints(steering_angle, steering_velocity):
    """``utils/steering_constraints.py``."""
    p = {key: sp.Rational(value) for key, value in STEERING.items()}
    reached = sp.Or(
        sp.And(steering_angle <= p["min"], steering_velocity <= 0),
        sp.And(steering_angle >= p["max"], steering_velocity >= 0),
    )
    return sp.Piecewise(
        (0, reached),
        (p["v_min"], steering_velocity <= p["v_min"]),
        (p["v_max"], steering_velocity >= p["v_max"]),
        (steering_velocity, True),
    )


def acceleration_constraints(velocity, acceleration):
    """``utils/acceleration_constraints.py`` (posLimit's division as published)."""
    p = {key: sp.Rational(value) for key, value in LONGITUDINAL.items()}
    pos_limit = sp.Piecewise(
        (p["a_max"] * p["v_switch"] / velocity, velocity > p["v_switch"]), (p["a_max"], True)
    )
    reached = sp.Or(
        sp.And(velocity <= p["v_min"], acceleration <= 0),
        sp.And(velocity >= p["v_max"], acceleration >= 0),
    )
    return sp.Piecewise(
        (0, reached),
        (-p["a_max"], acceleration <= -p["a_max"]),
        (pos_limit, acceleration >= pos_limit),
        (acceleration, True),
    )


def rates(x, u_init, p) -> list:
    """``vehicle_dynamics_mb(x, u_init, p)`` with sympy values: its 29 rates."""
    cos, sin, atan, tan, sqrt = sp.cos, sp.sin, sp.atan, sp.tan, sp.sqrt
    g = G
    kinematic = sp.Abs(x[3]) < V_KINEMATIC

    def switch(slow, fast):
        return sp.Piecewise((slow, kinematic), (fast, True))

    u = [steering_constraints(x[2], u_init[0]), acceleration_constraints(x[3], u_init[1])]
    beta = switch(0, atan(x[10] / x[3]))
    vel = sqrt(x[3] ** 2 + x[10] ** 2)

    f_z_lf = (x[16] + p.R_w * (cos(x[13]) - 1) - sp.Rational(1, 2) * p.T_f * sin(x[13])) * p.K_zt
    f_z_rf = (x[16] + p.R_w * (cos(x[13]) - 1) + sp.Rational(1, 2) * p.T_f * sin(x[13])) * p.K_zt
    f_z_lr = (x[21] + p.R_w * (cos(x[18]) - 1) - sp.Rational(1, 2) * p.T_r * sin(x[18])) * p.K_zt
    f_z_rr = (x[21] + p.R_w * (cos(x[18]) - 1) + sp.Rational(1, 2) * p.T_r * sin(x[18])) * p.K_zt

    half = sp.Rational(1, 2)
    u_w_lf = (x[3] + half * p.T_f * x[5]) * cos(x[2]) + (x[10] + p.a * x[5]) * sin(x[2])
    u_w_rf = (x[3] - half * p.T_f * x[5]) * cos(x[2]) + (x[10] + p.a * x[5]) * sin(x[2])
    u_w_lr = x[3] + half * p.T_r * x[5]
    u_w_rr = x[3] - half * p.T_r * x[5]
    # negative wheel spin forbidden: u_w *= 0 where u_w < 0, i.e. max(u_w, 0) (as a
    # Piecewise, sympy would fold the slips' 1 / u_w into a branch 1 / 0 = zoo)
    u_w_lf, u_w_rf, u_w_lr, u_w_rr = (sp.Max(w, 0) for w in (u_w_lf, u_w_rf, u_w_lr, u_w_rr))
    s_lf = switch(0, 1 - p.R_w * x[23] / u_w_lf)
    s_rf = switch(0, 1 - p.R_w * x[24] / u_w_rf)
    s_lr = switch(0, 1 - p.R_w * x[25] / u_w_lr)
    s_rr = switch(0, 1 - p.R_w * x[26] / u_w_rr)

    lateral_f = x[10] + p.a * x[5] - x[14] * (p.R_w - x[16])
    lateral_r = x[10] - p.b * x[5] - x[19] * (p.R_w - x[21])
    alpha_lf = switch(0, atan(lateral_f / (x[3] + half * p.T_f * x[5])) - x[2])
    alpha_rf = switch(0, atan(lateral_f / (x[3] - half * p.T_f * x[5])) - x[2])
    alpha_lr = switch(0, atan(lateral_r / (x[3] + half * p.T_r * x[5])))
    alpha_rr = switch(0, atan(lateral_r / (x[3] - half * p.T_r * x[5])))

    z_slf = (p.h_s - p.R_w + x[16] - x[11]) / cos(x[6]) - p.h_s + p.R_w + p.a * x[8] + half * (
        x[6] - x[13]) * p.T_f
    z_srf = (p.h_s - p.R_w + x[16] - x[11]) / cos(x[6]) - p.h_s + p.R_w + p.a * x[8] - half * (
        x[6] - x[13]) * p.T_f
    z_slr = (p.h_s - p.R_w + x[21] - x[11]) / cos(x[6]) - p.h_s + p.R_w - p.b * x[8] + half * (
        x[6] - x[18]) * p.T_r
    z_srr = (p.h_s - p.R_w + x[21] - x[11]) / cos(x[6]) - p.h_s + p.R_w - p.b * x[8] - half * (
        x[6] - x[18]) * p.T_r

    dz_slf = x[17] - x[12] + p.a * x[9] + half * (x[7] - x[14]) * p.T_f
    dz_srf = x[17] - x[12] + p.a * x[9] - half * (x[7] - x[14]) * p.T_f
    dz_slr = x[22] - x[12] - p.b * x[9] + half * (x[7] - x[19]) * p.T_r
    dz_srr = x[22] - x[12] - p.b * x[9] - half * (x[7] - x[19]) * p.T_r

    gamma_lf = x[6] + p.D_f * z_slf + p.E_f * z_slf**2
    gamma_rf = x[6] - p.D_f * z_srf - p.E_f * z_srf**2
    gamma_lr = x[6] + p.D_r * z_slr + p.E_r * z_slr**2
    gamma_rr = x[6] - p.D_r * z_srr - p.E_r * z_srr**2

    f0_x_lf = formula_longitudinal(s_lf, gamma_lf, f_z_lf)
    f0_x_rf = formula_longitudinal(s_rf, gamma_rf, f_z_rf)
    f0_x_lr = formula_longitudinal(s_lr, gamma_lr, f_z_lr)
    f0_x_rr = formula_longitudinal(s_rr, gamma_rr, f_z_rr)
    f0_y_lf, mu_y_lf = formula_lateral(alpha_lf, gamma_lf, f_z_lf)
    f0_y_rf, mu_y_rf = formula_lateral(alpha_rf, gamma_rf, f_z_rf)
    f0_y_lr, mu_y_lr = formula_lateral(alpha_lr, gamma_lr, f_z_lr)
    f0_y_rr, mu_y_rr = formula_lateral(alpha_rr, gamma_rr, f_z_rr)

    f_x_lf = formula_longitudinal_comb(s_lf, alpha_lf, f0_x_lf)
    f_x_rf = formula_longitudinal_comb(s_rf, alpha_rf, f0_x_rf)
    f_x_lr = formula_longitudinal_comb(s_lr, alpha_lr, f0_x_lr)
    f_x_rr = formula_longitudinal_comb(s_rr, alpha_rr, f0_x_rr)
    f_y_lf = formula_lateral_comb(s_lf, alpha_lf, gamma_lf, mu_y_lf, f_z_lf, f0_y_lf)
    f_y_rf = formula_lateral_comb(s_rf, alpha_rf, gamma_rf, mu_y_rf, f_z_rf, f0_y_rf)
    f_y_lr = formula_lateral_comb(s_lr, alpha_lr, gamma_lr, mu_y_lr, f_z_lr, f0_y_lr)
    f_y_rr = formula_lateral_comb(s_rr, alpha_rr, gamma_rr, mu_y_rr, f_z_rr, f0_y_rr)

    delta_z_f = p.h_s - p.R_w + x[16] - x[11]
    delta_z_r = p.h_s - p.R_w + x[21] - x[11]
    delta_phi_f = x[6] - x[13]
    delta_phi_r = x[6] - x[18]
    dot_delta_phi_f = x[7] - x[14]
    dot_delta_phi_r = x[7] - x[19]
    dot_delta_z_f = x[17] - x[12]
    dot_delta_z_r = x[22] - x[12]
    dot_delta_y_f = x[10] + p.a * x[5] - x[15]
    dot_delta_y_r = x[10] - p.b * x[5] - x[20]

    delta_f = delta_z_f * sin(x[6]) - x[27] * cos(x[6]) - (p.h_raf - p.R_w) * sin(delta_phi_f)
    delta_r = delta_z_r * sin(x[6]) - x[28] * cos(x[6]) - (p.h_rar - p.R_w) * sin(delta_phi_r)
    dot_delta_f = (
        (delta_z_f * cos(x[6]) + x[27] * sin(x[6])) * x[7] + dot_delta_z_f * sin(x[6])
        - dot_delta_y_f * cos(x[6]) - (p.h_raf - p.R_w) * cos(delta_phi_f) * dot_delta_phi_f
    )
    dot_delta_r = (
        (delta_z_r * cos(x[6]) + x[28] * sin(x[6])) * x[7] + dot_delta_z_r * sin(x[6])
        - dot_delta_y_r * cos(x[6]) - (p.h_rar - p.R_w) * cos(delta_phi_r) * dot_delta_phi_r
    )
    f_raf = delta_f * p.K_ras + dot_delta_f * p.K_rad
    f_rar = delta_r * p.K_ras + dot_delta_r * p.K_rad

    static_f = p.m_s * g * p.b / (2 * (p.a + p.b))
    static_r = p.m_s * g * p.a / (2 * (p.a + p.b))
    f_slf = static_f - z_slf * p.K_sf - dz_slf * p.K_sdf + (x[6] - x[13]) * p.K_tsf / p.T_f
    f_srf = static_f - z_srf * p.K_sf - dz_srf * p.K_sdf - (x[6] - x[13]) * p.K_tsf / p.T_f
    f_slr = static_r - z_slr * p.K_sr - dz_slr * p.K_sdr + (x[6] - x[18]) * p.K_tsr / p.T_r
    f_srr = static_r - z_srr * p.K_sr - dz_srr * p.K_sdr - (x[6] - x[18]) * p.K_tsr / p.T_r

    sum_x = f_x_lr + f_x_rr + (f_x_lf + f_x_rf) * cos(x[2]) - (f_y_lf + f_y_rf) * sin(x[2])
    sum_n = (
        (f_y_lf + f_y_rf) * p.a * cos(x[2]) + (f_x_lf + f_x_rf) * p.a * sin(x[2])
        + (f_y_rf - f_y_lf) * half * p.T_f * sin(x[2])
        + (f_x_lf - f_x_rf) * half * p.T_f * cos(x[2])
        + (f_x_lr - f_x_rr) * half * p.T_r - (f_y_lr + f_y_rr) * p.b
    )
    sum_y_s = (f_raf + f_rar) * cos(x[6]) + (f_slf + f_slr + f_srf + f_srr) * sin(x[6])
    sum_l = (
        half * f_slf * p.T_f + half * f_slr * p.T_r - half * f_srf * p.T_f - half * f_srr * p.T_r
        - f_raf / cos(x[6]) * (p.h_s - x[11] - p.R_w + x[16] - (p.h_raf - p.R_w) * cos(x[13]))
        - f_rar / cos(x[6]) * (p.h_s - x[11] - p.R_w + x[21] - (p.h_rar - p.R_w) * cos(x[18]))
    )
    sum_z_s = (f_slf + f_slr + f_srf + f_srr) * cos(x[6]) - (f_raf + f_rar) * sin(x[6])
    sum_m_s = p.a * (f_slf + f_srf) - p.b * (f_slr + f_srr) + (
        (f_x_lf + f_x_rf) * cos(x[2]) - (f_y_lf + f_y_rf) * sin(x[2]) + f_x_lr + f_x_rr
    ) * (p.h_s - x[11])
    sum_l_uf = (
        half * f_srf * p.T_f - half * f_slf * p.T_f - f_raf * (p.h_raf - p.R_w)
        + f_z_lf * (p.R_w * sin(x[13]) + half * p.T_f * cos(x[13]) - p.K_lt * f_y_lf)
        - f_z_rf * (-p.R_w * sin(x[13]) + half * p.T_f * cos(x[13]) + p.K_lt * f_y_rf)
        - ((f_y_lf + f_y_rf) * cos(x[2]) + (f_x_lf + f_x_rf) * sin(x[2])) * (p.R_w - x[16])
    )
    sum_l_ur = (
        half * f_srr * p.T_r - half * f_slr * p.T_r - f_rar * (p.h_rar - p.R_w)
        + f_z_lr * (p.R_w * sin(x[18]) + half * p.T_r * cos(x[18]) - p.K_lt * f_y_lr)
        - f_z_rr * (-p.R_w * sin(x[18]) + half * p.T_r * cos(x[18]) + p.K_lt * f_y_rr)
        - (f_y_lr + f_y_rr) * (p.R_w - x[21])
    )
    sum_z_uf = f_z_lf + f_z_rf + f_raf * sin(x[6]) - (f_slf + f_srf) * cos(x[6])
    sum_z_ur = f_z_lr + f_z_rr + f_rar * sin(x[6]) - (f_slr + f_srr) * cos(x[6])
    sum_y_uf = (
        (f_y_lf + f_y_rf) * cos(x[2]) + (f_x_lf + f_x_rf) * sin(x[2])
        - f_raf * cos(x[6]) - (f_slf + f_srf) * sin(x[6])
    )
    sum_y_ur = (f_y_lr + f_y_rr) - f_rar * cos(x[6]) - (f_slr + f_srr) * sin(x[6])

    # the kinematic model below 0.1 m/s (vehicle_dynamics_ks_cog and the package's yaw rate)
    lwb = p.a + p.b
    beta_ks = atan(tan(x[2]) * p.b / lwb)
    d_beta = (p.b * u[0]) / (lwb * cos(x[2]) ** 2 * (1 + (tan(x[2]) ** 2 * p.b / lwb) ** 2))
    dd_psi = 1 / lwb * (
        u[1] * cos(x[6]) * tan(x[2]) - x[3] * sin(x[6]) * d_beta * tan(x[2])
        + x[3] * cos(x[6]) * u[0] / cos(x[2]) ** 2
    )
    slow = [
        x[3] * cos(beta_ks + x[4]), x[3] * sin(beta_ks + x[4]), u[0], u[1],
        x[3] * cos(beta_ks) * tan(x[2]) / lwb, dd_psi,
    ]
    fast = [
        cos(beta + x[4]) * vel, sin(beta + x[4]) * vel, u[0], 1 / p.m * sum_x + x[5] * x[10],
        x[5], 1 / (p.I_z - p.I_xz_s**2 / p.I_Phi_s) * (sum_n + p.I_xz_s / p.I_Phi_s * sum_l),
    ]
    f = [s if s == q else switch(s, q) for s, q in zip(slow, fast, strict=True)]
    f += [
        x[7],
        1 / (p.I_Phi_s - p.I_xz_s**2 / p.I_z) * (p.I_xz_s / p.I_z * sum_n + sum_l),
        x[9],
        1 / p.I_y_s * sum_m_s,
        1 / p.m_s * sum_y_s - x[5] * x[3],
        x[12],
        g - 1 / p.m_s * sum_z_s,
        x[14],
        1 / p.I_uf * sum_l_uf,
        1 / p.m_uf * sum_y_uf - x[5] * x[3],
        x[17],
        g - 1 / p.m_uf * sum_z_uf,
        x[19],
        1 / p.I_ur * sum_l_ur,
        1 / p.m_ur * sum_y_ur - x[5] * x[3],
        x[22],
        g - 1 / p.m_ur * sum_z_ur,
    ]
    # brake and engine torques from the limited acceleration
    t_b = sp.Piecewise((0, u[1] > 0), (p.m * p.R_w * u[1], True))
    t_e = sp.Piecewise((p.m * p.R_w * u[1], u[1] > 0), (0, True))
    front = half * p.T_sb * t_b + half * p.T_se * t_e
    rear = half * (1 - p.T_sb) * t_b + half * (1 - p.T_se) * t_e
    wheels = [
        1 / p.I_y_w * (-p.R_w * f_x_lf + front),
        1 / p.I_y_w * (-p.R_w * f_x_rf + front),
        1 / p.I_y_w * (-p.R_w * f_x_lr + rear),
        1 / p.I_y_w * (-p.R_w * f_x_rr + rear),
    ]
    # negative wheel spin forbidden: the rate 0 where the spin is negative
    f += [sp.Piecewise((0, x[23 + i] < 0), (rate, True)) for i, rate in enumerate(wheels)]
    f += [dot_delta_y_f, dot_delta_y_r]
    return f


class _Parameters:
    """The vehicle parameters by attribute, as ``p.R_w`` in the package's text."""

    def __init__(self, values: dict):
        self.__dict__.update(values)


x = sp.symbols(STATES)
inputs = sp.symbols("v_delta a_long")


def _vehicle2():
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    return parameters_vehicle2()


model = Model(name="commonroad_mb", states=list(x), rhs=rates(x, inputs, _vehicle2()),
              inputs=list(inputs))
"""The package's model with its parameters ``parameters_vehicle2()`` (floats) in the rates."""


def symbolic_model() -> Model:
    """The same rates with the 35 vehicle parameters as symbols (values: :func:`vehicle2`)."""
    parameters = sp.symbols(VEHICLE)
    return Model(
        name="commonroad_mb_symbolic",
        states=list(x),
        rhs=rates(x, inputs, _Parameters(dict(zip(VEHICLE, parameters, strict=True)))),
        inputs=list(inputs),
        parameters=list(parameters),
        domain={s: (0, sp.oo) for s in parameters if s.name in POSITIVE},
    )


def vehicle2() -> list[float]:
    """Vehicle 2's values of :data:`VEHICLE`, in that order (``parameters_vehicle2``)."""
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    p = parameters_vehicle2()
    return [float(getattr(p, name)) for name in VEHICLE]


def package_rates(state, control) -> list[float]:
    """The package's own ``vehicle_dynamics_mb(state, control, parameters_vehicle2())``."""
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
    from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb

    return list(vehicle_dynamics_mb(list(state), list(control), parameters_vehicle2()))
