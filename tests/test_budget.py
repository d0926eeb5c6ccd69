"""The budget on symbolic work: caps fire, say so in the report, and cost no soundness.

Each case is a rate that would send sympy into a long rewrite, a huge
derivative or an exhausting series of sign proofs; with the caps of
``cdci_gen.analysis.budget`` it generates at once, the report names the cap
that fell back, and the bounds still enclose the rate at sampled points of
random faces.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from generated_helpers import bounds_of, face_values, load_module

from cdci_gen.analysis import analyze, budget
from cdci_gen.emit import render
from cdci_gen.model import Model

w, x, y, z, k = sp.symbols("w x y z k")


def _many_terms(n: int) -> sp.Expr:
    """A sum of n terms in x, y, z, k: about 7 n operations."""
    return sum(sp.sin(j * x + k * y) * (x - j * z) for j in range(1, n + 1))


def _switches(n: int) -> sp.Expr:
    """n Piecewise of 3 branches each, on different conditions: 3**n combinations."""
    return sum(
        sp.Piecewise((x, y < -sp.Rational(j, 10)), (x * y, y < sp.Rational(j, 10)), (z, True))
        for j in range(1, n + 1)
    )


REWRITES = "rewrites (expand, factor, together, cancel, apart) not attempted"
CASES = [
    pytest.param(
        _switches(4) + k * x,
        (
            "piecewise: folding not attempted "
            f"(81 branch combinations > cap {budget.FOLD_COMBINATIONS})",
        ),
        id="too-many-branch-combinations-to-fold",
    ),
    pytest.param(
        _switches(4) + sp.Abs(x - y) * k,
        (
            "piecewise: folding not attempted "
            f"(81 branch combinations > cap {budget.FOLD_COMBINATIONS})",
            # each |g| tied to the rest doubles the branches of the abs strategy's fold
            "abs: folding not attempted "
            f"(162 branch combinations > cap {budget.FOLD_COMBINATIONS})",
        ),
        id="an-absolute-value-among-too-many-branch-combinations",
    ),
    pytest.param(
        (x + y + z) ** 40 - k * x,
        (f"{REWRITES} ({math.comb(42, 2) + 1} predicted terms > cap {budget.EXPAND_TERMS})",),
        id="expansion-predicted-too-large",
    ),
    pytest.param(
        _many_terms(60),
        (
            f"monotone: sign of d/dk not attempted ({budget.ops(sp.diff(_many_terms(60), k))} "
            f"ops > cap {budget.SIGN_OPS})",
            f"monotone: sign proofs not attempted (allowance of {budget.ALLOWANCE} units spent)",
            f"{REWRITES} ({budget.ops(_many_terms(60))} ops > cap {budget.REWRITE_OPS})",
            f"analytic candidates not attempted ({budget.ops(_many_terms(60))} ops > cap "
            f"{budget.ANALYTIC_OPS})",
        ),
        id="derivative-too-large-allowance-spent-rewrites-and-candidates-capped",
    ),
    pytest.param(
        _many_terms(120),
        (
            f"monotone: sign proofs not attempted ({budget.ops(_many_terms(120))} ops > cap "
            f"{budget.DIFF_OPS})",
        ),
        id="too-large-to-differentiate",
    ),
]


@pytest.mark.parametrize(("rate", "notes"), CASES)
def test_a_capped_rate_generates_reports_the_cap_and_stays_sound(rate, notes, tmp_path):
    model = Model("capped", states=[w, x, y, z], rhs=[rate, 0, 0, 0], parameters=[k])
    analysis = analyze(model)
    lines = analysis.states[0].lower.notes + analysis.states[0].upper.notes
    report = analysis.report()
    for note in notes:
        assert f"budget: {note}" in lines, lines
        assert f"    budget: {note}" in report
    filename, contents = render(analysis)
    (tmp_path / filename).write_text(contents)
    module = load_module(tmp_path / filename)
    fn = sp.lambdify(model.symbols, rate, "numpy")
    rng = np.random.default_rng(3)
    for _ in range(10):
        centre = rng.uniform(-1, 1, 5)
        half = rng.choice([0.0, 0.01, 0.2], 5)
        lo, hi = centre - half, centre + half
        dlo, dhi = bounds_of(module, model, lo, hi)
        for side, bound in (("lo", dlo[0]), ("hi", dhi[0])):
            values = face_values(model, fn, 0, side, lo, hi, 200, rng)
            scale = 1 + np.max(np.abs(values))
            if side == "lo":
                assert bound <= np.min(values) + 1e-12 * scale
            else:
                assert bound >= np.max(values) - 1e-12 * scale


def test_rates_under_the_caps_leave_no_budget_line():
    model = Model("small", states=[w, x, y], rhs=[x * y - x, 0, 0])
    assert not any("budget:" in line for line in analyze(model).report())


@pytest.mark.parametrize(
    ("expr", "terms"),
    [
        pytest.param(x + y, 2, id="sum"),
        pytest.param((x + y) * (y + z + 1), 6, id="product"),
        pytest.param((x + y + z) ** 3, math.comb(5, 2), id="multinomial"),
        pytest.param(sp.sin((x + y) ** 2) + 1, 1 + 3 + 1, id="deep-in-a-function"),
    ],
)
def test_expanded_terms_bounds_what_expand_produces(expr, terms):
    assert budget.expanded_terms(expr) == terms
    assert len(sp.Add.make_args(sp.expand(expr))) <= terms


def _bounds_enclose(model, module, index, rng):
    fn = sp.lambdify(model.symbols, model.rhs[index], "numpy")
    for _ in range(10):
        centre = rng.uniform(-1, 1, len(model.symbols))
        half = rng.choice([0.0, 0.01, 0.2], len(model.symbols))
        lo, hi = centre - half, centre + half
        dlo, dhi = bounds_of(module, model, lo, hi)
        for side, bound in (("lo", dlo[index]), ("hi", dhi[index])):
            values = face_values(model, fn, index, side, lo, hi, 200, rng)
            scale = 1 + np.max(np.abs(values))
            if side == "lo":
                assert bound <= np.min(values) + 1e-12 * scale
            else:
                assert bound >= np.max(values) - 1e-12 * scale


def test_a_model_beyond_its_allowance_falls_back_rate_by_rate_says_so_and_stays_sound(
    monkeypatch, tmp_path
):
    # the same rate twice: the centered forms of the first (330 units) leave too
    # little of an allowance of 400 for the second, which falls back
    rate = sp.sin(x) * sp.cos(x + y) + x * y
    model = Model("spent", states=[w, z, x, y], rhs=[rate, rate, 0, 0], parameters=[k])
    assert "centered form" in " ".join(analyze(model).states[1].lower.notes)
    monkeypatch.setattr(budget.Allowance, "of", classmethod(lambda cls, size, faces: cls(400)))
    analysis = analyze(model)
    spent = "budget: centered form not attempted (the model's allowance of 400 units"
    first, second = analysis.states[0], analysis.states[1]
    assert not any(n.startswith(spent) for n in first.lower.notes)
    assert any(n.startswith(spent) for n in second.lower.notes + second.upper.notes)
    assert any(line.startswith(f"    {spent}") for line in analysis.report())
    filename, contents = render(analysis)
    (tmp_path / filename).write_text(contents)
    module = load_module(tmp_path / filename)
    rng = np.random.default_rng(5)
    for index in (0, 1):
        _bounds_enclose(model, module, index, rng)


def test_the_models_allowance_is_linear_in_its_size_with_a_floor_per_face():
    assert budget.Allowance.of(10_000, 10).total == 10_000 * budget.MODEL_UNITS_PER_OP
    assert budget.Allowance.of(3, 10).total == 10 * budget.ALLOWANCE


@pytest.mark.parametrize(
    "expr",
    [
        pytest.param(-x / (3 * y) - 2 * x * y + sp.Rational(-1, 3), id="negatives-and-divisions"),
        pytest.param(sp.exp(x) * sp.E ** y - sp.sin(x) ** -1, id="exp-and-reciprocals"),
        pytest.param(
            sp.Piecewise((x, sp.And(x < 1, sp.Or(y > 2, y < -2))), (sp.Max(x, y), True)),
            id="piecewise-and-logic",
        ),
        pytest.param(sp.Abs(x - y) ** sp.Rational(3, 2) / (1 + x**2) ** 2, id="powers"),
    ],
)
def test_the_dag_count_is_sympys_count_ops(expr):
    shared = sp.atan(expr) + expr * sp.cos(expr) - sp.diff(expr * y, x)
    for e in (expr, shared):
        assert budget.counted(e, {}) == sp.count_ops(e)
