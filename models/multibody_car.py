"""A multi-body passenger car: 29 states, four tires with saturating slip forces.

In the spirit of the CommonRoad multi-body model (M. Althoff, M. Koschi,
S. Manzinger, "CommonRoad: Composable benchmarks for motion planning on
roads", IEEE IV 2017; "CommonRoad: Vehicle Models", 2020, model MB), with
its vehicle 2 parameters (a BMW 320i, converted to SI and rounded), but
simplified where stated below. Frames follow ISO 8855: x forward, y left,
z up; roll ``phi`` positive with the left side up, pitch ``theta``
positive nose down.

States (29):

- ``x``, ``y`` (m), ``psi`` (rad): position and yaw, earth-fixed;
- ``vx``, ``vy`` (m/s), ``r`` (rad/s): body-fixed planar velocity, yaw rate;
- ``phi``, ``p``: roll (rad) and roll rate (rad/s) of the sprung mass;
- ``theta``, ``q``: pitch (rad) and pitch rate (rad/s) of the sprung mass;
- ``z``, ``w``: heave of the sprung mass from its static height (m, m/s);
- ``zf``, ``wf``, ``zr``, ``wr``: heave of the front and rear unsprung axle
  masses from their static heights (m, m/s);
- ``delta`` (rad): front steering angle;
- ``om_fl``, ``om_fr``, ``om_rl``, ``om_rr`` (rad/s): wheel spins;
- ``al_fl`` … ``al_rr`` (rad): lagged lateral slip angles, and ``ka_fl`` …
  ``ka_rr`` (1): lagged longitudinal slips. Both obey the first-order
  relaxation-length model (Pacejka, *Tire and Vehicle Dynamics*, 3rd ed.
  2012, sec. 7.2): sigma d(alpha)/dt + |u| alpha = -v_lat and
  sigma d(kappa)/dt + |u| kappa = R omega - u, which tends to the usual
  slips -v_lat/|u| and (R omega - u)/|u| and, unlike them, is defined at
  standstill (u = 0).

Inputs: steering rate ``v_delta`` (rad/s), front and rear axle torques
``T_f``, ``T_r`` (N m, split equally between the two wheels; negative
brakes). Parameters: road friction scale ``mu`` (1 on dry asphalt) and
aerodynamic drag ``c_a`` (kg/m, 1/2 rho C_d A).

Forces. Suspension (per corner i at (x_i, y_i)): a linear spring and
damper on the deflection between the sprung corner (small angles:
z - x_i theta + y_i phi) and its axle's heave; static forces balance
gravity, so every force here is a deviation from the static state. Tire
normal load: the axle's tire spring shared by its two wheels plus half the
left-right difference of the suspension forces (a rigid axle), floored at
0 (a wheel may lift). Tire forces: Pacejka's magic formula without shifts,
D sin(C atan(B s - E (B s - atan(B s)))), peak D = mu D_x F_z (resp.
mu D_y F_z), times the PAC2002 combined-slip weights cos(r_C atan(B_a s'))
with B_a = r_B1 cos(atan(r_B2 (s - r_B3))) (Pacejka 2012, sec. 4.3.2), with
the PAC2002 coefficients of CommonRoad's vehicle 2 and B = K / (C D) from
their slip stiffnesses (load-independent).
Front tire forces are rotated by the steering angle. The planar body moves
with the total mass; roll and pitch are driven by the suspension forces,
the tire forces acting at ground level below the sprung centre of gravity,
and gravity on the rolled / pitched sprung mass.

Limits of the propagated bounds (intrinsic to Müller's theorem here). Each
wheel's spin and longitudinal slip form a lightly damped loop: at 10 m/s
d(om)/dt falls with ka at ~1.25e4 rad/s^2 per unit slip (the tire force's
slope, R/I_w times mu D_x F_z B C), d(ka)/dt rises with om at R/sigma_x =
1.15 per rad/s and relaxes at |u|/sigma_x = 33.5 /s: eigenvalues
-16.8 +- 119i (a damped 19 Hz oscillation). Müller's bound dynamics are a
cooperative comparison system: to first order the widths grow with the
Jacobian's off-diagonal entries taken in absolute value (its Metzler
majorant), which turns that negative feedback into a positive one, at
(-33.5 + sqrt(33.5^2 + 4 * 1.15 * 1.25e4)) / 2 = 104 /s per front wheel.
No constant change of the two coordinates avoids it: a 2 x 2 Metzler matrix
has real eigenvalues, and the majorant of any real similar form of a block
with eigenvalues a +- bi has its dominant eigenvalue at a + |b| = 102 /s or
more. Measured (compiled ``propagate`` from ``_multibody_box((10.0, 10.1))``
of bench/model_boxes.py: spins +-0.15 rad/s, other states +-1e-3, torques
90-110 N m): front wheel-spin widths 0.29, 1.17, 4.3, 13.8, 55, 138, 645
rad/s after 0, 10, 20, 30, 50, 70, 100 ms (slip widths 0.002, 0.011, 0.037,
0.12, 0.69, 2.1, 11); the width Jacobian of the generated bound dynamics
(finite differences of ``bounds_rhs`` on the box reached at 20 ms) has its
leading eigenvalue at 111 /s (the four spins and their slips), that of the
Metzler majorant of the true Jacobian at the box centre 106.5 /s (true
Jacobian: 0, the positions' drift): the generated bounds add at most about 4 % to
the rate of exact Müller bounds (tightening the spin rates' tire-force
enclosures further changed it by less than 0.1 /s), so the blow-up is not
a loose enclosure. Widths grow e-fold about every 9 ms until the tire
forces saturate (61.6 /s on the box reached at 50 ms): bounds are useful
over a few tens of milliseconds (rerun: ``python bench/bench_blowup.py``).
What helps: corrections at that rate (wheel-speed readings, ABS sensors at
100 Hz or more), or the wheel spins taken as measured inputs in a model of
one's own (the slips then relax at -33.5 /s, the loop is cut).
"""

import sympy as sp

from cdci_gen import Model

F = sp.Rational  # exact decimal constants (sign proofs in exact arithmetic)

# CommonRoad vehicle 2 (BMW 320i), SI
M_TOTAL = F("1093.3")  # kg
M_S = F("965.7")  # sprung mass, kg
M_U = F("63.8")  # unsprung mass per axle, kg
A_F, B_R = F("1.156"), F("1.423")  # CG to front / rear axle, m
TRACK_F, TRACK_R = F("1.387"), F("1.364")  # m
I_ROLL, I_PITCH, I_YAW = F("207.3"), F("1565.8"), F("1791.6")  # kg m^2
K_SF, K_SR = F("24445.0"), F("19629.0")  # suspension springs, N/m
C_SF, C_SR = F("1786.3"), F("1649.1")  # suspension dampers, N s/m
K_T = F("158240.0")  # tire vertical stiffness, N/m
H_S = F("0.6137")  # sprung CG height, m
R_W, I_W = F("0.344"), F("1.7")  # wheel radius (m), spin inertia (kg m^2)
G = F("9.81")
# magic formula (PAC2002, vehicle 2): shape C, peak D, curvature E, B = K / (C D)
C_X, D_X, E_X, B_X = F("1.6411"), F("1.1739"), F("0.46403"), F("11.58")
C_Y, D_Y, E_Y, B_Y = F("1.3507"), F("1.0489"), F("-0.0074722"), F("15.47")
# combined-slip weighting (PAC2002 r_bx1, r_bx2, r_cx1; r_by1, r_by2, r_by3, r_cy1)
RB_X1, RB_X2, RC_X1 = F("13.276"), F("-13.778"), F("1.2568")
RB_Y1, RB_Y2, RB_Y3, RC_Y1 = F("7.1433"), F("9.1916"), F("-0.027856"), F("1.0719")
SIGMA_X, SIGMA_Y = F("0.3"), F("0.5")  # relaxation lengths, m

x, y, psi, vx, vy, r = sp.symbols("x y psi vx vy r")
phi, p, theta, q, z, w = sp.symbols("phi p theta q z w")
zf, wf, zr, wr, delta = sp.symbols("zf wf zr wr delta")
CORNERS = ("fl", "fr", "rl", "rr")
om = {c: sp.Symbol(f"om_{c}") for c in CORNERS}
al = {c: sp.Symbol(f"al_{c}") for c in CORNERS}
ka = {c: sp.Symbol(f"ka_{c}") for c in CORNERS}
v_delta, T_f, T_r = sp.symbols("v_delta T_f T_r")
mu, c_a = sp.symbols("mu c_a")

POSITION = {
    "fl": (A_F, TRACK_F / 2),
    "fr": (A_F, -TRACK_F / 2),
    "rl": (-B_R, TRACK_R / 2),
    "rr": (-B_R, -TRACK_R / 2),
}
AXLE = {"fl": "f", "fr": "f", "rl": "r", "rr": "r"}
AXLE_HEAVE = {"f": (zf, wf), "r": (zr, wr)}
SPRING = {"f": (K_SF, C_SF), "r": (K_SR, C_SR)}
STATIC_LOAD = {  # N per wheel
    "f": M_S * G * B_R / (A_F + B_R) / 2 + M_U * G / 2,
    "r": M_S * G * A_F / (A_F + B_R) / 2 + M_U * G / 2,
}
PARTNER = {"fl": "fr", "fr": "fl", "rl": "rr", "rr": "rl"}


def suspension_force(c):
    """Force of corner c's suspension on the sprung mass, upward (N)."""
    xi, yi = POSITION[c]
    zu, wu = AXLE_HEAVE[AXLE[c]]
    k, d = SPRING[AXLE[c]]
    deflection = z - xi * theta + yi * phi - zu
    rate = w - xi * q + yi * p - wu
    return -k * deflection - d * rate


def normal_load(c):
    """Tire normal load (N), floored at 0."""
    zu, _ = AXLE_HEAVE[AXLE[c]]
    transfer = (suspension_force(c) - suspension_force(PARTNER[c])) / 2
    return sp.Max(0, STATIC_LOAD[AXLE[c]] - K_T * zu + transfer)


def wheel_velocity(c):
    """Velocity of wheel c's contact point in the wheel frame (longitudinal, lateral)."""
    xi, yi = POSITION[c]
    ux, uy = vx - r * yi, vy + r * xi
    if AXLE[c] == "f":
        return ux * sp.cos(delta) + uy * sp.sin(delta), -ux * sp.sin(delta) + uy * sp.cos(delta)
    return ux, uy


def magic_formula(slip, b, c, e):
    """Pacejka's pure-slip shape sin(C atan(B s - E (B s - atan(B s)))), in [-1, 1]."""
    bs = b * slip
    return sp.sin(c * sp.atan(bs - e * (bs - sp.atan(bs))))


def tire_forces(c):
    """Longitudinal and lateral tire force in the wheel frame (N), combined slip."""
    load = normal_load(c)
    fx0 = mu * D_X * load * magic_formula(ka[c], B_X, C_X, E_X)
    fy0 = mu * D_Y * load * magic_formula(al[c], B_Y, C_Y, E_Y)
    weight_x = sp.cos(RC_X1 * sp.atan(RB_X1 * sp.cos(sp.atan(RB_X2 * ka[c])) * al[c]))
    weight_y = sp.cos(RC_Y1 * sp.atan(RB_Y1 * sp.cos(sp.atan(RB_Y2 * (al[c] - RB_Y3))) * ka[c]))
    return fx0 * weight_x, fy0 * weight_y


def body_forces(c):
    """Tire forces of wheel c in the body frame (N)."""
    fx, fy = tire_forces(c)
    if AXLE[c] == "f":
        return fx * sp.cos(delta) - fy * sp.sin(delta), fx * sp.sin(delta) + fy * sp.cos(delta)
    return fx, fy


FX = {c: body_forces(c)[0] for c in CORNERS}
FY = {c: body_forces(c)[1] for c in CORNERS}
FS = {c: suspension_force(c) for c in CORNERS}

sum_fx = sum(FX.values())
sum_fy = sum(FY.values())
yaw_moment = sum(POSITION[c][0] * FY[c] - POSITION[c][1] * FX[c] for c in CORNERS)
roll_moment = sum(POSITION[c][1] * FS[c] for c in CORNERS) + H_S * sum_fy
pitch_moment = -sum(POSITION[c][0] * FS[c] for c in CORNERS) - H_S * sum_fx


def axle_rate(axle):
    """Acceleration of an unsprung axle mass (m/s^2)."""
    zu, wu = AXLE_HEAVE[axle]
    on_axle = [c for c in CORNERS if AXLE[c] == axle]
    return (-sum(FS[c] for c in on_axle) - 2 * K_T * zu) / M_U


def wheel_rate(c):
    """Spin acceleration of wheel c (rad/s^2)."""
    torque = (T_f if AXLE[c] == "f" else T_r) / 2
    return (torque - R_W * tire_forces(c)[0]) / I_W


def slip_rates(c):
    """Relaxation dynamics of the lateral and longitudinal slips (1/s)."""
    u, v_lat = wheel_velocity(c)
    lateral = (-v_lat - sp.Abs(u) * al[c]) / SIGMA_Y
    longitudinal = (R_W * om[c] - u - sp.Abs(u) * ka[c]) / SIGMA_X
    return lateral, longitudinal


rates = {
    x: vx * sp.cos(psi) - vy * sp.sin(psi),
    y: vx * sp.sin(psi) + vy * sp.cos(psi),
    psi: r,
    vx: (sum_fx - c_a * vx * sp.Abs(vx)) / M_TOTAL + vy * r,
    vy: sum_fy / M_TOTAL - vx * r,
    r: yaw_moment / I_YAW,
    phi: p,
    p: (roll_moment + M_S * G * H_S * phi) / I_ROLL,
    theta: q,
    q: (pitch_moment + M_S * G * H_S * theta) / I_PITCH,
    z: w,
    w: sum(FS.values()) / M_S,
    zf: wf,
    wf: axle_rate("f"),
    zr: wr,
    wr: axle_rate("r"),
    delta: v_delta,
}
for c in CORNERS:
    rates[om[c]] = wheel_rate(c)
for c in CORNERS:
    rates[al[c]] = slip_rates(c)[0]
for c in CORNERS:
    rates[ka[c]] = slip_rates(c)[1]

#: The operating ranges the model is exercised on (bench/model_boxes.py, the tests):
#: per symbol name, or the name's prefix before "_" for the wheels' symbols
#: (``om`` for om_fl ... om_rr), the range (SI units) random box centres are drawn
#: from and the largest half-width of a box. Driving forward at up to 30 m/s,
#: the body near its static state.
OPERATING_RANGES = {
    "x": (-50, 50, 1.0),
    "y": (-50, 50, 1.0),
    "psi": (-4, 4, 0.1),
    "vx": (0, 30, 0.5),
    "vy": (-1, 1, 0.1),
    "r": (-0.5, 0.5, 0.05),
    "phi": (-0.05, 0.05, 0.01),
    "p": (-0.2, 0.2, 0.05),
    "theta": (-0.03, 0.03, 0.01),
    "q": (-0.2, 0.2, 0.05),
    "z": (-0.03, 0.03, 0.005),
    "w": (-0.2, 0.2, 0.05),
    "zf": (-0.01, 0.01, 0.002),
    "wf": (-0.2, 0.2, 0.05),
    "zr": (-0.01, 0.01, 0.002),
    "wr": (-0.2, 0.2, 0.05),
    "delta": (-0.3, 0.3, 0.02),
    "om": (0, 90, 2.0),
    "al": (-0.1, 0.1, 0.01),
    "ka": (-0.1, 0.1, 0.01),
    "v_delta": (-0.4, 0.4, 0.05),
    "T_f": (-500, 500, 50.0),
    "T_r": (-500, 500, 50.0),
    "mu": (0.5, 1.1, 0.05),
    "c_a": (0.3, 0.5, 0.02),
}

model = Model(
    name="multibody_car",
    states=list(rates),
    rhs=list(rates.values()),
    inputs=[v_delta, T_f, T_r],
    parameters=[mu, c_a],
    domain={
        delta: (-F("1.066"), F("1.066")),  # CommonRoad vehicle 2 steering limits
        mu: (0, 2),
        c_a: (0, sp.oo),
    },
)
