"""The built-in car (models/car.py): CommonRoad's single-track model and its predictor."""

from __future__ import annotations

from generated_helpers import ROOT, load_module

from cdci_gen.emit import generate
from cdci_gen.model import load_model_file

NAMESPACE = load_model_file(ROOT / "models" / "car.py")
MODEL = NAMESPACE["model"]
MODULE = load_module(ROOT / "generated" / "car.py")


def test_the_committed_file_is_up_to_date(tmp_path):
    path = generate(MODEL, tmp_path, model_path=ROOT / "models" / "car.py")
    assert path.read_bytes() == (ROOT / "generated" / "car.py").read_bytes()


def test_the_names_are_commonroads_in_its_order():
    assert MODULE.STATES == ("sx", "sy", "delta", "v", "psi", "psi_dot", "beta")
    assert MODULE.INPUTS == ("v_delta", "a_long")
    assert MODULE.PARAMETERS == ("a", "b", "h_s", "m", "I_z", "mu", "C_Sf", "C_Sr")
    assert MODULE.STATE_DOMAIN[3] == (0.0, float("inf"))


def test_the_course_over_ground_is_a_derived_reading_of_the_heading_modulo_2_pi():
    assert MODULE.DERIVED["course"]["target"] == "psi"
    assert MODULE.DERIVED["course"]["period"] == 6.283185307179586
    railway = load_module(ROOT / "generated" / "railway.py")
    assert "period" not in railway.DERIVED["acceleration"]
