"""The continuous-discrete confidence interval observer: prediction and correction.

Between readings the generated predictor integrates Müller's bound dynamics
(paper eqs. 13-19) with each input held as the log says; at a time where
readings arrive, every measured state is corrected by the correction search
over its prediction and its readings (section 3.2), derived measurements
first combined at their own objective and turned into an interval of their
target state by the model's inverse map (the railway's eqs. 30-32).

The steps are the engine's (:mod:`cdci_gen.observer.engine`) over Python
floats. Two ways to drive it give identical results, because they are one
code path:

- streaming, for on-board use: :meth:`Observer.push` one reading at a time
  (it returns the estimate of the previous instant once a later reading
  shows that instant complete) and :meth:`Observer.flush` at the end;
- batch: :meth:`Observer.run` over a whole log.

The confidence bookkeeping is in :mod:`cdci_gen.observer.bookkeeping` and
stated in docs/observer.md. A result condition (bounds that diverge, an empty
intersection under the ``"intersection"`` rule, a bound that cannot be
evaluated) stops the estimate and is reported as :class:`Condition`, never as
NaN or infinite bounds. A divergence of one run whose every state a
sensor reads (or whose domain bounds) is recovered from instead: the box
restarts from the readings of the first instant that reads every such state
(:attr:`Observer.restarts`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cdci_gen.algebra import CI
from cdci_gen.algebra.wrapped import nearest_representative
from cdci_gen.errors import InputFileError
from cdci_gen.logs import Reading, check_reading
from cdci_gen.observer.engine import (
    PREDICTION,
    Condition,
    Corrected,
    Engine,
    Layout,
    ScalarBounds,
)
from cdci_gen.scenario import Scenario

__all__ = [
    "PREDICTION",
    "Condition",
    "Estimate",
    "Observer",
    "ObserverResult",
    "nearest_representative",
]


@dataclass(frozen=True)
class Estimate:
    """The corrected state at one time where readings arrived.

    Attributes
    ----------
    time : float
        Seconds.
    lower, upper : ndarray, shape (n,)
        The interval of each state, in model order (finite).
    risk : ndarray, shape (n,)
        Each state's risk: the probability that the true state lies outside
        its interval is at most this (marginal, per component).
    expression : tuple of str
        How each interval was obtained, e.g. ``"(pred | gps)"``.
    objective_met : tuple of bool or None
        Whether each state's risk reaches its objective (None: no objective).
    derived : mapping of str to CI
        Each derived quantity read at this time (e.g. the railway's
        ``"acceleration"``, in its own unit): its readings combined at its
        own objective under the scenario's correction rule, before the
        inversion into its target state; its risk is the combination's (a
        combination whose risk bound reached 1 guarantees nothing and is
        left out).
    derived_expression : mapping of str to str
        How each of ``derived`` was obtained, e.g. ``"((acc2 & acc3) | acc1)"``.
    outside : mapping of str to str
        Each state read at this time wholly outside its domain and certain
        bounds, and the reading (its estimate claims nothing here: risk 1).
    """

    time: float
    lower: np.ndarray
    upper: np.ndarray
    risk: np.ndarray
    expression: tuple[str, ...]
    objective_met: tuple[bool | None, ...]
    derived: Mapping[str, CI] = field(default_factory=dict)
    derived_expression: Mapping[str, str] = field(default_factory=dict)
    outside: Mapping[str, str] = field(default_factory=dict)

    @property
    def confidence(self) -> np.ndarray:
        """``1 - risk`` (rounds to 1 below 1e-16: use `risk`)."""
        return 1.0 - self.risk


@dataclass
class ObserverResult:
    """The estimates of a run, one row per time where readings arrived.

    Attributes
    ----------
    states : tuple of str
        State names, the column order of the arrays.
    times : ndarray, shape (K,)
    lower, upper, risk : ndarray, shape (K, n)
    expressions : list of tuple of str, length K
    objective_met : list of tuple of (bool or None), length K
    condition : Condition or None
        Why the estimate stopped early, if it did.
    derived : list of mapping of str to CI, length K
        :attr:`Estimate.derived` of each row (empty where none was read).
    derived_expressions : list of mapping of str to str, length K
        :attr:`Estimate.derived_expression` of each row.
    restarts : list of (Condition, float)
        Each divergence the run recovered from: the ``"diverged"``
        condition and the time it restarted at, from that instant's
        readings alone (:attr:`Observer.restarts`).
    """

    states: tuple[str, ...]
    times: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    risk: np.ndarray
    expressions: list[tuple[str, ...]] = field(default_factory=list)
    objective_met: list[tuple[bool | None, ...]] = field(default_factory=list)
    condition: Condition | None = None
    derived: list[Mapping[str, CI]] = field(default_factory=list)
    derived_expressions: list[Mapping[str, str]] = field(default_factory=list)
    restarts: list[tuple[Condition, float]] = field(default_factory=list)

    @classmethod
    def collect(
        cls,
        states: Sequence[str],
        estimates: Sequence[Estimate],
        condition: Condition | None,
        restarts: Sequence[tuple[Condition, float]] = (),
    ) -> ObserverResult:
        """Stack estimates into arrays."""
        n = len(states)
        return cls(
            states=tuple(states),
            times=np.array([e.time for e in estimates], dtype=float),
            lower=np.array([e.lower for e in estimates], dtype=float).reshape(-1, n),
            upper=np.array([e.upper for e in estimates], dtype=float).reshape(-1, n),
            risk=np.array([e.risk for e in estimates], dtype=float).reshape(-1, n),
            expressions=[e.expression for e in estimates],
            objective_met=[e.objective_met for e in estimates],
            condition=condition,
            derived=[e.derived for e in estimates],
            derived_expressions=[e.derived_expression for e in estimates],
            restarts=list(restarts),
        )

    def derived_interval(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The combined interval of a derived quantity at every row.

        Returns
        -------
        lower, upper, risk : ndarray, shape (K,)
            In the quantity's unit; NaN at rows where it was not read.
        """
        rows = [d.get(name) for d in self.derived]
        lower = np.array([math.nan if ci is None else ci.lower for ci in rows])
        upper = np.array([math.nan if ci is None else ci.upper for ci in rows])
        risk = np.array([math.nan if ci is None else ci.risk for ci in rows])
        return lower, upper, risk

    @property
    def confidence(self) -> np.ndarray:
        """``1 - risk``, shape (K, n) (rounds to 1 below 1e-16: use `risk`)."""
        return 1.0 - self.risk

    def rows(self) -> list[tuple[float, str, float, float, float, str, bool | None]]:
        """Rows for :func:`cdci_gen.logs.write_estimates`, time-major."""
        out = []
        for k, time in enumerate(self.times):
            for i, state in enumerate(self.states):
                out.append(
                    (
                        float(time),
                        state,
                        float(self.lower[k, i]),
                        float(self.upper[k, i]),
                        float(self.risk[k, i]),
                        self.expressions[k][i],
                        self.objective_met[k][i],
                    )
                )
        return out


class Observer:
    """A confidence interval observer for one generated predictor and scenario.

    Parameters
    ----------
    predictor : cdci_gen.runtime.predictor.Predictor
        From ``cdci_gen.load_predictor``; its names must match the scenario's.
    scenario : Scenario
        Sensors, inputs, priors, objectives and the correction rule.
    tables : mapping name -> Table or (breakpoints, values), optional
        Data of the model's tables (prepared ``Table`` objects are used as
        they are, so preprocessing happens once). They are read when the
        observer is built: arrays changed in place afterwards may not be seen
        (build a new observer for new table data).
    source : str, optional
        The log's file name, for error messages.
    layout : Layout, optional
        A layout already built for this predictor, scenario and tables
        (many runs share one: validation and set-up happen once).

    Notes
    -----
    The initial box holds at the time of the first reading. Every input must
    have a row at or before the first time it is needed. Readings must come
    in non-decreasing time; readings with equal times form one instant.
    """

    def __init__(
        self,
        predictor: Any,
        scenario: Scenario,
        *,
        tables: Mapping[str, Any] | None = None,
        source: str = "<stream>",
        layout: Layout | None = None,
    ) -> None:
        self.layout = layout if layout is not None else Layout(predictor, scenario, tables)
        self.predictor = predictor
        self.scenario = scenario
        self.source = source
        self.states = self.layout.states
        self.engine = Engine(self.layout, ScalarBounds(), source)
        """The steps it runs (over floats), with their state: pieces, inputs, horizons."""
        self._pending: list[Reading] = []
        self._pending_time: float | None = None
        self._channels = self.layout.channels

    @property
    def condition(self) -> Condition | None:
        """The condition that stopped the estimate, if any: a divergence not (yet)
        recovered from is one."""
        engine = self.engine
        return engine.condition if engine.condition is not None else engine.lost

    @property
    def restarts(self) -> list[tuple[Condition, float]]:
        """Each divergence recovered from so far: the ``"diverged"`` condition and
        the time of the instant the box restarted at, from its readings alone
        (docs/observer.md, "Faults"); the instants in between have no estimate."""
        return list(self.engine.restarts)

    @property
    def channels(self) -> tuple[str, ...]:
        """Every channel a reading may name: the sensors, then the inputs."""
        return tuple(self.layout.channels)

    def push(self, reading: Reading) -> Estimate | None:
        """Take one reading; return the previous instant's estimate once it is complete.

        Parameters
        ----------
        reading : Reading
            ``(time, channel, lower, upper, risk[, line])``: a sensor reading
            or an input row (which holds the input from its time on).

        Returns
        -------
        Estimate or None
            The estimate at the previous reading time when this reading is
            later and that instant held a sensor reading; else None.

        Raises
        ------
        InputFileError
            An unknown channel, a time or bound that is not finite, lower >
            upper, a risk outside [0, 1), a time before the previous
            reading's, or an input needed before its first row (the checks
            of :func:`~cdci_gen.logs.read_measurements`).
        """
        check_reading(reading, self.source)
        if reading.channel not in self._channels:
            raise self._error(reading, f"unknown channel {reading.channel!r}", "channel")
        pending, time = self._pending_time, reading.time
        estimate = None
        if pending is not None:
            if time < pending:
                raise self._error(reading, f"time {time!r} is before {pending!r}", "time")
            if time > pending:
                estimate = self.flush()
        self._pending_time = time
        self._pending.append(reading)
        return estimate

    def _error(self, reading: Reading, message: str, field: str) -> InputFileError:
        return InputFileError(self.source, message, line=reading.line or None, field=field)

    def flush(self) -> Estimate | None:
        """Process the readings of the pending instant; its estimate, if it had a sensor."""
        if not self._pending:
            return None
        readings, self._pending = self._pending, []
        if self.engine.condition is not None:
            return None
        time = readings[0].time
        corrected = self.engine.instant_update(time, readings)
        return None if corrected is None else self._estimate(time, corrected)

    def estimates(self, readings: Iterable[Reading]) -> Iterator[Estimate]:
        """Streaming API: each estimate as soon as its instant is complete.

        The readings go through :meth:`push` one at a time and :meth:`flush`
        at the end, so neither the log nor the estimates are held whole
        (:func:`cdci_gen.logs.estimate_rows` turns them into estimates.csv
        rows as they come). After a result condition the remaining readings
        are still pushed, so that every row is checked as
        :func:`~cdci_gen.logs.read_measurements` would; :attr:`condition`
        says afterwards whether one stopped the estimate.
        """
        for reading in readings:
            estimate = self.push(reading)
            if estimate is not None:
                yield estimate
        estimate = self.flush()
        if estimate is not None:
            yield estimate

    def run(self, readings: Iterable[Reading]) -> ObserverResult:
        """Batch API: :meth:`estimates` of the whole log, collected.

        Parameters
        ----------
        readings : iterable of Reading
            A :class:`~cdci_gen.logs.MeasurementLog` or any readings in time order.

        Returns
        -------
        ObserverResult
            The estimates of this run, and the condition that stopped it, if any.
        """
        estimates = list(self.estimates(readings))
        return ObserverResult.collect(self.states, estimates, self.condition, self.restarts)

    def _estimate(self, time: float, corrected: Corrected) -> Estimate:
        lower, upper, risk, label, met = corrected.reported(self.layout)
        reported = corrected.derived
        return Estimate(
            time=time,
            lower=np.array(lower),
            upper=np.array(upper),
            risk=np.array(risk),
            expression=tuple(label),
            objective_met=tuple(met),
            derived={
                name: CI.from_risk(p.lower, p.upper, p.risk) for name, p in reported.items()
            },
            derived_expression={name: piece.label for name, piece in reported.items()},
            outside={self.states[i]: note for i, note in corrected.outside.items()},
        )
