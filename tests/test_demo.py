"""`cdci-gen demo railway`: a smoke run with few seeds, and what its results must show."""

import contextlib
import csv
import io
import json
import shlex
from pathlib import Path

import pytest

from cdci_gen.cli import main
from cdci_gen.studies.railway.figures import FIGURE_FILES

ROOT = Path(__file__).resolve().parents[1]
SMOKE_SEEDS = 4
SMOKE_CIO_SEEDS = 2
PAPER_EKF_MISSES = ("8", "10", "32")  # p, v, acceleration, section 5.1
OUTLIER_TIME = 25.0


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(
            [
                "demo",
                "railway",
                "--out",
                str(out),
                "--jobs",
                "2",
                "--seeds",
                str(SMOKE_SEEDS),
                "--cio-seeds",
                str(SMOKE_CIO_SEEDS),
            ]
        )
    summary = json.loads((out / "railway_summary.json").read_text())
    return status, out, stdout.getvalue(), stderr.getvalue(), summary


def test_demo_succeeds_and_writes_its_files(demo):
    status, out, _, _, _ = demo
    assert status == 0
    for name in FIGURE_FILES.values():
        assert (out / name).stat().st_size > 10_000, name
    for name in ("railway_log.csv", "railway_truth.csv", "railway_track.csv"):
        assert (out / name).is_file()


def test_demo_says_what_it_is_doing(demo):
    _, _, _, stderr, _ = demo
    for step in ("Test 1", "Test 2", "Monte Carlo", "figures", "done in"):
        assert step in stderr
    runs = SMOKE_SEEDS + 2 * SMOKE_CIO_SEEDS  # the EKF on every seed, the CIOs on the first
    assert f"{runs}/{runs} runs" in stderr


def test_table_shows_every_method_and_the_paper_figures(demo):
    _, _, stdout, _, _ = demo
    for label in (
        "CIO (aware)", "CIO (paper rule)", "CIO + horizon", "EKF", "guaranteed", "paper: EKF"
    ):
        assert label in stdout
    paper_row = next(line for line in stdout.splitlines() if line.startswith("paper: EKF"))
    assert paper_row.split()[2:] == [
        PAPER_EKF_MISSES[0],
        PAPER_EKF_MISSES[1],
        "-",
        PAPER_EKF_MISSES[2],
    ]


@pytest.mark.parametrize("method", ["cio-aware", "cio-paper", "cio-horizon", "guaranteed"])
def test_interval_observers_never_miss_under_uniform_noise(demo, method):
    summary = demo[4]
    assert set(summary["test1"][method]["misses"].values()) == {0}


def test_ekf_misses_on_the_default_seed(demo):
    summary = demo[4]
    assert sum(summary["test1"]["ekf"]["misses"].values()) >= 1


def test_guaranteed_observer_fails_on_the_position_outlier_and_the_cio_does_not(demo):
    position = demo[4]["test2"]["position"]
    assert position["failure"]["guaranteed"]["time"] == OUTLIER_TIME
    assert position["failure"]["guaranteed"]["state"] == "p"
    assert position["failure"]["cio-aware"] is None
    assert position["failure"]["cio-paper"] is None


def test_aware_rule_keeps_the_truth_at_the_outliers_where_the_paper_rule_misses(demo):
    test2 = demo[4]["test2"]
    for case, quantity in (("position", "p"), ("velocity", "v")):
        assert test2[case]["missed_at_outlier"]["cio-paper"][quantity]
        assert not any(test2[case]["missed_at_outlier"]["cio-aware"].values())


HORIZON_WIDTH_TARGETS = {"p": 2.5, "v": 0.25, "alpha": 0.001}  # m, m/s, rad (horizon issue)


def test_horizon_fusion_meets_its_width_targets_within_the_objectives(demo):
    widths = demo[4]["widths"]
    objectives = {"p": 1e-4, "v": 1e-4, "alpha": 2e-4}  # models/railway.py
    for state, target in HORIZON_WIDTH_TARGETS.items():
        assert widths["cio-horizon"]["median_width"][state] <= target
        assert widths["cio-horizon"]["max_risk"][state] <= objectives[state] * (1 + 1e-9)
        assert widths["cio-aware"]["median_width"][state] > 1.5 * target


def test_horizon_fusion_loses_nothing_and_misses_nothing_on_the_outliers(demo):
    for case in demo[4]["test2"].values():
        assert case["failure"]["cio-horizon"] is None
        assert not any(case["missed_at_outlier"]["cio-horizon"].values())


def test_monte_carlo_covers_the_seeds(demo):
    monte = demo[4]["monte_carlo"]
    assert monte["runs"] == {
        "cio-aware": SMOKE_CIO_SEEDS, "cio-horizon": SMOKE_CIO_SEEDS, "ekf": SMOKE_SEEDS
    }
    for method in ("cio-aware", "cio-horizon"):
        assert all(monte["misses"][method][q]["max"] == 0 for q in monte["misses"][method])
    assert monte["misses"]["ekf"]["p"]["max"] >= monte["misses"]["ekf"]["p"]["mean"]


@pytest.mark.parametrize("value", [pytest.param("0", id="zero"), pytest.param("x", id="text")])
def test_bad_seed_count_is_a_usage_error(value):
    with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit) as exit_info:
        main(["demo", "railway", "--seeds", value])
    assert exit_info.value.code == 2


def test_the_closing_hint_runs_the_demo_log_through_observe_and_the_truth_stays_inside(
    demo, tmp_path, monkeypatch
):
    _, out, _, stderr, _ = demo
    hint = stderr.splitlines()[-1].split("the observer on this log: ", 1)[1]
    words = shlex.split(hint)
    assert words[:3] == ["cdci-gen", "observe", "railway"]  # a name, as from a wheel
    monkeypatch.chdir(tmp_path)
    estimates = tmp_path / "estimates.csv"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        status = main([*words[1:], "--out", str(estimates), "--strict"])
    assert status == 0
    with (out / "railway_truth.csv").open() as handle:
        truth = {float(row["time"]): row for row in csv.DictReader(handle)}
    with estimates.open() as handle:
        rows = list(csv.DictReader(handle))
    assert {float(row["time"]) for row in rows} == set(truth)
    for row in rows:
        value = float(truth[float(row["time"])][row["state"]])
        assert float(row["lower"]) <= value <= float(row["upper"]), row


def test_an_output_folder_that_cannot_be_made_is_bad_input(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        status = main(["demo", "railway", "--out", str(blocker / "out"), "--seeds", "1"])
    assert status == 2
    assert str(blocker / "out") in stderr.getvalue()
    assert len(stderr.getvalue().strip().splitlines()) == 1
