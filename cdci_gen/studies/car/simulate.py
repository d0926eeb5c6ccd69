"""The truth of the car study: CommonRoad's own single-track model driven on three roads.

The true trajectory integrates ``vehicle_dynamics_st`` of
``commonroad-vehicle-models`` 3.0.2 (the package the built-in model was
transcribed from, not the transcription: the observer's predictor never
checks itself) with vehicle 2's parameters (``parameters_vehicle2``, the
middle of the scenario's intervals), by ``scipy.integrate.solve_ivp``
(LSODA: the dynamic branch is stiff at low speed, rtol 1e-9), the inputs
held between driver updates. The driver updates at 10 Hz, at
t = 0.005 + 0.1 k s, half-way between the 100-Hz sensor instants, so no
reading falls on an input change:

- speed: a_long = k_v (v_ref(t) - v), k_v = 1 /s, within [-4, 2] m/s^2; at
  a stop v_ref = 0, so a_long = -k_v v and the speed decays to 0 without
  ever going below it (each 0.1-s hold multiplies it by 0.9): the model's
  domain is v >= 0;
- steering: the angle delta_ref = atan(kappa(t) (a + b)) of the road's
  curvature kappa(t) at the time, tracked by v_delta = k_d (delta_ref -
  delta), k_d = 5 /s, within the steering rate limit of 0.4 rad/s.

Three 600-s drives (:data:`DRIVES`): ``urban`` (50 km/h, four 90-degree
corners, two full stops of 15 s), ``country`` (80 km/h, sweeping bends,
heading past +-pi) and ``highway`` (120 km/h, lane changes, long bends).

Sensors (``models/car.py``'s ``SENSORS``): each reads at k / rate s from
t = 0, the truth plus an error uniform over its window, reported as the
window around the reading at confidence 1 - 1e-4; the course over ground
psi + beta in (-pi, pi], and only while v >= 2 m/s. The inputs enter the
log as intervals: the commanded value +- ``INPUT_HALF_WIDTH``, at
1 - 1e-6, at every driver update.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np

from cdci_gen.errors import ScenarioError
from cdci_gen.studies.common import (
    Readings,
    TickedTruth,
    time_ordered,
    wrap_angle,
    write_log_rows,
)

STATES = ("sx", "sy", "delta", "v", "psi", "psi_dot", "beta")
"""The car's states, in CommonRoad's order (m, m, rad, m/s, rad, rad/s, rad)."""

DURATION = 600.0
"""Length of each drive (s)."""

CONTROL_PERIOD = 0.1
"""The driver's period (s); it updates at CONTROL_OFFSET + k CONTROL_PERIOD."""

CONTROL_OFFSET = 0.005
"""First driver update after t = 0 (s): half-way between 100-Hz sensor instants."""

SPEED_GAIN = 1.0
"""k_v of the speed law (1/s)."""

ACCELERATION_RANGE = (-4.0, 2.0)
"""The speed law's accelerations (m/s^2)."""

STEERING_GAIN = 5.0
"""k_d of the steering law (1/s)."""

STEERING_RATE = 0.4
"""The steering law's largest rate (rad/s): CommonRoad's limit for vehicle 2."""

COURSE_FROM_SPEED = 2.0
"""The course over ground is read only at or above this speed (m/s)."""

TICK = 0.01
"""The sensor clock (s): every reading time is a whole number of ticks."""

INTEGRATION_RTOL = 1e-9
"""Relative tolerance of the truth's integration."""

INTEGRATION_ATOL = 1e-10
"""Absolute tolerance of the truth's integration (every state)."""


@dataclass(frozen=True)
class Drive:
    """A drive: the speed and curvature the driver follows, piecewise linear in time.

    Attributes
    ----------
    name : str
    speed : sequence of (t, v_ref)
        Breakpoints (s, m/s) of the speed reference; 0 is a stop.
    curvature : sequence of (t, kappa)
        Breakpoints (s, 1/m) of the road's curvature (left positive).
    initial : tuple of 7 floats
        The true state at t = 0.
    """

    name: str
    speed: Sequence[tuple[float, float]]
    curvature: Sequence[tuple[float, float]]
    initial: tuple[float, ...]

    def reference(self, t: float) -> tuple[float, float]:
        """(v_ref, kappa) at time t."""
        speed = np.interp(t, *zip(*self.speed, strict=True))
        kappa = np.interp(t, *zip(*self.curvature, strict=True))
        return float(speed), float(kappa)


def _steps(points: Sequence[tuple[float, float, float]], ramp: float) -> list:
    """Breakpoints of a signal holding ``value`` from ``start`` to ``end`` with ramps."""
    out = [(0.0, 0.0)]
    for start, end, value in points:
        out += [(start, 0.0), (start + ramp, value), (end - ramp, value), (end, 0.0)]
    return out + [(DURATION + 1.0, 0.0)]


def _corner(start: float, speed: float, radius: float, angle: float) -> tuple:
    """A bend of ``angle`` rad at ``radius`` m driven at ``speed`` m/s from ``start`` s."""
    return (start, start + abs(angle) * radius / speed, math.copysign(1.0 / radius, angle))


URBAN_SPEED = 13.9
"""Urban cruise (m/s, 50 km/h)."""

URBAN_CORNER_SPEED = 7.0
"""Speed through the urban corners (m/s)."""

URBAN_STOPS = ((150.0, 165.0), (400.0, 415.0))
"""The urban drive's full stops: v_ref = 0 over each span (s)."""

DRIVES = {
    "urban": Drive(
        "urban",
        speed=[(0.0, 0.0), (2.0, 0.0), (12.0, URBAN_SPEED), (60.0, URBAN_SPEED),
               (64.0, URBAN_CORNER_SPEED), (72.0, URBAN_CORNER_SPEED), (76.0, URBAN_SPEED),
               (140.0, URBAN_SPEED), (URBAN_STOPS[0][0], 0.0), (URBAN_STOPS[0][1], 0.0),
               (175.0, URBAN_SPEED), (240.0, URBAN_SPEED), (244.0, URBAN_CORNER_SPEED),
               (252.0, URBAN_CORNER_SPEED), (256.0, URBAN_SPEED), (320.0, URBAN_SPEED),
               (324.0, URBAN_CORNER_SPEED), (332.0, URBAN_CORNER_SPEED),
               (336.0, URBAN_SPEED), (390.0, URBAN_SPEED), (URBAN_STOPS[1][0], 0.0),
               (URBAN_STOPS[1][1], 0.0), (425.0, URBAN_SPEED), (500.0, URBAN_SPEED),
               (504.0, URBAN_CORNER_SPEED), (512.0, URBAN_CORNER_SPEED), (516.0, URBAN_SPEED),
               (600.0, URBAN_SPEED)],
        curvature=_steps(
            [_corner(65.0, URBAN_CORNER_SPEED, 15.0, math.pi / 2),
             _corner(245.0, URBAN_CORNER_SPEED, 15.0, math.pi / 2),
             _corner(325.0, URBAN_CORNER_SPEED, 15.0, -math.pi / 2),
             _corner(505.0, URBAN_CORNER_SPEED, 15.0, math.pi / 2)],
            ramp=0.5,
        ),
        initial=(1.0, -2.0, 0.0, 0.0, 2.5, 0.0, 0.0),
    ),
    "country": Drive(
        "country",
        speed=[(0.0, 20.0), (20.0, 22.2), (600.0, 22.2)],
        curvature=_steps(
            [(30.0 + 60.0 * k, 55.0 + 60.0 * k, (1 / 250.0) * (1 if k % 3 != 2 else -1))
             for k in range(9)],
            ramp=3.0,
        ),
        initial=(-3.0, 2.0, 0.0, 20.0, -2.8, 0.0, 0.0),
    ),
    "highway": Drive(
        "highway",
        speed=[(0.0, 30.0), (30.0, 33.3), (600.0, 33.3)],
        curvature=_steps(
            [(60.0, 120.0, 1 / 1500.0), (200.0, 300.0, -1 / 2000.0), (420.0, 520.0, 1 / 1200.0)]
            + [(t, t + 3.0, c) for t, c in ((150.0, 1 / 400.0), (153.0, -1 / 400.0),
                                            (350.0, -1 / 400.0), (353.0, 1 / 400.0))],
            ramp=1.0,
        ),
        initial=(0.0, 0.0, 0.0, 30.0, 0.5, 0.0, 0.0),
    ),
}
"""The study's drives (see the module docstring)."""


def vehicle_parameters(values: Mapping[str, float]) -> SimpleNamespace:
    """CommonRoad's parameter structure of vehicle 2 with the model's parameter values.

    ``values`` holds a, b, h_s, m, I_z, mu and C_Sf (= C_Sr: CommonRoad has
    one coefficient, -p_ky1 / p_dy1); the steering and longitudinal limits
    are the package's (``parameters_vehicle2``).
    """
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    package = parameters_vehicle2()
    if not math.isclose(values["C_Sf"], values["C_Sr"]):
        raise ScenarioError("CommonRoad's single-track model has C_Sf = C_Sr")
    return SimpleNamespace(
        a=values["a"], b=values["b"], h_s=values["h_s"], m=values["m"], I_z=values["I_z"],
        tire=SimpleNamespace(p_dy1=values["mu"], p_ky1=-values["C_Sf"] * values["mu"]),
        steering=package.steering,
        longitudinal=package.longitudinal,
    )


class Driver:
    """The speed and steering laws of the module docstring, on a :class:`Drive`."""

    def __init__(self, drive: Drive, wheelbase: float) -> None:
        self.drive = drive
        self.wheelbase = wheelbase

    def command(self, t: float, state: Sequence[float]) -> tuple[float, float]:
        """(v_delta, a_long) from the true state at time t."""
        v_ref, kappa = self.drive.reference(t)
        low, high = ACCELERATION_RANGE
        accel = min(max(SPEED_GAIN * (v_ref - state[3]), low), high)
        delta_ref = math.atan(kappa * self.wheelbase)
        steer = min(max(STEERING_GAIN * (delta_ref - state[2]), -STEERING_RATE), STEERING_RATE)
        return steer, accel


@dataclass(frozen=True)
class Truth(TickedTruth):
    """The true trajectory at every sensor tick, and the inputs that drove it.

    Attributes
    ----------
    drive : str
    times : numpy.ndarray, shape (n,)
        Ticks 0, 0.01, ..., duration (s).
    states : numpy.ndarray, shape (n, 7)
        The states at ``times`` (psi unwrapped).
    input_times : numpy.ndarray, shape (m,)
        Instants from which each input pair holds: 0, then each driver update.
    inputs : numpy.ndarray, shape (m, 2)
        v_delta (rad/s), a_long (m/s^2) held from ``input_times[j]`` (before
        CommonRoad's input limits, which the model applies).
    parameters : mapping
        The parameter values the truth was simulated with.
    """

    drive: str
    times: np.ndarray
    states: np.ndarray
    input_times: np.ndarray
    inputs: np.ndarray
    parameters: Mapping[str, float]

    STATE_NAMES: ClassVar[tuple[str, ...]] = STATES
    TICK: ClassVar[float] = TICK

    def quantity(self, name: str) -> np.ndarray:
        """The true values of one state, or of the course psi + beta, at ``times``."""
        if name == "course":
            return self.quantity("psi") + self.quantity("beta")
        return super().quantity(name)


def simulate_truth(
    drive: Drive | str,
    parameters: Mapping[str, float],
    *,
    duration: float = DURATION,
    rhs: Callable | None = None,
) -> Truth:
    """Integrate CommonRoad's ``vehicle_dynamics_st`` along a drive.

    Parameters
    ----------
    drive : Drive or str
        A drive or the name of one of :data:`DRIVES`.
    parameters : mapping
        Parameter values of the model's names (m, kg, kg m^2, 1/rad).
    duration : float
        Length of the run (s), a whole number of ticks.
    rhs : callable, optional
        ``rhs(x, u, p)`` in place of ``vehicle_dynamics_st`` (tests).
    """
    from scipy.integrate import solve_ivp

    if isinstance(drive, str):
        if drive not in DRIVES:
            raise ScenarioError(f"unknown drive '{drive}' (one of {', '.join(DRIVES)})")
        drive = DRIVES[drive]
    if rhs is None:
        from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st as rhs
    count = int(round(duration / TICK))
    if count < 1 or not math.isclose(count * TICK, duration):
        raise ScenarioError(f"duration {duration} s is not a whole number of {TICK}-s ticks")
    p = vehicle_parameters(parameters)
    driver = Driver(drive, p.a + p.b)
    times = np.round(np.arange(count + 1) * TICK, 10)
    states = np.empty((count + 1, len(STATES)))
    state = np.array(drive.initial, dtype=float)
    states[0] = state
    updates = [0.0] + list(
        np.round(CONTROL_OFFSET + CONTROL_PERIOD * np.arange(math.ceil(duration / CONTROL_PERIOD)),
                 10)
    )
    updates = [t for t in updates if t < duration]
    input_times, inputs = [], []
    for k, start in enumerate(updates):
        end = updates[k + 1] if k + 1 < len(updates) else duration
        command = driver.command(start, state)
        input_times.append(start)
        inputs.append(command)
        inside = (times > start) & (times <= end)
        at = times[inside]
        if at.size == 0 or at[-1] != end:
            at = np.append(at, end)
        solution = solve_ivp(
            lambda _t, x, u=list(command): rhs(list(x), u, p),
            (start, end),
            state,
            method="LSODA",
            t_eval=at,
            rtol=INTEGRATION_RTOL,
            atol=INTEGRATION_ATOL,
        )
        if not solution.success:
            raise ScenarioError(f"drive '{drive.name}': the truth failed at t={start}")
        states[inside] = solution.y.T[: np.count_nonzero(inside)]
        state = solution.y[:, -1]
        if state[3] < 0.0:
            raise ScenarioError(
                f"drive '{drive.name}': the speed went below 0 at t={end} (domain v >= 0)"
            )
    return Truth(drive.name, times, states, np.array(input_times), np.array(inputs),
                 dict(parameters))



def draw_readings(
    truth: Truth,
    sensors: Mapping[str, tuple[str, float, float]],
    seed: int,
    risk: float,
) -> Readings:
    """One run's readings: the truth plus a uniform error, reported as the window around it.

    Parameters
    ----------
    sensors : mapping
        Channel -> (quantity, readings per second, half-width), the model
        file's ``SENSORS``.
    seed : int
        Seed of the errors.
    risk : float
        The risk each reading claims (its window always holds the truth here).
    """
    rng = np.random.default_rng(seed)
    times, lower, upper = {}, {}, {}
    speed = truth.quantity("v")
    for channel, (quantity, rate, half) in sensors.items():
        step = int(round(1.0 / (rate * TICK)))
        index = np.arange(0, truth.times.size, step)
        if quantity == "course":
            index = index[speed[index] >= COURSE_FROM_SPEED]
        value = truth.quantity(quantity)[index]
        error = rng.uniform(-half, half, size=index.size)
        centre = value + error
        if quantity == "course":
            centre = wrap_angle(centre)
        times[channel] = truth.times[index]
        lower[channel], upper[channel] = centre - half, centre + half
    return Readings(times, lower, upper, risk, seed)


def log_rows(
    truth: Truth, readings: Readings, half_width: Mapping[str, float], input_risk: float
) -> list[tuple[float, str, float, float, float]]:
    """The log as rows ``(time, channel, lower, upper, risk)``, sorted by time.

    At a shared time the input rows come first (v_delta, a_long), then the
    sensors in ``readings`` order; each input row is the commanded value
    +- ``half_width[input]``.
    """
    rows: list[tuple] = []
    for t, command in zip(truth.input_times, truth.inputs, strict=True):
        for order, name in enumerate(("v_delta", "a_long")):
            value, half = float(command[order]), half_width[name]
            rows.append((round(float(t), 10), order, name, value - half, value + half, input_risk))
    for order, channel in enumerate(readings.times, start=2):
        for t, lo, hi in zip(
            readings.times[channel], readings.lower[channel], readings.upper[channel], strict=True
        ):
            rows.append((round(float(t), 10), order, channel, float(lo), float(hi), readings.risk))
    return time_ordered(rows)


def write_log(path: str | Path, rows: Sequence[tuple]) -> Path:
    """Write the measurement log (docs/reference.md §6); numbers with ``repr``."""
    return write_log_rows(path, rows)


def write_truth(path: str | Path, truth: Truth) -> Path:
    """Write the truth (``time,sx,...,beta``, psi unwrapped) at every tick."""
    target = Path(path)
    with target.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", *STATES])
        for t, row in zip(truth.times, truth.states, strict=True):
            writer.writerow([repr(float(t)), *[repr(float(x)) for x in row]])
    return target
