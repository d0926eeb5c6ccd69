"""The reliability plot of a coverage campaign: claimed risk against delivered miss rate.

One marker per (quantity, claimed-risk bin), log-log: x the mean claimed
risk of the bin's instants, y their miss rate, with its Clopper-Pearson
interval. The diagonal is "delivered = claimed"; the grey bar above each
marker's claim reaches the largest miss rate the claims allow at the test's
significance (the Poisson quantile of the bin's expected misses): a marker
above its bar is an overclaim, one below the diagonal is conservative. Bins
expecting fewer than :data:`MIN_EXPECTED` misses are left out. A bin without
a miss has rate 0, which a log axis cannot show: it is drawn as a hollow
triangle on the floor of the plot, below everything else, and a note there
says so (drawn at its rate's upper bound it would sit above the grey bar
and read as a violation where the verdict is "met"). Each quantity's legend
entry carries its verdict; markers of quantities sharing a bin are set
side by side (:data:`DODGE`), not on top of each other. Written with matplotlib's Agg backend,
atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

from cdci_gen.coverage.statistics import claim_band, clopper_pearson
from cdci_gen.files import write_png

MIN_EXPECTED = 0.5
"""Bins expecting fewer misses than this under their claims are left out (they say little)."""

FLOOR = 1.6
"""Bins without a miss are drawn this factor above the plot's lower edge (log scale)."""

DODGE = 1.25
"""Markers (and bars) of quantities sharing a bin are spread by this factor in x (log scale)."""


def reliability_figure(report, dpi: float = 110):
    """The reliability plot of a :class:`~cdci_gen.coverage.campaign.CoverageReport`.

    Returns
    -------
    matplotlib.figure.Figure
        Drawn, not saved (:func:`plot_reliability` saves it).
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from cdci_gen.coverage.campaign import verdict_text

    significance = report.significance
    figure = Figure(figsize=(7.5, 7.5), layout="constrained", dpi=dpi)
    ax = figure.subplots()
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    drawn = []  # (kind, quantity index, claimed, rate or None, low, high, allowed)
    for k, verdict in enumerate(report.quantities):
        for (quantity, where), count in sorted(report.tally.bins.items()):
            if quantity != verdict.name or count.expected < MIN_EXPECTED:
                continue
            claimed = count.expected / count.instants
            low, high = clopper_pearson(count.misses, count.instants, significance)
            allowed = claim_band(count.expected, count.instants, significance)
            rate = count.misses / count.instants if count.misses else None
            drawn.append((k, where, claimed, rate, low, high, allowed))
    values = [v for _, _, claimed, rate, low, _, allowed in drawn
              for v in (claimed, allowed, *((rate, low) if rate else ()))]
    highs = [high for *_, high, _ in drawn if high > 0]
    lowest = min([v for v in values if v > 0], default=1e-3)
    highest = max(values + highs, default=1e-1)
    lo, hi = lowest / 3.0, min(1.0, highest * 3.0)
    floor = lo * FLOOR
    band_label = f"allowed by the claims (significance {significance:g})"
    sharing: dict[object, list[int]] = {}
    for k, where, *_ in drawn:
        sharing.setdefault(where, []).append(k)
    with_misses = {k for k, _, _, rate, *_ in drawn if rate is not None}
    labelled: set[int] = set()
    for k, where, claimed, rate, low, high, allowed in drawn:
        colour = colours[k % len(colours)]
        verdict = report.quantities[k]
        # quantities sharing a bin side by side (with their bars), not on top of each other
        others = sharing[where]
        x = claimed * DODGE ** (others.index(k) - (len(others) - 1) / 2)
        ax.plot([x, x], [claimed, allowed], color="grey", alpha=0.35,
                linewidth=9, solid_capstyle="butt", label=band_label, zorder=1)
        band_label = "_"
        label = "_"
        if k not in labelled and (rate is not None or k not in with_misses):
            labelled.add(k)
            label = f"{verdict.name}: {verdict_text(verdict)}"
            if rate is None:
                label += " (no miss in any bin)"
        if rate is not None:
            ax.errorbar(x, rate, yerr=[[rate - low], [high - rate]], fmt="o",
                        color=colour, capsize=3, label=label, zorder=3)
        else:
            ax.plot(x, floor, "v", markerfacecolor="none", markeredgecolor=colour,
                    markersize=8, markeredgewidth=1.5, linestyle="none", label=label,
                    zorder=3)
    if any(rate is None for _, _, _, rate, *_ in drawn):
        ax.text(0.01, 0.07, "hollow triangles on the floor: bins without a miss (rate 0)",
                transform=ax.transAxes, ha="left", va="bottom", fontsize="small")
    ax.plot([lo, hi], [lo, hi], color="black", linewidth=1, label="delivered = claimed",
            zorder=2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("claimed risk per instant (mean over the bin's instants)")
    ax.set_ylabel(f"delivered miss rate (bars: Clopper-Pearson, {1 - significance:g})")
    c = report.campaign
    ax.set_title(
        f"{c.model}: {c.runs} runs of {c.duration:g} s, {c.law} errors, risk {c.risk:g}, "
        f"{c.correction} rule", fontsize="small",
    )
    handles, labels = ax.get_legend_handles_labels()
    order = {name: k for k, name in enumerate(v.name for v in report.quantities)}
    ranked = sorted(
        zip(labels, handles, strict=True),
        key=lambda entry: (-1 if entry[0].startswith("allowed") else
                           order.get(entry[0].split(":")[0], len(order))),
    )
    # below the axes: an overclaim's markers sit in the upper left, where a legend would be
    ax.legend([h for _, h in ranked], [label for label, _ in ranked], fontsize="small",
              loc="upper left", bbox_to_anchor=(0.0, -0.1))
    shown = {k for k, *_ in drawn}
    left_out = [v.name for k, v in enumerate(report.quantities) if k not in shown]
    if left_out:
        ax.text(0.01, 0.99, f"not drawn (every bin expects < {MIN_EXPECTED:g} misses): "
                f"{', '.join(left_out)}", transform=ax.transAxes, ha="left", va="top",
                fontsize="small")
    return figure


def plot_reliability(path: str | os.PathLike[str], report) -> Path:
    """Draw the reliability plot of a :class:`~cdci_gen.coverage.campaign.CoverageReport`.

    Returns
    -------
    pathlib.Path
        The PNG written (replaced only once complete).
    """
    return write_png(reliability_figure(report), path)
