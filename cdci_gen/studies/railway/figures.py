"""The railway study's figures (matplotlib, Agg backend, PNG).

The paper's Fig. 2 (the simulated trajectory), Fig. 3 (the confidence
interval observer's error intervals), Fig. 4 (the EKF's error intervals),
Figs. 5-7 (an outlier on the position, the velocity and one accelerometer at
t = 25 s: EKF and CIO side by side) and a histogram of the Monte Carlo miss
counts. Error intervals are drawn as the interval minus the truth: the truth
is inside while the band straddles zero; a miss is marked with a dot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cdci_gen.studies.plotting import mark_off_scale, robust_limit, save_figure  # noqa: E402
from cdci_gen.studies.railway.simulate import Truth  # noqa: E402
from cdci_gen.studies.railway.study import QUANTITIES, Estimate  # noqa: E402

LABELS = {
    "p": "position error (m)",
    "v": "velocity error (m/s)",
    "alpha": "slope error (rad)",
    "acceleration": "acceleration error (m/s²)",
}
"""Axis label of each quantity's error."""

COLOURS = {
    "cio-aware": "tab:green",
    "cio-paper": "tab:blue",
    "cio-horizon": "tab:orange",
    "ekf": "tab:red",
}
"""One colour per method, the same in every figure."""



def trajectory(truth: Truth, path: Path) -> Path:
    """Fig. 2: position, speed, slope, acceleration and force over the 600 s."""
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    series = [
        (truth.p / 1000.0, "position (km)"),
        (truth.v, "speed (m/s)"),
        (truth.alpha, "slope α (rad)"),
        (truth.acceleration, "dv/dt (m/s²)"),
    ]
    for ax, (values, label) in zip(axes, series, strict=False):
        ax.plot(truth.times, values, color="black", lw=1.2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[4].step(truth.force_times, truth.force, where="post", color="tab:purple", lw=1.0)
    axes[4].set_ylabel("traction Fj (kN)")
    axes[4].grid(alpha=0.3)
    axes[4].set_xlabel("time (s)")
    axes[0].set_title("Fig. 2 — simulated trajectory (embedded track, cruise control)")
    return save_figure(fig, path, hspace=0.12)


def _count(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _error_band(ax, estimate: Estimate, truth: Truth, quantity: str, colour: str, label: str):
    times = estimate.times
    index = np.searchsorted(truth.times, times)
    value = truth.quantity(quantity)[index]
    lower = estimate.lower[quantity] - value
    upper = estimate.upper[quantity] - value
    ax.fill_between(times, lower, upper, step="mid", color=colour, alpha=0.25, lw=0)
    ax.plot(times, lower, color=colour, lw=0.7, label=label)
    ax.plot(times, upper, color=colour, lw=0.7)
    miss = (lower > 0) | (upper < 0)
    if np.any(miss):
        ax.plot(
            times[miss],
            np.zeros(np.count_nonzero(miss)),
            "o",
            color="black",
            ms=3.5,
            label=_count(np.count_nonzero(miss), "miss", "misses"),
            zorder=4,
        )
    ax.axhline(0.0, color="black", lw=0.8)
    return lower, upper


def error_intervals_figure(estimates: Sequence[Estimate], truth: Truth, title: str):
    """Figs. 3 and 4: each quantity's error interval over time, one column per method.

    One column per method, not all in one panel: the CIO's rules give
    nearly the same intervals on Test 1, so one drawn over another would
    hide it. Rows share their y-scale, set by
    :func:`~cdci_gen.studies.plotting.robust_limit`.
    Returns the pyplot figure (:func:`error_intervals` saves and closes it).
    """
    columns = len(estimates)
    fig, axes = plt.subplots(
        len(QUANTITIES), columns, figsize=(4.0 + 3.6 * columns, 9), sharex=True, sharey="row",
        squeeze=False,
    )
    for row, quantity in enumerate(QUANTITIES):
        drawn = []
        for column, estimate in enumerate(estimates):
            ax = axes[row][column]
            lower, upper = _error_band(
                ax, estimate, truth, quantity, COLOURS.get(estimate.method, "gray"),
                estimate.label,
            )
            drawn.append((ax, lower, upper, estimate.times))
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
        axes[row][0].set_ylabel(LABELS[quantity])
        limit = robust_limit([b for _, lower, upper, _ in drawn for b in (lower, upper)])
        if limit is not None:
            axes[row][0].set_ylim(-limit, limit)
            for ax, lower, upper, at in drawn:
                mark_off_scale(ax, lower, upper, at, limit)
    for column, estimate in enumerate(estimates):
        axes[0][column].set_title(estimate.label, fontsize=10)
        axes[-1][column].set_xlabel("time (s)")
    fig.suptitle(title + "\n(interval minus the truth: the truth is inside while the band "
                 "straddles 0; a dot is a miss)", fontsize=10)
    fig.subplots_adjust(**_margins(fig))
    return fig


def _margins(fig) -> dict[str, float]:
    """Margins of :func:`error_intervals_figure`: an inch on the left for the labels."""
    return {"left": 1.0 / fig.get_figwidth(), "right": 0.98, "top": 0.91, "bottom": 0.06,
            "hspace": 0.12, "wspace": 0.08}


def error_intervals(estimates: Sequence[Estimate], truth: Truth, path: Path, title: str) -> Path:
    """Figs. 3 and 4 (:func:`error_intervals_figure`), written to ``path``."""
    fig = error_intervals_figure(estimates, truth, title)
    return save_figure(fig, path, **_margins(fig))


def outlier_case(
    estimates: Sequence[Estimate],
    truth: Truth,
    path: Path,
    title: str,
    window: tuple[float, float] = (15.0, 60.0),
    guaranteed_note: str = "",
) -> Path:
    """Figs. 5-7: one column per method (EKF, then the CIO rules), one row per quantity."""
    fig, axes = plt.subplots(
        len(QUANTITIES),
        len(estimates),
        figsize=(4.2 * len(estimates), 9),
        sharex=True,
        squeeze=False,
    )
    for column, estimate in enumerate(estimates):
        keep = (estimate.times >= window[0]) & (estimate.times <= window[1])
        clipped = estimate.restricted(keep)
        for row, quantity in enumerate(QUANTITIES):
            ax = axes[row][column]
            _error_band(
                ax, clipped, truth, quantity, COLOURS.get(estimate.method, "gray"), estimate.label
            )
            ax.axvline(25.0, color="gray", ls=":", lw=0.8)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
            if column == 0:
                ax.set_ylabel(LABELS[quantity])
        axes[0][column].set_title(estimate.label)
        axes[-1][column].set_xlabel("time (s)")
    fig.suptitle(title + (f"\n{guaranteed_note}" if guaranteed_note else ""))
    return save_figure(fig, path, left=0.08, right=0.98, top=0.9, hspace=0.12, wspace=0.3)


def monte_carlo_histogram(
    misses: Mapping[str, Mapping[str, Sequence[int]]], labels: Mapping[str, str], path: Path
) -> Path:
    """Histogram of the miss counts per run, one panel per quantity, one colour per method."""
    fig, axes = plt.subplots(1, len(QUANTITIES), figsize=(14, 3.8))
    for ax, quantity in zip(axes, QUANTITIES, strict=True):
        top = max(max(counts[quantity]) for counts in misses.values())
        bins = np.arange(-0.5, top + 1.5, max(1, (top + 1) // 30 or 1))
        for method, counts in misses.items():
            values = np.asarray(counts[quantity])
            ax.hist(
                values,
                bins=bins,
                alpha=0.55,
                color=COLOURS.get(method, "gray"),
                label=f"{labels[method]}: {values.size} runs, mean {values.mean():.1f}",
            )
        ax.set_title(quantity)
        ax.set_xlabel("misses out of 601 instants")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("runs")
    fig.suptitle("Monte Carlo of Test 1, one run per noise seed: intervals that miss the truth")
    return save_figure(fig, path, left=0.05, right=0.99, top=0.84, bottom=0.14, wspace=0.25)


FIGURE_FILES = {
    "trajectory": "fig2_trajectory.png",
    "cio": "fig3_cio_error_intervals.png",
    "ekf": "fig4_ekf_error_intervals.png",
    "position": "fig5_outlier_position.png",
    "velocity": "fig6_outlier_velocity.png",
    "acceleration": "fig7_outlier_acceleration.png",
    "monte_carlo": "monte_carlo_misses.png",
}
"""File name of each figure in the output folder."""

OUTLIER_TITLES = {
    "position": "Fig. 5 — outlier on the GPS (position) at t = 25 s",
    "velocity": "Fig. 6 — outlier on the radar (velocity) at t = 25 s",
    "acceleration": "Fig. 7 — outlier on accelerometer 1 at t = 25 s",
}


def figure_jobs(
    truth: Truth,
    test1: Mapping[str, Estimate],
    test2: Mapping[str, dict],
    monte: Mapping[str, Mapping[str, Sequence[int]]] | None,
    out: Path,
) -> list[tuple[Callable[..., Path], tuple, dict]]:
    """Every figure of the study as ``(function, args, kwargs)``, for :func:`draw`."""
    from cdci_gen.studies.railway.study import METHOD_LABELS

    jobs: list[tuple[Callable[..., Path], tuple, dict]] = [
        (trajectory, (truth, out / FIGURE_FILES["trajectory"]), {})
    ]
    cio = [test1[m] for m in ("cio-aware", "cio-paper", "cio-horizon") if m in test1]
    if cio:
        title = "Fig. 3 — confidence interval observer: error intervals"
        jobs.append((error_intervals, (cio, truth, out / FIGURE_FILES["cio"], title), {}))
    if "ekf" in test1:
        title = "Fig. 4 — EKF, 99.99 % intervals: error intervals"
        jobs.append(
            (error_intervals, ([test1["ekf"]], truth, out / FIGURE_FILES["ekf"], title), {})
        )
    for case, data in test2.items():
        estimates = data["estimates"]
        shown = [
            estimates[m] for m in ("ekf", "cio-paper", "cio-aware", "cio-horizon") if m in estimates
        ]
        note = ""
        guaranteed = estimates.get("guaranteed")
        if guaranteed is not None and guaranteed.failure is not None:
            failure = guaranteed.failure
            note = (
                f"guaranteed observer: empty intersection at t = {failure.time:g} s "
                f"on {failure.state}"
            )
        elif guaranteed is not None:
            note = "guaranteed observer: no empty intersection"
        args = (shown, truth, out / FIGURE_FILES[case], OUTLIER_TITLES[case])
        jobs.append((outlier_case, args, {"guaranteed_note": note}))
    if monte:
        args = (monte, METHOD_LABELS, out / FIGURE_FILES["monte_carlo"])
        jobs.append((monte_carlo_histogram, args, {}))
    return jobs


def draw(job: tuple[Callable[..., Path], tuple, dict]) -> Path:
    """Draw one job of :func:`figure_jobs`; returns the path written."""
    function, args, kwargs = job
    return function(*args, **kwargs)
