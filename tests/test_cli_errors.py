"""Bad input through the CLI: exit status 2, exactly one stderr line, nothing written, no hang."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import railway_log_writer as writer

from cdci_gen.cli import main

ROOT = Path(__file__).resolve().parents[1]
RAILWAY = str(ROOT / "models" / "railway.py")
LOG = (
    "time,channel,lower,upper,confidence\n0,Fj,210,210,1\n0,gps,-2,3,0.9999\n"
    "0,radar,-0.4,0.6,0.9999\n0,acc1,0.2,0.3,0.9999\n0,acc2,0.21,0.31,0.9999\n"
    "0,acc3,0.19,0.29,0.9999\n1,gps,-1,4,0.9999\n"
)
"""Every sensor of the railway reads (none is warned about as silent)."""
TINY = '''import sympy as sp
from cdci_gen import Model
from cdci_gen.observer import Scenario, Sensor
x = sp.Symbol("x")
model = Model(name="tiny", states=[x], rhs=[-x])
scenario = Scenario(model, sensors=[Sensor("s", state="x")], initial={"x": (0, 1)},
                    objectives={"x": 0.99})
'''


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CDCI_GEN_CACHE", str(tmp_path / "cache"))
    x, r = writer.track()
    Path("track.csv").write_text(
        "x,y\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, r, strict=True))
    )
    Path("data.csv").write_text(LOG)
    return tmp_path


def one_error_line(capsys, status) -> str:
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.splitlines()
    assert len(captured.err.split("\n")) == 2 and len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    return lines[0]


def observe(*extra, model=RAILWAY, log="data.csv"):
    return main(["observe", model, "--measurements", log, "--table", "r=track.csv", *extra])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--out", "."], "is a folder: give a file name"),
        (["--plot", "."], "is a folder: give a file name"),
        (["--out", "e.png", "--plot", "e.png"], "is the --out file too"),
        (["--out", "no/such/e.csv"], "its folder does not exist"),
    ],
    ids=["out-is-a-folder", "plot-is-a-folder", "out-is-plot", "out-folder-missing"],
)
def test_outputs_are_checked_before_the_run(folder, capsys, extra, message):
    line = one_error_line(capsys, observe(*extra))
    assert message in line
    assert not Path("estimates.csv").exists() and not Path("e.png").exists()


def test_a_bad_row_anywhere_in_a_streamed_log_writes_nothing(folder, capsys):
    Path("data.csv").write_text(LOG + "2,gps,1,0,0.9999\n")
    line = one_error_line(capsys, observe("--out", "e.csv"))
    assert "line 9, field 'lower'" in line
    # the compile cache (CDCI_GEN_CACHE, set by the fixture) is no output
    assert sorted(p.name for p in folder.iterdir() if p.name != "cache") == [
        "data.csv", "track.csv"
    ]


def test_a_newline_in_a_path_is_escaped(folder, capsys):
    line = one_error_line(capsys, observe(log="bad\nname.csv"))
    assert "bad\\nname.csv: no such file" in line


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ('raise ValueError("first line\\nsecond line")\n', "ValueError: first line\\nsecond line"),
        ("import sys\nsys.exit(3)\n", "line 2: exits while being run (sys.exit(3))"),
        ("import sympy as sp\nfrom cdci_gen import Model\nx = sp.Symbol('x')\n"
         "model = Model(name='zoo', states=[x], rhs=[x / sp.Integer(0)])\n",
         "zoo.py: rhs of 'x': constant zoo is not a real number"),
    ],
    ids=["multi-line-exception", "sys-exit", "complex-infinity"],
)
def test_model_file_faults_are_one_line(folder, capsys, source, message):
    Path("zoo.py").write_text(source)
    line = one_error_line(capsys, main(["generate", "zoo.py", "--out", "gen"]))
    assert message in line
    assert not Path("gen").exists()


@pytest.mark.parametrize(
    ("out", "message"),
    [
        ("afile", "afile: is a file, not a folder to write into"),
        (".", "is the model file itself"),
        pytest.param("/sys/kernel", "cannot be written", marks=pytest.mark.skipif(
            not os.path.isdir("/sys/kernel"), reason="needs a read-only /sys")),
    ],
    ids=["an-existing-file", "over-the-model-file", "read-only-folder"],
)
def test_generate_refuses_an_output_it_cannot_write(folder, capsys, out, message):
    Path("afile").write_text("")
    shutil.copy(RAILWAY, "railway.py")
    line = one_error_line(capsys, main(["generate", "railway.py", "--out", out]))
    assert message in line
    assert Path("railway.py").read_bytes() == Path(RAILWAY).read_bytes()


def test_the_generating_notice_is_not_a_second_error_line(folder, capsys):
    Path("tiny.py").write_text(TINY)
    Path("data.csv").write_text("time,channel,lower,upper,confidence\n0,s,0,1,2\n")
    line = one_error_line(capsys, main(["observe", "tiny.py", "--measurements", "data.csv"]))
    assert "field 'confidence'" in line
    Path("data.csv").write_text("time,channel,lower,upper,confidence\n0,s,0,1,0.999\n")
    assert main(["observe", "tiny.py", "--measurements", "data.csv"]) == 0
    assert "generating" not in capsys.readouterr().err  # generated once, by the failed run


def test_a_table_queried_beyond_its_breakpoints_prints_plain_numbers(folder, capsys):
    Path("track.csv").write_text("x,y\n0,0\n44,0\n")
    Path("data.csv").write_text(LOG + "2,radar,30,31,0.9999\n3,gps,60,70,0.9999\n")
    status = observe("--out", "e.csv")
    err = capsys.readouterr().err
    assert status in (1, 2), err
    assert "44.0" in err and "np.float64" not in err


@pytest.mark.parametrize("option", ["--measurements", "--table"], ids=["log", "table"])
def test_a_fifo_without_a_writer_is_refused_not_waited_for(folder, option):
    os.mkfifo("pipe")
    args = {"--measurements": ["--measurements", "pipe", "--table", "r=track.csv"],
            "--table": ["--measurements", "data.csv", "--table", "r=pipe"]}[option]
    done = subprocess.run(
        [sys.executable, "-m", "cdci_gen", "observe", RAILWAY, *args],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "pipe: is a FIFO, not a regular file" in done.stderr


def test_dev_zero_as_a_log_is_refused_unread(folder, capsys):
    line = one_error_line(capsys, observe(log="/dev/zero"))
    assert "/dev/zero: is a device or socket, not a regular file" in line


@pytest.fixture
def warning_on_the_way(monkeypatch):
    """find_predictor warns (as a rebuilt cache entry does) before the log is read."""
    import logging

    import cdci_gen.emit.locate as locate

    original = locate.find_predictor

    def warning_first(*args, **kwargs):
        logging.getLogger("cdci_gen.emit.locate").warning("cdci-gen: a cache entry was rebuilt")
        return original(*args, **kwargs)

    monkeypatch.setattr(locate, "find_predictor", warning_first)


def test_a_warning_before_bad_input_is_not_a_second_line(folder, capsys, warning_on_the_way):
    Path("data.csv").write_text(LOG + "2,gps,1,0,0.9999\n")
    line = one_error_line(capsys, observe())
    assert "field 'lower'" in line


def test_a_warning_is_printed_once_the_run_has_succeeded(folder, capsys, warning_on_the_way):
    assert observe() == 0
    assert capsys.readouterr().err == "cdci-gen: a cache entry was rebuilt\n"
    assert observe("--correction", "intersection") in (0, 1)


MISSPELT = TINY.replace('Sensor("s", state="x")', 'Sensor("s", state="xx")').replace(
    'scenario = Scenario(model, sensors=[', 'scenario = Scenario(\n    model,\n    sensors=['
)


def test_a_misspelt_name_in_a_model_file_names_its_line_the_nearest_and_the_valid_ones(
    folder, capsys
):
    Path("tiny.py").write_text(MISSPELT)
    line = one_error_line(capsys, main(["observe", "tiny.py", "--measurements", "data.csv"]))
    number = MISSPELT.splitlines().index(
        next(text for text in MISSPELT.splitlines() if '"xx"' in text)
    ) + 1
    assert line == (f"cdci-gen observe: error: tiny.py, line {number}: sensor 's': 'xx' is not "
                    "a state of the model (did you mean 'x'? states: x)")


def test_an_unknown_channel_in_a_log_is_answered_with_the_nearest(folder, capsys):
    Path("data.csv").write_text(LOG + "2,radr,0,1,0.9999\n")
    line = one_error_line(capsys, observe())
    assert "line 9, field 'channel': unknown channel 'radr' (did you mean 'radar'? known: " in line


def test_a_confidence_in_percent_is_answered_with_the_fraction(folder, capsys):
    Path("data.csv").write_text(LOG + "2,gps,0,1,99.99\n")
    line = one_error_line(capsys, observe())
    assert line.endswith("line 9, field 'confidence': confidence 99.99 is not in (0, 1]; "
                         "write 0.9999 (a probability, not a percentage)")
