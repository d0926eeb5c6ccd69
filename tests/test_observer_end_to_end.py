"""A 600-s railway log end to end through ``cdci-gen observe``.

The log comes from this folder's own simulator (``railway_log_writer``: its
own track, speed controller and non-uniform noise), not the study's, so the
observer is checked on data it was not built around.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import railway_log_writer as writer

from cdci_gen.cli import main

INSTANTS = 601  # t = 0, 1, ..., 600 s (docs/railway-study.md)
STATES = ("p", "v", "alpha")
SENSOR_RISK = 1e-4
STATE_OBJECTIVE_RISK = 1e-4


@pytest.fixture(scope="module")
def observed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("railway")
    run = writer.simulate(seed=11)
    log, track = writer.write_files(run, folder)
    out = folder / "estimates.csv"
    status = main(["observe", "models/railway.py", "--measurements", str(log),
                   "--table", f"r={track}", "--out", str(out), "--plot", str(folder / "e.png")])
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    return run, status, rows, folder


def column(rows, name):
    return np.array([float(r[name]) for r in rows]).reshape(-1, len(STATES))


def test_the_run_succeeds_with_a_row_per_state_and_instant(observed):
    run, status, rows, folder = observed
    assert status == 0
    assert len(rows) == INSTANTS * len(STATES)
    assert [r["state"] for r in rows[:3]] == list(STATES)
    np.testing.assert_array_equal(column(rows, "time")[:, 0], run.times)
    assert (folder / "e.png").stat().st_size > 0


def test_the_truth_is_inside_every_interval_at_every_instant(observed):
    run, _, rows, _ = observed
    lower, upper = column(rows, "lower"), column(rows, "upper")
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
    inside = (lower <= run.truth) & (run.truth <= upper)
    misses = dict(zip(STATES, (~inside).sum(axis=0), strict=True))
    assert inside.all(), f"misses per state: {misses}"


def test_corrected_position_and_speed_meet_their_objective_at_every_instant(observed):
    _, _, rows, _ = observed
    risk = column(rows, "risk")
    assert np.all(risk[1:, :2] <= STATE_OBJECTIVE_RISK * (1 + 1e-12))
    assert np.all(risk > 0.0)


def test_reported_confidence_and_risk_columns_agree_exactly(observed):
    from decimal import Decimal

    _, _, rows, _ = observed
    for row in rows[::97]:
        assert Decimal(row["confidence"]) + Decimal(row["risk"]) == 1


def test_position_and_speed_are_as_tight_as_one_sensor_window(observed):
    _, _, rows, _ = observed
    width = column(rows, "upper") - column(rows, "lower")
    assert np.all(width[10:, 0] <= writer.WINDOW["gps"] + 1e-9)
    assert np.all(width[10:, 1] <= writer.WINDOW["radar"] + 1e-9)
