"""The vessel study: soundness across heading wraps and a GNSS outage, the outage's
three bound methods, and the demo's log through ``cdci-gen observe``."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest

from cdci_gen import load_predictor
from cdci_gen.cli import main
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer, Reading
from cdci_gen.studies.vessel.figures import FIGURE_FILES
from cdci_gen.studies.vessel.simulate import (
    STATES,
    Manoeuvre,
    draw_readings,
    log_rows,
    simulate_truth,
    wrap_angle,
)
from cdci_gen.studies.vessel.study import (
    OUTAGE_METHODS,
    VesselStudy,
    observer_estimate,
    outage_growth,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "vessel.py"


@pytest.fixture(scope="module")
def vessel():
    namespace = load_model_file(MODEL)
    return namespace, load_predictor(ROOT / "generated" / "vessel.py")


def random_truth(namespace, rng, duration=70.0):
    """A trajectory of random initial state, parameters (inside +-5 %) and manoeuvre."""
    scenario = namespace["scenario"]
    initial = tuple(
        rng.uniform(scenario.initial[s].lower, scenario.initial[s].upper) for s in STATES
    )
    parameters = {
        name: rng.uniform(prior.lower, prior.upper) for name, prior in scenario.parameters.items()
    }
    manoeuvre = Manoeuvre(
        thrust=rng.uniform(0.3, 0.5),
        yaw_moment=rng.uniform(0.2, 0.3),
        zigzag_heading=rng.choice([math.pi, -math.pi]),
        circles_from=rng.uniform(20.0, 30.0),
        circle_moment=rng.choice([0.3, -0.3]),
    )
    outage = (30.0, 45.0)
    return simulate_truth(
        namespace["model"], parameters, initial=initial, duration=duration,
        manoeuvre=manoeuvre, outage=outage,
    )


def wraps(truth) -> int:
    """How many times the compass's reading crosses ±pi."""
    compass = wrap_angle(truth.quantity("psi"))
    return int(np.count_nonzero(np.abs(np.diff(compass)) > math.pi))


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_the_cio_holds_random_trajectories_across_wraps_and_through_the_outage(vessel, seed):
    namespace, predictor = vessel
    rng = np.random.default_rng(seed)
    truth = random_truth(namespace, rng)
    assert wraps(truth) >= 2
    readings = draw_readings(truth, seed)
    result = Observer(predictor, namespace["scenario"]).run(
        Reading(*row) for row in log_rows(truth, readings)
    )
    assert result.condition is None
    assert result.times.size == truth.times.size
    estimate = observer_estimate("cio-aware", result)
    assert estimate.misses(truth) == {state: 0 for state in STATES}
    # the heading holds the unwrapped truth itself, not only one of its copies
    psi = truth.quantity("psi")
    assert np.all((result.lower[:, 2] <= psi) & (psi <= result.upper[:, 2]))
    # the position boxes grow through the outage and recover at its end
    start, end = truth.outage
    width = result.upper[:, 0] - result.lower[:, 0]
    at = {t: int(np.flatnonzero(result.times == t)[0]) for t in (start, end - 0.1, end)}
    assert width[at[end - 0.1]] > 1.5 * width[at[start]]
    assert width[at[end]] <= 1.0 + 1e-9  # the fix's window


@pytest.fixture(scope="module")
def study():
    return VesselStudy(methods=("cio-aware",))


@pytest.fixture(scope="module")
def growth(study):
    return outage_growth(study, draw_readings(study.truth, 0))


def test_the_outage_widths_are_ordered_exact_decoupled_plain(growth):
    assert set(growth.width) == set(OUTAGE_METHODS)
    exact, decoupled, plain = (growth.width[m] for m in ("exact", "decoupled", "plain"))
    slack = 1e-12
    assert np.all(exact <= decoupled + slack)
    assert np.all(decoupled <= plain + slack)
    before = -2  # the instant before the first fix
    assert np.all(exact[before] < decoupled[before])  # the split is not the exact range
    assert np.all(exact[before] > 2.0 * exact[0])  # the boxes grew by the predictor alone


def test_every_outage_method_is_sound_and_recovers_at_the_fix(growth):
    assert growth.holds == {name: True for name in OUTAGE_METHODS}
    for width in growth.width.values():
        assert growth.times[-1] == growth.end
        assert np.all(width[-1] <= 1.0 + 1e-9)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("vessel-demo")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(
            ["demo", "vessel", "--out", str(out), "--jobs", "2", "--seeds", "2",
             "--cio-seeds", "1"]
        )
    summary = json.loads((out / "vessel_summary.json").read_text())
    return status, out, stdout.getvalue(), stderr.getvalue(), summary


def test_the_demo_writes_its_files_and_tables(demo):
    status, out, stdout, stderr, summary = demo
    assert status == 0
    for name in FIGURE_FILES.values():
        assert (out / name).stat().st_size > 10_000, name
    for label in ("CIO (aware)", "CIO (paper rule)", "EKF", "guaranteed", "decoupled", "plain"):
        assert label in stdout
    assert "3/3 runs" in stderr
    assert summary["heading_turned_deg"] > 720
    for method in ("cio-aware", "cio-paper", "guaranteed"):
        assert set(summary["run"][method]["misses"].values()) == {0}, method
    assert summary["monte_carlo"]["runs_with_a_miss"]["cio-aware"] == 0


def test_the_closing_hint_on_the_demo_log_reproduces_the_demo_estimates(
    demo, tmp_path, monkeypatch
):
    out, stderr, summary = demo[1], demo[3], demo[4]
    words = shlex.split(stderr.splitlines()[-1].split("the observer on this log: ", 1)[1])
    assert words[:3] == ["cdci-gen", "observe", "vessel"]  # a name, as from a wheel
    monkeypatch.chdir(tmp_path)
    estimates = tmp_path / "estimates.csv"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        status = main([*words[1:], "--out", str(estimates), "--strict"])
    assert status == 0
    with (out / "vessel_truth.csv").open() as handle:
        truth = {round(float(row["time"]), 10): row for row in csv.DictReader(handle)}
    with estimates.open() as handle:
        rows = list(csv.DictReader(handle))
    widths = {state: [] for state in STATES}
    for row in rows:
        lower, upper = float(row["lower"]), float(row["upper"])
        value = float(truth[round(float(row["time"]), 10)][row["state"]])
        assert lower <= value <= upper, row
        widths[row["state"]].append(upper - lower)
    assert len(widths["x"]) == summary["instants"]["cio-aware"]
    for state, values in widths.items():
        assert np.mean(values) == pytest.approx(
            summary["run"]["cio-aware"]["mean_width"][state], rel=1e-12
        ), state
