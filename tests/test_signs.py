"""Generation-time sign proofs: exact arithmetic, never rounded to a false proof.

A monotone bound is only as sound as the proof of its derivative's sign.
The checks compare ``prove_sign`` with the exact value (``fractions``) of
affine and bilinear expressions whose extremes lie at the box's vertices.
"""

from fractions import Fraction
from itertools import product

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.analysis.signs import Range, enclose, prove_sign

x, y = sp.symbols("x y")
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def _box(ends: dict) -> dict:
    return {s: Range(sp.Float(lo), sp.Float(hi)) for s, (lo, hi) in ends.items()}


def _exact_sign(values: list[Fraction]) -> int | None:
    if all(v >= 0 for v in values):
        return 1
    if all(v <= 0 for v in values):
        return -1
    return None


@pytest.mark.parametrize(
    ("expr", "ends", "expected"),
    [
        # 0.1 * 3 rounds up to 0.30000000000000004 in doubles; exactly it is below.
        (sp.Float(0.1) * x - sp.Float(0.30000000000000004), {x: (3.0, 4.0)}, None),
        (sp.Float(0.1) * x - sp.Float(0.3), {x: (3.0, 4.0)}, 1),
        (x * y + sp.Float(-0.30000000000000004), {x: (0.1, 1.0), y: (3.0, 4.0)}, None),
        (sp.Float(9.81) * sp.cos(x), {x: (-1.5, 1.5)}, 1),
    ],
    ids=["rounded-product-is-not-a-proof", "exact-margin-proved", "box-ends", "cos-on-a-float-box"],
)
def test_float_constants_and_ends_are_exact(expr, ends, expected):
    assert prove_sign(expr, _box(ends)) == expected


def test_enclosure_of_floats_is_the_exact_rational_range():
    found = enclose(sp.Float(0.1) * x - sp.Float(0.30000000000000004), _box({x: (3.0, 4.0)}))
    exact_lo = Fraction(0.1) * 3 - Fraction(0.30000000000000004)
    assert Fraction(str(found.lo)) == exact_lo < 0


@settings(max_examples=200, deadline=None)
@given(a=finite, b=finite, lo=finite, width=st.floats(0, 1e3))
def test_affine_sign_is_proved_exactly_when_it_holds(a, b, lo, width):
    hi = lo + width
    exact = _exact_sign([Fraction(a) * Fraction(v) + Fraction(b) for v in (lo, hi)])
    got = prove_sign(sp.Float(a) * x + sp.Float(b), _box({x: (lo, hi)}))
    if got == 0:  # identically 0 only when both coefficients are
        assert a == 0 and b == 0
    else:
        assert got == exact


@settings(max_examples=100, deadline=None)
@given(c=finite, x_lo=finite, y_lo=finite, widths=st.tuples(st.floats(0, 10), st.floats(0, 10)))
def test_bilinear_proof_implies_the_exact_sign_at_every_vertex(c, x_lo, y_lo, widths):
    ends = {x: (x_lo, x_lo + widths[0]), y: (y_lo, y_lo + widths[1])}
    got = prove_sign(x * y + sp.Float(c), _box(ends))
    vertices = [
        Fraction(u) * Fraction(v) + Fraction(c) for u, v in product(ends[x], ends[y])
    ]
    if got == 1:
        assert all(v >= 0 for v in vertices)
    if got == -1:
        assert all(v <= 0 for v in vertices)


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ((x - sp.Float(0.1), {x: (0.1, 1.0)}), (x - sp.Rational(1, 10), {x: (0.1, 1.0)})),
        ((x * y, {x: (0.0, 1.0), y: (1.0, 2.0)}), (x * y, {x: (0.0, 1.0), y: (-1.0, 2.0)})),
    ],
    ids=["float-against-rational-constant", "same-expression-other-box"],
)
def test_a_remembered_enclosure_is_that_of_its_own_expression_and_box(first, second):
    # the memo of enclose is keyed by the exact expression and the ranges of its symbols
    for expr, ends in (first, second, first, second):
        box = _box(ends)
        found = enclose(expr, box)
        exact = {s: (Fraction(lo), Fraction(hi)) for s, (lo, hi) in ends.items()}
        values = [
            float(sp.Rational(expr.subs(dict(zip(exact, map(sp.Rational, corner), strict=True)))))
            for corner in product(*exact.values())
        ]
        assert float(found.lo) <= min(values) and float(found.hi) >= max(values)
    assert enclose(*_pair(first)) != enclose(*_pair(second))


def _pair(case):
    expr, ends = case
    return expr, _box(ends)
