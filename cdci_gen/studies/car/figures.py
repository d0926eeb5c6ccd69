"""The car study's figures (matplotlib, Agg backend, PNG), one set per drive.

- ``car_<drive>_track.png``: the true path (CommonRoad's) with the CIO's
  and the guaranteed observer's position boxes every :data:`BOX_EVERY` s,
  and beside it each method's sx and sy intervals about the truth over time;
- ``car_<drive>_heading_slip.png``: the heading and the slip angle over
  time, each method's interval about the truth (the heading's interval
  moved by the whole number of turns that brings its middle nearest the
  unwrapped truth), and below them the CIO's reported risk of both on a log
  scale against the objective.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from cdci_gen.studies.car.simulate import Truth  # noqa: E402
from cdci_gen.studies.common import METHOD_LABELS, Estimate  # noqa: E402
from cdci_gen.studies.plotting import save_figure  # noqa: E402

COLOURS = {"cio-memory": "tab:blue", "cio-aware": "tab:green", "ekf": "tab:red",
           "guaranteed": "tab:purple"}
"""One colour per method, the same in every figure."""

BOX_EVERY = 20.0
"""Position boxes on the track every this many seconds (s)."""


def _rows_every(times: np.ndarray, every: float) -> np.ndarray:
    marks = np.arange(every, times[-1] + 1e-9, every) if times.size else np.array([])
    index = np.searchsorted(times, marks - 1e-9)
    return np.unique(index[index < times.size])


def track(truth: Truth, runs: Mapping[str, Estimate], path: Path) -> Path:
    """The true path with the position boxes; beside it each method's sx and sy about the truth."""
    fig = plt.figure(figsize=(13, 6))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(truth.quantity("sx"), truth.quantity("sy"), color="black", lw=1.0,
            label="true path (CommonRoad)")
    for method in ("cio-memory", "cio-aware", "guaranteed"):
        estimate = runs.get(method)
        if estimate is None or estimate.times.size == 0:
            continue
        for k in _rows_every(estimate.times, BOX_EVERY):
            lo_x, hi_x = estimate.lower["sx"][k], estimate.upper["sx"][k]
            lo_y, hi_y = estimate.lower["sy"][k], estimate.upper["sy"][k]
            ax.add_patch(Rectangle((lo_x, lo_y), hi_x - lo_x, hi_y - lo_y, fill=False,
                                   edgecolor=COLOURS[method], lw=1.0))
        ax.plot([], [], color=COLOURS[method], label=f"{METHOD_LABELS[method]} box every "
                f"{BOX_EVERY:g} s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("sx (m)")
    ax.set_ylabel("sy (m)")
    ax.set_title(f"{truth.drive}: track")
    ax.legend(loc="best", fontsize=8)
    for row, quantity in enumerate(("sx", "sy")):
        ax = fig.add_subplot(2, 2, 2 * row + 2)
        for method, estimate in runs.items():
            if estimate.times.size == 0:
                continue
            t, lo, hi = _about_truth(estimate, truth, quantity)
            ax.fill_between(t, np.clip(lo, -5, 5), np.clip(hi, -5, 5), lw=0, alpha=0.3,
                            color=COLOURS.get(method, "gray"),
                            label=METHOD_LABELS.get(method, method))
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_ylim(-5, 5)
        ax.set_ylabel(f"{quantity}: interval − truth (m)")
        if row == 0:
            ax.legend(loc="upper right", fontsize=8)
        else:
            ax.set_xlabel("time (s)")
    return save_figure(fig, path, left=0.07, right=0.98, bottom=0.08, wspace=0.25)


def _about_truth(estimate: Estimate, truth: Truth, quantity: str):
    """(times, lower - truth, upper - truth), an angle moved by whole turns nearest the truth."""
    value = estimate.truth_at(truth, quantity)
    lower, upper = estimate.lower[quantity], estimate.upper[quantity]
    if quantity in estimate.periods:
        period = estimate.periods[quantity]
        turns = np.round(((lower + upper) / 2 - value) / period)
        turns = np.where(np.isfinite(turns), turns, 0.0)
        lower, upper = lower - turns * period, upper - turns * period
    return estimate.times, lower - value, upper - value


def heading_slip(truth: Truth, runs: Mapping[str, Estimate], objective: float,
                 path: Path) -> Path:
    """Heading and slip intervals about the truth, and the CIO's risks of both."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for ax, quantity, unit, clip in ((axes[0], "psi", "rad", 4.0), (axes[1], "beta", "rad", 0.3)):
        for method, estimate in runs.items():
            if estimate.times.size == 0:
                continue
            t, lo, hi = _about_truth(estimate, truth, quantity)
            ax.fill_between(t, np.clip(lo, -clip, clip), np.clip(hi, -clip, clip),
                            color=COLOURS.get(method, "gray"), alpha=0.3, lw=0,
                            label=METHOD_LABELS.get(method, method))
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_ylim(-clip, clip)
        name = "heading ψ" if quantity == "psi" else "slip angle β"
        ax.set_ylabel(f"{name}: interval − truth ({unit})")
        ax.legend(loc="upper right", fontsize=8)
    ax = axes[2]
    drawn = False
    for method in ("cio-memory", "cio-aware"):
        cio = runs.get(method)
        if cio is None or cio.risk is None or not cio.times.size:
            continue
        for quantity, style in (("psi", "-"), ("beta", "--")):
            ax.semilogy(cio.times, np.maximum(cio.risk[quantity], 1e-12), style,
                        color=COLOURS[method], label=f"{METHOD_LABELS[method]}: risk of {quantity}")
        drawn = True
    if drawn:
        ax.axhline(1.0 - objective, color="black", lw=0.8, ls=":", label="objective")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_ylabel("reported risk")
    ax.set_xlabel("time (s)")
    axes[0].set_title(f"{truth.drive}: heading and slip angle"
                      + (" (the heading's intervals as the turn nearest the truth)"
                         if math.isfinite(objective) else ""))
    return save_figure(fig, path, left=0.1, bottom=0.06, top=0.95)


def draw_all(truth: Truth, runs: Mapping[str, Estimate], objective: float,
             out: Path) -> list[Path]:
    """Every figure of one drive into ``out``."""
    return [
        track(truth, runs, out / f"car_{truth.drive}_track.png"),
        heading_slip(truth, runs, objective, out / f"car_{truth.drive}_heading_slip.png"),
    ]
