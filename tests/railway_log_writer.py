"""An independent railway simulator for the observer's tests.

Deliberately unlike the study's simulator (``cdci_gen.studies.railway``), so
that no test of the observer leans on how one simulator works:

- track: two superposed sine waves of slope (about 0.024 rad at most), given
  as the slope-rate table ``r`` with 40-m breakpoints, the slope itself the
  exact integral of that piecewise-linear table;
- speed controller: a saturated proportional law with feed-forward of the
  resistance and of the slope, cruise 30 m/s, Fj updated every 0.7 s and
  rounded to 0.1 kN (so some updates fall on a reading time, t = 7, 14, ...);
- noise: each reading's centre is the truth plus a scaled Beta(2, 2) error
  filling 98 % of the half-window (never uniform), the reading the window
  around that centre (it holds the truth by construction, confidence
  1 - 1e-4 as the paper's sensors).

Usage: ``simulate()`` gives a :class:`Run` (truth and log rows);
``write_files(run, folder)`` writes ``log.csv`` and ``track.csv``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

# Table 1 of the paper (docs/reference.md §7).
M, G, A, B, C = 816.0, 10.0, 4.82, 0.23508, 0.013608

DURATION = 600
CRUISE = 30.0
CONTROL_PERIOD = 0.7
START_SPEED = 0.03
WINDOW = {"gps": 5.0, "radar": 1.0, "acc1": 0.1, "acc2": 0.1, "acc3": 0.1}
CONFIDENCE = "0.9999"

TRACK_START, TRACK_END, TRACK_STEP = -400.0, 24_000.0, 40.0
WAVES = ((0.016, 3700.0), (0.008, 1100.0))  # (slope amplitude rad, wavelength m)


def track() -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (m) and slope rates r = d alpha / dp (rad/m) of the test track."""
    x = np.arange(TRACK_START, TRACK_END + TRACK_STEP / 2, TRACK_STEP)
    r = sum(a * 2 * math.pi / w * np.cos(2 * math.pi * x / w) for a, w in WAVES)
    return x, r


def slope_at(p: float, x: np.ndarray, r: np.ndarray) -> float:
    """The exact integral from 0 of the piecewise-linear r (alpha(0) = 0)."""
    def integral(to: float) -> float:
        k = int(np.searchsorted(x, to, side="right") - 1)
        whole = float(np.sum((r[1:k + 1] + r[:k]) / 2 * np.diff(x[:k + 1])))
        rate = r[k] + (r[k + 1] - r[k]) * (to - x[k]) / (x[k + 1] - x[k])
        return whole + (r[k] + rate) / 2 * (to - x[k])

    return integral(p) - integral(0.0)


def acceleration(v: float, alpha: float, force: float) -> float:
    """dv/dt of the model (m/s^2)."""
    return (force - A - B * v - C * v * v) / M - G * math.sin(alpha)


def controller(v: float, alpha: float) -> float:
    """Traction force (kN): feed-forward of resistance and slope, saturated P on speed."""
    wanted = min(0.25, max(-0.4, 0.15 * (CRUISE - v)))
    force = A + B * v + C * v * v + M * G * math.sin(alpha) + M * wanted
    return round(force, 1)


@dataclass
class Run:
    """A simulated run: the truth at the reading times and the log rows."""

    times: np.ndarray
    truth: np.ndarray  # (601, 3): p, v, alpha
    true_acceleration: np.ndarray
    rows: list[tuple[float, str, float, float, str]]
    breakpoints: np.ndarray
    rates: np.ndarray


def simulate(seed: int = 7, duration: int = DURATION) -> Run:
    """Simulate the train and its sensors; readings at t = 0, 1, ..., duration."""
    rng = np.random.default_rng(seed)
    x, r = track()

    def rhs(_t: float, y: np.ndarray, force: float) -> list[float]:
        p, v, alpha = y
        rate = float(np.interp(p, x, r))
        return [v, acceleration(v, alpha, force), rate * v]

    reading_times = np.arange(duration + 1, dtype=float)
    control_times = np.arange(0.0, duration + CONTROL_PERIOD, CONTROL_PERIOD)
    control_times = np.round(control_times[control_times <= duration], 9)
    events = sorted(set(reading_times.tolist()) | set(control_times.tolist()))
    state = np.array([0.0, START_SPEED, slope_at(0.0, x, r)])
    force = controller(state[1], state[2])
    rows: list[tuple[float, str, float, float, str]] = []
    truth, accelerations = [], []
    now = 0.0
    for t in events:
        if t > now:
            solution = solve_ivp(rhs, (now, t), state, args=(force,), method="DOP853",
                                 rtol=1e-11, atol=1e-12)
            state = solution.y[:, -1]
            now = t
        if t in control_times:
            force = controller(state[1], state[2])
            rows.append((t, "Fj", force, force, "1"))
        if t in reading_times:
            a = acceleration(state[1], state[2], force)
            truth.append(state.copy())
            accelerations.append(a)
            for channel, value in (("gps", state[0]), ("radar", state[1]), ("acc1", a),
                                   ("acc2", a), ("acc3", a)):
                half = WINDOW[channel] / 2
                centre = value + 0.98 * half * (2 * rng.beta(2, 2) - 1)
                rows.append((t, channel, centre - half, centre + half, CONFIDENCE))
    return Run(reading_times, np.array(truth), np.array(accelerations), rows, x, r)


def write_files(run: Run, folder: Path, rows: list | None = None) -> tuple[Path, Path]:
    """Write ``log.csv`` (docs/reference.md §6) and ``track.csv`` into `folder`."""
    log = folder / "log.csv"
    with log.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time", "channel", "lower", "upper", "confidence"])
        for t, channel, lo, hi, confidence in run.rows if rows is None else rows:
            writer.writerow([repr(float(t)), channel, repr(float(lo)), repr(float(hi)),
                             confidence])
    table = folder / "track.csv"
    with table.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["x", "y"])
        for xi, ri in zip(run.breakpoints, run.rates, strict=True):
            writer.writerow([repr(float(xi)), repr(float(ri))])
    return log, table
