"""The truth simulator: a model's own right-hand side, its scenario's sensors, a log.

One run (docs/simulation.md):

1. **Draws**, from the run's generator, in this order: every parameter
   uniform inside its scenario interval, every initial state uniform inside
   the scenario's initial box, then each sensor's errors.
2. **Inputs** from the model file's ``truth_inputs(t, x)`` (``x``: state name
   -> value), called at t = 0 and then every ``1 / input_rate`` s from half
   the fastest sensor's period on (so that no input change falls on that
   sensor's readings): it returns ``{input: (lower, upper)}`` or
   ``{input: (lower, upper, confidence)}``; the true input is the midpoint,
   held until the next call, and the log carries the interval (confidence
   1 unless given). Without ``truth_inputs`` every input is constant: the
   midpoint of the model's domain for it when both ends are finite (logged
   as that domain), else 0 (logged as the point 0).
3. **The truth** integrates dx/dt = f(x, u, theta) between consecutive event
   times (readings, input updates, the truth grid) with an embedded
   Dormand-Prince 5(4) pair, adaptive steps, error per step at most
   ``atol + rtol |x|`` in every state (defaults 1e-9 both; far inside any
   sensor window: tests/test_simulation.py checks it against scipy's
   DOP853 at rtol 1e-12). The true state must stay in the model's domain and
   every table argument within its breakpoints, at every accepted step, or
   the run stops with a :class:`~cdci_gen.errors.SimulationError`.
4. **Readings**: sensor ``s`` reads at ``k / rate`` s, k = 1, 2, ..., up to
   the duration; the value ``x`` (a state, or a ``Derived`` quantity's
   ``measures`` with the input in effect) plus an error ``e`` of the chosen
   law (:mod:`cdci_gen.coverage.laws`: ``P(|e| > half_width) = risk``
   exactly), reported as ``[x + e - h, x + e + h]``, ``h = half_width``, at
   confidence ``1 - risk``. A wrapped sensor (``period=P``) reports the
   centre's representative in ``(-P/2, P/2]``.

Many runs integrate together (every state an array over the runs, one
shared step size), which is how a coverage campaign uses it; one run uses
Python floats.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from cdci_gen.errors import ScenarioError, SimulationError
from cdci_gen.simulation.rhs import TableData, TruthModel, wrap

DEFAULT_RISK = 1e-4
"""Stated risk of each simulated reading (the built-in studies' sensors)."""

DEFAULT_INPUT_RATE = 10.0
"""Input updates per second (Hz) when not given: this, or the fastest sensor's rate if slower."""

RTOL = 1e-9
"""Relative error allowed per integration step."""

ATOL = 1e-9
"""Absolute error allowed per integration step (every state, its own unit)."""

MAX_STEPS = 10_000_000
"""Integration steps allowed in one simulation (a stiff or blowing-up model stops there)."""

# Dormand-Prince 5(4) (Hairer, Norsett & Wanner, Solving ODEs I, table 5.2): stage
# coefficients A_sj, the 5th-order weights B_j (= A_7j, first same as last) and the
# error weights E_j (5th minus 4th order).
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525,
                                -1 / 40)


def _dormand_prince(f: Callable[[list[Any]], list[Any]], x: list[Any], k1: list[Any],
                    h: Any) -> tuple[list[Any], list[Any], list[Any]]:
    """One Dormand-Prince 5(4) step of size ``h`` from ``x`` (with ``k1 = f(x)``).

    Returns the 5th-order solution, its rates (the next step's k1) and the
    error estimate, per state (floats, or arrays over runs with ``h`` an array).
    """
    k2 = f([a + h * (_A21 * b1) for a, b1 in zip(x, k1, strict=True)])
    k3 = f([a + h * (_A31 * b1 + _A32 * b2) for a, b1, b2 in zip(x, k1, k2, strict=True)])
    k4 = f([a + h * (_A41 * b1 + _A42 * b2 + _A43 * b3)
            for a, b1, b2, b3 in zip(x, k1, k2, k3, strict=True)])
    k5 = f([a + h * (_A51 * b1 + _A52 * b2 + _A53 * b3 + _A54 * b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)])
    k6 = f([a + h * (_A61 * b1 + _A62 * b2 + _A63 * b3 + _A64 * b4 + _A65 * b5)
            for a, b1, b2, b3, b4, b5 in zip(x, k1, k2, k3, k4, k5, strict=True)])
    new = [a + h * (_B1 * b1 + _B3 * b3 + _B4 * b4 + _B5 * b5 + _B6 * b6)
           for a, b1, b3, b4, b5, b6 in zip(x, k1, k3, k4, k5, k6, strict=True)]
    k7 = f(new)
    error = [h * (_E1 * b1 + _E3 * b3 + _E4 * b4 + _E5 * b5 + _E6 * b6 + _E7 * b7)
             for b1, b3, b4, b5, b6, b7 in zip(k1, k3, k4, k5, k6, k7, strict=True)]
    return new, k7, error


@dataclass(frozen=True)
class Channel:
    """A simulated sensor: what it reads, how often and how wide.

    Attributes
    ----------
    name : str
    quantity : str
        The state or derived quantity it reads.
    state : int or None
        Index of that state (None for a derived quantity).
    rate : float
        Readings per second (Hz).
    half : float
        Half-width of its window.
    period : float or None
        Readings wrapped into ``(-period/2, period/2]``.
    times : ndarray
        Its reading times (s).
    reads_while : tuple of (str, float, float)
        It reads only while each named quantity is in ``[lower, upper]``.
    """

    name: str
    quantity: str
    state: int | None
    rate: float
    half: float
    period: float | None
    times: np.ndarray
    reads_while: tuple[tuple[str, float, float], ...] = ()


InputsFunction = Callable[[float, Mapping[str, Any]], Mapping[str, Sequence[Any]]]


class Plan:
    """What every run of one simulation shares: model, sensors, schedule.

    Parameters
    ----------
    model : cdci_gen.Model
    scenario : cdci_gen.observer.Scenario
        Every sensor with ``rate`` and ``half_width``.
    duration : float
        Seconds, > 0.
    truth_inputs : callable or mapping or None
        ``truth_inputs(t, x)`` (see the module docstring), a constant
        ``{input: (lower, upper)}``, or None for the default.
    tables : mapping of str to (breakpoints, values) or Table
    input_rate : float, optional
        Input updates per second (default :data:`DEFAULT_INPUT_RATE` or
        the fastest sensor's rate if slower).
    rtol, atol : float
        Integration tolerances (per step).

    Raises
    ------
    ScenarioError
        A sensor without rate or half-width, a bad duration, rate, table or
        tolerance.
    """

    def __init__(
        self, model: Any, scenario: Any, *, duration: float,
        truth_inputs: InputsFunction | Mapping[str, Sequence[float]] | None = None,
        tables: Mapping[str, Any] | None = None, input_rate: float | None = None,
        rtol: float = RTOL, atol: float = ATOL,
    ) -> None:
        duration = _positive(duration, "duration")
        for value, what in ((rtol, "rtol"), (atol, "atol")):
            _positive(value, what)
        self.model = model
        self.scenario = scenario
        self.duration = duration
        self.rtol, self.atol = float(rtol), float(atol)
        data = {name: TableData.of(name, value) for name, value in (tables or {}).items()}
        self.truth = TruthModel(model, data)
        if not scenario.sensors:
            raise ScenarioError(f"model '{model.name}': the scenario has no sensor to simulate")
        channels = []
        for sensor in scenario.sensors:
            for field_name, what in (("rate", "rate"), ("half_width", "half_width")):
                if getattr(sensor, field_name, None) is None:
                    raise ScenarioError(
                        f"sensor '{sensor.name}' has no {what}= (needed to simulate it: "
                        f"Sensor('{sensor.name}', ..., rate=HZ, half_width=H))"
                    )
            count = math.floor(duration * sensor.rate * (1 + 1e-12))
            times = np.arange(1, count + 1) / sensor.rate
            state = self.truth.states.index(sensor.state) if sensor.state is not None else None
            period = sensor.period
            if sensor.derived is not None:
                period = self.truth.derived_period.get(sensor.derived)
            channels.append(Channel(sensor.name, sensor.quantity, state, float(sensor.rate),
                                    float(sensor.half_width), period, times,
                                    tuple(getattr(sensor, "reads_while", ()))))
        self.channels = tuple(channels)
        fastest = max(c.rate for c in self.channels)
        if input_rate is None:
            input_rate = min(DEFAULT_INPUT_RATE, fastest)
        input_rate = _positive(input_rate, "input rate")
        self.inputs_function = _inputs_function(model, truth_inputs)
        if self.inputs_function is None or not self.truth.inputs:
            self.input_times = np.array([0.0])
        else:
            offset = 0.5 / fastest
            count = math.floor((duration - offset) * input_rate * (1 - 1e-12)) + 1
            later = offset + np.arange(max(count, 0)) / input_rate
            self.input_times = np.concatenate([[0.0], later[later < duration]])
        self.truth_times = np.arange(math.floor(duration * fastest * (1 + 1e-12)) + 1) / fastest
        self.instants = np.unique(np.concatenate([c.times for c in self.channels]))
        self.events = np.unique(np.concatenate(
            [self.instants, self.input_times, self.truth_times, [0.0]]
        ))
        self.events = self.events[self.events <= duration * (1 + 1e-12)]
        self._constant = _constant_inputs(model, truth_inputs, self.truth.inputs)
        self._by_run = False

    @property
    def fastest_rate(self) -> float:
        """The fastest sensor's rate (Hz): the truth grid's."""
        return max(c.rate for c in self.channels)

    def inputs_at(self, t: float, x: Mapping[str, Any], runs: int) -> list[tuple[Any, Any, float]]:
        """The logged (lower, upper, risk) of every input at time ``t`` for the state ``x``.

        Over many runs ``truth_inputs`` is called once with arrays; a function
        written for floats only (``min``, ``math.sin`` of a state) is then called
        run by run, for the rest of the simulation.
        """
        if self.inputs_function is None:
            return self._constant
        if runs > 1 and not self._by_run:
            try:
                given = self.inputs_function(t, x)
                return _check_inputs(self.model.name, self.truth.inputs, given, t, runs)
            except (TypeError, ValueError, SimulationError):
                self._by_run = True
        if runs > 1:
            rows = [self._call(t, {s: float(v[r]) for s, v in x.items()}, 1) for r in range(runs)]
            out = []
            for i in range(len(self.truth.inputs)):
                lower = np.array([row[i][0] for row in rows], dtype=float).reshape(runs)
                upper = np.array([row[i][1] for row in rows], dtype=float).reshape(runs)
                risks = {row[i][2] for row in rows}
                if len(risks) > 1:
                    raise SimulationError(
                        f"model '{self.model.name}': truth_inputs at t = {t!r}: input "
                        f"'{self.truth.inputs[i]}' has confidences that differ between runs"
                    )
                out.append((lower, upper, risks.pop()))
            return out
        return self._call(t, x, runs)

    def _call(self, t: float, x: Mapping[str, Any], runs: int) -> list[tuple[Any, Any, float]]:
        try:
            given = self.inputs_function(t, x)
        except Exception as error:  # the user's function: say where it failed, in one line
            raise SimulationError(
                f"model '{self.model.name}': truth_inputs({t!r}, x) raised "
                f"{type(error).__name__}: {error}"
            ) from None
        return _check_inputs(self.model.name, self.truth.inputs, given, t, runs)


def _positive(value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f"{what} {value!r} is not a number")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{what} {value!r} is not a number") from None
    if not (math.isfinite(number) and number > 0.0):
        raise ScenarioError(f"{what} {value!r} is not a positive finite number")
    return number


def _inputs_function(model: Any, given: Any) -> InputsFunction | None:
    if given is None or isinstance(given, Mapping):
        return None
    if not callable(given):
        raise ScenarioError(f"truth inputs {given!r}: give truth_inputs(t, x) or a mapping")
    return given


def _constant_inputs(model: Any, given: Any, inputs: tuple[str, ...]) -> list:
    if isinstance(given, Mapping):
        return _check_inputs(model.name, inputs, given, 0.0, 1)
    out = []
    for symbol in model.inputs:
        lo, hi = (float(end) for end in model.domain.get(symbol, (-math.inf, math.inf)))
        if math.isfinite(lo) and math.isfinite(hi):
            out.append((lo, hi, 0.0))
        else:
            out.append((0.0, 0.0, 0.0))
    return out


def _check_inputs(
    name: str, inputs: tuple[str, ...], given: Any, t: float, runs: int
) -> list[tuple[Any, Any, float]]:
    where = f"model '{name}': truth_inputs at t = {t!r}"
    if not isinstance(given, Mapping):
        raise SimulationError(f"{where} returned {type(given).__name__}, not a mapping "
                              "{input: (lower, upper)}")
    unknown = sorted(set(map(str, given)) - set(inputs))
    if unknown:
        raise SimulationError(f"{where}: '{unknown[0]}' is not an input of the model")
    out = []
    for input_name in inputs:
        if input_name not in given:
            raise SimulationError(f"{where}: no interval for input '{input_name}'")
        value = given[input_name]
        if isinstance(value, str) or not isinstance(value, Sequence) or len(value) not in (2, 3):
            raise SimulationError(f"{where}: input '{input_name}': {value!r} is not "
                                  "(lower, upper) or (lower, upper, confidence)")
        if runs == 1 and isinstance(value[0], float | int) and isinstance(value[1], float | int):
            lo, hi = float(value[0]), float(value[1])  # one run's floats: no numpy needed
            finite, ordered = math.isfinite(lo) and math.isfinite(hi), lo <= hi
        else:
            lo = np.broadcast_to(np.asarray(value[0], dtype=float), (runs,))
            hi = np.broadcast_to(np.asarray(value[1], dtype=float), (runs,))
            finite = bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))
            ordered = not np.any(lo > hi)
        if not finite:
            raise SimulationError(f"{where}: input '{input_name}' has a bound that is not finite")
        if not ordered:
            raise SimulationError(f"{where}: input '{input_name}': lower bound above upper")
        risk = 0.0
        if len(value) == 3:
            confidence = float(value[2])
            if not 0.0 < confidence <= 1.0:
                raise SimulationError(f"{where}: input '{input_name}': confidence "
                                      f"{confidence!r} is not in (0, 1]")
            risk = _risk_of(confidence)
        out.append((lo, hi, risk))
    return out


@lru_cache(maxsize=256)
def _risk_of(confidence: float) -> float:
    """``1 - confidence`` from the confidence's shortest decimal text, exactly."""
    from decimal import Decimal

    return float(Decimal(1) - Decimal(repr(confidence)))


@dataclass
class Runs:
    """The truths of N runs of one plan.

    Attributes
    ----------
    parameters : ndarray, shape (p, N)
        The drawn parameters.
    initial : ndarray, shape (n, N)
        The drawn initial states.
    states : ndarray, shape (E, n, N)
        The true state at every event time of the plan (``plan.events``).
    input_lower, input_upper : ndarray, shape (U, m, N)
        The logged input intervals at ``plan.input_times``.
    input_risk : ndarray, shape (U, m)
    input_true : ndarray, shape (U, m, N)
        The true (midpoint) inputs, held from each update to the next.
    """

    parameters: np.ndarray
    initial: np.ndarray
    states: np.ndarray
    input_lower: np.ndarray
    input_upper: np.ndarray
    input_risk: np.ndarray
    input_true: np.ndarray


def draw_priors(plan: Plan, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One run's parameters and initial state, uniform inside their scenario intervals."""
    scenario = plan.scenario
    theta = np.array([rng.uniform(scenario.parameters[q].lower, scenario.parameters[q].upper)
                      for q in plan.truth.parameters])
    x0 = np.array([rng.uniform(scenario.initial[s].lower, scenario.initial[s].upper)
                   for s in plan.truth.states])
    return theta, x0


def run_truths(plan: Plan, rngs: Sequence[np.random.Generator]) -> Runs:
    """Draw and integrate the truths of ``len(rngs)`` runs together.

    Each generator draws its run's parameters and initial state
    (:func:`draw_priors`) and is then ready for the run's sensor errors.

    Raises
    ------
    SimulationError
        A truth left the model's domain or a table's breakpoints, became
        undefined, or the integration took more than :data:`MAX_STEPS`.
    """
    truth = plan.truth
    runs = len(rngs)
    draws = [draw_priors(plan, rng) for rng in rngs]
    theta_all = np.array([d[0] for d in draws]).T.reshape(len(truth.parameters), runs)
    x0_all = np.array([d[1] for d in draws]).T.reshape(len(truth.states), runs)
    scalar = runs == 1
    rhs = truth.rhs_math if scalar else truth.rhs_numpy

    def values(array: np.ndarray) -> list[Any]:
        return [float(v[0]) for v in array] if scalar else [v.copy() for v in array]

    x = values(x0_all)
    theta = values(theta_all)
    n, m = len(truth.states), len(truth.inputs)
    events = plan.events
    states = np.empty((events.size, n, runs))
    updates = plan.input_times.size
    input_lower = np.empty((updates, m, runs))
    input_upper = np.empty_like(input_lower)
    input_true = np.empty_like(input_lower)
    input_risk = np.zeros((updates, m))
    update_at = {float(t): j for j, t in enumerate(plan.input_times.tolist())}
    checker = _Checker(plan, runs)
    stepper = _Stepper(rhs, n, plan.rtol, plan.atol, scalar, checker)
    u: list[Any] = []
    step = None
    for e, t in enumerate(events.tolist()):
        if e > 0:
            step = stepper.span(x, u, theta, events[e - 1], t, step)
            x = stepper.x
        else:
            checker.check(x, [None] * m, 0.0)
        states[e] = np.array(x, dtype=float).reshape(n, runs)
        j = update_at.get(t)
        if j is not None:
            named = {s: x[i] for i, s in enumerate(truth.states)}
            rows = plan.inputs_at(t, named, runs)
            for i, (lo, hi, risk) in enumerate(rows):
                input_lower[j, i] = lo
                input_upper[j, i] = hi
                input_risk[j, i] = risk
                input_true[j, i] = 0.5 * (np.asarray(lo) + np.asarray(hi))
            u = [float(input_true[j, i, 0]) if scalar else input_true[j, i].copy()
                 for i in range(m)]
            checker.check(x, u, t)
    return Runs(theta_all, x0_all, states, input_lower, input_upper, input_risk, input_true)


class _Checker:
    """The truth stays in the domain, table arguments within their breakpoints, values finite."""

    def __init__(self, plan: Plan, runs: int) -> None:
        self.plan = plan
        self.runs = runs
        truth = plan.truth
        self.domain = [(i, lo, hi) for i, (lo, hi) in truth.domain.items()
                       if math.isfinite(lo) or math.isfinite(hi)]
        self.tables = [(name, kind, index, float(truth.tables[name].x[0]),
                        float(truth.tables[name].x[-1]))
                       for name, (kind, index) in truth.table_arguments.items()]

    def check(self, x: list[Any], u: list[Any], t: float) -> None:
        """Raise :class:`SimulationError` unless the state ``x`` at ``t`` is admissible."""
        if self.runs == 1 and isinstance(x[0], float):
            if (all(map(math.isfinite, x))
                    and all(lo <= x[i] <= hi for i, lo, hi in self.domain)
                    and all(lo <= (x[k] if kind == "state" else u[k]) <= hi
                            for _n, kind, k, lo, hi in self.tables
                            if kind == "state" or u[k] is not None)):
                return
        self._explain(x, u, t)

    def _explain(self, x: list[Any], u: list[Any], t: float) -> None:
        model = self.plan.truth.name
        for i, value in enumerate(x):
            if not np.all(np.isfinite(value)):
                raise SimulationError(f"model '{model}': the true {self.plan.truth.states[i]} "
                                      f"is not finite at t = {t:.6g} s")
        for i, lo, hi in self.domain:
            bad = np.asarray((x[i] < lo) | (x[i] > hi))
            if np.any(bad):
                value = float(np.asarray(x[i]).reshape(-1)[np.argmax(bad.reshape(-1))])
                raise SimulationError(
                    f"model '{model}': the true {self.plan.truth.states[i]} = {value:.6g} left "
                    f"its domain [{lo:g}, {hi:g}] at t = {t:.6g} s (truth_inputs must keep the "
                    "vehicle in the model's domain)"
                )
        for name, kind, index, lo, hi in self.tables:
            value = x[index] if kind == "state" else u[index]
            if value is None:
                continue
            if np.any((value < lo) | (value > hi)):
                raise SimulationError(
                    f"model '{model}': table '{name}' needed at "
                    f"{self.plan.truth.states[index] if kind == 'state' else 'its input'} "
                    f"outside its breakpoints [{lo:g}, {hi:g}] at t = {t:.6g} s"
                )


class _Stepper:
    """Adaptive Dormand-Prince 5(4) steps over one span, inputs held."""

    def __init__(self, rhs: Callable[..., Any], n: int, rtol: float, atol: float, scalar: bool,
                 checker: _Checker) -> None:
        self.rhs, self.n, self.rtol, self.atol = rhs, n, rtol, atol
        self.scalar = scalar
        self.checker = checker
        self.steps = 0
        self.x: list[Any] = []

    def _f(self, x: list[Any], u: list[Any], theta: list[Any], t: Any) -> list[Any]:
        try:
            if self.scalar:
                return [float(v) for v in self.rhs(*x, *u, *theta)]
            with np.errstate(all="ignore"):
                out = self.rhs(*x, *u, *theta)
        except (ValueError, ZeroDivisionError, OverflowError) as error:
            raise SimulationError(
                f"model '{self.checker.plan.truth.name}': the right-hand side is undefined "
                f"at t = {float(np.min(t)):.6g} s ({error})"
            ) from None
        runs = self.checker.runs
        return [np.broadcast_to(np.asarray(v, dtype=float), (runs,)) for v in out]

    def span(self, x: list[Any], u: list[Any], theta: list[Any], t0: float, t1: float,
             step: Any) -> Any:
        """Integrate from t0 to t1 (into ``self.x``); returns the step size(s) to try next.

        Over many runs each run has its own steps (its own error control), so
        a run's truth does not depend on the other runs integrated with it.
        """
        if not self.scalar:
            return self._span_runs(x, u, theta, t0, t1, step)
        h = min(t1 - t0, 1e-3) if step is None else step
        t = t0

        def f(state: list[Any]) -> list[Any]:
            return self._f(state, u, theta, t)

        k1 = f(x)
        while t < t1:
            if t + h >= t1 or t1 - (t + h) < 1e-12 * max(1.0, abs(t1)):
                h_try, last = t1 - t, True
            else:
                h_try, last = h, False
            new, k7, estimate = _dormand_prince(f, x, k1, h_try)
            error = self._norm(estimate, x, new)
            self.steps += 1
            if self.steps > MAX_STEPS:
                raise SimulationError(
                    f"model '{self.checker.plan.truth.name}': more than {MAX_STEPS} integration "
                    f"steps by t = {t:.6g} s (a stiff or diverging truth)"
                )
            if error <= 1.0:
                t = t1 if last else t + h_try
                x = new
                k1 = k7
                self.checker.check(x, u, t)
                if not last or h_try >= h:
                    h = h_try * (5.0 if error == 0.0 else min(5.0, 0.9 * error ** -0.2))
            else:
                if not math.isfinite(error) and h_try < 1e-12 * max(1.0, abs(t)):
                    self.checker.check(new, u, t + h_try)  # names the state that is not finite
                    raise SimulationError(
                        f"model '{self.checker.plan.truth.name}': the truth is undefined after "
                        f"t = {t:.6g} s"
                    )
                h = h_try * (0.2 if not math.isfinite(error) else max(0.2, 0.9 * error ** -0.2))
        self.x = x
        return h

    def _span_runs(self, x: list[np.ndarray], u: list[Any], theta: list[Any], t0: float,
                   t1: float, step: np.ndarray | None) -> np.ndarray:
        """:meth:`span` over N runs: per-run step sizes, accepted or rejected run by run."""
        runs = self.checker.runs
        h = np.full(runs, min(t1 - t0, 1e-3)) if step is None else step.copy()
        t = np.full(runs, t0)

        def f(state: list[Any]) -> list[Any]:
            return self._f(state, u, theta, t0)

        k1 = f(x)
        n = self.n
        near = 1e-12 * max(1.0, abs(t1))
        while True:
            remaining = t1 - t
            active = remaining > 0.0
            if not active.any():
                break
            last = h >= remaining - near
            h_try = np.where(active, np.where(last, remaining, h), 0.0)
            new, k7, estimate = _dormand_prince(f, x, k1, h_try)
            with np.errstate(all="ignore"):
                error = np.zeros(runs)
                for e, a, b in zip(estimate, x, new, strict=True):
                    ratio = np.abs(e) / (self.atol + self.rtol * np.maximum(np.abs(a), np.abs(b)))
                    error = np.where(ratio <= error, error, ratio)  # NaN propagates
            self.steps += 1
            if self.steps > MAX_STEPS:
                raise SimulationError(
                    f"model '{self.checker.plan.truth.name}': more than {MAX_STEPS} integration "
                    f"steps by t = {float(np.min(t)):.6g} s (a stiff or diverging truth)"
                )
            accept = active & (error <= 1.0)
            finite = np.isfinite(error)
            stuck = active & ~finite & (h_try < 1e-12 * np.maximum(1.0, np.abs(t)))
            if stuck.any():
                self.checker.check(new, u, float(np.min(t)))  # names a state that is not finite
                raise SimulationError(
                    f"model '{self.checker.plan.truth.name}': the truth is undefined after "
                    f"t = {float(np.min(t[stuck])):.6g} s"
                )
            x = [np.where(accept, new[i], x[i]) for i in range(n)]
            k1 = [np.where(accept, k7[i], k1[i]) for i in range(n)]
            t = np.where(accept, np.where(last, t1, t + h_try), t)
            if accept.any():
                self.checker.check(x, u, float(np.min(t)))
            with np.errstate(all="ignore"):
                factor = np.where(finite, 0.9 * error ** -0.2, 0.2)
                grown = h_try * np.where(error == 0.0, 5.0, np.minimum(5.0, factor))
                shrunk = h_try * np.maximum(0.2, np.where(finite, factor, 0.2))
            h = np.where(accept, np.where(~last | (h_try >= h), grown, h),
                         np.where(active, shrunk, h))
        self.x = x
        return h

    def _norm(self, error: list[float], x: list[float], new: list[float]) -> float:
        worst = 0.0
        for e, a, b in zip(error, x, new, strict=True):
            ratio = abs(e) / (self.atol + self.rtol * max(abs(a), abs(b)))
            if not ratio <= worst:
                worst = ratio
        return worst


def quantity_at(plan: Plan, runs: Runs, quantity: str, times: np.ndarray) -> np.ndarray:
    """True values of a state or derived quantity at ``times`` (event times), shape (K, N).

    A derived quantity is evaluated with the input in effect at each time
    (the one set by an update at that very time, if any).
    """
    truth = plan.truth
    at = np.searchsorted(plan.events, times)
    if quantity in truth.states:
        return runs.states[at, truth.states.index(quantity), :]
    function = truth.derived_numpy[quantity]
    update = np.searchsorted(plan.input_times, times, side="right") - 1
    x = runs.states[at]  # (K, n, N)
    u = runs.input_true[update]  # (K, m, N)
    theta = np.broadcast_to(runs.parameters[None], (times.size, *runs.parameters.shape))
    with np.errstate(all="ignore"):
        value = function(*np.moveaxis(x, 1, 0), *np.moveaxis(u, 1, 0), *np.moveaxis(theta, 1, 0))
    return np.broadcast_to(np.asarray(value, dtype=float), (times.size, x.shape[2])).copy()


def draw_readings(
    plan: Plan, runs: Runs, rngs: Sequence[np.random.Generator], law: str, risk: float,
    narrow: float = 1.0,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every channel's reported windows, ``(lower, upper)`` of shape (K_c, N).

    Run ``i``'s errors come from ``rngs[i]`` after its priors, channel by
    channel in declaration order (:func:`cdci_gen.coverage.laws.draw_errors`).
    ``narrow`` < 1 reports each window that fraction of its half-width (an
    overconfident sensor, for coverage's ``--narrow``). Where a channel's
    ``reads_while`` does not hold (the sensor is silent) both bounds are NaN:
    no reading.
    """
    from cdci_gen.coverage.laws import draw_errors

    out = []
    errors = [[draw_errors(rng, law, c.half, risk, c.times.size) for c in plan.channels]
              for rng in rngs]
    for index, channel in enumerate(plan.channels):
        value = quantity_at(plan, runs, channel.quantity, channel.times)
        error = np.stack([errors[r][index] for r in range(len(rngs))], axis=1)
        centre = value + error
        if channel.period is not None:
            centre = wrap(centre, channel.period)
        half = channel.half * narrow
        lower, upper = centre - half, centre + half
        for name, lo, hi in channel.reads_while:
            at = quantity_at(plan, runs, name, channel.times)
            silent = ~((lo <= at) & (at <= hi))
            lower[silent] = np.nan
            upper[silent] = np.nan
        out.append((lower, upper))
    return out


def log_rows(
    plan: Plan, runs: Runs, readings: list[tuple[np.ndarray, np.ndarray]], risk: float,
    column: int = 0,
) -> list[tuple[float, str, float, float, float]]:
    """One run's log as ``(time, channel, lower, upper, risk)`` rows, in time order.

    At a shared time the inputs come first, then the sensors in declaration
    order; a silent sensor's reading (NaN bounds, ``reads_while``) is left out.
    """
    rows: list[tuple[float, int, str, float, float, float]] = []
    for j, t in enumerate(plan.input_times.tolist()):
        for i, name in enumerate(plan.truth.inputs):
            rows.append((t, i, name, float(runs.input_lower[j, i, column]),
                         float(runs.input_upper[j, i, column]), float(runs.input_risk[j, i])))
    rank = len(plan.truth.inputs)
    for c, channel in enumerate(plan.channels):
        lower, upper = readings[c]
        for k, t in enumerate(channel.times.tolist()):
            lo, hi = float(lower[k, column]), float(upper[k, column])
            if lo == lo:  # not NaN: the sensor read
                rows.append((t, rank + c, channel.name, lo, hi, risk))
    rows.sort(key=lambda row: (row[0], row[1]))
    return [(t, name, lo, hi, r) for t, _rank, name, lo, hi, r in rows]


@dataclass
class Simulation:
    """One simulated run: its truth and its log.

    Attributes
    ----------
    model : str
    times : ndarray
        The truth grid (s): every ``1 / rate`` of the fastest sensor, from 0.
    truth : dict of str to ndarray
        Each state at ``times``, in model order.
    parameters, initial : dict of str to float
        The drawn parameters and initial state.
    rows : list of (time, channel, lower, upper, risk)
        The log, in time order.
    inputs : tuple of str
        The model's inputs (the log's input channels).
    """

    model: str
    times: np.ndarray
    truth: dict[str, np.ndarray]
    parameters: dict[str, float]
    initial: dict[str, float]
    rows: list[tuple[float, str, float, float, float]]
    inputs: tuple[str, ...] = ()

    def write_log(self, path: str | Path) -> Path:
        """Write the log in the observer's CSV format (docs/observer.md), atomically.

        The confidence is ``1 - risk`` in exact decimal from the risk's shortest
        text (0.9999 for 1e-4), which the observer reads back as exactly this risk.
        """
        return _write(path, ["time", "channel", "lower", "upper", "confidence"], (
            [repr(t), channel, repr(lo), repr(hi), _confidence(risk)]
            for t, channel, lo, hi, risk in self.rows
        ))

    def write_truth(self, path: str | Path) -> Path:
        """Write ``time`` and one column per state at :attr:`times`, atomically."""
        states = list(self.truth)
        return _write(path, ["time", *states], (
            [repr(float(t)), *(repr(float(self.truth[s][k])) for s in states)]
            for k, t in enumerate(self.times)
        ))


def _confidence(risk: float) -> str:
    from decimal import Decimal, localcontext

    if risk == 0.0:
        return "1"
    with localcontext() as exact:
        exact.prec = 400  # 1 - 1e-300 keeps every digit: a risk never rounds to 0
        return format(Decimal(1) - Decimal(repr(float(risk))), "f")


def _write(path: str | Path, header: list[str], rows: Any) -> Path:
    import csv
    import os

    from cdci_gen.errors import InputFileError
    from cdci_gen.files import temporary_beside

    target = Path(path)
    try:
        descriptor, temporary = temporary_beside(target)
    except OSError as error:
        raise InputFileError(str(target), f"cannot be written: {error.strerror}") from None
    try:
        with open(descriptor, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(header)
            writer.writerows(rows)
        os.replace(temporary, target)
    except IsADirectoryError:
        Path(temporary).unlink(missing_ok=True)
        raise InputFileError(str(target), "is a folder: give a file name to write") from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return target


def load(model: Any, scenario: Any = None, inputs: Any = None) -> tuple[Any, Any, Any]:
    """(model, scenario, truth inputs) from a model file, a built-in name or a Model.

    ``scenario`` and ``inputs`` override the file's ``scenario`` and
    ``truth_inputs``.
    """
    from cdci_gen.model import Model, load_model_file

    if isinstance(model, Model):
        if scenario is None:
            raise ScenarioError(f"model '{model.name}': give scenario= to simulate a Model")
        return model, scenario, inputs
    namespace = load_model_file(model)
    scenario = scenario if scenario is not None else namespace.get("scenario")
    if scenario is None:
        raise ScenarioError(f"model '{namespace['model'].name}' ({model}): the file defines "
                            "no scenario to simulate")
    return namespace["model"], scenario, inputs if inputs is not None else namespace.get(
        "truth_inputs")


def simulate(
    model: Any, *, duration: float, seed: int = 0, inputs: Any = None, law: str = "uniform",
    risk: float = DEFAULT_RISK, tables: Mapping[str, Any] | None = None, scenario: Any = None,
    input_rate: float | None = None, rtol: float = RTOL, atol: float = ATOL,
) -> Simulation:
    """Simulate one run of a model with a scenario: its truth and its log.

    Parameters
    ----------
    model : str, path or cdci_gen.Model
        A model file, a built-in model's name, or a ``Model`` (then give
        ``scenario``).
    duration : float
        Seconds.
    seed : int
        The run draws from ``numpy.random.default_rng(seed)``.
    inputs : callable or mapping, optional
        ``truth_inputs(t, x)`` or constant ``{input: (lower, upper)}``
        (default: the model file's ``truth_inputs``, else the documented
        constant default).
    law : {"uniform", "gaussian", "student", "skew"}
        The sensors' error law (docs/coverage.md).
    risk : float
        Each reading's stated risk, in (0, 1) (default 1e-4).
    tables : mapping, optional
        ``{name: (breakpoints, values)}`` for every table of the model.
    scenario : Scenario, optional
        Replaces the file's scenario.
    input_rate, rtol, atol
        See :class:`Plan`.

    Raises
    ------
    ScenarioError, InputFileError, ModelError, SimulationError
        Bad settings, a bad model file, a truth that leaves the model's domain.
    """
    from cdci_gen.coverage.laws import check_law

    if isinstance(risk, bool) or not isinstance(risk, int | float):
        raise ScenarioError(f"per-reading risk {risk!r} is not in (0, 1)")
    check_law(law, risk)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ScenarioError(f"seed {seed!r} is not a whole number >= 0")
    model, scenario, truth_inputs = load(model, scenario, inputs)
    plan = Plan(model, scenario, duration=duration, truth_inputs=truth_inputs, tables=tables,
                input_rate=input_rate, rtol=rtol, atol=atol)
    rng = np.random.default_rng(int(seed))
    runs = run_truths(plan, [rng])
    readings = draw_readings(plan, runs, [rng], law, float(risk))
    at = np.searchsorted(plan.events, plan.truth_times)
    truth = {s: runs.states[at, i, 0].copy() for i, s in enumerate(plan.truth.states)}
    return Simulation(
        model=model.name,
        times=plan.truth_times.copy(),
        truth=truth,
        parameters={q: float(runs.parameters[i, 0]) for i, q in enumerate(plan.truth.parameters)},
        initial={s: float(runs.initial[i, 0]) for i, s in enumerate(plan.truth.states)},
        rows=log_rows(plan, runs, readings, float(risk)),
        inputs=plan.truth.inputs,
    )
