"""Many runs of one scenario through the observer at once, in lockstep.

Under the selection-aware rule every reported risk, support and candidate
plan of the observer depends on the stated risks of the log's rows only,
never on their bounds (docs/observer.md, rule 5). So ``N`` logs that share
their times, channels and risks, and differ only in their bounds (runs of a
Monte Carlo), go through one and the same sequence of decisions: the
lockstep observer takes each decision once per step and applies it to
arrays of ``N`` bounds — the prediction as ``N`` boxes propagated over one
step (:meth:`LockstepObserver._propagate_boxes`), the correction search as
array ``max``/``min`` over the runs for every candidate of the plan, then
the choice among the plan's members per run
(:func:`cdci_gen.algebra.selection.consensus_choice`, vectorized).

Its results are the one-run :class:`~cdci_gen.observer.Observer`'s bit for
bit (``tests/test_lockstep.py``). Where a run's *data* would change a
decision — a reading wholly outside the state domain is dropped, a derived
reading is not invertible, every member of a plan is empty, the bounds
diverge or cannot be evaluated, an intersection is empty — that run leaves
the lockstep at that instant (:attr:`LockstepResult.detached` records when
and why) and is to be rerun on its own by the one-run observer, which
reports its estimate and condition exactly.

The paper's rule reports the chosen candidate's own risk, a function of the
data: its runs cannot share decisions, and :class:`LockstepObserver`
refuses it, as it refuses wrapped sensors and horizon fusion, which it does
not mirror (:func:`lockstep_refusal`; run those one at a time).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache, reduce
from typing import Any

import numpy as np

from cdci_gen.algebra import objective_threshold
from cdci_gen.algebra.combination import (
    PAPER_MAX_N,
    _Plan,
    _plan,
    candidate_table,
)
from cdci_gen.algebra.interval import or_risk
from cdci_gen.algebra.selection import consensus_window
from cdci_gen.errors import (
    BoundingError,
    ConfidenceError,
    DivergenceError,
    InputFileError,
    ScenarioError,
)
from cdci_gen.observer.bookkeeping import (
    PAST,
    Event,
    footprint,
    joint_risk,
    merge_events,
    union_risk,
)
from cdci_gen.observer.observer import PREDICTION, Observer
from cdci_gen.observer.scenario import Scenario

_NO_TAGS: frozenset[str] = frozenset()


@dataclass(frozen=True)
class LockstepLog:
    """``N`` logs sharing every row but the bounds.

    Attributes
    ----------
    times : sequence of float, length R
        Each row's time (s), non-decreasing.
    channels : sequence of str, length R
        Each row's channel (a sensor or an input).
    risks : sequence of float, length R
        Each row's stated risk, in [0, 1).
    lower, upper : ndarray, shape (R, N)
        Each row's bounds in each run.
    """

    times: Sequence[float]
    channels: Sequence[str]
    risks: Sequence[float]
    lower: np.ndarray
    upper: np.ndarray

    @property
    def runs(self) -> int:
        """Number of runs ``N``."""
        return int(self.lower.shape[1])


@dataclass(frozen=True)
class LockstepInstant:
    """The estimates of every run still in the lockstep at one instant.

    Attributes
    ----------
    time : float
    runs : ndarray of int, shape (N',)
        The runs (column indices of the log) these rows belong to.
    lower, upper : ndarray, shape (N', n)
    risk : ndarray, shape (n,)
        Each state's risk, shared by every run.
    labels : tuple of tuple of str
        Per state, the distinct expressions.
    codes : ndarray of int, shape (n, N')
        Per state and run, the index of its expression in ``labels``.
    objective_met : tuple of (bool or None)
    derived : mapping of str to (lower (N',), upper (N',), risk, labels, codes (N',))
        Each derived quantity read at this instant (risk below 1).
    """

    time: float
    runs: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    risk: np.ndarray
    labels: tuple[tuple[str, ...], ...]
    codes: np.ndarray
    objective_met: tuple[bool | None, ...]
    derived: Mapping[str, tuple[np.ndarray, np.ndarray, float, tuple[str, ...], np.ndarray]]

    def expressions(self, row: int) -> tuple[str, ...]:
        """Each state's expression in row ``row`` (a position in :attr:`runs`)."""
        return tuple(labels[self.codes[i, row]] for i, labels in enumerate(self.labels))


@dataclass
class LockstepResult:
    """What the lockstep produced.

    Attributes
    ----------
    states : tuple of str
    runs : int
        ``N``.
    instants : list of LockstepInstant
        Kept only when asked (``keep=True``).
    detached : dict of int to (float, str)
        Runs that left the lockstep: the time and why (to rerun alone).
    """

    states: tuple[str, ...]
    runs: int
    instants: list[LockstepInstant] = field(default_factory=list)
    detached: dict[int, tuple[float, str]] = field(default_factory=dict)


@dataclass(slots=True)
class _Pieces:
    """One interval per run with the bookkeeping they share (as the observer's ``_Piece``).

    ``labels[codes[k]]`` is run ``k``'s expression; ``codes`` None: ``labels[0]`` for all.
    """

    lower: np.ndarray
    upper: np.ndarray
    risk: float
    fresh: float
    support: frozenset[str]
    labels: tuple[str, ...]
    codes: np.ndarray | None
    events: tuple[Event, ...]

    @property
    def leans_on_past(self) -> bool:
        return self.fresh >= 1.0

    def take(self, keep: np.ndarray) -> _Pieces:
        codes = None if self.codes is None else self.codes[keep]
        return _Pieces(
            self.lower[keep], self.upper[keep], self.risk, self.fresh, self.support,
            self.labels, codes, self.events,
        )

    def code_array(self, size: int) -> np.ndarray:
        return np.zeros(size, dtype=np.intp) if self.codes is None else self.codes


@lru_cache(maxsize=8192)
def _footprint(
    kind: str, risks: tuple[float, ...], objective: float, fresh: tuple[float, ...]
) -> tuple[tuple[int, ...], float]:
    return footprint(kind, risks, objective, fresh, tuple([q >= 1.0 for q in fresh]))


@lru_cache(maxsize=4096)
def _name_expression(expression: str, labels: tuple[str, ...]) -> str:
    return re.sub(r"\bx(\d+)\b", lambda m: labels[int(m.group(1)) - 1], expression)


def _merge_codes(
    columns: Sequence[np.ndarray], sizes: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of integer columns (column j in [0, sizes[j])): (unique keys' rows, codes)."""
    key = np.zeros(columns[0].shape[0], dtype=np.int64)
    for column, size in zip(columns, sizes, strict=True):
        key = key * size + column
    unique, codes = np.unique(key, return_inverse=True)
    rows = np.empty((unique.size, len(columns)), dtype=np.int64)
    rest = unique.copy()
    for j in range(len(columns) - 1, -1, -1):
        rows[:, j] = rest % sizes[j]
        rest //= sizes[j]
    return rows, codes.reshape(-1)


def lockstep_refusal(scenario: Scenario) -> str | None:
    """Why runs of this scenario cannot share decisions in lockstep; None when they can."""
    if scenario.correction == "paper":
        return "the paper's rule reports risks that depend on the data"
    if any(s.period is not None for s in scenario.sensors):
        return "wrapped sensors (Sensor(period=...)) move each reading by the run's prediction"
    if getattr(scenario, "horizon", None) is not None:
        return "horizon fusion (Scenario(horizon=...)) is not mirrored by the lockstep"
    return None


class LockstepObserver:
    """The observer over ``N`` runs at once (selection-aware or intersection rule).

    Parameters
    ----------
    predictor : cdci_gen.runtime.predictor.Predictor
    scenario : Scenario
        Its correction must be ``"aware"`` or ``"intersection"``.
    tables : mapping name -> Table or (breakpoints, values), optional
        As for :class:`~cdci_gen.observer.Observer`.
    """

    def __init__(
        self, predictor: Any, scenario: Scenario, *, tables: Mapping[str, Any] | None = None
    ) -> None:
        refusal = lockstep_refusal(scenario)
        if refusal is not None:
            raise ScenarioError(f"lockstep: {refusal}; run them one at a time")
        # The one-run observer checks names, tables and derived measurements.
        Observer(predictor, scenario, tables=tables)
        self.predictor = predictor
        self.scenario = scenario
        self.states = tuple(predictor.states)
        self._tables = dict(tables or {}) or None
        self._runner = predictor.box_runner(self._tables)
        names = scenario.names
        self._index = {state: i for i, state in enumerate(self.states)}
        self._channels: dict[str, tuple[str, Any]] = {}
        for sensor in scenario.sensors:
            if sensor.state is not None:
                self._channels[sensor.name] = ("state", self._index[sensor.state])
            else:
                self._channels[sensor.name] = ("derived", sensor.derived)
        for j, name in enumerate(predictor.inputs):
            self._channels[name] = ("input", j)
        domain_lo, domain_hi = predictor.state_domain
        self._domain_lo = [float(b) for b in domain_lo]
        self._domain_hi = [float(b) for b in domain_hi]
        self._theta = [scenario.parameters[q].lower for q in predictor.parameters] + [
            scenario.parameters[q].upper for q in predictor.parameters
        ]
        self._input_supports = [frozenset({self._prior_tag(u)}) for u in predictor.inputs]
        self._parameter_events = [
            Event(("parameter", q), scenario.parameters[q].risk, frozenset({self._prior_tag(q)}))
            for q in predictor.parameters
            if scenario.parameters[q].risk > 0.0
        ]
        self._prior_tag_set = frozenset(
            self._prior_tag(name)
            for name in (*self.states, *predictor.inputs, *predictor.parameters)
        )
        self._not_current = self._prior_tag_set | {PAST}
        measured = scenario.measured_derived
        self._target = {d: self._index[names.derived[d]] for d in measured}
        self._read_by = {
            d: tuple(self._index[s] for s in names.states_read_by(d)) for d in measured
        }
        self._rule = scenario.correction
        self._objective = {name: float(level) for name, level in scenario.objectives.items()}
        self._threshold = {k: objective_threshold(b) for k, b in self._objective.items()}

    def _prior_tag(self, name: str) -> str:
        return f"prior:{self.scenario.group_of(name)}"

    # -- the run ----------------------------------------------------------

    def run(self, log: LockstepLog, *, keep: bool = True, on_instant=None) -> LockstepResult:
        """Run the ``N`` logs.

        Parameters
        ----------
        log : LockstepLog
        keep : bool
            Keep every instant's estimates in the result (memory ``K N n``).
        on_instant : callable, optional
            Called with each :class:`LockstepInstant` as it is produced.

        Returns
        -------
        LockstepResult
        """
        m = len(self.predictor.inputs)
        n_runs = log.runs
        result = LockstepResult(self.states, n_runs)
        self._result = result
        self._ids = np.arange(n_runs)
        self._u_lo: list[np.ndarray | None] = [None] * m
        self._u_hi: list[np.ndarray | None] = [None] * m
        self._u_risk = [0.0] * m
        self._u_held: list[tuple | None] = [None] * m
        self._risky_items = list(self._parameter_events)
        self._time: float | None = None
        self._instant = 0
        self._pieces: list[_Pieces] = []
        times = [float(t) for t in log.times]
        for k in range(1, len(times)):
            if times[k] < times[k - 1]:
                raise InputFileError("<lockstep>", f"time {times[k]!r} is before {times[k - 1]!r}")
        start = 0
        while start < len(times) and self._ids.size:
            stop = start
            while stop < len(times) and times[stop] == times[start]:
                stop += 1
            rows = range(start, stop)
            instant = self._instant_update(
                times[start],
                [(log.channels[r], float(log.risks[r]), log.lower[r], log.upper[r]) for r in rows],
            )
            if instant is not None:
                if keep:
                    result.instants.append(instant)
                if on_instant is not None:
                    on_instant(instant)
            start = stop
        return result

    # -- leaving the lockstep --------------------------------------------

    def _detach(self, bad: np.ndarray, time: float, why: str) -> np.ndarray:
        """Record the runs of rows ``bad`` as detached; return the mask of rows kept."""
        for run in self._ids[bad].tolist():
            self._result.detached.setdefault(int(run), (time, why))
        return ~bad

    def _keep(self, keep: np.ndarray) -> None:
        """Drop every row not in ``keep`` from the lockstep's state."""
        self._ids = self._ids[keep]
        self._pieces = [p.take(keep) for p in self._pieces]
        for j in range(len(self._u_lo)):
            if self._u_lo[j] is not None:
                self._u_lo[j] = self._u_lo[j][keep]
                self._u_hi[j] = self._u_hi[j][keep]
            if self._u_held[j] is not None:
                lo, hi, risk, events = self._u_held[j]
                self._u_held[j] = (lo[keep], hi[keep], risk, events)

    # -- one instant ------------------------------------------------------

    def _instant_update(self, time, rows) -> LockstepInstant | None:
        inputs, sensors = [], []
        first_derived = None
        for row in rows:
            kind = self._channels.get(row[0], (None,))[0]
            if kind is None:
                raise InputFileError("<lockstep>", f"unknown channel {row[0]!r}", field="channel")
            if kind == "input":
                inputs.append(row)
            else:
                sensors.append(row)
                if first_derived is None and kind == "derived":
                    first_derived = row
        if self._time is None:
            self._start()
        elif time > self._time:
            self._check_inputs(time)
            self._predict(self._time, time)
            if not self._ids.size:
                return None
        self._time = time
        held = self._apply_inputs(inputs)
        self._instant += 1
        if not sensors:
            return None
        if first_derived is not None:
            self._check_inputs(time)
        return self._correct(time, sensors, held)

    def _start(self) -> None:
        size = self._ids.size
        self._pieces = []
        for state in self.states:
            prior = self.scenario.initial[state]
            i = self._index[state]
            lo, hi = self._clip_scalar(i, prior.lower, prior.upper)
            support = frozenset({self._prior_tag(state)})
            event = Event(("initial", state), prior.risk, support)
            self._pieces.append(
                _Pieces(
                    np.full(size, lo), np.full(size, hi), prior.risk, 1.0, support,
                    ("initial",), None, (event,),
                )
            )

    def _check_inputs(self, time: float) -> None:
        for j, name in enumerate(self.predictor.inputs):
            if self._u_lo[j] is None:
                raise InputFileError(
                    "<lockstep>", f"input '{name}' is needed at t={time!r} but has no row before",
                    field="time",
                )

    def _clip_scalar(self, i: int, lower: float, upper: float) -> tuple[float, float]:
        d_lo, d_hi = self._domain_lo[i], self._domain_hi[i]
        if d_lo > lower:
            lower = d_lo
        if d_hi < lower:
            lower = d_hi
        if d_hi < upper:
            upper = d_hi
        if d_lo > upper:
            upper = d_lo
        return lower, upper

    def _clip(self, i: int, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The observer's ``_clip`` on arrays (the same comparisons, so the same floats)."""
        if not (lower <= upper).all():
            raise BoundingError(
                f"state '{self.states[i]}': inverted interval at t={self._time!r} "
                "(a bug in the predictor or the correction)"
            )
        d_lo, d_hi = self._domain_lo[i], self._domain_hi[i]
        if math.isinf(d_lo) and math.isinf(d_hi):
            return lower, upper
        lower = np.where(d_lo > lower, d_lo, lower)
        lower = np.where(d_hi < lower, d_hi, lower)
        upper = np.where(d_hi < upper, d_hi, upper)
        upper = np.where(d_lo > upper, d_lo, upper)
        return lower, upper

    def _predict(self, t0: float, t1: float) -> None:
        pieces = self._pieces
        n = len(pieces)
        x_lo = np.column_stack([p.lower for p in pieces])
        x_hi = np.column_stack([p.upper for p in pieces])
        u_lo = np.column_stack(self._u_lo) if self._u_lo else np.empty((x_lo.shape[0], 0))
        u_hi = np.column_stack(self._u_hi) if self._u_hi else np.empty((x_lo.shape[0], 0))
        y_lo, y_hi, failed = self._propagate_boxes(t0, t1, x_lo, x_hi, u_lo, u_hi)
        failed |= ~(np.isfinite(y_lo).all(axis=1) & np.isfinite(y_hi).all(axis=1))
        if failed.any():
            keep = self._detach(failed, t1, "diverged or bounding failed")
            self._keep(keep)
            y_lo, y_hi = y_lo[keep], y_hi[keep]
        extra = self._risky_items
        events = merge_events([*[p.events for p in pieces], extra])
        risk = union_risk(events)
        past = {PAST}
        prior_tags = self._prior_tag_set
        for e in events:
            if e.risk > 0.0:
                past |= e.support & prior_tags
        support = frozenset(past)
        covers = frozenset([e.key for e in extra])
        event = Event(("predicted box", self._instant), risk, support, covers)
        predicted = []
        for i in range(n):
            a, b = self._clip(i, y_lo[:, i], y_hi[:, i])
            predicted.append(_Pieces(a, b, risk, 1.0, support, (PREDICTION,), None, (event,)))
        self._pieces = predicted

    def _propagate_boxes(self, t0, t1, x_lo, x_hi, u_lo, u_hi):
        """The N boxes propagated from t0 to t1; rows that fail are marked failed.

        One call for the N boxes (``BoxRunner.propagate_batch``: one C call
        on the compiled path, each row bit for bit the one-run observer's
        ``propagate``). Should a row fail, the batch raises its error; the
        rows are then run one by one, and those that raise are marked.
        """
        size, n = x_lo.shape
        theta = np.broadcast_to(np.asarray(self._theta, dtype=float), (size, len(self._theta)))
        boxes = np.hstack([x_lo, x_hi, u_lo, u_hi, theta])
        try:
            y = self._runner.propagate_batch(t0, t1, boxes)
            return y[:, :n], y[:, n:], np.zeros(size, dtype=bool)
        except (DivergenceError, BoundingError):
            pass
        failed = np.zeros(size, dtype=bool)
        propagate = self._runner.propagate
        nowhere = [math.nan] * (2 * n)
        out = []
        for k, box in enumerate(boxes.tolist()):
            try:
                out.append(propagate(t0, t1, box))
            except (DivergenceError, BoundingError):
                failed[k] = True
                out.append(nowhere)
        y = np.array(out, dtype=float).reshape(size, 2 * n)
        return y[:, :n], y[:, n:], failed

    def _apply_inputs(self, rows) -> list[tuple | None]:
        held = list(self._u_held)
        if not rows:
            return held
        keep = self._ids
        for index, (channel, risk, lower, upper) in enumerate(rows):
            j = self._channels[channel][1]
            lower, upper = lower[keep], upper[keep]
            event = Event(("input", channel, self._instant, index), risk, self._input_supports[j])
            row_events = (event,) if risk > 0.0 else ()
            if held[j] is None:
                held[j] = (lower, upper, risk, row_events)
            else:
                lo, hi, old, events = held[j]
                held[j] = (
                    np.minimum(lo, lower), np.maximum(hi, upper), min(1.0, old + risk),
                    events + row_events,
                )
            self._u_lo[j], self._u_hi[j] = lower, upper
            self._u_risk[j] = risk
            self._u_held[j] = (lower, upper, risk, row_events)
        self._risky_items = [
            e for j in range(len(self._u_held)) if self._u_held[j] is not None
            for e in self._u_held[j][3]
        ] + self._parameter_events
        return held

    # -- correction -------------------------------------------------------

    def _reading_pieces(self, rows, state, objective, bad) -> list[_Pieces]:
        by_channel: dict[str, _Pieces] = {}
        at = f"@{self._instant}"
        keep = self._ids
        for index, (channel, risk, lower, upper) in enumerate(rows):
            lo, hi = lower[keep], upper[keep]
            if state is not None:
                d_lo, d_hi = self._domain_lo[state], self._domain_hi[state]
                lo = np.where(d_lo > lo, d_lo, lo)
                hi = np.where(d_hi < hi, d_hi, hi)
                dropped = lo > hi
                if dropped.any():  # the one-run observer drops this reading there
                    bad |= dropped
                    hi = np.where(dropped, lo, hi)
            support = frozenset({channel + at})
            event = Event((channel, self._instant, index), risk, support)
            piece = _Pieces(lo, hi, risk, risk, support, (channel,), None, (event,))
            earlier = by_channel.get(channel)
            by_channel[channel] = (
                piece if earlier is None else self._dependent_pair(earlier, piece, objective)
            )
        return list(by_channel.values())

    def _current_tags(self, support: frozenset[str]) -> frozenset[str]:
        return support - self._not_current

    def _combine(self, time, name, pieces, objective, bad) -> _Pieces:
        rule = self._rule
        risks = tuple([float(p.risk) for p in pieces])
        if rule != "intersection" and max(risks) >= 1.0:
            pieces = [p for p in pieces if p.risk < 1.0] or pieces[:1]
            risks = tuple([float(p.risk) for p in pieces])
        if len(pieces) == 1:
            return pieces[0]
        n = len(pieces)
        size = self._ids.size
        if rule == "intersection":
            lo = pieces[0].lower
            hi = pieces[0].upper
            for p in pieces[1:]:
                lo = np.maximum(lo, p.lower)
                hi = np.minimum(hi, p.upper)
            empty = lo > hi
            if empty.any():
                bad |= empty
                hi = np.where(empty, lo, hi)
            # it fails when one of the pieces does: the union of their events
            events = merge_events([p.events for p in pieces])
            risk = union_risk(events)
            labels, codes = self._compose(
                "(" + " & ".join(f"x{j + 1}" for j in range(n)) + ")", pieces, None, size
            )
            kind = "intersection"
        else:
            if n > PAPER_MAX_N:
                raise ConfidenceError(
                    f"'{name}' at t={time!r}: {n} intervals to combine, but the correction "
                    f"search takes at most {PAPER_MAX_N}; correction='intersection' takes any "
                    "number"
                )
            plan = _plan(n, "paper", rule, risks, self._threshold[name])
            if isinstance(plan, _Plan):
                lo, hi, pos, none = self._choose(plan, pieces)
                if none.any():
                    bad |= none
                table = candidate_table(n, "paper")
                texts = [table.texts[c] for c in plan.order]
                risk = plan.reported[0]
                labels, codes = self._compose(texts, pieces, pos, size)
                kind = rule
            else:
                lo, hi = pieces[0].lower, pieces[0].upper
                for p in pieces[1:]:
                    lo = np.minimum(lo, p.lower)
                    hi = np.maximum(hi, p.upper)
                risk = _union_risk(risks)
                labels, codes = self._compose(
                    "(" + " | ".join(f"x{j + 1}" for j in range(n)) + ")", pieces, None, size
                )
                kind = "union"
        essential, fresh = _footprint(kind, risks, objective, tuple([p.fresh for p in pieces]))
        if len(essential) == 2:
            support = pieces[essential[0]].support | pieces[essential[1]].support
        else:
            support = frozenset().union(*[pieces[j].support for j in essential])
        if kind != "intersection":  # a failure event of its own
            events = (Event(("correction", name, self._instant), risk, support),)
        return _Pieces(lo, hi, risk, fresh, support, labels, codes, events)

    def _compose(self, texts, pieces, pos, size):
        """Each run's expression: its plan member's text named by its inputs' labels."""
        if isinstance(texts, str):
            texts, pos = [texts], None
        columns, sizes = [], []
        if pos is not None:
            columns.append(pos)
            sizes.append(len(texts))
        for p in pieces:
            if p.codes is not None and len(p.labels) > 1:
                columns.append(p.codes)
                sizes.append(len(p.labels))
        if not columns:
            labels = tuple(p.labels[0] for p in pieces)
            return (_name_expression(texts[0], labels),), None
        rows, codes = _merge_codes(columns, sizes)
        names = []
        for row in rows.tolist():
            it = iter(row)
            text = texts[next(it)] if pos is not None else texts[0]
            labels = tuple(
                p.labels[next(it)] if p.codes is not None and len(p.labels) > 1 else p.labels[0]
                for p in pieces
            )
            names.append(_name_expression(text, labels))
        return tuple(names), codes

    def _choose(self, plan: _Plan, pieces: list[_Pieces]):
        """Per run, the plan member :func:`consensus_choice` picks (vectorized).

        Returns lo, hi (N,), the position in the plan (N,) and the rows where
        every member is empty (the one-run search returns None there).
        """
        n = len(pieces)
        table = candidate_table(n, "paper")
        low = np.stack([p.lower for p in pieces])  # (n, N)
        up = np.stack([p.upper for p in pieces])
        members = plan.order
        lo = np.empty((len(members), low.shape[1]))
        hi = np.empty_like(lo)
        empty = np.zeros(lo.shape, dtype=bool)
        for row, c in enumerate(members):
            first, steps = table.rows[c]
            a, b = low[first], up[first]
            e = None
            for is_and, j in steps:
                if is_and:
                    a = np.maximum(a, low[j])
                    b = np.minimum(b, up[j])
                    e = a > b if e is None else e | (a > b)
                else:
                    a = np.minimum(a, low[j])
                    b = np.maximum(b, up[j])
            lo[row], hi[row] = a, b
            if e is not None:
                empty[row] = e
        max_lower = low.max(axis=0)
        min_upper = up.min(axis=0)
        split = max_lower > min_upper
        if split.any():  # no common point: the outvoted inputs, run by run
            for k in np.flatnonzero(split).tolist():
                max_lower[k], min_upper[k] = consensus_window(low[:, k].tolist(), up[:, k].tolist())
        ok = ~empty & (lo <= min_upper) & (hi >= max_lower)
        width = np.where(ok, hi - lo, np.inf)
        pos = np.argmin(width, axis=0)
        some = ok.any(axis=0)
        if not some.all():
            nonempty = ~empty
            fallback = np.argmax(nonempty, axis=0)
            pos = np.where(some, pos, fallback)
            none = ~nonempty.any(axis=0)
        else:
            none = np.zeros(pos.shape, dtype=bool)
        columns = np.arange(pos.size)
        return lo[pos, columns], hi[pos, columns], pos, none

    def _correct(self, time, readings, held) -> LockstepInstant | None:
        size = self._ids.size
        bad = np.zeros(size, dtype=bool)
        by_state: dict[int, list] = {}
        by_derived: dict[str, list] = {}
        for row in readings:
            kind, key = self._channels[row[0]]
            (by_state if kind == "state" else by_derived).setdefault(key, []).append(row)
        pieces = list(self._pieces)
        targets = {self._target[d] for d in by_derived}
        for i, rows in by_state.items():
            if i in targets:
                continue
            state = self.states[i]
            fresh = self._reading_pieces(rows, i, self._objective[state], bad)
            pieces[i] = self._combine(
                time, state, [pieces[i], *fresh], self._objective[state], bad
            )
        derived_pieces: dict[int, list[_Pieces]] = {}
        combined: dict[str, _Pieces] = {}
        for name, rows in by_derived.items():
            target = self._target[name]
            piece = self._derived_piece(time, name, rows, pieces, held, combined, bad)
            derived_pieces.setdefault(target, []).append(piece)
        for i in sorted(targets):
            state = self.states[i]
            objective = self._objective[state]
            rows = by_state.get(i)
            placed = (
                [pieces[i], *self._reading_pieces(rows, i, objective, bad)] if rows else [pieces[i]]
            )
            for piece in derived_pieces.get(i, []):
                if self._rule == "intersection":
                    placed.append(piece)
                else:
                    placed = self._place(placed, piece, objective)
            pieces[i] = self._combine(time, state, placed, objective, bad)
        clipped = []
        for i, piece in enumerate(pieces):
            lo, hi = self._clip(i, piece.lower, piece.upper)
            clipped.append(
                _Pieces(lo, hi, piece.risk, piece.fresh, piece.support, piece.labels,
                        piece.codes, piece.events)
            )
        self._pieces = clipped
        reported = {name: p for name, p in combined.items() if p.risk < 1.0}
        if bad.any():
            keep = self._detach(bad, time, "a reading outside the domain, not invertible, "
                                "or an empty plan or intersection")
            self._keep(keep)
            clipped = self._pieces
            reported = {name: p.take(keep) for name, p in reported.items()}
            size = self._ids.size
            if not size:
                return None
        threshold = self._threshold
        met = tuple(
            p.risk <= threshold[s] if s in threshold else None
            for s, p in zip(self.states, clipped, strict=True)
        )
        return LockstepInstant(
            time=time,
            runs=self._ids.copy(),
            lower=np.column_stack([p.lower for p in clipped]),
            upper=np.column_stack([p.upper for p in clipped]),
            risk=np.array([p.risk for p in clipped]),
            labels=tuple(p.labels for p in clipped),
            codes=np.stack([p.code_array(size) for p in clipped]),
            objective_met=met,
            derived={
                name: (p.lower, p.upper, p.risk, p.labels, p.code_array(size))
                for name, p in reported.items()
            },
        )

    def _derived_piece(self, time, name, rows, pieces, held, combined, bad) -> _Pieces:
        readings = self._reading_pieces(rows, None, self._objective[name], bad)
        measured = self._combine(time, name, readings, self._objective[name], bad)
        combined[name] = measured
        target = self._target[name]
        columns = [p.lower for p in pieces] + [p.upper for p in pieces]
        columns += [h[0] for h in held] + [h[1] for h in held]
        boxes = np.empty((self._ids.size, len(columns) + len(self._theta)))
        for j, column in enumerate(columns):
            boxes[:, j] = column
        boxes[:, len(columns):] = self._theta
        # one C call for the N boxes, each row the one-run observer's derived call
        lo, hi, failed = self._runner.derived_batch(name, boxes, measured.lower, measured.upper)
        failed |= ~(np.isfinite(lo) & np.isfinite(hi) & (lo <= hi))
        lo = np.maximum(lo, self._domain_lo[target])
        hi = np.minimum(hi, self._domain_hi[target])
        failed |= ~(lo <= hi)
        if failed.any():  # the one-run observer notes "not invertible" there
            bad |= failed
            lo = np.where(failed, self._domain_lo[target], lo)
            hi = np.where(failed, lo, hi)
            lo = np.where(np.isfinite(lo), lo, 0.0)
            hi = np.where(np.isfinite(hi), hi, lo)
        used = [pieces[i] for i in self._read_by[name]]
        extra = [e for j in range(len(held)) for e in held[j][3]]
        extra += self._parameter_events
        supports = [measured.support] + [p.support for p in used] + [e.support for e in extra]
        fresh = [measured.fresh] + [p.fresh for p in used] + [1.0] * len(extra)
        support = measured.support if measured.risk > 0 else _NO_TAGS
        for p in used:
            if p.risk > 0:
                support = support | p.support
        for e in extra:
            support = support | e.support
        labels = tuple(f"{name}[{label}]" for label in measured.labels)
        events = merge_events([measured.events, *[p.events for p in used], extra])
        return _Pieces(
            lo, hi, union_risk(events), joint_risk(fresh, supports), support, labels,
            measured.codes, events,
        )

    def _place(self, placed, piece, objective):
        if piece.leans_on_past:
            return [self._dependent_pair(placed[0], piece, objective), *placed[1:]]
        # The one-run observer names this event by the piece's label; the
        # labels a piece may take over the runs name it as uniquely.
        item = _Pieces(
            piece.lower, piece.upper, piece.fresh, piece.fresh, piece.support, piece.labels,
            piece.codes,
            (Event(("fresh", piece.labels, self._instant), piece.fresh, piece.support),),
        )
        tags = self._current_tags(item.support)
        kept = []
        first = None
        for k, other in enumerate(placed):
            if tags & self._current_tags(other.support):
                item = self._dependent_pair(other, item, objective)
                tags = self._current_tags(item.support)
                first = k if first is None else first
            else:
                kept.append(other)
        if first is None:
            return [*kept, item]
        kept.insert(first, item)
        return kept

    def _dependent_pair(self, base: _Pieces, other: _Pieces, objective: float) -> _Pieces:
        """The observer's ``_dependent_pair`` (eqs. 11, 12) over the runs."""
        support = base.support | other.support
        better = base if base.risk <= other.risk else other
        both = min(1.0, base.risk + other.risk)
        if both <= objective_threshold(objective):
            fresh = min(1.0, base.fresh + other.fresh)
            events = merge_events([base.events, other.events])
            lo = np.maximum(base.lower, other.lower)
            hi = np.minimum(base.upper, other.upper)
            meet = lo <= hi
            size = lo.size
            # run k's label: "(b &dep o)" where they meet, better's label where not
            b_codes, o_codes = base.code_array(size), other.code_array(size)
            better_codes = better.code_array(size)
            joined = [
                f"({bl} &dep {ol})" for bl in base.labels for ol in other.labels
            ]
            labels = tuple(joined) + better.labels
            codes = np.where(
                meet, b_codes * len(other.labels) + o_codes, len(joined) + better_codes
            )
            lo = np.where(meet, lo, better.lower)
            hi = np.where(meet, hi, better.upper)
            return _Pieces(lo, hi, both, fresh, support, labels, codes, events)
        return better


def _union_risk(risks: tuple[float, ...]) -> float:
    """The risk of the union of independent intervals, folded as ``CI.__or__`` does."""
    return reduce(or_risk, risks)
