"""The ``--plot`` figure: each state's interval over time, and its width, with the readings.

One row per state. Left, the interval over time as a band, the readings
of every sensor measuring that state directly as dots at their midpoints
(drawn over the band). Right, the interval's width over time with each
reading's window width, and a cross where the state missed its objective:
a width shows what a 5-m interval on a 16-km run cannot, without drawing a
band of constant width as a solid block. Axes carry the model's units
(``Model(units=...)``) where it declares them. Drawn with matplotlib's Agg
backend (no display needed) and written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from cdci_gen.files import write_png
from cdci_gen.logs import MeasurementLog
from cdci_gen.observer.observer import ObserverResult
from cdci_gen.scenario import Scenario

READING_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:pink")
"""One colour per sensor of a state, in the scenario's order."""

MAX_DOTS = 150
"""At most about this many reading midpoints per sensor are drawn over a band (every
k-th beyond), so that a long log's dots do not cover the interval they read."""

SCALE_QUANTILE = 0.99
"""A width panel's scale covers this quantile of the widths, unless the widest is within
1.5 times it."""


def _with_unit(text: str, unit: str | None) -> str:
    return f"{text} ({unit})" if unit else text


def estimates_figure(
    result: ObserverResult, log: MeasurementLog, scenario: Scenario, *,
    title: str | None = None, units: Mapping[str, str] | None = None, dpi: float = 110,
):
    """The figure of a run's estimates (see the module docstring), drawn, not saved.

    Parameters
    ----------
    result : ObserverResult
        The run's estimates.
    log : MeasurementLog
        The readings (those of sensors measuring a state are drawn).
    scenario : Scenario
        Says which sensor measures which state.
    title : str, optional
        The figure's title (the model and the log, say).
    units : mapping of str to str, optional
        State name -> unit, for the axes (``Model.units``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    units = dict(units or {})
    n = len(result.states)
    figure = Figure(figsize=(12, 2.4 * n + 0.6), layout="constrained", dpi=dpi)
    grid = figure.subplots(n, 2, sharex=True, squeeze=False)
    measures = {s.name: s.state for s in scenario.sensors if s.state is not None}
    times = result.times
    for i, state in enumerate(result.states):
        whole, width = grid[i]
        unit = units.get(state)
        whole.fill_between(times, result.lower[:, i], result.upper[:, i], alpha=0.35,
                           color="tab:blue", lw=0, label="interval", zorder=1)
        width.plot(times, result.upper[:, i] - result.lower[:, i], color="tab:blue", lw=1.2,
                   label="interval width", zorder=2)
        channels = sorted({c for c, s in measures.items() if s == state})
        for k, channel in enumerate(channels):
            colour = READING_COLOURS[k % len(READING_COLOURS)]
            rows = [r for r in log if r.channel == channel]
            at = np.array([r.time for r in rows])
            lo = np.array([r.lower for r in rows])
            hi = np.array([r.upper for r in rows])
            every = max(1, -(-len(at) // MAX_DOTS))
            shown = "midpoints" if every == 1 else f"midpoints, every {every}th"
            whole.plot(at[::every], ((lo + hi) / 2)[::every], ".", color=colour,
                       markersize=2.5, zorder=3, label=f"{channel} readings ({shown})")
            width.plot(at, hi - lo, ".", color=colour, markersize=3, zorder=3,
                       label=f"{channel} window")
        missed = np.array([met[i] is False for met in result.objective_met], dtype=bool)
        if missed.any():
            width.plot(times[missed], (result.upper[:, i] - result.lower[:, i])[missed], "x",
                       color="tab:red", markersize=4, zorder=4,
                       label=f"objective missed ({int(missed.sum())} of {len(times)} instants)")
        widths = result.upper[:, i] - result.lower[:, i]
        widths = widths[np.isfinite(widths)]
        if widths.size and widths.max() > 0:
            # from 0, so that a constant width reads as one; a start-up box far wider
            # than the rest is cut off and said so, not allowed to set the scale
            top = float(np.quantile(widths, SCALE_QUANTILE))
            top = float(widths.max()) if top <= 0 or widths.max() <= 1.5 * top else top
            width.set_ylim(0.0, 1.25 * top)
            if widths.max() > 1.25 * top:
                width.annotate(f"off scale: up to {widths.max():.3g} (start-up)",
                               xy=(0.01, 0.97), xycoords="axes fraction", ha="left",
                               va="top", fontsize="small")
        width.ticklabel_format(axis="y", useOffset=False)
        whole.set_ylabel(_with_unit(state, unit))
        width.set_ylabel(_with_unit(f"{state} width", unit))
        whole.legend(loc="upper right", fontsize="small")
        width.legend(loc="lower right", fontsize="small")
    grid[0, 0].set_title("interval over time, at its reported confidence")
    grid[0, 1].set_title("interval width over time, and the readings' windows")
    for ax in grid[-1]:
        ax.set_xlabel("time (s)")
    heading = title or "estimates"
    if result.condition is not None:
        heading += f"\nstopped: {result.condition}"
    figure.suptitle(heading)
    return figure


def plot_estimates(
    path: str | os.PathLike[str], result: ObserverResult, log: MeasurementLog,
    scenario: Scenario, *, title: str | None = None, units: Mapping[str, str] | None = None,
) -> Path:
    """Draw the estimates of a run (:func:`estimates_figure`) and write them as a PNG.

    Parameters
    ----------
    path : path-like
        The PNG file, replaced only once complete.
    result, log, scenario, title, units
        As for :func:`estimates_figure`.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    return write_png(estimates_figure(result, log, scenario, title=title, units=units), path)
