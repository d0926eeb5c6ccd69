"""The embedded Runge-Kutta integrator of the bound dynamics (Python path).

Dormand-Prince 5(4) with first-same-as-last stages, a max-norm error
control and a standard step-size controller; the compiled path
(:mod:`cdci_gen.runtime.compiled`) runs the same algorithm, with the same
coefficients and decisions, in C.

What is and is not guaranteed
    The local error estimate of every accepted step is below ``atol + rtol *
    max(|y|, |y_new|)`` per component (max norm). That is an estimate, not a
    proof: the global error is not rigorously bounded (this is not a
    validated integrator). As a hedge the result is reported with a margin,
    the sum over accepted steps of the absolute local error estimates per
    component, which callers widen the bounds by. With the default
    tolerances (rtol 1e-11, atol 1e-13) the result agrees with a tight
    reference solution (scipy's ``solve_ivp``, DOP853 at rtol 1e-12/1e-13)
    to about 1e-9 relative over a second of the railway, including a box
    crossing a dozen table breakpoints (kinks where a min or max switches
    branch). Kinks are the weak spot: the embedded estimate of a step that
    straddles one can understate its error, which is why the defaults are
    tighter than the 1e-8 agreement asked of them (at rtol 1e-10, atol 1e-12
    the same railway case was off by 8e-8).

A stage that cannot be evaluated (a trial state beyond a table, an undefined
function, a non-finite rate) is first treated as a rejected step: the step
is quartered and retried, since an overshooting trial stage says nothing of
the solution. Only when the step is already negligible is the stage's error
raised.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cdci_gen.errors import CdciError, DivergenceError

# Dormand & Prince (1980), RK5(4)7M: nodes C, matrix A, weights B of the
# 5th-order solution, E = (5th - 4th order weights) over the 7 stages.
C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0)
A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
)
B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
E = (-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40)

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
FAIL_FACTOR = 0.25
# A step below this fraction of the interval counts as negligible.
MIN_STEP_FRACTION = 1e-12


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
        h1 = (0.01 / max(d1, d2)) ** (1 / 5)
    return min(100 * h0, h1, span)


def dopri45(
    rhs: Callable[[np.ndarray], np.ndarray],
    t0: float,
    t1: float,
    y0: np.ndarray,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-13,
    max_steps: int = 100_000,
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
    rtol, atol : float
        Relative and absolute tolerances of the local error (max norm).
    max_steps : int
        Budget of accepted plus rejected steps.

    Returns
    -------
    y : ndarray, shape (d,)
        The state at t1.
    margin : ndarray, shape (d,)
        Sum of the absolute local error estimates of the accepted steps.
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
    h = initial_step(rhs, y, f, span, rtol, atol)
    evaluations += 1
    t = t0
    accepted = rejected = 0
    min_step = MIN_STEP_FRACTION * span
    after_reject = False
    k = np.empty((7, y.size))
    stage_error: CdciError | None = None  # the last stage failure since the step last grew
    while t < t1:
        if accepted + rejected >= max_steps:
            raise DivergenceError(
                f"the integrator used its {max_steps} steps before t1 = {t1!r} (at t = {t!r})"
            )
        last = t + h >= t1 or t1 - (t + h) < min_step
        if last:
            h = t1 - t
        k[0] = f
        try:
            for s in range(1, 6):
                k[s] = _stage(rhs, y + h * _combine(A[s], k), t)
            y_new = y + h * _combine(B, k)
            k[6] = _stage(rhs, y_new, t)
        except CdciError as err:
            evaluations += 7
            stage_error = err
            if h <= min_step:
                raise
            rejected += 1
            h *= FAIL_FACTOR
            after_reject = True
            continue
        evaluations += 6
        err = h * _combine(E, k)
        norm = error_norm(err, y, y_new, rtol, atol)
        if norm <= 1.0:
            t = t1 if last else t + h
            y, f = y_new, k[6].copy()
            margin += np.abs(err)
            accepted += 1
            factor = MAX_FACTOR if norm == 0.0 else SAFETY * norm ** (-1 / 5)
            factor = min(MAX_FACTOR, max(MIN_FACTOR, factor))
            if after_reject:
                factor = min(1.0, factor)
            after_reject = False
            if factor > 1.0:
                stage_error = None
            h *= factor
        else:
            rejected += 1
            h *= max(MIN_FACTOR, SAFETY * norm ** (-1 / 5))
            after_reject = True
        if t < t1 and h < min_step:
            # Driven to a negligible step: by stages that fail (report why) or by
            # a blow-up or stiffness.
            raise stage_error if stage_error is not None else _underflow(min_step, t)
    return y, margin, Stats(accepted, rejected, evaluations)


def _underflow(min_step: float, t: float) -> DivergenceError:
    return DivergenceError(
        f"the step size fell below {min_step!r} s at t = {t!r} (the bounds blow up, "
        "or the bound dynamics are too stiff or discontinuous)"
    )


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
