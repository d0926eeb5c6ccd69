"""Specification of the compiled certified strategy "centered" (analysis.strategies.centered).

Its run-time kernels (``iv.cell``, ``iv.centre_lo``/``centre_hi``,
``iv.intersect``) on both backends; the strategy on one-symbol problems
against the exact range; and the trailer chain (models/trailer_chain.py,
the problem it replaces the run-time branch-and-bound on) generated,
compilable and sound on random boxes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from generated_helpers import ROOT, bounds_of, face_values, load_module
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen import Model
from cdci_gen.analysis import METHODS, ORDER, analyze
from cdci_gen.analysis.strategies import context
from cdci_gen.analysis.strategies.centered import CenteredForm, differentiable
from cdci_gen.emit import generate
from cdci_gen.model import load_model_file
from cdci_gen.runtime.interval_ops import CasadiOps, NumpyOps

IV = NumpyOps()
CHAIN_MODEL = load_model_file(ROOT / "models" / "trailer_chain.py")["model"]
CHAIN = load_module(ROOT / "generated" / "trailer_chain.py")
TOLERANCE = 1e-12

ends = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(ends, ends, st.integers(1, 7))
def test_the_cells_cover_the_interval_in_order(a, b, m):
    lo, hi = min(a, b), max(a, b)
    cells = [IV.cell(lo, hi, k, m) for k in range(m)]
    assert cells[0][0] == lo and cells[-1][1] == hi
    for (c_lo, c_hi), (n_lo, _) in zip(cells, cells[1:] + [(hi, hi)], strict=True):
        assert lo <= c_lo <= c_hi <= hi and c_hi == n_lo


@pytest.mark.parametrize(
    "lo, hi",
    [(-math.inf, math.inf), (-math.inf, 0.0), (1.0, math.inf), (2.0, 2.0)],
    ids=["whole-line", "left-ray", "right-ray", "point"],
)
def test_an_unbounded_or_degenerate_interval_is_still_covered(lo, hi):
    cells = [IV.cell(lo, hi, k, 3) for k in range(3)]
    assert cells[0][0] == lo and cells[-1][1] == hi
    assert all(c_lo <= c_hi for c_lo, c_hi in cells)
    for gl, gh in ((-1.0, 2.0), (-math.inf, math.inf), (math.nan, math.nan)):
        for centre in (IV.centre_lo, IV.centre_hi):
            c, c_again = centre(gl, gh, lo, hi)
            assert c == c_again and lo <= c <= hi and math.isfinite(c)


@pytest.mark.parametrize(
    "gl, gh, lower_centre, upper_centre",
    [(0.5, 2.0, 1.0, 3.0), (-2.0, -0.5, 3.0, 1.0), (-1.0, 3.0, 1.5, 2.5), (0.0, 0.0, 1.0, 3.0)],
    ids=["increasing", "decreasing", "mixed-baumann", "constant"],
)
def test_the_centre_follows_the_sign_of_the_derivative(gl, gh, lower_centre, upper_centre):
    assert IV.centre_lo(gl, gh, 1.0, 3.0)[0] == pytest.approx(lower_centre)
    assert IV.centre_hi(gl, gh, 1.0, 3.0)[0] == pytest.approx(upper_centre)


def test_the_intersection_ignores_a_nan_second_enclosure():
    assert IV.intersect(-1.0, 2.0, 0.0, 5.0) == (0.0, 2.0)
    assert IV.intersect(-1.0, 2.0, math.nan, math.nan) == (-1.0, 2.0)


def test_the_casadi_kernels_give_the_numpy_values():
    import casadi

    z = casadi.SX.sym("z", 4)
    ops = CasadiOps()
    outputs = [*ops.cell(z[0], z[1], 1, 3), *ops.centre_lo(z[2], z[3], z[0], z[1])]
    outputs += [*ops.centre_hi(z[2], z[3], z[0], z[1]), *ops.intersect(z[0], z[1], z[2], z[3])]
    function = casadi.Function("k", [z], [casadi.vertcat(*outputs)])
    for point in ([1.0, 4.0, -1.0, 3.0], [-2.0, -1.0, 0.5, 0.7], [0.0, 1e300, -2.0, 1.0]):
        a, b, gl, gh = point
        expected = [*IV.cell(a, b, 1, 3), *IV.centre_lo(gl, gh, a, b)]
        expected += [*IV.centre_hi(gl, gh, a, b), *IV.intersect(a, b, gl, gh)]
        np.testing.assert_array_equal(np.array(function(point)).ravel(), expected)


t, s = sp.symbols("t s")


@pytest.mark.parametrize(
    "expr, expected",
    [
        (t * sp.exp(t), True),
        (sp.sin(t) / (1 + t**2) + sp.atan(t * s), True),
        (t**3 * sp.tan(t), True),
        (sp.sqrt(t) + t, False),
        (sp.Abs(t) * t, False),
        (sp.log(t) * t, False),
        (t ** sp.Rational(3, 2) * t, True),
    ],
    ids=["exp", "rational-atan", "tan", "sqrt", "abs", "log", "power-3/2"],
)
def test_only_expressions_with_derivatives_defined_where_they_are_qualify(expr, expected):
    ctx = context({t: "t", s: "s"}, {}, {})
    assert differentiable(expr, ctx) is expected


def one_symbol_bound(expr, lo, hi):
    """The strategy's lower and upper bound of expr over t in [lo, hi] (numpy)."""
    from cdci_gen.analysis.ir import End
    from cdci_gen.emit.render import _Block

    ends = (End("t_lo"), End("t_hi"))
    ctx = context({t: "t"}, {t: ends}, {}, ORDER)
    bound = CenteredForm().bound(expr, ctx)
    block = _Block([0])
    lower = block.interval(bound.lo)[0]
    upper = block.interval(bound.hi)[1]
    scope = {"iv": IV, "t_lo": lo, "t_hi": hi}
    exec("\n".join(block.lines), scope)
    return eval(lower, scope), eval(upper, scope)


def natural_bound(expr, lo, hi):
    """The natural interval extension of expr over t in [lo, hi] (numpy)."""
    from cdci_gen.analysis.strategies.centered import natural
    from cdci_gen.emit.render import _Block

    block = _Block([0])
    code = block.interval(natural(expr, context({t: "t"}, {}, {})))
    scope = {"iv": IV, "t_lo": lo, "t_hi": hi}
    exec("\n".join(block.lines), scope)
    return eval(code[0], scope), eval(code[1], scope)


@pytest.mark.parametrize(
    "expr, lo, hi, looseness",
    [
        (t * sp.exp(-t), 0.0, 3.0, 0.4),  # natural extension: 7.2
        (sp.sin(3 * t) * sp.cos(t), -1.0, 2.0, 0.13),  # 0.14
        (t / (1 + t**2), -2.0, 2.0, 0.9),  # 3.0
        (sp.sin(2 * sp.atan(10 * t)) * (1 - t), 0.05, 0.4, 0.08),  # 0.072
    ],
    ids=["peak", "trig-product", "rational", "tire-curve"],
)
def test_the_bound_encloses_the_range_tighter_than_the_natural_extension(
    expr, lo, hi, looseness
):
    lower, upper = one_symbol_bound(expr, lo, hi)
    grid = sp.lambdify(t, expr, "numpy")(np.linspace(lo, hi, 20001))
    f_min, f_max = grid.min(), grid.max()
    assert lower <= f_min and upper >= f_max
    n_lo, n_hi = natural_bound(expr, lo, hi)
    assert lower >= n_lo and upper <= n_hi
    # over four cells of a wide box (excess width over the range, relative to it)
    assert (upper - lower) - (f_max - f_min) <= looseness * (f_max - f_min)


def test_a_monotone_direction_decided_on_the_box_is_exact():
    # t exp(-t) increases on [0, 1]: the centre is the end, the bound the value there
    lower, upper = one_symbol_bound(t * sp.exp(-t), 0.0, 0.5)
    assert lower == pytest.approx(0.0, abs=1e-14)
    assert upper == pytest.approx(0.5 * math.exp(-0.5), rel=1e-12)


def test_centered_replaces_the_run_time_branch_and_bound_in_the_default_order():
    assert "centered" in METHODS and "optimize" in METHODS
    assert "optimize" not in ORDER
    assert ORDER.index("analytic") < ORDER.index("centered") < ORDER.index("enclosure")


def test_the_trailer_chain_is_compilable_and_says_how_it_was_bounded():
    assert CHAIN.COMPILABLE is True
    report = "\n".join(CHAIN.REPORT)
    assert "centered form over theta1, theta2" in report
    assert "branch-and-bound" not in report


def test_the_committed_trailer_chain_is_up_to_date(tmp_path):
    path = generate(CHAIN_MODEL, tmp_path, model_path=ROOT / "models" / "trailer_chain.py")
    assert path.read_bytes() == (ROOT / "generated" / "trailer_chain.py").read_bytes()


@st.composite
def chain_boxes(draw):
    headings = [draw(st.floats(-3.0, 3.0)) for _ in range(4)]
    widths = [draw(st.sampled_from([0.0, 1e-4, 0.05, 0.5, 2.0, 7.0])) for _ in range(4)]
    v_lo = draw(st.floats(-10.0, 10.0))
    d_lo = draw(st.floats(-0.6, 0.5))
    lengths = [draw(st.floats(0.5, 5.0)) for _ in range(4)]
    lo = [*headings, v_lo, d_lo, *lengths]
    hi = [h + w for h, w in zip(headings, widths, strict=True)]
    hi += [v_lo + draw(st.floats(0, 2)), min(d_lo + draw(st.floats(0, 0.2)), 0.6)]
    hi += [x * draw(st.sampled_from([1.0, 1.05, 1.5])) for x in lengths]
    return np.array(lo), np.array(hi)


def assert_bound_encloses(side: str, bound: float, values: np.ndarray) -> None:
    """A lower bound at most, an upper bound at least, every sampled face value (to TOLERANCE)."""
    scale = TOLERANCE * (1.0 + np.max(np.abs(values)))
    if side == "lo":
        assert bound <= np.min(values) + scale
    else:
        assert bound >= np.max(values) - scale


@settings(max_examples=60, deadline=None)
@given(chain_boxes(), st.integers(0, 2**32 - 1))
def test_the_trailer_chain_bounds_enclose_every_face_point(box, seed):
    lo, hi = box
    rng = np.random.default_rng(seed)
    dlo, dhi = bounds_of(CHAIN, CHAIN_MODEL, lo, hi)
    functions = [sp.lambdify(CHAIN_MODEL.symbols, f, "numpy") for f in CHAIN_MODEL.rhs]
    for i in range(4):
        for side, bound in (("lo", dlo[i]), ("hi", dhi[i])):
            values = face_values(CHAIN_MODEL, functions[i], i, side, lo, hi, 300, rng)
            assert_bound_encloses(side, bound, values)


def test_a_model_of_one_peaked_rate_gets_no_optimizer_and_no_analytic_candidates():
    x, a = sp.symbols("x a")
    model = Model(
        name="peak",
        states=[x],
        rhs=[a * sp.sin(2 * sp.atan(a * x)) * sp.exp(-a * x)],
        parameters=[a],
        domain={a: (0, sp.oo)},
    )
    analysis = analyze(model)
    assert analysis.compilable
    assert "centered form over a" in "\n".join(analysis.report())


A4 = sp.symbols("a b c d")
#: Four centred symbols: the grid (at most three cut) cannot cut them all: mixed form.
MIXED = sp.sin(A4[0] * A4[1] + A4[2]) * sp.cos(A4[0] - A4[3]) + A4[1] * A4[2] * A4[3] * A4[0] ** 2


def box_bound(expr, symbols, lo, hi, plain=False):
    """The strategy's bound of expr over the box [lo, hi] of symbols (numpy), and its note.

    ``plain``: the plain centered form over the whole box instead (no cells, not mixed).
    """
    from cdci_gen.analysis.ir import End
    from cdci_gen.emit.render import _Block

    names = {z: z.name for z in symbols}
    ends = {z: (End(f"{z.name}_lo"), End(f"{z.name}_hi")) for z in symbols}
    ctx = context(names, ends, {}, ORDER)
    bound = CenteredForm().bound(expr, ctx)
    nodes = (bound.lo, bound.hi)
    if plain:
        derivatives = {z: sp.diff(expr, z) for z in symbols}
        nodes = CenteredForm()._forms(expr, ctx, list(symbols), derivatives, [], 1, False)
    block = _Block([0])
    lower, upper = block.interval(nodes[0])[0], block.interval(nodes[1])[1]
    scope = {"iv": IV}
    for z, a, b in zip(symbols, lo, hi, strict=True):
        scope[f"{z.name}_lo"], scope[f"{z.name}_hi"] = a, b
    exec("\n".join(block.lines), scope)
    return eval(lower, scope), eval(upper, scope), bound.notes_lo[0]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
    st.lists(st.sampled_from([0.0, 1e-3, 0.1, 0.5, 2.0]), min_size=4, max_size=4),
    st.integers(0, 2**32 - 1),
)
def test_the_mixed_form_encloses_every_point_of_the_box(lo, widths, seed):
    lo = np.array(lo)
    hi = lo + np.array(widths)
    lower, upper, note = box_bound(MIXED, A4, lo, hi)
    assert note.startswith("mixed centered form over a, b, c, d")
    rng = np.random.default_rng(seed)
    points = np.vstack([rng.uniform(lo, hi, (500, 4)), np.where(rng.random((64, 4)) < 0.5, lo, hi)])
    values = sp.lambdify(A4, MIXED, "numpy")(*points.T)
    scale = 1e-12 * (1 + np.max(np.abs(values)))
    assert lower <= values.min() + scale and upper >= values.max() - scale


def test_the_mixed_form_is_tighter_than_the_plain_one_on_a_tire_force_difference():
    # two saturating tire curves of one slip variable, cancelling: each slope over the whole
    # box is wide, the mixed form takes the later slopes at the earlier centres
    B_, C_, u, v = sp.symbols("B C u v")
    expr = sp.sin(C_ * sp.atan(B_ * (u - v))) - sp.sin(C_ * sp.atan(B_ * (u + v) / 2))
    symbols = (B_, C_, u, v)
    lo, hi = np.array([9.5, 1.25, 0.05, 0.0]), np.array([10.5, 1.35, 0.08, 0.01])
    lower, upper, note = box_bound(expr, symbols, lo, hi)
    assert note.startswith("mixed centered form")
    plain_lo, plain_hi, _ = box_bound(expr, symbols, lo, hi, plain=True)
    grid = np.stack(np.meshgrid(*[np.linspace(a, b, 9) for a, b in zip(lo, hi, strict=True)]), -1)
    values = sp.lambdify(symbols, expr, "numpy")(*grid.reshape(-1, 4).T)
    assert lower <= values.min() and upper >= values.max()
    assert plain_lo <= values.min() and plain_hi >= values.max()
    excess, plain_excess = (upper - lower), (plain_hi - plain_lo)
    excess -= values.max() - values.min()
    plain_excess -= values.max() - values.min()
    assert excess < 0.75 * plain_excess  # measured 0.63
    n_lo, n_hi = natural_bound_of(expr, symbols, lo, hi)
    assert lower >= n_lo and upper <= n_hi


def natural_bound_of(expr, symbols, lo, hi):
    from cdci_gen.analysis.strategies.centered import natural
    from cdci_gen.emit.render import _Block

    block = _Block([0])
    code = block.interval(natural(expr, context({z: z.name for z in symbols}, {}, {})))
    scope = {"iv": IV}
    for z, a, b in zip(symbols, lo, hi, strict=True):
        scope[f"{z.name}_lo"], scope[f"{z.name}_hi"] = a, b
    exec("\n".join(block.lines), scope)
    return eval(code[0], scope), eval(code[1], scope)


# -- one cell or the grid, chosen per box at run time ---------------------------


class ForcedOps(NumpyOps):
    """numpy kernels whose switches take one variant (``forced``) or record their index."""

    def __init__(self, forced=None):
        super().__init__()
        self.forced, self.indices = forced, []

    def straddles(self, *ends):
        index = super().straddles(*ends)
        self.indices.append(np.asarray(index))
        return index if self.forced is None else np.full(np.shape(index), self.forced)


def chain_batch(rng, n, spread):
    """n random chain boxes (the six argument lists of ``bounds``), headings within spread."""
    centre = rng.uniform(-spread, spread, (n, 4))
    half = rng.choice([0.0, 1e-3, 0.02, 0.1, 0.5], (n, 4))
    v = rng.uniform(-5.0, 10.0, n)
    delta = rng.uniform(-0.5, 0.5, n)
    lengths = rng.uniform(0.5, 5.0, (n, 4))
    lo = [*(centre - half).T, v - 0.1, delta - 0.02, *lengths.T]
    hi = [*(centre + half).T, v + 0.1, delta + 0.02, *(lengths * 1.02).T]
    return [np.array(c) for c in lo], [np.array(c) for c in hi]


def chain_bounds(iv, lo, hi):
    dlo, dhi = CHAIN.bounds(iv, lo[:4], hi[:4], lo[4:6], hi[4:6], lo[6:], hi[6:], {})
    return np.array(dlo), np.array(dhi)


def test_the_chain_takes_one_cell_where_the_slopes_have_signs_and_the_grid_elsewhere():
    rng = np.random.default_rng(3)
    spy = ForcedOps()
    chain_bounds(spy, *chain_batch(rng, 400, 0.6))
    assert len(spy.indices) == 2  # one switch per non-monotone rate, both faces together
    for index in spy.indices:
        assert 0 < index.mean() < 1  # both variants taken on some boxes


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0, 1]))
def test_each_variant_of_the_chain_encloses_every_face_point(seed, variant):
    # forced on every box, where the slopes have signs or not: both are enclosures
    rng = np.random.default_rng(seed)
    lo, hi = chain_batch(rng, 3, 2.0)
    dlo, dhi = chain_bounds(ForcedOps(variant), lo, hi)
    functions = [sp.lambdify(CHAIN_MODEL.symbols, f, "numpy") for f in CHAIN_MODEL.rhs]
    for row in range(3):
        box_lo = np.array([c[row] for c in lo])
        box_hi = np.array([c[row] for c in hi])
        for i in (2, 3):
            for side, bound in (("lo", dlo[i, row]), ("hi", dhi[i, row])):
                values = face_values(CHAIN_MODEL, functions[i], i, side, box_lo, box_hi, 200, rng)
                assert_bound_encloses(side, bound, values)


def test_where_the_slopes_have_signs_one_cell_is_as_tight_as_the_grid():
    rng = np.random.default_rng(5)
    lo, hi = chain_batch(rng, 300, 0.6)
    cheap, grid = (chain_bounds(ForcedOps(k), lo, hi) for k in (0, 1))
    spy = ForcedOps()
    chosen = chain_bounds(spy, lo, hi)
    signed = spy.indices[0] == 0  # the theta2 rate's switch
    assert signed.sum() > 100
    for end in (0, 1):  # the one cell is exact in theta1 there: no looser than the grid
        lower_is_max = end == 0
        a, b = cheap[end][2, signed], grid[end][2, signed]
        tolerance = 1e-12 * (1 + np.abs(b))
        assert np.all(a >= b - tolerance) if lower_is_max else np.all(a <= b + tolerance)
        np.testing.assert_array_equal(chosen[end][2, signed], cheap[end][2, signed])
        np.testing.assert_array_equal(chosen[end][2, ~signed], grid[end][2, ~signed])


def test_the_compiled_switch_runs_the_variant_the_numpy_path_chooses():
    # the conditional (only the chosen variant runs) gives the inline build's bits (every
    # variant built, the value selected: what a tape runs); numpy agrees to a few ulps, as
    # CasADi and numpy do on this model without a switch (docs/architecture.md)
    import casadi

    from cdci_gen.runtime import compiled

    staged = compiled.bounds_function(CHAIN)
    assert staged.is_a("MXFunction")  # the variants are conditionals: only one runs
    ops = CasadiOps()
    sym, tab_sx, tab = compiled._symbols(CHAIN)
    dlo, dhi = CHAIN.bounds(ops, *(compiled._parts(sym[k]) for k in compiled._BOX), tab)
    assert ops.switches is None
    ins = [sym[k] for k in compiled._BOX] + [tab_sx]
    inline = casadi.Function("inline", ins, [casadi.vertcat(*dlo), casadi.vertcat(*dhi)])
    rng = np.random.default_rng(7)
    lo, hi = chain_batch(rng, 60, 0.6)
    spy = ForcedOps()
    n_lo, n_hi = chain_bounds(spy, lo, hi)
    assert all(0 < index.mean() < 1 for index in spy.indices)
    for row in range(60):
        box = [np.array([c[row] for c in part]) for part in (lo, hi)]
        args = [box[0][:4], box[1][:4], box[0][4:6], box[1][4:6], box[0][6:], box[1][6:], []]
        c_lo, c_hi, undefined = (np.array(v).ravel() for v in staged(*args))
        assert undefined[0] == 0
        i_lo, i_hi = (np.array(v).ravel() for v in inline(*args))
        np.testing.assert_array_equal(c_lo, i_lo)
        np.testing.assert_array_equal(c_hi, i_hi)
        np.testing.assert_allclose(c_lo, n_lo[:, row], rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(c_hi, n_hi[:, row], rtol=1e-14, atol=1e-300)


def test_a_form_with_an_undefined_operation_is_not_chosen_at_run_time():
    # a division by a varying quantity may flag the box undefined: the grid stays static
    ctx = context({t: "t", s: "s"}, {}, {})
    bound = CenteredForm().bound(t * sp.exp(-t) / (s + 2), ctx)
    assert "else one cell" not in bound.notes_lo[0]
    bound = CenteredForm().bound(t * sp.exp(-t) * s, ctx)
    assert "else one cell" in bound.notes_lo[0]
