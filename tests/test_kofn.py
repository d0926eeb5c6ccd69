"""Specification of cdci_gen.algebra.kofn: relaxed intersections, Poisson-binomial risk."""

import itertools
import math

import numpy as np
import pytest

from cdci_gen import CI
from cdci_gen.algebra.kofn import (
    at_least_risk,
    exceed_risk,
    relaxed_intersection,
    relaxed_intersections,
    relaxed_level_arrays,
    relaxed_levels,
)
from cdci_gen.errors import ConfidenceError

ACCELEROMETER_RISK = 1e-4  # each of the railway's three accelerometers: 1 - 1e-4


def brute_force_at_least_risk(risks, k):
    total = []
    for miss in itertools.product([False, True], repeat=len(risks)):
        if len(risks) - sum(miss) < k:
            total.append(math.prod(r if m else 1.0 - r for r, m in zip(risks, miss, strict=True)))
    return math.fsum(total)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_at_least_risk_is_the_poisson_binomial_tail(k):
    risks = [0.1, 0.25, 0.05, 0.4]
    assert at_least_risk(risks, k) == pytest.approx(brute_force_at_least_risk(risks, k), rel=1e-13)


def test_two_of_three_accelerometers_fail_together_rarely():
    # fewer than 2 of 3 hold: at least 2 miss, about 3 r^2
    got = at_least_risk([ACCELEROMETER_RISK] * 3, 2)
    assert got == pytest.approx(3 * ACCELEROMETER_RISK**2 - 2 * ACCELEROMETER_RISK**3, rel=1e-12)


def test_levels_one_and_n_are_union_and_intersection_risks():
    risks = [1e-9, 2e-9, 3e-9]
    assert at_least_risk(risks, 1) == pytest.approx(6e-27, rel=1e-12)
    assert at_least_risk(risks, 3) == pytest.approx(6e-9, rel=1e-8)


INTERVALS = [CI(0.0, 4.0, 0.9), CI(1.0, 5.0, 0.9), CI(3.0, 8.0, 0.9), CI(7.0, 9.0, 0.9)]


@pytest.mark.parametrize(
    ("k", "lower", "upper"),
    [
        pytest.param(1, 0.0, 9.0, id="k1-hull"),
        pytest.param(2, 1.0, 8.0, id="k2"),
        pytest.param(3, 3.0, 4.0, id="k3"),
    ],
)
def test_relaxed_intersection_is_the_hull_of_points_covered_k_times(k, lower, upper):
    got = relaxed_intersection(INTERVALS, k)
    assert (got.lower, got.upper) == (lower, upper)
    assert got.risk == at_least_risk([iv.risk for iv in INTERVALS], k)


def test_no_point_covered_k_times_gives_empty():
    assert relaxed_intersection(INTERVALS, 4).is_empty


def test_touching_intervals_cover_their_common_point_twice():
    got = relaxed_intersection([CI(0.0, 1.0, 0.9), CI(1.0, 2.0, 0.9)], 2)
    assert (got.lower, got.upper) == (1.0, 1.0)


def test_relaxed_intersection_matches_a_dense_grid():
    rng = np.random.default_rng(7)
    lo = rng.uniform(0.0, 10.0, 6)
    ivs = [CI(a, a + w, 0.9) for a, w in zip(lo, rng.uniform(0.5, 4.0, 6), strict=True)]
    grid = np.linspace(-1.0, 15.0, 16001)
    depth = sum(iv.contains(grid).astype(int) for iv in ivs)
    for k, got in enumerate(relaxed_intersections(ivs), start=1):
        covered = grid[depth >= k]
        if covered.size == 0:
            assert got.is_empty
        else:
            assert got.lower <= covered[0] <= got.lower + 1e-3
            assert got.upper - 1e-3 <= covered[-1] <= got.upper


def test_holds_the_truth_whenever_k_inputs_do():
    truth = 2.0
    ivs = [CI(1.5, 2.5, 0.9), CI(1.9, 3.0, 0.9), CI(5.0, 6.0, 0.9)]  # two hold, one outlier
    assert relaxed_intersection(ivs, 2).contains(truth)


@pytest.mark.parametrize("k", [0, 4, 1.5, True])
def test_level_outside_1_n_is_an_error(k):
    with pytest.raises(ConfidenceError, match="level k="):
        relaxed_intersection(INTERVALS[:3], k)


def test_empty_input_is_an_error():
    with pytest.raises(ConfidenceError, match="x2 is the empty interval"):
        relaxed_intersections([CI(0, 1, 0.9), CI(0, 1, 0.9) & CI(2, 3, 0.9)])


@pytest.mark.parametrize("k", [1, 2])
def test_a_positive_tail_that_underflows_is_never_rounded_to_zero(k):
    risks = [1e-200, 1e-200, 1e-200]
    assert at_least_risk(risks, k) > 0.0
    assert relaxed_intersection([CI.from_risk(0.0, 1.0, r) for r in risks], k).risk > 0.0


def test_a_tail_needing_a_certain_interval_to_miss_is_zero():
    assert at_least_risk([1e-200, 0.0], 1) == 0.0


# -- over nested horizons (horizon fusion's family) -----------------------


@pytest.mark.parametrize("q", [0, 1, 2, 3])
def test_one_horizon_s_tail_is_the_poisson_binomial_tail(q):
    risks = [[1e-4, 2e-4, 3e-3], [1e-2, 5e-4], [1e-4] * 3]
    flat = [r for instant in risks for r in instant]
    expected = at_least_risk(flat, len(flat) - q)
    assert exceed_risk(risks, {3: q}) == pytest.approx(expected, rel=1e-12)


def test_nested_horizons_share_their_failures_exactly():
    """P(some horizon exceeds its allowance), by enumerating every miss pattern."""
    risks = [[0.1, 0.2], [0.05], [0.3, 0.01]]
    limits = {1: 0, 2: 1, 3: 1}
    flat = [(k, r) for k, instant in enumerate(risks) for r in instant]
    exact = 0.0
    for pattern in itertools.product([0, 1], repeat=len(flat)):
        p = math.prod(r if m else 1 - r for m, (_, r) in zip(pattern, flat, strict=True))
        failed = [k for m, (k, _) in zip(pattern, flat, strict=True) if m]
        if any(sum(1 for k in failed if k < length) > q for length, q in limits.items()):
            exact += p
    assert exceed_risk(risks, limits) == pytest.approx(exact, rel=1e-12)


def test_tiny_tails_keep_their_digits():
    assert exceed_risk([[1e-10] * 3], {1: 1}) == pytest.approx(3e-20, rel=1e-9)
    assert exceed_risk([[1e-200] * 3], {1: 1}) > 0.0
    assert exceed_risk([[1e-4] * 3], {1: 3}) == 0.0


# -- many runs at once ---------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 4])
def test_the_array_levels_are_each_run_s_relaxed_levels(n):
    rng = np.random.default_rng(n)
    lower = rng.uniform(-1.0, 1.0, (n, 40))
    upper = lower + rng.uniform(-0.3, 1.0, (n, 40))  # some intervals cover no point
    out_lo, out_hi = relaxed_level_arrays(list(zip(lower, upper, strict=True)), 2)
    for run in range(40):
        usable = [(a, b) for a, b in zip(lower[:, run], upper[:, run], strict=True) if a <= b]
        levels = relaxed_levels([u[0] for u in usable], [u[1] for u in usable])
        for left_out in range(3):
            k = n - left_out
            if k <= 0:
                expected = (-math.inf, math.inf)  # no constraint
            elif k > len(usable) or levels[k - 1] is None:
                expected = (math.inf, -math.inf)  # no point covered k times
            else:
                expected = levels[k - 1]
            assert (out_lo[left_out, run], out_hi[left_out, run]) == expected
