"""The vessel study: Cybership II manoeuvring, four methods on one log, a Monte Carlo.

Every method reads the same interval log, built in memory from the
simulator's readings exactly as :func:`~cdci_gen.studies.vessel.simulate.write_log`
writes it to disk:

- ``cio-aware``: the confidence interval observer, selection-aware rule
  (the default);
- ``cio-paper``: the same observer with the paper's rule;
- ``ekf``: the extended Kalman filter from the same sympy model
  (:mod:`cdci_gen.baselines.ekf`), its compass innovation wrapped;
- ``guaranteed``: the guaranteed interval observer, intersections only
  (:mod:`cdci_gen.baselines.guaranteed`).

The run scores, per state, the instants whose interval misses the truth
and the mean width; the heading is an angle, so its interval holds the true
heading when one of its copies shifted by 2 pi k does (docs/observer.md,
"Angles"). The Monte Carlo repeats the run over noise seeds. The outage
analysis (:func:`outage_growth`) propagates the box at the last fix before
the GNSS outage through it with three bound methods for the x and y rates.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cdci_gen import builtin
from cdci_gen.baselines.ekf import Z_9999, EKFBaseline, compile_model
from cdci_gen.baselines.guaranteed import GuaranteedObserver
from cdci_gen.errors import ScenarioError
from cdci_gen.logs import Reading
from cdci_gen.observer import Observer, Scenario
from cdci_gen.scenario import Prior
from cdci_gen.studies import common
from cdci_gen.studies.common import (
    METHODS,
    Batch,
    Estimate,
    Failure,
    interleaved_batches,
    miss_statistics,
)
from cdci_gen.studies.vessel.simulate import (
    DURATION,
    SENSORS,
    STATES,
    Readings,
    Truth,
    draw_readings,
    log_rows,
    simulate_truth,
)

QUANTITIES = STATES
"""What the study scores: the six states."""

PERIODS = {"psi": 2.0 * math.pi}
"""Scored quantities that are angles (the heading)."""

MONTE_CARLO_METHODS = ("cio-aware", "ekf")
"""The methods the Monte Carlo scores: the default CIO and the EKF."""

DEFAULT_SEED = 0
"""Seed of the sensor errors of the run the table and the figures show."""

EKF_PROCESS_NOISE = {"u": 1e-5, "v": 1e-5, "r": 1e-5}
"""The EKF's white process-noise densities (m^2/s^3, rad^2/s^3): see :class:`VesselStudy`."""

EKF_BATCH_SEEDS = 50
"""Seeds per EKF batch of the Monte Carlo: 0.07 s of CPU a seed, 10 times less than a
filterpy run (bench/bench_vessel.py)."""

MODEL_FILE = builtin.model_file("vessel")
"""The built-in vessel model file (:mod:`cdci_gen.builtin`)."""

OUTAGE_METHODS = {
    "exact": None,
    "decoupled": ("monotone", "extension", "enclosure"),
    "plain": ("enclosure",),
}
"""The outage figure's bound methods: generation strategies of their predictors.

``exact``: the committed predictor (analytic candidates: the exact range of
u cos psi - v sin psi over the box); ``decoupled``: the paper's split
max{u cos psi} - min{v sin psi}, each term's exact range (the natural
interval extension of each product; the u, v, r rates as in ``exact``);
``plain``: the natural interval extension of every rate, no monotonicity
proof used anywhere."""


@dataclass(frozen=True)
class Task:
    """One run of the study: a method on the readings of a noise seed."""

    method: str
    seed: int


@dataclass
class VesselStudy:
    """The study's fixed parts, built once: model, truth, predictor, EKF, observers.

    Parameters
    ----------
    model_file : pathlib.Path
        The vessel model file (:data:`MODEL_FILE`); its predictor is the
        committed ``generated/vessel.py`` when up to date, else generated
        into the cache as ``cdci-gen observe`` does.
    methods : sequence of str
        The methods to run (:data:`~cdci_gen.studies.common.METHODS`).
    duration : float
        Length of the run (s).

    Notes
    -----
    The truth is simulated with the Cybership II values (the middle of the
    scenario's parameter intervals) and does not depend on the noise seed
    (the autopilot acts on the true state). The EKF knows those values and
    the commanded inputs exactly; its process noise (1e-5 in the u, v and r
    rates) stands for what a filter meets in service, and its measurement
    sigma is each window's half-width over z = 3.89, so that the window is
    the 99.99 % interval of the Gaussian it assumes.
    """

    model_file: Path = MODEL_FILE
    methods: Sequence[str] = METHODS
    duration: float = DURATION
    truth: Truth = field(init=False)
    namespace: dict = field(init=False, repr=False)
    _runners: dict[str, Callable[[Readings], Estimate]] = field(init=False, repr=False)
    _ekf: EKFBaseline | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        from cdci_gen.model import load_model_file

        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ScenarioError(f"unknown study method '{unknown[0]}'")
        self.namespace = load_model_file(Path(self.model_file))
        model = self.namespace["model"]
        self.truth = simulate_truth(
            model, self.namespace["CYBERSHIP_II"], duration=self.duration
        )
        self.predictor = self._predictor()
        self._runners = {}
        for method in self.methods:
            self._runners[method] = self._runner(method)

    @property
    def scenario(self) -> Scenario:
        """The model file's scenario (default rule: aware)."""
        return self.namespace["scenario"]

    def _predictor(self):
        from cdci_gen import load_predictor
        from cdci_gen.emit.locate import find_predictor

        return load_predictor(find_predictor(Path(self.model_file), self.namespace["model"]))

    def _runner(self, method: str) -> Callable[[Readings], Estimate]:
        if method == "ekf":
            self._ekf = self.ekf()
            return lambda readings: _ekf_estimate(self._ekf.run(log_rows(self.truth, readings)))
        if method == "guaranteed":
            guaranteed = GuaranteedObserver(self.predictor, self.scenario)

            def run_guaranteed(readings: Readings) -> Estimate:
                outcome = guaranteed.run(self.readings(readings))
                failure = None
                if outcome.condition is not None:
                    c = outcome.condition
                    failure = Failure(c.time, c.state or "?", c.message)
                return observer_estimate("guaranteed", outcome.result, failure)

            return run_guaranteed
        scenario = self.scenario.with_correction(method.removeprefix("cio-"))

        def run_cio(readings: Readings) -> Estimate:
            result = Observer(self.predictor, scenario).run(self.readings(readings))
            failure = None
            if result.condition is not None:
                c = result.condition
                failure = Failure(c.time, c.state or "?", c.message)
            return observer_estimate(method, result, failure)

        return run_cio

    def ekf(self) -> EKFBaseline:
        """The EKF of the study (see the class notes)."""
        initial = [self.scenario.initial[name] for name in STATES]
        half = np.array([(prior.upper - prior.lower) / 2 for prior in initial])
        return EKFBaseline(
            compile_model(self.namespace["model"]),
            sensors={channel: state for channel, (state, _, _) in SENSORS.items()},
            sigma={channel: window / 2 / Z_9999 for channel, (_, _, window) in SENSORS.items()},
            parameters=self.namespace["CYBERSHIP_II"],
            tables={},
            x0=[(prior.lower + prior.upper) / 2 for prior in initial],
            P0=np.diag((half / Z_9999) ** 2),
            process_noise=EKF_PROCESS_NOISE,
            periods={"compass": 2.0 * math.pi},
        )

    def readings(self, readings: Readings) -> list[Reading]:
        """The log of one run as observer readings."""
        return [Reading(*row) for row in log_rows(self.truth, readings)]

    def run(self, method: str, readings: Readings) -> Estimate:
        """Run one method on one set of readings."""
        return self._runners[method](readings)

    def estimate(self, task: Task) -> Estimate:
        """Run one task: its method on the readings of its seed."""
        return self.run(task.method, draw_readings(self.truth, task.seed))

    def batch_misses(self, batch: Batch) -> list[dict[str, int]]:
        """Each seed's miss counts per state, in the order of its seeds (the EKF all at once)."""
        readings = [draw_readings(self.truth, seed) for seed in batch.seeds]
        if batch.method == "ekf" and self._ekf is not None:
            logs = [log_rows(self.truth, r) for r in readings]
            estimates = [_ekf_estimate(result) for result in self._ekf.run_batch(logs)]
        else:
            estimates = [self.run(batch.method, r) for r in readings]
        return [estimate.misses(self.truth) for estimate in estimates]


def _ekf_estimate(result) -> Estimate:
    lower, upper = {}, {}
    for quantity in QUANTITIES:
        lower[quantity], upper[quantity] = result.interval(quantity)
    return Estimate("ekf", result.times, lower, upper, periods=PERIODS)


def observer_estimate(method: str, result, failure: Failure | None = None) -> Estimate:
    """An :class:`~cdci_gen.studies.common.Estimate` of the six states from an observer result."""
    lower = {q: result.lower[:, i] for i, q in enumerate(result.states)}
    upper = {q: result.upper[:, i] for i, q in enumerate(result.states)}
    return Estimate(method, result.times, lower, upper, failure, PERIODS)


class Runner(common.Runner):
    """:class:`cdci_gen.studies.common.Runner` for the vessel study (rebuilt from its file)."""

    def __init__(self, study: VesselStudy, jobs: int = 1) -> None:
        arguments = (Path(study.model_file), tuple(study.methods), study.duration)
        super().__init__(study, jobs, VesselStudy, arguments)


def run_methods(
    study: VesselStudy, runner: Runner | None = None, seed: int = DEFAULT_SEED
) -> dict[str, Estimate]:
    """Every method of the study on the readings of one seed."""
    runner = runner or Runner(study)
    tasks = [Task(method, seed) for method in study.methods]
    return dict(zip(study.methods, runner.estimates(tasks), strict=True))


def monte_carlo(
    study: VesselStudy,
    seeds: Mapping[str, Iterable[int]],
    runner: Runner | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, dict[str, list[int]]]:
    """The run over many noise seeds: ``misses[method][state]``, one count per seed."""
    runner = runner or Runner(study)
    chosen = {method: list(values) for method, values in seeds.items()}
    counts = runner.misses(interleaved_batches(chosen, {"ekf": EKF_BATCH_SEEDS}), progress)
    return {
        m: {q: [counts[m, s][q] for s in values] for q in QUANTITIES}
        for m, values in chosen.items()
    }


@dataclass(frozen=True)
class OutageGrowth:
    """The x and y widths through the GNSS outage, per bound method.

    Attributes
    ----------
    start, end : float
        The last fix before the outage and the first after it (s).
    times : numpy.ndarray, shape (k,)
        The instants from just after ``start`` to ``end`` (the first fix included).
    width : dict of str to numpy.ndarray, shape (k, 2)
        Per method of :data:`OUTAGE_METHODS`: the x and y widths (m).
    holds : dict of str to bool
        Per method: every interval of every state held the truth.
    """

    start: float
    end: float
    times: np.ndarray
    width: Mapping[str, np.ndarray]
    holds: Mapping[str, bool]


def outage_predictors(study: VesselStudy, folder: Path) -> dict:
    """The predictor of each bound method of :data:`OUTAGE_METHODS` (generated into ``folder``)."""
    from cdci_gen import generate, load_predictor

    predictors = {}
    for name, methods in OUTAGE_METHODS.items():
        if methods is None:
            predictors[name] = study.predictor
            continue
        path = generate(
            study.namespace["model"], folder / name, model_path=study.model_file, methods=methods
        )
        predictors[name] = load_predictor(path)
    return predictors


def outage_growth(
    study: VesselStudy,
    readings: Readings,
    predictors: Mapping[str, object] | None = None,
) -> OutageGrowth:
    """Propagate the box at the last fix before the outage through it, per bound method.

    The CIO (default rule) runs on ``readings`` up to the last fix before
    the outage; each method's observer starts from that box, each component
    with its risk, with the inputs held then, and reads the same compass,
    log and gyro readings through the outage and the first fix after it:
    only the bounds of the predictor differ. ``predictors`` (one per
    :data:`OUTAGE_METHODS` name) are generated into a temporary folder when
    not given.
    """
    truth = study.truth
    start, end = truth.outage
    rows = log_rows(truth, readings)
    before = Observer(study.predictor, study.scenario).run(
        Reading(*row) for row in rows if row[0] <= start
    )
    if before.condition is not None or before.times[-1] != start:
        raise ScenarioError(f"outage: the CIO has no estimate at the last fix t={start}")
    held = {}
    for t, channel, lo, hi, risk in rows:
        if t > start:
            break
        if channel in ("tau_u", "tau_r"):
            held[channel] = (lo, hi, risk)
    scenario = study.scenario
    initial = {
        name: Prior(before.lower[-1, i], before.upper[-1, i], risk=before.risk[-1, i])
        for i, name in enumerate(STATES)
    }
    box_scenario = Scenario(
        scenario.names,
        sensors=scenario.sensors,
        inputs=scenario.inputs,
        initial=initial,
        parameters=scenario.parameters,
        objectives=scenario.objectives,
        correction=scenario.correction,
    )
    log = [Reading(start, name, lo, hi, r) for name, (lo, hi, r) in held.items()]
    log += [Reading(*row) for row in rows if start < row[0] <= end]
    own = predictors is None
    folder = tempfile.TemporaryDirectory() if own else None
    try:
        if own:
            predictors = outage_predictors(study, Path(folder.name))
        widths, holds, times = {}, {}, None
        for name, predictor in predictors.items():
            result = Observer(predictor, box_scenario).run(log)
            times = result.times
            widths[name] = result.upper[:, :2] - result.lower[:, :2]
            run = observer_estimate(name, result)
            holds[name] = all(np.all(run.holds(truth, q)) for q in QUANTITIES)
    finally:
        if folder is not None:
            folder.cleanup()
    return OutageGrowth(start, end, times, widths, holds)


def summary(
    run: Mapping[str, Estimate],
    monte: Mapping[str, Mapping[str, Sequence[int]]] | None,
    truth: Truth,
    outage: OutageGrowth | None = None,
    wall_time: float | None = None,
) -> dict:
    """The JSON-ready summary of the study."""
    out: dict = {
        "instants": {m: int(e.times.size) for m, e in run.items()},
        "duration_s": float(truth.times[-1]),
        "heading_turned_deg": round(math.degrees(truth.turned), 1),
        "outage_s": list(truth.outage),
        "run": {
            method: {
                "misses": estimate.misses(truth),
                "mean_width": {
                    q: None if math.isnan(w) else w for q, w in estimate.mean_width().items()
                },
                "failure": None if estimate.failure is None else vars(estimate.failure),
            }
            for method, estimate in run.items()
        },
    }
    if monte is not None:
        out["monte_carlo"] = {
            "runs": {method: len(counts[QUANTITIES[0]]) for method, counts in monte.items()},
            "misses": {
                method: {q: miss_statistics(counts[q]) for q in QUANTITIES}
                for method, counts in monte.items()
            },
            "runs_with_a_miss": {
                method: int(np.count_nonzero(np.sum([counts[q] for q in QUANTITIES], axis=0)))
                for method, counts in monte.items()
            },
        }
    if outage is not None:
        out["outage"] = {
            "start_s": outage.start,
            "end_s": outage.end,
            "width_before_fix_m": {
                name: [float(w) for w in width[-2]] for name, width in outage.width.items()
            },
            "width_after_fix_m": {
                name: [float(w) for w in width[-1]] for name, width in outage.width.items()
            },
            "all_hold": dict(outage.holds),
        }
    if wall_time is not None:
        out["wall_time_s"] = round(wall_time, 2)
    return out
