"""``cdci-gen observe`` (docs/reference.md §5): outputs, and every kind of bad input.

Bad input: exit status 2, one line on stderr naming the file and, where there
is one, the line and field, no traceback, no output file.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import railway_log_writer as writer

from cdci_gen.cli import main

MODEL = "models/railway.py"
HEADER = "time,channel,lower,upper,confidence"
GOOD_ROWS = [
    "0,Fj,210,210,1",
    "0,gps,-2,3,0.9999",
    "0,radar,-0.4,0.6,0.9999",
    "0,acc1,0.20,0.30,0.9999",
    "0,acc2,0.21,0.31,0.9999",
    "0,acc3,0.19,0.29,0.9999",
    "1,gps,-1,4,0.9999",
    "1,radar,0,1,0.9999",
]


@pytest.fixture
def files(tmp_path):
    x, r = writer.track()
    track = tmp_path / "track.csv"
    lines = [f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, r, strict=True)]
    track.write_text("x,y\n" + "".join(lines))
    return tmp_path, track


def write_log(folder: Path, lines: list[str], name: str = "data.csv") -> Path:
    path = folder / name
    path.write_text("".join(line + "\n" for line in lines))
    return path


def observe(log, track, out, *extra, model=MODEL):
    args = ["observe", str(model), "--measurements", str(log), "--out", str(out)]
    if track is not None:
        args += ["--table", f"r={track}"]
    return main([*args, *extra])


def test_a_good_log_gives_a_row_per_state_and_reading_time(files, capsys):
    folder, track = files
    out = folder / "estimates.csv"
    status = observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, out)
    assert status == 0
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:5] == ["time", "state", "lower", "upper", "confidence"]
    assert [(r["time"], r["state"]) for r in rows] == [
        (t, s) for t in ("0.0", "1.0") for s in ("p", "v", "alpha")
    ]
    assert "wrote" in capsys.readouterr().out


def test_plot_writes_a_png(files):
    folder, track = files
    png = folder / "estimates.png"
    observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, folder / "e.csv", "--plot", str(png))
    assert png.read_bytes()[:4] == b"\x89PNG"


def replace(row: int, text: str) -> list[str]:
    lines = [HEADER, *GOOD_ROWS]
    lines[row] = text
    return lines


BAD_LOGS = [
    pytest.param(["time,channel,lower,upper", "0,gps,0,1"], "line 1, field 'confidence'",
                 "missing column", id="missing-column"),
    pytest.param(["time,channel,lower,lower,upper,confidence", "0,gps,0,0,1,1"],
                 "line 1, field 'lower'", "duplicate column", id="duplicate-header"),
    pytest.param(replace(2, "0,gps,two,3,0.9999"), "line 3, field 'lower'", "not a number",
                 id="non-numeric-field"),
    pytest.param(replace(2, "0,gps,nan,3,0.9999"), "line 3, field 'lower'", "not finite",
                 id="nan-bound"),
    pytest.param(replace(2, "0,gps,-2,inf,0.9999"), "line 3, field 'upper'", "not finite",
                 id="infinite-bound"),
    pytest.param(replace(2, "0,gps,3,-2,0.9999"), "line 3, field 'lower'", "> upper",
                 id="lower-above-upper"),
    pytest.param(replace(2, "0,gps,-2,3,0"), "line 3, field 'confidence'", r"\(0, 1\]",
                 id="confidence-zero"),
    pytest.param(replace(2, "0,gps,-2,3,1.5"), "line 3, field 'confidence'", r"\(0, 1\]",
                 id="confidence-above-one"),
    pytest.param(replace(2, "0,lidar,-2,3,0.9999"), "line 3, field 'channel'", "'lidar'",
                 id="unknown-channel"),
    pytest.param(replace(7, "0.5,gps,-1,4,0.9999")[:8] + ["0.2,radar,0,1,0.9999"],
                 "line 9, field 'time'", "before", id="time-backwards"),
    pytest.param([], "data.csv", "empty file", id="empty-file"),
    pytest.param([r for r in [HEADER, *GOOD_ROWS] if not r.startswith("0,Fj")],
                 "field 'time'", "'Fj'", id="input-missing-before-use"),
]


@pytest.mark.parametrize(("lines", "where", "what"), BAD_LOGS)
def test_a_bad_log_exits_2_naming_file_line_and_field(files, capsys, lines, where, what):
    folder, track = files
    log = write_log(folder, lines)
    out = folder / "estimates.csv"
    assert observe(log, track, out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(log) in err and where in err
    assert pytest.importorskip("re").search(what, err)
    assert not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == ["data.csv", "track.csv"]


BAD_MODEL = """\
import sympy as sp
from cdci_gen import Model

x, k = sp.symbols("x k")
model = Model(name="bad", states=[x], rhs=[k * x])
"""

SYNTAX_ERROR = "model = (\n"

NO_SCENARIO = """\
import sympy as sp
from cdci_gen import Model

x = sp.Symbol("x")
model = Model(name="plain", states=[x], rhs=[-x])
"""


@pytest.mark.parametrize(
    ("source", "what"),
    [
        pytest.param(None, "no such model file", id="missing-model-file"),
        pytest.param(BAD_MODEL, "'k'", id="model-fails-to-build"),
        pytest.param(SYNTAX_ERROR, "syntax error", id="model-syntax-error"),
        pytest.param(NO_SCENARIO, "no 'scenario'", id="model-without-scenario"),
    ],
)
def test_a_bad_model_file_exits_2_naming_it(files, capsys, source, what):
    folder, track = files
    model = folder / "model.py"
    if source is not None:
        model.write_text(source)
    out = folder / "estimates.csv"
    assert observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, out, model=model) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert what in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("table", "what"),
    [
        pytest.param("missing", "no such file", id="missing-table-file"),
        pytest.param(None, "table 'r' has no data", id="table-not-given"),
        pytest.param("bad-spec", "NAME=FILE", id="table-option-malformed"),
        pytest.param("unknown-name", "'q' is not a table", id="table-unknown-name"),
    ],
)
def test_a_bad_table_exits_2_naming_it(files, capsys, table, what):
    folder, track = files
    log = write_log(folder, [HEADER, *GOOD_ROWS])
    out = folder / "estimates.csv"
    args = ["observe", MODEL, "--measurements", str(log), "--out", str(out)]
    if table == "missing":
        args += ["--table", f"r={folder / 'absent.csv'}"]
    elif table == "bad-spec":
        args += ["--table", str(track)]
    elif table == "unknown-name":
        args += ["--table", f"r={track}", "--table", f"q={track}"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and what in err
    assert not out.exists()


@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_an_output_in_a_missing_folder_exits_2_before_any_work(files, capsys, option):
    folder, track = files
    log = write_log(folder, [HEADER, *GOOD_ROWS])
    target = folder / "absent" / "file"
    args = ["observe", MODEL, "--measurements", str(log), "--table", f"r={track}"]
    args += ["--out", str(folder / "e.csv")] if option == "--plot" else []
    assert main([*args, option, str(target)]) == 2
    assert "folder does not exist" in capsys.readouterr().err
    assert not (folder / "e.csv").exists()


def test_a_result_condition_exits_1_and_keeps_the_estimates_before_it(files, capsys):
    folder, track = files
    lines = [HEADER, *GOOD_ROWS[:6], "1,gps,500,505,0.9999", "2,gps,0,5,0.9999"]
    out = folder / "estimates.csv"
    status = observe(write_log(folder, lines), track, out, "--correction", "intersection")
    assert status == 1
    assert "empty_intersection at t=1.0 in 'p'" in capsys.readouterr().err
    with out.open() as handle:
        assert {r["time"] for r in csv.DictReader(handle)} == {"0.0"}


def test_a_model_outside_models_gets_its_predictor_generated_into_the_cache(
    files, capsys, monkeypatch
):
    folder, track = files
    monkeypatch.setenv("CDCI_GEN_CACHE", str(folder / "cache"))
    model = folder / "railway.py"
    shutil.copy(MODEL, model)
    out = folder / "estimates.csv"
    assert observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, out, model=model) == 0
    assert "generating" in capsys.readouterr().err
    assert list((folder / "cache" / "generated").glob("*/railway.py"))


def test_the_console_script_reports_bad_input_in_one_line(files):
    folder, track = files
    log = write_log(folder, replace(2, "0,gps,-2,3,2"))
    out = folder / "estimates.csv"
    done = subprocess.run(
        [sys.executable, "-m", "cdci_gen", "observe", MODEL, "--measurements", str(log),
         "--table", f"r={track}", "--out", str(out)],
        capture_output=True, text=True, check=False,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert "line 3, field 'confidence'" in done.stderr
    assert not out.exists()


def test_horizon_fusion_from_the_command_line(tmp_path):
    run = writer.simulate(seed=2, duration=16)
    log, track = writer.write_files(run, tmp_path)
    out = tmp_path / "estimates.csv"
    assert observe(log, track, out, "--horizon", "8", "--faults", "1") == 0
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert any(row["expression"].startswith("horizon(N=") for row in rows)
    assert all(row["objective_met"] in ("1", "True") for row in rows if float(row["time"]) >= 8)


@pytest.mark.parametrize(
    ("option", "value", "what"),
    [("--horizon", "x", "--horizon 'x'"), ("--horizon", "0", "horizon: 0"),
     ("--faults", "-1", "faults: -1")],
    ids=["not-a-number", "zero", "negative-faults"],
)
def test_bad_horizon_options_exit_2_in_one_line(files, capsys, option, value, what):
    folder, track = files
    extra = [option, value] if option == "--horizon" else ["--horizon", "5", option, value]
    status = observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, folder / "e.csv", *extra)
    err = capsys.readouterr().err
    assert status == 2 and what in err and len(err.strip().splitlines()) == 1


# --- warnings: what estimates.csv holds but nobody would notice -----------------

def without(channel: str) -> list[str]:
    return [HEADER, *(row for row in GOOD_ROWS if f",{channel}," not in row)]


def at_confidence(level: str, *channels: str) -> list[str]:
    rows = [
        ",".join([*row.split(",")[:4], level]) if row.split(",")[1] in channels else row
        for row in GOOD_ROWS
    ]
    return [HEADER, *rows]


def test_a_declared_sensor_without_readings_is_warned_about_with_its_state(files, capsys):
    folder, track = files
    out = folder / "estimates.csv"
    assert observe(write_log(folder, without("radar")), track, out) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"cdci-gen observe: warning: sensor 'radar' (measures 'v') has no readings "
                   f"in {folder / 'data.csv'}; 'v' is only predicted: its objective is missed "
                   "at 1 of 2 instants"]
    assert out.exists()


def test_a_state_missing_its_objective_where_measured_is_warned_about(files, capsys):
    folder, track = files
    lines = at_confidence("0.5", "gps", "radar")
    assert observe(write_log(folder, lines), track, folder / "e.csv") == 0
    assert capsys.readouterr().err.splitlines() == [
        f"cdci-gen observe: warning: '{state}' misses its objective 0.9999 at 1 of the 2 "
        "instants a sensor reads it (50.0%; warned above 10%)"
        for state in ("p", "v")
    ]


def test_a_clean_log_warns_about_nothing_even_under_strict(files, capsys):
    folder, track = files
    status = observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, folder / "e.csv", "--strict")
    assert status == 0 and capsys.readouterr().err == ""


@pytest.mark.parametrize(("lines", "warnings"),
                         [(without("radar"), 1), (at_confidence("0.5", "gps", "radar"), 2)],
                         ids=["sensor-silent", "objective-missed"])
def test_strict_turns_warnings_into_exit_1_and_still_writes_the_estimates(
    files, capsys, lines, warnings
):
    folder, track = files
    out = folder / "estimates.csv"
    assert observe(write_log(folder, lines), track, out, "--strict") == 1
    err = capsys.readouterr().err.splitlines()
    assert err[-1] == f"cdci-gen observe: --strict: {warnings} warning(s), exit status 1"
    assert len(err) == warnings + 1
    with out.open() as handle:
        assert {r["time"] for r in csv.DictReader(handle)} == {"0.0", "1.0"}


# --- objectives from the command line -----------------------------------------

def test_objective_overrides_the_scenarios_for_that_name_only(files):
    # at 1 - 1e-4 the 1 - 1e-3 fix is joined with the prediction; at 1 - 1e-2 intersected
    folder, track = files
    out = folder / "estimates.csv"
    log = write_log(folder, at_confidence("0.999", "gps"))

    def rows(*extra):
        assert observe(log, track, out, *extra) == 0
        with out.open() as handle:
            return {(r["time"], r["state"]): r for r in csv.DictReader(handle)}

    before, after = rows(), rows("--objective", "p=0.99", "--objective", "v=0.9999")
    assert (before[("1.0", "p")]["expression"], after[("1.0", "p")]["expression"]) == (
        "(pred | gps)", "(pred & gps)"
    )
    # the other states at the first instant, before p's estimate reaches them
    assert [after[("0.0", state)] for state in ("v", "alpha")] == [
        before[("0.0", state)] for state in ("v", "alpha")
    ]


@pytest.mark.parametrize(
    ("value", "what"),
    [("q=0.99", "'q' is not a state or derived measurement of the model (p, v, alpha, "
      "acceleration)"),
     ("p=1", "the confidence '1' is not a number in (0, 1)"),
     ("p=high", "the confidence 'high' is not a number in (0, 1)"),
     ("p", "give NAME=CONF"),
     ("=0.9", "give NAME=CONF")],
    ids=["unknown-name", "confidence-1", "not-a-number", "no-equals", "no-name"],
)
def test_a_bad_objective_exits_2_naming_it(files, capsys, value, what):
    folder, track = files
    out = folder / "e.csv"
    status = observe(write_log(folder, [HEADER, *GOOD_ROWS]), track, out, "--objective", value)
    err = capsys.readouterr().err
    assert status == 2 and what in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_validated_predicts_with_the_validated_mode(tmp_path, monkeypatch):
    from cdci_gen.observer import Scenario

    run = writer.simulate(seed=2, duration=6)
    log, track = writer.write_files(run, tmp_path)
    seen = []
    with_validated = Scenario.with_validated

    def spy(self, validated=True):
        seen.append(validated)
        return with_validated(self, validated)

    monkeypatch.setattr(Scenario, "with_validated", spy)
    default, validated = tmp_path / "default.csv", tmp_path / "validated.csv"
    assert observe(log, track, default) == 0 and not seen
    assert observe(log, track, validated, "--validated") == 0 and seen == [True]
    with default.open() as a, validated.open() as b:
        assert len(list(csv.reader(a))) == len(list(csv.reader(b)))
