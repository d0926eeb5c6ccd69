"""Scenario: declarative observer settings, validated at construction."""

from __future__ import annotations

import sys

import pytest

from cdci_gen.errors import ScenarioError
from cdci_gen.observer import ModelNames, Prior, Scenario, Sensor, model_names

# models/railway.py: initial intervals, each 1 - 1e-4; objectives.
INITIAL = {"p": (-10.0, 10.0), "v": (0.0, 0.1), "alpha": (-0.05, 0.05)}
INITIAL_CONFIDENCE = 1 - 1e-4
STATE_OBJECTIVE = 1 - 1e-4
ACCELERATION_OBJECTIVE = 1 - 1e-6
MODEL_FILE_SLOPE_OBJECTIVE = 1 - 2e-4  # the paper's derived slope risk 1e-4 + 2e-8, not rounded
TABLE_1 = {"M": 816.0, "A": 4.82, "B": 0.23508, "C": 0.013608, "g": 10.0}

RAILWAY = ModelNames(
    states=("p", "v", "alpha"),
    inputs=("Fj",),
    parameters=("M", "A", "B", "C", "g"),
    derived={"acceleration": "alpha"},
    derived_uses={"acceleration": ("v",)},
)
SENSORS = [
    Sensor("gps", state="p"),
    Sensor("radar", state="v"),
    Sensor("acc1", derived="acceleration"),
]
OBJECTIVES = {
    "p": STATE_OBJECTIVE, "v": STATE_OBJECTIVE, "alpha": STATE_OBJECTIVE,
    "acceleration": ACCELERATION_OBJECTIVE,
}


def make(**changes):
    settings = dict(
        sensors=SENSORS, inputs=["Fj"], initial=INITIAL, initial_confidence=INITIAL_CONFIDENCE,
        parameters=TABLE_1, objectives=OBJECTIVES,
    )
    settings.update(changes)
    return Scenario(RAILWAY, **settings)


def test_the_papers_scenario_builds_with_its_numbers():
    scenario = make()
    assert scenario.correction == "aware"
    assert scenario.initial["p"] == Prior(-10.0, 10.0, confidence=INITIAL_CONFIDENCE)
    assert scenario.initial["v"].risk == pytest.approx(1e-4, rel=1e-12)
    assert scenario.parameters["M"] == Prior(816.0, 816.0)
    assert scenario.parameters["M"].risk == 0.0
    assert scenario.corrected_states == ["p", "v", "alpha"]
    assert scenario.measured_derived == ["acceleration"]
    assert scenario.objective_risk("acceleration") == pytest.approx(1e-6, rel=1e-9)


def test_the_railway_model_file_holds_the_papers_scenario():
    from cdci_gen.model import load_model_file

    scenario = load_model_file("models/railway.py")["scenario"]
    assert [s.name for s in scenario.sensors] == ["gps", "radar", "acc1", "acc2", "acc3"]
    assert {s.name: s.quantity for s in scenario.sensors}["acc2"] == "acceleration"
    for state, (lo, hi) in INITIAL.items():
        assert (scenario.initial[state].lower, scenario.initial[state].upper) == (lo, hi)
        assert scenario.initial[state].confidence == INITIAL_CONFIDENCE
    assert {q: scenario.parameters[q].lower for q in TABLE_1} == TABLE_1
    assert dict(scenario.objectives) == OBJECTIVES | {"alpha": MODEL_FILE_SLOPE_OBJECTIVE}
    assert scenario.names.states_read_by("acceleration") == ("v",)


def test_the_scenario_module_imports_no_sympy():
    import subprocess

    code = "import cdci_gen.observer, sys; assert 'sympy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_names_come_from_a_model_or_anything_with_names():
    class Loaded:
        states, inputs, parameters = ("x",), (), ("k",)
        derived_targets = {"rate": "x"}

    names = model_names(Loaded())
    assert names.states == ("x",) and names.derived == {"rate": "x"}
    assert names.states_read_by("rate") == ()


def test_with_correction_switches_the_rule_and_validates_it():
    scenario = make()
    assert scenario.with_correction("intersection").correction == "intersection"
    assert scenario.correction == "aware"
    with pytest.raises(ScenarioError, match="bogus"):
        scenario.with_correction("bogus")


def test_a_prior_may_be_given_by_its_risk_to_keep_tiny_risks():
    assert Prior(0.0, 1.0, risk=1e-20).risk == 1e-20


def test_dependent_groups_label_their_members():
    scenario = make(dependent=[("M", "g")])
    assert scenario.group_of("M") == scenario.group_of("g") != scenario.group_of("A")


@pytest.mark.parametrize(
    "groups",
    [
        pytest.param([("M", "g"), ("g", "A")], id="chain"),
        pytest.param([("M",), ("A",), ("g", "A", "M")], id="joined-last"),
    ],
)
def test_overlapping_dependent_groups_are_merged_so_no_dependence_is_dropped(groups):
    scenario = make(dependent=groups)
    assert scenario.group_of("M") == scenario.group_of("g") == scenario.group_of("A")
    assert scenario.dependent == (frozenset({"M", "g", "A"}),)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        pytest.param({"objectives": {**OBJECTIVES, "q": 0.9}}, "'q'", id="objective-unknown-state"),
        pytest.param({"objectives": {**OBJECTIVES, "p": 1.0}}, "'p'.*not in", id="objective-one"),
        pytest.param({"objectives": {**OBJECTIVES, "p": 0.0}}, "'p'.*not in", id="objective-zero"),
        pytest.param({"objectives": {**OBJECTIVES, "v": 1.5}}, "'v'", id="objective-above-one"),
        pytest.param(
            {"objectives": {k: v for k, v in OBJECTIVES.items() if k != "acceleration"}},
            "'acceleration' is measured but has no objective", id="objective-missing",
        ),
        pytest.param({"sensors": [Sensor("gps", state="q")]}, "'q' is not a state",
                     id="sensor-unknown-state"),
        pytest.param({"sensors": [Sensor("odo", derived="jerk")]}, "'jerk'",
                     id="sensor-unknown-derived"),
        pytest.param({"sensors": [Sensor("gps", state="p"), Sensor("gps", state="v")]},
                     "'gps' is declared twice", id="sensor-twice"),
        pytest.param({"sensors": [Sensor("Fj", state="p")]}, "'Fj' is declared twice",
                     id="sensor-named-as-input"),
        pytest.param({"inputs": []}, "'Fj' has no input channel", id="input-missing"),
        pytest.param({"inputs": ["Fj", "brake"]}, "'brake'", id="input-unknown"),
        pytest.param({"initial": {"p": (0, 1), "v": (0, 1)}}, "'alpha'", id="initial-missing"),
        pytest.param({"initial": {**INITIAL, "z": (0, 1)}}, "'z'", id="initial-unknown"),
        pytest.param({"initial": {**INITIAL, "p": (1, 0)}}, "initial p.*lower",
                     id="initial-inverted"),
        pytest.param({"initial": {**INITIAL, "p": (0, float("inf"))}}, "initial p.*not finite",
                     id="initial-infinite"),
        pytest.param({"initial": {**INITIAL, "p": (0, 1, 0.0)}}, "initial p.*confidence",
                     id="initial-confidence-zero"),
        pytest.param({"parameters": {**TABLE_1, "M": (816, 800)}}, "parameter M",
                     id="param-inverted"),
        pytest.param({"parameters": {k: v for k, v in TABLE_1.items() if k != "g"}}, "'g'",
                     id="param-missing"),
        pytest.param({"parameters": {**TABLE_1, "mu": 1.0}}, "'mu'", id="param-unknown"),
        pytest.param({"parameters": {**TABLE_1, "M": "heavy"}}, "parameter M", id="param-text"),
        pytest.param({"correction": "median"}, "'median'", id="rule-unknown"),
        pytest.param({"dependent": [("M", "zeta")]}, "'zeta'", id="dependent-unknown"),
    ],
)
def test_an_ill_formed_scenario_is_refused_naming_the_culprit(changes, message):
    with pytest.raises(ScenarioError, match=message):
        make(**changes)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        pytest.param({}, "measures nothing", id="nothing"),
        pytest.param({"state": "p", "derived": "acceleration"}, "measures both", id="both"),
    ],
)
def test_a_sensor_measures_exactly_one_thing(kwargs, message):
    with pytest.raises(ScenarioError, match=f"'odo' {message}"):
        Sensor("odo", **kwargs)


def test_a_sensor_name_must_be_an_identifier():
    with pytest.raises(ScenarioError, match="identifier"):
        Sensor("gps 1", state="p")


def test_a_sensor_may_say_how_often_and_how_wide_it_reads():
    sensor = Sensor("gps", state="p", rate=10, half_width=2.5)
    assert (sensor.rate, sensor.half_width) == (10.0, 2.5)
    assert isinstance(sensor.rate, float)
    bare = Sensor("gps", state="p")
    assert (bare.rate, bare.half_width) == (None, None)


@pytest.mark.parametrize("field", ["rate", "half_width"])
@pytest.mark.parametrize(
    ("value", "message"),
    [
        pytest.param(0.0, "not positive", id="zero"),
        pytest.param(-1.0, "not positive", id="negative"),
        pytest.param(float("inf"), "not finite", id="infinite"),
        pytest.param(float("nan"), "not finite", id="nan"),
        pytest.param("fast", "not a number", id="text"),
        pytest.param(True, "not a number", id="bool"),
    ],
)
def test_a_sensor_rate_or_half_width_must_be_positive_and_finite(field, value, message):
    with pytest.raises(ScenarioError, match=f"sensor 'gps'.*{message}"):
        Sensor("gps", state="p", **{field: value})


@pytest.mark.parametrize("name", ["railway", "vessel"])
def test_every_built_in_sensor_says_how_it_reads(name):
    from cdci_gen.builtin import resolve_model_file
    from cdci_gen.model import load_model_file

    scenario = load_model_file(resolve_model_file(name))["scenario"]
    for sensor in scenario.sensors:
        assert sensor.rate is not None and sensor.half_width is not None, sensor.name


def test_the_built_in_sensors_read_as_in_their_studies():
    """One source of truth: the studies' simulators and the model files agree."""
    from cdci_gen.builtin import resolve_model_file
    from cdci_gen.model import load_model_file
    from cdci_gen.studies.railway import simulate as railway
    from cdci_gen.studies.vessel import simulate as vessel

    sensors = load_model_file(resolve_model_file("railway"))["scenario"].sensors
    for sensor in sensors:
        assert sensor.rate == 1.0 / railway.SAMPLING_PERIOD
        assert sensor.half_width == 0.5 * railway.SENSOR_WINDOW[sensor.name]
    sensors = load_model_file(resolve_model_file("vessel"))["scenario"].sensors
    for sensor in sensors:
        state, period, window = vessel.SENSORS[sensor.name]
        assert (sensor.state, sensor.rate, sensor.half_width) == (state, 1.0 / period, window / 2)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        pytest.param({"sensors": [Sensor("gps", state="pp")]},
                     "sensor 'gps': 'pp' is not a state of the model (did you mean 'p'? "
                     "states: p, v, alpha)", id="sensor-state"),
        pytest.param({"sensors": [Sensor("acc1", derived="acceleraton")]},
                     "'acceleraton' is not a derived measurement of the model (did you mean "
                     "'acceleration'? derived: acceleration)", id="sensor-derived"),
        pytest.param({"inputs": ["FJ"]},
                     "input channel 'FJ' is not an input of the model (did you mean 'Fj'? "
                     "inputs: Fj)", id="input"),
        pytest.param({"parameters": {**TABLE_1, "gg": 9.81}},
                     "parameters: 'gg' is not a parameter of the model (did you mean 'g'? "
                     "parameters: M, A, B, C, g)", id="parameter"),
        pytest.param({"initial": {**INITIAL, "alfa": (0, 1)}},
                     "initial box: 'alfa' is not a state of the model (did you mean 'alpha'? "
                     "states: p, v, alpha)", id="initial"),
        pytest.param({"objectives": {**OBJECTIVES, "vv": 0.9}},
                     "(did you mean 'v'? states and derived: p, v, alpha, acceleration)",
                     id="objective"),
        pytest.param({"dependent": [("M", "gg")]},
                     "dependent group: 'gg' is not a state, parameter or input (did you mean 'g'?",
                     id="dependent"),
    ],
)
def test_a_misspelt_name_is_answered_with_the_nearest_and_the_valid_ones(changes, message):
    with pytest.raises(ScenarioError) as caught:
        make(**changes)
    assert message in str(caught.value)


@pytest.mark.parametrize(
    ("changes", "hint"),
    [
        pytest.param({"objectives": {**OBJECTIVES, "p": 99.99}}, "write 0.9999", id="objective"),
        pytest.param({"initial_confidence": 99.9}, "write 0.999", id="initial-confidence"),
        pytest.param({"objectives": {**OBJECTIVES, "p": 1.5}}, "write 0.015", id="small-percent"),
    ],
)
def test_a_probability_written_in_percent_is_answered_with_the_fraction(changes, hint):
    with pytest.raises(ScenarioError, match=f"{hint} \\(a probability, not a percentage\\)"):
        make(**changes)
