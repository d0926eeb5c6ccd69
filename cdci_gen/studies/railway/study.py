"""The railway study: the paper's Test 1, Test 2 and a Monte Carlo of Test 1.

Every method reads the same interval log, built in memory from the
simulator's readings exactly as :func:`~cdci_gen.studies.railway.simulate.write_log`
writes it to disk:

- ``cio-aware``: the confidence interval observer with the selection-aware
  correction (the default rule);
- ``cio-paper``: the same observer with the paper's rule;
- ``cio-horizon``: the selection-aware observer with horizon fusion
  (:data:`HORIZON`; docs/correction.md, "Horizon fusion");
- ``ekf``: the extended Kalman filter (:mod:`cdci_gen.baselines.ekf`);
- ``guaranteed``: the guaranteed interval observer, intersections only
  (:mod:`cdci_gen.baselines.guaranteed`).

Test 1 (uniform noise) counts, for p, v, alpha and the acceleration, the
instants whose interval misses the truth and the mean width; the paper's
figures stand beside (CIO 0; EKF 8, 10 and 32 for p, v, acceleration).
Test 2 moves one reading at t = 25 s (GPS, radar, one accelerometer) and
measures each method's recovery time: from the outlier until its interval
holds the truth again and its width is back within 10 % of its width in the
outlier-free run at the same instant, for good (:func:`recovery_time`).
The Monte Carlo repeats Test 1 over noise seeds in parallel processes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import norm

from cdci_gen import builtin
from cdci_gen.baselines.ekf import PAPER_SIGMA, EKFBaseline, compile_model
from cdci_gen.baselines.guaranteed import GuaranteedObserver
from cdci_gen.errors import ScenarioError
from cdci_gen.logs import Reading
from cdci_gen.observer import Observer
from cdci_gen.studies import common
from cdci_gen.studies.common import (  # re-exported: the railway's names since before
    METHOD_LABELS as METHOD_LABELS,
)
from cdci_gen.studies.common import (
    Batch,
    Estimate,
    Failure,
    interleaved_batches,
    miss_statistics,
)
from cdci_gen.studies.common import (
    write_summary as write_summary,
)
from cdci_gen.studies.railway.simulate import (
    OUTLIER_TIME,
    SENSOR_QUANTITY,
    TABLE_1,
    Outlier,
    Readings,
    Truth,
    draw_readings,
    log_rows,
    simulate_truth,
)
from cdci_gen.studies.railway.track import default_track

QUANTITIES = ("p", "v", "alpha", "acceleration")
"""What the study scores: the three states and the derived acceleration dv/dt."""

METHODS = (*common.METHODS[:2], "cio-horizon", *common.METHODS[2:])
"""Every method of the railway study, in table order: the shared four and ``cio-horizon``."""

MONTE_CARLO_METHODS = ("cio-aware", "cio-horizon", "ekf")
"""The methods the Monte Carlo scores: the default CIO, with horizon fusion, and the EKF."""

HORIZON = (25, 1, 5)
"""Horizon fusion of ``cio-horizon``: horizons of 21 to 25 instants (one
starting every 5), at most one failed reading among their 105 to 125
(:meth:`cdci_gen.observer.Scenario.with_horizon` arguments N, q, stride)."""

STATES = ("p", "v", "alpha")
"""The observer's states, the quantities whose risks it reports."""

PAPER_MISSES = {
    "cio-aware": {"p": 0, "v": 0, "alpha": 0, "acceleration": 0},
    "cio-paper": {"p": 0, "v": 0, "alpha": 0, "acceleration": 0},
    "cio-horizon": {"p": 0, "v": 0, "alpha": 0, "acceleration": 0},
    "ekf": {"p": 8, "v": 10, "acceleration": 32},
}
"""The paper's Test 1 miss counts out of 601 instants (section 5.1); alpha unreported."""

DEFAULT_SEED = 0
"""Seed of the sensor errors in Test 1 and Test 2."""

OUTLIER_CASES = {"position": "gps", "velocity": "radar", "acceleration": "acc1"}
"""Test 2's three cases: the channel whose reading at t = 25 s is an outlier."""

RECOVERY_WIDTH_TOLERANCE = 0.10
"""Test 2: a width within 10 % of the outlier-free run's counts as recovered."""

MODEL_FILE = builtin.model_file("railway")
"""The built-in railway model file (installed with the package)."""

HORIZON = (25, 1, 5)
"""Horizon fusion of ``cio-horizon``: horizons of 21 to 25 instants (one
starting every 5), at most one failed reading among their 105 to 125
(:meth:`cdci_gen.observer.Scenario.with_horizon` arguments N, q, stride)."""


def recovery_time(
    estimate: Estimate,
    reference: Estimate,
    truth: Truth,
    quantity: str,
    outlier_time: float = OUTLIER_TIME,
    tolerance: float = RECOVERY_WIDTH_TOLERANCE,
) -> float | None:
    """Seconds from the outlier until the interval is back to normal for good.

    An instant t >= ``outlier_time`` is *disturbed* when the interval misses
    the truth while ``reference`` (the same method on the outlier-free
    readings of the same seed) holds it, or when its width is not within
    ``tolerance`` of the reference's width at t. The recovery time runs
    from the outlier to the instant after the last disturbed one: 0 when the
    outlier changes nothing, None when the run stops (a failure) or is
    still disturbed at its end. Misses the reference shares are the
    method's ordinary misses, not the outlier's doing.
    """
    if estimate.failure is not None:
        return None
    index = np.clip(np.searchsorted(reference.times, estimate.times), 0, reference.times.size - 1)
    if not np.array_equal(reference.times[index], estimate.times):
        raise ScenarioError("recovery: the reference run does not have the estimate's instants")
    holds = estimate.holds(truth, quantity)
    normal_holds = reference.holds(truth, quantity)[index]
    width = estimate.upper[quantity] - estimate.lower[quantity]
    normal = (reference.upper[quantity] - reference.lower[quantity])[index]
    disturbed = (estimate.times >= outlier_time) & (
        (~holds & normal_holds) | (np.abs(width - normal) > tolerance * normal)
    )
    if not np.any(disturbed):
        return 0.0
    last = int(np.flatnonzero(disturbed)[-1])
    if last + 1 >= estimate.times.size:
        return None
    return float(estimate.times[last + 1] - outlier_time)


@dataclass
class RailwayStudy:
    """The study's fixed parts, built once: model, truth, EKF, observers.

    Parameters
    ----------
    model_file : pathlib.Path
        The railway model file (:data:`MODEL_FILE`); its predictor is the
        committed ``generated/railway.py`` when up to date, else generated
        into the cache as ``cdci-gen observe`` does.
    methods : sequence of str
        The methods to run (:data:`METHODS`).

    Notes
    -----
    The truth does not depend on the noise seed (the controller acts on the
    true state), so it is simulated once; each run draws fresh readings.
    """

    model_file: Path = MODEL_FILE
    methods: Sequence[str] = METHODS
    truth: Truth = field(init=False)
    _runners: dict[str, Callable[[Readings], Estimate]] = field(init=False, repr=False)
    _batch_runners: dict[str, Callable[[Sequence[Readings]], list[Estimate]]] = field(
        init=False, repr=False
    )

    def __post_init__(self) -> None:
        from cdci_gen.model import load_model_file

        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ScenarioError(f"unknown study method '{unknown[0]}'")
        namespace = load_model_file(self.model_file)
        track = default_track()
        self.truth = simulate_truth(track)
        self._runners = {}
        self._batch_runners = {}
        if "ekf" in self.methods:
            self._runners["ekf"] = self._ekf_runner(namespace["model"], namespace["scenario"])
        observer_methods = [m for m in self.methods if m != "ekf"]
        if observer_methods:
            self._runners.update(self._observer_runners(namespace, observer_methods))

    def _ekf_runner(self, model, scenario) -> Callable[[Readings], Estimate]:
        """The EKF, its prior the scenario's initial box read as Gaussian intervals."""
        initial = [scenario.initial[state] for state in ("p", "v", "alpha")]
        z = np.array([float(norm.isf(prior.risk / 2)) for prior in initial])
        half = np.array([(prior.upper - prior.lower) / 2 for prior in initial])
        ekf = EKFBaseline(
            compile_model(model),
            sensors=SENSOR_QUANTITY,
            sigma=PAPER_SIGMA,
            parameters=TABLE_1,
            tables={"r": self.truth.track.table()},
            x0=[(prior.lower + prior.upper) / 2 for prior in initial],
            P0=np.diag((half / z) ** 2),
        )

        def run(readings: Readings) -> Estimate:
            return _ekf_estimate(ekf.run(log_rows(self.truth, readings)))

        def run_many(batch: Sequence[Readings]) -> list[Estimate]:
            logs = [log_rows(self.truth, readings) for readings in batch]
            return [_ekf_estimate(result) for result in ekf.run_batch(logs)]

        self._batch_runners["ekf"] = run_many
        return run

    def _observer_runners(
        self, namespace: Mapping, methods: Sequence[str]
    ) -> dict[str, Callable[[Readings], Estimate]]:
        from cdci_gen import load_predictor
        from cdci_gen.emit.locate import find_predictor
        from cdci_gen.runtime.tables import Table

        predictor = load_predictor(find_predictor(Path(self.model_file), namespace["model"]))
        scenario = namespace["scenario"]
        tables = {"r": Table(*self.truth.track.table(), name="r")}
        runners: dict[str, Callable[[Readings], Estimate]] = {}
        for method in methods:
            if method == "guaranteed":
                guaranteed = GuaranteedObserver(predictor, scenario, tables=tables)
                runners[method] = self._guaranteed_runner(guaranteed)
            elif method == "cio-horizon":
                observer_scenario = scenario.with_correction("aware").with_horizon(*HORIZON)
                runners[method] = self._cio_runner(method, predictor, observer_scenario, tables)
            else:
                observer_scenario = scenario.with_correction(method.removeprefix("cio-"))
                runners[method] = self._cio_runner(method, predictor, observer_scenario, tables)
        return runners

    def _readings(self, readings: Readings) -> list[Reading]:
        return [Reading(*row) for row in log_rows(self.truth, readings)]

    def _cio_runner(self, method, predictor, scenario, tables):
        def run(readings: Readings) -> Estimate:
            observer = Observer(predictor, scenario, tables=tables)
            result = observer.run(self._readings(readings))
            return _estimate(method, result, None)

        return run

    def _guaranteed_runner(self, guaranteed: GuaranteedObserver):
        def run(readings: Readings) -> Estimate:
            outcome = guaranteed.run(self._readings(readings))
            failure = None
            if outcome.condition is not None:
                failure = Failure(
                    outcome.condition.time,
                    outcome.condition.state or "?",
                    outcome.condition.message,
                )
            return _estimate("guaranteed", outcome.result, failure)

        return run

    def run(self, method: str, readings: Readings) -> Estimate:
        """Run one method on one set of readings."""
        return self._runners[method](readings)

    def estimate(self, task: Task) -> Estimate:
        """Run one task: its method on the readings of its seed and outlier."""
        outliers = [Outlier(task.outlier)] if task.outlier is not None else []
        return self.run(task.method, draw_readings(self.truth, task.seed, outliers=outliers))

    def batch_misses(self, batch: Batch) -> list[dict[str, int]]:
        """Each seed's miss counts per quantity (Test 1 readings), in the order of its seeds.

        A method with a batch runner (the EKF: :meth:`EKFBaseline.run_batch`)
        filters all the seeds at once; the others run seed by seed.
        """
        readings = [draw_readings(self.truth, seed) for seed in batch.seeds]
        many = self._batch_runners.get(batch.method)
        if many is not None:
            estimates = many(readings)
        else:
            estimates = [self.run(batch.method, r) for r in readings]
        return [estimate.misses(self.truth) for estimate in estimates]


@dataclass(frozen=True)
class Task:
    """One run of the study: a method on the readings of a seed, maybe with an outlier.

    ``outlier`` names the channel whose reading at t = 25 s is displaced
    (:data:`~cdci_gen.studies.railway.simulate.OUTLIER_OFFSET`), or None.
    """

    method: str
    seed: int
    outlier: str | None = None


EKF_BATCH_SEEDS = 100
"""Seeds per EKF batch of the Monte Carlo: 100 filter in about 1.5 s (0.016 s a seed)."""


def _ekf_estimate(result) -> Estimate:
    lower, upper = {}, {}
    for quantity in QUANTITIES:
        lower[quantity], upper[quantity] = result.interval(quantity)
    return Estimate("ekf", result.times, lower, upper)


def _estimate(method, result, failure) -> Estimate:
    """An :class:`Estimate` from an observer result (states, and the acceleration).

    The acceleration is the observer's own combination of the accelerometers
    (:attr:`cdci_gen.observer.Estimate.derived`), before its inversion into
    a slope.
    """
    lower = {q: result.lower[:, i] for i, q in enumerate(result.states)}
    upper = {q: result.upper[:, i] for i, q in enumerate(result.states)}
    lower["acceleration"], upper["acceleration"], _ = result.derived_interval("acceleration")
    risk = {q: result.risk[:, i] for i, q in enumerate(result.states)}
    return Estimate(method, result.times, lower, upper, failure, risk=risk)


class Runner(common.Runner):
    """:class:`cdci_gen.studies.common.Runner` for the railway study (rebuilt from its file)."""

    def __init__(self, study: RailwayStudy, jobs: int = 1) -> None:
        super().__init__(
            study, jobs, RailwayStudy, (Path(study.model_file), tuple(study.methods))
        )


def run_test1(
    study: RailwayStudy, runner: Runner | None = None, seed: int = DEFAULT_SEED
) -> dict[str, Estimate]:
    """Test 1: uniform noise, every method of the study on the same readings."""
    runner = runner or Runner(study)
    tasks = [Task(method, seed) for method in study.methods]
    return dict(zip(study.methods, runner.estimates(tasks), strict=True))


def run_test2(
    study: RailwayStudy,
    baseline: Mapping[str, Estimate],
    runner: Runner | None = None,
    seed: int = DEFAULT_SEED,
) -> dict[str, dict]:
    """Test 2: one outlier at t = 25 s per case; each method's recovery and failure.

    Parameters
    ----------
    study : RailwayStudy
    baseline : mapping method -> Estimate
        Test 1 on the same seed: the outlier-free widths recovery is judged by.
    runner : Runner, optional
        Where to run (default: this process).
    seed : int
        Noise seed (the same as the baseline's).

    Returns
    -------
    dict
        Per case of :data:`OUTLIER_CASES`: ``{"channel", "estimates",
        "recovery", "misses_at_outlier"}``; ``recovery[method][quantity]`` is
        a time in s (None: never recovered) and
        ``misses_at_outlier[method][quantity]`` whether the interval missed at
        t = 25 s.
    """
    runner = runner or Runner(study)
    tasks = [
        Task(method, seed, channel)
        for channel in OUTLIER_CASES.values()
        for method in study.methods
    ]
    results = iter(runner.estimates(tasks))
    truth = study.truth
    cases = {}
    for case, channel in OUTLIER_CASES.items():
        estimates = {method: next(results) for method in study.methods}
        recovery = {}
        at_outlier = {}
        for method, estimate in estimates.items():
            recovery[method] = {
                q: recovery_time(estimate, baseline[method], truth, q) for q in QUANTITIES
            }
            at = estimate.times == OUTLIER_TIME
            at_outlier[method] = {
                q: bool(np.any(at) and not np.all(estimate.holds(truth, q)[at])) for q in QUANTITIES
            }
        cases[case] = {
            "channel": channel,
            "estimates": estimates,
            "recovery": recovery,
            "misses_at_outlier": at_outlier,
        }
    return cases


def monte_carlo(
    study: RailwayStudy,
    seeds: Mapping[str, Iterable[int]],
    runner: Runner | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, dict[str, list[int]]]:
    """Test 1 over many noise seeds.

    Parameters
    ----------
    study : RailwayStudy
    seeds : mapping method -> iterable of int
        The seeds each method runs on (methods may run on different seeds).
    runner : Runner, optional
        Where to run (default: this process).
    progress : callable (done, total), optional
        Called after each finished run.

    Returns
    -------
    dict
        ``misses[method][quantity]``: the miss counts, one per seed in the
        order given for that method.
    """
    runner = runner or Runner(study)
    chosen = {method: list(values) for method, values in seeds.items()}
    order = interleaved_batches(chosen, {"ekf": EKF_BATCH_SEEDS})
    counts = runner.misses(order, progress)
    return {
        m: {q: [counts[m, s][q] for s in values] for q in QUANTITIES}
        for m, values in chosen.items()
    }


def width_summary(test1: Mapping[str, Estimate]) -> dict:
    """Median widths and the reported risks of the observers on Test 1 (the trade of the horizon).

    Per observer method whose run did not stop (not the EKF, whose intervals
    carry no risk) and state: the median width, the median and the largest
    reported risk.
    """
    out = {}
    for method, estimate in test1.items():
        if estimate.risk is None or estimate.failure is not None or not estimate.times.size:
            continue
        out[method] = {
            "median_width": {
                q: float(np.median(estimate.upper[q] - estimate.lower[q])) for q in STATES
            },
            "median_risk": {q: float(np.median(estimate.risk[q])) for q in STATES},
            "max_risk": {q: float(np.max(estimate.risk[q])) for q in STATES},
        }
    return out


def summary(
    test1: Mapping[str, Estimate],
    test2: Mapping[str, dict],
    monte: Mapping[str, Mapping[str, Sequence[int]]] | None,
    truth: Truth,
    wall_time: float | None = None,
) -> dict:
    """The JSON-ready summary of the study."""
    out: dict = {
        "instants": int(truth.times.size),
        "test1": {
            method: {
                "misses": estimate.misses(truth),
                "mean_width": {
                    q: None if math.isnan(w) else w for q, w in estimate.mean_width().items()
                },
                "paper_misses": PAPER_MISSES.get(method),
                "failure": None if estimate.failure is None else vars(estimate.failure),
            }
            for method, estimate in test1.items()
        },
        "test2": {
            case: {
                "channel": data["channel"],
                "recovery_s": data["recovery"],
                "missed_at_outlier": data["misses_at_outlier"],
                "failure": {
                    method: None if e.failure is None else vars(e.failure)
                    for method, e in data["estimates"].items()
                },
            }
            for case, data in test2.items()
        },
    }
    widths = width_summary(test1)
    if widths:
        out["widths"] = widths
    if monte is not None:
        out["monte_carlo"] = {
            "runs": {method: len(counts[QUANTITIES[0]]) for method, counts in monte.items()},
            "misses": {
                method: {q: miss_statistics(counts[q]) for q in QUANTITIES}
                for method, counts in monte.items()
            },
        }
    if wall_time is not None:
        out["wall_time_s"] = round(wall_time, 2)
    return out
