"""Certain bounds checked against the model: is the box forward-invariant?

``Scenario(bounds=)`` declares bounds that hold with certainty (risk 0): every
box is clipped to them and finite-memory horizons start from them
(docs/correction.md §6c). A declaration is not a proof. The box B is
forward-invariant — no trajectory of the model that starts in B leaves it,
whatever the inputs within their limits and the parameters within their
intervals — when on each of its faces the rate points inwards (Nagumo's
condition, the one behind Müller's bound dynamics): on the face x_i = hi_i
the maximum of f_i over the rest of B, the inputs and the parameters is
<= 0, on the face x_i = lo_i the minimum is >= 0.

Those face maxima and minima are exactly what the generated predictor's
``bounds_rhs`` bounds from above and below, soundly (docs/reference.md §3),
so :func:`check_bounds` asks it, on the face and then on ever smaller
pieces of the face (branch and bound: each failing piece is halved along
the coordinate whose halving lowers its bound most), and reports per face:

- ``"proved"``: every piece's bound has the right sign — invariant, a fact of
  the model;
- ``"disproved"``: at a point of the face the rate points outwards
  (``bounds_rhs`` on the point box, a sound lower bound of the outward rate,
  is > 0): the model leaves the box there; :attr:`FaceCheck.witness` is
  that point and :attr:`FaceCheck.reach` the rate it has at least;
- ``"unproved"``: neither within the budget of pieces;
  :attr:`FaceCheck.reach` is the best bound on the outward rate found.

Nagumo's condition with a non-strict sign is Müller's own hypothesis: it
presumes a right-hand side under which solutions are unique (Lipschitz, or
continuous across the face); a rate that jumps outwards right past the face
is not seen by a check on the face.

The inputs range over their declared limits (``inputs=``), else over every
real value; the parameters over the scenario's intervals (the bounds then
hold whenever the parameters do: their failure events are counted in every
estimate anyway). Every state without a certain bound ranges over its
domain.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cdci_gen.errors import CdciError, TableError

__all__ = ["FaceCheck", "check_bounds", "input_limits"]

PIECES = 20000
"""Most pieces of one face bounded (the budget of the branch and bound)."""

WIDEST = 64
"""Most pieces halved in one round (those of the largest bounds)."""

SAMPLES = 8
"""Random points of each open piece tried as witnesses each round (and its centre)."""


@dataclass(frozen=True)
class FaceCheck:
    """The verdict on one face of the certain box.

    Attributes
    ----------
    state : str
    side : {"lower", "upper"}
        The face x = bound of the bound ``state >= bound`` (lower) or
        ``state <= bound`` (upper).
    bound : float
        The face's coordinate, in the state's unit.
    origin : {"bound", "domain"}
        Where the face comes from: a certain bound of the scenario, or the
        model's domain (tighter there, or the state has no certain bound).
    verdict : {"proved", "disproved", "unproved"}
        See the module docstring.
    reach : float
        The outward rate on the face (f_i on an upper face, -f_i on a lower
        one; state units per second): for "disproved" a value it takes at
        least (at :attr:`witness`, > 0), for "unproved" the smallest bound
        on its maximum found (> 0), for "proved" that bound (<= 0).
    witness : mapping name -> float, or None
        For "disproved": the point of the face (states, inputs, parameters)
        where the rate points outwards.
    pieces : int
        How many pieces of the face were bounded.
    """

    state: str
    side: str
    bound: float
    origin: str
    verdict: str
    reach: float
    witness: Mapping[str, float] | None
    pieces: int

    @property
    def proved(self) -> bool:
        """True when the face is proved to let no trajectory out."""
        return self.verdict == "proved"

    def __str__(self) -> str:
        relation = ">=" if self.side == "lower" else "<="
        what = "certain bound" if self.origin == "bound" else "domain"
        head = f"{what} {self.state} {relation} {self.bound!r}"
        rate = f"d{self.state}/dt"
        if self.verdict == "proved":
            return f"{head}: proved invariant ({self.pieces} piece(s) of its face)"
        rate_value = -self.reach if self.side == "lower" else self.reach
        if self.verdict == "disproved":
            at = ", ".join(f"{k}={v:.6g}" for k, v in self.witness.items())
            return (f"{head}: disproved: the model leaves it, {rate} = {rate_value:.4g} on the "
                    f"face {self.state} = {self.bound:g} at {at}")
        return (f"{head}: not proved: {rate} may reach {rate_value:.4g} on the face "
                f"{self.state} = {self.bound:g} (undecided after {self.pieces} pieces)")


def check_bounds(
    predictor: Any,
    scenario: Any,
    *,
    inputs: Mapping[str, tuple[float, float]] | None = None,
    tables: Mapping[str, Any] | None = None,
    pieces: int = PIECES,
) -> tuple[FaceCheck, ...]:
    """Check each declared certain bound of a scenario for forward invariance.

    Parameters
    ----------
    predictor : cdci_gen.runtime.predictor.Predictor
        The model's generated predictor (its ``bounds_rhs``, its domain).
    scenario : Scenario
        Its ``bounds`` are checked, its parameter intervals used.
    inputs : mapping input -> (lo, hi), optional
        Declared limits of the inputs (default: every real value).
    tables : mapping, optional
        The model's tables, as for ``bounds_rhs`` (every one is needed).
    pieces : int
        Most pieces of one face held at once (the budget).

    Returns
    -------
    tuple of FaceCheck
        One per finite face of the box the observer clips to (the certain
        bounds met with the model's domain), in state order, lower first.

    Raises
    ------
    TableError
        A table of the model not given.
    CdciError
        An input limit for a name that is not an input.
    """
    missing = [name for name in predictor.tables if name not in (tables or {})]
    if missing:
        raise TableError(f"the model's table '{missing[0]}' is needed to bound its rates: "
                         "give its data (--table NAME=CSV)")
    lo, hi = _certain_box(predictor, scenario)
    u_lo, u_hi = _input_box(predictor, inputs or {})
    th_lo = np.array([scenario.parameters[q].lower for q in predictor.parameters], dtype=float)
    th_hi = np.array([scenario.parameters[q].upper for q in predictor.parameters], dtype=float)
    box = _Box(np.concatenate([lo, u_lo, th_lo]), np.concatenate([hi, u_hi, th_hi]),
               len(lo), len(u_lo), predictor, tables)
    names = (*predictor.states, *predictor.inputs, *predictor.parameters)
    out = []
    for i, state in enumerate(predictor.states):
        declared = scenario.bounds.get(state)
        for k, (side, value) in enumerate((("lower", lo[i]), ("upper", hi[i]))):
            if math.isfinite(value):
                origin = "bound" if declared is not None and declared[k] == value else "domain"
                out.append(_face(box, names, i, side, origin, pieces))
    return tuple(out)


def _certain_box(predictor: Any, scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array(predictor.state_domain[0], dtype=float)
    hi = np.array(predictor.state_domain[1], dtype=float)
    for i, state in enumerate(predictor.states):
        if state in scenario.bounds:
            b_lo, b_hi = scenario.bounds[state]
            lo[i], hi[i] = max(lo[i], b_lo), min(hi[i], b_hi)
    return lo, hi


def _input_box(predictor: Any, limits: Mapping[str, tuple[float, float]]):
    unknown = sorted(set(limits) - set(predictor.inputs))
    if unknown:
        raise CdciError(f"input limits: {unknown[0]!r} is not an input of the model")
    lo = np.array([float(limits.get(u, (-math.inf, math.inf))[0]) for u in predictor.inputs])
    hi = np.array([float(limits.get(u, (-math.inf, math.inf))[1]) for u in predictor.inputs])
    return lo, hi


class _Box:
    """Boxes over (states, inputs, parameters) as rows; their outward face bound."""

    def __init__(self, lo, hi, n: int, m: int, predictor: Any, tables: Any) -> None:
        self.lo, self.hi, self.n, self.m = lo, hi, n, m
        self.predictor, self.tables = predictor, tables

    def outward(self, lo: np.ndarray, hi: np.ndarray, i: int, side: str) -> tuple:
        """Per row: the bound on the outward rate over the face piece, and a sound
        lower bound of the outward rate at the piece's (face) point when the row is one."""
        n, m = self.n, self.m
        with np.errstate(invalid="ignore"):  # inf - inf on unbounded pieces: NaN, then inf
            dlo, dhi = self.predictor.bounds_rhs(
                lo[:, :n], hi[:, :n], lo[:, n:n + m], hi[:, n:n + m], lo[:, n + m:],
                hi[:, n + m:], tables=self.tables,
            )
        # outward: +f_i on the upper face, -f_i on the lower one
        if side == "upper":
            return dhi[:, i], dlo[:, i]
        return -dlo[:, i], -dhi[:, i]


def _split_point(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Where to halve each coordinate: the midpoint, or for an unbounded one a
    finite point inside (0, else twice as far from 0 as its finite end, or one)."""
    with np.errstate(invalid="ignore"):
        mid = lo / 2 + hi / 2
    infinite = ~np.isfinite(mid)
    if infinite.any():
        a, b = lo[infinite], hi[infinite]
        point = np.zeros_like(a)
        right = np.isfinite(a) & ~(a < 0)  # [a, inf), a >= 0
        point[right] = np.maximum(2 * a[right], a[right] + 1)
        left = np.isfinite(b) & ~(b > 0)  # (-inf, b], b <= 0
        point[left] = np.minimum(2 * b[left], b[left] - 1)
        mid[infinite] = point
    return mid


def _face(
    box: _Box, names: tuple[str, ...], i: int, side: str, origin: str, budget: int
) -> FaceCheck:
    """Branch and bound over the face x_i = its bound (see the module docstring).

    Each round bounds the open pieces, drops those proved, looks for a
    witness at points of the rest, and halves the WIDEST worst of them
    (those of the largest bound), until none is open, a witness is found,
    or ``budget`` pieces were bounded.
    """
    lo, hi = box.lo[None, :].copy(), box.hi[None, :].copy()
    value = box.lo[i] if side == "lower" else box.hi[i]
    lo[:, i] = hi[:, i] = value  # the face (bounds_rhs reads only this end)
    bound = _bounded(box, lo, hi, i, side)
    counted, best = 1, -math.inf  # pieces bounded; the largest bound of those proved
    rng = np.random.default_rng(0)  # witness points: reproducible
    while True:
        done = bound <= 0
        if done.any():
            best = max(best, float(bound[done].max()))
        lo, hi, bound = lo[~done], hi[~done], bound[~done]
        if not len(lo):
            return FaceCheck(names[i], side, float(value), origin, "proved", best, None, counted)
        witness = _witness(box, names, lo, hi, i, side, rng)
        if witness is not None:
            rate, point = witness
            return FaceCheck(names[i], side, float(value), origin, "disproved", rate, point,
                             counted)
        if counted >= budget:
            return FaceCheck(names[i], side, float(value), origin, "unproved", float(bound.max()),
                             None, counted)
        order = np.argsort(-bound, kind="stable")
        take = order[:max(1, min(WIDEST, (budget - counted) // (2 * lo.shape[1])))]
        keep = order[len(take):]
        new_lo, new_hi, new_bound = _halved(box, lo[take], hi[take], i, side)
        counted += 2 * (lo.shape[1] - 1) * len(take)
        lo = np.concatenate([lo[keep], new_lo])
        hi = np.concatenate([hi[keep], new_hi])
        bound = np.concatenate([bound[keep], new_bound])


def _bounded(box: _Box, lo: np.ndarray, hi: np.ndarray, i: int, side: str) -> np.ndarray:
    """The outward bound of each piece; inf where it cannot be evaluated (or is NaN).

    A batch the predictor refuses (a function undefined on one of its pieces)
    is halved until the pieces it refuses are found, one call per half.
    """
    try:
        out = box.outward(lo, hi, i, side)[0]
        return np.where(np.isnan(out), math.inf, out)
    except CdciError:
        if len(lo) == 1:
            return np.array([math.inf])
        half = len(lo) // 2
        return np.concatenate([_bounded(box, lo[:half], hi[:half], i, side),
                               _bounded(box, lo[half:], hi[half:], i, side)])


def _witness(box: _Box, names, lo: np.ndarray, hi: np.ndarray, i: int, side: str, rng):
    """A point of the pieces where the rate surely points outwards, or None.

    Tried: each piece's centre and ``SAMPLES`` random points of it (uniform
    where it is bounded, its centre along an unbounded coordinate).
    """
    centre = _split_point(lo, hi)
    points = [centre] + [_sample(lo, hi, centre, rng) for _ in range(SAMPLES)]
    point = np.concatenate(points)
    point[:, i] = centre[0, i]
    try:
        _, at_least = box.outward(point, point, i, side)
    except CdciError:
        return None
    at_least = np.where(np.isnan(at_least), -math.inf, at_least)
    found = np.flatnonzero(at_least > 0)
    if not len(found):
        return None
    k = found[np.argmax(at_least[found])]
    return float(at_least[k]), dict(zip(names, (float(x) for x in point[k]), strict=True))


def _sample(lo: np.ndarray, hi: np.ndarray, centre: np.ndarray, rng) -> np.ndarray:
    """A random point of each piece: uniform along a bounded coordinate, along an
    unbounded one heavy-tailed around the centre (every magnitude is tried), kept inside."""
    finite = np.isfinite(hi - lo)
    uniform = lo + np.where(finite, hi - lo, 0.0) * rng.random(lo.shape)
    scale = np.maximum(1.0, np.abs(centre))
    heavy = centre + scale * np.tan(np.pi * (rng.random(lo.shape) - 0.5))
    return np.where(finite, uniform, np.clip(heavy, lo, hi))


def _halved(box: _Box, lo: np.ndarray, hi: np.ndarray, i: int, side: str):
    """Each piece halved along the coordinate whose halves' larger bound is least."""
    rows, width = lo.shape
    axes = [j for j in range(width) if j != i]
    mid = _split_point(lo, hi)
    low_lo, low_hi, up_lo, up_hi = [], [], [], []
    for j in axes:
        a_hi = hi.copy()
        a_hi[:, j] = mid[:, j]
        b_lo = lo.copy()
        b_lo[:, j] = mid[:, j]
        low_lo.append(lo)
        low_hi.append(a_hi)
        up_lo.append(b_lo)
        up_hi.append(hi)
    cand_lo = np.concatenate([*low_lo, *up_lo])
    cand_hi = np.concatenate([*low_hi, *up_hi])
    bound = _bounded(box, cand_lo, cand_hi, i, side).reshape(2, len(axes), rows)
    worse = np.maximum(bound[0], bound[1])  # (axes, rows)
    # a coordinate of width 0 cannot be halved: never chosen
    flat = np.array([[lo[r, j] == hi[r, j] for r in range(rows)] for j in axes])
    worse[flat] = math.inf
    choice = np.argmin(worse, axis=0)
    take = np.arange(rows)
    first = choice * rows + take
    second = (len(axes) + choice) * rows + take
    flat_bound = bound.reshape(-1)
    return (np.concatenate([cand_lo[first], cand_lo[second]]),
            np.concatenate([cand_hi[first], cand_hi[second]]),
            np.concatenate([flat_bound[first], flat_bound[second]]))


def input_limits(model: object) -> dict[str, tuple[float, float]]:
    """Each input's domain in the model (its declared limits), as floats."""
    inputs = {str(u) for u in model.inputs}
    return {str(s): (float(lo), float(hi)) for s, (lo, hi) in model.domain.items()
            if str(s) in inputs}
