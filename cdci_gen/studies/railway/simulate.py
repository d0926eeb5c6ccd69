"""The truth of the railway study: the train, its speed controller, its sensors.

The true trajectory integrates the paper's model (docs/railway-study.md),

    dp/dt = v
    dv/dt = (Fj - A - B v - C v^2) / M - g sin(alpha)
    dalpha/dt = r(p) v

tightly (``scipy.integrate.solve_ivp``, DOP853, rtol 1e-10) on the embedded
track, with a speed controller that sets the traction force Fj (kN) once a
second to hold a cruise speed, Fj held constant between its updates. The
controller updates at t = 0.5, 1.5, ... s, half-way between the sensor
instants t = 0, 1, ..., 600 s: no reading ever falls on a jump of Fj, so
the acceleration an accelerometer measures at a reading time is unambiguous
(the log's Fj rows say exactly which force held there).

The sensors are the paper's (section 4.2.3; docs/railway-study.md): a GPS (p), a radar (v) and
three accelerometers (dv/dt), each sampled every second with a uniform error
over a window of 5 m, 1 m/s and 0.1 m/s^2; each reading is reported as the
window around it, with confidence 1 - 1e-4. Optional outliers displace one
channel's reading at one instant by a given offset.

The log is written in the contract's CSV format (docs/reference.md §6), so it runs
through ``cdci-gen observe`` unchanged; the truth is written beside it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from cdci_gen.errors import ScenarioError
from cdci_gen.studies.common import time_ordered, write_log_rows
from cdci_gen.studies.railway.track import Track, default_track

TABLE_1 = {"M": 816.0, "g": 10.0, "A": 4.82, "B": 0.23508, "C": 0.013608}
"""The paper's Table 1 (Eurostar, 20 vehicles): M t, g m/s^2, A kN, B t/s, C t/m."""

DURATION = 600.0
"""Length of the study (s)."""

SAMPLING_PERIOD = 1.0
"""Every sensor's sampling period (s): 601 instants 0, 1, ..., 600."""

CONTROL_OFFSET = 0.5
"""The controller updates Fj at t = CONTROL_OFFSET + k * SAMPLING_PERIOD (s)."""

CRUISE_SPEED = 40.0
"""Speed the controller holds (m/s), 144 km/h."""

START_SPEED = 0.05
"""True speed at t = 0 (m/s), inside the paper's initial interval [0, 0.1]."""

MAX_ACCELERATION = 0.3
"""Largest acceleration the controller asks for (m/s^2)."""

MAX_DECELERATION = 0.5
"""Largest deceleration the controller asks for (m/s^2)."""

SPEED_GAIN = 0.1
"""Proportional gain of the speed controller (1/s): desired dv/dt per m/s of error."""

SENSOR_QUANTITY = {
    "gps": "p",
    "radar": "v",
    "acc1": "acceleration",
    "acc2": "acceleration",
    "acc3": "acceleration",
}
"""What each sensor of the study measures: a state, or the derived acceleration dv/dt."""

SENSOR_WINDOW = {"gps": 5.0, "radar": 1.0, "acc1": 0.1, "acc2": 0.1, "acc3": 0.1}
"""Width of each sensor's uniform error window (m, m/s, m/s^2)."""

SENSOR_RISK = 1e-4
"""Risk of every sensor interval: each holds the truth with confidence >= 1 - 1e-4."""

OUTLIER_TIME = 25.0
"""Instant of the paper's Test 2 outliers (s)."""

OUTLIER_OFFSET = {"gps": 25.0, "radar": 5.0, "acc1": 0.5}
"""Default displacement of an outlying reading (m, m/s, m/s^2): five windows."""

INTEGRATION_RTOL = 1e-10
"""Relative tolerance of the truth's integration."""

INTEGRATION_ATOL = (1e-8, 1e-11, 1e-13)
"""Absolute tolerances of the truth's integration for p (m), v (m/s), alpha (rad)."""


def model_rhs(
    state: np.ndarray, force: float, track: Track, parameters: Mapping[str, float] = TABLE_1
) -> np.ndarray:
    """Right-hand side of the railway model at one state.

    Parameters
    ----------
    state : numpy.ndarray, shape (3,)
        ``(p, v, alpha)`` in m, m/s, rad.
    force : float
        Traction force Fj (kN).
    track : Track
        The track whose table ``r`` gives d alpha / dp.
    parameters : mapping
        M, A, B, C, g as in :data:`TABLE_1`.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(dp/dt, dv/dt, dalpha/dt)`` in m/s, m/s^2, rad/s.
    """
    p, v, alpha = state
    par = parameters
    accel = (force - par["A"] - par["B"] * v - par["C"] * v * v) / par["M"] - par["g"] * math.sin(
        alpha
    )
    return np.array([v, accel, track.r_scalar(p) * v])


def controller_force(
    state: np.ndarray,
    track: Track,
    cruise_speed: float = CRUISE_SPEED,
    parameters: Mapping[str, float] = TABLE_1,
) -> float:
    """The speed controller: Fj (kN) that holds ``cruise_speed`` from ``state``.

    It asks for dv/dt = SPEED_GAIN (cruise_speed - v), clipped to
    [-MAX_DECELERATION, MAX_ACCELERATION], and computes the force that gives
    it at this instant: resistance and gravity compensated from the true
    speed and slope (negative Fj is braking).
    """
    _, v, alpha = state
    par = parameters
    wanted = min(max(SPEED_GAIN * (cruise_speed - v), -MAX_DECELERATION), MAX_ACCELERATION)
    return float(
        par["M"] * wanted
        + par["A"]
        + par["B"] * v
        + par["C"] * v * v
        + par["M"] * par["g"] * math.sin(alpha)
    )


@dataclass(frozen=True)
class Truth:
    """The true trajectory at the sensor instants, and the force that drove it.

    Attributes
    ----------
    times : numpy.ndarray, shape (n,)
        Sensor instants (s), 0, 1, ..., DURATION.
    p, v, alpha : numpy.ndarray, shape (n,)
        True position (m), speed (m/s), slope (rad) at ``times``.
    acceleration : numpy.ndarray, shape (n,)
        True dv/dt (m/s^2) at ``times``, with the force in effect there.
    force_times : numpy.ndarray, shape (m,)
        Instants (s) from which each force value holds: 0, then every
        controller update.
    force : numpy.ndarray, shape (m,)
        Traction force Fj (kN) held from ``force_times[j]`` until the next.
    track : Track
        The track driven on.
    """

    times: np.ndarray
    p: np.ndarray
    v: np.ndarray
    alpha: np.ndarray
    acceleration: np.ndarray
    force_times: np.ndarray
    force: np.ndarray
    track: Track = field(repr=False)

    def quantity(self, name: str) -> np.ndarray:
        """The true values of a state (``p``, ``v``, ``alpha``) or of ``acceleration``."""
        if name not in ("p", "v", "alpha", "acceleration"):
            raise ScenarioError(f"truth has no quantity '{name}'")
        return getattr(self, name)

    def force_at(self, t: float | np.ndarray) -> float | np.ndarray:
        """The traction force (kN) in effect at instant(s) ``t`` (s)."""
        index = np.searchsorted(self.force_times, t, side="right") - 1
        out = self.force[np.clip(index, 0, self.force.size - 1)]
        return float(out) if np.ndim(out) == 0 else out


def simulate_truth(
    track: Track | None = None,
    *,
    duration: float = DURATION,
    cruise_speed: float = CRUISE_SPEED,
    start_speed: float = START_SPEED,
    parameters: Mapping[str, float] = TABLE_1,
) -> Truth:
    """Integrate the true trajectory from p = 0, v = ``start_speed``, on the track.

    Parameters
    ----------
    track : Track, optional
        The track (the embedded :func:`~cdci_gen.studies.railway.track.default_track`
        when omitted); the slope starts at ``track.alpha(0)``.
    duration : float
        Length of the run (s), a whole number of sampling periods.
    cruise_speed : float
        Speed the controller holds (m/s).
    start_speed : float
        True speed at t = 0 (m/s).
    parameters : mapping
        Table 1 values (:data:`TABLE_1`).

    Returns
    -------
    Truth
        The states at every sensor instant, integrated with rtol
        :data:`INTEGRATION_RTOL`, Fj constant on each controller period.
    """
    track = default_track() if track is None else track
    count = int(round(duration / SAMPLING_PERIOD))
    if count < 1 or not math.isclose(count * SAMPLING_PERIOD, duration):
        raise ScenarioError(f"duration {duration} s is not a whole number of sampling periods")
    times = np.arange(count + 1) * SAMPLING_PERIOD
    edges = np.concatenate(([0.0], times[:-1] + CONTROL_OFFSET, [times[-1]]))
    states = np.empty((count + 1, 3))
    accelerations = np.empty(count + 1)
    forces = np.empty(edges.size - 1)
    state = np.array([0.0, start_speed, track.alpha(0.0)])
    states[0] = state
    sample = 1
    for j, (t0, t1) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        force = controller_force(state, track, cruise_speed, parameters)
        forces[j] = force
        if j == 0:
            accelerations[0] = model_rhs(state, force, track, parameters)[1]
        wanted = times[(times > t0) & (times < t1)]
        solution = solve_ivp(
            lambda _t, y, f=force: model_rhs(y, f, track, parameters),
            (t0, t1),
            state,
            method="DOP853",
            t_eval=np.concatenate((wanted, [t1])),
            rtol=INTEGRATION_RTOL,
            atol=INTEGRATION_ATOL,
        )
        for k, t in enumerate(solution.t):
            if sample <= count and t == times[sample]:
                states[sample] = solution.y[:, k]
                accelerations[sample] = model_rhs(solution.y[:, k], force, track, parameters)[1]
                sample += 1
        state = solution.y[:, -1]
    return Truth(
        times=times,
        p=states[:, 0].copy(),
        v=states[:, 1].copy(),
        alpha=states[:, 2].copy(),
        acceleration=accelerations,
        force_times=edges[:-1].copy(),
        force=forces,
        track=track,
    )


@dataclass(frozen=True)
class Outlier:
    """One outlying reading: ``channel``'s interval at ``time`` moved by ``offset``.

    The offset is in the channel's unit (m, m/s or m/s^2); the interval keeps
    its width and its claimed confidence, so it no longer holds the truth
    when |offset| exceeds the window.
    """

    channel: str
    time: float = OUTLIER_TIME
    offset: float | None = None

    def displacement(self) -> float:
        """The offset, or the channel's default :data:`OUTLIER_OFFSET`."""
        if self.offset is not None:
            return self.offset
        if self.channel not in OUTLIER_OFFSET:
            raise ScenarioError(f"outlier on channel '{self.channel}' needs an explicit offset")
        return OUTLIER_OFFSET[self.channel]


@dataclass(frozen=True)
class Readings:
    """The sensor readings of one run, as intervals.

    Attributes
    ----------
    times : numpy.ndarray, shape (n,)
        Reading instants (s), shared by every channel.
    lower, upper : dict of str to numpy.ndarray, shape (n,)
        Each channel's interval bounds, in the channel's unit.
    risk : float
        Claimed risk of every interval (:data:`SENSOR_RISK`).
    seed : int
        Seed of the errors' random generator.
    outliers : tuple of Outlier
        The outliers injected.
    """

    times: np.ndarray
    lower: dict[str, np.ndarray]
    upper: dict[str, np.ndarray]
    risk: float
    seed: int
    outliers: tuple[Outlier, ...] = ()

    @property
    def channels(self) -> tuple[str, ...]:
        """Channel names in log order."""
        return tuple(self.lower)

    def center(self, channel: str) -> np.ndarray:
        """The point readings of ``channel`` (mid-points of its intervals)."""
        return 0.5 * (self.lower[channel] + self.upper[channel])


def draw_readings(truth: Truth, seed: int, outliers: Iterable[Outlier] = ()) -> Readings:
    """Draw one run's sensor readings around the truth.

    Each reading is the true value plus an error uniform over the channel's
    window (:data:`SENSOR_WINDOW`), reported as the window around it, so an
    undisturbed interval always holds the truth (the claimed confidence
    1 - 1e-4 is conservative, as in the paper). Bounds are computed as
    ``truth + (error -+ half)`` so that rounding can never push the truth out.

    Parameters
    ----------
    truth : Truth
        The true trajectory.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same
        readings.
    outliers : iterable of Outlier
        Readings to displace; each must name a channel of the study and an
        instant of ``truth.times``.

    Returns
    -------
    Readings
    """
    rng = np.random.default_rng(seed)
    lower: dict[str, np.ndarray] = {}
    upper: dict[str, np.ndarray] = {}
    for channel, quantity in SENSOR_QUANTITY.items():
        half = 0.5 * SENSOR_WINDOW[channel]
        error = rng.uniform(-half, half, size=truth.times.size)
        value = truth.quantity(quantity)
        lower[channel] = value + (error - half)
        upper[channel] = value + (error + half)
    outliers = tuple(outliers)
    for outlier in outliers:
        if outlier.channel not in SENSOR_QUANTITY:
            raise ScenarioError(f"outlier on unknown channel '{outlier.channel}'")
        hits = np.flatnonzero(truth.times == outlier.time)
        if hits.size != 1:
            raise ScenarioError(f"outlier time {outlier.time} s is not a reading instant")
        shift = outlier.displacement()
        lower[outlier.channel][hits[0]] += shift
        upper[outlier.channel][hits[0]] += shift
    return Readings(
        times=truth.times.copy(),
        lower=lower,
        upper=upper,
        risk=SENSOR_RISK,
        seed=seed,
        outliers=outliers,
    )


def log_rows(truth: Truth, readings: Readings) -> list[tuple[float, str, float, float, float]]:
    """The log as rows ``(time, channel, lower, upper, risk)``, sorted by time.

    Fj rows (risk 0: the force is known) come first at a shared time, then
    the sensors in :data:`SENSOR_QUANTITY` order. The rows have the field
    order of :class:`cdci_gen.logs.Reading`; :func:`write_log`
    writes them with confidence = 1 - risk.
    """
    rows: list[tuple[float, int, str, float, float, float]] = []
    for t, f in zip(truth.force_times, truth.force, strict=True):
        rows.append((float(t), 0, "Fj", float(f), float(f), 0.0))
    for k, t in enumerate(readings.times):
        for order, channel in enumerate(readings.channels, start=1):
            rows.append(
                (
                    float(t),
                    order,
                    channel,
                    float(readings.lower[channel][k]),
                    float(readings.upper[channel][k]),
                    readings.risk,
                )
            )
    return time_ordered(rows)


def write_log(path: str | Path, truth: Truth, readings: Readings) -> Path:
    """Write the measurement log (docs/reference.md §6: ``time,channel,lower,upper,confidence``).

    Numbers are written with ``repr``, so the file holds exactly the
    simulated intervals. Returns the path written.
    """
    return write_log_rows(path, log_rows(truth, readings))


def write_truth(path: str | Path, truth: Truth) -> Path:
    """Write the truth (``time,p,v,alpha,acceleration``) at every sensor instant.

    Returns the path written.
    """
    target = Path(path)
    with target.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", "p", "v", "alpha", "acceleration"])
        for row in zip(truth.times, truth.p, truth.v, truth.alpha, truth.acceleration, strict=True):
            writer.writerow([repr(float(x)) for x in row])
    return target
