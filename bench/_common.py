"""What the benchmarks share: one timer and the railway study's log.

Run a bench as ``.venv/bin/python bench/bench_<name>.py``: Python puts the
script's folder first on ``sys.path``, so a bench imports this module and its
siblings (``model_boxes``, ``looseness``, ...) as they are, with no
``sys.path`` edit.

The timer measures each run of a job on two clocks at once: the wall clock
(``time.perf_counter``) and a CPU clock, by default this process's
(:func:`process_cpu`); :func:`thread_cpu` counts only the calling thread (what
runs in this process, without BLAS or dask threads), :func:`cpu_with_children`
adds the finished child processes (compilers, generation in a child). On a
shared machine wall times include waiting for a core: compare CPU times, and
only as ratios against a baseline measured in the same run.
"""

from __future__ import annotations

import resource
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

wall = time.perf_counter
process_cpu = time.process_time
thread_cpu = time.thread_time


def children_cpu() -> float:
    """CPU seconds of this process's waited-for children (compilers, generation)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return children.ru_utime + children.ru_stime


def cpu_with_children() -> float:
    """CPU seconds of this process and its waited-for children."""
    return process_cpu() + children_cpu()


@dataclass(frozen=True)
class Timing:
    """Seconds of each run of a job on the wall clock and on a CPU clock, and
    the last run's result."""

    wall: tuple[float, ...]
    cpu: tuple[float, ...]
    result: Any = None

    @property
    def best(self) -> float:
        """The fastest run's wall seconds."""
        return min(self.wall)

    @property
    def median(self) -> float:
        """The median run's wall seconds."""
        return statistics.median(self.wall)

    @property
    def best_cpu(self) -> float:
        """The fastest run's CPU seconds."""
        return min(self.cpu)

    @property
    def mean_cpu(self) -> float:
        """The runs' mean CPU seconds."""
        return statistics.mean(self.cpu)

    @property
    def median_cpu(self) -> float:
        """The median run's CPU seconds."""
        return statistics.median(self.cpu)


def timed(job: Callable[[], Any], repeat: int = 1,
          cpu: Callable[[], float] = process_cpu) -> Timing:
    """Run ``job()`` ``repeat`` times, timing each run on the wall clock and on ``cpu``."""
    walls, cpus, result = [], [], None
    for _ in range(repeat):
        start_cpu, start = cpu(), wall()
        result = job()
        walls.append(wall() - start)
        cpus.append(cpu() - start_cpu)
    return Timing(tuple(walls), tuple(cpus), result)


def per_call(job: Callable[[], Any], calls: int, repeat: int = 3,
             cpu: Callable[[], float] | None = None) -> float:
    """Seconds per call of ``job()``: the best, over ``repeat`` rounds of ``calls``
    calls, of a round's mean; wall seconds, or on ``cpu`` when given."""

    def many() -> None:
        for _ in range(calls):
            job()

    timing = timed(many, repeat, cpu or process_cpu)
    return (timing.best if cpu is None else timing.best_cpu) / calls


class Stopwatch:
    """Totals, by name, the seconds spent in the callables it wraps (on ``clock``).

    ``obj.method = stopwatch.wrap("name", obj.method)`` times every later call.
    """

    def __init__(self, clock: Callable[[], float] = wall) -> None:
        self.clock = clock
        self.total: defaultdict[str, float] = defaultdict(float)
        self.calls: defaultdict[str, int] = defaultdict(int)

    def wrap(self, name: str, method: Callable[..., Any]) -> Callable[..., Any]:
        """``method``, its calls' time added to ``total[name]``, counted in ``calls[name]``."""

        def timed_call(*args: Any, **kwargs: Any) -> Any:
            start = self.clock()
            try:
                return method(*args, **kwargs)
            finally:
                self.total[name] += self.clock() - start
                self.calls[name] += 1

        return timed_call

    def reset(self) -> None:
        """Forget every total and count."""
        self.total.clear()
        self.calls.clear()


@dataclass(frozen=True)
class RailwayLog:
    """The railway study's log and what its observer is built from.

    The study's truth (``cdci_gen.studies.railway``: the train on the default
    track, 600 s, one instant a second) and one seed's readings of its five
    sensors (an Fj row every second), with the model file's scenario and the
    predictor ``cdci-gen observe`` would use.
    """

    namespace: dict[str, Any]  # the model file's (model, scenario, ...)
    predictor: Any
    truth: Any  # cdci_gen.studies.railway.simulate.Truth
    tables: dict[str, Any]  # {"r": the track's slope Table}
    rows: list[tuple[float, str, float, float, float]]  # (time, channel, lower, upper, risk)
    readings: list[Any]  # the rows as cdci_gen.observer.Reading

    @property
    def scenario(self) -> Any:
        return self.namespace["scenario"]

    def observer(self, scenario: Any = None) -> Any:
        """A fresh :class:`~cdci_gen.observer.Observer` of the log's predictor and
        tables, on ``scenario`` (default: the model file's)."""
        from cdci_gen.observer import Observer

        return Observer(self.predictor, scenario or self.scenario, tables=self.tables)


@cache
def railway_log(seed: int = 0) -> RailwayLog:
    """The railway study's 600-s log of ``seed`` (built once per process)."""
    from pathlib import Path

    from cdci_gen import load_predictor
    from cdci_gen.emit.locate import find_predictor
    from cdci_gen.model import load_model_file
    from cdci_gen.observer import Reading
    from cdci_gen.runtime.tables import Table
    from cdci_gen.studies.railway.simulate import draw_readings, log_rows, simulate_truth
    from cdci_gen.studies.railway.study import MODEL_FILE
    from cdci_gen.studies.railway.track import default_track

    namespace = load_model_file(MODEL_FILE)
    predictor = load_predictor(find_predictor(Path(MODEL_FILE), namespace["model"]))
    truth = simulate_truth(default_track())
    rows = log_rows(truth, draw_readings(truth, seed))
    return RailwayLog(
        namespace=namespace,
        predictor=predictor,
        truth=truth,
        tables={"r": Table(*truth.track.table(), name="r")},
        rows=rows,
        readings=[Reading(*row) for row in rows],
    )
