"""Specification of the compiled path's build and cache (runtime/compiled.py).

- a build that fails or runs past its time limit is a GenerationError with
  ``compile=True`` and the logged Python fallback otherwise, and no compiler
  process survives it;
- a large model's bounds are compiled in units (the instruction tape cut
  into C functions), a very large one's run as an interpreted tape, both bit
  for bit the compiled code's results;
- a cached library is loaded only when it is the one built (truncated or
  bit-flipped: one warning, rebuilt, never a crash); killed builds' folders
  are cleaned up; no compiler on PATH is said once on stderr;
- a batch of boxes (of derived readings) is one C call, each row bit for bit
  its single-row result;
- the inline fmin/fmax of the C sources give libm's results;
- the C sources are package data: an install carries every one of them and
  the compiled path reads them from there (importlib.resources).
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cdci_gen.errors import BoundingError, DivergenceError, GenerationError
from cdci_gen.runtime import compiled as cpath
from cdci_gen.runtime import load_predictor, tape, units, validated_tape

ROOT = Path(__file__).resolve().parents[1]
RAILWAY = ROOT / "generated" / "railway.py"
DECAY = Path(__file__).resolve().parent / "fixtures" / "decay.py"
THETA = np.array([816.0, 4.82, 0.23508, 0.013608, 10.0])
TRACK_X = np.linspace(-1000.0, 5000.0, 601)
TRACK = {"r": (TRACK_X, 1e-4 * np.sin(TRACK_X / 300.0))}

needs_cc = pytest.mark.skipif(cpath.compiler() is None, reason="no C compiler")

# A compiler that answers --version and then, asked to compile, starts a
# child (as cc starts cc1) and waits on it; both pids go to $FAKE_CC_PIDS.
SLOW_CC = """#!/bin/sh
if [ "$1" = "--version" ]; then echo "slow-cc 1.0"; exit 0; fi
sleep 120 &
echo $$ $! >> "$FAKE_CC_PIDS"
wait
"""
FAILING_CC = """#!/bin/sh
if [ "$1" = "--version" ]; then echo "failing-cc 1.0"; exit 0; fi
echo "error: this compiler compiles nothing" >&2
exit 1
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder and a fresh compiler lookup."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("CDCI_GEN_CACHE", str(folder))
    cpath.compiler.cache_clear()
    yield folder
    cpath.compiler.cache_clear()


def _fake_compiler(tmp_path, monkeypatch, script):
    path = tmp_path / "fake-cc"
    path.write_text(script)
    path.chmod(0o755)
    monkeypatch.setenv("CC", str(path))
    monkeypatch.setenv("FAKE_CC_PIDS", str(tmp_path / "pids"))
    return tmp_path / "pids"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split()[2]
    except OSError:
        return False
    return state != "Z"


# -- builds that fail or run too long -----------------------------------------


@pytest.mark.parametrize("in_units", [False, True], ids=["whole", "in-units"])
@pytest.mark.parametrize("compile", [None, True], ids=["fallback", "required"])
def test_a_build_past_its_time_limit_is_stopped_with_its_children(
    cache, tmp_path, monkeypatch, caplog, compile, in_units
):
    pids = _fake_compiler(tmp_path, monkeypatch, SLOW_CC)
    if in_units:  # the bounds in several unit files, each its own compiler
        monkeypatch.setattr(cpath, "UNITS_THRESHOLD", 0)
        monkeypatch.setattr(units, "UNIT_SIZE", 2)
        monkeypatch.setattr(units, "FILE_SIZE", 2)
    monkeypatch.setenv("CDCI_GEN_CC_TIMEOUT", "3")
    start = time.monotonic()
    pred = load_predictor(DECAY, compile=compile)
    if compile:
        with pytest.raises(GenerationError, match="time limit of 3 s"):
            pred.compiled  # noqa: B018
    else:
        with caplog.at_level(logging.WARNING):
            assert not pred.compiled
        assert "build time limit of 3 s" in caplog.text
        lo, hi = pred.propagate(0.0, 1.0, [1.0], [2.0], (), (), (), ())
        assert lo[0] == pytest.approx(np.exp(-1.0), rel=1e-8)
    assert time.monotonic() - start < 30
    started = [int(p) for p in pids.read_text().split()]
    # two objects compiled at once, each starting a child (all of them unless
    # the machine is too loaded for a shell to start within the limit)
    assert started
    # SIGKILL is delivered at once, but on a loaded machine a killed
    # grandchild may take a moment to be scheduled and exit
    give_up = time.monotonic() + 10
    while [p for p in started if _alive(p)] and time.monotonic() < give_up:
        time.sleep(0.05)
    assert not [p for p in started if _alive(p)]
    assert not list(cache.glob("tmp*")) and not list(cache.glob("*.so"))


def test_a_failing_build_is_a_generation_error_naming_the_compilers_message(
    cache, tmp_path, monkeypatch
):
    _fake_compiler(tmp_path, monkeypatch, FAILING_CC)
    with pytest.raises(GenerationError, match="this compiler compiles nothing"):
        load_predictor(DECAY, compile=True).compiled  # noqa: B018


@pytest.mark.parametrize("value", ["0", "-3", "soon"])
def test_a_malformed_time_limit_is_a_generation_error(monkeypatch, value):
    monkeypatch.setenv("CDCI_GEN_CC_TIMEOUT", value)
    with pytest.raises(GenerationError, match="CDCI_GEN_CC_TIMEOUT"):
        cpath.build_timeout()


# -- the units and the tape of a large model ----------------------------------


VESSEL_THETA = np.array([200.0, 250.0, 80.0, 50.0, 100.0, 40.0])
TAPED = {
    "railway": (
        ([-10.0, 0.0, -0.05], [10.0, 0.1, 0.05], [100.0], [110.0], THETA, THETA), TRACK
    ),
    "vessel": (
        ([0.0, 0.0, 0.3, 1.0, -0.2, -0.05], [2.0, 1.0, 0.5, 1.2, 0.2, 0.05],
         [50.0, -1.0], [60.0, 1.0], VESSEL_THETA, VESSEL_THETA),
        None,
    ),
    # forms chosen per box: compiled, only the chosen variant runs; taped, all of them
    "trailer_chain": (
        ([0.28, 0.18, 0.08, -0.02], [0.32, 0.22, 0.12, 0.02], [4.9, 0.09], [5.1, 0.11],
         [2.7, 3.9, 3.9, 3.9], [2.9, 4.1, 4.1, 4.1]),
        None,
    ),
}


def _tape_from_casadi(module):
    raise TypeError("this path is disabled for the test")


def run_as(monkeypatch, how: str) -> None:
    """Build every model's bounds in units (small ones: many units and files,
    values passed between them) or as a tape."""
    monkeypatch.setattr(cpath, "UNITS_THRESHOLD", 0)
    if how == "tape":
        monkeypatch.setattr(cpath, "TAPE_THRESHOLD", 0)
    else:
        monkeypatch.setattr(units, "UNIT_SIZE", 100)
        monkeypatch.setattr(units, "FILE_SIZE", 4000)


def _box_of(model):
    box, tables = TAPED[model]
    return [np.asarray(b, dtype=float) for b in box], tables


@pytest.fixture(scope="module")
def compiled_results(tmp_path_factory):
    """Per model, the compiled code's propagate (and derived) results: built
    once for the module, in a cache of its own."""
    results = {}

    def of(model):
        if model not in results:
            with pytest.MonkeyPatch.context() as patch:
                folder = tmp_path_factory.mktemp("compiled")
                patch.setenv("CDCI_GEN_CACHE", str(folder))
                cpath.compiler.cache_clear()
                box, tables = _box_of(model)
                compiled = load_predictor(ROOT / "generated" / f"{model}.py", compile=True)
                derived = (
                    compiled.derived("acceleration", *box, 0.1, 0.12, tables)
                    if model == "railway" else None
                )
                got = compiled.propagate(0.0, 1.0, *box, tables)
                results[model] = (got, derived, {lib.name for lib in folder.glob("*.so")})
            cpath.compiler.cache_clear()
        return results[model]

    return of


#: (model, how): the trailer chain (switches: all variants on a tape, the chosen one
#: compiled) as a tape only, its units builds being the slowest of these tests.
LARGE_CASES = [
    pytest.param(model, how, id=f"{model}-{how}")
    for model in TAPED
    for how in ("units", "tape")
    if (model, how) != ("trailer_chain", "units")
]


@needs_cc
@pytest.mark.parametrize("recorded", [True, False], ids=["recorded", "casadi-algorithm"])
@pytest.mark.parametrize(("model", "how"), LARGE_CASES)
def test_a_large_model_propagates_bit_for_bit_as_compiled_code(
    cache, monkeypatch, compiled_results, model, recorded, how
):
    box, tables = _box_of(model)
    path = ROOT / "generated" / f"{model}.py"
    expected, expected_derived, libraries = compiled_results(model)
    run_as(monkeypatch, how)
    if recorded:  # the tape must come from the recorder, not from a CasADi Function
        monkeypatch.setattr(cpath, "bounds_function", _tape_from_casadi)
    else:
        monkeypatch.setattr(tape, "record_bounds", _tape_from_casadi)
    taped = load_predictor(path, compile=True)
    got = taped.propagate(0.0, 1.0, *box, tables)
    (library,) = cache.glob(f"{model}-*.so")
    assert library.name not in libraries  # the recipe is in the key
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)
    if model == "railway":
        derived = taped.derived("acceleration", *box, 0.1, 0.12, tables)
        np.testing.assert_array_equal(expected_derived, derived)


def test_the_single_track_car_is_built_in_units_of_its_whole_tape():
    module = load_predictor(ROOT / "generated" / "single_track.py", compile=False)._module
    code, _, _ = tape.record_bounds(module)
    assert cpath.UNITS_THRESHOLD < code.shape[0] <= cpath.TAPE_THRESHOLD
    recipe = cpath.recipe_for(module)
    assert isinstance(recipe, cpath.InUnits)
    built = recipe.units
    # every instruction once (none recomputed across units), none in a unit too big
    assert sum(built.sizes) == code.shape[0]
    assert max(built.sizes) <= units.UNIT_SIZE and len(built.files) > 1
    assert built.dispatcher.count("(arg, res, w);") == len(built.sizes)


# -- the cache trusts only what it built --------------------------------------


def _replace(lib: Path, data: bytes) -> None:
    # a new file renamed over the old one, as a damaged copy would arrive: the
    # library this process has mapped keeps its pages (truncating it in place
    # would kill the test process itself with SIGBUS)
    damaged = lib.with_name(lib.name + ".damaged")
    damaged.write_bytes(data)
    os.replace(damaged, lib)


def _truncate_4096(lib: Path) -> None:
    _replace(lib, lib.read_bytes()[:4096])


def _truncate_half(lib: Path) -> None:
    data = lib.read_bytes()
    _replace(lib, data[: len(data) // 2])


def _flip_a_bit(lib: Path) -> None:
    data = bytearray(lib.read_bytes())
    data[len(data) // 3] ^= 0x10
    _replace(lib, bytes(data))


def _drop_the_record(lib: Path) -> None:
    lib.with_name(lib.name + ".sha256").unlink()


RUN_DECAY = """
import sys
from cdci_gen.runtime import load_predictor
pred = load_predictor(sys.argv[1])
lo, hi = pred.propagate(0.0, 1.0, [1.0], [2.0], (), (), (), ())
print(pred.compiled, repr(float(lo[0])))
"""


def _run(script, *args, env=None):
    return subprocess.run(
        [sys.executable, "-c", script, *map(str, args)],
        capture_output=True, text=True, timeout=120, env=env,
    )


@needs_cc
@pytest.mark.parametrize(
    "damage",
    [_truncate_4096, _truncate_half, _flip_a_bit, _drop_the_record],
    ids=["truncated-4096", "truncated-half", "bit-flipped", "no-record"],
)
def test_a_damaged_cached_library_is_rebuilt_with_one_warning(cache, damage):
    expected = load_predictor(DECAY).propagate(0.0, 1.0, [1.0], [2.0], (), (), (), ())
    (lib,) = cache.glob("decay-*.so")
    damage(lib)
    healed = _run(RUN_DECAY, DECAY)  # in a fresh process: a crash would show
    assert healed.returncode == 0, healed.stderr
    assert healed.stdout.split() == ["True", repr(float(expected[0][0]))]
    lines = healed.stderr.splitlines()
    assert len(lines) == 1 and "does not match its build record" in lines[0]
    record = lib.with_name(lib.name + ".sha256").read_text().strip()
    assert hashlib.sha256(lib.read_bytes()).hexdigest() == record


@needs_cc
def test_the_folders_of_killed_builds_are_removed(cache):
    cache.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = [cache / f"tmp-build-{dead.pid}-abc", cache / "tmpold"]
    fresh = [cache / f"tmp-build-{os.getpid()}-mine", cache / "tmpnew"]
    for folder in stale + fresh:
        folder.mkdir()
        (folder / "lib.so").write_bytes(b"half a library")
    os.utime(cache / "tmpold", (time.time() - 7200, time.time() - 7200))
    assert load_predictor(DECAY).compiled
    assert [f.exists() for f in stale + fresh] == [False, False, True, True]


def test_no_compiler_on_path_is_said_once_on_stderr(tmp_path):
    script = RUN_DECAY + "\nload_predictor(sys.argv[1]).compiled\n"
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(tmp_path)  # no cc, no gcc
    env["CDCI_GEN_CACHE"] = str(tmp_path / "cache")
    done = _run(script, DECAY, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("False ")
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "no C compiler found" in lines[0]


# -- batches --------------------------------------------------------------


def _railway_boxes(rows: int, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = rng.uniform(0.0, 3000.0, rows)
    v = rng.uniform(5.0, 60.0, rows)
    a = rng.uniform(-0.02, 0.02, rows)
    w = rng.uniform(0.0, 0.5, (rows, 3)) * [10.0, 0.2, 0.001]
    lo = np.column_stack([p, v, a])
    fj = rng.uniform(50.0, 150.0, rows)
    return np.column_stack(
        [lo, lo + w, fj, fj + 5.0, np.tile(THETA, (rows, 1)), np.tile(THETA, (rows, 1))]
    )


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)],
                         ids=["python-integrator", "compiled"])
def test_a_batch_of_boxes_runs_each_row_bit_for_bit_as_one_box(compile):
    pred = load_predictor(RAILWAY, compile=compile)
    boxes = _railway_boxes(2 if compile is False else 40)
    runner = pred.box_runner(TRACK)
    t1 = np.linspace(0.05, 0.2 if compile is False else 2.0, boxes.shape[0])
    batch = runner.propagate_batch(0.0, t1, boxes)
    for k, box in enumerate(boxes):
        assert batch[k].tolist() == runner.propagate(0.0, t1[k], box.tolist())
    parts = np.split(boxes, [3, 6, 7, 8, 13], axis=1)
    lo, hi = pred.propagate(0.0, 0.1, *parts, TRACK)
    np.testing.assert_array_equal(
        np.hstack([lo, hi]), runner.propagate_batch(0.0, 0.1, boxes)
    )


@needs_cc
def test_a_failing_row_raises_the_error_of_that_row_alone():
    pred = load_predictor(RAILWAY)
    boxes = _railway_boxes(5)
    boxes[3, 1] = 1e300  # v_lo huge: the bounds overflow
    boxes[3, 4] = 1e300
    runner = pred.box_runner(TRACK)
    with pytest.raises(DivergenceError) as batch_error:
        runner.propagate_batch(0.0, 1.0, boxes)
    with pytest.raises(DivergenceError) as row_error:
        runner.propagate(0.0, 1.0, boxes[3].tolist())
    assert str(batch_error.value) == str(row_error.value)


@needs_cc
def test_propagate_rows_gives_a_row_of_nan_where_a_box_fails_the_others_bit_for_bit():
    pred = load_predictor(RAILWAY)
    boxes = _railway_boxes(5)
    boxes[3, 1] = boxes[3, 4] = 1e300  # this row diverges
    runner = pred.box_runner(TRACK)
    rows = runner.propagate_rows(0.0, 1.0, boxes)
    assert np.isnan(rows[3]).all()
    for k in (0, 1, 2, 4):
        assert rows[k].tolist() == runner.propagate(0.0, 1.0, boxes[k].tolist())


@pytest.mark.parametrize("compile", [False, pytest.param(None, marks=needs_cc)],
                         ids=["numpy", "compiled"])
def test_a_batch_of_derived_readings_gives_each_row_bit_for_bit_as_one_call(compile):
    pred = load_predictor(RAILWAY, compile=compile)
    boxes = _railway_boxes(30)
    boxes[7, [0, 3]] = [9000.0, 9001.0]  # p beyond the track: the table query fails
    rng = np.random.default_rng(5)
    y_lo = rng.uniform(-0.3, 0.3, 30)
    y_hi = y_lo + rng.uniform(0.0, 0.2, 30)
    y_lo[11], y_hi[11] = 50.0, 51.0  # no slope gives this acceleration: not invertible
    runner = pred.box_runner(TRACK)
    lo, hi, failed = runner.derived_batch("acceleration", boxes, y_lo, y_hi)
    for k, box in enumerate(boxes.tolist()):
        try:
            one = runner.derived("acceleration", box, float(y_lo[k]), float(y_hi[k]))
        except BoundingError:
            assert failed[k] and np.isnan(lo[k]) and np.isnan(hi[k])
        else:
            assert not failed[k] and (lo[k], hi[k]) == one
    assert np.flatnonzero(failed).tolist() == [7, 11]


@needs_cc
def test_the_inline_fmin_and_fmax_are_libms(tmp_path):
    # The driver and the bounds use c/cdci_fmin_fmax.h instead of libm's calls: the
    # same results, down to the sign of zero glibc gives on x86-64.
    import ctypes
    import ctypes.util
    import platform

    source = tmp_path / "minmax.c"
    source.write_text(
        cpath.c_source("cdci_fmin_fmax.h")
        + "double my_fmin(double x, double y) { return fmin(x, y); }\n"
        "double my_fmax(double x, double y) { return fmax(x, y); }\n"
    )
    cc = cpath.compiler()[0]
    subprocess.run([cc, *cpath._CFLAGS, "-shared", "-o", str(tmp_path / "m.so"), str(source)],
                   check=True)
    mine, libm = ctypes.CDLL(str(tmp_path / "m.so")), ctypes.CDLL(ctypes.util.find_library("m"))
    values = [0.0, -0.0, 1.0, -1.5, 1e-310, np.inf, -np.inf, np.nan, 3.0]
    for name in ("fmin", "fmax"):
        a, b = getattr(mine, f"my_{name}"), getattr(libm, name)
        for f in (a, b):
            f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
        for x in values:
            for y in values:
                got, want = a(x, y), b(x, y)
                assert got == want or (np.isnan(got) and np.isnan(want)), (name, x, y)
                if platform.machine() == "x86_64" and got == 0.0:
                    assert np.signbit(got) == np.signbit(want), (name, x, y)


@needs_cc
def test_the_inline_roundings_are_libms_nextafter(tmp_path):
    # The driver's margins and outward rounding, and the validated mode's Taylor
    # models, use c/cdci_round.h instead of libm's nextafter: the same floats,
    # signed zeros, subnormals, the largest floats and the infinities included.
    import ctypes
    import ctypes.util

    source = tmp_path / "round.c"
    source.write_text(
        cpath.c_source("cdci_round.h")
        + "double my_up(double x) { return cdci_up(x); }\n"
        "double my_dn(double x) { return cdci_dn(x); }\n"
    )
    cc = cpath.compiler()[0]
    subprocess.run([cc, *cpath._CFLAGS, "-shared", "-o", str(tmp_path / "r.so"), str(source)],
                   check=True)
    mine, libm = ctypes.CDLL(str(tmp_path / "r.so")), ctypes.CDLL(ctypes.util.find_library("m"))
    nextafter = libm.nextafter
    nextafter.restype, nextafter.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
    tiny, huge = 5e-324, np.finfo(float).max
    values = [0.0, -0.0, tiny, -tiny, 2.2250738585072014e-308, -2.2250738585072014e-308,
              1.0, -1.0, 1.5, -3.25e-5, 1e300, huge, -huge, np.inf, -np.inf, np.nan]
    for name, direction in (("my_up", np.inf), ("my_dn", -np.inf)):
        f = getattr(mine, name)
        f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
        for x in values:
            got, want = f(x), nextafter(x, direction)
            assert np.float64(got).tobytes() == np.float64(want).tobytes() or (
                np.isnan(got) and np.isnan(want)), (name, x, got, want)


# -- the C sources are package data -------------------------------------------


def test_every_c_file_of_the_package_is_a_source_of_a_build():
    # the predictors' build, and the validated mode's Taylor-model library
    folder = ROOT / "cdci_gen" / "runtime" / "c"
    on_disk = sorted(p.name for p in folder.iterdir() if p.suffix in (".c", ".h"))
    assert on_disk == sorted({*cpath.C_FILES, validated_tape.SOURCE, *validated_tape.HEADERS})


def test_an_install_carries_the_c_sources_and_the_compiled_path_reads_them_there(tmp_path):
    # setup.py's build_py lays out the files a wheel installs; cdci_gen imported
    # from that layout (not this checkout) reads each C file through importlib.resources.
    install = tmp_path / "install"
    subprocess.run(
        [sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(install)],
        cwd=ROOT, check=True, capture_output=True,
    )
    script = (
        "import hashlib, cdci_gen\n"
        "from cdci_gen.runtime import compiled as c\n"
        "print(cdci_gen.__file__)\n"
        "from cdci_gen.runtime import validated_tape as v\n"
        "for name in (*c.C_FILES, v.SOURCE):\n"
        "    print(name, hashlib.sha256(c.c_source(name).encode()).hexdigest())\n"
    )
    env = {**os.environ, "PYTHONPATH": str(install)}
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, check=True,
                          capture_output=True, text=True)
    where, *lines = done.stdout.splitlines()
    assert Path(where).is_relative_to(install)
    folder = ROOT / "cdci_gen" / "runtime" / "c"
    assert lines == [
        f"{name} {hashlib.sha256((folder / name).read_bytes()).hexdigest()}"
        for name in (*cpath.C_FILES, validated_tape.SOURCE)
    ]
