"""Bound derivation: which strategy applies, the proved signs, soundness and exactness.

Each case is a one-line model rhs bounded on the face of a state that does
not occur in it (so the face fixes nothing); the generated bounds must
enclose the rhs at random points of random boxes, and, where the derivation
says exact, meet the optimum of a dense grid.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import sympy as sp
from generated_helpers import IV, ROOT, A, B, C, G, M, bounds_of, build, face_values, load_module
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from cdci_gen.analysis import METHODS, ORDER, analyze
from cdci_gen.errors import BoundingError, GenerationError
from cdci_gen.model import Derived, Model, load_model_file

w, y, z = sp.symbols("w y z")
k = sp.Symbol("k")
POSITIVE = (0, sp.oo)
GRID = 41


def single(expr, domain=None, parameters=()):
    """A model whose first state's rate is ``expr`` (over y, z and parameters)."""
    return Model(
        "case",
        states=[w, y, z],
        rhs=[expr, sp.Integer(0), sp.Integer(0)],
        parameters=list(parameters),
        domain=domain or {},
    )


def random_box(model, rng):
    lo, hi = [], []
    for symbol in model.symbols:
        d_lo, d_hi = model.domain.get(symbol, (-sp.oo, sp.oo))
        a = max(float(d_lo), -3.0) + 1e-3
        b = min(float(d_hi), 3.0) - 1e-3
        centre = rng.uniform(a, b)
        half = rng.choice([0.0, 0.01, 0.3, 1.5]) * (b - a) / 2
        lo.append(max(a, centre - half))
        hi.append(min(b, centre + half))
    return np.array(lo), np.array(hi)


def grid_values(model, fn, lo, hi):
    axes = [
        np.linspace(a, b, GRID) if b > a else np.array([a]) for a, b in zip(lo, hi, strict=True)
    ]
    axes[0] = np.array([lo[0]])
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.broadcast_to(fn(*mesh), mesh[0].shape).ravel()


CASES = [
    pytest.param(sp.exp(-k * y), {k: POSITIVE, y: POSITIVE}, [k], "monotone", id="exp(-k*y)"),
    pytest.param(sp.sin(y) * sp.cos(z), {}, [], "once", id="sin(y)*cos(z)"),
    pytest.param(y * z - y, {}, [], "once", id="y*z-y(factor)"),
    pytest.param(y**2 - y + z, {}, [], "analytic", id="y^2-y+z"),
    pytest.param(
        sp.sqrt(y) + sp.log(z), {y: POSITIVE, z: (0.1, sp.oo)}, [], "monotone", id="sqrt(y)+log(z)"
    ),
    pytest.param(sp.tan(y) * z, {y: (-1.5, 1.5)}, [], "once", id="tan(y)*z"),
    pytest.param(sp.atan(y * z), {}, [], "once", id="atan(y*z)"),
    pytest.param(sp.asin(y / 4) + sp.acos(z / 4), {}, [], "once", id="asin+acos"),
    pytest.param(sp.Abs(y - z), {}, [], "once", id="abs(y-z)"),
    pytest.param(1 / (1 + y**2), {}, [], "once", id="1/(1+y^2)"),
    pytest.param(y**1.5 * z, {y: POSITIVE}, [], "once", id="y^1.5*z"),
    pytest.param(y**k, {y: (0.5, sp.oo), k: (0.5, 2)}, [k], "monotone", id="y^k"),
    pytest.param(sp.Min(y, z) + sp.Max(y, 1), {}, [], "enclosure", id="min+max"),
    pytest.param(
        sp.Piecewise((y, y < 0), (2 * y - 1, True)), {}, [], "piecewise", id="piecewise-jump"
    ),
    pytest.param(y * sp.exp(-y), {}, [], "analytic", id="y*exp(-y)"),
    pytest.param(y**3 - 3 * y + z, {}, [], "analytic", id="y^3-3y+z"),
    pytest.param(y**4 - y**2, {}, [], "analytic", id="y^4-y^2"),
    pytest.param(y**5 - y**3 + y, {}, [], "analytic", id="y^5-y^3+y(no-critical-point)"),
    pytest.param(y * sp.sin(y), {}, [], "centered form", id="y*sin(y)"),
    pytest.param(k * sp.cos(y) + z * sp.sin(y), {}, [k], "analytic", id="k*cos(y)+z*sin(y)"),
    pytest.param(sp.Abs(sp.exp(y)) * z, {}, [], "once", id="abs(exp(y))*z(re)"),
    pytest.param(y + sp.exp(y), {}, [], "monotone", id="y+exp(y)(end-rounding-re)"),
    pytest.param(
        k * y * sp.sin(z) - k * z * sp.sin(y),
        {k: POSITIVE},
        [k],
        "common factor taken out",
        id="k*(y*sin(z)-z*sin(y))(common-factor)",
    ),
]


@pytest.mark.parametrize(("expr", "domain", "parameters", "method"), CASES)
def test_bounds_enclose_the_rhs_and_are_exact_where_claimed(
    expr, domain, parameters, method, tmp_path
):
    model = single(expr, domain, parameters)
    analysis = analyze(model)
    report = "\n".join(analysis.report())
    assert method in report
    module = build(model, tmp_path)
    fn = sp.lambdify(model.symbols, expr, "numpy")
    rng = np.random.default_rng(7)
    for _ in range(20):
        lo, hi = random_box(model, rng)
        dlo, dhi = bounds_of(module, model, lo, hi)
        values = np.concatenate(
            [
                np.atleast_1d(face_values(model, fn, 0, "lo", lo, hi, 300, rng)).ravel(),
                grid_values(model, fn, lo, hi),
            ]
        )
        scale = 1 + np.max(np.abs(values))
        assert dlo[0] <= values.min() + 1e-12 * scale
        assert dhi[0] >= values.max() - 1e-12 * scale
        if analysis.states[0].lower.exact:
            assert values.min() - dlo[0] <= 0.05 * scale
            assert dhi[0] - values.max() <= 0.05 * scale


def test_monotone_elimination_records_each_proved_sign():
    analysis = analyze(load_model_file(ROOT / "models" / "railway.py")["model"])
    notes = "\n".join(analysis.states[1].lower.notes)
    for proof in (
        "d/dFj = 1/M >= 0",
        "d/dA = -1/M <= 0",
        "d/dB = -v_lo/M <= 0",
        "d/dalpha = -g*cos(alpha) <= 0",
    ):
        assert proof in notes
    assert "d/dM" not in notes and "d/dg" not in notes  # not monotone: left to the extension


def test_a_face_derives_only_the_substitution_of_the_end_it_reads(monkeypatch):
    """Monotone in y: its lower face bounds the rate with y_lo in, its upper face with y_hi."""
    from cdci_gen.analysis.strategies.base import Context

    derived = []
    derive = Context.derive

    def recorded(self, expr, *args, **kwargs):
        derived.append({s.name for s in expr.free_symbols})
        return derive(self, expr, *args, **kwargs)

    monkeypatch.setattr(Context, "derive", recorded)
    model = Model("monotone", states=[w, y], rhs=[y**3 + k * y - w, 0], parameters=[k],
                  domain={k: POSITIVE})
    analysis = analyze(model)
    assert "d/dy = k + 3*y**2 >= 0" in "\n".join(analysis.states[0].lower.notes)
    assert any({"w_lo", "y_lo"} <= names for names in derived)
    assert any({"w_hi", "y_hi"} <= names for names in derived)
    assert not any({"w_lo", "y_hi"} <= names or {"w_hi", "y_lo"} <= names for names in derived)


def test_a_sign_depending_on_an_undeclared_domain_is_not_claimed():
    # Without y >= 0, d/dk (k*y) = y has no sign: k is not eliminated.
    notes = "\n".join(analyze(single(k * y, {}, [k])).states[0].lower.notes)
    assert "monotone" not in notes
    assert "once: exact" in notes


def test_the_vessel_position_rates_use_analytic_candidates():
    analysis = analyze(load_model_file(ROOT / "models" / "vessel.py")["model"])
    for item in analysis.states[:2]:
        assert item.lower.exact and item.upper.exact
        assert "analytic candidates" in "\n".join(item.lower.notes)


def test_the_registry_lists_every_strategy_in_the_issues_order():
    assert list(METHODS) == [
        "monotone",
        "extension",
        "piecewise",
        "analytic",
        "centered",
        "abs",
        "collect",
        "optimize",
        "enclosure",
    ]
    assert ORDER[0] == "monotone" and ORDER[-1] == "enclosure"


def test_the_vessel_position_rates_go_to_the_certified_optimisation_without_analytic():
    model = load_model_file(ROOT / "models" / "vessel.py")["model"]
    analysis = analyze(model, methods=("monotone", "extension", "optimize", "enclosure"))
    assert not analysis.compilable
    for item in analysis.states[:2]:
        for side in (item.lower, item.upper):
            assert not side.exact
            assert "certified branch-and-bound over psi, u, v" in "\n".join(side.notes)
    assert all("certified" not in "\n".join(item.lower.notes) for item in analysis.states[2:])
    assert "strategies, in order of preference: monotone, extension, optimize" in "\n".join(
        analysis.report()
    )


def test_the_default_strategies_are_the_registry_order_and_go_unmentioned():
    analysis = analyze(single(y**2))
    assert analysis.methods == ORDER
    assert not any("strategies" in line for line in analysis.report())


@pytest.mark.parametrize(
    ("methods", "message"),
    [
        pytest.param(("monotone", "bisection"), "unknown strategy 'bisection'", id="unknown"),
        pytest.param((), "no strategy given", id="empty"),
        pytest.param(("enclosure", "enclosure"), "'enclosure' given twice", id="repeated"),
        pytest.param("monotone", "sequence of strategy names", id="a-bare-string"),
        pytest.param(3, "sequence of strategy names", id="not-a-sequence"),
    ],
)
def test_an_invalid_choice_of_strategies_is_a_generation_error(methods, message):
    with pytest.raises(GenerationError, match=message) as raised:
        analyze(single(y**2), methods=methods)
    if message.startswith("unknown"):
        assert ", ".join(ORDER) in str(raised.value)


def test_strategies_that_cannot_bound_an_expression_say_so_and_name_the_last_resort():
    with pytest.raises(GenerationError, match="no strategy of \\(monotone\\) bounds.*enclosure"):
        analyze(single(y * sp.cos(y)), methods=("monotone",))


def test_a_function_no_strategy_can_bound_is_a_generation_error_naming_it():
    with pytest.raises(GenerationError, match="cannot bound function 'sinh'"):
        analyze(single(sp.sinh(y)))


# Models of other fields.
S, I, R, beta, gamma = sp.symbols("S I R beta gamma")
SIR = Model(
    "sir",
    states=[S, I, R],
    rhs=[-beta * S * I, beta * S * I - gamma * I, gamma * I],
    parameters=[beta, gamma],
    domain={S: (0, 1), I: (0, 1), R: (0, 1), beta: POSITIVE, gamma: POSITIVE},
)
q1, q2, mu = sp.symbols("q1 q2 mu")
VAN_DER_POL = Model(
    "van_der_pol",
    states=[q1, q2],
    rhs=[q2, mu * (1 - q1**2) * q2 - q1],
    parameters=[mu],
    domain={mu: POSITIVE},
)
phi, theta, psi, p, q, r = sp.symbols("phi theta psi p q r")
ATTITUDE = Model(
    "attitude",
    states=[phi, theta, psi],
    rhs=[
        p + (q * sp.sin(phi) + r * sp.cos(phi)) * sp.tan(theta),
        q * sp.cos(phi) - r * sp.sin(phi),
        (q * sp.sin(phi) + r * sp.cos(phi)) / sp.cos(theta),
    ],
    inputs=[p, q, r],
    domain={theta: (-1.4, 1.4)},
)


@pytest.mark.parametrize(
    "model",
    [
        pytest.param(SIR, id="SIR-epidemic"),
        pytest.param(VAN_DER_POL, id="van-der-Pol"),
        pytest.param(ATTITUDE, id="rigid-body-attitude"),
    ],
)
def test_models_of_other_fields_get_exact_sound_bounds(model, tmp_path):
    analysis = analyze(model)
    assert all(b.lower.exact and b.upper.exact for b in analysis.states), analysis.report()
    module = build(model, tmp_path)
    functions = [sp.lambdify(model.symbols, f, "numpy") for f in model.rhs]
    rng = np.random.default_rng(3)
    for _ in range(10):
        lo, hi = random_box(model, rng)
        dlo, dhi = bounds_of(module, model, lo, hi)
        for i, fn in enumerate(functions):
            for side, bound, sign in (("lo", dlo[i], 1), ("hi", dhi[i], -1)):
                sampled = np.ravel(face_values(model, fn, i, side, lo, hi, 500, rng))
                extreme = sampled.min() if side == "lo" else sampled.max()
                best = sign * polished_optimum(fn, i, side, lo, hi, sign, rng)
                scale = 1 + np.max(np.abs(sampled))
                assert sign * (extreme - bound) >= -1e-12 * scale
                assert sign * (best - bound) >= -1e-12 * scale
                assert sign * (best - bound) <= 1e-6 * scale


def polished_optimum(fn, index, side, lo, hi, sign, rng):
    """min of sign * f over the face: best of many starts, each polished by L-BFGS-B."""
    free = [j for j in range(len(lo)) if j != index and hi[j] > lo[j]]
    point = lo.astype(float).copy()
    point[index] = lo[index] if side == "lo" else hi[index]

    def objective(z):
        full = point.copy()
        full[free] = z
        return sign * float(fn(*full))

    if not free:
        return objective(np.array([]))
    starts = rng.uniform(lo[free], hi[free], size=(200, len(free)))
    starts = np.vstack([starts, list(itertools.product(*zip(lo[free], hi[free], strict=True)))])
    ranked = sorted(starts, key=objective)[:8]
    return min(
        minimize(
            objective, start, method="L-BFGS-B", bounds=list(zip(lo[free], hi[free], strict=True))
        ).fun
        for start in ranked
    )


def test_the_railway_slope_from_an_acceleration_is_equations_30_to_32():
    module = load_module(ROOT / "generated" / "railway.py")
    x_lo, x_hi = [0.0, 20.0, -0.1], [5.0, 21.0, 0.1]
    traction, acc = 300.0, (-0.05, 0.02)
    table_1 = [M, A, B, C, G]
    lo, hi = module.derived_acceleration(
        IV, x_lo, x_hi, [traction], [traction], table_1, table_1, *acc, {"r": (0, 0, 0, 0)}
    )
    # eqs. (31)-(32), v >= 0: the upper slope from the lower speed and acceleration.
    sin_hi = (traction - A - B * x_lo[1] - C * x_lo[1] ** 2 - M * acc[0]) / (G * M)
    sin_lo = (traction - A - B * x_hi[1] - C * x_hi[1] ** 2 - M * acc[1]) / (G * M)
    assert lo == pytest.approx(np.arcsin(sin_lo), abs=1e-12)
    assert hi == pytest.approx(np.arcsin(sin_hi), abs=1e-12)


def test_a_derived_measurement_with_a_domain_free_inverse_is_bounded_soundly(tmp_path):
    a = sp.Symbol("a")
    model = Model(
        "sensor",
        states=[y, z],
        rhs=[z, -y],
        derived=[Derived("ratio", reading=a, measures=y * z, target=y, inverse=a * z - z**2)],
    )
    module = build(model, tmp_path)
    rng = np.random.default_rng(1)
    for _ in range(20):
        z_lo = rng.uniform(-2, 2)
        z_hi = z_lo + rng.uniform(0, 2)
        a_lo = rng.uniform(-2, 2)
        a_hi = a_lo + rng.uniform(0, 2)
        lo, hi = module.derived_ratio(IV, [0, z_lo], [0, z_hi], [], [], [], [], a_lo, a_hi, {})
        values = [
            av * zv - zv**2
            for av, zv in itertools.product(
                np.linspace(a_lo, a_hi, 30), np.linspace(z_lo, z_hi, 300)
            )
        ]
        assert lo <= min(values) + 1e-12 and hi >= max(values) - 1e-12


def test_asin_is_clipped_in_a_derived_inverse_and_an_error_in_an_rhs(tmp_path):
    # The reading a = sin(y) + z of a real y gives a - z in [-1, 1] at the truth: an
    # overestimated argument is clipped. An rhs asin(z) over z in [0.5, 2] is
    # undefined on part of the box: a clear error, never a silently clipped bound.
    a = sp.Symbol("a")
    model = Model(
        "sensor",
        states=[w, y, z],
        rhs=[sp.asin(z), sp.Integer(0), sp.Integer(0)],
        domain={y: (-sp.pi / 2, sp.pi / 2)},
        derived=[
            Derived("tilt", reading=a, measures=sp.sin(y) + z, target=y, inverse=sp.asin(a - z))
        ],
    )
    module = build(model, tmp_path)
    lo, hi = module.derived_tilt(IV, [0, 0, 0.0], [0, 0, 0.5], [], [], [], [], 0.9, 1.2, {})
    assert lo <= math.asin(0.4) and hi >= math.pi / 2 - 1e-12 and hi <= math.pi / 2 + 1e-12
    with pytest.raises(BoundingError, match="asin"):
        bounds_of(module, model, [0.0, 0.0, 0.5], [0.0, 0.0, 2.0])
    dlo, dhi = bounds_of(module, model, [0.0, 0.0, 0.5], [0.0, 0.0, 1.0])
    assert dlo[0] <= math.asin(0.5) and dhi[0] >= math.pi / 2


FACE_PIECEWISE = [
    pytest.param(sp.Piecewise((y**2, y > 0), (0, True)), id="point-piecewise"),
    pytest.param(sp.Piecewise((y**2, y > 0), (0, True)) + z, id="piecewise-plus-varying"),
    pytest.param(sp.Piecewise((y, y > 0), (2 * y, True)) * z, id="piecewise-vertex"),
]


@pytest.mark.parametrize("expr", FACE_PIECEWISE)
@pytest.mark.parametrize("face", [3.0, -3.0])
def test_a_piecewise_fixed_by_the_face_is_decided_on_its_point_and_exact(expr, face, tmp_path):
    # On the face y = y_lo the Piecewise's condition is a point's: decided, so
    # the bound is the taken branch's, the optimum up to rounding.
    model = Model("face", states=[w, y, z], rhs=[sp.Integer(0), expr, sp.Integer(0)])
    side = analyze(model).states[1].lower
    assert side.exact
    module = build(model, tmp_path)
    dlo, dhi = bounds_of(module, model, [0.0, face, -1.0], [0.0, face, 2.0])
    rate = sp.lambdify((y, z), expr)
    values = [float(rate(face, zv)) for zv in np.linspace(-1.0, 2.0, 31)]
    assert dlo[1] <= min(values)
    assert dlo[1] == pytest.approx(min(values), rel=1e-12, abs=1e-12)


def test_a_point_polynomial_is_enclosed_despite_rounding_and_cancellation(tmp_path):
    # Monotone in every symbol: the bound is one polynomial of the ends,
    # computed in floating point; its widening must cover the rounding.
    from fractions import Fraction

    q = sp.Symbol("q")
    model = single(y**3 + 3 * z**2 * y - q, {y: POSITIVE, z: POSITIVE}, [q])
    module = build(model, tmp_path)
    assert "_e" in (tmp_path / "case.py").read_text()
    rng = np.random.default_rng(11)
    for _ in range(200):
        y_lo, z_lo = rng.uniform(0.1, 1e3, 2)
        exact = Fraction(y_lo) ** 3 + 3 * Fraction(z_lo) ** 2 * Fraction(y_lo)
        q_hi = float(exact) * (1 + rng.uniform(-1e-15, 1e-15))  # heavy cancellation
        lo = np.array([0.0, y_lo, z_lo, q_hi])
        dlo, _ = bounds_of(module, model, lo, lo + [0, 1, 1, 0])
        assert Fraction(dlo[0]) <= exact - Fraction(q_hi)
        assert float(exact - Fraction(q_hi)) - dlo[0] <= 1e-13 * float(exact)


def test_a_table_is_its_enclosed_value_on_its_arguments_face_and_its_range_elsewhere(tmp_path):
    s, speed, u = sp.symbols("s speed u")
    h, gain = sp.Function("h"), sp.Function("gain")
    model = Model(
        "tables",
        states=[s, speed],
        rhs=[h(s), h(s) * speed + gain(u)],
        inputs=[u],
        tables=[h, gain],
        domain={speed: POSITIVE},
    )
    module = build(model, tmp_path)
    assert module.TABLES == {"h": ("state", 0), "gain": ("input", 0)}
    # h: range [-1, 2], values about -0.5 at s_lo and 1.5 at s_hi, enclosed in
    # tab["h.at"]; gain: range [3, 4].
    tab = {
        "h": (-1.0, 2.0, -0.5, 1.5),
        "h.at": (-0.51, -0.49, 1.49, 1.51),
        "gain": (3.0, 4.0, 3.0, 4.0),
    }
    (ds_lo, dv_lo), (ds_hi, dv_hi) = module.bounds(IV, [0, 2], [1, 3], [0], [1], [], [], tab)
    assert (ds_lo, ds_hi) == (-0.51, 1.51)
    assert dv_lo == pytest.approx(-1.0 * 2 + 3.0, abs=1e-12)
    assert dv_hi == pytest.approx(2.0 * 3 + 4.0, abs=1e-12)


@pytest.mark.parametrize(
    ("expr", "name"),
    [
        pytest.param(sp.log(y) + z, "log", id="log"),
        pytest.param(sp.sqrt(y) * z, "sqrt", id="sqrt"),
        pytest.param(z / y, "div", id="division"),
    ],
)
def test_a_function_undefined_on_part_of_the_box_is_a_clear_run_time_error(expr, name, tmp_path):
    model = single(expr)
    module = build(model, tmp_path)
    with pytest.raises(BoundingError, match=name):
        bounds_of(module, model, [0.0, -1.0, 1.0], [0.0, 1.0, 2.0])


def test_monotone_elimination_is_not_trusted_across_a_pole_sympy_simplified_away(tmp_path):
    # sympy simplifies d/dy atan(tan(y)) to 1, yet the rate jumps from pi/2 to -pi/2
    # at the pole y = pi/2: the ends y_lo, y_hi do not bound it over [0, 3].
    model = single(sp.atan(sp.tan(y)))
    assert sp.diff(model.rhs[0], y) == 1
    notes = "\n".join(analyze(model).states[0].lower.notes)
    assert "monotone" not in notes
    module = build(model, tmp_path)
    with pytest.raises(BoundingError, match="tan"):
        bounds_of(module, model, [0.0, 0.0, 0.0], [0.0, 3.0, 0.0])
    dlo, dhi = bounds_of(module, model, [0.0, 0.2, 0.0], [0.0, 1.0, 0.0])
    assert dlo[0] <= 0.2 and dhi[0] >= 1.0


def _trig_range(a, b, rest, t_lo, t_hi):
    """The exact range of a cos t + b sin t + rest over [t_lo, t_hi] (mpmath, 50 digits)."""
    import mpmath

    mpmath.mp.dps = 50
    a, b, rest, t_lo, t_hi = (mpmath.mpf(v) for v in (a, b, rest, t_lo, t_hi))
    g = lambda t: a * mpmath.cos(t) + b * mpmath.sin(t) + rest  # noqa: E731
    values = [g(t_lo), g(t_hi)]
    top = mpmath.atan2(b, a)
    for s in (top, top + mpmath.pi):
        k = mpmath.ceil((t_lo - s) / (2 * mpmath.pi))
        if s + 2 * mpmath.pi * k <= t_hi:
            values.append(g(s + 2 * mpmath.pi * k))
    return min(values), max(values)


def test_a_trigonometric_family_takes_its_extremes_where_the_box_holds_their_angles(tmp_path):
    # g = k cos(y) + z sin(y) + z: the extreme values z -+ sqrt(k^2 + z^2) where the box of
    # y holds their angle, tested at the awkward boxes: widths 0, pi and 2 pi to a few ulps,
    # an extremum's angle at an end (the float nearest it), the angle across atan2's cut
    # (a = k < 0, b = z through 0), a point box antipodal to an extremum
    model = single(k * sp.cos(y) + z * sp.sin(y) + z, parameters=[k])
    assert "analytic" in "\n".join(analyze(model).states[0].lower.notes)
    module = build(model, tmp_path)
    rng = np.random.default_rng(21)
    pi = math.pi
    for _ in range(400):
        kv = rng.choice([rng.uniform(-2, 2), -1.0, 0.0])
        z_lo = rng.choice([rng.uniform(-1, 1), 0.0, -1e-300])
        z_hi = z_lo + rng.choice([0.0, rng.uniform(0, 1)])
        width = rng.choice([0.0, 1e-12, pi, math.nextafter(pi, 0), math.nextafter(pi, 4),
                            2 * pi, math.nextafter(2 * pi, 0), rng.uniform(0, 7), 1e-6])
        corner = (kv, rng.choice([z_lo, z_hi]))
        top = math.atan2(corner[1], corner[0]) + rng.choice([0.0, pi])
        top += 2 * pi * rng.integers(-2, 3)
        # (5e-7 inside: the end's value misses the extreme one by ~1e-13, past its rounding)
        y_lo = rng.choice([top, top - width, rng.uniform(-7, 7), top + pi, top - 5e-7])
        y_hi = y_lo + width
        lo, hi = [0.0, y_lo, z_lo, kv], [0.0, y_hi, z_hi, kv]
        dlo, dhi = bounds_of(module, model, lo, hi)
        ranges = [_trig_range(kv, zv, zv, y_lo, y_hi) for zv in (z_lo, z_hi)]
        true_lo, true_hi = float(min(r[0] for r in ranges)), float(max(r[1] for r in ranges))
        scale = 1 + abs(true_lo) + abs(true_hi)
        assert dlo[0] <= true_lo and dhi[0] >= true_hi
        assert true_lo - dlo[0] <= 1e-13 * scale and dhi[0] - true_hi <= 1e-13 * scale


def test_critical_points_are_not_trusted_across_a_pole(tmp_path):
    # d/dy (y + 1/y) = 0 at y = +-1 only, yet over [-1, 2] the rate is unbounded.
    model = single(y + 1 / y)
    notes = "\n".join(analyze(model).states[0].lower.notes)
    assert "analytic" not in notes
    module = build(model, tmp_path)
    with pytest.raises(BoundingError):
        bounds_of(module, model, [0.0, -1.0, 0.0], [0.0, 2.0, 0.0])
    dlo, dhi = bounds_of(module, model, [0.0, 0.5, 0.0], [0.0, 3.0, 0.0])
    # certified, not exact: a centered form over four cells of a wide box
    assert 2.0 - 0.15 <= dlo[0] <= 2.0 and dhi[0] >= 3.0 + 1 / 3
    dlo, _ = bounds_of(module, model, [0.0, 0.9, 0.0], [0.0, 1.2, 0.0])
    assert 2.0 - 0.005 <= dlo[0] <= 2.0  # the overestimation shrinks with the width


@pytest.mark.parametrize(
    "expr",
    [
        pytest.param(sp.Abs(y) + y**2, id="abs-kink"),
        pytest.param(sp.Min(y, 1 - y) * z, id="min-kink"),
        pytest.param((y**2) ** sp.Rational(1, 3) - y, id="cusp"),
    ],
)
def test_a_kink_or_cusp_is_never_left_to_critical_points(expr, tmp_path):
    model = single(expr)
    assert "analytic" not in "\n".join(analyze(model).states[0].lower.notes)
    module = build(model, tmp_path)
    fn = sp.lambdify(model.symbols, expr, "numpy")
    lo, hi = np.array([0.0, -1.0, 0.5]), np.array([0.0, 1.0, 2.0])
    dlo, dhi = bounds_of(module, model, lo, hi)
    values = grid_values(model, fn, lo, hi)
    assert dlo[0] <= values.min() + 1e-12 and dhi[0] >= values.max() - 1e-12


LEAVES = st.sampled_from([y, z, k, sp.Integer(2), sp.Rational(1, 3), sp.pi])
UNARY_FUNCTIONS = [sp.sin, sp.cos, sp.exp, sp.atan, sp.Abs, lambda e: e**2, lambda e: e**3]
BINARY_FUNCTIONS = [sp.Add, sp.Mul, lambda a, b: a - b, sp.Max, sp.Min]
EXPRESSIONS = st.recursive(
    LEAVES,
    lambda inner: st.one_of(
        st.tuples(st.sampled_from(UNARY_FUNCTIONS), inner).map(lambda fe: fe[0](fe[1])),
        st.tuples(st.sampled_from(BINARY_FUNCTIONS), inner, inner).map(
            lambda fab: fab[0](fab[1], fab[2])
        ),
    ),
    max_leaves=5,
)


@settings(max_examples=12, deadline=None)
@given(expr=EXPRESSIONS.filter(lambda e: bool(e.free_symbols & {y, z})), seed=st.integers(0, 99))
def test_random_expressions_get_sound_bounds(expr, seed, tmp_path_factory):
    model = single(expr, {}, [k] if k in expr.free_symbols else [])
    module = build(model, tmp_path_factory.mktemp("random"))
    fn = sp.lambdify(model.symbols, expr, "numpy")
    rng = np.random.default_rng(seed)
    for _ in range(3):
        lo, hi = random_box(model, rng)
        dlo, dhi = bounds_of(module, model, lo, hi)
        values = np.atleast_1d(face_values(model, fn, 0, "lo", lo, hi, 300, rng)).ravel()
        scale = 1 + np.max(np.abs(values))
        assert dlo[0] <= values.min() + 1e-12 * scale, expr
        assert dhi[0] >= values.max() - 1e-12 * scale, expr


@pytest.mark.parametrize(
    ("expr", "symbol"),
    [
        (y / (y + 1) * sp.sin(z), y),
        (k * sp.atan(z) / (k + z**2) + sp.cos(z) / k, k),
        (sp.exp(z) * (y**2 + 1) / (y - 2), y),
    ],
    ids=["function-coefficient", "function-in-two-terms", "improper"],
)
def test_partial_fractions_hold_function_calls_as_symbols_and_are_identities(expr, symbol):
    from cdci_gen.analysis.strategies.extension import _apart, _Opaque

    form = _apart(expr, symbol)
    assert not form.atoms(_Opaque)
    assert sp.simplify(form - expr) == 0
