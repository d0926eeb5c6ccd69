"""Certain bounds (``Scenario(bounds=)``) in the observer: part of its domain.

They hold the true state at every time (risk 0), so every box is clipped to
them and integrated inside them; the car's initial box, whose bound dynamics
blow up within 10 ms on their own, then runs through (docs/observer.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from cdci_gen import load_predictor, simulate
from cdci_gen.builtin import model_file
from cdci_gen.logs import Reading
from cdci_gen.model import load_model_file
from cdci_gen.observer import Observer

CAR = load_model_file(model_file("car"))


def _car_log(duration: float) -> tuple[list[Reading], dict[str, np.ndarray], np.ndarray]:
    run = simulate("car", duration=duration, seed=1)
    return [Reading(*row) for row in run.rows], run.truth, run.times


def test_the_cars_initial_box_diverges_without_certain_bounds_and_runs_through_with_them():
    log, truth, times = _car_log(0.5)
    predictor = load_predictor("car")
    plain = CAR["scenario"].with_bounds({})
    assert Observer(predictor, plain).run(log).condition.kind == "diverged"
    result = Observer(predictor, plain.with_bounds(CAR["CERTAIN_BOUNDS"])).run(log)
    assert result.condition is None
    assert result.times[-1] == max(r.time for r in log)
    for i, state in enumerate(result.states):
        at = np.interp(result.times, times, truth[state])
        assert np.all(result.lower[:, i] <= at + 1e-9) and np.all(at - 1e-9 <= result.upper[:, i])
        if state in CAR["CERTAIN_BOUNDS"]:
            lo, hi = CAR["CERTAIN_BOUNDS"][state]
            assert np.all(result.lower[:, i] >= lo) and np.all(result.upper[:, i] <= hi)


def test_certain_bounds_outside_the_models_domain_are_refused_by_name():
    from cdci_gen.errors import ScenarioError

    scenario = CAR["scenario"].with_bounds({**CAR["CERTAIN_BOUNDS"], "v": (-5.0, -1.0)})
    with pytest.raises(ScenarioError, match="'v'.*does not meet the model's domain"):
        Observer(load_predictor("car"), scenario)


def _toy_observer(tmp_path):
    from generated_helpers import toy

    _, namespace, predictor = toy(tmp_path, {"x": (-2.0, 2.0)})
    return Observer(predictor, namespace["scenario"])


def test_a_reading_outside_the_certain_bounds_is_noted_and_claims_nothing_there(tmp_path):
    # x is certain to lie in [-2, 2]; at t = 1 the probe reads [5, 5.1]: either
    # it failed or the bound does not hold, and which one no reading tells
    rows = [(0.0, "u", 0.0, 0.0, 0.0), (0.0, "probe", -0.1, 0.1, 1e-3),
            (0.0, "meter", -0.1, 0.1, 1e-3), (1.0, "probe", 5.0, 5.1, 1e-3),
            (1.0, "meter", -0.1, 0.1, 1e-3), (2.0, "probe", 1.5, 2.5, 1e-3),
            (2.0, "meter", -0.1, 0.1, 1e-3)]
    result = _toy_observer(tmp_path).run([Reading(*row) for row in rows])
    x, y = result.states.index("x"), result.states.index("y")
    assert result.risk[1, x] == 1.0 and result.objective_met[1][x] is False
    assert "[probe [5.0, 5.1] outside the certain bounds [-2.0, 2.0]]" in result.expressions[1][x]
    # the other state, and the instants whose readings meet the bounds, claim as before
    assert result.risk[1, y] < 1e-2 and result.objective_met[1][y]
    for k in (0, 2):
        assert result.risk[k, x] < 1e-2 and "outside" not in result.expressions[k][x]


def test_a_derived_reading_whose_target_interval_is_outside_the_bounds_claims_nothing(tmp_path):
    # total = x + y read at [6, 6.1] with y in [-0.1, 0.1]: x in [5.9, 6.2], outside [-2, 2]
    rows = [(0.0, "u", 0.0, 0.0, 0.0), (0.0, "meter", -0.1, 0.1, 1e-3),
            (0.0, "probe", -0.1, 0.1, 1e-3), (1.0, "meter", -0.1, 0.1, 1e-3),
            (1.0, "adder", 6.0, 6.1, 1e-3)]
    result = _toy_observer(tmp_path).run([Reading(*row) for row in rows])
    x = result.states.index("x")
    assert result.risk[1, x] == 1.0 and result.objective_met[1][x] is False
    assert "[total[6.0, 6.1] as [" in result.expressions[1][x]
    assert "outside the certain bounds [-2.0, 2.0]]" in result.expressions[1][x]
    assert result.risk[0, x] < 1e-2


def test_observe_warns_of_readings_outside_the_certain_bounds(tmp_path, capsys):
    from generated_helpers import toy

    from cdci_gen.cli import main

    path, _, _ = toy(tmp_path, {"x": (-2.0, 2.0)})
    log = tmp_path / "log.csv"
    log.write_text("time,channel,lower,upper,confidence\n0,u,0,0,1\n0,probe,-0.1,0.1,0.999\n"
                   "1,probe,5,5.1,0.999\n2,probe,-3,-2.5,0.999\n")
    main(["observe", str(path), "--measurements", str(log), "--out", str(tmp_path / "e.csv")])
    assert ("warning: 'x' read outside its domain and certain bounds at 2 instant(s), which "
            "claim nothing for it (first t=1.0: probe [5.0, 5.1] outside the certain bounds "
            "[-2.0, 2.0])") in capsys.readouterr().err
