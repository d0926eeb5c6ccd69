"""Horizon fusion: relaxed intersections over a sliding horizon of readings.

Over the last N instants, assume at most q of the m readings there fail:
the hull, over every way of leaving out at most q readings, of the
intersection-only estimate started from a box holding the truth at the
horizon's start then holds the truth, at the risk P(more than q of the m
readings fail) plus the start box's, the inputs' and the parameters' (the
relaxed intersection on a data horizon of Drevelle & Bonnifait, IROS 2010,
with this package's risk bookkeeping). docs/correction.md §6b states and
proves the method (start boxes, one box per multiset of failure classes
folded instant by instant, the family of members and its exact risk by
:func:`~cdci_gen.algebra.kofn.exceed_risk`), §6c the finite memory
(``Scenario(bounds=)``).

Every step treats all live horizons at once: their boxes are arrays (runs x
horizons x multisets x states), a prediction propagates every distinct box
in one :meth:`BoxRunner.propagate_rows` call, a correction computes every
``correct(X[S], leaving out A)`` as array operations (a derived quantity's
inverse in one :meth:`BoxRunner.derived_batch` call) and each ``X[S']`` as
a reduction over its ways S + A, with the numbers of the box-by-box
computation.

A horizon's boxes are computed only once it may be chosen (docs/correction.md
§6c): it starts *deferred*, its risks kept and its boxes not, the instants'
predictions and constraints kept in a journal; when a step ends where it may
be a member of the family, the journal is replayed on every deferred horizon
at once (the same computation later, so the same numbers). A horizon that
can never be chosen is dropped before that, its boxes never computed.
Horizons start deferred while the last one to end was dropped that way, at
once otherwise (a log's risks change little: no replay at every start).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations_with_replacement
from typing import Any

import numpy as np

from cdci_gen.algebra.kofn import add_misses, exceed_risk, relaxed_level_arrays
from cdci_gen.algebra.wrapped import (
    VOID,
    anchored_level,
    copies_or_free,
    nearest_representative,
    wrapped_level_bounds,
)
from cdci_gen.errors import ScenarioError
from cdci_gen.observer.bookkeeping import Event, product_risk, union_risk
from cdci_gen.scenario import Horizon

__all__ = ["HorizonChoice", "HorizonFusion"]

@lru_cache(maxsize=4096)
def _exceed_cached(
    instants: tuple[tuple[float, ...], ...], limits: tuple[tuple[int, int], ...]
) -> float:
    return exceed_risk(instants, dict(limits))


@dataclass(frozen=True)
class HorizonChoice:
    """What horizon fusion reports for one state at one instant.

    Attributes
    ----------
    lower, upper : float
        The interval.
    risk : float
        The probability that any member of the family it was chosen from
        misses the truth (at most the objective, unless ``objective_met``
        is False).
    label : str
        ``"horizon(N=17,q=1)"`` (a horizon estimate over 17 instants,
        at most one reading failed), or the correction rule's expression.
    objective_met : bool
    """

    lower: float
    upper: float
    risk: float
    label: str
    objective_met: bool


@dataclass(eq=False)
class _Window:
    """One horizon: what its risk is made of (its boxes are a row of :class:`HorizonFusion`'s)."""

    start_lo: np.ndarray
    start_hi: np.ndarray
    """The box ``B0`` it starts from, shape (runs, n)."""
    start_risk: float
    start_time: float = 0.0
    length: int = 0
    """Instants with sensor readings it holds."""
    dead: bool = False
    inputs: dict = field(default_factory=dict)
    """The distinct events of the inputs and parameters used over its computed steps, by key
    (only added to)."""
    inputs_risk: tuple[int, float] = (0, 0.0)
    """(how many events, their union's risk) when last computed."""
    miss_counts: list[float] = field(default_factory=list)
    """P(c of its readings failed) for c = 0..q_max, and P(more than q_max) last."""
    joins: int | None = None
    """Deferred: the journal entry it joins the computation at (None: its boxes are computed)."""
    reached: bool = False
    """Whether a step has ended where it may be a member of the family."""


    def hopeless(self, threshold: float) -> bool:
        """Whether no estimate of this horizon can ever meet ``threshold``.

        P(more than q_max of its readings failed) and its start box's risk
        only grow as it holds more readings, and any family it joins fails
        at least as often (:meth:`HorizonFusion._family_risk`), so once
        they pass the largest objective the horizon can never be chosen.
        A relative margin of 1e-9 keeps the float sums here from deciding
        what the exact risk would not.
        """
        return self.miss_counts[-1] + self.start_risk > threshold * (1.0 + 1e-9)


class HorizonFusion:
    """The horizons beside the observer's engine; see the module docstring.

    The live horizons' boxes are two arrays ``lo[r, w, k]``, ``hi[r, w, k]``
    of shape (runs, horizons, multisets, n), oldest horizon first, with
    ``void[r, w, k]`` where no hypothesis of multiset k holds (or horizon w
    stopped): every step treats all of them at once. One run has one row
    ``r``; a lockstep one row per run, the horizons, their risks and the
    family shared (they are decided from risks alone).

    Parameters
    ----------
    settings : Horizon
        From the scenario.
    layout : cdci_gen.observer.engine.Layout
        The observer's layout (its predictor runner, domain, channels,
        parameters and objectives).
    ops : cdci_gen.observer.engine.ScalarBounds or ArrayBounds
        The engine's bounds backend: its runs (``size``), its policy where a
        run's data would change a decision (``detach``), its labels.
    """

    def __init__(self, settings: Horizon, layout: Any, ops: Any) -> None:
        self.settings = settings
        self._layout = layout
        self._ops = ops
        self._n = len(layout.states)
        self._faults = settings.most_faults
        self._windows: list[_Window] = []
        self._seconds = settings.unit == "seconds"
        self._risks: deque[tuple[float, ...]] = deque(
            maxlen=None if self._seconds else settings.longest
        )
        self._sensor_instants = 0
        self._next_start = -math.inf
        self._time = 0.0
        self._certain = _certain_start(layout)
        self._largest_threshold = max(
            (t for t in layout.limits if t is not None), default=math.inf
        )
        self._derived_order = list(layout.target)
        self._targets = set(layout.target.values())
        self._domain_lo = np.array(layout.domain_lo)
        self._domain_hi = np.array(layout.domain_hi)
        # The classes of readings: the quantity each measures (a state index or
        # a derived name). Failure multisets of at most q_max classes, and how
        # each arises from an earlier one and this instant's failures.
        classes: list = []
        for sensor in layout.scenario.sensors:
            key = layout.quantity_of(sensor.name)
            if key not in classes:
                classes.append(key)
        self._classes = classes
        # the failure classes' groups: a box per multiset of groups
        groups = (
            [list(range(len(classes)))]
            if settings.classes == "any"
            else [[c] for c in range(len(classes))]
        )
        self._multisets = [
            combo
            for size in range(self._faults + 1)
            for combo in combinations_with_replacement(range(len(groups)), size)
        ]
        index = {combo: k for k, combo in enumerate(self._multisets)}
        # The fold's steps (S, A): multiset S of groups so far, A the classes
        # failing now (each element of a group replaced by one of its classes),
        # grouped by S' = S + A's groups (each step feeds one S'), in order of size
        steps = []
        sizes = []
        for combo in self._multisets:
            ways = [
                (index[tuple(sorted(rest))], failed)
                for now, rest in _splits(combo)
                for failed in _members_of(now, groups)
            ]
            steps += ways
            sizes.append(len(ways))
        self._step_before = np.array([before for before, _ in steps])
        self._step_failed = [failed for _, failed in steps]
        self._step_counts = {
            key: [failed.count(c) for failed in self._step_failed] for c, key in enumerate(classes)
        }
        self._fold_starts = np.cumsum([0] + sizes[:-1])
        self._readable: dict[frozenset, np.ndarray] = {}
        # up to q failures: the first multisets (sorted by size)
        self._up_to = [
            sum(1 for combo in self._multisets if len(combo) <= q) for q in range(self._faults + 1)
        ]
        shape = (ops.size, 0, len(self._multisets))
        self._lo = np.empty((*shape, self._n))
        self._hi = np.empty((*shape, self._n))
        self._void = np.empty(shape, dtype=bool)
        self._clipped = bool(np.isfinite([*self._domain_lo, *self._domain_hi]).any())
        self._journal: list[tuple] = []
        """Since the oldest deferred horizon's start: ("propagate", t0, t1, inputs, events)
        and ("fold", quantities, inputs, events) entries, the steps its boxes are to go through."""
        self._journal_base = 0
        """The index (counted from the log's first entry) of the journal's first entry."""
        self._defer = True
        """Whether a new horizon starts deferred (the last one to end could never be chosen)."""
        self._youngest = min(settings.lengths) - settings.stride
        """A horizon may be a member once its span passes this (instants or seconds)."""

    def take(self, keep: np.ndarray) -> None:
        """Keep the runs ``keep`` only (the others left the lockstep)."""
        self._lo, self._hi, self._void = self._lo[keep], self._hi[keep], self._void[keep]
        for window in self._windows:
            if window.joins is not None:
                window.start_lo, window.start_hi = window.start_lo[keep], window.start_hi[keep]
        self._journal = [
            (kind, *entry[:-2], entry[-2][keep], entry[-1]) if kind == "propagate"
            else (kind, {key: q.take(keep) for key, q in entry[0].items()}, entry[1][keep],
                  entry[2])
            for kind, *entry in self._journal
        ]

    def _columns(self, values: Sequence[Any]) -> np.ndarray:
        """Floats or arrays of the runs as columns of shape (runs, len(values))."""
        runs = self._lo.shape[0]
        return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (runs,))
                                for v in values])

    # -- prediction -------------------------------------------------------

    def propagate(
        self, t0: float, t1: float, inputs: Sequence[Any], events: Sequence[Event]
    ) -> None:
        """Propagate every horizon's boxes from t0 to t1 (``inputs``: the box's tail,
        ``engine.box_tail``, and ``events`` the failure events it holds on).

        All live boxes go to the predictor in one batch, each distinct box
        once; a horizon with a box that fails to propagate (a bounding
        failure, a divergence, a non-finite bound) stops (in a lockstep,
        the run leaves it instead: the backend's policy). Deferred horizons
        are computed first if at t1 one of them may be a member of the
        family; otherwise the step is kept in the journal.
        """
        if not self._windows:
            return
        inputs = self._columns(inputs)
        due = False
        for window in self._windows:
            span = t1 - window.start_time if self._seconds else window.length + 1
            if span > self._youngest:
                window.reached = True
                due = due or window.joins is not None
        if due:
            self._materialize()
        elif self._journal or any(w.joins is not None for w in self._windows):
            self._journal.append(("propagate", t0, t1, inputs, tuple(events)))
        _add_inputs(self._windows, events)
        self._propagate_boxes(self._lo, self._hi, self._void, t0, t1, inputs, self._windows)

    def _propagate_boxes(
        self, lo: np.ndarray, hi: np.ndarray, void: np.ndarray, t0: float, t1: float,
        inputs: np.ndarray, windows: Sequence[_Window],
    ) -> None:
        """Propagate the boxes ``lo, hi`` (runs, horizons, multisets, n) not ``void``, in place.

        A box that fails to propagate becomes void; in one run its horizon
        (``windows[w]``) stops, all its boxes void.
        """
        live = ~void
        count = np.count_nonzero(live)
        if not count:
            return
        n = self._n
        full = np.empty((count, 2 * n + inputs.shape[1]))
        full[:, :n] = lo[live]
        full[:, n : 2 * n] = hi[live]
        full[:, 2 * n :] = np.broadcast_to(
            inputs[:, None, None, :], (*live.shape, inputs.shape[1])
        )[live]
        distinct, where = _distinct_rows(full)
        moved = self._layout.runner.propagate_rows(t0, t1, distinct,
                                                   domain=self._layout.invariant)
        if where is not None:
            moved = moved[where]
        m_lo, m_hi = moved[:, :n], moved[:, n:]
        if self._clipped:
            m_lo = np.maximum(m_lo, self._domain_lo)
            m_hi = np.minimum(m_hi, self._domain_hi)
        lo[live] = m_lo
        hi[live] = m_hi
        failed = ~np.isfinite(moved).all(axis=1)
        void[live] = (m_lo > m_hi).any(axis=1) | failed
        if not failed.any():
            return
        dead = np.zeros(live.shape, dtype=bool)
        dead[live] = failed
        dead = dead.any(axis=2)
        if self._ops.detach(dead.any(axis=1), "a horizon's box failed to propagate"):
            return
        for w in np.flatnonzero(dead.any(axis=0)).tolist():
            windows[w].dead = True
            void[:, w] = True

    def _materialize(self) -> None:
        """Compute every deferred horizon's boxes: the journal replayed on them, all at once.

        Each joins at the entry of its first instant, from its start box, and
        takes the input events of each step it goes through (up to its stop,
        if it stops), as it would have computed at once.
        """
        rows = [k for k, w in enumerate(self._windows) if w.joins is not None]
        if not rows:
            return
        windows = [self._windows[k] for k in rows]
        runs, _, multisets, n = self._lo.shape
        lo = np.empty((runs, 0, multisets, n))
        hi = np.empty_like(lo)
        void = np.empty((runs, 0, multisets), dtype=bool)
        base = self._journal_base
        joined = 0
        for j, (kind, *entry) in enumerate(self._journal, start=base):
            while joined < len(windows) and windows[joined].joins <= j:
                lo, hi, void = _appended(lo, hi, void, windows[joined])
                windows[joined].joins = None
                joined += 1
            _add_inputs(windows[:joined], entry[-1])
            if kind == "propagate":
                t0, t1, inputs, _ = entry
                self._propagate_boxes(lo, hi, void, t0, t1, inputs, windows[:joined])
            elif not void.all():
                quantities, inputs, _ = entry
                lo, hi, void = self._fold(lo, hi, void, quantities, inputs)
        for window in windows[joined:]:
            lo, hi, void = _appended(lo, hi, void, window)
            window.joins = None
        self._lo[:, rows], self._hi[:, rows], self._void[:, rows] = lo, hi, void
        self._journal_base += len(self._journal)
        self._journal = []
        self._defer = False

    # -- correction -------------------------------------------------------

    def correct(
        self,
        time: float,
        by_state: Mapping[int, list],
        by_derived: Mapping[str, list],
        inputs: list[Any],
        events: list[Event],
        before: Sequence[Any],
        after: Sequence[Any],
    ) -> list[HorizonChoice | None]:
        """Fold one instant's sensor readings into the horizons; each state's choice.

        Parameters
        ----------
        time : float
            The instant (s).
        by_state, by_derived
            The instant's readings of each directly measured state (index)
            and of each derived quantity (name).
        inputs, events : list
            The box's tail at this instant (the inputs' intervals there, then
            the parameters: ``engine.box_tail``) and the failure events it
            holds on.
        before, after : sequence of pieces
            The correction rule's pieces (``lower, upper, risk, fresh``)
            before and after its correction at this instant.

        Returns
        -------
        list of HorizonChoice or None
            Per state: what to report, or None to keep the rule's result.
        """
        settings = self.settings
        if self._seconds:
            if time >= self._next_start:
                first = time if not self._windows else self._next_start
                steps = math.floor((time - first) / settings.stride) + 1
                self._next_start = first + steps * settings.stride
                self._start(self._new_window(before, after, time))
        elif self._sensor_instants % settings.stride == 0:
            self._start(self._new_window(before, after, time))
        self._sensor_instants += 1
        if not self._windows:  # no horizon to fold the readings into (none chosen)
            self._time = time
            return [None] * self._n
        constraints, risks = self._constraints(by_state, by_derived)
        inputs = self._columns(inputs)
        for window in self._windows:
            window.length += 1
            add_misses(window.miss_counts, risks)
        _add_inputs(self._windows, events)
        if self._journal or any(w.joins is not None for w in self._windows):
            self._journal.append(("fold", constraints, inputs, tuple(events)))
        if not self._void.all():
            self._lo, self._hi, self._void = self._fold(
                self._lo, self._hi, self._void, constraints, inputs
            )
        self._risks.appendleft(risks)
        self._time = time
        choices = self._choose(after)
        # no work for a horizon that has run its length or can never be chosen
        kept = []
        for k, w in enumerate(self._windows):
            if w.hopeless(self._largest_threshold):
                self._defer = self._defer or not w.reached
            elif self._span(w) < settings.longest:
                kept.append(k)
        self._windows = [self._windows[k] for k in kept]
        self._trim_journal()
        if self._seconds:  # the risks of the live horizons' instants
            while len(self._risks) > max((w.length for w in self._windows), default=0):
                self._risks.pop()
        self._lo, self._hi = self._lo[:, kept], self._hi[:, kept]
        self._void = self._void[:, kept]
        return choices

    def _trim_journal(self) -> None:
        """Forget the journal's entries before the oldest deferred horizon's first."""
        joins = [w.joins for w in self._windows if w.joins is not None]
        drop = (min(joins) if joins else self._journal_base + len(self._journal)) \
            - self._journal_base
        if drop:
            del self._journal[:drop]
            self._journal_base += drop

    def _span(self, window: _Window) -> float:
        """How long a horizon is now: instants, or seconds since its first instant."""
        return self._time - window.start_time if self._seconds else window.length

    def _new_window(
        self, before: Sequence[Any], after: Sequence[Any], time: float = 0.0
    ) -> _Window:
        if self._certain is not None:
            # finite memory: the certain bounds, risk 0; an angle on an
            # interval two periods wide around the rule's estimate (certain)
            c_lo, c_hi, periods = self._certain
            lo = np.broadcast_to(c_lo, (self._lo.shape[0], self._n)).copy()
            hi = np.broadcast_to(c_hi, lo.shape).copy()
            for i, period in periods.items():
                mid = (self._columns([after[i].lower])[:, 0]
                       + self._columns([after[i].upper])[:, 0]) / 2
                lo[:, i], hi[:, i] = mid - period, mid + period
            return _Window(lo, hi, 0.0, time, miss_counts=self._no_misses())
        lo = np.minimum(self._columns([b.lower for b in before]),
                        self._columns([a.lower for a in after]))
        hi = np.maximum(self._columns([b.upper for b in before]),
                        self._columns([a.upper for a in after]))
        # hull_i fails only if before_i fails (past) and after_i fails (inside
        # an event of this instant's readings of probability fresh_i): independent
        risk = math.fsum(
            product_risk((float(b.risk), float(a.fresh)))
            for b, a in zip(before, after, strict=True)
        )
        return _Window(lo, hi, min(1.0, risk), time, miss_counts=self._no_misses())

    def _no_misses(self) -> list[float]:
        """The miss-count distribution of a horizon holding no reading yet."""
        return [1.0] + [0.0] * (self._faults + 1)

    def _start(self, window: _Window) -> None:
        """A new horizon: every multiset's box its start box (deferred: void for now)."""
        self._windows.append(window)
        self._lo, self._hi, self._void = _appended(self._lo, self._hi, self._void, window)
        if self._defer:
            window.joins = self._journal_base + len(self._journal)
            self._void[:, -1] = True

    def _constraints(
        self, by_state: Mapping[int, list], by_derived: Mapping[str, list]
    ) -> tuple[dict, tuple[float, ...]]:
        """Each quantity's readings as units, and every unit's risk.

        A unit is one channel's rows at this instant: its constraint is their
        intersection (clipped to the state's domain), void when they do not
        meet; it fails when any of them does (risks add).
        """
        layout = self._layout
        periods = layout.periods
        risks: list[float] = []
        out: dict = {}
        for key, rows in [*by_state.items(), *by_derived.items()]:
            state = key if isinstance(key, int) else None
            units: dict[str, list] = {}
            for r in rows:
                unit = units.get(r.channel)
                if unit is None:
                    units[r.channel] = [r.lower, r.upper, r.risk]
                else:
                    unit[0] = np.maximum(unit[0], r.lower)
                    unit[1] = np.minimum(unit[1], r.upper)
                    unit[2] = min(1.0, unit[2] + r.risk)
            wrapped = []
            plain = []
            period = None if state is not None else layout.derived_periods.get(key)
            for channel, (lo, hi, risk) in units.items():
                risks.append(risk)
                lo, hi = self._columns([lo])[:, 0], self._columns([hi])[:, 0]
                if state is not None and channel in periods:
                    wrapped.append((lo, hi, periods[channel]))
                    continue
                if state is not None:
                    lo = np.maximum(lo, layout.domain_lo[state])
                    hi = np.minimum(hi, layout.domain_hi[state])
                elif period is not None and plain and len(units) < 3:  # a wrapped derived
                    lo, hi = copies_or_free(lo, hi, period, *plain[0])  # reading: near the first
                plain.append((lo, hi))
            hulls = (wrapped_level_bounds(plain, period, self._faults)
                     if period is not None and len(units) >= 3 else None)
            out[key] = _Quantity(plain, wrapped, self._faults, hulls)
        return out, tuple(risks)

    def _fold(
        self, lo: np.ndarray, hi: np.ndarray, void: np.ndarray, quantities: dict,
        inputs: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``X[S'] = hull over S + A = S' of correct(X[S], leaving out A)``, every horizon at once.

        S and A are multisets of quantities (the failed readings' classes so
        far, and at this instant); A only names quantities read now. Returns
        the new ``lo, hi, void`` (runs, horizons, multisets, ...).
        """
        read = frozenset(k for k, key in enumerate(self._classes) if key in quantities)
        readable = self._readable.get(read)
        if readable is None:  # no reading of a quantity now: it cannot fail now
            readable = np.array([read.issuperset(failed) for failed in self._step_failed])
            self._readable[read] = readable
        before = self._step_before
        ok = ~void[:, :, before] & readable
        lo, hi, ok = self._correct_steps(lo[:, :, before], hi[:, :, before], ok, quantities,
                                         inputs)
        lo[~ok] = math.inf
        hi[~ok] = -math.inf
        starts = self._fold_starts
        return (np.minimum.reduceat(lo, starts, axis=2), np.maximum.reduceat(hi, starts, axis=2),
                ~np.logical_or.reduceat(ok, starts, axis=2))

    def _estimate(self, row: int, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The hull of horizon ``row``'s boxes over every failure multiset of at most q readings.

        Returns lo, hi of shape (runs, n) and, per run, whether any box is left.
        """
        count = self._up_to[q]
        kept = ~self._void[:, row, :count, None]
        lo = np.where(kept, self._lo[:, row, :count], math.inf).min(axis=1)
        hi = np.where(kept, self._hi[:, row, :count], -math.inf).max(axis=1)
        return lo, hi, kept[..., 0].any(axis=1)

    def _correct_steps(
        self, lo: np.ndarray, hi: np.ndarray, ok: np.ndarray, quantities: dict,
        inputs: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The intersection-only correction of each step's box, its readings A left out.

        Parameters
        ----------
        lo, hi : ndarray, shape (runs, horizons, steps, n)
            ``X[S]`` of each step (S, A); corrected in place.
        ok : ndarray of bool, shape (runs, horizons, steps)
            The boxes to correct (the others are void).
        inputs : ndarray, shape (runs, m)
            Each run's ``u_lo + u_hi + theta``.

        Returns
        -------
        lo, hi : ndarray, shape (runs, horizons, steps, n)
        ok : ndarray of bool, shape (runs, horizons, steps)
            False where the box is void: no hypothesis of that kind holds
            (the kept readings do not meet).

        With ``a`` of a quantity's readings failed in A, its constraint is
        their relaxed intersection at level ``units - a``.
        """
        counts = self._step_counts
        targets = self._targets
        for key, quantity in quantities.items():  # the states no derived reading targets
            if isinstance(key, int) and key not in targets:
                b_lo, b_hi = quantity.bounds(counts[key], lo[..., key], hi[..., key], ok)
                np.maximum(lo[..., key], b_lo, out=lo[..., key])
                np.minimum(hi[..., key], b_hi, out=hi[..., key])
        ok = ok & (lo <= hi).all(axis=-1)
        if not targets:
            return lo, hi, ok
        target_lo: dict = {}
        target_hi: dict = {}
        for name in self._derived_order:
            if name in quantities:  # derived quantities are not angles: one constraint per step
                target = self._layout.target[name]
                d_lo, d_hi = self._derived(name, lo, hi, inputs, quantities[name].hulls,
                                           counts[name], ok, target)
                target_lo[target] = np.maximum(target_lo.get(target, -math.inf), d_lo)
                target_hi[target] = np.minimum(target_hi.get(target, math.inf), d_hi)
        for target in sorted(targets):
            t_lo, t_hi = target_lo.get(target, -math.inf), target_hi.get(target, math.inf)
            quantity = quantities.get(target)
            if quantity is not None:
                b_lo, b_hi = quantity.bounds(counts[target], lo[..., target], hi[..., target], ok)
                t_lo, t_hi = np.maximum(t_lo, b_lo), np.minimum(t_hi, b_hi)
            elif target not in target_lo:
                continue  # no constraint
            lo[..., target] = np.maximum(lo[..., target], t_lo)
            hi[..., target] = np.minimum(hi[..., target], t_hi)
        return lo, hi, ok & (lo <= hi).all(axis=-1)

    def _derived(
        self, name: str, lo: np.ndarray, hi: np.ndarray, inputs: np.ndarray,
        hulls: tuple[np.ndarray, np.ndarray], counts: list[int], ok: np.ndarray, target: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The interval of state ``target`` a derived quantity's readings imply on each step's box.

        A quantity read modulo a period: the inverse's interval moved to its
        copy nearest the box's ``target`` interval (no constraint where no
        copy is usable).

        ``hulls[0][a, r], hulls[1][a, r]``: run r's constraint on the
        quantity with ``a`` of its readings left out (none ``(-inf, inf)``,
        void ``(inf, -inf)``). The result is ``(-inf, inf)`` (no constraint)
        where the step has none or the model's inverse is not defined or not
        finite on the box, and ``(inf, -inf)`` where it is void.
        """
        runs, horizons, steps, n = lo.shape
        y_lo = hulls[0][counts].T  # (runs, steps)
        y_hi = hulls[1][counts].T
        void = np.broadcast_to((y_lo > y_hi)[:, None, :], ok.shape)
        none = np.broadcast_to(((y_lo == -math.inf) & (y_hi == math.inf))[:, None, :], ok.shape)
        d_lo = np.full(ok.shape, -math.inf)
        d_hi = np.full(ok.shape, math.inf)
        d_lo[void] = math.inf
        d_hi[void] = -math.inf
        use = np.flatnonzero(ok & ~void & ~none)
        if not len(use):
            return d_lo, d_hi
        boxes = np.empty((len(use), 2 * n + inputs.shape[1]))
        boxes[:, :n] = lo.reshape(-1, n)[use]
        boxes[:, n : 2 * n] = hi.reshape(-1, n)[use]
        run = use // (horizons * steps)
        step = use % steps
        boxes[:, 2 * n :] = inputs[run]
        runner = self._layout.runner
        a, b, failed = runner.derived_batch(name, boxes, y_lo[run, step], y_hi[run, step])
        # not invertible, not finite or empty there: no constraint
        with np.errstate(invalid="ignore"):
            kept = ~failed & np.isfinite(a) & np.isfinite(b) & (a <= b)
        period = self._layout.derived_periods.get(name)
        if period is not None:
            a, b = copies_or_free(a, b, period, boxes[:, target], boxes[:, n + target])
            kept &= np.isfinite(a)
        d_lo.reshape(-1)[use[kept]] = a[kept]
        d_hi.reshape(-1)[use[kept]] = b[kept]
        return d_lo, d_hi

    # -- the family and the choice ----------------------------------------

    def _members(self) -> list[tuple[int, int]]:
        """The (horizon row, q) estimates allowed now.

        Per N, the horizon of ``N - stride + 1`` to N instants (one exists once
        the log is that long), with each q allowed (in seconds: of more than
        ``T - stride`` and at most T seconds).
        """
        settings = self.settings
        members = []
        seen = set()
        for length in settings.lengths:
            best = None
            for row, window in enumerate(self._windows):
                span = self._span(window)
                if length - settings.stride < span <= length and (
                    best is None or span > self._span(self._windows[best])
                ):
                    best = row
            if best is not None and best not in seen:
                seen.add(best)
                members += [(best, q) for q in settings.faults]
        return members

    def _family_risk(self, members: Sequence[tuple[int, int]]) -> float:
        """P(some member's hypothesis, start box, inputs or parameters fail)."""
        if not members:
            return 0.0
        limits: dict[int, int] = {}
        rows = list(dict.fromkeys(row for row, _ in members))
        start = math.fsum(self._windows[row].start_risk for row in rows)
        if len(rows) == 1:
            inputs = _window_inputs_risk(self._windows[rows[0]])
        else:
            events: dict = {}
            for row in rows:
                events.update(self._windows[row].inputs)
            inputs = union_risk(events.values())
        for row, q in members:
            length = self._windows[row].length
            limits[length] = min(q, limits.get(length, q))
        longest = max(limits)
        instants = tuple(list(self._risks)[:longest])
        tail = _exceed_cached(instants, tuple(sorted(limits.items())))
        return min(1.0, tail + start + inputs)

    def _choose(self, after: Sequence[Any]) -> list[HorizonChoice | None]:
        members = self._members()
        if not members:
            return [None] * self._n
        if any(self._windows[row].joins is not None for row, _ in members):
            self._materialize()  # propagate() computes them earlier: the step's end was known
        everything = self._family_risk(members)
        estimates = {member: self._estimate(*member) for member in members}
        rule_lo = self._columns([piece.lower for piece in after])
        rule_hi = self._columns([piece.upper for piece in after])
        narrowest: dict[tuple, tuple] = {}
        own = None
        choices: list[HorizonChoice | None] = []
        for i, piece in enumerate(after):
            threshold = self._layout.limits[i]
            if threshold is None:
                choices.append(None)
                continue
            family, risk = members, everything
            if risk > threshold:
                if own is None:
                    own = sorted(members, key=lambda m: self._family_risk([m]))
                family = list(own)
                while family and risk > threshold:
                    family.pop()
                    risk = self._family_risk(family)
            if not family:
                choices.append(None)
                continue
            with_rule = risk + float(piece.risk) <= threshold
            key = tuple(family)
            if key not in narrowest:
                narrowest[key] = self._narrowest(family, estimates)
            every_lo, every_hi, every_code, family_names = narrowest[key]
            best_lo, best_hi, code = every_lo[:, i], every_hi[:, i], every_code[:, i]
            names = list(family_names)
            own_names, own_codes = self._ops.label_parts(piece.label)
            p_lo, p_hi = rule_lo[:, i], rule_hi[:, i]
            if with_rule:
                risk = min(1.0, risk + float(piece.risk))
                better = (code < 0) | (p_hi - p_lo < best_hi - best_lo)
                best_lo = np.where(better, p_lo, best_lo)
                best_hi = np.where(better, p_hi, best_hi)
                code = np.where(better, len(names) + own_codes, code)
            names += own_names
            none = code < 0
            if none.any():
                # No hypothesis of the family holds: its failure event happened
                # (unless a horizon died of a bounding failure, then the rule's
                # own failure counts too). The rule's interval is reported.
                if any(self._windows[row].dead for row, _ in family):
                    risk = min(1.0, risk + float(piece.risk))
                best_lo = np.where(none, p_lo, best_lo)
                best_hi = np.where(none, p_hi, best_hi)
                code = np.where(none, len(names) + own_codes, code)
                names += [f"{name} [no horizon hypothesis holds]" for name in own_names]
            lower, upper, label = self._ops.choice(best_lo, best_hi, names, code)
            choices.append(HorizonChoice(lower, upper, risk, label, risk <= threshold))
        return choices

    def _narrowest(
        self, family: Sequence[tuple[int, int]], estimates: Mapping[tuple[int, int], tuple]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """Per run and state, the family's narrowest estimate (the first of equal widths).

        Returns lo, hi and the member's index (-1: no member has a box left),
        each of shape (runs, n), and the members' names.
        """
        shape = (self._lo.shape[0], self._n)
        code = np.full(shape, -1)
        best_lo = np.zeros(shape)
        best_hi = np.zeros(shape)
        names: list[str] = []
        for row, q in family:
            lower, upper, has = estimates[row, q]
            better = has[:, None] & ((code < 0) | (upper - lower < best_hi - best_lo))
            best_lo = np.where(better, lower, best_lo)
            best_hi = np.where(better, upper, best_hi)
            code = np.where(better, len(names), code)
            names.append(f"horizon(N={self._windows[row].length},q={q})")
        return best_lo, best_hi, code, names


def _appended(
    lo: np.ndarray, hi: np.ndarray, void: np.ndarray, window: _Window
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The boxes with one more horizon, every multiset's box its start box."""
    runs, _, multisets, n = lo.shape
    shape = (runs, 1, multisets, n)
    return (
        np.concatenate([lo, np.broadcast_to(window.start_lo[:, None, None, :], shape)], axis=1),
        np.concatenate([hi, np.broadcast_to(window.start_hi[:, None, None, :], shape)], axis=1),
        np.concatenate([void, np.zeros(shape[:3], dtype=bool)], axis=1),
    )


def _window_inputs_risk(window: _Window) -> float:
    """The risk of the union of a horizon's input and parameter events (:func:`union_risk`).

    Computed again only when events were added since (``inputs`` only grows:
    one key is one event, of one risk).
    """
    count, risk = window.inputs_risk
    if count != len(window.inputs):
        risk = union_risk(window.inputs.values())
        window.inputs_risk = (len(window.inputs), risk)
    return risk


def _certain_start(layout: Any) -> tuple[np.ndarray, np.ndarray, dict[int, float]] | None:
    """The certain start box of finite-memory horizons (``Scenario(bounds=)``); None without.

    Per state its declared bound, else its finite domain, else (an angle: a
    wrapped sensor reads it, or a wrapped derived reading targets it) NaN
    and its period, for an interval two periods wide.

    Raises
    ------
    ScenarioError
        A state with none of these.
    """
    bounds = getattr(layout.scenario, "bounds", None)
    if not bounds:
        return None
    periods = layout.angle_periods
    lo, hi, angles = [], [], {}
    for i, state in enumerate(layout.states):
        domain = (layout.domain_lo[i], layout.domain_hi[i])
        if state in bounds:
            domain = bounds[state]
        elif not (math.isfinite(domain[0]) and math.isfinite(domain[1])):
            if i not in periods:
                raise ScenarioError(
                    f"finite memory (bounds=): state '{state}' has no certain bound: declare "
                    "one in bounds= (a position: the size of the Earth will do)"
                )
            angles[i] = periods[i]
            domain = (math.nan, math.nan)
        lo.append(domain[0])
        hi.append(domain[1])
    return np.array(lo), np.array(hi), angles


def _add_inputs(windows: Sequence[_Window], events: Sequence[Event]) -> None:
    """A step's input and parameter events, to the horizons it computes (not deferred, not
    stopped: a deferred one takes them when the journal is replayed)."""
    for window in windows:
        if window.joins is None and not window.dead:
            for event in events:
                window.inputs[event.key] = event


def _distinct_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The distinct rows (bit for bit), and per row the index of its copy (None: all distinct)."""
    raw = rows.tobytes()
    size = rows.shape[1] * rows.itemsize
    seen: dict[bytes, int] = {}
    where = [seen.setdefault(raw[k : k + size], len(seen)) for k in range(0, len(raw), size)]
    if len(seen) == len(where):
        return rows, None
    first = dict.fromkeys(where)
    for k, copy_ in enumerate(where):
        if first[copy_] is None:
            first[copy_] = k
    return rows[list(first.values())], np.array(where)


class _Quantity:
    """One quantity's units at one instant and their relaxed intersections, per run."""

    __slots__ = ("hulls", "plain", "wrapped", "_seen")

    def __init__(self, plain: list, wrapped: list, faults: int, hulls: Any = None) -> None:
        self.plain = plain
        """(lo, hi) of each unit not wrapped, arrays over the runs."""
        self.wrapped = wrapped
        """(lo, hi, period) of each wrapped unit."""
        if hulls is None and not wrapped:
            hulls = relaxed_level_arrays(plain, faults)
        self.hulls = hulls
        """Per count a and run: the constraint, none (-inf, inf), void (inf, -inf)."""
        self._seen: dict = {}

    def take(self, keep: np.ndarray) -> _Quantity:
        """These units in the runs ``keep`` only."""
        return _Quantity(
            [(lo[keep], hi[keep]) for lo, hi in self.plain],
            [(lo[keep], hi[keep], period) for lo, hi, period in self.wrapped],
            0,
            None if self.hulls is None else (self.hulls[0][:, keep], self.hulls[1][:, keep]),
        )

    def level(self, run: int, a: int, around_lo: float, around_hi: float) -> Any:
        """Run ``run``'s constraint with at most ``a`` units left out: (lo, hi), None or void.

        Each wrapped unit's copy is chosen around the box (``around``), then
        :func:`~cdci_gen.algebra.wrapped.anchored_level` (each in turn the anchor).
        """
        plain = tuple((float(lo[run]), float(hi[run])) for lo, hi in self.plain)
        units = tuple((float(lo[run]), float(hi[run]), period) for lo, hi, period in self.wrapped)
        anchors = tuple(nearest_representative(lo, hi, period, around_lo, around_hi)
                        for lo, hi, period in units)
        key = (plain, units, anchors, a)
        if key not in self._seen:  # boxes near each other choose the same copies
            self._seen[key] = anchored_level(plain, units, anchors, a)
        return self._seen[key]

    def bounds(
        self, counts: list[int], around_lo: np.ndarray, around_hi: np.ndarray, ok: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`level` on boxes (runs, horizons, steps), ``counts`` units left out per step.

        ``(-inf, inf)`` where there is no constraint, ``(inf, -inf)`` where it
        is void. An angle's copies depend on each box (``around``, where
        ``ok``); other quantities give one bound per run and count.
        """
        if self.hulls is not None:
            return self.hulls[0][counts].T[:, None, :], self.hulls[1][counts].T[:, None, :]
        lo = np.full(ok.shape, -math.inf)
        hi = np.full(ok.shape, math.inf)
        rows = np.flatnonzero(ok)
        flat_lo, flat_hi = lo.reshape(-1), hi.reshape(-1)
        steps = np.broadcast_to(counts, ok.shape).ravel()[rows].tolist()
        runs = (rows // (ok.shape[1] * ok.shape[2])).tolist()
        for r, run, a, box_lo, box_hi in zip(
            rows.tolist(), runs, steps, around_lo.ravel()[rows].tolist(),
            around_hi.ravel()[rows].tolist(), strict=True,
        ):
            bound = self.level(run, a, box_lo, box_hi)
            if bound is VOID:
                flat_lo[r], flat_hi[r] = math.inf, -math.inf
            elif bound is not None:
                flat_lo[r], flat_hi[r] = bound
        return lo, hi


def _members_of(groups_now: tuple[int, ...], groups: list) -> list[tuple[int, ...]]:
    """Every class multiset with one class of each group of ``groups_now``, each once."""
    out = {()}
    for g in groups_now:
        out = {tuple(sorted((*so_far, c))) for so_far in out for c in groups[g]}
    return sorted(out)


def _splits(combo: tuple[int, ...]) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every way of writing a multiset as (failed now, failed before), each pair once."""
    out = set()
    for mask in range(1 << len(combo)):
        now = tuple(c for k, c in enumerate(combo) if mask >> k & 1)
        rest = tuple(c for k, c in enumerate(combo) if not mask >> k & 1)
        out.add((now, rest))
    return sorted(out, key=lambda pair: (len(pair[0]), pair))
