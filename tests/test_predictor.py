"""Specification of loading and evaluating generated predictors (runtime/predictor.py)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdci_gen.errors import BoundingError, GenerationError, InputFileError, TableError
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import load_predictor
from cdci_gen.runtime import predictor as predictor_module
from cdci_gen.runtime.tables import Table

ROOT = Path(__file__).resolve().parents[1]
RAILWAY = ROOT / "generated" / "railway.py"
VESSEL = ROOT / "generated" / "vessel.py"
FIXTURES = Path(__file__).resolve().parent / "fixtures"
DECAY = FIXTURES / "decay.py"

# Table 1 of the paper (Eurostar, 20 vehicles): M (t), A (kN), B (t/s), C (t/m), g (m/s^2)
M, A, B, C, G = 816.0, 4.82, 0.23508, 0.013608, 10.0
THETA = np.array([M, A, B, C, G])
# Initial box of section 4.2.3: p (m), v (m/s), alpha (rad)
X_LO = np.array([-10.0, 0.0, -0.05])
X_HI = np.array([10.0, 0.1, 0.05])
FJ = np.array([100.0]), np.array([110.0])
TRACK_X = np.linspace(-1000.0, 5000.0, 601)
TRACK = {"r": (TRACK_X, 1e-4 * np.sin(TRACK_X / 300.0))}

needs_cc = pytest.mark.skipif(cpath.compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def railway():
    return load_predictor(RAILWAY)


def test_names_and_metadata_follow_the_generated_module(railway):
    assert railway.states == ("p", "v", "alpha")
    assert railway.inputs == ("Fj",)
    assert railway.parameters == ("M", "A", "B", "C", "g")
    assert railway.tables == ("r",)
    assert railway.derived_names == ("acceleration",)
    assert railway.report and all(isinstance(line, str) for line in railway.report)
    lo, hi = railway.state_domain
    assert lo.shape == hi.shape == (3,)
    assert lo[0] == -np.inf and lo[1] == 0.0 and hi[2] >= math.pi / 2


def test_a_missing_file_is_an_input_file_error(tmp_path):
    with pytest.raises(InputFileError, match="nowhere.py"):
        load_predictor(tmp_path / "nowhere.py")


def test_a_file_with_a_syntax_error_names_its_line(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("MODEL = 'x'\ndef bounds(:\n")
    with pytest.raises(InputFileError, match="line 2") as err:
        load_predictor(bad)
    assert "bad.py" in str(err.value)


def test_a_file_that_fails_to_import_is_an_input_file_error(tmp_path):
    bad = tmp_path / "raises.py"
    bad.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(InputFileError, match="boom"):
        load_predictor(bad)


def test_a_module_missing_contract_names_is_an_input_file_error(tmp_path):
    bad = tmp_path / "partial.py"
    bad.write_text("MODEL = 'partial'\nSTATES = ('x',)\n")
    with pytest.raises(InputFileError, match="missing INPUTS.*bounds"):
        load_predictor(bad)


def test_batched_bounds_equal_row_by_row_bounds(railway):
    rng = np.random.default_rng(3)
    n_boxes = 50
    centre = np.column_stack(
        [
            rng.uniform(-500, 4000, n_boxes),
            rng.uniform(0, 80, n_boxes),
            rng.uniform(-0.1, 0.1, n_boxes),
        ]
    )
    half = rng.uniform(0, 1, (n_boxes, 3)) * [10.0, 1.0, 0.01]
    x_lo, x_hi = centre - half, centre + half
    x_lo[:, 1] = np.maximum(x_lo[:, 1], 0.0)
    dlo, dhi = railway.bounds_rhs(x_lo, x_hi, *FJ, THETA, THETA, TRACK)
    assert dlo.shape == dhi.shape == (n_boxes, 3)
    for k in range(n_boxes):
        one_lo, one_hi = railway.bounds_rhs(x_lo[k], x_hi[k], *FJ, THETA, THETA, TRACK)
        np.testing.assert_array_equal(one_lo, dlo[k])
        np.testing.assert_array_equal(one_hi, dhi[k])


def _railway_batch(n_boxes: int):
    rng = np.random.default_rng(8)
    x_lo = np.column_stack(
        [
            rng.uniform(-500, 4000, n_boxes),
            rng.uniform(0, 80, n_boxes),
            rng.uniform(-0.1, 0.1, n_boxes),
        ]
    )
    return x_lo, x_lo + rng.uniform(0, 1, (n_boxes, 3)) * [10.0, 1.0, 0.01]


def test_a_batch_evaluated_in_blocks_equals_one_block(railway, monkeypatch):
    x_lo, x_hi = _railway_batch(10)
    whole = railway.bounds_rhs(x_lo, x_hi, *FJ, THETA, THETA, TRACK)
    monkeypatch.setattr(predictor_module, "_CHUNK_ROWS", 3)
    blocks = railway.bounds_rhs(x_lo, x_hi, *FJ, THETA, THETA, TRACK)
    np.testing.assert_array_equal(blocks[0], whole[0])
    np.testing.assert_array_equal(blocks[1], whole[1])


def test_an_error_in_a_later_block_is_raised(railway, monkeypatch):
    x_lo, x_hi = _railway_batch(10)
    x_hi[8, 0] = TRACK_X[-1] + 1.0
    monkeypatch.setattr(predictor_module, "_CHUNK_ROWS", 3)
    with pytest.raises(TableError, match="'r'"):
        railway.bounds_rhs(x_lo, x_hi, *FJ, THETA, THETA, TRACK)


def test_bounds_enclose_the_rates_of_points_on_each_face(railway):
    rng = np.random.default_rng(4)
    dlo, dhi = railway.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, TRACK)
    for side, bound in (("lo", dlo), ("hi", dhi)):
        for i in range(3):
            x = rng.uniform(X_LO, X_HI, (500, 3))
            x[:, i] = X_LO[i] if side == "lo" else X_HI[i]
            fj = rng.uniform(*FJ, 500)
            r = np.interp(x[:, 0], *TRACK["r"])
            f = np.column_stack(
                [
                    x[:, 1],
                    (fj - A - B * x[:, 1] - C * x[:, 1] ** 2) / M - G * np.sin(x[:, 2]),
                    r * x[:, 1],
                ]
            )[:, i]
            assert np.all(bound[i] <= f) if side == "lo" else np.all(f <= bound[i])


@pytest.mark.parametrize(
    "empty",
    [
        pytest.param((), id="tuple"),
        pytest.param(np.zeros(0), id="shape-0"),
        pytest.param([], id="list"),
    ],
)
def test_a_model_without_inputs_or_parameters_takes_empty_arrays(empty):
    decay = load_predictor(DECAY)
    dlo, dhi = decay.bounds_rhs([1.0], [2.0], empty, empty, empty, empty)
    assert (dlo[0], dhi[0]) == (-1.0, -2.0)


def test_empty_inputs_in_a_batch_take_shape_n_by_0():
    decay = load_predictor(DECAY)
    dlo, dhi = decay.bounds_rhs([[1.0], [3.0]], [[2.0], [4.0]], np.zeros((2, 0)), (), (), ())
    np.testing.assert_array_equal(dlo[:, 0], [-1.0, -3.0])
    np.testing.assert_array_equal(dhi[:, 0], [-2.0, -4.0])


def test_a_missing_table_is_a_table_error_naming_it(railway):
    with pytest.raises(TableError, match="table 'r' is needed"):
        railway.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA)


def test_an_unknown_table_is_a_table_error(railway):
    with pytest.raises(TableError, match="unknown table 'q'"):
        railway.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, {**TRACK, "q": TRACK["r"]})


def test_a_box_beyond_the_track_names_the_table_and_interval(railway):
    x_lo, x_hi = X_LO + [5000.0, 0, 0], X_HI + [5000.0, 0, 0]
    with pytest.raises(TableError, match=r"'r' queried on \[4990\.0, 5010\.0\]"):
        railway.bounds_rhs(x_lo, x_hi, *FJ, THETA, THETA, TRACK)


def test_a_prepared_table_gives_the_same_bounds_as_its_data(railway):
    table = Table(*TRACK["r"], name="r")
    a = railway.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, TRACK)
    b = railway.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, {"r": table})
    np.testing.assert_array_equal(a, b)


def test_a_table_pair_is_preprocessed_once_per_predictor():
    built = []

    class CountingTable(Table):
        def __init__(self, *args, **kwargs):
            built.append(args)
            super().__init__(*args, **kwargs)

    pred = load_predictor(RAILWAY)
    with mock.patch.object(predictor_module, "Table", CountingTable):
        for _ in range(3):
            pred.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, TRACK)
        assert len(built) == 1
        pred.bounds_rhs(X_LO, X_HI, *FJ, THETA, THETA, {"r": (TRACK_X, -TRACK["r"][1])})
        assert len(built) == 2


@pytest.mark.parametrize(
    ("x_lo", "message"),
    [
        pytest.param(np.zeros(4), r"x_lo has shape \(4,\)", id="wrong-length"),
        pytest.param(np.zeros((2, 2, 3)), r"x_lo has shape \(2, 2, 3\)", id="3-d"),
        pytest.param(np.array([-10.0, 0.2, -0.05]), "'v' is empty", id="empty-interval"),
    ],
)
def test_malformed_boxes_are_bounding_errors(railway, x_lo, message):
    with pytest.raises(BoundingError, match=message):
        railway.bounds_rhs(x_lo, X_HI, *FJ, THETA, THETA, TRACK)


def test_batches_of_different_sizes_are_rejected(railway):
    with pytest.raises(BoundingError, match="rows"):
        railway.bounds_rhs(np.tile(X_LO, (3, 1)), np.tile(X_HI, (2, 1)), *FJ, THETA, THETA, TRACK)


def test_derived_slope_encloses_the_slope_of_every_consistent_point(railway):
    rng = np.random.default_rng(5)
    a_lo, a_hi = -0.1, 0.05
    lo, hi = railway.derived("acceleration", X_LO, X_HI, *FJ, THETA, THETA, a_lo, a_hi, TRACK)
    v = rng.uniform(X_LO[1], X_HI[1], 2000)
    fj = rng.uniform(*FJ, 2000)
    a = rng.uniform(a_lo, a_hi, 2000)
    alpha = np.arcsin((fj - A - B * v - C * v**2 - M * a) / (G * M))
    assert lo <= alpha.min() and alpha.max() <= hi


def test_an_unknown_derived_reading_is_a_bounding_error(railway):
    with pytest.raises(BoundingError, match="no derived reading 'speed'"):
        railway.derived("speed", X_LO, X_HI, *FJ, THETA, THETA, 0.0, 0.0, TRACK)


# The compiled inverse calls the C library's asin, the numpy one numpy's
# kernel: both within a few ulps of the exact value, inside the widening
# (relative 2**-49) of every libm result, so the two ends agree to it.
LIBM_AGREEMENT = 2.0**-48


@pytest.fixture(scope="module")
def railway_numpy():
    return load_predictor(RAILWAY, compile=False)


def _sorted_pair(lo: float, hi: float):
    return st.tuples(st.floats(lo, hi), st.floats(lo, hi)).map(sorted)


@needs_cc
@settings(max_examples=150, deadline=None)
@given(
    p=_sorted_pair(-900.0, 4900.0),
    v=_sorted_pair(0.0, 80.0),
    alpha=_sorted_pair(-0.05, 0.05),
    fj=_sorted_pair(-300.0, 300.0),
    a=_sorted_pair(-0.5, 0.5),
    spread=st.floats(1.0, 1.05),
)
def test_compiled_derived_equals_numpy_derived(railway, railway_numpy, p, v, alpha, fj, a, spread):
    box = (np.array([p[0], v[0], alpha[0]]), np.array([p[1], v[1], alpha[1]]))
    args = (*box, [fj[0]], [fj[1]], THETA, THETA * spread, a[0], a[1], TRACK)
    try:
        expected = railway_numpy.derived("acceleration", *args)
    except BoundingError as err:
        with pytest.raises(type(err), match=str(err).split(":")[0]):
            railway.derived("acceleration", *args)
        return
    got = railway.derived("acceleration", *args)
    assert railway.compiled
    for g, e in zip(got, expected, strict=True):
        assert g.shape == e.shape == ()
        assert abs(g - e) <= LIBM_AGREEMENT * abs(e) + 5e-324


@needs_cc
def test_an_unbatched_derived_call_runs_on_the_compiled_path(monkeypatch):
    pred = load_predictor(RAILWAY)
    expected = pred.derived("acceleration", X_LO, X_HI, *FJ, THETA, THETA, 0.0, 0.01, TRACK)

    def numpy_path(*_args):
        raise AssertionError("the numpy inverse was called")

    monkeypatch.setattr(pred._module, "derived_acceleration", numpy_path)
    got = pred.derived("acceleration", X_LO, X_HI, *FJ, THETA, THETA, 0.0, 0.01, TRACK)
    assert got == expected


@needs_cc
@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        pytest.param({"g": (0.0, 10.0)}, BoundingError, "div", id="gravity-reaching-zero"),
        pytest.param({"a": (15.0, 16.0)}, BoundingError, "asin", id="slope-beyond-asin"),
        pytest.param({"p": (4990.0, 5100.0)}, TableError, "'r'", id="position-beyond-track"),
    ],
)
def test_compiled_derived_raises_the_numpy_paths_named_error(railway, change, error, message):
    x_lo, x_hi = X_LO.copy(), X_HI.copy()
    th_lo, th_hi = THETA.copy(), THETA.copy()
    a = change.get("a", (0.0, 0.01))
    if "g" in change:
        th_lo[4], th_hi[4] = change["g"]
    if "p" in change:
        x_lo[0], x_hi[0] = change["p"]
    assert railway.compiled
    with pytest.raises(error, match=message):
        railway.derived("acceleration", x_lo, x_hi, *FJ, th_lo, th_hi, *a, TRACK)


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)])
@pytest.mark.parametrize(
    ("x_lo", "message"),
    [
        pytest.param(np.array([-10.0, 0.2, -0.05]), "'v' is empty", id="lower-above-upper"),
        pytest.param(np.array([np.nan, 0.0, -0.05]), "'p' is empty or NaN", id="nan-end"),
    ],
)
def test_derived_names_an_empty_or_nan_interval_of_the_box(compile, x_lo, message):
    pred = load_predictor(RAILWAY, compile=compile)
    with pytest.raises(BoundingError, match=message):
        pred.derived("acceleration", x_lo, X_HI, *FJ, THETA, THETA, 0.0, 0.01, TRACK)


@needs_cc
def test_the_compiled_path_is_used_where_a_compiler_exists():
    assert load_predictor(RAILWAY).compiled
    assert not load_predictor(RAILWAY, compile=False).compiled


def test_requiring_the_compiled_path_of_a_non_compilable_module_fails(tmp_path):
    module = tmp_path / "decay_interpreted.py"
    module.write_text(DECAY.read_text().replace("COMPILABLE = True", "COMPILABLE = False"))
    assert not load_predictor(module).compiled
    with pytest.raises(GenerationError, match="compiled path was required"):
        load_predictor(module, compile=True).compiled  # noqa: B018


@needs_cc
def test_compiled_libraries_are_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    assert load_predictor(DECAY).compiled
    libraries = sorted((tmp_path / "cache").glob("decay-*.so"))
    assert len(libraries) == 1
    assert load_predictor(DECAY).compiled
    assert sorted((tmp_path / "cache").glob("decay-*.so")) == libraries
    edited = tmp_path / "decay.py"
    edited.write_text(DECAY.read_text() + "\n# edited\n")
    assert load_predictor(edited).compiled
    assert len(list((tmp_path / "cache").glob("decay-*.so"))) == 2


NO_SYMPY = """
import sys
import numpy as np
from cdci_gen.runtime import load_predictor
pred = load_predictor(sys.argv[1])
x = np.linspace(-1000.0, 5000.0, 61)
tab = {"r": (x, 1e-4 * np.sin(x / 300.0))}
th = [816.0, 4.82, 0.23508, 0.013608, 10.0]
args = ([-10.0, 0.0, -0.05], [10.0, 0.1, 0.05], [100.0], [110.0], th, th)
pred.bounds_rhs(*args, tab)
pred.propagate(0.0, 1.0, *args, tab)
assert "sympy" not in sys.modules, "sympy was imported"
print("ok")
"""


def test_loading_and_running_a_predictor_imports_no_sympy():
    done = subprocess.run(
        [sys.executable, "-c", NO_SYMPY, str(RAILWAY)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


@needs_cc
def test_an_unusable_cache_falls_back_to_the_python_path(tmp_path, monkeypatch, caplog):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    monkeypatch.setenv("CDCI_GEN_CACHE", str(blocker / "cache"))
    edited = tmp_path / "decay.py"
    edited.write_text(DECAY.read_text() + "\n# a source no cache holds\n")
    pred = load_predictor(edited)
    assert not pred.compiled
    assert "compiled path unavailable" in caplog.text
    lo, hi = pred.propagate(0.0, 1.0, [1.0], [2.0], (), (), (), ())
    assert lo[0] == pytest.approx(math.exp(-1.0), rel=1e-8)
    with pytest.raises(OSError):
        load_predictor(edited, compile=True).compiled  # noqa: B018


# -- BoxRunner: propagate and derived on flat boxes, the same results and errors


def _flat(*parts):
    return [float(v) for part in parts for v in np.atleast_1d(part)]


RUNNER_PATHS = [
    pytest.param(False, id="python-integrator"),
    pytest.param(None, marks=needs_cc, id="compiled"),
]


@pytest.mark.parametrize("compile", RUNNER_PATHS)
@pytest.mark.parametrize(
    ("x_lo", "x_hi", "t1"),
    [
        pytest.param(X_LO, X_HI, 0.5, id="initial-box"),
        pytest.param(np.array([100.0, 20.0, 0.0]), np.array([101.0, 20.5, 0.01]), 0.5,
                     id="moving"),
    ],
)
def test_a_box_runner_propagates_bit_for_bit_as_propagate(compile, x_lo, x_hi, t1):
    pred = load_predictor(RAILWAY, compile=compile)
    lo, hi = pred.propagate(0.0, t1, x_lo, x_hi, *FJ, THETA, THETA, TRACK)
    got = pred.box_runner(TRACK).propagate(0.0, t1, _flat(x_lo, x_hi, *FJ, THETA, THETA))
    assert got == [*lo.tolist(), *hi.tolist()]


@pytest.mark.parametrize("compile", RUNNER_PATHS)
@pytest.mark.parametrize(
    "y", [pytest.param((0.0, 0.01), id="float-reading"), pytest.param((0, 1), id="int-reading")]
)
def test_a_box_runner_inverts_a_derived_reading_as_derived(compile, y):
    pred = load_predictor(RAILWAY, compile=compile)
    lo, hi = pred.derived("acceleration", X_LO, X_HI, *FJ, THETA, THETA, *y, TRACK)
    box = _flat(X_LO, X_HI, *FJ, THETA, THETA)
    assert pred.box_runner(TRACK).derived("acceleration", box, *y) == (float(lo), float(hi))


@needs_cc
def test_a_box_runner_hands_a_box_of_integers_to_derived_as_integer_arrays():
    pred = load_predictor(RAILWAY)
    x_lo, x_hi = np.array([-10, 0, 0]), np.array([10, 1, 0])
    lo, hi = pred.derived("acceleration", x_lo, x_hi, *FJ, THETA, THETA, 0.0, 0.01, TRACK)
    box = [*x_lo.tolist(), *x_hi.tolist(), *_flat(*FJ, THETA, THETA)]
    got = pred.box_runner(TRACK).derived("acceleration", box, 0.0, 0.01)
    assert got == (float(lo), float(hi))


@pytest.mark.parametrize("compile", RUNNER_PATHS)
@pytest.mark.parametrize(
    ("call", "error"),
    [
        pytest.param(("propagate", 1.0, 0.5, X_LO, X_HI), BoundingError, id="t1-before-t0"),
        pytest.param(("propagate", 0.0, 0.5, np.array([-10.0, 0.2, -0.05]), X_HI),
                     BoundingError, id="empty-interval"),
        pytest.param(("propagate", 0.0, 0.5, np.array([4990.0, 0.0, 0.0]),
                      np.array([5100.0, 0.1, 0.0])), TableError, id="beyond-the-track"),
        pytest.param(("derived", np.array([4990.0, 0.0, 0.0]), np.array([5100.0, 0.1, 0.0])),
                     TableError, id="derived-beyond-the-track"),
        pytest.param(("unknown", X_LO, X_HI), BoundingError, id="unknown-derived-reading"),
    ],
)
def test_a_box_runner_raises_the_error_of_propagate_or_derived(compile, call, error):
    pred = load_predictor(RAILWAY, compile=compile)
    runner = pred.box_runner(TRACK)
    kind, *args = call
    if kind == "propagate":
        t0, t1, x_lo, x_hi = args
        with pytest.raises(error) as expected:
            pred.propagate(t0, t1, x_lo, x_hi, *FJ, THETA, THETA, TRACK)
        with pytest.raises(error) as got:
            runner.propagate(t0, t1, _flat(x_lo, x_hi, *FJ, THETA, THETA))
    else:
        name = "acceleration" if kind == "derived" else kind
        x_lo, x_hi = args
        with pytest.raises(error) as expected:
            pred.derived(name, x_lo, x_hi, *FJ, THETA, THETA, 0.0, 0.01, TRACK)
        with pytest.raises(error) as got:
            runner.derived(name, _flat(x_lo, x_hi, *FJ, THETA, THETA), 0.0, 0.01)
    assert str(got.value) == str(expected.value)


def test_a_box_runner_without_its_tables_is_a_table_error(railway):
    with pytest.raises(TableError, match="'r'"):
        railway.box_runner({})


def test_a_built_in_models_name_loads_its_committed_predictor_from_any_folder(
    tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    by_name = load_predictor("railway", compile=False)
    assert by_name.states == ("p", "v", "alpha")
    assert Path(by_name.path).read_bytes() == RAILWAY.read_bytes()


def test_a_name_that_is_no_built_in_model_says_which_are(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputFileError, match=r"^railwya: .*did you mean 'railway'\? built-in: "):
        load_predictor("railwya")


def test_a_file_named_like_a_built_in_model_is_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "railway").write_text("x = (\n")
    with pytest.raises(InputFileError, match="railway"):
        load_predictor("railway")


@pytest.mark.parametrize("compile", [False, True], ids=["python", "compiled"])
def test_propagate_inside_a_given_domain_clips_to_it_and_a_wide_one_changes_nothing(compile):
    # The vessel from rest, surge pushed: u rises. A domain that caps u below
    # its predicted upper end takes the model domain's place; one wider than
    # every bound reached gives the same numbers as none.
    pred = load_predictor(ROOT / "generated" / "vessel.py", compile=compile)
    x = np.zeros(6)
    u = np.array([2.0, 0.0])
    theta = np.array([25.8, 33.8, 2.76, 0.72, 0.86, 1.90])
    plain = pred.propagate(0.0, 1.0, x, x + 0.01, u, u, theta, theta)
    cap = np.full(6, np.inf)
    cap[3] = 0.05
    lo, hi = pred.propagate(0.0, 1.0, x, x + 0.01, u, u, theta, theta,
                            domain=(np.full(6, -np.inf), cap))
    assert plain[1][3] > 0.05 and hi[3] == 0.05
    wide = pred.propagate(0.0, 1.0, x, x + 0.01, u, u, theta, theta,
                          domain=(np.full(6, -1e9), np.full(6, 1e9)))
    assert np.array_equal(wide[0], plain[0]) and np.array_equal(wide[1], plain[1])
    runner = pred.box_runner()
    box = [*x, *(x + 0.01), *u, *u, *theta, *theta]
    flat = runner.propagate(0.0, 1.0, box, domain=(np.full(6, -np.inf), cap))
    batch = runner.propagate_batch(0.0, 1.0, np.array([box, box]),
                                   domain=(np.full(6, -np.inf), cap))
    assert flat == [*lo, *hi] and np.array_equal(batch, [flat, flat])


def test_a_domain_that_misses_the_state_domain_is_refused():
    pred = load_predictor(ROOT / "generated" / "railway.py", compile=False)
    with pytest.raises(BoundingError, match="does not meet the state domain"):
        pred.invariant_domain((np.array([0.0, -2.0, 0.0]), np.array([1.0, -1.0, 0.1])))
