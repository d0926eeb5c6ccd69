"""The car study: three methods on the log of each drive, scored against CommonRoad's truth.

Every method reads the same interval log (:func:`~cdci_gen.studies.car.simulate.log_rows`):

- ``cio-memory``: the confidence interval observer of the built-in ``car``
  scenario, finite memory included (``models/car.py`` ``MEMORY``: estimates
  from the last second's readings, started from certain bounds);
- ``cio-aware``: the same observer without the finite memory (the
  selection-aware rule alone, whose confidence decays with the log);
- ``ekf``: the extended Kalman filter from the same sympy model
  (:mod:`cdci_gen.baselines.ekf`), vehicle 2's nominal parameters, its
  course innovation wrapped;
- ``guaranteed``: the guaranteed interval observer, intersections only
  (:mod:`cdci_gen.baselines.guaranteed`).

Scores per state: instants whose interval misses the truth (the heading and
the course modulo 2 pi: an interval holds an angle when one of its copies
shifted by 2 pi k does), median widths, and for the CIO its reported risk at
:data:`CHECKPOINTS`, the share of instants after 10 s at which the risk
meets the objective (per state, and every state at once) and, on a drive
of 3 minutes or more, the largest risk in the second minute and in the
last; the CIO's CPU time per simulated second.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cdci_gen import builtin
from cdci_gen.baselines.ekf import Z_9999, EKFBaseline, compile_model
from cdci_gen.baselines.guaranteed import GuaranteedObserver
from cdci_gen.errors import ScenarioError
from cdci_gen.logs import Reading
from cdci_gen.observer import Observer
from cdci_gen.studies.car.simulate import (
    DRIVES,
    DURATION,
    STATES,
    Readings,
    Truth,
    draw_readings,
    log_rows,
    simulate_truth,
)
from cdci_gen.studies.common import Estimate, Failure

METHODS = ("cio-memory", "cio-aware", "ekf", "guaranteed")
"""The study's methods, in table order."""

PERIODS = {"psi": 2.0 * math.pi}
"""Scored quantities that are angles (the heading)."""

CHECKPOINTS = (1.0, 10.0, 60.0, 600.0)
"""Times (s) at which the CIO's reported risks and widths are tabulated."""

DEFAULT_SEED = 0
"""Seed of the sensor errors."""

EKF_PROCESS_NOISE = {"delta": 1e-6, "v": 1e-4, "psi_dot": 1e-4, "beta": 1e-6}
"""The EKF's white process-noise densities (rad^2/s, m^2/s^3, rad^2/s^3, rad^2/s)."""

MODEL_FILE = builtin.model_file("car")
"""The built-in car model file."""


@dataclass
class Run:
    """One method on one drive: its estimate and its CPU time."""

    estimate: Estimate
    cpu_s: float


@dataclass
class CarStudy:
    """One drive's fixed parts, built once: model, truth, readings, log, predictor.

    Parameters
    ----------
    drive : str
        One of :data:`~cdci_gen.studies.car.simulate.DRIVES`.
    duration : float
        Length of the drive (s).
    seed : int
        Seed of the sensor errors.
    """

    drive: str
    duration: float = DURATION
    seed: int = DEFAULT_SEED
    model_file: Path = MODEL_FILE
    namespace: dict = field(init=False, repr=False)
    truth: Truth = field(init=False, repr=False)
    readings: Readings = field(init=False, repr=False)
    rows: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from cdci_gen import load_predictor
        from cdci_gen.emit.locate import find_predictor
        from cdci_gen.model import load_model_file

        if self.drive not in DRIVES:
            raise ScenarioError(f"unknown drive '{self.drive}' (one of {', '.join(DRIVES)})")
        self.namespace = load_model_file(Path(self.model_file))
        ns = self.namespace
        self.truth = simulate_truth(self.drive, ns["VEHICLE2"], duration=self.duration)
        risk = 1.0 - ns["SENSOR_CONFIDENCE"]
        self.readings = draw_readings(self.truth, ns["SENSORS"], self.seed, risk)
        self.rows = log_rows(
            self.truth, self.readings, ns["INPUT_HALF_WIDTH"], 1.0 - ns["INPUT_CONFIDENCE"]
        )
        self.predictor = load_predictor(find_predictor(Path(self.model_file), ns["model"]))

    @property
    def scenario(self):
        """The model file's scenario."""
        return self.namespace["scenario"]

    def log(self) -> list[Reading]:
        """The log as observer readings."""
        return [Reading(*row) for row in self.rows]

    def run(self, method: str) -> Run:
        """Run one method on the drive's log."""
        start = time.process_time()
        if method in ("cio-memory", "cio-aware"):
            scenario = self.scenario if method == "cio-memory" else self.scenario.with_horizon(None)
            result = Observer(self.predictor, scenario).run(self.log())
            estimate = observer_estimate(method, result, _failure(result.condition), risk=True)
        elif method == "guaranteed":
            outcome = GuaranteedObserver(self.predictor, self.scenario).run(self.log())
            estimate = observer_estimate(method, outcome.result, _failure(outcome.condition))
        elif method == "ekf":
            estimate = _ekf_estimate(self.ekf().run(self.rows))
        else:
            raise ScenarioError(f"unknown study method '{method}'")
        return Run(estimate, time.process_time() - start)

    def ekf(self) -> EKFBaseline:
        """The EKF: nominal parameters, the initial box as its 99.99 % ellipse's box."""
        ns = self.namespace
        initial = [self.scenario.initial[name] for name in STATES]
        half = np.array([(prior.upper - prior.lower) / 2 for prior in initial])
        sensors = ns["SENSORS"]
        return EKFBaseline(
            compile_model(ns["model"]),
            sensors={channel: quantity for channel, (quantity, _, _) in sensors.items()},
            sigma={channel: h / Z_9999 for channel, (_, _, h) in sensors.items()},
            parameters=ns["VEHICLE2"],
            tables={},
            x0=[(prior.lower + prior.upper) / 2 for prior in initial],
            P0=np.diag((half / Z_9999) ** 2),
            process_noise=EKF_PROCESS_NOISE,
            periods={"gnss_course": 2.0 * math.pi},
        )


def _failure(condition) -> Failure | None:
    if condition is None:
        return None
    return Failure(condition.time, condition.state or "?", condition.message)


def observer_estimate(method: str, result, failure: Failure | None = None,
                      risk: bool = False) -> Estimate:
    """An :class:`~cdci_gen.studies.common.Estimate` of the seven states from an observer run."""
    lower = {q: result.lower[:, i] for i, q in enumerate(result.states)}
    upper = {q: result.upper[:, i] for i, q in enumerate(result.states)}
    risks = {q: result.risk[:, i] for i, q in enumerate(result.states)} if risk else None
    return Estimate(method, result.times, lower, upper, failure, PERIODS, risks)


def _ekf_estimate(result) -> Estimate:
    lower, upper = {}, {}
    for quantity in STATES:
        lower[quantity], upper[quantity] = result.interval(quantity)
    return Estimate("ekf", result.times, lower, upper, periods=PERIODS)


def sensor_instants(study: CarStudy) -> np.ndarray:
    """Every instant at which some sensor reads (s), sorted."""
    return np.unique(np.concatenate(list(study.readings.times.values())))


def _at(times: np.ndarray, t: float) -> int | None:
    """Index of the last instant at or before t (None when there is none)."""
    k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
    return k if k >= 0 else None


def score(study: CarStudy, runs: Mapping[str, Run]) -> dict:
    """The JSON-ready scores of one drive (see the module docstring)."""
    truth = study.truth
    instants = sensor_instants(study)
    objectives = study.scenario.objectives
    out: dict = {
        "drive": study.drive,
        "duration_s": float(truth.times[-1]),
        "sensor_instants": int(instants.size),
        "speed_m_s": {"min": float(truth.quantity("v").min()),
                      "max": float(truth.quantity("v").max())},
        "heading_turned_rad": float(np.sum(np.abs(np.diff(truth.quantity("psi"))))),
        "methods": {},
    }
    for method, run in runs.items():
        e = run.estimate
        widths = {q: e.upper[q] - e.lower[q] for q in STATES}
        entry = {
            "estimated_share": float(e.times.size / instants.size),
            "misses": e.misses(truth),
            "median_width": {q: _number(np.median(w)) if w.size else None
                             for q, w in widths.items()},
            "failure": None if e.failure is None else vars(e.failure),
            "first_non_finite_s": _first_non_finite(e),
            "cpu_s": round(run.cpu_s, 2),
            "cpu_per_simulated_s": round(run.cpu_s / max(truth.times[-1], 1e-9), 4),
        }
        if e.risk is not None:
            late = e.times > 10.0
            entry["risk_at"] = {}
            entry["width_at"] = {}
            for t in CHECKPOINTS:
                k = _at(e.times, t) if t <= e.times[-1] + 1e-9 else None
                if k is None:
                    continue
                key = f"{t:g}"
                entry["risk_at"][key] = {q: float(e.risk[q][k]) for q in STATES}
                entry["width_at"][key] = {q: _number(widths[q][k]) for q in STATES}
            entry["objective_met_after_10s"] = {
                q: float(np.mean(e.risk[q][late] <= 1.0 - objectives[q])) if late.any() else None
                for q in STATES
            }
            every = np.all([e.risk[q][late] <= 1.0 - objectives[q] for q in STATES], axis=0)
            entry["all_met_after_10s"] = float(np.mean(every)) if late.any() else None
            end = float(e.times[-1])
            if end >= 180.0:  # the second minute against the last
                entry["risk_max"] = {
                    label: {q: float(e.risk[q][(e.times > a) & (e.times <= b)].max())
                            for q in STATES}
                    for label, (a, b) in (("60-120", (60.0, 120.0)),
                                          ("last 60", (end - 60.0, end)))
                }
        out["methods"][method] = entry
    return out


def _first_non_finite(estimate: Estimate) -> float | None:
    """The first instant with a NaN or infinite bound (a diverged filter), None if none."""
    bad = np.zeros(estimate.times.size, dtype=bool)
    for q in STATES:
        bad |= ~(np.isfinite(estimate.lower[q]) & np.isfinite(estimate.upper[q]))
    return float(estimate.times[np.argmax(bad)]) if bad.any() else None


def _number(value: float) -> float | None:
    return None if not math.isfinite(float(value)) else float(value)


def run_drive(study: CarStudy, methods: Sequence[str] = METHODS) -> dict[str, Run]:
    """Every method on the drive's log."""
    return {method: study.run(method) for method in methods}
