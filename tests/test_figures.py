"""Every figure, rendered small: its labels, its legend, and every legend entry visible.

A reviewer must be able to read each figure without the table beside it:
axes say what and in which unit, each legend entry names something one can
see (not an empty or hidden artist), and the figures' known traps are
checked by name.
"""

from __future__ import annotations

import pytest
from figure_checks import check_figure

from cdci_gen.coverage import Campaign, run_campaign


@pytest.fixture(scope="module")
def coverage_report():
    return run_campaign(Campaign(model="railway", runs=2, duration=60.0, risk=0.05))


def test_the_reliability_plot_explains_every_marker(coverage_report):
    from cdci_gen.coverage.plot import reliability_figure

    figure = reliability_figure(coverage_report, dpi=40)
    check_figure(
        figure,
        xlabels=["claimed risk per instant"],
        ylabels=["delivered miss rate (bars: Clopper-Pearson"],
        legends=[["allowed by the claims", "p: met", "v: met", "alpha: met",
                  "acceleration: met", "delivered = claimed"]],
    )


def test_a_bin_without_a_miss_sits_on_the_floor_not_above_the_allowed_band(coverage_report):
    from cdci_gen.coverage.plot import reliability_figure

    figure = reliability_figure(coverage_report, dpi=40)
    (ax,) = figure.get_axes()
    floor = ax.get_ylim()[0]
    triangles = [line for line in ax.get_lines() if line.get_marker() == "v"]
    assert triangles, "the campaign is chosen to have bins without a miss"
    for line in triangles:
        assert line.get_ydata()[0] < 2 * floor
    assert any("bins without a miss (rate 0)" in t.get_text() for t in ax.texts)
