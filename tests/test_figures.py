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


@pytest.fixture(scope="module")
def railway_run(tmp_path_factory):
    """A 12-s railway log through the observer, the radar at 0.5: v misses its objective."""
    import railway_log_writer as writer

    from cdci_gen import load_predictor
    from cdci_gen.model import load_model_file
    from cdci_gen.observer import MeasurementLog, Observer, read_measurements, read_table

    folder = tmp_path_factory.mktemp("railway-figure")
    run = writer.simulate(seed=3, duration=12)
    rows = [(t, c, lo, hi, 0.5 if c == "radar" else conf) for t, c, lo, hi, conf in run.rows]
    log, track = writer.write_files(run, folder, rows)
    namespace = load_model_file("railway")
    scenario = namespace["scenario"]
    observer = Observer(load_predictor("railway"), scenario,
                        tables={"r": read_table(track, "r")})
    readings = read_measurements(log, observer.channels)
    result = observer.run(readings)
    return result, MeasurementLog(str(log), tuple(readings)), scenario, namespace["model"]


def test_the_estimates_figure_has_units_a_title_and_widths_not_blocks(railway_run):
    from cdci_gen.cli.plot import estimates_figure

    result, log, scenario, model = railway_run
    figure = estimates_figure(result, log, scenario, units=model.units, dpi=40,
                              title="railway: 13 estimate times from log.csv")
    check_figure(
        figure,
        titles=["railway: 13 estimate times from log.csv", "interval over time",
                "interval width over time"],
        xlabels=["time (s)"],
        ylabels=["p (m)", "p width (m)", "v (m/s)", "alpha (rad)", "alpha width (rad)"],
        legends=[["interval", "gps readings (midpoints)"], ["interval width", "gps window"],
                 ["interval width", "radar window", "objective missed ("], ["interval"],
                 ["interval width", "objective missed ("]],
    )
    # a constant width is a line on an axis from 0, not a band filling its panel
    width_axes = figure.get_axes()[1::2]
    assert all(ax.get_ylim()[0] == 0.0 for ax in width_axes)


@pytest.fixture(scope="module")
def railway_test1():
    from cdci_gen.studies.railway.study import RailwayStudy, run_test1

    study = RailwayStudy(methods=("cio-aware", "cio-paper"))
    return study.truth, run_test1(study)


def test_fig3_gives_each_rule_its_own_visible_panel_and_the_startup_box_no_scale(
    railway_test1,
):
    import matplotlib.pyplot as plt

    from cdci_gen.studies.railway.figures import error_intervals_figure

    truth, first = railway_test1
    figure = error_intervals_figure([first["cio-aware"], first["cio-paper"]], truth, "Fig. 3")
    try:
        check_figure(
            figure,
            titles=["Fig. 3", "CIO (aware)", "CIO (paper rule)"],
            ylabels=["position error (m)", "velocity error (m/s)", "slope error (rad)",
                     "acceleration error (m/s²)"],
            xlabels=["time (s)"],
            legends=[["CIO (aware)"], ["CIO (paper rule)"]],
        )
        position = figure.get_axes()[0]
        assert position.get_ylim()[1] < 10.0 / 1.5  # the ±10-m start-up box is off scale
        assert any(text.get_text().startswith("off scale: up to ±10")
                   for text in position.texts)
    finally:
        plt.close(figure)


@pytest.fixture(scope="module")
def vessel_run():
    from cdci_gen.studies.vessel.simulate import draw_readings
    from cdci_gen.studies.vessel.study import VesselStudy, run_methods

    study = VesselStudy(methods=("cio-aware", "ekf"), duration=60.0)
    return study.truth, run_methods(study), draw_readings(study.truth, 0)


def test_the_heading_figure_shows_the_ekfs_misses_in_its_own_panel(vessel_run):
    import matplotlib.pyplot as plt

    from cdci_gen.studies.vessel.figures import heading_figure

    truth, run, readings = vessel_run
    figure = heading_figure(truth, {m: run[m] for m in ("ekf", "cio-aware")}, readings)
    try:
        pixels = check_figure(
            figure,
            ylabels=["heading ψ (rad)", "EKF:\ninterval − truth (rad)",
                     "CIO (aware):\ninterval − truth (rad)"],
            legends=[["true heading (unwrapped)", "compass reading"], ["EKF", ""],
                     ["CIO (aware)"]],
        )
        assert any(label.endswith(" misses") for label in pixels)  # drawn and visible
    finally:
        plt.close(figure)
