"""What the studies share: scored estimates, the process pool, Monte Carlo statistics, JSON.

Each study (``railway``, ``vessel``) runs the same four methods on the same
interval log and scores them the same way: an :class:`Estimate` per method
and run (misses of the truth and mean widths per quantity), runs spread over
a :class:`Runner` of worker processes, Monte Carlo :class:`Batch` es of noise
seeds summarised by :func:`miss_statistics`, and a JSON summary
(:func:`write_summary`).
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from cdci_gen.errors import ScenarioError

METHODS = ("cio-aware", "cio-paper", "ekf", "guaranteed")
"""Every method of a study, in table order."""

METHOD_LABELS = {
    "cio-memory": "CIO + finite memory",
    "cio-aware": "CIO (aware)",
    "cio-paper": "CIO (paper rule)",
    "cio-horizon": "CIO + horizon",
    "ekf": "EKF",
    "guaranteed": "guaranteed",
}
"""How each method is named in tables and figures."""


class Truth(Protocol):
    """What scoring needs of a study's truth: its instants and each quantity there."""

    times: np.ndarray

    def quantity(self, name: str) -> np.ndarray: ...


@dataclass(frozen=True)
class Failure:
    """Where a method stopped: the guaranteed observer's first empty intersection."""

    time: float
    state: str
    detail: str = ""


@dataclass(frozen=True)
class Estimate:
    """One method's intervals over one run.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    times : numpy.ndarray, shape (k,)
        Instants with an estimate (s); a failed run stops before its failure.
    lower, upper : dict of str to numpy.ndarray, shape (k,)
        Interval of each scored quantity at ``times``, in scoring order.
    failure : Failure or None
        Why the run stopped early, if it did.
    periods : dict of str to float
        Quantities that are angles, with their period (the vessel's heading,
        2 pi): such an interval holds a value when one of its copies shifted
        by a whole number of periods does (docs/observer.md, "Angles").
    risk : dict of str to numpy.ndarray, shape (k,), or None
        The observer's reported risk of each state at ``times`` (None: not
        reported, the EKF).
    """

    method: str
    times: np.ndarray
    lower: Mapping[str, np.ndarray]
    upper: Mapping[str, np.ndarray]
    failure: Failure | None = None
    periods: Mapping[str, float] = field(default_factory=dict)
    risk: Mapping[str, np.ndarray] | None = field(default=None, compare=False)

    @property
    def label(self) -> str:
        """The method's display name."""
        return METHOD_LABELS.get(self.method, self.method)

    def restricted(self, keep: np.ndarray) -> Estimate:
        """The same estimate at the instants where ``keep`` (shape (k,)) is true."""
        return Estimate(
            self.method,
            self.times[keep],
            {q: v[keep] for q, v in self.lower.items()},
            {q: v[keep] for q, v in self.upper.items()},
            self.failure,
            self.periods,
            None if self.risk is None else {q: v[keep] for q, v in self.risk.items()},
        )

    def truth_at(self, truth: Truth, quantity: str) -> np.ndarray:
        """The true value of ``quantity`` at each instant, shape (k,)."""
        return truth.quantity(quantity)[np.searchsorted(truth.times, self.times)]

    def holds(self, truth: Truth, quantity: str) -> np.ndarray:
        """Boolean (k,): the interval holds the true value at each instant."""
        value = self.truth_at(truth, quantity)
        lower, upper = self.lower[quantity], self.upper[quantity]
        period = self.periods.get(quantity)
        if period is None:
            return (lower <= value) & (value <= upper)
        # the copy of the true angle at or above the lower bound lies below the upper
        # (a NaN bound, a method that did not estimate, never holds)
        above = lower + np.mod(value - lower, period)
        return (upper - lower >= period) | (above <= upper)

    def misses(self, truth: Truth) -> dict[str, int]:
        """Number of instants whose interval misses the truth, per quantity."""
        return {q: int(np.count_nonzero(~self.holds(truth, q))) for q in self.lower}

    def mean_width(self) -> dict[str, float]:
        """Mean interval width per quantity over the instants estimated."""
        return {
            q: float(np.mean(self.upper[q] - self.lower[q])) if self.times.size else math.nan
            for q in self.lower
        }


@dataclass(frozen=True)
class Batch:
    """Runs of one method on several noise seeds, done together (Monte Carlo)."""

    method: str
    seeds: tuple[int, ...]


class Study(Protocol):
    """What a :class:`Runner` runs: tasks and Monte Carlo batches."""

    def estimate(self, task: Any) -> Estimate: ...

    def batch_misses(self, batch: Batch) -> list[dict[str, int]]: ...


_WORKER_STUDY: Study | None = None
"""The study a worker process runs tasks on (inherited on fork, else rebuilt)."""


def _worker_init(factory: Callable[..., Study], arguments: tuple) -> None:
    global _WORKER_STUDY
    if _WORKER_STUDY is None:
        _WORKER_STUDY = factory(*arguments)


def _worker_estimate(task: Any) -> Estimate:
    assert _WORKER_STUDY is not None
    return _WORKER_STUDY.estimate(task)


def _worker_misses(batch: Batch) -> tuple[Batch, list[dict[str, int]]]:
    assert _WORKER_STUDY is not None
    return batch, _WORKER_STUDY.batch_misses(batch)


class Runner:
    """Runs study tasks in this process (``jobs=1``) or in a pool of processes.

    Use as a context manager. Workers inherit the study when the ``fork``
    start method exists (Linux) and rebuild it otherwise, as
    ``factory(*arguments)``; results never depend on ``jobs`` or on the
    order in which workers finish.

    Parameters
    ----------
    study : Study
        Has ``estimate(task)`` and ``batch_misses(batch)``.
    jobs : int
        Worker processes.
    factory, arguments : callable and tuple
        How a worker without fork rebuilds the study (picklable).
    """

    def __init__(
        self, study: Study, jobs: int, factory: Callable[..., Study], arguments: tuple
    ) -> None:
        self.study = study
        self.jobs = max(1, int(jobs))
        self._rebuild = (factory, arguments)
        self._pool = None

    def __enter__(self) -> Runner:
        global _WORKER_STUDY
        if self.jobs > 1:
            _WORKER_STUDY = self.study
            fork = "fork" in multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if fork else None)
            self._pool = context.Pool(self.jobs, initializer=_worker_init, initargs=self._rebuild)
        return self

    def __exit__(self, *exc_info) -> None:
        global _WORKER_STUDY
        if self._pool is not None:
            if exc_info[0] is not None:
                self._pool.terminate()
            else:
                self._pool.close()
            self._pool.join()
            self._pool = None
        _WORKER_STUDY = None

    def estimates(self, tasks: Sequence[Any]) -> list[Estimate]:
        """Each task's estimate, in the order of ``tasks``."""
        if self._pool is None:
            return [self.study.estimate(task) for task in tasks]
        return self._pool.map(_worker_estimate, tasks, chunksize=1)

    def map(self, function: Callable, items: Sequence) -> list:
        """``function`` (a module-level function) over ``items``, in the pool if there is one."""
        if self._pool is None:
            return [function(item) for item in items]
        return self._pool.map(function, items, chunksize=1)

    def misses(
        self, batches: Sequence[Batch], progress: Callable[[int, int], None] | None = None
    ) -> dict[tuple[str, int], dict[str, int]]:
        """The miss counts per quantity of each (method, seed) of the batches.

        ``progress(runs done, runs in all)`` is called as batches finish.
        """
        results: dict[tuple[str, int], dict[str, int]] = {}
        total = sum(len(batch.seeds) for batch in batches)
        if self._pool is None:
            done = ((batch, self.study.batch_misses(batch)) for batch in batches)
        else:
            done = self._pool.imap_unordered(_worker_misses, batches, chunksize=1)
        finished = 0
        for batch, counts in done:
            results.update(
                ((batch.method, seed), c) for seed, c in zip(batch.seeds, counts, strict=True)
            )
            finished += len(batch.seeds)
            if progress is not None:
                progress(finished, total)
        return results


def interleaved_batches(
    seeds: Mapping[str, Sequence[int]], batch_size: Mapping[str, int]
) -> list[Batch]:
    """Each method's seeds cut into batches (``batch_size[method]``, default 1), round-robin.

    Round-robin over methods, so a progress bar moves evenly and no method
    waits at the end.
    """
    by_method = []
    for method, values in seeds.items():
        size = batch_size.get(method, 1)
        values = list(values)
        by_method.append(
            [Batch(method, tuple(values[k : k + size])) for k in range(0, len(values), size)]
        )
    order = []
    for k in range(max((len(group) for group in by_method), default=0)):
        order += [group[k] for group in by_method if k < len(group)]
    return order


def miss_statistics(counts: Sequence[int]) -> dict[str, float]:
    """Mean, 95th percentile and maximum of a list of miss counts."""
    values = np.asarray(counts, dtype=float)
    return {
        "mean": float(values.mean()),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


def write_summary(path: str | Path, data: Mapping) -> Path:
    """Write the summary as JSON (sorted keys, NaN refused)."""
    target = Path(path)
    target.write_text(json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
    return target


class TickedTruth:
    """A simulated truth sampled on a fixed tick, as the car and vessel studies keep it.

    A subclass (a frozen dataclass) has ``times`` (0, tick, 2 tick, ... in s)
    and ``states`` (one row per tick, one column per name of its
    ``STATE_NAMES``), and sets the class attributes ``STATE_NAMES`` and
    ``TICK`` (s).
    """

    STATE_NAMES: ClassVar[tuple[str, ...]]
    TICK: ClassVar[float]
    times: np.ndarray
    states: np.ndarray

    def quantity(self, name: str) -> np.ndarray:
        """The true values of one state at ``times``."""
        if name not in self.STATE_NAMES:
            raise ScenarioError(f"truth has no quantity '{name}'")
        return self.states[:, self.STATE_NAMES.index(name)]

    def at(self, times: np.ndarray) -> np.ndarray:
        """Rows of ``states`` at the given ticks, shape (k, number of states)."""
        index = np.rint(np.asarray(times) / self.TICK).astype(int)
        if np.any(np.abs(index * self.TICK - times) > 1e-9) or np.any(index >= self.times.size):
            raise ScenarioError("truth: a time that is not a sensor tick")
        return self.states[index]


@dataclass(frozen=True)
class Readings:
    """The sensor readings of one simulated run, as intervals.

    Attributes
    ----------
    times, lower, upper : dict of str to numpy.ndarray
        Per channel: its reading instants (s) and interval bounds (an angle's
        window centred on its reading's representative in (-pi, pi]).
    risk : float
        Claimed risk of every interval.
    seed : int
        Seed of the reading errors.
    """

    times: dict[str, np.ndarray]
    lower: dict[str, np.ndarray]
    upper: dict[str, np.ndarray]
    risk: float
    seed: int


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """The representative of an angle in (-pi, pi] (rad); a float for a float."""
    wrapped = np.remainder(np.asarray(angle, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    wrapped = np.where(wrapped <= -math.pi, wrapped + 2.0 * math.pi, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def time_ordered(
    rows: Iterable[tuple[float, int, str, float, float, float]],
) -> list[tuple[float, str, float, float, float]]:
    """Log rows ``(time, order, channel, lower, upper, risk)`` sorted by time, then
    ``order`` (the rank of the channel at a shared time), returned without it."""
    ordered = sorted(rows, key=lambda row: (row[0], row[1]))
    return [(t, channel, lo, hi, risk) for t, _, channel, lo, hi, risk in ordered]


def write_log_rows(
    path: str | Path, rows: Iterable[tuple[float, str, float, float, float]]
) -> Path:
    """Write a measurement log (docs/reference.md §6: ``time,channel,lower,upper,confidence``).

    ``rows`` are ``(time, channel, lower, upper, risk)``; numbers are written
    with ``repr`` (the confidence as ``1 - risk``), so the file holds exactly
    the simulated intervals. Returns the path written.
    """
    target = Path(path)
    with target.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", "channel", "lower", "upper", "confidence"])
        for t, channel, lo, hi, risk in rows:
            writer.writerow([repr(t), channel, repr(lo), repr(hi), repr(1.0 - risk)])
    return target


def text_table(header: list[str], rows: list[list[str]]) -> str:
    """A plain-text table: columns padded to their widest cell, a rule under the header."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
