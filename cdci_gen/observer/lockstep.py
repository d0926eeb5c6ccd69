"""Many runs of one scenario through the observer at once, in lockstep.

Under the selection-aware rule every reported risk, support and candidate
plan of the observer depends on the stated risks of the log's rows only,
never on their bounds (docs/observer.md, rule 5). So ``N`` logs that share
their times, channels and risks, and differ only in their bounds (runs of a
Monte Carlo), go through one and the same sequence of decisions: the
lockstep observer is the observer's engine (:mod:`cdci_gen.observer.engine`)
over arrays of ``N`` bounds (:class:`~cdci_gen.observer.engine.ArrayBounds`):
each decision is taken once per step and applied to every run, the
prediction as ``N`` boxes propagated in one call, the correction search as
array ``max``/``min`` over the runs for every candidate of the plan, then
the choice among the plan's members per run.

Its results are the one-run :class:`~cdci_gen.observer.Observer`'s bit for
bit (``tests/test_lockstep.py``). Where a run's *data* would change a
decision — a reading wholly outside the state domain or a wrapped reading
without a usable copy is dropped, a derived reading is not invertible, every
member of a plan is empty, the paper's rule reports the chosen member's own
risk, the bounds diverge or cannot be evaluated, an intersection is empty —
that run leaves the lockstep at that instant (:attr:`LockstepResult.detached`
records when and why) and is to be rerun on its own by the one-run
observer, which reports its estimate and condition exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cdci_gen.errors import InputFileError
from cdci_gen.logs import Reading
from cdci_gen.observer.engine import ArrayBounds, Corrected, Engine, Layout
from cdci_gen.scenario import Scenario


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


class LockstepObserver:
    """The observer over ``N`` runs at once.

    ``predictor``, ``scenario``, ``tables`` and ``layout`` are those of
    :class:`~cdci_gen.observer.Observer` (one layout may serve both).
    """

    def __init__(
        self,
        predictor: Any,
        scenario: Scenario,
        *,
        tables: Mapping[str, Any] | None = None,
        layout: Layout | None = None,
    ) -> None:
        self.layout = layout if layout is not None else Layout(predictor, scenario, tables)
        self.predictor = predictor
        self.scenario = scenario
        self.states = self.layout.states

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
        ops = ArrayBounds(log.runs)
        engine = Engine(self.layout, ops, "<lockstep>")
        result = LockstepResult(self.states, log.runs, detached=ops.detached)
        times = [float(t) for t in log.times]
        for k in range(1, len(times)):
            if times[k] < times[k - 1]:
                raise InputFileError("<lockstep>", f"time {times[k]!r} is before {times[k - 1]!r}")
        channels = self.layout.channels
        for channel in dict.fromkeys(log.channels):
            if channel not in channels:
                raise InputFileError("<lockstep>", f"unknown channel {channel!r}", field="channel")
        start = 0
        while start < len(times) and ops.ids.size:
            stop = start
            while stop < len(times) and times[stop] == times[start]:
                stop += 1
            time = times[start]
            rows = [
                Reading(time, log.channels[r], log.lower[r], log.upper[r], float(log.risks[r]))
                for r in range(start, stop)
            ]
            corrected = engine.instant_update(time, rows)
            if corrected is not None:
                instant = self._instant(time, ops.ids, corrected)
                if keep:
                    result.instants.append(instant)
                if on_instant is not None:
                    on_instant(instant)
            start = stop
        return result

    def _instant(self, time: float, ids: np.ndarray, corrected: Corrected) -> LockstepInstant:
        size = ids.size
        lower, upper, risk, labels, met = corrected.reported(self.layout)
        return LockstepInstant(
            time=time,
            runs=ids.copy(),
            lower=np.column_stack(lower),
            upper=np.column_stack(upper),
            risk=np.array(risk),
            labels=tuple(label.names for label in labels),
            codes=np.stack([label.code_array(size) for label in labels]),
            objective_met=tuple(met),
            derived={
                name: (p.lower, p.upper, p.risk, p.label.names, p.label.code_array(size))
                for name, p in corrected.derived.items()
            },
        )
