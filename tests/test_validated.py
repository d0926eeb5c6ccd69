"""Specification of the validated mode (runtime/validated.py).

- Taylor models enclose: every operation, at every tau of the step, holds
  the exact value of the operation on any values its operands hold
  (functions through their expansion with a Lagrange remainder; min, max
  and tables through kinks);
- ``propagate(..., validated=True)`` is an enclosure of the bound ODE's
  exact solution: never inside the tight references (scipy DOP853 and RK45
  at rtol 1e-13 of the same bound ODE) by more than they disagree, on random
  railway boxes, point boxes and breakpoint crossings included, and on the
  vessel;
- errors are the default mode's;
- the C step (runtime/validated_tape.py, runtime/c/cdci_taylor.c) is the numpy
  step: the same steps, results within a few ulps of its.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from cdci_gen.errors import BoundingError, TableError
from cdci_gen.runtime import load_predictor, validated_tape
from cdci_gen.runtime import validated as v

ROOT = Path(__file__).resolve().parents[1]
THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])
rng = np.random.default_rng(7)
# a breakpoint every 5 m: a moving box crosses several in a fraction of a second
KINKY_X = np.arange(-200.0, 400.0, 5.0)
KINKY = {"r": (KINKY_X, rng.uniform(-2e-3, 2e-3, KINKY_X.size))}


@pytest.fixture(scope="module", params=["numpy", "C"])
def railway(request):
    """The railway predictor, the validated step on numpy Taylor models or in C."""
    if request.param == "C" and validated_tape.library() is None:
        pytest.skip("no C compiler")
    compile_ = False if request.param == "numpy" else None
    return load_predictor(ROOT / "generated" / "railway.py", compile=compile_)


@pytest.fixture(scope="module")
def vessel():
    if validated_tape.library() is None:
        pytest.skip("no C compiler")
    return load_predictor(ROOT / "generated" / "vessel.py")


# -- Taylor models ------------------------------------------------------------------
def model(ctx, coefficients, width):
    c = np.asarray(coefficients, float)
    return v.TM(c - width, c + width, ctx)


def holds(tm, tau, value):
    """The model's interval at tau (exact-enough float evaluation, 1e-12 slack) holds value."""
    powers = tau ** np.arange(tm.lo.size)
    lo = float(np.sum(tm.lo * powers))
    hi = float(np.sum(tm.hi * powers))
    slack = 1e-12 * (1 + abs(value))
    return lo - slack <= value <= hi + slack


POLY = st.lists(st.floats(-2, 2), min_size=v.ORDER + 1, max_size=v.ORDER + 1)
FUNCTIONS = [
    ("sin", math.sin, 0.0), ("cos", math.cos, 0.0), ("exp", math.exp, 0.0),
    ("atan", math.atan, 0.0), ("log", math.log, 3.0), ("sqrt", math.sqrt, 3.0),
    ("tan", math.tan, 0.0), ("asin", math.asin, 0.0),
]


@settings(max_examples=60, deadline=None)
@given(a=POLY, b=POLY, h=st.floats(1e-3, 0.3), tau=st.floats(0, 1), width=st.floats(0, 1e-3))
def test_arithmetic_of_models_holds_the_values_at_every_tau(a, b, h, tau, width):
    ctx = v._Context(v.ORDER, h)
    ta, tb = model(ctx, a, width), model(ctx, b, width)
    t = tau * h
    pa, pb = np.polyval(a[::-1], t), np.polyval(b[::-1], t)
    assert holds(ta + tb, t, pa + pb) and holds(ta - tb, t, pa - pb)
    assert holds(ta * tb, t, pa * pb) and holds(ta * 3.5, t, pa * 3.5)
    assert holds(v.tm_min(ta, tb), t, min(pa, pb)) and holds(v.tm_max(ta, tb), t, max(pa, pb))
    lo, hi = ta.range()
    assert lo <= pa <= hi


@pytest.mark.parametrize(("name", "fn", "shift"), FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
@settings(max_examples=25, deadline=None)
@given(a=POLY, h=st.floats(1e-3, 0.2), tau=st.floats(0, 1))
def test_functions_of_models_hold_the_values_at_every_tau(name, fn, shift, a, h, tau):
    ctx = v._Context(v.ORDER, h)
    coefficients = [shift + a[0] * (0.3 if name in ("tan", "asin") else 1.0), *a[1:]]
    if name in ("tan", "asin"):
        coefficients = [c * 0.3 for c in coefficients]
    g = model(ctx, coefficients, 0.0)
    t = tau * h
    x = float(np.polyval(coefficients[::-1], t))
    result = getattr(v._F, name)(g)
    assert holds(result, t, fn(x))


@settings(max_examples=80, deadline=None)
@given(a=POLY, b=POLY, h=st.floats(1e-3, 0.3), tau=st.floats(0, 1))
def test_atan2_of_models_holds_the_values_on_every_branch(a, b, h, tau):
    """atan2(y, x) on models: atan(y / x) (x > 0), +-pi/2 - atan(x / y) (y of one
    sign), atan(y / x) + pi (x < 0 <= y), else [-pi, pi] (y crosses 0 with x < 0)."""
    ctx = v._Context(v.ORDER, h)
    y, x = model(ctx, a, 0.0), model(ctx, b, 0.0)
    t = tau * h
    py, px = float(np.polyval(a[::-1], t)), float(np.polyval(b[::-1], t))
    result = v._F.atan2(y, x)
    # (an infinite coefficient, of a quotient by a model near 0, holds everything)
    assert not result.is_finite() or holds(result, t, math.atan2(py, px))


def test_min_and_max_at_a_tie_keep_the_order_of_the_models():
    """Two models equal at the start of the step (a point box's ends) diverge at once:
    their min and max are smooth relaxations (a - [0, d] ...), not the edges, whose
    width would grow as tau (the order dropping to one)."""
    h = 0.01
    ctx = v._Context(v.ORDER, h)
    a, b = model(ctx, [1.0, 1.0, 0.5, 0, 0], 1e-16), model(ctx, [1.0, 2.0, 0, 0, 0], 1e-16)
    for m, pick in ((v.tm_min(a, b), min), (v.tm_max(a, b), max)):
        for tau in np.linspace(0, h, 11):
            assert holds(m, tau, pick(1 + tau + 0.5 * tau**2, 1 + 2 * tau))
        lo, hi = m.at_end()
        assert hi - lo < 1e-14


def test_a_kink_inside_the_step_takes_both_sides():
    ctx = v._Context(v.ORDER, 0.1)
    g = model(ctx, [-0.05, 1.0, 0, 0, 0], 0.0)  # crosses 0 at tau = 0.05
    m = v.tm_max(g, g.lift(0.0))
    for tau in np.linspace(0, 0.1, 11):
        assert holds(m, tau, max(0.0, -0.05 + tau))
    cond = g < 0.0
    assert not cond.certain and cond.possible


@pytest.mark.parametrize("compile", [False, True], ids=["numpy", "compiled"])
def test_a_switch_and_its_switch_back_inside_one_step_are_enclosed(compile):
    # tests/fixtures/pulse.py: y's rate is 1000 on x in [1/2, 1/2 + 1e-3] only, so from
    # the point (0, 0) y(1) = 1. The default mode steps over the pulse unseen (every
    # stage outside it: y in [-9e-13, 9e-13]; runtime/integrate.py); the validated
    # mode's Picard inclusion bounds the rates over the whole step.
    pred = load_predictor(Path(__file__).parent / "fixtures" / "pulse.py", compile=compile)
    lo, hi = pred.propagate(0.0, 1.0, [0.0, 0.0], [0.0, 0.0], [], [], [], [], validated=True)
    assert lo[0] <= 1.0 <= hi[0] and lo[1] <= 1.0 <= hi[1]


# -- propagate(..., validated=True) against tight references ------------------------
def references(pred, span, box, tables):
    n = len(pred.states)
    prepared = pred._prepare_tables(tables)

    def rhs(_t, y):
        # the rates as propagate evaluates them; a point box's reference ends cross
        # by an ulp of rounding (the exact ones never do): evaluated on their hull
        dom_lo, dom_hi = pred.state_domain
        e_lo = np.minimum(np.maximum(y[:n], dom_lo), dom_hi)
        e_hi = np.minimum(np.maximum(y[n:], dom_lo), dom_hi)
        e_lo, e_hi = np.minimum(e_lo, e_hi), np.maximum(e_lo, e_hi)
        dlo, dhi = pred._evaluate(prepared, [e_lo, e_hi, *box[2:]])
        return np.concatenate([dlo, dhi])

    y0 = np.concatenate(box[:2])
    ends = [solve_ivp(rhs, (0.0, span), y0, method=m, rtol=1e-13, atol=1e-15).y[:, -1]
            for m in ("DOP853", "RK45")]
    return ends[0], np.abs(ends[0] - ends[1])


def assert_encloses(pred, span, box, tables=None):
    lo, hi = pred.propagate(0.0, span, *box, tables, validated=True)
    ref, disagree = references(pred, span, box, tables)
    n = len(pred.states)
    # the references integrate the generated bounds with their outward paddings; the
    # validated result encloses the real-arithmetic bounds, so it may lie inside a
    # reference by their effect (a railway point box: 3e-19 on alpha = -3.2e-5 at
    # p = -1, whose exact value, by mpmath at 40 digits, it holds)
    slack = disagree + 4 * np.spacing(np.abs(ref)) + 2.0**-40 * np.abs(ref)
    assert np.all(lo - ref[:n] <= slack[:n]), (lo - ref[:n], slack[:n])
    assert np.all(ref[n:] - hi <= slack[n:]), (ref[n:] - hi, slack[n:])


# Derandomized: the same examples in every run (see the known failure below).
@settings(max_examples=4, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(
    p=st.floats(-50, 50), speed=st.floats(1, 40), alpha=st.floats(-0.02, 0.02),
    half=st.sampled_from([0.0, 0.0, 1e-6, 0.5]), fj=st.floats(100, 400),
    span=st.floats(0.01, 0.1),
)
def test_railway_validated_encloses_the_exact_solution(railway, p, speed, alpha, half, fj, span):
    centre = np.array([p, speed, alpha])
    widths = half * np.array([2.0, 0.2, 0.002])
    box = (centre - widths, centre + widths, np.array([fj]), np.array([fj + 10 * half]), THETA,
           THETA)
    assert_encloses(railway, span, box, KINKY)


def test_a_railway_point_box_from_the_origin_at_1_m_s_is_enclosed(railway):
    # found by random search; the TableError it raised came from the references
    # (their ends crossing by an ulp), not from the validated mode
    box = (np.array([0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([100.0]),
           np.array([100.0]), THETA, THETA)
    assert_encloses(railway, 0.0625, box, KINKY)


def test_a_railway_point_box_across_breakpoints_is_enclosed(railway):
    # 40 m/s for 0.15 s: 6 m, the point crossing a 5-m breakpoint or two
    box = (np.array([1.0, 40.0, 0.0]), np.array([1.0, 40.0, 0.0]), np.array([300.0]),
           np.array([300.0]), THETA, THETA)
    assert_encloses(railway, 0.15, box, KINKY)


def test_the_vessel_validated_encloses_the_exact_solution(vessel):
    theta = np.array([25.8, 33.8, 2.76, 0.72, 0.86, 1.90])
    box = (np.array([0.0, 0.0, 0.3, 1.0, -0.2, -0.05]), np.array([0.5, 0.5, 0.5, 1.2, 0.2, 0.05]),
           np.array([0.4, 0.2]), np.array([0.41, 0.21]), theta * 0.98, theta * 1.02)
    assert_encloses(vessel, 0.02, box)
    point = (box[0], box[0], box[2], box[2], theta, theta)
    assert_encloses(vessel, 0.02, point)


def test_validated_errors_are_the_default_modes(railway):
    box = (np.array([395.0, 30.0, 0.0]), np.array([396.0, 30.0, 0.0]), np.array([300.0]),
           np.array([300.0]), THETA, THETA)
    with pytest.raises(TableError):
        railway.propagate(0.0, 1.0, *box, KINKY, validated=True)
    with pytest.raises(BoundingError, match="t1 >= t0"):
        railway.propagate(1.0, 0.0, *box, KINKY, validated=True)


def test_a_zero_length_span_returns_the_box(railway):
    box = (np.array([1.0, 4.0, 0.0]), np.array([2.0, 5.0, 0.01]), np.array([300.0]),
           np.array([300.0]), THETA, THETA)
    lo, hi = railway.propagate(2.0, 2.0, *box, KINKY, validated=True)
    assert np.array_equal(lo, box[0]) and np.array_equal(hi, box[1])


def test_box_runner_takes_the_validated_mode(railway):
    box = [1.0, 4.0, 0.0, 2.0, 5.0, 0.01, 300.0, 300.0, *THETA, *THETA]
    runner = railway.box_runner(KINKY)
    parts = (np.array(box[:3]), np.array(box[3:6]), np.array([300.0]), np.array([300.0]), THETA,
             THETA)
    lo, hi = railway.propagate(0.0, 0.05, *parts, KINKY, validated=True)
    assert runner.propagate(0.0, 0.05, box, validated=True) == [*lo.tolist(), *hi.tolist()]


def test_the_runners_validated_flat_path_hands_what_it_does_not_take_to_propagate(railway):
    """BoxRunner.propagate's validated C path (validated.validated_flat) takes only a
    span its controller finishes; a zero span, a crossed interval, a NaN state are
    propagate's: the box back, the same errors."""
    runner = railway.box_runner(KINKY, validated=True)
    box = [1.0, 4.0, 0.0, 2.0, 5.0, 0.01, 300.0, 300.0, *THETA, *THETA]
    assert runner.propagate(2.0, 2.0, box) == box[:6]
    crossed = [*box[:6], 300.0, 299.0, *THETA, *THETA]
    with pytest.raises(BoundingError):
        runner.propagate(0.0, 0.05, crossed)
    with pytest.raises(BoundingError):
        railway.propagate(0.0, 0.05, *(np.array(p) for p in (
            box[:3], box[3:6], [300.0], [299.0], THETA, THETA)), KINKY, validated=True)
    assert v.validated_flat(
        railway._module, 0.0, 0.05, [math.nan, *box[1:]], railway._prepare_tables(KINKY),
        railway._table_args, railway.state_domain, rtol=1e-11, atol=1e-13, max_steps=10,
    ) is None


@pytest.mark.parametrize("box", [
    pytest.param((np.array([1.0, 10.0, 0.0]), np.array([2.0, 10.2, 0.002]), np.array([200.0]),
                  np.array([210.0]), THETA, THETA), id="box"),
    pytest.param((np.array([1.0, 40.0, 0.0]), np.array([1.0, 40.0, 0.0]), np.array([300.0]),
                  np.array([300.0]), THETA, THETA), id="point-across-breakpoints"),
])
def test_the_c_step_is_the_numpy_step(box, monkeypatch):
    """Without its float guess, the C step is the numpy step: the same steps and
    evaluations, results within 1e-12."""
    if validated_tape.library() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "railway.py", compile=False)
    args = (pred._module, 0.0, 0.05, box, pred._prepare_tables(KINKY), pred._table_args,
            pred.state_domain)
    lo_n, hi_n, stats_n = v.validated_propagate(*args)
    monkeypatch.setattr(v, "GUESS_ITERATIONS", (0, 0))
    lo_c, hi_c, stats_c = v.validated_propagate(*args, compiled=True)
    assert vars(stats_c) == vars(stats_n)
    scale = 1e-12 * (1 + np.abs(lo_n))
    assert np.all(np.abs(lo_c - lo_n) <= scale) and np.all(np.abs(hi_c - hi_n) <= scale)


@pytest.mark.parametrize(("box", "span"), [
    pytest.param((np.array([1.0, 10.0, 0.0]), np.array([2.0, 10.2, 0.002]), np.array([200.0]),
                  np.array([210.0]), THETA, THETA), 0.5, id="box"),
    pytest.param((np.array([1.0, 40.0, 0.0]), np.array([1.0, 40.0, 0.0]), np.array([300.0]),
                  np.array([300.0]), THETA, THETA), 0.3, id="point-across-breakpoints"),
])
def test_the_c_steps_float_guess_saves_evaluations_not_width(box, span, monkeypatch):
    """The C step's guess (GUESS_ITERATIONS Picard iterations on float polynomials,
    checked first): fewer evaluations on Taylor models (measured: 131 against 225,
    81 against 162), no more steps, widths within 10% (the box's to 3e-10; the
    point box's, ~1e-11 of rounding, 5% wider); a guess only, the inclusion check
    is the proof."""
    if validated_tape.library() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "railway.py")
    args = (pred._module, 0.0, span, box, pred._prepare_tables(KINKY), pred._table_args,
            pred.state_domain)
    lo, hi, guessed = v.validated_propagate(*args, compiled=True)
    monkeypatch.setattr(v, "GUESS_ITERATIONS", (0, 0))
    lo_p, hi_p, plain = v.validated_propagate(*args, compiled=True)
    assert guessed.accepted + guessed.rejected <= plain.accepted + plain.rejected
    assert guessed.evaluations < 0.8 * plain.evaluations
    assert np.all(hi - lo <= 1.1 * (hi_p - lo_p))


def test_the_held_values_instructions_run_once_per_box_as_a_prologue(monkeypatch):
    """The kinematic bicycle's slip angle is a function of its inputs and parameters
    only: its instructions (most of the tape) form the prologue, run once per box;
    the C step, evaluating only the rest per evaluation, gives bit for bit what the
    whole tape evaluated each time gives."""
    if validated_tape.library() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "kinematic_bicycle.py", compile=False)
    code, _, slots = validated_tape.record(pred._module)
    hoisted, prologue, more = validated_tape.hoist(code, slots, ())
    keeps = int(np.sum(hoisted[:prologue, 0] == validated_tape.OPS.index("KEEP")))
    assert prologue - keeps > 0.9 * code.shape[0] and hoisted.shape[0] == code.shape[0] + keeps
    assert more == slots + keeps
    box = (np.array([0.0, 1.0, 0.3, 10.0]), np.array([0.5, 1.5, 0.32, 10.5]),
           np.array([0.1, 0.5]), np.array([0.12, 0.6]), np.array([1.156, 1.422]),
           np.array([1.16, 1.43]))
    args = (pred._module, 0.0, 0.2, box, [], [], pred.state_domain)
    runs = []
    for whole in (False, True):
        if whole:
            monkeypatch.setattr(validated_tape, "hoist", lambda c, k, _: (c, 0, k))
        monkeypatch.setattr(validated_tape._STEPPERS, "kept", {}, raising=False)
        lo, hi, stats = v.validated_propagate(*args, compiled=True)
        runs.append((lo.tolist(), hi.tolist(), vars(stats)))
    assert runs[0] == runs[1] and runs[0][2]["accepted"] > 5


def test_the_c_range_of_a_model_keeps_a_negative_term_that_underflows(tmp_path):
    """x(tau) = -1e-300 tau over a step of 1e-30 s is negative on (0, h]; its term's
    product with h underflows to -0: the C range's lower end is still below 0 (the
    numpy range's is), so no comparison decides x >= 0 from it."""
    import subprocess

    from cdci_gen.runtime import compiled as cpath

    cc = cpath.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    for name in (validated_tape.SOURCE, *validated_tape.HEADERS):
        (tmp_path / name).write_text(cpath.c_source(name))
    (tmp_path / "probe.c").write_text(
        f'#include "{validated_tape.SOURCE}"\n#include <stdio.h>\n'
        "int main(void) {\n  tm x; double lo, hi;\n  set_h(1e-30);\n"
        "  tm_const(&x, 0.0, 0.0);\n  x.lo[1] = x.hi[1] = -1e-300;\n"
        '  tm_range(&x, &lo, &hi);\n  printf("%.17g %.17g", lo, hi);\n  return 0;\n}\n'
    )
    subprocess.run([cc[0], *validated_tape._CFLAGS, "-o", "probe", "probe.c", "-lm"],
                   cwd=tmp_path, check=True, capture_output=True, timeout=120)
    lo, hi = map(float, subprocess.run([str(tmp_path / "probe")], check=True,
                                       capture_output=True, text=True).stdout.split())
    assert lo < 0.0 <= hi
    ctx = v._Context(v.ORDER, 1e-30)
    c = np.zeros(v.ORDER + 1)
    c[1] = -1e-300
    assert v.TM(c.copy(), c.copy(), ctx).range()[0] < 0.0


# -- values of parameters, inputs and constants only: rigorous, not trusted ----------
def _probe_module(rate):
    """A one-state module whose bounds are ``rate(iv, th_lo, th_hi)`` (the lower and
    the upper rate) of its one parameter, with no padding (what a generated kernel
    would add): only the validated evaluation's own rounding can make it enclose."""
    import types

    module = types.ModuleType(f"probe_{rate.__name__}")
    module.STATES, module.INPUTS, module.PARAMETERS, module.TABLES = ("x",), (), ("th",), ()

    def bounds(iv, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tab):
        lo, hi = rate(iv, th_lo[0], th_hi[0])
        return [lo], [hi]

    module.bounds = bounds
    return module


def _cancelling(iv, th, _):
    r = (1.0 + th) - 1.0  # th exactly, 0 in floats for th = 2**-60
    return r, r


def _exp_minus_one(iv, th, _):
    r = iv.f.exp(th) - 1.0  # expm1(th), 0 in floats for th = 1e-17
    return r, r


def _tan_kernel_of_a_point(iv, th_lo, th_hi):
    # its pole test compares tan(th_lo) with tan(th_hi), one real for a point: decided
    return iv.tan(th_lo, th_hi)


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "C"])
@pytest.mark.parametrize(("rate", "th", "exact"), [
    (_cancelling, 2.0**-60, 2.0**-60), (_exp_minus_one, 1e-17, math.expm1(1e-17)),
    (_tan_kernel_of_a_point, 0.3, math.tan(0.3)),
])
def test_values_of_parameters_only_are_enclosed_not_rounded(compiled, rate, th, exact):
    """x' = rate(th) from x = 0 over 1 s is x(1) = the rate's exact value, which its
    round-to-nearest evaluation loses (0): the result still holds it; and a kernel
    comparing a function of a point with itself decides (no step fails)."""
    if compiled and validated_tape.library() is None:
        pytest.skip("no C compiler")
    box = (np.zeros(1), np.zeros(1), np.zeros(0), np.zeros(0), np.array([th]), np.array([th]))
    domain = (np.array([-np.inf]), np.array([np.inf]))
    lo, hi, stats = v.validated_propagate(_probe_module(rate), 0.0, 1.0, box, [], [], domain,
                                          compiled=compiled)
    assert lo[0] <= exact <= hi[0]
    assert stats.rejected == 0  # every step decided (on the C path: by the C step)


def _padded_rate(iv, th_lo, th_hi):
    # a point expression with a (deliberately huge) rounding bound: the generator's form
    return iv.padded(3.0 * th_lo, 0.5)


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "C"])
def test_a_padded_point_expression_is_its_real_value_on_models(compiled):
    """Every value of the Taylor models is the real result of its operations, so
    ``iv.padded(value, error)`` is the value itself (the padding, for floating-point
    rounding, would only widen it): x' = 3 th from 0 over 1 s is [3 th] to a few ulps,
    not [3 th - 0.5, 3 th + 0.5]; the C tape records no padding."""
    if compiled and validated_tape.library() is None:
        pytest.skip("no C compiler")
    th = 0.1
    box = (np.zeros(1), np.zeros(1), np.zeros(0), np.zeros(0), np.array([th]), np.array([th]))
    domain = (np.array([-np.inf]), np.array([np.inf]))
    module = _probe_module(_padded_rate)
    lo, hi, _ = v.validated_propagate(module, 0.0, 1.0, box, [], [], domain, compiled=compiled)
    assert lo[0] <= 3 * th <= hi[0] and hi[0] - lo[0] < 1e-13
    if compiled:
        code, _, _ = validated_tape.record(module)
        assert validated_tape.OPS.index("LT") not in code[:, 0]  # no `error < inf`


def _kernel_rate(iv, th_lo, th_hi):
    return iv.add(th_lo, th_hi, 1.0, 1.0)


def test_the_c_tape_records_a_kernel_without_its_rounding_widenings():
    """The float kernels widen each result for its rounding (down_exact: x (1 -+ 2**-50)
    and a tiny, capped: products, a min, a select); on the C tape, whose values are real
    results, ``[th, th] + 1`` is the ADD alone, and x(1) = th + 1 to a few ulps."""
    if validated_tape.library() is None:
        pytest.skip("no C compiler")
    code, _, _ = validated_tape.record(_probe_module(_kernel_rate))
    used = {validated_tape.OPS[k] for k in code[:, 0]}
    assert "ADD" in used and not used & {"FMIN", "FMAX", "MUL", "SELECT", "ELSE"}
    th = 0.44
    box = (np.zeros(1), np.zeros(1), np.zeros(0), np.zeros(0), np.array([th]), np.array([th]))
    domain = (np.array([-np.inf]), np.array([np.inf]))
    for compiled in (False, True):
        lo, hi, _ = v.validated_propagate(_probe_module(_kernel_rate), 0.0, 1.0, box, [], [],
                                          domain, compiled=compiled)
        assert lo[0] <= th + 1 <= hi[0] and hi[0] - lo[0] < 1e-13


def _kink_module():
    """x' = 1, y' = max(x - 0.3, 0) from the origin: y's rate kinks at t = 0.3."""
    import types

    module = types.ModuleType("probe_kink")
    module.STATES, module.INPUTS, module.PARAMETERS, module.TABLES = ("x", "y"), (), (), ()

    def bounds(iv, x_lo, x_hi, u_lo, u_hi, th_lo, th_hi, tab):
        return [1.0, iv.fmax(x_lo[0] - 0.3, 0.0)], [1.0, iv.fmax(x_hi[0] - 0.3, 0.0)]

    module.bounds = bounds
    return module


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "C"])
def test_a_step_rejected_across_a_kink_is_retaken_to_end_on_it(compiled):
    """The step that crosses t = 0.3 is rejected for its width (max(x - 0.3, 0) of the
    first order over it) and retaken to end where x - 0.3 provably keeps its sign; the
    next starts at the tie, which the smooth max takes at full order: one rejected
    step, y(1) = 0.245 to 1e-13 (without the landing: 15 rejected, 4e-10 wide)."""
    if compiled and validated_tape.library() is None:
        pytest.skip("no C compiler")
    box = (np.zeros(2), np.zeros(2), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    domain = (np.full(2, -np.inf), np.full(2, np.inf))
    lo, hi, stats = v.validated_propagate(_kink_module(), 0.0, 1.0, box, [], [], domain,
                                          compiled=compiled)
    assert lo[1] <= 0.7**2 / 2 <= hi[1] and hi[1] - lo[1] < 1e-13
    assert stats.rejected == 1


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "C"])
def test_a_point_box_across_breakpoints_stays_a_point_and_steps_end_on_them(
        compiled, monkeypatch):
    """40 m/s for 0.3 s across the 5-m breakpoints: a step ends where the last
    polynomial puts an end of the position past a breakpoint (not rejected for the
    crossing), and a breakpoint an end crosses enters the range as the value at the
    box's point nearest it: the point box stays ~1e-11 wide (5e-6 with the
    breakpoint's value held over the whole step)."""
    if compiled and validated_tape.library() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "railway.py", compile=False)
    box = (np.array([1.0, 40.0, 0.0]), np.array([1.0, 40.0, 0.0]), np.array([300.0]),
           np.array([300.0]), THETA, THETA)
    args = (pred._module, 0.0, 0.3, box, pred._prepare_tables(KINKY), pred._table_args,
            pred.state_domain)
    lo, hi, stats = v.validated_propagate(*args, compiled=compiled)
    assert np.all(hi - lo < 1e-10)
    monkeypatch.setattr(v, "_predict_crossing", lambda *a: a[-1])
    _, _, unpredicted = v.validated_propagate(*args)
    assert stats.rejected < unpredicted.rejected


_SLOW = [pytest.mark.slow, pytest.mark.skipif(os.environ.get("CDCI_GEN_SLOW") != "1",
                                              reason="set CDCI_GEN_SLOW=1 (~7 s)")]


@pytest.mark.parametrize("compiled", [pytest.param(False, marks=_SLOW), True], ids=["numpy", "C"])
def test_steps_after_the_first_start_from_the_last_polynomial(compiled, monkeypatch):
    """A cold step takes ORDER + 2 evaluations before its check, a warm one (from the
    last verified polynomial) WARM_ITERATIONS: the same steps, the same widths."""
    if compiled and validated_tape.library() is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "railway.py", compile=False)
    smooth = {"r": (np.array([-200.0, 400.0]), np.array([1e-3, -1e-3]))}
    box = (np.array([1.0, 10.0, 0.0]), np.array([2.0, 10.2, 0.002]), np.array([200.0]),
           np.array([210.0]), THETA, THETA)
    args = (pred._module, 0.0, 1.0, box, pred._prepare_tables(smooth), pred._table_args,
            pred.state_domain)
    monkeypatch.setattr(v, "GUESS_ITERATIONS", (0, 0))  # the C step's float guess: none
    lo, hi, warm = v.validated_propagate(*args, compiled=compiled)
    iterations = v.WARM_ITERATIONS
    monkeypatch.setattr(v, "WARM_ITERATIONS", 0)
    lo_c, hi_c, cold = v.validated_propagate(*args, compiled=compiled)
    assert (warm.accepted, warm.rejected) == (cold.accepted, cold.rejected) == (11, 0)
    assert cold.evaluations == (v.ORDER + 3) * 11
    assert warm.evaluations == v.ORDER + 3 + (iterations + 1) * 10
    assert np.allclose(hi - lo, hi_c - lo_c, rtol=1e-9, atol=0)


def test_an_if_else_decided_over_the_step_skips_the_side_not_taken():
    """The trailer chain's interval kernels (sin, cos, min/max of candidates) are
    if-else chains decided over a step: after the first evaluation only the rows the
    decisions need run (a SELECT deciding otherwise reruns the whole tape: 58% of the
    rows on this box's three cold steps), the float guess's runs likewise on their own
    decisions, and every step's ends are bit for bit those of the whole tapes."""
    lib = validated_tape.library()
    if lib is None:
        pytest.skip("no C compiler")
    pred = load_predictor(ROOT / "generated" / "trailer_chain.py", compile=False)
    recorded = validated_tape.record(pred._module)
    held = [np.array([4.9, 0.09]), np.array([5.1, 0.11]), np.array([2.7, 3.9, 3.9, 3.9]),
            np.array([2.9, 4.1, 4.1, 4.1])]
    y = np.array([0.28, 0.18, 0.08, -0.02, 0.32, 0.22, 0.12, 0.02])
    runs = []
    for whole in (False, True):
        step = validated_tape.TaylorStepper(lib, recorded, pred._module, held, [], [], {},
                                            pred.state_domain)
        step._tape.planned = -1 if whole else 0
        ends = [step.step(y, h, None, v.WARM_ITERATIONS, guessing)[1].copy()
                for guessing in ((0, 0), v.GUESS_ITERATIONS) for h in (0.01, 0.003, 0.02)]
        runs.append((ends, step._tape.executed / step.evaluations,
                     step._tape.fexecuted / step._tape.guesses))
    rows = step._tape.length - step._tape.prologue  # per evaluation, the prologue once
    assert all(np.array_equal(a, b) for a, b in zip(runs[0][0], runs[1][0], strict=True))
    assert runs[0][1] < 0.7 * rows < rows <= runs[1][1]
    assert runs[0][2] < 0.7 * rows < rows <= runs[1][2]
