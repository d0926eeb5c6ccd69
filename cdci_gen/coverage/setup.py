"""What a coverage campaign runs: a model's scenario, its truth and its sensors.

A campaign needs, besides the model's predictor and scenario, a truth to
measure against and the sensors' windows. Every model whose scenario says
how its sensors read (``Sensor(..., rate=, half_width=)``) has one: the
truth simulator of :mod:`cdci_gen.simulation` draws each run's parameters,
initial state and sensor errors and integrates the model's own right-hand
side (:class:`SimulatedSetup`, docs/simulation.md). The railway keeps its
hand-made scenario (:data:`SIMULATORS`): the study's truth
(:mod:`cdci_gen.studies.railway.simulate`), the train on the embedded track
under its speed controller, one truth for every run.

The scenario is the model file's, with every sensor's stated risk set to the
campaign's per-reading risk ``R`` and every objective moved with it: an
objective of risk ``rho = R0^k`` in the model file, ``R0`` = 1e-4 the sensor
risk the model files' objectives are written for (the studies', and
``cdci-gen simulate``'s default; the railway: p and v at ``R0``, the slope at
``2 R0 = R0^0.925``, the accelerometers' combination at ``R0^1.5``),
becomes ``R^k``: at ``R = 1e-2``, p and v at 1e-2, the slope at 1.41e-2,
the acceleration at 1e-3, so the same candidates qualify as in the study.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from cdci_gen.coverage.laws import check_law, draw_errors
from cdci_gen.errors import InputFileError, ScenarioError
from cdci_gen.observer import Observer, Reading, Scenario
from cdci_gen.observer.lockstep import LockstepLog, LockstepObserver


def resolve_model(model: str | Path) -> Path:
    """The model file of ``model``: a path, or a built-in model's name (``railway``).

    Raises
    ------
    InputFileError
        Neither an existing path nor the name of a built-in model.
    """
    from cdci_gen.builtin import resolve_model_file

    path = resolve_model_file(model)
    if not path.is_file():
        raise InputFileError(str(path), "no such model file")
    return path


@dataclass(frozen=True)
class Channel:
    """One sensor of a campaign: what it measures and its reported window's half-width."""

    name: str
    quantity: str
    half: float


@dataclass
class Sample:
    """The data of a chunk of runs: their logs and their truths.

    Attributes
    ----------
    truth : mapping of str to ndarray, shape (K, N)
        True value of each scored quantity at the setup's instants, per run.
    log : LockstepLog
        The runs' logs, sharing every row but the bounds.
    kept : ndarray of bool, shape (R, N), optional
        Which rows of :attr:`log` each run's log has (a sensor with
        ``reads_while`` is silent in some runs at some times); None: all.
    """

    truth: Mapping[str, np.ndarray]
    log: LockstepLog
    kept: np.ndarray | None = None

    def groups(self) -> list[tuple[np.ndarray, LockstepLog]]:
        """The runs cut into groups whose logs have the same rows: each group's
        columns (ascending) and its :class:`LockstepLog`, groups in order of
        their first column (one group when every run has every row)."""
        log = self.log
        if self.kept is None or self.kept.all():
            return [(np.arange(log.runs), log)]
        patterns, first, which = np.unique(self.kept.T, axis=0, return_index=True,
                                           return_inverse=True)
        out = []
        for g in np.argsort(first, kind="stable").tolist():
            columns = np.flatnonzero(which.reshape(-1) == g)
            rows = np.flatnonzero(patterns[g])
            out.append((columns, LockstepLog(
                [log.times[r] for r in rows.tolist()], [log.channels[r] for r in rows.tolist()],
                [log.risks[r] for r in rows.tolist()],
                log.lower[np.ix_(rows, columns)], log.upper[np.ix_(rows, columns)],
            )))
        return out

    def readings(self, column: int) -> list[Reading]:
        """One run's log (column ``column``) as readings."""
        log = self.log
        lower = log.lower[:, column].tolist()
        upper = log.upper[:, column].tolist()
        kept = [True] * len(lower) if self.kept is None else self.kept[:, column].tolist()
        return [Reading(t, c, lo, hi, r) for t, c, lo, hi, r, k
                in zip(log.times, log.channels, lower, upper, log.risks, kept, strict=True) if k]


def misses(lower: np.ndarray, upper: np.ndarray, value: np.ndarray,
           period: float | None = None) -> np.ndarray:
    """True where ``[lower, upper]`` misses ``value``; for an angle of period ``period``,
    where it misses every copy ``value + k period`` (docs/observer.md, "Angles")."""
    if period is not None:
        value = lower + np.mod(value - lower, period)  # the least copy at or above lower
    return ~((lower <= value) & (value <= upper))


@dataclass
class CoverageSetup:
    """Everything fixed across the runs of a campaign.

    Attributes
    ----------
    model : str
        The model's name.
    predictor, scenario, tables
        What the observer is built from (the scenario's risks already the
        campaign's).
    risk : float
        Every sensor reading's stated risk.
    law : str
        The error law (:data:`cdci_gen.coverage.laws.LAWS`).
    narrow : float
        Each reported window is this fraction of the one calibrated to its
        stated risk (1: calibrated; below 1: overconfident on purpose).
    times : ndarray, shape (K,)
        Sensor instants (s).
    truth : mapping of str to ndarray, shape (K,)
        True value of each scored quantity (states and derived quantities).
    channels : tuple of Channel
    inputs : list of (time, channel, lower, upper, risk)
        Input rows, the same in every run.
    periods : mapping of str to float
        Scored quantities that are angles, with their period (none here).
    """

    model: str
    predictor: Any
    scenario: Scenario
    tables: Mapping[str, Any]
    risk: float
    law: str
    narrow: float
    times: np.ndarray
    truth: Mapping[str, np.ndarray]
    channels: tuple[Channel, ...]
    inputs: list[tuple[float, str, float, float, float]]
    periods: Mapping[str, float] = field(default_factory=dict)
    _order: list[tuple[float, int, int, int]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Rows sorted as the study's log: at a shared time inputs first, then
        # the sensors in declaration order. Entry: (time, rank, kind, index).
        order = [(float(t), 0, 0, j) for j, (t, *_rest) in enumerate(self.inputs)]
        for k, t in enumerate(self.times.tolist()):
            for c in range(len(self.channels)):
                order.append((float(t), 1 + c, 1, k * len(self.channels) + c))
        order.sort(key=lambda row: (row[0], row[1]))
        self._order = order

    @property
    def quantities(self) -> tuple[str, ...]:
        """The scored quantities: the states, then each measured derived quantity."""
        return tuple(self.predictor.states) + tuple(self.scenario.measured_derived)

    def run_rng(self, seed: int, run: int) -> np.random.Generator:
        """The generator of run ``run`` of a campaign seeded ``seed`` (independent of chunking)."""
        return np.random.default_rng([int(seed), int(run)])

    def draw(self, seed: int, runs: range) -> tuple[np.ndarray, np.ndarray]:
        """The sensor bounds of the given runs: lower, upper of shape (K, C, N)."""
        k, c = self.times.size, len(self.channels)
        lower = np.empty((k, c, len(runs)))
        upper = np.empty_like(lower)
        for col, run in enumerate(runs):
            rng = self.run_rng(seed, run)
            for j, channel in enumerate(self.channels):
                error = draw_errors(rng, self.law, channel.half, self.risk, k)
                half = channel.half * self.narrow
                value = self.truth[channel.quantity]
                lower[:, j, col] = value + (error - half)
                upper[:, j, col] = value + (error + half)
        return lower, upper

    def sample(self, seed: int, runs: range) -> Sample:
        """The given runs' logs and truths (one truth for every run)."""
        lower, upper = self.draw(seed, runs)
        truth = {q: np.broadcast_to(x[:, None], (x.size, len(runs)))
                 for q, x in self.truth.items()}
        return Sample(truth, self.lockstep_log(lower, upper))

    def lockstep_log(self, lower: np.ndarray, upper: np.ndarray) -> LockstepLog:
        """The runs' logs as one :class:`LockstepLog` (bounds of :meth:`draw`)."""
        n_runs = lower.shape[2]
        flat_lo = lower.reshape(-1, n_runs)
        flat_hi = upper.reshape(-1, n_runs)
        times, channels, risks, rows_lo, rows_hi = [], [], [], [], []
        for t, _rank, kind, index in self._order:
            times.append(t)
            if kind == 0:
                _, name, lo, hi, risk = self.inputs[index]
                channels.append(name)
                risks.append(risk)
                rows_lo.append(np.full(n_runs, lo))
                rows_hi.append(np.full(n_runs, hi))
            else:
                channels.append(self.channels[index % len(self.channels)].name)
                risks.append(self.risk)
                rows_lo.append(flat_lo[index])
                rows_hi.append(flat_hi[index])
        return LockstepLog(times, channels, risks, np.array(rows_lo), np.array(rows_hi))

    def readings(self, lower: np.ndarray, upper: np.ndarray, column: int) -> list[Reading]:
        """One run's log (column ``column`` of :meth:`draw`'s bounds) as readings."""
        flat_lo = lower[:, :, column].reshape(-1).tolist()
        flat_hi = upper[:, :, column].reshape(-1).tolist()
        out = []
        for t, _rank, kind, index in self._order:
            if kind == 0:
                out.append(Reading(*self.inputs[index]))
            else:
                name = self.channels[index % len(self.channels)].name
                out.append(Reading(t, name, flat_lo[index], flat_hi[index], self.risk))
        return out

    def observer(self) -> Observer:
        """A fresh one-run observer."""
        return Observer(self.predictor, self.scenario, tables=self.tables)

    def lockstep(self) -> LockstepObserver:
        """The lockstep observer (aware or intersection rule)."""
        return LockstepObserver(self.predictor, self.scenario, tables=self.tables)


def scaled_objectives(
    objectives: Mapping[str, float], base_risk: float, risk: float
) -> dict[str, float]:
    """Objectives moved with the sensor risk: see the module docstring.

    An objective of risk ``rho = base_risk ** k`` becomes ``risk ** k``,
    written with 3 significant digits (the decimal a user would write).
    """
    out = {}
    for name, level in objectives.items():
        rho = float(Decimal(1) - Decimal(repr(float(level))))  # the decimal the user wrote
        power = math.log(rho) / math.log(base_risk)
        out[name] = float(Decimal(1) - Decimal(f"{risk ** power:.3g}"))
    return out


def _railway(
    model_file: Path, risk: float, law: str, duration: float, correction: str, narrow: float
) -> CoverageSetup:
    from cdci_gen import load_predictor
    from cdci_gen.emit.locate import find_predictor
    from cdci_gen.model import load_model_file
    from cdci_gen.runtime.tables import Table
    from cdci_gen.studies.railway import simulate

    truth = _railway_truth(duration)
    namespace = load_model_file(model_file)
    predictor = load_predictor(find_predictor(model_file, namespace["model"]))
    scenario = namespace["scenario"]
    objectives = scaled_objectives(scenario.objectives, simulate.SENSOR_RISK, risk)
    scenario = scenario.with_correction(correction).with_objectives(objectives)
    channels = tuple(
        Channel(name, quantity, 0.5 * simulate.SENSOR_WINDOW[name])
        for name, quantity in simulate.SENSOR_QUANTITY.items()
    )
    inputs = [
        (float(t), "Fj", float(f), float(f), 0.0)
        for t, f in zip(truth.force_times, truth.force, strict=True)
    ]
    return CoverageSetup(
        model="railway",
        predictor=predictor,
        scenario=scenario,
        tables={"r": Table(*truth.track.table(), name="r")},
        risk=risk,
        law=law,
        narrow=narrow,
        times=truth.times,
        truth={q: truth.quantity(q) for q in ("p", "v", "alpha", "acceleration")},
        channels=channels,
        inputs=inputs,
    )


@lru_cache(maxsize=4)
def _railway_truth(duration: float):
    from cdci_gen.studies.railway.simulate import simulate_truth

    return simulate_truth(duration=duration)


SIMULATORS: dict[str, Callable[..., CoverageSetup]] = {"railway": _railway}
"""Hand-made truths by model name: ``f(model_file, risk, law, duration, correction, narrow)``;
every other model with a scenario runs on :class:`SimulatedSetup`."""


class SimulatedSetup:
    """A campaign on the truth simulator (:mod:`cdci_gen.simulation`): any model file.

    Each run draws its parameters, initial state and sensor errors from
    :meth:`run_rng` (docs/simulation.md), so a run's truth and log do not
    depend on how the campaign is cut into chunks; the runs of a chunk are
    integrated together.

    Attributes
    ----------
    model : str
        The model's name.
    predictor, scenario, tables
        What the observer is built from (objectives scaled to the risk).
    risk, law, narrow
        As for :class:`CoverageSetup`.
    plan : cdci_gen.simulation.Plan
    times : ndarray, shape (K,)
        Sensor instants (s): where the observer estimates.
    periods : mapping of str to float
        Scored quantities that are angles (a state a wrapped sensor reads,
        a wrapped derived quantity), with their period.
    """

    def __init__(self, model_file: Path, risk: float, law: str, duration: float,
                 correction: str, narrow: float,
                 tables: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        from cdci_gen import load_predictor
        from cdci_gen.emit.locate import find_predictor
        from cdci_gen.model import load_model_file
        from cdci_gen.simulation.run import DEFAULT_RISK, Plan

        namespace = load_model_file(model_file)
        model = namespace["model"]
        scenario = namespace.get("scenario")
        if scenario is None:
            raise ScenarioError(f"model '{model.name}' ({model_file}): the file defines no "
                                "scenario to audit")
        self.model = model.name
        self.plan = Plan(model, scenario, duration=duration,
                         truth_inputs=namespace.get("truth_inputs"), tables=tables)
        self.predictor = load_predictor(find_predictor(model_file, model))
        objectives = scaled_objectives(scenario.objectives, DEFAULT_RISK, risk)
        self.scenario = scenario.with_correction(correction).with_objectives(objectives)
        self.tables = dict(tables or {})
        self.risk, self.law, self.narrow = risk, law, narrow
        self.times = self.plan.instants
        self.periods = {s.state: s.period for s in scenario.sensors
                        if s.state is not None and s.period is not None}
        self.periods.update({d: p for d, p in self.plan.truth.derived_period.items()
                             if d in self.scenario.measured_derived})
        self._order = self._row_order()

    @property
    def quantities(self) -> tuple[str, ...]:
        """The scored quantities: the states, then each measured derived quantity."""
        return tuple(self.predictor.states) + tuple(self.scenario.measured_derived)

    def run_rng(self, seed: int, run: int) -> np.random.Generator:
        """The generator of run ``run`` of a campaign seeded ``seed`` (independent of chunking)."""
        return np.random.default_rng([int(seed), int(run)])

    def _row_order(self) -> tuple[list[float], list[str], list[float], np.ndarray]:
        """The log's rows, sorted as ``cdci-gen simulate`` writes them, as indices into the
        stacked sources (input updates' rows, then each channel's readings)."""
        plan = self.plan
        inputs = plan.truth.inputs
        rows = []
        source = 0
        for t in plan.input_times.tolist():
            for i, name in enumerate(inputs):
                rows.append((t, i, name, source))
                source += 1
        for c, channel in enumerate(plan.channels):
            for t in channel.times.tolist():
                rows.append((t, len(inputs) + c, channel.name, source))
                source += 1
        rows.sort(key=lambda row: (row[0], row[1]))
        times = [row[0] for row in rows]
        channels = [row[2] for row in rows]
        risks = [self.risk if row[1] >= len(inputs) else 0.0 for row in rows]
        return times, channels, risks, np.array([row[3] for row in rows], dtype=np.int64)

    def sample(self, seed: int, runs: range) -> Sample:
        """The given runs' truths (integrated together) and logs."""
        from cdci_gen.simulation.run import draw_readings, quantity_at, run_truths

        plan = self.plan
        rngs = [self.run_rng(seed, run) for run in runs]
        truths = run_truths(plan, rngs)
        readings = draw_readings(plan, truths, rngs, self.law, self.risk, self.narrow)
        n_runs = len(runs)
        updates, m = truths.input_lower.shape[:2]
        lower = np.concatenate([truths.input_lower.reshape(updates * m, n_runs),
                                *(lo for lo, _hi in readings)])
        upper = np.concatenate([truths.input_upper.reshape(updates * m, n_runs),
                                *(hi for _lo, hi in readings)])
        times, channels, risks, order = self._order
        input_risk = truths.input_risk.reshape(-1).tolist()
        risks = [input_risk[k] if k < updates * m else r
                 for k, r in zip(order.tolist(), risks, strict=True)]
        log = LockstepLog(times, channels, risks, lower[order], upper[order])
        truth = {q: quantity_at(plan, truths, q, self.times) for q in self.quantities}
        kept = ~np.isnan(log.lower)  # a silent sensor's rows (reads_while)
        return Sample(truth, log, None if kept.all() else kept)

    def observer(self) -> Observer:
        """A fresh one-run observer."""
        return Observer(self.predictor, self.scenario, tables=self.tables)

    def lockstep(self) -> LockstepObserver:
        """The lockstep observer (aware or intersection rule)."""
        return LockstepObserver(self.predictor, self.scenario, tables=self.tables)


def build_setup(
    model: str | Path,
    *,
    risk: float = 1e-2,
    law: str = "uniform",
    duration: float = 600.0,
    correction: str = "aware",
    narrow: float = 1.0,
    objectives: Mapping[str, float] | None = None,
    tables: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    validated: bool = False,
) -> CoverageSetup | SimulatedSetup:
    """The campaign's fixed parts for a model file or built-in model name.

    The railway without ``tables`` runs on its hand-made scenario
    (:data:`SIMULATORS`), every other model on the truth simulator.
    ``objectives`` replace the scaled objectives of the quantities they name;
    ``tables`` give the model's tables (breakpoints, values); ``validated``
    makes the observer predict with the validated mode.

    Raises
    ------
    InputFileError
        No such model.
    ScenarioError
        A sensor without rate or half-width, a table without data, a bad
        law, risk, duration, correction rule or narrowing factor.
    SimulationError
        A run's truth left the model's domain (raised when the runs are drawn).
    """
    check_law(law, risk)
    if not (math.isfinite(narrow) and 0.0 < narrow <= 1.0):
        raise ScenarioError(f"narrowing factor {narrow!r} is not in (0, 1]")
    if not (math.isfinite(duration) and duration >= 1.0):
        raise ScenarioError(f"duration {duration!r} s is below one sampling period")
    if correction not in ("aware", "paper", "intersection"):
        raise ScenarioError(f"unknown correction rule '{correction}'")
    model_file = resolve_model(model)
    from cdci_gen.model import load_model_file

    name = load_model_file(model_file)["model"].name
    simulator = None if tables else SIMULATORS.get(name)
    setup: CoverageSetup | SimulatedSetup
    if simulator is not None:
        setup = simulator(model_file, float(risk), law, float(duration), correction, float(narrow))
    else:
        setup = SimulatedSetup(model_file, float(risk), law, float(duration), correction,
                               float(narrow), tables)
    if objectives:
        unknown = sorted(set(objectives) - set(setup.scenario.objectives))
        if unknown:
            raise ScenarioError(
                f"objective for '{unknown[0]}': not an objective of the scenario "
                f"({', '.join(setup.scenario.objectives)})"
            )
        setup.scenario = setup.scenario.with_objectives(
            {**setup.scenario.objectives, **{k: float(v) for k, v in objectives.items()}}
        )
    if validated:
        setup.scenario = setup.scenario.with_validated()
    return setup
