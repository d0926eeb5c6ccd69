"""The truth of the vessel study: Cybership II manoeuvring, its autopilot, its sensors.

The true trajectory integrates the symbolic model of ``models/vessel.py``
(lambdified from sympy, so independent of the generated predictor the
observer runs on) with ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10),
the inputs held constant between autopilot updates. The autopilot runs at
10 Hz, at t = 0.05 + 0.1 k s, half-way between the fastest sensors'
instants, so no reading falls on an input change:

- surge thrust ``tau_u`` constant (:data:`THRUST`);
- yaw moment ``tau_r`` bang-bang, +-:data:`YAW_MOMENT`: first a zig-zag
  about west (heading pi), the set-point alternating between pi + 20 deg
  and pi - 20 deg each time the heading reaches it — so the heading crosses
  the compass's wrap at +-pi on every swing — then, from
  :data:`CIRCLES_FROM`, the constant :data:`CIRCLE_MOMENT`: circles until the end. The
  heading turns through more than 720 deg in all.

Sensors (:data:`SENSORS`): GNSS x and y at 1 Hz, a compass at 10 Hz
(readings in (-pi, pi]), a Doppler log for u and v at 2 Hz, a gyro for r at
10 Hz. Each reading is the truth plus an error uniform over the sensor's
window, reported as the window around it with confidence 1 - 1e-4. GNSS is
silent for :data:`OUTAGE` (30 s in the middle of the run). The inputs enter
the log as intervals: the commanded value +-2 % (the actuators' accuracy),
confidence 1 - 1e-6, written only when the command changes.

The log is written in the contract's CSV (docs/reference.md §6), so it runs
through ``cdci-gen observe`` unchanged; the truth is written beside it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from scipy.integrate import solve_ivp

from cdci_gen.errors import ScenarioError
from cdci_gen.studies.common import (
    Readings,
    TickedTruth,
    time_ordered,
    wrap_angle,
    write_log_rows,
)

STATES = ("x", "y", "psi", "u", "v", "r")
"""The vessel's states, in model order (m, m, rad, m/s, m/s, rad/s)."""

DURATION = 200.0
"""Length of the study (s)."""

CONTROL_PERIOD = 0.1
"""The autopilot's period (s); it updates at CONTROL_OFFSET + k CONTROL_PERIOD."""

CONTROL_OFFSET = 0.05
"""First autopilot update (s): half-way between 10-Hz sensor instants."""

THRUST = 0.4
"""Surge thrust tau_u (N): 0.42 m/s on a straight course."""

YAW_MOMENT = 0.25
"""Magnitude of the autopilot's yaw moment in the zig-zag (N m)."""

CIRCLE_MOMENT = 0.3
"""The yaw moment held in the circles (N m)."""

ZIGZAG_HEADING = math.pi
"""Heading the zig-zag swings about (rad): west, on the compass's wrap."""

ZIGZAG_AMPLITUDE = math.radians(20.0)
"""The zig-zag's set-points: ZIGZAG_HEADING +- this (rad)."""

CIRCLES_FROM = 90.0
"""Time from which the autopilot holds +YAW_MOMENT: circles (s)."""

OUTAGE = (110.0, 140.0)
"""GNSS outage: no fix strictly between these times (s); the next fix at the second."""

INITIAL_STATE = (0.5, -0.5, 0.05, 0.15, 0.0, 0.0)
"""True state at t = 0, inside the scenario's initial box."""

SENSORS = {
    "gnss_x": ("x", 1.0, 1.0),
    "gnss_y": ("y", 1.0, 1.0),
    "compass": ("psi", 0.1, 0.05),
    "log_u": ("u", 0.5, 0.04),
    "log_v": ("v", 0.5, 0.04),
    "gyro": ("r", 0.1, 0.02),
}
"""Channel -> (state, sampling period in s, window width in the state's unit)."""

SENSOR_RISK = 1e-4
"""Risk of every sensor interval."""

INPUT_SPREAD = 0.02
"""An input row holds the commanded value +- 2 %."""

INPUT_RISK = 1e-6
"""Risk of every input interval."""

INTEGRATION_RTOL = 1e-10
"""Relative tolerance of the truth's integration."""

INTEGRATION_ATOL = 1e-12
"""Absolute tolerance of the truth's integration (every state)."""

TICK = 0.1
"""The sensor clock (s): every reading time is a whole number of ticks."""


@dataclass(frozen=True)
class Manoeuvre:
    """The autopilot's settings (defaults: the study's)."""

    thrust: float = THRUST
    yaw_moment: float = YAW_MOMENT
    zigzag_heading: float = ZIGZAG_HEADING
    zigzag_amplitude: float = ZIGZAG_AMPLITUDE
    circles_from: float = CIRCLES_FROM
    circle_moment: float = CIRCLE_MOMENT


class Autopilot:
    """The bang-bang heading autopilot of the manoeuvre (see the module docstring)."""

    def __init__(self, manoeuvre: Manoeuvre) -> None:
        self.manoeuvre = manoeuvre
        self.sign = 1.0  # first set-point: zigzag_heading + amplitude

    def command(self, t: float, state: np.ndarray) -> tuple[float, float]:
        """(tau_u, tau_r) from the true state at time t."""
        m = self.manoeuvre
        if t >= m.circles_from:
            return m.thrust, m.circle_moment
        target = m.zigzag_heading + self.sign * m.zigzag_amplitude
        psi = state[2]
        if (self.sign > 0 and psi >= target) or (self.sign < 0 and psi <= target):
            self.sign = -self.sign
        return m.thrust, self.sign * m.yaw_moment


@dataclass(frozen=True)
class Truth(TickedTruth):
    """The true trajectory at every sensor tick, and the inputs that drove it.

    Attributes
    ----------
    times : numpy.ndarray, shape (n,)
        Ticks 0, 0.1, ..., duration (s).
    states : numpy.ndarray, shape (n, 6)
        x, y (m), psi (rad, unwrapped), u, v (m/s), r (rad/s) at ``times``.
    input_times : numpy.ndarray, shape (m,)
        Instants from which each input pair holds: 0, then each change.
    inputs : numpy.ndarray, shape (m, 2)
        tau_u (N), tau_r (N m) held from ``input_times[j]``.
    parameters : mapping
        The parameter values the truth was simulated with.
    outage : tuple of float
        The GNSS outage (s), no fix strictly inside.
    """

    times: np.ndarray
    states: np.ndarray
    input_times: np.ndarray
    inputs: np.ndarray
    parameters: Mapping[str, float]
    outage: tuple[float, float] = OUTAGE

    STATE_NAMES: ClassVar[tuple[str, ...]] = STATES
    TICK: ClassVar[float] = TICK

    @property
    def turned(self) -> float:
        """Total heading change over the run, |psi| travelled (rad)."""
        return float(np.sum(np.abs(np.diff(self.quantity("psi")))))


def model_function(model) -> callable:
    """The model's right-hand side f(state, inputs, parameters) lambdified from sympy."""
    import sympy as sp

    args = [*model.states, *model.inputs, *model.parameters]
    function = sp.lambdify(args, list(model.rhs), modules="math")
    parameters = [str(q) for q in model.parameters]

    def rhs(state, inputs, values: Mapping[str, float]) -> list[float]:
        return function(*state, *inputs, *[values[name] for name in parameters])

    return rhs


def simulate_truth(
    model,
    parameters: Mapping[str, float],
    *,
    initial: tuple[float, ...] = INITIAL_STATE,
    duration: float = DURATION,
    manoeuvre: Manoeuvre | None = None,
    outage: tuple[float, float] = OUTAGE,
) -> Truth:
    """Integrate the true trajectory of the manoeuvre.

    Parameters
    ----------
    model : cdci_gen.Model
        The vessel model (``models/vessel.py``'s ``model``).
    parameters : mapping
        Parameter values (kg, kg m^2, kg/s, kg m^2/s).
    initial : tuple of 6 floats
        True state at t = 0.
    duration : float
        Length of the run (s), a whole number of ticks.
    manoeuvre : Manoeuvre, optional
        The autopilot's settings (the study's by default).
    outage : tuple of float
        The GNSS outage to record with the truth.
    """
    count = int(round(duration / TICK))
    if count < 1 or not math.isclose(count * TICK, duration):
        raise ScenarioError(f"duration {duration} s is not a whole number of {TICK}-s ticks")
    rhs = model_function(model)
    pilot = Autopilot(manoeuvre or Manoeuvre())
    times = np.round(np.arange(count + 1) * TICK, 10)
    steps = int(math.ceil((duration - CONTROL_OFFSET) / CONTROL_PERIOD))
    updates = CONTROL_OFFSET + CONTROL_PERIOD * np.arange(steps)
    states = np.empty((count + 1, len(STATES)))
    states[0] = initial
    state = np.array(initial, dtype=float)
    command = pilot.command(0.0, state)
    input_times, inputs = [0.0], [command]
    start, next_update = 0.0, 0
    # One integration per span of constant inputs (dense output): the autopilot
    # reads the state at each update from it and a change of command restarts
    # the integration from that update, so each span is integrated exactly once.
    while start < duration:
        solution = solve_ivp(
            lambda _t, y, c=command: rhs(y, c, parameters),
            (start, duration),
            state,
            method="DOP853",
            dense_output=True,
            rtol=INTEGRATION_RTOL,
            atol=INTEGRATION_ATOL,
        )
        end = duration
        while next_update < updates.size:
            t = float(updates[next_update])
            next_update += 1
            wanted = pilot.command(t, solution.sol(t))
            if wanted != command:
                end, command = t, wanted
                input_times.append(t)
                inputs.append(command)
                break
        inside = (times > start) & (times <= end)
        states[inside] = solution.sol(times[inside]).T
        state = solution.sol(end)
        start = end
    return Truth(
        times=times,
        states=states,
        input_times=np.array(input_times),
        inputs=np.array(inputs),
        parameters=dict(parameters),
        outage=outage,
    )


def channel_times(truth: Truth, channel: str) -> np.ndarray:
    """The instants a channel reads (s): its period's multiples, GNSS silent in the outage."""
    _, period, _ = SENSORS[channel]
    step = int(round(period / TICK))
    times = truth.times[::step]
    if channel.startswith("gnss"):
        start, end = truth.outage
        times = times[~((times > start) & (times < end))]
    return times



def draw_readings(truth: Truth, seed: int) -> Readings:
    """One run's readings: the truth plus a uniform error, reported as the window around it.

    The window holds the true value (bounds computed as ``truth + (error -+
    half)``); the compass reads the true heading's representative in
    (-pi, pi] and its window is centred on the wrapped reading.
    """
    rng = np.random.default_rng(seed)
    times, lower, upper = {}, {}, {}
    for channel, (state, _, window) in SENSORS.items():
        at = channel_times(truth, channel)
        value = truth.at(at)[:, STATES.index(state)]
        half = 0.5 * window
        error = rng.uniform(-half, half, size=at.size)
        if channel == "compass":
            centre = wrap_angle(value + error)
            lower[channel], upper[channel] = centre - half, centre + half
        else:
            lower[channel], upper[channel] = value + (error - half), value + (error + half)
        times[channel] = at
    return Readings(times, lower, upper, SENSOR_RISK, seed)


def log_rows(truth: Truth, readings: Readings) -> list[tuple[float, str, float, float, float]]:
    """The log as rows ``(time, channel, lower, upper, risk)``, sorted by time.

    At a shared time the input rows come first, then the sensors in
    :data:`SENSORS` order.
    """
    rows: list[tuple[float, int, str, float, float, float]] = []
    for t, (tau_u, tau_r) in zip(truth.input_times, truth.inputs, strict=True):
        for order, (name, value) in enumerate((("tau_u", float(tau_u)), ("tau_r", float(tau_r)))):
            spread = INPUT_SPREAD * abs(value)
            row = (round(float(t), 10), order, name, value - spread, value + spread, INPUT_RISK)
            rows.append(row)
    for order, channel in enumerate(SENSORS, start=2):
        for t, lo, hi in zip(
            readings.times[channel], readings.lower[channel], readings.upper[channel], strict=True
        ):
            rows.append((round(float(t), 10), order, channel, float(lo), float(hi), readings.risk))
    return time_ordered(rows)


def write_log(path: str | Path, truth: Truth, readings: Readings) -> Path:
    """Write the measurement log (docs/reference.md §6: ``time,channel,lower,upper,confidence``).

    Numbers are written with ``repr``, so the file holds exactly the
    simulated intervals. Returns the path written.
    """
    return write_log_rows(path, log_rows(truth, readings))


def write_truth(path: str | Path, truth: Truth) -> Path:
    """Write the truth (``time,x,y,psi,u,v,r``, psi unwrapped) at every tick."""
    target = Path(path)
    with target.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", *STATES])
        for t, row in zip(truth.times, truth.states, strict=True):
            writer.writerow([repr(float(t)), *[repr(float(x)) for x in row]])
    return target
