"""Certain bounds checked against the model (cdci_gen.invariance, ``cdci-gen check``).

A face is proved when the predictor's sound face bound has the inward sign
(Nagumo), disproved at a point of the face where the rate points outwards,
and the verdicts are checked against the model's own right-hand side.
"""

from __future__ import annotations

import os

import pytest
import sympy as sp
from generated_helpers import toy

from cdci_gen import load_predictor
from cdci_gen.builtin import model_file
from cdci_gen.cli import main
from cdci_gen.invariance import check_bounds
from cdci_gen.model import load_model_file


def _verdicts(faces) -> dict[tuple[str, str], str]:
    return {(f.state, f.side): f.verdict for f in faces}


def test_a_box_every_face_of_which_the_rate_points_into_is_proved(tmp_path):
    _, ns, predictor = toy(tmp_path, {"x": (-1.2, 1.2), "y": (-1.3, 1.3)})
    faces = check_bounds(predictor, ns["scenario"], inputs={"u": (-1.0, 1.0)})
    assert _verdicts(faces) == {(s, side): "proved" for s in "xy" for side in ("lower", "upper")}
    assert all(f.reach <= 0 and f.witness is None for f in faces)
    assert "x <= 1.2: proved invariant" in str(faces[1])


def test_a_face_the_model_leaves_is_disproved_at_a_point_where_the_rate_points_out(tmp_path):
    _, ns, predictor = toy(tmp_path, {"x": (-0.5, 0.5), "y": (-1.3, 1.3)})
    faces = check_bounds(predictor, ns["scenario"], inputs={"u": (-1.0, 1.0)})
    upper = next(f for f in faces if (f.state, f.side) == ("x", "upper"))
    assert upper.verdict == "disproved" and upper.origin == "bound"
    w = upper.witness
    assert w["x"] == 0.5 and -1 <= w["u"] <= 1 and 0.9 <= w["k"] <= 1.1
    assert -w["k"] * w["x"] + w["u"] >= upper.reach > 0  # the model's rate, independently
    assert "x <= 0.5: disproved: the model leaves it, dx/dt =" in str(upper)
    # y's faces lean on x staying within its bound: proved on the box (Nagumo per face)
    assert _verdicts(faces)[("y", "upper")] == "proved"


def test_inputs_range_over_every_real_value_unless_their_limits_are_given(tmp_path):
    _, ns, predictor = toy(tmp_path, {"x": (-1.2, 1.2)})
    faces = check_bounds(predictor, ns["scenario"])
    assert _verdicts(faces)[("x", "upper")] == "disproved"
    assert faces[1].witness["u"] > 1.2 * 0.9


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CDCI_GEN_SLOW") != "1", reason="set CDCI_GEN_SLOW=1 (~4 s)")
def test_the_car_leaves_its_slip_and_yaw_rate_bounds_and_keeps_its_speed_limit():
    car = load_model_file(model_file("car"))
    faces = {(f.state, f.side): f for f in check_bounds(load_predictor("car"), car["scenario"])}
    assert faces["v", "upper"].proved and faces["delta", "upper"].origin == "domain"
    assert faces["delta", "lower"].proved and faces["delta", "upper"].proved
    model = car["model"]
    for key in (("beta", "upper"), ("psi_dot", "lower"), ("v", "lower")):
        face = faces[key]
        assert face.verdict == "disproved"
        i = [str(s) for s in model.states].index(key[0])
        at = {sp.Symbol(k): v for k, v in face.witness.items()}
        rate = float(model.rhs[i].subs(at))  # the model's own rate at the witness
        assert (rate if key[1] == "upper" else -rate) >= face.reach * (1 - 1e-9) > 0


def test_check_prints_a_verdict_per_face_and_exits_1_when_one_is_not_proved(tmp_path, capsys):
    path, _, _ = toy(tmp_path, {"x": (-0.5, 0.5)})
    assert main(["check", str(path)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("certain bound x >= -0.5: disproved")
    assert out[-1].startswith("2 of 2 faces not proved invariant")
    path, _, _ = toy(tmp_path, {"x": (-1.2, 1.2)})
    assert main(["check", str(path)]) == 0  # u within its domain [-1, 1]
    assert capsys.readouterr().out.splitlines()[-1] == "all 2 faces proved invariant"


def test_observe_warns_of_certain_bounds_the_model_leaves(tmp_path, capsys):
    path, _, _ = toy(tmp_path, {"x": (-0.5, 0.5)})
    log = tmp_path / "log.csv"
    log.write_text("time,channel,lower,upper,confidence\n0,u,0,0,1\n0,meter,-0.1,0.1,0.999\n"
                   "1,meter,-0.1,0.1,0.999\n")
    status = main(["observe", str(path), "--measurements", str(log),
                   "--out", str(tmp_path / "e.csv"), "--strict"])
    err = capsys.readouterr().err
    assert status == 1
    assert ("warning: certain bounds not proved invariant on the model: x >= -0.5 (disproved), "
            "x <= 0.5 (disproved)") in err


@pytest.mark.parametrize("pieces", ["0", "-3"])
def test_check_refuses_a_budget_below_one_piece(pieces, capsys):
    assert main(["check", "car", "--pieces", pieces]) == 2
    assert "--pieces" in capsys.readouterr().err


def test_check_needs_the_models_tables(capsys):
    assert main(["check", "railway"]) == 2
    assert "table 'r' is needed" in capsys.readouterr().err
