"""Certified branch-and-bound: bounds of a global optimum over a box.

The generator's strategy "optimize" emits ``iv.minimize(fn, z_lo, z_hi)``
and ``iv.maximize(...)`` (:class:`~cdci_gen.runtime.interval_ops.NumpyOps`
calls :func:`minimize` and :func:`maximize` with itself as ``iv``) where
``fn(iv, z_lo, z_hi) -> (lo, hi)`` is a natural interval extension over a
box ``z`` (lists of arrays, one per dimension, batched). :func:`minimize`
returns a *certified* lower bound of the global minimum: the minimum, over
the live leaves of a subdivision of the box, of the interval lower bounds of
``fn`` on each leaf. Leaves whose lower bound exceeds the incumbent (an
upper bound of the minimum: a value ``fn`` attains, enclosed from above) are
pruned; no leaf holding a minimiser ever is, so the result never exceeds the
true minimum, whatever the incumbent's quality. The incumbent only speeds
the search: it is the best leaf midpoint, refined by projected-gradient
steps on a CasADi Function of ``fn`` at points (box-constrained local
optimisation), when ``fn`` can be traced with CasADi.

The search stops, per batch element, when the gap between the incumbent and
the certified bound is below ``atol + rtol * |incumbent|``, or when the
leaf budget is spent (then the bound is certified but may be loose).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdci_gen.errors import BoundingError

log = logging.getLogger(__name__)

Fn = Callable[[Any, list[Any], list[Any]], tuple[Any, Any]]

#: Default cap on leaves per batch element, and on leaves over the whole batch.
MAX_LEAVES = 1024
MAX_TOTAL_LEAVES = 2_000_000
GRADIENT_STEPS = 20


@dataclass(frozen=True)
class Result:
    """Outcome of a branch-and-bound.

    Attributes
    ----------
    lower : ndarray
        Certified lower bound of the global minimum (batch shape).
    upper : ndarray
        Incumbent: an upper bound of the global minimum (a value attained).
    leaves : int
        Leaves per batch element at the end.
    rounds : int
        Bisection rounds.
    """

    lower: np.ndarray
    upper: np.ndarray
    leaves: int
    rounds: int


def _evaluate(fn: Fn, iv: Any, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fn on leaves of shape (K, N, d) -> (K, N) pairs."""
    d = lo.shape[-1]
    f_lo, f_hi = fn(iv, [lo[..., j] for j in range(d)], [hi[..., j] for j in range(d)])
    shape = lo.shape[:-1]
    return np.broadcast_to(f_lo, shape).astype(np.float64), np.broadcast_to(f_hi, shape).astype(
        np.float64
    )


def _leaf_values(fn: Fn, iv: Any, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per leaf (K, N): fn's lower bound over it and the top of fn's enclosure at its midpoint."""
    mid = 0.5 * (lo + hi)
    return _evaluate(fn, iv, lo, hi)[0], _evaluate(fn, iv, mid, mid)[1]


def _casadi_refine(
    fn: Fn,
    tracer: Callable[[], Any],
    start: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    steps: int,
) -> np.ndarray | None:
    """Projected-gradient steps from ``start`` (N, d) on a CasADi Function of fn at points.

    ``tracer()`` gives the interval operations on CasADi scalars that fn is
    traced with. Returns the points reached (N, d), or None when fn cannot
    be traced.
    """
    try:
        import casadi as ca

        n, d = start.shape
        z = ca.SX.sym("z", n, d)
        cols = [z[:, j] for j in range(d)]
        value, _ = fn(tracer(), cols, cols)
        value = ca.SX(value)
        if value.shape not in ((n, 1), (1, 1)):
            return None
        total = ca.sum1(value) if value.shape[0] > 1 else value
        f = ca.Function("f", [z], [value, ca.gradient(total, z)])
    except Exception as err:  # tracing is an optimisation only: any failure skips it
        log.debug("no CasADi incumbent: %s", err)
        return None

    def evaluate(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, grad = f(points)
        value = np.broadcast_to(np.array(value, dtype=np.float64).ravel(), (n,))
        return value, np.array(grad, dtype=np.float64).reshape(n, d)

    point = start.copy()
    val, grad = evaluate(point)
    step = 0.25 * (hi - lo)
    for _ in range(steps):
        # a NaN gradient (0 * inf at a kink) moves nowhere along it; a trial is
        # kept only when it and its value are finite (CasADi's fmin/fmax drop NaN)
        trial = np.clip(point - step * np.nan_to_num(np.sign(grad)), lo, hi)
        t_val, t_grad = evaluate(trial)
        finite = np.isfinite(t_val) & np.isfinite(trial).all(axis=1)
        better = finite & ~(t_val >= val)
        point = np.where(better[:, None], trial, point)
        val = np.where(better, t_val, val)
        grad = np.where(better[:, None], t_grad, grad)
        step = np.where(better[:, None], step, 0.5 * step)
    return point


def branch_and_bound(
    fn: Fn,
    z_lo: list[Any],
    z_hi: list[Any],
    *,
    iv: Any,
    tracer: Callable[[], Any] | None = None,
    atol: float = 1e-10,
    rtol: float = 1e-9,
    max_leaves: int = MAX_LEAVES,
) -> Result:
    """Certified bounds of the global minimum of ``fn`` over the box ``[z_lo, z_hi]``.

    Parameters
    ----------
    fn : callable
        ``fn(iv, z_lo, z_hi) -> (lo, hi)``, an interval extension of the
        objective: for every point z of a box, ``lo <= f(z) <= hi``. It is
        called with ``iv`` on arrays of shape (K, N) (K leaves of each of N
        batch elements), so values it closes over must broadcast against the
        batch shape (N,).
    z_lo, z_hi : list of array_like
        One entry per dimension, each of the batch shape (N,) or scalar.
    iv : NumpyOps
        The interval operations on numpy arrays
        (:class:`cdci_gen.runtime.interval_ops.NumpyOps`; passed in, so that
        this module and the kernels do not import each other).
    tracer : callable, optional
        Gives interval operations on CasADi scalars
        (:class:`~cdci_gen.runtime.interval_ops.CasadiOps`): the incumbent
        is then refined by projected-gradient steps on fn traced with them.
        None: no refinement.
    atol, rtol : float
        Gap tolerance between the certified bound and the incumbent.
    max_leaves : int
        Leaf budget per batch element (reduced so that leaves over the
        whole batch stay below ``MAX_TOTAL_LEAVES``).

    Returns
    -------
    Result
        ``lower <= min f <= upper`` per batch element.
    """
    d = len(z_lo)
    ends = [np.asarray(v, np.float64) for v in (*z_lo, *z_hi)]
    # the batch shape is that of the box or of what fn closes over, whichever is larger
    probe_lo, probe_hi = fn(iv, ends[:d], ends[d:])
    batch_shape = np.broadcast_shapes(*(e.shape for e in ends), np.shape(probe_lo))
    ends = [np.broadcast_to(e, batch_shape) for e in ends]
    box_lo = np.stack([e.reshape(-1) for e in ends[:d]], axis=-1)  # (N, d)
    box_hi = np.stack([e.reshape(-1) for e in ends[d:]], axis=-1)
    n = box_lo.shape[0]
    budget = max(2, min(max_leaves, MAX_TOTAL_LEAVES // max(n, 1)))
    scale = np.where(box_hi > box_lo, box_hi - box_lo, 1.0)

    lo, hi = box_lo[None], box_hi[None]  # (K, N, d)
    alive = np.ones((1, n), dtype=bool)
    upper = np.full(n, np.inf)
    if tracer is not None:
        refined = _casadi_refine(
            fn, tracer, 0.5 * (box_lo + box_hi), box_lo, box_hi, GRADIENT_STEPS
        )
        if refined is not None:
            upper = np.fmin(upper, _evaluate(fn, iv, refined[None], refined[None])[1][0])
    rounds = 0
    # Per leaf: its interval lower bound and the value enclosure's top at its
    # midpoint. A leaf kept from one round to the next keeps its values; only
    # the children of the leaves bisected in a round are evaluated.
    f_lo, at_mid = _leaf_values(fn, iv, lo, hi)
    while True:
        # NaN is never an incumbent (fmin), and a leaf whose lower bound is NaN
        # is never pruned: its key is -inf, so it is bisected first
        upper = np.fmin(upper, np.fmin.reduce(np.where(alive, at_mid, np.inf), axis=0))
        alive &= ~(f_lo > upper)
        key = np.where(alive, np.where(np.isnan(f_lo), -np.inf, f_lo), np.inf)
        lower = key.min(axis=0)
        with np.errstate(invalid="ignore"):  # inf - inf: no gap is closed
            gap_ok = (upper - lower) <= atol + rtol * np.abs(upper)
        live = alive.sum(axis=0)
        split = np.where(gap_ok, 0, np.clip(budget - live, 0, live))
        if not split.any():
            break
        rounds += 1
        order = np.argsort(key, axis=0, kind="stable")
        k_new = int((live + split).max())
        j = np.arange(k_new)[:, None]
        is_split = j < 2 * split
        rank = np.where(is_split, j // 2, j - split)
        new_alive = j < live + split
        rank = np.where(new_alive, rank, 0)
        src = np.take_along_axis(order, rank, axis=0)  # (K', N)
        cols = np.arange(n)[None, :]
        new_lo, new_hi = lo[src, cols], hi[src, cols]  # (K', N, d), fresh arrays
        # the children are the first 2 * split rows of each column: only they are
        # bisected (in place, through views) and evaluated
        rows = 2 * int(split.max())
        child_lo, child_hi = new_lo[:rows], new_hi[:rows]
        dim = np.argmax((child_hi - child_lo) / scale[None], axis=-1)[..., None]
        end_lo = np.take_along_axis(child_lo, dim, -1)
        end_hi = np.take_along_axis(child_hi, dim, -1)
        centre = 0.5 * (end_lo + end_hi)
        first = (is_split & (j % 2 == 0))[:rows, :, None]
        second = (is_split & (j % 2 == 1))[:rows, :, None]
        np.put_along_axis(child_hi, dim, np.where(first, centre, end_hi), -1)
        np.put_along_axis(child_lo, dim, np.where(second, centre, end_lo), -1)
        fresh_lo, fresh_mid = _leaf_values(fn, iv, child_lo, child_hi)
        f_lo = np.take_along_axis(f_lo, src, axis=0)
        at_mid = np.take_along_axis(at_mid, src, axis=0)
        f_lo[:rows] = np.where(is_split[:rows], fresh_lo, f_lo[:rows])
        at_mid[:rows] = np.where(is_split[:rows], fresh_mid, at_mid[:rows])
        lo, hi, alive = new_lo, new_hi, new_alive
    if not (lower < np.inf).all():
        name = getattr(fn, "__name__", "the objective")
        raise BoundingError(
            f"branch-and-bound of {name} over the box [{z_lo!r}, {z_hi!r}] has no certified "
            "lower bound (its interval extension is +inf or NaN on every leaf)"
        )
    return Result(lower.reshape(batch_shape), upper.reshape(batch_shape), int(lo.shape[0]), rounds)


def minimize(fn: Fn, z_lo: list[Any], z_hi: list[Any], **options: Any) -> np.ndarray:
    """Certified lower bound of the global minimum of ``fn`` over a box (batched).

    See :func:`branch_and_bound` for the arguments.
    """
    return branch_and_bound(fn, z_lo, z_hi, **options).lower


def maximize(fn: Fn, z_lo: list[Any], z_hi: list[Any], **options: Any) -> np.ndarray:
    """Certified upper bound of the global maximum of ``fn`` over a box (batched)."""

    def negated(iv: Any, lo: list[Any], hi: list[Any]) -> tuple[Any, Any]:
        f_lo, f_hi = fn(iv, lo, hi)
        return -f_hi, -f_lo

    negated.__name__ = f"-{getattr(fn, '__name__', 'the objective')}"  # errors name fn
    return -branch_and_bound(negated, z_lo, z_hi, **options).lower
