"""Measurement logs, track tables and estimates.csv (docs/reference.md §6)."""

from __future__ import annotations

import csv
import math
import os
from decimal import Decimal, localcontext

import numpy as np
import pytest

from cdci_gen.errors import InputFileError
from cdci_gen.logs import (
    ESTIMATE_COLUMNS,
    confidence_text,
    iter_measurements,
    parse_risk,
    read_measurements,
    read_table,
    read_table_arrays,
    risk_text,
    write_estimates,
)

HEADER = "time,channel,lower,upper,confidence\n"
CHANNELS = ("gps", "radar", "Fj")
SENSOR_CONFIDENCE = "0.9999"  # models/railway.py: each sensor interval 1 - 1e-4


def write(tmp_path, text, name="data.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_log_reads_into_readings_with_exact_risks(tmp_path):
    path = write(tmp_path, HEADER + "0,Fj,10,10,1\n0,gps,-2.5,2.5,0.9999\n1,radar,0.5,1.5,0.9999\n")
    log = read_measurements(path, CHANNELS)
    assert [r.channel for r in log] == ["Fj", "gps", "radar"]
    assert [r.line for r in log] == [2, 3, 4]
    assert log.readings[1].lower == -2.5 and log.readings[1].upper == 2.5
    assert log.readings[0].risk == 0.0
    assert log.readings[1].risk == float(Decimal(1) - Decimal(SENSOR_CONFIDENCE))


def test_columns_may_come_in_any_order_and_extra_columns_are_ignored(tmp_path):
    text = "channel,confidence,upper,lower,time,note\ngps,0.99,3,1,0.5,hello\n"
    (reading,) = read_measurements(write(tmp_path, text), CHANNELS)
    assert (reading.time, reading.lower, reading.upper) == (0.5, 1.0, 3.0)


def test_a_byte_order_mark_does_not_hide_the_first_column(tmp_path):
    path = tmp_path / "data.csv"
    path.write_bytes(("\ufeff" + HEADER + "0,gps,0,1,0.9\n").encode("utf-8"))
    (reading,) = read_measurements(path, CHANNELS)
    assert reading.time == 0.0


def test_tied_times_are_allowed(tmp_path):
    log = read_measurements(write(tmp_path, HEADER + "1,gps,0,1,0.9\n1,radar,0,1,0.9\n"))
    assert [r.time for r in log] == [1.0, 1.0]


@pytest.mark.parametrize(
    ("text", "risk"),
    [
        pytest.param("0.9999", 1e-4, id="paper-sensor"),
        pytest.param("0.99999999999999999999", 1e-20, id="risk-1e-20-survives"),
        pytest.param("1", 0.0, id="certain"),
        pytest.param("1e-3", 0.999, id="exponent"),
    ],
)
def test_parse_risk_computes_the_risk_in_decimal(text, risk):
    assert parse_risk(text) == pytest.approx(risk, rel=1e-15, abs=0)


@pytest.mark.parametrize(
    ("body", "line", "field", "message"),
    [
        pytest.param("0,gps,x,1,0.9\n", 2, "lower", "not a number", id="non-numeric-lower"),
        pytest.param("t0,gps,0,1,0.9\n", 2, "time", "not a number", id="non-numeric-time"),
        pytest.param("0,gps,0,1,high\n", 2, "confidence", "not a number",
                     id="non-numeric-confidence"),
        pytest.param("0,gps,nan,1,0.9\n", 2, "lower", "not finite", id="nan-bound"),
        pytest.param("0,gps,0,inf,0.9\n", 2, "upper", "not finite", id="infinite-bound"),
        pytest.param("0,gps,0,1,0.9\n1,gps,2,1,0.9\n", 3, "lower", "> upper",
                     id="lower-above-upper"),
        pytest.param("0,gps,0,1,0\n", 2, "confidence", r"not in \(0, 1\]", id="confidence-zero"),
        pytest.param("0,gps,0,1,1.01\n", 2, "confidence", r"not in \(0, 1\]",
                     id="confidence-above-one"),
        pytest.param("0,gps,0,1,NaN\n", 2, "confidence", "not finite", id="confidence-nan"),
        pytest.param("0,lidar,0,1,0.9\n", 2, "channel", "unknown channel 'lidar'",
                     id="unknown-channel"),
        pytest.param("2,gps,0,1,0.9\n1,gps,0,1,0.9\n", 3, "time", "before",
                     id="time-backwards"),
        pytest.param("0,gps,0,1\n", 2, None, "expected 5 fields", id="short-row"),
    ],
)
def test_a_bad_row_names_file_line_and_field(tmp_path, body, line, field, message):
    path = write(tmp_path, HEADER + body)
    with pytest.raises(InputFileError, match=message) as caught:
        read_measurements(path, CHANNELS)
    error = caught.value
    assert (error.path, error.line, error.field) == (str(path), line, field)
    assert str(path) in str(error)


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        pytest.param("time,channel,lower,upper\n0,gps,0,1\n", "confidence", "missing column",
                     id="missing-column"),
        pytest.param("time,channel,lower,lower,upper,confidence\n0,gps,0,0,1,1\n", "lower",
                     "duplicate column", id="duplicate-header"),
    ],
)
def test_a_bad_header_names_the_column(tmp_path, text, field, message):
    path = write(tmp_path, text)
    with pytest.raises(InputFileError, match=message) as caught:
        read_measurements(path, CHANNELS)
    assert (caught.value.line, caught.value.field) == (1, field)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        pytest.param("", "empty file", id="empty"),
        pytest.param("\n\n", "empty file", id="blank-lines"),
        pytest.param(HEADER, "no data rows", id="header-only"),
    ],
)
def test_an_empty_log_is_refused(tmp_path, text, message):
    with pytest.raises(InputFileError, match=message):
        read_measurements(write(tmp_path, text), CHANNELS)


def test_a_missing_log_is_refused(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_measurements(tmp_path / "absent.csv")


def test_a_table_reads_into_breakpoints_and_values(tmp_path):
    x, y = read_table_arrays(write(tmp_path, "x,y\n0,0\n100,1e-5\n200,-2e-5\n", "track.csv"))
    np.testing.assert_array_equal(x, [0.0, 100.0, 200.0])
    np.testing.assert_array_equal(y, [0.0, 1e-5, -2e-5])


def test_a_table_becomes_a_runtime_table_with_its_name(tmp_path):
    pytest.importorskip("cdci_gen.runtime.tables")
    table = read_table(write(tmp_path, "x,y\n0,0\n100,1\n", "track.csv"), "r")
    assert table.name == "r"


@pytest.mark.parametrize(
    ("text", "line", "field", "message"),
    [
        pytest.param("x,y\n0,0\n0,1\n", 3, "x", "not above", id="repeated-breakpoint"),
        pytest.param("x,y\n0,0\n-1,1\n", 3, "x", "not above", id="descending"),
        pytest.param("x,y\n0,0\n1,inf\n", 3, "y", "not finite", id="infinite-value"),
        pytest.param("x,y\n0,0\n", None, None, "at least 2", id="one-breakpoint"),
        pytest.param("x,z\n0,0\n1,1\n", 1, "y", "missing column", id="missing-column"),
    ],
)
def test_a_bad_table_names_file_line_and_field(tmp_path, text, line, field, message):
    path = write(tmp_path, text, "track.csv")
    with pytest.raises(InputFileError, match=message) as caught:
        read_table_arrays(path)
    assert (caught.value.path, caught.value.line, caught.value.field) == (str(path), line, field)


@pytest.mark.parametrize(
    "risk",
    [
        pytest.param(1e-4, id="1e-4"),
        pytest.param(3e-8, id="3e-8"),
        pytest.param(1e-20, id="1e-20"),
        pytest.param(math.ulp(0.0), id="smallest"),
        pytest.param(0.1 + 0.2, id="inexact"),
    ],
)
def test_risks_are_written_never_below_themselves_and_confidence_never_rounds_to_one(risk):
    written = Decimal(risk_text(risk))
    assert written >= Decimal(risk)
    assert float(written) in (risk, math.nextafter(risk, math.inf))
    confidence = Decimal(confidence_text(risk))
    assert confidence < 1
    with localcontext() as exact:
        exact.prec = 400
        assert confidence + written == 1


def test_a_certain_estimate_has_confidence_one():
    assert confidence_text(0.0) == "1" and risk_text(0.0) == "0.0"


def test_estimates_are_written_with_full_precision(tmp_path):
    path = tmp_path / "estimates.csv"
    rows = [
        (0.0, "p", -2.5, 2.5, 1e-4, "gps", True),
        (0.0, "v", 0.1 + 0.2, 1.0, 1e-20, "pred", None),
    ]
    write_estimates(path, rows)
    with path.open() as handle:
        table = list(csv.reader(handle))
    assert tuple(table[0]) == ESTIMATE_COLUMNS
    assert table[0][:5] == ["time", "state", "lower", "upper", "confidence"]
    assert float(table[2][2]) == 0.1 + 0.2
    assert table[2][5] == "1e-20" and table[2][4] == "0.99999999999999999999"
    assert (table[1][7], table[2][7]) == ("1", "")


def test_a_failed_write_leaves_no_file(tmp_path):
    path = tmp_path / "estimates.csv"

    def rows():
        yield (0.0, "p", 0.0, 1.0, 1e-4, "gps", True)
        raise RuntimeError("interrupted")

    class Rows:
        def __iter__(self):
            return rows()

    with pytest.raises(RuntimeError):
        write_estimates(path, Rows())
    assert list(tmp_path.iterdir()) == []


def test_a_write_replaces_an_old_file_only_when_complete(tmp_path):
    path = tmp_path / "estimates.csv"
    path.write_text("old\n")
    write_estimates(path, [(1.0, "p", 0.0, 1.0, 0.5, "gps", False)])
    assert path.read_text().splitlines()[1].startswith("1.0,p,0.0,1.0,0.5,0.5,gps,0")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["estimates.csv"]


# -- hardening: any file, any size, lines counted as csv and editors count them --

LONG = "1" * 131_073


@pytest.mark.parametrize(
    ("reader", "text"),
    [
        (lambda p: read_measurements(p, CHANNELS), HEADER + f"0,gps,{LONG},2,0.9999\n"),
        (read_table_arrays, f"x,y\n0,1\n{LONG},2\n"),
    ],
    ids=["log", "table"],
)
def test_a_field_longer_than_the_csv_limit_is_refused_with_its_line(tmp_path, reader, text):
    with pytest.raises(InputFileError, match="a field longer than 131072 characters") as caught:
        reader(write(tmp_path, text))
    assert caught.value.line == (2 if text.startswith("time") else 3)


def test_a_line_longer_than_a_mebibyte_is_refused_unread(tmp_path):
    path = write(tmp_path, HEADER + "1," * 600_000 + "\n")
    with pytest.raises(InputFileError, match="a line longer than 1048576 characters") as caught:
        read_measurements(path, CHANNELS)
    assert caught.value.line == 2


@pytest.mark.parametrize(
    "character", ["\x0c", "\x0b", "\x85", "\u2028", "\u2029", "\x1c", "\x1d", "\x1e"],
    ids=["form-feed", "vertical-tab", "NEL", "line-separator", "paragraph-separator", "FS", "GS",
         "RS"],
)
def test_line_numbers_count_only_csv_line_ends(tmp_path, character):
    text = (HEADER.rstrip("\n") + ",note\n" + f"0,gps,1,2,0.9999,a{character}b\n"
            + "1,gps,x,2,0.9999,c\n")
    with pytest.raises(InputFileError, match="'x' is not a number") as caught:
        read_measurements(write(tmp_path, text), CHANNELS)
    assert caught.value.line == 3


@pytest.mark.parametrize(
    ("ending", "line"), [("\n", 3), ("\r\n", 3), ("\r", 3)], ids=["LF", "CRLF", "CR"]
)
def test_every_csv_line_end_counts_one_line(tmp_path, ending, line):
    text = ending.join(["time,channel,lower,upper,confidence", "0,gps,1,2,0.9999",
                        "1,gps,x,2,0.9999", ""])
    path = tmp_path / "data.csv"
    path.write_bytes(text.encode())
    with pytest.raises(InputFileError) as caught:
        read_measurements(path, CHANNELS)
    assert caught.value.line == line


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    with pytest.raises(InputFileError, match="is a FIFO, not a regular file"):
        read_measurements(fifo, CHANNELS)
    with pytest.raises(InputFileError, match="is a FIFO, not a regular file"):
        read_table_arrays(fifo)


def test_a_device_is_refused_unread():
    with pytest.raises(InputFileError, match="/dev/zero: is a device or socket"):
        read_measurements("/dev/zero", CHANNELS)


def test_the_log_streams_a_reading_at_a_time(tmp_path):
    path = write(tmp_path, HEADER + "0,gps,1,2,0.9999\n1,gps,x,2,0.9999\n")
    readings = iter_measurements(path, CHANNELS)
    assert next(readings).line == 2
    with pytest.raises(InputFileError, match="line 3"):
        next(readings)


def test_a_bad_header_is_reported_before_the_first_reading_is_asked_for(tmp_path):
    with pytest.raises(InputFileError, match="missing column"):
        iter_measurements(write(tmp_path, "time,channel\n0,gps\n"), CHANNELS)
