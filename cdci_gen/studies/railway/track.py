"""The embedded default track of the railway study.

The track is given the way the model needs it: as the table ``r`` of the
slope rate d alpha / dp (rad/m), piecewise linear between breakpoints. The
slope itself is the exact integral of that table, so the slope the simulator
integrates (d alpha / dt = r(p) v) and the slope :meth:`Track.alpha` returns
are one and the same function of position: piecewise quadratic, continuous
with a continuous derivative.

The default profile is flat before the start (p <= 0), eases into a
sequence of hills and dips over the first 1.5 km, and reaches slopes of
about +-0.03 rad (3 %), the order of the paper's Fig. 2. It spans
-1 km .. 31 km, enough for 600 s at the study's cruise speed with margin on
both sides for the observers' position intervals.
"""

from __future__ import annotations

import bisect
import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cdci_gen.errors import TableError

TRACK_START = -1000.0
"""First breakpoint of the default track (m)."""

TRACK_END = 31000.0
"""Last breakpoint of the default track (m)."""

BREAKPOINT_SPACING = 100.0
"""Distance between the default track's breakpoints (m)."""

EASE_IN_LENGTH = 1500.0
"""Length over which the default profile eases from flat into its hills (m)."""

HILLS = ((0.018, 6000.0, 0.0), (0.012, 2300.0, 1.0))
"""The default profile's hills: (amplitude rad, wavelength m, phase rad) of each sine."""


@dataclass(frozen=True)
class Track:
    """A track profile: slope rate table and the slope it integrates to.

    Parameters
    ----------
    breakpoints : numpy.ndarray, shape (n,)
        Positions along the track (m), strictly increasing, n >= 2.
    rates : numpy.ndarray, shape (n,)
        Slope rate r = d alpha / dp at each breakpoint (rad/m); linear in
        between.
    alpha_start : float
        Slope at the first breakpoint (rad).

    Notes
    -----
    The track is defined only between its first and last breakpoint;
    :meth:`r` and :meth:`alpha` raise :class:`~cdci_gen.errors.TableError`
    beyond them rather than extrapolate.
    """

    breakpoints: np.ndarray
    rates: np.ndarray
    alpha_start: float

    def __post_init__(self) -> None:
        x = np.asarray(self.breakpoints, dtype=float)
        y = np.asarray(self.rates, dtype=float)
        if x.ndim != 1 or x.shape != y.shape or x.size < 2:
            raise TableError(
                f"track table r: breakpoints and rates must be 1-D of one length >= 2, "
                f"got shapes {x.shape} and {y.shape}"
            )
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(y)):
            raise TableError("track table r: breakpoints and rates must be finite")
        if np.any(np.diff(x) <= 0):
            raise TableError("track table r: breakpoints must be strictly increasing")
        object.__setattr__(self, "breakpoints", x)
        object.__setattr__(self, "rates", y)
        widths = np.diff(x)
        nodes = self.alpha_start + np.concatenate(
            ([0.0], np.cumsum(0.5 * (y[:-1] + y[1:]) * widths))
        )
        object.__setattr__(self, "_alpha_nodes", nodes)
        object.__setattr__(self, "_x_list", x.tolist())
        object.__setattr__(self, "_y_list", y.tolist())

    @property
    def start(self) -> float:
        """First breakpoint (m)."""
        return float(self.breakpoints[0])

    @property
    def end(self) -> float:
        """Last breakpoint (m)."""
        return float(self.breakpoints[-1])

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """The table ``r`` as ``(breakpoints, values)`` for the predictor (m, rad/m)."""
        return self.breakpoints.copy(), self.rates.copy()

    def _check(self, p: np.ndarray) -> None:
        if np.any(p < self.start) or np.any(p > self.end) or not np.all(np.isfinite(p)):
            raise TableError(
                f"track table r: position {float(np.min(p))}..{float(np.max(p))} m "
                f"outside the track [{self.start}, {self.end}] m"
            )

    def r(self, p: float | np.ndarray) -> float | np.ndarray:
        """Slope rate d alpha / dp at position(s) ``p`` (m) -> rad/m, piecewise linear."""
        q = np.asarray(p, dtype=float)
        self._check(q)
        out = np.interp(q, self.breakpoints, self.rates)
        return float(out) if out.ndim == 0 else out

    def r_scalar(self, p: float) -> float:
        """:meth:`r` at one position, without numpy overhead (for ODE right-hand sides)."""
        x, y = self._x_list, self._y_list
        if not x[0] <= p <= x[-1]:
            raise TableError(f"track table r: position {p} m outside the track [{x[0]}, {x[-1]}] m")
        k = min(bisect.bisect_right(x, p) - 1, len(x) - 2)
        return y[k] + (y[k + 1] - y[k]) * (p - x[k]) / (x[k + 1] - x[k])

    def dr_dp(self, p: float | np.ndarray) -> float | np.ndarray:
        """Derivative of the slope rate (rad/m^2): the slope of the segment holding ``p``.

        At a breakpoint the right-hand segment's slope is returned (the last
        segment's at the last breakpoint).
        """
        q = np.asarray(p, dtype=float)
        self._check(q)
        k = np.clip(np.searchsorted(self.breakpoints, q, side="right") - 1, 0, self.rates.size - 2)
        out = (self.rates[k + 1] - self.rates[k]) / (self.breakpoints[k + 1] - self.breakpoints[k])
        return float(out) if out.ndim == 0 else out

    def alpha(self, p: float | np.ndarray) -> float | np.ndarray:
        """Slope at position(s) ``p`` (rad): the exact integral of :meth:`r` from the start."""
        q = np.asarray(p, dtype=float)
        self._check(q)
        x, y = self.breakpoints, self.rates
        k = np.clip(np.searchsorted(x, q, side="right") - 1, 0, y.size - 2)
        s = q - x[k]
        slope = (y[k + 1] - y[k]) / (x[k + 1] - x[k])
        out = self._alpha_nodes[k] + y[k] * s + 0.5 * slope * s * s
        return float(out) if out.ndim == 0 else out

    def max_abs_alpha(self) -> float:
        """The largest |alpha| over the whole track (rad), exactly.

        Within a segment alpha is quadratic: its extremes are at the segment's
        ends or where r crosses zero inside it.
        """
        x, y = self.breakpoints, self.rates
        candidates = [x]
        crossing = (y[:-1] * y[1:]) < 0
        if np.any(crossing):
            k = np.flatnonzero(crossing)
            candidates.append(x[k] - y[k] * (x[k + 1] - x[k]) / (y[k + 1] - y[k]))
        return float(np.max(np.abs(self.alpha(np.concatenate(candidates)))))

    def write_csv(self, path: str | Path) -> Path:
        """Write the table ``r`` in the contract's track format (header ``x,y``).

        Returns the path written. The values are written with full precision
        (``repr``), so reading the file back gives the same table bit for bit.
        """
        target = Path(path)
        with target.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["x", "y"])
            for x, y in zip(self.breakpoints, self.rates, strict=True):
                writer.writerow([repr(float(x)), repr(float(y))])
        return target


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C1 ease 3s^2 - 2s^3 on [0, 1] (0 before, 1 after) and its derivative in s."""
    c = np.clip(s, 0.0, 1.0)
    inside = (s > 0.0) & (s < 1.0)
    return c * c * (3.0 - 2.0 * c), np.where(inside, 6.0 * c * (1.0 - c), 0.0)


def default_track() -> Track:
    """The study's embedded track.

    The designed slope is ``w(p) * sum_i a_i sin(2 pi p / L_i + phi_i)`` with
    the hills of :data:`HILLS` and ``w`` a C1 ease-in over
    :data:`EASE_IN_LENGTH`; the table samples its derivative at breakpoints
    :data:`BREAKPOINT_SPACING` apart, and the slope is that table's integral
    from alpha = 0 at the start. Its largest |alpha| is just under 0.03 rad.

    Returns
    -------
    Track
        The same track on every call (it is computed, not random).
    """
    p = np.arange(TRACK_START, TRACK_END + BREAKPOINT_SPACING / 2, BREAKPOINT_SPACING)
    wave = np.zeros_like(p)
    wave_rate = np.zeros_like(p)
    for amplitude, wavelength, phase in HILLS:
        k = 2.0 * math.pi / wavelength
        wave += amplitude * np.sin(k * p + phase)
        wave_rate += amplitude * k * np.cos(k * p + phase)
    ease, ease_rate = _smoothstep(p / EASE_IN_LENGTH)
    rates = ease_rate / EASE_IN_LENGTH * wave + ease * wave_rate
    return Track(breakpoints=p, rates=rates, alpha_start=0.0)
