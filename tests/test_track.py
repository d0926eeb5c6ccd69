"""The embedded track: a slope-rate table and the slope it integrates to."""

import csv

import numpy as np
import pytest

from cdci_gen.errors import TableError
from cdci_gen.studies.railway.simulate import CRUISE_SPEED, DURATION
from cdci_gen.studies.railway.track import Track, default_track

PAPER_MAX_SLOPE = 0.03  # rad, the order of the paper's Fig. 2
PAPER_INITIAL_P = (-10.0, 10.0)  # m, the paper's initial position interval


@pytest.fixture(scope="module")
def track():
    return default_track()


def test_slope_reaches_about_three_percent_and_no_more(track):
    assert 0.9 * PAPER_MAX_SLOPE < track.max_abs_alpha() <= PAPER_MAX_SLOPE


def test_slope_varies_with_position(track):
    alpha = track.alpha(np.linspace(0.0, 20000.0, 2001))
    sign_changes = np.count_nonzero(np.diff(np.sign(alpha[alpha != 0])))
    assert sign_changes >= 4


def test_track_is_long_enough_for_the_run_with_margin(track):
    assert track.start < PAPER_INITIAL_P[0] - 100.0
    assert track.end > CRUISE_SPEED * DURATION * 1.2


def test_flat_before_the_start(track):
    p = np.linspace(track.start, 0.0, 50)
    assert np.all(track.r(p) == 0.0)
    assert np.all(track.alpha(p) == 0.0)


def test_slope_is_the_integral_of_the_table(track):
    p = np.linspace(track.start + 1.0, track.end - 1.0, 4001)
    h = 1e-3
    derivative = (track.alpha(p + h) - track.alpha(p - h)) / (2 * h)
    assert np.max(np.abs(derivative - track.r(p))) < 1e-10


def test_slope_is_continuous_at_breakpoints(track):
    x = track.breakpoints[1:-1]
    eps = 1e-7
    assert np.max(np.abs(track.alpha(x + eps) - track.alpha(x - eps))) < 1e-10


def test_table_is_smooth_enough(track):
    assert np.max(np.abs(track.rates)) < 1e-4
    curvature = np.diff(track.rates) / np.diff(track.breakpoints)
    assert np.max(np.abs(curvature)) < 2e-7  # vertical curves of radius > 5 km


def test_scalar_and_vector_rates_agree(track):
    p = np.linspace(track.start, track.end, 997)
    assert np.allclose([track.r_scalar(q) for q in p], track.r(p), rtol=0, atol=1e-18)


def test_dr_dp_is_the_segment_slope():
    track = Track(np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, 0.0]), 0.5)
    assert track.dr_dp(0.5) == 2.0
    assert track.dr_dp(2.0) == -1.0
    assert track.alpha(1.0) == pytest.approx(1.5)
    assert track.alpha(3.0) == pytest.approx(3.5)
    assert track.max_abs_alpha() == pytest.approx(3.5)


@pytest.mark.parametrize(
    "method", [pytest.param(m, id=m) for m in ("r", "alpha", "r_scalar", "dr_dp")]
)
@pytest.mark.parametrize("where", [pytest.param(-1, id="before"), pytest.param(1, id="after")])
def test_no_extrapolation_beyond_the_breakpoints(track, method, where):
    p = track.start - 1.0 if where < 0 else track.end + 1.0
    with pytest.raises(TableError, match="track table r"):
        getattr(track, method)(p)


@pytest.mark.parametrize(
    "breakpoints, rates",
    [
        pytest.param([0.0, 0.0], [0.0, 0.0], id="not-increasing"),
        pytest.param([0.0], [0.0], id="one-breakpoint"),
        pytest.param([0.0, 1.0], [0.0, np.nan], id="nan-rate"),
        pytest.param([0.0, 1.0, 2.0], [0.0, 1.0], id="length-mismatch"),
    ],
)
def test_malformed_tables_are_refused(breakpoints, rates):
    with pytest.raises(TableError, match="track table r"):
        Track(np.array(breakpoints), np.array(rates), 0.0)


def test_csv_holds_the_table_exactly(track, tmp_path):
    path = track.write_csv(tmp_path / "track.csv")
    with path.open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["x", "y"]
    x = np.array([float(row[0]) for row in rows[1:]])
    y = np.array([float(row[1]) for row in rows[1:]])
    assert np.array_equal(x, track.breakpoints)
    assert np.array_equal(y, track.rates)
