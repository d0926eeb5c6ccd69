"""A coverage campaign: many runs of one scenario, tallied, on one machine or a cluster.

The runs are cut into chunks of consecutive run indices; each chunk draws its
runs' sensor errors (run ``i`` from ``numpy.random.default_rng([seed, i])``,
so a run's data do not depend on how the campaign is cut), runs them through
the observer and returns a small :class:`~cdci_gen.coverage.statistics.Tally`.
The chunks' tallies are summed in chunk order, so every executor and every
number of workers gives the same report.

Under the selection-aware (and the intersection) rule a chunk runs in
lockstep (:class:`~cdci_gen.observer.lockstep.LockstepObserver`), one
lockstep per group of its runs whose logs have the same rows (all of them,
unless a sensor with ``reads_while`` is silent in some runs), a group of one
run by the one-run observer; the runs that leave a lockstep at one instant
are rerun in a lockstep of their own (alone when one, or when every run left)
and tallied from the instant they left. The paper's rule reports
risks that depend on the data, so its runs go one at a time.

Executors: ``"local"`` (this process, or ``jobs`` worker processes) and
``"dask"`` (Dask distributed: a ``LocalCluster`` of ``jobs`` workers, or the
scheduler at ``scheduler``; ``pip install "cdci-gen[distributed]"``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np

from cdci_gen.coverage.setup import CoverageSetup, Sample, SimulatedSetup, build_setup, misses
from cdci_gen.coverage.statistics import SIGNIFICANCE, Tally, Verdict, verdicts
from cdci_gen.errors import ScenarioError
from cdci_gen.observer.lockstep import LockstepLog

EXECUTORS = ("local", "dask")
"""Where a campaign's chunks run."""

LOCKSTEP_CHUNK = 1000
"""Runs per chunk in lockstep (peak memory about 0.11 MB a run for the railway's 600 s).

The lockstep's bookkeeping costs the same per instant whatever the runs, so
bigger chunks amortize it: 19.6 ms of CPU a 600-s railway run in chunks of
500, 16.0 ms in chunks of 1000 (same process, load 5)."""

LOOP_CHUNK = 50
"""Runs per chunk run one at a time (the paper's rule)."""


@dataclass(frozen=True)
class Campaign:
    """What to run: picklable, sent as it is to every worker.

    Attributes
    ----------
    model : str
        A model file path or a built-in model's name.
    runs : int
    law : str
    risk : float
        Per-reading risk.
    duration : float
        Seconds per run.
    correction : str
        ``"aware"``, ``"paper"`` or ``"intersection"``.
    narrow : float
        Reported windows as this fraction of the calibrated ones (1: calibrated).
    seed : int
    lockstep : bool
        Run the chunks in lockstep (False: one run at a time).
    chunk : int or None
        Runs per chunk (default :data:`LOCKSTEP_CHUNK` or :data:`LOOP_CHUNK`).
    objectives : tuple of (str, float)
        Objectives (confidences) replacing the scaled ones of the quantities
        they name.
    tables : tuple of (str, str)
        Table name and CSV file (header ``x,y``) of each table of the model,
        for the truth simulator and the observer (the railway without them
        runs on its hand-made scenario).
    validated : bool
        The observer predicts with the validated mode.
    """

    model: str
    runs: int
    law: str = "uniform"
    risk: float = 1e-2
    duration: float = 600.0
    correction: str = "aware"
    narrow: float = 1.0
    seed: int = 0
    lockstep: bool = True
    chunk: int | None = None
    objectives: tuple[tuple[str, float], ...] = ()
    tables: tuple[tuple[str, str], ...] = ()
    validated: bool = False

    def chunks(self, jobs: int = 1) -> list[range]:
        """The run indices of each chunk, in order.

        Without :attr:`chunk`, at most :data:`LOCKSTEP_CHUNK` (or
        :data:`LOOP_CHUNK`) runs, and at most ``runs / jobs`` so that
        ``jobs`` workers all get work.
        """
        size = self.chunk or min(
            LOCKSTEP_CHUNK if self.lockstep else LOOP_CHUNK, -(-self.runs // max(1, jobs))
        )
        return [range(a, min(a + size, self.runs)) for a in range(0, self.runs, size)]

    def setup(self) -> CoverageSetup | SimulatedSetup:
        """The campaign's fixed parts, built once per thread.

        Per thread, not per process: a compiled predictor shares its call
        buffers between calls, so threads (a Dask worker's) must not share one.
        """
        return _setup(
            self.model, self.risk, self.law, self.duration, self.correction, self.narrow,
            tuple(self.objectives), tuple(self.tables), self.validated, threading.get_ident(),
        )


@lru_cache(maxsize=8)
def _setup(
    model, risk, law, duration, correction, narrow, objectives, tables, validated, thread
) -> CoverageSetup | SimulatedSetup:
    from cdci_gen.logs import read_table_arrays

    return build_setup(
        model, risk=risk, law=law, duration=duration, correction=correction, narrow=narrow,
        objectives=dict(objectives),
        tables={name: read_table_arrays(file) for name, file in tables} or None,
        validated=validated,
    )


PROGRESS_STEPS = 20
"""Within a chunk run in the calling process, progress is reported this many times."""

LOCKSTEP_FROM = 5
"""A group of fewer runs, not the whole chunk, goes through the one-run
observer, run by run (the same estimates; a chunk of a few runs keeps its
lockstep and its progress): a lockstep's per-instant bookkeeping costs about what three
or four car runs alone do (the car's groups of runs whose course starts at
their own time, ``run_chunk`` car 500 runs of 10 s, load about 12: a
lockstep of 2 runs 107 ms of CPU per run-second, of 3 84-94, of 4 77, of 5
63; one run alone 56-70)."""


def run_chunk(
    campaign: Campaign, runs: range, advance: Callable[[float], None] | None = None
) -> Tally:
    """Run and tally the runs of one chunk.

    ``advance``, if given, is called with the runs done so far in the chunk,
    fractional in lockstep (the runs times the share of their instants
    done), about :data:`PROGRESS_STEPS` times.
    """
    setup = campaign.setup()
    sample = setup.sample(campaign.seed, runs)
    tally = Tally(runs=len(runs))
    if not campaign.lockstep:
        for column, run in enumerate(runs):
            _tally_result(tally, setup, sample, column, run, _run_alone(setup, sample, column),
                          -math.inf)
            if advance is not None:
                advance(column + 1.0)
        return tally
    index = {t: k for k, t in enumerate(setup.times.tolist())}
    states = setup.predictor.states
    periods = setup.periods
    every = max(1, len(index) // PROGRESS_STEPS)
    done = 0
    detached: list[tuple[int, float]] = []
    alone: list[tuple[int, float]] = []
    # runs whose logs have the same rows; then the runs that left a lockstep at
    # one instant, in a lockstep of their own from the start (their estimates
    # tallied from that instant on: before, the lockstep they left gave them)
    pending = [(columns, log, -math.inf, True) for columns, log in sample.groups()]
    while pending:
        columns, log, since, first = pending.pop(0)
        if columns.size == 1 or (columns.size < min(LOCKSTEP_FROM, len(runs))):
            # a small lockstep beside others costs more than its runs alone (the same
            # estimates): car runs whose course reading starts at their own time
            alone.extend((int(c), since) for c in columns.tolist())
            done += first * columns.size
            continue

        def on_instant(instant, columns=columns, done=done, since=since, first=first) -> None:
            if instant.time < since:
                return
            k = index[instant.time]
            if first and advance is not None and (k + 1) % every == 0:
                advance(done + columns.size * (k + 1) / len(index))
            at = columns[instant.runs]
            for i, state in enumerate(states):
                x = sample.truth[state][k, at]
                miss = misses(instant.lower[:, i], instant.upper[:, i], x, periods.get(state))
                tally.add_group(state, miss, instant.risk[i], instant.labels[i], instant.codes[i])
            for name, (lo, hi, risk, labels, codes) in instant.derived.items():
                x = sample.truth[name][k, at]
                tally.add_group(name, misses(lo, hi, x, periods.get(name)), risk, labels, codes)

        result = setup.lockstep().run(log, keep=False, on_instant=on_instant)
        if first:
            detached.extend((int(columns[c]), t) for c, (t, _why) in result.detached.items())
            done += columns.size
        left: dict[float, list[int]] = {}
        for c, (t, _why) in sorted(result.detached.items()):
            left.setdefault(max(t, since), []).append(c)
        for t, rows in left.items():
            if len(rows) == columns.size:  # all of them left at once: alone
                alone.extend((int(columns[c]), t) for c in rows)
                continue
            pending.append((columns[rows], LockstepLog(
                log.times, log.channels, log.risks, log.lower[:, rows], log.upper[:, rows],
            ), t, False))
    tally.detached = len(detached)
    for column, since in sorted(alone):
        _tally_result(tally, setup, sample, column, runs[column],
                      _run_alone(setup, sample, column), since)
    return tally


def _run_alone(setup: CoverageSetup | SimulatedSetup, sample: Sample, column: int):
    return setup.observer().run(sample.readings(column))


def _tally_result(tally: Tally, setup: CoverageSetup | SimulatedSetup, sample: Sample,
                  column: int, run: int, result, since: float) -> None:
    """Tally one run's estimates at times >= ``since`` (run ``run``, column ``column``)."""
    if result.condition is not None:
        tally.conditions.append((run, result.condition.kind, float(result.condition.time)))
    tally.restarts.extend((run, float(lost.time), float(time)) for lost, time in result.restarts)
    keep = result.times >= since
    if not keep.any():
        return
    at = np.searchsorted(setup.times, result.times[keep])
    for i, state in enumerate(result.states):
        x = sample.truth[state][at, column]
        lo, hi = result.lower[keep, i], result.upper[keep, i]
        labels, codes = np.unique(
            [e[i] for e, kept in zip(result.expressions, keep, strict=True) if kept],
            return_inverse=True,
        )
        tally.add_group(
            state, misses(lo, hi, x, setup.periods.get(state)), result.risk[keep, i],
            tuple(labels.tolist()), codes,
        )
    for name in setup.scenario.measured_derived:
        lo, hi, risk = result.derived_interval(name)
        read = keep & ~np.isnan(lo)
        if not read.any():
            continue
        x = sample.truth[name][np.searchsorted(setup.times, result.times[read]), column]
        labels, codes = np.unique(
            [d[name] for d, r in zip(result.derived_expressions, read, strict=True) if r],
            return_inverse=True,
        )
        tally.add_group(
            name, misses(lo[read], hi[read], x, setup.periods.get(name)), risk[read],
            tuple(labels.tolist()), codes,
        )


@dataclass
class CoverageReport:
    """A campaign's totals and verdicts.

    Attributes
    ----------
    campaign : Campaign
    tally : Tally
    quantities : list of Verdict
        Per state and derived quantity, in model order.
    expressions : list of Verdict
        Per (quantity, reported expression): informative only, see
        docs/coverage.md (the aware rule's guarantee is per instant before
        the data, not conditional on the expression printed).
    significance : float
    wall_time : float
        Seconds.
    executor : str
    """

    campaign: Campaign
    tally: Tally
    quantities: list[Verdict]
    expressions: list[Verdict]
    significance: float
    wall_time: float
    executor: str
    objectives: dict[str, float] = field(default_factory=dict)

    @property
    def met(self) -> bool:
        """True when no quantity's claims are overclaimed."""
        return not any(v.overclaimed for v in self.quantities)

    @property
    def runs_per_second(self) -> float:
        return self.campaign.runs / self.wall_time if self.wall_time > 0 else math.inf

    def as_dict(self) -> dict[str, object]:
        """The report as JSON-ready data."""
        return {
            "campaign": asdict(self.campaign),
            "objectives": self.objectives,
            "significance": self.significance,
            "executor": self.executor,
            "lockstep": self.campaign.lockstep,
            "wall_time_s": self.wall_time,
            "runs_per_s": self.runs_per_second,
            "detached_runs": self.tally.detached,
            "conditions": [
                {"run": r, "kind": k, "time": t} for r, k, t in self.tally.conditions
            ],
            "restarts": [
                {"run": r, "diverged": d, "restarted": t} for r, d, t in self.tally.restarts
            ],
            "verdict": "met" if self.met else "overclaimed",
            "quantities": {v.name: v.as_dict() for v in self.quantities},
            "expressions": {v.name: v.as_dict() for v in self.expressions},
            "reliability": [
                {"quantity": q, "bin": b, **count.as_dict()}
                for (q, b), count in sorted(self.tally.bins.items())
            ],
        }

    def table(self) -> str:
        """The per-quantity verdicts as a text table, each saying how conservative it is.

        A met claim is *conservative* when even the upper end of the miss
        rate's Clopper-Pearson interval lies below the claimed rate; the
        verdict then gives that end as a multiple of the claim (2 misses
        against 616 expected: "at most 0.02x the claimed rate").
        """
        head = f"{'quantity':<14}{'instants':>10}{'misses':>8}{'expected':>11}{'ratio':>8}"
        head += f"{'p-value':>10}  verdict"
        lines = [head]
        for v in self.quantities:
            lines.append(
                f"{v.name:<14}{v.instants:>10}{v.misses:>8}{v.expected:>11.2f}{v.ratio:>8.2f}"
                f"{v.p_value:>10.2g}  {verdict_text(v)}"
            )
        lines.append(
            f"(ratio: misses over expected misses; a rate 'at most' is the upper end of its "
            f"Clopper-Pearson interval at {1 - self.significance:g})"
        )
        return "\n".join(lines)


def verdict_text(verdict: Verdict) -> str:
    """``overclaimed: 3.1x the expected misses``, ``met, conservative: at most 0.02x the
    claimed rate`` or ``met (consistent with the claim)``."""
    if verdict.overclaimed:
        return f"overclaimed: {verdict.ratio:.2g}x the expected misses"
    claimed = verdict.claimed_rate
    if claimed > 0 and verdict.rate_high < claimed:
        return f"met, conservative: at most {verdict.rate_high / claimed:.2g}x the claimed rate"
    return "met (consistent with the claim)"


def run_campaign(
    campaign: Campaign,
    *,
    executor: str = "local",
    jobs: int = 1,
    scheduler: str | None = None,
    significance: float = SIGNIFICANCE,
    progress: Callable[[int], None] | None = None,
) -> CoverageReport:
    """Run a campaign and test its claims.

    Parameters
    ----------
    campaign : Campaign
    executor : {"local", "dask"}
    jobs : int
        Worker processes (local) or workers of the LocalCluster (dask).
    scheduler : str, optional
        Address of a running Dask scheduler (executor "dask").
    significance : float
        Of the overclaim test.
    progress : callable, optional
        Called with the number of runs completed since its last call: each
        chunk's as it completes, and where the chunks run in this process
        also fractions of a chunk as its instants go by (their sum is
        ``campaign.runs`` at the end).

    Returns
    -------
    CoverageReport

    Raises
    ------
    ScenarioError, InputFileError
        A bad campaign (checked here, before any worker starts).
    """
    if not (isinstance(campaign.runs, int) and campaign.runs >= 1):
        raise ScenarioError(f"runs {campaign.runs!r} is not a positive integer")
    if executor not in EXECUTORS:
        raise ScenarioError(f"unknown executor '{executor}' (choose from {', '.join(EXECUTORS)})")
    if not (0.0 < significance < 1.0):
        raise ScenarioError(f"significance {significance!r} is not in (0, 1)")
    if jobs < 1:
        raise ScenarioError(f"jobs {jobs!r} is below 1")
    if scheduler is not None and executor != "dask":
        raise ScenarioError("--scheduler needs --executor dask")
    setup = campaign.setup()  # checks the campaign, and warms this process
    started = time.perf_counter()
    chunks = campaign.chunks(jobs)
    if executor == "dask":
        from cdci_gen.coverage.distributed import map_chunks
        parts = map_chunks(run_chunk, campaign, chunks, jobs=jobs, scheduler=scheduler,
                           progress=progress)
    else:
        parts = _map_local(campaign, chunks, jobs, progress)
    tally = Tally.total(parts)
    wall = time.perf_counter() - started
    order = {q: k for k, q in enumerate(setup.quantities)}
    quantities = sorted(verdicts(tally.quantities, significance), key=lambda v: order[v.name])
    expressions = sorted(
        verdicts(tally.expressions, significance),
        key=lambda v: (order[v.name.split(" / ")[0]], -v.instants),
    )
    return CoverageReport(
        campaign, tally, quantities, expressions, significance, wall, executor,
        objectives=dict(setup.scenario.objectives),
    )


def _map_local(
    campaign: Campaign, chunks: list[range], jobs: int, progress
) -> Iterable[Tally]:
    if jobs == 1 or len(chunks) == 1:
        parts = []
        for chunk in chunks:
            reported = 0.0

            def advance(done: float) -> None:
                nonlocal reported
                if progress is not None and done > reported:
                    progress(done - reported)
                    reported = done

            parts.append(run_chunk(campaign, chunk, advance))
            advance(float(len(chunk)))
        return parts
    import multiprocessing

    context = multiprocessing.get_context("fork" if "fork" in
                                          multiprocessing.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [pool.submit(run_chunk, campaign, chunk) for chunk in chunks]
        parts = []
        for chunk, future in zip(chunks, futures, strict=True):
            parts.append(future.result())
            if progress is not None:
                progress(len(chunk))
        return parts
