"""The vessel study's figures (matplotlib, Agg backend, PNG).

The track (the true path and the CIO's position boxes every 10 s from
t = 10 s and every 2 s through the GNSS outage), the heading over time (the
unwrapped truth and the compass readings, then the CIO's and the EKF's
intervals about the truth, each in its own panel with its misses marked,
the wraps at ±pi marked), and the outage
figure (the x and y widths through the outage for the three bound methods,
each propagated from the same box).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from cdci_gen.studies.common import Estimate  # noqa: E402
from cdci_gen.studies.plotting import mark_off_scale, robust_limit, save_figure  # noqa: E402
from cdci_gen.studies.vessel.simulate import Readings, Truth  # noqa: E402
from cdci_gen.studies.vessel.study import OutageGrowth  # noqa: E402

COLOURS = {"cio-aware": "tab:green", "cio-paper": "tab:blue", "ekf": "tab:red"}
"""One colour per method, the same in every figure."""

OUTAGE_STYLES = {
    "exact": ("tab:green", "-", "exact (analytic candidates)"),
    "decoupled": ("tab:orange", "--", "decoupled: max{u cos ψ} − min{v sin ψ}"),
    "plain": ("tab:gray", ":", "plain interval arithmetic"),
}
"""Colour, line style and legend of each outage bound method."""

FIGURE_FILES = {
    "track": "vessel_track.png",
    "heading": "vessel_heading.png",
    "outage": "vessel_outage.png",
}
"""File name of each figure in the output folder."""

BOX_EVERY = 10.0
"""Position boxes on the track every this many seconds (s)..."""

BOX_EVERY_IN_OUTAGE = 2.0
"""... and every this many through the outage (s)."""




def track(truth: Truth, estimate: Estimate, path: Path) -> Path:
    """The true path with the CIO's position boxes (every 10 s; every 2 s in the outage)."""
    fig, ax = plt.subplots(figsize=(8, 7))
    x, y = truth.quantity("x"), truth.quantity("y")
    ax.plot(x, y, color="black", lw=1.0, label="true path")
    start, end = truth.outage
    times = estimate.times
    regular = np.isclose(np.remainder(times + 1e-9, BOX_EVERY), 0.0, atol=1e-6) & (times > 0)
    inside = (times > start) & (times <= end)
    dense = inside & np.isclose(np.remainder(times + 1e-9, BOX_EVERY_IN_OUTAGE), 0.0, atol=1e-6)
    for k in np.flatnonzero(regular | dense):
        lo = (estimate.lower["x"][k], estimate.lower["y"][k])
        hi = (estimate.upper["x"][k], estimate.upper["y"][k])
        colour = "tab:orange" if inside[k] else "tab:green"
        ax.add_patch(
            Rectangle(lo, hi[0] - lo[0], hi[1] - lo[1], fill=False, ec=colour, lw=0.9)
        )
    ax.plot([], [], color="tab:green", lw=0.9, label=f"CIO position box, every {BOX_EVERY:g} s")
    ax.plot(
        [],
        [],
        color="tab:orange",
        lw=0.9,
        label=f"GNSS outage {start:g}-{end:g} s: box every {BOX_EVERY_IN_OUTAGE:g} s",
    )
    ax.plot(x[0], y[0], "o", color="black", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, earth-fixed)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Cybership II: zig-zag about west, then circles — truth and CIO position boxes")
    return save_figure(fig, path, left=0.1, bottom=0.08)


def heading_figure(truth: Truth, estimates: Mapping[str, Estimate], readings: Readings):
    """The heading figure (see :func:`heading`), drawn; returns the pyplot figure."""
    rows = 1 + len(estimates)
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.2 + 2.6 * len(estimates)), sharex=True,
                             gridspec_kw={"height_ratios": [1.3] + [1.0] * len(estimates)})
    top = axes[0]
    psi = truth.quantity("psi")
    top.plot(truth.times, psi, color="black", lw=1.0, label="true heading (unwrapped)")
    compass = 0.5 * (readings.lower["compass"] + readings.upper["compass"])
    top.plot(
        readings.times["compass"][::5], compass[::5], ".", color="tab:purple", ms=2,
        label="compass reading in (−π, π] (every 5th)",
    )
    for k in range(-1, int(np.max(psi) / math.pi) + 2, 2):
        top.axhline(k * math.pi, color="gray", lw=0.6, ls=":")
    top.set_ylabel("heading ψ (rad)")
    top.grid(alpha=0.3)
    top.legend(loc="upper left", fontsize=8)
    wraps = np.flatnonzero(np.diff(np.floor((psi + math.pi) / (2 * math.pi))) != 0)
    top.set_title(
        f"Heading: {len(wraps)} crossings of ±π by the compass, "
        f"{math.degrees(truth.turned):.0f}° turned (below: each method about the truth)"
    )
    for ax, (method, estimate) in zip(axes[1:], estimates.items(), strict=True):
        value = estimate.truth_at(truth, "psi")
        colour = COLOURS.get(method, "gray")
        lower, upper = estimate.lower["psi"] - value, estimate.upper["psi"] - value
        ax.fill_between(estimate.times, lower, upper, color=colour, alpha=0.3, lw=0)
        ax.plot(estimate.times, lower, color=colour, lw=0.5, label=estimate.label)
        ax.plot(estimate.times, upper, color=colour, lw=0.5)
        miss = ~estimate.holds(truth, "psi")
        if np.any(miss):
            # over the band, in black: each method in its own panel at its own scale, so
            # a narrow method's misses are not buried under a wide one's band
            ax.plot(estimate.times[miss], np.zeros(np.count_nonzero(miss)), "o",
                    color="black", ms=2.5, zorder=4,
                    label=f"{int(np.count_nonzero(miss))} misses")
        for k in wraps:
            ax.axvline(truth.times[k], color="gray", lw=0.5, ls=":")
        ax.axhline(0.0, color="black", lw=0.8)
        limit = robust_limit([lower, upper])
        if limit is not None:
            ax.set_ylim(-limit, limit)
            mark_off_scale(ax, lower, upper, estimate.times, limit)
        ax.set_ylabel(f"{estimate.label}:\ninterval − truth (rad)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s); dotted: the compass wraps at ±π")
    return fig


def heading(
    truth: Truth, estimates: Mapping[str, Estimate], readings: Readings, path: Path
) -> Path:
    """Heading over time: the unwrapped truth with the compass readings, then per method
    its interval about the truth (its own panel and scale) with its misses marked."""
    return save_figure(heading_figure(truth, estimates, readings), path, left=0.12,
                       hspace=0.1, top=0.95)


def outage(growth: OutageGrowth, path: Path) -> Path:
    """x and y box widths through the GNSS outage, per bound method, from the same box."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for column, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        for method, width in growth.width.items():
            colour, style, label = OUTAGE_STYLES[method]
            final = width[-2, column]
            ax.plot(growth.times, width[:, column], color=colour, ls=style, lw=1.4,
                    label=f"{label}: {final:.3f} m before the fix")
        ax.set_ylabel(f"{name} width (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel(f"time (s); GNSS silent after the fix at {growth.start:g} s "
                        f"until {growth.end:g} s")
    axes[0].set_title("GNSS outage: position widths by the predictor alone, three bound methods")
    return save_figure(fig, path, left=0.11, hspace=0.08)


def figure_jobs(
    truth: Truth,
    run: Mapping[str, Estimate],
    readings: Readings,
    growth: OutageGrowth | None,
    out: Path,
) -> list[tuple[Callable[..., Path], tuple, dict]]:
    """Every figure of the study as ``(function, args, kwargs)``, for :func:`draw`."""
    jobs: list[tuple[Callable[..., Path], tuple, dict]] = []
    if "cio-aware" in run:
        jobs.append((track, (truth, run["cio-aware"], out / FIGURE_FILES["track"]), {}))
    shown = {m: run[m] for m in ("ekf", "cio-aware") if m in run}
    if shown:
        jobs.append((heading, (truth, shown, readings, out / FIGURE_FILES["heading"]), {}))
    if growth is not None:
        jobs.append((outage, (growth, out / FIGURE_FILES["outage"]), {}))
    return jobs


def draw(job: tuple[Callable[..., Path], tuple, dict]) -> Path:
    """Draw one job of :func:`figure_jobs`; returns the path written."""
    function, args, kwargs = job
    return function(*args, **kwargs)
