"""The embedded Runge-Kutta integrators of the bound dynamics (Python path).

Two explicit embedded pairs with a first-same-as-last stage, a max-norm
error control and a standard step-size controller; the compiled path
(:mod:`cdci_gen.runtime.compiled`) runs the same algorithm, with the same
coefficients and decisions, in C:

- :data:`DORMAND_PRINCE_853`, Dormand and Prince's 8th-order method with
  its 5th- and 3rd-order error estimators (DOP853: Hairer, Norsett &
  Wanner, *Solving Ordinary Differential Equations I*, II.10), 12 stages;
- :data:`DORMAND_PRINCE_54`, Dormand and Prince's RK5(4)7M, 6 stages.

Which one a model integrates with is :func:`tableau_for`'s choice, by the
smoothness of its bound dynamics. Where they are smooth and the tolerances
tight (below), the high order takes far fewer evaluations of the bounds,
which are the cost of a propagate: over a second of the trailer chain at
rtol 1e-11, 122 against 320 (10 steps against 53), and it agrees better
with the tight reference (the vessel: 1.7e-11 relative against 2.9e-10).
A model with tables has bound dynamics that are piecewise linear in time
between the tables' breakpoints, kinked at each: there a method's order
buys nothing past the next kink, steps are short (between readings, a
fraction of a second), and the 8th-order method's 12 stages cost twice
the 5(4) pair's 6 for the same steps (the railway in lockstep: 67.7
evaluations per 0.5-s span against 35.8).

Kinks without tables cost the same way. The single-track car's bound
dynamics switch branches of their mins, maxes and tests as the box moves:
over a second from its representative box (bench/bench_compile.py part 4)
DOP853 takes 234 accepted and 264 rejected steps, 5978 evaluations; the
accepted steps' error norms are tiny (median 1e-7: no smooth error limits
them) and the rejected ones large (median 22), the step cut at each switch
and regrown; the spectral radius of the Jacobian times the step stays below
0.6 (not stiffness). From standstill 721 of 875 steps fall in the first
0.2 s, while the box of vx straddles the low-speed switch (spectral radius
up to 1.7e3 /s, still below 1.5 times the step). There Dormand-Prince 5(4)
takes 3212 evaluations from the box (8180 against 10502 from standstill),
with a result 2e-8 relative from DOP853's; it is not chosen for that model
(:func:`tableau_for` decides by tables only).

What is and is not guaranteed (the default mode)
    The local error estimate of every accepted step is below ``atol + rtol *
    max(|y|, |y_new|)`` per component (max norm). The estimate of a
    component is, for the 8th-order method, Hairer's combination of its two
    embedded estimates, ``e5**2 / hypot(e5, e3 / 10)`` (at most ``|e5|``);
    for the 5(4) pair, the difference of its 5th- and 4th-order solutions.
    That is an estimate, not a proof: the global error is not rigorously
    bounded (this is not a validated integrator). As a hedge the result is
    reported with a margin which callers widen the bounds by, and the
    widened bounds are rounded outward (:func:`outward`):

    - rounding is covered: each accepted step adds a bound on the rounding
      of its update (:func:`step_margin`), the margin is summed rounding
      upward and the final ``y -+ margin`` is one float further out, so a
      point box never comes back narrower than the computed solution's
      rounding allows (before issue 21 it came back as a point box, which
      missed true trajectories by up to 6 ulp);
    - truncation is hedged, not bounded: each accepted step adds its local
      *tolerance*, which its estimate is below, not the estimate itself
      (the estimates of steps across a kink understated the error 200 to
      30 000 times); the margin is a sum of local errors, not their
      propagation through the flow;
    - kinks known in advance are located (below), the kinks a min, max or
      Piecewise switch makes are not: a step across one may still err by
      more than its tolerance. They are many: along the single-track car's
      solution from its representative box the bounds switch about 680
      times per simulated second (sign changes of the arguments' difference
      above 1e-10 between accepted steps, in 105 of its 223 steps; ties
      flicker by rounding far more often: bench/bench_kinks.py --switches).
      Landing on them as on breakpoints does not pay: with the switching
      values given free (an experiment of issue 21: this module's crossing
      hook on the earliest sign change along the step), the vessel's box
      took 1.35 to 2.3 times today's evaluations over a second, and the
      single-track car's, landing only where a step was rejected, used 3000
      steps in its first 0.08 s (483 in the whole second without).
      All a step knows of the rates, for its update and its estimate
      alike, is their values at its stage states: for the 8th order at the
      fractions 0, 0.053, 0.079, 0.118, 0.25, 0.28, 0.31, 1/3, 0.6, 0.65,
      0.86 and 1 of the step, for the 5(4) pair at 0, 0.2, 0.3, 0.8, 0.89
      and 1. A switch and its switch back between two consecutive stages
      (for the 8th order within up to 0.27 of the step, between 1/3 and
      0.6; for 5(4) within up to half of it, between 0.3 and 0.8) are not
      seen at all: y' = 1000 on x in [1/2, 1/2 + 1e-3] only, from the
      point x = y = 0 with x' = 1, comes back as y(1) in [-9e-13, 9e-13]
      against the exact 1 (tests/fixtures/pulse.py; the validated mode
      encloses it, tests/test_validated.py). Seeing it soundly takes the
      rates' enclosure over an a-priori box of the whole step (the
      validated mode's Picard inclusion); the rates at the outer corner of
      the hull of a step's ends, as a jump step takes them, would not do
      (that hull need not hold the path between the ends), and the default
      mode makes no such check.

    Measured (tests/test_propagate.py, bench/bench_points.py): sampled
    true trajectories from point boxes (solve_ivp DOP853 at rtol 1e-13)
    stay inside the result on the railway across breakpoints (2500 random
    point boxes crossing a 5-m track's breakpoints, the reference from kink
    to kink: the closest 6.8e-13 inside), the vessel, the kinematic
    bicycle, the trailer chain (300 each) and the single-track car (100).
    The validated mode (issue 21) adds a proof.

Kinks located
    A table of a state's value (the railway's track) kinks the bound
    dynamics wherever either end of that state's interval crosses one of
    its breakpoints. A step that moves an end across a breakpoint (at a
    fraction in [STARTED, 1 - LANDING] of the way, :func:`first_crossing`)
    and passes the error control is retried with its size times that
    fraction (times 1 + LANDING / 2), until the breakpoint falls in its last
    LANDING sliver; after the landing the controller resumes the step it
    had. A point box on the paper's parameters crossing
    breakpoints of a 5-m track (tests/test_propagate.py): alpha was 5.6e-12
    (2e-9 relative) inside the true value at 1 s before; with the landing
    the computed solution is 1.8e-13 from it, inside the 3e-12 margin.
    Only a step that passed the error control is landed. Landing at once
    a step that failed it (session 5: on the railway study's 600-s log 2512
    of the 2788 rejected steps crossed a breakpoint, and landing them took
    its 1200 propagates from 63 030 to 42 150 evaluations) leaves the kink
    LANDING / 2 before the landed step's end, unchecked: that step's error
    is linear in the sliver (about s * b6 * slope jump * h**2), and the
    5(4) estimate sees 0.129 of it (8(5,3): 0.497). On a table whose kinks
    share a sign the errors add up: 3.3e-12 against a 1.8e-12 margin
    (tests/test_integrate.py, a convex table), so it was taken back.

Jumps
    A model whose rates are discontinuous (CommonRoad's single-track car
    switches to its kinematic model below 0.1 m/s: the car's upper slip
    rate jumps from 0.01 to 92 rad/s where the box's speed reaches 0.1)
    has bound dynamics with jumps. No step straddling a jump passes an
    error control, whatever its size (the error is the jump times the part
    of the step after it), so the controller would shrink the step until it
    is negligible and fail. Instead, a step rejected below JUMP_FRACTION of
    the interval is taken to straddle a jump and is crossed by
    :func:`jump_step`: a first-order step over an a-priori box, with each
    end moved at the lesser (lower end) or greater (upper end) of its rates
    at the start and at the box's outer corner, widened by the rates'
    difference times the step; then the controller resumes the step it had
    before. The step is about 1e-9 of the interval, so what it adds is of
    that order times the rates. Like the rest of the default mode, a hedge,
    not a proof; a genuine blow-up still fails (no a-priori box, or
    MAX_JUMPS used up).

Through kinks
    The 8th-order method's steps are recovered by the 5(4) pair
    (:func:`recovery_for`): after a step the error control rejects, its
    retries and the next RECOVERY_STEPS (6) accepted steps take the 5(4)
    pair's 7 stages (6 evaluations, first-same-as-last) instead of 12 (the
    step size its estimate proposes, by its own order), then the 8th order
    resumes. A rejection marks a kink inside the step (on single_track from
    its box the accepted steps' estimates are tiny, median 1e-7 of the
    tolerance, and the rejected ones large): the steps around a kink are
    set by the kink, not by the smooth error, and the low order takes them
    for half the evaluations; where the solution is smooth again the high
    order takes its long steps. Where kinks come every few milliseconds
    (single_track: slope jumps of the rates, 0.2 /s on a rate of 0.7, about
    every 1.3 ms) the 8th order's first step after a recovery, grown tenfold
    from its tiny estimate, is rejected at once (12 evaluations and a 5(4)
    retry lost every few steps); so each such rejection doubles the next
    recovery's length, up to RECOVERY_MAX (48) accepted steps, and an
    accepted one restores RECOVERY_STEPS. Over a second
    (bench/bench_kinks.py, compiled, against the 8th order alone, session
    3's start afb5680): single_track from its box 2672 evaluations against
    5798 (0.46; from standstill 6791 against 10195, 0.67; random boxes
    0.44-0.46), the vessel 368 against 782 (0.47); the car, on its current
    predictor against the 8th order alone, 0.62-0.76 from random boxes, 1.02
    from its box and 0.93 from standstill, where the steps are set by the
    smooth error, not kinks (after 0.09 s: accepted steps' estimates at a
    median 0.42 of the tolerance, 105 rejections in 1251 steps, the
    Jacobian's spectral radius times the step 0.7-1.3, far inside DOP853's
    stability region; the 5(4) pair alone takes 17983). The widths grow with
    the accepted steps, each adding its tolerance to the margin: single_track
    up to 1.9e-8 of its width wider than the 8th order alone (its vx: 270
    against 223 accepted steps, each adding 1.1e-10 to each end), the car's
    random boxes up to 1.5e-7. Every step still passes the same error
    control.

    What did not pay (issue 21, session 5; this module's loop on the
    bounds' CasADi Function, one run each, evaluations over a second
    against the above from single_track's box, its standstill box and its
    random box 0): leaving a recovery at its first 5(4) step whose estimate
    is above 0.05 of the tolerance (1.58, 1.08, 1.46: the 8th order's
    probes fail); after a second rejection in a row, the step from the
    order the two estimates show (1.08, 1.03, 1.06); recoveries of 12 steps
    up to 96 (1.07, 1.06, 1.01) or of 3 (1.13, 1.02, 1.06); the 5(4) steps'
    growth capped at 4 (1.12, 1.04, 1.05); Gustafsson's PI control, beta
    0.04 (1.16, 1.09, 1.10) or 0.08 (1.59, 2.52, 1.31); Bogacki and
    Shampine's 3(2) pair as the recovery (3.20, 1.51 from the box and
    standstill: between kinks its steps are set by its smooth error at
    rtol 1e-11, 1101 accepted against 270). Landing on every
    switch cost more (above) because most switches do not matter: from
    single_track's box today's 270 accepted steps cross 664 switches, in
    112 of the steps, at 269 distinct times (each switching value
    interpolated linearly between a step's ends; times 1e-3 of the step
    apart), where 117 steps are rejected; from its standstill box 847
    switches at 480 times in 170 of 618 steps, 239 rejected; the vessel's
    box 14 at 6 times in 6 of 33, 20 rejected. A landing is a retried step
    at every such time, where today only a switch that breaks the error
    control costs one; which switch does would take its slope jump through
    the bounds' sensitivity to it.

    From the car's standstill box the steps are not set by kinks: 11 784
    of its 13 567 evaluations are accepted steps of 0.1 ms or more (0.4 to
    1.6 ms), set by the smooth error of a fast mode (after 0.1 s the
    Jacobian's largest eigenvalues, by central differences, are real, their
    product with the step -0.7 to -1.2). There the 8th order's estimate is
    about 110 times the step's true local error (at 0.5 s, on psi_dot's
    lower end: 0.43 of the tolerance against 0.0038, the error against
    scipy's DOP853 at rtol 1e-14 over the same step, which Radau confirms
    to 1e-5 of the tolerance; on y' = lambda y, with h lambda in [-1.2,
    -0.5], the estimate is 21 to 24 times the error). A tolerance from the
    state's scale (rtol times the larger magnitude of its interval's two
    ends, for both ends, in the error control and the margin alike): 0.84
    of today's evaluations from standstill, 0.95 from the box, 0.93 from
    random box 0, widths up to 2.4e-8 relative apart; not taken. A
    multistep method would meet the evaluation target: scipy's LSODA
    (Adams, BDF where it finds stiffness) on the same bound ODE at rtol
    and atol divided by sqrt(2 n), so that its weighted RMS norm bounds
    this module's max norm (no margin; bench/bench_kinks.py --multistep),
    calls the rates per second 3518 times from the car's standstill box
    (afb5680 13 579, today 13 567), 461 from its box (1058, 752), 779 to
    2074 from its random boxes (0.36 to 0.43 of afb5680's), 2521 from
    single_track's box (5798, 2672), 4410 from its standstill box (10 195,
    6791), 4523 to 5341 from its random boxes (0.37 to 0.42 of afb5680's),
    in 1.2 to 4.1 times as many steps as today, each of which would add its
    tolerance to a margin summed per step. The widths: single_track's
    change of 1.8e-8 relative from its box (vx) is 1.3e-8 of margin (270
    against 223 accepted steps, each adding 2.2e-10 to a width of 0.77)
    and 5e-9 of computed solution, the two methods' own integration
    errors: with a margin summed per step, a method whose step count
    differs by a fifth moves the widths by more than 1e-8.

A stage that cannot be evaluated (a trial state beyond a table, an undefined
function, a non-finite rate) is first treated as a rejected step: the step
is quartered and retried, since an overshooting trial stage says nothing of
the solution. Only when the step is already negligible is the stage's error
raised.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from cdci_gen.errors import CdciError, DivergenceError

# Dormand & Prince's 8(5,3) pair, the coefficients of Hairer's dop853.f (as
# scipy's DOP853 has them): matrix A and weights B of the 8th-order solution
# over the 12 stages; E5 and E3, the 5th- and 3rd-order error weights over
# the 12 stages and the first-same-as-last one (13).
_A853 = (
    (),
    (
        0.05260015195876773,
    ),
    (
        0.0197250569845379, 0.0591751709536137,
    ),
    (
        0.02958758547680685, 0.0, 0.08876275643042054,
    ),
    (
        0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792,
    ),
    (
        0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242,
    ),
    (
        0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125,
    ),
    (
        0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
        -0.015319437748624402, 0.008273789163814023,
    ),
    (
        0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726, 27.59209969944671,
        20.154067550477894, -43.48988418106996,
    ),
    (
        0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843, 21.230051448181193,
        15.279233632882423, -33.28821096898486, -0.020331201708508627,
    ),
    (
        -0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295, -8.149787010746927,
        -18.52006565999696, 22.739487099350505, 2.4936055526796523, -3.0467644718982196,
    ),
    (
        2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625, -17.9589318631188,
        27.94888452941996, -2.8589982771350235, -8.87285693353063, 12.360567175794303,
        0.6433927460157636,
    ),
)
_B853 = (
    0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034,
    0.04471061572777259,
)
_E5_853 = (
    0.01312004499419488, 0.0, 0.0, 0.0, 0.0, -1.2251564463762044, -0.4957589496572502,
    1.6643771824549864, -0.35032884874997366, 0.3341791187130175, 0.08192320648511571,
    -0.022355307863886294, 0.0,
)
_E3_853 = (
    -0.18980075407240762, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, -0.4226823213237919, -0.1521609496625161, 0.20136540080403034,
    0.02265179219836082, 0.0,
)


@dataclass(frozen=True)
class Tableau:
    """An explicit embedded Runge-Kutta pair with a first-same-as-last stage.

    ``A`` and ``B`` over the ``stages``; ``E`` the weights of the error
    estimate over the stages and the first-same-as-last one; ``E3`` a second
    estimate's (Hairer's combined estimate with ``E``), or None; the step
    size scales as the estimate's ``order + 1``-th root.
    """

    name: str
    A: tuple[tuple[float, ...], ...]
    B: tuple[float, ...]
    E: tuple[float, ...]
    E3: tuple[float, ...] | None
    order: int

    @property
    def stages(self) -> int:
        return len(self.B)


DORMAND_PRINCE_853 = Tableau("Dormand-Prince 8(5,3)", _A853, _B853, _E5_853, _E3_853, 7)

# Dormand & Prince (1980), RK5(4)7M: matrix A and weights B of the 5th-order
# solution, E = (5th - 4th order weights) over the 7 stages.
DORMAND_PRINCE_54 = Tableau(
    "Dormand-Prince 5(4)",
    (
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    ),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    (-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40),
    None,
    4,
)


def tableau_for(tables: Mapping[str, object]) -> Tableau:
    """The pair a model integrates with: 5(4) if it has ``tables``, else 8(5,3).

    See the module docstring: tables kink the bound dynamics at every
    breakpoint, where the 8th-order method's extra stages buy nothing.
    """
    return DORMAND_PRINCE_54 if tables else DORMAND_PRINCE_853


#: After a step the error control rejects, this many accepted steps (and every
#: retry before them) are taken by the recovery pair (:func:`recovery_for`).
RECOVERY_STEPS = 6
#: The most accepted steps a recovery lasts: each time the main pair's first
#: step after a recovery (its probe) is rejected, the next recovery is twice
#: as long, up to this; a probe accepted restores RECOVERY_STEPS.
RECOVERY_MAX = 48


def recovery_for(tableau: Tableau) -> Tableau | None:
    """The pair of the steps after a rejection: 5(4) for the 8th-order method, else None.

    A rejected step marks a kink the step crossed (see "Through kinks" in the
    module docstring): the steps around it are short, set by the kink and not
    by the smooth error, and the 5(4) pair takes them for half the 8th-order
    method's evaluations.
    """
    return DORMAND_PRINCE_54 if tableau is DORMAND_PRINCE_853 else None


SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
FAIL_FACTOR = 0.25
# A step below this fraction of the interval counts as negligible.
MIN_STEP_FRACTION = 1e-12
#: A step rejected by the error control below this fraction of the interval
#: is taken to straddle a jump of the bound dynamics: it is crossed by a
#: first-order step over an a-priori box (:func:`jump_step`; "Jumps" in the
#: module docstring), at most MAX_JUMPS times per integration.
JUMP_FRACTION = 2.0**-30
MAX_JUMPS = 64
#: Tries of the a-priori box of a jump step, each wider than the last.
JUMP_TRIES = 8


@dataclass(frozen=True)
class Stats:
    """Counters of one integration: accepted and rejected steps, rhs evaluations."""

    accepted: int
    rejected: int
    evaluations: int


def error_norm(
    err: np.ndarray, y: np.ndarray, y_new: np.ndarray, rtol: float, atol: float
) -> float:
    """Max over components of |err| / (atol + rtol * max(|y|, |y_new|))."""
    scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
    return float(np.max(np.abs(err) / scale))


def initial_step(
    rhs: Callable[[np.ndarray], np.ndarray],
    y0: np.ndarray,
    f0: np.ndarray,
    span: float,
    rtol: float,
    atol: float,
    order: int,
) -> float:
    """Hairer, Norsett & Wanner's starting step (Solving ODEs I, II.4), max norm."""
    scale = atol + rtol * np.abs(y0)
    d0 = float(np.max(np.abs(y0) / scale))
    d1 = float(np.max(np.abs(f0) / scale))
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, span)
    try:
        f1 = _finite(rhs(y0 + h0 * f0), 0.0)
    except CdciError:
        return h0
    d2 = float(np.max(np.abs(f1 - f0) / scale)) / h0
    if max(d1, d2) <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1 / (order + 1))
    return min(100 * h0, h1, span)


def integrate(
    rhs: Callable[[np.ndarray], np.ndarray],
    t0: float,
    t1: float,
    y0: np.ndarray,
    *,
    tableau: Tableau = DORMAND_PRINCE_853,
    rtol: float = 1e-11,
    atol: float = 1e-13,
    max_steps: int = 100_000,
    crossing: Callable[[np.ndarray, np.ndarray], float] | None = None,
    recovery: Tableau | None = None,
) -> tuple[np.ndarray, np.ndarray, Stats]:
    """Integrate dy/dt = rhs(y) (autonomous) from t0 to t1 > t0.

    Parameters
    ----------
    rhs : callable
        ``rhs(y) -> dy``, arrays of shape (d,); may raise a ``CdciError``
        where it cannot be evaluated.
    t0, t1 : float
        Start and end times (s), ``t1 >= t0``.
    y0 : ndarray, shape (d,)
        Initial state.
    tableau : Tableau
        The embedded pair (:func:`tableau_for` picks a model's).
    rtol, atol : float
        Relative and absolute tolerances of the local error (max norm).
    max_steps : int
        Budget of accepted plus rejected steps.
    crossing : callable, optional
        ``crossing(y, y_new) -> fraction``: where, as a fraction of the
        straight line from y to y_new, the first kink of rhs known in
        advance lies (a table breakpoint crossed: :func:`first_crossing`),
        1.0 for none inside ``[STARTED, 1 - LANDING]``. A step that passes
        the error control but crosses one is retried shorter, to end just
        past the kink (see the module docstring, "Kinks located").
    recovery : Tableau, optional
        The pair of the retries after a step the error control rejects and
        of the RECOVERY_STEPS accepted steps after it (:func:`recovery_for`;
        "Through kinks" in the module docstring); None: ``tableau`` always.

    Returns
    -------
    y : ndarray, shape (d,)
        The state at t1.
    margin : ndarray, shape (d,)
        What the accepted steps add up to (:func:`step_margin`): their local
        tolerances plus a bound on their rounding, summed rounding upward.
    stats : Stats
        Step counters.

    Raises
    ------
    DivergenceError
        If the state becomes non-finite, or the step budget runs out.
    CdciError
        The stage's own error (a ``BoundingError``, ``TableError``) when a
        stage fails even at a negligible step.
    """
    y = np.array(y0, dtype=np.float64)
    margin = np.zeros_like(y)
    span = t1 - t0
    if span <= 0:
        return y, margin, Stats(0, 0, 0)
    if not np.all(np.isfinite(y)):
        raise DivergenceError(f"the bounds are not finite at t = {t0!r}: {y.tolist()}")
    f = _finite(rhs(y), t0)
    evaluations = 1
    h = initial_step(rhs, y, f, span, rtol, atol, tableau.order)
    main = tableau
    evaluations += 1
    t = t0
    accepted = rejected = 0
    min_step = MIN_STEP_FRACTION * span
    after_reject = False
    k = np.empty((max(main.stages, recovery.stages if recovery else 0) + 1, y.size))
    recovering = 0  # accepted steps left to the recovery pair
    recovery_length = RECOVERY_STEPS  # the accepted steps of the next recovery
    probing = False  # the next step is the main pair's first after a recovery
    stage_error: CdciError | None = None  # the last stage failure since the step last grew
    h_free: float | None = None  # the step before it was cut to land on a kink
    h_rejected = h  # the last step the error control rejected
    h_good = h  # the last step it accepted
    jumps = 0
    n = y.size // 2
    jump_below = JUMP_FRACTION * span
    while t < t1:
        if accepted + rejected >= max_steps:
            raise DivergenceError(
                f"the integrator used its {max_steps} steps before t1 = {t1!r} (at t = {t!r})"
            )
        last = t + h >= t1 or t1 - (t + h) < min_step
        if last:
            h = t1 - t
        tableau = recovery if recovery is not None and (after_reject or recovering) else main
        stages, exponent = tableau.stages, 1 / (tableau.order + 1)
        k[0] = f
        try:
            for s in range(1, stages):
                k[s] = _stage(rhs, y + h * _combine(tableau.A[s], k), t)
            y_new = y + h * _combine(tableau.B, k)
            k[stages] = _stage(rhs, y_new, t)
        except CdciError as err:
            evaluations += stages + 1
            stage_error = err
            if h <= min_step:
                raise
            rejected += 1
            h *= FAIL_FACTOR
            after_reject = True
            continue
        evaluations += stages
        err = local_error(tableau, h, k)
        norm = error_norm(err, y, y_new, rtol, atol)
        if norm <= 1.0 and crossing is not None:
            fraction = crossing(y, y_new)
            if fraction < 1.0:
                # a step that passed the error control lands just past the kink (the
                # module docstring, "Kinks located"): a retry, counted as a rejected step
                rejected += 1
                h_free = h if h_free is None else h_free
                h *= fraction * (1.0 + 0.5 * LANDING)
                continue
        if norm <= 1.0:
            t = t1 if last else t + h
            margin = np.nextafter(margin + step_margin(tableau, h, k, y, y_new, rtol, atol), np.inf)
            y, f = y_new, k[stages].copy()
            accepted += 1
            recovering = max(0, recovering - 1)
            if probing and tableau is main:
                recovery_length = RECOVERY_STEPS
            probing = tableau is not main and recovering == 0
            h_good = h
            factor = MAX_FACTOR if norm == 0.0 else SAFETY * norm ** -exponent
            factor = min(MAX_FACTOR, max(MIN_FACTOR, factor))
            if after_reject:
                factor = min(1.0, factor)
            after_reject = False
            if factor > 1.0:
                stage_error = None
            h *= factor
            if h_free is not None:
                # after a landing, resume the step the controller had reached
                h, h_free = max(h, h_free), None
        else:
            rejected += 1
            h_rejected = h
            h *= reject_factor(norm, exponent)
            after_reject = True
            if probing and tableau is main:
                recovery_length = min(2 * recovery_length, RECOVERY_MAX)
            probing = False
            recovering = recovery_length
            if h < jump_below and stage_error is None and jumps < MAX_JUMPS:
                h_jump = min(h_rejected, t1 - t)
                y_new, step = jump_step(rhs, y, f, h_jump, n, t)
                jumps += 1
                accepted += 1
                evaluations += step.evaluations
                t = t1 if h_jump >= t1 - t else t + h_jump
                margin = np.nextafter(margin + step.margin, np.inf)
                y = y_new
                if t < t1:
                    f = _stage(rhs, y, t)
                    evaluations += 1
                h, h_free, after_reject = max(h_good, h_jump), None, False
                continue
        if t < t1 and h < min_step:
            # Driven to a negligible step: by stages that fail (report why) or by
            # a blow-up or stiffness.
            raise stage_error if stage_error is not None else _underflow(min_step, t)
    return y, margin, Stats(accepted, rejected, evaluations)


def reject_factor(norm: float, exponent: float) -> float:
    """What a step whose error norm is ``norm`` (> 1: rejected) is multiplied by:
    ``SAFETY * norm ** -exponent``, at least MIN_FACTOR."""
    return max(MIN_FACTOR, SAFETY * norm**-exponent)


#: A kink inside a step's last LANDING fraction is left there (its error,
#: linear in that sliver: about sliver * b6 * slope jump * h**2, is checked
#: by the step's error control, which the step passed); one further inside
#: makes the step retry to
#: end LANDING / 2 past it. At 2**-7 a railway point box crossing breakpoints
#: of a 5-m track came out 4.2e-12 below its true alpha (2.5e-10 relative,
#: outside the margin: the slivers' error); at 2**-14 its computed solution is
#: within +-5.6e-12 of the truth, inside the margin, for 1 % more evaluations.
LANDING = 2.0**-14
#: A kink inside a step's first STARTED fraction is where the step starts (the
#: previous step ended on it, short by a sliver); one further inside, up to
#: 1 - LANDING, is landed on. Not LANDING: a kink a fraction d into a step
#: errs by about d times the step's whole change of the rate's slope, and
#: the error estimate of the 5(4) pair sees 1/74 of it where the kink is at
#: the start (its first stage alone before the kink: the weights' ratio
#: E[0] / B[0]), so the sliver must be far below the tolerance's share. A
#: railway point box on a 5-m track, 10 m/s, whose step started 2e-6 m
#: before a breakpoint (d = 2.7e-5 of it, left there with the start sliver
#: at LANDING) came out 7.8e-12 above its true alpha, 50 times that step's
#: tolerance, its estimate 0.69 of it (tests/test_propagate.py); at 2**-30 a
#: sliver's error is 6e-5 of that.
STARTED = 2.0**-30


def first_crossing(
    breakpoints: np.ndarray, a: float, a_new: float
) -> float:
    """The fraction of the way from a to a_new at which the first breakpoint
    strictly between them lies, among those in ``[STARTED, 1 - LANDING]``
    (1.0 if none): ``(x - a) / (a_new - a)``, the C driver's formula.
    """
    if not a_new != a:  # equal, or a NaN (the step fails elsewhere)
        return 1.0
    x = breakpoints
    if a_new > a:
        k, step = int(np.searchsorted(x, a, side="right")), 1
        inside = k < x.size and x[k] < a_new
    else:
        k, step = int(np.searchsorted(x, a, side="left")) - 1, -1
        inside = k >= 0 and x[k] > a_new
    while inside:
        fraction = (float(x[k]) - a) / (a_new - a)
        if fraction > 1.0 - LANDING:
            return 1.0
        if fraction >= STARTED:
            return fraction
        k += step
        inside = 0 <= k < x.size and (x[k] < a_new if step > 0 else x[k] > a_new)
    return 1.0


@dataclass(frozen=True)
class JumpStep:
    """What a jump step adds: its margin per component and its rhs evaluations."""

    margin: np.ndarray
    evaluations: int


def jump_step(
    rhs: Callable[[np.ndarray], np.ndarray],
    y: np.ndarray,
    f: np.ndarray,
    h: float,
    n: int,
    t: float,
) -> tuple[np.ndarray, JumpStep]:
    """A first-order step of size ``h`` across a jump of the bound dynamics.

    ``y`` is ``(x_lo, x_hi)`` (``n`` each) and ``f = rhs(y)``. The a-priori
    box widens every lower end down and every upper end up by ``2 d``, ``d``
    starting at ``h |f|`` and grown until ``h`` times the rates at both the
    box and ``y`` fits in it (the ends cannot leave it within the step); the
    step moves each lower end by ``h`` times the lesser of its rates at ``y``
    and at the box's outer corner (its face moved down, every other interval
    wider, so the lesser rate of a wider set: Müller's minimum can only
    fall), each upper end by ``h`` times the greater. Its margin is ``h |rate
    at the box - rate at y|`` (the rates' variation over the step, a
    hedge for the face's own strip, which the corner evaluation does not
    see) plus the update's rounding.

    Raises
    ------
    DivergenceError
        When no a-priori box is found (the rates grow with every widening: a
        blow-up, not a jump).
    """
    d = h * np.abs(f)
    evaluations = 0
    for _ in range(JUMP_TRIES):
        wide = np.concatenate([y[:n] - 2.0 * d[:n], y[n:] + 2.0 * d[n:]])
        g = _stage(rhs, wide, t)
        evaluations += 1
        reach = h * np.maximum(np.abs(f), np.abs(g))
        if np.all(reach <= 2.0 * d):
            break
        d = np.maximum(2.0 * d, reach)
    else:
        raise DivergenceError(
            f"no a-priori box for a step of {h!r} s at t = {t!r} across a jump of the "
            "bound dynamics (the bounds blow up)"
        )
    rate = np.concatenate([np.minimum(f[:n], g[:n]), np.maximum(f[n:], g[n:])])
    with np.errstate(over="ignore", invalid="ignore"):
        y_new = y + h * rate
        margin = h * np.abs(g - f) + ROUNDING * (np.abs(y_new) + h * np.abs(rate))
    return y_new, JumpStep(margin, evaluations)


def _underflow(min_step: float, t: float) -> DivergenceError:
    return DivergenceError(
        f"the step size fell below {float(min_step):.3g} s at t = {float(t)!r} (the bounds "
        "blow up, or the bound dynamics are too stiff or discontinuous)"
    )


def step_margin(
    tableau: Tableau,
    h: float,
    k: np.ndarray,
    y: np.ndarray,
    y_new: np.ndarray,
    rtol: float,
    atol: float,
) -> np.ndarray:
    """What an accepted step adds to the margin, per component (>= 0).

    The step's local tolerance ``atol + rtol * max(|y|, |y_new|)`` (which its
    local error estimate is below; the estimate itself can understate the
    error by orders of magnitude at a kink) plus a bound on the rounding of
    the update ``y + h * sum(B[r] k[r])``: ``2**-50 (|y_new| + stages * h *
    sum(|B[r]| |k[r]|))`` (the weighted sum of ``stages`` terms, the product
    and the addition, each correctly rounded: Higham's gamma_n bound with
    room to spare). NaN where a value is NaN (never a finite margin then).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        tol = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        size = np.zeros(k.shape[1])
        for r, w in enumerate(tableau.B):
            size += abs(w) * np.abs(k[r])
        return tol + ROUNDING * (np.abs(y_new) + tableau.stages * h * size)


#: The relative rounding allowance of a step's update (:func:`step_margin`).
ROUNDING = 2.0**-50


def outward(y: np.ndarray, margin: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The bounds ``y[:n] - margin[:n]``, ``y[n:] + margin[n:]``, each rounded outward.

    One float step further out than the rounded difference (sum), so the
    result is never narrower than the exact ``y -+ margin`` (a zero margin,
    exact, leaves ``y`` as it is); a NaN stays NaN (callers treat it as a
    divergence), an infinite margin gives -inf / +inf.
    """
    with np.errstate(invalid="ignore"):
        lo = np.where(margin[:n] == 0.0, y[:n], np.nextafter(y[:n] - margin[:n], -np.inf))
        hi = np.where(margin[n:] == 0.0, y[n:], np.nextafter(y[n:] + margin[n:], np.inf))
    return lo, hi


def local_error(tableau: Tableau, h: float, k: np.ndarray) -> np.ndarray:
    """The local error estimate per component (>= 0) of a step of size h with stages k.

    ``|h E.k|``; with a second estimate, ``e5**2 / hypot(e5, e3 / 10)`` of
    ``e5 = h E.k`` and ``e3 = h E3.k`` (0 where both are 0), as
    ``|e5| (|e5| / hypot(...))`` so that no square overflows.
    """
    e5 = h * _combine(tableau.E, k)
    if tableau.E3 is None:
        return np.abs(e5)
    e3 = h * _combine(tableau.E3, k)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.hypot(e5, 0.1 * e3)
        return np.where(scale > 0.0, np.abs(e5) * (np.abs(e5) / scale), 0.0)


def _combine(weights: tuple[float, ...], k: np.ndarray) -> np.ndarray:
    """Sum of weights[r] * k[r], accumulated in the order the C driver uses."""
    acc = np.zeros(k.shape[1])
    with np.errstate(over="ignore", invalid="ignore"):
        for r, w in enumerate(weights):
            acc += w * k[r]
    return acc


def _stage(rhs: Callable[[np.ndarray], np.ndarray], y: np.ndarray, t: float) -> np.ndarray:
    """rhs at a stage state; an overflowed stage state is a divergence."""
    if not np.all(np.isfinite(y)):
        raise DivergenceError(f"the bounds overflow near t = {t!r}: {y.tolist()}")
    return _finite(rhs(y), t)


def _finite(dy: np.ndarray, t: float) -> np.ndarray:
    if not np.all(np.isfinite(dy)):
        raise DivergenceError(f"the bound rates are not finite near t = {t!r}: {dy.tolist()}")
    return dy
