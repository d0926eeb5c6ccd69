"""Model validation: every ill-formed model is a ModelError naming the culprit."""

from pathlib import Path

import pytest
import sympy as sp

from cdci_gen.errors import InputFileError, ModelError
from cdci_gen.model import Derived, Model, load_model_file

ROOT = Path(__file__).resolve().parents[1]
x, y, u, k = sp.symbols("x y u k")
h = sp.Function("h")


def wrapped(measures=x + y, period=2 * sp.pi):
    """A derived reading of the angle x + y (target x) read modulo ``period``."""
    c = sp.Symbol("c")
    return Derived("d", reading=c, measures=measures, target=x, inverse=c - y, period=period)


def build(**changes):
    arguments = dict(
        name="toy",
        states=[x, y],
        rhs=[y, -k * x + u],
        inputs=[u],
        parameters=[k],
        domain={k: (0, sp.oo)},
    )
    arguments.update(changes)
    return Model(**arguments)


def test_a_well_formed_model_keeps_its_declarations():
    model = build()
    assert model.states == (x, y)
    assert model.inputs == (u,)
    assert model.parameters == (k,)
    assert model.rhs == (y, -k * x + u)
    assert model.domain == {k: (0, sp.oo)}


def test_the_railway_model_file_loads():
    model = load_model_file(ROOT / "models" / "railway.py")["model"]
    assert [s.name for s in model.states] == ["p", "v", "alpha"]
    assert model.table_arguments == {"r": sp.Symbol("p")}


INVALID = [
    pytest.param(dict(rhs=[y, -k * x + sp.Symbol("q")]), "'q'", id="undeclared-symbol"),
    pytest.param(dict(rhs=[y]), "'y' has no rhs", id="state-without-rhs"),
    pytest.param(dict(rhs=[y, x, u]), "no state", id="rhs-without-state"),
    pytest.param(dict(inputs=[x]), "duplicate name 'x'", id="duplicate-name"),
    pytest.param(dict(domain={sp.Symbol("q"): (0, 1)}), "unknown symbol 'q'", id="domain-unknown"),
    pytest.param(dict(domain={k: (1, 0)}), "domain of 'k' is empty", id="domain-empty"),
    pytest.param(dict(domain={k: (0, sp.Symbol("z"))}), "domain of 'k'", id="domain-symbolic"),
    pytest.param(dict(rhs=[y, h(x)]), "undeclared function 'h'", id="undeclared-function"),
    pytest.param(dict(rhs=[y, h(k)], tables=[h]), "table 'h' applied to k", id="table-of-param"),
    pytest.param(dict(rhs=[y, h(x + y)], tables=[h]), "table 'h' applied", id="table-of-expr"),
    pytest.param(dict(rhs=[h(y), h(x)], tables=[h]), "'h' is applied to both", id="table-2-args"),
    pytest.param(dict(tables=[h]), "table 'h' is declared but never used", id="table-unused"),
    pytest.param(dict(states=[x, "y"]), "state 'y' is not a sympy Symbol", id="state-not-symbol"),
    pytest.param(dict(name="my model"), "'my model'", id="name-not-identifier"),
    pytest.param(dict(states=[]), "declares no state", id="no-state"),
    pytest.param(
        dict(parameters=[k, sp.Symbol("dx")], rhs=[y, -k * x + u + sp.Symbol("dx")]),
        "name clash in generated code: 'dx_lo'",
        id="generated-name-clash",
    ),
    pytest.param(dict(parameters=[sp.Symbol("_k")], rhs=[y, x]), "'_k'", id="underscore-name"),
    pytest.param(
        dict(derived=[Derived("d", reading=k, measures=x, target=x, inverse=y)]),
        "duplicate name 'k'",
        id="derived-reading-clash",
    ),
    pytest.param(
        dict(derived=[Derived("d", reading=sp.Symbol("a"), measures=x, target=u, inverse=y)]),
        "target 'u' of derived 'd' is not a declared state",
        id="derived-target-not-state",
    ),
    pytest.param(
        dict(derived=[Derived("d", reading=sp.Symbol("a"), measures=x, target=x, inverse=x)]),
        "contains its target 'x'",
        id="derived-inverse-has-target",
    ),
    pytest.param(
        dict(
            derived=[
                Derived("d", reading=sp.Symbol("a"), measures=x, target=x, inverse=sp.Symbol("w"))
            ]
        ),
        "undeclared symbol 'w' in inverse of derived 'd'",
        id="derived-inverse-undeclared",
    ),
    pytest.param(
        dict(derived=[wrapped(measures=2 * x + y)]),
        "period 2\\*pi of derived 'd': its measures 2\\*x \\+ y does not turn by 2\\*pi",
        id="derived-period-not-a-turn",
    ),
    pytest.param(
        dict(derived=[wrapped(measures=sp.sin(x) + y)]),
        "period 2\\*pi of derived 'd'",
        id="derived-period-periodic-not-turning",
    ),
    pytest.param(
        dict(derived=[wrapped(period=-2 * sp.pi)]),
        "period -2\\*pi of derived 'd' is not a positive finite number",
        id="derived-period-negative",
    ),
    pytest.param(
        dict(derived=[wrapped(period=k)]),
        "period k of derived 'd' is not a positive finite number",
        id="derived-period-symbolic",
    ),
]


@pytest.mark.parametrize(("changes", "message"), INVALID)
def test_an_invalid_model_is_a_model_error_naming_the_culprit(changes, message):
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(")", r"\)")):
        build(**changes)


def test_a_derived_reading_read_modulo_a_period_keeps_it():
    model = build(derived=[wrapped()])
    assert model.derived[0].period == 2 * sp.pi
    assert build(derived=[wrapped(period=None)]).derived[0].period is None


def test_a_missing_model_file_is_an_input_file_error(tmp_path):
    with pytest.raises(InputFileError, match="nope.py: no such model file"):
        load_model_file(tmp_path / "nope.py")


def test_a_model_file_with_a_syntax_error_names_the_line(tmp_path):
    path = tmp_path / "broken.py"
    path.write_text("import sympy\nmodel = (\n")
    with pytest.raises(InputFileError, match=r"broken.py, line \d+: syntax error"):
        load_model_file(path)


def test_a_model_file_failing_at_run_time_names_the_line(tmp_path):
    path = tmp_path / "failing.py"
    path.write_text("a = 1\nb = undefined_name\n")
    with pytest.raises(InputFileError, match="failing.py, line 2: NameError"):
        load_model_file(path)


def test_a_model_file_without_model_is_a_model_error(tmp_path):
    path = tmp_path / "empty.py"
    path.write_text("answer = 42\n")
    with pytest.raises(ModelError, match="empty.py defines no 'model'"):
        load_model_file(path)


def test_an_ill_formed_model_in_a_file_names_the_file_the_line_and_the_symbol(tmp_path):
    path = tmp_path / "typo.py"
    path.write_text(
        "import sympy as sp\n"
        "from cdci_gen import Model\n"
        "x, q = sp.symbols('x q')\n"
        "model = Model('typo', states=[x], rhs=[-q * x])\n"
    )
    with pytest.raises(ModelError, match=r"typo.py, line 4: undeclared symbol 'q'"):
        load_model_file(path)


def test_units_are_text_per_declared_name_and_a_misspelt_one_is_answered():
    import sympy as sp

    from cdci_gen import Model
    from cdci_gen.errors import ModelError

    x, k = sp.symbols("x k")
    model = Model(name="decay", states=[x], rhs=[-k * x], parameters=[k],
                  units={x: "m", "k": "1/s"})
    assert model.units == {"x": "m", "k": "1/s"}
    with pytest.raises(ModelError, match=r"units: 'xx' is not .*did you mean 'x'\?"):
        Model(name="decay", states=[x], rhs=[-x], units={"xx": "m"})
    with pytest.raises(ModelError, match="not text"):
        Model(name="decay", states=[x], rhs=[-x], units={x: 1})
